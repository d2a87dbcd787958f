"""Named robots from ``example-robot-data`` (read from the installed package, never the
network).

* ``panda``: Franka Emika Panda, ``panda_description/urdf/panda_collision.urdf``
  (capsule-like primitive collision shapes), joints ``panda_joint1..7``. The fingers are
  locked open (``finger_opening`` = 0.04 m each, the URDF's upper limit: the largest
  hand, so clearances are conservative). EE point: ``panda_hand`` + 0.1034 m along its
  z axis, Franka's default TCP (the centre between the fingertip pads; it is also the
  URDF's ``panda_hand_tcp`` link). ``q_default`` is the SRDF ``default`` (ready) pose.
* ``talos_left_arm``: PAL Talos, ``talos_data/robots/talos_reduced.urdf`` with the base
  fixed, reduced to ``arm_left_1..7_joint`` (7 DoF) or, with ``with_torso=True``,
  ``torso_1_joint, torso_2_joint`` + the arm (9 DoF, the paper's humanoid-arm-plus-torso
  setting). Every other joint is locked at the SRDF ``half_sitting`` pose (knees bent,
  arms slightly out). EE point: ``gripper_left_base_link`` + 0.12 m along -z, between
  the three fingertips of the (locked, closed) gripper.
"""

from __future__ import annotations

import importlib.metadata
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import pinocchio as pin

from rwoa.errors import InvalidInput
from rwoa.robot.model import RobotModel

_DATA_SUBDIR = Path("share") / "example-robot-data" / "robots"


class RobotInfo(NamedTuple):
    """One named robot, as listed by :func:`list_robots`."""

    name: str
    dof: int
    ee_frame: str
    description: str


def robot_data_dir() -> Path:
    """The installed ``example-robot-data/robots`` folder.

    Looked up, in order: ``$EXAMPLE_ROBOT_DATA_MODEL_DIR``; the files of the installed
    ``example-robot-data`` distribution; the ``example_robot_data`` module; the cmeel
    prefix next to Pinocchio.
    """
    candidates: list[Path] = []
    env = os.environ.get("EXAMPLE_ROBOT_DATA_MODEL_DIR")
    if env:
        candidates.append(Path(env))
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
        for file in distribution.files or []:
            parts = Path(str(file)).parts
            if "example-robot-data" in parts and "robots" in parts:
                located = Path(str(distribution.locate_file(file)))
                cut = len(parts) - parts[::-1].index("robots")
                candidates.append(located.parents[len(parts) - cut - 1])
                break
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR  # type: ignore

        candidates.append(Path(EXAMPLE_ROBOT_DATA_MODEL_DIR))
    except ImportError:
        pass
    candidates.append(Path(pin.__file__).resolve().parents[4] / _DATA_SUBDIR)
    for candidate in candidates:
        if (candidate / "panda_description").is_dir():
            return candidate.resolve()
    raise FileNotFoundError(
        "example-robot-data is not installed (pip install example-robot-data); looked in "
        + ", ".join(str(c) for c in candidates)
    )


def _package_dir(robots: Path) -> str:
    # URDF URIs are package://example-robot-data/robots/...: the package root is two up.
    return str(robots.parent.parent)


def _reference(model_path: Path, srdf_path: Path, name: str, joints: list[str]) -> dict:
    """Joint values of an SRDF group state, from Pinocchio's SRDF reader."""
    model = pin.buildModelFromUrdf(str(model_path))
    pin.loadReferenceConfigurations(model, str(srdf_path), False)
    q = model.referenceConfigurations[name]
    values = {}
    for joint in model.names[1:]:
        j = model.joints[model.getJointId(joint)]
        if j.nq == 1 and (not joints or joint in joints):
            values[joint] = float(q[j.idx_q])
    return values


def panda(finger_opening: float = 0.04, **options: Any) -> RobotModel:
    """Franka Emika Panda, 7 DoF (see the module notes)."""
    if not 0.0 <= finger_opening <= 0.04:
        raise InvalidInput("finger_opening", finger_opening, "a finger position in [0, 0.04] m")
    robots = robot_data_dir()
    urdf = robots / "panda_description" / "urdf" / "panda_collision.urdf"
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    reference = _reference(
        urdf, robots / "panda_description" / "srdf" / "panda.srdf", "default", joints
    )
    options.setdefault("q_default", [reference[j] for j in joints])
    return RobotModel.from_urdf(
        urdf,
        _package_dir(robots),
        ee_frame=options.pop("ee_frame", "panda_hand"),
        joints=joints,
        locked={
            "panda_finger_joint1": finger_opening,
            "panda_finger_joint2": finger_opening,
        },
        ee_offset=options.pop("ee_offset", (0.0, 0.0, 0.1034)),
        name="panda",
        **options,
    )


def talos_left_arm(with_torso: bool = False, **options: Any) -> RobotModel:
    """PAL Talos left arm (7 DoF), or torso + left arm (9 DoF) (see the module notes)."""
    robots = robot_data_dir()
    urdf = robots / "talos_data" / "robots" / "talos_reduced.urdf"
    arm = [f"arm_left_{i}_joint" for i in range(1, 8)]
    joints = (["torso_1_joint", "torso_2_joint"] if with_torso else []) + arm
    half_sitting = _reference(
        urdf, robots / "talos_data" / "srdf" / "talos.srdf", "half_sitting", []
    )
    locked = {name: value for name, value in half_sitting.items() if name not in joints}
    options.setdefault("q_default", [half_sitting[j] for j in joints])
    return RobotModel.from_urdf(
        urdf,
        _package_dir(robots),
        ee_frame=options.pop("ee_frame", "gripper_left_base_link"),
        joints=joints,
        locked=locked,
        ee_offset=options.pop("ee_offset", (0.0, 0.0, -0.12)),
        name="talos_left_arm_torso" if with_torso else "talos_left_arm",
        **options,
    )


_ROBOTS: dict[str, tuple[Callable[..., RobotModel], int, str, str]] = {
    "panda": (
        panda,
        7,
        "panda_hand",
        "Franka Emika Panda, primitive collision shapes, fingers locked open; "
        "EE 0.1034 m past the hand (TCP)",
    ),
    "talos_left_arm": (
        talos_left_arm,
        7,
        "gripper_left_base_link",
        "PAL Talos left arm on a fixed torso (with_torso=True: + 2 torso joints, 9 DoF), "
        "rest locked at half-sitting; mesh collisions as convex hulls",
    ),
}


def list_robots() -> list[RobotInfo]:
    """The named robots: ``(name, dof, ee_frame, description)`` each."""
    return [RobotInfo(name, dof, frame, text) for name, (_, dof, frame, text) in _ROBOTS.items()]


def load_robot(name: str, **options: Any) -> RobotModel:
    """Build a named robot (see :func:`list_robots`); ``options`` go to its builder
    (e.g. ``with_torso=True`` for Talos, ``finger_opening`` for the Panda, or any keyword
    of :meth:`RobotModel.from_urdf` such as ``ee_offset`` or ``merge_capsules``)."""
    entry = _ROBOTS.get(name)
    if entry is None:
        raise InvalidInput("name", name, f"one of {sorted(_ROBOTS)}")
    builder = entry[0]
    try:
        return builder(**options)
    except TypeError as exc:
        raise InvalidInput("options", options, f"keywords accepted by {name}: {exc}") from exc


__all__ = ["RobotInfo", "list_robots", "load_robot", "robot_data_dir"]
