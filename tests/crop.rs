//! Perspective crops: framing, upright roll, mirroring, sampling, refusal when out of view.

use avi_ht_core::camera::CameraRig;
use avi_ht_core::crop::{CROP_PIXELS, CROP_PRINCIPAL_POINT, CropCamera, hand_points};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, WRIST_LANDMARK, default_left_hand};
use avi_ht_sim::session::{SessionConfig, SimSession};
use glam::{DAffine3, DVec3};

fn session(side: HandSide) -> SimSession {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut c = SessionConfig::new(5, 3, 0, 8.0);
    c.side = side;
    SimSession::new(c, &CameraRig::default_rig(), &glove).unwrap()
}

fn plan_at(s: &SimSession, t: f64, view: usize) -> Option<(CropCamera, [DVec3; 63])> {
    let state = s.motion.state_at(t);
    let rig_from_wrist = state.world_from_rig.inverse() * state.world_from_wrist;
    let camera = &s.cameras.rig.cameras[view];
    let camera_from_rig = camera.rig_from_camera().inverse();
    let points = hand_points(&s.model, &state.angles, rig_from_wrist, s.config.side)
        .map(|p| camera_from_rig.transform_point3(p));
    CropCamera::plan(camera, &points, s.config.side).map(|c| (c, points))
}

#[test]
fn crops_frame_the_hand_points_at_95_percent_and_upright() {
    for side in [HandSide::Left, HandSide::Right] {
        let s = session(side);
        let mut planned = 0;
        for k in 0..40 {
            let t = 0.2 * k as f64;
            for view in 0..2 {
                let Some((crop, points)) = plan_at(&s, t, view) else { continue };
                planned += 1;
                let px: Vec<_> = points.iter().map(|p| crop.project(*p).unwrap()).collect();
                let extent = px
                    .iter()
                    .map(|p| (p.x - CROP_PRINCIPAL_POINT).abs().max((p.y - CROP_PRINCIPAL_POINT).abs()))
                    .fold(0.0, f64::max);
                assert!((extent - 0.95 * 48.0).abs() < 1e-6, "extent {extent}");
                // Upright: the wrist is below the middle knuckle in the crop.
                assert!(px[WRIST_LANDMARK].y > px[11].y, "wrist above knuckles at t={t}");
                // A right hand's crop is a mirror image: the camera_from_crop map is a reflection.
                let det = crop.camera_from_crop.determinant();
                assert!((det - if side == HandSide::Right { -1.0 } else { 1.0 }).abs() < 1e-9);
            }
        }
        assert!(planned > 40, "{side:?}: only {planned} crops planned");
    }
}

#[test]
fn mirrored_sessions_give_mirror_equivalent_crop_geometry() {
    // In the crop the model sees a left hand either way: landmark pixels agree.
    let (l, r) = (session(HandSide::Left), session(HandSide::Right));
    for k in 0..10 {
        let t = 0.7 * k as f64 + 0.3;
        // The left camera of a left-handed session mirrors the right camera of a right-handed one.
        if let (Some((cl, pl)), Some((cr, pr))) = (plan_at(&l, t, 0), plan_at(&r, t, 1)) {
            for (a, b) in pl.iter().zip(&pr) {
                let (pa, pb) = (cl.project(*a).unwrap(), cr.project(*b).unwrap());
                assert!((pa - pb).length() < 0.5, "t={t}: {pa} vs {pb}");
            }
        }
    }
}

#[test]
fn sampling_reads_the_fisheye_image_through_the_crop_camera() {
    let s = session(HandSide::Right);
    let camera = &s.cameras.rig.cameras[0];
    let (crop, _) = plan_at(&s, 4.0, 0).expect("hand in view");
    // An image whose value encodes its column: the crop's centre must read the column that
    // the crop's optical axis projects to.
    let (w, h) = (camera.width as usize, camera.height as usize);
    let image: Vec<u8> = (0..w * h).map(|i| ((i % w) * 255 / (w - 1)) as u8).collect();
    let mut out = [0f32; CROP_PIXELS];
    crop.sample(camera, &image, &mut out);
    let axis_px =
        camera.project(crop.camera_from_crop * DVec3::new(0.5 / crop.focal_px, 0.5 / crop.focal_px, 1.0)).unwrap();
    let expected = (axis_px.x * 255.0 / (w - 1) as f64) / 255.0;
    let got = out[48 * 96 + 48] as f64;
    assert!((got - expected).abs() < 2.0 / 255.0, "{got} vs {expected}");
    assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn a_hand_outside_the_view_gets_no_crop() {
    let s = session(HandSide::Right);
    let camera = &s.cameras.rig.cameras[0];
    let camera_from_rig = camera.rig_from_camera().inverse();
    // Put the wrist behind the headset.
    let behind = DAffine3::from_translation(DVec3::new(0.0, 0.0, 400.0));
    let points =
        hand_points(&s.model, &[0.0; 22], behind, HandSide::Right).map(|p| camera_from_rig.transform_point3(p));
    assert!(CropCamera::plan(camera, &points, HandSide::Right).is_none());
}

#[test]
fn grid_interpolated_sampling_matches_exact_projection() {
    let s = session(HandSide::Left);
    for view in 0..2 {
        let camera = &s.cameras.rig.cameras[view];
        let Some((crop, _)) = plan_at(&s, 3.0, view) else { continue };
        let (w, h) = (camera.width as usize, camera.height as usize);
        // A smooth but non-linear test image.
        let image: Vec<u8> = (0..w * h)
            .map(|i| (127.0 + 120.0 * ((i % w) as f64 / 37.0).sin() * ((i / w) as f64 / 23.0).cos()) as u8)
            .collect();
        let mut fast = [0f32; CROP_PIXELS];
        crop.sample(camera, &image, &mut fast);
        let mut worst: f32 = 0.0;
        for v in 0..96 {
            for u in 0..96 {
                let ray = DVec3::new((u as f64 - 47.5) / crop.focal_px, (v as f64 - 47.5) / crop.focal_px, 1.0);
                let Some(p) = camera.project(crop.camera_from_crop * ray) else { continue };
                if p.x < 0.0 || p.y < 0.0 || p.x > (w - 1) as f64 || p.y > (h - 1) as f64 {
                    continue;
                }
                let (x0, y0) = (p.x as usize, p.y as usize);
                let (fx, fy) = ((p.x - x0 as f64) as f32, (p.y - y0 as f64) as f32);
                let g = |x: usize, y: usize| image[y.min(h - 1) * w + x.min(w - 1)] as f32;
                let exact = ((g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx) * (1.0 - fy)
                    + (g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx) * fy)
                    / 255.0;
                worst = worst.max((exact - fast[v * 96 + u]).abs());
            }
        }
        assert!(worst < 1.5 / 255.0, "view {view}: worst difference {worst}");
    }
}
