use avi_ht::{camera::CameraRig, glove::GloveCalibration, hand::*, rng::Rng, sim::*};
use glam::DVec2;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let t: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5.0);
    let rig = CameraRig::default_rig();
    let cams = capture::SimCameras::new(&rig);
    for (i, act) in activities::activities().iter().enumerate() {
        let subject = subject::Subject::new(1);
        let model = default_left_hand().scaled(subject.hand_scale);
        let glove = GloveCalibration::default_for(&default_left_hand());
        let motion = motion::Motion::new(act, &subject, HandSide::Right, &model, 42, 60.0);
        let st = motion.state_at(t);
        let lm = model.landmarks(&st.angles, st.world_from_wrist, HandSide::Right);
        let mut imgs = vec![vec![]; 2];
        let mut rng = Rng::new(1);
        let t0 = std::time::Instant::now();
        let views = capture::capture(&cams, &motion, &glove, &st, &lm, &mut rng, &mut imgs);
        let dt = t0.elapsed();
        let mut sheet = avi_ht::viz::Rgb { width: 1280, height: 512, data: vec![0; 1280 * 512 * 3] };
        for c in 0..2 {
            let mut pic = avi_ht::viz::Rgb::from_gray(640, 512, &imgs[c]);
            let px: [Option<DVec2>; 21] =
                std::array::from_fn(|l| rig.cameras[c].project(views[c].landmarks_in_camera[l]));
            avi_ht::viz::draw_skeleton(&mut pic, &px, &views[c].visibility);
            sheet.blit(&pic, 640 * c, 0);
        }
        let (x0, y0, zw, zh) = (330usize, 170usize, 220usize, 150usize);
        let mut zoom = avi_ht::viz::Rgb { width: zw * 3, height: zh * 3, data: vec![0; zw * zh * 27] };
        for y in 0..zh * 3 {
            for x in 0..zw * 3 {
                let g = imgs[0][(y0 + y / 3) * 640 + x0 + x / 3];
                zoom.put(x as i64, y as i64, [g, g, g]);
            }
        }
        zoom.write_png(std::path::Path::new(&format!("/tmp/zoom_{i:02}.png"))).unwrap();
        sheet.write_png(std::path::Path::new(&format!("/tmp/peek_{i:02}.png"))).unwrap();
        println!(
            "{i} {} {:?} occl {:.2} {:.2} render {:?}",
            act.name,
            st.phase,
            views[0].occluded_share(),
            views[1].occluded_share(),
            dt
        );
    }
}
