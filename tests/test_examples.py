"""Every example runs as a newcomer runs it: ``python examples/NAME.py --headless``.

Each example of ``examples/`` has a case below: its extra (small) arguments and what its
output must show. A new example without a case fails ``test_every_example_has_a_case``.
The runs are end-to-end (seconds each), hence ``slow``; the checks that every example is
covered and has ``main()`` and ``--headless`` are fast.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class Case(NamedTuple):
    args: tuple[str, ...]  # after --headless; "{out}" is replaced by a scratch directory
    check: Callable[[str, Path], None]  # (stdout, out directory) -> asserts


def _check_lasa_seds(stdout: str, out: Path) -> None:
    assert re.search(r"^\s*Worm\b", stdout, re.MULTILINE), stdout
    assert "all starts converged: True" in stdout
    assert any(out.glob("*.png")) and any(out.glob("*.json"))


def _check_panda_seds_reach(stdout: str, out: Path) -> None:
    summary = json.loads(stdout)
    assert summary["reached"] and not summary["collision"]
    assert (out / "panda_reach_seds.npz").is_file()


def _check_panda_moving_obstacle(stdout: str, out: Path) -> None:
    clearance = float(re.search(r"minimum clearance (-?[\d.]+) m", stdout).group(1))
    error = float(re.search(r"distance to the target ([\d.]+) m", stdout).group(1))
    assert clearance > 0.02 and "no collision" in stdout
    assert error < 0.05


def _check_xarm7_urdf(stdout: str, out: Path) -> None:
    assert "RobotModel(name='UF_ROBOT', dof=7" in stdout
    assert "EE portion: link7;" in stdout
    moved = float(re.search(r"EE moved ([\d.]+) m", stdout).group(1))
    clearance = float(re.search(r"minimum clearance (-?[\d.]+) m", stdout).group(1))
    assert moved > 0.1 and clearance > 0.0


def _check_panda_trajectory_npz(stdout: str, out: Path) -> None:
    assert stdout.startswith("panda: 1001 samples, 1 obstacle(s)")
    recorded = re.findall(
        r"(min_\w+): metrics.json ([-+][\d.]+) m, recomputed ([-+][\d.]+)", stdout
    )
    assert [key for key, _, _ in recorded] == [
        "min_clearance_m",
        "min_ee_clearance_m",
        "min_body_clearance_m",
    ]
    for _, metrics_value, recomputed in recorded:
        assert abs(float(metrics_value) - float(recomputed)) < 2e-5
    assert ": agree" in stdout


def _check_custom_strategy(stdout: str, out: Path) -> None:
    factors = [float(f) for f in re.findall(r"speed factor ([\d.]+)", stdout)]
    assert factors[0] == 1.0 and min(factors) < 0.5, stdout  # the user's strategy brakes
    assert factors == sorted(factors, reverse=True)  # harder as the obstacle comes closer
    clearance = float(re.search(r"smallest clearance (-?[\d.]+) m", stdout).group(1))
    assert clearance > 0.0


def _check_franka_obstacle_feed(stdout: str, out: Path) -> None:
    found = re.search(r"sent (\d+) messages; received (\d+), accepted (\d+)", stdout)
    assert found, stdout
    sent, received, accepted = map(int, found.groups())
    assert sent >= 100 and accepted == received and accepted >= 0.9 * sent


CASES: dict[str, Case] = {
    "lasa_seds": Case(
        (
            "--shapes",
            "Worm",
            "--objectives",
            "likelihood",
            "--random-starts",
            "10",
            "--out",
            "{out}",
        ),
        _check_lasa_seds,
    ),
    "panda_seds_reach": Case(("--out", "{out}"), _check_panda_seds_reach),
    "panda_moving_obstacle": Case((), _check_panda_moving_obstacle),
    "xarm7_urdf": Case((), _check_xarm7_urdf),
    "panda_trajectory_npz": Case((), _check_panda_trajectory_npz),
    "custom_strategy": Case((), _check_custom_strategy),
    # a Unix socket in the scratch directory: no network at all
    "franka_obstacle_feed": Case(
        ("--endpoint", "ipc://{out}/feed.ipc", "--seconds", "1", "--start-after", "0.3"),
        _check_franka_obstacle_feed,
    ),
}

DISCOVERED = sorted(p.stem for p in EXAMPLES.glob("*.py"))


def test_every_example_has_a_case():
    missing = sorted(set(DISCOVERED) - set(CASES))
    assert not missing, f"examples without a case in tests/test_examples.py: {missing}"
    assert sorted(set(CASES) - set(DISCOVERED)) == [], "cases for examples that are gone"


@pytest.mark.parametrize("name", DISCOVERED)
def test_example_has_main_and_headless(name):
    tree = ast.parse((EXAMPLES / f"{name}.py").read_text())
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "main" in functions, f"examples/{name}.py has no main()"
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert "--headless" in strings, f"examples/{name}.py takes no --headless"


@pytest.mark.slow
@pytest.mark.parametrize("name", DISCOVERED)
def test_example_runs_headless(name, tmp_path):
    case = CASES.get(name)
    if case is None:
        pytest.fail(f"examples/{name}.py has no case in tests/test_examples.py")
    out = tmp_path / "out"
    args = [arg.replace("{out}", str(out)) for arg in case.args]
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / f"{name}.py"), "--headless", *args],
        cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"exit {result.returncode}\n{result.stdout}\n{result.stderr}"
    case.check(result.stdout, out)
