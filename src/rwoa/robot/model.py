"""Robot model on Pinocchio: reduced kinematics, EE frame, limits, Jacobians and the
per-control-step evaluation (paper Section IV: ``J`` of Eq 13, ``J_0`` and ``d_0`` of
Eq 16-20, ``d_e`` of Eq 25).

Frames: every vector is in the world frame (the URDF root is fixed at the world origin).
Jacobians map joint velocities [rad/s or m/s] to world-aligned velocities of a point:
the EE Jacobian (6, n) has linear rows first, then angular rows
(``pin.LOCAL_WORLD_ALIGNED`` at the EE point); a point Jacobian (3, n) is the linear
velocity Jacobian of a material point of a link.

Portions (which collision geometry counts as EE and which as body):

* **EE portion**: the link that carries the EE frame and every link below it in the
  URDF tree (hand, fingers). If that link has no collision geometry, the nearest
  ancestor link that has some takes its place (e.g. a TCP link without geometry).
* **body portion**: every other link that moves with at least one controlled joint.
  Links rigidly attached to the fixed base (the Panda's ``panda_link0``, a humanoid's
  legs when only the arm moves) are in neither portion: no joint motion can move them
  away from an obstacle.

Both can be overridden by link names. A ``RobotModel`` holds one ``pin.Data``: use one
model per thread.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from rwoa._validate import finite_array, positive_scalar
from rwoa.errors import InvalidInput
from rwoa.robot import _compiled
from rwoa.robot._fast import FastEvaluator
from rwoa.robot.distance import BODY, EE, DistanceEngine, PairDistance, build_collision_shapes

_EE_FRAME = "rwoa_ee"
_FLOAT64 = np.dtype(np.float64)
_new_tuple = tuple.__new__  # builds a NamedTuple without its Python-level __new__
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_WORLD = pin.ReferenceFrame.WORLD


class Pose(NamedTuple):
    """A rigid pose in the world frame."""

    rotation: np.ndarray  # (3, 3) world <- frame
    position: np.ndarray  # (3,) [m]


class CriticalPoint(NamedTuple):
    """Closest point of a robot portion to an obstacle (paper C_0, Eq 16-20; d_e, Eq 25)."""

    distance: float  # signed [m], < 0 when penetrating (|d_0| of Eq 20-24)
    point_on_robot: np.ndarray  # (3,) world [m], C_0
    point_on_obstacle: np.ndarray  # (3,) world [m]
    normal: np.ndarray  # (3,) unit, obstacle -> robot (n_0 of Eq 20)
    link: str  # URDF link of the robot point
    geometry: str  # collision shape name (Pinocchio name; merged ones joined by "+")
    obstacle_index: int  # index into the obstacle list
    jacobian: np.ndarray  # (3, n) linear velocity Jacobian of the robot point (J_0, Eq 16)


class KinematicState(NamedTuple):
    """Everything the controller needs at one configuration (one call per control step)."""

    ee_position: np.ndarray  # (3,) [m], EE point
    ee_rotation: np.ndarray  # (3, 3) world <- EE frame
    ee_jacobian: np.ndarray  # (6, n), linear rows first, world-aligned at the EE point (J)
    body: CriticalPoint | None  # C_0 within the influence distance, else None
    ee: CriticalPoint | None  # EE portion's closest point within it (d_e), else None
    pairs: tuple[CriticalPoint, ...] | None  # every near pair, when asked for, else None


class Clearance(NamedTuple):
    """Minimum signed distances [m] (inf without obstacles)."""

    ee: float  # over the EE portion and all obstacles
    body: float  # over the body portion and all obstacles
    ee_per_obstacle: np.ndarray  # (N,) EE portion to each obstacle
    body_per_obstacle: np.ndarray  # (N,) body portion to each obstacle

    @property
    def minimum(self) -> float:
        """Minimum over both portions [m]."""
        return min(self.ee, self.body)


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
        pinocchio_model: The reduced ``pin.Model`` (with the EE and bound frames added).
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
        self._distances = DistanceEngine(model, shapes, mesh_tolerance)
        self._data = model.createData()
        # the compiled evaluation (None for joint or shape types it does not handle)
        self._fast = (
            FastEvaluator.build(model, self._ee_id, self._distances) if self.dof >= 3 else None
        )
        self.compiled = self._fast is not None
        self._q_shape = (self.dof,)
        C = _compiled
        self._record_slices = tuple(
            (
                (record + C.SCALARS, C.SHAPE),
                (record + C.ROBOT_POINT, slice(0, 3)),
                (record + C.OBSTACLE_POINT, slice(0, 3)),
                (record + C.NORMAL, slice(0, 3)),
                (record + C.SCALARS, C.DISTANCE),
                (record + C.SCALARS, C.OBSTACLE),
                slice(C.OUT_POINT_JACOBIAN + 3 * portion, C.OUT_POINT_JACOBIAN + 3 * portion + 3),
            )
            for portion, record in enumerate((C.OUT_RECORDS, C.OUT_RECORDS + C.RECORD_ROWS))
        )
        self._joint_of_link = {
            f.name: int(f.parentJoint) for f in model.frames if f.type == pin.FrameType.BODY
        }
        self._joint_of_shape = {s.name: s.joint for s in shapes}
        self.geometry_names = tuple(g.name for g in collision_model.geometryObjects)
        self.ee_geometries = tuple(n for s in shapes if s.portion == EE for n in s.geometry_names)
        self.body_geometries = tuple(
            n for s in shapes if s.portion == BODY for n in s.geometry_names
        )
        self.collision_shapes = tuple(s.name for s in shapes)
        self._shape_names = tuple((s.link, s.name) for s in shapes)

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

        links_with_geometry = {
            model.frames[g.parentFrame].name for g in collision_model.geometryObjects
        }
        link_names = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        parent_of, child_of_joint = _urdf_tree(urdf_path)
        ee_link = _ee_link(model, ee_frame, links_with_geometry, parent_of, child_of_joint)
        default_ee = [
            link
            for link in link_names
            if link in links_with_geometry and _is_below(link, ee_link, parent_of)
        ]
        moving = [
            link
            for link in link_names
            if link in links_with_geometry
            and model.frames[model.getFrameId(link, pin.FrameType.BODY)].parentJoint > 0
        ]
        ee_links_t = _check_links("ee_links", ee_links, link_names, default_ee)
        body_links_t = _check_links(
            "body_links", body_links, link_names, [k for k in moving if k not in ee_links_t]
        )
        overlap = set(ee_links_t) & set(body_links_t)
        if overlap:
            raise InvalidInput("body_links", sorted(overlap), "links not in the EE portion")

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
    def check_q(self, q) -> np.ndarray:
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
    def frame_pose(self, q, frame: str) -> Pose:
        """World pose of any Pinocchio frame at ``q``."""
        q = self.check_q(q)
        model = self.pinocchio_model
        if not model.existFrame(frame):
            raise InvalidInput("frame", frame, f"frame names: {[f.name for f in model.frames]}")
        pin.forwardKinematics(model, self._data, q)
        placement = pin.updateFramePlacement(model, self._data, model.getFrameId(frame))
        return Pose(placement.rotation.copy(), placement.translation.copy())

    def ee_pose(self, q) -> Pose:
        """World pose of the EE frame moved to the EE point (rotation of ``ee_frame``)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        placement = pin.updateFramePlacement(self.pinocchio_model, self._data, self._ee_id)
        return Pose(placement.rotation.copy(), placement.translation.copy())

    def ee_position(self, q) -> np.ndarray:
        """World position [m] of the EE point (3,)."""
        return self.ee_pose(q).position

    def ee_jacobian(self, q) -> np.ndarray:
        """EE Jacobian (6, n): linear rows first, world-aligned axes at the EE point."""
        q = self.check_q(q)
        pin.computeJointJacobians(self.pinocchio_model, self._data, q)
        return pin.getFrameJacobian(self.pinocchio_model, self._data, self._ee_id, _LWA)

    def point_jacobian(self, q, link: str, point) -> np.ndarray:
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
        q,
        obstacles: Sequence,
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
                then not packed again. Trusted, not checked.
        """
        if not influence_distance >= 0.0:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        fast = self._fast
        if (
            fast is not None
            and type(q) is np.ndarray
            and q.dtype is _FLOAT64
            and q.shape == self._q_shape
        ):  # the compiled path checks that q is finite
            if not pairs:
                out = fast(q, obstacles, float(influence_distance), rows)
                if out.item(_compiled.OUT_STATUS, 0) == _compiled.FOUND:
                    return self._state(out)
            else:
                out, near = fast.pairs(q, obstacles, float(influence_distance), rows)
                if out.item(_compiled.OUT_STATUS, 0) == _compiled.FOUND:
                    return self._state(out)._replace(pairs=self._pairs(near))
        return self.evaluate_exact(q, obstacles, influence_distance, pairs)

    def _pairs(self, near: np.ndarray) -> tuple[CriticalPoint, ...]:
        """CriticalPoints of the compiled kernel's pair rows (views into them)."""
        C, n = _compiled, self.dof
        found = []
        for row in near:
            link, name = self._shape_names[int(row[3 * C.SCALARS + C.SHAPE])]
            found.append(
                _new_tuple(
                    CriticalPoint,
                    (
                        float(row[3 * C.SCALARS + C.DISTANCE]),
                        row[3 * C.ROBOT_POINT : 3 * C.ROBOT_POINT + 3],
                        row[3 * C.OBSTACLE_POINT : 3 * C.OBSTACLE_POINT + 3],
                        row[3 * C.NORMAL : 3 * C.NORMAL + 3],
                        link,
                        name,
                        int(row[3 * C.SCALARS + C.OBSTACLE]),
                        row[C.PAIR_COLUMNS :].reshape(3, n),
                    ),
                )
            )
        return tuple(found)

    def _state(self, out: np.ndarray) -> KinematicState:
        """KinematicState from the compiled kernel's output (views into it)."""
        found: list[CriticalPoint | None] = [None, None]
        for portion, (shape, robot, obstacle, normal, distance, index, jacobian) in enumerate(
            self._record_slices
        ):
            shape_index = int(out.item(shape))
            if shape_index >= 0:
                link, name = self._shape_names[shape_index]
                found[portion] = _new_tuple(
                    CriticalPoint,
                    (
                        out.item(distance),
                        out[robot],
                        out[obstacle],
                        out[normal],
                        link,
                        name,
                        int(out.item(index)),
                        out[jacobian],
                    ),
                )
        return _new_tuple(
            KinematicState,
            (
                out[_compiled.OUT_EE_POSITION, :3],
                # a C-contiguous copy, as every other array here (compiled consumers
                # then see one memory layout)
                out[_compiled.OUT_EE_ROTATION : _compiled.OUT_EE_ROTATION + 3, :3].copy(),
                out[:6],
                found[0],
                found[1],
                None,
            ),
        )

    def evaluate_exact(
        self, q, obstacles: Sequence, influence_distance: float, pairs: bool = False
    ) -> KinematicState:
        """:meth:`evaluate` with Pinocchio and coal only (no compiled kernel): the
        reference the compiled path is tested against, and its fallback."""
        q = self.check_q(q)
        if not influence_distance >= 0.0:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        model, data = self.pinocchio_model, self._data
        pin.computeJointJacobians(model, data, q)
        placement = pin.updateFramePlacement(model, data, self._ee_id)
        ee_rotation = placement.rotation.copy()
        ee_position = placement.translation.copy()
        ee_jacobian = pin.getFrameJacobian(model, data, self._ee_id, _LWA)
        body = ee = near = None
        if obstacles:
            engine = self._distances
            engine.update_placements(data)
            if pairs:  # every near pair; the critical points are their minima
                near = tuple(
                    self._with_jacobian(p)
                    for p in engine.pairs(data, obstacles, influence_distance)
                )
                for point in near:
                    if self.portion_of(point.geometry) == EE:
                        ee = point if ee is None or point.distance < ee.distance else ee
                    elif body is None or point.distance < body.distance:
                        body = point
            else:
                closest_body, closest_ee = engine.closest(data, obstacles, influence_distance)
                if closest_body is not None:
                    body = self._with_jacobian(closest_body)
                if closest_ee is not None:
                    ee = self._with_jacobian(closest_ee)
        elif pairs:
            near = ()
        return KinematicState(ee_position, ee_rotation, ee_jacobian, body, ee, near)

    def pair_distances(
        self,
        q,
        obstacles: Sequence,
        influence_distance: float = math.inf,
        broad_phase: bool = True,
    ) -> list[PairDistance]:
        """Every (collision shape, obstacle) pair within ``influence_distance`` [m].

        ``broad_phase=False`` queries every pair exactly (same result, slower).
        """
        q = self.check_q(q)
        if not influence_distance >= 0.0:
            raise InvalidInput("influence_distance", influence_distance, "a distance >= 0 [m]")
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        self._distances.update_placements(self._data)
        return self._distances.pairs(self._data, obstacles, influence_distance, broad_phase)

    def portion_of(self, geometry: str) -> str:
        """``"ee"`` or ``"body"`` for a collision shape name (as in results)."""
        index = self._distances.shape_index.get(geometry)
        if index is None:
            raise InvalidInput("geometry", geometry, f"collision shapes: {self.collision_shapes}")
        return self._distances.shapes[index].portion

    def clearance(self, q, obstacles: Sequence) -> Clearance:
        """Minimum signed distances of the EE and body portions to the obstacles (exact,
        every pair; negative when penetrating, inf without obstacles)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.pinocchio_model, self._data, q)
        self._distances.update_placements(self._data)
        minima = self._distances.minima(self._data, obstacles)
        ee, body = minima[EE], minima[BODY]
        return Clearance(
            float(ee.min(initial=math.inf)), float(body.min(initial=math.inf)), ee, body
        )

    def closest_pairs(
        self,
        q,
        obstacles: Sequence,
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

    def mesh_error(self, obstacle) -> float:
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


# --- link tree helpers -------------------------------------------------------------------
# The link tree is read from the URDF itself: Pinocchio's reduced models can carry frames
# whose parent index points at themselves (locked joints' frames), so frame parents are
# not followed for anything but the user's operational frames.
def _urdf_tree(urdf_path: str) -> tuple[dict[str, str], dict[str, str]]:
    """``(parent link of each child link, child link of each joint)`` from the URDF."""
    root = ElementTree.parse(urdf_path).getroot()
    parent_of: dict[str, str] = {}
    child_of_joint: dict[str, str] = {}
    for joint in root.iter("joint"):
        parent = joint.find("parent")
        child = joint.find("child")
        if parent is None or child is None:
            continue
        parent_link, child_link = parent.get("link"), child.get("link")
        if parent_link is None or child_link is None:
            continue
        parent_of[child_link] = parent_link
        child_of_joint[joint.get("name", "")] = child_link
    return parent_of, child_of_joint


def _ee_link(
    model: pin.Model,
    ee_frame: str,
    links_with_geometry: set[str],
    parent_of: dict[str, str],
    child_of_joint: dict[str, str],
) -> str | None:
    """The link that carries the EE frame, moved up to the first one with geometry."""
    link: str | None
    if ee_frame in parent_of or ee_frame in parent_of.values():
        link = ee_frame
    elif ee_frame in child_of_joint:
        link = child_of_joint[ee_frame]
    else:  # an operational frame: follow frame parents (guarded against cycles)
        frame_id = model.getFrameId(ee_frame)
        seen: set[int] = set()
        while model.frames[frame_id].type != pin.FrameType.BODY and frame_id not in seen:
            seen.add(frame_id)
            frame_id = int(model.frames[frame_id].parentFrame)
        link = model.frames[frame_id].name
    while link is not None and link not in links_with_geometry:
        link = parent_of.get(link)
    return link


def _is_below(link: str, ancestor: str | None, parent_of: dict[str, str]) -> bool:
    current: str | None = link
    while current is not None:
        if current == ancestor:
            return True
        current = parent_of.get(current)
    return False


def _check_links(field: str, links, valid: list[str], default: list[str]) -> tuple[str, ...]:
    if links is None:
        return tuple(default)
    if isinstance(links, str):
        links = [links]
    for link in links:
        if link not in valid:
            raise InvalidInput(field, link, f"link names of the model: {valid}")
    return tuple(links)


__all__ = ["Clearance", "CriticalPoint", "KinematicState", "Pose", "RobotModel"]
