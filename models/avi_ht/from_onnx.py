"""Rebuild a training checkpoint from a committed ONNX model, so a run can fine-tune the shipped
weights (`train.py --init-from`) instead of training from scratch. The repository keeps the ONNX
files, not the PyTorch checkpoints (models/README.md, "Fine-tuning the committed models").

    python -m avi_ht.from_onnx --onnx models/avi_ht_ume.onnx --data out/dataset --out models/runs/ume-onnx.pt

The exporter (export.py) names most initializers after the module's parameters; the rest it
changes on the way, and this undoes each change:
- a convolution followed by batch norm is folded into one convolution (`onnx::Conv_*`, weight and
  bias): the folded weight goes back into the convolution and batch norm is set so that in eval
  mode it adds the folded bias exactly, with its statistics (running mean and variance, and the
  scale that undoes them) measured on training frames, so that in train mode, with batch
  statistics, it also stays close to the shipped function;
- a linear layer applied to a 3-D input becomes a MatMul with the transposed weight (`onnx::MatMul_*`);
- a broadcast parameter is stored broadcast (`onnx::Add_*`, `onnx::Expand_*`).
Buffers (the hand model, the kinematic prior, the crop grid) are rebuilt by the model itself. The
result is checked: the rebuilt model must give the ONNX model's outputs (models/reference/<name>.npz)
to within 1e-4 (export.py's tolerance), or nothing is written.
"""

import argparse
import json
import re
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper

from . import data as D
from .export import widths_of
from .nets import INPUT_NAMES, OUTPUT_NAMES, TrackerModel

TOLERANCE = 1e-4
BN_FRAMES = 384  # training frames whose conv outputs give the batch-norm statistics


class RebuildError(Exception):
    """The ONNX file does not map onto the model its metadata names."""


def _suffix(name):
    m = re.search(r"_(\d+)$", name)
    return int(m.group(1)) if m else -1


def _onnx_meta(proto):
    return {p.key: p.value for p in proto.metadata_props}


def folded_pairs(model):
    """(conv, batch norm) pairs in forward order: the exporter folds each into one convolution."""
    pairs, previous = [], None
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            if not isinstance(previous, torch.nn.Conv2d) or previous.bias is not None:
                raise RebuildError(f"a batch norm not after a bias-free convolution: {module}")
            pairs.append((previous, module))
        previous = module
    return pairs


def rebuild(onnx_path: Path, reference_npz: Path | None = None):
    """The TrackerModel of an exported file, with its weights; batch norm holds the folded bias
    (identity statistics) until `calibrate_batch_norm` measures real ones."""
    proto = onnx.load(str(onnx_path))
    meta = _onnx_meta(proto)
    if "avi_ht_kind" not in meta or "avi_ht_widths" not in meta:
        raise RebuildError(f"{onnx_path}: no avi_ht_kind / avi_ht_widths metadata (not exported by export.py)")
    widths = widths_of({"widths": json.loads(meta["avi_ht_widths"])})
    model = TrackerModel(meta["avi_ht_kind"], widths).eval()
    inits = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    prefix = "model."
    by_name = {k[len(prefix):]: v for k, v in inits.items() if k.startswith(prefix)}
    unnamed = sorted((k for k in inits if not k.startswith(prefix)), key=_suffix)
    params = dict(model.named_parameters())
    filled = set()
    unused = []

    with torch.no_grad():
        for name, value in by_name.items():
            if name not in params:
                continue  # a buffer (rebuilt by the model)
            if tuple(params[name].shape) != value.shape:
                raise RebuildError(f"{name}: ONNX {value.shape}, model {tuple(params[name].shape)}")
            params[name].copy_(torch.from_numpy(value.copy()))
            filled.add(name)
        names_of = {id(p): n for n, p in params.items()}

        # Folded convolutions, in forward order, as (weight, bias) initializer pairs.
        convs = [k for k in unnamed if k.startswith("onnx::Conv_")]
        pairs = folded_pairs(model)
        if len(convs) != 2 * len(pairs):
            raise RebuildError(f"{len(convs)} folded conv initializers for {len(pairs)} conv + batch norm pairs")
        for (conv, bn), (kw, kb) in zip(pairs, zip(convs[0::2], convs[1::2])):
            w, b = inits[kw], inits[kb]
            if w.shape != tuple(conv.weight.shape) or b.shape != (conv.out_channels,):
                raise RebuildError(f"{names_of[id(conv.weight)]}: ONNX {w.shape}/{b.shape}, model {tuple(conv.weight.shape)}")
            conv.weight.copy_(torch.from_numpy(w.copy()))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)  # 1 / sqrt(var + eps) = 1
            bn.weight.fill_(1.0)
            bn.bias.copy_(torch.from_numpy(b.copy()))
            filled.update(names_of[id(p)] for p in (conv.weight, bn.weight, bn.bias))

        # Linear layers exported as MatMul with the transposed weight, in registration order. A layer
        # whose output the graph never reads (the IMU-only model's presence head) has no initializer:
        # it is skipped where its shape does not fit the next one, and left as initialised.
        matmuls = [k for k in unnamed if k.startswith("onnx::MatMul_")]
        linears = [m for m in model.modules() if isinstance(m, torch.nn.Linear) and names_of[id(m.weight)] not in filled]
        for key in matmuls:
            w = inits[key].T
            while linears and tuple(linears[0].weight.shape) != w.shape:
                linears.pop(0)
            if not linears:
                raise RebuildError(f"{key} {inits[key].shape}: no linear layer of the model fits it")
            layer = linears.pop(0)
            layer.weight.copy_(torch.from_numpy(np.ascontiguousarray(w)))
            filled.add(names_of[id(layer.weight)])

        # What is left are parameters stored broadcast: each must match exactly one initializer by
        # its shape once the size-1 axes are dropped. One that matches none is not in the graph
        # (check_against_reference then shows the outputs do not read it).
        rest = [k for k in unnamed if not k.startswith(("onnx::Conv_", "onnx::MatMul_"))]
        for name, p in params.items():
            if name in filled:
                continue
            fits = [k for k in rest if np.squeeze(inits[k]).shape == tuple(p.shape)]
            if not fits:
                unused.append(name)
                continue
            if len(fits) != 1:
                raise RebuildError(f"{name} {tuple(p.shape)}: {len(fits)} candidate initializers {fits}")
            p.copy_(torch.from_numpy(np.squeeze(inits[fits[0]]).copy()))
            rest.remove(fits[0])
            filled.add(name)
    if reference_npz is not None:
        check_against_reference(model, reference_npz)
    meta = dict(meta, unused_parameters=unused)
    return model, meta


def check_against_reference(model, reference_npz: Path):
    """The rebuilt model against the ONNX model's recorded outputs (export.py's reference frames,
    carrying the state as the ONNX run did)."""
    ref = np.load(reference_npz)
    frames = ref["in_crops"].shape[0]
    worst = 0.0
    with torch.no_grad():
        for i in range(frames):
            inputs = [torch.from_numpy(ref["in_" + k][i][None]) for k in INPUT_NAMES]
            out = model(*inputs)
            for k in OUTPUT_NAMES:
                mine = out[k].numpy()[0]
                theirs = ref["out_" + k][i]
                worst = max(worst, float((np.abs(mine - theirs) / np.maximum(1.0, np.abs(theirs))).max()))
    if worst > TOLERANCE:
        raise RebuildError(f"the rebuilt model differs from the ONNX model's reference outputs by {worst:.2e} "
                           f"(> {TOLERANCE:.0e})")
    return worst


def training_batches(split, frames=BN_FRAMES, seed=0, batch=48):
    """Contract inputs of `frames` training frames drawn at random, `batch` at a time, zero state."""
    idx = np.sort(np.random.default_rng(seed).choice(len(split), size=min(frames, len(split)), replace=False))
    for chunk in np.array_split(idx, max(1, len(idx) // batch)):
        b = D.batch_tensors(split, chunk, "cpu")
        yield [b[k] for k in INPUT_NAMES[:6]] + [None, b["gravity_in_rig"]]


def calibrate_batch_norm(model, batches):
    """Batch-norm statistics measured on `batches` (lists of the contract's inputs; a None state is
    zeros), with the eval-mode function unchanged: for a folded bias b and measured mean m / variance
    v of the conv output, running (m, v), scale sqrt(v + eps) and shift b + m give
    (z - m) / sqrt(v + eps) * sqrt(v + eps) + b + m = z + b."""
    pairs = folded_pairs(model)
    sums = {id(bn): [0.0, 0.0, 0] for _, bn in pairs}

    def hook(bn):
        def record(_module, inputs, _output):
            z = inputs[0].detach().double()
            acc = sums[id(bn)]
            acc[0] = acc[0] + z.sum((0, 2, 3))
            acc[1] = acc[1] + (z * z).sum((0, 2, 3))
            acc[2] += z.shape[0] * z.shape[2] * z.shape[3]
        return record

    handles = [bn.register_forward_hook(hook(bn)) for _, bn in pairs]
    model.eval()
    with torch.no_grad():
        for inputs in batches:
            inputs = list(inputs)
            if inputs[6] is None:
                inputs[6] = torch.zeros((inputs[0].shape[0],) + model.state_shape()[1:])
            model(*inputs)
    for h in handles:
        h.remove()
    if pairs and sums[id(pairs[0][1])][2] == 0:
        raise RebuildError("no frames to measure the batch-norm statistics on")
    with torch.no_grad():
        for _, bn in pairs:
            s, ss, n = sums[id(bn)]
            mean = (s / n).float()
            var = (ss / n - (s / n) ** 2).clamp_min(0.0).float()
            folded_bias = bn.bias.clone()
            bn.running_mean.copy_(mean)
            bn.running_var.copy_(var)
            bn.weight.copy_(torch.sqrt(var + bn.eps))
            bn.bias.copy_(folded_bias + mean)
    return model


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--onnx", type=Path, required=True)
    p.add_argument("--data", type=Path, required=True, help="dataset whose training frames give batch-norm statistics")
    p.add_argument("--out", type=Path, required=True, help="checkpoint to write (train.py --init-from reads it)")
    p.add_argument("--reference", type=Path, help="reference outputs (default models/reference/<name>.npz)")
    a = p.parse_args(argv)
    reference = a.reference or a.onnx.parent / "reference" / (a.onnx.stem + ".npz")
    try:
        model, meta = rebuild(a.onnx, reference)
        calibrate_batch_norm(model, training_batches(D.load_split(a.data, "train", max_shards=4)))
        worst = check_against_reference(model, reference)
    except RebuildError as e:
        raise SystemExit(f"{a.onnx}: {e}")
    record = a.onnx.parent / "reference" / (a.onnx.stem + ".json")  # export.py's: the first training's config
    info = json.loads(record.read_text()) if record.exists() else {}
    config = dict(info.get("training", {}).get("config", {}), kind=meta["avi_ht_kind"],
                  widths=json.loads(meta["avi_ht_widths"]), rebuilt_from=str(a.onnx))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"model": model.state_dict(), "config": config}, a.out)
    print(json.dumps({"onnx": str(a.onnx), "out": str(a.out), "kind": meta["avi_ht_kind"],
                      "max_scaled_diff": worst}))


if __name__ == "__main__":
    main()
