"""``rwoa replay``: a run directory as a 3D replay page and/or a video (``rwoa.replay``)."""

from __future__ import annotations

import argparse

from rwoa.cli._common import Subparsers


def add_parser(subparsers: Subparsers) -> None:
    p = subparsers.add_parser(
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


def cmd_replay(args: argparse.Namespace) -> int:
    from rwoa.replay.outputs import replay_command

    for line in replay_command(args.run_dir, args.out, args.video, args.gif, args.fps):
        print(line)
    return 0
