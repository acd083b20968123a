//! The paper's Table 1 metrics, defined as in `models/avi_ht/losses.py` (`table_row`,
//! `pck_auc`) so that `avi-ht eval` and `models/evaluate` compute the same numbers from the
//! same errors: MKPE over the 21 landmarks, F.MKPE over the 5 fingertips, `.T` with the
//! ground-truth wrist, P.A the area under the PCK curve of per-frame mean errors (0..50 mm, 101
//! thresholds, trapezoidal, as 0..100).

use serde::Serialize;

use avi_ht_core::hand::NUM_LANDMARKS;

/// Landmarks 0-4 are the fingertips (`docs/hand-model.md`).
pub const FINGERTIPS: std::ops::Range<usize> = 0..5;
pub const PCK_MAX_MM: f64 = 50.0;
pub const PCK_STEPS: usize = 101;

/// Per-landmark errors of one frame, mm.
#[derive(Debug, Clone, Copy)]
pub struct FrameErrors {
    /// With the predicted wrist; None when the mode has no wrist (IMU only).
    pub full: Option<[f32; NUM_LANDMARKS]>,
    /// With the ground-truth wrist (the `.T` metrics: articulation only).
    pub aligned: [f32; NUM_LANDMARKS],
}

/// One row of Table 1. The wrist metrics are None for a mode without a wrist.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TableRow {
    pub frames: usize,
    #[serde(rename = "MKPE")]
    pub mkpe: Option<f64>,
    #[serde(rename = "F.MKPE")]
    pub f_mkpe: Option<f64>,
    #[serde(rename = "MKPE.T")]
    pub mkpe_t: f64,
    #[serde(rename = "F.MKPE.T")]
    pub f_mkpe_t: f64,
    #[serde(rename = "P.A")]
    pub pa: Option<f64>,
    #[serde(rename = "P.A.T")]
    pub pa_t: f64,
}

/// The metric names in Table 1's column order.
pub const COLUMNS: [&str; 6] = ["MKPE", "F.MKPE", "MKPE.T", "F.MKPE.T", "P.A", "P.A.T"];

impl TableRow {
    /// A metric by its Table 1 name.
    pub fn get(&self, column: &str) -> Option<f64> {
        match column {
            "MKPE" => self.mkpe,
            "F.MKPE" => self.f_mkpe,
            "MKPE.T" => Some(self.mkpe_t),
            "F.MKPE.T" => Some(self.f_mkpe_t),
            "P.A" => self.pa,
            "P.A.T" => Some(self.pa_t),
            _ => None,
        }
    }
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// Area under the PCK curve of per-frame mean errors, thresholds 0..`PCK_MAX_MM` in
/// `PCK_STEPS` steps, trapezoidal, normalised to 0..100.
pub fn pck_auc(per_frame_mm: &[f64]) -> f64 {
    if per_frame_mm.is_empty() {
        return f64::NAN;
    }
    let mut sorted = per_frame_mm.to_vec();
    sorted.sort_by(f64::total_cmp);
    let step = PCK_MAX_MM / (PCK_STEPS - 1) as f64;
    let pck = |t: f64| sorted.partition_point(|&e| e <= t) as f64 / sorted.len() as f64;
    let curve: Vec<f64> = (0..PCK_STEPS).map(|k| pck(k as f64 * step)).collect();
    let area: f64 = curve.windows(2).map(|w| 0.5 * (w[0] + w[1]) * step).sum();
    area / PCK_MAX_MM * 100.0
}

/// Table 1 over `frames`; the wrist metrics only when every frame has them.
pub fn table_row(frames: &[&FrameErrors]) -> TableRow {
    let per_landmark = |e: &[f32; NUM_LANDMARKS]| mean(e.iter().map(|&v| v as f64));
    let tips = |e: &[f32; NUM_LANDMARKS]| mean(e[FINGERTIPS].iter().map(|&v| v as f64));
    let aligned_frame: Vec<f64> = frames.iter().map(|f| per_landmark(&f.aligned)).collect();
    let full: Option<Vec<&[f32; NUM_LANDMARKS]>> =
        if frames.is_empty() { None } else { frames.iter().map(|f| f.full.as_ref()).collect() };
    let full_frame: Option<Vec<f64>> = full.as_ref().map(|v| v.iter().map(|e| per_landmark(e)).collect());
    TableRow {
        frames: frames.len(),
        mkpe: full_frame.as_ref().map(|v| mean(v.iter().copied())),
        f_mkpe: full.as_ref().map(|v| mean(v.iter().map(|e| tips(e)))),
        mkpe_t: mean(aligned_frame.iter().copied()),
        f_mkpe_t: mean(frames.iter().map(|f| tips(&f.aligned))),
        pa: full_frame.as_ref().map(|v| pck_auc(v)),
        pa_t: pck_auc(&aligned_frame),
    }
}

/// Area under the ROC curve of a score that should be higher for `positive` than `negative`:
/// the chance that a random positive scores above a random negative (ties count a half). None
/// when either is empty.
pub fn roc_auc(positive: &[f64], negative: &[f64]) -> Option<f64> {
    if positive.is_empty() || negative.is_empty() {
        return None;
    }
    let mut all: Vec<(f64, bool)> =
        positive.iter().map(|&s| (s, true)).chain(negative.iter().map(|&s| (s, false))).collect();
    // NaN scores rank lowest (a NaN confidence is none).
    all.sort_by(|a, b| {
        let key = |v: f64| if v.is_nan() { f64::NEG_INFINITY } else { v };
        key(a.0).total_cmp(&key(b.0))
    });
    // Mann-Whitney: the sum of the positives' ranks, ties given their mean rank.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let mean_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum += all[i..=j].iter().filter(|x| x.1).count() as f64 * mean_rank;
        i = j + 1;
    }
    let (p, n) = (positive.len() as f64, negative.len() as f64);
    Some((rank_sum - p * (p + 1.0) / 2.0) / (p * n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(full: Option<f32>, aligned: f32, tip_extra: f32) -> FrameErrors {
        let mut a = [aligned; NUM_LANDMARKS];
        for v in &mut a[FINGERTIPS] {
            *v += tip_extra;
        }
        FrameErrors { full: full.map(|f| [f; NUM_LANDMARKS]), aligned: a }
    }

    #[test]
    fn pck_auc_matches_the_closed_form() {
        // Every frame at 10 mm: PCK is 0 below 10 mm and 1 from 10 mm on; with 0.5-mm steps the
        // trapezoid adds half a step at the jump: (40 + 0.25) / 50.
        assert!((pck_auc(&[10.0, 10.0]) - 80.5).abs() < 1e-9);
        // Zero error everywhere: the whole area.
        assert!((pck_auc(&[0.0]) - 100.0).abs() < 1e-9);
        // Beyond the range: nothing.
        assert_eq!(pck_auc(&[60.0, 80.0]), 0.0);
        // Half the frames perfect, half beyond: half the area.
        assert!((pck_auc(&[0.0, 99.0]) - 50.0).abs() < 1e-9);
        assert!(pck_auc(&[]).is_nan());
    }

    #[test]
    fn table_row_means_landmarks_fingertips_and_frames() {
        let a = frame(Some(4.0), 2.0, 21.0);
        let b = frame(Some(8.0), 4.0, 0.0);
        let row = table_row(&[&a, &b]);
        assert_eq!(row.frames, 2);
        assert!((row.mkpe.unwrap() - 6.0).abs() < 1e-6);
        assert!((row.f_mkpe.unwrap() - 6.0).abs() < 1e-6);
        // Frame a: (21 * 2 + 5 * 21) / 21 = 7 mm aligned; frame b: 4 mm.
        assert!((row.mkpe_t - 5.5).abs() < 1e-6);
        // Fingertips: 23 and 4.
        assert!((row.f_mkpe_t - 13.5).abs() < 1e-6);
        // Per-frame 4 and 8 mm: PCK ramps to 0.5 over 3.5..4 mm and to 1 over 7.5..8 mm:
        // (0.125 + 1.75 + 0.375 + 42) / 50.
        assert!((row.pa.unwrap() - 88.5).abs() < 1e-9);
    }

    #[test]
    fn a_mode_without_a_wrist_has_only_the_aligned_metrics() {
        let a = frame(None, 2.0, 0.0);
        let b = frame(Some(8.0), 4.0, 0.0);
        let row = table_row(&[&a, &b]);
        assert_eq!((row.mkpe, row.f_mkpe, row.pa), (None, None, None));
        assert!((row.mkpe_t - 3.0).abs() < 1e-6);
        assert_eq!(row.get("MKPE"), None);
        assert_eq!(row.get("MKPE.T"), Some(row.mkpe_t));
    }

    #[test]
    fn roc_auc_is_one_for_a_perfect_score_a_half_for_ties_and_counts_pairs() {
        assert_eq!(roc_auc(&[0.9, 0.8], &[0.1, 0.2]), Some(1.0));
        assert_eq!(roc_auc(&[0.1], &[0.9]), Some(0.0));
        assert_eq!(roc_auc(&[0.5, 0.5], &[0.5]), Some(0.5));
        // Pairs: (0.9 > 0.4), (0.9 > 0.6), (0.3 < 0.4), (0.3 < 0.6): 2 of 4.
        assert_eq!(roc_auc(&[0.9, 0.3], &[0.4, 0.6]), Some(0.5));
        assert_eq!(roc_auc(&[0.7], &[0.2, 0.8, 0.7]), Some((1.0 + 0.0 + 0.5) / 3.0));
        assert_eq!(roc_auc(&[], &[0.1]), None);
        assert_eq!(roc_auc(&[f64::NAN], &[0.0]), Some(0.0), "NaN ranks lowest");
    }
}
