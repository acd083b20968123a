//! Raw glove samples in physical units.

use glam::Vec3;

use crate::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_drivers::glove::{DeviceInfo, GloveSample};

/// One 12-sensor sample in physical units, stamped in host time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Unwrapped device sequence number (consecutive samples differ by one).
    pub sequence: u64,
    pub device_time_us: u64,
    pub host_time_ns: u64,
    /// Specific force, m/s^2, sensor axes.
    pub accel: [Vec3; NUM_SENSORS],
    /// Angular rate with the calibrated bias removed, rad/s, sensor axes.
    pub gyro: [Vec3; NUM_SENSORS],
    /// Bit i: sensor i delivered data (not faulted).
    pub valid_mask: u16,
}

impl ImuSample {
    /// All zeros: what a ring slot holds before its first sample.
    pub fn zeroed() -> Self {
        ImuSample {
            sequence: 0,
            device_time_us: 0,
            host_time_ns: 0,
            accel: [Vec3::ZERO; NUM_SENSORS],
            gyro: [Vec3::ZERO; NUM_SENSORS],
            valid_mask: 0,
        }
    }
}

/// Conversion from device units, from the device's feature report and the glove calibration.
#[derive(Debug, Clone, Copy)]
pub struct ImuScales {
    pub accel_mps2_per_lsb: f32,
    pub gyro_radps_per_lsb: f32,
    pub gyro_bias: [Vec3; NUM_SENSORS],
}

impl ImuScales {
    pub fn new(info: &DeviceInfo, calibration: &GloveCalibration) -> Self {
        ImuScales {
            accel_mps2_per_lsb: info.accel_mps2_per_lsb() as f32,
            gyro_radps_per_lsb: info.gyro_radps_per_lsb() as f32,
            gyro_bias: std::array::from_fn(|i| {
                let b = calibration.gyro_bias_radps[i];
                Vec3::new(b[0] as f32, b[1] as f32, b[2] as f32)
            }),
        }
    }

    pub fn convert(&self, sample: &GloveSample, host_time_ns: u64) -> ImuSample {
        let s = &sample.sample;
        let to_vec = |v: [i16; 3], k: f32| Vec3::new(v[0] as f32 * k, v[1] as f32 * k, v[2] as f32 * k);
        ImuSample {
            sequence: sample.sequence_unwrapped,
            device_time_us: sample.device_time_us_unwrapped,
            host_time_ns,
            accel: std::array::from_fn(|i| to_vec(s.sensors[i].accel, self.accel_mps2_per_lsb)),
            gyro: std::array::from_fn(|i| to_vec(s.sensors[i].gyro, self.gyro_radps_per_lsb) - self.gyro_bias[i]),
            valid_mask: !s.fault_mask & ((1 << NUM_SENSORS) - 1),
        }
    }
}
