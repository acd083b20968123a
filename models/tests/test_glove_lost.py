"""The evaluation's "glove lost" split of the fused model's gain (evaluate.glove_lost_rows) on a
split whose truth comes from the torch FK, so every error is known."""

import numpy as np
import torch

from avi_ht.evaluate import glove_lost_rows
from avi_ht.hand import HandKinematics
from avi_ht.losses import landmarks_in_rig


def test_the_gain_splits_into_the_gloves_share_and_the_rest():
    fk = HandKinematics()
    n = 40
    gen = np.random.default_rng(3)
    angles = (0.3 * gen.standard_normal((n, 22))).astype(np.float32)
    rig_from_wrist = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    rig_from_wrist[:, :3, 3] = [0.0, -100.0, 400.0]
    side, scale = np.ones(n, np.float32), np.ones(n, np.float32)
    with torch.no_grad():
        truth = landmarks_in_rig(fk, torch.from_numpy(angles), torch.from_numpy(rig_from_wrist),
                                 torch.from_numpy(side), torch.from_numpy(scale)).numpy()

    class Split:
        arrays = {"joint_angles": angles, "rig_from_wrist": rig_from_wrist, "hand_side": side, "hand_scale": scale,
                  "landmarks_rig": truth}

    def predicted(wrist_offset_mm):
        moved = rig_from_wrist.copy()
        moved[:, 0, 3] += wrist_offset_mm
        return {"joint_angles": angles, "rig_from_wrist": moved}

    heavy = np.arange(n) < 10
    # The wrist only: vision 8 mm off everywhere; the fused model's vision path 4 mm off, with the
    # glove or without, except on the occluded frames, where the glove brings it to 2 mm.
    fused = predicted(4.0)
    fused["rig_from_wrist"][heavy, 0, 3] -= 2.0
    # The vision model's angles are 0.1 rad off on every finger DoF; the fused model's are exact.
    vision = predicted(8.0)
    vision["joint_angles"] = angles.copy()
    vision["joint_angles"][:, :20] += 0.1
    result = glove_lost_rows(fk, Split(), heavy, vision, predicted(4.0), fused)
    rows, steps = list(result["rows"].values()), list(result["reductions"].values())
    vision_row, composite, no_glove, fused_row = rows
    assert np.isclose(no_glove["all"]["MKPE"], 4.0, atol=1e-3) and np.isclose(no_glove["all"]["MKPE.T"], 0.0, atol=1e-3)
    assert np.isclose(fused_row["heavy"]["wrist mm"], 2.0, atol=1e-3)
    assert np.isclose(fused_row["heavy"]["wrist deg"], 0.0, atol=1e-2)
    # The composite keeps vision's fingers and takes the fused model's wrist position.
    assert np.isclose(composite["all"]["MKPE.T"], vision_row["all"]["MKPE.T"]) and vision_row["all"]["MKPE.T"] > 1.0
    assert np.isclose(composite["heavy"]["wrist mm"], 2.0, atol=1e-3)
    target, position, rest, glove = steps
    assert np.isclose(glove["heavy"]["MKPE"], 50.0, atol=0.1)
    all_fused = (4.0 * 30 + 2.0 * 10) / 40
    assert np.isclose(glove["all"]["MKPE"], 100.0 * (4.0 - all_fused) / 4.0, atol=0.1)
    assert np.isclose(rest["all"]["MKPE.T"], 100.0, atol=0.1), "the fingers' error is all in the rest"
    for label in ("all", "heavy"):  # the parts compose: (1 - target) = (1 - position)(1 - rest)
        assert np.isclose(1 - target[label]["MKPE"] / 100, (1 - position[label]["MKPE"] / 100) * (1 - rest[label]["MKPE"] / 100))


def test_a_control_that_is_not_there_is_named(tmp_path, capsys):
    import pytest

    from avi_ht.evaluate import main
    with pytest.raises(SystemExit):
        main(["--control", str(tmp_path / "missing.onnx"), "--out", str(tmp_path / "eval")])
    assert "missing.onnx: no such file" in capsys.readouterr().err
    assert not (tmp_path / "eval").exists(), "nothing is written"
