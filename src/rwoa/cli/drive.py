"""``rwoa drive``: a scenario on a Franka arm over libfranka (``rwoa.hardware.drive``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rwoa.cli._common import (
    METHOD_CHOICES,
    OUTCOME_COLUMNS,
    Subparsers,
    add_scenario_argument,
    output_dir,
    print_table,
)


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
        "drive",
        help="drive a Franka arm (FR3, Panda) through a scenario over libfranka",
        description="Drive a connected Franka arm through a scenario's target and "
        "obstacles with joint-velocity control at 1 kHz (pylibfranka), and write what "
        "'rwoa run' writes, from the robot's reported joints, plus drive.json. With "
        "--simulate, the libfranka-protocol simulator franky-sim is started on the "
        "loopback address first and stopped at the end. Ctrl-C stops the arm smoothly.",
    )
    add_scenario_argument(p)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--robot-ip", metavar="HOST", help="the robot's address (FCI)")
    where.add_argument(
        "--simulate",
        nargs="?",
        const="127.0.0.1",
        metavar="LOOPBACK",
        help="start franky-sim on this loopback address (default 127.0.0.1) and drive it",
    )
    p.add_argument("--method", choices=METHOD_CHOICES, default="rwoa", help="controller")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--obstacles",
        metavar="ENDPOINT",
        default=None,
        help="take the obstacles' poses from a ZeroMQ PUB socket (tcp://HOST:PORT; the "
        "message schema is in docs/hardware.md) instead of playing the scenario's motions",
    )
    p.add_argument(
        "--every",
        type=int,
        default=None,
        metavar="K",
        help="step the controller every K-th 1 ms cycle (default: 10 for predictive, else 1)",
    )
    p.add_argument(
        "--realtime",
        choices=("enforce", "ignore"),
        default=None,
        help="libfranka's realtime config (default: ignore with --simulate, else enforce)",
    )
    p.add_argument(
        "--recover", action="store_true", help="run automatic error recovery before the motion"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-replay", action="store_true", help="skip the 3D replay page")
    p.set_defaults(func=cmd_drive)


def cmd_drive(args: argparse.Namespace) -> int:
    from rwoa.hardware.drive import DRIVE_FILE, drive

    output_dir(args.out)
    simulate = args.simulate is not None
    result = drive(
        args.scenario,
        args.method,
        args.out,
        host=args.simulate if simulate else args.robot_ip,
        simulate=simulate,
        obstacles=args.obstacles,
        every=args.every,
        realtime=args.realtime,
        recover=args.recover,
        plots=not args.no_plots,
        replay=not args.no_replay,
    )
    report = result.report
    if result.metrics is not None:
        print_table([result.metrics], OUTCOME_COLUMNS)
    period, step = report["cycle_period_ms"], report["controller_step_us"]
    print(
        f"stop: {report['stop_reason']}; cycles {report['cycles']}, missed "
        f"{report['missed_cycles']}, period median/p99/max {_ms(period)} ms, controller step "
        f"median/p99/max {_ms(step)} us, every {report['controller_every']}, feed dropped "
        f"{report['feed']['dropped_total']}"
    )
    if report["libfranka_error"]:
        print(f"rwoa: {report['libfranka_error']}")
    print(
        f"wrote {Path(args.out) / DRIVE_FILE}"
        + ("" if result.metrics is None else ", metrics.json, trajectory.npz")
    )
    return 0 if not report["libfranka_error"] and result.metrics is not None else 1


def _ms(summary: dict) -> str:
    values = [summary.get(key) for key in ("median", "p99", "max")]
    return " / ".join("-" if v is None else f"{v:.3g}" for v in values)
