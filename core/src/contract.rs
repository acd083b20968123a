//! The model contract of `docs/model-contract.md` as data: the tensors every AVI-HT model
//! takes and returns. Training, export checks and the tracker use these; a test holds them
//! to the document.

use crate::crop::{CROP_PRINCIPAL_POINT, CROP_SIZE};
use crate::features::{FEATURES, WINDOW_LEN};
use crate::glove::NUM_SENSORS;
use crate::hand::{NUM_DOFS, NUM_LANDMARKS};

pub const CONTRACT_VERSION: &str = "2";
/// Contract versions the tracker loads: version 1 is version 2 without `gravity_in_rig`.
pub const SUPPORTED_VERSIONS: [&str; 2] = ["1", "2"];
/// ONNX metadata key under which a model declares the contract version it implements.
pub const CONTRACT_METADATA_KEY: &str = "avi_ht_contract";
/// Optional ONNX metadata: the inputs a model declares but does not read, comma-separated.
pub const UNUSED_INPUTS_METADATA_KEY: &str = "avi_ht_unused_inputs";

/// One dimension of a tensor: fixed by the contract, or chosen by the model (read from it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dim {
    Fixed(usize),
    Model(&'static str),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TensorSpec {
    pub name: &'static str,
    pub shape: &'static [Dim],
    /// ONNX element type name.
    pub dtype: &'static str,
}

use Dim::{Fixed as F, Model as M};

/// Camera views a model takes (the stereo pair).
pub const VIEWS: usize = 2;
/// crop_intrinsics (focal, cx, cy in crop pixels) of a view without a crop.
pub const PLACEHOLDER_INTRINSICS: [f32; 3] = [100.0, CROP_PRINCIPAL_POINT as f32, CROP_PRINCIPAL_POINT as f32];
const STATE: &[Dim] = &[F(1), M("C"), M("H"), M("W")];

pub const INPUTS: [TensorSpec; 8] = [
    TensorSpec { name: "crops", shape: &[F(1), F(VIEWS), F(CROP_SIZE), F(CROP_SIZE)], dtype: "float32" },
    TensorSpec { name: "crop_intrinsics", shape: &[F(1), F(VIEWS), F(3)], dtype: "float32" },
    TensorSpec { name: "rig_from_crop", shape: &[F(1), F(VIEWS), F(4), F(4)], dtype: "float32" },
    TensorSpec { name: "crop_valid", shape: &[F(1), F(VIEWS)], dtype: "float32" },
    TensorSpec { name: "imu_window", shape: &[F(1), F(WINDOW_LEN), F(FEATURES), F(3)], dtype: "float32" },
    TensorSpec { name: "imu_valid", shape: &[F(1), F(NUM_SENSORS)], dtype: "float32" },
    TensorSpec { name: "state_in", shape: STATE, dtype: "float32" },
    TensorSpec { name: "gravity_in_rig", shape: &[F(1), F(3)], dtype: "float32" },
];

/// Whether a model of contract `version` declares `input` (version 1 predates `gravity_in_rig`).
pub fn declares(version: &str, input: &TensorSpec) -> bool {
    version != "1" || input.name != "gravity_in_rig"
}

pub const OUTPUTS: [TensorSpec; 6] = [
    TensorSpec { name: "joint_angles", shape: &[F(1), F(NUM_DOFS)], dtype: "float32" },
    TensorSpec { name: "rig_from_wrist", shape: &[F(1), F(4), F(4)], dtype: "float32" },
    TensorSpec { name: "landmark_sigma", shape: &[F(1), F(NUM_LANDMARKS)], dtype: "float32" },
    TensorSpec { name: "imu_attention", shape: &[F(1), F(NUM_SENSORS)], dtype: "float32" },
    TensorSpec { name: "state_out", shape: STATE, dtype: "float32" },
    TensorSpec { name: "hand_present", shape: &[F(1), F(1)], dtype: "float32" },
];
