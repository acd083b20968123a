"""The hand detector (docs/detector.md): a small fully convolutional network on one camera's
downsampled full frame that says, per output cell and hand side, whether the palm's centre is there,
and where the wrist and the index, middle and little knuckles are.

The daemon runs it on both views as a batch of two (`images` [2, 1, H, W] -> `detections`
[2, C, GH, GW]) through ONNX Runtime and decodes it in Rust (`src/detector/`); `decode` here is the
same decoding, for evaluation.
"""

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from .constants import (DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_HEIGHT, DETECTOR_KEYPOINTS,
                        DETECTOR_STRIDE, DETECTOR_WIDTH)

KEYPOINTS = len(DETECTOR_KEYPOINTS)
SIDES = ("left", "right")


def offset_channel(side: int, k: int) -> int:
    """Channel of keypoint k's dx for side (0 left, 1 right); dy is the next (core/src/detection.rs)."""
    return 2 + 2 * (side * KEYPOINTS + k)


def cell_centres() -> np.ndarray:
    """[GH, GW, 2] centres of the cells in detector-input pixels (x, y)."""
    s = DETECTOR_STRIDE
    ys, xs = np.mgrid[0:DETECTOR_GRID_H, 0:DETECTOR_GRID_W]
    return np.stack([(xs + 0.5) * s - 0.5, (ys + 0.5) * s - 0.5], axis=-1).astype(np.float32)


def conv(cin, cout, stride=1, dilation=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class HandDetector(nn.Module):
    """Four stride-2 stages to cells of 16 input pixels, two more (one dilated) for context, and a 1x1
    head: presence logits (left, right) and keypoint offsets in cells from the cell's centre."""

    def __init__(self, widths=(8, 16, 32, 48)):
        super().__init__()
        w = widths
        self.body = nn.Sequential(
            conv(1, w[0], 2), conv(w[0], w[1], 2), conv(w[1], w[2], 2), conv(w[2], w[3], 2),
            conv(w[3], w[3]), conv(w[3], w[3], dilation=2))
        self.head = nn.Conv2d(w[3], DETECTOR_CHANNELS, 1)
        nn.init.constant_(self.head.bias[:2], -4.0)  # a hand is in few cells: start sure of "none"

    def forward(self, images):
        return self.head(self.body(images))


def targets(present, cell, keypoints):
    """Per view: the presence map [2, GH, GW] (for each hand side in the view, a Gaussian of one
    cell's sigma round its label's cell) and the offsets [2, K, GH, GW, 2] each cell should regress
    for each side. Inputs are one batch of views, each with a label per side (a view may show both
    hands): present [B, 2], cell [B, 2, 2], keypoints [B, 2, K, 2]."""
    gy, gx = torch.meshgrid(torch.arange(DETECTOR_GRID_H), torch.arange(DETECTOR_GRID_W), indexing="ij")
    d2 = (gx[None, None] - cell[:, :, 0, None, None]) ** 2 + (gy[None, None] - cell[:, :, 1, None, None]) ** 2
    heat = torch.exp(-d2.float() / 2.0) * present[:, :, None, None]
    centres = torch.from_numpy(cell_centres())  # [GH, GW, 2]
    # offsets[b, s, k, gh, gw, 2]: side s's keypoint k from every cell's centre, in cells
    offsets = (keypoints[:, :, :, None, None, :] - centres[None, None, None]) / DETECTOR_STRIDE
    return heat, offsets


def loss(out, present, cell, keypoints):
    """Focal loss on presence (CenterNet's: a label cell is positive, its neighbours are discounted
    by the Gaussian) and an L1 loss on each side's offsets, weighted by that side's Gaussian."""
    heat, offsets = targets(present, cell, keypoints)
    logits = out[:, :2]
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    positive = (heat > 0.999).float()
    pos_loss = -(positive * (1 - p) ** 2 * torch.log(p)).sum()
    neg_loss = -((1 - positive) * (1 - heat) ** 4 * p ** 2 * torch.log(1 - p)).sum()
    n_pos = positive.sum().clamp(min=1.0)
    presence_loss = (pos_loss + neg_loss) / n_pos
    b = out.shape[0]
    pred = out[:, 2:2 + 2 * KEYPOINTS * 2].reshape(b, 2, KEYPOINTS, 2, DETECTOR_GRID_H, DETECTOR_GRID_W)
    pred = pred.permute(0, 1, 2, 4, 5, 3)  # [B, side, K, GH, GW, 2]
    weight = (heat * (heat > 0.3).float())[:, :, None, :, :, None]
    # Per weighted cell and side: the sum over keypoints and coordinates, halved (as with one side).
    offset_loss = (weight * F.smooth_l1_loss(pred, offsets, reduction="none", beta=0.1)).sum() / weight.sum().clamp(
        min=1.0) / 2
    return presence_loss + offset_loss, presence_loss.item(), offset_loss.item()


def decode(out: np.ndarray):
    """out [B, C, GH, GW] -> per view: presence (sigmoid of the best cell) per side [B, 2], and for each
    side the keypoints [B, 2, K, 2] in detector-input pixels read at that side's best cell."""
    b = out.shape[0]
    logits = out[:, :2].reshape(b, 2, -1)
    best = logits.argmax(axis=2)  # [B, 2]
    presence = 1 / (1 + np.exp(-np.take_along_axis(logits, best[..., None], axis=2)[..., 0]))
    centres = cell_centres().reshape(-1, 2)
    keypoints = np.zeros((b, 2, KEYPOINTS, 2), np.float32)
    for side in range(2):
        for k in range(KEYPOINTS):
            c = offset_channel(side, k)
            dx = out[:, c].reshape(b, -1)[np.arange(b), best[:, side]]
            dy = out[:, c + 1].reshape(b, -1)[np.arange(b), best[:, side]]
            keypoints[:, side, k, 0] = centres[best[:, side], 0] + dx * DETECTOR_STRIDE
            keypoints[:, side, k, 1] = centres[best[:, side], 1] + dy * DETECTOR_STRIDE
    return presence, keypoints


def flip_views(images, present, cell, keypoints):
    """The mirror image of a batch of views: a left hand becomes a right one and the right one a
    left one (the fisheye is symmetric about its centre column, docs/detector.md)."""
    images = torch.flip(images, dims=[3])
    cell = cell.clone()
    cell[..., 0] = DETECTOR_GRID_W - 1 - cell[..., 0]
    keypoints = keypoints.clone()
    keypoints[..., 0] = DETECTOR_WIDTH - 1 - keypoints[..., 0]
    swap = [1, 0]
    return images, present[:, swap], cell[:, swap], keypoints[:, swap]


assert DETECTOR_WIDTH % DETECTOR_STRIDE == 0 and DETECTOR_HEIGHT % DETECTOR_STRIDE == 0
