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


def test_fine_tuning_trains_the_committed_fused_model_and_control_from_their_onnx_files(tmp_path):
    from avi_ht.pipeline import FINE_TUNE_EPOCHS, FINE_TUNE_LR, fine_tune_stages
    stages = dict((name, s.cmd) for s, name in fine_tune_stages(parse_args(["--fine-tune", "--crop-recipe", "loop"]), tmp_path))
    assert sorted(stages) == ["avi_ht_ume", "umetrack_vision", "umetrack_vision_control"]
    fused = stages["avi_ht_ume"]
    # Only the rebuilt model: not the vision-only and IMU-only checkpoints a from-scratch fused stage reads.
    start = fused.index("--init-from") + 1
    assert fused[start:start + 2] == [str(tmp_path / "onnx" / "avi_ht_ume.pt"), "--head-gravity"]
    # The committed model's options, so that every tensor fits (train.make_model refuses otherwise).
    for flag in ("--head-gravity", "--imu-finger-base"):
        assert flag in fused
    for cmd in stages.values():
        assert cmd[cmd.index("--lr") + 1] == str(FINE_TUNE_LR)
        assert cmd[cmd.index("--epochs") + 1] == str(FINE_TUNE_EPOCHS)
        assert cmd[cmd.index("--crop-recipe") + 1] == "loop"
    control = stages["umetrack_vision_control"]
    assert control[control.index("--kind") + 1] == "vision"
    assert control[control.index("--init-from") + 1] == str(tmp_path / "onnx" / "umetrack_vision_control.pt")
    assert [n for _, n in fine_tune_stages(parse_args(["--fine-tune", "--skip-control"]), tmp_path)] == \
        ["avi_ht_ume", "umetrack_vision"]
    again = dict((n, s.cmd) for s, n in fine_tune_stages(parse_args(["--fine-tune", "--epochs", "2", "--lr", "1e-4"]), tmp_path))
    assert again["avi_ht_ume"][again["avi_ht_ume"].index("--lr") + 1] == "0.0001"


def test_a_learning_rate_without_fine_tuning_is_refused():
    with pytest.raises(SystemExit):
        parse_args(["--lr", "1e-4"])
