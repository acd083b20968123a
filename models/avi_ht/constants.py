"""The constants shared with the Rust side, read from `shared_constants.json`.

That file is written from the Rust definitions (core/tests/shared_constants.rs holds it to them),
so the numbers are typed once, in Rust; change them there and regenerate the file.
"""

import json
from pathlib import Path

_SHARED = json.loads((Path(__file__).resolve().parent / "shared_constants.json").read_text())

CONTRACT_VERSION: str = _SHARED["contract_version"]
VIEWS: int = _SHARED["views"]
CROP_SIZE: int = _SHARED["crop_size"]
# crop_intrinsics of a view without a crop (docs/model-contract.md).
PLACEHOLDER_INTRINSICS: list = _SHARED["placeholder_intrinsics"]
IMU_WINDOW_LEN: int = _SHARED["imu_window_len"]
IMU_FEATURES: int = _SHARED["imu_features"]
NUM_SENSORS: int = _SHARED["num_sensors"]
SENSOR_NAMES: list = _SHARED["sensor_names"]
NUM_DOFS: int = _SHARED["num_dofs"]
DOF_NAMES: list = _SHARED["dof_names"]
NUM_LANDMARKS: int = _SHARED["num_landmarks"]
NUM_FRAMES: int = _SHARED["num_frames"]
FINGERTIPS: list = _SHARED["fingertips"]
WRIST_LANDMARK: int = _SHARED["wrist_landmark"]
NONE: int = _SHARED["no_index"]
# The hand detector (docs/detector.md): input size per view, output grid, keypoints.
DETECTOR_DOWNSAMPLE: int = _SHARED["detector_downsample"]
DETECTOR_WIDTH: int = _SHARED["detector_width"]
DETECTOR_HEIGHT: int = _SHARED["detector_height"]
DETECTOR_STRIDE: int = _SHARED["detector_stride"]
DETECTOR_GRID_W: int = _SHARED["detector_grid_w"]
DETECTOR_GRID_H: int = _SHARED["detector_grid_h"]
DETECTOR_CHANNELS: int = _SHARED["detector_channels"]
DETECTOR_ANCHOR: int = _SHARED["detector_anchor"]
DETECTOR_KEYPOINTS: list = _SHARED["detector_keypoints"]
