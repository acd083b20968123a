"""`avi-ht-watch` (or `python -m avi_ht_client`): print one hand's poses as they arrive."""

from __future__ import annotations

import argparse
import sys
import time

import iceoryx2 as iox

from .names import Landmark
from .pose import HANDS, HandPose
from .subscriber import DEFAULT_PREFIX, PoseSubscriber


def format_pose(p: HandPose) -> str:
    x, y, z = p.wrist_position_mm
    tip = p.landmarks_mm[Landmark.INDEX_TIP]
    latency_us = (p.publish_time_ns - p.capture_time_ns) / 1e3
    return (
        f"#{p.sequence:<5} {p.mode_name():<6} wrist ({x:7.1f} {y:7.1f} {z:7.1f}) mm  "
        f"index tip ({tip[0]:7.1f} {tip[1]:7.1f} {tip[2]:7.1f})  capture->publish {latency_us:6.0f} us  "
        f"[{' '.join(p.status_names())}]"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Print AVI-HT hand poses as they arrive.")
    parser.add_argument("hand", choices=HANDS)
    parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="the daemon's [publish] service_prefix")
    parser.add_argument("--count", type=int, help="stop after this many poses")
    parser.add_argument("--idle-timeout", type=float, default=10.0, help="stop after this many seconds without a pose")
    args = parser.parse_args(argv)
    iox.set_log_level_from_env_or(iox.LogLevel.Error)
    received = 0
    with PoseSubscriber(args.hand, args.prefix) as poses:
        print(f"waiting for {args.hand} hand poses on {poses.name}", file=sys.stderr)
        last = time.monotonic()
        while args.count is None or received < args.count:
            pose = poses.wait(0.2)
            if pose is None:
                if time.monotonic() - last > args.idle_timeout:
                    print(f"no pose for {args.idle_timeout:.0f} s", file=sys.stderr)
                    break
                continue
            last = time.monotonic()
            received += 1
            print(format_pose(pose), flush=True)
    return 0


