//! Running a contract model (`docs/model-contract.md`) in ONNX Runtime: the runtime library is
//! loaded at run time from a path the caller names, a model is refused unless its inputs and
//! outputs match the contract, and the recurrent state is carried between frames.
//!
//! Per frame the caller fills [`ModelInputs`] (fixed-size arrays, allocated once) and gets
//! [`ModelOutputs`]; the ConvGRU state stays inside [`ContractModel`]. The hand detector,
//! with its own contract (`docs/detector.md`), is `detector::DetectorModel`.

pub mod detector;

use std::path::{Path, PathBuf};

use ort::AsPointer;
use ort::session::builder::GraphOptimizationLevel;
use ort::session::{IoBinding, Session};
use ort::value::{Tensor, TensorElementType, ValueType};

use avi_ht_core::contract::{
    CONTRACT_METADATA_KEY, Dim, INPUTS, OUTPUTS, SUPPORTED_VERSIONS, TensorSpec, UNUSED_INPUTS_METADATA_KEY, declares,
};
use avi_ht_core::crop::CROP_SIZE;
use avi_ht_core::features::{FEATURES, WINDOW_LEN};
use avi_ht_core::glove::NUM_SENSORS;
use avi_ht_core::hand::{NUM_DOFS, NUM_LANDMARKS};

/// The ONNX Runtime release the tracker is built against (`ort` 2.0.0-rc.15, API 31).
pub const ONNXRUNTIME_LIBRARY: &str = "libonnxruntime.so.1.31.1";

#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    #[error(
        "ONNX Runtime library not found: tried {}; run scripts/fetch-onnxruntime, set `onnxruntime` in the config, or set ORT_DYLIB_PATH",
        tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    RuntimeMissing { tried: Vec<PathBuf> },
    #[error("cannot load ONNX Runtime from {path}: {reason}")]
    RuntimeLoad { path: PathBuf, reason: String },
    #[error("model file {path} does not exist")]
    ModelMissing { path: PathBuf },
    #[error("cannot load model {path}: {reason}")]
    ModelLoad { path: PathBuf, reason: String },
    #[error("model {path} does not match the model contract: {problem}")]
    Contract { path: PathBuf, problem: String },
    #[error("inference failed: {0}")]
    Run(String),
}

/// The environment variable that names the runtime library (the `ort` crate's own convention).
pub const ORT_DYLIB_PATH: &str = "ORT_DYLIB_PATH";

/// Where installed copies of the daemon find the runtime when nothing names it: beside their
/// own lib directory (`/usr/lib/avi-ht/` for the package, `/usr/local/lib/avi-ht/` by hand).
const SYSTEM_RUNTIME_DIRS: [&str; 2] = ["/usr/lib/avi-ht", "/usr/local/lib/avi-ht"];

/// Where to look for the runtime library, in order: the configured path (`onnxruntime` in the
/// config); `$ORT_DYLIB_PATH`; next to the executable, in `../lib` and `../lib/avi-ht` beside it;
/// the repository's `target/onnxruntime/` (cargo runs and tests); the system directories above.
/// A configured path or `$ORT_DYLIB_PATH` is the only candidate: naming one means "this one".
pub fn runtime_candidates(configured: Option<&Path>) -> Vec<PathBuf> {
    runtime_candidates_with(configured, std::env::var_os(ORT_DYLIB_PATH).filter(|v| !v.is_empty()).map(PathBuf::from))
}

fn runtime_candidates_with(configured: Option<&Path>, from_env: Option<PathBuf>) -> Vec<PathBuf> {
    if let Some(p) = configured {
        return vec![p.to_path_buf()];
    }
    if let Some(p) = from_env {
        return vec![p];
    }
    let mut out = Vec::new();
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        out.push(dir.join(ONNXRUNTIME_LIBRARY));
        out.push(dir.join("../lib").join(ONNXRUNTIME_LIBRARY));
        out.push(dir.join("../lib/avi-ht").join(ONNXRUNTIME_LIBRARY));
        // target/<profile>/ or target/<profile>/deps/ in this repository
        for up in [dir.join("../onnxruntime"), dir.join("../../onnxruntime")] {
            out.push(up.join(ONNXRUNTIME_LIBRARY));
        }
    }
    out.extend(SYSTEM_RUNTIME_DIRS.iter().map(|d| Path::new(d).join(ONNXRUNTIME_LIBRARY)));
    out
}

#[cfg(test)]
mod runtime_path_tests {
    use super::*;

    #[test]
    fn the_config_then_the_environment_then_the_usual_places() {
        let configured = Path::new("/opt/ort/libonnxruntime.so");
        let env = PathBuf::from("/env/libonnxruntime.so.1.31.1");
        assert_eq!(runtime_candidates_with(Some(configured), Some(env.clone())), [configured]);
        assert_eq!(runtime_candidates_with(None, Some(env.clone())), [env]);
        let usual = runtime_candidates_with(None, None);
        assert!(usual.len() >= 3 && usual.iter().all(|p| p.ends_with(ONNXRUNTIME_LIBRARY)), "{usual:?}");
        assert_eq!(usual.last().unwrap(), &Path::new("/usr/local/lib/avi-ht").join(ONNXRUNTIME_LIBRARY));
    }
}

/// Loads ONNX Runtime (once per process) and returns its environment. ONNX Runtime allows one
/// environment per process, so it is kept for the process's life and later calls share it
/// (a second daemon run in one process, or several tests).
pub fn load_runtime(configured: Option<&Path>) -> Result<ort::environment::Environment, InferenceError> {
    static LOADED: std::sync::Mutex<Option<(PathBuf, ort::environment::Environment)>> = std::sync::Mutex::new(None);
    let tried = runtime_candidates(configured);
    let Some(path) = tried.iter().find(|p| p.is_file()).cloned() else {
        return Err(InferenceError::RuntimeMissing { tried });
    };
    let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, env)) = loaded.as_ref() {
        return Ok(env.clone());
    }
    let reason = |e: &dyn std::fmt::Display| e.to_string();
    let env = ort::init_from(&path)
        .map_err(|e| InferenceError::RuntimeLoad { path: path.clone(), reason: reason(&e) })?
        .with_name("avi-ht")
        .build()
        .map_err(|e| InferenceError::RuntimeLoad { path: path.clone(), reason: reason(&e) })?;
    *loaded = Some((path, env.clone()));
    Ok(env)
}

/// How ONNX Runtime runs a small model on few cores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InferenceSettings {
    /// Intra-op threads (1-2 on the headset's spare cores).
    pub intra_threads: usize,
    /// Let worker threads spin between runs: lower latency, but busy CPU at 60 Hz duty cycle.
    pub spinning: bool,
}

impl Default for InferenceSettings {
    fn default() -> Self {
        InferenceSettings { intra_threads: 1, spinning: false }
    }
}

const CROP_PIXELS: usize = CROP_SIZE * CROP_SIZE;

/// One frame's inputs, in contract layout (row-major, batch dimension dropped).
#[derive(Debug, Clone)]
pub struct ModelInputs {
    pub crops: [f32; 2 * CROP_PIXELS],
    pub crop_intrinsics: [f32; 6],
    pub rig_from_crop: [f32; 32],
    pub crop_valid: [f32; 2],
    pub imu_window: [f32; WINDOW_LEN * FEATURES * 3],
    pub imu_valid: [f32; NUM_SENSORS],
    /// The headset's gravity direction, as the model takes it (`features::model_gravity`);
    /// zeros when unknown. Fed only to models that declare it (contract version 2).
    pub gravity_in_rig: [f32; 3],
}

impl Default for ModelInputs {
    fn default() -> Self {
        ModelInputs {
            crops: [0.0; 2 * CROP_PIXELS],
            crop_intrinsics: [0.0; 6],
            rig_from_crop: [0.0; 32],
            crop_valid: [0.0; 2],
            imu_window: [0.0; WINDOW_LEN * FEATURES * 3],
            imu_valid: [0.0; NUM_SENSORS],
            gravity_in_rig: [0.0; 3],
        }
    }
}

/// One frame's outputs (batch dimension dropped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelOutputs {
    pub joint_angles: [f32; NUM_DOFS],
    /// Row-major 4x4, mm.
    pub rig_from_wrist: [f32; 16],
    pub landmark_sigma: [f32; NUM_LANDMARKS],
    pub imu_attention: [f32; NUM_SENSORS],
    pub hand_present: f32,
}

impl Default for ModelOutputs {
    fn default() -> Self {
        ModelOutputs {
            joint_angles: [0.0; NUM_DOFS],
            rig_from_wrist: [0.0; 16],
            landmark_sigma: [0.0; NUM_LANDMARKS],
            imu_attention: [0.0; NUM_SENSORS],
            hand_present: 0.0,
        }
    }
}

/// How far past a joint's limit a model's angle may be before the output is taken as broken
/// (rad): models trained on angles within the limits overshoot them by a few degrees, never by
/// this much.
pub const ANGLE_LIMIT_MARGIN_RAD: f32 = 0.5;
/// The farthest a wrist may be from the rig (mm): ten times an arm's reach.
pub const MAX_WRIST_DISTANCE_MM: f32 = 10_000.0;

/// Why a model's output is not used (`docs/model-io.md`, "Output ranges").
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum OutputFault {
    #[error("an output is NaN or infinite")]
    NonFinite,
    #[error("hand_present is outside [0, 1]")]
    Presence,
    #[error("a landmark sigma is not positive")]
    Sigma,
    #[error("an IMU attention weight is outside [0, 1]")]
    Attention,
    #[error("joint angle {0} is beyond its limit by more than the margin")]
    Angle(usize),
    #[error("the wrist is implausibly far from the rig, or rig_from_wrist is not a rigid transform")]
    Wrist,
}

impl ModelOutputs {
    /// Checks the ranges the contract promises; `joint_limits` from the hand model (rad).
    pub fn check(&self, joint_limits: &[[f64; 2]]) -> Result<(), OutputFault> {
        let all = self
            .joint_angles
            .iter()
            .chain(&self.rig_from_wrist)
            .chain(&self.landmark_sigma)
            .chain(&self.imu_attention)
            .chain(std::iter::once(&self.hand_present));
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(OutputFault::NonFinite);
        }
        if !(0.0..=1.0).contains(&self.hand_present) {
            return Err(OutputFault::Presence);
        }
        if self.landmark_sigma.iter().any(|&s| s <= 0.0) {
            return Err(OutputFault::Sigma);
        }
        if self.imu_attention.iter().any(|a| !(0.0..=1.0).contains(a)) {
            return Err(OutputFault::Attention);
        }
        for (i, (&a, &[lo, hi])) in self.joint_angles.iter().zip(joint_limits).enumerate() {
            let m = ANGLE_LIMIT_MARGIN_RAD;
            if a < lo as f32 - m || a > hi as f32 + m {
                return Err(OutputFault::Angle(i));
            }
        }
        // Row-major 4x4: a rotation block with unit-ish columns, a translation within reach,
        // bottom row (0, 0, 0, 1). Orthonormalised afterwards; this only refuses garbage.
        let m = &self.rig_from_wrist;
        let column = |c: usize| (m[c] * m[c] + m[4 + c] * m[4 + c] + m[8 + c] * m[8 + c]).sqrt();
        let rotation_ok = (0..3).all(|c| (0.5..=1.5).contains(&column(c)));
        let reach = (m[3] * m[3] + m[7] * m[7] + m[11] * m[11]).sqrt();
        let bottom_ok = m[12].abs() < 1e-3 && m[13].abs() < 1e-3 && m[14].abs() < 1e-3 && (m[15] - 1.0).abs() < 1e-3;
        if !(rotation_ok && bottom_ok && reach <= MAX_WRIST_DISTANCE_MM) {
            return Err(OutputFault::Wrist);
        }
        Ok(())
    }
}

/// A loaded model that satisfies the contract.
pub struct ContractModel {
    session: Session,
    /// Every input and output bound once, at load, to a tensor allocated then: a run writes the
    /// frame into the input tensors and ONNX Runtime writes into the output tensors.
    binding: IoBinding,
    /// Bound input tensors, by index into `INPUTS` (`state_in` holds the recurrent state);
    /// None for an input the model's contract version does not have.
    inputs: Vec<Option<Tensor<f32>>>,
    /// Bound output tensors, by index into `OUTPUTS`.
    outputs: Vec<Tensor<f32>>,
    path: PathBuf,
    state_shape: [usize; 4],
    contract_version: String,
    /// Inputs the model declares but does not read (metadata `avi_ht_unused_inputs`).
    unused_inputs: Vec<String>,
    /// The recurrent state of the last `state_ring.len()` frames: frame k continues from the
    /// state of frame k - len (its slot), so the state steps at the rate the model was trained
    /// at while every frame is still inferred. Empty: frame k continues from frame k - 1.
    state_ring: Vec<Vec<f32>>,
    frames_run: usize,
    pub kind: Option<String>,
}

fn index_of(specs: &[TensorSpec], name: &str) -> usize {
    specs.iter().position(|s| s.name == name).unwrap_or_else(|| unreachable!("`{name}` is in the contract"))
}

/// The bound `state_in` tensor's values (every contract version has it).
fn state_in_of(inputs: &mut [Option<Tensor<f32>>]) -> &mut [f32] {
    let state = inputs[index_of(&INPUTS, "state_in")].as_mut();
    state.unwrap_or_else(|| unreachable!("every contract version has state_in")).extract_tensor_mut().1
}

fn dims_of(spec: &TensorSpec) -> Vec<Option<usize>> {
    spec.shape.iter().map(|d| if let Dim::Fixed(n) = d { Some(*n) } else { None }).collect()
}

/// Checks one declared tensor against its contract spec; returns its concrete shape.
fn check_tensor(spec: &TensorSpec, dtype: &ValueType) -> Result<Vec<usize>, String> {
    let ValueType::Tensor { ty, shape, .. } = dtype else {
        return Err(format!("`{}` is not a tensor", spec.name));
    };
    if *ty != TensorElementType::Float32 {
        return Err(format!("`{}` has element type {ty:?}, the contract says {}", spec.name, spec.dtype));
    }
    let want = dims_of(spec);
    let got: Vec<i64> = shape.iter().copied().collect();
    let mismatch =
        got.len() != want.len() || got.iter().zip(&want).any(|(g, w)| *g <= 0 || w.is_some_and(|w| *g as usize != w));
    if mismatch {
        let contract: Vec<String> = spec
            .shape
            .iter()
            .map(|d| match d {
                Dim::Fixed(n) => n.to_string(),
                Dim::Model(s) => s.to_string(),
            })
            .collect();
        return Err(format!("`{}` has shape {got:?}, the contract says [{}]", spec.name, contract.join(", ")));
    }
    Ok(got.iter().map(|&g| g as usize).collect())
}

/// An ONNX Runtime session on the model file at `path`, with the daemon's threading (one
/// inter-op thread, `settings.intra_threads` intra-op) and full graph optimisation; shared by
/// the pose models and the hand detector.
pub(crate) fn open_session(
    env: &ort::environment::Environment,
    path: &Path,
    settings: InferenceSettings,
) -> Result<Session, InferenceError> {
    if !path.is_file() {
        return Err(InferenceError::ModelMissing { path: path.to_path_buf() });
    }
    let load_err =
        |e: &dyn std::fmt::Display| InferenceError::ModelLoad { path: path.to_path_buf(), reason: e.to_string() };
    Session::builder(env)
        .map_err(|e| load_err(&e))?
        .with_optimization_level(GraphOptimizationLevel::Level3)
        .and_then(|b| b.with_intra_threads(settings.intra_threads.max(1)))
        .and_then(|b| b.with_inter_threads(1))
        .and_then(|b| b.with_intra_op_spinning(settings.spinning))
        .and_then(|b| b.with_inter_op_spinning(settings.spinning))
        .map_err(|e| load_err(&e))?
        .commit_from_file(path)
        .map_err(|e| load_err(&e))
}

impl ContractModel {
    pub fn load(
        env: &ort::environment::Environment,
        path: &Path,
        settings: InferenceSettings,
    ) -> Result<Self, InferenceError> {
        let session = open_session(env, path, settings)?;
        let load_err =
            |e: &dyn std::fmt::Display| InferenceError::ModelLoad { path: path.to_path_buf(), reason: e.to_string() };
        let contract = |problem: String| InferenceError::Contract { path: path.to_path_buf(), problem };

        let declared = session.metadata().ok().and_then(|m| m.custom(CONTRACT_METADATA_KEY));
        let Some(version) = declared.clone().filter(|v| SUPPORTED_VERSIONS.contains(&v.as_str())) else {
            return Err(contract(format!(
                "metadata `{CONTRACT_METADATA_KEY}` is {declared:?}, expected one of {SUPPORTED_VERSIONS:?}"
            )));
        };
        let kind = session.metadata().ok().and_then(|m| m.custom("avi_ht_kind"));
        let unused = session.metadata().ok().and_then(|m| m.custom(UNUSED_INPUTS_METADATA_KEY)).unwrap_or_default();
        let unused_inputs: Vec<String> =
            unused.split(',').map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect();

        let mut input_shapes: Vec<Option<Vec<usize>>> = vec![None; INPUTS.len()];
        for outlet in session.inputs() {
            let Some(i) = INPUTS.iter().position(|s| s.name == outlet.name() && declares(&version, s)) else {
                return Err(contract(format!("unexpected input `{}` (contract version {version})", outlet.name())));
            };
            input_shapes[i] = Some(check_tensor(&INPUTS[i], outlet.dtype()).map_err(contract)?);
        }
        let mut output_shapes = Vec::new();
        for spec in &OUTPUTS {
            let Some(outlet) = session.outputs().iter().find(|o| o.name() == spec.name) else {
                return Err(contract(format!("missing output `{}`", spec.name)));
            };
            output_shapes.push(check_tensor(spec, outlet.dtype()).map_err(contract)?);
        }
        let mut shapes = Vec::new();
        for (spec, shape) in INPUTS.iter().zip(input_shapes) {
            if !declares(&version, spec) {
                shapes.push(None);
                continue;
            }
            shapes.push(Some(shape.ok_or_else(|| contract(format!("missing input `{}`", spec.name)))?));
        }
        let state_in = shapes[index_of(&INPUTS, "state_in")].as_ref().unwrap_or_else(|| unreachable!("every version"));
        let state_out = &output_shapes[index_of(&OUTPUTS, "state_out")];
        if state_in != state_out {
            return Err(contract(format!("state_in {state_in:?} and state_out {state_out:?} differ")));
        }
        let state_shape = [state_in[0], state_in[1], state_in[2], state_in[3]];

        // Allocate and bind every tensor once; zeroed (a zero state is the start state).
        let bind_err = |e: ort::Error| load_err(&format!("binding tensors: {e}"));
        let zeroed = |shape: &Vec<usize>| -> Result<Tensor<f32>, ort::Error> {
            let mut t = Tensor::<f32>::new(session.allocator(), shape.clone())?;
            t.extract_tensor_mut().1.fill(0.0);
            Ok(t)
        };
        let inputs: Vec<Option<Tensor<f32>>> =
            shapes.iter().map(|s| s.as_ref().map(zeroed).transpose()).collect::<Result<_, _>>().map_err(bind_err)?;
        let mut outputs: Vec<Tensor<f32>> =
            output_shapes.iter().map(zeroed).collect::<Result<_, _>>().map_err(bind_err)?;
        let mut binding = session.create_binding().map_err(bind_err)?;
        for (spec, t) in INPUTS.iter().zip(&inputs) {
            if let Some(t) = t {
                binding.bind_input(spec.name, t).map_err(bind_err)?;
            }
        }
        for (spec, t) in OUTPUTS.iter().zip(outputs.iter_mut()) {
            binding.bind_output(spec.name, t).map_err(bind_err)?;
        }
        Ok(ContractModel {
            session,
            binding,
            inputs,
            outputs,
            path: path.to_path_buf(),
            state_shape,
            contract_version: version,
            unused_inputs,
            state_ring: Vec::new(),
            frames_run: 0,
            kind,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn state_shape(&self) -> [usize; 4] {
        self.state_shape
    }

    /// The contract version the model declares ("1" or "2").
    pub fn contract_version(&self) -> &str {
        &self.contract_version
    }

    /// Whether the model reads the headset's gravity (`gravity_in_rig`, contract version 2, and
    /// not listed as unused).
    pub fn takes_gravity(&self) -> bool {
        self.inputs[index_of(&INPUTS, "gravity_in_rig")].is_some()
            && !self.unused_inputs.iter().any(|n| n == "gravity_in_rig")
    }

    /// Runs the session on the bound tensors. Called through the C API directly: the ort
    /// crate's `run_binding` collects the (already bound) outputs into new lists on every run,
    /// and the outputs are read from `self.outputs` anyway. Allocation-free on our side.
    fn run_bound(&mut self) -> Result<(), InferenceError> {
        let api = ort::api();
        // SAFETY: the session and the binding are alive for the call, and every tensor bound to
        // the binding is owned by `self` (inputs and outputs) and outlives it.
        let status =
            unsafe { (api.RunWithBinding)(self.session.ptr().cast_mut(), std::ptr::null(), self.binding.ptr()) };
        if status.0.is_null() {
            return Ok(());
        }
        // SAFETY: a non-null status is a live OrtStatus with a NUL-terminated message; it is
        // released exactly once, after the message is copied (an error path: allocation is fine).
        let message =
            unsafe { std::ffi::CStr::from_ptr((api.GetErrorMessage)(status.0)) }.to_string_lossy().into_owned();
        unsafe { (api.ReleaseStatus)(status.0) };
        Err(InferenceError::Run(message))
    }

    /// Carry the recurrent state `stride` frames forward instead of one: with 60-Hz frames and
    /// a model trained on 10-Hz clips, stride 6 makes each state step span the 100 ms it was
    /// trained for (six interleaved chains). Allocates the ring (at start, not per frame) and
    /// resets the state.
    pub fn set_state_stride(&mut self, stride: usize) {
        let len: usize = self.state_shape.iter().product();
        self.state_ring = if stride > 1 { vec![vec![0.0; len]; stride] } else { Vec::new() };
        self.reset_state();
    }

    pub fn state_stride(&self) -> usize {
        self.state_ring.len().max(1)
    }

    /// Zero the recurrent state (start, and after tracking loss).
    pub fn reset_state(&mut self) {
        state_in_of(&mut self.inputs).fill(0.0);
        for slot in &mut self.state_ring {
            slot.fill(0.0);
        }
        self.frames_run = 0;
    }

    /// Runs one frame and carries the recurrent state to the next. The frame is copied into the
    /// bound input tensors (about 80 kB, a few microseconds) and the outputs out of the bound
    /// output tensors: no tensor is made per run, and nothing allocated on the Rust side.
    pub fn run(&mut self, inputs: &ModelInputs, out: &mut ModelOutputs) -> Result<(), InferenceError> {
        for (spec, tensor) in INPUTS.iter().zip(self.inputs.iter_mut()) {
            let Some(tensor) = tensor else { continue };
            let dst = tensor.extract_tensor_mut().1;
            let src: &[f32] = match spec.name {
                "crops" => &inputs.crops,
                "crop_intrinsics" => &inputs.crop_intrinsics,
                "rig_from_crop" => &inputs.rig_from_crop,
                "crop_valid" => &inputs.crop_valid,
                "imu_window" => &inputs.imu_window,
                "imu_valid" => &inputs.imu_valid,
                "gravity_in_rig" => &inputs.gravity_in_rig,
                _ => continue, // state_in: below
            };
            dst.copy_from_slice(src);
        }
        let slot = if self.state_ring.is_empty() { None } else { Some(self.frames_run % self.state_ring.len()) };
        if let Some(k) = slot {
            state_in_of(&mut self.inputs).copy_from_slice(&self.state_ring[k]);
        }
        self.frames_run = self.frames_run.wrapping_add(1);
        self.run_bound()?;
        let read = |name: &str, dst: &mut [f32]| -> Result<(), InferenceError> {
            let data = self.outputs[index_of(&OUTPUTS, name)].extract_tensor().1;
            if data.len() != dst.len() {
                return Err(InferenceError::Run(format!(
                    "output `{name}` has {} values, expected {}",
                    data.len(),
                    dst.len()
                )));
            }
            dst.copy_from_slice(data);
            Ok(())
        };
        read("joint_angles", &mut out.joint_angles)?;
        read("rig_from_wrist", &mut out.rig_from_wrist)?;
        read("landmark_sigma", &mut out.landmark_sigma)?;
        read("imu_attention", &mut out.imu_attention)?;
        let mut present = [0.0f32];
        read("hand_present", &mut present)?;
        out.hand_present = present[0];
        // This frame's state_out is where the frame `stride` later continues from.
        let state = self.outputs[index_of(&OUTPUTS, "state_out")].extract_tensor().1;
        match slot {
            Some(k) => self.state_ring[k].copy_from_slice(state),
            None => state_in_of(&mut self.inputs).copy_from_slice(state),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plausible() -> ModelOutputs {
        let mut o = ModelOutputs { hand_present: 0.9, ..Default::default() };
        // Identity rotation, the wrist 400 mm in front of the rig.
        o.rig_from_wrist = [1.0, 0.0, 0.0, 10.0, 0.0, 1.0, 0.0, -20.0, 0.0, 0.0, 1.0, 400.0, 0.0, 0.0, 0.0, 1.0];
        o.landmark_sigma = [8.0; NUM_LANDMARKS];
        o.imu_attention = [1.0 / 13.0; NUM_SENSORS];
        o.joint_angles[3] = 1.45; // 0.05 rad past its limit of 1.4: an overshoot, kept
        o
    }

    #[test]
    fn outputs_outside_the_contract_ranges_are_refused() {
        let limits = avi_ht_core::hand::default_left_hand().joint_limits;
        assert_eq!(plausible().check(&limits), Ok(()));
        let cases: [(fn(&mut ModelOutputs), OutputFault); 9] = [
            (|o| o.hand_present = 7.0, OutputFault::Presence),
            (|o| o.hand_present = -0.1, OutputFault::Presence),
            (|o| o.landmark_sigma[4] = -1.0, OutputFault::Sigma),
            (|o| o.landmark_sigma[0] = 0.0, OutputFault::Sigma),
            (|o| o.imu_attention[2] = 1.5, OutputFault::Attention),
            (|o| o.joint_angles[3] = 1.95, OutputFault::Angle(3)),
            (|o| o.rig_from_wrist[11] = 1e6, OutputFault::Wrist),
            (|o| o.rig_from_wrist[0] = 30.0, OutputFault::Wrist),
            (|o| o.joint_angles[7] = f32::NAN, OutputFault::NonFinite),
        ];
        for (i, (spoil, fault)) in cases.into_iter().enumerate() {
            let mut o = plausible();
            spoil(&mut o);
            assert_eq!(o.check(&limits), Err(fault), "case {i}");
        }
        let mut o = plausible();
        o.rig_from_wrist[15] = 0.0;
        assert_eq!(o.check(&limits), Err(OutputFault::Wrist), "a bottom row other than 0 0 0 1");
    }
}
