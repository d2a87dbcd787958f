"""``rwoa learn-ds``: fit a stable DS to demonstrations and save it (``rwoa.ds.learn``)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from rwoa.cli._common import Subparsers
from rwoa.errors import InvalidInput


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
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
    from rwoa.ds.seds import SEDS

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
    if isinstance(model, SEDS):  # method == "seds"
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
