//! One simulated session: a subject doing one activity for a while, seen by the rig.

use glam::{DAffine3, DVec3};

use super::activities::{Activity, activities};
use super::capture::{SimCameras, ViewTruth, capture};
use super::clock::{ClockSpec, DeviceClock, UsbLink};
use super::distractors::MAX_DISTRACTORS;
use super::head_tracker::{HeadTrackerSpec, TimedHeadPose, head_poses};
use super::imu::{ImuSimulator, ImuSpec, true_imu};
use super::motion::{AWAY_TRANSITION_S, Motion, Phase};
use super::subject::Subject;
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS, NUM_LANDMARKS, default_left_hand};
use avi_ht_core::rng::Rng;
use avi_ht_drivers::glove::protocol::{
    DeviceInfo, GloveSide, PROTOCOL_VERSION, REPORT_LEN, SENSOR_COUNT, encode_sample,
};

#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    pub activity: usize,
    pub subject: u32,
    pub session: u32,
    pub side: HandSide,
    pub duration_s: f64,
    pub seed: u64,
    pub imu: ImuSpec,
    pub clock: ClockSpec,
    /// (sensor, from s, to s): the sensor does not answer during that interval.
    pub sensor_dropouts: Vec<(usize, f64, f64)>,
    /// The subject's own hand model (used as is, its `hand_scale` included); None: our
    /// default hand scaled to the subject.
    pub hand_model: Option<HandModel>,
    /// The hand holds still for the whole session (a still recording for gyro-bias calibration).
    pub still: bool,
    pub head_tracker: HeadTrackerSpec,
    /// (from s, to s): the headset's tracking is lost (its poses say "not tracking").
    pub head_tracking_lost: Vec<(f64, f64)>,
    /// (from s, to s): the hand leaves every camera's view and comes back
    /// (`Motion::with_hand_away`); at least `2 * AWAY_TRANSITION_S` long. An interval from 0
    /// starts the session with no hand in view.
    pub hand_away: Vec<(f64, f64)>,
    /// Hand-like objects that are not the hand on the work surface (`distractors.rs`), at most
    /// `MAX_DISTRACTORS`; 0 (the default, what the committed pose models are trained on): none.
    pub distractors: u32,
    /// Fingers lift off a held object while it is manipulated (`Motion::with_finger_lift`), rad
    /// per unit squared noise; 0 (the default, what the committed models are trained on): none.
    pub finger_lift_rad: f64,
    /// Distal finger joints flex independently of the MCP (`Motion::with_distal_flex`), rad;
    /// `DEFAULT_DISTAL_FLEX_RAD` unless told otherwise; 0: they move in lockstep with it.
    pub distal_flex_rad: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("unknown activity index {0} (there are {1})")]
    UnknownActivity(usize, usize),
    #[error("duration {0} s is out of range (0, 3600]")]
    BadDuration(f64),
    #[error("sensor dropout names sensor {0}; sensors are 0..{SENSOR_COUNT}")]
    BadSensor(usize),
    #[error("finger lift {0} rad is out of range [0, 2]")]
    BadFingerLift(f64),
    #[error("distal flexion {0} rad is out of range [0, 1]")]
    BadDistalFlex(f64),
    #[error("hand away over {0}..{1} s: an interval must be finite and at least {min} s long (the hand takes {half} s to go and {half} s to come back)", min = 2.0 * AWAY_TRANSITION_S, half = AWAY_TRANSITION_S)]
    BadHandAway(f64, f64),
    #[error("{0} distractors asked for; at most {MAX_DISTRACTORS}")]
    TooManyDistractors(u32),
    #[error(
        "{what} over {from}..{to} s is not inside the {duration} s session: it would change nothing \
         (make the session longer with --duration, or the interval earlier)"
    )]
    OutsideSession { what: &'static str, from: f64, to: f64, duration: f64 },
}

/// The lift-off every simulated session gets unless told otherwise: none. 0.45 was tried
/// (BENCHMARKS.md, "Finger lift-off") and did not make occlusion cost vision more.
pub const DEFAULT_FINGER_LIFT_RAD: f64 = 0.0;

/// The distal flexion every simulated session gets unless told otherwise, and what the committed
/// models are trained on. Real fingertips curl round an object apart from the knuckle; in lockstep
/// (0) a visible knuckle gives a hidden tip away and the fingers are a third of vision's error
/// against the paper's three quarters (BENCHMARKS.md, "Distal flexion").
pub const DEFAULT_DISTAL_FLEX_RAD: f64 = 0.5;

impl SessionConfig {
    /// A session whose seed follows from activity, subject and session number.
    pub fn new(activity: usize, subject: u32, session: u32, duration_s: f64) -> Self {
        let seed = 0xA71E_0000_0000_0000 ^ ((activity as u64) << 40) ^ ((subject as u64) << 20) ^ session as u64;
        SessionConfig {
            activity,
            subject,
            session,
            side: HandSide::Right,
            duration_s,
            seed,
            imu: ImuSpec::default(),
            clock: ClockSpec::default(),
            sensor_dropouts: Vec::new(),
            hand_model: None,
            still: false,
            head_tracker: HeadTrackerSpec::default(),
            head_tracking_lost: Vec::new(),
            hand_away: Vec::new(),
            distractors: 0,
            finger_lift_rad: DEFAULT_FINGER_LIFT_RAD,
            distal_flex_rad: DEFAULT_DISTAL_FLEX_RAD,
        }
    }
}

/// A glove report as the host received it.
#[derive(Debug, Clone, Copy)]
pub struct TimedReport {
    pub host_receive_ns: u64,
    pub bytes: [u8; REPORT_LEN],
}

#[derive(Debug, Clone, Copy)]
pub struct FrameTiming {
    pub index: u32,
    /// Session time of the middle of the exposure, s.
    pub exposure_s: f64,
    pub exposure_ns: u64,
    /// When the frame reached the host (end of readout and transfer).
    pub arrival_ns: u64,
}

/// Ground truth of one camera frame.
#[derive(Debug, Clone)]
pub struct FrameTruth {
    pub timing: FrameTiming,
    pub angles: [f64; NUM_DOFS],
    pub world_from_wrist: DAffine3,
    pub world_from_rig: DAffine3,
    pub world_from_held: Option<DAffine3>,
    pub landmarks_in_world: [DVec3; NUM_LANDMARKS],
    pub views: Vec<ViewTruth>,
    pub phase: Phase,
}

impl FrameTruth {
    pub fn rig_from_wrist(&self) -> DAffine3 {
        self.world_from_rig.inverse() * self.world_from_wrist
    }

    /// Mean over the views of the share of landmarks hidden by the object or the hand.
    pub fn occlusion_ratio(&self) -> f64 {
        self.views.iter().map(ViewTruth::occluded_share).sum::<f64>() / self.views.len().max(1) as f64
    }
}

pub struct RenderedFrame {
    pub images: Vec<Vec<u8>>,
    pub truth: FrameTruth,
}

pub struct SimSession {
    pub config: SessionConfig,
    pub activity: Activity,
    pub subject: Subject,
    /// The subject's hand (default hand scaled).
    pub model: HandModel,
    /// The glove's nominal calibration (what a tracker is told).
    pub glove: GloveCalibration,
    pub motion: Motion,
    pub clock: DeviceClock,
    pub cameras: SimCameras,
    /// The glove's serial number (its device information report).
    pub glove_serial: String,
    rng: Rng,
}

/// Latency from mid-exposure to the frame reaching the host: half the exposure, readout, USB.
const FRAME_READOUT_S: f64 = 7.0e-3;

impl SimSession {
    pub fn new(config: SessionConfig, rig: &CameraRig, glove: &GloveCalibration) -> Result<Self, SessionError> {
        let all = activities();
        let activity =
            all.get(config.activity).cloned().ok_or(SessionError::UnknownActivity(config.activity, all.len()))?;
        SimSession::with_activity(config, rig, glove, activity, None)
    }

    /// One hand of a bimanual session (`bimanual.rs`): `activity` is its role, grasped at
    /// `work_point` (world, mm); `config.activity` is only the id the recording names.
    pub fn for_role(
        config: SessionConfig,
        rig: &CameraRig,
        glove: &GloveCalibration,
        activity: Activity,
        work_point: DVec3,
    ) -> Result<Self, SessionError> {
        SimSession::with_activity(config, rig, glove, activity, Some(work_point))
    }

    fn with_activity(
        config: SessionConfig,
        rig: &CameraRig,
        glove: &GloveCalibration,
        activity: Activity,
        work_point: Option<DVec3>,
    ) -> Result<Self, SessionError> {
        if !(config.duration_s > 0.0 && config.duration_s <= 3600.0) {
            return Err(SessionError::BadDuration(config.duration_s));
        }
        if let Some(&(s, _, _)) = config.sensor_dropouts.iter().find(|d| d.0 >= SENSOR_COUNT) {
            return Err(SessionError::BadSensor(s));
        }
        let subject = Subject::new(config.subject);
        let model = config.hand_model.clone().unwrap_or_else(|| default_left_hand().scaled(subject.hand_scale));
        let rng = Rng::new(config.seed);
        if !(0.0..=2.0).contains(&config.finger_lift_rad) {
            return Err(SessionError::BadFingerLift(config.finger_lift_rad));
        }
        if !(0.0..=1.0).contains(&config.distal_flex_rad) {
            return Err(SessionError::BadDistalFlex(config.distal_flex_rad));
        }
        if let Some(&(a, b)) =
            config.hand_away.iter().find(|(a, b)| !(a.is_finite() && b.is_finite() && b - a >= 2.0 * AWAY_TRANSITION_S))
        {
            return Err(SessionError::BadHandAway(a, b));
        }
        if config.distractors > MAX_DISTRACTORS {
            return Err(SessionError::TooManyDistractors(config.distractors));
        }
        // A fault scripted after the session's end (or ending before it starts) silently does
        // nothing; say so instead.
        let intervals = config
            .sensor_dropouts
            .iter()
            .map(|&(_, a, b)| ("sensor dropout", a, b))
            .chain(config.head_tracking_lost.iter().map(|&(a, b)| ("head tracking lost", a, b)))
            .chain(config.hand_away.iter().map(|&(a, b)| ("hand away", a, b)));
        for (what, from, to) in intervals {
            if !(from < config.duration_s && to > 0.0 && from < to) {
                return Err(SessionError::OutsideSession { what, from, to, duration: config.duration_s });
            }
        }
        let mut motion = match work_point {
            None => Motion::new(&activity, &subject, config.side, &model, config.seed, config.duration_s),
            Some(p) => Motion::at_point(&activity, &subject, config.side, &model, config.seed, config.duration_s, p),
        }
        .with_finger_lift(config.finger_lift_rad)
        .with_distal_flex(config.distal_flex_rad)
        .with_hand_away(&config.hand_away)
        .with_distractors(config.distractors, &mut rng.fork("distractors"));
        if config.still {
            motion = motion.frozen_at(0.0);
        }
        let clock = DeviceClock::new(&config.clock, &rng);
        // Two gloves of one session must not share a serial: a role's glove says its hand.
        let mut glove_serial = format!("SIM-{:04}-{:04}", config.subject, config.session);
        if work_point.is_some() {
            glove_serial.push_str(match config.side {
                HandSide::Left => "-L",
                HandSide::Right => "-R",
            });
        }
        Ok(SimSession {
            glove_serial,
            activity,
            subject,
            model,
            glove: glove.clone(),
            motion,
            clock,
            cameras: SimCameras::new(rig),
            rng,
            config,
        })
    }

    pub fn device_info(&self) -> DeviceInfo {
        DeviceInfo {
            protocol_version: PROTOCOL_VERSION,
            firmware_version: 0x0100,
            serial: self.glove_serial.clone(),
            sensor_count: SENSOR_COUNT as u8,
            side: match self.config.side {
                HandSide::Left => GloveSide::Left,
                HandSide::Right => GloveSide::Right,
            },
            sample_rate_hz: self.config.imu.rate_hz as u16,
            accel_range_g: self.config.imu.accel_range_g,
            gyro_range_dps: self.config.imu.gyro_range_dps,
            device_time_us: self.clock.device_start_us as u32,
        }
    }

    /// Every glove report of the session, in host receive order, with the simulator's IMU.
    pub fn glove_reports(&self) -> (Vec<TimedReport>, ImuSimulator) {
        let mut imu = ImuSimulator::new(self.config.imu, &self.rng);
        let mut link = UsbLink::new(&self.config.clock, &self.rng);
        let period_us = (1e6 / self.config.imu.rate_hz).round() as u64;
        let mut reports = Vec::with_capacity((self.config.duration_s * self.config.imu.rate_hz * 3.0) as usize + 8);
        for k in 0.. {
            let t = self.clock.sample_time(k, period_us);
            if t > self.config.duration_s {
                break;
            }
            imu.fault_mask = self
                .config
                .sensor_dropouts
                .iter()
                .filter(|(_, from, to)| t >= *from && t < *to)
                .fold(0, |m, (s, _, _)| m | (1 << s));
            let truth = true_imu(&self.motion, &self.glove, t);
            let sample = imu.measure(&truth, k as u16, self.clock.sample_device_us(k, period_us));
            let deliveries = link.deliver::<3>(t);
            for (bytes, at) in encode_sample(&sample).into_iter().zip(deliveries) {
                if let Some(at) = at {
                    reports.push(TimedReport { host_receive_ns: self.clock.host_ns(at), bytes });
                }
            }
        }
        (reports, imu)
    }

    /// Every pose the headset's tracking runtime delivers during the session, in arrival order.
    pub fn head_poses(&self) -> Vec<TimedHeadPose> {
        let c = &self.config;
        let mut poses = head_poses(&c.head_tracker, &self.motion, &self.clock, &self.rng, c.duration_s);
        for p in &mut poses {
            let t = p.pose.time_ns.saturating_sub(self.clock.host_start_ns) as f64 * 1e-9;
            if c.head_tracking_lost.iter().any(|&(a, b)| t >= a && t < b) {
                p.pose.flags &= !avi_ht_core::recording::HEAD_POSE_TRACKING;
            }
        }
        poses
    }

    /// Exposure and arrival times of every camera frame (both cameras are triggered together).
    pub fn frame_timings(&self) -> Vec<FrameTiming> {
        let mut r = self.rng.fork("frame-timing");
        let period = 1.0 / self.cameras.rig.frame_rate_hz;
        let phase = r.uniform() * period;
        let count = ((self.config.duration_s - phase) / period).floor().max(0.0) as u32;
        (0..count)
            .map(|index| {
                let exposure_s = phase + index as f64 * period + r.normal() * 15e-6;
                let arrival_s = exposure_s + FRAME_READOUT_S + r.exponential(200e-6);
                FrameTiming {
                    index,
                    exposure_s,
                    exposure_ns: self.clock.host_ns(exposure_s),
                    arrival_ns: self.clock.host_ns(arrival_s),
                }
            })
            .collect()
    }

    /// The images' noise of frame `index`: its own stream, so frames render in any order.
    pub(crate) fn frame_rng(&self, index: u32) -> Rng {
        self.rng.fork(&format!("frame-{index}"))
    }

    /// Renders both cameras and the ground truth for one frame. Deterministic per frame index.
    pub fn render_frame(&self, timing: &FrameTiming) -> RenderedFrame {
        let state = self.motion.state_at(timing.exposure_s);
        let landmarks_in_world = self.model.landmarks(&state.angles, state.world_from_wrist, self.config.side);
        let mut rng = self.frame_rng(timing.index);
        let mut images = vec![Vec::new(); self.cameras.rays.len()];
        let views =
            capture(&self.cameras, &self.motion, &self.glove, &state, &landmarks_in_world, &mut rng, &mut images);
        RenderedFrame {
            images,
            truth: FrameTruth {
                timing: *timing,
                angles: state.angles,
                world_from_wrist: state.world_from_wrist,
                world_from_rig: state.world_from_rig,
                world_from_held: state.world_from_held,
                landmarks_in_world,
                views,
                phase: state.phase,
            },
        }
    }
}
