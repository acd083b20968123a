"""Subscribing to one hand's poses over iceoryx2 in this user's private domain, with the
service settings of client/src/service.rs (the first process to create a service fixes them, so
every subscriber asks for exactly these)."""

from __future__ import annotations

import ctypes
import os
import stat

import iceoryx2 as iox

from .pose import HANDS, LAYOUT_VERSION, HandPose

DEFAULT_PREFIX = "headset"
HISTORY_SIZE = 1
SUBSCRIBER_MAX_BUFFER_SIZE = 8
MAX_SUBSCRIBERS = 16
MAX_PUBLISHERS = 1
MAX_NODES = 20
MAX_LISTENERS = 16
MAX_NOTIFIERS = 2


class LayoutError(RuntimeError):
    """The service carries another payload layout (a daemon or subscriber of another release)."""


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
        try:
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
        except Exception as e:
            if "IncompatibleTypes" in repr(e) + str(e):
                raise LayoutError(
                    f"{self.name} carries another payload layout than this client's (version {LAYOUT_VERSION}, "
                    f"{ctypes.sizeof(HandPose)} bytes): is the daemon, or a subscriber that created the service, "
                    'of another release? (docs/ipc.md, "Layout versions")'
                ) from e
            raise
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

    def receive(self) -> HandPose | None:
        """The same as try_receive(): every pose in order."""
        return self.try_receive()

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
