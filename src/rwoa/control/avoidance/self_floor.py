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
from rwoa.robot._kernel_layout import PRISMATIC
from rwoa.robot._kinematics import forward_kinematics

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


@jit
def _rows(
    world: np.ndarray, joints: np.ndarray, radii: np.ndarray, pairs: np.ndarray,
    floor: np.ndarray, jacobian: np.ndarray, support: np.ndarray, reach: float,
) -> tuple[np.ndarray, np.ndarray, float]:  # pragma: no cover - compiled  # fmt: skip
    """The rows ``(a, d)`` of :meth:`SelfAndFloor.rows` from the capsule ends in the world
    (C, 2, 3), the world Jacobian of the joint axes (6, n) (linear part at the world
    origin first) and which joints move each body (bodies, n); and the smallest
    distance of all pairs, near or not."""
    n = jacobian.shape[1]
    capacity = floor.shape[0] + pairs.shape[0]
    a = np.zeros((capacity, n))
    d = np.zeros(capacity)
    m = 0
    smallest = np.inf
    for f in range(floor.shape[0]):
        c = floor[f]
        end = 0 if world[c, 0, 2] <= world[c, 1, 2] else 1
        distance = world[c, end, 2] - radii[c]
        smallest = min(smallest, distance)
        if distance < reach:
            p = world[c, end]
            for k in range(n):
                if support[joints[c], k]:  # z of v_o + w x p
                    a[m, k] = jacobian[2, k] + jacobian[3, k] * p[1] - jacobian[4, k] * p[0]
            d[m] = distance
            m += 1
    for r in range(pairs.shape[0]):
        i, j = pairs[r, 0], pairs[r, 1]
        s, t = segment_closest(world[i, 0], world[i, 1], world[j, 0], world[j, 1])
        c1 = world[i, 0] + s * (world[i, 1] - world[i, 0])
        c2 = world[j, 0] + t * (world[j, 1] - world[j, 0])
        gap = c1 - c2
        length = np.sqrt(gap @ gap)
        distance = length - radii[i] - radii[j]
        smallest = min(smallest, distance)
        if distance >= reach:
            continue
        normal = gap / max(length, 1e-12)  # from j to i
        for k in range(n):
            value = 0.0
            for side in range(2):
                point = c1 if side == 0 else c2
                body = joints[i] if side == 0 else joints[j]
                if not support[body, k]:
                    continue
                w = jacobian[3:, k]
                velocity = jacobian[:3, k] + np.cross(w, point)
                value += (1.0 if side == 0 else -1.0) * (normal @ velocity)
            a[m, k] = value
        d[m] = distance
        m += 1
    return a[:m], d[:m], smallest


@jit
def _placed_compiled(
    q: np.ndarray, joints: np.ndarray, joint_info: np.ndarray, capsule_joint: np.ndarray,
    ends: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled  # fmt: skip
    """The capsule ends in the world (C, 2, 3) and the joints' spatial Jacobian (6, n)
    at the world origin (pinocchio's ``data.J`` layout: ``[o x a; a]`` per revolute
    joint, ``[a; 0]`` per prismatic one), from the robot's compiled kinematics tables."""
    world = forward_kinematics(q, joints, joint_info)
    placed = np.empty(ends.shape)
    for c in range(ends.shape[0]):
        frame = world[capsule_joint[c]]
        for e in range(2):
            for i in range(3):
                placed[c, e, i] = (
                    frame[3, i]
                    + frame[i, 0] * ends[c, e, 0]
                    + frame[i, 1] * ends[c, e, 1]
                    + frame[i, 2] * ends[c, e, 2]
                )
    n = q.shape[0]
    jacobian = np.zeros((6, n))
    for k in range(n):
        a, o = world[k + 1, 4], world[k + 1, 3]
        if joint_info[k + 1, PRISMATIC]:
            jacobian[0, k], jacobian[1, k], jacobian[2, k] = a[0], a[1], a[2]
        else:
            jacobian[0, k] = o[1] * a[2] - o[2] * a[1]
            jacobian[1, k] = o[2] * a[0] - o[0] * a[2]
            jacobian[2, k] = o[0] * a[1] - o[1] * a[0]
            jacobian[3, k], jacobian[4, k], jacobian[5, k] = a[0], a[1], a[2]
    return placed, jacobian


class SelfAndFloor:
    """The capsules of ``robot`` and their self and floor pairs (see the module notes)."""

    def __init__(self, robot: RobotModel):
        self.robot = robot
        model = robot.pinocchio_model
        joints, ends, radii, links = [], [], [], []
        for geometry in robot.collision_model.geometryObjects:
            shape = geometry.geometry
            if type(shape).__name__ != "Cylinder":
                continue  # the base's capsule (joint 0) too: the arm can fold onto it
            axis = geometry.placement.rotation[:, 2] * shape.halfLength
            center = geometry.placement.translation
            joints.append(int(geometry.parentJoint))
            ends.append((center - axis, center + axis))
            radii.append(float(shape.radius))
            links.append(model.frames[geometry.parentFrame].name)
        self.joints = np.array(joints, dtype=np.int64)
        self.ends = np.array(ends, dtype=float).reshape(-1, 2, 3)  # in the joint frames
        self.radii = np.array(radii)
        self._unique, self._which = np.unique(self.joints, return_inverse=True)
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
        self.floor = np.flatnonzero(self.joints >= 2).astype(np.int64)
        # support[j, k]: joint velocity k moves the body of joint j
        self._support = np.zeros((model.njoints, robot.dof), dtype=np.bool_)
        for joint in range(1, model.njoints):
            for k in model.supports[joint]:
                if 0 < k and model.idx_vs[k] < robot.dof:
                    self._support[joint, model.idx_vs[k]] = True

    def _world(self, q: np.ndarray) -> np.ndarray:
        """(C, 2, 3) capsule ends in the world at ``q`` (forward kinematics of the robot's
        own data)."""
        robot = self.robot
        pin.forwardKinematics(robot.pinocchio_model, robot._data, q)
        return self._placed()

    def _placed(self) -> np.ndarray:
        data = self.robot._data
        rotations = np.empty((self._unique.shape[0], 3, 3))
        translations = np.empty((self._unique.shape[0], 3))
        for u, joint in enumerate(self._unique.tolist()):
            placement = data.oMi[joint]
            rotations[u] = placement.rotation
            translations[u] = placement.translation
        # ends (C, 2, 3) in their joints' frames -> world
        rotation = rotations[self._which]
        return np.einsum("cij,cej->cei", rotation, self.ends) + translations[self._which][:, None]

    def _distance(self, world: np.ndarray, i: int, j: int) -> tuple[float, np.ndarray, np.ndarray]:
        (a1, b1), (a2, b2) = world[i], world[j]
        s, t = segment_closest(a1, b1, a2, b2)
        c1 = a1 + s * (b1 - a1)
        c2 = a2 + t * (b2 - a2)
        return float(np.linalg.norm(c1 - c2)) - self.radii[i] - self.radii[j], c1, c2

    def rows(self, q: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray, float]:
        """``(a (P, n), d (P,), smallest)`` for every self and floor pair within ``reach``
        [m] at ``q`` (the robot's data then holds the joint Jacobians at ``q``), and the
        smallest distance of any pair [m] (inf without pairs)."""
        robot = self.robot
        if not self.joints.size:
            return np.zeros((0, robot.dof)), np.zeros(0), np.inf
        compiled = robot._compiled
        if compiled is not None:  # the same frames from the compiled kinematics (~10x faster)
            joints, joint_info = compiled.tables[0], compiled.tables[1]
            placed, jacobian = _placed_compiled(q, joints, joint_info, self.joints, self.ends)
        else:
            data = robot._data
            pin.computeJointJacobians(robot.pinocchio_model, data, q)
            placed, jacobian = self._placed(), np.ascontiguousarray(data.J[:, : robot.dof])
        return _rows(
            placed, self.joints, self.radii, self.pairs, self.floor, jacobian, self._support,
            float(reach),
        )  # fmt: skip


def _disabled(robot: RobotModel) -> set[frozenset[str]]:
    """The link pairs the robot's SRDF disables (none without an SRDF)."""
    from rwoa.sim.clearance import find_srdf, srdf_disabled_pairs  # deferred: MuJoCo

    path = find_srdf(robot)
    return srdf_disabled_pairs(path) if path is not None else set()
