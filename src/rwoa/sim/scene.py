"""Build the MuJoCo model of a robot and its obstacles from the robot's own URDF.

The robot comes from :func:`rwoa.sim.urdf.prepare_urdf` (visuals dropped, uncontrolled
joints locked), loaded with ``mujoco.MjSpec.from_string`` and edited in the spec:

- **Geom names = Pinocchio geometry names.** MuJoCo creates a link's geoms in the order of
  its ``<collision>`` elements; the k-th geom of body ``L`` is renamed ``f"{L}_{k}"``,
  which is how Pinocchio names the k-th collision element of link ``L``. The count is
  checked link by link.
- **Which geoms are measured.** The robot's own split when it has one:
  ``robot.ee_geometries`` and ``robot.body_geometries`` (Pinocchio names). Otherwise the
  geoms named in ``robot.geometry_names`` (all, without it): *EE* if the link (or the
  name) is in ``robot.ee_links``, *body* if in ``robot.body_links``, not measured if in
  neither; without ``ee_links`` the EE is the subtree of the EE frame's link, without
  ``body_links`` every other geom is body. Geoms not measured stay in the model.
- **Actuation.** One MuJoCo ``velocity`` actuator per controlled joint (the command is
  the joint velocity; control range ``+-dq_max``; force limited by the URDF's effort
  limit); every robot body has ``gravcomp=1``; the controlled joints get
  ``SimOptions.armature`` and, unless ``SimOptions.joint_friction``, no URDF damping or
  friction (taken as compensated by the robot's joint controllers, like gravity).
- **No contacts at all.** Robot and obstacle geoms get ``contype = conaffinity = 0`` and
  the contact flag is disabled: obstacles cannot push the robot and the robot does not
  collide with itself, so runs of different methods stay comparable. A collision is
  *measured* (clearance < 0), never simulated as an impact. Joint limits stay active.
- **Obstacles** are mocap bodies ``obstacle_{i}`` with their true shapes: an ellipsoid
  geom when all powers are 1, otherwise a convex mesh from
  ``rwoa.geometry.superquadric_mesh`` (MuJoCo uses its convex hull, the mesh itself).
- **EE site** ``ee_site`` on the EE frame's body with the robot's EE offset.
- **Distance accuracy.** ``ccd_iterations = 500`` and ``ccd_tolerance = 1e-8``: with
  MuJoCo's defaults (35, 1e-6) the penetration depth of ``mj_geomDistance`` for a sphere
  deep inside an ellipsoid was off by up to 0.7 mm (EPA stops at 35 iterations); with
  these it matches the analytic value to 1e-8 m (separations are exact either way).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from rwoa.errors import InvalidInput
from rwoa.obstacles import Obstacle
from rwoa.rotations import matrix_to_quat_wxyz
from rwoa.sim.base import SimOptions
from rwoa.sim.urdf import PreparedUrdf, prepare_urdf

if TYPE_CHECKING:
    from rwoa.robot.model import RobotModel

CCD_ITERATIONS = 500
CCD_TOLERANCE = 1e-8
EE_SITE = "ee_site"


@dataclass(frozen=True)
class Scene:
    """A compiled MuJoCo model and the indices the simulators need.

    Attributes:
        model: The compiled model (one per simulator: reset edits actuator gains).
        joint_names: Controlled joints, in the robot's order (n).
        qpos_address: (n,) index of each joint in ``qpos``.
        dof_address: (n,) index of each joint in ``qvel``.
        actuator_ids: (n,) the velocity actuator of each joint.
        geom_ids: (G,) the measured robot geoms.
        geometry_names: (G,) their Pinocchio names.
        is_ee: (G,) True for EE geoms, False for body geoms.
        obstacle_mocap_ids: (N,) mocap index of each obstacle.
        obstacle_geom_ids: (N,) geom of each obstacle.
        ee_site_id: The EE site.
        locked: Locked joints and their values (as the robot gave them).
        link_geometries: Pinocchio geometry names per link (all links, measured or not).
        robot_geom_ids: (R,) every robot geom, measured or not (the base too), in URDF
            order: what the floor and self-collision checks choose from.
        robot_geometry_names: (R,) their Pinocchio names.
    """

    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_address: np.ndarray
    dof_address: np.ndarray
    actuator_ids: np.ndarray
    geom_ids: np.ndarray
    geometry_names: tuple[str, ...]
    is_ee: np.ndarray
    obstacle_mocap_ids: np.ndarray
    obstacle_geom_ids: np.ndarray
    ee_site_id: int
    locked: dict[str, float | list[float]]
    link_geometries: dict[str, tuple[str, ...]]
    robot_geom_ids: np.ndarray
    robot_geometry_names: tuple[str, ...]

    @property
    def ee_geometry_names(self) -> tuple[str, ...]:
        return tuple(n for n, ee in zip(self.geometry_names, self.is_ee, strict=True) if ee)

    @property
    def body_geometry_names(self) -> tuple[str, ...]:
        return tuple(n for n, ee in zip(self.geometry_names, self.is_ee, strict=True) if not ee)


def ee_offset_transform(offset: object) -> np.ndarray:
    """The robot's EE offset as a 4x4 transform in the EE frame.

    Accepts ``None`` (identity), a translation (3,) [m], a 4x4 matrix, or an object with
    ``rotation`` (3, 3) and ``translation`` or ``position`` (3,) attributes.
    """
    transform = np.eye(4)
    if offset is None:
        return transform
    if hasattr(offset, "rotation"):
        position = getattr(offset, "translation", None)
        if position is None and hasattr(offset, "position"):
            position = offset.position
        if position is None:
            raise InvalidInput("robot.ee_offset", offset, "a pose with a translation or position")
        transform[:3, :3] = np.asarray(offset.rotation, dtype=float)
        transform[:3, 3] = np.asarray(position, dtype=float)
        return transform
    array = np.asarray(offset, dtype=float)
    if array.shape == (3,):
        transform[:3, 3] = array
        return transform
    if array.shape == (4, 4):
        return array
    raise InvalidInput("robot.ee_offset", offset, "None, a (3,) offset, a 4x4 or a pose")


def _ee_body(prepared: PreparedUrdf, ee_frame: str) -> str:
    if ee_frame in prepared.parent_link:
        return ee_frame
    if ee_frame in prepared.joint_child:
        return prepared.joint_child[ee_frame]
    raise InvalidInput("robot.ee_frame", ee_frame, "a link or joint name of the URDF")


def _subtree(prepared: PreparedUrdf, root_link: str) -> set[str]:
    links = {root_link}
    changed = True
    while changed:
        changed = False
        for link, parent in prepared.parent_link.items():
            if parent in links and link not in links:
                links.add(link)
                changed = True
    return links


def _classify(
    robot: RobotModel, prepared: PreparedUrdf, ee_body: str
) -> list[tuple[str, str, bool]]:
    """(link, geometry name, is_ee) for every measured geometry, in URDF order."""
    all_names = {n for names in prepared.link_geometries.values() for n in names}
    ee_geometries = getattr(robot, "ee_geometries", None)
    body_geometries = getattr(robot, "body_geometries", None)
    if ee_geometries is not None and body_geometries is not None:
        unknown = sorted((set(ee_geometries) | set(body_geometries)) - all_names)
        if unknown:
            raise InvalidInput(
                "robot.ee_geometries/body_geometries",
                unknown,
                "names '{link}_{k}' of the URDF's collision elements",
            )
        ee_set, body_set = set(ee_geometries), set(body_geometries)
        return [
            (link, name, name in ee_set)
            for link, names in prepared.link_geometries.items()
            for name in names
            if name in ee_set or name in body_set
        ]
    wanted = getattr(robot, "geometry_names", None)
    wanted = set(all_names if wanted is None else wanted)
    unknown = sorted(wanted - all_names)
    if unknown:
        raise InvalidInput(
            "robot.geometry_names", unknown, "names '{link}_{k}' of the URDF's collision elements"
        )
    ee_links = getattr(robot, "ee_links", None)
    ee_set = set(ee_links) if ee_links else _subtree(prepared, ee_body)
    body_links = getattr(robot, "body_links", None)
    body_links_set = set(body_links) if body_links else None
    chosen = []
    for link, names in prepared.link_geometries.items():
        for name in names:
            if name not in wanted:
                continue
            if link in ee_set or name in ee_set:
                chosen.append((link, name, True))
            elif body_links_set is None or link in body_links_set or name in body_links_set:
                chosen.append((link, name, False))
    return chosen


def _add_obstacle(
    spec: mujoco.MjSpec, index: int, shape: Obstacle, options: SimOptions
) -> mujoco.MjsGeom:
    body = spec.worldbody.add_body(name=f"obstacle_{index}", mocap=True)
    body.pos = shape.center
    body.quat = shape.orientation
    common = dict(name=f"obstacle_{index}", contype=0, conaffinity=0, rgba=[0.9, 0.3, 0.2, 0.5])
    if np.all(shape.powers == 1):
        return body.add_geom(type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=shape.axes, **common)
    from rwoa.geometry import superquadric_mesh  # lazy: only superquadrics need it

    vertices, faces = superquadric_mesh(
        shape.axes, shape.powers, resolution=options.obstacle_mesh_resolution
    )
    mesh = spec.add_mesh(name=f"obstacle_{index}_mesh")
    mesh.uservert = np.asarray(vertices, dtype=float).ravel()
    mesh.userface = np.asarray(faces, dtype=np.int32).ravel()
    return body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"obstacle_{index}_mesh", **common
    )


def build_scene(robot: RobotModel, obstacles: Sequence[Obstacle], options: SimOptions) -> Scene:
    """Build the MuJoCo model of ``robot`` with the obstacle shapes ``obstacles``.

    Args:
        robot: A robot model with ``urdf_path, package_dirs, joint_names, locked, dq_max,
            ee_frame`` and optionally ``ee_offset, geometry_names, ee_links, body_links``.
        obstacles: One :class:`~rwoa.obstacles.Obstacle` per obstacle (its shape is used,
            its pose only as the initial mocap pose).
        options: Simulation options.
    """
    joint_names = tuple(robot.joint_names)
    prepared = prepare_urdf(
        robot.urdf_path, list(robot.package_dirs), joint_names, dict(robot.locked)
    )
    try:
        spec = mujoco.MjSpec.from_string(prepared.xml)
    except ValueError as exc:
        raise InvalidInput(
            "robot.urdf_path", str(robot.urdf_path), f"a URDF MuJoCo loads ({exc})"
        ) from None
    spec.modelname = "rwoa"
    # The URDF has no visuals left; with discardvisual on, compiling would also drop our
    # contact-free geoms (contype = conaffinity = 0), which are exactly the ones we measure.
    spec.compiler.discardvisual = False
    spec.option.timestep = options.physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.option.ccd_iterations = CCD_ITERATIONS
    spec.option.ccd_tolerance = CCD_TOLERANCE

    for body in spec.bodies:
        if body.name == "world":
            continue
        body.gravcomp = 1.0
        expected = prepared.link_geometries.get(body.name, ())
        geoms = body.geoms
        if len(geoms) != len(expected):
            raise InvalidInput(
                f"link {body.name!r}",
                f"{len(geoms)} MuJoCo geoms",
                f"{len(expected)} geoms, one per <collision> element",
            )
        for geom, name in zip(geoms, expected, strict=True):
            geom.name = name
            geom.contype = 0
            geom.conaffinity = 0

    dq_max = np.broadcast_to(np.asarray(robot.dq_max, dtype=float), (len(joint_names),))
    for name, limit in zip(joint_names, dq_max, strict=True):
        joint = spec.joint(name)
        joint.armature = options.armature
        if not options.joint_friction:
            joint.damping = np.zeros_like(joint.damping)
            joint.frictionloss = 0.0
        actuator = spec.add_actuator(
            name=f"{name}_velocity", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        actuator.set_to_velocity(kv=1.0)  # the gain is set per reset (SimOptions)
        if options.limit_velocity:
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.ctrlrange = [-limit, limit]
        else:
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    ee_body = _ee_body(prepared, robot.ee_frame)
    offset = ee_offset_transform(getattr(robot, "ee_offset", None))
    spec.body(ee_body).add_site(
        name=EE_SITE, pos=offset[:3, 3], quat=matrix_to_quat_wxyz(offset[:3, :3]), size=[0.01]
    )

    for index, shape in enumerate(obstacles):
        _add_obstacle(spec, index, shape, options)
    if options.floor_height_m is not None:
        spec.worldbody.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[2.0, 2.0, 0.05],
            pos=[0.0, 0.0, options.floor_height_m],
            contype=0,
            conaffinity=0,
        )

    model = spec.compile()
    measured = _classify(robot, prepared, ee_body)
    robot_names = tuple(name for names in prepared.link_geometries.values() for name in names)
    geom_ids = np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for _, name, _ in measured],
        dtype=int,
    )
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
    obstacle_bodies = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle_{i}")
        for i in range(len(obstacles))
    ]
    return Scene(
        model=model,
        joint_names=joint_names,
        qpos_address=np.array([model.jnt_qposadr[j] for j in joint_ids], dtype=int),
        dof_address=np.array([model.jnt_dofadr[j] for j in joint_ids], dtype=int),
        actuator_ids=np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_velocity")
                for n in joint_names
            ],
            dtype=int,
        ),
        geom_ids=geom_ids,
        geometry_names=tuple(name for _, name, _ in measured),
        is_ee=np.array([ee for _, _, ee in measured], dtype=bool),
        obstacle_mocap_ids=np.array([model.body_mocapid[b] for b in obstacle_bodies], dtype=int),
        obstacle_geom_ids=np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}")
                for i in range(len(obstacles))
            ],
            dtype=int,
        ),
        ee_site_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE),
        locked=prepared.locked,
        link_geometries=prepared.link_geometries,
        robot_geom_ids=np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in robot_names],
            dtype=int,
        ),
        robot_geometry_names=robot_names,
    )


__all__ = ["CCD_ITERATIONS", "CCD_TOLERANCE", "EE_SITE", "Scene", "build_scene"]
