"""The Python client is a package (client/python, `pip install ./client/python`): scripts/test
installs it into the test environment, and these tests hold the installed copy to the source,
its names to the C header (itself held to the Rust client by client/tests/layout.rs), and its
OpenXR conversion to the rules of docs/openxr.md."""

import importlib.metadata
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import avi_ht_client
import numpy as np

from avi_ht_client import (
    DOF_NAMES,
    LANDMARK_NAMES,
    XR_JOINT_NAMES,
    HandPose,
    Landmark,
    Status,
    joint_locations,
    joint_velocities,
    openxr_joints,
)

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "client" / "python" / "avi_ht_client"


def test_the_installed_package_is_the_source():
    installed = Path(avi_ht_client.__file__).parent
    assert installed != SOURCE, "tests must run against the installed package (scripts/test installs it)"
    for source in SOURCE.glob("*.py"):
        copy = installed / source.name
        assert copy.exists() and copy.read_text() == source.read_text(), (
            f"{copy} differs from {source}: reinstall with `pip install --no-deps ./client/python`"
        )
    assert importlib.metadata.version("avi-ht-client") == avi_ht_client.__version__
    assert shutil.which("avi-ht-watch", path=str(Path(sys.executable).parent)), "the console script is installed"


def test_watch_takes_the_rust_examples_flags_and_refuses_a_misspelt_hand():
    watch = str(Path(sys.executable).parent / "avi-ht-watch")
    for args in (["rigth"], ["left", "--prefx", "x"], ["right", "--count", "many"], []):
        out = subprocess.run([watch, *args], capture_output=True, text=True)
        assert out.returncode == 2, (args, out.stderr)
    text = subprocess.run([watch, "--help"], capture_output=True, text=True, check=True).stdout
    # The same flags as the Rust avi-ht-watch (client/src/bin/avi-ht-watch.rs; client/tests/watch_args.rs).
    for flag in ("--prefix", "--count", "--idle-timeout", "--poll-hz"):
        assert flag in text, flag


def header_defines(prefix: str) -> list[tuple[str, int]]:
    header = (ROOT / "client" / "include" / "avi_ht_pose.h").read_text()
    return [(n, int(v)) for n, v in re.findall(rf"^#define {prefix}(\w+) (\d+)", header, flags=re.M)]


def test_names_match_the_c_header():
    for prefix, names in [("AVI_HT_LANDMARK_", LANDMARK_NAMES), ("AVI_HT_DOF_", DOF_NAMES), ("AVI_HT_XR_", XR_JOINT_NAMES)]:
        assert header_defines(prefix) == [(n, i) for i, n in enumerate(names)], prefix
    assert avi_ht_client.XrJoint.LITTLE_TIP == 25 and avi_ht_client.Landmark.PALM_CENTER == 20


def pose_with(status: int, capture_ns: int) -> HandPose:
    p = HandPose()
    p.status = status
    p.capture_time_ns = capture_ns
    for j in range(26):
        p.xr_joint_position_mm[j][:] = [float(j), -100.0, -300.0]
        p.xr_joint_rotation_xyzw[j][:] = [0.0, 0.0, 0.0, 1.0]
        p.xr_joint_radius_mm[j] = 10.0
    return p


def test_openxr_flags_follow_the_status_bits():
    everything = Status.HAND_PRESENT | Status.WRIST_VALID | Status.FINGERS_VALID
    active, joints = joint_locations(pose_with(everything, 1))
    assert active and all(j.location_flags == 0xF for j in joints)
    assert joints[3].position == (0.003, -0.1, -0.3) and math.isclose(joints[3].radius, 0.01, rel_tol=1e-6)
    _, joints = joint_locations(pose_with(Status.HAND_PRESENT | Status.WRIST_VALID, 1))
    assert joints[avi_ht_client.XrJoint.MIDDLE_METACARPAL].location_flags == 0xF
    assert joints[avi_ht_client.XrJoint.MIDDLE_TIP].location_flags == 0x3
    active, joints = joint_locations(pose_with(Status.WRIST_VALID | Status.FINGERS_VALID, 1))
    assert not active and all(j.location_flags == 0 for j in joints)


def test_openxr_velocities_are_differences_over_capture_time():
    present = Status.HAND_PRESENT | Status.WRIST_VALID
    a = pose_with(present, 1_000_000_000)
    b = pose_with(present, 1_016_000_000)
    b.xr_joint_position_mm[4][0] += 8.0
    h = math.pi / 8
    b.xr_joint_rotation_xyzw[4][:] = [0.0, math.sin(h), 0.0, math.cos(h)]
    v = joint_velocities(a, b)
    assert v[4].velocity_flags == 0x3
    assert math.isclose(v[4].linear_velocity[0], 0.5, rel_tol=1e-3)
    assert math.isclose(v[4].angular_velocity[1], (math.pi / 4) / 0.016, rel_tol=1e-4)
    assert all(x.velocity_flags == 0 for x in joint_velocities(b, a))
    assert all(x.velocity_flags == 0 for x in joint_velocities(a, pose_with(present, 1_200_000_000)))


def test_numpy_views_and_openxr_arrays():
    p = pose_with(Status.HAND_PRESENT | Status.WRIST_VALID | Status.FINGERS_VALID, 1)
    p.landmarks_mm[Landmark.INDEX_TIP][:] = [1.0, 2.0, 3.0]
    view = p.landmarks()
    assert view.shape == (21, 3) and view.dtype == np.float32
    assert list(view[Landmark.INDEX_TIP]) == [1.0, 2.0, 3.0]
    view[Landmark.WRIST] = [7.0, 8.0, 9.0]  # a view, not a copy
    assert list(p.landmarks_mm[Landmark.WRIST]) == [7.0, 8.0, 9.0]
    assert p.angles().shape == (22,) and p.sigmas().shape == (21,)
    xr = openxr_joints(p)
    assert xr.is_active
    assert xr.positions.shape == (26, 3) and xr.orientations.shape == (26, 4) and xr.radii.shape == (26,)
    assert np.allclose(xr.positions[:, 0], np.arange(26) * 1e-3) and np.allclose(xr.radii, 0.01)
    assert xr.flags.dtype == np.uint64 and (xr.flags == 0xF).all()


def quat_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_the_engine_conversions_in_docs_engines_md_turn_rotations_with_the_axes():
    """docs/engines.md's table: the converted quaternion rotates converted vectors as the
    original rotates the originals, for Unity's and Unreal's axes (C R C^T)."""
    rng = np.random.default_rng(7)
    unity = (np.diag([1.0, 1.0, -1.0]), lambda q: (-q[0], -q[1], q[2], q[3]))
    unreal = (np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), lambda q: (q[2], -q[0], -q[1], q[3]))
    for axes, convert in (unity, unreal):
        for _ in range(20):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            v = rng.normal(size=3)
            want = axes @ (quat_matrix(q) @ v)
            assert np.allclose(quat_matrix(convert(q)) @ (axes @ v), want, atol=1e-12)
    text = (ROOT / "docs" / "engines.md").read_text()
    assert "| Unity | left-handed, y up, z forward, m | `(x, y, -z)` | `(-qx, -qy, qz, qw)` |" in text
    assert "| Unreal | left-handed, z up, x forward, y right, cm | `100 * (-z, x, y)` | `(qz, -qx, -qy, qw)` |" in text


def test_prediction_carries_the_joints_to_an_instant_within_its_horizon():
    from avi_ht_client import OneEuro, Predictor

    present = Status.HAND_PRESENT | Status.WRIST_VALID | Status.FINGERS_VALID
    p = Predictor()
    assert p.predict(0) is None
    t0 = 1_000_000_000
    a, b = pose_with(present, t0), pose_with(present, t0 + 10_000_000)
    for j in range(26):
        b.xr_joint_position_mm[j][0] += 10.0  # 1 m/s along x
    p.push(a)
    p.push(b)
    at = p.predict(t0 + 30_000_000)
    assert at.is_active and not at.beyond_horizon
    assert np.allclose(at.positions[:, 0], np.arange(26) * 1e-3 + 0.030, atol=1e-6)
    assert (at.flags == 0xF).all()
    # Glove-rate poses 5 ms apart: the velocity spans a frame's period (a 4-mm correction in one
    # sample is 0.2 m/s over the 20 ms back, not 0.8 m/s).
    g = Predictor()
    for k in range(4):
        g.push(pose_with(present, t0 + k * 5_000_000))
    last = pose_with(present, t0 + 20_000_000)
    last.xr_joint_position_mm[0][0] += 4.0
    g.push(last)
    assert abs(g.predict(t0 + 40_000_000).positions[0, 0] - 0.008) < 1e-6
    far = p.predict(t0 + 500_000_000)
    assert far.beyond_horizon and (far.flags == 0x3).all()
    assert np.allclose(far.positions[:, 0], np.arange(26) * 1e-3 + 0.060, atol=1e-6)
    # One Euro: a still hand's +-1 mm jitter is cut to a quarter or less.
    smooth = Predictor(one_euro=OneEuro())
    period = 16_666_667
    worst = 0.0
    for k in range(120):
        q = pose_with(present, t0 + k * period)
        for j in range(26):
            q.xr_joint_position_mm[j][0] = float(j) + (1.0 if k % 2 == 0 else -1.0)
        smooth.push(q)
        if k >= 60:
            worst = max(worst, abs(smooth.predict(t0 + k * period).positions[0, 0]))
    assert worst < 0.00025, worst
