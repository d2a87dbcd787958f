"""``rwoa bench``: the benchmarks, one module per benchmark, listed in :data:`BENCHES` in
the order ``rwoa bench --help`` shows (a benchmark is added as a command is)."""

from __future__ import annotations

from rwoa.cli._common import Command, Subparsers
from rwoa.cli.bench import latency, oracle, suite

BENCHES: tuple[Command, ...] = (latency, suite, oracle)


def add_parser(subparsers: Subparsers) -> None:
    bench = subparsers.add_parser(
        "bench",
        help="benchmarks (latency, randomized suite)",
        description="Benchmarks: controller latency, randomized suite.",
    )
    benches = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    for benchmark in BENCHES:
        benchmark.add_parser(benches)
