"""The fused model's IMU finger base (Widths.imu_finger_base, train --imu-finger-base): initialised
from an IMU-only and a vision-only checkpoint, it starts with the IMU-only model's finger angles and
the vision model's wrist, and the fused head's angle layer then only corrects the fingers."""

import dataclasses

import pytest
import torch

from avi_ht.nets import TrackerModel, Widths
from avi_ht.train import make_model
from test_wrist_refine import contract_inputs


def checkpoint(tmp_path, kind, seed):
    torch.manual_seed(seed)
    model = TrackerModel(kind, Widths())
    # Random, non-zero angle layers: a zero-initialised one would hide a wrong copy.
    with torch.no_grad():
        model.head.angles.weight.normal_(0.0, 0.05)
        model.head.angles.bias.normal_(0.0, 0.1)
    path = tmp_path / f"{kind}.pt"
    torch.save({"model": model.state_dict(), "config": {"kind": kind}}, path)
    return model.eval(), path


def test_the_fused_model_starts_with_the_imu_only_fingers_and_the_vision_wrist(tmp_path):
    imu, imu_path = checkpoint(tmp_path, "imu", 1)
    vision, vision_path = checkpoint(tmp_path, "vision", 2)
    widths = dataclasses.replace(Widths(), imu_finger_base=True)
    fused = make_model("fused", widths, [imu_path, vision_path]).eval()
    x = contract_inputs()
    with torch.no_grad():
        f, i, v = fused(*x), imu(*x), vision(*x)
    assert torch.allclose(f["joint_angles"][:, :20], i["joint_angles"][:, :20], atol=1e-6)
    assert not torch.allclose(f["joint_angles"][:, :20], v["joint_angles"][:, :20], atol=1e-3)
    # The wrist position is the vision encoder's alone (its rotation also reads the IMU tokens).
    assert torch.allclose(f["rig_from_wrist"][:, :3, 3], v["rig_from_wrist"][:, :3, 3], atol=1e-4)
    # A trained correction moves the fingers away from the base.
    with torch.no_grad():
        fused.head.angles.bias.fill_(0.1)
        moved = fused(*x)["joint_angles"][:, :20]
    assert torch.allclose(moved - f["joint_angles"][:, :20], torch.full_like(moved, 0.1), atol=1e-5)


def test_a_lost_glove_still_gives_finger_angles(tmp_path):
    _, imu_path = checkpoint(tmp_path, "imu", 1)
    _, vision_path = checkpoint(tmp_path, "vision", 2)
    fused = make_model("fused", dataclasses.replace(Widths(), imu_finger_base=True), [imu_path, vision_path]).eval()
    x = list(contract_inputs())
    x[5] = torch.zeros_like(x[5])  # imu_valid: every sensor missing
    with torch.no_grad():
        angles = fused(*x)["joint_angles"]
    assert torch.isfinite(angles).all()


def test_without_an_imu_only_checkpoint_to_copy_it_is_refused(tmp_path):
    _, vision_path = checkpoint(tmp_path, "vision", 2)
    with pytest.raises(ValueError, match="none of --init-from .*vision.pt.* is an IMU-only checkpoint"):
        make_model("fused", dataclasses.replace(Widths(), imu_finger_base=True), [vision_path])


def test_only_the_fused_model_takes_it():
    with pytest.raises(ValueError, match="fused-model option"):
        TrackerModel("imu", dataclasses.replace(Widths(), imu_finger_base=True))
