//! Recordings: MCAP files with the channels of `docs/recording.md`.
//!
//! Raw device bytes are stored exactly as they entered the host (glove HID reports, camera
//! frames), so replaying a recording exercises the same parsers as live hardware. Everything
//! else (calibration, ground truth) is JSON with a JSON Schema.

mod messages;
mod reader;
mod record_check;
mod writer;

pub use messages::*;
pub use reader::{Recording, RecordingError};
pub use writer::RecordingWriter;

/// Topics and message encodings. The encodings name the byte layouts in `docs/recording.md`.
pub mod topics {
    pub const GLOVE_HID: &str = "/glove/hid_report";
    pub const GLOVE_HID_ENCODING: &str = "avi-ht.glove-hid-report.v1";
    pub const GLOVE_INFO: &str = "/glove/device_info";

    /// A two-glove recording's input reports of the glove on hand `side` ("left" / "right");
    /// a one-glove recording uses `GLOVE_HID`.
    pub fn glove_hid_of(side: &str) -> String {
        format!("/glove/{side}/hid_report")
    }

    /// A two-glove recording's device-information reports of the glove on hand `side`.
    pub fn glove_info_of(side: &str) -> String {
        format!("/glove/{side}/device_info")
    }
    pub const GLOVE_INFO_ENCODING: &str = "avi-ht.glove-feature-report.v1";
    pub const CAMERA_IMAGE_ENCODING: &str = "avi-ht.gray-image.v1";
    pub const HEAD_POSE: &str = "/headset/pose";
    pub const HEAD_POSE_ENCODING: &str = "avi-ht.head-pose.v1";
    pub const CALIBRATION: &str = "/calibration";
    pub const GROUND_TRUTH: &str = "/ground_truth";
    pub const JSON: &str = "json";
    pub const JSON_SCHEMA: &str = "jsonschema";
    pub const SESSION_METADATA: &str = "session";

    /// Image topic of camera `name` ("left" / "right").
    pub fn camera_image(name: &str) -> String {
        format!("/camera/{name}/image")
    }

    /// The IPC payload's bytes, layout version 2 (`docs/ipc.md`).
    pub const POSE_ENCODING: &str = "avi-ht.hand-pose.v2";

    /// The daemon's counters (`avi_htd::daemon::FusionStats` as JSON), every few seconds.
    pub const DAEMON_STATUS: &str = "/daemon/status";

    /// Topic of the poses the daemon published for `hand` ("left" / "right").
    pub fn tracker_pose(hand: &str) -> String {
        format!("/tracker/{hand}/pose")
    }
}

/// JSON Schemas of the JSON channels; the same files the documentation links to.
pub mod schemas {
    pub const CALIBRATION: &str = include_str!("../../../docs/schemas/calibration.schema.json");
    pub const GROUND_TRUTH: &str = include_str!("../../../docs/schemas/ground_truth.schema.json");
}
