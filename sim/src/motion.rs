//! Continuous-time hand, object and head motion for one session.
//!
//! Everything is a smooth (C2) function of time so that the IMU model can differentiate it:
//! phase blends use quintic smoothsteps, oscillations and noise are sums of sinusoids.
//! Each cycle: rest -> reach (pre-shape) -> grasp -> manipulate -> release -> retract.

use std::f64::consts::TAU;

use glam::{DAffine3, DMat3, DQuat, DVec3};
use serde::Serialize;

use super::activities::{Activity, Grasp, Pivot, Seat};
use super::subject::Subject;
use avi_ht_core::hand::{FINGERTIPS, HandModel, HandSide, NUM_DOFS};
use avi_ht_core::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    Rest,
    Reach,
    Grasp,
    Manipulate,
    Release,
    Retract,
}

#[derive(Debug, Clone, Copy)]
pub struct MotionState {
    pub angles: [f64; NUM_DOFS],
    pub world_from_wrist: DAffine3,
    pub world_from_rig: DAffine3,
    /// Pose of the held object, whether in the hand or put down.
    pub world_from_held: Option<DAffine3>,
    pub phase: Phase,
}

/// Quintic smoothstep, C2 at both ends.
fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (x * (x * 6.0 - 15.0) + 10.0)
}

/// Band-limited noise: a sum of a few sinusoids with random frequencies and phases.
#[derive(Debug, Clone)]
pub(super) struct SmoothNoise {
    terms: [(f64, f64, f64); 4],
}

impl SmoothNoise {
    pub(super) fn new(rng: &mut Rng, amplitude: f64, min_hz: f64, max_hz: f64) -> Self {
        let terms = std::array::from_fn(|_| {
            (amplitude * 0.5 * rng.range(0.5, 1.0), rng.range(min_hz, max_hz), rng.range(0.0, TAU))
        });
        SmoothNoise { terms }
    }
    pub(super) fn at(&self, t: f64) -> f64 {
        self.terms.iter().map(|&(a, f, p)| a * (TAU * f * t + p).sin()).sum()
    }
}

#[derive(Debug, Clone)]
struct Cycle {
    start: f64,
    duration: f64,
    /// Rotation of the grasp about the vertical through the grasp point.
    yaw: f64,
    amplitude: f64,
    frequency: f64,
    phase: f64,
    /// How far each finger (thumb..pinky) closes relative to the grasp's posture: grasps
    /// differ from one cycle to the next, so an occluded finger cannot be read off the object.
    closure: [f64; 5],
}

#[derive(Debug, Clone)]
pub struct Motion {
    activity: Activity,
    side: HandSide,
    model: HandModel,
    cycles: Vec<Cycle>,
    relaxed: [f64; NUM_DOFS],
    open: [f64; NUM_DOFS],
    grasp: [f64; NUM_DOFS],
    /// Held object in the canonical wrist frame.
    wrist_from_held: Option<DAffine3>,
    /// The hand at the grasp before the per-cycle yaw; and the point it grasps.
    world_from_wrist_grasp: DAffine3,
    grasp_point: DVec3,
    world_from_wrist_rest: DAffine3,
    finger_noise: [SmoothNoise; 5],
    /// Per finger: how far it lifts off the held object and settles again while the hand
    /// manipulates it (re-gripping, rolling the object): motion behind the object, which the
    /// cameras barely see and the glove does.
    grip_noise: [SmoothNoise; 5],
    /// Scale of the lift-off, rad per unit squared noise (0: none; `SessionConfig::finger_lift_rad`).
    finger_lift_rad: f64,
    /// Per finger: flexion of the distal joints (PIP and DIP; the thumb's IP) that the MCP does not
    /// share, in rad (0: none; `SessionConfig::distal_flex_rad`). Real fingers curl their tips
    /// round an object independently of the knuckle, so a visible knuckle does not give away a tip
    /// hidden behind the object; the glove's distal IMUs see it.
    distal_flex_rad: f64,
    distal_noise: [SmoothNoise; 5],
    /// Per cycle and finger, in [-1, 1]: how much tighter (or looser) this grasp curls the tip. Beside
    /// `cycles`, not in `Cycle`: drawn from the distal stream, so the cycles' own draws stay as they were.
    distal_closure: Vec<[f64; 5]>,
    spread_noise: [SmoothNoise; 4],
    wrist_noise: [SmoothNoise; 6],
    head_noise: [SmoothNoise; 5],
    subject: Subject,
    /// Some(t): every instant shows the state at t (a glove lying still, for bias calibration).
    frozen_at: Option<f64>,
    /// (from s, to s): the hand is out of every camera's view (`with_hand_away`).
    away_s: Vec<(f64, f64)>,
    /// Hand-like objects that are not the hand, fixed in the world (`with_distractors`).
    distractors: Vec<(DAffine3, super::scene::ObjectModel)>,
}

/// Activities are scripted for the right hand. A left-handed session is the exact mirror
/// image (x -> -x in the world) of the right-handed one: poses are conjugated by the world
/// mirror, and the hand's own mirror keeps wrist frames proper rotations.
const WORLD_MIRROR: DMat3 = DMat3::from_cols(DVec3::NEG_X, DVec3::Y, DVec3::Z);

/// Where a right hand goes when it leaves the cameras' view (`Motion::with_hand_away`), from
/// the head, world frame (mm; y up, -z forward): reaching out to the side and back, a little
/// below the eyes, past the edge of both fisheyes (every landmark at least 85 degrees off both
/// cameras' axes for subjects 0-5 in the one activity measured; their field of view ends at 80;
/// `tests/simulator.rs` checks that nothing is in view for both hands and four cases). A lowered hand
/// would not do: the cameras look 45-50 degrees down and see the lap.
const AWAY_FROM_HEAD_MM: DVec3 = DVec3::new(600.0, -200.0, 600.0);
/// Seconds the hand takes to leave the view, and to come back.
pub const AWAY_TRANSITION_S: f64 = 0.6;

fn mirror_pose(side: HandSide, world_from_x: DAffine3, x_mirror: DMat3) -> DAffine3 {
    match side {
        HandSide::Right => world_from_x,
        HandSide::Left => DAffine3::from_mat3(WORLD_MIRROR) * world_from_x * DAffine3::from_mat3(x_mirror),
    }
}

/// world_from_wrist whose fingers point along `fingers` and thumb along `thumb` (world).
pub fn wrist_rotation(fingers: DVec3, thumb: DVec3, side: HandSide) -> DMat3 {
    let f = fingers.normalize();
    let t = (thumb - f * thumb.dot(f)).normalize();
    // Canonical axes: x fingers, y back of the hand, z thumb; x cross y = z for a left hand.
    let b = match side {
        HandSide::Left => t.cross(f),
        HandSide::Right => f.cross(t),
    };
    // world_from_wrist * mirror has columns (f, b, t).
    DMat3::from_cols(f, b, t) * side.mirror()
}

fn grasp_angles(grasp: Grasp) -> [f64; NUM_DOFS] {
    // (thumb CMC_FE, CMC_AA, MCP, IP) and per long finger (MCP_AA, MCP_FE, PIP, DIP).
    let (thumb, fingers): ([f64; 4], [[f64; 4]; 4]) = match grasp {
        Grasp::Power { radius } => {
            let c = (1.25 - radius / 60.0).clamp(0.55, 1.1);
            let f = |aa: f64| [aa, 0.25 + 0.7 * c, 1.25 * c, 0.75 * c];
            ([0.45, 0.55, 0.45, 0.35], [f(-0.05), f(0.0), f(0.05), f(0.1)])
        }
        Grasp::Pinch => (
            [0.55, 0.6, 0.35, 0.25],
            [[0.0, 0.6, 0.75, 0.4], [0.0, 0.8, 1.2, 0.8], [0.05, 0.9, 1.3, 0.9], [0.1, 0.95, 1.35, 0.9]],
        ),
        Grasp::Tripod => (
            [0.5, 0.6, 0.35, 0.2],
            [[0.0, 0.55, 0.6, 0.3], [0.0, 0.65, 0.85, 0.45], [0.05, 0.95, 1.35, 0.9], [0.1, 1.0, 1.4, 0.9]],
        ),
        Grasp::Lateral => (
            [0.1, 0.05, 0.3, 0.25],
            [[0.0, 0.95, 1.4, 0.8], [0.0, 1.05, 1.5, 0.9], [0.05, 1.1, 1.5, 0.9], [0.1, 1.1, 1.5, 0.9]],
        ),
        Grasp::Flat => (
            [0.2, 0.35, 0.2, 0.1],
            [[0.05, 0.35, 0.55, 0.35], [0.0, 0.35, 0.6, 0.35], [-0.05, 0.35, 0.6, 0.35], [-0.1, 0.35, 0.55, 0.3]],
        ),
        Grasp::Scissors => (
            [0.45, 0.5, 0.3, 0.3],
            [[0.0, 0.55, 0.8, 0.5], [0.0, 0.6, 0.9, 0.55], [0.05, 1.0, 1.4, 0.9], [0.1, 1.0, 1.4, 0.9]],
        ),
    };
    angles_from(thumb, fingers)
}

fn angles_from(thumb: [f64; 4], fingers: [[f64; 4]; 4]) -> [f64; NUM_DOFS] {
    let mut a = [0.0; NUM_DOFS];
    a[..4].copy_from_slice(&thumb);
    for (f, v) in fingers.iter().enumerate() {
        a[4 + 4 * f..8 + 4 * f].copy_from_slice(v);
    }
    a
}

fn lerp_angles(a: &[f64; NUM_DOFS], b: &[f64; NUM_DOFS], s: f64) -> [f64; NUM_DOFS] {
    std::array::from_fn(|j| a[j] + (b[j] - a[j]) * s)
}

/// Held object's pose in the canonical wrist frame, from the seat and the closed grasp.
fn seat_pose(model: &HandModel, seat: Seat, grasp: &[f64; NUM_DOFS]) -> DAffine3 {
    let s = model.hand_scale;
    match seat {
        Seat::Palm { depth } => DAffine3::from_translation(DVec3::new(72.0 * s, -(13.0 * s + depth), -4.0 * s)),
        Seat::PalmNormal { depth } => DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2),
            DVec3::new(70.0 * s, -(13.0 * s + depth), 0.0),
        ),
        Seat::UnderPalm => DAffine3::from_translation(DVec3::new(65.0 * s, -(13.0 * s + 8.0), 0.0)),
        Seat::Fingertips => {
            let lm = model.landmarks(grasp, DAffine3::IDENTITY, HandSide::Left);
            let thumb = lm[FINGERTIPS[0]];
            let index = lm[FINGERTIPS[1]];
            let centre = (thumb + index) * 0.5;
            let y = (thumb - index).normalize_or(DVec3::Z);
            let z = (DVec3::X - y * y.x).normalize();
            let x = y.cross(z);
            DAffine3::from_mat3_translation(DMat3::from_cols(x, y, z), centre)
        }
    }
}

impl Motion {
    /// The activity at the subject's work point (mirrored for a left hand: a left-handed
    /// session is the mirror image of the right-handed one).
    pub fn new(
        activity: &Activity,
        subject: &Subject,
        side: HandSide,
        model: &HandModel,
        seed: u64,
        duration_s: f64,
    ) -> Self {
        let work_point = match side {
            HandSide::Right => subject.work_point,
            HandSide::Left => WORLD_MIRROR * subject.work_point,
        };
        Motion::at_point(activity, subject, side, model, seed, duration_s, work_point)
    }

    /// The activity with its grasp point at `work_point` (world, mm; where the hand grasps
    /// after the mirror for a left hand, as `Subject::work_point` is for the right one).
    pub fn at_point(
        activity: &Activity,
        subject: &Subject,
        side: HandSide,
        model: &HandModel,
        seed: u64,
        duration_s: f64,
        work_point: DVec3,
    ) -> Self {
        let rng = Rng::new(seed);
        let mut cycle_rng = rng.fork("cycles");
        let mut cycles = Vec::new();
        let mut start = cycle_rng.range(-1.0, 0.0);
        while start < duration_s + 1.0 {
            let duration = (activity.cycle_s * cycle_rng.range(0.85, 1.15) / subject.speed).max(6.5);
            cycles.push(Cycle {
                start,
                duration,
                yaw: cycle_rng.range(-0.25, 0.25),
                amplitude: cycle_rng.range(0.7, 1.25),
                frequency: cycle_rng.range(0.85, 1.15) * subject.speed,
                phase: cycle_rng.range(0.0, 1.0),
                closure: {
                    let common = cycle_rng.range(0.92, 1.04);
                    std::array::from_fn(|_| common * cycle_rng.range(0.88, 1.1))
                },
            });
            start += duration;
        }
        let grasp = grasp_angles(activity.grasp);
        let relaxed = angles_from(
            [0.25, 0.35, 0.25, 0.2],
            [[0.0, 0.45, 0.6, 0.35], [0.0, 0.5, 0.7, 0.4], [0.0, 0.55, 0.75, 0.45], [0.05, 0.6, 0.8, 0.5]],
        );
        let open = angles_from(
            [0.1, 0.45, 0.05, 0.05],
            [[0.1, 0.1, 0.15, 0.1], [0.0, 0.1, 0.15, 0.1], [-0.08, 0.1, 0.15, 0.1], [-0.15, 0.1, 0.15, 0.1]],
        );
        let wrist_from_held = activity.held.as_ref().map(|(_, seat)| seat_pose(model, *seat, &grasp));

        // Everything below is the right-handed performance; `side` mirrors it at the end.
        let right = HandSide::Right;
        let rotation = wrist_rotation(activity.fingers_dir, activity.thumb_dir, right);
        // The right-handed performance is authored in the mirror world of a left hand.
        let grasp_point = match side {
            HandSide::Right => work_point,
            HandSide::Left => WORLD_MIRROR * work_point,
        };
        // The grasped point (object centre, or palm centre) lands on the work point.
        let held_point =
            wrist_from_held.map(|p| p.translation).unwrap_or(DVec3::new(55.0, -14.0, 0.0) * model.hand_scale);
        let held_point = right.mirror() * held_point;
        let world_from_wrist_grasp = DAffine3::from_mat3_translation(rotation, grasp_point - rotation * held_point);
        let rest_rotation = wrist_rotation(DVec3::new(-0.5, -0.6, -1.0), DVec3::new(-1.0, 0.6, 0.0), right);
        let world_from_wrist_rest =
            DAffine3::from_mat3_translation(rest_rotation, grasp_point + DVec3::new(70.0, -120.0, 190.0));

        let mut noise_rng = rng.fork("noise");
        let n = &mut noise_rng;
        let mut distal_rng = rng.fork("distal");
        let cycles_len = cycles.len();
        Motion {
            activity: activity.clone(),
            side,
            model: model.clone(),
            cycles,
            relaxed,
            open,
            grasp,
            wrist_from_held,
            world_from_wrist_grasp,
            grasp_point,
            world_from_wrist_rest,
            finger_noise: std::array::from_fn(|_| SmoothNoise::new(n, 0.07, 0.1, 0.9)),
            spread_noise: std::array::from_fn(|_| SmoothNoise::new(n, 0.03, 0.1, 0.6)),
            wrist_noise: std::array::from_fn(|i| {
                if i < 3 { SmoothNoise::new(n, 12.0, 0.05, 0.5) } else { SmoothNoise::new(n, 0.05, 0.05, 0.5) }
            }),
            head_noise: std::array::from_fn(|i| {
                if i < 3 { SmoothNoise::new(n, 8.0, 0.05, 0.4) } else { SmoothNoise::new(n, 0.05, 0.05, 0.3) }
            }),
            subject: subject.clone(),
            frozen_at: None,
            away_s: Vec::new(),
            distractors: Vec::new(),
            // Drawn last: the other noises stay what they were before it existed.
            grip_noise: std::array::from_fn(|_| SmoothNoise::new(n, 1.0, 0.15, 1.0)),
            finger_lift_rad: 0.0,
            // From their own stream: every other draw stays what it was before these existed.
            distal_noise: std::array::from_fn(|_| SmoothNoise::new(&mut distal_rng, 1.0, 0.1, 0.7)),
            distal_closure: (0..cycles_len).map(|_| std::array::from_fn(|_| distal_rng.range(-1.0, 1.0))).collect(),
            distal_flex_rad: 0.0,
        }
    }

    /// Distal joints flex independently of the MCP by `rad`: a per-grasp offset of up to `rad / 2`
    /// held while the object is, plus a 0.1-0.7 Hz band-limited noise of amplitude `rad` (at 0.5:
    /// standard deviation about 0.3 rad in all).
    pub fn with_distal_flex(mut self, rad: f64) -> Self {
        self.distal_flex_rad = rad;
        self
    }

    /// Fingers lift off a held object and settle again while it is manipulated, by `rad` per unit
    /// squared noise (0.45: mean 0.13 rad of extension, standard deviation 0.18 rad).
    pub fn with_finger_lift(mut self, rad: f64) -> Self {
        self.finger_lift_rad = rad;
        self
    }

    /// The hand leaves every camera's view over each interval (from s, to s): it starts to go at
    /// `from`, is gone `AWAY_TRANSITION_S` later, starts back at `to - AWAY_TRANSITION_S` and
    /// is back at `to`; meanwhile it relaxes its fingers, and a held object goes with it. The
    /// path is smooth (C2), so the glove's IMUs read it as a real movement.
    pub fn with_hand_away(mut self, intervals: &[(f64, f64)]) -> Self {
        self.away_s = intervals.to_vec();
        self
    }

    /// `count` hand-like distractors (`distractors.rs`) on the surface around the work point,
    /// drawn from `rng`; mirrored with the rest of the scene for a left hand.
    pub fn with_distractors(mut self, count: u32, rng: &mut Rng) -> Self {
        self.distractors = super::distractors::distractors(rng, count, self.grasp_point)
            .into_iter()
            .map(|(pose, object)| (mirror_pose(self.side, pose, WORLD_MIRROR), object))
            .collect();
        self
    }

    /// 0 (in view) to 1 (away) at `t`. An interval that starts at or before 0 has the hand
    /// away from the session's first instant (a session that starts with no hand).
    fn away_weight(&self, t: f64) -> f64 {
        let d = AWAY_TRANSITION_S;
        let going = |a: f64| if a <= 0.0 { 1.0 } else { smooth((t - a) / d) };
        self.away_s.iter().map(|&(a, b)| going(a) * (1.0 - smooth((t - (b - d)) / d))).fold(0.0, f64::max)
    }

    /// The same motion held still at `t`: the hand (and the head) do not move at all.
    pub fn frozen_at(mut self, t: f64) -> Self {
        self.frozen_at = Some(t);
        self
    }

    pub fn model(&self) -> &HandModel {
        &self.model
    }

    pub fn side(&self) -> HandSide {
        self.side
    }

    fn cycle_index_at(&self, t: f64) -> usize {
        let i = self.cycles.partition_point(|c| c.start <= t).saturating_sub(1);
        i.min(self.cycles.len() - 1)
    }

    fn cycle_at(&self, t: f64) -> &Cycle {
        &self.cycles[self.cycle_index_at(t)]
    }

    /// Fixtures (objects that stay put) in the world.
    pub fn fixtures(&self) -> Vec<(DAffine3, &super::scene::ObjectModel)> {
        self.activity
            .fixtures
            .iter()
            .map(|(offset, rotation, object)| {
                let pose = DAffine3::from_rotation_translation(*rotation, self.grasp_point + *offset);
                (mirror_pose(self.side, pose, WORLD_MIRROR), object)
            })
            .chain(self.distractors.iter().map(|(pose, object)| (*pose, object)))
            .collect()
    }

    pub fn held_object(&self) -> Option<&super::scene::ObjectModel> {
        self.activity.held.as_ref().map(|(o, _)| o)
    }

    fn grasp_pose_of(&self, cycle: &Cycle) -> DAffine3 {
        let yaw = DAffine3::from_translation(self.grasp_point)
            * DAffine3::from_rotation_y(cycle.yaw)
            * DAffine3::from_translation(-self.grasp_point);
        yaw * self.world_from_wrist_grasp
    }

    fn held_in_world(&self, world_from_wrist: DAffine3) -> Option<DAffine3> {
        // Right-handed: the canonical seat is mirrored into the right hand.
        let mirror = DAffine3::from_mat3(HandSide::Right.mirror());
        self.wrist_from_held.map(|x| world_from_wrist * mirror * x * mirror)
    }

    /// world_from_wrist of the right-handed performance at time t.
    fn right_handed_wrist_at(&self, t: f64) -> DAffine3 {
        let cycle = self.cycle_at(t);
        let u = t - cycle.start;
        let end = cycle.duration;
        let reach = smooth(u / 1.3) * (1.0 - smooth((u - (end - 1.4)) / 1.4));
        let envelope = smooth((u - 1.8) / 0.6) * (1.0 - smooth((u - (end - 2.5)) / 0.6));
        // Wrist: rest <-> grasp, with an arc on the way, then the manipulation around the grasp.
        let grasp_pose = self.grasp_pose_of(cycle);
        let rest = self.world_from_wrist_rest;
        let q = DQuat::from_mat3(&rest.matrix3).slerp(DQuat::from_mat3(&grasp_pose.matrix3), reach);
        let mut position = rest.translation.lerp(grasp_pose.translation, reach)
            + DVec3::Y * 45.0 * (std::f64::consts::PI * reach).sin();
        let mut rotation = DMat3::from_quat(q);

        let m = &self.activity.manipulation;
        let w = TAU * m.frequency_hz * cycle.frequency;
        let tau = u - 1.8;
        let a = envelope * cycle.amplitude;
        let pivot = match m.pivot {
            Pivot::Object => self.held_in_world(grasp_pose).map(|p| p.translation).unwrap_or(self.grasp_point),
            Pivot::Wrist => grasp_pose.translation,
        };
        let spin = DMat3::from_axis_angle(
            m.rotation_axis.normalize(),
            a * m.rotation_amplitude * (w * tau + TAU * cycle.phase).sin(),
        );
        position = pivot + spin * (position - pivot);
        rotation = spin * rotation;
        let ta = m.translation_amplitude;
        position += a * DVec3::new(ta.x * (w * tau).sin(), ta.y * (2.0 * w * tau).sin(), ta.z * (w * tau).cos() - ta.z);
        position += DVec3::Y * m.lift_mm * envelope;

        // Slow wander and physiological tremor (~9 Hz, sub-millimetre).
        let wn = &self.wrist_noise;
        let tremor = self.subject.tremor_mm
            * DVec3::new((TAU * 9.1 * t).sin(), (TAU * 8.7 * t + 1.0).sin(), (TAU * 9.6 * t + 2.0).sin());
        position += DVec3::new(wn[0].at(t), wn[1].at(t), wn[2].at(t)) + tremor;
        rotation = DMat3::from_euler(glam::EulerRot::XYZ, wn[3].at(t), wn[4].at(t), wn[5].at(t)) * rotation;

        DAffine3::from_mat3_translation(rotation, position)
    }

    pub fn state_at(&self, t: f64) -> MotionState {
        let t = self.frozen_at.unwrap_or(t);
        let cycle = self.cycle_at(t);
        let u = t - cycle.start;
        let end = cycle.duration;
        let preshape = smooth(u / 0.9) * (1.0 - smooth((u - (end - 1.0)) / 1.0));
        let closure = smooth((u - 1.1) / 0.7) * (1.0 - smooth((u - (end - 1.9)) / 0.6));
        let envelope = smooth((u - 1.8) / 0.6) * (1.0 - smooth((u - (end - 2.5)) / 0.6));
        let phase = if u < 0.05 || u > end - 0.05 {
            Phase::Rest
        } else if u < 1.1 {
            Phase::Reach
        } else if u < 1.8 {
            Phase::Grasp
        } else if u < end - 1.9 {
            Phase::Manipulate
        } else if u < end - 1.3 {
            Phase::Release
        } else {
            Phase::Retract
        };

        let mut world_from_wrist = self.right_handed_wrist_at(t);
        let away = self.away_weight(t);
        if away > 0.0 {
            let rest = self.world_from_wrist_rest;
            let target = self.subject.head_position + AWAY_FROM_HEAD_MM;
            let q = DQuat::from_mat3(&world_from_wrist.matrix3).slerp(DQuat::from_mat3(&rest.matrix3), away);
            world_from_wrist =
                DAffine3::from_mat3_translation(DMat3::from_quat(q), world_from_wrist.translation.lerp(target, away));
        }
        let m = &self.activity.manipulation;
        let tau = u - 1.8;
        // Fingers: relaxed -> open pre-shape -> grasp, plus activity oscillation and coupled noise.
        let mut angles = lerp_angles(&self.relaxed, &self.open, preshape);
        let closed: [f64; NUM_DOFS] =
            std::array::from_fn(|j| self.grasp[j] * if j < 20 && j % 4 != 0 { cycle.closure[j / 4] } else { 1.0 });
        angles = lerp_angles(&angles, &closed, closure);
        let finger_wave = |f: usize| {
            let x = 0.5 - 0.5 * (TAU * m.finger_frequency_hz * cycle.frequency * tau + TAU * m.finger_phase[f]).cos();
            envelope * m.finger_amplitude[f] * x * x
        };
        let noise: [f64; 5] = std::array::from_fn(|f| self.finger_noise[f].at(t));
        // Lift-off from the object: one-sided (a finger does not press into it), smooth (a
        // square), only while an object is held and manipulated.
        let grip = if self.wrist_from_held.is_some() { envelope * self.finger_lift_rad } else { 0.0 };
        let lift: [f64; 5] = std::array::from_fn(|f| grip * self.grip_noise[f].at(t).powi(2));
        let cycle_index = self.cycle_index_at(t);
        let distal: [f64; 5] = std::array::from_fn(|f| {
            let grasp_offset = 0.5 * closure * self.distal_closure[cycle_index][f];
            self.distal_flex_rad * (grasp_offset + self.distal_noise[f].at(t))
        });
        for f in 0..5 {
            let neighbours =
                if f == 0 { 0.0 } else { noise[f - 1].max(-1.0) * 0.4 + if f < 4 { noise[f + 1] * 0.4 } else { 0.0 } };
            let flex = finger_wave(f) + noise[f] + neighbours - lift[f];
            if f == 0 {
                angles[0] += 0.5 * flex;
                angles[2] += flex;
                angles[3] += 0.8 * flex + distal[0];
            } else {
                let j0 = 4 * f;
                angles[j0] += self.spread_noise[f - 1].at(t);
                angles[j0 + 1] += flex;
                angles[j0 + 2] += flex + distal[f];
                angles[j0 + 3] += 0.7 * (flex + distal[f]); // DIP follows PIP (shared tendon)
            }
        }
        angles[20] = 0.0;
        angles[21] = 0.0;
        if away > 0.0 {
            angles = lerp_angles(&angles, &self.relaxed, away);
        }
        self.model.clamp_to_limits(&mut angles);

        // The held object rides in the hand between grasp and release, and rests where it was
        // taken or put down otherwise.
        let attached = u >= 1.5 && u <= end - 1.6;
        let world_from_held = if attached {
            self.held_in_world(world_from_wrist)
        } else if u < 1.5 {
            self.held_in_world(self.right_handed_wrist_at(cycle.start + 1.5))
        } else {
            self.held_in_world(self.right_handed_wrist_at(cycle.start + end - 1.6))
        };

        MotionState {
            angles,
            world_from_wrist: mirror_pose(self.side, world_from_wrist, HandSide::Right.mirror()),
            world_from_rig: mirror_pose(self.side, self.rig_pose(t), WORLD_MIRROR),
            world_from_held: world_from_held.map(|p| mirror_pose(self.side, p, WORLD_MIRROR)),
            phase,
        }
    }

    fn rig_pose(&self, t: f64) -> DAffine3 {
        let h = &self.head_noise;
        let position = self.subject.head_position + DVec3::new(h[0].at(t), h[1].at(t), h[2].at(t));
        let rotation =
            DMat3::from_rotation_y(-0.12 + h[3].at(t)) * DMat3::from_rotation_x(-self.subject.head_pitch + h[4].at(t));
        DAffine3::from_mat3_translation(rotation, position)
    }
}
