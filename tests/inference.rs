//! The tracker's ONNX Runtime path: contract checks refuse wrong models with a clear error, and the
//! committed models reproduce, frame by frame with the state carried, the outputs recorded at export.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use avi_ht_tools::npz::NpzReader;
use avi_htd::inference::{ContractModel, InferenceError, InferenceSettings, ModelInputs, ModelOutputs, load_runtime};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The runtime is process-wide; tests share one environment.
fn env() -> &'static ort::environment::Environment {
    static ENV: OnceLock<ort::environment::Environment> = OnceLock::new();
    ENV.get_or_init(|| {
        let lib =
            std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from).expect("ORT_DYLIB_PATH (set in .cargo/config.toml)");
        load_runtime(Some(&lib)).unwrap_or_else(|e| panic!("{e} (run scripts/fetch-onnxruntime)"))
    })
}

fn fixture(name: &str) -> PathBuf {
    root().join("tests/fixtures/onnx").join(format!("{name}.onnx"))
}

fn load(path: &Path) -> Result<ContractModel, InferenceError> {
    ContractModel::load(env(), path, InferenceSettings::default())
}

#[test]
fn a_missing_runtime_library_is_named() {
    let err = load_runtime(Some(Path::new("/nonexistent/libonnxruntime.so.1.31.1"))).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/libonnxruntime.so.1.31.1") && err.contains("fetch-onnxruntime"), "{err}");
}

#[test]
fn models_that_break_the_contract_are_refused_with_the_reason() {
    let cases = [
        ("wrong_crops_shape", "`crops` has shape [1, 1, 96, 96], the contract says [1, 2, 96, 96]"),
        ("no_contract_metadata", "metadata `avi_ht_contract` is None"),
        ("missing_hand_present", "missing output `hand_present`"),
        // Version 2 added the headset's gravity: a version-2 model must declare it, a version-1 one cannot.
        ("v2_without_gravity", "missing input `gravity_in_rig`"),
        ("v1_with_gravity", "unexpected input `gravity_in_rig` (contract version 1)"),
    ];
    for (name, expected) in cases {
        let err = load(&fixture(name)).err().unwrap_or_else(|| panic!("{name} was accepted")).to_string();
        assert!(err.contains(expected) && err.contains(name), "{name}: {err}");
    }
    let err = load(&root().join("models/no_such_model.onnx")).err().unwrap().to_string();
    assert!(err.contains("no_such_model.onnx does not exist"), "{err}");
    let not_onnx = root().join("Cargo.toml");
    let err = load(&not_onnx).err().unwrap().to_string();
    assert!(err.starts_with("cannot load model") && err.contains("Cargo.toml"), "{err}");
}

#[test]
fn the_state_is_carried_and_reset() {
    // valid_tiny: state_out = state_in / 2 + 1, hand_present = sigmoid(sum(state_in)); its state is
    // [1, 4, 2, 2] (the model chooses C, H, W).
    let mut model = load(&fixture("valid_tiny")).unwrap();
    assert_eq!(model.state_shape(), [1, 4, 2, 2]);
    let sigmoid = |x: f32| 1.0 / (1.0 + (-x).exp());
    let mut out = ModelOutputs::default();
    let inputs = ModelInputs::default();
    model.run(&inputs, &mut out).unwrap();
    assert_eq!(out.hand_present, 0.5, "zero state at start");
    assert_eq!(out.rig_from_wrist[0], 1.0);
    model.run(&inputs, &mut out).unwrap();
    assert!((out.hand_present - sigmoid(16.0)).abs() < 1e-6, "state of ones carried: {}", out.hand_present);
    model.run(&inputs, &mut out).unwrap();
    assert!((out.hand_present - sigmoid(24.0)).abs() < 1e-6, "state of 1.5 carried: {}", out.hand_present);
    model.reset_state();
    model.run(&inputs, &mut out).unwrap();
    assert_eq!(out.hand_present, 0.5, "reset");
}

#[test]
fn a_version_2_model_gets_the_headset_gravity_and_a_version_1_model_runs_without_it() {
    // valid_tiny_v2: joint_angles = the sum of gravity_in_rig (every other input is zero here).
    let mut v2 = load(&fixture("valid_tiny_v2")).unwrap();
    assert_eq!(v2.contract_version(), "2");
    assert!(v2.takes_gravity());
    let mut inputs = ModelInputs { gravity_in_rig: [0.1, -0.9, 0.3], ..ModelInputs::default() };
    let mut out = ModelOutputs::default();
    v2.run(&inputs, &mut out).unwrap();
    assert!((out.joint_angles[0] - -0.5).abs() < 1e-6, "{}", out.joint_angles[0]);
    inputs.gravity_in_rig = [0.0; 3];
    v2.run(&inputs, &mut out).unwrap();
    assert_eq!(out.joint_angles[0], 0.0, "unknown gravity is zeros");

    let mut v1 = load(&fixture("valid_tiny")).unwrap();
    assert_eq!(v1.contract_version(), "1");
    assert!(!v1.takes_gravity());
    inputs.gravity_in_rig = [0.1, -0.9, 0.3];
    v1.run(&inputs, &mut out).unwrap();
    assert_eq!(out.joint_angles[0], 0.0, "a version-1 model never sees it");
}

#[test]
fn a_state_stride_steps_each_frame_from_the_state_of_the_frame_a_stride_back() {
    // valid_tiny's state goes 0 -> 1 -> 1.5 -> 1.75 per step; hand_present = sigmoid(sum of the
    // 16 state values going in): 0.5, sigmoid(16), sigmoid(24), sigmoid(28).
    let sigmoid = |x: f32| 1.0 / (1.0 + (-x).exp());
    let mut model = load(&fixture("valid_tiny")).unwrap();
    let (inputs, mut out) = (ModelInputs::default(), ModelOutputs::default());
    let mut present = |model: &mut ContractModel| {
        model.run(&inputs, &mut out).unwrap();
        out.hand_present
    };
    model.set_state_stride(3);
    assert_eq!(model.state_stride(), 3);
    // Frames 0-2 start three chains from zero; frame 3 continues frame 0, frame 6 frame 3.
    let seen: Vec<f32> = (0..8).map(|_| present(&mut model)).collect();
    let expected = [0.5, 0.5, 0.5, sigmoid(16.0), sigmoid(16.0), sigmoid(16.0), sigmoid(24.0), sigmoid(24.0)];
    for (k, (s, e)) in seen.iter().zip(expected).enumerate() {
        assert!((s - e).abs() < 1e-6, "frame {k}: {seen:?}");
    }
    model.reset_state();
    assert_eq!(present(&mut model), 0.5, "reset clears every chain");
    assert_eq!(present(&mut model), 0.5);

    // Stride 1: frame to frame.
    model.set_state_stride(1);
    assert_eq!(present(&mut model), 0.5);
    assert!((present(&mut model) - sigmoid(16.0)).abs() < 1e-6);
    assert!((present(&mut model) - sigmoid(24.0)).abs() < 1e-6);
}

#[test]
fn the_stride_follows_the_camera_and_state_rates() {
    use avi_htd::tracker::state_stride;
    assert_eq!(state_stride(60.0, 10.0), 6);
    assert_eq!(state_stride(60.0, 60.0), 1);
    assert_eq!(state_stride(90.0, 10.0), 9);
    assert_eq!(state_stride(30.0, 60.0), 1, "never below 1");
    assert_eq!(state_stride(60.0, 0.0), 1, "a nonsense rate falls back to frame to frame");
}

fn to_f32(a: &avi_ht_tools::npz::NpyArray) -> Vec<f32> {
    a.data.iter().map(|&v| v as f32).collect()
}

#[test]
fn committed_models_reproduce_their_reference_outputs() {
    for name in ["avi_ht_ume", "umetrack_vision", "imu_tracker"] {
        let path = root().join("models").join(format!("{name}.onnx"));
        let mut model = load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut r = NpzReader::open(&root().join("models/reference").join(format!("{name}.npz"))).unwrap();
        let arrays: Vec<Vec<f32>> = [
            "in_crops",
            "in_crop_intrinsics",
            "in_rig_from_crop",
            "in_crop_valid",
            "in_imu_window",
            "in_imu_valid",
            "out_joint_angles",
            "out_rig_from_wrist",
            "out_landmark_sigma",
            "out_imu_attention",
            "out_hand_present",
        ]
        .iter()
        .map(|k| to_f32(&r.read(k).unwrap()))
        .collect();
        let frames = r.read("in_crops").unwrap().shape[0];
        assert!(frames >= 2);
        // Contract version 2 models also recorded the headset's gravity they were fed.
        let gravity = if model.takes_gravity() { Some(to_f32(&r.read("in_gravity_in_rig").unwrap())) } else { None };
        let mut inputs = ModelInputs::default();
        let mut out = ModelOutputs::default();
        let (nc, nw) = (inputs.crops.len(), inputs.imu_window.len());
        let close = |got: &[f32], want: &[f32], what: &str, k: usize| {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() <= 1e-4 * w.abs().max(1.0), "{name} {what} frame {k}: {g} vs {w}");
            }
        };
        for k in 0..frames {
            let slice = |a: &Vec<f32>, n: usize| a[k * n..(k + 1) * n].to_vec();
            inputs.crops.copy_from_slice(&slice(&arrays[0], nc));
            inputs.crop_intrinsics.copy_from_slice(&slice(&arrays[1], 6));
            inputs.rig_from_crop.copy_from_slice(&slice(&arrays[2], 32));
            inputs.crop_valid.copy_from_slice(&slice(&arrays[3], 2));
            inputs.imu_window.copy_from_slice(&slice(&arrays[4], nw));
            inputs.imu_valid.copy_from_slice(&slice(&arrays[5], 12));
            if let Some(g) = &gravity {
                inputs.gravity_in_rig.copy_from_slice(&slice(g, 3));
            }
            model.run(&inputs, &mut out).unwrap();
            close(&out.joint_angles, &slice(&arrays[6], 22), "joint_angles", k);
            close(&out.rig_from_wrist, &slice(&arrays[7], 16), "rig_from_wrist", k);
            close(&out.landmark_sigma, &slice(&arrays[8], 21), "landmark_sigma", k);
            close(&out.imu_attention, &slice(&arrays[9], 12), "imu_attention", k);
            close(&[out.hand_present], &slice(&arrays[10], 1), "hand_present", k);
        }
        // After a reset the first frame's outputs come back (the reference starts from a zero state).
        model.reset_state();
        inputs.crops.copy_from_slice(&arrays[0][..nc]);
        inputs.imu_window.copy_from_slice(&arrays[4][..nw]);
        inputs.crop_intrinsics.copy_from_slice(&arrays[1][..6]);
        inputs.rig_from_crop.copy_from_slice(&arrays[2][..32]);
        inputs.crop_valid.copy_from_slice(&arrays[3][..2]);
        inputs.imu_valid.copy_from_slice(&arrays[5][..12]);
        if let Some(g) = &gravity {
            inputs.gravity_in_rig.copy_from_slice(&g[..3]);
        }
        model.run(&inputs, &mut out).unwrap();
        close(&out.joint_angles, &arrays[6][..22], "joint_angles after reset", 0);
    }
}
