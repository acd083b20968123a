//! A 6-DoF orientation filter per sensor (Mahony-style complementary filter) with gyro bias
//! estimation and rest detection. Without a magnetometer heading is unobservable, so only the
//! gravity direction in the sensor frame is used downstream.

use glam::{Quat, Vec3};

const STANDARD_GRAVITY: f32 = 9.80665;

#[derive(Debug, Clone, Copy)]
pub struct OrientationFilter {
    /// world_from_sensor; the filter's world has +z up and an arbitrary heading.
    q: Quat,
    bias: Vec3,
    initialised: bool,
    rest_s: f32,
    /// Proportional gain of the accelerometer correction, rad/s per unit error.
    pub kp: f32,
    /// Integral gain of the online bias estimate.
    pub ki: f32,
}

impl Default for OrientationFilter {
    fn default() -> Self {
        OrientationFilter { q: Quat::IDENTITY, bias: Vec3::ZERO, initialised: false, rest_s: 0.0, kp: 1.0, ki: 0.01 }
    }
}

/// Rest: gyro within this of the bias estimate and |accel| within this of g, for REST_TIME_S.
const REST_GYRO_RADPS: f32 = 0.06;
const REST_ACCEL_MPS2: f32 = 0.25;
const REST_TIME_S: f32 = 0.4;
/// The accelerometer only corrects tilt when |accel| is near g (no strong linear acceleration).
const CORRECTION_WINDOW_MPS2: f32 = 1.0;

impl OrientationFilter {
    pub fn reset(&mut self) {
        *self = OrientationFilter { kp: self.kp, ki: self.ki, bias: self.bias, ..Default::default() };
    }

    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    pub fn at_rest(&self) -> bool {
        self.rest_s >= REST_TIME_S
    }

    /// Advances by `dt` seconds with one accelerometer (m/s^2) and gyroscope (rad/s) reading.
    pub fn update(&mut self, accel: Vec3, gyro: Vec3, dt: f32) {
        let norm = accel.length();
        if !self.initialised {
            if norm > 1e-3 {
                // Tilt from gravity; heading zero.
                self.q = Quat::from_rotation_arc(accel / norm, Vec3::Z);
                self.initialised = true;
            }
            return;
        }
        if !(dt > 0.0 && dt < 0.5) {
            return; // a clock jump: skip integration rather than spin the estimate
        }
        let rate = gyro - self.bias;
        if rate.length() < REST_GYRO_RADPS && (norm - STANDARD_GRAVITY).abs() < REST_ACCEL_MPS2 {
            self.rest_s += dt;
        } else {
            self.rest_s = 0.0;
        }
        if self.at_rest() {
            // At rest the gyro reads its bias: track it quickly.
            self.bias += (gyro - self.bias) * (dt / 0.25).min(1.0);
        }
        let mut omega = gyro - self.bias;
        if (norm - STANDARD_GRAVITY).abs() < CORRECTION_WINDOW_MPS2 {
            let up_measured = accel / norm;
            let up_estimated = self.q.inverse() * Vec3::Z;
            let error = up_measured.cross(up_estimated);
            // Trust the accelerometer less the further |a| is from g (linear acceleration).
            let trust = 1.0 - (norm - STANDARD_GRAVITY).abs() / CORRECTION_WINDOW_MPS2;
            omega += error * (self.kp * trust);
            if !self.at_rest() {
                self.bias -= error * self.ki * dt;
            }
        }
        let angle = omega.length() * dt;
        if angle > 0.0 {
            self.q = (self.q * Quat::from_axis_angle(omega / omega.length(), angle)).normalize();
        }
    }

    /// Unit vector towards the ground, in the sensor frame.
    pub fn gravity_in_sensor(&self) -> Vec3 {
        self.q.inverse() * Vec3::NEG_Z
    }
}
