//! One camera frame of the simulated world: the scene's solids, the rendered images and the
//! ground truth that goes with them.

use glam::{DAffine3, DVec3};

use super::hand_geometry::{WorldSolid, hand_solids, landmark_radius};
use super::motion::{Motion, MotionState};
use super::raytrace::{CameraRays, SensorNoise, Visibility, landmark_visibility, prepare, render};
use super::scene::{ObjectModel, SurfaceKind};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::NUM_LANDMARKS;
use avi_ht_core::rng::Rng;

/// The simulated cameras, with their rays precomputed.
pub struct SimCameras {
    pub rig: CameraRig,
    pub rays: Vec<CameraRays>,
    pub noise: SensorNoise,
}

impl SimCameras {
    pub fn new(rig: &CameraRig) -> Self {
        SimCameras {
            rig: rig.clone(),
            rays: rig.cameras.iter().map(CameraRays::new).collect(),
            noise: SensorNoise::default(),
        }
    }
}

fn push_object(world_from_object: DAffine3, object: &ObjectModel, out: &mut Vec<WorldSolid>) {
    for p in &object.parts {
        out.push(WorldSolid {
            world_from_part: world_from_object * p.object_from_part,
            shape: p.shape,
            albedo: p.albedo,
            kind: SurfaceKind::Object,
        });
    }
}

/// One hand in the scene at an instant.
#[derive(Clone, Copy)]
pub struct SceneHand<'a> {
    pub motion: &'a Motion,
    pub state: &'a MotionState,
    pub landmarks_in_world: &'a [DVec3; NUM_LANDMARKS],
}

/// All solids of the scene at one instant: every hand with what it holds, and the fixtures of
/// every motion in `fixtures_of` (a bimanual scene keeps both roles' fixtures even when only
/// one hand is in it).
pub fn scene_solids(glove: &GloveCalibration, hands: &[SceneHand], fixtures_of: &[&Motion]) -> Vec<WorldSolid> {
    let mut solids = Vec::with_capacity(64 * hands.len().max(1));
    for hand in hands {
        let (motion, state) = (hand.motion, hand.state);
        hand_solids(motion.model(), glove, &state.angles, state.world_from_wrist, motion.side(), &mut solids);
        if let (Some(pose), Some(object)) = (state.world_from_held, motion.held_object()) {
            push_object(pose, object, &mut solids);
        }
    }
    for motion in fixtures_of {
        for (pose, object) in motion.fixtures() {
            push_object(pose, object, &mut solids);
        }
    }
    solids
}

/// What one camera saw of the hand.
#[derive(Debug, Clone)]
pub struct ViewTruth {
    pub world_from_camera: DAffine3,
    pub landmarks_in_camera: [DVec3; NUM_LANDMARKS],
    pub visibility: [Visibility; NUM_LANDMARKS],
}

impl ViewTruth {
    /// Share of the 21 landmarks hidden by the object or by the hand itself.
    pub fn occluded_share(&self) -> f64 {
        let n = self
            .visibility
            .iter()
            .filter(|v| matches!(v, Visibility::OccludedByObject | Visibility::OccludedByHand))
            .count();
        n as f64 / NUM_LANDMARKS as f64
    }
}

/// Renders every camera and labels every landmark for the motion state (one hand).
pub fn capture(
    cameras: &SimCameras,
    motion: &Motion,
    glove: &GloveCalibration,
    state: &MotionState,
    landmarks_in_world: &[DVec3; NUM_LANDMARKS],
    rng: &mut Rng,
    images: &mut [Vec<u8>],
) -> Vec<ViewTruth> {
    let hand = SceneHand { motion, state, landmarks_in_world };
    let mut views = capture_hands(cameras, glove, state.world_from_rig, &[hand], &[motion], rng, images);
    views.pop().unwrap_or_default()
}

/// Renders every camera of the rig at `world_from_rig` and labels every landmark of every
/// hand: per hand, what each camera saw of it. Another hand in front of a landmark is
/// "occluded by the hand", as its own fingers are.
pub fn capture_hands(
    cameras: &SimCameras,
    glove: &GloveCalibration,
    world_from_rig: DAffine3,
    hands: &[SceneHand],
    fixtures_of: &[&Motion],
    rng: &mut Rng,
    images: &mut [Vec<u8>],
) -> Vec<Vec<ViewTruth>> {
    let solids = scene_solids(glove, hands, fixtures_of);
    let mut views: Vec<Vec<ViewTruth>> = hands.iter().map(|_| Vec::with_capacity(cameras.rays.len())).collect();
    for (rays, image) in cameras.rays.iter().zip(images.iter_mut()) {
        let world_from_camera = world_from_rig * rays.camera.rig_from_camera();
        let geometry = prepare(rays, world_from_camera, &solids);
        render(rays, &geometry, world_from_camera, cameras.noise, rng, image);
        for (hand, out) in hands.iter().zip(views.iter_mut()) {
            let scale = hand.motion.model().hand_scale;
            let landmarks_in_camera = hand.landmarks_in_world.map(|p| geometry.camera_from_world.transform_point3(p));
            let visibility = std::array::from_fn(|l| {
                landmark_visibility(&rays.camera, &geometry, landmarks_in_camera[l], landmark_radius(l) * scale)
            });
            out.push(ViewTruth { world_from_camera, landmarks_in_camera, visibility });
        }
    }
    views
}
