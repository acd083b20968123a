"""The fused model's wrist-from-fusion residual (Widths.wrist_from_fusion): it starts as a no-op, so
a fused model initialised from the vision model begins with vision's wrist, and once trained it moves
the wrist position only, through the per-view pixel and depth."""

import dataclasses
import math

import pytest
import torch

from avi_ht.nets import TrackerModel, Widths


def contract_inputs(b=3, seed=0):
    gen = torch.Generator().manual_seed(seed)
    rig_from_crop = torch.eye(4).expand(b, 2, 4, 4).clone()
    # The second camera 60 mm to the side, turned so that both optical axes meet 400 mm ahead.
    a = -math.atan2(60.0, 400.0)
    rig_from_crop[:, 1, :3, :3] = torch.tensor([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    rig_from_crop[:, 1, 0, 3] = 60.0
    return (torch.rand(b, 2, 96, 96, generator=gen), torch.tensor([[[150.0, 47.5, 47.5]] * 2] * b), rig_from_crop,
            torch.ones(b, 2), torch.randn(b, 14, 23, 3, generator=gen), torch.ones(b, 12),
            torch.zeros(b, 32, 6, 6), torch.tensor([[0.0, -1.0, 0.0]] * b))


def models():
    torch.manual_seed(5)
    plain = TrackerModel("fused", Widths()).eval()
    refined = TrackerModel("fused", dataclasses.replace(Widths(), wrist_from_fusion=True)).eval()
    missing = refined.load_state_dict(plain.state_dict(), strict=False).missing_keys
    assert sorted(missing) == ["wrist_refine.bias", "wrist_refine.weight"]
    return plain, refined


def test_the_residual_starts_as_a_no_op():
    plain, refined = models()
    x = contract_inputs()
    with torch.no_grad():
        a, b = plain(*x), refined(*x)
    for name in ("rig_from_wrist", "joint_angles", "state_out", "imu_attention"):
        assert torch.equal(a[name], b[name]), name


def test_a_trained_residual_moves_the_wrist_position_and_nothing_else():
    plain, refined = models()
    with torch.no_grad():
        refined.wrist_refine.bias.copy_(torch.tensor([0.05, 0.0, 0.1, 0.05, 0.0, 0.1]))
    x = contract_inputs()
    with torch.no_grad():
        a, b = plain(*x), refined(*x)
    moved = (a["rig_from_wrist"][:, :3, 3] - b["rig_from_wrist"][:, :3, 3]).norm(dim=-1)
    assert (moved > 1.0).all(), moved  # mm
    assert torch.equal(a["rig_from_wrist"][:, :3, :3], b["rig_from_wrist"][:, :3, :3])
    assert torch.equal(a["joint_angles"], b["joint_angles"])


def test_only_the_fused_model_takes_it():
    with pytest.raises(ValueError, match="fused-model option"):
        TrackerModel("vision", dataclasses.replace(Widths(), wrist_from_fusion=True))
