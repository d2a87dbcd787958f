"""Run by tests/test_drive.py inside a private network namespace: start franky-sim on
127.0.0.1, move the FR3 to each configuration given on the command line (a JSON list of
7-vectors) with the drive's own loop, and print, for each, the reported joints and the
robot's O_T_EE (column-major) as one JSON line."""

from __future__ import annotations

import json
import sys

import numpy as np

from rwoa.control import make_controller
from rwoa.ds import LinearDS
from rwoa.hardware.feeds import ScriptedFeed
from rwoa.hardware.franka import connect, run_motion
from rwoa.hardware.loop import DriveLoop
from rwoa.hardware.shaping import CommandShaper
from rwoa.hardware.simulator import protocol_simulator
from rwoa.robot import load_robot
from rwoa.robot.robots import FRANKA_LIMITS
from rwoa.tracking import TrackedController, Tracker


def main() -> None:
    configurations = json.loads(sys.argv[1])
    robot = load_robot("fr3")
    limits = FRANKA_LIMITS["fr3"]
    results = []
    with protocol_simulator("127.0.0.1"):
        connection = connect("127.0.0.1", "ignore")
        for q in configurations:
            q = np.array(q, dtype=float)
            controller = make_controller("none", robot, LinearDS(robot.ee_position(q)))
            loop = DriveLoop(
                TrackedController(controller, Tracker({})),
                ScriptedFeed([]),
                q,
                0.05,
                CommandShaper(limits.dq_max, limits.ddq_max, limits.dddq_max),
            )
            run_motion(connection, loop, robot, "127.0.0.1")
            state = connection.read_once()
            results.append(
                {
                    "target": q.tolist(),
                    "q": list(state.q),
                    "O_T_EE": list(state.O_T_EE),
                    "stop": loop.stop_reason,
                    "error": loop.error,
                }
            )
    print(json.dumps(results))


if __name__ == "__main__":
    main()
