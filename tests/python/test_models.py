"""The committed ONNX models (models/*.onnx) against docs/model-contract.md and their recorded
reference outputs, in ONNX Runtime. Training is not run in CI (models/ needs torch); this checks
that what is committed loads, keeps the contract and still computes what it computed at export."""

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"
NAMES = ["avi_ht_ume", "umetrack_vision", "imu_tracker", "umetrack_vision_control"]
DTYPES = {"float32": "tensor(float)"}
# Contract version 1 is version 2 without these inputs (docs/model-contract.md).
ADDED_IN_V2 = {"gravity_in_rig"}


def contract_tables():
    """(inputs, outputs): name -> (shape tokens, dtype) parsed from the doc's two tables."""
    text = (ROOT / "docs" / "model-contract.md").read_text()
    version = re.search(r"Contract version: `(\w+)`", text).group(1)
    tables = {}
    for section in ("Inputs", "Outputs"):
        body = text.split(f"## {section}", 1)[1].split("\n## ", 1)[0]
        rows = {}
        for line in body.splitlines():
            m = re.match(r"\| `(\w+)` \| \[([^\]]+)\] \| (\w+) \|", line)
            if m:
                rows[m.group(1)] = ([t.strip() for t in m.group(2).split(",")], m.group(3))
        tables[section] = rows
    return version, tables["Inputs"], tables["Outputs"]


def check_shape(name, declared, actual):
    assert len(declared) == len(actual), f"{name}: rank {len(actual)}, contract {declared}"
    for d, a in zip(declared, actual):
        if d.isdigit():
            assert a == int(d), f"{name}: shape {actual}, contract {declared}"
        else:
            assert isinstance(a, int) and a > 0, f"{name}: dimension {d} must be fixed in the file, got {a}"


@pytest.fixture(scope="module", params=NAMES)
def model(request):
    name = request.param
    path = MODELS / f"{name}.onnx"
    assert path.exists(), f"{path} is missing (models/README.md: models/train)"
    info = json.loads((MODELS / "reference" / f"{name}.json").read_text())
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return name, path, info, session


def test_model_matches_the_contract(model):
    name, path, info, session = model
    version, inputs, outputs = contract_tables()
    meta = session.get_modelmeta().custom_metadata_map
    declared = meta.get("avi_ht_contract")
    assert declared == info["contract_version"] and declared in {version, "1"}, f"{name}: contract {declared}"
    if declared == "1":
        inputs = {k: v for k, v in inputs.items() if k not in ADDED_IN_V2}
    got_in = {i.name: i for i in session.get_inputs()}
    got_out = {o.name: o for o in session.get_outputs()}
    assert set(got_in) == set(inputs), f"{name}: inputs {sorted(got_in)}"
    assert set(got_out) == set(outputs), f"{name}: outputs {sorted(got_out)}"
    for table, got in ((inputs, got_in), (outputs, got_out)):
        for tensor, (shape, dtype) in table.items():
            assert got[tensor].type == DTYPES[dtype], f"{name}.{tensor}: {got[tensor].type}"
            check_shape(f"{name}.{tensor}", shape, got[tensor].shape)
    assert got_in["state_in"].shape == got_out["state_out"].shape


def test_model_file_is_the_one_described(model):
    name, path, info, _ = model
    assert hashlib.sha256(path.read_bytes()).hexdigest() == info["sha256"]
    card = (MODELS / f"{name}.md").read_text()
    assert info["sha256"] in card, f"models/{name}.md does not state the file's sha256"


def test_model_reproduces_its_reference_outputs(model):
    name, _, _, session = model
    ref = np.load(MODELS / "reference" / f"{name}.npz")
    inputs = [i.name for i in session.get_inputs()]
    outputs = [o.name for o in session.get_outputs()]
    frames = ref["in_crops"].shape[0]
    state = ref["in_state_in"][0][None]
    for k in range(frames):
        feed = {n: ref[f"in_{n}"][k][None] for n in inputs}
        if k > 0:
            # The recorded frames are consecutive: the state fed back must be the one returned.
            np.testing.assert_allclose(feed["state_in"], state, atol=1e-5)
        got = dict(zip(outputs, session.run(outputs, feed)))
        for n in outputs:
            np.testing.assert_allclose(got[n][0], ref[f"out_{n}"][k], rtol=1e-4, atol=1e-4, err_msg=f"{name}.{n}, frame {k}")
        state = got["state_out"]
        r = got["rig_from_wrist"][0]
        assert np.allclose(r[3], [0, 0, 0, 1]) and np.allclose(r[:3, :3] @ r[:3, :3].T, np.eye(3), atol=1e-4)
        assert (got["landmark_sigma"] > 0).all()
        assert 0.0 <= float(got["hand_present"][0, 0]) <= 1.0
        assert float(got["imu_attention"].sum()) <= 1.0 + 1e-5


def test_the_hand_detector_keeps_its_contract_and_reference_output():
    """models/hand_detector.onnx against docs/detector.md: one input `images` [2, 1, 128, 160], one
    output `detections` [2, 18, 8, 10], its metadata, and the output recorded at export."""
    constants = json.loads((MODELS / "avi_ht" / "shared_constants.json").read_text())
    path = MODELS / "hand_detector.onnx"
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    [image_in] = session.get_inputs()
    h, w = constants["detector_height"], constants["detector_width"]
    grid = [constants["detector_grid_h"], constants["detector_grid_w"]]
    assert (image_in.name, image_in.shape, image_in.type) == ("images", [2, 1, h, w], "tensor(float)")
    [out] = session.get_outputs()
    assert (out.name, out.shape) == ("detections", [2, constants["detector_channels"], *grid])
    meta = session.get_modelmeta().custom_metadata_map
    assert meta["avi_ht_detector"] == "1"
    assert 0.0 < float(meta["avi_ht_presence_threshold"]) < 1.0
    doc = (ROOT / "docs" / "detector.md").read_text()
    assert f"[2, 1, {h}, {w}]" in doc and f"[2, {constants['detector_channels']}, {grid[0]}, {grid[1]}]" in doc
    ref = np.load(MODELS / "reference" / "hand_detector.npz")
    got = session.run(None, {"images": ref["images"].astype(np.float32) / 255.0})[0]
    np.testing.assert_allclose(got, ref["detections"], atol=1e-4)
