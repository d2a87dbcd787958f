"""``rwoa robots``: the shipped robot models."""

from __future__ import annotations

import argparse

from rwoa.cli._common import Subparsers, print_table


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "robots",
        help="list the shipped robot models",
        description="List the robots rwoa ships (from example-robot-data).",
    )
    p.set_defaults(func=cmd_robots)


def cmd_robots(args: argparse.Namespace) -> int:
    from rwoa.robot import list_robots

    rows = [dict(zip(("name", "dof", "ee", "description"), r, strict=False)) for r in list_robots()]
    print_table(
        rows, [("name", "name"), ("dof", "DOF"), ("ee", "EE frame"), ("description", "description")]
    )
    return 0
