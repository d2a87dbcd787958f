"""``rwoa drive`` end to end: franky-sim (a MuJoCo FR3 that speaks libfranka's protocol)
as a subprocess on 127.0.0.1, inside a private network namespace where the machine allows
one (``unshare -n``, then ``ip link set lo up``), driven by pylibfranka. Everything is
asserted from the joints the robot reported (``trajectory.npz``), with the clearances
recomputed from them by Pinocchio and coal alone (``recompute_clearances``)."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rwoa.robot.robots import FRANKA_LIMITS

pytestmark = pytest.mark.slow
DATA = Path(__file__).parent / "data"
FR3 = FRANKA_LIMITS["fr3"]


def _private_network() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, timeout=30
    )
    return probe.returncode == 0


PRIVATE = _private_network()


def _in_private_network(script: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run a shell script in a new network namespace with only loopback up (where the
    machine allows one; else as it is, every address it uses being 127.0.0.1)."""
    if PRIVATE:
        command = ["unshare", "-n", "sh", "-c", "ip link set lo up && " + script]
    else:
        command = ["sh", "-c", script]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def _speed(q: np.ndarray, window: int = 1) -> np.ndarray:
    """Joint speeds [rad/s] (T - window, n) over ``window`` robot cycles: one sample a
    1 ms cycle. (The samples' wall-clock times jitter: after a stall of franky-sim two
    samples can come 0.1 ms apart, which would read as 15 times the speed. A missed cycle
    makes this an overestimate, so the checks below are conservative. franky-sim's wrist
    jitters by about 8e-5 rad from one sample to the next at rest, so the rest checks
    take 10 cycles.)"""
    return np.abs(q[window:] - q[:-window]) / (window * 1e-3)


def _drive(out: Path, *options: str, before: str = "") -> dict:
    args = " ".join(shlex.quote(a) for a in options)
    script = (
        f"{before}{shlex.quote(sys.executable)} -m rwoa.cli drive "
        f"{shlex.quote(str(DATA / 'elbow_sphere_fr3.toml'))} --simulate --no-replay --no-plots "
        f"--out {shlex.quote(str(out))} {args}"
    )
    result = _in_private_network(script)
    report_path = out / "drive.json"
    assert report_path.exists(), result.stdout + result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    return json.loads(report_path.read_text())


@pytest.fixture(scope="module")
def scripted_drive(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("drive")
    return out, _drive(out, "--method", "rwoa")


def test_the_arm_stays_clear_of_the_sphere_reaches_and_stops(scripted_drive):
    from rwoa.sim.trajectory import recompute_clearances

    out, report = scripted_drive
    assert report["stop_reason"] == "completed"
    assert report["libfranka_errors"] == 0 and report["libfranka_error"] is None
    assert report["feed"]["dropped_total"] == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["robot"] == "fr3" and metrics["method"] == "rwoa"
    # from the reported joints, by Pinocchio and coal alone
    clearance = recompute_clearances(out / "trajectory.npz")
    assert clearance.min_clearance > 0.0, clearance.min_clearance
    assert clearance.min_body_clearance < 0.25  # the sphere did come at the arm
    assert metrics["reached"], metrics["final_position_error_m"]
    # stopped smoothly: at rest at the end, the reported motion within the limits
    trajectory = np.load(out / "trajectory.npz")
    q = trajectory["q"]
    speed = _speed(q)
    # (franky-sim's wrist joint reports a few hundredths of rad/s of jitter at rest)
    assert report["final_joint_speed_radps"] < 0.1
    assert np.all(speed < 0.1 + np.array(FR3.dq_max))  # + the wrist's jitter
    rest = np.max(_speed(q, 10), axis=1)
    assert np.median(rest[-20:]) < 0.005 and np.all(rest[-20:] < 0.1)
    command = trajectory["dq_cmd"]
    acceleration = np.abs(np.diff(command, axis=0)) / 1e-3
    assert np.all(acceleration <= np.array(FR3.ddq_max) + 1e-6)


def test_drive_json_reports_the_cycles(scripted_drive):
    _, report = scripted_drive
    assert report["cycles"] > 5000 and report["controller_every"] == 1
    assert report["missed_cycles"] >= 0 and report["robot_mode_at_end"] == "Idle"
    for key in ("cycle_period_ms", "controller_step_us", "observation_to_command_ms"):
        summary = report[key]
        assert summary["count"] > 0
        assert 0 < summary["median"] <= summary["p99"] <= summary["max"]
    assert 0.9 < report["cycle_period_ms"]["median"] < 2.0


PUBLISHER = textwrap.dedent(
    """
    import json, sys, time
    import zmq
    # XPUB: the drive's subscription arrives when its loop opens the feed, just before
    # the motion starts; publish from then on for {seconds} s, then go quiet
    socket = zmq.Context.instance().socket(zmq.XPUB)
    socket.bind("tcp://127.0.0.1:{port}")
    socket.recv()
    end = time.time() + {seconds}
    while time.time() < end:
        message = {{"schema": "rwoa.observation/1", "id": "sphere", "t": time.time(),
                    "center": [-0.07, -0.6, 0.66], "linear_velocity": [0, 0, 0]}}
        socket.send(json.dumps(message).encode())
        time.sleep(0.01)
    """
)


def test_a_feed_that_stops_mid_run_brings_the_arm_to_rest(tmp_path):
    publisher = tmp_path / "publisher.py"
    seconds = 5.0  # the move to the start (2.7 s) and the wait, then ~2 s of the 5 s run
    publisher.write_text(PUBLISHER.format(port=5561, seconds=seconds))
    out = tmp_path / "drive"
    report = _drive(
        out,
        "--method",
        "rwoa",
        "--obstacles",
        "tcp://127.0.0.1:5561",
        before=f"{shlex.quote(sys.executable)} {shlex.quote(str(publisher))} >/dev/null 2>&1 & ",
    )
    assert report["stop_reason"].startswith("stale feed: no data for sphere"), report["stop_reason"]
    assert report["libfranka_errors"] == 0
    assert report["feed"]["accepted"] > 100
    trajectory = np.load(out / "trajectory.npz")
    t, q = trajectory["t"], trajectory["q"]
    # the feed's last message on the run's clock: the arm is at rest (franky-sim's wrist
    # jitter aside) once the watchdog's time and the braking time have passed
    last = report["newest_observation_run_s"]
    deadline = last + report["stale_after_s"] + report["braking_time_s"]
    speed = np.max(_speed(q, 10), axis=1)
    assert t[-1] <= deadline + 1.0  # motion_finished once at rest (1 s at most after)
    after = speed[t[10:] >= deadline]
    assert after.size > 0 and np.median(after) < 0.005 and np.all(after < 0.1)


CONFIGURATIONS = [
    [0.0, -0.47, 0.0, -2.5, 0.0, 2.03, 0.785],
    [0.5, -0.2, 0.3, -2.0, 0.4, 1.6, 0.2],
    [-0.6, 0.3, -0.4, -1.7, -0.5, 2.4, 1.2],
    [1.0, -0.8, 0.8, -2.6, 1.0, 1.2, -0.8],
    [-1.2, 0.6, 0.5, -1.0, -1.3, 2.9, 2.0],
]


def test_our_ee_pose_is_the_pose_the_robot_reports_at_five_configurations():
    from rwoa.hardware.franka import pose_mismatch
    from rwoa.robot import load_robot

    script = Path(__file__).parent / "franka_pose_check.py"
    result = _in_private_network(
        f"{shlex.quote(sys.executable)} {shlex.quote(str(script))} "
        f"{shlex.quote(json.dumps(CONFIGURATIONS))}"
    )
    assert result.returncode == 0, result.stdout + result.stderr
    rows = json.loads(result.stdout.strip().splitlines()[-1])
    fr3 = load_robot("fr3")
    assert len(rows) == 5
    for row in rows:
        assert row["error"] is None and row["stop"] == "completed"
        q = np.array(row["q"])
        # the arm went there (franky-sim's wrist drifts a few 0.01 rad once a motion ends)
        assert np.max(np.abs(q - row["target"])) < 0.05
        position, angle = pose_mismatch(fr3, q, row["O_T_EE"])
        assert position < 1e-3 and angle < 0.01, (row["target"], position, angle)


def test_no_robot_at_the_address_is_one_line_not_a_traceback(tmp_path):
    result = _in_private_network(
        f"{shlex.quote(sys.executable)} -m rwoa.cli drive paper_fr3 --robot-ip 127.0.0.1 "
        f"--realtime ignore --out {shlex.quote(str(tmp_path / 'out'))}"
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rwoa: error: libfranka "), result.stderr
    assert "FCI" in lines[0] and "Traceback" not in result.stderr


def test_a_robot_that_is_not_a_franka_is_refused(tmp_path):
    result = _in_private_network(
        f"{shlex.quote(sys.executable)} -m rwoa.cli drive paper_talos --simulate "
        f"--out {shlex.quote(str(tmp_path / 'out'))}"
    )
    assert result.returncode == 2
    assert "drives Franka arms" in result.stderr and "Traceback" not in result.stderr


def test_rwoa_replay_reads_a_drive_directory(scripted_drive, tmp_path):
    from rwoa.cli import main

    out, _ = scripted_drive
    page = tmp_path / "replay.html"
    assert main(["replay", str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert page.stat().st_size > 10_000 and "sphere" in text


SUBSCRIBED = textwrap.dedent(
    """
    import json, pathlib, sys, time
    import zmq
    socket = zmq.Context.instance().socket(zmq.XPUB)
    socket.bind("tcp://127.0.0.1:{port}")
    socket.recv()  # the drive's loop opened the feed: its motion starts now
    pathlib.Path({flag!r}).write_text(str(time.time()))
    end = time.time() + 30.0
    while time.time() < end:
        message = {{"schema": "rwoa.observation/1", "id": "sphere", "t": time.time(),
                    "center": [-0.07, -0.6, 0.66], "linear_velocity": [0, 0, 0]}}
        socket.send(json.dumps(message).encode())
        time.sleep(0.01)
    """
)


def test_ctrl_c_brakes_the_arm_and_ends_the_motion(tmp_path):
    import signal
    import time

    flag = tmp_path / "motion_started"
    publisher = tmp_path / "publisher.py"
    publisher.write_text(SUBSCRIBED.format(port=5562, flag=str(flag)))
    out = tmp_path / "drive"
    drive = (
        f"exec {shlex.quote(sys.executable)} -m rwoa.cli drive "
        f"{shlex.quote(str(DATA / 'elbow_sphere_fr3.toml'))} --simulate --no-replay --no-plots "
        f"--obstacles tcp://127.0.0.1:5562 --out {shlex.quote(str(out))}"
    )
    script = (
        f"{shlex.quote(sys.executable)} {shlex.quote(str(publisher))} >/dev/null 2>&1 & {drive}"
    )
    command = ["sh", "-c", script]
    if PRIVATE:
        command = ["unshare", "-n", "sh", "-c", "ip link set lo up && " + script]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 120
        while not flag.exists():
            assert time.monotonic() < deadline and process.poll() is None
            time.sleep(0.05)
        time.sleep(4.0)  # the move to the start (2.7 s), then a second into the run
        # the drive's process: sh execs it (and unshare execs sh), so it is this pid
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):  # the publisher too
            os.killpg(process.pid, signal.SIGKILL)
    assert "Traceback" not in stderr, stderr
    report = json.loads((out / "drive.json").read_text())
    assert report["stop_reason"] == "interrupted (Ctrl-C)"
    assert report["libfranka_errors"] == 0 and 0.5 < report["run_duration_s"] < 4.0
    trajectory = np.load(out / "trajectory.npz")
    q = trajectory["q"]
    speed = np.max(_speed(q, 10), axis=1)
    assert np.median(speed[-20:]) < 0.005
