"""A committed ONNX model rebuilt as a PyTorch model (avi_ht.from_onnx): it gives the ONNX model's
outputs, batch norm measured on frames keeps that function in eval mode and close to it in train
mode, and a file whose weights do not fit is refused by name."""

from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from onnx import numpy_helper

from avi_ht.from_onnx import RebuildError, calibrate_batch_norm, check_against_reference, folded_pairs, rebuild
from avi_ht.train import make_model
from test_wrist_refine import contract_inputs

MODELS = Path(__file__).resolve().parents[1]
NAMES = ["avi_ht_ume", "umetrack_vision", "imu_tracker"]


@pytest.mark.parametrize("name", NAMES)
def test_a_committed_model_is_rebuilt_with_the_onnx_models_outputs(name):
    model, meta = rebuild(MODELS / f"{name}.onnx")
    worst = check_against_reference(model, MODELS / "reference" / f"{name}.npz")
    assert worst < 1e-4
    assert meta["avi_ht_kind"] == model.kind


def outputs(model, x):
    with torch.no_grad():
        return model(*x)


def test_measured_batch_norm_keeps_the_function_in_eval_and_close_to_it_in_train_mode():
    model, _ = rebuild(MODELS / "avi_ht_ume.onnx")
    x = contract_inputs(b=8, seed=3)
    before = outputs(model, x)
    calibrate_batch_norm(model, [list(x)])
    bn = folded_pairs(model)[1][1]
    assert not torch.allclose(bn.running_var, torch.ones_like(bn.running_var))  # statistics were measured
    after = outputs(model.eval(), x)
    for k in ("rig_from_wrist", "joint_angles", "hand_present"):
        assert torch.allclose(before[k], after[k], rtol=1e-4, atol=1e-3), k
    # In train mode batch norm uses the batch's statistics: on the frames it was measured on these
    # are the running ones, so the model gives (nearly) the same answer.
    train_mode = outputs(model.train(), x)
    assert torch.allclose(before["joint_angles"], train_mode["joint_angles"], atol=2e-2)
    wrist_mm = (before["rig_from_wrist"][:, :3, 3] - train_mode["rig_from_wrist"][:, :3, 3]).norm(dim=-1)
    assert float(wrist_mm.max()) < 1.0
    # Without the measurement (identity statistics) train mode is another function.
    raw, _ = rebuild(MODELS / "avi_ht_ume.onnx")
    raw_train = outputs(raw.train(), x)
    raw_mm = (before["rig_from_wrist"][:, :3, 3] - raw_train["rig_from_wrist"][:, :3, 3]).norm(dim=-1)
    assert float(raw_mm.max()) > 10 * float(wrist_mm.max())


def test_calibration_without_frames_is_refused():
    model, _ = rebuild(MODELS / "umetrack_vision.onnx")
    with pytest.raises(RebuildError, match="no frames"):
        calibrate_batch_norm(model, [])


def test_a_rebuilt_checkpoint_fine_tunes_with_all_its_tensors(tmp_path):
    model, meta = rebuild(MODELS / "umetrack_vision.onnx")
    path = tmp_path / "vision.pt"
    torch.save({"model": model.state_dict(), "config": {"kind": "vision"}}, path)
    again = make_model("vision", model.w, [path]).eval()
    x = contract_inputs()
    assert torch.allclose(outputs(model, x)["rig_from_wrist"], outputs(again, x)["rig_from_wrist"])
    # Other widths: the checkpoint does not fit, which is refused rather than half loaded.
    import dataclasses
    with pytest.raises(ValueError, match="do not all fit"):
        make_model("vision", dataclasses.replace(model.w, fused=model.w.fused * 2), [path])


def swapped(tmp_path, name):
    """The committed file with two same-shape MatMul weights exchanged: it loads, but is another model."""
    proto = onnx.load(str(MODELS / f"{name}.onnx"))
    mats = [i for i in proto.graph.initializer if i.name.startswith("onnx::MatMul_")]
    a, b = next((a, b) for a in mats for b in mats if a is not b and tuple(a.dims) == tuple(b.dims))
    va, vb = numpy_helper.to_array(a).copy(), numpy_helper.to_array(b).copy()
    a.CopyFrom(numpy_helper.from_array(vb, a.name))
    b.CopyFrom(numpy_helper.from_array(va, b.name))
    path = tmp_path / f"{name}.onnx"
    onnx.save(proto, str(path))
    return path


def test_weights_that_do_not_give_the_reference_outputs_are_refused(tmp_path):
    path = swapped(tmp_path, "avi_ht_ume")
    model, _ = rebuild(path)
    with pytest.raises(RebuildError, match="differs from the ONNX model's reference outputs"):
        check_against_reference(model, MODELS / "reference" / "avi_ht_ume.npz")


def test_a_file_without_our_metadata_is_refused(tmp_path):
    proto = onnx.load(str(MODELS / "umetrack_vision.onnx"))
    del proto.metadata_props[:]
    path = tmp_path / "bare.onnx"
    onnx.save(proto, str(path))
    with pytest.raises(RebuildError, match="no avi_ht_kind"):
        rebuild(path)
