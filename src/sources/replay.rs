//! Replays a recording as if its devices were plugged in: glove reports and camera frames go,
//! as the bytes that were recorded, through the same ingest code as live drivers, paced at the
//! recorded rate (stamped with the host clock as they enter, like live data) or as fast as the
//! fusion thread takes them (stamped with the recorded spacing, nothing dropped).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::camera_ingest::CameraIngest;
use super::glove_ingest::GloveIngest;
use avi_ht_core::clock::Clock;
use avi_ht_core::features::ReceivedHeadPose;
use avi_ht_core::recording::{
    CalibrationMessage, GroundTruthMessage, HeadPoseMessage, Recording, RecordingError, topics,
};
use avi_ht_core::ring::Producer;

/// The recorded ground-truth pose of a frame, for evaluation runs that crop from the truth
/// (`avi-ht eval --crops-from-truth`): `capture_ns` is the frame's mid-exposure on the replay
/// clock.
#[derive(Debug, Clone, Copy)]
pub struct TruthPose {
    pub capture_ns: u64,
    pub rig_from_wrist: glam::DAffine3,
    pub angles: [f64; avi_ht_core::hand::NUM_DOFS],
}

impl TruthPose {
    pub fn empty() -> Self {
        TruthPose {
            capture_ns: 0,
            rig_from_wrist: glam::DAffine3::IDENTITY,
            angles: [0.0; avi_ht_core::hand::NUM_DOFS],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// The recorded timing: what a headset sees.
    RealTime,
    /// As fast as the fusion thread consumes; lossless (evaluation, tests).
    Fast,
}

/// Faults to inject while replaying, for testing the daemon's degraded modes end to end.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayFaults {
    /// Recording-time intervals (s from the first message) during which the glove is unplugged:
    /// its reports are withheld, and it reconnects (device-information report again) after.
    pub glove_unplugged_s: Vec<(f64, f64)>,
    /// Cameras (by index in the rig) whose frames are withheld for the whole replay.
    pub cameras_missing: Vec<usize>,
    /// Intervals during which every camera's frames are withheld.
    pub cameras_dark_s: Vec<(f64, f64)>,
}

/// A replay fault that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayFaultError {
    #[error("replay fault `{what}`: [{start}, {end}] s must be finite with start < end")]
    Interval { what: &'static str, start: f64, end: f64 },
    #[error("replay fault `cameras_missing`: camera {index} is not in the rig (it has {cameras})")]
    Camera { index: usize, cameras: usize },
}

impl ReplayFaults {
    /// Checks the faults against a rig of `cameras` cameras.
    pub fn validate(&self, cameras: usize) -> Result<(), ReplayFaultError> {
        for (what, intervals) in
            [("glove_unplugged_s", &self.glove_unplugged_s), ("cameras_dark_s", &self.cameras_dark_s)]
        {
            if let Some(&(start, end)) = intervals.iter().find(|(a, b)| !(a.is_finite() && b.is_finite() && a < b)) {
                return Err(ReplayFaultError::Interval { what, start, end });
            }
        }
        if let Some(&index) = self.cameras_missing.iter().find(|&&i| i >= cameras) {
            return Err(ReplayFaultError::Camera { index, cameras });
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayStats {
    pub glove_reports: u64,
    pub camera_frames: u64,
    pub withheld_reports: u64,
    pub withheld_frames: u64,
    pub head_poses: u64,
    /// Head poses that did not decode (`avi-ht.head-pose.v1`), skipped.
    pub malformed_head_poses: u64,
    /// Head poses dropped because the fusion thread's ring was full (real-time pacing only).
    pub dropped_head_poses: u64,
    pub duration_s: f64,
    /// Replay clock minus recorded time: add to a recorded host time to get the replay's.
    pub shift_ns: i64,
}

/// The calibration the recording carries (`/calibration`), if any.
pub fn recorded_calibration(recording: &Recording) -> Result<Option<CalibrationMessage>, RecordingError> {
    for message in recording.messages()? {
        let message = message.map_err(|source| RecordingError::Mcap { path: recording.path().to_string(), source })?;
        if message.channel.topic == topics::CALIBRATION {
            return serde_json::from_slice(&message.data).map(Some).map_err(RecordingError::Json);
        }
    }
    Ok(None)
}

/// Pushes `item`; in fast pacing waits for room rather than drop it (the fusion thread takes
/// items as it tracks frames), in real time drops it when the ring is full. Returns whether
/// it was pushed.
fn push_lossless<T: Copy + Send>(ring: &mut Producer<T>, pace: Pace, stop: &AtomicBool, item: T) -> bool {
    loop {
        if ring.try_push_with(|slot| *slot = item) {
            return true;
        }
        if pace == Pace::RealTime || ring.consumer_gone() || stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}

fn within(intervals: &[(f64, f64)], t: f64) -> bool {
    intervals.iter().any(|&(a, b)| t >= a && t < b)
}

/// Replays `recording` into the ingests `loops` times over (back to back, times moving on; a
/// long soak from a short recording) until the end or `stop`. `camera_topics[i]` is the topic of
/// camera `i` of the rig. Returns when done; closes every ring.
#[allow(clippy::too_many_arguments)]
pub fn replay(
    recording: &Recording,
    pace: Pace,
    loops: u32,
    faults: &ReplayFaults,
    glove: &mut GloveIngest,
    cameras: &mut [CameraIngest],
    camera_topics: &[String],
    head_poses: &mut Producer<ReceivedHeadPose>,
    mut truth: Option<&mut Producer<TruthPose>>,
    stop: &AtomicBool,
    clock: &dyn Clock,
) -> Result<ReplayStats, RecordingError> {
    let mut stats = ReplayStats::default();
    let mut start_ns = clock.now_ns() + 20_000_000;
    let mut total_s = 0.0;
    let mut result = Ok(());
    for _ in 0..loops.max(1) {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        result = replay_inner(
            recording,
            pace,
            start_ns,
            faults,
            glove,
            cameras,
            camera_topics,
            head_poses,
            truth.as_deref_mut(),
            stop,
            clock,
            &mut stats,
        );
        if result.is_err() {
            break;
        }
        // The next pass starts a camera frame period after this one ended; each pass begins
        // with the glove's device-information report, so the glove reconnects (its clock and
        // sequence start over, as after a replug).
        let pass_ns = (stats.duration_s * 1e9) as u64 + 16_666_667;
        start_ns += pass_ns;
        total_s += stats.duration_s;
        if pace == Pace::RealTime {
            start_ns = start_ns.max(clock.now_ns());
        }
    }
    stats.duration_s = total_s.max(stats.duration_s);
    glove.disconnect();
    glove.close();
    for c in cameras.iter() {
        c.close();
    }
    head_poses.close();
    if let Some(t) = truth {
        t.close();
    }
    result.map(|_| stats)
}

#[allow(clippy::too_many_arguments)]
fn replay_inner(
    recording: &Recording,
    pace: Pace,
    start_ns: u64,
    faults: &ReplayFaults,
    glove: &mut GloveIngest,
    cameras: &mut [CameraIngest],
    camera_topics: &[String],
    head_poses: &mut Producer<ReceivedHeadPose>,
    mut truth: Option<&mut Producer<TruthPose>>,
    stop: &AtomicBool,
    clock: &dyn Clock,
    stats: &mut ReplayStats,
) -> Result<(), RecordingError> {
    let mut first_log: Option<u64> = None;
    let mut info_report: Option<Vec<u8>> = None;
    let mut unplugged = false;
    for message in recording.messages()? {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let message = message.map_err(|source| RecordingError::Mcap { path: recording.path().to_string(), source })?;
        let log = message.log_time;
        let t0 = *first_log.get_or_insert(log);
        let since_start_ns = log.saturating_sub(t0);
        let t = since_start_ns as f64 * 1e-9;
        stats.duration_s = t;
        stats.shift_ns = start_ns as i64 - t0 as i64;
        let receive_ns = match pace {
            Pace::RealTime => {
                clock.sleep_until_ns(start_ns + since_start_ns);
                clock.now_ns()
            }
            Pace::Fast => start_ns + since_start_ns,
        };
        let topic = message.channel.topic.as_str();
        if topic == topics::GROUND_TRUTH {
            if let Some(ring) = truth.as_deref_mut() {
                let gt: GroundTruthMessage = serde_json::from_slice(&message.data).map_err(RecordingError::Json)?;
                let item = TruthPose {
                    capture_ns: (gt.exposure_mid_ns as i64 + stats.shift_ns).max(0) as u64,
                    rig_from_wrist: gt.rig_from_wrist.into(),
                    angles: gt.joint_angles_rad,
                };
                // Lossless: the fusion thread takes one per frame; wait for it rather than drop.
                push_lossless(ring, Pace::Fast, stop, item);
            }
        } else if topic == topics::HEAD_POSE {
            match HeadPoseMessage::decode(&message.data) {
                Ok(mut pose) => {
                    pose.time_ns = (pose.time_ns as i64 + stats.shift_ns).max(0) as u64;
                    let item = ReceivedHeadPose { receive_ns, pose };
                    stats.head_poses += 1;
                    if !push_lossless(head_poses, pace, stop, item) {
                        stats.dropped_head_poses += 1;
                    }
                }
                Err(e) => {
                    if stats.malformed_head_poses == 0 {
                        tracing::warn!("replayed head pose skipped: {e}");
                    }
                    stats.malformed_head_poses += 1;
                }
            }
        } else if topic == topics::GLOVE_INFO {
            info_report = Some(message.data.to_vec());
            if let Err(e) = glove.connect(&message.data) {
                tracing::warn!("replayed glove refused: {e}");
            }
        } else if topic == topics::GLOVE_HID {
            let out = within(&faults.glove_unplugged_s, t);
            if out != unplugged {
                unplugged = out;
                if out {
                    glove.disconnect();
                } else if let Some(info) = &info_report
                    && let Err(e) = glove.connect(info)
                {
                    tracing::warn!("replayed glove refused on reconnect: {e}");
                }
            }
            if out {
                stats.withheld_reports += 1;
                continue;
            }
            stats.glove_reports += 1;
            glove.push_report(&message.data, receive_ns);
        } else if let Some(i) = camera_topics.iter().position(|c| c == topic) {
            if faults.cameras_missing.contains(&i) || within(&faults.cameras_dark_s, t) {
                stats.withheld_frames += 1;
                continue;
            }
            if let Some(camera) = cameras.get_mut(i) {
                stats.camera_frames += 1;
                camera.push_message(&message.data, receive_ns, stats.shift_ns);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_are_checked_against_the_rig() {
        assert_eq!(ReplayFaults::default().validate(2), Ok(()));
        let ok = ReplayFaults {
            glove_unplugged_s: vec![(1.0, 2.0)],
            cameras_missing: vec![1],
            cameras_dark_s: vec![(0.5, 0.6)],
        };
        assert_eq!(ok.validate(2), Ok(()));
        let camera = ReplayFaults { cameras_missing: vec![5], ..Default::default() };
        assert_eq!(camera.validate(2), Err(ReplayFaultError::Camera { index: 5, cameras: 2 }));
        let backwards = ReplayFaults { glove_unplugged_s: vec![(2.0, 1.0)], ..Default::default() };
        let e = backwards.validate(2).unwrap_err();
        assert!(e.to_string().contains("glove_unplugged_s") && e.to_string().contains("[2, 1]"), "{e}");
        let infinite = ReplayFaults { cameras_dark_s: vec![(0.0, f64::INFINITY)], ..Default::default() };
        assert!(matches!(infinite.validate(2), Err(ReplayFaultError::Interval { what: "cameras_dark_s", .. })));
    }
}
