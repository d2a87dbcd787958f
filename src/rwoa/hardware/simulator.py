"""The libfranka-protocol simulator (``franky-sim``, a MuJoCo FR3 that speaks libfranka's
network protocol) as a subprocess on a loopback address.

It runs in its own process because pylibfranka keeps the GIL while it waits for the robot:
a server in a thread of the driver's process would stall. Its output goes to a file, not a
pipe (no reader thread competes with the loop); the launcher waits for its "Connect to the
server" line (it listens before its model has compiled). It binds its UDP socket to every
interface, so the tests run it inside a private network namespace where the machine allows
one. Only loopback addresses are accepted here.

franky-sim stands in for the arm's realtime controller, but it is a Python server on a
shared machine, so it is run like a realtime process:
- on a CPU of its own: the last one, with the driver on the others, while the block runs;
- in the realtime FIFO scheduling class (priority 10) where the user may ask for it (root
  or ``CAP_SYS_NICE``), else at ``nice -10`` where allowed;
- with its garbage collector off.

Run as a plain ``franky-sim``, it overran its own 1 kHz loop now and then. On the 60 s
``cell_fr3_10`` its reported cycle durations showed 8 to 11 missed cycles, while each of
the driver's cycles was done in time. Run this way, it missed 0 (``docs/hardware.md``). A
drive of an hour grows its memory by what its collector would have freed.
"""

from __future__ import annotations

import contextlib
import importlib.util
import ipaddress
import os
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
    """The command that starts franky-sim's MuJoCo server on ``host`` (its console
    script's function, ``franky_sim.run_server:main``, with the collector off)."""
    if importlib.util.find_spec("franky_sim") is None:
        raise DriveError(
            "the libfranka-protocol simulator franky-sim is not installed; "
            "pip install 'rwoa[franka]'"
        )
    arguments = ["franky-sim", "-s", "mujoco", "--hostname", host]
    script = (
        "import gc, sys; gc.disable(); "
        f"sys.argv = {arguments!r}; "
        "from franky_sim.run_server import main; sys.exit(main())"
    )
    return [sys.executable, "-c", script]


def _cpus() -> tuple[set[int], set[int]] | None:
    """(the simulator's CPU, the driver's CPUs), or None with fewer than 2 CPUs."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    return {cpus[-1]}, set(cpus[:-1])


def _realtime_like(cpu: set[int] | None) -> None:
    """In the simulator's process before it starts: its CPU and a raised priority."""
    if cpu is not None:
        os.sched_setaffinity(0, cpu)
    try:  # the realtime FIFO class where allowed (root, or CAP_SYS_NICE), else nice -10
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (PermissionError, OSError, AttributeError):
        with contextlib.suppress(PermissionError, OSError):
            os.nice(-10)


@contextmanager
def protocol_simulator(host: str = "127.0.0.1", timeout_s: float = 60.0) -> Iterator[Path]:
    """Run franky-sim on ``host`` (a loopback address) for the ``with`` block; yields its
    log file. Raises :class:`~rwoa.hardware.franka.DriveError` if it does not come up."""
    if not _loopback(host):
        raise DriveError(f"the simulator runs on a loopback address only, not {host!r}")
    folder = Path(tempfile.mkdtemp(prefix="rwoa-franky-sim-"))
    log_path = folder / "franky-sim.log"
    split = _cpus()
    with open(log_path, "w") as log:
        process = subprocess.Popen(
            simulator_command(host),
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C goes to the driver, which stops the arm first
            preexec_fn=lambda: _realtime_like(None if split is None else split[0]),
        )
    previous = os.sched_getaffinity(0) if split is not None else None
    if split is not None:
        os.sched_setaffinity(0, split[1])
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
        if previous is not None:
            os.sched_setaffinity(0, previous)
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


__all__ = ["READY_LINE", "protocol_simulator", "simulator_command"]
