"""Time model sizes in ONNX Runtime (1 intra-op thread, the daemon's setting) side by side, with
untrained weights (the cost does not depend on them): back to back, and with a 14.5-ms pause
before each run as at 60 Hz.

    python -m avi_ht.latency                       # fused: the committed sizes vs cpu-small
    python -m avi_ht.latency --kinds fused,vision,imu
    python -m avi_ht.latency --onnx avi_ht_ume.onnx umetrack_vision.onnx imu_tracker.onnx   # files as they are
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort

from .export import export_onnx, session_options
from .nets import OUTPUT_NAMES, TrackerModel
from .train import PROFILES

# The training profiles' sizes ("cpu" made the committed models).
VARIANTS = {name: PROFILES[name]["widths"] for name in ("cpu", "cpu-small")}


def example_inputs(state_shape):
    rng = np.random.default_rng(0)
    rig_from_crop = np.tile(np.eye(4, dtype=np.float32), (1, 2, 1, 1))
    rig_from_crop[0, :, 2, 3] = 400.0
    return {
        "crops": rng.random((1, 2, 96, 96), dtype=np.float32),
        "crop_intrinsics": np.array([[[150.0, 47.5, 47.5]] * 2], np.float32),
        "rig_from_crop": rig_from_crop,
        "crop_valid": np.ones((1, 2), np.float32),
        "imu_window": rng.standard_normal((1, 14, 23, 3)).astype(np.float32),
        "imu_valid": np.ones((1, 12), np.float32),
        "state_in": np.zeros(state_shape, np.float32),
        "gravity_in_rig": np.array([[0.0, -0.94, 0.34]], np.float32),
    }


def time_model(kind, widths, runs=300, paused_runs=120):
    model = TrackerModel(kind, widths).eval()
    inputs = example_inputs(model.state_shape())
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.onnx"
        export_onnx(model, inputs, path)
        session = ort.InferenceSession(str(path), session_options(1), providers=["CPUExecutionProvider"])
    return {"parameters": sum(p.numel() for p in model.parameters()), **time_session(session, inputs, runs, paused_runs)}


def time_file(path: Path, runs=500, paused_runs=120):
    """An exported model as it is (trained weights; the cost does not depend on them, the graph does)."""
    session = ort.InferenceSession(str(path), session_options(1), providers=["CPUExecutionProvider"])
    state_shape = next(i.shape for i in session.get_inputs() if i.name == "state_in")
    return {"file_bytes": path.stat().st_size, **time_session(session, example_inputs(state_shape), runs, paused_runs)}


def time_session(session, inputs, runs, paused_runs):
    for _ in range(50):
        session.run(OUTPUT_NAMES, inputs)
    hot, paused = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        session.run(OUTPUT_NAMES, inputs)
        hot.append(time.perf_counter() - t0)
    for _ in range(paused_runs):
        time.sleep(0.0145)
        t0 = time.perf_counter()
        session.run(OUTPUT_NAMES, inputs)
        paused.append(time.perf_counter() - t0)
    ms = lambda a, q: round(float(np.percentile(a, q)) * 1e3, 3)
    return {"back_to_back_ms": {"p50": ms(hot, 50), "p90": ms(hot, 90), "p99": ms(hot, 99)},
            "at_60_hz_ms": {"p50": ms(paused, 50), "p90": ms(paused, 90), "p99": ms(paused, 99)}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kinds", default="fused")
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--onnx", type=Path, nargs="+", help="time these exported files instead (no torch model built)")
    a = p.parse_args(argv)
    if a.onnx:
        for path in a.onnx:
            print(f"{path.name}: {json.dumps(time_file(path))}", flush=True)
        return
    for kind in a.kinds.split(","):
        for name in a.variants.split(","):
            print(f"{kind} {name}: {json.dumps(time_model(kind, VARIANTS[name]))}", flush=True)


if __name__ == "__main__":
    main()
