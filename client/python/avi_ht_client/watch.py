"""`avi-ht-watch` (or `python -m avi_ht_client`): print one hand's poses, or both hands', as they
arrive (the same arguments as the Rust `avi-ht-watch`)."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time

import iceoryx2 as iox

from .names import Landmark
from .pose import HANDS, HandPose
from .subscriber import DEFAULT_PREFIX, PoseSubscriber


def format_pose(p: HandPose, with_side: bool = False) -> str:
    side = (HANDS[p.hand_side] if p.hand_side < len(HANDS) else "?").ljust(6) if with_side else ""
    x, y, z = p.wrist_position_mm
    tip = p.landmarks_mm[Landmark.INDEX_TIP]
    latency_us = (p.publish_time_ns - p.capture_time_ns) / 1e3
    return (
        f"{side}#{p.sequence:<5} {p.mode_name():<6} wrist ({x:7.1f} {y:7.1f} {z:7.1f}) mm  "
        f"index tip ({tip[0]:7.1f} {tip[1]:7.1f} {tip[2]:7.1f})  capture->publish {latency_us:6.0f} us  "
        f"[{' '.join(p.status_names())}]"
    )


def spread(values: list[float]) -> str:
    """p50 / p99 / max of values (ms)."""
    if not values:
        return "-"
    v = sorted(values)
    at = lambda q: v[round((len(v) - 1) * q)]  # noqa: E731
    return f"p50 {at(0.5):.1f} / p99 {at(0.99):.1f} / max {v[-1]:.1f} ms"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Print AVI-HT hand poses as they arrive.")
    parser.add_argument("hand", choices=(*HANDS, "both"), help="a hand, or both (a daemon with hand = \"both\")")
    parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="the daemon's [publish] service_prefix")
    parser.add_argument("--count", type=int, help="stop after this many poses")
    parser.add_argument("--idle-timeout", type=float, default=10.0, help="stop after this many seconds without a pose")
    parser.add_argument(
        "--poll-hz", type=float,
        help="read the newest pose (latest()) this many times a second, as a render loop does, instead of "
             "waiting for each; ends with a summary of the poses' ages when read")
    args = parser.parse_args(argv)
    iox.set_log_level_from_env_or(iox.LogLevel.Error)
    received = reads = skipped = 0
    publish_to_read: list[float] = []
    capture_to_read: list[float] = []
    hands = HANDS if args.hand == "both" else (args.hand,)
    with contextlib.ExitStack() as stack:
        subscribers = [stack.enter_context(PoseSubscriber(h, args.prefix)) for h in hands]
        for hand, s in zip(hands, subscribers):
            print(f"waiting for {hand} hand poses on {s.name}", file=sys.stderr)
        last = time.monotonic()
        next_read = time.monotonic()
        while args.count is None or received < args.count:
            arrived: list[HandPose] = []
            if args.poll_hz is None and len(subscribers) == 1:
                arrived += filter(None, [subscribers[0].wait(0.2)])
            elif args.poll_hz is None:
                # Woken by the left hand's event (a daemon tracking both publishes both every
                # frame), or after 5 ms for a right hand published alone; then both drained.
                arrived += filter(None, [subscribers[0].wait(0.005)])
                for s in subscribers:
                    while (p := s.try_receive()) is not None:
                        arrived.append(p)
            else:
                next_read += 1.0 / args.poll_hz
                time.sleep(max(0.0, next_read - time.monotonic()))
                reads += 1
                for s in subscribers:
                    newest = s.latest()
                    if newest is not None:
                        now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
                        pose, n = newest
                        skipped += n
                        publish_to_read.append((now - pose.publish_time_ns) / 1e6)
                        capture_to_read.append((now - pose.capture_time_ns) / 1e6)
                        arrived.append(pose)
            if not arrived:
                if time.monotonic() - last > args.idle_timeout:
                    print(f"no pose for {args.idle_timeout:.0f} s", file=sys.stderr)
                    break
                continue
            last = time.monotonic()
            for pose in arrived[:None if args.count is None else args.count - received]:
                received += 1
                print(format_pose(pose, len(subscribers) > 1), flush=True)
    if args.poll_hz is not None:
        print(f"summary: {reads} reads at {args.poll_hz:g} Hz, {received} new poses ({skipped} skipped), "
              f"publish->read {spread(publish_to_read)}, capture->read {spread(capture_to_read)}", flush=True)
    return 0
