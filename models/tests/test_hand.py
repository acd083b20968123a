"""The PyTorch hand model against the Rust one (shared fixture written by the Rust code)."""

import json
from pathlib import Path

import torch

from avi_ht.hand import HandKinematics
from avi_ht.losses import landmarks_in_rig

FIXTURE = Path(__file__).parent / "fixtures" / "fk_parity.json"


def test_fk_matches_rust_fixture():
    cases = json.loads(FIXTURE.read_text())
    assert len(cases) >= 10
    fk = HandKinematics().double()
    angles = torch.tensor([c["joint_angles"] for c in cases], dtype=torch.float64)
    wrist = torch.tensor([c["world_from_wrist"] for c in cases], dtype=torch.float64)
    side = torch.tensor([0.0 if c["side"] == "left" else 1.0 for c in cases], dtype=torch.float64)
    scale = torch.tensor([c["hand_scale"] for c in cases], dtype=torch.float64)
    expected = torch.tensor([c["landmarks"] for c in cases], dtype=torch.float64)
    got = landmarks_in_rig(fk, angles, wrist, side, scale)
    err = (got - expected).norm(dim=-1).max().item()
    assert err < 1e-6, f"max landmark difference {err} mm"


def test_fk_is_differentiable():
    fk = HandKinematics()
    angles = fk.neutral_pose()[None].clone().requires_grad_(True)
    fk(angles, torch.ones(1)).sum().backward()
    assert torch.isfinite(angles.grad).all() and angles.grad[0, :20].abs().sum() > 0
