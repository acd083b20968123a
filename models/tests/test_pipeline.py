"""models/train: the trainer's crop recipes, the dataset it trains on, and its stages side by side."""

import json
import re
import sys
import time

import pytest

from avi_ht.pipeline import (CROP_RECIPE_NAMES, DISTAL_FLEX_RAD, EPOCHS, REPO, TRAIN_PROFILE, Stage, ensure_dataset,
                             parse_args, run_wave)
from avi_ht.train import CROP_RECIPES, PROFILES


def test_pipeline_offers_the_trainers_crop_recipes():
    assert CROP_RECIPE_NAMES == list(CROP_RECIPES)


def test_every_pipeline_profile_trains_one_of_the_trainers_profiles(tmp_path):
    for name in EPOCHS:
        assert TRAIN_PROFILE.get(name, name) in PROFILES, name
    # A schedule profile trains the `cpu` models, with its own epochs.
    args = parse_args(["--profile", "cpu-long"])
    for kind, epochs in (("vision", 16), ("fused", 12), ("imu", 24)):
        cmd = Stage(kind, args, tmp_path).cmd
        assert cmd[cmd.index("--profile") + 1] == "cpu"
        assert cmd[cmd.index("--epochs") + 1] == str(epochs) == str(EPOCHS["cpu-long"][kind])


def test_the_fused_stage_starts_its_fingers_from_the_imu_only_model(tmp_path):
    cmd = Stage("fused", parse_args([]), tmp_path).cmd
    assert "--imu-finger-base" in cmd
    # The finger base is copied from the IMU-only checkpoint, so that one must be among --init-from.
    start = cmd.index("--init-from") + 1
    assert str(tmp_path / "imu" / "best.pt") in cmd[start:start + 2]
    assert "--imu-finger-base" not in Stage("fused", parse_args(["--no-imu-finger-base"]), tmp_path).cmd
    assert "--imu-finger-base" not in Stage("vision", parse_args([]), tmp_path).cmd


def test_the_pipeline_trains_on_the_simulators_default_distal_flexion():
    source = (REPO / "sim" / "src" / "session.rs").read_text()
    found = re.search(r"pub const DEFAULT_DISTAL_FLEX_RAD: f64 = ([0-9.]+);", source)
    assert found, "DEFAULT_DISTAL_FLEX_RAD not found in sim/src/session.rs"
    assert float(found.group(1)) == DISTAL_FLEX_RAD


def test_a_dataset_made_without_the_asked_distal_flexion_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"distal_flex_rad": 0.0}))
    with pytest.raises(SystemExit, match=r"--distal-flex 0.5: .* was made with distal_flex_rad 0.0"):
        ensure_dataset(tmp_path, 0.5)
    ensure_dataset(tmp_path, 0.0)  # the same: nothing to make, nothing to refuse
    ensure_dataset(tmp_path)  # not asked: any dataset there is used


def test_a_dataset_with_or_without_two_hand_shards_is_refused_for_the_other(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"distal_flex_rad": 0.5}))  # from before --bimanual
    with pytest.raises(SystemExit, match=r"--bimanual: .* has no two-hand shards"):
        ensure_dataset(tmp_path, 0.5, bimanual=True)
    ensure_dataset(tmp_path, 0.5, bimanual=False)
    (tmp_path / "manifest.json").write_text(json.dumps({"distal_flex_rad": 0.5, "bimanual": True}))
    with pytest.raises(SystemExit, match=r"without --bimanual: .* has two-hand shards"):
        ensure_dataset(tmp_path, 0.5, bimanual=False)
    ensure_dataset(tmp_path, 0.5, bimanual=True)


class FakeStage:
    """A stage whose command is a small Python script instead of avi_ht.train."""

    def __init__(self, run_dir, script):
        self.run_dir = run_dir
        self.cmd = [sys.executable, "-c", script]

    @property
    def done(self):
        return (self.run_dir / "summary.json").exists()


# Writes its --threads to <run dir>/threads, waits for the other stage to have started (so it fails
# unless the two run side by side), then marks itself trained.
SIDE_BY_SIDE = """
import sys, time, pathlib
run, other = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
(run / "threads").write_text(sys.argv[sys.argv.index("--threads") + 1])
deadline = time.time() + 20
while not (other / "threads").exists():
    if time.time() > deadline:
        sys.exit("the other stage never started")
    time.sleep(0.05)
(run / "summary.json").write_text("{}")
"""


def stage(tmp_path, name, script, *argv):
    run_dir = tmp_path / name
    run_dir.mkdir(exist_ok=True)
    s = FakeStage(run_dir, script)
    s.cmd += [str(a) for a in argv]
    return s


def test_independent_stages_train_side_by_side_sharing_the_threads(tmp_path):
    a = stage(tmp_path, "vision", SIDE_BY_SIDE, tmp_path / "vision", tmp_path / "imu")
    b = stage(tmp_path, "imu", SIDE_BY_SIDE, tmp_path / "imu", tmp_path / "vision")
    run_wave([a, b], threads=2, jobs=2)
    assert a.done and b.done
    assert (a.run_dir / "threads").read_text() == "1" and (b.run_dir / "threads").read_text() == "1"


def test_a_stage_alone_gets_every_thread_and_a_trained_one_is_skipped(tmp_path):
    write_threads = "import sys, pathlib; pathlib.Path(sys.argv[1], 'threads').write_text(sys.argv[3])"
    done = stage(tmp_path, "vision", "import sys; sys.exit('a trained stage was run again')")
    (done.run_dir / "summary.json").write_text("{}")
    alone = stage(tmp_path, "imu", write_threads, tmp_path / "imu")
    run_wave([done, alone], threads=2, jobs=2)
    assert (alone.run_dir / "threads").read_text() == "2"


def test_a_failed_stage_is_named_with_its_log_and_stops_the_other(tmp_path):
    fails = stage(tmp_path, "fused", "import sys, time; time.sleep(0.5); print('loss is nan'); sys.exit(3)")
    slow = stage(tmp_path, "vision_control",
                 "import sys, time, pathlib; time.sleep(30); pathlib.Path(sys.argv[1], 'summary.json').write_text('{}')",
                 tmp_path / "vision_control")
    t0 = time.time()
    with pytest.raises(SystemExit, match=r"fused: training failed \(exit 3\); see .*fused/train.log"):
        run_wave([fails, slow], threads=2, jobs=2)
    assert time.time() - t0 < 20, "the other stage was waited for instead of stopped"
    assert "loss is nan" in (fails.run_dir / "train.log").read_text()
    assert not slow.done
