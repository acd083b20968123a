//! The glove's 12 sensor sites: which skinning frame each IMU is mounted on, and where, in the
//! canonical (left) rest wrist frame. The default calibration lives in
//! `calib/glove_default.json`; its format is documented in `docs/calibration.md`.

use glam::{DAffine3, DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::json::{JsonFile, JsonFileError};
use thiserror::Error;

use crate::hand::{HandModel, HandSide, SkinningFrames};

pub const NUM_SENSORS: usize = avi_ht_drivers::glove::protocol::SENSOR_COUNT;
/// The hand-back sensor: the reference of the wrist-relative gyro features.
pub const HAND_BACK: usize = 0;

/// Sensor order on the wire and in every tensor.
pub const SENSOR_NAMES: [&str; NUM_SENSORS] = [
    "hand_back",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_distal",
    "middle_proximal",
    "middle_distal",
    "ring_proximal",
    "ring_distal",
    "pinky_proximal",
    "pinky_distal",
];

/// Which finger (0 thumb .. 4 pinky) a sensor sits on; None for the hand back.
pub const SENSOR_FINGER: [Option<usize>; NUM_SENSORS] =
    [None, Some(0), Some(0), Some(0), Some(1), Some(1), Some(2), Some(2), Some(3), Some(3), Some(4), Some(4)];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorSite {
    pub name: String,
    /// Skinning frame (0..17) the sensor is rigidly attached to.
    pub frame: u8,
    /// Sensor origin in the canonical rest wrist frame, mm, for a hand of scale 1.
    pub position_mm: [f64; 3],
    /// Rotation rest_wrist_from_sensor as a unit quaternion [w, x, y, z].
    pub rotation_wxyz: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GloveCalibration {
    pub format: String,
    pub sites: Vec<SensorSite>,
    /// Per-sensor gyroscope bias in rad/s, sensor axes (subtracted from readings).
    pub gyro_bias_radps: Vec<[f64; 3]>,
}

pub const GLOVE_CALIBRATION_FORMAT: &str = "avi-ht-glove-calibration/1";

#[derive(Debug, Error)]
pub enum GloveCalibrationError {
    #[error(transparent)]
    File(#[from] JsonFileError),
    #[error("glove calibration: {0}")]
    Invalid(String),
}

impl SensorSite {
    pub fn rest_wrist_from_sensor(&self, hand_scale: f64) -> DAffine3 {
        let [w, x, y, z] = self.rotation_wxyz;
        DAffine3::from_rotation_translation(
            DQuat::from_xyzw(x, y, z, w).normalize(),
            DVec3::from_array(self.position_mm) * hand_scale,
        )
    }
}

impl GloveCalibration {
    /// Our default glove on our default hand: each sensor on the back of its segment.
    pub fn default_for(model: &HandModel) -> Self {
        let unscaled = HandModel { hand_scale: 1.0, ..model.clone() };
        let j = |i: usize| unscaled.joint_point(i);
        let l = |i: usize| unscaled.landmark_rest(i);
        let axis = |i: usize| unscaled.joint_axis(i);
        // (frame, segment start, segment end, flexion axis, fraction along, height above the bone axis)
        let mut specs = vec![(1u8, DVec3::ZERO, l(11), -DVec3::Z, 0.55, 16.0)];
        specs.push((2, j(0), j(2), axis(0), 0.5, 13.0));
        specs.push((3, j(2), j(3), axis(2), 0.5, 11.0));
        specs.push((4, j(3), l(0), axis(3), 0.45, 10.0));
        for f in 0..4 {
            let j0 = 4 + 4 * f;
            let frame0 = 5 + 3 * f as u8;
            specs.push((frame0, j(j0 + 1), j(j0 + 2), axis(j0 + 1), 0.5, 11.0));
            specs.push((frame0 + 2, j(j0 + 3), l(1 + f), axis(j0 + 3), 0.45, 9.5));
        }
        let sites = specs
            .into_iter()
            .zip(SENSOR_NAMES)
            .map(|((frame, a, b, flex_axis, along, height), name)| {
                let x = (b - a).normalize();
                let z = x.cross(flex_axis).normalize(); // dorsal: away from the flexion direction
                let y = z.cross(x);
                let q = DQuat::from_mat3(&DMat3::from_cols(x, y, z));
                SensorSite {
                    name: name.to_string(),
                    frame,
                    position_mm: (a + (b - a) * along + z * height).to_array(),
                    rotation_wxyz: [q.w, q.x, q.y, q.z],
                }
            })
            .collect();
        GloveCalibration {
            format: GLOVE_CALIBRATION_FORMAT.to_string(),
            sites,
            gyro_bias_radps: vec![[0.0; 3]; NUM_SENSORS],
        }
    }

    /// world_from_sensor for every site of a posed hand. For a right glove each site is the
    /// mirror-conjugate of the left one, so sensor frames stay right-handed.
    pub fn world_from_sensors(
        &self,
        frames: &SkinningFrames,
        hand_scale: f64,
        side: HandSide,
    ) -> [DAffine3; NUM_SENSORS] {
        let mirror = DAffine3::from_mat3(side.mirror());
        std::array::from_fn(|i| {
            let site = &self.sites[i];
            frames[site.frame as usize] * mirror * site.rest_wrist_from_sensor(hand_scale) * mirror
        })
    }
}

impl JsonFile for GloveCalibration {
    const WHAT: &'static str = "glove calibration";
    type Error = GloveCalibrationError;

    fn validate(&self) -> Result<(), GloveCalibrationError> {
        let invalid = |m: String| Err(GloveCalibrationError::Invalid(m));
        if self.format != GLOVE_CALIBRATION_FORMAT {
            return invalid(format!("format `{}`, expected `{GLOVE_CALIBRATION_FORMAT}`", self.format));
        }
        if self.sites.len() != NUM_SENSORS {
            return invalid(format!("`sites` has {} entries, expected {NUM_SENSORS}", self.sites.len()));
        }
        if self.gyro_bias_radps.len() != NUM_SENSORS {
            return invalid(format!(
                "`gyro_bias_radps` has {} entries, expected {NUM_SENSORS}",
                self.gyro_bias_radps.len()
            ));
        }
        for (i, s) in self.sites.iter().enumerate() {
            if s.name != SENSOR_NAMES[i] {
                return invalid(format!("sites[{i}].name is `{}`, expected `{}`", s.name, SENSOR_NAMES[i]));
            }
            if s.frame as usize >= crate::hand::NUM_FRAMES {
                return invalid(format!("sites[{i}].frame {} is not a skinning frame", s.frame));
            }
            let n = s.rotation_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (n - 1.0).abs() > 1e-3 {
                return invalid(format!("sites[{i}].rotation_wxyz has norm {n}, expected 1"));
            }
        }
        Ok(())
    }
}
