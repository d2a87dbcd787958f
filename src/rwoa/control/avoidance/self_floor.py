"""The arm against itself and the floor, for :mod:`rwoa.control.avoidance.predictive`.

A robot whose collision model is capsules (a cylinder and its two end spheres on one
joint, as example-robot-data's Panda) is read once as segments ``[a, b]`` with radii.
Per step, from one ``computeJointJacobians``:

* **Self.** Every pair of capsules on joints that are neither the same nor adjacent,
  not disabled by the robot's SRDF and not within 1 cm of each other at the nominal pose
  (they touch there by construction), distance = segment distance - radii.
* **Floor** (z = 0, the plane the base stands on). Every capsule on a joint after the
  first (the first turns about the vertical through the base), distance = the lowest
  end's height - radius.

Each pair within reach gives ``(a, d)``: its distance ``d`` [m] and the rate row ``a``
(``d_dot = a dq``). Robots whose collision model is not capsules get no rows (the
strategy then guards obstacles only; ``Predictive`` says so in ``self_floor``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from rwoa._numba import jit

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

TOUCH_DISTANCE_M = 0.01
"""Pairs closer than this at the nominal pose are left out (they touch by design)."""


@jit
def segment_closest(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Parameters ``(s, t)`` in [0, 1] of the closest points ``p1 + s (q1 - p1)`` and
    ``p2 + t (q2 - p2)`` of two segments (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = d1 @ d1
    e = d2 @ d2
    f = d2 @ r
    if a <= 1e-12 and e <= 1e-12:
        return 0.0, 0.0
    if a <= 1e-12:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = d1 @ r
    if e <= 1e-12:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = d1 @ d2
    denominator = a * e - b * b
    s = min(max((b * f - c * e) / denominator, 0.0), 1.0) if denominator > 1e-12 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


class SelfAndFloor:
    """The capsules of ``robot`` and their self and floor pairs (see the module notes)."""

    def __init__(self, robot: RobotModel):
        self.robot = robot
        model = robot.pinocchio_model
        joints, ends, radii, links = [], [], [], []
        for geometry in robot.collision_model.geometryObjects:
            shape = geometry.geometry
            if type(shape).__name__ != "Cylinder" or geometry.parentJoint == 0:
                continue
            axis = geometry.placement.rotation[:, 2] * shape.halfLength
            center = geometry.placement.translation
            joints.append(int(geometry.parentJoint))
            ends.append((center - axis, center + axis))
            radii.append(float(shape.radius))
            links.append(model.frames[geometry.parentFrame].name)
        self.joints = np.array(joints, dtype=np.int64)
        self.ends = np.array(ends, dtype=float).reshape(-1, 2, 3)  # in the joint frames
        self.radii = np.array(radii)
        disabled = _disabled(robot)
        parents = list(model.parents)
        world = self._world(robot.q_default if robot.q_default is not None else np.zeros(robot.dof))
        pairs = []
        for i in range(len(joints)):
            for j in range(i + 1, len(joints)):
                ji, jj = joints[i], joints[j]
                if ji == jj or parents[ji] == jj or parents[jj] == ji:
                    continue
                if frozenset((links[i], links[j])) in disabled:
                    continue
                if self._distance(world, i, j)[0] < TOUCH_DISTANCE_M:
                    continue
                pairs.append((i, j))
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self.floor = np.flatnonzero(self.joints >= 2)

    def _world(self, q: np.ndarray) -> np.ndarray:
        """(C, 2, 3) capsule ends in the world at ``q`` (forward kinematics of the robot's
        own data)."""
        robot = self.robot
        pin.forwardKinematics(robot.pinocchio_model, robot._data, q)
        return self._placed()

    def _placed(self) -> np.ndarray:
        data = self.robot._data
        world = np.empty_like(self.ends)
        for c, joint in enumerate(self.joints.tolist()):
            placement = data.oMi[joint]
            world[c] = self.ends[c] @ placement.rotation.T + placement.translation
        return world

    def _distance(self, world: np.ndarray, i: int, j: int) -> tuple[float, np.ndarray, np.ndarray]:
        (a1, b1), (a2, b2) = world[i], world[j]
        s, t = segment_closest(a1, b1, a2, b2)
        c1 = a1 + s * (b1 - a1)
        c2 = a2 + t * (b2 - a2)
        return float(np.linalg.norm(c1 - c2)) - self.radii[i] - self.radii[j], c1, c2

    def rows(self, q: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """``(a (P, n), d (P,))`` for every self and floor pair within ``reach`` [m] at
        ``q`` (the robot's data then holds the joint Jacobians at ``q``)."""
        robot = self.robot
        n = robot.dof
        if not self.joints.size:
            return np.zeros((0, n)), np.zeros(0)
        pin.computeJointJacobians(robot.pinocchio_model, robot._data, q)
        world = self._placed()
        a_rows, distances = [], []
        for c in self.floor.tolist():
            low = world[c, int(np.argmin(world[c, :, 2]))]
            distance = float(low[2]) - self.radii[c]
            if distance < reach:
                a_rows.append(robot._point_jacobian(int(self.joints[c]), low)[2])
                distances.append(distance)
        for i, j in self.pairs.tolist():
            distance, c1, c2 = self._distance(world, i, j)
            if distance >= reach:
                continue
            gap = c1 - c2
            normal = gap / max(float(np.linalg.norm(gap)), 1e-12)  # from j to i
            j1 = robot._point_jacobian(int(self.joints[i]), c1)
            j2 = robot._point_jacobian(int(self.joints[j]), c2)
            a_rows.append(normal @ (j1 - j2))
            distances.append(distance)
        if not a_rows:
            return np.zeros((0, n)), np.zeros(0)
        return np.array(a_rows), np.array(distances)


def _disabled(robot: RobotModel) -> set[frozenset[str]]:
    """The link pairs the robot's SRDF disables (none without an SRDF)."""
    from rwoa.sim.clearance import find_srdf, srdf_disabled_pairs  # deferred: MuJoCo

    path = find_srdf(robot)
    return srdf_disabled_pairs(path) if path is not None else set()
