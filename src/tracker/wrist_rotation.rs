//! The wrist's rotation from frame to frame: the last frame's rotation turned forward by the
//! glove's hand-back gyro (and back by the head's own turn, which the inertial gyro does not
//! see), then pulled a share of the way to the pose model's answer for the new frame: a
//! complementary filter (`docs/daemon.md`, `tracking.wrist_rotation_gain`).
//!
//! Why: the fused model's wrist rotation is its largest error through the loop (the fingers
//! with the true wrist are ~2 mm off, the landmarks with its wrist ~15 mm, BENCHMARKS.md), and
//! an error on one frame turns the next frame's crops. The gyro is precise over a frame; vision
//! keeps the heading and removes the gyro's drift.

use glam::{DMat3, DQuat, DVec3};

use avi_ht_core::features::GyroSample;
use avi_ht_core::glove::HAND_BACK;

/// A gap longer than this between two frames (or in the gyro samples) leaves nothing to carry
/// forward: the vision rotation is taken as it is.
pub const MAX_CARRY_NS: u64 = 100_000_000;

/// The gyro must cover the time between the two frames: no gap between its samples (or from
/// the last frame to the first) longer than this (5 samples at 200 Hz), and its last sample at
/// most `MAX_UNCOVERED_NS` before the frame; else nothing is carried.
pub const MAX_SAMPLE_GAP_NS: u64 = 25_000_000;
pub const MAX_UNCOVERED_NS: u64 = 10_000_000;

/// What the filter carries from the last frame.
#[derive(Debug, Clone, Copy)]
struct Carried {
    rig_from_wrist: DMat3,
    time_ns: u64,
    world_from_rig: Option<DMat3>,
}

/// The filter's state: the last frame's filtered rotation, if any.
#[derive(Debug, Clone, Default)]
pub struct WristRotationFilter {
    carried: Option<Carried>,
}

impl WristRotationFilter {
    /// Forget the last frame (a loss, a re-acquisition, a gap): the next update takes vision's.
    pub fn reset(&mut self) {
        self.carried = None;
    }

    /// The time of the last frame carried, if any (the gyro samples after it are the next
    /// update's).
    pub fn carried_since_ns(&self) -> Option<u64> {
        self.carried.map(|c| c.time_ns)
    }

    /// The rotation for a frame at `time_ns` (the glove's clock as the IMU window reads it):
    /// the last one turned by `samples` (the gyro samples after the last frame up to this one,
    /// oldest first) and by the head's turn, then moved `gain` of the way (0..1, a slerp) to
    /// `vision`. `wrist_from_back`: the hand-back sensor's axes in the wrist frame. Falls back
    /// to `vision` alone when there is no last frame, a gap, or a hand-back sample missing.
    pub fn update<'a>(
        &mut self,
        vision: DMat3,
        time_ns: u64,
        world_from_rig: Option<DMat3>,
        samples: impl Iterator<Item = GyroSample<'a>>,
        wrist_from_back: DMat3,
        gain: f64,
    ) -> DMat3 {
        let filtered = match self.carried {
            Some(last) if gain < 1.0 => {
                carry(&last, time_ns, world_from_rig, samples, wrist_from_back).map(|predicted| {
                    let from = DQuat::from_mat3(&predicted).normalize();
                    let to = DQuat::from_mat3(&vision).normalize();
                    DMat3::from_quat(from.slerp(to, gain.clamp(0.0, 1.0)).normalize())
                })
            }
            _ => None,
        };
        let rotation = filtered.unwrap_or(vision);
        self.carried = Some(Carried { rig_from_wrist: rotation, time_ns, world_from_rig });
        rotation
    }
}

/// `last`'s rotation at `time_ns`, or None when it cannot be carried that far.
fn carry<'a>(
    last: &Carried,
    time_ns: u64,
    world_from_rig: Option<DMat3>,
    samples: impl Iterator<Item = GyroSample<'a>>,
    wrist_from_back: DMat3,
) -> Option<DMat3> {
    if time_ns <= last.time_ns || time_ns - last.time_ns > MAX_CARRY_NS {
        return None;
    }
    let mut rotation = last.rig_from_wrist;
    let mut at = last.time_ns;
    for sample in samples {
        if sample.host_time_ns <= at {
            continue;
        }
        if sample.valid_mask & (1 << HAND_BACK) == 0 || sample.host_time_ns - at > MAX_SAMPLE_GAP_NS {
            return None;
        }
        let dt = (sample.host_time_ns.min(time_ns) - at) as f64 * 1e-9;
        // The gyro's rate in the rig frame of the last frame (an inertial rate: the head's turn
        // is taken out below).
        let rate: DVec3 = rotation * wrist_from_back * sample.gyro[HAND_BACK].as_dvec3();
        rotation = DMat3::from_quat(DQuat::from_scaled_axis(rate * dt)) * rotation;
        at = sample.host_time_ns;
        if at >= time_ns {
            break;
        }
    }
    if time_ns - at > MAX_UNCOVERED_NS {
        return None; // the gyro stopped before the frame: a gap, not a rotation
    }
    // The rig turned with the head: rig_now_from_rig_then = rig_now_from_world world_from_rig_then.
    if let (Some(then), Some(now)) = (last.world_from_rig, world_from_rig) {
        rotation = now.transpose() * then * rotation;
    }
    Some(rotation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn samples(gyro: &[Vec3; 12], times: &[u64], mask: u16) -> Vec<(u64, [Vec3; 12], u16)> {
        times.iter().map(|&t| (t, *gyro, mask)).collect()
    }

    fn as_samples(v: &[(u64, [Vec3; 12], u16)]) -> impl Iterator<Item = GyroSample<'_>> {
        v.iter().map(|(t, g, m)| GyroSample { host_time_ns: *t, gyro: g, valid_mask: *m })
    }

    fn angle(a: DMat3, b: DMat3) -> f64 {
        DQuat::from_mat3(&a).angle_between(DQuat::from_mat3(&b))
    }

    /// A wrist turning at a constant rate, the head turning too: with gain 0 the filter follows
    /// the gyro and the head exactly; with gain 1 it is vision's; in between, in between.
    #[test]
    fn the_gyro_and_the_head_turn_carry_the_rotation_and_the_gain_pulls_to_vision() {
        let wrist_from_back = DMat3::from_euler(glam::EulerRot::XYZ, 1.2, -0.3, 0.4);
        let start = DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.8, 2.0);
        let head_then = DMat3::from_rotation_y(0.1);
        let head_now = DMat3::from_rotation_y(0.1 + 0.02);
        // 2 rad/s about a fixed world axis, in the rig of the first frame, for 15 ms.
        let rate_in_rig = DVec3::new(0.0, 2.0, 0.0);
        let gyro_back = (start * wrist_from_back).transpose() * rate_in_rig; // at the start
        let mut gyro = [Vec3::ZERO; 12];
        gyro[HAND_BACK] = gyro_back.as_vec3();
        let t0 = 1_000_000_000;
        let times: Vec<u64> = (1..=3).map(|k| t0 + k * 5_000_000).collect();
        let s = samples(&gyro, &times, 0xFFF);
        let t1 = t0 + 15_000_000;
        // A body rate constant in the body frame: the sensor reads the same every sample.
        let turned = DMat3::from_quat(DQuat::from_scaled_axis(rate_in_rig * 0.015)) * start;
        let truth = head_now.transpose() * head_then * turned;

        let mut filter = WristRotationFilter::default();
        filter.update(start, t0, Some(head_then), as_samples(&[]), wrist_from_back, 0.0);
        let carried = filter.update(DMat3::IDENTITY, t1, Some(head_now), as_samples(&s), wrist_from_back, 0.0);
        assert!(angle(carried, truth) < 1e-6, "off by {} rad", angle(carried, truth));

        let vision = truth * DMat3::from_rotation_z(0.1);
        let mut filter = WristRotationFilter::default();
        filter.update(start, t0, Some(head_then), as_samples(&[]), wrist_from_back, 0.3);
        let mixed = filter.update(vision, t1, Some(head_now), as_samples(&s), wrist_from_back, 0.3);
        assert!((angle(mixed, truth) - 0.03).abs() < 1e-6, "30% of the way: {}", angle(mixed, truth));
        assert!((angle(mixed, vision) - 0.07).abs() < 1e-6);

        let mut filter = WristRotationFilter::default();
        filter.update(start, t0, Some(head_then), as_samples(&[]), wrist_from_back, 1.0);
        assert_eq!(filter.update(vision, t1, Some(head_now), as_samples(&s), wrist_from_back, 1.0), vision);
    }

    /// Nothing to carry: the first frame, after a reset, a gap, a missing hand-back sample, or
    /// time going backwards: vision's rotation as it is.
    #[test]
    fn without_a_usable_last_frame_or_gyro_the_rotation_is_visions() {
        let wrist_from_back = DMat3::IDENTITY;
        let mut gyro = [Vec3::ZERO; 12];
        gyro[HAND_BACK] = Vec3::new(0.0, 0.0, 5.0);
        let t0 = 1_000_000_000;
        let vision = DMat3::from_rotation_x(0.7);
        let ok = samples(&gyro, &[t0 + 5_000_000, t0 + 10_000_000, t0 + 15_000_000], 0xFFF);
        let no_back = samples(&gyro, &[t0 + 5_000_000, t0 + 10_000_000, t0 + 15_000_000], 0xFFF & !(1 << HAND_BACK));
        let holed = samples(&gyro, &[t0 + 5_000_000, t0 + 35_000_000, t0 + 40_000_000], 0xFFF);
        let cases: [(&str, u64, &[(u64, [Vec3; 12], u16)], bool); 6] = [
            ("gap", t0 + MAX_CARRY_NS + 1, &ok, false),
            ("a hole in the gyro's samples", t0 + 40_000_000, &holed, false),
            ("the gyro ends long before the frame", t0 + 30_000_000, &ok, false),
            ("hand back missing", t0 + 15_000_000, &no_back, false),
            ("no samples", t0 + 15_000_000, &[], false),
            ("backwards", t0 - 1, &ok, false),
        ];
        for (what, t1, s, _) in cases {
            let mut filter = WristRotationFilter::default();
            filter.update(DMat3::IDENTITY, t0, None, as_samples(&[]), wrist_from_back, 0.2);
            assert_eq!(filter.update(vision, t1, None, as_samples(s), wrist_from_back, 0.2), vision, "{what}");
        }
        let mut filter = WristRotationFilter::default();
        filter.update(DMat3::IDENTITY, t0, None, as_samples(&[]), wrist_from_back, 0.2);
        filter.reset();
        assert_eq!(filter.update(vision, t0 + 15_000_000, None, as_samples(&ok), wrist_from_back, 0.2), vision);
        // A working control: the same samples carried do move it away from vision.
        let mut filter = WristRotationFilter::default();
        filter.update(DMat3::IDENTITY, t0, None, as_samples(&[]), wrist_from_back, 0.2);
        assert!(
            angle(filter.update(vision, t0 + 15_000_000, None, as_samples(&ok), wrist_from_back, 0.2), vision) > 0.1
        );
    }
}
