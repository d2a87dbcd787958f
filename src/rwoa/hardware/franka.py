"""A Franka arm (FR3 or Panda) over libfranka, through Franka's Python client ``pylibfranka``.

pylibfranka is imported here, when a motion is run, and nowhere else: the rest of rwoa
installs and runs without it (``pip install rwoa[franka]`` brings it).

:func:`run_motion` connects, checks the arm (its mode, and that our model's EE pose equals
the ``O_T_EE`` it reports, so a wrong robot model is refused before anything moves), starts
joint-velocity control in joint-impedance mode and runs a :class:`~rwoa.hardware.loop.
DriveLoop`: per cycle ``readOnce`` (which blocks until the robot's next state, holding the
GIL), the loop's command, ``writeOnce``; ``motion_finished`` once the loop has braked to
rest. Python's garbage collector is run once before the motion and left on (off, it
stalled the loop; see ``run_motion``). Ctrl-C (SIGINT) during the motion asks the loop
for a smooth stop; a second Ctrl-C is handled the same way (the motion must end at
rest). Every libfranka error reaches the caller as a :class:`DriveError` with one line
that names the error and what to do.
"""

from __future__ import annotations

import gc
import signal
import time
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rwoa.errors import RwoaError

if TYPE_CHECKING:
    from rwoa.hardware.loop import DriveLoop
    from rwoa.robot.model import RobotModel

POSE_TOLERANCE_M = 1e-3
"""Our EE position and the robot's ``O_T_EE`` must agree within this [m] at the start."""
POSE_TOLERANCE_RAD = 0.01
"""... and the orientations within this [rad]."""


class DriveError(RwoaError):
    """The robot cannot be driven: one line that says what happened and what to do."""


class MotionResult(NamedTuple):
    """What the robot said at the start and at the end of a motion."""

    start_q: np.ndarray  # (7,) [rad]
    final_q: np.ndarray  # (7,) [rad]
    final_dq: np.ndarray  # (7,) [rad/s]
    robot_mode: str  # at the end
    errors: list[str]  # libfranka's error names at the end (last_motion_errors)


_ADVICE = {
    "NetworkException": "check that the robot at {host} is on, that FCI is activated in "
    "Desk and that this computer reaches it (ping {host})",
    "RealtimeException": "run on a realtime kernel, or pass --realtime ignore",
    "IncompatibleVersionException": "install the pylibfranka version that matches the robot's "
    "system version",
    "InvalidOperationException": "another motion is running or the robot is not ready: "
    "unlock the brakes and activate FCI in Desk",
}
_RECOVER = (
    "the robot stopped itself; clear the error with automatic error recovery "
    "(rwoa drive ... --recover, or in Desk) and check the scene before the next run"
)


def error_line(error: BaseException, host: str) -> str:
    """One line for a libfranka exception: its kind, its first line and what to do."""
    kind = type(error).__name__
    text = str(error).strip().splitlines()[0] if str(error).strip() else "(no message)"
    advice = _ADVICE.get(kind, _RECOVER).format(host=host)
    return f"libfranka {kind}: {text}; {advice}"


def _matrix(column_major: Any) -> np.ndarray:
    return np.asarray(column_major, dtype=float).reshape(4, 4).T


def pose_mismatch(robot: RobotModel, q: np.ndarray, o_t_ee: Any) -> tuple[float, float]:
    """(position [m], orientation [rad]) difference between our EE pose at ``q`` and the
    robot's ``O_T_EE`` (16 values, column-major)."""
    ours = robot.ee_pose(q)
    theirs = _matrix(o_t_ee)
    position = float(np.linalg.norm(ours.position - theirs[:3, 3]))
    relative = ours.rotation.T @ theirs[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)))
    return position, angle


def connect(host: str, realtime: str = "enforce", recover: bool = False) -> Any:
    """A ``pylibfranka.Robot`` connected to ``host`` (``realtime``: "enforce" or "ignore",
    libfranka's ``RealtimeConfig``), after automatic error recovery with ``recover``."""
    try:
        import pylibfranka
    except ImportError as error:
        raise DriveError(
            f"pylibfranka is not installed ({error}); pip install 'rwoa[franka]'"
        ) from None
    config = {
        "enforce": pylibfranka.RealtimeConfig.kEnforce,
        "ignore": pylibfranka.RealtimeConfig.kIgnore,
    }.get(realtime)
    if config is None:
        raise DriveError(f"realtime must be 'enforce' or 'ignore', not {realtime!r}")
    try:
        robot = pylibfranka.Robot(host, config)
        if recover:
            robot.automatic_error_recovery()
    except Exception as error:  # every libfranka failure becomes one line
        raise DriveError(error_line(error, host)) from None
    return robot


def run_motion(
    connection: Any,
    loop: DriveLoop,
    model: RobotModel,
    host: str,
) -> MotionResult:
    """Run ``loop`` on the connected robot (module notes)."""
    import pylibfranka

    try:
        state = connection.read_once()
    except Exception as error:
        raise DriveError(error_line(error, host)) from None
    mode = str(state.robot_mode).split(".")[-1]
    if mode in ("Reflex", "UserStopped", "Other"):
        raise DriveError(
            f"the robot is in {mode} mode; "
            + ("release the user stop" if mode == "UserStopped" else _RECOVER)
        )
    start_q = np.array(state.q, dtype=float)
    position, angle = pose_mismatch(model, start_q, state.O_T_EE)
    if position > POSE_TOLERANCE_M or angle > POSE_TOLERANCE_RAD:
        raise DriveError(
            f"the robot model {model.name!r} does not match the connected robot: its EE pose "
            f"differs from the reported O_T_EE by {position * 1e3:.1f} mm and {angle:.3f} rad "
            f"(allowed: {POSE_TOLERANCE_M * 1e3:g} mm, {POSE_TOLERANCE_RAD} rad); choose the "
            "robot the scenario names ([robot] name = 'fr3' or 'panda') and check the "
            "end effector set in Desk"
        )
    origin = time.time()
    loop.start(origin)
    previous = signal.getsignal(signal.SIGINT)

    def interrupted(signum: int, frame: Any) -> None:
        loop.request_stop("interrupted (Ctrl-C)")

    signal.signal(signal.SIGINT, interrupted)
    velocities = pylibfranka.JointVelocities
    # collect now; the collector stays on as it is. Switched off, or with gc.freeze()
    # before the motion, it stalled a cycle 4-6 ms every ~9 s on cell_fr3_10 with rwoa
    # (22-32 missed cycles); left on: no stall, 0 missed
    gc.collect()
    try:
        control = connection.start_joint_velocity_control(pylibfranka.ControllerMode.JointImpedance)
        while True:
            state, duration = control.readOnce()
            now = time.time() - origin
            command, finished = loop.cycle(
                np.array(state.q), np.array(state.dq), duration.to_sec(), now
            )
            message = velocities(command.tolist())
            if finished:
                message.motion_finished = True
                control.writeOnce(message)
                break
            control.writeOnce(message)
    except Exception as error:  # a libfranka error: the robot has stopped the motion
        loop.record_error(error_line(error, host))
    finally:
        signal.signal(signal.SIGINT, previous)
        loop.source.close()
    try:
        final = connection.read_once()
        errors = [str(e) for e in _error_names(final.last_motion_errors)]
        final_mode = str(final.robot_mode).split(".")[-1]
        final_q = np.array(final.q, dtype=float)
        final_dq = np.array(final.dq, dtype=float)
    except Exception as error:
        loop.record_error(error_line(error, host))
        errors, final_mode = [], "unknown"
        final_q, final_dq = np.full(7, np.nan), np.full(7, np.nan)
    return MotionResult(start_q, final_q, final_dq, final_mode, errors)


def _error_names(errors: Any) -> list[str]:
    """The names of the errors set in a libfranka ``Errors`` (empty when none)."""
    if isinstance(errors, list | tuple):
        return [str(e) for e in errors]
    names = []
    for name in dir(errors):
        if not name.startswith("_") and getattr(errors, name, False) is True:
            names.append(name)
    return names


__all__ = [
    "POSE_TOLERANCE_M",
    "POSE_TOLERANCE_RAD",
    "DriveError",
    "MotionResult",
    "connect",
    "error_line",
    "pose_mismatch",
    "run_motion",
]
