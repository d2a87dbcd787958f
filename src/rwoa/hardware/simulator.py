"""The libfranka-protocol simulator (``franky-sim``, a MuJoCo FR3 that speaks libfranka's
network protocol) as a subprocess on a loopback address.

It runs in its own process because pylibfranka keeps the GIL while it waits for the robot:
a server in a thread of the driver's process would stall. Its output goes to a file, not a
pipe (no reader thread competes with the loop); the launcher waits for its "Connect to the
server" line (it listens before its model has compiled). It binds its UDP socket to every
interface, so the tests run it inside a private network namespace where the machine allows
one. Only loopback addresses are accepted here.
"""

from __future__ import annotations

import ipaddress
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rwoa.hardware.franka import DriveError

READY_LINE = "Connect to the server"


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def simulator_command(host: str) -> list[str]:
    """The command that starts franky-sim's MuJoCo server on ``host``."""
    executable = shutil.which("franky-sim")
    if executable is None:
        candidate = Path(sys.executable).with_name("franky-sim")
        if not candidate.exists():
            raise DriveError(
                "the libfranka-protocol simulator franky-sim is not installed; "
                "pip install 'rwoa[franka]'"
            )
        executable = str(candidate)
    return [executable, "-s", "mujoco", "--hostname", host]


@contextmanager
def protocol_simulator(host: str = "127.0.0.1", timeout_s: float = 60.0) -> Iterator[Path]:
    """Run franky-sim on ``host`` (a loopback address) for the ``with`` block; yields its
    log file. Raises :class:`~rwoa.hardware.franka.DriveError` if it does not come up."""
    if not _loopback(host):
        raise DriveError(f"the simulator runs on a loopback address only, not {host!r}")
    folder = Path(tempfile.mkdtemp(prefix="rwoa-franky-sim-"))
    log_path = folder / "franky-sim.log"
    with open(log_path, "w") as log:
        process = subprocess.Popen(
            simulator_command(host),
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C goes to the driver, which stops the arm first
        )
    try:
        deadline = time.monotonic() + timeout_s
        while READY_LINE not in log_path.read_text(errors="replace"):
            if process.poll() is not None:
                tail = log_path.read_text(errors="replace").strip().splitlines()[-3:]
                raise DriveError(f"franky-sim exited with {process.returncode}: {' | '.join(tail)}")
            if time.monotonic() > deadline:
                raise DriveError(f"franky-sim did not start within {timeout_s} s ({log_path})")
            time.sleep(0.05)
        yield log_path
    finally:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


__all__ = ["READY_LINE", "protocol_simulator", "simulator_command"]
