//! Replays a recording as if its devices were plugged in: glove reports and camera frames go,
//! as the bytes that were recorded, through the same ingest code as live drivers, paced at the
//! recorded rate (stamped with the host clock as they enter, like live data) or as fast as the
//! fusion thread takes them (stamped with the recorded spacing, nothing dropped).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use super::camera_ingest::CameraIngest;
use super::glove_ingest::GloveIngest;
use avi_ht_core::camera::CameraRig;
use avi_ht_core::clock::{Clock, shifted_ns};
use avi_ht_core::features::ReceivedHeadPose;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide};
use avi_ht_core::json::JsonFile;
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
    /// With two gloves: the hand whose glove `glove_unplugged_s` unplugs (None: every glove).
    pub glove_unplugged_hand: Option<HandSide>,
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
    /// Messages whose log time jumped more than `MAX_MESSAGE_GAP_NS` forward or back from the
    /// one before (a clock step, a corrupt time, a paused recorder): replayed at once, and the
    /// timeline goes on from them instead of waiting out the gap.
    pub time_jumps: u64,
}

/// The tracked glove a one-glove recording's device information belongs to: the only one, or
/// the one of the side it says (remembered for the reports that follow). None: no glove of
/// that side is tracked (or the report does not decode; the glove's connect would refuse it).
fn one_glove_lane_of(info: &[u8], sides: &[HandSide], lane: &mut Option<usize>) -> Option<usize> {
    if sides.len() > 1 {
        let side = avi_ht_drivers::glove::DeviceInfo::decode(info).ok().map(|i| i.side);
        *lane = sides.iter().position(|s| {
            Some(match s {
                HandSide::Left => avi_ht_drivers::glove::protocol::GloveSide::Left,
                HandSide::Right => avi_ht_drivers::glove::protocol::GloveSide::Right,
            }) == side
        });
    }
    *lane
}

/// The longest gap between consecutive messages that a real-time replay waits out. A recording
/// has a glove report every 5 ms; a gap of a second is a fault, not data.
pub const MAX_MESSAGE_GAP_NS: u64 = 1_000_000_000;

/// The longest a real-time replay sleeps before it looks at the stop flag again.
const STOP_POLL_NS: u64 = 50_000_000;

/// Maps recorded log times onto the replay's timeline: consecutive messages keep their spacing;
/// a jump beyond `MAX_MESSAGE_GAP_NS` either way (or a small step back: a message written late)
/// adds nothing, so one bad time can neither stall the replay nor overflow it.
#[derive(Debug, Clone, Copy, Default)]
struct Timeline {
    /// The last log time the timeline followed, and how far the timeline had come there (ns).
    last_log_ns: Option<u64>,
    since_start_ns: u64,
}

impl Timeline {
    /// Where a message logged at `log_ns` falls, ns from the replay's start, and whether its
    /// time jumped.
    fn place(&mut self, log_ns: u64) -> (u64, bool) {
        let Some(last) = self.last_log_ns else {
            self.last_log_ns = Some(log_ns);
            return (0, false);
        };
        let step = log_ns as i128 - last as i128;
        let jumped = step.unsigned_abs() > MAX_MESSAGE_GAP_NS as u128;
        if jumped {
            // Follow the new times from here, without the gap.
            self.last_log_ns = Some(log_ns);
        } else if step > 0 {
            self.since_start_ns += step as u64;
            self.last_log_ns = Some(log_ns);
        }
        (self.since_start_ns, jumped)
    }
}

/// Sleeps until `t_ns` on `clock`, looking at `stop` at least every `STOP_POLL_NS`, so a stop
/// request (SIGTERM) is answered within that even in a long wait.
fn sleep_until_or_stop(clock: &dyn Clock, t_ns: u64, stop: &AtomicBool) {
    loop {
        let now = clock.now_ns();
        if now >= t_ns || stop.load(Ordering::Relaxed) {
            return;
        }
        clock.sleep_until_ns(t_ns.min(now.saturating_add(STOP_POLL_NS)));
    }
}

/// The calibration the recording carries (`/calibration`), if any, validated like the same
/// files given through the config: a recording is outside input.
pub fn recorded_calibration(recording: &Recording) -> Result<Option<CalibrationMessage>, RecordingError> {
    for message in recording.messages()? {
        let message = message?;
        if message.channel.topic == topics::CALIBRATION {
            let calibration: CalibrationMessage =
                serde_json::from_slice(&message.data).map_err(RecordingError::Json)?;
            validate_calibration(recording.path(), &calibration)?;
            return Ok(Some(calibration));
        }
    }
    Ok(None)
}

fn validate_calibration(path: &str, c: &CalibrationMessage) -> Result<(), RecordingError> {
    fn check<E: std::fmt::Display>(path: &str, what: &'static str, r: Result<(), E>) -> Result<(), RecordingError> {
        r.map_err(|e| RecordingError::InvalidCalibration { path: path.into(), what, problem: e.to_string() })
    }
    check(path, CameraRig::WHAT, c.camera_rig.validate())?;
    check(path, GloveCalibration::WHAT, c.glove.validate())?;
    check(path, HandModel::WHAT, c.hand_model.validate())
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
/// camera `i` of the rig. Returns when done; closes every ring. The stats count what was
/// replayed even when the recording ended in an error (cut off, a corrupt chunk): everything
/// before it was delivered, and the caller's report should say so.
#[allow(clippy::too_many_arguments)]
pub fn replay(
    recording: &Recording,
    pace: Pace,
    loops: u32,
    faults: &ReplayFaults,
    gloves: &mut [GloveIngest],
    cameras: &mut [CameraIngest],
    camera_topics: &[String],
    head_poses: &mut Producer<ReceivedHeadPose>,
    mut truth: Option<&mut Producer<TruthPose>>,
    stop: &AtomicBool,
    clock: &dyn Clock,
) -> (ReplayStats, Result<(), RecordingError>) {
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
            gloves,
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
    // The recording's end is not an unplug: each glove's ring is closed before it is marked
    // disconnected, so the fusion thread, seeing it disconnected, also sees it ended and still
    // gives the frames queued behind its last samples their IMU windows (`fusion`'s `glove_for_frame`).
    for glove in gloves.iter_mut() {
        glove.close();
        glove.disconnect();
    }
    for c in cameras.iter() {
        c.close();
    }
    head_poses.close();
    if let Some(t) = truth {
        t.close();
    }
    (stats, result)
}

#[allow(clippy::too_many_arguments)]
fn replay_inner(
    recording: &Recording,
    pace: Pace,
    start_ns: u64,
    faults: &ReplayFaults,
    gloves: &mut [GloveIngest],
    cameras: &mut [CameraIngest],
    camera_topics: &[String],
    head_poses: &mut Producer<ReceivedHeadPose>,
    mut truth: Option<&mut Producer<TruthPose>>,
    stop: &AtomicBool,
    clock: &dyn Clock,
    stats: &mut ReplayStats,
) -> Result<(), RecordingError> {
    let mut timeline = Timeline::default();
    // Per tracked glove: the device information it connected with, whether a fault has it
    // unplugged, and its channels in a two-glove recording.
    let mut info_report: Vec<Option<Vec<u8>>> = vec![None; gloves.len()];
    let mut unplugged = vec![false; gloves.len()];
    let sides: Vec<HandSide> = gloves.iter().map(GloveIngest::side).collect();
    let hid_topics: Vec<String> = sides.iter().map(|s| topics::glove_hid_of(s.name())).collect();
    let info_topics: Vec<String> = sides.iter().map(|s| topics::glove_info_of(s.name())).collect();
    // A one-glove recording's channels go to the glove of its device information's side (with
    // one glove tracked, to that one: it refuses the wrong side when it connects).
    let mut one_glove_lane: Option<usize> = (gloves.len() == 1).then_some(0);
    for message in recording.messages()? {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let message = message?;
        let log = message.log_time;
        let (since_start_ns, jumped) = timeline.place(log);
        if jumped {
            if stats.time_jumps == 0 {
                tracing::warn!(
                    "{}: message on {} logged at {log} ns jumps more than {} s from the one before; \
                     replaying on without the gap",
                    recording.path(),
                    message.channel.topic,
                    MAX_MESSAGE_GAP_NS / 1_000_000_000
                );
            }
            stats.time_jumps += 1;
        }
        let t = since_start_ns as f64 * 1e-9;
        stats.duration_s = t;
        let due_ns = start_ns.saturating_add(since_start_ns);
        // Recorded times inside messages map onto the replay clock by the shift at the last
        // message whose time was not a jump (its own time may be the corrupt part).
        if !jumped {
            stats.shift_ns = (due_ns as i128 - log as i128).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
        }
        let receive_ns = match pace {
            Pace::RealTime => {
                sleep_until_or_stop(clock, due_ns, stop);
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                clock.now_ns()
            }
            Pace::Fast => due_ns,
        };
        let topic = message.channel.topic.as_str();
        if topic == topics::GROUND_TRUTH {
            if let Some(ring) = truth.as_deref_mut() {
                let gt: GroundTruthMessage = serde_json::from_slice(&message.data).map_err(RecordingError::Json)?;
                let item = TruthPose {
                    capture_ns: shifted_ns(gt.exposure_mid_ns, stats.shift_ns),
                    // The first hand's truth: truth crops are for one-hand evaluation runs.
                    rig_from_wrist: gt.hand.rig_from_wrist.into(),
                    angles: gt.hand.joint_angles_rad,
                };
                // Lossless: the fusion thread takes one per frame; wait for it rather than drop.
                push_lossless(ring, Pace::Fast, stop, item);
            }
        } else if topic == topics::HEAD_POSE {
            match HeadPoseMessage::decode(&message.data) {
                Ok(mut pose) => {
                    pose.time_ns = shifted_ns(pose.time_ns, stats.shift_ns);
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
        } else if let Some(lane) = info_topics.iter().position(|t| t == topic).or_else(|| {
            (topic == topics::GLOVE_INFO)
                .then(|| one_glove_lane_of(&message.data, &sides, &mut one_glove_lane))
                .flatten()
        }) {
            info_report[lane] = Some(message.data.to_vec());
            if let Err(e) = gloves[lane].connect(&message.data) {
                tracing::warn!("replayed glove refused: {e}");
            }
        } else if let Some(lane) = hid_topics.iter().position(|t| t == topic).or(if topic == topics::GLOVE_HID {
            one_glove_lane
        } else {
            None
        }) {
            let applies = faults.glove_unplugged_hand.is_none_or(|side| side == sides[lane]);
            let out = applies && within(&faults.glove_unplugged_s, t);
            if out != unplugged[lane] {
                unplugged[lane] = out;
                if out {
                    gloves[lane].disconnect();
                } else if let Some(info) = &info_report[lane]
                    && let Err(e) = gloves[lane].connect(info)
                {
                    tracing::warn!("replayed glove refused on reconnect: {e}");
                }
            }
            if out {
                stats.withheld_reports += 1;
                continue;
            }
            stats.glove_reports += 1;
            gloves[lane].push_report(&message.data, receive_ns);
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
    use avi_ht_core::clock::ManualClock;

    #[test]
    fn the_timeline_keeps_spacing_and_skips_jumps() {
        let mut t = Timeline::default();
        assert_eq!(t.place(1_000), (0, false));
        assert_eq!(t.place(6_000), (5_000, false));
        // Written late: delivered now, the timeline does not go back.
        assert_eq!(t.place(4_000), (5_000, false));
        assert_eq!(t.place(11_000), (10_000, false));
        // One corrupt time far ahead, then the recording goes on: no wait either way.
        assert_eq!(t.place(u64::MAX), (10_000, true));
        assert_eq!(t.place(16_000), (10_000, true));
        assert_eq!(t.place(21_000), (15_000, false));
        // A paused recorder (an hour): the gap is not waited out.
        let hour = 3_600_000_000_000;
        assert_eq!(t.place(21_000 + hour), (15_000, true));
        assert_eq!(t.place(26_000 + hour), (20_000, false));
        assert_eq!(t.place(0), (20_000, true));
    }

    #[test]
    fn a_long_sleep_ends_on_stop() {
        let clock = ManualClock::new(0);
        let stop = AtomicBool::new(false);
        sleep_until_or_stop(&clock, 10 * STOP_POLL_NS + 7, &stop);
        assert_eq!(clock.now_ns(), 10 * STOP_POLL_NS + 7);
        stop.store(true, Ordering::Relaxed);
        sleep_until_or_stop(&clock, u64::MAX, &stop);
        assert_eq!(clock.now_ns(), 10 * STOP_POLL_NS + 7, "a stopped replay does not wait");
        // The host clock: a wait of an hour returns soon after stop is set from another thread.
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let setter = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(100));
                stop.store(true, Ordering::Relaxed);
            })
        };
        let host = avi_ht_core::clock::HostClock;
        let start = std::time::Instant::now();
        sleep_until_or_stop(&host, host.now_ns() + 3_600_000_000_000, &stop);
        setter.join().unwrap();
        assert!(start.elapsed() < Duration::from_secs(10), "waited {:?}", start.elapsed());
    }

    #[test]
    fn faults_are_checked_against_the_rig() {
        assert_eq!(ReplayFaults::default().validate(2), Ok(()));
        let ok = ReplayFaults {
            glove_unplugged_s: vec![(1.0, 2.0)],
            cameras_missing: vec![1],
            cameras_dark_s: vec![(0.5, 0.6)],
            glove_unplugged_hand: None,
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
