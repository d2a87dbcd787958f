"""Robot model on Pinocchio: reduced kinematics, EE frame, limits, Jacobians and the
per-control-step evaluation (paper Section IV: ``J`` of Eq 13, ``J_0`` and ``d_0`` of
Eq 16-20, ``d_e`` of Eq 25).

Frames: every vector is in the world frame (the URDF root is fixed at the world origin).
Jacobians map joint velocities [rad/s or m/s] to world-aligned velocities of a point:
the EE Jacobian (6, n) has linear rows first, then angular rows
(``pin.LOCAL_WORLD_ALIGNED`` at the EE point); a point Jacobian (3, n) is the linear
velocity Jacobian of a material point of a link.

Portions (which collision geometry counts as EE and which as body) are
:mod:`rwoa.robot.portions`'; collision shapes :mod:`rwoa.robot.shapes`'. Distances
come from two implementations that the tests hold together: the compiled one
(:mod:`rwoa.robot._compiled`, used by :meth:`RobotModel.evaluate`) and the brute-force
one (:mod:`rwoa.robot.distance`, coal on every pair: :meth:`RobotModel.evaluate_exact`,
:meth:`~RobotModel.pair_distances`, :meth:`~RobotModel.clearance`, and the evaluation of
models the compiled kernel does not handle).

A ``RobotModel`` holds one ``pin.Data``: use one model per thread.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from rwoa._layout import ROW_SIZE
from rwoa._validate import finite_array, positive_scalar
from rwoa.errors import InvalidInput
from rwoa.robot._evaluator import CompiledEvaluator
from rwoa.robot.distance import ExactDistances
from rwoa.robot.portions import portions
from rwoa.robot.results import (
    CriticalPoint,
    KinematicState,
    PairDistance,
    PortionClearance,
    Pose,
)
from rwoa.robot.shapes import BODY, EE, build_collision_shapes

if TYPE_CHECKING:
    from rwoa.obstacles import Obstacle

_EE_FRAME = "rwoa_ee"
_FLOAT64 = np.dtype(np.float64)
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.ReferenceFrame.WORLD


_LIMIT_FIELDS = {
    "q_lower": "lowerPositionLimit",
    "q_upper": "upperPositionLimit",
    "dq_max": "velocityLimit",
}


def _replace_limits(
    model: pin.Model, limits: Mapping[str, Sequence[float]] | None, dof: int
) -> None:
    """Set the reduced ``model``'s joint limits from ``limits`` (see ``from_urdf``)."""
    if limits is None:
        return
    for key, values in limits.items():
        if key not in _LIMIT_FIELDS:
            raise InvalidInput("limits", key, f"keys among {sorted(_LIMIT_FIELDS)}")
        array = finite_array(f"limits[{key!r}]", values, (dof,))
        setattr(model, _LIMIT_FIELDS[key], array)
    lower, upper = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    if np.any(lower >= upper) or np.any(np.array(model.velocityLimit) <= 0.0):
        raise InvalidInput("limits", dict(limits), "q_lower < q_upper and dq_max > 0 per joint")


class RobotModel:
    """A redundant arm: the controlled joints of a URDF, the others locked.

    Build with :meth:`from_urdf` or :func:`rwoa.robot.load_robot`. Attributes are read-only
    by convention:

    Attributes:
        name: Robot name.
        urdf_path: Absolute path of the URDF.
        package_dirs: Folders that resolve ``package://`` URIs.
        joint_names: Controlled joints, in the order of ``q``.
        dof: Number of controlled joints ``n``.
        q_lower, q_upper: Position limits (n,) [rad or m] from the URDF.
        dq_max: Velocity limits (n,) [rad/s or m/s] from the URDF.
        q_default: A configuration inside the limits (the named robot's reference pose,
            or the model's neutral configuration clipped into the limits) (n,).
        locked: Locked joints and their values (name -> float, or list for multi-DoF).
        ee_frame: Pinocchio frame the EE point is attached to.
        ee_offset: EE point in ``ee_frame`` [m] (3,).
        ee_links, body_links: Links of the EE and body portions that carry geometry.
        geometry_names: Every collision geometry of the reduced model (Pinocchio names).
        ee_geometries, body_geometries: Pinocchio names of each portion's geometries.
        collision_shapes: Names of the shapes the distance queries use (merged capsules
            join their Pinocchio names with ``+``; results name these).
        compiled: Whether :meth:`evaluate` runs compiled (1-DoF revolute or prismatic
            joints, coal primitive or convex shapes, n >= 3), else brute force.
        pinocchio_model: The reduced ``pin.Model`` (with the EE frame added).
        collision_model: The reduced collision ``pin.GeometryModel`` as loaded.
    """

    def __init__(
        self,
        *,
        name: str,
        urdf_path: str,
        package_dirs: tuple[str, ...],
        model: pin.Model,
        collision_model: pin.GeometryModel,
        joint_names: tuple[str, ...],
        locked: dict,
        ee_frame: str,
        ee_offset: np.ndarray,
        ee_links: tuple[str, ...],
        body_links: tuple[str, ...],
        q_default: np.ndarray,
        merge_capsules: bool,
        mesh_tolerance: float,
    ):
        self.name = name
        self.urdf_path = urdf_path
        self.package_dirs = package_dirs
        self.joint_names = joint_names
        self.dof = len(joint_names)
        self.locked = locked
        self.ee_frame = ee_frame
        self.ee_offset = ee_offset
        self.ee_links = ee_links
        self.body_links = body_links
        self.collision_model = collision_model
        self.pinocchio_model = model
        idx_q = [model.joints[model.getJointId(j)].idx_q for j in joint_names]
        idx_v = [model.joints[model.getJointId(j)].idx_v for j in joint_names]
        if idx_q != list(range(self.dof)) or idx_v != list(range(self.dof)):
            raise InvalidInput("joints", joint_names, "joints in kinematic-tree order")
        self.q_lower = np.array(model.lowerPositionLimit, dtype=float)
        self.q_upper = np.array(model.upperPositionLimit, dtype=float)
        self.dq_max = np.array(model.velocityLimit, dtype=float)
        self.q_default = q_default

        frame_of_ee = model.getFrameId(ee_frame)
        ee_parent = model.frames[frame_of_ee]
        placement = ee_parent.placement * pin.SE3(np.eye(3), ee_offset)
        self._ee_id = model.addFrame(
            pin.Frame(_EE_FRAME, ee_parent.parentJoint, frame_of_ee, placement, pin.OP_FRAME)
        )
        portion_of_link = {link: EE for link in ee_links}
        portion_of_link.update({link: BODY for link in body_links})
        shapes = build_collision_shapes(model, collision_model, portion_of_link, merge_capsules)
        self._distances = ExactDistances(shapes, mesh_tolerance)
        self._data = model.createData()
        # the compiled evaluation (None for joint or shape types it does not handle)
        self._compiled = (
            CompiledEvaluator.build(model, self._ee_id, shapes, mesh_tolerance)
            if self.dof >= 3
            else None
        )
        self.compiled = self._compiled is not None
        self._q_shape = (self.dof,)
        self._joint_of_link = {
            f.name: int(f.parentJoint) for f in model.frames if f.type == pin.FrameType.BODY
        }
        self._joint_of_shape = {s.name: s.joint for s in shapes}
        self._portion_of_shape = {s.name: s.portion for s in shapes}
        self.geometry_names = tuple(g.name for g in collision_model.geometryObjects)
        self.ee_geometries = tuple(n for s in shapes if s.portion == EE for n in s.geometry_names)
        self.body_geometries = tuple(
            n for s in shapes if s.portion == BODY for n in s.geometry_names
        )
        self.collision_shapes = tuple(s.name for s in shapes)

    # --- construction -------------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        package_dirs: Sequence[str | Path] | str | Path,
        ee_frame: str,
        joints: Sequence[str],
        locked: Mapping[str, float | Sequence[float]] | None = None,
        ee_offset: Sequence[float] | None = None,
        *,
        ee_links: Sequence[str] | None = None,
        body_links: Sequence[str] | None = None,
        q_default: Sequence[float] | None = None,
        name: str | None = None,
        merge_capsules: bool = True,
        mesh_tolerance: float = 1e-3,
        limits: Mapping[str, Sequence[float]] | None = None,
    ) -> RobotModel:
        """Load a URDF, keep ``joints`` (in this order) and lock all others.

        Args:
            urdf_path: URDF file.
            package_dirs: Folder(s) that resolve ``package://`` mesh URIs.
            ee_frame: Frame (link, joint or operational frame) that carries the EE point.
            joints: Controlled joints, each with one position coordinate (revolute or
                prismatic), listed from the root outwards.
            locked: Values of locked joints (name -> value); unspecified ones stay at the
                model's neutral configuration.
            ee_offset: EE point in ``ee_frame`` [m] (3,), default zero.
            ee_links, body_links: Override the EE and body portions by link names
                (see the module notes for the defaults).
            q_default: Default configuration of the controlled joints (n,); default: the
                neutral configuration clipped into the limits.
            name: Robot name (default: the URDF's).
            merge_capsules: Merge cylinder + end-sphere triples into capsules (same set).
            mesh_tolerance: Largest error [m] of the mesh used for ``p > 1`` obstacles.
            limits: Joint limits that replace the URDF's, for a robot whose datasheet
                differs from its URDF (e.g. the FR3 on the Panda's kinematics): any of
                ``q_lower``, ``q_upper`` [rad or m] and ``dq_max`` [rad/s or m/s], each
                (n,) in the order of ``joints``.
        """
        urdf_path = str(Path(urdf_path).resolve())
        if not Path(urdf_path).is_file():
            raise InvalidInput("urdf_path", urdf_path, "an existing URDF file")
        if isinstance(package_dirs, str | Path):
            package_dirs = [package_dirs]
        package_dirs = tuple(str(Path(p)) for p in package_dirs)
        full = pin.buildModelFromUrdf(urdf_path)
        collision = pin.buildGeomFromUrdf(
            full, urdf_path, pin.COLLISION, package_dirs=list(package_dirs)
        )

        joint_names_all = [n for n in full.names[1:]]
        joints = tuple(joints)
        for joint in joints:
            if joint not in joint_names_all:
                raise InvalidInput("joints", joint, f"joint names of the URDF: {joint_names_all}")
            model_joint = full.joints[full.getJointId(joint)]
            if model_joint.nq != 1 or model_joint.nv != 1:
                raise InvalidInput(
                    "joints", joint, "joints with one position coordinate (revolute, prismatic)"
                )
        if len(set(joints)) != len(joints) or not joints:
            raise InvalidInput("joints", joints, "a non-empty list of distinct joint names")

        q_reference = pin.neutral(full)
        locked_values: dict = {}
        for joint in joint_names_all:
            if joint in joints:
                continue
            model_joint = full.joints[full.getJointId(joint)]
            sl = slice(model_joint.idx_q, model_joint.idx_q + model_joint.nq)
            if locked is not None and joint in locked:
                value = finite_array(f"locked[{joint!r}]", locked[joint]).reshape(-1)
                if value.size != model_joint.nq:
                    raise InvalidInput(
                        f"locked[{joint!r}]", locked[joint], f"{model_joint.nq} value(s)"
                    )
                q_reference[sl] = value
            values = q_reference[sl]
            locked_values[joint] = float(values[0]) if values.size == 1 else values.tolist()
        for joint in locked or {}:
            if joint not in joint_names_all:
                raise InvalidInput("locked", joint, f"joint names of the URDF: {joint_names_all}")
            if joint in joints:
                raise InvalidInput("locked", joint, "joints that are not controlled")

        lock_ids = [full.getJointId(j) for j in joint_names_all if j not in joints]
        if lock_ids:
            model, (collision_model,) = pin.buildReducedModel(
                full, [collision], lock_ids, q_reference
            )
        else:
            model, collision_model = full, collision
        reduced_order = tuple(model.names[1:])
        if reduced_order != joints:
            raise InvalidInput(
                "joints", joints, f"the controlled joints in kinematic-tree order: {reduced_order}"
            )

        frame_names = [f.name for f in model.frames]
        if ee_frame not in frame_names:
            raise InvalidInput("ee_frame", ee_frame, f"frame names of the model: {frame_names}")
        offset = np.zeros(3) if ee_offset is None else finite_array("ee_offset", ee_offset, (3,))

        ee_links_t, body_links_t = portions(
            model, collision_model, urdf_path, ee_frame, ee_links, body_links
        )
        _replace_limits(model, limits, len(joints))
        lower = np.array(model.lowerPositionLimit)
        upper = np.array(model.upperPositionLimit)
        if q_default is None:
            q0 = np.clip(pin.neutral(model), lower, upper)
        else:
            q0 = finite_array("q_default", q_default, (len(joints),))
        return cls(
            name=name or full.name,
            urdf_path=urdf_path,
            package_dirs=package_dirs,
            model=model,
            collision_model=collision_model,
            joint_names=joints,
            locked=locked_values,
            ee_frame=ee_frame,
            ee_offset=offset,
            ee_links=ee_links_t,
            body_links=body_links_t,
            q_default=q0,
            merge_capsules=merge_capsules,
            mesh_tolerance=positive_scalar("mesh_tolerance", mesh_tolerance),
        )

    # --- input checks -------------------------------------------------------------------
    def check_q(self, q: npt.ArrayLike) -> np.ndarray:
        """``q`` as a float array (n,), or :class:`InvalidInput` (fast for a valid array)."""
        if (
            type(q) is np.ndarray
            and q.shape == (self.dof,)
            and q.dtype == np.float64
            and math.isfinite(q.dot(q))
        ):
            return q
        checked = finite_array("q", q)
        if checked.shape != (self.dof,):
            raise InvalidInput(
                "q", q, f"{self.dof} joint positions for joints {list(self.joint_names)}"
            )
        return checked

    def _joint_of(self, link: str) -> int:
        joint = self._joint_of_link.get(link)
        if joint is None:
            raise InvalidInput(
                "link", link, f"link names of the model: {list(self._joint_of_link)}"
            )
        return joint

    # --- kinematics ---------------------------------------------------------------------
    def frame_pose(self, q: npt.ArrayLike, frame: str) -> Pose:
        """World pose of any Pinocchio frame at ``q``."""
        q = self.check_q(q)
        model = self.pinocchio_model
        if not model.existFrame(frame):
            raise InvalidInput("frame", frame, f"frame names: {[f.name for f in model.frames]}")
        pin.forwardKinematics(model, self._data, q)
        placement = pin.updateFramePlacement(model, self._data, model.getFrameId(frame))
        return Pose(placement.rotation.copy(), placement.translation.copy())

    def ee_pose(self, q: npt.ArrayLike) -> Pose:
        """World pose of the EE frame moved to the EE point (rotation of ``ee_frame``)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        placement = pin.updateFramePlacement(self.pinocchio_model, self._data, self._ee_id)
        return Pose(placement.rotation.copy(), placement.translation.copy())

    def ee_position(self, q: npt.ArrayLike) -> np.ndarray:
        """World position [m] of the EE point (3,)."""
        return self.ee_pose(q).position

    def ee_jacobian(self, q: npt.ArrayLike) -> np.ndarray:
        """EE Jacobian (6, n): linear rows first, world-aligned axes at the EE point."""
        q = self.check_q(q)
        pin.computeJointJacobians(self.pinocchio_model, self._data, q)
        return pin.getFrameJacobian(self.pinocchio_model, self._data, self._ee_id, _LWA)

    def point_jacobian(self, q: npt.ArrayLike, link: str, point: npt.ArrayLike) -> np.ndarray:
        """Linear velocity Jacobian (3, n) of the material point of ``link`` that is at
        world position ``point`` [m] (3,) at configuration ``q`` (J_0 of Eq 16)."""
        q = self.check_q(q)
        joint = self._joint_of(link)
        point = finite_array("point", point, (3,))
        pin.computeJointJacobians(self.pinocchio_model, self._data, q)
        return self._point_jacobian(joint, point)

    def _point_jacobian(self, joint: int, point: np.ndarray) -> np.ndarray:
        # World-frame twist columns give the velocity of the point at the world origin:
        # v_p = v_o + w x p = v_o - [p]x w.
        jacobian = pin.getJointJacobian(self.pinocchio_model, self._data, joint, _WORLD)
        return jacobian[:3] - pin.skew(point) @ jacobian[3:]

    # --- distances ----------------------------------------------------------------------
    def _with_jacobian(self, pair: PairDistance) -> CriticalPoint:
        joint = self._joint_of_shape[pair.geometry]
        return CriticalPoint(*pair, self._point_jacobian(joint, pair.point_on_robot))

    def evaluate(
        self,
        q: npt.ArrayLike,
        obstacles: Sequence[Obstacle],
        influence_distance: float,
        pairs: bool = False,
        *,
        rows: np.ndarray | None = None,
    ) -> KinematicState:
        """The per-control-step evaluation: FK, EE pose and Jacobian, and the closest
        points of the body and EE portions to the obstacles, with their Jacobians.

        Args:
            q: Joint positions (n,).
            obstacles: ``rwoa.Obstacle`` snapshots (true shapes; margins are not used).
            influence_distance: ``d_i`` [m] (Eq 24): critical points farther than this are
                reported as None, and pairs farther than this are never queried exactly.
            pairs: Also return every (shape, obstacle) pair within ``influence_distance``,
                each with its point Jacobian (for controllers that use several points).
            rows: The obstacles' rows as ``rwoa.modulation`` packs them (``(N, 29)``, in
                the order of ``obstacles``), when the caller has them already: they are
                then not packed again. Their size (one row of ``ROW_SIZE`` per obstacle) is
                checked (InvalidInput ``rows``: a row too few left an obstacle out, a
                narrower row was read past its end); their values are trusted.
        """
        try:
            distance_ok = influence_distance >= 0.0
        except TypeError:  # a string, None, a complex number
            distance_ok = False
        if not distance_ok:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        # one size comparison: 0.12 us alone on the loaded project machine (a full shape and
        # dtype check: 0.45 us); the controller step with it, benchmarks/ab_latency.py in
        # both orders (the second tree runs 7-9 % slower in an A/A), N = 1: +1 % and +2.5 %
        if rows is not None and getattr(rows, "size", -1) != len(obstacles) * ROW_SIZE:
            raise InvalidInput(
                "rows",
                getattr(rows, "shape", rows),
                f"float64 rows ({len(obstacles)}, {ROW_SIZE}), one per obstacle, or None",
            )
        compiled = self._compiled
        if (
            compiled is not None
            and type(q) is np.ndarray
            and q.dtype is _FLOAT64
            and q.shape == self._q_shape
        ):  # the compiled path checks that q is finite (None if not)
            state = compiled.evaluate(q, obstacles, float(influence_distance), pairs, rows)
            if state is not None:
                return state
        return self.evaluate_exact(q, obstacles, influence_distance, pairs)

    def evaluate_exact(
        self,
        q: npt.ArrayLike,
        obstacles: Sequence[Obstacle],
        influence_distance: float,
        pairs: bool = False,
    ) -> KinematicState:
        """:meth:`evaluate` with Pinocchio and coal only, by brute force (every pair one
        coal query, minima over all of them; ties go to the lower obstacle index, then
        the lower shape index): the reference the compiled path is tested against, and
        its fallback."""
        q = self.check_q(q)
        if not influence_distance >= 0.0:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        model, data = self.pinocchio_model, self._data
        pin.computeJointJacobians(model, data, q)
        placement = pin.updateFramePlacement(model, data, self._ee_id)
        ee_rotation = placement.rotation.copy()
        ee_position = placement.translation.copy()
        ee_jacobian = pin.getFrameJacobian(model, data, self._ee_id, _LWA)
        found = self._distances.pairs(data, obstacles, influence_distance)
        near = tuple(self._with_jacobian(pair) for pair in found) if pairs else None
        closest: dict[str, int | None] = {BODY: None, EE: None}  # index into found
        for i, pair in enumerate(found):
            portion = self._portion_of_shape[pair.geometry]
            best = closest[portion]
            if best is None or pair.distance < found[best].distance:
                closest[portion] = i
        points: list[CriticalPoint | None] = []
        for index in (closest[BODY], closest[EE]):
            if index is None:
                points.append(None)
            elif near is not None:
                points.append(near[index])
            else:
                points.append(self._with_jacobian(found[index]))
        return KinematicState(ee_position, ee_rotation, ee_jacobian, points[0], points[1], near)

    def pair_distances(
        self,
        q: npt.ArrayLike,
        obstacles: Sequence[Obstacle],
        influence_distance: float = math.inf,
        broad_phase: bool = True,
    ) -> list[PairDistance]:
        """Every (collision shape, obstacle) pair within ``influence_distance`` [m],
        ordered by obstacle, then shape.

        Every pair is queried exactly; ``broad_phase`` is kept for callers of the former
        culled query and changes nothing.
        """
        q = self.check_q(q)
        if not influence_distance >= 0.0:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        return self._distances.pairs(self._data, obstacles, influence_distance)

    def portion_of(self, geometry: str) -> str:
        """``"ee"`` or ``"body"`` for a collision shape name (as in results)."""
        portion = self._portion_of_shape.get(geometry)
        if portion is None:
            raise InvalidInput("geometry", geometry, f"collision shapes: {self.collision_shapes}")
        return portion

    def clearance(self, q: npt.ArrayLike, obstacles: Sequence[Obstacle]) -> PortionClearance:
        """Minimum signed distances of the EE and body portions to the obstacles (exact,
        every pair; negative when penetrating, inf without obstacles)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        minima = self._distances.minima(self._data, obstacles)
        ee, body = minima[EE], minima[BODY]
        return PortionClearance(
            float(ee.min(initial=math.inf)), float(body.min(initial=math.inf)), ee, body
        )

    def closest_pairs(
        self,
        q: npt.ArrayLike,
        obstacles: Sequence[Obstacle],
        k: int,
        influence_distance: float = math.inf,
        portion: str | None = None,
    ) -> list[CriticalPoint]:
        """The ``k`` closest (link, obstacle) pairs, each with its point Jacobian.

        One entry per link and obstacle (the closest shape of the link), sorted by
        distance; ``portion`` (``"ee"`` or ``"body"``) restricts the links.
        """
        if int(k) != k or k < 1:
            raise InvalidInput("k", k, "an integer >= 1")
        if portion not in (None, EE, BODY):
            raise InvalidInput("portion", portion, "None, 'ee' or 'body'")
        best: dict[tuple[str, int], PairDistance] = {}
        for pair in self.pair_distances(q, obstacles, influence_distance):
            if portion is not None and self.portion_of(pair.geometry) != portion:
                continue
            key = (pair.link, pair.obstacle_index)
            if key not in best or pair.distance < best[key].distance:
                best[key] = pair
        chosen = sorted(best.values(), key=lambda p: p.distance)[: int(k)]
        # pair_distances left the kinematics of q in the data; add the Jacobians.
        pin.computeJointJacobians(self.pinocchio_model, self._data, self.check_q(q))
        return [self._with_jacobian(p) for p in chosen]

    def mesh_error(self, obstacle: Obstacle) -> float:
        """Error bound [m] of the shape used for ``obstacle`` (0 for an ellipsoid)."""
        return self._distances.mesh_error(obstacle)

    def metadata(self) -> dict:
        """JSON-ready description that rebuilds this model and its distances with
        Pinocchio and coal alone (the ``meta`` of a trajectory log)."""
        return {
            "robot": self.name,
            "urdf_path": self.urdf_path,
            "package_dirs": list(self.package_dirs),
            "ee_frame": self.ee_frame,
            "ee_offset": self.ee_offset.tolist(),
            "joint_names": list(self.joint_names),
            "locked": dict(self.locked),
            "ee_geometries": list(self.ee_geometries),
            "body_geometries": list(self.body_geometries),
        }

    def __repr__(self) -> str:
        return (
            f"RobotModel(name={self.name!r}, dof={self.dof}, ee_frame={self.ee_frame!r}, "
            f"ee_offset={self.ee_offset.tolist()})"
        )


__all__ = ["CriticalPoint", "KinematicState", "PortionClearance", "Pose", "RobotModel"]
