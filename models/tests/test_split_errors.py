"""split_errors' occlusion-target line (the fused model's reductions against vision-only) and its
turned crops."""

import numpy as np

from avi_ht.data import turn_crops
from avi_ht.split_errors import occlusion_gains, wrist_by_activity, wrist_rotation_error_deg


def row(mkpe, f_mkpe):
    return {"MKPE": mkpe, "F.MKPE": f_mkpe}


def test_reductions_and_verdict():
    vision = {"all": row(10.0, 20.0), "heavily occluded": row(20.0, 20.0)}
    fused = {"all": row(8.0, 10.0), "heavily occluded": row(12.0, 15.0)}
    line = occlusion_gains(vision, fused)
    assert line == ("MKPE reduction 20.00% all, 40.00% heavily occluded (larger there); "
                    "F.MKPE reduction 50.00% all, 25.00% heavily occluded (not larger there)")


class FakeSplit:
    def __init__(self, n):
        gen = np.random.default_rng(0)
        self.arrays = {
            "crops": gen.integers(0, 256, (n, 2, 96, 96), dtype=np.uint8),
            "crop_intrinsics": np.tile(np.array([100.0, 47.5, 47.5], np.float32), (n, 2, 1)),
            "rig_from_crop": np.tile(np.eye(4, dtype=np.float32), (n, 2, 1, 1)),
            "crop_valid": np.ones((n, 2), np.uint8),
        }
        self.arrays["crop_valid"][0, 1] = 0

    def __len__(self):
        return len(self.arrays["crops"])


def test_turn_crops_moves_every_valid_view_and_is_seeded():
    split, again = FakeSplit(300), FakeSplit(300)
    before = {k: v.copy() for k, v in split.arrays.items()}
    turn_crops(split, chunk=128)  # more than one chunk
    turn_crops(again, chunk=128)
    a = split.arrays
    for k in ("crops", "crop_intrinsics", "rig_from_crop"):
        assert np.array_equal(a[k], again.arrays[k]), f"{k}: the same seed gives the same turn"
    moved = ~np.isclose(a["rig_from_crop"], before["rig_from_crop"]).reshape(300, 2, -1).all(-1)
    assert moved[a["crop_valid"] > 0].all(), "every valid view's camera turns"
    assert not moved[0, 1] and np.array_equal(a["crops"][0, 1], before["crops"][0, 1]), "an invalid view is left alone"
    assert a["crops"].dtype == np.uint8


def test_wrist_rotation_error_is_the_angle_between_the_orientations():
    def about_z(deg):
        m = np.eye(4)
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        m[:2, :2] = [[c, -s], [s, c]]
        return m
    true = np.stack([about_z(10.0), about_z(-30.0)])
    pred = np.stack([about_z(25.0), about_z(-30.0)])
    pred[:, :3, 3] = 100.0  # position plays no part
    assert np.allclose(wrist_rotation_error_deg(true, pred), [15.0, 0.0], atol=1e-6)


def test_wrist_by_activity_lists_only_activities_with_enough_occluded_frames():
    class Split:
        # Names by activity id (not by shard: a split's shards need not follow the id order).
        activities = {7: "typing", 100: "pouring"}
        arrays = {"activity": np.array([7] * 30 + [100] * 30, np.uint16)}
    heavy = np.zeros(60, bool)
    heavy[:25] = True  # 25 occluded typing frames
    heavy[30:35] = True  # 5 occluded pouring frames: too few
    wrist_mm = np.where(np.arange(60) < 30, 10.0, 99.0)
    text = wrist_by_activity(Split(), heavy, wrist_mm, np.full(60, 3.0))
    assert "typing" in text and "pouring" not in text
    assert "   25 occluded frames  wrist  10.00 mm  3.00 deg" in text


def test_an_unknown_option_is_named_not_taken_for_a_path():
    import pytest

    from avi_ht.split_errors import main
    with pytest.raises(SystemExit, match="unknown option --turn-crop "):
        main(["--turn-crop", "data", "val", "models"])


def test_no_glove_override_reports_every_imu_missing():
    """--no-glove's input: every sensor invalid and every feature zero, as the tracker reports a lost glove."""
    from avi_ht.evaluate import sensor_subset

    class Split:
        arrays = {"imu_window": np.ones((4, 14, 23, 3), np.float32), "imu_valid": np.ones((4, 12), np.uint8)}
    window, valid = sensor_subset(Split(), [])(2)
    assert valid.shape == (12,) and not valid.any()
    assert window.shape == (14, 23, 3) and not window.any()
    assert Split.arrays["imu_window"].all(), "the split itself is left alone"


def test_wrist_tilt_error_sees_tilt_and_not_heading():
    from avi_ht.evaluate import wrist_tilt_error_deg

    def about(axis, deg):
        m = np.eye(4)
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m
    true = np.stack([np.eye(4)] * 4)
    # Gravity along the rig's +y: a turn about y is heading, one about x tilts.
    # Last: 40 deg about (1, 1, 0) / sqrt 2, where the x sign of gravity changes the tilt.
    k = np.array([[0, 0, 1], [0, 0, -1], [-1, 1, 0]]) / np.sqrt(2)
    skewed = np.eye(4)
    skewed[:3, :3] = np.eye(3) + np.sin(np.radians(40)) * k + (1 - np.cos(np.radians(40))) * k @ k
    pred = np.stack([about(1, 30.0), about(0, 12.0), about(0, 12.0), skewed])
    gravity = np.array([[0, 1, 0], [0, 1, 0], [0, 0, 0], [0.6, 0.8, 0]], np.float32)
    side = np.array([0, 0, 0, 1])
    tilt = wrist_tilt_error_deg(true, pred, gravity, side)
    assert np.isclose(tilt[0], 0.0, atol=1e-5), "heading is not tilt"
    assert np.isclose(tilt[1], 12.0, atol=1e-4)
    assert np.isnan(tilt[2]), "gravity unknown"
    # A right hand's gravity has x negated: (0.6, 0.8) is (-0.6, 0.8) in the rig.
    def tilt_of(g):
        return np.degrees(np.arccos(np.clip(g @ (pred[3][:3, :3].T @ g), -1, 1)))
    assert np.isclose(tilt[3], tilt_of(np.array([-0.6, 0.8, 0.0])), atol=1e-4)
    assert abs(tilt_of(np.array([0.6, 0.8, 0.0])) - tilt[3]) > 5.0, "the sign matters for this turn"
