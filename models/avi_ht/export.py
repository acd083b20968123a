"""Export a trained model to one ONNX file that satisfies docs/model-contract.md, check ONNX Runtime
against PyTorch on real test-split frames, and record reference inputs/outputs for CI.

    python -m avi_ht.export --weights models/runs/fused/best.pt --name avi_ht_ume --data out/dataset
"""

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from . import data as D
from .constants import CONTRACT_VERSION
from .nets import INPUT_NAMES, OUTPUT_NAMES, TrackerModel, Widths

OPSET = 17
MODELS_DIR = Path(__file__).resolve().parents[1]


class ContractWrapper(torch.nn.Module):
    """The model with the contract's inputs and outputs. `touch` names inputs the model does not
    read (found by `export_onnx`)."""

    def __init__(self, model, touch=()):
        super().__init__()
        self.model = model
        self.touch = list(touch)

    def forward(self, crops, crop_intrinsics, rig_from_crop, crop_valid, imu_window, imu_valid, state_in,
                gravity_in_rig):
        inputs = dict(zip(INPUT_NAMES, (crops, crop_intrinsics, rig_from_crop, crop_valid, imu_window, imu_valid,
                                        state_in, gravity_in_rig)))
        out = self.model(*inputs.values())
        # The contract has every model declare every input, but the exporter drops inputs a model
        # does not use (the vision model ignores the IMU). A zero-weight touch of one element of each
        # of those keeps them in the graph; non-finite values are masked so they cannot leak into an
        # output. Inputs the model uses need no touch (fewer nodes on the per-frame path).
        if self.touch:
            touch = sum(torch.where(torch.isfinite(inputs[k].flatten()[:1]), inputs[k].flatten()[:1], torch.zeros(1))
                        for k in self.touch)
            out["hand_present"] = out["hand_present"] + 0.0 * touch
        return tuple(out[k] for k in OUTPUT_NAMES)


def export_onnx(model, example: dict, path: Path) -> "ContractWrapper":
    """Export with every contract input in the graph: a first export shows which inputs the model does
    not read (the exporter drops them), a second touches exactly those. Returns the wrapper exported."""
    def once(touch):
        wrapper = ContractWrapper(model, touch).eval()
        torch.onnx.export(
            wrapper, tuple(torch.from_numpy(example[k]) for k in INPUT_NAMES), str(path),
            input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, opset_version=OPSET, dynamo=False,
            do_constant_folding=True,
        )
        return wrapper
    first = once(())
    present = {i.name for i in onnx.load(str(path)).graph.input}
    missing = [k for k in INPUT_NAMES if k not in present]
    return once(missing) if missing else first


def widths_of(config: dict) -> Widths:
    """The Widths a training config recorded (older configs lack the newer fields: their defaults)."""
    return Widths(**{**config["widths"], "stages": tuple(config["widths"]["stages"])})


def load_trained(weights: Path) -> TrackerModel:
    ck = torch.load(weights, map_location="cpu", weights_only=False)
    config = ck["config"]
    model = TrackerModel(config["kind"], widths_of(config))
    # Older checkpoints stored the hand model's buffers (they now always come from calib/) and an
    # all-zero IMU attention bias (no longer a tensor); every weight must still be there.
    stale = ("fk.", "imu.no_bias")
    missing, _ = model.load_state_dict({k: v for k, v in ck["model"].items() if not k.startswith(stale)}, strict=False)
    if missing:
        raise SystemExit(f"{weights}: missing weights {missing}")
    return model.eval()


def frame_inputs(split, i, state):
    b = D.batch_tensors(split, np.array([i]), "cpu")
    return {
        "crops": b["crops"].numpy(), "crop_intrinsics": b["crop_intrinsics"].numpy(),
        "rig_from_crop": b["rig_from_crop"].numpy(), "crop_valid": b["crop_valid"].numpy(),
        "imu_window": b["imu_window"].numpy(), "imu_valid": b["imu_valid"].numpy(), "state_in": state,
        "gravity_in_rig": b["gravity_in_rig"].numpy(),
    }


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def session_options(threads=1):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return so


def export(weights: Path, name: str, data_dir: Path, out_dir: Path = MODELS_DIR, frames=24):
    model = load_trained(weights)
    ck = torch.load(weights, map_location="cpu", weights_only=False)
    state_shape = model.state_shape()
    test = D.load_split(data_dir, "test", max_shards=2)
    example = frame_inputs(test, 0, np.zeros(state_shape, np.float32))
    path = out_dir / f"{name}.onnx"
    wrapper = export_onnx(model, example, path)
    proto = onnx.load(str(path))
    meta = {"avi_ht_contract": CONTRACT_VERSION, "avi_ht_kind": model.kind, "avi_ht_name": name,
            "avi_ht_widths": json.dumps(model.w.to_dict()),
            # Declared but not read (model-contract.md): the tracker need not say it lacks them.
            "avi_ht_unused_inputs": ",".join(wrapper.touch)}
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))

    # ONNX Runtime vs PyTorch over a run of consecutive frames, carrying the recurrent state.
    session = ort.InferenceSession(str(path), session_options(1), providers=["CPUExecutionProvider"])
    state_t = np.zeros(state_shape, np.float32)
    state_o = np.zeros(state_shape, np.float32)
    max_diff = 0.0
    per_output = {k: 0.0 for k in OUTPUT_NAMES}
    reference = {}
    with torch.no_grad():
        for i in range(frames):
            inp_o = frame_inputs(test, i, state_o)
            outs = session.run(OUTPUT_NAMES, inp_o)
            inp_t = frame_inputs(test, i, state_t)
            ref = wrapper(*(torch.from_numpy(inp_t[k]) for k in INPUT_NAMES))
            for k, o, r in zip(OUTPUT_NAMES, outs, ref):
                # Within 1e-4, relative to the value's size where it is above 1 (translations in mm).
                scaled = np.abs(o - r.numpy()) / np.maximum(1.0, np.abs(r.numpy()))
                per_output[k] = max(per_output[k], float(scaled.max()))
                max_diff = max(max_diff, float(scaled.max()))
            state_o = outs[OUTPUT_NAMES.index("state_out")]
            state_t = ref[OUTPUT_NAMES.index("state_out")].numpy()
            if i < 3:
                for k in INPUT_NAMES:
                    reference.setdefault("in_" + k, []).append(inp_o[k][0])
                for k, o in zip(OUTPUT_NAMES, outs):
                    reference.setdefault("out_" + k, []).append(o[0])
    if max_diff > 1e-4:
        raise SystemExit(f"{name}: ONNX Runtime differs from PyTorch by {max_diff:.2e} (> 1e-4): {per_output}")
    # Uncompressed: the Rust tests read it with our own .npz reader (stored entries only).
    np.savez(out_dir / "reference" / f"{name}.npz", **{k: np.stack(v) for k, v in reference.items()})

    # Latency in ONNX Runtime on one core (intra-op threads 1), the daemon's setting.
    inputs = frame_inputs(test, 5, np.zeros(state_shape, np.float32))
    for _ in range(50):
        session.run(OUTPUT_NAMES, inputs)
    times = []
    for _ in range(500):
        t0 = time.perf_counter()
        session.run(OUTPUT_NAMES, inputs)
        times.append((time.perf_counter() - t0) * 1e3)
    times = np.array(times)
    info = {
        "name": name, "kind": model.kind, "file": path.name, "sha256": sha256(path), "bytes": path.stat().st_size,
        "contract_version": CONTRACT_VERSION, "opset": OPSET, "state_shape": list(state_shape),
        "parameters": sum(p.numel() for p in model.parameters()),
        "ort_vs_torch_max_scaled_diff": max_diff, "ort_vs_torch_per_output": per_output, "ort_version": ort.__version__, "torch_version": torch.__version__,
        "latency_ms_1_thread": {"p50": float(np.percentile(times, 50)), "p90": float(np.percentile(times, 90)),
                                "p99": float(np.percentile(times, 99)), "runs": len(times)},
        "training": {"config": ck["config"], "validation": ck.get("validation")},
    }
    (out_dir / "reference" / f"{name}.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps({k: info[k] for k in ("name", "sha256", "ort_vs_torch_per_output", "latency_ms_1_thread")}))
    return info


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", type=Path, required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--out", type=Path, default=MODELS_DIR)
    a = p.parse_args(argv)
    (a.out / "reference").mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(2)
    export(a.weights, a.name, a.data, a.out)


if __name__ == "__main__":
    main()
