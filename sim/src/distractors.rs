//! Hand-like things that are not the hand (`SessionConfig::distractors`): for the hand
//! detector to learn what a hand is not. Each is a flat pad with four or five finger-like rods
//! in the glove's grey (a glove lying on the table, a rake, a bunch of markers), or a bare
//! rod (a sleeve, a handle), lying on the work surface around where the hand works.

use glam::{DAffine3, DQuat, DVec3};

use super::hand_geometry::GLOVE_ALBEDO;
use super::scene::{ObjectModel, cuboid, cylinder, part_at};
use avi_ht_core::rng::Rng;

/// Most distractors one session can have.
pub const MAX_DISTRACTORS: u32 = 6;

/// `count` distractors (world frame) around `work_point`, drawn from `rng`.
pub fn distractors(rng: &mut Rng, count: u32, work_point: DVec3) -> Vec<(DAffine3, ObjectModel)> {
    (0..count.min(MAX_DISTRACTORS))
        .map(|_| {
            // On the surface below the work point, within about a forearm of it.
            let offset = DVec3::new(rng.range(-280.0, 280.0), rng.range(-70.0, -30.0), rng.range(-200.0, 160.0));
            let yaw = DQuat::from_rotation_y(rng.range(-3.1, 3.1));
            let tilt = DQuat::from_rotation_x(rng.range(-0.3, 0.3));
            let albedo = GLOVE_ALBEDO * rng.range(0.8, 1.25);
            let object = if rng.uniform() < 0.75 { hand_like(rng, albedo) } else { rod(rng, albedo) };
            (DAffine3::from_rotation_translation(yaw * tilt, work_point + offset), object)
        })
        .collect()
}

/// A pad with finger-like rods along its -z edge.
fn hand_like(rng: &mut Rng, albedo: f64) -> ObjectModel {
    let fingers = if rng.uniform() < 0.5 { 4 } else { 5 };
    let width = rng.range(60.0, 95.0);
    let length = rng.range(60.0, 100.0);
    let mut parts = vec![part_at(cuboid(width, 22.0, length), albedo, DAffine3::IDENTITY)];
    let spacing = width / fingers as f64;
    for i in 0..fingers {
        let x = -width / 2.0 + spacing * (i as f64 + 0.5);
        let finger_length = rng.range(45.0, 85.0);
        let splay = DQuat::from_rotation_y(rng.range(-0.25, 0.25));
        let at = DAffine3::from_rotation_translation(splay, DVec3::new(x, 0.0, -length / 2.0 - finger_length / 2.0));
        parts.push(part_at(cylinder(rng.range(7.0, 10.0), finger_length), albedo, at));
    }
    ObjectModel { name: "hand-like distractor", parts }
}

/// A forearm-sized rod lying on the surface.
fn rod(rng: &mut Rng, albedo: f64) -> ObjectModel {
    let at = DAffine3::from_rotation_translation(DQuat::IDENTITY, DVec3::ZERO);
    ObjectModel {
        name: "rod distractor",
        parts: vec![part_at(cylinder(rng.range(18.0, 35.0), rng.range(150.0, 260.0)), albedo, at)],
    }
}
