"""Named robots from ``example-robot-data`` (read from the installed package, never the
network).

* ``panda``: Franka Emika Panda, ``panda_description/urdf/panda_collision.urdf``
  (capsule-like primitive collision shapes), joints ``panda_joint1..7``. The fingers are
  locked open (``finger_opening`` = 0.04 m each, the URDF's upper limit: the largest
  hand, so clearances are conservative). EE point: ``panda_hand`` + 0.1034 m along its
  z axis, Franka's default TCP (the centre between the fingertip pads; it is also the
  URDF's ``panda_hand_tcp`` link). ``q_default`` is the SRDF ``default`` (ready) pose.
* ``fr3``: Franka Research 3. Its kinematic chain is the Panda's (Franka publishes the
  same Denavit-Hartenberg table for both, and franky-sim's FR3 reports the Panda's
  ``O_T_EE`` to 1e-6 m, ``tests/test_franka.py``), so the model is the Panda's URDF and
  primitive collision shapes above, with the FR3's joint limits from Franka's datasheet
  ("Robot and interface specifications", FR3: position, velocity, acceleration and jerk
  limits per joint; :data:`FRANKA_LIMITS`). EE point and ``q_default`` as the Panda's.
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


class FrankaLimits(NamedTuple):
    """One Franka arm's joint limits from its datasheet, joints 1-7."""

    q_lower: tuple[float, ...]  # [rad]
    q_upper: tuple[float, ...]  # [rad]
    dq_max: tuple[float, ...]  # [rad/s]
    ddq_max: tuple[float, ...]  # [rad/s^2]
    dddq_max: tuple[float, ...]  # [rad/s^3]


FRANKA_LIMITS = {
    # Franka Control Interface documentation, "Limits for Panda"
    "panda": FrankaLimits(
        q_lower=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        q_upper=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
        dq_max=(2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),
        ddq_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        dddq_max=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
    ),
    # Franka Research 3 datasheet, "Joint space limits" (the position limits are the
    # datasheet's, narrower than the FR3 URDF's mechanical ones)
    "fr3": FrankaLimits(
        q_lower=(-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
        q_upper=(2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
        dq_max=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
        ddq_max=(10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0),
        dddq_max=(5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0),
    ),
}
"""Datasheet joint limits of the Franka arms by robot name (the driver's command shaping,
:mod:`rwoa.hardware.shaping`, and ``predictive``'s acceleration limits read them)."""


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
        name=options.pop("name", "panda"),
        **options,
    )


def fr3(finger_opening: float = 0.04, **options: Any) -> RobotModel:
    """Franka Research 3, 7 DoF (see the module notes)."""
    limits = FRANKA_LIMITS["fr3"]
    options.setdefault(
        "limits", {"q_lower": limits.q_lower, "q_upper": limits.q_upper, "dq_max": limits.dq_max}
    )
    options.setdefault("name", "fr3")
    return panda(finger_opening, **options)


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
    "fr3": (
        fr3,
        7,
        "panda_hand",
        "Franka Research 3: the Panda's kinematics and collision shapes with the FR3's "
        "datasheet joint limits; EE 0.1034 m past the hand (TCP)",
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


__all__ = [
    "FRANKA_LIMITS",
    "FrankaLimits",
    "RobotInfo",
    "list_robots",
    "load_robot",
    "robot_data_dir",
]
