"""Publish obstacle poses to ``rwoa drive --obstacles ENDPOINT``: what a perception or
motion-capture process sends, here a scenario's obstacle motions.

Each message is one observation in the feed's schema (docs/hardware.md): which obstacle,
when it was measured (Unix time), where, and optionally its velocity. The publisher
waits for the drive to subscribe (a ZeroMQ XPUB socket sees the subscription), publishes
the obstacles at their start poses while the arm moves to its start, then plays their
motions from ``--start-after`` seconds after the subscription.

    python examples/franka_obstacle_feed.py paper_fr3 --endpoint tcp://127.0.0.1:5557 &
    rwoa drive paper_fr3 --simulate --method rwoa --obstacles tcp://127.0.0.1:5557 --out runs/feed

With ``--headless`` it also subscribes itself (rwoa's own NetworkFeed) for
``--seconds`` and prints how many messages came through.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rwoa.hardware.feeds import SCHEMA, NetworkFeed, track_names
from rwoa.scenario_run import load


def message(name: str, measured_unix_s: float, state, moving: bool) -> bytes:
    """One observation in the feed's schema (``rwoa.observation/1``)."""
    velocity = state.linear_velocity if moving else np.zeros(3)
    return json.dumps(
        {
            "schema": SCHEMA,
            "id": name,
            "t": measured_unix_s,
            "center": np.asarray(state.center).tolist(),
            "linear_velocity": np.asarray(velocity).tolist(),
        }
    ).encode()


def publish(scenario: str, endpoint: str, rate_hz: float, start_after_s: float, seconds: float,
            subscriber: NetworkFeed | None = None) -> int:  # fmt: skip
    import zmq

    loaded = load(scenario)
    names = track_names(loaded.obstacles, list(loaded.obstacle_names) or None)
    if endpoint.startswith("ipc://"):  # a Unix socket: its folder must exist
        Path(endpoint.removeprefix("ipc://")).parent.mkdir(parents=True, exist_ok=True)
    socket = zmq.Context.instance().socket(zmq.XPUB)
    socket.bind(endpoint)
    if subscriber is not None:
        subscriber.start(time.time())
    socket.recv()  # a subscription: the drive's loop opened its feed
    subscribed = time.time()
    sent = 0
    while time.time() < subscribed + seconds:
        now = time.time()
        t = now - subscribed - start_after_s
        for name, obstacle in zip(names, loaded.obstacles, strict=True):
            state = obstacle.motion.state(max(t, 0.0))
            socket.send(message(name, now, state, moving=t >= 0.0))
            sent += 1
        if subscriber is not None:
            while subscriber.poll(time.time() - subscriber.origin_unix_s):
                pass
        time.sleep(1.0 / rate_hz)
    socket.close(0)
    return sent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="paper_fr3")
    parser.add_argument("--endpoint", default="tcp://127.0.0.1:5557")
    parser.add_argument("--rate", type=float, default=100.0, help="messages per obstacle [Hz]")
    parser.add_argument("--start-after", type=float, default=3.0, help="[s] after subscribing")
    parser.add_argument("--seconds", type=float, default=60.0, help="how long to publish [s]")
    parser.add_argument("--headless", action="store_true", help="subscribe too, then report")
    args = parser.parse_args()
    subscriber = None
    if args.headless:
        names = track_names(load(args.scenario).obstacles, list(load(args.scenario).obstacle_names))
        subscriber = NetworkFeed(args.endpoint, names, max_messages_per_poll=64)
    sent = publish(args.scenario, args.endpoint, args.rate, args.start_after, args.seconds,
                   subscriber)  # fmt: skip
    if subscriber is not None:
        stats = subscriber.stats.to_dict()
        print(f"sent {sent} messages; received {stats['received']}, accepted {stats['accepted']}")
        subscriber.close()


if __name__ == "__main__":
    main()
