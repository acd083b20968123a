"""The Python client package (client/python, installed into the test environment by
scripts/test) against a running avi-htd: the daemon replays a simulated session in real time and
the package receives every pose over iceoryx2 shared memory. Also holds the ctypes payload to the
table in docs/ipc.md."""

import ctypes
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from daemon_helpers import receive_until_exit

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("AVI_HT_BIN", str(ROOT / "target" / "release" / "avi-ht")))
DAEMON = BIN.parent / "avi-htd"
WATCH = Path(sys.executable).parent / "avi-ht-watch"

import avi_ht_client  # noqa: E402
from avi_ht_client import HandPose, Landmark, PoseSubscriber, Status, XrJoint, joint_locations  # noqa: E402
from avi_ht_client.watch import format_pose  # noqa: E402


def rotate(q, v):
    """v turned by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    u = (x, y, z)
    uv = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    uuv = (u[1] * uv[2] - u[2] * uv[1], u[2] * uv[0] - u[0] * uv[2], u[0] * uv[1] - u[1] * uv[0])
    return tuple(v[i] + 2 * (w * uv[i] + uuv[i]) for i in range(3))


def docs_payload_table():
    """(field, offset, size) rows of the payload table in docs/ipc.md."""
    text = (ROOT / "docs" / "ipc.md").read_text()
    rows = re.findall(r"^\| `(\w+)` \| (\d+) \| (\d+) \|", text, flags=re.M)
    return [(name, int(off), int(size)) for name, off, size in rows]


def test_ctypes_payload_matches_docs():
    rows = docs_payload_table()
    assert [r[0] for r in rows] == [f[0] for f in HandPose._fields_]
    for name, offset, size in rows:
        field = getattr(HandPose, name)
        assert (field.offset, field.size) == (offset, size), name
    assert ctypes.sizeof(HandPose) == 1400
    assert ctypes.alignment(HandPose) == 8


def test_service_name_rejects_unknown_hand():
    with pytest.raises(ValueError, match="hand must be"):
        avi_ht_client.pose_service_name("headset", "middle")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("ipc") / "session.mcap"
    subprocess.run(
        [str(BIN), "sim", "--activity", "using_screwdriver", "--subject", "5", "--duration", "3",
         "--hand", "right", "-o", str(path)],
        check=True, stdout=subprocess.DEVNULL)
    return path


def write_config(directory: Path, recording: Path) -> Path:
    models = ROOT / "models"
    config = directory / "avi-htd.toml"
    config.write_text(
        'hand = "right"\n'
        "[source]\n"
        f'kind = "replay"\nrecording = "{recording}"\npace = "realtime"\n'
        "[inference]\n"
        f'fused_model = "{models / "avi_ht_ume.onnx"}"\n'
        f'vision_model = "{models / "umetrack_vision.onnx"}"\n'
        f'imu_model = "{models / "imu_tracker.onnx"}"\n')
    return config


def test_python_subscriber_receives_every_pose_in_order(recording, tmp_path):
    prefix = f"py{os.getpid()}"
    report_path = tmp_path / "report.json"
    # Subscribe first, so that no pose is published before anyone listens.
    with PoseSubscriber("right", prefix) as poses:
        daemon = subprocess.Popen(
            [str(DAEMON), "--config", str(write_config(tmp_path, recording)),
             "--service-prefix", prefix, "--report", str(report_path)],
            env={**os.environ, "RUST_LOG": "warn"},
            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        received = receive_until_exit(poses, daemon)
        _, stderr = daemon.communicate(timeout=10)
    assert daemon.returncode == 0, stderr.decode()
    report = json.loads(report_path.read_text())
    fusion = report["fusion"]
    assert report["service"] == f"avi-ht/{prefix}/right/pose"

    # Every published pose arrived, in order, with no gaps the daemon did not account for.
    assert fusion["published"] > 150, fusion  # 3 s at 60 Hz, less at most a few stale frames
    assert len(received) == fusion["published"]
    assert [p.sequence for p in received] == list(range(len(received)))
    assert fusion["untracked_frames"] == 0, fusion
    # Each pose says how many camera frames were dropped (as stale) since the one before.
    assert sum(p.dropped_frames for p in received) == fusion["stale_frames_dropped"]
    times = [p.capture_time_ns for p in received]
    assert all(b > a for a, b in zip(times, times[1:]))

    for p in received:
        assert p.layout_version == avi_ht_client.LAYOUT_VERSION
        assert p.hand_side == 1
        if p.status & Status.GLOVE_MISSING:
            # Only while the first IMU window fills (70 ms): vision-only, and the pose says so.
            assert p.sequence < 6 and p.mode_name() == "vision" and p.status & Status.DEGRADED
        elif p.mode_name() == "imu":
            # Both cameras' frames late past cameras.timeout_ms (a loaded 2-core machine): the glove
            # alone gives a pose in between, flagged degraded with both cameras missing.
            both = Status.LEFT_CAMERA_MISSING | Status.RIGHT_CAMERA_MISSING
            assert p.status & Status.DEGRADED and p.status & both == both
        else:
            assert p.mode_name() == "avi-ht" and not p.status & Status.DEGRADED
        assert p.capture_time_ns <= p.receive_time_ns <= p.publish_time_ns
        assert list(p.reserved) == [0, 0, 0] and p.source_name() == "camera-frame"
    imu_only = [p for p in received if p.mode_name() == "imu"]
    assert len(imu_only) == fusion["imu_only_poses"] and len(imu_only) * 50 <= len(received), fusion
    tracked = [p for p in received if p.status & Status.WRIST_VALID]
    assert len(tracked) > 0.9 * len(received)
    for p in tracked:
        assert abs(math.sqrt(sum(q * q for q in p.wrist_rotation_xyzw)) - 1) < 1e-3
        # Landmark 5 is the wrist (docs/hand-model.md): the landmarks follow the published wrist.
        assert math.dist(p.landmarks_mm[Landmark.WRIST], p.wrist_position_mm) < 1.0
        # The wrist was measured on this frame; OpenXR's joints sit on the landmarks they share.
        assert p.vision_capture_time_ns == p.capture_time_ns
        assert list(p.xr_joint_position_mm[XrJoint.INDEX_TIP]) == list(p.landmarks_mm[Landmark.INDEX_TIP])
        active, joints = joint_locations(p)
        assert active and all(j.location_flags & 0x3 == 0x3 for j in joints)
        assert all(abs(math.sqrt(sum(q * q for q in j.orientation)) - 1) < 1e-4 for j in joints)
        assert all(0.005 < j.radius < 0.025 for j in joints)
        # +Z of each finger joint points back along its bone (docs/openxr.md), e.g. from the
        # index PIP landmark to the MCP one.
        for joint, near, far in [(XrJoint.INDEX_PROXIMAL, Landmark.INDEX_PROXIMAL, Landmark.INDEX_INTERMEDIATE),
                                 (XrJoint.RING_DISTAL, Landmark.RING_DISTAL, Landmark.RING_TIP),
                                 (XrJoint.THUMB_PROXIMAL, Landmark.THUMB_INTERMEDIATE, Landmark.THUMB_DISTAL)]:
            bone = [a - b for a, b in zip(p.landmarks_mm[near], p.landmarks_mm[far])]
            z = rotate(joints[joint].orientation, (0.0, 0.0, 1.0))
            assert sum(a * b for a, b in zip(z, bone)) / math.hypot(*bone) > 0.999, (joint, z, bone)
        assert all(s > 0 for s in p.landmark_sigma_mm)
        assert p.cameras_used_mask == 0b11
        assert p.imu_valid_mask == (0 if p.status & Status.GLOVE_MISSING else 0xFFF)
        assert all(math.isfinite(a) for a in p.joint_angles_rad)
    # Some poses leave the printer (the example's own output path).
    assert "wrist" in format_pose(tracked[-1])


def test_python_subscriber_survives_stop_and_continue(recording, tmp_path):
    """SIGSTOP/SIGCONT (a debugger, a suspended terminal) interrupts the subscriber's sleep; the
    example keeps printing poses instead of dying with InterruptSignal (an issue-25 finding)."""
    import signal

    prefix = f"pysc{os.getpid()}"
    config = write_config(tmp_path, recording).read_text().replace('pace = "realtime"', 'pace = "realtime"\nloops = 100')
    (tmp_path / "loop.toml").write_text(config)
    watcher = subprocess.Popen(
        [str(WATCH), "right", "--prefix", prefix, "--idle-timeout", "3"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    daemon = subprocess.Popen(
        [str(DAEMON), "--config", str(tmp_path / "loop.toml"), "--service-prefix", prefix],
        env={**os.environ, "RUST_LOG": "warn"}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(2.0)
        for _ in range(3):
            watcher.send_signal(signal.SIGSTOP)
            time.sleep(0.2)
            watcher.send_signal(signal.SIGCONT)
            time.sleep(0.3)
    finally:
        daemon.terminate()
        daemon.wait(timeout=10)
    out, err = watcher.communicate(timeout=20)
    assert watcher.returncode == 0, err
    lines = [line for line in out.splitlines() if "wrist" in line]
    assert len(lines) > 60, (len(lines), err)
    assert "no pose for 3 s" in err


def test_latest_is_the_newest_pose_and_says_what_it_skipped(recording, tmp_path):
    """A render loop that reads once per frame: latest() gives the newest of the buffered poses
    (try_receive would give the oldest) and how many it dropped."""
    prefix = f"pylatest{os.getpid()}"
    config = write_config(tmp_path, recording).read_text().replace('pace = "realtime"', 'pace = "realtime"\nloops = 100')
    (tmp_path / "loop.toml").write_text(config)
    with PoseSubscriber("right", prefix) as poses:
        daemon = subprocess.Popen(
            [str(DAEMON), "--config", str(tmp_path / "loop.toml"), "--service-prefix", prefix],
            env={**os.environ, "RUST_LOG": "warn"}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            assert poses.wait(20.0) is not None, "the daemon publishes"
            time.sleep(0.5)  # a slow frame: 30 poses come, the buffer keeps the newest 8
            pose, skipped = poses.latest()
            assert skipped == 7, skipped
            assert poses.try_receive() is None, "latest() drained the older ones"
            time.sleep(0.1)
            newer, skipped = poses.latest()
            assert newer.sequence > pose.sequence and 3 <= skipped <= 7, (newer.sequence, skipped)
        finally:
            daemon.terminate()
            daemon.wait(timeout=10)


def test_watch_polls_the_newest_pose_as_a_render_loop(recording, tmp_path):
    """`avi-ht-watch --poll-hz 90` reads latest() 90 times a second beside a live daemon and says
    how old the poses were when read (the figure itself is in BENCHMARKS.md, not asserted here)."""
    prefix = f"pypoll{os.getpid()}"
    config = write_config(tmp_path, recording).read_text().replace('pace = "realtime"', 'pace = "realtime"\nloops = 100')
    (tmp_path / "loop.toml").write_text(config)
    daemon = subprocess.Popen(
        [str(DAEMON), "--config", str(tmp_path / "loop.toml"), "--service-prefix", prefix],
        env={**os.environ, "RUST_LOG": "warn"}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([str(WATCH), "right", "--prefix", prefix, "--poll-hz", "90", "--count", "150"],
                             capture_output=True, text=True, timeout=60)
    finally:
        daemon.terminate()
        daemon.wait(timeout=10)
    assert out.returncode == 0, out.stderr
    summary = [line for line in out.stdout.splitlines() if line.startswith("summary:")]
    assert len(summary) == 1, out.stdout[-2000:]
    m = re.match(r"summary: (\d+) reads at 90 Hz, (\d+) new poses \((\d+) skipped\), publish->read p50 ([\d.]+)", summary[0])
    assert m, summary[0]
    reads, new, skipped = int(m[1]), int(m[2]), int(m[3])
    # 150 poses at 60 Hz read at 90 Hz: about 1.5 reads per pose, and a pose is rarely skipped.
    assert new == 150 and reads >= new and skipped < new, summary[0]


def test_watch_both_receives_every_pose_of_both_hands_in_order(tmp_path):
    """`avi-ht-watch both` in its own process beside a daemon with `hand = "both"` replaying a
    two-hand session in real time: every pose of each hand arrives, in order, on its own service."""
    rec = tmp_path / "two.mcap"
    subprocess.run([str(BIN), "sim", "--hand", "both", "--activity", "bimanual_dealing_cards", "--subject", "5",
                    "--duration", "3", "-o", str(rec)], check=True, stdout=subprocess.DEVNULL)
    config = write_config(tmp_path, rec)
    config.write_text(config.read_text().replace('hand = "right"', 'hand = "both"'))
    prefix = f"pyboth{os.getpid()}"
    report_path = tmp_path / "report.json"
    watcher = subprocess.Popen([str(WATCH), "both", "--prefix", prefix, "--idle-timeout", "3"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)  # the watcher's subscribers exist before the first pose
        subprocess.run([str(DAEMON), "--config", str(config), "--service-prefix", prefix, "--report", str(report_path)],
                       env={**os.environ, "RUST_LOG": "warn"}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       check=True, timeout=120)
        out, err = watcher.communicate(timeout=30)
    finally:
        watcher.kill()
    assert watcher.returncode == 0, err
    assert "waiting for left hand poses" in err and "waiting for right hand poses" in err, err
    report = json.loads(report_path.read_text())
    published = {"left": report["fusion"]["published"], "right": report["other_hand"]["fusion"]["published"]}
    assert min(published.values()) > 150, published  # 3 s at 60 Hz
    for hand in ("left", "right"):
        sequences = [int(m[1]) for m in re.finditer(rf"^{hand} +#(\d+) ", out, flags=re.M)]
        assert sequences == list(range(published[hand])), (hand, sequences[:5], len(sequences), published)
