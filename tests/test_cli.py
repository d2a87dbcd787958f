"""CLI smoke tests: help, listings, one short run, user mistakes as one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rwoa.cli import build_parser, learn_ds_command, main
from rwoa.ds.base import CallableDS
from rwoa.ds.demos import rollout
from rwoa.ds.seds import load_seds
from rwoa.errors import InvalidInput
from rwoa.methods import PAPER_METHODS, method_names

SHORT_SCENARIO = """
name = "short"
duration_s = 0.5
control_rate_hz = 100.0
physics_rate_hz = 500.0
q0 = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]

[robot]
name = "panda"

[target]
position = [0.48, 0.1, 0.38]
orientation = "initial"

[ds]
type = "linear"
gain = 1.5

[[obstacles]]
name = "ball"
axes = [0.05, 0.05, 0.05]
margin = 1.5
[obstacles.motion]
type = "constant_velocity"
start = [0.8, 0.05, 0.4]
velocity = [-0.5, 0.0, 0.0]
"""


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rwoa.cli", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["robots"],
        ["scenarios"],
        ["run"],
        ["paper"],
        ["bench"],
        ["bench", "latency"],
        ["bench", "suite"],
        ["learn-ds"],
    ],
)
def test_every_subcommand_has_help(args: list[str], capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "usage: rwoa" in out and len(out.splitlines()) > 3


def test_robots_and_scenarios_listings(capsys: pytest.CaptureFixture[str]):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "panda" in out and "talos_left_arm" in out
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in (
        "paper",
        "paper_talos",
        "static_ee_path",
        "elbow_sweep",
        "two_sides",
        "rotating_bar",
    ):
        assert name in out


@pytest.mark.slow
def test_run_writes_metrics_trajectory_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT_SCENARIO)
    out = tmp_path / "out"
    code = main(
        [
            "run",
            str(scenario),
            "--method",
            "rwoa",
            "--sim",
            "kinematic",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "rwoa" and metrics["scenario"] == "short"
    assert metrics["duration_s"] == pytest.approx(0.5)
    with np.load(out / "trajectory.npz") as data:
        assert data["q"].shape[1] == 7 and data["obstacle_center"].shape[1:] == (1, 3)
    assert (out / "episode.png").stat().st_size > 10_000
    assert "rwoa" in capsys.readouterr().out


@pytest.mark.slow
def test_user_mistakes_are_one_line_errors(tmp_path: Path):
    result = run_cli("run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"))
    assert result.returncode == 2
    assert result.stderr.strip().startswith("rwoa: error:")
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr

    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT_SCENARIO.replace("gain = 1.5", "gain = 1.5\ncolour = 'red'"))
    result = run_cli("run", str(bad), "--out", str(tmp_path / "o"), "--sim", "kinematic")
    assert result.returncode == 2 and "colour" in result.stderr
    assert "Traceback" not in result.stderr

    result = run_cli("bench", "suite", "--methods", "rwoa,teleport", "--out", str(tmp_path))
    assert result.returncode == 2 and "teleport" in result.stderr


def test_method_choices_come_from_the_registry(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert "{" + ",".join(method_names()) + "}" in out
    args = build_parser().parse_args(["bench", "suite", "--out", "x"])
    assert args.methods == ",".join(method_names())
    with pytest.raises(SystemExit):
        main(["paper", "--help"])
    assert f"Run {', '.join(PAPER_METHODS[:-1])} and {PAPER_METHODS[-1]}" in (
        " ".join(capsys.readouterr().out.split())
    )


DT = 0.02  # [s]
TARGET_2D = np.array([0.3, -0.2])


@pytest.fixture(scope="module")
def demos_2d() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Curved 2-D demonstrations: z1' = -z1, z2' = -2 z2 + 1.5 z1^2 around TARGET_2D."""

    def curved(x: np.ndarray) -> np.ndarray:
        z = x - TARGET_2D
        return np.stack([-z[..., 0], -2.0 * z[..., 1] + 1.5 * z[..., 0] ** 2], axis=-1)

    true_ds = CallableDS(curved, TARGET_2D)
    starts = np.array([[2.0, 0.5], [1.8, -0.8], [2.2, 1.2], [1.5, 1.6]]) + TARGET_2D
    trajectories = list(rollout(true_ds, starts, DT, 400))  # 8 s: ends within 1e-3 of x*
    return trajectories, [true_ds(t) for t in trajectories]


@pytest.mark.slow
def test_learn_ds_command_writes_model_and_plot(
    tmp_path: Path,
    demos_2d: tuple[list[np.ndarray], list[np.ndarray]],
    capsys: pytest.CaptureFixture[str],
):
    trajectories, _ = demos_2d
    demos = tmp_path / "demos.npz"
    np.savez(demos, **{f"traj_{i}": t for i, t in enumerate(trajectories)})
    summary = learn_ds_command(
        str(demos),
        components=2,
        out=str(tmp_path / "model.npz"),
        objective="mse",
        dt=DT,
        plot=str(tmp_path / "streamlines.png"),
    )
    assert summary["components"] == 2 and summary["dimension"] == 2
    assert summary["dtw_distance"] < 0.05
    assert (tmp_path / "streamlines.png").stat().st_size > 10_000
    json.dumps(summary)
    model = load_seds(tmp_path / "model.npz")
    np.testing.assert_allclose(model.attractor, summary["attractor"])
    with pytest.raises(InvalidInput, match="--dt"):
        indexed = tmp_path / "indexed.csv"
        indexed.write_text("id,index,x,y\n0,0,1,1\n0,1,0,0\n")
        learn_ds_command(str(indexed), 1, str(tmp_path / "m.npz"), "mse", None, None)
    # through the command line: the summary is printed as JSON
    demos = tmp_path / "demos.npz"
    out = tmp_path / "cli_model.npz"
    argv = ["learn-ds", str(demos), "--components", "1", "--objective", "mse"]
    assert main([*argv, "--dt", str(DT), "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == str(out)


def test_bench_oracle_draws_the_family_it_is_given(tmp_path: Path):
    import csv

    from rwoa.bench.human import HUMAN_CATEGORIES

    out = tmp_path / "oracle"
    done = run_cli(
        "bench", "oracle", "--scenarios", "1", "--family", "human", "--budget-s", "1",
        "--workers", "1", "--no-progress", "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "oracle.csv").open()))
    assert [row["category"] in HUMAN_CATEGORIES for row in rows] == [True]
    assert float(rows[0]["budget_s"]) == 1.0


def test_bench_latency_tracked_times_the_tracker_with_the_step(tmp_path):
    path = tmp_path / "latency.json"
    code = main(
        ["bench", "latency", "--tracked", "--obstacles", "3", "--steps", "2000",
         "--warmup", "20", "--json", str(path)]
    )  # fmt: skip
    assert code == 0
    result = json.loads(path.read_text())
    assert result["tracked"] is True
    row = result["results"][0]
    assert row["obstacles"] == 3
    assert 0 < row["tracker_median_us"] < row["median_us"] <= row["p99_us"]
