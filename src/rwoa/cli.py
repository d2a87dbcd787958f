"""The ``rwoa`` command line: a thin layer over the library.

User mistakes (bad files, bad values) print one line ``rwoa: error: ...`` and exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rwoa.errors import InvalidInput, RwoaError
from rwoa.methods import PAPER_METHODS, method_names

METHOD_CHOICES = method_names()


def _print_table(rows: list[dict[str, Any]], columns: list[tuple[str, str]]) -> None:
    header = [title for _, title in columns]
    cells = [[_cell(row.get(key)) for key, _ in columns] for row in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for c in cells:
        print("  ".join(v.ljust(w) for v, w in zip(c, widths, strict=True)))


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4f}"
    return str(value)


OUTCOME_COLUMNS = [
    ("method", "method"),
    ("ee_collision", "EE collides"),
    ("body_collision", "body collides"),
    ("min_ee_clearance_m", "min EE clearance [m]"),
    ("min_body_clearance_m", "min body clearance [m]"),
    ("reached", "reached"),
    ("final_position_error_m", "final pos err [m]"),
    ("time_to_target_s", "time to target [s]"),
]


def _output_dir(value: str, option: str = "--out") -> Path:
    """``value`` as a directory to write into, created now (before any simulation), or an
    InvalidInput naming ``option`` when it is a file or lies under one."""
    path = Path(value)
    for parent in (path, *path.parents):
        if parent.exists() and not parent.is_dir():
            where = "is a file" if parent == path else f"lies under the file {parent}"
            raise InvalidInput(option, value, f"a directory path (it {where})")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInput(option, value, f"a directory that can be created ({exc})") from None
    return path


def _output_file(value: str, option: str) -> Path:
    """``value`` as a file to write: not a directory, its folder created now."""
    path = Path(value)
    if path.is_dir():
        raise InvalidInput(option, value, "a file path (it is a directory)")
    _output_dir(str(path.parent), option)
    return path


def _faults(args: argparse.Namespace, base: Any = None) -> Any:
    """The ``--fault KEY=VALUE`` options applied over ``base`` (a scenario's faults), or
    ``base`` itself without any."""
    if not args.fault:
        return base
    from rwoa.faults import faults_from_pairs

    return faults_from_pairs(args.fault, base)


# --- subcommands ---------------------------------------------------------------------------
def cmd_robots(args: argparse.Namespace) -> int:
    from rwoa.robot import list_robots

    rows = [dict(zip(("name", "dof", "ee", "description"), r, strict=False)) for r in list_robots()]
    _print_table(
        rows, [("name", "name"), ("dof", "DOF"), ("ee", "EE frame"), ("description", "description")]
    )
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from rwoa.sim.scenario import list_scenarios, scenario_path

    for name in list_scenarios():
        print(f"{name:24s} {scenario_path(name)}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from rwoa.scenario_run import load, run_scenario

    _output_dir(args.out)
    scenario = load(args.scenario)
    window = None
    if args.view:
        from rwoa.replay.live import start_view

        window = start_view()
    try:
        result = run_scenario(
            scenario,
            args.method,
            args.sim,
            out_dir=args.out,
            progress=False if args.no_progress else None,
            plots=not args.no_plots,
            faults=_faults(args, scenario.faults),
            replay=not args.no_replay,
            view=window,
        )
    finally:
        if window is not None:
            from rwoa.replay.live import stop_view

            stop_view(window, wait=sys.stdin.isatty())
    _print_table([result.metrics], OUTCOME_COLUMNS)
    extra = "" if args.no_replay else " and replay.html"
    print(f"wrote {Path(args.out) / 'metrics.json'}, trajectory.npz{extra}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from rwoa.replay.outputs import replay_command

    for line in replay_command(args.run_dir, args.out, args.video, args.gif, args.fps):
        print(line)
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    from rwoa.paper_experiment import run_paper, sweep_paper
    from rwoa.scenario_run import load

    _output_dir(args.out)
    scenario = load(args.scenario)
    faults = _faults(args, scenario.faults)
    sims = ["mujoco", "kinematic"] if args.sim == "both" else [args.sim]
    methods = list(PAPER_METHODS)
    for name in (m.strip() for m in (args.also or "").split(",")):
        if name and name not in METHOD_CHOICES:
            raise InvalidInput("--also", name, f"one of {list(METHOD_CHOICES)}")
        if name and name not in methods:
            methods.append(name)
    ok = True
    for sim in sims:
        out = Path(args.out) if len(sims) == 1 else Path(args.out) / sim
        progress = False if args.no_progress else None
        summary = run_paper(
            out, scenario, sim, methods, progress=progress, faults=faults,
            replay=not args.no_replay,
        )  # fmt: skip
        print(f"\nSection VI ({summary['scenario']}, {sim}):")
        _print_table(list(summary["methods"].values()), OUTCOME_COLUMNS)
        outcome = summary["outcome"]
        print("paper outcome holds: " + ", ".join(f"{m}: {_cell(v)}" for m, v in outcome.items()))
        if summary["success"]:
            print(
                "collision-free and reached: "
                + ", ".join(f"{m}: {_cell(v)}" for m, v in summary["success"].items())
            )
        page = "" if args.no_replay else f" and {out / 'replay.html'}"
        print(f"wrote {out / 'summary.json'}, {out / 'comparison.png'}{page}")
        ok = ok and all(outcome.values())
        if args.sweep:
            sweep = sweep_paper(args.scenario, sim, offset_m=args.sweep_offset, methods=methods)
            (out / "sweep.json").write_text(json.dumps(sweep, indent=2) + "\n")
            others = "".join(
                f"; {m} collision-free and reached in {n}/{sweep['cases']}"
                for m, n in sweep["succeeded"].items()
            )
            print(
                f"start-offset sweep (+/-{args.sweep_offset} m): outcome held in "
                f"{sweep['held']}/{sweep['cases']} cases{others}; wrote {out / 'sweep.json'}"
            )
    return 0 if ok else 1


def cmd_bench_latency(args: argparse.Namespace) -> int:
    from rwoa.bench.latency import latency_benchmark, print_latency

    try:
        counts = [int(v) for v in args.obstacles.split(",") if v.strip()]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise InvalidInput("--obstacles", args.obstacles, "comma-separated obstacle counts >= 1")
    _output_file(args.json, "--json")
    if args.plot is not None:
        _output_file(args.plot, "--plot")
    result = latency_benchmark(
        args.robot,
        counts,
        steps=args.steps,
        warmup=args.warmup,
        method=args.method,
        json_path=args.json,
        plot_path=args.plot,
        seed=args.seed,
    )
    print_latency(result)
    return 0


def _add_family_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--family",
        choices=("default", "human"),
        default="default",
        help="scenario family: default (ellipsoids at 0.1-2 m/s) or human (torsos and hands "
        "at ISO/TS 15066 speeds that pass, stop, turn or linger; rwoa.bench.human)",
    )


def _oracle_params(args: argparse.Namespace) -> Any:
    from rwoa.bench.oracle import OracleParams

    return OracleParams(budget_s=args.budget_s)


def cmd_bench_oracle(args: argparse.Namespace) -> int:
    from rwoa.bench.oracle_report import print_oracle
    from rwoa.bench.oracle_run import run_oracle
    from rwoa.bench.suite_config import SuiteConfig

    _output_dir(args.out)
    report = run_oracle(
        args.scenarios,
        args.seed,
        args.out,
        params=_oracle_params(args),
        config=SuiteConfig(family=args.family),
        backend=args.backend,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print_oracle(report)
    return 0


def cmd_bench_suite(args: argparse.Namespace) -> int:
    from rwoa.bench.report import print_report
    from rwoa.bench.suite import run_suite

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in METHOD_CHOICES:
            raise RwoaError(f"--methods: unknown method {m!r}; allowed: {METHOD_CHOICES}")
    _output_dir(args.out)
    report = run_suite(
        args.scenarios,
        args.seed,
        methods,
        args.out,
        backend=args.backend,
        workers=args.workers,
        simulator=args.sim,
        progress=not args.no_progress,
        quick=args.quick,
        faults=_faults(args),
        oracle=_oracle_params(args) if args.oracle else None,
        family=args.family,
    )
    print_report(report)
    return 0


def learn_ds_command(
    demos: str,
    components: int | None,
    out: str,
    objective: str | None = None,
    dt: float | None = None,
    plot: str | None = None,
    seed: int = 0,
    method: str | None = None,
) -> dict[str, Any]:
    """``rwoa learn-ds``: fit a learner to a demonstration file, save it, return a summary.

    ``method`` None is SEDS when a SEDS option (``components``, ``objective``) is given,
    else the default learner (:data:`rwoa.ds.learn.DEFAULT_METHOD`).
    """
    from rwoa.ds.demos import estimate_velocities, load_demonstrations, reproduction_errors
    from rwoa.ds.learn import DEFAULT_METHOD, fit_ds

    seds_options = {"n_components": components, "objective": objective, "seed": seed}
    if method is None:
        method = "seds" if components is not None or objective is not None else DEFAULT_METHOD
    options = {k: v for k, v in seds_options.items() if v is not None} if method == "seds" else {}
    if method != "seds" and (components is not None or objective is not None):
        raise InvalidInput("--components/--objective", (components, objective), "SEDS only")
    demonstrations = load_demonstrations(demos)
    step = dt if dt is not None else demonstrations.dt
    if step is None:
        raise InvalidInput("dt", None, "--dt [s]: the file has sample indices, not times")
    model = fit_ds(demonstrations.trajectories, step, method, **options)
    path = model.save(out)
    velocities = [estimate_velocities(t, step) for t in demonstrations.trajectories]
    errors = reproduction_errors(
        model, demonstrations.trajectories, velocities, [step] * len(velocities)
    )
    summary = {
        "model": str(path),
        "method": method,
        "dimension": model.dimension,
        "dt": step,
        "trajectories": len(demonstrations.trajectories),
        "attractor": model.attractor.tolist(),
        **{name: float(value) for name, value in errors._asdict().items()},
    }
    if method == "seds":
        summary["components"] = model.n_components
        summary["objective"] = model.objective
        summary["contraction_rate"] = model.contraction_rate
    keys = ("final_loss", "iterations", "layers", "targets", "final_matching_error")
    summary.update({key: model.metadata[key] for key in keys if key in model.metadata})
    if plot is not None:
        from rwoa.viz.streamlines import plot_streamlines

        summary["plot"] = str(plot_streamlines(model, demonstrations.trajectories, plot))
    return summary


def cmd_learn_ds(args: argparse.Namespace) -> int:
    summary = learn_ds_command(
        args.demos,
        args.components,
        args.out,
        args.objective,
        args.dt,
        args.plot,
        seed=args.seed,
        method=args.method,
    )
    print(json.dumps(summary, indent=2))
    return 0


FAULT_HELP = (
    "observation/actuation fault KEY=VALUE (repeatable): noise_m, delay_s, velocity_withheld, "
    "velocity_error, dropout_s, actuation_scale, actuation_lag_s, seed; the controller then "
    "sees the obstacles through the tracker (rwoa.faults)"
)


def _add_fault_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fault", action="append", default=[], metavar="KEY=VALUE", help=FAULT_HELP
    )


# --- parser ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rwoa",
        description="Real-time whole-body obstacle avoidance for redundant robot arms "
        "(DS modulation at the end effector + null-space avoidance of the body).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "robots",
        help="list the shipped robot models",
        description="List the robots rwoa ships (from example-robot-data).",
    )
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser(
        "scenarios",
        help="list the shipped scenario files",
        description="List the scenario files shipped with rwoa.",
    )
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser(
        "run",
        help="run one method on one scenario",
        description="Run one controller on a scenario in closed loop and write "
        "metrics.json, trajectory.npz and plots to --out.",
    )
    p.add_argument(
        "scenario", help="a scenario .toml file or a shipped name (see `rwoa scenarios`)"
    )
    p.add_argument(
        "--method",
        choices=METHOD_CHOICES,
        default="rwoa",
        help=f"controller: {', '.join(PAPER_METHODS)} (the paper's) or "
        + ", ".join(m for m in METHOD_CHOICES if m not in PAPER_METHODS),
    )
    p.add_argument(
        "--sim",
        choices=("mujoco", "kinematic"),
        default=None,
        help="simulator (default: the scenario's, else mujoco)",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-replay", action="store_true", help="skip the 3D replay page")
    p.add_argument(
        "--view",
        action="store_true",
        help="watch the run live in a browser (MeshCat's server; paced to real time)",
    )
    _add_fault_option(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "replay",
        help="see a run: 3D replay page, video",
        description="Write a self-contained 3D replay page (--out FILE.html, opens from "
        "disk), and/or a video rendered offscreen with MuJoCo (--video FILE.mp4, "
        "--gif FILE.gif), of a run directory (rwoa run --out DIR).",
    )
    p.add_argument("run_dir", help="a run directory with trajectory.npz")
    p.add_argument("--out", default=None, help="the replay page (.html)")
    p.add_argument("--video", default=None, help="an MP4 video (.mp4)")
    p.add_argument("--gif", default=None, help="an animated GIF (.gif)")
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frames per second of run time (page 50; MP4 30, GIF 33.3; videos >= 30)",
    )
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser(
        "paper",
        help="reproduce the paper's Section VI",
        description=f"Run {', '.join(PAPER_METHODS[:-1])} and {PAPER_METHODS[-1]} on the "
        "paper's scenario, print the "
        "outcome table, write summary.json, each run under <out>/<method>/ and "
        "a side-by-side figure. Exit code 1 if the paper's outcome does not hold.",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--scenario",
        default="paper",
        help="scenario (default: paper; paper_talos for the Talos arm + torso)",
    )
    p.add_argument(
        "--sim",
        choices=("mujoco", "kinematic", "both"),
        default="mujoco",
        help="simulator (both: run in each, outputs in <out>/<sim>/)",
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="also shift the obstacles' starts and report how often the outcome holds",
    )
    p.add_argument("--sweep-offset", type=float, default=0.05, help="sweep range [m] (0.05)")
    p.add_argument(
        "--also",
        default="",
        help="comma-separated methods to run beside the paper's (e.g. predictive); "
        "reported as collision-free and reached, not in the paper's outcome",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.add_argument("--no-replay", action="store_true", help="skip the 3D replay page")
    _add_fault_option(p)
    p.set_defaults(func=cmd_paper)

    bench = sub.add_parser(
        "bench",
        help="benchmarks (latency, randomized suite)",
        description="Benchmarks: controller latency, randomized suite.",
    )
    bsub = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    p = bsub.add_parser(
        "latency",
        help="controller step time vs number of obstacles",
        description="Time the full controller step (median, p99, max after "
        "warm-up) for several obstacle counts; write JSON and a log-log plot.",
    )
    p.add_argument("--robot", default="panda", help="robot name (default panda)")
    p.add_argument("--obstacles", default="1,2,5,10,20,50,100", help="comma-separated counts")
    p.add_argument("--steps", type=int, default=2000, help="timed steps per count (>= 2000)")
    p.add_argument("--warmup", type=int, default=200, help="untimed warm-up steps")
    p.add_argument("--method", choices=METHOD_CHOICES, default="rwoa", help="controller")
    p.add_argument("--seed", type=int, default=0, help="seed of the obstacle layout")
    p.add_argument("--json", required=True, help="output JSON file")
    p.add_argument("--plot", default=None, help="log-log PNG (default: next to the JSON)")
    p.set_defaults(func=cmd_bench_latency)

    p = bsub.add_parser(
        "suite",
        help="randomized moving-obstacle scenarios, several methods",
        description="Seeded random Panda scenarios, each method in MuJoCo; "
        "writes results.csv, report.md and plots.",
    )
    p.add_argument("--scenarios", type=int, default=200, help="number of scenarios")
    p.add_argument("--seed", type=int, default=0, help="seed (same seed, same scenarios)")
    p.add_argument("--methods", default=",".join(METHOD_CHOICES), help="comma-separated methods")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local processes (default) or a Ray cluster (pip install rwoa[ray])",
    )
    p.add_argument("--workers", type=int, default=None, help="parallel workers (default: CPUs)")
    p.add_argument("--sim", choices=("mujoco", "kinematic"), default="mujoco", help="simulator")
    p.add_argument("--quick", action="store_true", help="short episodes (3 s), as in CI")
    _add_family_option(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--oracle",
        action="store_true",
        help="also run the oracle (rwoa bench oracle) and add its section to report.md",
    )
    p.add_argument(
        "--budget-s", type=float, default=60.0, help="oracle search budget per scenario [s]"
    )
    _add_fault_option(p)
    p.set_defaults(func=cmd_bench_suite)

    p = bsub.add_parser(
        "oracle",
        help="offline trajectory search per suite scenario: feasible or unknown",
        description="For each suite scenario, search a joint trajectory with full knowledge "
        "of the obstacles' motion (position, velocity, acceleration limits), replay it at "
        "physics rate in the kinematic simulator, and label the scenario feasible (verified) "
        "or unknown; writes oracle.csv and oracle.json.",
    )
    p.add_argument("--scenarios", type=int, default=200, help="number of scenarios")
    p.add_argument("--seed", type=int, default=0, help="suite seed (the suite's scenarios)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--budget-s", type=float, default=60.0, help="search budget per scenario [s]")
    p.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="local processes or Ray"
    )
    p.add_argument("--workers", type=int, default=None, help="parallel workers (default: CPUs)")
    _add_family_option(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_bench_oracle)

    p = sub.add_parser(
        "learn-ds",
        help="learn a stable DS from demonstrations",
        description="Fit a stable DS (diffeomorphic by default, or SEDS) to demonstrations "
        "(CSV or NPZ) and save the model (the file names its learner).",
    )
    p.add_argument("demos", help="demonstrations: CSV (id, t, x, y[, z]) or NPZ")
    p.add_argument(
        "--method",
        choices=("diffeomorphic", "seds"),
        default=None,
        help="learner (default diffeomorphic; seds when --components or --objective is given)",
    )
    p.add_argument("--components", type=int, default=None, help="SEDS: Gaussians K (default 6)")
    p.add_argument("--out", required=True, help="output model .npz")
    p.add_argument(
        "--objective",
        choices=("likelihood", "mse"),
        default=None,
        help="SEDS objective (default likelihood)",
    )
    p.add_argument("--dt", type=float, default=None, help="sample period [s] if not in the file")
    p.add_argument("--plot", default=None, help="streamline plot PNG")
    p.add_argument("--seed", type=int, default=0, help="SEDS: seed of the EM initialization")
    p.set_defaults(func=cmd_learn_ds)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (RwoaError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"rwoa: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rwoa: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
