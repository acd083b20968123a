"""A reference for `distal_reading`: a plain CNN trained for the four long-finger PIP angles alone
(L1, Adam 1e-3, batches of 64 random frames, no augmentation, no recurrent state) on the distal-flex
training split, scored after every epoch the way `distal_reading` scores a tracker model. It shows
how much of the distal flexion these crops give away to a network whose only task it is
(BENCHMARKS.md, "Distal flexion"); a tracker model far below it is not reading the fingers.

    .venv/bin/python -m avi_ht.pip_probe LOCKSTEP_DATASET DISTAL_DATASET EPOCHS [--backbone plain|tracker]

(from models/). `--backbone tracker` puts the tracker's own convolutional backbone
(`nets.VisionEncoder`, profile `cpu`) under the probe's head."""
import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from . import data as D
from .distal_reading import PIP, check_pair, check_same_sessions, reading_row, tip_hidden_by_object
from .nets import CROP, MAP, VisionEncoder, Widths


def plain_backbone():
    """Per view: four stride-2 stages of two 3x3 convolutions, 24-96 channels, 96 -> 6 cells."""
    layers, cin = [], 1
    for c in (24, 48, 64, 96):
        layers += [nn.Conv2d(cin, c, 3, 2, 1), nn.BatchNorm2d(c), nn.ReLU(),
                   nn.Conv2d(c, c, 3, 1, 1), nn.BatchNorm2d(c), nn.ReLU()]
        cin = c
    return nn.Sequential(*layers), cin


class PipProbe(nn.Module):
    def __init__(self, backbone="plain"):
        super().__init__()
        if backbone == "plain":
            self.backbone, channels = plain_backbone()
        else:
            self.backbone, channels = VisionEncoder(Widths()).backbone, Widths().stages[-1]
        self.per_view = nn.Sequential(nn.Flatten(), nn.Linear(channels * MAP * MAP, 128), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(256, 128), nn.ReLU(), nn.Linear(128, len(PIP)))

    def forward(self, crops):  # [B,2,96,96] in [0,1] -> PIP angles minus their training mean [B,4]
        b = crops.shape[0]
        f = self.per_view(self.backbone(crops.reshape(b * 2, 1, CROP, CROP))).reshape(b, 256)
        return self.head(f)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("lockstep", type=Path)
    p.add_argument("distal", type=Path)
    p.add_argument("epochs", type=int)
    p.add_argument("--backbone", choices=["plain", "tracker"], default="plain")
    p.add_argument("--max-train-shards", type=int)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    check_pair(a.lockstep, a.distal)
    val = D.load_split(a.distal, "val")
    lock = D.load_split(a.lockstep, "val")
    check_same_sessions(a.lockstep, a.distal, lock, val)
    train = D.load_split(a.distal, "train", a.max_train_shards)
    crops, target = train.arrays["crops"], train.arrays["joint_angles"][:, PIP]
    mean = target.mean(0)
    lock_pip = lock.arrays["joint_angles"][:, PIP]
    true = val.arrays["joint_angles"][:, PIP] - lock_pip
    hidden = tip_hidden_by_object(val.arrays["visibility"])
    net = PipProbe(a.backbone)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    t0 = time.time()
    for epoch in range(a.epochs):
        order = np.random.default_rng(epoch).permutation(len(crops))
        for i in range(0, len(order) - 63, 64):
            idx = np.sort(order[i:i + 64])
            x = torch.from_numpy(crops[idx]).float() / 255.0
            loss = (net(x) - torch.from_numpy(target[idx] - mean)).abs().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            pred = np.concatenate([net(torch.from_numpy(val.arrays["crops"][i:i + 256]).float() / 255.0).numpy()
                                   for i in range(0, len(val), 256)]) + mean
        net.train()
        label = f"probe ({a.backbone}) epoch {epoch + 1} ({time.time() - t0:.0f} s)"
        print(reading_row(label, true, pred - lock_pip, hidden), flush=True)


if __name__ == "__main__":
    main()
