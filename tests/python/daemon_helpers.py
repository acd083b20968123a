"""Shared by the Python tests that run avi-htd and read its poses."""

import time


def receive_until_exit(poses, daemon, timeout_s: float = 120.0) -> list:
    """Every pose `poses` (a PoseSubscriber) receives until the daemon process exits, and 0.3 s
    after (the last poses may still be in flight)."""
    received = []
    deadline = time.monotonic() + timeout_s
    exited_at = None
    while time.monotonic() < deadline:
        pose = poses.wait(0.05)
        while pose is not None:
            received.append(pose)
            pose = poses.try_receive()
        if exited_at is None and daemon.poll() is not None:
            exited_at = time.monotonic()
        if exited_at is not None and time.monotonic() - exited_at > 0.3:
            break
    return received
