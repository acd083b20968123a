//! Camera model (Kannala-Brandt fisheye with four radial terms) and the head-mounted rig.
//! Format: `docs/calibration.md`; default rig: `calib/camera_rig_default.json`.
//!
//! Camera frame: x right, y down, z forward (optical axis); pixel (0,0) is the centre of the
//! top-left pixel. Rig frame (the headset): x right, y up, z backwards, origin between the
//! cameras. Lengths in mm.

use glam::{DAffine3, DQuat, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::json::{JsonFile, JsonFileError};
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FisheyeCamera {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Kannala-Brandt radial coefficients: theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8).
    pub k: [f64; 4],
    /// Largest angle from the optical axis that the lens images, radians.
    pub max_theta: f64,
    /// Pose of the camera in the rig: translation mm, rotation [w, x, y, z].
    pub rig_from_camera_translation_mm: [f64; 3],
    pub rig_from_camera_rotation_wxyz: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRig {
    pub format: String,
    pub frame_rate_hz: f64,
    pub exposure_us: u32,
    pub cameras: Vec<FisheyeCamera>,
}

pub const CAMERA_RIG_FORMAT: &str = "avi-ht-camera-rig/1";

#[derive(Debug, Error)]
pub enum CameraError {
    #[error(transparent)]
    File(#[from] JsonFileError),
    #[error("camera rig: {0}")]
    Invalid(String),
}

impl FisheyeCamera {
    fn distort(&self, theta: f64) -> f64 {
        let t2 = theta * theta;
        let [k1, k2, k3, k4] = self.k;
        theta * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    }

    /// Projects a point in the camera frame to pixels; None behind the lens or outside its field.
    pub fn project(&self, point_in_camera: DVec3) -> Option<DVec2> {
        let r = point_in_camera.truncate().length();
        let theta = r.atan2(point_in_camera.z);
        if !(theta < self.max_theta) {
            return None;
        }
        let theta_d = self.distort(theta);
        let (ux, uy) = if r > 1e-12 { (point_in_camera.x / r, point_in_camera.y / r) } else { (0.0, 0.0) };
        Some(DVec2::new(self.fx * theta_d * ux + self.cx, self.fy * theta_d * uy + self.cy))
    }

    /// Unit ray in the camera frame through a pixel; None outside the lens's field.
    pub fn unproject(&self, pixel: DVec2) -> Option<DVec3> {
        let mx = (pixel.x - self.cx) / self.fx;
        let my = (pixel.y - self.cy) / self.fy;
        let theta_d = (mx * mx + my * my).sqrt();
        if theta_d < 1e-12 {
            return Some(DVec3::Z);
        }
        // Newton on distort(theta) = theta_d; distort is monotonic on [0, max_theta].
        let mut theta = theta_d;
        for _ in 0..10 {
            let t2 = theta * theta;
            let [k1, k2, k3, k4] = self.k;
            let f = self.distort(theta) - theta_d;
            let df = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
            theta -= f / df;
        }
        if !(theta >= 0.0 && theta < self.max_theta) {
            return None;
        }
        let s = theta.sin() / theta_d;
        Some(DVec3::new(mx * s, my * s, theta.cos()))
    }

    pub fn rig_from_camera(&self) -> DAffine3 {
        let [w, x, y, z] = self.rig_from_camera_rotation_wxyz;
        DAffine3::from_rotation_translation(
            DQuat::from_xyzw(x, y, z, w).normalize(),
            DVec3::from_array(self.rig_from_camera_translation_mm),
        )
    }

    pub fn in_image(&self, pixel: DVec2, margin: f64) -> bool {
        pixel.x >= -0.5 + margin
            && pixel.y >= -0.5 + margin
            && pixel.x <= self.width as f64 - 0.5 - margin
            && pixel.y <= self.height as f64 - 0.5 - margin
    }
}

/// Rotation of a camera that looks along `forward` (rig frame) with image-down close to `down`.
fn look_rotation(forward: DVec3, down_hint: DVec3) -> DQuat {
    let z = forward.normalize();
    let x = down_hint.cross(z).normalize();
    let y = z.cross(x);
    DQuat::from_mat3(&glam::DMat3::from_cols(x, y, z))
}

impl CameraRig {
    /// Two monochrome 640x512 fisheye cameras at the front corners of a headset, pitched
    /// down and toed out, like the tracking cameras of current standalone headsets.
    pub fn default_rig() -> Self {
        let camera = |name: &str, side: f64| {
            let pitch_down = 25f64.to_radians();
            let toe_out = 12f64.to_radians();
            let forward = DVec3::new(side * toe_out.sin(), -pitch_down.sin(), -pitch_down.cos() * toe_out.cos());
            let q = look_rotation(forward, -DVec3::Y);
            FisheyeCamera {
                name: name.to_string(),
                width: 640,
                height: 512,
                fx: 255.0,
                fy: 255.0,
                cx: 319.5,
                cy: 255.5,
                k: [0.02, -0.006, 0.0008, -0.0001],
                max_theta: 80f64.to_radians(),
                rig_from_camera_translation_mm: [side * 48.0, -12.0, -22.0],
                rig_from_camera_rotation_wxyz: [q.w, q.x, q.y, q.z],
            }
        };
        CameraRig {
            format: CAMERA_RIG_FORMAT.to_string(),
            frame_rate_hz: 60.0,
            exposure_us: 2000,
            cameras: vec![camera("left", -1.0), camera("right", 1.0)],
        }
    }
}

impl JsonFile for CameraRig {
    const WHAT: &'static str = "camera rig";
    type Error = CameraError;

    fn validate(&self) -> Result<(), CameraError> {
        let invalid = |m: String| Err(CameraError::Invalid(m));
        if self.format != CAMERA_RIG_FORMAT {
            return invalid(format!("format `{}`, expected `{CAMERA_RIG_FORMAT}`", self.format));
        }
        if self.cameras.is_empty() || self.cameras.len() > 2 {
            return invalid(format!("{} cameras; 1 or 2 are supported", self.cameras.len()));
        }
        if !(self.frame_rate_hz > 0.0 && self.frame_rate_hz <= 240.0) {
            return invalid(format!("frame_rate_hz {} is out of (0, 240]", self.frame_rate_hz));
        }
        for (i, c) in self.cameras.iter().enumerate() {
            if c.width == 0 || c.height == 0 || c.width > 4096 || c.height > 4096 {
                return invalid(format!("cameras[{i}] size {}x{} is out of range", c.width, c.height));
            }
            if !(c.fx > 0.0 && c.fy > 0.0) {
                return invalid(format!("cameras[{i}] focal lengths must be positive"));
            }
            if !(c.max_theta > 0.0 && c.max_theta < std::f64::consts::PI) {
                return invalid(format!("cameras[{i}].max_theta {} is out of (0, pi)", c.max_theta));
            }
            // The radial polynomial must be increasing up to max_theta, or unprojection is ambiguous.
            let steps = 64;
            let mut last = 0.0;
            for s in 1..=steps {
                let d = c.distort(c.max_theta * s as f64 / steps as f64);
                if d <= last {
                    return invalid(format!("cameras[{i}] distortion is not monotonic below max_theta"));
                }
                last = d;
            }
        }
        Ok(())
    }
}
