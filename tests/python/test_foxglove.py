"""`avi-ht foxglove` (docs/foxglove.md): an exported recording decodes in every channel with the
official Foxglove packages (mcap-protobuf-support, foxglove-schemas-protobuf) or, for the JSON
channels, against the JSON schema embedded in the file; what the channels hold agrees with the
recording they came from."""

import json
import os
import subprocess
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from test_recording import parse_device_info, parse_image, parse_input_report, rotation_wxyz

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("AVI_HT_BIN", str(ROOT / "target" / "release" / "avi-ht"))


OFFICIAL = {c.DESCRIPTOR.full_name: c for c in (CameraCalibration, FrameTransform, FrameTransforms, RawImage,
                                                  SceneUpdate)}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A 1-s two-hand session (two gloves, both hands' truth) and its export."""
    folder = tmp_path_factory.mktemp("foxglove")
    recording, output = folder / "two.mcap", folder / "two.foxglove.mcap"
    subprocess.run([BIN, "sim", "--hand", "both", "--activity", "bimanual_dealing_cards", "--duration", "1",
                    "--subject", "2", "--report-loss", "0", "-o", str(recording)], check=True, capture_output=True)
    done = subprocess.run([BIN, "foxglove", str(recording), "-o", str(output)], check=True, capture_output=True,
                          text=True)
    assert "messages in Foxglove's schemas" in done.stdout, done.stdout
    return recording, output


def test_every_channel_decodes_with_the_official_packages(exported):
    recording, output = exported
    by_topic = {}
    for schema, channel, message, decoded in read_all_raw_safe(output):
        by_topic.setdefault(channel.topic, []).append((schema, channel, message, decoded))
    foxglove = {t for t in by_topic if t.startswith("/foxglove/")}
    expected = {"/foxglove/rig/transforms", "/foxglove/headset/transform"}
    expected |= {f"/foxglove/camera/{c}/{what}" for c in ("left", "right") for what in ("image", "calibration")}
    expected |= {f"/foxglove/truth/{side}/skeleton" for side in ("left", "right")}
    expected |= {f"/foxglove/glove/{side}/imu/hand_back" for side in ("left", "right")}
    assert expected <= foxglove, sorted(foxglove)
    for topic in foxglove:
        for schema, channel, message, decoded in by_topic[topic]:
            if channel.message_encoding == "protobuf":
                assert schema.encoding == "protobuf" and schema.name.startswith("foxglove."), topic
                # The file's own descriptor decodes it (what Foxglove does), and so does the
                # official package's class of that name, to the same message.
                assert decoded is not None and decoded.DESCRIPTOR.full_name == schema.name, topic
                official = OFFICIAL[schema.name].FromString(message.data)
                assert official.SerializeToString() == decoded.SerializeToString(), topic
            else:
                assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    # The recording's own channels are there too (the export still replays).
    assert {"/calibration", "/ground_truth", "/glove/left/hid_report", "/camera/left/image"} <= set(by_topic)


def read_all_raw_safe(path):
    """Every message, decoded where the file says how (protobuf through the official decoder);
    our own encodings (no schema) come back undecoded."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        factory = DecoderFactory()
        decoders = {}
        for schema, channel, message in reader.iter_messages():
            decoded = None
            if channel.message_encoding == "protobuf":
                if channel.id not in decoders:
                    decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[channel.id](message.data)
            yield schema, channel, message, decoded


def official(message):
    """The message as the official package's class of its name reads it."""
    return OFFICIAL[message.DESCRIPTOR.full_name].FromString(message.SerializeToString())


def test_images_imu_and_skeletons_agree_with_the_recording(exported):
    recording, output = exported
    raw_images, infos, reports, truths, calibration = {}, {}, {}, [], None
    with open(recording, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            t = channel.topic
            if t.startswith("/camera/"):
                raw_images.setdefault(t.split("/")[2], []).append(parse_image(message.data)[2])
            elif t.endswith("/device_info"):
                infos[t.split("/")[2]] = parse_device_info(message.data)
            elif t.endswith("/hid_report"):
                reports.setdefault(t.split("/")[2], []).append(parse_input_report(message.data))
            elif t == "/ground_truth":
                truths.append(json.loads(message.data))
            elif t == "/calibration":
                calibration = json.loads(message.data)
    images, skeletons, imu, cams, rig = {}, {}, {}, {}, None
    for _, channel, message, decoded in read_all_raw_safe(output):
        t = channel.topic
        decoded = official(decoded) if decoded is not None else None
        if t.startswith("/foxglove/camera/") and t.endswith("/image"):
            assert isinstance(decoded, RawImage) and decoded.encoding == "mono8"
            px = np.frombuffer(decoded.data, dtype=np.uint8).reshape(decoded.height, decoded.step)[:, :decoded.width]
            images.setdefault(t.split("/")[3], []).append(px)
        elif t.startswith("/foxglove/camera/") and t.endswith("/calibration"):
            cams[t.split("/")[3]] = decoded
        elif t.startswith("/foxglove/truth/"):
            skeletons.setdefault(t.split("/")[3], []).append(decoded)
        elif "/imu/" in t:
            imu.setdefault(t.split("/")[3], []).append((t.split("/")[-1], json.loads(message.data)))
        elif t == "/foxglove/rig/transforms":
            rig = decoded
    # Every frame's pixels, as recorded.
    for camera, frames in raw_images.items():
        assert len(images[camera]) == len(frames)
        assert all(np.array_equal(a, b) for a, b in zip(images[camera], frames))
    # The lens: Kannala-Brandt with the calibration's coefficients; each camera in the rig.
    for c in calibration["camera_rig"]["cameras"]:
        k = cams[c["name"]]
        assert k.distortion_model == "kannala_brandt" and list(k.D) == pytest.approx(c["k"])
        assert (k.K[0], k.K[2], k.K[4], k.K[5]) == pytest.approx((c["fx"], c["cx"], c["fy"], c["cy"]))
    by_child = {tf.child_frame_id: tf for tf in rig.transforms}
    for c in calibration["camera_rig"]["cameras"]:
        tf = by_child["camera_" + c["name"]]
        assert tf.parent_frame_id == "rig"
        m = [tf.translation.x, tf.translation.y, tf.translation.z]
        assert m == pytest.approx([v * 1e-3 for v in c["rig_from_camera_translation_mm"]], abs=1e-9)
    # The IMU: one reading per sensor per whole sample, the raw values times the device's units.
    for side, glove in infos.items():
        g = 9.80665
        accel_scale = glove["accel_g"] * g / 32768.0
        hand_back = [r for name, r in imu[side] if name == "hand_back"]
        parts = [r for r in reports[side] if r["part"] == 0]
        assert abs(len(hand_back) - len(parts)) <= 1, (len(hand_back), len(parts))
        by_seq = {r["seq"]: r for r in parts}
        checked = 0
        for reading in hand_back:
            raw = by_seq.get(reading["sequence"] & 0xFFFF)
            if raw is None:
                continue
            ax = raw["sensors"][0][0] * accel_scale
            assert reading["accel_mps2"]["x"] == pytest.approx(ax, rel=1e-3, abs=1e-3)
            checked += 1
        assert checked > 150, checked
    # The skeletons: the truth's landmarks in the rig (metres), a line per bone.
    for side in ("left", "right"):
        first = skeletons[side][0].entities[0]
        assert first.frame_id == "rig" and len(first.spheres) == 21 and len(first.lines[0].points) == 2 * 19
        truth = next(h for h in hands_of(truths[0]) if h["hand_side"] == side.capitalize() or h["hand_side"] == side)
        world_from_rig = truths[0]["world_from_rig"]
        rig_from_world_r = rotation_wxyz(world_from_rig["rotation_wxyz"]).T
        p = rig_from_world_r @ (np.array(truth["landmarks_world_mm"][0]) - np.array(world_from_rig["translation_mm"]))
        s = first.spheres[0].pose.position
        assert [s.x, s.y, s.z] == pytest.approx(list(p * 1e-3), abs=1e-6)
    assert len(skeletons["left"]) == len(truths)


def hands_of(truth):
    return [truth] + ([truth["other_hand"]] if truth.get("other_hand") else [])
