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
