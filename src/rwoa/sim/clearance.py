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

:class:`RobotClearanceProbe` measures the robot against the floor and against itself, at
the same samples (see its notes for which geoms and pairs count).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np

from rwoa.errors import InvalidInput
from rwoa.sim.base import Clearance
from rwoa.sim.scene import Scene

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel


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


# --- the floor and the robot itself -------------------------------------------------------

#: A robot whose world-fixed geometry reaches more than this far [m] below z = 0 stands on
#: a floor at the lowest point of that geometry (a humanoid's feet), not at z = 0.
STANDING_DEPTH_M = 0.1
#: Pairs closer than this [m] at the robot's nominal pose touch there: not checked.
TOUCH_DISTANCE_M = 1e-3
#: Seeded configurations (within the limits) that tell which geoms' heights the joints change.
_HEIGHT_SAMPLES = 8
_HEIGHT_TOLERANCE_M = 1e-6


class RobotClearance(NamedTuple):
    """The robot against the floor and against itself at one instant (signed [m], < 0:
    through the floor / penetrating). ``inf`` and index -1 where nothing is checked."""

    floor: float  # [m] lowest point of the floor-checked geoms above the floor
    floor_geometry: int  # index in RobotClearanceProbe.geometry_names of that geom
    self_clearance: float  # [m] minimum signed distance over the checked pairs
    self_pair: tuple[int, int]  # indices in RobotClearanceProbe.geometry_names


def find_srdf(robot: RobotModel) -> Path | None:
    """The robot's SRDF: ``robot.srdf_path`` if it has one, else the ``.srdf`` in the
    ``srdf/`` folder beside the URDF's folder whose name starts the URDF's name
    (example-robot-data: ``panda_description/urdf/panda_collision.urdf`` ->
    ``panda_description/srdf/panda.srdf``); None without one."""
    given = getattr(robot, "srdf_path", None)
    if given is not None:
        path = Path(given)
        if not path.is_file():
            raise InvalidInput("robot.srdf_path", str(given), "an existing SRDF file")
        return path
    urdf = Path(robot.urdf_path)
    folder = urdf.parent.parent / "srdf"
    if not folder.is_dir():
        return None
    matches = sorted(p for p in folder.glob("*.srdf") if urdf.stem.startswith(p.stem))
    return max(matches, key=lambda p: len(p.stem)) if matches else None


def srdf_disabled_pairs(path: Path) -> set[frozenset[str]]:
    """The link pairs of an SRDF's ``<disable_collisions>`` elements."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InvalidInput("srdf", str(path), f"an SRDF (XML) file ({exc})") from None
    return {
        frozenset((element.get("link1", ""), element.get("link2", "")))
        for element in root.iter("disable_collisions")
    }


class _Support(NamedTuple):
    """Per-geom coefficients of the depth of a geom's lowest point below its center:
    ``depth = constant + axial |u_z| + radial sqrt(u_x^2 + u_y^2) + |u| . box
    + |u * ellipsoid|``, ``u`` the world z axis in the geom frame (meshes apart)."""

    constant: np.ndarray  # (G,) [m] sphere and capsule radius; other types' bounding radius
    axial: np.ndarray  # (G,) [m] capsule and cylinder half-length
    radial: np.ndarray  # (G,) [m] cylinder radius
    box: np.ndarray  # (G, 3) [m] box half-sizes
    ellipsoid: np.ndarray  # (G, 3) [m] ellipsoid semi-axes
    meshes: tuple[tuple[int, np.ndarray], ...]  # (index in G, (V, 3) vertices, geom frame)
    has_radial: bool  # any cylinder (else the radial term is skipped)
    has_box: bool
    has_ellipsoid: bool


def _support(model: mujoco.MjModel, geom_ids: np.ndarray) -> _Support:
    ids = np.asarray(geom_ids, dtype=int)
    kind = model.geom_type[ids].astype(int)
    size = model.geom_size[ids]  # (G, 3)
    zeros = np.zeros(ids.size)
    constant, axial, radial = model.geom_rbound[ids].copy(), zeros.copy(), zeros.copy()
    box, ellipsoid = np.zeros((ids.size, 3)), np.zeros((ids.size, 3))
    meshes = []
    for k, geom_type in enumerate(kind):
        if geom_type in (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
            constant[k] = size[k, 0]
            if geom_type == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                axial[k] = size[k, 1]
        elif geom_type == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
            constant[k], axial[k], radial[k] = 0.0, size[k, 1], size[k, 0]
        elif geom_type == int(mujoco.mjtGeom.mjGEOM_BOX):
            constant[k], box[k] = 0.0, size[k]
        elif geom_type == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            constant[k], ellipsoid[k] = 0.0, size[k]
        elif geom_type == int(mujoco.mjtGeom.mjGEOM_MESH):
            mesh = model.geom_dataid[ids[k]]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            constant[k] = 0.0
            meshes.append((k, model.mesh_vert[start : start + count].copy()))
    return _Support(
        constant,
        axial,
        radial,
        box,
        ellipsoid,
        tuple(meshes),
        bool(np.any(radial)),
        bool(np.any(box)),
        bool(np.any(ellipsoid)),
    )


def _lowest(support: _Support, geom_ids: np.ndarray, data: mujoco.MjData) -> np.ndarray:
    xmat = data.geom_xmat[geom_ids]  # (G, 9); row 2 of R: the world z axis in the geom frame
    up_z = np.abs(xmat[:, 8])
    depth = support.constant + support.axial * up_z
    if support.has_radial:
        depth += support.radial * np.sqrt(np.maximum(0.0, 1.0 - up_z * up_z))
    if support.has_box:
        depth += np.einsum("gk,gk->g", np.abs(xmat[:, 6:9]), support.box)
    if support.has_ellipsoid:
        scaled = xmat[:, 6:9] * support.ellipsoid
        depth += np.sqrt(np.einsum("gk,gk->g", scaled, scaled))
    for k, vertices in support.meshes:
        depth[k] = -float(np.min(vertices @ xmat[k, 6:9]))
    return data.geom_xpos[geom_ids, 2] - depth


def lowest_points(model: mujoco.MjModel, data: mujoco.MjData, geom_ids: np.ndarray) -> np.ndarray:
    """(G,) world height [m] of the lowest point of each geom (exact for spheres, capsules,
    cylinders, boxes, ellipsoids and meshes, MuJoCo's convex hull of the vertices; the
    bounding sphere for any other type)."""
    ids = np.asarray(geom_ids, dtype=int)
    return _lowest(_support(model, ids), ids, data)


def _configurations(robot: RobotModel, count: int) -> list[np.ndarray]:
    """The nominal pose (``robot.q_default``; the middle of the limits without one) and
    ``count`` seeded configurations within the limits."""
    lower = np.asarray(robot.q_lower, dtype=float)
    upper = np.asarray(robot.q_upper, dtype=float)
    rng = np.random.default_rng(0)
    default = getattr(robot, "q_default", None)
    nominal = 0.5 * (lower + upper) if default is None else np.asarray(default, dtype=float)
    return [nominal] + [rng.uniform(lower, upper) for _ in range(count)]


class RobotClearanceProbe:
    """The robot's clearance to the floor and to itself, from a ``MjData`` whose kinematics
    are current.

    - **Floor**: the plane ``z = floor_height_m``: 0 (the base stands on it) unless the
      geometry fixed to the world reaches more than :data:`STANDING_DEPTH_M` below 0 (a
      robot standing on its legs, such as Talos, whose base frame is its pelvis); then the
      lowest point of that geometry. Checked: every robot geom whose height the joints
      change (its lowest point differs between the nominal pose and seeded
      configurations): not the base (the Panda's link0, and link1, which only turns about
      the vertical axis through the base). Floor clearance = lowest point - floor height.
    - **Self**: the signed ``mj_geomDistance`` between two robot geoms, for every pair
      except those on one rigid body (MuJoCo's weld groups: locked joints weld), on
      adjacent rigid bodies (joined by one joint), both fixed to the world, disabled by
      the robot's SRDF (:func:`find_srdf`; the Panda's lists the pairs MoveIt found never
      or always in collision), or closer than :data:`TOUCH_DISTANCE_M` at the nominal
      pose (they touch there by construction of the collision model). The minimum is
      exact: pairs are visited in increasing order of the bounding-sphere lower bound
      until it reaches the best distance found (as for the obstacles).

    Args:
        scene: The scene (its model).
        robot: The robot model (its nominal pose, limits, URDF path and SRDF).
    """

    def __init__(self, scene: Scene, robot: RobotModel):
        model = scene.model
        self._model = model
        self.geom_ids = scene.robot_geom_ids.astype(int)  # (R,)
        self.geometry_names = scene.robot_geometry_names  # (R,)
        data = mujoco.MjData(model)
        samples = []  # per configuration: (R,) lowest points
        for q in _configurations(robot, _HEIGHT_SAMPLES):
            data.qpos[scene.qpos_address] = q
            mujoco.mj_kinematics(model, data)
            samples.append(lowest_points(model, data, self.geom_ids))
        lowest = np.array(samples)  # (S, R)
        weld = model.body_weldid[model.geom_bodyid[self.geom_ids]]  # (R,) rigid body of each
        fixed = weld == 0
        fixed_lowest = float(np.min(lowest[0, fixed], initial=np.inf))
        self.floor_height_m = fixed_lowest if fixed_lowest < -STANDING_DEPTH_M else 0.0
        varies = np.ptp(lowest, axis=0) > _HEIGHT_TOLERANCE_M
        self.floor_indices = np.flatnonzero(varies)  # (F,) into geom_ids
        self._floor_ids = self.geom_ids[self.floor_indices]
        self._floor_support = _support(model, self._floor_ids)

        # self-collision pairs, at the nominal pose
        data.qpos[scene.qpos_address] = _configurations(robot, 0)[0]
        mujoco.mj_kinematics(model, data)
        parent = model.body_weldid[model.body_parentid[np.arange(model.nbody)]]  # (nbody,)
        srdf = find_srdf(robot)
        disabled = srdf_disabled_pairs(srdf) if srdf is not None else set()
        links = [model.body(b).name for b in model.geom_bodyid[self.geom_ids]]
        fromto = np.zeros(6)
        pairs = []
        for i in range(self.geom_ids.size):
            for j in range(i + 1, self.geom_ids.size):
                a, b = weld[i], weld[j]
                if a == b or parent[a] == b or parent[b] == a or (fixed[i] and fixed[j]):
                    continue
                if frozenset((links[i], links[j])) in disabled:
                    continue
                gi, gj = int(self.geom_ids[i]), int(self.geom_ids[j])
                if mujoco.mj_geomDistance(model, data, gi, gj, 10.0, fromto) < TOUCH_DISTANCE_M:
                    continue
                pairs.append((i, j))
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)  # (P, 2) into geom_ids
        self._pair_a = self.geom_ids[self.pairs[:, 0]]
        self._pair_b = self.geom_ids[self.pairs[:, 1]]
        self._reach = model.geom_rbound[self._pair_a] + model.geom_rbound[self._pair_b]  # (P,)
        self._pair_list = list(zip(self._pair_a.tolist(), self._pair_b.tolist(), strict=True))
        self._fromto = fromto

    def _self(self, data: mujoco.MjData) -> tuple[float, tuple[int, int]]:
        if not self._pair_list:
            return np.inf, (-1, -1)
        offset = data.geom_xpos[self._pair_a] - data.geom_xpos[self._pair_b]  # (P, 3)
        center_distance = np.sqrt(np.einsum("pk,pk->p", offset, offset))
        lower_array = center_distance - self._reach
        order = np.argsort(lower_array).tolist()
        lower = lower_array.tolist()
        distmax = (center_distance + self._reach + 1.0).tolist()  # above the upper bound
        model, fromto, pairs = self._model, self._fromto, self._pair_list
        best, best_pair = np.inf, -1
        for p in order:
            if lower[p] >= best:
                break
            a, b = pairs[p]
            distance = mujoco.mj_geomDistance(model, data, a, b, distmax[p], fromto)
            if distance < best:
                best, best_pair = distance, p
        i, j = (int(v) for v in self.pairs[best_pair])
        return float(best), (i, j)

    def measure(self, data: mujoco.MjData) -> RobotClearance:
        """The floor and self clearance at ``data``'s current kinematics."""
        if self._floor_ids.size:
            lowest = _lowest(self._floor_support, self._floor_ids, data)
            k = int(np.argmin(lowest))
            floor, floor_geometry = (
                float(lowest[k]) - self.floor_height_m,
                int(self.floor_indices[k]),
            )
        else:
            floor, floor_geometry = np.inf, -1
        self_clearance, pair = self._self(data)
        return RobotClearance(floor, floor_geometry, self_clearance, pair)


__all__ = [
    "ClearanceProbe",
    "RobotClearance",
    "RobotClearanceProbe",
    "STANDING_DEPTH_M",
    "TOUCH_DISTANCE_M",
    "find_srdf",
    "lowest_points",
    "srdf_disabled_pairs",
]
