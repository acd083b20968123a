//! Glove-rate poses scored (`avi-ht eval --glove-rate`): the poses the daemon publishes between
//! camera frames (`publish.glove_rate_poses`), against the truth at their instants (interpolated
//! between the recorded frames), beside what a subscriber without them shows at the same
//! instants: the last camera-frame pose that had arrived, held. The camera-frame poses of the run without
//! glove-rate poses give the figure at the frames' own instants.

use serde::Serialize;

use super::truth::SessionTruth;
use avi_ht_client::predict::{DEFAULT_HORIZON_NS, Predictor};
use avi_ht_client::{HandPose, PoseSource, status, xr_joint};

/// How far ahead the prediction is scored, ms (0: the pose's own instant).
pub const PREDICTION_AHEAD_MS: [u64; 4] = [0, 10, 20, 40];

/// Instants whose true fingers move faster than this (mean over the 20 finger DoFs) are "fast
/// finger motion".
pub const FAST_FINGERS_RAD_S: f64 = 1.0;

#[derive(Debug, Default)]
pub struct GloveRateTotals {
    /// Per glove pose: MKPE.T of it and of the held camera pose, MKPE of both, fast or not.
    instants: Vec<Instant>,
    /// MKPE.T of the plain run's camera-frame poses at their own exposures, and whether the
    /// fingers moved fast there.
    camera_frames_mkpe_t: Vec<(f64, bool)>,
    /// Wrist errors (mm) of the prediction `PREDICTION_AHEAD_MS[k]` ahead of each pose, from the
    /// camera-frame poses alone and from the stream with glove poses.
    predicted_camera: [Vec<f64>; 4],
    predicted_glove: [Vec<f64>; 4],
}

#[derive(Debug, Clone, Copy)]
struct Instant {
    glove_t: f64,
    hold_t: f64,
    glove: f64,
    hold: f64,
    fast: bool,
}

/// The figures (mm).
#[derive(Debug, Clone, Serialize)]
pub struct GloveRateResult {
    pub glove_instants: usize,
    pub fast_instants: usize,
    /// MKPE.T (articulation, the true wrist) at the glove instants: glove poses, the held pose.
    pub mkpe_t: f64,
    pub hold_mkpe_t: f64,
    pub fast_mkpe_t: f64,
    pub fast_hold_mkpe_t: f64,
    /// MKPE (with the published wrist) at the glove instants.
    pub mkpe: f64,
    pub hold_mkpe: f64,
    /// MKPE.T of the camera-frame poses at their exposures (the run without glove poses), all
    /// and with fast fingers: the floor a pose carried from them starts at.
    pub camera_frames_mkpe_t: f64,
    pub fast_camera_frames_mkpe_t: f64,
    /// Wrist error p50 (mm) of `avi_ht_client::predict` (default horizon, no filter) at
    /// `PREDICTION_AHEAD_MS` past each pose: fed the camera-frame poses, and the stream with the
    /// glove poses.
    pub prediction_ahead_ms: Vec<u64>,
    pub predicted_wrist_p50_camera: Vec<f64>,
    pub predicted_wrist_p50_glove: Vec<f64>,
}

fn p50(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The predictor fed `poses` in order: after each one with a hand, its wrist joint
/// `PREDICTION_AHEAD_MS` ahead against the truth then (mm).
fn prediction_errors(truth: &SessionTruth, poses: &[HandPose], shift: i64, from_ns: u64, out: &mut [Vec<f64>; 4]) {
    let mut predictor = Predictor::new(DEFAULT_HORIZON_NS);
    for pose in poses {
        predictor.push(pose);
        let recorded = (pose.capture_time_ns as i64 - shift) as u64;
        if recorded < from_ns || !pose.has(status::HAND_PRESENT) {
            continue;
        }
        for (k, ahead) in PREDICTION_AHEAD_MS.iter().enumerate() {
            let ahead_ns = ahead * 1_000_000;
            let (Some(p), Some((frame, _))) =
                (predictor.predict(pose.capture_time_ns + ahead_ns), truth.at(recorded + ahead_ns))
            else {
                continue;
            };
            let wrist = glam::DVec3::from_array(p.joints[xr_joint::WRIST].pose.position.map(|v| f64::from(v) * 1e3));
            out[k].push((wrist - frame.rig_from_wrist.translation).length());
        }
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

impl GloveRateTotals {
    /// Scores one session: `glove` is the run with glove-rate poses, `plain` the same replay
    /// without (each with its replay's time shift); instants before `warmup_ns` (recorded) are left
    /// out.
    pub fn add(&mut self, truth: &SessionTruth, glove: (&[HandPose], i64), plain: (&[HandPose], i64), warmup_ns: u64) {
        let errors = |pose: &HandPose, frame: &super::truth::TruthFrame| {
            let e = truth.errors(frame, &pose.joint_angles_rad, &pose.landmarks_mm, true);
            let full = e.full.map_or(f64::NAN, |f| mean(f.iter().map(|&x| f64::from(x))));
            (mean(e.aligned.iter().map(|&x| f64::from(x))), full)
        };
        let recorded = |pose: &HandPose, shift: i64| (pose.capture_time_ns as i64 - shift) as u64;
        let first = truth.exposures.first().copied().unwrap_or(0);
        for pose in plain.0 {
            let t = recorded(pose, plain.1);
            if t < first + warmup_ns || !pose.has(status::HAND_PRESENT) {
                continue;
            }
            if let (Some(frame), Some((_, speed))) = (truth.by_exposure_ns.get(&t), truth.at(t)) {
                self.camera_frames_mkpe_t.push((errors(pose, frame).0, speed >= FAST_FINGERS_RAD_S));
            }
        }
        prediction_errors(truth, plain.0, plain.1, first + warmup_ns, &mut self.predicted_camera);
        prediction_errors(truth, glove.0, glove.1, first + warmup_ns, &mut self.predicted_glove);
        // "The last camera pose, held": what a subscriber without glove poses has at an instant is
        // the newest pose whose frame had arrived by then (its recorded receive time; the
        // daemon's own latency after that is left out, in the held pose's favour).
        let held: Vec<(u64, &HandPose)> =
            plain.0.iter().map(|p| ((p.receive_time_ns as i64 - plain.1) as u64, p)).collect();
        for pose in glove.0 {
            if pose.source() != Some(PoseSource::Glove) || !pose.has(status::HAND_PRESENT) {
                continue;
            }
            let t = recorded(pose, glove.1);
            if t < first + warmup_ns {
                continue;
            }
            let Some((frame, speed)) = truth.at(t) else { continue };
            let at = held.partition_point(|(c, _)| *c <= t);
            let Some((_, last)) = at.checked_sub(1).map(|i| held[i]) else { continue };
            if !last.has(status::HAND_PRESENT) {
                continue;
            }
            let (glove_t, glove_full) = errors(pose, &frame);
            let (hold_t, hold_full) = errors(last, &frame);
            self.instants.push(Instant {
                glove_t,
                hold_t,
                glove: glove_full,
                hold: hold_full,
                fast: speed >= FAST_FINGERS_RAD_S,
            });
        }
    }

    pub fn result(&self) -> Option<GloveRateResult> {
        if self.instants.is_empty() {
            return None;
        }
        let all = || self.instants.iter();
        let fast = || self.instants.iter().filter(|i| i.fast);
        Some(GloveRateResult {
            glove_instants: self.instants.len(),
            fast_instants: fast().count(),
            mkpe_t: mean(all().map(|i| i.glove_t)),
            hold_mkpe_t: mean(all().map(|i| i.hold_t)),
            fast_mkpe_t: mean(fast().map(|i| i.glove_t)),
            fast_hold_mkpe_t: mean(fast().map(|i| i.hold_t)),
            mkpe: mean(all().map(|i| i.glove)),
            hold_mkpe: mean(all().map(|i| i.hold)),
            camera_frames_mkpe_t: mean(self.camera_frames_mkpe_t.iter().map(|c| c.0)),
            fast_camera_frames_mkpe_t: mean(self.camera_frames_mkpe_t.iter().filter(|c| c.1).map(|c| c.0)),
            prediction_ahead_ms: PREDICTION_AHEAD_MS.to_vec(),
            predicted_wrist_p50_camera: self.predicted_camera.iter().map(|v| p50(v)).collect(),
            predicted_wrist_p50_glove: self.predicted_glove.iter().map(|v| p50(v)).collect(),
        })
    }
}
