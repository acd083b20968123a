//! The hand model: joint axes, rest positions, skinning and limits, in the UmeTrack-style JSON
//! format (see `docs/hand-model.md`). Units: millimetres and radians; the canonical model is a
//! left hand with x from wrist to fingers, thumb towards +z and the palm facing -y.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::json::{JsonFile, JsonFileError};
use thiserror::Error;

pub const NUM_DOFS: usize = 22;
pub const NUM_LANDMARKS: usize = 21;
pub const NUM_FRAMES: usize = 17;
/// "No joint" / "no frame" marker in the index fields of the file format.
pub const NONE: u8 = 255;

/// The 22 degrees of freedom in file order.
pub const DOF_NAMES: [&str; NUM_DOFS] = [
    "THUMB_CMC_FE",
    "THUMB_CMC_AA",
    "THUMB_MCP_FE",
    "THUMB_IP_FE",
    "INDEX_MCP_AA",
    "INDEX_MCP_FE",
    "INDEX_PIP_FE",
    "INDEX_DIP_FE",
    "MIDDLE_MCP_AA",
    "MIDDLE_MCP_FE",
    "MIDDLE_PIP_FE",
    "MIDDLE_DIP_FE",
    "RING_MCP_AA",
    "RING_MCP_FE",
    "RING_PIP_FE",
    "RING_DIP_FE",
    "PINKY_MCP_AA",
    "PINKY_MCP_FE",
    "PINKY_PIP_FE",
    "PINKY_DIP_FE",
    "WRIST_Y",
    "WRIST_Z",
];

/// The 21 landmarks in file order.
pub const LANDMARK_NAMES: [&str; NUM_LANDMARKS] = [
    "THUMB_TIP",
    "INDEX_TIP",
    "MIDDLE_TIP",
    "RING_TIP",
    "PINKY_TIP",
    "WRIST",
    "THUMB_INTERMEDIATE",
    "THUMB_DISTAL",
    "INDEX_PROXIMAL",
    "INDEX_INTERMEDIATE",
    "INDEX_DISTAL",
    "MIDDLE_PROXIMAL",
    "MIDDLE_INTERMEDIATE",
    "MIDDLE_DISTAL",
    "RING_PROXIMAL",
    "RING_INTERMEDIATE",
    "RING_DISTAL",
    "PINKY_PROXIMAL",
    "PINKY_INTERMEDIATE",
    "PINKY_DISTAL",
    "PALM_CENTER",
];

/// Landmark indices of the five fingertips (thumb to pinky).
pub const FINGERTIPS: [usize; 5] = [0, 1, 2, 3, 4];
pub const WRIST_LANDMARK: usize = 5;

/// Skeleton edges between landmarks, for drawing and for bone-length checks. All are rigid
/// except WRIST-THUMB_INTERMEDIATE, which spans the thumb's CMC joint (a metacarpal that moves).
pub const BONES: [(usize, usize); 19] = [
    (5, 6),
    (6, 7),
    (7, 0),
    (5, 8),
    (8, 9),
    (9, 10),
    (10, 1),
    (5, 11),
    (11, 12),
    (12, 13),
    (13, 2),
    (5, 14),
    (14, 15),
    (15, 16),
    (16, 3),
    (5, 17),
    (17, 18),
    (18, 19),
    (19, 4),
];

/// The hand-model file. Field names and shapes follow the UmeTrack-style format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandModel {
    pub joint_rotation_axes: Vec<[f64; 3]>,
    pub joint_rest_positions: Vec<[f64; 3]>,
    #[serde(deserialize_with = "integral::vec")]
    pub joint_frame_index: Vec<u8>,
    #[serde(deserialize_with = "integral::vec")]
    pub joint_parent: Vec<u8>,
    #[serde(deserialize_with = "integral::vec")]
    pub joint_first_child: Vec<u8>,
    #[serde(deserialize_with = "integral::vec")]
    pub joint_next_sibling: Vec<u8>,
    pub landmark_rest_positions: Vec<[f64; 3]>,
    pub landmark_rest_bone_weights: Vec<[f64; 3]>,
    #[serde(deserialize_with = "integral::triples")]
    pub landmark_rest_bone_indices: Vec<[u8; 3]>,
    pub hand_scale: f64,
    pub joint_limits: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh_vertices: Option<Vec<[f64; 3]>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "integral::optional_triples")]
    pub mesh_triangles: Option<Vec<[u32; 3]>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dense_bone_weights: Option<Vec<Vec<f64>>>,
}

/// The index fields (tree links, frame and bone indices, mesh triangles) as integers or as
/// floats with no fraction: UmeTrack's released hand-model files write them as `255.0`. We
/// write integers; a fraction, a negative or an out-of-range value is refused by name.
mod integral {
    use serde::Deserialize;
    use serde::de::{Deserializer, Error};

    fn to<T: TryFrom<u64>, E: Error>(v: f64) -> Result<T, E> {
        if v.fract() != 0.0 || v < 0.0 || !v.is_finite() {
            return Err(E::custom(format!("{v} is not a whole non-negative number")));
        }
        T::try_from(v as u64).map_err(|_| E::custom(format!("{v} is out of range")))
    }

    pub fn vec<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Vec<T>, D::Error> {
        Vec::<f64>::deserialize(d)?.into_iter().map(to).collect()
    }

    pub fn triples<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Vec<[T; 3]>, D::Error> {
        Vec::<[f64; 3]>::deserialize(d)?.into_iter().map(|[a, b, c]| Ok([to(a)?, to(b)?, to(c)?])).collect()
    }

    pub fn optional_triples<'de, D: Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<Option<Vec<[T; 3]>>, D::Error> {
        Option::<Vec<[f64; 3]>>::deserialize(d)?
            .map(|v| v.into_iter().map(|[a, b, c]| Ok([to(a)?, to(b)?, to(c)?])).collect())
            .transpose()
    }
}

#[derive(Debug, Error)]
pub enum HandModelError {
    #[error(transparent)]
    File(#[from] JsonFileError),
    #[error("hand model field `{field}` has {found} entries, expected {expected}")]
    Length { field: &'static str, found: usize, expected: usize },
    #[error("hand model field `{field}`[{index}] is invalid: {why}")]
    Value { field: &'static str, index: usize, why: String },
}

/// The largest `hand_scale` accepted (a hand ten times the canonical one).
pub const MAX_HAND_SCALE: f64 = 10.0;
/// The largest rest-position coordinate accepted, mm in the model's frame before scaling.
pub const MAX_REST_COORDINATE_MM: f64 = 1000.0;

fn check_len<T>(field: &'static str, v: &[T], expected: usize) -> Result<(), HandModelError> {
    if v.len() == expected { Ok(()) } else { Err(HandModelError::Length { field, found: v.len(), expected }) }
}

fn bad(field: &'static str, index: usize, why: impl Into<String>) -> HandModelError {
    HandModelError::Value { field, index, why: why.into() }
}

impl HandModel {
    /// Joints ordered so that every parent comes before its children; None on a cycle.
    pub fn topological_order(&self) -> Option<[usize; NUM_DOFS]> {
        let mut order = [0usize; NUM_DOFS];
        let mut placed = [false; NUM_DOFS];
        let mut n = 0;
        while n < NUM_DOFS {
            let before = n;
            for j in 0..NUM_DOFS {
                let parent = *self.joint_parent.get(j)?;
                let ready = parent == NONE || placed.get(parent as usize).copied().unwrap_or(false);
                if !placed[j] && ready {
                    placed[j] = true;
                    order[n] = j;
                    n += 1;
                }
            }
            if n == before {
                return None;
            }
        }
        Some(order)
    }

    /// The same model for a subject whose hand is `factor` times the size.
    pub fn scaled(&self, factor: f64) -> Self {
        HandModel { hand_scale: self.hand_scale * factor, ..self.clone() }
    }

    pub fn clamp_to_limits(&self, angles: &mut [f64; NUM_DOFS]) {
        for (a, [lo, hi]) in angles.iter_mut().zip(&self.joint_limits) {
            *a = a.clamp(*lo, *hi);
        }
    }

    /// Midpoint of the joint limits (with the wrist at zero).
    pub fn neutral_pose(&self) -> [f64; NUM_DOFS] {
        let mut a = [0.0; NUM_DOFS];
        for (x, [lo, hi]) in a.iter_mut().zip(&self.joint_limits).take(20) {
            *x = 0.5 * (lo + hi);
        }
        a
    }
}

impl JsonFile for HandModel {
    const WHAT: &'static str = "hand model";
    type Error = HandModelError;

    /// Checks shapes, indices, unit axes, weights and limits; names the first bad field.
    fn validate(&self) -> Result<(), HandModelError> {
        check_len("joint_rotation_axes", &self.joint_rotation_axes, NUM_DOFS)?;
        check_len("joint_rest_positions", &self.joint_rest_positions, NUM_DOFS)?;
        check_len("joint_frame_index", &self.joint_frame_index, NUM_DOFS)?;
        check_len("joint_parent", &self.joint_parent, NUM_DOFS)?;
        check_len("joint_first_child", &self.joint_first_child, NUM_DOFS)?;
        check_len("joint_next_sibling", &self.joint_next_sibling, NUM_DOFS)?;
        check_len("landmark_rest_positions", &self.landmark_rest_positions, NUM_LANDMARKS)?;
        check_len("landmark_rest_bone_weights", &self.landmark_rest_bone_weights, NUM_LANDMARKS)?;
        check_len("landmark_rest_bone_indices", &self.landmark_rest_bone_indices, NUM_LANDMARKS)?;
        check_len("joint_limits", &self.joint_limits, NUM_DOFS)?;
        if !(self.hand_scale.is_finite() && self.hand_scale > 0.0 && self.hand_scale <= MAX_HAND_SCALE) {
            return Err(bad("hand_scale", 0, format!("{} is not in (0, {MAX_HAND_SCALE}]", self.hand_scale)));
        }
        // Finite and hand-sized: a file that passes cannot make the forward kinematics overflow.
        for (field, points) in [
            ("joint_rest_positions", &self.joint_rest_positions),
            ("landmark_rest_positions", &self.landmark_rest_positions),
        ] {
            for (i, p) in points.iter().enumerate() {
                if !p.iter().all(|x| x.is_finite() && x.abs() <= MAX_REST_COORDINATE_MM) {
                    return Err(bad(field, i, format!("{p:?} is not within +-{MAX_REST_COORDINATE_MM} mm")));
                }
            }
        }
        for (i, a) in self.joint_rotation_axes.iter().enumerate() {
            let n = DVec3::from_array(*a).length();
            if !((n - 1.0).abs() < 1e-3) {
                return Err(bad("joint_rotation_axes", i, format!("length {n}, expected a unit vector")));
            }
        }
        for (field, links) in [
            ("joint_parent", &self.joint_parent),
            ("joint_first_child", &self.joint_first_child),
            ("joint_next_sibling", &self.joint_next_sibling),
        ] {
            for (i, &l) in links.iter().enumerate() {
                if l != NONE && (l as usize >= NUM_DOFS || l as usize == i) {
                    return Err(bad(field, i, format!("link {l} is not another joint or {NONE}")));
                }
            }
        }
        for (i, &f) in self.joint_frame_index.iter().enumerate() {
            if f != NONE && f as usize >= NUM_FRAMES {
                return Err(bad("joint_frame_index", i, format!("frame {f} >= {NUM_FRAMES}")));
            }
        }
        self.topological_order().ok_or_else(|| bad("joint_parent", 0, "parent links form a cycle"))?;
        for (i, (w, b)) in self.landmark_rest_bone_weights.iter().zip(&self.landmark_rest_bone_indices).enumerate() {
            let sum: f64 = w.iter().sum();
            if (sum - 1.0).abs() > 1e-3 || w.iter().any(|x| *x < 0.0) {
                return Err(bad("landmark_rest_bone_weights", i, format!("weights {w:?} must be >= 0 and sum to 1")));
            }
            if b.iter().zip(w).any(|(&f, &wk)| wk > 0.0 && f as usize >= NUM_FRAMES) {
                return Err(bad("landmark_rest_bone_indices", i, format!("{b:?} names a frame >= {NUM_FRAMES}")));
            }
        }
        for (i, [lo, hi]) in self.joint_limits.iter().enumerate() {
            if !(lo <= hi) {
                return Err(bad("joint_limits", i, format!("min {lo} > max {hi}")));
            }
            if !(lo.abs() <= std::f64::consts::TAU && hi.abs() <= std::f64::consts::TAU) {
                return Err(bad("joint_limits", i, format!("[{lo}, {hi}] is not within +-2 pi rad")));
            }
        }
        Ok(())
    }
}
