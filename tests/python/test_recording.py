"""Reads AVI-HT recordings and shards with public packages (mcap, jsonschema, numpy) and
parsers written from the documents in docs/ alone: if these pass, the documents suffice."""

import json
import os
import struct
import subprocess
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("AVI_HT_BIN", str(ROOT / "target" / "release" / "avi-ht"))


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def parse_input_report(r: bytes) -> dict:
    """docs/glove-protocol.md, input report 0x01."""
    assert len(r) == 64 and r[0] == 0x01
    assert struct.unpack_from("<H", r, 62)[0] == crc16_ccitt_false(r[:62])
    count, part = r[1] >> 4, r[1] & 0x0F
    seq, t_us = struct.unpack_from("<HI", r, 2)
    first, n = r[8], r[9]
    assert (count, n, first) == (3, 4, 4 * part)
    sensors = [struct.unpack_from("<6h", r, 10 + 12 * k) for k in range(4)]
    return {"part": part, "seq": seq, "t_us": t_us, "sensors": sensors, "fault": r[58], "sat": r[59]}


def parse_device_info(r: bytes) -> dict:
    """docs/glove-protocol.md, feature report 0x02."""
    assert len(r) == 64 and r[0] == 0x02 and r[1] == 1
    assert struct.unpack_from("<H", r, 62)[0] == crc16_ccitt_false(r[:62])
    rate, acc_g, gyro_dps = struct.unpack_from("<HHH", r, 22)
    return {"serial": r[4:20].rstrip(b"\0").decode(), "sensors": r[20], "side": r[21],
            "rate": rate, "accel_g": acc_g, "gyro_dps": gyro_dps}


def parse_image(data: bytes) -> tuple:
    """docs/recording.md, avi-ht.gray-image.v1."""
    magic, version, header_len, w, h, stride, seq, exposure_ns, exposure_us, gain, flags = struct.unpack_from(
        "<4sHHIIIIQIHH", data, 0)
    assert (magic, version, header_len) == (b"AVIG", 1, 40)
    pixels = np.frombuffer(data, dtype=np.uint8, offset=header_len).reshape(h, stride)[:, :w]
    return seq, exposure_ns, pixels


def parse_head_pose(data: bytes) -> tuple:
    """docs/recording.md, avi-ht.head-pose.v1: (time ns, tracking, quaternion wxyz, translation mm)."""
    assert len(data) == 48
    magic, version, flags, time_ns, w, x, y, z, tx, ty, tz, reserved = struct.unpack("<4sHHQ7fI", data)
    assert (magic, version, reserved) == (b"AVIH", 1, 0)
    return time_ns, bool(flags & 1), np.array([w, x, y, z]), np.array([tx, ty, tz])


def rotation_wxyz(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "session.mcap"
    subprocess.run([BIN, "sim", "--activity", "pouring_from_bottle", "--duration", "2", "--subject", "3",
                    "--report-loss", "0", "-o", str(path)], check=True, capture_output=True)
    return path


def test_every_channel_reads_with_the_mcap_package(recording):
    with open(recording, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/glove/hid_report", "/glove/device_info", "/camera/left/image",
                               "/camera/right/image", "/calibration", "/ground_truth", "/headset/pose"}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metadata["session"]["activity"] == "pouring_from_bottle"
        assert metadata["session"]["subject"] == "3"

        parts, info, frames, truths, calibration = {}, None, {"left": [], "right": []}, [], None
        head = []
        schemas = {}
        for schema, channel, message in reader.iter_messages():
            if channel.topic == "/glove/hid_report":
                assert channel.message_encoding == "avi-ht.glove-hid-report.v1"
                p = parse_input_report(message.data)
                parts.setdefault(p["seq"], {})[p["part"]] = p
            elif channel.topic == "/glove/device_info":
                info = parse_device_info(message.data)
            elif channel.topic.startswith("/camera/"):
                seq, exposure_ns, pixels = parse_image(message.data)
                assert message.publish_time == exposure_ns and message.log_time > exposure_ns
                assert pixels.shape == (512, 640) and pixels.mean() > 5
                frames[channel.topic.split("/")[2]].append(seq)
            elif channel.topic == "/ground_truth":
                schemas["gt"] = json.loads(schema.data)
                assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
                truths.append(json.loads(message.data))
            elif channel.topic == "/calibration":
                schemas["calibration"] = json.loads(schema.data)
                calibration = json.loads(message.data)
            elif channel.topic == "/headset/pose":
                assert channel.message_encoding == "avi-ht.head-pose.v1"
                time_ns, tracking, q, t = parse_head_pose(message.data)
                assert message.publish_time == time_ns < message.log_time and tracking
                assert abs(np.linalg.norm(q) - 1) < 1e-5
                head.append((time_ns, q, t))

    assert info == {"serial": "SIM-0003-0000", "sensors": 12, "side": 1, "rate": 200, "accel_g": 16,
                    "gyro_dps": 2000}
    # 2 s at 200 Hz, every sample complete (no loss requested), consecutive sequence numbers.
    complete = sorted(s for s, p in parts.items() if len(p) == 3)
    assert 395 <= len(complete) <= 401
    assert all(b - a == 1 for a, b in zip(complete, complete[1:]))
    dt = [parts[b][0]["t_us"] - parts[a][0]["t_us"] for a, b in zip(complete, complete[1:])]
    assert all(4990 <= d <= 5010 for d in dt), "device clock steps of 5 ms (+- drift)"
    # A still-ish hand: the hand-back accelerometer magnitude is about 1 g.
    g = np.array([parts[s][0]["sensors"][0][:3] for s in complete], dtype=float) * 16 / 32768
    assert 0.8 < np.median(np.linalg.norm(g, axis=1)) < 1.2

    # The head tracker at 200 Hz; its gravity (world -y in the rig) within a degree of the truth's.
    assert 395 <= len(head) <= 401
    times = np.array([h[0] for h in head])
    for truth in truths[::10]:
        k = int(np.argmin(np.abs(times - truth["exposure_mid_ns"])))
        down = lambda q: rotation_wxyz(q).T @ np.array([0.0, -1.0, 0.0])
        cos = float(down(head[k][1]) @ down(np.array(truth["world_from_rig"]["rotation_wxyz"])))
        assert np.degrees(np.arccos(min(1.0, cos))) < 1.0

    assert frames["left"] == frames["right"] == list(range(119))
    assert [t["frame_index"] for t in truths] == list(range(119))
    for t in truths[::10]:
        jsonschema.validate(t, schemas["gt"])
    jsonschema.validate(calibration, schemas["calibration"])
    with open(ROOT / "docs" / "schemas" / "ground_truth.schema.json") as f:
        assert json.load(f) == schemas["gt"], "the embedded schema is the documented one"


def test_a_two_hand_recording_reads_with_the_mcap_package(tmp_path):
    """docs/recording.md, two-hand recordings: each glove on its hand's channels, each frame's
    truth holding both hands (the second as other_hand), valid against the embedded schema."""
    path = tmp_path / "two.mcap"
    subprocess.run([BIN, "sim", "--hand", "both", "--activity", "bimanual_opening_jar", "--duration", "1",
                    "--subject", "2", "--report-loss", "0", "-o", str(path)], check=True, capture_output=True)
    with open(path, "rb") as f:
        reader = make_reader(f)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}["session"]
        assert metadata["hand_side"] == "both" and metadata["activity_id"] == "100"
        reports, infos, truths, schema = {}, {}, [], None
        for sch, channel, message in reader.iter_messages():
            parts = channel.topic.split("/")
            if channel.message_encoding == "avi-ht.glove-hid-report.v1":
                assert parts[1] == "glove" and parts[3] == "hid_report"
                parse_input_report(message.data)
                reports[parts[2]] = reports.get(parts[2], 0) + 1
            elif channel.message_encoding == "avi-ht.glove-feature-report.v1":
                infos[parts[2]] = parse_device_info(message.data)
            elif channel.topic == "/ground_truth":
                schema = json.loads(sch.data)
                truths.append(json.loads(message.data))
            elif channel.topic == "/calibration":
                calibration = json.loads(message.data)
    assert set(reports) == {"left", "right"} and all(590 <= n <= 600 for n in reports.values())
    assert (infos["left"]["side"], infos["right"]["side"]) == (0, 1)
    assert infos["left"]["serial"] != infos["right"]["serial"]
    assert (calibration["hand_side"], calibration["other_hand_side"]) == ("right", "left")
    assert len(truths) == 59
    for t in truths[::10]:
        jsonschema.validate(t, schema)
        assert (t["hand_side"], t["other_hand"]["hand_side"]) == ("right", "left")
        wrists = np.array([t["landmarks_world_mm"][5], t["other_hand"]["landmarks_world_mm"][5]])
        assert np.linalg.norm(wrists[0] - wrists[1]) > 50
    bad = dict(truths[0], other_hand={"hand_side": "left"})
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_ground_truth_is_consistent_with_the_calibration(recording):
    """Landmarks in a camera = camera_from_world * landmarks in the world (docs/calibration.md)."""
    with open(recording, "rb") as f:
        reader = make_reader(f)
        calibration = next(json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/calibration"]))
    with open(recording, "rb") as f:
        truth = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/ground_truth"])][50]

    def matrix(pose):
        w, x, y, z = pose["rotation_wxyz"]
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = r, pose.get("translation_mm")
        return m

    world_from_rig = matrix(truth["world_from_rig"])
    for cam, seen in zip(calibration["camera_rig"]["cameras"], truth["cameras"]):
        rig_from_camera = matrix({"rotation_wxyz": cam["rig_from_camera_rotation_wxyz"],
                                  "translation_mm": cam["rig_from_camera_translation_mm"]})
        camera_from_world = np.linalg.inv(world_from_rig @ rig_from_camera)
        world = np.c_[np.array(truth["landmarks_world_mm"]), np.ones(21)]
        np.testing.assert_allclose((camera_from_world @ world.T).T[:, :3], seen["landmarks_camera_mm"], atol=1e-6)


def test_shards_load_with_numpy(tmp_path):
    out = tmp_path / "ds"
    # One subject, made the test split (a run of fewer than 3 subjects holds out none by default).
    subprocess.run([BIN, "dataset", "-o", str(out), "--subjects", "1", "--test-subjects", "0",
                    "--seconds", "2", "--activities", "writing_with_pen"], check=True, capture_output=True)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format"] == "avi-ht-shards/1" and manifest["shards"][0]["split"] == "test"
    shard = np.load(out / manifest["shards"][0]["file"])
    n = manifest["shards"][0]["frames"]
    expected = {"crops": (np.uint8, (n, 2, 96, 96)), "imu_window": (np.float32, (n, 14, 23, 3)),
                "imu_valid": (np.uint8, (n, 12)), "joint_angles": (np.float32, (n, 22)),
                "rig_from_wrist": (np.float32, (n, 4, 4)), "rig_from_crop": (np.float32, (n, 2, 4, 4)),
                "crop_intrinsics": (np.float32, (n, 2, 3)), "visibility": (np.uint8, (n, 2, 21)),
                "landmarks_rig": (np.float32, (n, 21, 3)), "exposure_ns": (np.uint64, (n,)),
                "gravity_in_rig": (np.float32, (n, 3))}
    for name, (dtype, shape) in expected.items():
        assert shard[name].dtype == dtype and shard[name].shape == shape, name
    gravity = shard["imu_window"][:, :, :12, :]
    np.testing.assert_allclose(np.linalg.norm(gravity, axis=-1), 1.0, atol=1e-4)
    assert (shard["imu_valid"] == 1).all() and shard["crops"].mean() > 15
    # The headset's gravity (the head tracker's, as the model gets it: x negated for the right hand
    # this session has) within a degree of the truth's world -y in the rig.
    truth = shard["world_from_rig"][:, :3, :3].transpose(0, 2, 1) @ np.array([0.0, -1.0, 0.0])
    truth[:, 0] *= -1 if shard["hand_side"][0] == 1 else 1
    cos = np.einsum("ni,ni->n", shard["gravity_in_rig"], truth)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0
