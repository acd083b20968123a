"""distal_reading and pip_probe compare a lockstep and a distal-flex dataset of the same sessions;
a pair that differs in anything else is refused with both names."""

import json

import numpy as np
import pytest

from avi_ht.distal_reading import check_pair, check_same_sessions, reading


def manifest(tmp_path, name, **fields):
    base = {"format": "avi-ht-shards/1", "subjects": [0, 1], "seconds_per_session": 30.0, "finger_lift_rad": 0.0,
            "frames": 10, "bytes": 100, "wall_s": 1.0, "frames_per_s": 10.0, "shards": []}
    d = tmp_path / name
    d.mkdir()
    (d / "manifest.json").write_text(json.dumps({**base, **fields}))
    return d


def test_a_pair_that_differs_only_in_distal_flex_passes(tmp_path):
    lock = manifest(tmp_path, "lock", frames=5)  # run fields (frames, wall time) may differ
    distal = manifest(tmp_path, "distal", distal_flex_rad=0.5)
    check_pair(lock, distal)


def test_the_flex_must_be_off_in_the_first_and_on_in_the_second(tmp_path):
    lock = manifest(tmp_path, "lock")
    distal = manifest(tmp_path, "distal", distal_flex_rad=0.5)
    with pytest.raises(SystemExit, match="must be made without --distal-flex"):
        check_pair(distal, lock)
    with pytest.raises(SystemExit, match="must be made without --distal-flex"):
        check_pair(lock, manifest(tmp_path, "other", distal_flex_rad=0.0))


def test_another_simulator_difference_is_named(tmp_path):
    lock = manifest(tmp_path, "lock")
    distal = manifest(tmp_path, "distal", distal_flex_rad=0.5, finger_lift_rad=0.45)
    with pytest.raises(SystemExit, match="differ in more than --distal-flex: finger_lift_rad"):
        check_pair(lock, distal)


class FakeSplit:
    def __init__(self, wrists):
        self.arrays = {"rig_from_wrist": wrists}


def test_different_sessions_are_refused(tmp_path):
    wrists = np.tile(np.eye(4, dtype=np.float32), (3, 1, 1))
    moved = wrists.copy()
    moved[1, 0, 3] = 5.0
    check_same_sessions(tmp_path / "a", tmp_path / "b", FakeSplit(wrists), FakeSplit(wrists.copy()))
    with pytest.raises(SystemExit, match="not the same sessions"):
        check_same_sessions(tmp_path / "a", tmp_path / "b", FakeSplit(wrists), FakeSplit(moved))


def test_reading_is_the_share_of_the_flexion_followed():
    true = np.array([0.1, -0.2, 0.3, 0.0])
    assert reading(true, true) == pytest.approx(1.0)
    assert reading(true, 0.25 * true) == pytest.approx(0.25)
    assert reading(true, np.zeros(4)) == pytest.approx(0.0)
