//! The "UMETrack + EKF" baseline: an extended Kalman filter over the 20 finger angles that fuses
//! the vision-only model's joint angles with the glove's gravity vectors.
//!
//! * State: the 20 finger angles of the canonical (left) hand; the wrist DoFs stay 0 and the
//!   wrist pose is vision's (a 6-axis glove alone cannot observe it in the rig); with the
//!   headset's gravity its tilt can be turned towards the hand-back IMU's (`wrist_rotation`).
//! * Process: random walk, variance `process_var_per_s` rad^2/s per angle.
//! * Measurements: (1) the vision model's angles, variance per DoF (measured on validation data);
//!   (2) for every valid sensor i except the hand back, its gravity direction in its own frame,
//!   predicted from the hand back's measured gravity and the relative rotation of the two sensor
//!   frames at the current angles: `g_i = R_wrist_from_i(theta)^T R_wrist_from_back g_back`
//!   (forward kinematics + glove calibration). The orientation filters that produce the gravity
//!   vectors already integrate the gyroscopes, so the gyro enters through them.
//! Scalar measurements are processed sequentially (exact for diagonal noise), with the gravity
//! model linearised once per frame by central differences.

use glam::{DAffine3, DMat3, DVec3};

use avi_ht_core::features::{FEATURES, WINDOW_LEN};
use avi_ht_core::glove::{GloveCalibration, HAND_BACK, NUM_SENSORS};
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS};

/// Finger DoFs in the state (the two wrist DoFs are excluded).
pub const STATE: usize = 20;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfSettings {
    /// Random-walk variance of each angle, rad^2 per second.
    pub process_var_per_s: f64,
    /// Variance of one component of a measured gravity direction (unit vector).
    pub gravity_var: f64,
    /// Initial angle variance at the first frame and after a reset, rad^2.
    pub initial_var: f64,
    /// Share of the way the vision wrist's tilt is turned towards the glove's when the headset's
    /// gravity is known (`fusion::tilt`); 0: the wrist is vision's, as without a head tracker.
    pub wrist_tilt_share: f64,
}

impl Default for EkfSettings {
    fn default() -> Self {
        EkfSettings { process_var_per_s: 0.5, gravity_var: 0.01, initial_var: 0.25, wrist_tilt_share: 0.0 }
    }
}

/// What the filter gets per camera frame.
pub struct EkfFrame<'a> {
    pub time_s: f64,
    /// The vision model's 22 angles (only the 20 finger angles are used).
    pub vision_angles: &'a [f64; NUM_DOFS],
    /// Per-DoF variance of the vision angles, rad^2.
    pub vision_var: &'a [f64; STATE],
    /// The frame's IMU window (`imu-features.md`), canonical (left) hand.
    pub imu_window: &'a [[[f32; 3]; FEATURES]; WINDOW_LEN],
    pub imu_valid: &'a [bool; NUM_SENSORS],
}

pub struct FingerEkf {
    model: HandModel,
    /// rest_wrist_from_sensor rotations of the 12 sites (canonical hand) and their frames.
    site_rotation: [DMat3; NUM_SENSORS],
    site_frame: [usize; NUM_SENSORS],
    settings: EkfSettings,
    x: [f64; STATE],
    p: [[f64; STATE]; STATE],
    last_time_s: Option<f64>,
}

impl FingerEkf {
    pub fn new(model: &HandModel, glove: &GloveCalibration, settings: EkfSettings) -> Self {
        let site_rotation = std::array::from_fn(|i| glove.sites[i].rest_wrist_from_sensor(1.0).matrix3);
        let site_frame = std::array::from_fn(|i| glove.sites[i].frame as usize);
        let mut ekf = FingerEkf {
            model: model.clone(),
            site_rotation,
            site_frame,
            settings,
            x: [0.0; STATE],
            p: [[0.0; STATE]; STATE],
            last_time_s: None,
        };
        ekf.reset();
        ekf
    }

    /// Forget the state (start, tracking loss, a time jump).
    pub fn reset(&mut self) {
        self.last_time_s = None;
        self.p = [[0.0; STATE]; STATE];
        for i in 0..STATE {
            self.p[i][i] = self.settings.initial_var;
        }
    }

    /// One frame: predict to its time, update with vision and gravity; returns the 22 angles.
    pub fn step(&mut self, frame: &EkfFrame) -> [f64; NUM_DOFS] {
        match self.last_time_s {
            None => {
                self.x.copy_from_slice(&frame.vision_angles[..STATE]);
            }
            Some(t) => {
                let dt = (frame.time_s - t).clamp(0.0, 1.0);
                for i in 0..STATE {
                    self.p[i][i] += self.settings.process_var_per_s * dt;
                }
            }
        }
        self.last_time_s = Some(frame.time_s);
        for i in 0..STATE {
            let mut h = [0.0; STATE];
            h[i] = 1.0;
            let residual = frame.vision_angles[i] - self.x[i];
            self.scalar_update(&h, residual, frame.vision_var[i]);
        }
        self.gravity_update(frame);
        let mut angles = [0.0; NUM_DOFS];
        angles[..STATE].copy_from_slice(&self.x);
        self.model.clamp_to_limits(&mut angles);
        self.x.copy_from_slice(&angles[..STATE]);
        angles
    }

    /// The vision wrist rotation (`canon_from_wrist`, canonical frame) with its tilt turned
    /// `settings.wrist_tilt_share` of the way towards the hand-back IMU's, given the headset's
    /// gravity in the canonical frame (`features::model_gravity`; zeros: unknown).
    pub fn wrist_rotation(
        &self,
        canon_from_wrist: DMat3,
        gravity_in_canon: DVec3,
        imu_window: &[[[f32; 3]; FEATURES]; WINDOW_LEN],
        imu_valid: &[bool; NUM_SENSORS],
    ) -> DMat3 {
        if !imu_valid[HAND_BACK] {
            return canon_from_wrist;
        }
        let g = imu_window[WINDOW_LEN - 1][HAND_BACK];
        let back = DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64);
        super::tilt::tilt_toward(
            canon_from_wrist,
            gravity_in_canon,
            back,
            self.site_rotation[HAND_BACK],
            self.settings.wrist_tilt_share,
        )
    }

    /// wrist_from_sensor rotations of every sensor at `x` (canonical hand, rest wrist frame).
    fn sensor_rotations(&self, x: &[f64; STATE]) -> [DMat3; NUM_SENSORS] {
        let mut angles = [0.0; NUM_DOFS];
        angles[..STATE].copy_from_slice(x);
        let frames = self.model.skinning_frames(&angles, DAffine3::IDENTITY, HandSide::Left);
        std::array::from_fn(|i| frames[self.site_frame[i]].matrix3 * self.site_rotation[i])
    }

    /// Predicted gravity direction of each sensor (own frame) from the hand back's.
    fn predicted_gravity(&self, x: &[f64; STATE], g_back: DVec3) -> [DVec3; NUM_SENSORS] {
        let r = self.sensor_rotations(x);
        let g_wrist = r[HAND_BACK] * g_back;
        std::array::from_fn(|i| r[i].transpose() * g_wrist)
    }

    fn gravity_update(&mut self, frame: &EkfFrame) {
        if !frame.imu_valid[HAND_BACK] {
            return;
        }
        let last = &frame.imu_window[WINDOW_LEN - 1];
        let g = |i: usize| DVec3::new(last[i][0] as f64, last[i][1] as f64, last[i][2] as f64);
        let g_back = g(HAND_BACK);
        if (g_back.length() - 1.0).abs() > 0.2 {
            return; // not a unit vector: no usable gravity estimate this frame
        }
        let x0 = self.x;
        let h0 = self.predicted_gravity(&x0, g_back);
        // Central-difference Jacobian of every sensor's predicted gravity, d g_i / d x_j.
        let step = 1e-4;
        let mut jac = [[DVec3::ZERO; STATE]; NUM_SENSORS];
        for j in 0..STATE {
            let mut plus = x0;
            plus[j] += step;
            let mut minus = x0;
            minus[j] -= step;
            let (hp, hm) = (self.predicted_gravity(&plus, g_back), self.predicted_gravity(&minus, g_back));
            for i in 0..NUM_SENSORS {
                jac[i][j] = (hp[i] - hm[i]) / (2.0 * step);
            }
        }
        for i in 0..NUM_SENSORS {
            if i == HAND_BACK || !frame.imu_valid[i] {
                continue;
            }
            let measured = g(i);
            if (measured.length() - 1.0).abs() > 0.2 {
                continue;
            }
            for axis in 0..3 {
                let h: [f64; STATE] = std::array::from_fn(|j| jac[i][j][axis]);
                // Linearised at x0: residual = z - h(x0) - H (x - x0).
                let moved: f64 = (0..STATE).map(|j| h[j] * (self.x[j] - x0[j])).sum();
                let residual = measured[axis] - h0[i][axis] - moved;
                self.scalar_update(&h, residual, self.settings.gravity_var);
            }
        }
    }

    fn scalar_update(&mut self, h: &[f64; STATE], residual: f64, variance: f64) {
        let mut ph = [0.0; STATE]; // P h^T
        for i in 0..STATE {
            ph[i] = (0..STATE).map(|j| self.p[i][j] * h[j]).sum();
        }
        let s: f64 = (0..STATE).map(|i| h[i] * ph[i]).sum::<f64>() + variance;
        if !(s.is_finite() && s > 0.0) {
            return;
        }
        for i in 0..STATE {
            let k = ph[i] / s;
            self.x[i] += k * residual;
        }
        for i in 0..STATE {
            for j in 0..STATE {
                self.p[i][j] -= ph[i] * ph[j] / s;
            }
        }
    }
}
