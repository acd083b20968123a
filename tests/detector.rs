//! The hand detector's ONNX Runtime path (`docs/detector.md`): the committed model reproduces
//! the output its export recorded, from the daemon's own input buffers, and a model that is not
//! a detector is refused with the reason.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use avi_ht_core::detection::DETECTOR_PIXELS;
use avi_ht_core::hand::HandSide;
use avi_ht_tools::npz::NpzReader;
use avi_htd::inference::detector::{DETECTION_VALUES, DetectorModel};
use avi_htd::inference::{InferenceSettings, load_runtime};
use avi_htd::tracker::detection::decode_view;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn env() -> &'static ort::environment::Environment {
    static ENV: OnceLock<ort::environment::Environment> = OnceLock::new();
    ENV.get_or_init(|| {
        let lib =
            std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from).expect("ORT_DYLIB_PATH (set in .cargo/config.toml)");
        load_runtime(Some(&lib)).unwrap_or_else(|e| panic!("{e} (run scripts/fetch-onnxruntime)"))
    })
}

fn load(path: &Path) -> Result<DetectorModel, avi_htd::inference::InferenceError> {
    DetectorModel::load(env(), path, InferenceSettings::default())
}

#[test]
fn the_committed_detector_reproduces_its_reference_output() {
    let mut model = load(&root().join("models/hand_detector.onnx")).unwrap_or_else(|e| panic!("{e}"));
    let threshold = model.trained_threshold.expect("the committed detector declares its threshold");
    assert!(threshold > 0.0 && threshold < 1.0, "{threshold}");
    let mut reference = NpzReader::open(&root().join("models/reference/hand_detector.npz")).unwrap();
    let images = reference.read("images").unwrap();
    let want = reference.read("detections").unwrap();
    assert_eq!(images.data.len(), 2 * DETECTOR_PIXELS);
    for v in 0..2 {
        for (d, s) in model.input_mut(v).iter_mut().zip(&images.data[v * DETECTOR_PIXELS..]) {
            *d = *s as f32 / 255.0;
        }
    }
    let got = model.run().unwrap().to_vec();
    assert_eq!(got.len(), 2 * DETECTION_VALUES);
    let worst = got.iter().zip(&want.data).map(|(g, w)| (*g as f64 - w).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "the daemon's run differs from the export's by {worst}");
    // The reference pair is a view with a hand and one without: the decoding tells them apart.
    let best =
        |v: usize| decode_view(&got, v, HandSide::Left).presence.max(decode_view(&got, v, HandSide::Right).presence);
    let keep = avi_htd::tracker::DetectionSettings::default().keep_threshold;
    assert!(best(0) >= keep, "the view with a hand: {}", best(0));
    assert!(best(1) < threshold, "the view without: {}", best(1));
}

#[test]
fn a_model_that_is_not_a_detector_is_refused_with_the_reason() {
    let err = load(&root().join("models/umetrack_vision.onnx")).err().expect("a pose model is no detector").to_string();
    assert!(err.contains("avi_ht_detector") && err.contains("umetrack_vision.onnx"), "{err}");
    let err = load(&root().join("models/no_detector.onnx")).err().unwrap().to_string();
    assert!(err.contains("no_detector.onnx does not exist"), "{err}");
}
