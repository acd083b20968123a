"""The hand detector's targets, loss and decoding (avi_ht/detector.py) on hand-made batches."""

import numpy as np
import torch

from avi_ht import detector as Det
from avi_ht.constants import DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_STRIDE


def a_batch():
    present = torch.tensor([1.0, 1.0, 0.0])
    cell = torch.tensor([[3, 2], [8, 6], [0, 0]])
    centres = torch.from_numpy(Det.cell_centres())
    keypoints = torch.stack([centres[c[1], c[0]] + torch.tensor([[1.0, -2.0], [5.0, 3.0], [-4.0, 7.0], [9.0, 9.0]])
                             for c in cell])
    hand_side = torch.tensor([1, 0, 1])
    return present, cell, keypoints, hand_side


def perfect_output(present, cell, keypoints, hand_side):
    """The output a perfect detector gives: sure logits at the label cell, exact offsets everywhere."""
    heat, offsets = Det.targets(present, cell, keypoints, hand_side)
    out = torch.full((len(present), DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W), 0.0)
    out[:, :2] = torch.where(heat > 0.999, 12.0, -12.0)
    for b in range(len(present)):
        s = int(hand_side[b])
        for k in range(Det.KEYPOINTS):
            out[b, Det.offset_channel(s, k)] = offsets[b, k, :, :, 0]
            out[b, Det.offset_channel(s, k) + 1] = offsets[b, k, :, :, 1]
    return out


def test_decoding_a_perfect_output_gives_back_the_keypoints_and_the_side():
    batch = a_batch()
    presence, keypoints = Det.decode(perfect_output(*batch).numpy())
    present, _, truth, side = batch
    for b in range(2):
        assert presence[b, int(side[b])] > 0.99 and presence[b, 1 - int(side[b])] < 0.01
        np.testing.assert_allclose(keypoints[b, int(side[b])], truth[b].numpy(), atol=1e-4)
    assert presence[2].max() < 0.01, "the view without a hand"


def test_the_loss_is_lower_for_the_right_answer_than_for_none():
    batch = a_batch()
    right, _, _ = Det.loss(perfect_output(*batch), *batch)
    wrong, _, _ = Det.loss(torch.zeros(3, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W), *batch)
    assert right < 0.05 < wrong


def test_mirroring_twice_is_the_identity_and_once_swaps_the_side():
    images = torch.rand(3, 1, DETECTOR_GRID_H * DETECTOR_STRIDE, DETECTOR_GRID_W * DETECTOR_STRIDE)
    batch = (images, *a_batch())
    once = Det.flip_views(*batch)
    twice = Det.flip_views(*once)
    for a, b in zip(batch, twice):
        assert torch.equal(a, b)
    assert torch.equal(once[4], 1 - batch[4])
    # A keypoint's cell is mirrored with it.
    assert int(once[2][0, 0]) == DETECTOR_GRID_W - 1 - int(batch[2][0, 0])


def test_the_network_maps_a_stereo_pair_to_the_output_grid():
    out = Det.HandDetector().eval()(torch.zeros(2, 1, DETECTOR_GRID_H * DETECTOR_STRIDE, DETECTOR_GRID_W * DETECTOR_STRIDE))
    assert tuple(out.shape) == (2, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W)
