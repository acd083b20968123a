//! The headset's own tracking runtime, as the daemon would query it: `world_from_rig` in a
//! gravity-aligned world at a fixed rate, with the slowly varying errors of visual-inertial
//! head tracking (a tilt error of a few tenths of a degree, heading drift, millimetres of
//! position error) and a small delivery latency. Error model: `docs/simulator.md`.

use glam::{DAffine3, DMat3, DVec3};

use super::clock::DeviceClock;
use super::motion::{Motion, SmoothNoise};
use avi_ht_core::recording::HeadPoseMessage;
use avi_ht_core::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadTrackerSpec {
    pub rate_hz: f64,
    /// From the pose's instant to its arrival on the host: fixed part and mean of an
    /// exponential part, s.
    pub latency_s: f64,
    pub latency_jitter_mean_s: f64,
    /// Scale of the slowly varying errors (band-limited noise amplitude): tilt about the two
    /// horizontal axes, heading, position.
    pub tilt_error_deg: f64,
    pub heading_error_deg: f64,
    pub position_error_mm: f64,
}

impl Default for HeadTrackerSpec {
    /// A visual-inertial headset tracker: gravity is what it knows best (tilt errors well under
    /// a degree); heading and position drift more.
    fn default() -> Self {
        HeadTrackerSpec {
            rate_hz: 200.0,
            latency_s: 2.0e-3,
            latency_jitter_mean_s: 0.2e-3,
            tilt_error_deg: 0.3,
            heading_error_deg: 1.0,
            position_error_mm: 2.0,
        }
    }
}

/// A head pose as the host received it.
#[derive(Debug, Clone, Copy)]
pub struct TimedHeadPose {
    pub arrival_ns: u64,
    pub pose: HeadPoseMessage,
}

/// Every head-tracker pose of a session (`duration_s` long), in arrival order.
pub fn head_poses(
    spec: &HeadTrackerSpec,
    motion: &Motion,
    clock: &DeviceClock,
    rng: &Rng,
    duration_s: f64,
) -> Vec<TimedHeadPose> {
    let mut r = rng.fork("head-tracker");
    let [tilt_x, tilt_z, heading] = std::array::from_fn(|i| {
        SmoothNoise::new(
            &mut r,
            if i < 2 { spec.tilt_error_deg } else { spec.heading_error_deg }.to_radians(),
            0.01,
            0.2,
        )
    });
    let position: [SmoothNoise; 3] =
        std::array::from_fn(|_| SmoothNoise::new(&mut r, spec.position_error_mm, 0.02, 0.5));
    let period = 1.0 / spec.rate_hz;
    let phase = r.uniform() * period;
    let mut out = Vec::with_capacity((duration_s * spec.rate_hz) as usize + 2);
    for k in 0.. {
        let t = phase + k as f64 * period;
        if t > duration_s {
            break;
        }
        let truth = motion.state_at(t).world_from_rig;
        // Errors act in the world: a tilted gravity estimate, a turned heading.
        let error = DMat3::from_rotation_x(tilt_x.at(t))
            * DMat3::from_rotation_z(tilt_z.at(t))
            * DMat3::from_rotation_y(heading.at(t));
        let offset = DVec3::new(position[0].at(t), position[1].at(t), position[2].at(t));
        let tracked = DAffine3::from_mat3_translation(error * truth.matrix3, truth.translation + offset);
        let arrival = t + spec.latency_s + r.exponential(spec.latency_jitter_mean_s);
        out.push(TimedHeadPose {
            arrival_ns: clock.host_ns(arrival),
            pose: HeadPoseMessage::from_world_from_rig(clock.host_ns(t), tracked, true),
        });
    }
    out.sort_by_key(|p| p.arrival_ns);
    out
}
