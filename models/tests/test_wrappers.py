"""models/train and models/evaluate keep the caller's directory: a relative --data means the
directory the command was typed in, not models/."""

import subprocess
from pathlib import Path

MODELS = Path(__file__).resolve().parents[1]


def test_a_relative_dataset_path_is_the_callers(tmp_path):
    out = subprocess.run([str(MODELS / "evaluate"), "--data", "no-dataset-here", "--no-control"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert f"--data {tmp_path / 'no-dataset-here'}: no dataset there" in out.stderr, out.stderr
    assert not (MODELS / "no-dataset-here").exists()
