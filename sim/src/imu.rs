//! IMU measurement model: what each of the glove's 12 sensors reads, from the hand's motion.
//!
//! True values come from differentiating the sensor poses (central differences of the smooth
//! motion). Errors, per sensor and axis (documented in `docs/simulator.md`): white noise at the
//! given density, turn-on bias, bias random walk, scale error, mounting misalignment, then
//! saturation at full scale and quantisation to int16.

use glam::{DAffine3, DMat3, DQuat, DVec3};

use super::motion::Motion;
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_core::rng::Rng;
use avi_ht_drivers::glove::protocol::{DeviceSample, RawSensor, STANDARD_GRAVITY};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSpec {
    pub rate_hz: f64,
    pub accel_range_g: u16,
    pub gyro_range_dps: u16,
    /// White noise densities.
    pub accel_noise_ug_per_sqrt_hz: f64,
    pub gyro_noise_dps_per_sqrt_hz: f64,
    /// One-sigma turn-on biases.
    pub accel_bias_mg: f64,
    pub gyro_bias_dps: f64,
    /// Bias random walk.
    pub accel_bias_walk_mg_per_sqrt_s: f64,
    pub gyro_bias_walk_dps_per_sqrt_s: f64,
    /// One-sigma scale error (fraction) and mounting misalignment (degrees).
    pub scale_error: f64,
    pub misalignment_deg: f64,
}

impl ImuSpec {
    /// The same IMU with its white-noise densities times `factor` (the sensitivity study's
    /// x0..x2 of the noise floor); biases, scale errors and misalignment are unchanged.
    pub fn with_noise_scale(self, factor: f64) -> Self {
        ImuSpec {
            accel_noise_ug_per_sqrt_hz: self.accel_noise_ug_per_sqrt_hz * factor,
            gyro_noise_dps_per_sqrt_hz: self.gyro_noise_dps_per_sqrt_hz * factor,
            ..self
        }
    }

    /// The same IMU with its bias instability times `factor`: turn-on biases and bias random
    /// walks of both sensors (the study's "noise floor" beyond white noise, which the
    /// orientation filter averages away).
    pub fn with_bias_scale(self, factor: f64) -> Self {
        ImuSpec {
            accel_bias_mg: self.accel_bias_mg * factor,
            gyro_bias_dps: self.gyro_bias_dps * factor,
            accel_bias_walk_mg_per_sqrt_s: self.accel_bias_walk_mg_per_sqrt_s * factor,
            gyro_bias_walk_dps_per_sqrt_s: self.gyro_bias_walk_dps_per_sqrt_s * factor,
            ..self
        }
    }
}

impl Default for ImuSpec {
    /// A consumer 6-axis MEMS IMU of the kind sewn into data gloves.
    fn default() -> Self {
        ImuSpec {
            rate_hz: 200.0,
            accel_range_g: 16,
            gyro_range_dps: 2000,
            accel_noise_ug_per_sqrt_hz: 120.0,
            gyro_noise_dps_per_sqrt_hz: 0.007,
            accel_bias_mg: 20.0,
            gyro_bias_dps: 0.5,
            accel_bias_walk_mg_per_sqrt_s: 0.05,
            gyro_bias_walk_dps_per_sqrt_s: 0.004,
            scale_error: 0.005,
            misalignment_deg: 1.5,
        }
    }
}

/// The errors of one physical sensor during one session.
#[derive(Debug, Clone, Copy)]
struct SensorErrors {
    accel_bias: DVec3,
    gyro_bias: DVec3,
    accel_scale: DVec3,
    gyro_scale: DVec3,
    /// mounted_from_true: how the real chip sits relative to its calibrated frame.
    misalignment: DMat3,
}

/// True kinematic quantities of one sensor at one instant, in its own frame.
#[derive(Debug, Clone, Copy)]
pub struct TrueImu {
    /// Specific force (acceleration minus gravity), m/s^2.
    pub specific_force: DVec3,
    /// Angular rate, rad/s.
    pub angular_rate: DVec3,
    pub world_from_sensor: DAffine3,
}

pub struct ImuSimulator {
    spec: ImuSpec,
    errors: [SensorErrors; NUM_SENSORS],
    rng: Rng,
    /// Sensors forced to report "not responding" (fault injection), as a bit mask.
    pub fault_mask: u16,
}

/// World gravity, m/s^2 (the world's y axis points up).
pub const GRAVITY_IN_WORLD: DVec3 = DVec3::new(0.0, -STANDARD_GRAVITY, 0.0);
const DIFF_STEP_S: f64 = 1e-3;

/// World poses of the 12 sensors at time t (true mounting, before misalignment).
pub fn sensor_poses(motion: &Motion, glove: &GloveCalibration, t: f64) -> [DAffine3; NUM_SENSORS] {
    let state = motion.state_at(t);
    let model = motion.model();
    let frames = model.skinning_frames(&state.angles, state.world_from_wrist, motion.side());
    glove.world_from_sensors(&frames, model.hand_scale, motion.side())
}

/// True specific force and angular rate of every sensor at time t.
pub fn true_imu(motion: &Motion, glove: &GloveCalibration, t: f64) -> [TrueImu; NUM_SENSORS] {
    let before = sensor_poses(motion, glove, t - DIFF_STEP_S);
    let now = sensor_poses(motion, glove, t);
    let after = sensor_poses(motion, glove, t + DIFF_STEP_S);
    std::array::from_fn(|i| {
        let h = DIFF_STEP_S;
        // Positions are in mm.
        let accel_world = (after[i].translation - 2.0 * now[i].translation + before[i].translation) / (h * h) * 1e-3;
        let r = now[i].matrix3;
        let delta = DQuat::from_mat3(&(before[i].matrix3.transpose() * after[i].matrix3));
        let (axis, angle) = delta.to_axis_angle();
        TrueImu {
            specific_force: r.transpose() * (accel_world - GRAVITY_IN_WORLD),
            angular_rate: axis * angle / (2.0 * h),
            world_from_sensor: now[i],
        }
    })
}

impl ImuSimulator {
    pub fn new(spec: ImuSpec, rng: &Rng) -> Self {
        let mut r = rng.fork("imu-errors");
        let errors = std::array::from_fn(|_| {
            let mis = r.normal3(spec.misalignment_deg.to_radians());
            SensorErrors {
                accel_bias: r.normal3(spec.accel_bias_mg * 1e-3 * STANDARD_GRAVITY),
                gyro_bias: r.normal3(spec.gyro_bias_dps.to_radians()),
                accel_scale: DVec3::ONE + r.normal3(spec.scale_error),
                gyro_scale: DVec3::ONE + r.normal3(spec.scale_error),
                misalignment: DMat3::from_euler(glam::EulerRot::XYZ, mis.x, mis.y, mis.z),
            }
        });
        ImuSimulator { spec, errors, rng: rng.fork("imu-noise"), fault_mask: 0 }
    }

    /// Initial gyro biases (rad/s, sensor axes): what a bias calibration should find.
    pub fn gyro_biases(&self) -> [DVec3; NUM_SENSORS] {
        self.errors.map(|e| e.gyro_bias)
    }

    /// One device sample at time t: measure, saturate and quantise, then advance the biases.
    pub fn measure(&mut self, truth: &[TrueImu; NUM_SENSORS], sequence: u16, device_time_us: u32) -> DeviceSample {
        let s = self.spec;
        let dt = 1.0 / s.rate_hz;
        let bandwidth_sqrt = (s.rate_hz / 2.0).sqrt();
        let accel_sigma = s.accel_noise_ug_per_sqrt_hz * 1e-6 * STANDARD_GRAVITY * bandwidth_sqrt;
        let gyro_sigma = s.gyro_noise_dps_per_sqrt_hz.to_radians() * bandwidth_sqrt;
        let accel_lsb = s.accel_range_g as f64 * STANDARD_GRAVITY / 32768.0;
        let gyro_lsb = (s.gyro_range_dps as f64).to_radians() / 32768.0;
        let mut out = DeviceSample {
            sequence,
            device_time_us,
            sensors: [RawSensor::default(); NUM_SENSORS],
            fault_mask: self.fault_mask,
            accel_saturation_mask: 0,
            gyro_saturation_mask: 0,
        };
        for i in 0..NUM_SENSORS {
            let e = &mut self.errors[i];
            let mounted = e.misalignment.transpose();
            let accel =
                e.accel_scale * (mounted * truth[i].specific_force) + e.accel_bias + self.rng.normal3(accel_sigma);
            let gyro = e.gyro_scale * (mounted * truth[i].angular_rate) + e.gyro_bias + self.rng.normal3(gyro_sigma);
            e.accel_bias += self.rng.normal3(s.accel_bias_walk_mg_per_sqrt_s * 1e-3 * STANDARD_GRAVITY * dt.sqrt());
            e.gyro_bias += self.rng.normal3(s.gyro_bias_walk_dps_per_sqrt_s.to_radians() * dt.sqrt());
            if self.fault_mask & (1 << i) != 0 {
                continue; // a sensor that does not answer reports zeros
            }
            let (a, a_sat) = quantise(accel, accel_lsb);
            let (g, g_sat) = quantise(gyro, gyro_lsb);
            out.sensors[i] = RawSensor { accel: a, gyro: g };
            out.accel_saturation_mask |= u16::from(a_sat) << i;
            out.gyro_saturation_mask |= u16::from(g_sat) << i;
        }
        out
    }
}

fn quantise(v: DVec3, lsb: f64) -> ([i16; 3], bool) {
    let mut saturated = false;
    let q = v.to_array().map(|x| {
        let n = (x / lsb).round();
        if !(-32768.0..=32767.0).contains(&n) {
            saturated = true;
        }
        n.clamp(-32768.0, 32767.0) as i16
    });
    (q, saturated)
}
