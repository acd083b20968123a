"""The fused model's tilt correction (nets.TiltCorrection): geometry, and that it stays out of the
way when the headset's gravity or the hand-back IMU is missing."""

import math

import torch

from avi_ht.nets import TiltCorrection, Widths, rotation_from_6d


def random_rotations(n, gen):
    return rotation_from_6d(torch.randn(n, 6, generator=gen, dtype=torch.float64))


def inputs(canon_from_wrist_true, wrist_from_back, gravity_canon):
    """An IMU window whose hand-back gravity is exactly what the true wrist rotation implies."""
    g_wrist = (canon_from_wrist_true.transpose(1, 2) @ gravity_canon[..., None])[..., 0]
    g_back = (wrist_from_back.T @ g_wrist[..., None])[..., 0]
    window = torch.zeros(len(g_back), 14, 23, 3, dtype=torch.float64)
    window[:, -1, 0] = g_back
    return window


def test_full_trust_gives_the_wrist_the_measured_tilt_and_keeps_its_heading():
    gen = torch.Generator().manual_seed(3)
    tilt = TiltCorrection(Widths()).double()
    with torch.no_grad():
        tilt.trust.bias.fill_(30.0)  # share ~1
    n = 64
    truth = random_rotations(n, gen)
    gravity = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen, dtype=torch.float64), dim=-1)
    window = inputs(truth, tilt.wrist_from_back, gravity)
    # Vision is off by a random rotation of up to ~20 degrees.
    axis = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen, dtype=torch.float64), dim=-1)
    angle = torch.rand(n, generator=gen, dtype=torch.float64) * math.radians(20)
    k = torch.zeros(n, 3, 3, dtype=torch.float64)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(1, 2)
    error = torch.eye(3, dtype=torch.float64) + torch.sin(angle)[:, None, None] * k + (1 - torch.cos(angle))[:, None, None] * (k @ k)
    vision = truth @ error
    corrected, share = tilt(vision, torch.zeros(n, Widths().head_hidden, dtype=torch.float64), gravity, window,
                            torch.ones(n, 12, dtype=torch.float64))
    assert torch.allclose(share, torch.ones(n, dtype=torch.float64))
    implied = (corrected.transpose(1, 2) @ gravity[..., None])[..., 0]
    measured = (truth.transpose(1, 2) @ gravity[..., None])[..., 0]
    assert (implied - measured).norm(dim=-1).max() < 1e-6, "the corrected wrist has the measured tilt"
    # Still rotations, and the correction turns only as far as the tilt needs (no heading change):
    # the corrected wrist is never further from vision than the tilt error itself.
    eye = torch.eye(3, dtype=torch.float64)
    assert (corrected @ corrected.transpose(1, 2) - eye).abs().max() < 1e-9
    assert torch.allclose(torch.det(corrected), torch.ones(n, dtype=torch.float64))
    turned = torch.acos((((vision.transpose(1, 2) @ corrected).diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1))
    implied_vision = (vision.transpose(1, 2) @ gravity[..., None])[..., 0]
    tilt_error = torch.acos((implied_vision * measured).sum(-1).clamp(-1, 1))
    assert (turned - tilt_error).abs().max() < 1e-6


def test_without_either_gravity_the_rotation_is_left_as_it_was():
    gen = torch.Generator().manual_seed(5)
    tilt = TiltCorrection(Widths()).double()
    n = 8
    vision = random_rotations(n, gen)
    gravity = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen, dtype=torch.float64), dim=-1)
    window = inputs(random_rotations(n, gen), tilt.wrist_from_back, gravity)
    h = torch.zeros(n, Widths().head_hidden, dtype=torch.float64)
    valid = torch.ones(n, 12, dtype=torch.float64)
    unknown = gravity.clone()
    unknown[:4] = 0.0  # no head tracker
    valid[4:, 0] = 0.0  # no hand-back IMU
    corrected, share = tilt(vision, h, unknown, window, valid)
    assert (share == 0).all()
    assert torch.allclose(corrected, vision, atol=1e-12)
    # Half trust (the initial state) turns half way: the normalised midpoint bisects the angle.
    corrected, share = tilt(vision, h, gravity, window, torch.ones(n, 12, dtype=torch.float64))
    assert torch.allclose(share, torch.full((n,), 0.5, dtype=torch.float64))
    angle = lambda a, b: torch.acos((a * b).sum(-1).clamp(-1, 1))
    down = lambda r: (r.transpose(1, 2) @ gravity[..., None])[..., 0]
    measured = (tilt.wrist_from_back @ window[:, -1, 0, :, None])[..., 0]
    assert torch.allclose(angle(down(corrected), measured), angle(down(vision), measured) / 2, atol=1e-9)
