//! The constants Python (`models/avi_ht/`) shares with Rust come from one committed file,
//! `models/avi_ht/shared_constants.json`, which this test writes from the Rust definitions and
//! holds to them. After changing a constant here, regenerate it:
//! `AVI_HT_WRITE_CONSTANTS=1 cargo test -p avi-ht-core --test shared_constants`.

use std::path::Path;

use avi_ht_core::contract::{CONTRACT_VERSION, PLACEHOLDER_INTRINSICS, VIEWS};
use avi_ht_core::crop::{CROP_PRINCIPAL_POINT, CROP_SIZE};
use avi_ht_core::detection::{
    DETECTOR_ANCHOR, DETECTOR_CHANNELS, DETECTOR_DOWNSAMPLE, DETECTOR_GRID_H, DETECTOR_GRID_W, DETECTOR_HEIGHT,
    DETECTOR_KEYPOINTS, DETECTOR_STRIDE, DETECTOR_WIDTH,
};
use avi_ht_core::features::{FEATURES, WINDOW_LEN};
use avi_ht_core::glove::{NUM_SENSORS, SENSOR_NAMES};
use avi_ht_core::hand::{DOF_NAMES, FINGERTIPS, NONE, NUM_DOFS, NUM_FRAMES, NUM_LANDMARKS, WRIST_LANDMARK};

fn expected() -> String {
    let value = serde_json::json!({
        "_comment": "Written by core/tests/shared_constants.rs from the Rust definitions; do not edit. \
                     Regenerate: AVI_HT_WRITE_CONSTANTS=1 cargo test -p avi-ht-core --test shared_constants",
        "contract_version": CONTRACT_VERSION,
        "views": VIEWS,
        "crop_size": CROP_SIZE,
        "crop_principal_point": CROP_PRINCIPAL_POINT,
        "placeholder_intrinsics": PLACEHOLDER_INTRINSICS,
        "imu_window_len": WINDOW_LEN,
        "imu_features": FEATURES,
        "num_sensors": NUM_SENSORS,
        "sensor_names": SENSOR_NAMES,
        "num_dofs": NUM_DOFS,
        "dof_names": DOF_NAMES,
        "num_landmarks": NUM_LANDMARKS,
        "num_frames": NUM_FRAMES,
        "fingertips": FINGERTIPS,
        "wrist_landmark": WRIST_LANDMARK,
        "no_index": NONE,
        "detector_downsample": DETECTOR_DOWNSAMPLE,
        "detector_width": DETECTOR_WIDTH,
        "detector_height": DETECTOR_HEIGHT,
        "detector_stride": DETECTOR_STRIDE,
        "detector_grid_w": DETECTOR_GRID_W,
        "detector_grid_h": DETECTOR_GRID_H,
        "detector_channels": DETECTOR_CHANNELS,
        "detector_anchor": DETECTOR_ANCHOR,
        "detector_keypoints": DETECTOR_KEYPOINTS,
    });
    serde_json::to_string_pretty(&value).unwrap() + "\n"
}

#[test]
fn the_committed_shared_constants_are_the_rust_ones() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/avi_ht/shared_constants.json");
    let want = expected();
    if std::env::var_os("AVI_HT_WRITE_CONSTANTS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "{} differs from the Rust constants; regenerate it: \
         AVI_HT_WRITE_CONSTANTS=1 cargo test -p avi-ht-core --test shared_constants",
        path.display()
    );
}
