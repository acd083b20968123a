//! The model contract of `docs/model-contract.md` as data: the tensors every AVI-HT model
//! takes and returns. Training, export checks and the tracker use these; a test holds them
//! to the document.

use crate::crop::CROP_SIZE;
use crate::features::{FEATURES, WINDOW_LEN};
use crate::glove::NUM_SENSORS;
use crate::hand::{NUM_DOFS, NUM_LANDMARKS};

pub const CONTRACT_VERSION: &str = "1";
/// ONNX metadata key under which a model declares the contract version it implements.
pub const CONTRACT_METADATA_KEY: &str = "avi_ht_contract";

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

const VIEWS: usize = 2;
const STATE: &[Dim] = &[F(1), M("C"), M("H"), M("W")];

pub const INPUTS: [TensorSpec; 7] = [
    TensorSpec { name: "crops", shape: &[F(1), F(VIEWS), F(CROP_SIZE), F(CROP_SIZE)], dtype: "float32" },
    TensorSpec { name: "crop_intrinsics", shape: &[F(1), F(VIEWS), F(3)], dtype: "float32" },
    TensorSpec { name: "rig_from_crop", shape: &[F(1), F(VIEWS), F(4), F(4)], dtype: "float32" },
    TensorSpec { name: "crop_valid", shape: &[F(1), F(VIEWS)], dtype: "float32" },
    TensorSpec { name: "imu_window", shape: &[F(1), F(WINDOW_LEN), F(FEATURES), F(3)], dtype: "float32" },
    TensorSpec { name: "imu_valid", shape: &[F(1), F(NUM_SENSORS)], dtype: "float32" },
    TensorSpec { name: "state_in", shape: STATE, dtype: "float32" },
];

pub const OUTPUTS: [TensorSpec; 6] = [
    TensorSpec { name: "joint_angles", shape: &[F(1), F(NUM_DOFS)], dtype: "float32" },
    TensorSpec { name: "rig_from_wrist", shape: &[F(1), F(4), F(4)], dtype: "float32" },
    TensorSpec { name: "landmark_sigma", shape: &[F(1), F(NUM_LANDMARKS)], dtype: "float32" },
    TensorSpec { name: "imu_attention", shape: &[F(1), F(NUM_SENSORS)], dtype: "float32" },
    TensorSpec { name: "state_out", shape: STATE, dtype: "float32" },
    TensorSpec { name: "hand_present", shape: &[F(1), F(1)], dtype: "float32" },
];
