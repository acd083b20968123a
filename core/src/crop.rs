//! Perspective crops: a virtual 96x96 pinhole camera at a real camera's centre, turned to look
//! at the hand, rolled so the hand is upright, mirrored for right hands, resampled bilinearly
//! from the fisheye image. The same code serves the dataset export and the tracker.
//! Contract: `docs/model-contract.md`.

use glam::{DAffine3, DMat3, DVec2, DVec3};

use crate::camera::FisheyeCamera;
use crate::hand::{HandModel, HandSide, NUM_DOFS, NUM_LANDMARKS, WRIST_LANDMARK};

pub const CROP_SIZE: usize = 96;
pub const CROP_PIXELS: usize = CROP_SIZE * CROP_SIZE;
pub const CROP_PRINCIPAL_POINT: f64 = 47.5;
/// The hand points fill this share of the crop's half-width.
pub const CROP_FILL: f64 = 0.95;
/// A view is used when at least this share of the tracked landmarks is inside the image.
pub const MIN_LANDMARKS_IN_VIEW: f64 = 0.6;
const MIDDLE_MCP: usize = 11;

/// The virtual camera of one crop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropCamera {
    pub focal_px: f64,
    /// camera_from_crop: columns are the crop's x (right), y (down), z (forward) axes in the
    /// real camera's frame. For a right hand x is negated (a reflection), so the crop shows a
    /// left hand.
    pub camera_from_crop: DMat3,
}

/// Points that bound the hand wherever its fingers go: landmarks of the tracked pose and of
/// the neutral and open poses under the same wrist transform (3 x 21 points).
pub fn hand_points(
    model: &HandModel,
    angles: &[f64; NUM_DOFS],
    frame_from_wrist: DAffine3,
    side: HandSide,
) -> [DVec3; 3 * NUM_LANDMARKS] {
    let tracked = model.landmarks(angles, frame_from_wrist, side);
    let neutral = model.landmarks(&model.neutral_pose(), frame_from_wrist, side);
    let open = model.landmarks(&[0.0; NUM_DOFS], frame_from_wrist, side);
    std::array::from_fn(|i| match i / NUM_LANDMARKS {
        0 => tracked[i],
        1 => neutral[i - NUM_LANDMARKS],
        _ => open[i - 2 * NUM_LANDMARKS],
    })
}

impl CropCamera {
    /// Plans the crop of `camera` for hand points given in that camera's frame (the first 21
    /// being the tracked pose's landmarks). None when too little of the hand is in view.
    pub fn plan(
        camera: &FisheyeCamera,
        points_in_camera: &[DVec3; 3 * NUM_LANDMARKS],
        side: HandSide,
    ) -> Option<CropCamera> {
        let tracked = &points_in_camera[..NUM_LANDMARKS];
        let inside = tracked.iter().filter(|p| camera.project(**p).is_some_and(|px| camera.in_image(px, 0.0))).count();
        if (inside as f64) < MIN_LANDMARKS_IN_VIEW * NUM_LANDMARKS as f64 {
            return None;
        }
        let (lo, hi) = points_in_camera
            .iter()
            .fold((DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let z = ((lo + hi) * 0.5).try_normalize()?;
        // Upright: the wrist-to-middle-knuckle direction points up in the crop (-y).
        let up = tracked[MIDDLE_MCP] - tracked[WRIST_LANDMARK];
        let up = (up - z * up.dot(z)).try_normalize().unwrap_or_else(|| -(DVec3::Y - z * z.y).normalize_or(DVec3::X));
        let y = -up;
        let mut x = y.cross(z);
        if side == HandSide::Right {
            x = -x;
        }
        let camera_from_crop = DMat3::from_cols(x, y, z);
        let crop_from_camera = camera_from_crop.inverse();
        let mut extent: f64 = 0.0;
        for p in points_in_camera {
            let q = crop_from_camera * *p;
            if q.z <= 1.0 {
                return None; // hand behind or at the camera
            }
            extent = extent.max((q.x / q.z).abs()).max((q.y / q.z).abs());
        }
        let focal_px = CROP_FILL * (CROP_SIZE as f64 / 2.0) / extent.max(1e-6);
        Some(CropCamera { focal_px, camera_from_crop })
    }

    /// rig_from_crop: the crop camera's pose in the rig (rotation may be a reflection).
    pub fn rig_from_crop(&self, rig_from_camera: DAffine3) -> DAffine3 {
        DAffine3 { matrix3: rig_from_camera.matrix3 * self.camera_from_crop, translation: rig_from_camera.translation }
    }

    /// Pixel of the crop through which a point in the real camera's frame is seen.
    pub fn project(&self, point_in_camera: DVec3) -> Option<DVec2> {
        let q = self.camera_from_crop.inverse() * point_in_camera;
        (q.z > 0.0).then(|| DVec2::new(q.x / q.z, q.y / q.z) * self.focal_px + DVec2::splat(CROP_PRINCIPAL_POINT))
    }

    /// Resamples the crop from an 8-bit image of `camera`; values in [0, 1], 0 outside the image.
    ///
    /// The fisheye projection is evaluated exactly on a coarse grid (every 8 crop pixels) and
    /// interpolated in between: the map is smooth, so this is accurate to a few hundredths of
    /// a pixel and removes ~98% of the trigonometry from the per-frame path. Allocation-free.
    pub fn sample(&self, camera: &FisheyeCamera, image: &[u8], out: &mut [f32; CROP_PIXELS]) {
        const NODES: usize = CROP_SIZE / GRID_STEP + 1;
        let mut grid = [[None::<DVec2>; NODES]; NODES];
        for (j, row) in grid.iter_mut().enumerate() {
            for (i, node) in row.iter_mut().enumerate() {
                *node = self.image_point((i * GRID_STEP) as f64, (j * GRID_STEP) as f64, camera);
            }
        }
        let (w, h) = (camera.width as usize, camera.height as usize);
        let inv = 1.0 / GRID_STEP as f64;
        for v in 0..CROP_SIZE {
            let (gj, fy) = (v / GRID_STEP, (v % GRID_STEP) as f64 * inv);
            for u in 0..CROP_SIZE {
                let (gi, fx) = (u / GRID_STEP, (u % GRID_STEP) as f64 * inv);
                let corners = (grid[gj][gi], grid[gj][gi + 1], grid[gj + 1][gi], grid[gj + 1][gi + 1]);
                let px = match corners {
                    (Some(a), Some(b), Some(c), Some(d)) => {
                        let top = a + (b - a) * fx;
                        let bottom = c + (d - c) * fx;
                        Some(top + (bottom - top) * fy)
                    }
                    // Near the edge of the lens's field: project this pixel exactly.
                    _ => self.image_point(u as f64, v as f64, camera),
                };
                out[v * CROP_SIZE + u] = match px {
                    Some(p) => bilinear(image, w, h, p),
                    None => 0.0,
                };
            }
        }
    }

    /// Fisheye image point seen through crop pixel (u, v).
    fn image_point(&self, u: f64, v: f64, camera: &FisheyeCamera) -> Option<DVec2> {
        let ray =
            DVec3::new((u - CROP_PRINCIPAL_POINT) / self.focal_px, (v - CROP_PRINCIPAL_POINT) / self.focal_px, 1.0);
        camera.project(self.camera_from_crop * ray)
    }
}

/// Where a view's crop camera sits, in the contract's layout (`crop_intrinsics`, `rig_from_crop`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewGeometry {
    /// f, cx, cy.
    pub intrinsics: [f32; 3],
    /// Row-major 4x4, mm.
    pub rig_from_crop: [f32; 16],
}

/// One view's crop for the model: planned from hand points in the rig (`hand_points` of the
/// prior pose), sampled from the camera's 8-bit image and quantised to 8 bits (the level the
/// training shards store, so the tracker feeds the model exactly what it was trained on).
/// None when too little of the hand is in this camera's view. The one implementation shared by
/// the dataset export and the tracker. Allocation-free.
pub fn crop_view(
    camera: &FisheyeCamera,
    image: &[u8],
    points_in_rig: &[DVec3; 3 * NUM_LANDMARKS],
    side: HandSide,
    pixels: &mut [u8; CROP_PIXELS],
) -> Option<ViewGeometry> {
    let rig_from_camera = camera.rig_from_camera();
    let camera_from_rig = rig_from_camera.inverse();
    let points = points_in_rig.map(|p| camera_from_rig.transform_point3(p));
    let plan = CropCamera::plan(camera, &points, side)?;
    let mut crop = [0f32; CROP_PIXELS];
    plan.sample(camera, image, &mut crop);
    for (dst, src) in pixels.iter_mut().zip(&crop) {
        *dst = (src * 255.0).round() as u8;
    }
    Some(ViewGeometry {
        intrinsics: [plan.focal_px as f32, CROP_PRINCIPAL_POINT as f32, CROP_PRINCIPAL_POINT as f32],
        rig_from_crop: affine_to_row_major(plan.rig_from_crop(rig_from_camera)),
    })
}

/// A rigid (or reflecting) transform as a row-major 4x4, the contract's matrix layout.
pub fn affine_to_row_major(a: DAffine3) -> [f32; 16] {
    let m = a.matrix3;
    let t = a.translation;
    [
        m.x_axis.x, m.y_axis.x, m.z_axis.x, t.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, t.y, m.x_axis.z, m.y_axis.z,
        m.z_axis.z, t.z, 0.0, 0.0, 0.0, 1.0,
    ]
    .map(|v| v as f32)
}

/// Spacing of the exactly projected grid, crop pixels (96 / 8 = 12 cells).
const GRID_STEP: usize = 8;

/// Bilinear sample of an 8-bit image at `p` (pixel centres at integers), scaled to [0, 1];
/// 0 outside the image.
fn bilinear(image: &[u8], w: usize, h: usize, p: DVec2) -> f32 {
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= (w - 1) as f64 && p.y <= (h - 1) as f64) {
        return 0.0;
    }
    let get = |x: usize, y: usize| image.get(y * w + x).copied().unwrap_or(0) as f32;
    let (x0, y0) = (p.x as usize, p.y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((p.x - x0 as f64) as f32, (p.y - y0 as f64) as f32);
    let top = get(x0, y0) * (1.0 - fx) + get(x1, y0) * fx;
    let bottom = get(x0, y1) * (1.0 - fx) + get(x1, y1) * fx;
    (top * (1.0 - fy) + bottom * fy) * (1.0 / 255.0)
}
