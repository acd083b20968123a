"""The hand detector's targets, loss and decoding (avi_ht/detector.py) on hand-made batches."""

import numpy as np
import torch

from avi_ht import detector as Det
from avi_ht.constants import DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_STRIDE


def a_batch():
    """Four views: a right hand, a left hand, none, and both (left at one cell, right at another)."""
    present = torch.tensor([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    cell = torch.tensor([[[0, 0], [3, 2]], [[8, 6], [0, 0]], [[0, 0], [0, 0]], [[2, 5], [7, 1]]])
    centres = torch.from_numpy(Det.cell_centres())
    shape = torch.tensor([[1.0, -2.0], [5.0, 3.0], [-4.0, 7.0], [9.0, 9.0]])
    keypoints = torch.stack([torch.stack([centres[c[1], c[0]] + shape * (1 + s) for s, c in enumerate(view)])
                             for view in cell])
    return present, cell, keypoints


def perfect_output(present, cell, keypoints):
    """The output a perfect detector gives: sure logits at the label cells, exact offsets everywhere."""
    heat, offsets = Det.targets(present, cell, keypoints)
    out = torch.full((len(present), DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W), 0.0)
    out[:, :2] = torch.where(heat > 0.999, 12.0, -12.0)
    for b in range(len(present)):
        for s in range(2):
            for k in range(Det.KEYPOINTS):
                out[b, Det.offset_channel(s, k)] = offsets[b, s, k, :, :, 0]
                out[b, Det.offset_channel(s, k) + 1] = offsets[b, s, k, :, :, 1]
    return out


def test_decoding_a_perfect_output_gives_back_each_hand_s_keypoints_and_side():
    batch = a_batch()
    presence, keypoints = Det.decode(perfect_output(*batch).numpy())
    present, _, truth = batch
    for b in range(4):
        for s in range(2):
            if present[b, s]:
                assert presence[b, s] > 0.99
                np.testing.assert_allclose(keypoints[b, s], truth[b, s].numpy(), atol=1e-4)
            else:
                assert presence[b, s] < 0.01
    assert presence[2].max() < 0.01, "the view without a hand"


def test_the_loss_is_lower_for_the_right_answer_than_for_none():
    batch = a_batch()
    right, _, _ = Det.loss(perfect_output(*batch), *batch)
    wrong, _, _ = Det.loss(torch.zeros(4, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W), *batch)
    assert right < 0.05 < wrong
    # Both hands of the two-hand view are labelled: the right answer for only one of them costs.
    present, cell, keypoints = batch
    one = perfect_output(present * torch.tensor([1.0, 0.0]), cell, keypoints)
    half, _, _ = Det.loss(one[3:], present[3:], cell[3:], keypoints[3:])
    assert half > 10 * right


def test_mirroring_twice_is_the_identity_and_once_swaps_the_side():
    images = torch.rand(3, 1, DETECTOR_GRID_H * DETECTOR_STRIDE, DETECTOR_GRID_W * DETECTOR_STRIDE)
    batch = (images, *a_batch())
    once = Det.flip_views(*batch)
    twice = Det.flip_views(*once)
    for a, b in zip(batch, twice):
        assert torch.equal(a, b)
    # The right hand of view 0 is the left hand of its mirror image, its cell mirrored with it.
    assert torch.equal(once[1][0], batch[1][0].flip(0))
    assert int(once[2][0, 0, 0]) == DETECTOR_GRID_W - 1 - int(batch[2][0, 1, 0])


def test_the_network_maps_a_stereo_pair_to_the_output_grid():
    out = Det.HandDetector().eval()(torch.zeros(2, 1, DETECTOR_GRID_H * DETECTOR_STRIDE, DETECTOR_GRID_W * DETECTOR_STRIDE))
    assert tuple(out.shape) == (2, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W)
