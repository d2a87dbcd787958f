"""``rwoa bench oracle``: an offline trajectory search per suite scenario, feasible or
unknown (``rwoa.bench.oracle_run``); its search options are also ``bench suite --oracle``'s."""

from __future__ import annotations

import argparse
from typing import Any

from rwoa.cli._common import Subparsers, add_family_option, output_dir


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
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
    add_family_option(p)
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_bench_oracle)


def oracle_params(args: argparse.Namespace) -> Any:
    """The oracle's search parameters from ``--budget-s``."""
    from rwoa.bench.oracle import OracleParams

    return OracleParams(budget_s=args.budget_s)


def cmd_bench_oracle(args: argparse.Namespace) -> int:
    from rwoa.bench.oracle_report import print_oracle
    from rwoa.bench.oracle_run import run_oracle
    from rwoa.bench.suite_config import SuiteConfig

    output_dir(args.out)
    report = run_oracle(
        args.scenarios,
        args.seed,
        args.out,
        params=oracle_params(args),
        config=SuiteConfig(family=args.family),
        backend=args.backend,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print_oracle(report)
    return 0
