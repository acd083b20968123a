"""The crop augmentations keep labels exact, and hand_present's target follows the hand."""

import math

import torch

from avi_ht import data as D
from avi_ht.nets import Block


def synthetic_batch(points_in_rig, b=4):
    """Two identity crop cameras (f 100 px, centre 47.5) looking down +z at landmarks."""
    crops = torch.rand(b, 2, 96, 96)
    return {
        "crops": crops,
        "crop_intrinsics": torch.tensor([100.0, 47.5, 47.5]).repeat(b, 2, 1),
        "rig_from_crop": torch.eye(4).repeat(b, 2, 1, 1),
        "crop_valid": torch.ones(b, 2),
        "landmarks_rig": points_in_rig.expand(b, -1, -1).clone(),
    }


def project(batch, point):
    """Pixel of a rig point in each crop [B,2,2], as the model's crop camera sees it."""
    r = batch["rig_from_crop"][:, :, :3, :3]
    t = batch["rig_from_crop"][:, :, :3, 3]
    p = torch.einsum("bvji,bvj->bvi", r, point[None, None] - t)
    f = batch["crop_intrinsics"][:, :, :1]
    return batch["crop_intrinsics"][:, :, 1:] + f * p[..., :2] / p[..., 2:]


def test_hand_in_view_counts_landmarks_inside_valid_crops():
    inside = torch.tensor([[0.0, 0.0, 400.0]]).repeat(21, 1)
    half = inside.clone()
    half[:10, 0] = 2000.0  # 10 of 21 far to the side
    assert torch.allclose(D.hand_in_view(synthetic_batch(inside[None])), torch.ones(4))
    assert torch.allclose(D.hand_in_view(synthetic_batch(half[None])), torch.full((4,), 11 / 21))
    behind = inside.clone()
    behind[:, 2] = -400.0
    assert torch.allclose(D.hand_in_view(synthetic_batch(behind[None])), torch.zeros(4))
    # Only the valid view counts; no valid view: 0.
    batch = synthetic_batch(inside[None])
    batch["rig_from_crop"][:, 1, 0, 3] = 5000.0  # the second camera looks elsewhere
    assert torch.allclose(D.hand_in_view(batch), torch.full((4,), 0.5))
    batch["crop_valid"][:, 1] = 0.0
    assert torch.allclose(D.hand_in_view(batch), torch.ones(4))
    batch["crop_valid"][:] = 0.0
    assert torch.allclose(D.hand_in_view(batch), torch.zeros(4))


def test_fast_motion_moves_image_and_camera_together():
    """A bright dot at a rig point must land where the updated camera projects that point."""
    point = torch.tensor([10.0, -5.0, 400.0])
    batch = synthetic_batch(point.repeat(21, 1)[None], b=8)
    uv = project(batch, point)[0, 0]
    yy, xx = torch.meshgrid(torch.arange(96.0), torch.arange(96.0), indexing="ij")
    dot = torch.exp(-((xx - uv[0]) ** 2 + (yy - uv[1]) ** 2) / (2 * 2.0 ** 2))
    batch["crops"] = dot.repeat(8, 2, 1, 1)
    D.fast_motion(batch, torch.Generator().manual_seed(3), p_wide=0.5)
    expected = project(batch, point)  # [8,2,2] in the new crops
    for i in range(8):
        for v in range(2):
            img = batch["crops"][i, v] - batch["crops"][i, v].min()
            if expected[i, v].min() < 8 or expected[i, v].max() > 88:
                continue  # the dot left the crop
            w = img / img.sum()
            centroid = torch.stack([(w * xx).sum(), (w * yy).sum()])
            assert (centroid - expected[i, v]).norm() < 1.5, (i, v, centroid, expected[i, v])


def test_fast_motion_wide_views_move_the_hand_off_centre():
    point = torch.tensor([0.0, 0.0, 400.0])
    batch = synthetic_batch(point.repeat(21, 1)[None], b=400)
    D.fast_motion(batch, torch.Generator().manual_seed(1), p_wide=0.4)  # the "tracker" recipe
    offset = (project(batch, point) - 47.5).norm(dim=-1).flatten()
    # A point on the axis moves by about f zoom tan(angle) per axis (roll leaves it): at most
    # 100 x 1.13 tan(6 deg) sqrt(2) = 16.8 px in the small range, 60.5 px in the wide one.
    small_max = 100 * math.exp(0.12) * math.tan(math.radians(6)) * math.sqrt(2)
    wide_max = 100 * math.exp(0.4) * math.tan(math.radians(16)) * math.sqrt(2)
    beyond = (offset > small_max + 0.5).float().mean()
    assert 0.2 < beyond < 0.4, beyond  # ~0.4 of the views are wide, most of them beyond the small range
    assert offset.max() <= wide_max + 0.5


def test_fast_motion_turns_only_its_share_of_the_views():
    """Views outside p_turn keep their pixels and their camera exactly; the others are turned."""
    point = torch.tensor([0.0, 0.0, 400.0])
    batch = synthetic_batch(point.repeat(21, 1)[None], b=1000)
    before = {k: batch[k].clone() for k in ("crops", "rig_from_crop", "crop_intrinsics")}
    D.fast_motion(batch, torch.Generator().manual_seed(2), p_turn=0.3)
    same_pixels = (batch["crops"] == before["crops"]).flatten(2).all(-1)
    same_camera = (batch["rig_from_crop"] == before["rig_from_crop"]).flatten(2).all(-1) & (
        batch["crop_intrinsics"] == before["crop_intrinsics"]).all(-1)
    assert torch.equal(same_pixels, same_camera), "a view's pixels and camera change together"
    turned = (~same_camera).float().mean()
    assert 0.25 < turned < 0.35, turned


def test_photometric_changes_only_its_share_of_the_frames():
    batch = synthetic_batch(torch.zeros(1, 21, 3) + torch.tensor([0.0, 0.0, 400.0]), b=1000)
    before = batch["crops"].clone()
    D.photometric(batch, torch.Generator().manual_seed(4), p_apply=0.5)
    changed = (batch["crops"] != before).flatten(1).any(-1)
    assert 0.44 < changed.float().mean() < 0.56
    kept = ~changed
    assert torch.equal(batch["crops"][kept], before[kept])


def test_a_zero_share_leaves_the_batch_and_the_random_stream_alone():
    """The 'plain' recipe: p_turn = p_apply = 0 change nothing and draw nothing."""
    batch = synthetic_batch(torch.zeros(1, 21, 3) + torch.tensor([0.0, 0.0, 400.0]), b=8)
    before = {k: v.clone() for k, v in batch.items()}
    gen = torch.Generator().manual_seed(5)
    D.fast_motion(batch, gen, p_turn=0.0)
    D.photometric(batch, gen, p_apply=0.0)
    for k, v in before.items():
        assert torch.equal(batch[k], v), k
    assert torch.equal(gen.get_state(), torch.Generator().manual_seed(5).get_state())


def test_view_dropout_drops_one_view_of_stereo_frames_only():
    batch = synthetic_batch(torch.zeros(1, 21, 3) + torch.tensor([0.0, 0.0, 400.0]), b=2000)
    batch["crop_valid"][:100, 1] = 0.0  # already one view
    D.view_dropout(batch, torch.Generator().manual_seed(0), p_drop=0.1)
    valid = batch["crop_valid"]
    assert (valid.sum(1) >= 1).all(), "never both views"
    dropped = (valid[100:].sum(1) == 1).float().mean()
    assert 0.07 < dropped < 0.13
    lost = valid == 0
    lost[:100] = False  # invalid before: left as they were
    assert (batch["crops"][lost] == 0).all()
    assert torch.allclose(batch["crop_intrinsics"][lost], torch.tensor(D.PLACEHOLDER_INTRINSICS))


def test_last_query_block_equals_full_block_on_the_last_token():
    torch.manual_seed(0)
    block = Block(32, 4, 64).eval()
    x = torch.randn(5, 14, 32)
    full, _ = block(x)
    last, _ = block(x, last_query_only=True)
    assert torch.allclose(full[:, -1], last[:, 0], atol=1e-5)


def test_off_hand_presence_sees_crops_far_off_the_hand_and_leaves_the_batch_alone():
    """The `loop` recipe's presence-only pass: its crops are aimed far off (less of the hand inside
    than the small turns leave), its target is that share, and the training batch is not changed."""
    from avi_ht.train import off_hand_presence_loss

    hand = torch.tensor([0.0, 0.0, 400.0]) + torch.randn(21, 3, generator=torch.Generator().manual_seed(6)) * 25.0
    batch = synthetic_batch(hand[None], b=400)
    batch["crop_intrinsics"][..., 0] = 220.0  # the shards' crops: f 200-250 px, the hand fills the crop
    for name, shape in (("imu_window", (16, 23, 6)), ("imu_valid", (12,)), ("gravity_in_rig", (3,))):
        batch[name] = torch.zeros((400,) + shape)
    before = {k: v.clone() for k, v in batch.items()}
    small = {k: v.clone() for k, v in batch.items()}
    D.fast_motion(small, torch.Generator().manual_seed(7))

    class Core:
        def state_shape(self):
            return (1, 2, 3, 3)

    seen = {}

    def model(crops, intrinsics, rig_from_crop, valid, imu, imu_valid, state, gravity):
        seen["target"] = D.hand_in_view({"landmarks_rig": batch["landmarks_rig"][:len(crops)], "crop_intrinsics": intrinsics,
                                         "rig_from_crop": rig_from_crop, "crop_valid": valid})
        assert state.shape == (len(crops), 2, 3, 3) and not state.any(), "zero state, as after a re-acquisition"
        return {"hand_present": torch.full((len(crops), 1), 0.5)}

    loss = off_hand_presence_loss(model, Core(), batch, 300, torch.Generator().manual_seed(8), "cpu")
    for k, v in before.items():
        assert torch.equal(batch[k], v), k
    target = seen["target"]
    assert target.mean() < D.hand_in_view(small).mean() - 0.05, (target.mean(), D.hand_in_view(small).mean())
    expected = torch.nn.functional.binary_cross_entropy(torch.full((300, 1), 0.5), target[:, None])
    assert torch.allclose(loss, expected)


def test_activity_names_are_by_id_the_bimanual_ones_from_their_base():
    manifest = {"activities": ["cutting", "typing"], "bimanual_id_base": 100, "bimanual_activities": ["jar", "cards"]}
    assert D.activity_names(manifest) == {0: "cutting", 1: "typing", 100: "jar", 101: "cards"}
    assert D.activity_names({"activities": ["cutting"]}) == {0: "cutting"}, "a manifest from before"


def write_dataset(root, shards, bimanual=False):
    """A dataset on disk: shards (file, split, activity id, frames) with every array load_split reads."""
    import json

    import numpy as np

    root.mkdir(parents=True)
    shapes = {"crops": (2, 96, 96), "crop_intrinsics": (2, 3), "rig_from_crop": (2, 4, 4), "crop_valid": (2,),
              "imu_window": (14, 23, 3), "imu_valid": (12,), "joint_angles": (22,), "rig_from_wrist": (4, 4),
              "landmarks_rig": (21, 3), "visibility": (2, 21), "occlusion_ratio": (), "subject": (), "session": (),
              "hand_side": (), "hand_scale": (), "gravity_in_rig": (3,)}
    listed = []
    for file, split, activity, n in shards:
        arrays = {k: np.zeros((n,) + shape, np.float32) for k, shape in shapes.items()}
        arrays["activity"] = np.full(n, activity, np.uint16)
        arrays["frame_index"] = np.arange(n, dtype=np.uint32)
        np.savez(root / file, **arrays)
        listed.append({"file": file, "split": split})
    manifest = {"shards": listed, "activities": ["cutting", "typing"]}
    if bimanual:
        manifest.update({"bimanual_id_base": 100, "bimanual_activities": ["jar"]})
    (root / "manifest.json").write_text(json.dumps(manifest))


def test_several_datasets_load_as_one_split(tmp_path):
    import numpy as np
    import pytest

    write_dataset(tmp_path / "one", [("a.npz", "train", 0, 5), ("b.npz", "train", 1, 4), ("c.npz", "val", 1, 3)])
    write_dataset(tmp_path / "two", [("j.npz", "train", 100, 6)], bimanual=True)
    split = D.load_splits([tmp_path / "one", tmp_path / "two"], "train")
    assert len(split) == 15 and split.shard_starts == [0, 5, 9]
    assert split.shard_of_frame.tolist() == [0] * 5 + [1] * 4 + [2] * 6
    assert split.activities == {0: "cutting", 1: "typing", 100: "jar"}
    assert split.arrays["activity"].tolist() == [0] * 5 + [1] * 4 + [100] * 6
    assert [len(s) for s in np.split(np.arange(len(split)), split.shard_starts[1:])] == [5, 4, 6]
    assert split.clip_starts(3).tolist() == [0, 5, 9, 12], "no clip spans two shards"
    # The second has no validation shards: the first's alone.
    assert len(D.load_splits([tmp_path / "one", tmp_path / "two"], "val")) == 3
    with pytest.raises(ValueError, match="no shards in split 'test'"):
        D.load_splits([tmp_path / "one", tmp_path / "two"], "test")
