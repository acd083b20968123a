//! Builds the 14 x 23 x 3 IMU window for a camera frame (layout: `docs/imu-features.md`).

use glam::{Mat3, Vec3};

use super::imu_sample::ImuSample;
use super::orientation::OrientationFilter;
use crate::glove::{GloveCalibration, HAND_BACK, NUM_SENSORS};
use crate::hand::HandSide;

pub const WINDOW_LEN: usize = 14;
pub const GRAVITY_FEATURES: usize = NUM_SENSORS;
/// 12 gravity directions, then 11 wrist-relative angular rates (sensors 1..12).
pub const FEATURES: usize = GRAVITY_FEATURES + NUM_SENSORS - 1;
/// Samples kept for alignment: a frame may be matched up to ~0.5 s in the past.
const HISTORY: usize = 128;

/// The model input for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuWindow {
    /// [time][feature][xyz], oldest sample first, canonical (left-hand) frames.
    pub features: [[[f32; 3]; FEATURES]; WINDOW_LEN],
    /// 1.0 where the sensor delivered data over the whole window.
    pub sensor_valid: [f32; NUM_SENSORS],
    /// Host time of the newest sample in the window.
    pub end_time_ns: u64,
    /// Samples of the window that were missing and bridged by repeating the previous one.
    pub bridged: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WindowError {
    #[error("not enough IMU history yet ({have} of {WINDOW_LEN} samples)")]
    NotEnoughHistory { have: usize },
    #[error("no IMU sample within {max_ms} ms of the frame time")]
    NoSampleNear { max_ms: u64 },
}

#[derive(Debug, Clone, Copy)]
struct Processed {
    sequence: u64,
    host_time_ns: u64,
    gravity: [Vec3; NUM_SENSORS],
    relative_gyro: [Vec3; NUM_SENSORS],
    /// The sample's angular rates, rad/s, sensor axes (for poses between camera frames).
    gyro: [Vec3; NUM_SENSORS],
    valid_mask: u16,
}

/// One kept sample's angular rates (`ImuFeatureBuilder::samples_after`).
#[derive(Debug, Clone, Copy)]
pub struct GyroSample<'a> {
    pub host_time_ns: u64,
    /// rad/s, sensor axes, calibrated bias removed.
    pub gyro: &'a [Vec3; NUM_SENSORS],
    /// Bit i: sensor i delivered data.
    pub valid_mask: u16,
}

/// Runs the orientation filters over the sample stream and serves windows for frames.
pub struct ImuFeatureBuilder {
    filters: [OrientationFilter; NUM_SENSORS],
    /// sensor_from_hand_back rotations at rest, from the glove calibration.
    sensor_from_back: [Mat3; NUM_SENSORS],
    side: HandSide,
    history: Vec<Processed>,
    /// Index in `history` of the newest sample (ring buffer).
    newest: usize,
    len: usize,
    last: Option<(u64, u64)>,
}

impl ImuFeatureBuilder {
    pub fn new(calibration: &GloveCalibration, side: HandSide) -> Self {
        let rest = |i: usize| {
            let r = calibration.sites[i].rest_wrist_from_sensor(1.0).matrix3;
            Mat3::from_cols(r.x_axis.as_vec3(), r.y_axis.as_vec3(), r.z_axis.as_vec3())
        };
        // A right glove's sites are the mirror-conjugates of the left ones, so its
        // sensor_from_back is the left one conjugated by the mirror.
        let back = rest(HAND_BACK);
        let empty = Processed {
            sequence: 0,
            host_time_ns: 0,
            gravity: [Vec3::ZERO; NUM_SENSORS],
            relative_gyro: [Vec3::ZERO; NUM_SENSORS],
            gyro: [Vec3::ZERO; NUM_SENSORS],
            valid_mask: 0,
        };
        let mirror = match side {
            HandSide::Left => Mat3::IDENTITY,
            HandSide::Right => Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0)),
        };
        ImuFeatureBuilder {
            filters: [OrientationFilter::default(); NUM_SENSORS],
            sensor_from_back: std::array::from_fn(|i| mirror * rest(i).transpose() * back * mirror),
            side,
            history: vec![empty; HISTORY],
            newest: 0,
            len: 0,
            last: None,
        }
    }

    /// Feeds the next sample (in sequence order). Allocation-free.
    pub fn push(&mut self, s: &ImuSample) {
        let dt = match self.last {
            Some((_, last_us)) => s.device_time_us.saturating_sub(last_us) as f32 * 1e-6,
            None => 0.0,
        };
        self.last = Some((s.sequence, s.device_time_us));
        let mut p = Processed {
            sequence: s.sequence,
            host_time_ns: s.host_time_ns,
            gravity: [Vec3::ZERO; NUM_SENSORS],
            relative_gyro: [Vec3::ZERO; NUM_SENSORS],
            gyro: s.gyro,
            valid_mask: s.valid_mask,
        };
        for i in 0..NUM_SENSORS {
            if s.valid_mask & (1 << i) != 0 {
                self.filters[i].update(s.accel[i], s.gyro[i], dt);
            } else {
                self.filters[i].reset();
            }
            if self.filters[i].is_initialised() {
                p.gravity[i] = self.filters[i].gravity_in_sensor();
            } else {
                p.valid_mask &= !(1 << i);
            }
        }
        let back_gyro = s.gyro[HAND_BACK];
        let back_ok = p.valid_mask & (1 << HAND_BACK) != 0;
        for i in 1..NUM_SENSORS {
            if back_ok && p.valid_mask & (1 << i) != 0 {
                p.relative_gyro[i] = s.gyro[i] - self.sensor_from_back[i] * back_gyro;
            }
        }
        self.newest = (self.newest + 1) % HISTORY;
        self.history[self.newest] = p;
        self.len = (self.len + 1).min(HISTORY);
    }

    /// The filters' gravity directions after the newest sample, sensor axes (zero for a sensor
    /// that is not initialised). For comparisons with other filters; the window reads history.
    pub fn newest_gravity_in_sensors(&self) -> [Vec3; NUM_SENSORS] {
        self.at(0).gravity
    }

    /// The kept samples stamped after `after_ns` and at or before `up_to_ns`, oldest first.
    /// Allocation-free.
    pub fn samples_between(&self, after_ns: u64, up_to_ns: u64) -> impl Iterator<Item = GyroSample<'_>> {
        (0..self.len)
            .rev()
            .map(|age| self.at(age))
            .filter(move |p| p.host_time_ns > after_ns && p.host_time_ns <= up_to_ns)
            .map(|p| GyroSample { host_time_ns: p.host_time_ns, gyro: &p.gyro, valid_mask: p.valid_mask })
    }

    /// Host time of the newest sample (None before the first).
    pub fn newest_time_ns(&self) -> Option<u64> {
        (self.len > 0).then(|| self.at(0).host_time_ns)
    }

    fn at(&self, age: usize) -> &Processed {
        &self.history[(self.newest + HISTORY - age) % HISTORY]
    }

    /// The window ending at the sample nearest to `frame_time_ns + offset_ns`.
    pub fn window(&self, frame_time_ns: u64, offset_ns: i64, out: &mut ImuWindow) -> Result<(), WindowError> {
        if self.len < WINDOW_LEN {
            return Err(WindowError::NotEnoughHistory { have: self.len });
        }
        let target = frame_time_ns as i64 + offset_ns;
        let (mut best_age, mut best_dist) = (0, i64::MAX);
        for age in 0..self.len {
            let d = (self.at(age).host_time_ns as i64 - target).abs();
            if d < best_dist {
                (best_age, best_dist) = (age, d);
            }
        }
        const MAX_MS: u64 = 20;
        if best_dist > (MAX_MS * 1_000_000) as i64 {
            return Err(WindowError::NoSampleNear { max_ms: MAX_MS });
        }
        if best_age + WINDOW_LEN > self.len {
            return Err(WindowError::NotEnoughHistory { have: self.len - best_age });
        }
        self.fill(best_age, out);
        Ok(())
    }

    /// Fills the window whose newest sample is `end_age` samples old. Missing sequence numbers
    /// inside the window are bridged with the previous sample and counted.
    fn fill(&self, end_age: usize, out: &mut ImuWindow) {
        let end = self.at(end_age);
        out.end_time_ns = end.host_time_ns;
        out.bridged = 0;
        let mut valid = end.valid_mask;
        let mut age = end_age;
        for slot in (0..WINDOW_LEN).rev() {
            let wanted = end.sequence.saturating_sub((WINDOW_LEN - 1 - slot) as u64);
            // Step back through history to the newest sample at or before `wanted`.
            while age + 1 < self.len && self.at(age).sequence > wanted {
                age += 1;
            }
            let p = self.at(age);
            if p.sequence != wanted {
                out.bridged += 1;
            }
            valid &= p.valid_mask;
            for i in 0..NUM_SENSORS {
                out.features[slot][i] = canonical_polar(self.side, p.gravity[i]).to_array();
            }
            for i in 1..NUM_SENSORS {
                out.features[slot][GRAVITY_FEATURES + i - 1] =
                    canonical_axial(self.side, p.relative_gyro[i]).to_array();
            }
        }
        out.sensor_valid = std::array::from_fn(|i| if valid & (1 << i) != 0 { 1.0 } else { 0.0 });
    }
}

impl Default for ImuWindow {
    fn default() -> Self {
        ImuWindow {
            features: [[[0.0; 3]; FEATURES]; WINDOW_LEN],
            sensor_valid: [0.0; NUM_SENSORS],
            end_time_ns: 0,
            bridged: 0,
        }
    }
}

/// A right glove's sensor frames are mirror images of the left one's: polar vectors (gravity)
/// map with x negated, axial vectors (angular rate) with y and z negated.
fn canonical_polar(side: HandSide, v: Vec3) -> Vec3 {
    match side {
        HandSide::Left => v,
        HandSide::Right => Vec3::new(-v.x, v.y, v.z),
    }
}

fn canonical_axial(side: HandSide, v: Vec3) -> Vec3 {
    match side {
        HandSide::Left => v,
        HandSide::Right => Vec3::new(v.x, -v.y, -v.z),
    }
}
