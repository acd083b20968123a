"""python -m avi_ht.latency --onnx times an exported file as it is, with the contract's inputs."""

from pathlib import Path

from avi_ht.latency import time_file

MODELS = Path(__file__).resolve().parents[1]


def test_a_committed_model_is_timed_as_it_is():
    path = MODELS / "imu_tracker.onnx"
    timing = time_file(path, runs=20, paused_runs=3)
    assert timing["file_bytes"] == path.stat().st_size
    for pace in ("back_to_back_ms", "at_60_hz_ms"):
        p = timing[pace]
        assert 0 < p["p50"] <= p["p90"] <= p["p99"], (pace, p)
