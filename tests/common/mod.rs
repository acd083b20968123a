//! Shared by the daemon's integration tests.

pub mod daemon;

use std::path::Path;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, default_left_hand};
use avi_ht_sim::activities::activity_names;
use avi_ht_sim::session::{SessionConfig, SimSession};

/// Faults to simulate into the tests' standard session.
#[derive(Debug, Clone, Default)]
pub struct SimFaults {
    /// Share of glove reports lost on the wire (`avi-ht sim --report-loss`).
    pub report_loss: Option<f64>,
    /// The headset's tracking lost over these seconds (`--head-tracking-lost A-B`).
    pub head_tracking_lost: Vec<(f64, f64)>,
    /// Sensor N silent over A..B s (`--drop-sensor N@A-B`).
    pub sensor_dropouts: Vec<(usize, f64, f64)>,
    /// The hand out of every view over these seconds (`--hand-away A-B`).
    pub hand_away: Vec<(f64, f64)>,
    /// Seconds of session (None: 3).
    pub duration_s: Option<f64>,
}

/// Simulates the tests' standard session (3 s of pouring, subject 5, right hand; the test
/// subject) into `path`, with the default rig and glove as `avi-ht sim` uses them, plus
/// `faults`.
pub fn simulate_session(path: &Path, faults: &SimFaults) {
    let activity = activity_names().iter().position(|n| *n == "pouring_from_bottle").expect("activity exists");
    let mut config = SessionConfig::new(activity, 5, 0, faults.duration_s.unwrap_or(3.0));
    config.hand_away = faults.hand_away.clone();
    config.side = HandSide::Right;
    if let Some(loss) = faults.report_loss {
        config.clock.report_loss = loss;
    }
    config.head_tracking_lost = faults.head_tracking_lost.clone();
    config.sensor_dropouts = faults.sensor_dropouts.clone();
    let glove = GloveCalibration::default_for(&default_left_hand());
    let sim = SimSession::new(config, &CameraRig::default_rig(), &glove).expect("a valid session");
    avi_ht_sim::export::write_recording(&sim, path).expect("write the recording");
}

/// Simulates 3 s of the bimanual `activity` (subject 5, the test subject) with `present` hands
/// into `path`: two gloves and the shared cameras (`avi-ht sim --hand both`).
#[allow(dead_code)] // Not every test binary simulates two hands.
pub fn simulate_two_hand_session(path: &Path, activity: &str, present: avi_ht_sim::bimanual::HandsPresent) {
    use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession};
    let (index, _) = avi_ht_sim::activities::find_bimanual_activity(activity).expect("a bimanual activity");
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = BimanualConfig::new(index, 5, 0, 3.0);
    config.present = present;
    let session = BimanualSession::new(config, &CameraRig::default_rig(), &glove).expect("a valid session");
    avi_ht_sim::export::write_bimanual_recording(&session, path).expect("write the recording");
}
