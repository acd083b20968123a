"""Writes tiny ONNX files that break the model contract in one way each, for the Rust tests of
the tracker's model check (tests/inference.rs). Run from models/: python tests/make_contract_fixtures.py"""

from pathlib import Path

import onnx
import torch

OUT = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "onnx"
NAMES = ["crops", "crop_intrinsics", "rig_from_crop", "crop_valid", "imu_window", "imu_valid", "state_in"]
# Contract version 2 adds the headset's gravity.
NAMES_V2 = NAMES + ["gravity_in_rig"]
OUTS = ["joint_angles", "rig_from_wrist", "landmark_sigma", "imu_attention", "state_out", "hand_present"]


class Tiny(torch.nn.Module):
    def __init__(self, drop_output=None):
        super().__init__()
        self.drop_output = drop_output

    def forward(self, crops, crop_intrinsics, rig_from_crop, crop_valid, imu_window, imu_valid, state_in,
                gravity_in_rig=None):
        s = crops.mean() + crop_intrinsics.mean() + rig_from_crop.mean() + crop_valid.mean() + imu_window.mean() + imu_valid.mean()
        if gravity_in_rig is not None:
            # joint_angles = the sum of the gravity input (the others are zero in the test): the Rust
            # test sees whether the tracker feeds it.
            s = s + gravity_in_rig.sum()
        out = {
            "joint_angles": torch.zeros(1, 22) + s, "rig_from_wrist": torch.eye(4)[None] + 0 * s,
            "landmark_sigma": torch.ones(1, 21) + 0 * s, "imu_attention": torch.zeros(1, 12) + 0 * s,
            # state_out = state_in / 2 + 1 and hand_present = sigmoid(sum(state_in)): the Rust test can see
            # whether the state is carried and reset.
            "state_out": state_in * 0.5 + 1.0, "hand_present": torch.ones(1, 1) * torch.sigmoid(s + state_in.sum()),
        }
        return tuple(v for k, v in out.items() if k != self.drop_output)


def write(name, crops_shape=(1, 2, 96, 96), drop_output=None, metadata=True, version="1", gravity=False):
    inputs = (torch.zeros(crops_shape), torch.zeros(1, 2, 3), torch.zeros(1, 2, 4, 4), torch.zeros(1, 2),
              torch.zeros(1, 14, 23, 3), torch.zeros(1, 12), torch.zeros(1, 4, 2, 2))
    if gravity:
        inputs = inputs + (torch.zeros(1, 3),)
    path = OUT / f"{name}.onnx"
    outs = [o for o in OUTS if o != drop_output]
    torch.onnx.export(Tiny(drop_output), inputs, str(path), input_names=NAMES_V2 if gravity else NAMES,
                      output_names=outs, opset_version=17, dynamo=False)
    proto = onnx.load(str(path))
    if metadata:
        e = proto.metadata_props.add()
        e.key, e.value = "avi_ht_contract", version
    onnx.save(proto, str(path))


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    write("valid_tiny")
    write("wrong_crops_shape", crops_shape=(1, 1, 96, 96))
    write("no_contract_metadata", metadata=False)
    write("missing_hand_present", drop_output="hand_present")
    write("valid_tiny_v2", version="2", gravity=True)
    write("v2_without_gravity", version="2")
    write("v1_with_gravity", version="1", gravity=True)
