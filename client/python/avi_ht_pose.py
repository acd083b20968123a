"""Receive AVI-HT hand poses from avi-htd in Python, with the `iceoryx2` package (PyPI, 0.10.0).

    python client/python/avi_ht_pose.py right            # print poses as they arrive
    python client/python/avi_ht_pose.py left --prefix headset --count 100

Or from code:

    from avi_ht_pose import PoseSubscriber
    with PoseSubscriber("right") as poses:
        pose = poses.wait(0.1)   # a HandPose, or None after 100 ms
        if pose is not None:
            print(pose.sequence, list(pose.wrist_position_mm))

The payload is `HandPose` below, a ctypes mirror of the Rust `avi_ht_client::HandPose`
(docs/ipc.md); the service settings are the ones in client/src/service.rs. Both must stay in
step with the Rust side: iceoryx2 refuses a subscriber whose type name, size or alignment
differ, and tests/python/test_ipc.py checks the field offsets against docs/ipc.md.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import stat
import sys
import time

import iceoryx2 as iox

LAYOUT_VERSION = 1
NUM_DOFS = 22
NUM_LANDMARKS = 21
NUM_SENSORS = 12
DEFAULT_PREFIX = "headset"

# Service settings (client/src/service.rs `settings`): the first process to create a service
# fixes them, so every subscriber asks for exactly these.
HISTORY_SIZE = 1
SUBSCRIBER_MAX_BUFFER_SIZE = 8
MAX_SUBSCRIBERS = 16
MAX_PUBLISHERS = 1
MAX_NODES = 20
MAX_LISTENERS = 16
MAX_NOTIFIERS = 2


class Status:
    """Bits of HandPose.status (docs/ipc.md)."""

    WRIST_VALID = 1 << 0
    FINGERS_VALID = 1 << 1
    HAND_PRESENT = 1 << 2
    GLOVE_MISSING = 1 << 3
    LEFT_CAMERA_MISSING = 1 << 4
    RIGHT_CAMERA_MISSING = 1 << 5
    DEGRADED = 1 << 6
    REACQUIRING = 1 << 7
    IMU_GAP_BRIDGED = 1 << 8
    IMU_SENSOR_MISSING = 1 << 9
    CLOCK_SETTLING = 1 << 10
    HEAD_GRAVITY_MISSING = 1 << 11

    NAMES = {
        WRIST_VALID: "wrist",
        FINGERS_VALID: "fingers",
        HAND_PRESENT: "hand",
        GLOVE_MISSING: "no-glove",
        LEFT_CAMERA_MISSING: "no-left-cam",
        RIGHT_CAMERA_MISSING: "no-right-cam",
        DEGRADED: "degraded",
        REACQUIRING: "acquiring",
        IMU_GAP_BRIDGED: "imu-gap",
        IMU_SENSOR_MISSING: "imu-sensor-missing",
        CLOCK_SETTLING: "clock-settling",
        HEAD_GRAVITY_MISSING: "no-head-gravity",
    }


FUSION_MODES = ("avi-ht", "vision", "imu", "ekf")
HANDS = ("left", "right")


class HandPose(ctypes.Structure):
    """One pose, docs/ipc.md. Host CLOCK_MONOTONIC ns, mm, rad; the rig is the headset frame."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("capture_time_ns", ctypes.c_uint64),
        ("receive_time_ns", ctypes.c_uint64),
        ("publish_time_ns", ctypes.c_uint64),
        ("layout_version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("hand_side", ctypes.c_uint8),
        ("fusion_mode", ctypes.c_uint8),
        ("imu_valid_mask", ctypes.c_uint16),
        ("hand_present", ctypes.c_float),
        ("wrist_rotation_xyzw", ctypes.c_float * 4),
        ("wrist_position_mm", ctypes.c_float * 3),
        ("joint_angles_rad", ctypes.c_float * NUM_DOFS),
        ("landmarks_mm", (ctypes.c_float * 3) * NUM_LANDMARKS),
        ("landmark_sigma_mm", ctypes.c_float * NUM_LANDMARKS),
        ("imu_importance", ctypes.c_float * NUM_SENSORS),
        ("dropped_frames", ctypes.c_uint32),
        ("cameras_used_mask", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        # The Rust type's #[type_name]; iceoryx2 matches publishers and subscribers by it.
        return "AviHtHandPose"

    def status_names(self) -> list[str]:
        return [name for bit, name in Status.NAMES.items() if self.status & bit]

    def mode_name(self) -> str:
        return FUSION_MODES[self.fusion_mode] if self.fusion_mode < len(FUSION_MODES) else "?"


def pose_service_name(prefix: str, hand: str) -> str:
    if hand not in HANDS:
        raise ValueError(f"hand must be 'left' or 'right', not {hand!r}")
    return f"avi-ht/{prefix}/{hand}/pose"


# The private domain (client/src/domain.rs, docs/ipc.md "Who can reach the poses"): the same
# directory, token and prefix as the daemon, so only this user's processes meet there.
DOMAIN_DIR_ENV = "AVI_HT_IPC_DIR"
DOMAIN_TOKEN_FILE = "domain"
DOMAIN_TOKEN_HEX_LEN = 16


class DomainError(RuntimeError):
    """The private IPC domain cannot be used (its directory or token is not this user's alone)."""


def domain_dir() -> str:
    explicit = os.environ.get(DOMAIN_DIR_ENV)
    if explicit:
        return explicit
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return os.path.join(runtime, "avi-ht")
    return f"/tmp/avi-ht-{os.geteuid()}"


def _check_private(path: str, want_dir: bool) -> None:
    st = os.lstat(path)
    kind_ok = stat.S_ISDIR(st.st_mode) if want_dir else stat.S_ISREG(st.st_mode)
    if not kind_ok:
        raise DomainError(f"{path} is not a {'directory' if want_dir else 'regular file'}")
    if st.st_uid != os.geteuid():
        raise DomainError(f"{path} belongs to uid {st.st_uid}, not {os.geteuid()}")
    if st.st_mode & 0o077:
        raise DomainError(f"{path} has mode {st.st_mode & 0o777:o}; others may use it")


def domain_config(directory: str | None = None):
    """(iceoryx2 config, shared-memory prefix) of this user's private domain, set up on first use
    (like the Rust client)."""
    directory = directory or domain_dir()
    try:
        os.mkdir(directory, 0o700)
    except FileExistsError:
        pass
    _check_private(directory, True)
    token_path = os.path.join(directory, DOMAIN_TOKEN_FILE)
    if not os.path.exists(token_path):
        temporary = os.path.join(directory, f".{DOMAIN_TOKEN_FILE}.{os.getpid()}")
        fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(os.urandom(DOMAIN_TOKEN_HEX_LEN // 2).hex())
        try:
            os.link(temporary, token_path)
        except FileExistsError:
            pass
        finally:
            os.unlink(temporary)
    _check_private(token_path, False)
    with open(token_path) as f:
        token = f.read().strip()
    if len(token) != DOMAIN_TOKEN_HEX_LEN or any(c not in "0123456789abcdefABCDEF" for c in token):
        raise DomainError(f"{token_path} does not hold {DOMAIN_TOKEN_HEX_LEN} hex digits")
    prefix = f"avht{token}_"
    config = iox.config.default()
    config.global_cfg.prefix = iox.FileName.new(prefix)
    config.global_cfg.root_path = iox.Path.new(os.path.join(directory, "iceoryx2") + "/")
    config.global_cfg.creation_timeout = iox.Duration.from_secs(1)
    return config, prefix


def _restrict_management_segment(prefix: str) -> None:
    """iceoryx2 makes the domain's management segment world-writable; ours is this user's only."""
    for name in os.listdir("/dev/shm"):
        if name.startswith(prefix) and name.endswith("global_mgmt"):
            path = os.path.join("/dev/shm", name)
            st = os.lstat(path)
            if st.st_uid != os.geteuid():
                raise DomainError(f"{path} belongs to uid {st.st_uid}: another user knows this domain's token")
            if st.st_mode & 0o077:
                os.chmod(path, 0o600)


class PoseSubscriber:
    """Subscribes to one hand's poses; works before the daemon starts (it joins the service)."""

    def __init__(self, hand: str, prefix: str = DEFAULT_PREFIX):
        self.name = pose_service_name(prefix, hand)
        config, shm_prefix = domain_config()
        self._node = (
            iox.NodeBuilder.new()
            .name(iox.NodeName.new("avi-ht-python-subscriber"))
            .config(config)
            # The host application owns its signals (Ctrl-C stays a KeyboardInterrupt).
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )
        _restrict_management_segment(shm_prefix)
        service_name = iox.ServiceName.new(self.name)
        pose_service = (
            self._node.service_builder(service_name)
            .publish_subscribe(HandPose)
            .history_size(HISTORY_SIZE)
            .subscriber_max_buffer_size(SUBSCRIBER_MAX_BUFFER_SIZE)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_PUBLISHERS)
            .max_nodes(MAX_NODES)
            .enable_safe_overflow(True)
            .open_or_create()
        )
        event_service = (
            self._node.service_builder(service_name)
            .event()
            .max_listeners(MAX_LISTENERS)
            .max_notifiers(MAX_NOTIFIERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
        )
        self._subscriber = pose_service.subscriber_builder().create()
        self._listener = event_service.listener_builder().create()

    def try_receive(self) -> HandPose | None:
        """The oldest unread pose (a copy), or None. Poses of another layout version are skipped."""
        while True:
            sample = self._subscriber.receive()
            if sample is None:
                return None
            pose = HandPose.from_buffer_copy(sample.payload().contents)
            # Hand the shared-memory slot back now rather than whenever the GC runs.
            sample.delete()
            if pose.layout_version == LAYOUT_VERSION:
                return pose

    def latest(self) -> tuple[HandPose, int] | None:
        """(the newest unread pose, how many older unread ones it skipped), or None. A render loop
        that reads the hand once per frame wants this: the oldest buffered pose can be eight
        camera frames old."""
        newest, skipped = None, -1
        while True:
            pose = self.try_receive()
            if pose is None:
                return None if newest is None else (newest, skipped)
            newest, skipped = pose, skipped + 1

    def wait(self, timeout_s: float) -> HandPose | None:
        """Sleeps until the daemon signals a pose or timeout_s passes; then the oldest unread pose.
        A signal that interrupts the sleep ends it early."""
        pose = self.try_receive()
        if pose is not None:
            return pose
        try:
            self._listener.timed_wait(iox.Duration.from_secs_f64(timeout_s))
        except iox.ListenerWaitError as e:
            # A signal woke the sleep (SIGCONT after a debugger or a suspended terminal stopped
            # the process): an early wake-up, not a failure. Ctrl-C still raises
            # KeyboardInterrupt: Python runs its handler as soon as this returns.
            if "InterruptSignal" not in repr(e) + str(e):
                raise
        return self.try_receive()

    def close(self) -> None:
        # Ports before the node, as iceoryx2 requires.
        self._listener.delete()
        self._subscriber.delete()

    def __enter__(self) -> PoseSubscriber:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def format_pose(p: HandPose) -> str:
    x, y, z = p.wrist_position_mm
    tip = p.landmarks_mm[1]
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


if __name__ == "__main__":
    sys.exit(main())
