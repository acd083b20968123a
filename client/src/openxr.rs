//! A pose as OpenXR hand joints (`XR_EXT_hand_tracking`): 26 joint locations in metres with radii
//! and location flags, and their velocities from two poses. The structs have the layout of
//! OpenXR's `XrHandJointLocationEXT` and `XrHandJointVelocityEXT`, so an engine copies them into
//! its own arrays as they are. Contract: `docs/openxr.md`.
//!
//! The joints come from the daemon (the hand model's forward kinematics, in the pose's
//! `xr_joint_*` fields); here they only change units and get their flags. The space they are in
//! is the rig (headset) frame, which has OpenXR's axes (x right, y up, z back): an engine that
//! tracks the headset in a reference space multiplies by its head pose at `capture_time_ns`.

use crate::payload::{HandPose, NUM_XR_JOINTS, status};

/// `XrSpaceLocationFlags` bits.
pub const XR_SPACE_LOCATION_ORIENTATION_VALID_BIT: u64 = 0x1;
pub const XR_SPACE_LOCATION_POSITION_VALID_BIT: u64 = 0x2;
pub const XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT: u64 = 0x4;
pub const XR_SPACE_LOCATION_POSITION_TRACKED_BIT: u64 = 0x8;
/// `XrSpaceVelocityFlags` bits.
pub const XR_SPACE_VELOCITY_LINEAR_VALID_BIT: u64 = 0x1;
pub const XR_SPACE_VELOCITY_ANGULAR_VALID_BIT: u64 = 0x2;

/// Velocities are given only for two poses at most this far apart (6 camera frames at 60 Hz):
/// across a longer gap the difference says little about the motion at either end.
pub const MAX_VELOCITY_SPAN_NS: u64 = 100_000_000;

/// `XrPosef`: orientation (x, y, z, w), then position (m).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct XrPosef {
    pub orientation: [f32; 4],
    pub position: [f32; 3],
}

/// `XrHandJointLocationEXT`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct HandJointLocation {
    pub location_flags: u64,
    pub pose: XrPosef,
    /// m.
    pub radius: f32,
}

/// `XrHandJointVelocityEXT`: m/s and rad/s, in the rig frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct HandJointVelocity {
    pub velocity_flags: u64,
    pub linear_velocity: [f32; 3],
    pub angular_velocity: [f32; 3],
}

/// What `xrLocateHandJointsEXT` returns: whether the hand is tracked at all, and its joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandJointLocations {
    /// The pose says a hand is there (`HAND_PRESENT`). When false every joint's flags are 0, as
    /// OpenXR asks: hide the hand.
    pub is_active: bool,
    pub joints: [HandJointLocation; NUM_XR_JOINTS],
}

/// Joints that move with the wrist alone (palm, wrist, the four long metacarpals): tracked when
/// the wrist was measured this frame. The others also need the fingers.
const WRIST_RIGID: [usize; 6] = [0, 1, 6, 11, 16, 21];

/// The pose's joints in metres, with flags from its status bits (`docs/openxr.md`).
pub fn joint_locations(pose: &HandPose) -> HandJointLocations {
    let is_active = pose.has(status::HAND_PRESENT);
    let wrist = pose.has(status::WRIST_VALID);
    let fingers = wrist && pose.has(status::FINGERS_VALID);
    let valid = XR_SPACE_LOCATION_ORIENTATION_VALID_BIT | XR_SPACE_LOCATION_POSITION_VALID_BIT;
    let tracked = XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT | XR_SPACE_LOCATION_POSITION_TRACKED_BIT;
    let joints = std::array::from_fn(|j| {
        let is_tracked = if WRIST_RIGID.contains(&j) { wrist } else { fingers };
        let location_flags = match (is_active, is_tracked) {
            (false, _) => 0,
            (true, false) => valid,
            (true, true) => valid | tracked,
        };
        HandJointLocation {
            location_flags,
            pose: XrPosef {
                orientation: pose.xr_joint_rotation_xyzw[j],
                position: pose.xr_joint_position_mm[j].map(|v| v * 1e-3),
            },
            radius: pose.xr_joint_radius_mm[j] * 1e-3,
        }
    });
    HandJointLocations { is_active, joints }
}

/// Each joint's velocity between two poses of one hand (`earlier` captured before `later`):
/// the difference over the capture times, angular velocity in the rig frame. Flags are 0 (no
/// velocity) unless both poses have a hand and lie within [`MAX_VELOCITY_SPAN_NS`].
pub fn joint_velocities(earlier: &HandPose, later: &HandPose) -> [HandJointVelocity; NUM_XR_JOINTS] {
    let span_ns = later.capture_time_ns.checked_sub(earlier.capture_time_ns).unwrap_or(0);
    let usable = earlier.has(status::HAND_PRESENT)
        && later.has(status::HAND_PRESENT)
        && earlier.hand_side == later.hand_side
        && span_ns > 0
        && span_ns <= MAX_VELOCITY_SPAN_NS;
    if !usable {
        return [HandJointVelocity::default(); NUM_XR_JOINTS];
    }
    let dt = span_ns as f64 * 1e-9;
    std::array::from_fn(|j| {
        let (p0, p1) = (earlier.xr_joint_position_mm[j], later.xr_joint_position_mm[j]);
        let linear_velocity = std::array::from_fn(|k| ((p1[k] as f64 - p0[k] as f64) * 1e-3 / dt) as f32);
        let rotation = rotation_vector(earlier.xr_joint_rotation_xyzw[j], later.xr_joint_rotation_xyzw[j]);
        HandJointVelocity {
            velocity_flags: XR_SPACE_VELOCITY_LINEAR_VALID_BIT | XR_SPACE_VELOCITY_ANGULAR_VALID_BIT,
            linear_velocity,
            angular_velocity: rotation.map(|r| (r / dt) as f32),
        }
    })
}

/// The rotation vector (axis times angle, rad, the shorter way) that turns `from` into `to`,
/// both x, y, z, w, in the frame they are expressed in: `to = exp(v) * from`.
fn rotation_vector(from: [f32; 4], to: [f32; 4]) -> [f64; 3] {
    let a = from.map(f64::from);
    let mut d = quat_mul(to.map(f64::from), [-a[0], -a[1], -a[2], a[3]]);
    if d[3] < 0.0 {
        d = d.map(|v| -v);
    }
    let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if s < 1e-12 {
        return [2.0 * d[0], 2.0 * d[1], 2.0 * d[2]];
    }
    let angle = 2.0 * s.atan2(d[3]);
    [d[0] / s * angle, d[1] / s * angle, d[2] / s * angle]
}

/// The Hamilton product `a * b` of quaternions stored x, y, z, w.
pub(crate) fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let ([ax, ay, az, aw], [bx, by, bz, bw]) = (a, b);
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    fn pose_with(status_bits: u32, capture_ns: u64) -> HandPose {
        let mut p = HandPose::empty();
        p.status = status_bits;
        p.capture_time_ns = capture_ns;
        for j in 0..NUM_XR_JOINTS {
            p.xr_joint_position_mm[j] = [j as f32, -100.0, -300.0];
            p.xr_joint_radius_mm[j] = 10.0;
        }
        p
    }

    /// The layouts of OpenXR's C structs (openxr.h: 8-byte flags, XrPosef of 7 floats).
    #[test]
    fn structs_have_openxrs_layout() {
        assert_eq!(size_of::<XrPosef>(), 28);
        assert_eq!(size_of::<HandJointLocation>(), 40);
        assert_eq!(offset_of!(HandJointLocation, pose), 8);
        assert_eq!(offset_of!(HandJointLocation, radius), 36);
        assert_eq!(size_of::<HandJointVelocity>(), 32);
        assert_eq!(offset_of!(HandJointVelocity, angular_velocity), 20);
    }

    #[test]
    fn flags_follow_the_status_bits() {
        let all = status::HAND_PRESENT | status::WRIST_VALID | status::FINGERS_VALID;
        let l = joint_locations(&pose_with(all, 1));
        assert!(l.is_active);
        assert!(l.joints.iter().all(|j| j.location_flags == 0xF));
        assert_eq!(l.joints[3].pose.position, [0.003, -0.1, -0.3]);
        assert!((l.joints[3].radius - 0.01).abs() < 1e-7);

        // The fingers held (IMU gap, say): the finger joints are valid but not tracked.
        let l = joint_locations(&pose_with(status::HAND_PRESENT | status::WRIST_VALID, 1));
        assert_eq!(l.joints[crate::xr_joint::PALM].location_flags, 0xF);
        assert_eq!(l.joints[crate::xr_joint::INDEX_METACARPAL].location_flags, 0xF);
        assert_eq!(l.joints[crate::xr_joint::INDEX_TIP].location_flags, 0x3);
        assert_eq!(l.joints[crate::xr_joint::THUMB_METACARPAL].location_flags, 0x3);

        // The wrist held (IMU-only mode): nothing is tracked.
        let l = joint_locations(&pose_with(status::HAND_PRESENT | status::FINGERS_VALID, 1));
        assert!(l.joints.iter().all(|j| j.location_flags == 0x3));

        // No hand: inactive, every flag clear.
        let l = joint_locations(&pose_with(status::WRIST_VALID | status::FINGERS_VALID, 1));
        assert!(!l.is_active);
        assert!(l.joints.iter().all(|j| j.location_flags == 0));
    }

    #[test]
    fn velocities_are_differences_over_the_capture_times() {
        let present = status::HAND_PRESENT | status::WRIST_VALID;
        let a = pose_with(present, 1_000_000_000);
        let mut b = pose_with(present, 1_016_000_000);
        b.xr_joint_position_mm[4][0] += 8.0; // 8 mm in 16 ms: 0.5 m/s
        let half_angle = std::f32::consts::FRAC_PI_8;
        b.xr_joint_rotation_xyzw[4] = [0.0, half_angle.sin(), 0.0, half_angle.cos()]; // pi/4 about +y
        let v = joint_velocities(&a, &b);
        assert_eq!(v[4].velocity_flags, 0x3);
        assert!((v[4].linear_velocity[0] - 0.5).abs() < 1e-4, "{:?}", v[4]);
        let want = std::f32::consts::FRAC_PI_4 / 0.016;
        assert!((v[4].angular_velocity[1] - want).abs() < 1e-2, "{:?}", v[4]);
        assert_eq!(v[5].linear_velocity, [0.0; 3]);

        // Out of order, too far apart, or without a hand: no velocity.
        assert!(joint_velocities(&b, &a).iter().all(|v| v.velocity_flags == 0));
        let late = pose_with(present, 1_000_000_000 + MAX_VELOCITY_SPAN_NS + 1);
        assert!(joint_velocities(&a, &late).iter().all(|v| v.velocity_flags == 0));
        let gone = pose_with(status::WRIST_VALID, 1_016_000_000);
        assert!(joint_velocities(&a, &gone).iter().all(|v| v.velocity_flags == 0));
    }

    /// The shorter way round: q and -q are one rotation.
    #[test]
    fn rotation_vector_takes_the_shorter_way() {
        let h = 0.1f32;
        let to = [0.0, 0.0, -h.sin(), -h.cos()]; // = 0.2 rad about +z
        let v = rotation_vector([0.0, 0.0, 0.0, 1.0], to);
        assert!((v[2] - 0.2).abs() < 1e-6, "{v:?}");
    }
}
