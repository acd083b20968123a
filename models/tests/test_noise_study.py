"""The noise study scores only splits simulated with the evaluated dataset's motion settings."""

import json

import pytest

from avi_ht.evaluate import motion_settings, noise_study


def test_a_noise_split_with_other_motion_is_refused(tmp_path):
    split = tmp_path / "dataset-noise-1-bias-1"
    split.mkdir()
    (split / "manifest.json").write_text(json.dumps({"finger_lift_rad": 0.0, "distal_flex_rad": 0.0}))
    assert motion_settings(split) == {"finger_lift_rad": 0.0, "distal_flex_rad": 0.0}
    with pytest.raises(SystemExit, match=r"dataset-noise-1-bias-1 was made with .*'distal_flex_rad': 0.0.*'distal_flex_rad': 0.5"):
        noise_study(tmp_path, None, None, None, levels=[("white", 1.0, 1.0)],
                    motion={"finger_lift_rad": 0.0, "distal_flex_rad": 0.5})


def test_a_manifest_from_before_the_settings_counts_as_none(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"frames": 1}))
    assert motion_settings(tmp_path) == {"finger_lift_rad": 0.0, "distal_flex_rad": 0.0}
