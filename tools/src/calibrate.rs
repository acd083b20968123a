//! Gyro-bias calibration from a still recording: with the glove at rest every gyro reads its
//! bias plus noise, so the bias is the mean reading over the still stretches. Stretches where
//! any sensor moves are left out (a bump, picking the glove up), and too little stillness is
//! an error rather than a bias that has motion in it.

use avi_ht_drivers::glove::DeviceInfo;
use glam::DVec3;

use avi_ht_core::features::{ImuScales, ImuStream};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::glove::NUM_SENSORS;
use avi_ht_core::recording::{Recording, RecordingError, topics};

/// Length of one stillness test block, device time.
const BLOCK_US: u64 = 500_000;
/// A block is still when, for every sensor, the gyro's standard deviation and the
/// accelerometer magnitude's standard deviation stay under these (sensor noise is a few
/// hundredths of them; a hand held "still" in the air trembles well above them).
const STILL_GYRO_STD_RADPS: f64 = 0.02;
const STILL_ACCEL_STD_MPS2: f64 = 0.1;
/// At least this much still data, s.
pub const MIN_STILL_S: f64 = 2.0;

#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("{0}: no glove device-information report (channel /glove/device_info)")]
    NoDeviceInfo(String),
    #[error("{path}: bad device-information report: {reason}")]
    BadDeviceInfo { path: String, reason: String },
    #[error(
        "{path}: only {still_s:.1} s of {total_s:.1} s is still (need {MIN_STILL_S} s); most motion on sensor {sensor} \
         ({}, gyro std up to {gyro_std:.3} rad/s): record with the glove lying still",
        avi_ht_core::glove::SENSOR_NAMES[*sensor]
    )]
    NotStill { path: String, still_s: f64, total_s: f64, sensor: usize, gyro_std: f64 },
    #[error(
        "{path}: sensor {sensor} ({}) delivered no valid sample in the still stretches (faulted or disconnected)",
        avi_ht_core::glove::SENSOR_NAMES[*sensor]
    )]
    SensorSilent { path: String, sensor: usize },
}

#[derive(Debug, Clone)]
pub struct GyroBiasEstimate {
    /// rad/s, sensor axes (what `GloveCalibration::gyro_bias_radps` holds).
    pub bias_radps: [[f64; 3]; NUM_SENSORS],
    /// Standard error of each bias (noise / sqrt(samples)), rad/s.
    pub standard_error_radps: [f64; NUM_SENSORS],
    pub still_s: f64,
    pub total_s: f64,
    pub samples: usize,
}

#[derive(Default, Clone, Copy)]
struct Moments {
    n: usize,
    sum: DVec3,
    sum_sq: DVec3,
    accel_sum: f64,
    accel_sum_sq: f64,
}

impl Moments {
    fn gyro_std(&self) -> f64 {
        if self.n < 2 {
            return 0.0;
        }
        let n = self.n as f64;
        let var = self.sum_sq / n - (self.sum / n) * (self.sum / n);
        var.max(DVec3::ZERO).max_element().sqrt()
    }

    fn accel_std(&self) -> f64 {
        if self.n < 2 {
            return 0.0;
        }
        let n = self.n as f64;
        (self.accel_sum_sq / n - (self.accel_sum / n).powi(2)).max(0.0).sqrt()
    }

    fn add(&mut self, other: &Moments) {
        self.n += other.n;
        self.sum += other.sum;
        self.sum_sq += other.sum_sq;
        self.accel_sum += other.accel_sum;
        self.accel_sum_sq += other.accel_sum_sq;
    }
}

/// Estimates every sensor's gyro bias from a recording of the glove lying still. `glove` gives
/// the sensor layout; its current biases are ignored (the raw readings are used).
pub fn estimate_gyro_bias(recording: &Recording, glove: &GloveCalibration) -> Result<GyroBiasEstimate, CalibrateError> {
    let path = recording.path().to_string();
    let mut raw = glove.clone();
    raw.gyro_bias_radps = vec![[0.0; 3]; NUM_SENSORS];
    let mut stream: Option<ImuStream> = None;
    let mut rate_hz = 0.0;
    let mut blocks: Vec<[Moments; NUM_SENSORS]> = Vec::new();
    let mut block_index: Option<u64> = None;
    let mut current = [Moments::default(); NUM_SENSORS];
    let (mut first_us, mut last_us) = (None, 0u64);
    for message in recording.messages()? {
        let message = message?;
        match message.channel.topic.as_str() {
            topics::GLOVE_INFO => {
                let info = DeviceInfo::decode(&message.data)
                    .map_err(|e| CalibrateError::BadDeviceInfo { path: path.clone(), reason: e.to_string() })?;
                // The fixed latency does not matter here: only device time is used.
                stream = Some(ImuStream::new(ImuScales::new(&info, &raw), 0));
                rate_hz = f64::from(info.sample_rate_hz);
            }
            topics::GLOVE_HID => {
                let Some(stream) = stream.as_mut() else { continue };
                let Some(sample) = stream.push_report(&message.data, message.log_time) else { continue };
                let block = sample.device_time_us / BLOCK_US;
                if block_index != Some(block) {
                    if block_index.is_some() {
                        blocks.push(current);
                    }
                    current = [Moments::default(); NUM_SENSORS];
                    block_index = Some(block);
                }
                first_us.get_or_insert(sample.device_time_us);
                last_us = sample.device_time_us;
                for (i, m) in current.iter_mut().enumerate() {
                    if sample.valid_mask & (1 << i) == 0 {
                        continue;
                    }
                    let g = sample.gyro[i].as_dvec3();
                    let a = sample.accel[i].as_dvec3().length();
                    m.n += 1;
                    m.sum += g;
                    m.sum_sq += g * g;
                    m.accel_sum += a;
                    m.accel_sum_sq += a * a;
                }
            }
            _ => {}
        }
    }
    if stream.is_none() {
        return Err(CalibrateError::NoDeviceInfo(path));
    }
    if block_index.is_some() {
        blocks.push(current);
    }
    let total_s = first_us.map_or(0.0, |f| (last_us - f) as f64 * 1e-6);
    let is_still = |b: &[Moments; NUM_SENSORS]| {
        b.iter().all(|m| m.gyro_std() < STILL_GYRO_STD_RADPS && m.accel_std() < STILL_ACCEL_STD_MPS2)
    };
    let mut still = [Moments::default(); NUM_SENSORS];
    for b in blocks.iter().filter(|b| is_still(b)) {
        for (s, m) in still.iter_mut().zip(b) {
            s.add(m);
        }
    }
    let still_s = if rate_hz > 0.0 { still.iter().map(|m| m.n).max().unwrap_or(0) as f64 / rate_hz } else { 0.0 };
    if still_s < MIN_STILL_S {
        // Name the sensor that moved most, to tell a bumped glove from one that was worn.
        let (sensor, gyro_std) = (0..NUM_SENSORS)
            .map(|i| (i, blocks.iter().map(|b| b[i].gyro_std()).fold(0.0, f64::max)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        return Err(CalibrateError::NotStill { path, still_s, total_s, sensor, gyro_std });
    }
    let mut bias_radps = [[0.0; 3]; NUM_SENSORS];
    let mut standard_error_radps = [0.0; NUM_SENSORS];
    for (i, m) in still.iter().enumerate() {
        if m.n == 0 {
            return Err(CalibrateError::SensorSilent { path, sensor: i });
        }
        bias_radps[i] = (m.sum / m.n as f64).to_array();
        standard_error_radps[i] = m.gyro_std() / (m.n as f64).sqrt();
    }
    Ok(GyroBiasEstimate {
        bias_radps,
        standard_error_radps,
        still_s,
        total_s,
        samples: still.iter().map(|m| m.n).max().unwrap_or(0),
    })
}
