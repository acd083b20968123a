"""Gravity-direction accuracy of our per-sensor orientation filter against VQF (Laidig & Seel
2023, PyPI `vqf`), a published 6-DoF filter, on the same simulated glove IMU traces.

    cargo run --release --example imu_trace -- out/gravity
    python models/eval/gravity_vs_vqf.py out/gravity [--markdown models/eval/gravity_vs_vqf.md]

Both filters see identical readings (noise, biases, scale errors, the 1.5-degree mounting
misalignment neither can know about); the error is the angle between each filter's gravity
direction in the sensor frame and the truth, over every sensor and sample after a 3 s warm-up.
`scripts/compare-gravity` runs both steps in a virtual environment of its own.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from vqf import VQF

WARMUP_S = 3.0


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def vqf_gravity(gyro: np.ndarray, accel: np.ndarray, rate_hz: float) -> np.ndarray:
    """Gravity (down) in the sensor frame from VQF's 6D quaternion (sensor to earth, z up)."""
    f = VQF(1.0 / rate_hz)
    q = f.updateBatch(np.ascontiguousarray(gyro, dtype=np.float64), np.ascontiguousarray(accel, dtype=np.float64))["quat6D"]
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # Third row of R(q) is earth z in sensor coordinates; down is its negative.
    up = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return -up


def evaluate(trace_dir: Path) -> dict:
    """Per-session and pooled errors (deg) of ours and VQF."""
    out = {}
    for path in sorted(trace_dir.glob("*.npz")):
        d = np.load(path)
        rate = float(d["rate_hz"][0])
        keep = d["t_s"] > WARMUP_S
        ours_err, vqf_err = [], []
        for i in range(d["accel_mps2"].shape[1]):
            ok = keep & (d["valid"][:, i] == 1)
            g_vqf = vqf_gravity(d["gyro_radps"][:, i], d["accel_mps2"][:, i], rate)
            ours_err.append(angle_deg(d["ours"][ok, i], d["truth"][ok, i]))
            vqf_err.append(angle_deg(g_vqf[ok], d["truth"][ok, i]))
        out[path.stem] = (np.concatenate(ours_err), np.concatenate(vqf_err))
    if not out:
        raise SystemExit(f"no .npz traces in {trace_dir} (run: cargo run --release --example imu_trace -- {trace_dir})")
    return out


def table(results: dict) -> str:
    lines = ["| session | ours median | ours p90 | ours p99 | VQF median | VQF p90 | VQF p99 |", "|---|---|---|---|---|---|---|"]
    pooled_o = np.concatenate([o for o, _ in results.values()])
    pooled_v = np.concatenate([v for _, v in results.values()])
    for name, (o, v) in list(results.items()) + [("**all**", (pooled_o, pooled_v))]:
        q = lambda e, p: f"{np.percentile(e, p):.2f}"
        lines.append(f"| {name} | {q(o, 50)} | {q(o, 90)} | {q(o, 99)} | {q(v, 50)} | {q(v, 90)} | {q(v, 99)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("traces", type=Path)
    p.add_argument("--markdown", type=Path, help="also write the table here")
    args = p.parse_args(argv)
    text = table(evaluate(args.traces))
    print("gravity direction error, degrees (all 12 sensors, after 3 s)\n")
    print(text)
    if args.markdown:
        args.markdown.write_text(
            "# Gravity direction accuracy: our filter vs VQF\n\n"
            "Regenerate: `scripts/compare-gravity`. Angle between each filter's gravity direction in\n"
            "the sensor frame and the truth, degrees, every sensor and sample after a 3 s warm-up;\n"
            "simulated glove (docs/simulator.md), 30 s per session, subject 5.\n\n" + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
