"""``rwoa bench latency``: the controller's step time against the number of obstacles
(``rwoa.bench.latency``); each option is passed on as a keyword of ``latency_benchmark``."""

from __future__ import annotations

import argparse

from rwoa.cli._common import METHOD_CHOICES, Subparsers, output_file
from rwoa.errors import InvalidInput


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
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
    p.add_argument(
        "--tracked",
        action="store_true",
        help="time the tracker plus the step (TrackedController, one observation per "
        "obstacle per step, as a feed delivers them): the cost of one drive cycle",
    )
    p.add_argument("--json", required=True, help="output JSON file")
    p.add_argument("--plot", default=None, help="log-log PNG (default: next to the JSON)")
    p.set_defaults(func=cmd_bench_latency)


def cmd_bench_latency(args: argparse.Namespace) -> int:
    from rwoa.bench.latency import latency_benchmark, print_latency

    try:
        counts = [int(v) for v in args.obstacles.split(",") if v.strip()]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise InvalidInput("--obstacles", args.obstacles, "comma-separated obstacle counts >= 1")
    output_file(args.json, "--json")
    if args.plot is not None:
        output_file(args.plot, "--plot")
    result = latency_benchmark(
        args.robot,
        counts,
        steps=args.steps,
        warmup=args.warmup,
        method=args.method,
        json_path=args.json,
        plot_path=args.plot,
        seed=args.seed,
        tracked=args.tracked,
    )
    print_latency(result)
    return 0
