//! The fusion thread: drains the rings (never blocking on a driver), pairs the two cameras'
//! frames by exposure time, drops stale frames, tracks, publishes.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use avi_ht_client::{HandPose, status};

use super::glove_poses::GlovePoses;
use super::publish::PosePublisher;
use super::same_hand::{self, SameHand};
use super::timings::StageHistograms;
use crate::frame::CameraFrame;
use crate::sources::glove_ingest::GloveStatus;
use crate::tracker::{FrameDetections, FrameInput, TrackError, Tracker, VIEWS};
use avi_ht_core::clock::{Clock, HostClock, monotonic_ns};
use avi_ht_core::features::{HeadPoseTrack, ImuFeatureBuilder, ImuSample, ReceivedHeadPose};
use avi_ht_core::ring::Consumer;

/// The hand detector's output for a stereo frame: [view][channel][row][column].
const DETECTOR_OUTPUT_LEN: usize =
    VIEWS * avi_ht_core::detection::DETECTOR_CHANNELS * avi_ht_core::detection::DETECTOR_CELLS;

/// Glove samples taken while a frame is tracked, at most (320 ms at 200 Hz; more stay in the
/// ring): they reach the feature builder once the tracker is done with it.
const PENDING_SAMPLES: usize = 64;

/// How long a frame waits for its stereo partner after arriving (live pacing).
const PARTNER_WAIT_NS: u64 = 4_000_000;
/// How long a frame waits after arriving for glove samples up to its exposure (live pacing):
/// the glove's reports can land behind a camera frame when the host stalls its thread, and a
/// frame tracked before they land loses its IMU window (vision only, `GLOVE_MISSING`).
const IMU_WAIT_NS: u64 = 10_000_000;
/// The IMU window ends at the sample nearest the frame's time: one within half a period of
/// it (200 Hz) is as good as any later one.
const IMU_HALF_PERIOD_NS: i64 = 2_500_000;

#[derive(Debug, Clone, Copy)]
pub struct FusionSettings {
    /// Process every frame in order (as-fast-as-possible replay); else keep only the newest.
    pub lossless: bool,
    pub pair_tolerance_ns: u64,
    /// A camera whose newest frame is this much older than the data stream's time is missing.
    pub camera_timeout_ns: u64,
    /// The glove is missing when its newest sample is this much older than the stream's time.
    pub glove_timeout_ns: u64,
    /// Pose period in IMU-only mode (no camera), ns.
    pub imu_only_period_ns: u64,
    /// Publish a pose for every glove sample between camera frames (`publish.glove_rate_poses`).
    pub glove_rate_poses: bool,
    /// Two hands' trackers at once on two threads (`inference.hands_in_parallel`).
    pub hands_in_parallel: bool,
    /// Live, with glove-rate poses: keep publishing them while a frame is tracked, the
    /// trackers on threads of their own (`publish.glove_poses_while_tracking`).
    pub glove_poses_while_tracking: bool,
}

/// What the fusion thread counted.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FusionStats {
    pub frames: u64,
    pub published: u64,
    pub paired_frames: u64,
    pub single_view_frames: u64,
    pub imu_only_poses: u64,
    /// Frames skipped because a newer one was waiting (real-time pacing only).
    pub stale_frames_dropped: u64,
    pub untracked_frames: u64,
    pub publish_errors: u64,
    pub imu_samples: u64,
    /// Frames that waited for late glove samples (live pacing), and of those the ones tracked
    /// without them after IMU_WAIT_NS.
    pub imu_waits: u64,
    pub imu_wait_timeouts: u64,
    pub acquisitions: u64,
    pub inferences: u64,
    /// Frames the hand detector's output was read on, and tracks it found on something else
    /// (dropped).
    pub detections: u64,
    pub wrong_tracks: u64,
    /// Frames cropped around the last pose moved onto the frame's detection.
    pub recentred: u64,
    /// Of `detections`, the frames whose detector output came from the other hand's run on the
    /// same frame (two hands: one detector run per frame).
    pub shared_detections: u64,
    /// Two hands: this hand's track dropped because it lay on the other hand's (`same_hand`).
    pub same_hand_drops: u64,
    /// Camera frames published with no hand (the detector found none): no crop or pose model ran.
    pub no_hand_frames: u64,
    pub non_finite_outputs: u64,
    /// Model outputs outside the contract's ranges (`docs/model-contract.md`), not used.
    pub out_of_range_outputs: u64,
    /// Poses published from the glove between camera frames (`publish.glove_rate_poses`).
    pub glove_poses: u64,
    /// Of `glove_poses`, those published while a camera frame was being tracked
    /// (`publish.glove_poses_while_tracking`).
    pub glove_poses_while_tracking: u64,
}

/// Runs on the fusion thread just before a frame is tracked, with the frame's capture time
/// (host ns) and the first hand's tracker. Production sets none; evaluation crops from the
/// recorded truth with one (`avi_ht_tools::eval::truth_crops`).
pub type BeforeTrack = Box<dyn FnMut(u64, &mut Tracker) + Send>;

/// One tracked hand: its glove's samples and features, its tracker, its publisher, its counts.
/// With two hands the loop has two lanes fed by the same camera frames; nothing one lane waits
/// for or loses stops the other (`docs/daemon.md`, "Two hands").
pub struct HandLane {
    imu: Consumer<ImuSample>,
    builder: ImuFeatureBuilder,
    tracker: Tracker,
    publisher: PosePublisher,
    glove: Arc<GloveStatus>,
    /// This hand's counts; the frame counts (`frames`, `paired_frames`, stale drops) are the
    /// loop's, the same in every lane.
    stats: FusionStats,
    /// Newest sample time seen on this glove (host ns).
    last_imu_ns: Option<u64>,
    last_imu_only_ns: u64,
    dropped_since_publish: u32,
    /// The capture time of the frame now waiting for this glove's samples, if one is.
    waiting_for_imu: Option<u64>,
    pose: HandPose,
    last_error: Option<TrackError>,
    /// Glove-rate poses, when the settings ask for them.
    glove_poses: Option<GlovePoses>,
    /// Camera frames in a row this hand's poses said `HAND_PRESENT` (`same_hand`: the younger
    /// of two tracks on one hand goes).
    track_age: u32,
    /// Samples taken from the ring while the tracker held the feature builder (sized at start).
    pending: Vec<ImuSample>,
}

/// What one hand's tracker needs of its lane for a frame: it may run on another thread.
struct TrackJob<'a> {
    tracker: &'a mut Tracker,
    builder: &'a ImuFeatureBuilder,
    pose: &'a mut HandPose,
    glove_connected: bool,
}

impl TrackJob<'_> {
    fn run(self, input: &FrameInput) -> LaneTracked {
        track_hand(self.tracker, self.builder, self.glove_connected, self.pose, input)
    }
}

/// The rest of a lane while its tracker works on a frame: its glove's samples, its glove
/// poses and its publisher, served on the fusion thread.
struct GloveSide<'a> {
    imu: &'a mut Consumer<ImuSample>,
    pending: &'a mut Vec<ImuSample>,
    last_imu_ns: &'a mut Option<u64>,
    glove_poses: &'a mut GlovePoses,
    publisher: &'a mut PosePublisher,
    stats: &'a mut FusionStats,
}

impl GloveSide<'_> {
    /// Takes the samples that have come (up to PENDING_SAMPLES in all) and publishes each one's
    /// glove pose. Returns whether any sample was taken.
    fn serve(&mut self, record: Option<&crate::record::RecordTap>) -> bool {
        let mut any = false;
        while self.pending.len() < PENDING_SAMPLES
            && let Some(&sample) = self.imu.front()
        {
            self.imu.pop();
            *self.last_imu_ns = Some(self.last_imu_ns.map_or(sample.host_time_ns, |t| t.max(sample.host_time_ns)));
            self.stats.imu_samples += 1;
            self.pending.push(sample);
            any = true;
            if let Some(pose) = self.glove_poses.step_sample(&sample) {
                publish_glove_pose(self.publisher, pose, self.stats, record);
                self.stats.glove_poses_while_tracking += 1;
            }
            self.stats.glove_poses = self.glove_poses.published;
        }
        any
    }
}

/// Publishes one glove pose and counts it (a failure is counted by the publisher and logged).
fn publish_glove_pose(
    publisher: &mut PosePublisher,
    pose: &mut HandPose,
    stats: &mut FusionStats,
    record: Option<&crate::record::RecordTap>,
) {
    let sent = publisher.publish(pose);
    stats.publish_errors = publisher.publish_errors();
    match sent {
        Ok(()) => {
            stats.published += 1;
            if let Some(tap) = record {
                tap.pose(pose);
            }
        }
        Err(e) => tracing::warn!("publishing a glove pose failed: {e}"),
    }
}

impl HandLane {
    pub fn new(
        imu: Consumer<ImuSample>,
        builder: ImuFeatureBuilder,
        tracker: Tracker,
        publisher: PosePublisher,
        glove: Arc<GloveStatus>,
        glove_rate_poses: bool,
    ) -> Self {
        HandLane {
            glove_poses: glove_rate_poses.then(|| GlovePoses::new(&tracker)),
            imu,
            builder,
            tracker,
            publisher,
            glove,
            stats: FusionStats::default(),
            last_imu_ns: None,
            last_imu_only_ns: 0,
            dropped_since_publish: 0,
            waiting_for_imu: None,
            pose: HandPose::empty(),
            last_error: None,
            track_age: 0,
            pending: Vec::with_capacity(PENDING_SAMPLES),
        }
    }

    /// The parts of the lane its tracker needs, and the rest (None: no glove poses).
    fn split(&mut self, now_ns: u64, glove_timeout_ns: u64) -> (TrackJob<'_>, Option<GloveSide<'_>>) {
        let glove_connected = self.glove_for_frame(now_ns, glove_timeout_ns);
        let job =
            TrackJob { tracker: &mut self.tracker, builder: &self.builder, pose: &mut self.pose, glove_connected };
        let side = self.glove_poses.as_mut().map(|glove_poses| GloveSide {
            imu: &mut self.imu,
            pending: &mut self.pending,
            last_imu_ns: &mut self.last_imu_ns,
            glove_poses,
            publisher: &mut self.publisher,
            stats: &mut self.stats,
        });
        (job, side)
    }

    /// The samples taken while the tracker ran go to the feature builder, in order.
    fn push_pending(&mut self) {
        for sample in &self.pending {
            self.builder.push(sample);
        }
        self.pending.clear();
    }

    pub fn stats(&self) -> &FusionStats {
        &self.stats
    }

    /// Tracks the frame into this hand's pose.
    fn track(&mut self, input: &FrameInput, now_ns: u64, glove_timeout_ns: u64) -> LaneTracked {
        let glove = self.glove_for_frame(now_ns, glove_timeout_ns);
        track_hand(&mut self.tracker, &self.builder, glove, &mut self.pose, input)
    }

    /// This hand's track was found on the other hand (`same_hand`): the pose says no hand and
    /// the next frame re-acquires.
    fn drop_track(&mut self) {
        self.tracker.reset();
        self.pose.status &= !status::HAND_PRESENT;
        self.pose.status |= status::REACQUIRING;
        self.pose.hand_present = 0.0;
        self.stats.same_hand_drops += 1;
    }

    pub fn publisher(&self) -> &PosePublisher {
        &self.publisher
    }

    pub fn publisher_mut(&mut self) -> &mut PosePublisher {
        &mut self.publisher
    }

    pub fn side(&self) -> avi_ht_core::hand::HandSide {
        self.tracker.calibration().side
    }

    /// Its glove is connected and its newest sample is at most `timeout_ns` older than `now_ns`.
    fn glove_present(&self, now_ns: u64, timeout_ns: u64) -> bool {
        self.glove.connected.load(Ordering::Acquire) && self.sample_within(now_ns, timeout_ns)
    }

    /// Whether a camera frame gets this glove's IMU window: as `glove_present`, or its stream
    /// ended (a replay's end, not an unplug) with samples as recent. Read in this order: a
    /// replay closes the ring before it marks the glove disconnected, so a glove seen
    /// disconnected at the end is also seen ended, and the frames still queued behind its last
    /// samples keep their windows whatever the threads' interleaving. (An ended glove makes no
    /// IMU-only poses: those follow `glove_present`.)
    fn glove_for_frame(&self, now_ns: u64, timeout_ns: u64) -> bool {
        let connected = self.glove.connected.load(Ordering::Acquire) || self.imu.closed();
        connected && self.sample_within(now_ns, timeout_ns)
    }

    /// Its newest sample is at most `timeout_ns` older than `now_ns`.
    fn sample_within(&self, now_ns: u64, timeout_ns: u64) -> bool {
        self.last_imu_ns.is_some_and(|t| now_ns.saturating_sub(t) <= timeout_ns)
    }

    fn drain_imu(&mut self) -> bool {
        let mut any = false;
        while let Some(sample) = self.imu.front() {
            self.builder.push(sample);
            self.last_imu_ns = Some(self.last_imu_ns.map_or(sample.host_time_ns, |t| t.max(sample.host_time_ns)));
            self.imu.pop();
            self.stats.imu_samples += 1;
            any = true;
        }
        any
    }

    /// Publishes a tracked pose, or counts the `camera_frames` it was made from as dropped.
    /// Returns whether a pose was published.
    fn note_result(
        &mut self,
        result: Result<(), TrackError>,
        camera_frames: u32,
        timings: &mut StageHistograms,
        record: Option<&crate::record::RecordTap>,
    ) -> bool {
        let mut published = false;
        match result {
            Ok(()) => {
                self.last_error = None;
                self.pose.dropped_frames = self.dropped_since_publish;
                let _s = tracing::trace_span!("publish").entered();
                let start = monotonic_ns();
                let sent = self.publisher.publish(&mut self.pose);
                timings.publish.saturating_record(monotonic_ns() - start);
                // The publisher counts its failures (sends and wake-ups); the stats show its count.
                self.stats.publish_errors = self.publisher.publish_errors();
                match sent {
                    Ok(()) => {
                        self.stats.published += 1;
                        self.dropped_since_publish = 0;
                        published = true;
                        if let Some(tap) = record {
                            tap.pose(&self.pose);
                        }
                    }
                    Err(e) => tracing::warn!("publishing failed: {e}"),
                }
            }
            Err(e) => {
                self.stats.untracked_frames += 1;
                self.dropped_since_publish += camera_frames;
                // Say it once per change, not per frame.
                if self.last_error.as_ref() != Some(&e) {
                    tracing::warn!(hand = self.side().name(), "frame not tracked: {e}");
                    self.last_error = Some(e);
                }
            }
        }
        let t = &self.tracker;
        let s = &mut self.stats;
        s.acquisitions = t.acquisitions;
        s.inferences = t.inferences;
        s.detections = t.detections;
        s.shared_detections = t.shared_detections;
        s.wrong_tracks = t.wrong_tracks;
        s.recentred = t.recentred;
        s.no_hand_frames = t.no_hand_frames;
        s.non_finite_outputs = t.non_finite_outputs;
        s.out_of_range_outputs = t.out_of_range_outputs;
        published
    }
}

/// One hand per lane, at most two.
const MAX_LANES: usize = 2;

/// One hand's tracking of one frame: its result and when it started and ended (host ns).
struct LaneTracked {
    result: Result<(), TrackError>,
    start_ns: u64,
    end_ns: u64,
}

/// One hand's tracker on the frame, from the parts of its lane that can go to another thread
/// (its publisher cannot: iceoryx2's ports are single-threaded).
fn track_hand(
    tracker: &mut Tracker,
    builder: &ImuFeatureBuilder,
    glove_connected: bool,
    pose: &mut HandPose,
    input: &FrameInput,
) -> LaneTracked {
    let start_ns = monotonic_ns();
    let result = tracker.track(input, builder, glove_connected, pose);
    LaneTracked { result, start_ns, end_ns: monotonic_ns() }
}

/// Tracks the frame for both hands at once: the second hand on a thread of its own, so the two
/// hands' pose models run on two cores (each session has one intra-op thread) and both poses are
/// out about when one hand's would be (`docs/daemon.md`, "Two hands"). A scoped thread per
/// frame, which allocates (its stack and handle), because the frame's images are borrowed from
/// the camera rings and a long-lived worker could not hold them without unsafe code; starting
/// and joining it costs 60-80 us on the 2-core VM against a hand's ~4-6 ms of inference
/// (BENCHMARKS.md, "Two hands"). A thread that cannot be started leaves the second hand to this
/// thread, after the first.
fn track_in_parallel(
    first: &mut HandLane,
    second: &mut HandLane,
    input: &FrameInput,
    now_ns: u64,
    glove_timeout_ns: u64,
) -> (LaneTracked, LaneTracked) {
    let second_glove = second.glove_for_frame(now_ns, glove_timeout_ns);
    let (a, b) = std::thread::scope(|scope| {
        let (tracker, builder, pose) = (&mut second.tracker, &second.builder, &mut second.pose);
        let worker = std::thread::Builder::new()
            .name("avi-ht-hand".into())
            .spawn_scoped(scope, move || track_hand(tracker, builder, second_glove, pose, input));
        let a = first.track(input, now_ns, glove_timeout_ns);
        (a, worker.ok().map(|w| w.join()))
    });
    let b = match b {
        Some(Ok(b)) => b,
        // The tracker panicked on its thread: as it would have on this one.
        Some(Err(panic)) => std::panic::resume_unwind(panic),
        None => second.track(input, now_ns, glove_timeout_ns),
    };
    (a, b)
}

/// Live with glove-rate poses: the hands' trackers run on scoped threads (both at once with
/// `parallel`, else one after the other on one) while this thread goes on taking the gloves'
/// samples and publishing their poses, so a subscriber's newest pose is at most a glove period
/// old instead of an inference (`docs/daemon.md`, "Glove-rate poses"). The frame's own results
/// are those of tracking it on this thread: the trackers read the feature builder as it was
/// when the frame came, and the samples taken meanwhile reach it afterwards. One or two thread
/// starts per frame (60-80 us each on the 2-core VM, BENCHMARKS.md "Two hands"); a thread that
/// cannot be started leaves its hands to this thread, after the others.
fn track_publishing_glove_poses(
    lanes: &mut [HandLane],
    input: &FrameInput,
    now_ns: u64,
    glove_timeout_ns: u64,
    parallel: bool,
    record: Option<&crate::record::RecordTap>,
) -> [Option<LaneTracked>; MAX_LANES] {
    let mut tracked: [Option<LaneTracked>; MAX_LANES] = [None, None];
    let mut not_started = [false; MAX_LANES];
    std::thread::scope(|scope| {
        let mut groups: [[Option<TrackJob>; MAX_LANES]; MAX_LANES] = [[None, None], [None, None]];
        let mut sides: [Option<GloveSide>; MAX_LANES] = [None, None];
        for (i, lane) in lanes.iter_mut().enumerate().take(MAX_LANES) {
            let (job, side) = lane.split(now_ns, glove_timeout_ns);
            groups[if parallel { i } else { 0 }][i] = Some(job);
            sides[i] = side;
        }
        let fusion_thread = std::thread::current();
        let workers = groups.map(|group| {
            let in_group = group.each_ref().map(Option::is_some);
            if !in_group.iter().any(|g| *g) {
                return None;
            }
            let wake = fusion_thread.clone();
            let worker = std::thread::Builder::new().name("avi-ht-hand".into()).spawn_scoped(scope, move || {
                let done = group.map(|job| job.map(|j| j.run(input)));
                wake.unpark();
                done
            });
            if worker.is_err() {
                for (n, g) in not_started.iter_mut().zip(in_group) {
                    *n |= g;
                }
            }
            worker.ok()
        });
        loop {
            let busy = workers.iter().flatten().any(|w| !w.is_finished());
            let mut took = false;
            for side in sides.iter_mut().flatten() {
                took |= side.serve(record);
            }
            if !busy {
                break;
            }
            if !took {
                // Until a glove sample (the IMU rings wake this thread) or a tracker's end.
                std::thread::park_timeout(Duration::from_millis(1));
            }
        }
        for worker in workers.into_iter().flatten() {
            match worker.join() {
                Ok(done) => {
                    for (slot, result) in tracked.iter_mut().zip(done) {
                        if result.is_some() {
                            *slot = result;
                        }
                    }
                }
                // A tracker panicked on its thread: as it would have on this one.
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    for (i, lane) in lanes.iter_mut().enumerate().take(MAX_LANES) {
        lane.push_pending();
        if not_started[i] {
            tracked[i] = Some(lane.track(input, now_ns, glove_timeout_ns));
        }
    }
    tracked
}

pub struct FusionLoop {
    /// One per tracked hand, in the config's order (left first).
    lanes: Vec<HandLane>,
    cameras: Vec<Consumer<CameraFrame>>,
    settings: FusionSettings,
    /// Per-stage latencies of tracked frames (every hand's).
    timings: StageHistograms,
    /// Decides how long frames wait (for a partner, for glove samples); stage timings measure
    /// with the host clock directly.
    clock: Arc<dyn Clock>,
    before_track: Option<BeforeTrack>,
    /// The head tracker's poses (empty without one) and the newest few of them.
    head_poses: Consumer<ReceivedHeadPose>,
    head: HeadPoseTrack,
    /// Newest data time seen on each camera (host ns).
    last_frame_ns: [Option<u64>; VIEWS],
    first_data_ns: Option<u64>,
    /// Capture time of the last frame or IMU-only pose tracked: nothing older is tracked after
    /// it, so the poses' capture times only increase.
    last_tracked_ns: Option<u64>,
    /// `--record`: every published pose is also recorded (never waits: `crate::record`).
    record: Option<crate::record::RecordTap>,
    /// With two hands: the detector's output on the frame being tracked, copied from the first
    /// hand whose tracker ran it, for the other to decode (one detector run per frame). Sized
    /// at start: the copy allocates nothing.
    shared_grid: Vec<f32>,
    shared_views: [bool; VIEWS],
    /// `publish.camera_preview_hz`: the tracked frames for a live view.
    preview: Option<super::preview::CameraPreview>,
}

impl FusionLoop {
    /// A loop tracking one hand.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        imu: Consumer<ImuSample>,
        cameras: Vec<Consumer<CameraFrame>>,
        head_poses: Consumer<ReceivedHeadPose>,
        builder: ImuFeatureBuilder,
        tracker: Tracker,
        publisher: PosePublisher,
        glove: Arc<GloveStatus>,
        settings: FusionSettings,
    ) -> Self {
        let lane = HandLane::new(imu, builder, tracker, publisher, glove, settings.glove_rate_poses);
        FusionLoop::with_lanes(vec![lane], cameras, head_poses, settings)
    }

    /// A loop tracking one hand per lane from the same cameras: one or two lanes (left first);
    /// lanes after the second are not tracked (there are two hands).
    pub fn with_lanes(
        mut lanes: Vec<HandLane>,
        cameras: Vec<Consumer<CameraFrame>>,
        head_poses: Consumer<ReceivedHeadPose>,
        settings: FusionSettings,
    ) -> Self {
        debug_assert!(lanes.len() <= MAX_LANES, "{} lanes", lanes.len());
        lanes.truncate(MAX_LANES);
        FusionLoop {
            lanes,
            cameras,
            settings,
            timings: StageHistograms::default(),
            clock: Arc::new(HostClock),
            before_track: None,
            record: None,
            head_poses,
            head: HeadPoseTrack::default(),
            last_frame_ns: [None; VIEWS],
            first_data_ns: None,
            last_tracked_ns: None,
            shared_grid: Vec::with_capacity(DETECTOR_OUTPUT_LEN),
            shared_views: [false; VIEWS],
            preview: None,
        }
    }

    /// Waits are decided on `clock` instead of the host's (tests, simulated time).
    pub fn with_clock(mut self, clock: Arc<dyn Clock>) -> Self {
        self.clock = clock;
        self
    }

    /// `hook` runs before each frame is tracked (see `BeforeTrack`).
    pub fn set_before_track(&mut self, hook: BeforeTrack) {
        self.before_track = Some(hook);
    }

    /// The first hand's counts (with one hand, the loop's).
    pub fn stats(&self) -> &FusionStats {
        &self.lanes[0].stats
    }

    pub fn lanes(&self) -> &[HandLane] {
        &self.lanes
    }

    pub fn timings(&self) -> &StageHistograms {
        &self.timings
    }

    /// The first hand's publisher.
    pub fn publisher(&self) -> &PosePublisher {
        &self.lanes[0].publisher
    }

    pub fn publisher_mut(&mut self) -> &mut PosePublisher {
        &mut self.lanes[0].publisher
    }

    /// The stream's present: the newest time any sensor reported.
    fn data_now(&self) -> Option<u64> {
        self.last_frame_ns.iter().copied().chain(self.lanes.iter().map(|l| l.last_imu_ns)).flatten().max()
    }

    fn camera_missing(&self, v: usize) -> bool {
        let Some(now) = self.data_now() else { return true };
        if self.cameras.get(v).is_none_or(|c| c.finished()) {
            return true;
        }
        // A camera that never sent anything is missing once the stream has run for a timeout.
        let since = self.last_frame_ns[v].or(self.first_data_ns).unwrap_or(now);
        now.saturating_sub(since) > self.settings.camera_timeout_ns
    }

    fn glove_present(&self, lane: usize) -> bool {
        self.lanes[lane].glove_present(self.data_now().unwrap_or(0), self.settings.glove_timeout_ns)
    }

    /// Everything has ended (replay finished, drivers gone).
    fn finished(&self) -> bool {
        self.lanes.iter().all(|l| l.imu.finished()) && self.cameras.iter().all(|c| c.finished())
    }

    fn drain_imu(&mut self) -> bool {
        let mut any = false;
        for lane in &mut self.lanes {
            any |= lane.drain_imu();
        }
        any
    }

    /// Takes every head pose waiting (so a source never waits for the ring, with or without
    /// camera frames); each frame then looks only at those that had arrived with it.
    fn drain_head_poses(&mut self) {
        while let Some(p) = self.head_poses.front() {
            self.head.push(*p);
            self.head_poses.pop();
        }
    }

    /// A frame no newer than the last tracked one (the late partner of a pair that was already
    /// tracked on one view) is stale; in real-time pacing so is a frame with a newer one behind it.
    fn drop_stale(&mut self) {
        let tracked_up_to = self.last_tracked_ns.map(|t| t + self.settings.pair_tolerance_ns);
        for c in &mut self.cameras {
            while c.front().is_some_and(|f| tracked_up_to.is_some_and(|t| f.exposure_mid_ns <= t))
                || (!self.settings.lossless && c.len() > 1)
            {
                c.pop();
                for lane in &mut self.lanes {
                    lane.stats.stale_frames_dropped += 1;
                    lane.dropped_since_publish += 1;
                }
            }
        }
    }

    /// Which views to track now: Some(mask) when a frame (or pair) is ready.
    fn ready_views(&self) -> Option<[bool; VIEWS]> {
        let fronts: [Option<(u64, u64)>; VIEWS] = std::array::from_fn(|v| {
            self.cameras.get(v).and_then(|c| c.front()).map(|f| (f.exposure_mid_ns, f.receive_ns))
        });
        let tol = self.settings.pair_tolerance_ns;
        match (fronts[0], fronts[1]) {
            (Some((a, _)), Some((b, _))) if a.abs_diff(b) <= tol => Some([true, true]),
            // Not a pair: the older frame's partner is not coming (the other camera moved on).
            (Some((a, _)), Some((b, _))) => Some(if a < b { [true, false] } else { [false, true] }),
            (Some(a), None) => self.partner_gone(1, a).then_some([true, false]),
            (None, Some(b)) => self.partner_gone(0, b).then_some([false, true]),
            (None, None) => None,
        }
    }

    /// Whether camera `other` will not deliver a partner for the waiting frame
    /// (exposure, receive time).
    fn partner_gone(&self, other: usize, (exposure, receive): (u64, u64)) -> bool {
        if other >= self.cameras.len() || self.camera_missing(other) {
            return true;
        }
        // The other camera already delivered a frame after this one: its partner was lost.
        if self.last_frame_ns[other].is_some_and(|last| last > exposure + self.settings.pair_tolerance_ns) {
            return true;
        }
        // This camera's next frame is already here: in a replay (in time order) the partner would
        // have come first. (Live, the wait below decides.)
        let waiting = 1 - other.min(1);
        if self.cameras.get(waiting).is_some_and(|c| c.len() >= 2) {
            return true;
        }
        // Live: wait at most 4 ms after arrival for the partner's transfer.
        !self.settings.lossless && self.clock.now_ns().saturating_sub(receive) > PARTNER_WAIT_NS
    }

    fn note_frame_times(&mut self) {
        for v in 0..self.cameras.len().min(VIEWS) {
            if let Some(f) = self.cameras[v].front() {
                let t = f.exposure_mid_ns;
                self.last_frame_ns[v] = Some(self.last_frame_ns[v].map_or(t, |l| l.max(t)));
            }
        }
    }

    /// One step: returns false when there was nothing to do.
    pub fn step(&mut self) -> bool {
        let mut worked = self.drain_imu();
        self.drain_head_poses();
        // Note arrivals before dropping anything: a dropped frame still shows its camera is alive.
        self.note_frame_times();
        self.drop_stale();
        if self.first_data_ns.is_none() {
            self.first_data_ns = self.data_now();
        }
        if let Some(use_view) = self.ready_views() {
            // Samples pushed before this frame was seen are in the IMU ring now, even those that
            // came after the drain above: take them, so the window is the same however the
            // threads interleave (a replay pushes a frame after its samples; live, it is fresher).
            self.drain_imu();
            if self.imu_late_for(use_view) {
                // The samples the frame waits for go out as glove poses meanwhile.
                return self.publish_glove_poses() || worked;
            }
            // The glove's poses from before this frame arrived go out first (a replay may have
            // queued the frame already).
            self.publish_glove_poses();
            self.track_frame(use_view);
            worked = true;
        } else if self.publish_glove_poses() {
            worked = true;
        } else if self.cameras.iter().enumerate().all(|(v, _)| self.camera_missing(v)) {
            // No camera: IMU-only poses at the camera rate, on each glove's clock; none before
            // the last frame tracked (a glove that lags the cameras would send poses back in time).
            for lane in 0..self.lanes.len() {
                if !self.glove_present(lane) {
                    continue;
                }
                let now = self.lanes[lane].last_imu_ns.unwrap_or(0);
                let after_last = self.last_tracked_ns.is_none_or(|t| now > t);
                if after_last && now >= self.lanes[lane].last_imu_only_ns + self.settings.imu_only_period_ns {
                    self.lanes[lane].last_imu_only_ns = now;
                    self.track_imu_only(lane, now);
                    worked = true;
                }
            }
        }
        worked
    }

    /// (capture, receive) of the views to track: the earliest exposure, the latest arrival.
    fn frame_times(&self, use_view: [bool; VIEWS]) -> (u64, u64) {
        let times = (0..VIEWS)
            .filter(|&v| use_view[v])
            .filter_map(|v| self.cameras.get(v).and_then(|c| c.front()))
            .map(|f| (f.exposure_mid_ns, f.receive_ns));
        let (capture, receive) = times.fold((u64::MAX, 0), |(c, r), (e, a)| (c.min(e), r.max(a)));
        (if capture == u64::MAX { 0 } else { capture }, receive)
    }

    /// Live: whether the frame should wait for glove samples that have not landed yet (a glove
    /// is streaming, its newest sample is before the frame's time, and the frame arrived less
    /// than IMU_WAIT_NS ago). A replay pushes a frame after its samples: never waits. With two
    /// gloves the frame waits for the later one, never longer than IMU_WAIT_NS; a glove that
    /// stopped streaming is not waited for.
    fn imu_late_for(&mut self, use_view: [bool; VIEWS]) -> bool {
        if self.settings.lossless {
            return false;
        }
        let (capture, receive) = self.frame_times(use_view);
        let waiting = self.clock.now_ns().saturating_sub(receive) < IMU_WAIT_NS;
        let mut wait = false;
        for lane in 0..self.lanes.len() {
            if !self.glove_present(lane) {
                continue;
            }
            let l = &mut self.lanes[lane];
            let wanted = capture as i64 + l.tracker.settings().imu_offset_ns - IMU_HALF_PERIOD_NS;
            let late = l.last_imu_ns.is_some_and(|t| (t as i64) < wanted);
            if !late {
                continue;
            }
            if l.waiting_for_imu != Some(capture) {
                l.waiting_for_imu = Some(capture);
                l.stats.imu_waits += 1;
            }
            if !waiting {
                l.stats.imu_wait_timeouts += 1;
            }
            wait |= waiting;
        }
        wait
    }

    fn track_frame(&mut self, use_view: [bool; VIEWS]) {
        let (now, glove_timeout) = (self.data_now().unwrap_or(0), self.settings.glove_timeout_ns);
        let (capture, receive) = self.frame_times(use_view);
        self.drain_head_poses();
        // The poses that had arrived with the frame: the same whatever the threads' interleaving
        // and however far a replay has read ahead, as the dataset export takes them.
        let head = self.head.nearest(capture, receive).map(|p| p.world_from_rig().matrix3);
        let gravity_in_rig = head.as_ref().map(avi_ht_core::features::head::gravity_in_rig);
        {
            let fronts: [Option<&CameraFrame>; VIEWS] =
                std::array::from_fn(|v| if use_view[v] { self.cameras.get(v).and_then(|c| c.front()) } else { None });
            self.last_tracked_ns = Some(capture);
            let input = FrameInput {
                views: fronts,
                capture_ns: capture,
                receive_ns: receive,
                gravity_in_rig,
                world_from_rig: head,
                detections: None,
            };
            if let Some(hook) = self.before_track.as_mut() {
                hook(capture, &mut self.lanes[0].tracker);
            }
            // With two hands the detector runs once, before either hand, when either reads it
            // this frame; both decode its output (`docs/daemon.md`, "Two hands").
            let mut shared = false;
            if self.lanes.len() > 1 && self.lanes.iter().any(|l| l.tracker.detector_due()) {
                let t0 = monotonic_ns();
                // A failed run shares nothing: each hand then runs the detector itself and
                // reports the error as one hand would.
                if let Ok(Some(d)) = self.lanes[0].tracker.detect(&input) {
                    self.shared_grid.clear();
                    self.shared_grid.extend_from_slice(d.grid);
                    self.shared_views = d.views;
                    shared = true;
                }
                self.timings.detector.saturating_record(monotonic_ns() - t0);
            }
            let input = FrameInput {
                detections: shared.then_some(FrameDetections { grid: &self.shared_grid, views: self.shared_views }),
                ..input
            };
            let parallel = self.settings.hands_in_parallel;
            let settings = &self.settings;
            let while_tracking = settings.glove_rate_poses && settings.glove_poses_while_tracking && !settings.lossless;
            let tracked = if while_tracking {
                track_publishing_glove_poses(
                    &mut self.lanes,
                    &input,
                    now,
                    glove_timeout,
                    parallel,
                    self.record.as_ref(),
                )
            } else {
                let mut tracked: [Option<LaneTracked>; MAX_LANES] = [None, None];
                match &mut self.lanes[..] {
                    [first, second] if parallel => {
                        let (a, b) = track_in_parallel(first, second, &input, now, glove_timeout);
                        tracked = [Some(a), Some(b)];
                    }
                    lanes => {
                        for (lane, tracked) in lanes.iter_mut().zip(&mut tracked) {
                            *tracked = Some(lane.track(&input, now, glove_timeout));
                        }
                    }
                }
                tracked
            };
            // Two tracks on one hand: the younger goes before either is published.
            if let [first, second] = &mut self.lanes[..]
                && tracked.iter().all(|t| t.as_ref().is_some_and(|t| t.result.is_ok()))
            {
                match same_hand::judge(&first.pose, first.track_age, &second.pose, second.track_age) {
                    SameHand::Apart => {}
                    SameHand::DropThis => first.drop_track(),
                    SameHand::DropOther => second.drop_track(),
                }
            }
            let mut last_publish_ns = None;
            for (lane, tracked) in self.lanes.iter_mut().zip(tracked) {
                let Some(LaneTracked { result, start_ns: start, end_ns }) = tracked else { break };
                lane.track_age = if result.is_ok() && lane.pose.has(status::HAND_PRESENT) {
                    lane.track_age.saturating_add(1)
                } else {
                    0
                };
                let t = &mut self.timings;
                let stages = lane.tracker.last_stages;
                t.queue.saturating_record(start.saturating_sub(receive));
                t.track.saturating_record(end_ns - start);
                t.imu_window.saturating_record(stages.imu_window_ns);
                if stages.crop_ns > 0 {
                    t.crop.saturating_record(stages.crop_ns);
                }
                if stages.inference_ns > 0 {
                    t.inference.saturating_record(stages.inference_ns);
                }
                // A shared run is timed above (what the hands spent here is decoding it).
                if stages.detector_ns > 0 && !shared {
                    t.detector.saturating_record(stages.detector_ns);
                }
                if result.is_ok()
                    && let Some(g) = lane.glove_poses.as_mut()
                {
                    // Carried forward by the samples that had come when the frame did (live, no
                    // later one exists yet), so it is no older than the glove poses already out.
                    g.on_camera_pose(&lane.builder, receive, &mut lane.pose);
                }
                let frames = use_view.iter().filter(|u| **u).count() as u32;
                let published = lane.note_result(result, frames, &mut self.timings, self.record.as_ref());
                if published {
                    let p = &lane.pose;
                    // From the frame's own times (a glove-rate pose's capture time is its newest sample's).
                    self.timings.receive_to_publish.saturating_record(p.publish_time_ns.saturating_sub(receive));
                    self.timings.capture_to_publish.saturating_record(p.publish_time_ns.saturating_sub(capture));
                    last_publish_ns = Some(p.publish_time_ns);
                }
                lane.stats.frames += 1;
                if use_view.iter().all(|u| *u) {
                    lane.stats.paired_frames += 1;
                } else {
                    lane.stats.single_view_frames += 1;
                }
            }
            if let Some(last) = last_publish_ns {
                self.timings.receive_to_all_published.saturating_record(last.saturating_sub(receive));
            }
        }
        for v in 0..VIEWS {
            if use_view[v] {
                // After the frame's poses are out: nothing added to their latency (a frame queued
                // behind waits for the copy; BENCHMARKS.md, "Live view").
                if let (Some(preview), Some(frame)) = (self.preview.as_mut(), self.cameras[v].front()) {
                    preview.offer(v, frame);
                }
                self.cameras[v].pop();
            }
        }
    }

    /// Preview the tracked frames from now on (`publish.camera_preview_hz`).
    pub fn preview_cameras(&mut self, preview: super::preview::CameraPreview) {
        self.preview = Some(preview);
    }

    /// Previews sent and those that could not be (loan or send failed).
    pub fn preview_counts(&self) -> (u64, u64) {
        self.preview.as_ref().map_or((0, 0), |p| (p.sent, p.errors))
    }

    /// Record every pose published from now on (`avi-htd --record`).
    pub fn record_poses(&mut self, tap: crate::record::RecordTap) {
        self.record = Some(tap);
    }

    /// Publishes a glove pose for each sample that came since the last pose and before the
    /// waiting camera frame's arrival (that frame's own pose comes next), for every hand.
    /// Returns whether any was.
    fn publish_glove_poses(&mut self) -> bool {
        let limit = (0..VIEWS)
            .filter_map(|v| self.cameras.get(v).and_then(|c| c.front()).map(|f| f.receive_ns))
            .min()
            .unwrap_or(u64::MAX);
        let mut any = false;
        for lane in &mut self.lanes {
            let Some(g) = lane.glove_poses.as_mut() else { continue };
            while let Some(pose) = g.next(&lane.builder, limit) {
                publish_glove_pose(&mut lane.publisher, pose, &mut lane.stats, self.record.as_ref());
                lane.stats.glove_poses = g.published;
                any = true;
            }
        }
        any
    }

    fn track_imu_only(&mut self, lane: usize, now: u64) {
        let glove = self.glove_present(lane);
        let input = FrameInput {
            views: [None, None],
            capture_ns: now,
            receive_ns: now,
            gravity_in_rig: None,
            world_from_rig: None,
            detections: None,
        };
        // A camera frame from before this pose that turns up late (its camera stalled and was
        // taken for missing) is stale now.
        self.last_tracked_ns = Some(self.last_tracked_ns.map_or(now, |t| t.max(now)));
        let l = &mut self.lanes[lane];
        let result = l.tracker.track(&input, &l.builder, glove, &mut l.pose);
        l.stats.imu_only_poses += 1;
        l.note_result(result, 0, &mut self.timings, self.record.as_ref());
    }

    /// Runs until `stop` or until every source has finished. `tick` runs every iteration (the
    /// watchdog) and every `report_every` with the stats (status log).
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        mut tick: impl FnMut(),
        report_every: Duration,
        mut report: impl FnMut(&FusionStats),
    ) -> FusionStats {
        let mut last_report = Instant::now();
        for lane in &self.lanes {
            lane.imu.wake_this_thread_on_push();
        }
        for c in &self.cameras {
            c.wake_this_thread_on_push();
        }
        loop {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let worked = self.step();
            tick();
            if last_report.elapsed() >= report_every {
                last_report = Instant::now();
                report(&self.lanes[0].stats);
            }
            if !worked {
                if self.finished() {
                    // Drain what is left, then stop.
                    while self.step() {}
                    break;
                }
                // Nothing ready: sleep until a producer wakes us, or 1 ms.
                std::thread::park_timeout(Duration::from_millis(1));
            }
        }
        for lane in &mut self.lanes {
            lane.stats.publish_errors = lane.publisher.publish_errors();
        }
        self.lanes[0].stats.clone()
    }
}
