//! Running the hand detector (`docs/detector.md`) in ONNX Runtime: both views' downsampled
//! frames in as one batch of two, the output grid out, both bound once at load so a run
//! allocates nothing.

use std::path::{Path, PathBuf};

use ort::AsPointer;
use ort::session::{IoBinding, Session};
use ort::value::{Tensor, TensorElementType, ValueType};

use super::{InferenceError, InferenceSettings};
use avi_ht_core::contract::VIEWS;
use avi_ht_core::detection::{
    DETECTOR_CELLS, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_HEIGHT, DETECTOR_PIXELS,
    DETECTOR_WIDTH,
};

/// ONNX metadata key under which a detector declares the detector contract it implements.
pub const DETECTOR_METADATA_KEY: &str = "avi_ht_detector";
pub const DETECTOR_CONTRACT_VERSION: &str = "1";
/// ONNX metadata: the presence threshold chosen on validation when the model was trained.
pub const PRESENCE_THRESHOLD_METADATA_KEY: &str = "avi_ht_presence_threshold";
/// Values of one view's output grid.
pub const DETECTION_VALUES: usize = DETECTOR_CHANNELS * DETECTOR_CELLS;

pub struct DetectorModel {
    session: Session,
    binding: IoBinding,
    input: Tensor<f32>,
    output: Tensor<f32>,
    path: PathBuf,
    /// The threshold the model's training chose (metadata), if it declares one.
    pub trained_threshold: Option<f32>,
}

/// The contract problem of tensor `name` of the model at `path`, if its type or shape is not `want`.
fn check_shape(path: &Path, name: &str, dtype: &ValueType, want: &[usize]) -> Result<(), InferenceError> {
    let problem = |problem: String| Err(InferenceError::Contract { path: path.to_path_buf(), problem });
    let ValueType::Tensor { ty, shape, .. } = dtype else {
        return problem(format!("`{name}` is not a tensor"));
    };
    if *ty != TensorElementType::Float32 {
        return problem(format!("`{name}` has element type {ty:?}, the detector contract says float32"));
    }
    let got: Vec<i64> = shape.iter().copied().collect();
    if got.len() != want.len() || got.iter().zip(want).any(|(g, w)| *g != *w as i64) {
        return problem(format!("`{name}` has shape {got:?}, the detector contract says {want:?}"));
    }
    Ok(())
}

impl DetectorModel {
    pub fn load(
        env: &ort::environment::Environment,
        path: &Path,
        settings: InferenceSettings,
    ) -> Result<Self, InferenceError> {
        let session = super::open_session(env, path, settings)?;
        let load_err =
            |e: &dyn std::fmt::Display| InferenceError::ModelLoad { path: path.to_path_buf(), reason: e.to_string() };
        let contract = |problem: String| InferenceError::Contract { path: path.to_path_buf(), problem };
        let metadata = |key: &str| session.metadata().ok().and_then(|m| m.custom(key));
        let declared = metadata(DETECTOR_METADATA_KEY);
        if declared.as_deref() != Some(DETECTOR_CONTRACT_VERSION) {
            return Err(contract(format!(
                "metadata `{DETECTOR_METADATA_KEY}` is {declared:?}, expected \"{DETECTOR_CONTRACT_VERSION}\" \
                 (is this a pose model? the detector is `inference.detector_model`)"
            )));
        }
        let trained_threshold = metadata(PRESENCE_THRESHOLD_METADATA_KEY).and_then(|v| v.parse::<f32>().ok());
        let input_shape = [VIEWS, 1, DETECTOR_HEIGHT, DETECTOR_WIDTH];
        let output_shape = [VIEWS, DETECTOR_CHANNELS, DETECTOR_GRID_H, DETECTOR_GRID_W];
        match session.inputs() {
            [only] if only.name() == "images" => check_shape(path, "images", only.dtype(), &input_shape)?,
            other => {
                let names: Vec<&str> = other.iter().map(|o| o.name()).collect();
                return Err(contract(format!("inputs are {names:?}; the detector takes one, `images`")));
            }
        }
        let Some(output) = session.outputs().iter().find(|o| o.name() == "detections") else {
            return Err(contract("missing output `detections`".to_string()));
        };
        check_shape(path, "detections", output.dtype(), &output_shape)?;

        let bind_err = |e: ort::Error| load_err(&format!("binding tensors: {e}"));
        let mut input = Tensor::<f32>::new(session.allocator(), input_shape.to_vec()).map_err(bind_err)?;
        input.extract_tensor_mut().1.fill(0.0);
        let mut output = Tensor::<f32>::new(session.allocator(), output_shape.to_vec()).map_err(bind_err)?;
        let mut binding = session.create_binding().map_err(bind_err)?;
        binding.bind_input("images", &input).map_err(bind_err)?;
        binding.bind_output("detections", &mut output).map_err(bind_err)?;
        Ok(DetectorModel { session, binding, input, output, path: path.to_path_buf(), trained_threshold })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// View `v`'s input pixels (0..1, row-major), to be filled before `run`.
    pub fn input_mut(&mut self, v: usize) -> &mut [f32; DETECTOR_PIXELS] {
        let all = self.input.extract_tensor_mut().1;
        (&mut all[v * DETECTOR_PIXELS..(v + 1) * DETECTOR_PIXELS]).try_into().unwrap_or_else(|_| unreachable!())
    }

    /// Runs both views; returns the output grid ([view][channel][row][column]).
    pub fn run(&mut self) -> Result<&[f32], InferenceError> {
        let api = ort::api();
        // SAFETY: as `ContractModel::run_bound`: the session, the binding and both bound tensors
        // are owned by `self` and alive for the call.
        let status =
            unsafe { (api.RunWithBinding)(self.session.ptr().cast_mut(), std::ptr::null(), self.binding.ptr()) };
        if !status.0.is_null() {
            // SAFETY: a non-null status is a live OrtStatus; released once, after its message is copied.
            let message =
                unsafe { std::ffi::CStr::from_ptr((api.GetErrorMessage)(status.0)) }.to_string_lossy().into_owned();
            unsafe { (api.ReleaseStatus)(status.0) };
            return Err(InferenceError::Run(message));
        }
        Ok(self.output.extract_tensor().1)
    }

    /// The output grid of the last `run` (as `run` returned it).
    pub fn last_output(&self) -> &[f32] {
        self.output.extract_tensor().1
    }
}
