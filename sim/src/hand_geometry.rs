//! The gloved hand as solids: capsules for the phalanges, the palm and the cuff, and a small
//! box for each IMU pod on the back of the glove.

use glam::{DAffine3, DVec3};

use super::scene::{Shape, SurfaceKind};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandModel, HandSide, NUM_DOFS, SkinningFrames};

/// Glove fabric reflectance in the near infrared (grey knit) and of the white IMU pods.
pub const GLOVE_ALBEDO: f64 = 0.42;
pub const POD_ALBEDO: f64 = 0.95;

/// One world-space solid of the scene.
#[derive(Debug, Clone, Copy)]
pub struct WorldSolid {
    pub world_from_part: DAffine3,
    pub shape: Shape,
    pub albedo: f64,
    pub kind: SurfaceKind,
}

/// Finger segment radii (mm at scale 1): proximal, middle, distal; thumb: metacarpal, proximal, distal.
const THUMB_RADII: [f64; 3] = [12.0, 10.5, 9.0];
const FINGER_RADII: [[f64; 3]; 4] = [[9.5, 8.5, 7.5], [9.8, 8.8, 7.8], [9.2, 8.3, 7.4], [8.2, 7.4, 6.6]];

/// Radius of the solid around each landmark (for visibility tests), mm at scale 1.
pub fn landmark_radius(l: usize) -> f64 {
    match l {
        0 => THUMB_RADII[2],
        1..=4 => FINGER_RADII[l - 1][2],
        5 => 20.0,
        6 => THUMB_RADII[1],
        7 => THUMB_RADII[2],
        8..=19 => FINGER_RADII[(l - 8) / 3][(l - 8) % 3],
        _ => 13.0,
    }
}

fn capsule(a: DVec3, b: DVec3, radius: f64) -> WorldSolid {
    WorldSolid {
        world_from_part: DAffine3::IDENTITY,
        shape: Shape::Capsule { a, b, radius },
        albedo: GLOVE_ALBEDO,
        kind: SurfaceKind::Hand,
    }
}

/// Solids of the posed, gloved hand in the world.
pub fn hand_solids(
    model: &HandModel,
    glove: &GloveCalibration,
    angles: &[f64; NUM_DOFS],
    world_from_wrist: DAffine3,
    side: HandSide,
    out: &mut Vec<WorldSolid>,
) -> SkinningFrames {
    let frames = model.skinning_frames(angles, world_from_wrist, side);
    let lm = model.skin_landmarks(&frames, side);
    let s = model.hand_scale;
    let mirror = side.mirror();
    let on_frame = |f: usize, p: DVec3| frames[f].transform_point3(mirror * (p * s));

    // Thumb from its CMC joint.
    let cmc = frames[2].transform_point3(mirror * model.joint_point(0));
    let thumb = [cmc, lm[6], lm[7], lm[0]];
    push_chain(&thumb, &THUMB_RADII, s, out);
    // Long fingers.
    for f in 0..4 {
        let l0 = 8 + 3 * f;
        push_chain(&[lm[l0], lm[l0 + 1], lm[l0 + 2], lm[1 + f]], &FINGER_RADII[f], s, out);
    }
    // Palm: a web of capsules from the carpus to each knuckle, and across the knuckles.
    let carpus = [
        DVec3::new(14.0, 0.0, 18.0),
        DVec3::new(14.0, 0.0, 4.0),
        DVec3::new(14.0, 0.0, -10.0),
        DVec3::new(12.0, 0.0, -22.0),
    ];
    for f in 0..4 {
        out.push(capsule(on_frame(1, carpus[f]), lm[8 + 3 * f], 12.0 * s));
    }
    out.push(capsule(lm[8], lm[17], 11.0 * s));
    out.push(capsule(on_frame(1, DVec3::new(40.0, -2.0, 22.0)), on_frame(1, DVec3::new(40.0, -2.0, -24.0)), 13.0 * s));
    // Wrist and the glove's cuff over the forearm.
    out.push(capsule(on_frame(1, DVec3::new(0.0, 0.0, 22.0)), on_frame(1, DVec3::new(0.0, 0.0, -24.0)), 15.0 * s));
    out.push(capsule(on_frame(1, DVec3::new(-10.0, 0.0, 0.0)), on_frame(1, DVec3::new(-150.0, 0.0, 0.0)), 24.0 * s));

    // IMU pods.
    for world_from_sensor in glove.world_from_sensors(&frames, s, side) {
        out.push(WorldSolid {
            world_from_part: world_from_sensor * DAffine3::from_translation(DVec3::new(0.0, 0.0, -1.0)),
            shape: Shape::Box { half: DVec3::new(6.5, 5.5, 2.5) * s },
            albedo: POD_ALBEDO,
            kind: SurfaceKind::Hand,
        });
    }
    frames
}

fn push_chain(points: &[DVec3; 4], radii: &[f64; 3], scale: f64, out: &mut Vec<WorldSolid>) {
    for k in 0..3 {
        let (a, mut b) = (points[k], points[k + 1]);
        let r = radii[k] * scale;
        if k == 2 {
            // The fingertip landmark is the end of the finger, not the centre of a sphere.
            b -= (b - a).normalize_or_zero() * r;
        }
        out.push(capsule(a, b, r));
    }
}
