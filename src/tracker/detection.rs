//! What the hand detector's output grid means for the tracker (`docs/detector.md`): one view's
//! detection of the tracked hand's side, a wrist pose from the detections of both views (or one),
//! and how far a tracked pose is from what the detector sees. Pure functions of the grid and
//! the calibration, so each is tested on fixtures.

use glam::{DAffine3, DMat3, DQuat, DVec2, DVec3};

use avi_ht_core::camera::CameraRig;
use avi_ht_core::contract::VIEWS;
use avi_ht_core::detection::{
    DETECTOR_CELLS, DETECTOR_GRID_W, DETECTOR_KEYPOINTS, DETECTOR_STRIDE, cell_centre, offset_channel,
    presence_channel, to_camera_pixel,
};
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS};

use super::acquire::Prior;

const KEYPOINTS: usize = DETECTOR_KEYPOINTS.len();

/// One view's detection of one hand side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewDetection {
    /// Sigmoid of the best cell's presence logit.
    pub presence: f32,
    /// Wrist, index, middle and little knuckles, camera pixels.
    pub keypoints_px: [DVec2; KEYPOINTS],
}

/// Decodes view `view` of the output grid ([view][channel][cell]) for `side`.
pub fn decode_view(grid: &[f32], view: usize, side: HandSide) -> ViewDetection {
    let per_view = grid.len() / VIEWS;
    let at = |channel: usize, cell: usize| grid[view * per_view + channel * DETECTOR_CELLS + cell];
    let presence_ch = presence_channel(side);
    let best = (0..DETECTOR_CELLS).fold(0, |b, c| if at(presence_ch, c) > at(presence_ch, b) { c } else { b });
    let centre = cell_centre(best % DETECTOR_GRID_W, best / DETECTOR_GRID_W);
    let stride = DETECTOR_STRIDE as f64;
    let keypoints_px = std::array::from_fn(|k| {
        let c = offset_channel(side, k);
        let detector_px = centre + DVec2::new(at(c, best) as f64, at(c + 1, best) as f64) * stride;
        to_camera_pixel(detector_px)
    });
    let logit = at(presence_ch, best);
    ViewDetection { presence: 1.0 / (1.0 + (-logit).exp()), keypoints_px }
}

/// The detector's keypoints in the wrist frame of `hand` with its fingers at `angles`.
pub fn keypoints_in_wrist(hand: &HandModel, angles: &[f64; NUM_DOFS], side: HandSide) -> [DVec3; KEYPOINTS] {
    let landmarks = hand.landmarks(angles, DAffine3::IDENTITY, side);
    DETECTOR_KEYPOINTS.map(|l| landmarks[l])
}

/// A ray in the rig frame through a camera pixel of view `v`.
fn ray(rig: &CameraRig, v: usize, pixel: DVec2) -> Option<(DVec3, DVec3)> {
    let camera = rig.cameras.get(v)?;
    let rig_from_camera = camera.rig_from_camera();
    let dir = camera.unproject(pixel)?;
    Some((rig_from_camera.translation, rig_from_camera.matrix3 * dir))
}

/// Midpoint of the shortest segment between two rays and its length; None for near-parallel rays.
fn closest_point(a: (DVec3, DVec3), b: (DVec3, DVec3)) -> Option<(DVec3, f64)> {
    let (pa, da) = a;
    let (pb, db) = b;
    let w = pa - pb;
    let (aa, bb, ab) = (da.dot(da), db.dot(db), da.dot(db));
    let denom = aa * bb - ab * ab;
    if denom < 1e-9 {
        return None;
    }
    let s = (ab * db.dot(w) - bb * da.dot(w)) / denom;
    let t = (aa * db.dot(w) - ab * da.dot(w)) / denom;
    if s <= 0.0 || t <= 0.0 {
        return None; // behind a camera
    }
    let (qa, qb) = (pa + da * s, pb + db * t);
    Some(((qa + qb) * 0.5, (qa - qb).length()))
}

/// The keypoints triangulated from both views, mm; None unless both views see the hand and
/// every keypoint's two rays pass within `max_ray_gap_mm`.
pub fn triangulate(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    max_ray_gap_mm: f64,
) -> Option<[DVec3; KEYPOINTS]> {
    let (Some(a), Some(b)) = (&found[0], &found[1]) else { return None };
    let mut points = [DVec3::ZERO; KEYPOINTS];
    for (k, point) in points.iter_mut().enumerate() {
        let (ra, rb) = (ray(rig, 0, a.keypoints_px[k])?, ray(rig, 1, b.keypoints_px[k])?);
        match closest_point(ra, rb) {
            Some((p, gap)) if gap <= max_ray_gap_mm => *point = p,
            _ => return None,
        }
    }
    Some(points)
}

/// Mean distance between two sets of keypoints, mm.
pub fn mean_distance(a: &[DVec3; KEYPOINTS], b: &[DVec3; KEYPOINTS]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p.distance(*q)).sum::<f64>() / KEYPOINTS as f64
}

/// Where the detections put the keypoints in the rig, mm. Two views: triangulated (each
/// keypoint's two rays must pass within `max_ray_gap_mm`); one view: along its rays at the depth
/// where the hand's own knuckle spacing (`model_points`) spans the angles seen, taking the least
/// foreshortened pair.
pub fn keypoints_in_rig(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    model_points: &[DVec3; KEYPOINTS],
    max_ray_gap_mm: f64,
) -> Option<[DVec3; KEYPOINTS]> {
    if let Some(points) = triangulate(rig, found, max_ray_gap_mm) {
        return Some(points);
    }
    // One view (or two that do not agree: the surer one).
    let (v, d) = found
        .iter()
        .enumerate()
        .filter_map(|(v, d)| d.map(|d| (v, d)))
        .max_by(|a, b| a.1.presence.total_cmp(&b.1.presence))?;
    let mut rays = [(DVec3::ZERO, DVec3::ZERO); KEYPOINTS];
    for (r, p) in rays.iter_mut().zip(&d.keypoints_px) {
        *r = ray(rig, v, *p)?;
    }
    let mut depth = f64::INFINITY;
    for i in 0..KEYPOINTS {
        for j in i + 1..KEYPOINTS {
            let angle = rays[i].1.angle_between(rays[j].1);
            if angle > 1e-3 {
                depth = depth.min(model_points[i].distance(model_points[j]) / angle);
            }
        }
    }
    if !depth.is_finite() {
        return None;
    }
    let depth = depth.clamp(150.0, 1000.0);
    Some(std::array::from_fn(|k| rays[k].0 + rays[k].1.normalize() * depth))
}

/// The rotation and translation that best take `from` onto `to` (least squares; Horn's
/// quaternion method, the largest eigenvector found by power iteration).
pub fn fit_rigid(from: &[DVec3], to: &[DVec3]) -> DAffine3 {
    let n = from.len().min(to.len()).max(1) as f64;
    let cf = from.iter().sum::<DVec3>() / n;
    let ct = to.iter().sum::<DVec3>() / n;
    let mut s = [[0.0f64; 3]; 3];
    for (f, t) in from.iter().zip(to) {
        let (f, t) = ((*f - cf).to_array(), (*t - ct).to_array());
        for (i, row) in s.iter_mut().enumerate() {
            for (j, value) in row.iter_mut().enumerate() {
                *value += f[i] * t[j];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let m = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    // Shifted so that every eigenvalue is positive: power iteration finds the largest.
    let shift: f64 = m.iter().flatten().map(|v| v.abs()).sum::<f64>() + 1e-9;
    let mut q = [1.0, 0.1, 0.1, 0.1];
    for _ in 0..200 {
        let mut next = [0.0; 4];
        for (i, value) in next.iter_mut().enumerate() {
            *value = (0..4).map(|j| m[i][j] * q[j]).sum::<f64>() + shift * q[i];
        }
        let norm = next.iter().map(|v| v * v).sum::<f64>().sqrt();
        q = next.map(|v| v / norm);
    }
    let rotation = DMat3::from_quat(DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize());
    DAffine3 { matrix3: rotation, translation: ct - rotation * cf }
}

/// The views sure enough to start a track from: each at `threshold` alone; or both, at
/// `stereo_threshold` (None: off), when their keypoints triangulate (every keypoint's two rays
/// within `max_ray_gap_mm`): two views that agree in 3D are evidence one view is not.
pub fn views_to_acquire(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    threshold: f32,
    stereo_threshold: Option<f32>,
    max_ray_gap_mm: f64,
) -> [Option<ViewDetection>; VIEWS] {
    let stereo_agrees = stereo_threshold.is_some_and(|t| {
        found.iter().all(|d| d.is_some_and(|d| d.presence >= t)) && triangulate(rig, found, max_ray_gap_mm).is_some()
    });
    if stereo_agrees { *found } else { found.map(|d| d.filter(|d| d.presence >= threshold)) }
}

/// A prior to crop from: the wrist pose that puts the hand's keypoints where the detections do,
/// the fingers at `angles`.
pub fn prior_from_detections(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    model_points: &[DVec3; KEYPOINTS],
    angles: [f64; NUM_DOFS],
    max_ray_gap_mm: f64,
) -> Option<Prior> {
    let points = keypoints_in_rig(rig, found, model_points, max_ray_gap_mm)?;
    let mut rig_from_wrist = fit_rigid(model_points, &points);
    // The wrist where it was found (the fit spreads a one-view depth error over every keypoint).
    rig_from_wrist.translation = points[0] - rig_from_wrist.matrix3 * model_points[0];
    Some(Prior { rig_from_wrist, angles })
}

/// One view's wrist position for a hand whose rotation is known (the tracked pose's): the
/// translation that puts each keypoint nearest its detected ray (linear least squares, 3x3).
/// One view cannot triangulate; with the rotation known, the keypoints' spread still fixes the
/// depth, with every keypoint's foreshortening taken into account. None: the view has no camera,
/// a keypoint does not unproject, the rays are (near) parallel, or the answer is behind the camera.
pub fn wrist_from_one_view(
    rig: &CameraRig,
    view: usize,
    detection: &ViewDetection,
    rig_from_wrist_rotation: DMat3,
    model_points: &[DVec3; KEYPOINTS],
) -> Option<DVec3> {
    let mut a = DMat3::ZERO;
    let mut b = DVec3::ZERO;
    let mut rays = [(DVec3::ZERO, DVec3::ZERO); KEYPOINTS];
    for (k, px) in detection.keypoints_px.iter().enumerate() {
        let (origin, dir) = ray(rig, view, *px)?;
        let u = dir.normalize();
        // Projector onto the plane normal to the ray: P (R m + t - o) = 0 for a point on it.
        let off_ray = DMat3::IDENTITY - DMat3::from_cols(u * u.x, u * u.y, u * u.z);
        a += off_ray;
        b += off_ray * (origin - rig_from_wrist_rotation * model_points[k]);
        rays[k] = (origin, u);
    }
    if a.determinant().abs() < 1e-9 {
        return None;
    }
    let t = a.inverse() * b;
    // Every keypoint in front of the camera.
    let in_front =
        (0..KEYPOINTS).all(|k| (rig_from_wrist_rotation * model_points[k] + t - rays[k].0).dot(rays[k].1) > 0.0);
    (in_front && t.is_finite()).then_some(t)
}

/// The wrist `prior` moved sideways (across its line of sight from the rig's origin) to where
/// the two views' detections put it, its depth kept: where to crop a frame whose hand has moved
/// on from the last pose. Across the line of sight the detector is a few pixels off; along it
/// (the triangulated depth) tens of millimetres, more than the last pose's depth is. None unless
/// both views see the hand and their keypoints triangulate (one view, or two that disagree, is
/// not evidence enough to move a track).
pub fn recentred_wrist(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    prior_wrist: DVec3,
    max_ray_gap_mm: f64,
) -> Option<DVec3> {
    let detected = triangulate(rig, found, max_ray_gap_mm)?[0];
    let sight = prior_wrist.normalize_or_zero();
    let off = detected - prior_wrist;
    let moved = prior_wrist + off - sight * off.dot(sight);
    moved.is_finite().then_some(moved)
}

/// Mean distance (camera pixels) between the detected keypoints and the pose's keypoints
/// projected into the same view, over the views with a detection; None when no view has one
/// or the pose projects into none of them.
pub fn disagreement_px(
    rig: &CameraRig,
    found: &[Option<ViewDetection>; VIEWS],
    keypoints_in_rig: &[DVec3; KEYPOINTS],
) -> Option<f64> {
    let (mut sum, mut count) = (0.0, 0);
    for (v, d) in found.iter().enumerate() {
        let (Some(d), Some(camera)) = (d, rig.cameras.get(v)) else { continue };
        let camera_from_rig = camera.rig_from_camera().inverse();
        for (k, p) in keypoints_in_rig.iter().enumerate() {
            if let Some(px) = camera.project(camera_from_rig.transform_point3(*p)) {
                sum += px.distance(d.keypoints_px[k]);
                count += 1;
            }
        }
    }
    (count > 0).then(|| sum / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use avi_ht_core::detection::{DETECTOR_CHANNELS, cell_of, to_detector_pixel};
    use avi_ht_core::hand::default_left_hand;

    fn rig() -> CameraRig {
        CameraRig::default_rig()
    }

    /// A grid in which the detector sees `side` with these camera-pixel keypoints in `view`.
    fn grid_seeing(grid: &mut [f32], view: usize, side: HandSide, keypoints_px: &[DVec2; KEYPOINTS], logit: f32) {
        let per_view = grid.len() / VIEWS;
        let anchor = to_detector_pixel(keypoints_px.iter().sum::<DVec2>() / KEYPOINTS as f64);
        let (cx, cy) = cell_of(anchor);
        let cell = cy * DETECTOR_GRID_W + cx;
        grid[view * per_view + presence_channel(side) * DETECTOR_CELLS + cell] = logit;
        for (k, p) in keypoints_px.iter().enumerate() {
            let offset = (to_detector_pixel(*p) - cell_centre(cx, cy)) / DETECTOR_STRIDE as f64;
            let c = offset_channel(side, k);
            grid[view * per_view + c * DETECTOR_CELLS + cell] = offset.x as f32;
            grid[view * per_view + (c + 1) * DETECTOR_CELLS + cell] = offset.y as f32;
        }
    }

    fn project(rig: &CameraRig, v: usize, p: DVec3) -> DVec2 {
        let c = &rig.cameras[v];
        c.project(c.rig_from_camera().inverse().transform_point3(p)).unwrap()
    }

    fn hand_at(rig_from_wrist: DAffine3) -> ([DVec3; KEYPOINTS], [DVec3; KEYPOINTS]) {
        let hand = default_left_hand();
        let model = keypoints_in_wrist(&hand, &hand.neutral_pose(), HandSide::Right);
        (model, model.map(|p| rig_from_wrist.transform_point3(p)))
    }

    fn a_wrist() -> DAffine3 {
        let rotation = DQuat::from_scaled_axis(DVec3::new(0.4, -1.1, 0.3));
        DAffine3::from_rotation_translation(rotation, DVec3::new(90.0, -120.0, -360.0))
    }

    #[test]
    fn a_rigid_fit_recovers_a_known_pose() {
        let (model, points) = hand_at(a_wrist());
        let fit = fit_rigid(&model, &points);
        assert!((fit.translation - a_wrist().translation).length() < 1e-6);
        assert!(fit.matrix3.abs_diff_eq(a_wrist().matrix3, 1e-6));
    }

    #[test]
    fn a_decoded_view_gives_back_the_keypoints_and_the_side() {
        let rig = rig();
        let (_, points) = hand_at(a_wrist());
        let pixels = points.map(|p| project(&rig, 0, p));
        let mut grid = vec![-8.0; VIEWS * DETECTOR_CHANNELS * DETECTOR_CELLS];
        grid_seeing(&mut grid, 0, HandSide::Right, &pixels, 3.0);
        let right = decode_view(&grid, 0, HandSide::Right);
        assert!((right.presence - 1.0 / (1.0 + (-3.0f32).exp())).abs() < 1e-6);
        for (got, want) in right.keypoints_px.iter().zip(&pixels) {
            assert!(got.distance(*want) < 1e-3, "{got} {want}");
        }
        assert!(decode_view(&grid, 0, HandSide::Left).presence < 0.01, "the other side is not seen");
        assert!(decode_view(&grid, 1, HandSide::Right).presence < 0.01, "nor is the other view");
    }

    #[test]
    fn two_views_triangulate_the_wrist_and_one_view_estimates_it() {
        let rig = rig();
        let (model, points) = hand_at(a_wrist());
        let seen = |v: usize| Some(ViewDetection { presence: 0.9, keypoints_px: points.map(|p| project(&rig, v, p)) });
        let both = prior_from_detections(&rig, &[seen(0), seen(1)], &model, [0.0; NUM_DOFS], 30.0).unwrap();
        assert!((both.rig_from_wrist.translation - a_wrist().translation).length() < 0.5);
        // One view: the depth comes from the knuckles' spacing; the direction is exact.
        let one = prior_from_detections(&rig, &[None, seen(1)], &model, [0.0; NUM_DOFS], 30.0).unwrap();
        let (got, want) = (one.rig_from_wrist.translation, a_wrist().translation);
        let camera = rig.cameras[1].rig_from_camera().translation;
        assert!((got - camera).angle_between(want - camera) < 0.05, "direction");
        assert!((got - want).length() < 0.35 * (want - camera).length(), "depth within 35%: {got} vs {want}");
        assert!(prior_from_detections(&rig, &[None, None], &model, [0.0; NUM_DOFS], 30.0).is_none());
    }

    #[test]
    fn views_that_disagree_fall_back_to_the_surer_one() {
        let rig = rig();
        let (model, points) = hand_at(a_wrist());
        let mut wrong = points.map(|p| project(&rig, 0, p));
        for p in &mut wrong {
            *p += DVec2::new(120.0, 0.0); // another place altogether
        }
        let right_view = ViewDetection { presence: 0.95, keypoints_px: points.map(|p| project(&rig, 1, p)) };
        let found = [Some(ViewDetection { presence: 0.6, keypoints_px: wrong }), Some(right_view)];
        let prior = prior_from_detections(&rig, &found, &model, [0.0; NUM_DOFS], 30.0).unwrap();
        let camera = rig.cameras[1].rig_from_camera().translation;
        let (got, want) = (prior.rig_from_wrist.translation, a_wrist().translation);
        assert!((got - camera).angle_between(want - camera) < 0.05);
    }

    #[test]
    fn two_views_that_agree_in_3d_acquire_below_the_one_view_threshold() {
        let rig = rig();
        let (_, points) = hand_at(a_wrist());
        let seen = |v: usize, presence: f32| {
            Some(ViewDetection { presence, keypoints_px: points.map(|p| project(&rig, v, p)) })
        };
        let pick = |found: [Option<ViewDetection>; VIEWS], stereo: Option<f32>| {
            views_to_acquire(&rig, &found, 0.85, stereo, 30.0).map(|d| d.is_some())
        };
        assert_eq!(pick([seen(0, 0.7), seen(1, 0.7)], Some(0.65)), [true, true], "both agree");
        assert_eq!(pick([seen(0, 0.7), seen(1, 0.7)], None), [false, false], "stereo off");
        assert_eq!(pick([seen(0, 0.7), seen(1, 0.6)], Some(0.65)), [false, false], "one below the stereo threshold");
        assert_eq!(pick([seen(0, 0.9), seen(1, 0.6)], Some(0.65)), [true, false], "the sure view alone");
        assert_eq!(pick([seen(0, 0.7), None], Some(0.65)), [false, false], "one view is not a pair");
        // Two detections in different places do not triangulate: not a pair.
        let mut elsewhere = seen(1, 0.7).unwrap();
        for p in &mut elsewhere.keypoints_px {
            *p += DVec2::new(150.0, 0.0);
        }
        assert_eq!(pick([seen(0, 0.7), Some(elsewhere)], Some(0.65)), [false, false], "they disagree");
    }

    /// The hand moved on 40 mm sideways and 30 mm in depth since the last pose: recentred, the
    /// last pose's wrist lands on the detection across its line of sight and keeps its depth.
    #[test]
    fn recentring_moves_the_wrist_sideways_onto_the_detection_and_keeps_its_depth() {
        let rig = rig();
        let now = a_wrist();
        let (_, points) = hand_at(now);
        let sight = now.translation.normalize();
        let across = sight.cross(DVec3::Y).normalize();
        let last = now.translation + across * 40.0 + sight * 30.0;
        let seen = |v: usize| Some(ViewDetection { presence: 0.9, keypoints_px: points.map(|p| project(&rig, v, p)) });
        let moved = recentred_wrist(&rig, &[seen(0), seen(1)], last, 30.0).unwrap();
        let sight_last = last.normalize();
        assert!((moved.dot(sight_last) - last.dot(sight_last)).abs() < 1e-6, "the depth is the last pose's");
        let lateral = |p: DVec3| p - sight_last * p.dot(sight_last);
        assert!((lateral(moved) - lateral(now.translation)).length() < 1.0, "{moved} against {}", now.translation);
        // What is left is the depth: the 30 mm, seen along the last pose's line of sight.
        assert!((moved - now.translation).length() < 35.0 && (last - now.translation).length() > 49.0);
        assert_eq!(recentred_wrist(&rig, &[None, seen(1)], last, 30.0), None, "one view");
        let mut apart = seen(1).unwrap();
        apart.keypoints_px[0].y += 60.0;
        assert_eq!(recentred_wrist(&rig, &[seen(0), Some(apart)], last, 30.0), None, "two views that disagree");
    }

    #[test]
    fn a_pose_far_from_the_detection_disagrees_and_the_same_pose_agrees() {
        let rig = rig();
        let (_, points) = hand_at(a_wrist());
        let found = [Some(ViewDetection { presence: 0.9, keypoints_px: points.map(|p| project(&rig, 0, p)) }), None];
        assert!(disagreement_px(&rig, &found, &points).unwrap() < 1e-6);
        let moved = points.map(|p| p + DVec3::new(80.0, 0.0, 0.0));
        assert!(disagreement_px(&rig, &found, &moved).unwrap() > 40.0);
        assert_eq!(disagreement_px(&rig, &[None, None], &points), None);
    }

    #[test]
    fn a_track_slid_along_the_viewing_ray_projects_near_the_detection_but_triangulates_far() {
        let rig = rig();
        let (_, points) = hand_at(a_wrist());
        let seen = |v: usize| Some(ViewDetection { presence: 0.9, keypoints_px: points.map(|p| project(&rig, v, p)) });
        let found = [seen(0), seen(1)];
        // 80 mm farther along the ray from the rig's origin (between the cameras).
        let slid = points.map(|p| p * (1.0 + 80.0 / p.length()));
        let px = disagreement_px(&rig, &found, &slid).unwrap();
        let triangulated = triangulate(&rig, &found, 30.0).unwrap();
        let mm = mean_distance(&triangulated, &slid);
        assert!(px < 40.0, "in the images it is {px:.1} px off: within the pixel limit");
        assert!(mm > 70.0, "in depth it is {mm:.1} mm off");
        assert!(mean_distance(&triangulated, &points) < 0.5);
        assert!(triangulate(&rig, &[seen(0), None], 30.0).is_none(), "one view triangulates nothing");
    }

    #[test]
    fn one_view_and_the_rotation_give_back_the_wrist() {
        let rig = rig();
        let (model, points) = hand_at(a_wrist());
        for v in 0..VIEWS {
            let seen = ViewDetection { presence: 0.9, keypoints_px: points.map(|p| project(&rig, v, p)) };
            let t = wrist_from_one_view(&rig, v, &seen, a_wrist().matrix3, &model).unwrap();
            assert!((t - a_wrist().translation).length() < 1e-6, "view {v}: {t}");
        }
        // 3 px of noise on every keypoint moves it, but by much less than the one-view grid
        // search's 35%.
        let mut noisy = points.map(|p| project(&rig, 0, p));
        for (k, p) in noisy.iter_mut().enumerate() {
            *p += DVec2::new(if k % 2 == 0 { 3.0 } else { -3.0 }, 3.0);
        }
        let seen = ViewDetection { presence: 0.9, keypoints_px: noisy };
        let t = wrist_from_one_view(&rig, 0, &seen, a_wrist().matrix3, &model).unwrap();
        let depth = (a_wrist().translation - rig.cameras[0].rig_from_camera().translation).length();
        assert!((t - a_wrist().translation).length() < 0.25 * depth, "{t}");
        assert!(wrist_from_one_view(&rig, 7, &seen, a_wrist().matrix3, &model).is_none(), "no such camera");
    }
}
