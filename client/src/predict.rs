//! The hand at a requested time: OpenXR joints predicted from the newest poses to an instant
//! (`xrLocateHandJointsEXT` asks for the display time), bounded by a horizon, optionally
//! smoothed with a One Euro filter (Casiez et al., CHI 2012). Contract: `docs/openxr.md`,
//! "Prediction".
//!
//! Feed it every pose read (`push`), ask it for an instant (`predict`). Each joint moves on with
//! the velocity of its last two poses (positions linearly, orientations about their angular
//! velocity). Past the horizon the joints stop where the horizon put them and the result says so
//! (`beyond_horizon`, and no joint is "tracked").

use crate::openxr::{
    self, HandJointLocation, HandJointVelocity, XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT,
    XR_SPACE_LOCATION_POSITION_TRACKED_BIT, XR_SPACE_VELOCITY_LINEAR_VALID_BIT,
};
use crate::payload::{HandPose, NUM_XR_JOINTS};

/// The default horizon: 50 ms, about what a headset predicts its own display ahead.
pub const DEFAULT_HORIZON_NS: u64 = 50_000_000;

/// Velocities come from the newest pose and the newest one at least this much older: a camera
/// frame's period. With glove-rate poses 5 ms apart, a camera frame's correction lands within one
/// sample and would read as a jump of metres per second.
pub const VELOCITY_BASELINE_NS: u64 = 16_000_000;

/// Poses kept for the baseline (glove-rate poses: 4 per camera frame).
const KEPT: usize = 8;

/// One Euro filter settings: the cutoff at rest (Hz), how fast it opens with speed (per m/s),
/// and the cutoff of the speed estimate itself (Hz).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuro {
    pub min_cutoff_hz: f64,
    pub beta: f64,
    pub derivative_cutoff_hz: f64,
}

impl Default for OneEuro {
    /// Settings for hand joints in metres: 1 Hz at rest (jitter of a still hand is removed),
    /// opening quickly with speed so that a moving hand does not lag.
    fn default() -> Self {
        OneEuro { min_cutoff_hz: 1.0, beta: 20.0, derivative_cutoff_hz: 1.0 }
    }
}

/// What `predict` gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// OpenXR's `isActive`: the newest pose has a hand.
    pub is_active: bool,
    pub joints: [HandJointLocation; NUM_XR_JOINTS],
    pub velocities: [HandJointVelocity; NUM_XR_JOINTS],
    /// The instant asked for was more than the horizon after the newest pose: the joints are
    /// where the horizon put them, and none is marked tracked.
    pub beyond_horizon: bool,
    /// The newest pose's instant (`capture_time_ns`) the prediction started from.
    pub from_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Smoothed {
    time_ns: u64,
    position: [[f64; 3]; NUM_XR_JOINTS],
    speed: [f64; NUM_XR_JOINTS],
}

pub struct Predictor {
    horizon_ns: u64,
    filter: Option<OneEuro>,
    newest: Option<HandPose>,
    /// The poses before the newest, newest first (a ring of `KEPT`).
    before: [Option<HandPose>; KEPT],
    smoothed: Option<Smoothed>,
}

fn alpha(cutoff_hz: f64, dt_s: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
    1.0 / (1.0 + tau / dt_s)
}

impl Predictor {
    /// A predictor that extrapolates at most `horizon_ns` past the newest pose.
    pub fn new(horizon_ns: u64) -> Self {
        Predictor { horizon_ns, filter: None, newest: None, before: [None; KEPT], smoothed: None }
    }

    /// Smooths the joints' positions with a One Euro filter as poses come.
    pub fn with_one_euro(mut self, filter: OneEuro) -> Self {
        self.filter = Some(filter);
        self
    }

    /// The next pose of this hand, in the order read. One older than the newest is ignored.
    pub fn push(&mut self, pose: &HandPose) {
        if self.newest.is_some_and(|n| pose.capture_time_ns <= n.capture_time_ns) {
            return;
        }
        self.before.rotate_right(1);
        self.before[0] = self.newest;
        self.newest = Some(*pose);
        if let Some(f) = self.filter {
            self.smooth(f, pose);
        }
    }

    fn smooth(&mut self, f: OneEuro, pose: &HandPose) {
        let raw: [[f64; 3]; NUM_XR_JOINTS] =
            std::array::from_fn(|j| pose.xr_joint_position_mm[j].map(|v| f64::from(v) * 1e-3));
        let Some(prev) =
            self.smoothed.filter(|s| pose.capture_time_ns > s.time_ns && pose.has(crate::status::HAND_PRESENT))
        else {
            self.smoothed =
                Some(Smoothed { time_ns: pose.capture_time_ns, position: raw, speed: [0.0; NUM_XR_JOINTS] });
            return;
        };
        let dt = (pose.capture_time_ns - prev.time_ns) as f64 * 1e-9;
        let mut next = Smoothed { time_ns: pose.capture_time_ns, ..prev };
        for j in 0..NUM_XR_JOINTS {
            let d: f64 = (0..3).map(|k| (raw[j][k] - prev.position[j][k]).powi(2)).sum::<f64>().sqrt() / dt;
            let ad = alpha(f.derivative_cutoff_hz, dt);
            next.speed[j] = prev.speed[j] + ad * (d - prev.speed[j]);
            let a = alpha(f.min_cutoff_hz + f.beta * next.speed[j], dt);
            for k in 0..3 {
                next.position[j][k] = prev.position[j][k] + a * (raw[j][k] - prev.position[j][k]);
            }
        }
        self.smoothed = Some(next);
    }

    /// The joints at `at_ns` (host CLOCK_MONOTONIC), from the newest pose pushed; None before
    /// the first. An instant before the newest pose gets it unchanged.
    pub fn predict(&self, at_ns: u64) -> Option<Prediction> {
        let newest = self.newest?;
        let mut locations = openxr::joint_locations(&newest);
        // The newest pose at least the baseline older, else the oldest kept.
        let base = self
            .before
            .iter()
            .flatten()
            .find(|b| newest.capture_time_ns - b.capture_time_ns >= VELOCITY_BASELINE_NS)
            .or_else(|| self.before.iter().flatten().last());
        let velocities = match base {
            Some(before) => openxr::joint_velocities(before, &newest),
            None => [HandJointVelocity::default(); NUM_XR_JOINTS],
        };
        if let Some(s) = self.smoothed.filter(|s| s.time_ns == newest.capture_time_ns) {
            for (j, joint) in locations.joints.iter_mut().enumerate() {
                joint.pose.position = s.position[j].map(|v| v as f32);
            }
        }
        let ahead_ns = at_ns.saturating_sub(newest.capture_time_ns);
        let beyond_horizon = ahead_ns > self.horizon_ns;
        let dt = ahead_ns.min(self.horizon_ns) as f64 * 1e-9;
        for (joint, v) in locations.joints.iter_mut().zip(&velocities) {
            if v.velocity_flags & XR_SPACE_VELOCITY_LINEAR_VALID_BIT != 0 {
                for k in 0..3 {
                    joint.pose.position[k] += (f64::from(v.linear_velocity[k]) * dt) as f32;
                }
                joint.pose.orientation = turned(joint.pose.orientation, v.angular_velocity, dt);
            }
            if beyond_horizon {
                joint.location_flags &=
                    !(XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT | XR_SPACE_LOCATION_POSITION_TRACKED_BIT);
            }
        }
        Some(Prediction {
            is_active: locations.is_active,
            joints: locations.joints,
            velocities,
            beyond_horizon,
            from_ns: newest.capture_time_ns,
        })
    }
}

/// `q` turned by the angular velocity `w` (rad/s, the frame `q` maps into) for `dt` s.
fn turned(q: [f32; 4], w: [f32; 3], dt: f64) -> [f32; 4] {
    let r = w.map(|v| f64::from(v) * dt);
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if angle < 1e-12 {
        return q;
    }
    let (s, c) = ((angle / 2.0).sin() / angle, (angle / 2.0).cos());
    let out = openxr::quat_mul([r[0] * s, r[1] * s, r[2] * s, c], q.map(f64::from));
    let n = out.iter().map(|v| v * v).sum::<f64>().sqrt();
    out.map(|v| (v / n) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::status;

    fn pose(t_ns: u64, x_mm: f32) -> HandPose {
        let mut p = HandPose::empty();
        p.capture_time_ns = t_ns;
        p.status = status::HAND_PRESENT | status::WRIST_VALID | status::FINGERS_VALID;
        for j in 0..NUM_XR_JOINTS {
            p.xr_joint_position_mm[j] = [x_mm + j as f32, 0.0, -300.0];
            p.xr_joint_radius_mm[j] = 10.0;
        }
        p
    }

    #[test]
    fn a_hand_moving_steadily_is_where_it_will_be() {
        let mut p = Predictor::new(DEFAULT_HORIZON_NS);
        assert!(p.predict(0).is_none());
        let t0 = 1_000_000_000;
        p.push(&pose(t0, 0.0));
        p.push(&pose(t0 + 10_000_000, 10.0)); // 1 m/s along x
        let at = p.predict(t0 + 30_000_000).unwrap(); // 20 ms past the newest
        assert!(at.is_active && !at.beyond_horizon);
        assert!((at.joints[0].pose.position[0] - 0.030).abs() < 1e-6, "{:?}", at.joints[0].pose.position);
        assert_eq!(at.joints[0].location_flags, 0xF);
        assert_eq!(at.velocities[0].velocity_flags, 0x3);
        // Past the horizon: stopped at it, and no longer "tracked".
        let far = p.predict(t0 + 10_000_000 + 200_000_000).unwrap();
        assert!(far.beyond_horizon);
        assert!((far.joints[0].pose.position[0] - 0.060).abs() < 1e-6);
        assert_eq!(far.joints[0].location_flags, 0x3);
        // An instant before the newest pose: the newest pose.
        let back = p.predict(t0).unwrap();
        assert!((back.joints[0].pose.position[0] - 0.010).abs() < 1e-6);
        // A pose older than the newest is ignored.
        p.push(&pose(t0 + 5_000_000, 99.0));
        assert_eq!(p.predict(t0 + 10_000_000).unwrap().from_ns, t0 + 10_000_000);
    }

    /// Glove-rate poses 5 ms apart: the velocity spans a camera frame's period, so a correction
    /// that lands in one sample is not extrapolated as a jump.
    #[test]
    fn the_velocity_spans_a_frame_period_not_one_sample() {
        let mut p = Predictor::new(DEFAULT_HORIZON_NS);
        let t0 = 1_000_000_000;
        for k in 0..4 {
            p.push(&pose(t0 + k * 5_000_000, 0.0)); // held
        }
        p.push(&pose(t0 + 20_000_000, 4.0)); // a 4-mm correction in one 5-ms step
        let at = p.predict(t0 + 40_000_000).unwrap();
        // Over the 20 ms back to the first pose: 0.2 m/s, so 4 mm more in 20 ms (not 16 mm).
        assert!((at.joints[0].pose.position[0] - 0.008).abs() < 1e-6, "{:?}", at.joints[0].pose.position);
    }

    #[test]
    fn orientations_turn_with_their_angular_velocity() {
        let mut p = Predictor::new(DEFAULT_HORIZON_NS);
        let t0 = 1_000_000_000;
        let mut a = pose(t0, 0.0);
        let mut b = pose(t0 + 10_000_000, 0.0);
        let h = 0.005f32; // 0.01 rad about +z in 10 ms: 1 rad/s
        a.xr_joint_rotation_xyzw[3] = [0.0, 0.0, 0.0, 1.0];
        b.xr_joint_rotation_xyzw[3] = [0.0, 0.0, h.sin(), h.cos()];
        p.push(&a);
        p.push(&b);
        let q = p.predict(t0 + 30_000_000).unwrap().joints[3].pose.orientation; // 0.03 rad in all
        let angle = 2.0 * q[2].atan2(q[3]);
        assert!((angle - 0.03).abs() < 1e-4, "{angle}");
    }

    /// The One Euro filter takes the jitter off a still hand and lets a moving one through.
    #[test]
    fn one_euro_smooths_a_still_hand_and_follows_a_moving_one() {
        let jitter = |k: u64| if k % 2 == 0 { 1.0 } else { -1.0 }; // +-1 mm each frame
        let mut raw = Predictor::new(DEFAULT_HORIZON_NS);
        let mut smooth = Predictor::new(DEFAULT_HORIZON_NS).with_one_euro(OneEuro::default());
        let t0 = 1_000_000_000;
        let period = 16_666_667;
        let (mut raw_spread, mut smooth_spread) = (0.0f64, 0.0f64);
        for k in 0..120 {
            let p = pose(t0 + k * period, jitter(k));
            raw.push(&p);
            smooth.push(&p);
            if k >= 60 {
                let at = t0 + k * period;
                raw_spread = raw_spread.max(f64::from(raw.predict(at).unwrap().joints[0].pose.position[0]).abs());
                smooth_spread =
                    smooth_spread.max(f64::from(smooth.predict(at).unwrap().joints[0].pose.position[0]).abs());
            }
        }
        assert!(smooth_spread < raw_spread / 4.0, "still: {smooth_spread} m against {raw_spread} m");
        // Moving at 1 m/s: the speed opens the filter, so the joint lags by millimetres, where
        // the same cutoff without it (beta 0) lags by a tenth of a metre.
        let lag = |filter: OneEuro| {
            let mut moving = Predictor::new(DEFAULT_HORIZON_NS).with_one_euro(filter);
            for k in 0..60 {
                moving.push(&pose(t0 + k * period, k as f32 * 16.666_667));
            }
            59.0 * 0.016_666_667 - f64::from(moving.predict(t0 + 59 * period).unwrap().joints[0].pose.position[0])
        };
        let with_speed = lag(OneEuro::default());
        let without = lag(OneEuro { beta: 0.0, ..OneEuro::default() });
        assert!(with_speed > 0.0 && with_speed < 0.010, "lag {with_speed} m");
        assert!(without > 0.1, "lag without the speed term {without} m");
    }
}
