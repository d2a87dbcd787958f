"""Rewrite a robot's URDF into the form MuJoCo's URDF compiler loads (no MuJoCo import).

What the rewrite does, so that MuJoCo and Pinocchio see the same robot:

- every ``<visual>`` is dropped (MuJoCo cannot read ``.dae``; visuals play no role in
  a clearance measurement);
- every movable joint that the robot does not control is *locked*: it becomes a
  ``type="fixed"`` joint whose origin is the original origin composed with the joint's
  motion at the locked value (a rotation about the axis for revolute/continuous joints,
  a translation along it for prismatic ones), exactly what Pinocchio's
  ``buildReducedModel`` bakes in;
- ``package://`` and ``file://`` mesh paths are resolved to absolute paths with the
  robot's ``package_dirs``; only formats MuJoCo reads (STL, OBJ, MSH) are accepted;
- a ``<mujoco><compiler discardvisual="true" fusestatic="false" .../></mujoco>`` element
  is added, so every URDF link stays a MuJoCo body of the same name.

Geometry names: Pinocchio names the k-th ``<collision>`` element of link ``L`` (in
document order, counting from 0) ``f"{L}_{k}"``. :func:`prepare_urdf` returns that
name for every collision element, link by link, in the same order MuJoCo creates the
link's geoms; :mod:`rwoa.sim.scene` gives each MuJoCo geom this Pinocchio name.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rwoa.errors import InvalidInput
from rwoa.rotations import exp_so3

_MOVABLE = ("revolute", "continuous", "prismatic")
_MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")


@dataclass(frozen=True)
class PreparedUrdf:
    """A URDF rewritten for MuJoCo.

    Attributes:
        xml: The rewritten URDF text.
        link_geometries: For each link that has collision elements, the Pinocchio names of
            those elements in document order (``"{link}_{k}"``).
        locked: Every movable joint that was locked, with the value it was locked at as
            the robot gave it (a number [rad or m], or Pinocchio's ``[cos, sin]`` pair for a
            continuous joint; 0 for a joint the robot did not list).
        controlled: Names of the joints left movable, in the robot's order.
        parent_link: For each link, its parent link (``None`` for the root).
        joint_child: For each joint, its child link.
    """

    xml: str
    link_geometries: dict[str, tuple[str, ...]]
    locked: dict[str, float | list[float]]
    controlled: tuple[str, ...]
    parent_link: dict[str, str | None]
    joint_child: dict[str, str]


def _floats(text: str | None, default: tuple[float, ...]) -> np.ndarray:
    if text is None or not text.strip():
        return np.array(default, dtype=float)
    return np.array([float(v) for v in text.split()], dtype=float)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] -> rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrix -> URDF roll-pitch-yaw [rad] (inverse of :func:`rpy_to_matrix`)."""
    m = np.asarray(rotation, dtype=float)
    cos_pitch = np.hypot(m[0, 0], m[1, 0])
    pitch = np.arctan2(-m[2, 0], cos_pitch)
    if cos_pitch > 1e-12:
        roll = np.arctan2(m[2, 1], m[2, 2])
        yaw = np.arctan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: only roll - yaw (or roll + yaw) is defined; put it in yaw
        roll = 0.0
        yaw = np.arctan2(-m[0, 1], m[1, 1])
    return np.array([roll, pitch, yaw])


def _format(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def resolve_mesh_path(filename: str, urdf_dir: Path, package_dirs: Sequence[str]) -> Path:
    """Resolve a URDF mesh ``filename`` (``package://``, ``file://`` or relative) to a file.

    ``package://pkg/rest`` is looked up as ``DIR/pkg/rest`` and, for a ``DIR`` that is
    the package itself, ``DIR/rest``, for each ``DIR`` in ``package_dirs``.
    """
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://") :].partition("/")
        for directory in package_dirs:
            base = Path(directory)
            candidates = [base / package / rest] + ([base / rest] if base.name == package else [])
            for candidate in candidates:
                if candidate.is_file():
                    return candidate.resolve()
        raise InvalidInput(
            "mesh filename", filename, f"a file found under one of package_dirs {package_dirs}"
        )
    path = Path(filename[len("file://") :] if filename.startswith("file://") else filename)
    if not path.is_absolute():
        path = urdf_dir / path
    if not path.is_file():
        raise InvalidInput("mesh filename", filename, "an existing mesh file")
    return path.resolve()


def _origin_matrix(element: ET.Element | None) -> np.ndarray:
    transform = np.eye(4)
    if element is None:
        return transform
    transform[:3, :3] = rpy_to_matrix(_floats(element.get("rpy"), (0.0, 0.0, 0.0)))
    transform[:3, 3] = _floats(element.get("xyz"), (0.0, 0.0, 0.0))
    return transform


def locked_coordinate(kind: str, value: float | Sequence[float]) -> float:
    """The joint coordinate [rad or m] of a locked value: a number, or Pinocchio's
    ``[cos, sin]`` of a continuous joint."""
    values = np.asarray(value, dtype=float).reshape(-1)
    if values.size == 1:
        return float(values[0])
    if values.size == 2 and kind in ("revolute", "continuous"):
        return float(np.arctan2(values[1], values[0]))
    raise InvalidInput("locked", value, "a number, or [cos, sin] for a continuous joint")


def _lock_joint(joint: ET.Element, value: float) -> None:
    """Turn a movable joint into a fixed one at ``value``, baking the motion into its origin."""
    kind = joint.get("type")
    axis_element = joint.find("axis")
    axis = _floats(None if axis_element is None else axis_element.get("xyz"), (1.0, 0.0, 0.0))
    axis = axis / np.linalg.norm(axis)
    motion = np.eye(4)
    if kind == "prismatic":
        motion[:3, 3] = axis * value
    else:
        motion[:3, :3] = exp_so3(axis * value)
    origin = joint.find("origin")
    transform = _origin_matrix(origin) @ motion
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", _format(transform[:3, 3]))
    origin.set("rpy", _format(matrix_to_rpy(transform[:3, :3])))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
        for child in joint.findall(tag):
            joint.remove(child)


def prepare_urdf(
    urdf_path: str | Path,
    package_dirs: Sequence[str],
    joint_names: Sequence[str],
    locked: Mapping[str, float | list[float]],
) -> PreparedUrdf:
    """Rewrite the URDF at ``urdf_path`` for MuJoCo (see the module docstring).

    Args:
        urdf_path: The URDF the controller's Pinocchio model is built from.
        package_dirs: Directories that resolve ``package://`` URIs.
        joint_names: The controlled joints (they stay movable), in the robot's order.
        locked: Values of the joints to lock; movable joints in neither list lock at 0.
    """
    urdf_path = Path(urdf_path)
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InvalidInput("urdf_path", str(urdf_path), "a readable URDF file") from exc

    for element in root.findall("mujoco"):
        root.remove(element)
    link_geometries: dict[str, tuple[str, ...]] = {}
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        collisions = link.findall("collision")
        if collisions:
            name = link.get("name", "")
            link_geometries[name] = tuple(f"{name}_{k}" for k in range(len(collisions)))
        for mesh in link.iter("mesh"):
            path = resolve_mesh_path(mesh.get("filename", ""), urdf_path.parent, package_dirs)
            if path.suffix.lower() not in _MUJOCO_MESH_SUFFIXES:
                raise InvalidInput(
                    f"link {link.get('name')!r} collision mesh",
                    str(path),
                    "an STL, OBJ or MSH file (MuJoCo cannot read other formats)",
                )
            mesh.set("filename", str(path))

    controlled = tuple(joint_names)
    parent_link: dict[str, str | None] = {
        link.get("name", ""): None for link in root.findall("link")
    }
    joint_child: dict[str, str] = {}
    locked_values: dict[str, float | list[float]] = {}
    found: set[str] = set()
    for joint in root.findall("joint"):
        name, kind = joint.get("name", ""), joint.get("type", "")
        child_element, parent_element = joint.find("child"), joint.find("parent")
        if child_element is None or parent_element is None:
            raise InvalidInput(f"joint {name!r}", "no parent or child", "a URDF joint with both")
        child = child_element.get("link", "")
        parent_link[child] = parent_element.get("link")
        joint_child[name] = child
        if kind in ("floating", "planar"):
            raise InvalidInput(f"joint {name!r}", kind, "revolute, continuous, prismatic or fixed")
        if kind not in _MOVABLE:
            continue
        if name in controlled:
            found.add(name)
            for mimic in joint.findall("mimic"):
                joint.remove(mimic)
            continue
        value = locked.get(name, 0.0)
        locked_values[name] = value
        _lock_joint(joint, locked_coordinate(kind, value))
    missing = [name for name in controlled if name not in found]
    if missing:
        raise InvalidInput("joint_names", missing, f"movable joints of {urdf_path.name}")

    mujoco_element = ET.SubElement(root, "mujoco")
    ET.SubElement(
        mujoco_element,
        "compiler",
        discardvisual="true",
        fusestatic="false",
        balanceinertia="true",
        strippath="false",
        angle="radian",
    )
    return PreparedUrdf(
        xml=ET.tostring(root, encoding="unicode"),
        link_geometries=link_geometries,
        locked=locked_values,
        controlled=controlled,
        parent_link=parent_link,
        joint_child=joint_child,
    )


__all__ = [
    "PreparedUrdf",
    "locked_coordinate",
    "matrix_to_rpy",
    "prepare_urdf",
    "resolve_mesh_path",
    "rpy_to_matrix",
]
