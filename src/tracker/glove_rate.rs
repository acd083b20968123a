//! The hand between camera frames from the glove alone (`docs/daemon.md`, "Glove-rate poses"):
//! each 200-Hz sample turns the last pose forward by its angular rates. A light kinematic update,
//! not a model: microseconds per sample, no inference.
//!
//! - Fingers: a joint's rate is the difference of the angular velocities of the sensors on the
//!   segments after and before it, projected on the joint's axis as the pose has it. Where one
//!   sensor spans two joints (a long finger's distal sensor over PIP and DIP), their common rate
//!   is shared in proportion to the joints' ranges.
//! - Wrist rotation: the hand-back sensor's angular velocity. It is inertial, so the head's own
//!   turn between two frames (at most 16.7 ms of it) is not removed; the next frame resets it.
//! - Wrist position: the velocity of the last two camera-frame wrists, for at most
//!   `MAX_EXTRAPOLATION_NS`.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use avi_ht_core::features::GyroSample;
use avi_ht_core::glove::{GloveCalibration, HAND_BACK, NUM_SENSORS};
use avi_ht_core::hand::{HandModel, HandSide, NONE, NUM_DOFS};

/// Which sensors measure which DoFs: the DoFs, the sensor after them, the sensor before them,
/// and whether the DoFs share one rate (parallel axes spanned by one sensor).
struct Span {
    dofs: &'static [usize],
    child: usize,
    parent: usize,
    shared: bool,
}

/// Sensor order: `glove::SENSOR_NAMES` (hand back, thumb metacarpal / proximal / distal, then
/// proximal and distal of index, middle, ring, pinky); DoF order: `docs/hand-model.md`.
const SPANS: [Span; 11] = [
    Span { dofs: &[0, 1], child: 1, parent: HAND_BACK, shared: false }, // thumb CMC
    Span { dofs: &[2], child: 2, parent: 1, shared: false },            // thumb MCP
    Span { dofs: &[3], child: 3, parent: 2, shared: false },            // thumb IP
    Span { dofs: &[4, 5], child: 4, parent: HAND_BACK, shared: false }, // index MCP
    Span { dofs: &[6, 7], child: 5, parent: 4, shared: true },          // index PIP + DIP
    Span { dofs: &[8, 9], child: 6, parent: HAND_BACK, shared: false }, // middle MCP
    Span { dofs: &[10, 11], child: 7, parent: 6, shared: true },
    Span { dofs: &[12, 13], child: 8, parent: HAND_BACK, shared: false }, // ring MCP
    Span { dofs: &[14, 15], child: 9, parent: 8, shared: true },
    Span { dofs: &[16, 17], child: 10, parent: HAND_BACK, shared: false }, // pinky MCP
    Span { dofs: &[18, 19], child: 11, parent: 10, shared: true },
];

/// Extrapolate the wrist's position at most this long after the last camera frame; beyond it
/// the position is held.
pub const MAX_EXTRAPOLATION_NS: u64 = 50_000_000;

/// The hand as the glove carries it forward.
#[derive(Debug, Clone, Copy)]
pub struct GloveState {
    pub angles: [f64; NUM_DOFS],
    pub rig_from_wrist: DAffine3,
    /// Host time the state describes.
    pub time_ns: u64,
    /// Capture time of the camera frame the state started from, and the wrist's velocity then
    /// (mm/s; zero without two frames to take it from).
    pub vision_time_ns: u64,
    pub wrist_velocity_mm_s: DVec3,
}

/// The glove's update for one hand model, glove and side.
pub struct GlovePropagator {
    model: HandModel,
    glove: GloveCalibration,
    side: HandSide,
    /// Each shared span's split of its rate between its DoFs (their ranges' shares).
    split: [[f64; 2]; SPANS.len()],
}

impl GlovePropagator {
    pub fn new(model: &HandModel, glove: &GloveCalibration, side: HandSide) -> Self {
        let range = |d: usize| (model.joint_limits[d][1] - model.joint_limits[d][0]).max(1e-6);
        let split = std::array::from_fn(|s| {
            let span = &SPANS[s];
            if span.shared {
                let (a, b) = (range(span.dofs[0]), range(span.dofs[1]));
                [a / (a + b), b / (a + b)]
            } else {
                [1.0, 1.0]
            }
        });
        GlovePropagator { model: model.clone(), glove: glove.clone(), side, split }
    }

    /// Turns `state` forward to `sample`'s time by its angular rates. A sensor that did not
    /// deliver leaves the DoFs it measures (or the wrist's rotation) as they were.
    pub fn step(&self, state: &mut GloveState, sample: &GyroSample) {
        let dt_ns = sample.host_time_ns.saturating_sub(state.time_ns);
        if dt_ns == 0 {
            return;
        }
        let dt = dt_ns as f64 * 1e-9;
        let valid = |i: usize| sample.valid_mask & (1 << i) != 0;
        let frames = self.model.skinning_frames(&state.angles, state.rig_from_wrist, self.side);
        let sensors = self.glove.world_from_sensors(&frames, self.model.hand_scale, self.side);
        let omega: [DVec3; NUM_SENSORS] = std::array::from_fn(|i| sensors[i].matrix3 * sample.gyro[i].as_dvec3());
        let joints = self.model.joint_transforms(&state.angles);
        let mirror = self.side.mirror();
        // A right hand's joints turn about the mirrored axis with the sign flipped (a mirror
        // conjugation reverses the sense of rotation: docs/hand-model.md).
        let sense = match self.side {
            HandSide::Left => 1.0,
            HandSide::Right => -1.0,
        };
        let axis_in_rig = |j: usize| {
            let parent = self.model.joint_parent[j];
            let parent_rotation = if parent == NONE { DMat3::IDENTITY } else { joints[parent as usize].matrix3 };
            (state.rig_from_wrist.matrix3 * mirror * parent_rotation * self.model.joint_axis(j)) * sense
        };
        let mut angles = state.angles;
        for (s, span) in SPANS.iter().enumerate() {
            if !(valid(span.child) && valid(span.parent)) {
                continue;
            }
            let relative = omega[span.child] - omega[span.parent];
            if span.shared {
                let rate = axis_in_rig(span.dofs[0]).dot(relative);
                for (k, &d) in span.dofs.iter().enumerate() {
                    angles[d] += rate * dt * self.split[s][k];
                }
            } else {
                for &d in span.dofs {
                    angles[d] += axis_in_rig(d).dot(relative) * dt;
                }
            }
        }
        self.model.clamp_to_limits(&mut angles);
        state.angles = angles;
        if valid(HAND_BACK) {
            let w = omega[HAND_BACK];
            let turn = DQuat::from_scaled_axis(w * dt);
            state.rig_from_wrist.matrix3 = DMat3::from_quat(turn) * state.rig_from_wrist.matrix3;
        }
        if sample.host_time_ns.saturating_sub(state.vision_time_ns) <= MAX_EXTRAPOLATION_NS {
            state.rig_from_wrist.translation += state.wrist_velocity_mm_s * dt;
        }
        state.time_ns = sample.host_time_ns;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avi_ht_core::hand::default_left_hand;
    use glam::Vec3;

    /// The gyro readings of a hand moving from `a` to `b` (angles, wrist) in `dt`: each sensor's
    /// rotation between the two poses, in its own axes, over the time.
    fn gyros(
        model: &HandModel,
        glove: &GloveCalibration,
        side: HandSide,
        a: (&[f64; NUM_DOFS], DAffine3),
        b: (&[f64; NUM_DOFS], DAffine3),
        dt: f64,
    ) -> [Vec3; NUM_SENSORS] {
        let at = |(angles, wrist): (&[f64; NUM_DOFS], DAffine3)| {
            glove.world_from_sensors(&model.skinning_frames(angles, wrist, side), model.hand_scale, side)
        };
        let (s0, s1) = (at(a), at(b));
        std::array::from_fn(|i| {
            // world_from_sensor(t1) = exp(w dt) world_from_sensor(t0); body rate = R0^T w.
            let delta = DQuat::from_mat3(&(s1[i].matrix3 * s0[i].matrix3.transpose()));
            let world_rate = delta.to_scaled_axis() / dt;
            (s0[i].matrix3.transpose() * world_rate).as_vec3()
        })
    }

    /// A hand whose index PIP, middle MCP and thumb IP flex while the wrist turns: the glove
    /// update recovers each joint's motion and the wrist's turn from the readings alone.
    #[test]
    fn joint_and_wrist_rates_are_recovered_from_the_gyros() {
        let model = default_left_hand().scaled(1.05);
        for side in [HandSide::Left, HandSide::Right] {
            let glove = GloveCalibration::default_for(&model);
            let propagator = GlovePropagator::new(&model, &glove, side);
            let a = model.neutral_pose();
            let mut b = a;
            b[3] += 0.02; // thumb IP
            b[9] += 0.03; // middle MCP flexion
            b[8] += 0.01; // middle MCP abduction
            b[14] += 0.02; // ring PIP (shared with DIP)
            let wrist_a = DAffine3::from_rotation_translation(
                DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 0.2),
                DVec3::new(50.0, -150.0, -300.0),
            );
            let turn = DQuat::from_scaled_axis(DVec3::new(0.01, 0.02, -0.015));
            let wrist_b =
                DAffine3 { matrix3: DMat3::from_quat(turn) * wrist_a.matrix3, translation: wrist_a.translation };
            let dt = 0.005;
            let gyro = gyros(&model, &glove, side, (&a, wrist_a), (&b, wrist_b), dt);
            let mut state = GloveState {
                angles: a,
                rig_from_wrist: wrist_a,
                time_ns: 1_000_000_000,
                vision_time_ns: 1_000_000_000,
                wrist_velocity_mm_s: DVec3::new(100.0, 0.0, 0.0),
            };
            let sample = GyroSample { host_time_ns: 1_005_000_000, gyro: &gyro, valid_mask: 0xFFF };
            propagator.step(&mut state, &sample);
            for (d, want) in [(3, 0.02), (9, 0.03), (8, 0.01)] {
                let got = state.angles[d] - a[d];
                assert!((got - want).abs() < 0.002, "{side:?} DoF {d}: {got} for {want}");
            }
            // Ring PIP + DIP together moved 0.02 (all of it was the PIP), shared by their ranges.
            let together = (state.angles[14] - a[14]) + (state.angles[15] - a[15]);
            assert!((together - 0.02).abs() < 0.002, "{side:?}: PIP + DIP {together}");
            // The other DoFs stayed.
            for d in [0, 2, 5, 6, 10, 17] {
                assert!((state.angles[d] - a[d]).abs() < 0.002, "{side:?} DoF {d} moved {}", state.angles[d] - a[d]);
            }
            let got = DQuat::from_mat3(&state.rig_from_wrist.matrix3);
            let want = DQuat::from_mat3(&wrist_b.matrix3);
            assert!(got.angle_between(want) < 1e-4, "{side:?}: wrist off by {} rad", got.angle_between(want));
            assert!((state.rig_from_wrist.translation.x - 50.5).abs() < 1e-9, "5 ms at 100 mm/s");
        }
    }

    /// A sensor that did not deliver leaves its DoFs; past the extrapolation limit the wrist's
    /// position is held.
    #[test]
    fn a_missing_sensor_holds_its_joints_and_old_vision_holds_the_position() {
        let model = default_left_hand();
        let glove = GloveCalibration::default_for(&model);
        let propagator = GlovePropagator::new(&model, &glove, HandSide::Left);
        let a = model.neutral_pose();
        let mut b = a;
        b[5] += 0.05;
        let gyro = gyros(&model, &glove, HandSide::Left, (&a, DAffine3::IDENTITY), (&b, DAffine3::IDENTITY), 0.005);
        let t0 = 2_000_000_000;
        let mut state = GloveState {
            angles: a,
            rig_from_wrist: DAffine3::IDENTITY,
            time_ns: t0 + MAX_EXTRAPOLATION_NS,
            vision_time_ns: t0,
            wrist_velocity_mm_s: DVec3::new(0.0, 200.0, 0.0),
        };
        // Sensor 4 (index proximal) missing.
        let sample = GyroSample {
            host_time_ns: t0 + MAX_EXTRAPOLATION_NS + 5_000_000,
            gyro: &gyro,
            valid_mask: 0xFFF & !(1 << 4),
        };
        propagator.step(&mut state, &sample);
        assert_eq!(state.angles[5], a[5]);
        assert_eq!(state.rig_from_wrist.translation, DVec3::ZERO);
    }
}
