"""Clearances measured by MuJoCo itself: ``mj_geomDistance`` between robot and obstacle geoms.

For each obstacle and each part of the robot (EE, body) the probe returns the minimum
signed distance over the part's geoms and its witness points (``fromto``). It is exact,
with a pruning that never changes the result: geoms are visited in increasing order of
the bounding-sphere lower bound ``|c_i - c_j| - r_i - r_j`` and the search stops when
that bound reaches the best distance found. Each call gets ``distmax`` above the pair's
upper bound ``|c_i - c_j| + r_i + r_j``, so no distance is ever cut off at ``distmax``.

Signed distance: MuJoCo returns the penetration depth (negative) for overlapping convex
geoms; with the scene's ``ccd_iterations``/``ccd_tolerance`` it matches the analytic
sphere–ellipsoid value to 1e-8 m (see ``tests/test_sim.py``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from rwoa.sim.base import Clearance
from rwoa.sim.scene import Scene


class _Part:
    """The geoms of one part of the robot (EE or body)."""

    def __init__(self, model: mujoco.MjModel, ids: np.ndarray, obstacle_radius: np.ndarray):
        self.ids = ids.astype(int)  # (G,)
        self.id_list = self.ids.tolist()
        # (G, N) sum of bounding radii of each (geom, obstacle) pair
        self.reach = model.geom_rbound[self.ids][:, None] + obstacle_radius[None, :]


class ClearanceProbe:
    """Measure EE and body clearance to every obstacle from a ``MjData`` whose kinematics
    (``geom_xpos``, ``geom_xmat``) are current."""

    def __init__(self, scene: Scene):
        model = scene.model
        self._model = model
        self._obstacle_ids = scene.obstacle_geom_ids.astype(int)  # (N,)
        self._obstacle_id_list = self._obstacle_ids.tolist()
        radius = model.geom_rbound[self._obstacle_ids]
        self._ee = _Part(model, scene.geom_ids[scene.is_ee], radius)
        self._body = _Part(model, scene.geom_ids[~scene.is_ee], radius)
        self._fromto = np.zeros(6)

    def _closest(self, data: mujoco.MjData, part: _Part) -> tuple[np.ndarray, np.ndarray]:
        """(N,) minimum distance of the part to each obstacle and (N, 2, 3) witness points."""
        count = len(self._obstacle_id_list)
        best = np.full(count, np.inf)
        points = np.full((count, 2, 3), np.nan)
        if not part.id_list or count == 0:
            return best, points
        offset = data.geom_xpos[part.ids][:, None, :] - data.geom_xpos[self._obstacle_ids]
        center_distance = np.sqrt(np.einsum("gnk,gnk->gn", offset, offset))  # (G, N)
        lower = center_distance - part.reach
        orders = np.argsort(lower, axis=0).T.tolist()  # (N, G)
        lower_list = lower.T.tolist()
        distmax_list = (center_distance + part.reach + 1.0).T.tolist()  # above the upper bound
        model, fromto, ids = self._model, self._fromto, part.id_list
        for j, obstacle in enumerate(self._obstacle_id_list):
            bound, distmax = lower_list[j], distmax_list[j]
            minimum = np.inf
            for i in orders[j]:
                if bound[i] >= minimum:
                    break
                distance = mujoco.mj_geomDistance(model, data, ids[i], obstacle, distmax[i], fromto)
                if distance < minimum:
                    minimum = distance
                    points[j] = fromto.reshape(2, 3)
            best[j] = minimum
        return best, points

    def measure(self, data: mujoco.MjData) -> Clearance:
        ee, ee_points = self._closest(data, self._ee)
        body, body_points = self._closest(data, self._body)
        return Clearance(ee, body, ee_points, body_points)


__all__ = ["ClearanceProbe"]
