"""``rwoa scenarios``: the shipped scenario files."""

from __future__ import annotations

import argparse

from rwoa.cli._common import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "scenarios",
        help="list the shipped scenario files",
        description="List the scenario files shipped with rwoa.",
    )
    p.set_defaults(func=cmd_scenarios)


def cmd_scenarios(args: argparse.Namespace) -> int:
    from rwoa.sim.scenario import list_scenarios, scenario_path

    for name in list_scenarios():
        print(f"{name:24s} {scenario_path(name)}")
    return 0
