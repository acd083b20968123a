//! The hand detector's contract (`docs/detector.md`): its input (each camera's full image,
//! box-filtered down by `DETECTOR_DOWNSAMPLE`), its output grid, and the keypoints it finds.
//! The training shards (`avi-ht dataset --detector`) and the daemon both make the input here,
//! so the network sees the same pixels in training and on the headset.

use glam::DVec2;

use crate::hand::{HandSide, NUM_LANDMARKS, WRIST_LANDMARK};

/// Each camera image is averaged over `DETECTOR_DOWNSAMPLE` x `DETECTOR_DOWNSAMPLE` blocks.
pub const DETECTOR_DOWNSAMPLE: usize = 4;
/// Detector input size per view (640 x 512 cameras / 4).
pub const DETECTOR_WIDTH: usize = 160;
pub const DETECTOR_HEIGHT: usize = 128;
pub const DETECTOR_PIXELS: usize = DETECTOR_WIDTH * DETECTOR_HEIGHT;
/// Input pixels per output cell.
pub const DETECTOR_STRIDE: usize = 16;
pub const DETECTOR_GRID_W: usize = DETECTOR_WIDTH / DETECTOR_STRIDE;
pub const DETECTOR_GRID_H: usize = DETECTOR_HEIGHT / DETECTOR_STRIDE;
pub const DETECTOR_CELLS: usize = DETECTOR_GRID_W * DETECTOR_GRID_H;
/// The landmark whose cell holds a detection: the palm's centre, which stays inside the hand's
/// silhouette in every pose (the wrist can be off the image while the hand is in it).
pub const DETECTOR_ANCHOR: usize = 20;
/// The keypoints a detection gives (landmark indices): the wrist and the index, middle and
/// little finger knuckles (MCP), enough to place and orient the palm.
pub const DETECTOR_KEYPOINTS: [usize; 4] = [WRIST_LANDMARK, 8, 11, 17];
/// Output channels per cell: a presence logit per hand side (left, right), then (dx, dy) per
/// keypoint for each side, in cells from the cell's centre.
pub const DETECTOR_CHANNELS: usize = 2 + 2 * 2 * DETECTOR_KEYPOINTS.len();
/// A view shows a hand when at least this many landmarks project into its image (hidden by an
/// object or not: a hand holding a cup is still a hand to find).
pub const MIN_LANDMARKS_FOR_PRESENCE: usize = 6;

/// Box-filters one camera image (`width` x `height`, row-major u8) into the detector's input,
/// scaled to 0..1. The image must be `DETECTOR_DOWNSAMPLE` times the input size.
pub fn downsample_for_detector(
    image: &[u8],
    width: usize,
    height: usize,
    out: &mut [f32; DETECTOR_PIXELS],
) -> Result<(), DetectionInputError> {
    let f = DETECTOR_DOWNSAMPLE;
    if width != DETECTOR_WIDTH * f || height != DETECTOR_HEIGHT * f || image.len() != width * height {
        return Err(DetectionInputError { width, height, len: image.len() });
    }
    let scale = 1.0 / (255.0 * (f * f) as f32);
    for (y, out_row) in out.chunks_exact_mut(DETECTOR_WIDTH).enumerate() {
        let mut sums = [0u32; DETECTOR_WIDTH];
        for row in image[y * f * width..(y + 1) * f * width].chunks_exact(width) {
            for (sum, block) in sums.iter_mut().zip(row.chunks_exact(f)) {
                *sum += block.iter().map(|&p| p as u32).sum::<u32>();
            }
        }
        for (o, s) in out_row.iter_mut().zip(&sums) {
            *o = *s as f32 * scale;
        }
    }
    Ok(())
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the detector needs {w} x {h} images ({len_want} bytes); got {width} x {height} with {len} bytes",
    w = DETECTOR_WIDTH * DETECTOR_DOWNSAMPLE, h = DETECTOR_HEIGHT * DETECTOR_DOWNSAMPLE,
    len_want = DETECTOR_WIDTH * DETECTOR_DOWNSAMPLE * DETECTOR_HEIGHT * DETECTOR_DOWNSAMPLE
)]
pub struct DetectionInputError {
    pub width: usize,
    pub height: usize,
    pub len: usize,
}

/// Channel of the presence logit for `side`.
pub fn presence_channel(side: HandSide) -> usize {
    match side {
        HandSide::Left => 0,
        HandSide::Right => 1,
    }
}

/// Channel of keypoint `k`'s dx for `side` (dy is the next one).
pub fn offset_channel(side: HandSide, k: usize) -> usize {
    2 + 2 * (presence_channel(side) * DETECTOR_KEYPOINTS.len() + k)
}

/// A camera pixel (full resolution) in detector-input pixels: pixel centres map to centres.
pub fn to_detector_pixel(camera_pixel: DVec2) -> DVec2 {
    let f = DETECTOR_DOWNSAMPLE as f64;
    (camera_pixel + 0.5) / f - 0.5
}

/// The inverse of `to_detector_pixel`.
pub fn to_camera_pixel(detector_pixel: DVec2) -> DVec2 {
    let f = DETECTOR_DOWNSAMPLE as f64;
    (detector_pixel + 0.5) * f - 0.5
}

/// Centre of cell (`cx`, `cy`) in detector-input pixels.
pub fn cell_centre(cx: usize, cy: usize) -> DVec2 {
    let s = DETECTOR_STRIDE as f64;
    DVec2::new((cx as f64 + 0.5) * s - 0.5, (cy as f64 + 0.5) * s - 0.5)
}

/// The cell that holds a detector-input pixel, clamped into the grid.
pub fn cell_of(detector_pixel: DVec2) -> (usize, usize) {
    let s = DETECTOR_STRIDE as f64;
    let clamp = |v: f64, n: usize| ((v + 0.5) / s).floor().clamp(0.0, (n - 1) as f64) as usize;
    (clamp(detector_pixel.x, DETECTOR_GRID_W), clamp(detector_pixel.y, DETECTOR_GRID_H))
}

/// What a view shows of the hand, for training the detector: None when fewer than
/// `MIN_LANDMARKS_FOR_PRESENCE` landmarks project into the image; else the anchor's cell and
/// the keypoints in detector-input pixels (they may lie off the image).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewLabel {
    pub cell: (usize, usize),
    pub keypoints: [DVec2; DETECTOR_KEYPOINTS.len()],
}

/// Labels a view from the landmarks' camera pixels (None: behind the lens or outside the
/// field) and whether each is inside the image.
pub fn label_view(pixels: &[Option<DVec2>; NUM_LANDMARKS], in_image: &[bool; NUM_LANDMARKS]) -> Option<ViewLabel> {
    if in_image.iter().filter(|&&v| v).count() < MIN_LANDMARKS_FOR_PRESENCE {
        return None;
    }
    let anchor = pixels[DETECTOR_ANCHOR].or_else(|| {
        // The palm centre out of the lens's field: the mean of what projects stands in.
        let seen: Vec<DVec2> = pixels.iter().zip(in_image).filter(|(_, v)| **v).filter_map(|(p, _)| *p).collect();
        (!seen.is_empty()).then(|| seen.iter().copied().sum::<DVec2>() / seen.len() as f64)
    })?;
    let mut keypoints = [DVec2::ZERO; DETECTOR_KEYPOINTS.len()];
    for (k, &l) in keypoints.iter_mut().zip(&DETECTOR_KEYPOINTS) {
        *k = to_detector_pixel(pixels[l]?);
    }
    Some(ViewLabel { cell: cell_of(to_detector_pixel(anchor)), keypoints })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_downsampled_image_is_the_block_mean() {
        let (w, h) = (DETECTOR_WIDTH * 4, DETECTOR_HEIGHT * 4);
        let image: Vec<u8> = (0..w * h).map(|i| ((i % w) / 4 % 2 * 200 + (i / w) % 4) as u8).collect();
        let mut out = [0.0; DETECTOR_PIXELS];
        downsample_for_detector(&image, w, h, &mut out).unwrap();
        // Block (0, 0): columns 0..4 (value 0 + row), rows 0..4: mean of 0,1,2,3 = 1.5.
        assert!((out[0] - 1.5 / 255.0).abs() < 1e-6);
        // Block (1, 0): columns 4..8 are 200 + row.
        assert!((out[1] - 201.5 / 255.0).abs() < 1e-6);
        assert!((out[DETECTOR_WIDTH + 1] - 201.5 / 255.0).abs() < 1e-6);
    }

    #[test]
    fn a_wrong_image_size_is_refused_with_both_sizes() {
        let mut out = [0.0; DETECTOR_PIXELS];
        let err = downsample_for_detector(&[0; 100], 10, 10, &mut out).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("640 x 512") && text.contains("10 x 10"), "{text}");
        assert!(downsample_for_detector(&[0; 640 * 511], 640, 512, &mut out).is_err(), "short buffer");
    }

    #[test]
    fn pixel_scales_round_trip_and_cells_clamp() {
        let p = DVec2::new(123.25, 400.5);
        assert!((to_camera_pixel(to_detector_pixel(p)) - p).length() < 1e-12);
        assert_eq!(to_detector_pixel(DVec2::new(1.5, 1.5)), DVec2::new(0.0, 0.0), "block centre");
        assert_eq!(cell_of(cell_centre(3, 5)), (3, 5));
        assert_eq!(cell_of(DVec2::new(-40.0, 9999.0)), (0, DETECTOR_GRID_H - 1));
        assert_eq!(DETECTOR_GRID_W * DETECTOR_STRIDE, DETECTOR_WIDTH);
    }

    #[test]
    fn channels_of_both_sides_do_not_overlap() {
        let mut used = vec![0; DETECTOR_CHANNELS];
        for side in [HandSide::Left, HandSide::Right] {
            used[presence_channel(side)] += 1;
            for k in 0..DETECTOR_KEYPOINTS.len() {
                used[offset_channel(side, k)] += 1;
                used[offset_channel(side, k) + 1] += 1;
            }
        }
        assert!(used.iter().all(|&u| u == 1), "{used:?}");
    }

    #[test]
    fn a_view_with_too_few_landmarks_in_the_image_has_no_hand() {
        let pixels = [Some(DVec2::new(300.0, 200.0)); NUM_LANDMARKS];
        let mut in_image = [false; NUM_LANDMARKS];
        in_image[..MIN_LANDMARKS_FOR_PRESENCE - 1].fill(true);
        assert_eq!(label_view(&pixels, &in_image), None);
        in_image[MIN_LANDMARKS_FOR_PRESENCE] = true;
        let label = label_view(&pixels, &in_image).expect("enough landmarks");
        assert_eq!(label.cell, cell_of(to_detector_pixel(DVec2::new(300.0, 200.0))));
    }
}
