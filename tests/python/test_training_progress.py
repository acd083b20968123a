"""models/avi_ht/progress.py: the pipeline's console line reads each stage's train.log."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("progress", ROOT / "models" / "avi_ht" / "progress.py")
progress = importlib.util.module_from_spec(spec)
spec.loader.exec_module(progress)


def test_share_done_and_time_left_from_the_newest_step_line(tmp_path):
    log = tmp_path / "train.log"
    assert progress.stage_progress(log, 8) is None  # not started: no log yet
    log.write_text('{"kind": "fused"}\n'
                   "epoch 0 step 25/100 loss 1.000 mkpe 20.00 elapsed 60s\n"
                   'validation {"val_mkpe": 12.0}\n'
                   "epoch 1 step 50/100 loss 0.500 mkpe 10.00 elapsed 300s\n")
    done, elapsed, left = progress.stage_progress(log, 3)
    assert abs(done - 0.5) < 1e-9 and elapsed == 300 and abs(left - 300) < 1e-9
    line = progress.status_line([("fused", log, 3), ("imu", tmp_path / "absent.log", 8)])
    assert line == "fused 50% (5:00, about 5:00 left)  imu starting", line


def test_a_step_line_says_what_finished_and_the_time_left_from_the_last_run():
    import io

    now = [100.0]
    out = io.StringIO()
    steps = progress.StepProgress("evaluate", expected_s=600.0, out=out, clock=lambda: now[0])
    now[0] += 90.0
    steps.step("fused", 42.5)
    steps.note("making the noise study's test split")
    now[0] += 600.0
    steps.step("shift_1", 3.0)
    assert out.getvalue().splitlines() == [
        "evaluate: fused done in 42.5 s (step 1; 1:30 in, about 8:30 left)",
        "evaluate: making the noise study's test split",
        "evaluate: shift_1 done in 3.0 s (step 2; 11:30 in, longer than the last run)",
    ]
    quiet = io.StringIO()
    progress.StepProgress("evaluate", out=quiet, clock=lambda: 0.0).step("vision", 1.0)
    assert quiet.getvalue() == "evaluate: vision done in 1.0 s (step 1; 0:00 in)\n", "no last run: no estimate"
