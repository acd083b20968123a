//! Two hands at one task (`activities::bimanual_activities`): two gloves, one head, one pair of
//! cameras.
//!
//! Each hand is a `SimSession` of its role: its own motion, glove (serial, device clock, IMU
//! noise, USB link) and faults. The right hand's session is the head: the headset's motion and
//! tracker, the camera frames' timing and the images' noise come from it, and the left glove's
//! clock maps to the same host time. Both hands are always built, so the scene (the head, the
//! fixtures, the frames) is the same whether one hand or both are in it: `HandsPresent::Only`
//! takes the other hand and what it holds out, for comparisons paired with the two-hand session.

use super::activities::{BIMANUAL_ID_BASE, BimanualActivity, bimanual_activities};
use super::capture::{SceneHand, capture_hands};
use super::head_tracker::TimedHeadPose;
use super::session::{FrameTiming, FrameTruth, SessionConfig, SessionError, SimSession};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::HandSide;

/// Which hands are in the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandsPresent {
    Both,
    /// One hand alone at the bimanual task: the scene and this hand's motion are exactly those of
    /// the two-hand session with the same seeds.
    Only(HandSide),
}

#[derive(Debug, Clone, PartialEq)]
pub struct BimanualConfig {
    /// Index into `bimanual_activities()`.
    pub activity: usize,
    pub present: HandsPresent,
    /// Each hand's settings, left then right (`HandSide::BOTH`): its seed, faults (sensor
    /// dropouts, hand away), IMU and clock. Subject, session number, duration, distal flexion and
    /// lift-off must agree; the head (its tracker and lost intervals) and the distractors are the
    /// right hand's settings, and the left's must leave them at their defaults.
    pub hands: [SessionConfig; 2],
}

#[derive(Debug, thiserror::Error)]
pub enum BimanualError {
    #[error("unknown bimanual activity index {0} (there are {1})")]
    UnknownActivity(usize, usize),
    #[error("the two hands' {what} differ ({left} for the left, {right} for the right): a session has one")]
    Mismatch { what: &'static str, left: String, right: String },
    #[error("{what} belongs to the scene and is set on the right hand's settings; the left hand's must leave it unset")]
    SceneSettingOnLeft { what: &'static str },
    #[error("{side} hand: {source}")]
    Hand { side: &'static str, source: SessionError },
}

/// The left hand's seed from the session's: its motion, glove and noise are its own.
const LEFT_SEED_XOR: u64 = 0x4C45_4654_0000_0000;

impl BimanualConfig {
    /// Both hands at bimanual activity `activity`; seeds follow from the activity's id, the
    /// subject and the session number.
    pub fn new(activity: usize, subject: u32, session: u32, duration_s: f64) -> Self {
        let id = BIMANUAL_ID_BASE as usize + activity;
        let hands = HandSide::BOTH.map(|side| {
            let mut c = SessionConfig::new(id, subject, session, duration_s);
            c.side = side;
            if side == HandSide::Left {
                c.seed ^= LEFT_SEED_XOR;
            }
            c
        });
        BimanualConfig { activity, present: HandsPresent::Both, hands }
    }

    /// Both hands' seeds from one (`avi-ht sim --seed`).
    pub fn set_seed(&mut self, seed: u64) {
        self.hands[1].seed = seed;
        self.hands[0].seed = seed ^ LEFT_SEED_XOR;
    }

    pub fn hand(&self, side: HandSide) -> &SessionConfig {
        &self.hands[side.index()]
    }

    pub fn hand_mut(&mut self, side: HandSide) -> &mut SessionConfig {
        &mut self.hands[side.index()]
    }

    /// The hands in the scene, the ground truth's order: the right first when both are.
    pub fn present_sides(&self) -> Vec<HandSide> {
        match self.present {
            HandsPresent::Both => vec![HandSide::Right, HandSide::Left],
            HandsPresent::Only(side) => vec![side],
        }
    }

    fn check(&self) -> Result<(), BimanualError> {
        let [l, r] = &self.hands;
        let differ = |what, a: String, b: String| {
            if a == b { Ok(()) } else { Err(BimanualError::Mismatch { what, left: a, right: b }) }
        };
        differ("subjects", l.subject.to_string(), r.subject.to_string())?;
        differ("session numbers", l.session.to_string(), r.session.to_string())?;
        differ("durations", l.duration_s.to_string(), r.duration_s.to_string())?;
        differ("distal flexions", l.distal_flex_rad.to_string(), r.distal_flex_rad.to_string())?;
        differ("finger lift-offs", l.finger_lift_rad.to_string(), r.finger_lift_rad.to_string())?;
        if l.distractors != 0 {
            return Err(BimanualError::SceneSettingOnLeft { what: "distractors" });
        }
        if !l.head_tracking_lost.is_empty() {
            return Err(BimanualError::SceneSettingOnLeft { what: "head tracking lost" });
        }
        Ok(())
    }
}

pub struct BimanualSession {
    pub config: BimanualConfig,
    pub activity: BimanualActivity,
    /// Left, then right; both are built whichever are present.
    pub hands: [SimSession; 2],
}

/// One frame: both cameras' images and the ground truth of each hand in the scene
/// (`BimanualConfig::present_sides` order).
pub struct BimanualFrame {
    pub images: Vec<Vec<u8>>,
    pub hands: Vec<FrameTruth>,
}

impl BimanualSession {
    pub fn new(config: BimanualConfig, rig: &CameraRig, glove: &GloveCalibration) -> Result<Self, BimanualError> {
        let all = bimanual_activities();
        let activity =
            all.get(config.activity).cloned().ok_or(BimanualError::UnknownActivity(config.activity, all.len()))?;
        config.check()?;
        let build = |side: HandSide| {
            let c = config.hand(side).clone();
            let subject = super::subject::Subject::new(c.subject);
            let role = activity.role(side);
            SimSession::for_role(c, rig, glove, role.activity.clone(), subject.work_point + role.offset_mm)
                .map_err(|source| BimanualError::Hand { side: side.name(), source })
        };
        let mut left = build(HandSide::Left)?;
        let right = build(HandSide::Right)?;
        // One host clock: the left glove's device clock keeps its own offset and rate, mapped to
        // the same host time as the head's.
        left.clock.host_start_ns = right.clock.host_start_ns;
        Ok(BimanualSession { config, activity, hands: [left, right] })
    }

    pub fn hand(&self, side: HandSide) -> &SimSession {
        &self.hands[side.index()]
    }

    /// The session that carries the head, the frames' timing and the images' noise.
    pub fn head(&self) -> &SimSession {
        &self.hands[HandSide::Right.index()]
    }

    pub fn head_poses(&self) -> Vec<TimedHeadPose> {
        self.head().head_poses()
    }

    pub fn frame_timings(&self) -> Vec<FrameTiming> {
        self.head().frame_timings()
    }

    /// Renders both cameras with the hands present and their ground truth. Deterministic per
    /// frame index.
    pub fn render_frame(&self, timing: &FrameTiming) -> BimanualFrame {
        let states = self.hands.each_ref().map(|h| h.motion.state_at(timing.exposure_s));
        let world_from_rig = states[HandSide::Right.index()].world_from_rig;
        let landmarks = [0, 1].map(|i| {
            let h = &self.hands[i];
            h.model.landmarks(&states[i].angles, states[i].world_from_wrist, h.config.side)
        });
        let sides = self.config.present_sides();
        let in_scene: Vec<SceneHand> = sides
            .iter()
            .map(|&side| {
                let i = side.index();
                SceneHand { motion: &self.hands[i].motion, state: &states[i], landmarks_in_world: &landmarks[i] }
            })
            .collect();
        let fixtures_of = [&self.hands[0].motion, &self.hands[1].motion];
        let head = self.head();
        let mut rng = head.frame_rng(timing.index);
        let mut images = vec![Vec::new(); head.cameras.rays.len()];
        let glove = &head.glove;
        let views = capture_hands(&head.cameras, glove, world_from_rig, &in_scene, &fixtures_of, &mut rng, &mut images);
        let hands = sides
            .iter()
            .zip(views)
            .map(|(&side, views)| {
                let state = &states[side.index()];
                FrameTruth {
                    timing: *timing,
                    angles: state.angles,
                    world_from_wrist: state.world_from_wrist,
                    world_from_rig,
                    world_from_held: state.world_from_held,
                    landmarks_in_world: landmarks[side.index()],
                    views,
                    phase: state.phase,
                }
            })
            .collect();
        BimanualFrame { images, hands }
    }
}
