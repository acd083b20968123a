//! A small ray caster for the monochrome fisheye cameras, lit by the headset's own infrared
//! illuminator (light at the camera, falling off with distance squared), with sensor noise.
//!
//! Speed comes from binning solids into screen tiles by their bounding spheres, so each pixel
//! tests only the few solids that can cover it.

use glam::{DAffine3, DVec2, DVec3};

use super::hand_geometry::WorldSolid;
use super::scene::{Placed, SurfaceKind};
use avi_ht_core::camera::FisheyeCamera;
use avi_ht_core::rng::Rng;

const TILE: usize = 32;

/// Height of the table top in the world, mm, and its extent.
pub const TABLE_HEIGHT_MM: f64 = 810.0;
const TABLE_X: (f64, f64) = (-700.0, 700.0);
const TABLE_Z: (f64, f64) = (-1000.0, -150.0);
/// The room: a box the subject sits in.
const ROOM_MIN: DVec3 = DVec3::new(-2500.0, 0.0, -2800.0);
const ROOM_MAX: DVec3 = DVec3::new(2500.0, 2700.0, 1800.0);

/// Precomputed per-pixel rays of one camera.
pub struct CameraRays {
    pub camera: FisheyeCamera,
    rays: Vec<DVec3>,
    /// Lens vignetting per pixel, 0 outside the image circle.
    falloff: Vec<f32>,
}

impl CameraRays {
    pub fn new(camera: &FisheyeCamera) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut rays = Vec::with_capacity(w * h);
        let mut falloff = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                match camera.unproject(DVec2::new(u as f64, v as f64)) {
                    Some(d) => {
                        rays.push(d);
                        falloff.push((0.45 + 0.55 * d.z * d.z) as f32);
                    }
                    None => {
                        rays.push(DVec3::Z);
                        falloff.push(0.0);
                    }
                }
            }
        }
        CameraRays { camera: camera.clone(), rays, falloff }
    }
}

/// Noise parameters of the image sensor, in digital numbers (0..255).
#[derive(Debug, Clone, Copy)]
pub struct SensorNoise {
    pub read_sigma: f64,
    /// Shot noise variance per DN of signal.
    pub shot_gain: f64,
}

impl Default for SensorNoise {
    fn default() -> Self {
        SensorNoise { read_sigma: 1.6, shot_gain: 0.35 }
    }
}

pub struct FrameGeometry {
    pub placed: Vec<Placed>,
    tiles: Vec<Vec<u16>>,
    tiles_x: usize,
    pub camera_from_world: DAffine3,
}

/// Places the solids in the camera frame and bins them into tiles.
pub fn prepare(rays: &CameraRays, world_from_camera: DAffine3, solids: &[WorldSolid]) -> FrameGeometry {
    let camera_from_world = world_from_camera.inverse();
    let cam = &rays.camera;
    let tiles_x = (cam.width as usize).div_ceil(TILE);
    let tiles_y = (cam.height as usize).div_ceil(TILE);
    let mut tiles = vec![Vec::new(); tiles_x * tiles_y];
    let mut placed = Vec::with_capacity(solids.len());
    for s in solids {
        let p = Placed::new(camera_from_world * s.world_from_part, s.shape, s.albedo, s.kind);
        let idx = placed.len() as u16;
        let bounds = screen_bounds(cam, p.centre, p.radius);
        if let Some((u0, v0, u1, v1)) = bounds {
            for ty in (v0 / TILE)..=(v1 / TILE).min(tiles_y - 1) {
                for tx in (u0 / TILE)..=(u1 / TILE).min(tiles_x - 1) {
                    tiles[ty * tiles_x + tx].push(idx);
                }
            }
        }
        placed.push(p);
    }
    FrameGeometry { placed, tiles, tiles_x, camera_from_world }
}

/// Conservative pixel bounding box of a sphere; None when it cannot be seen.
fn screen_bounds(cam: &FisheyeCamera, centre: DVec3, radius: f64) -> Option<(usize, usize, usize, usize)> {
    let full = Some((0, 0, cam.width as usize - 1, cam.height as usize - 1));
    let dist = centre.length();
    if dist <= radius * 1.05 {
        return full;
    }
    let angular = (radius / dist).asin();
    let axis_angle = (centre.truncate().length()).atan2(centre.z);
    if axis_angle - angular > cam.max_theta {
        return None;
    }
    let Some(c) = cam.project(centre) else { return full };
    // The lens magnifies by at most ~1.2 over its field; pad for it.
    let r = cam.fx.max(cam.fy) * angular * 1.3 + 2.0;
    let (w, h) = (cam.width as f64, cam.height as f64);
    if c.x + r < 0.0 || c.y + r < 0.0 || c.x - r > w || c.y - r > h {
        return None;
    }
    let clamp = |x: f64, hi: f64| x.clamp(0.0, hi - 1.0) as usize;
    Some((clamp(c.x - r, w), clamp(c.y - r, h), clamp(c.x + r, w), clamp(c.y + r, h)))
}

impl FrameGeometry {
    /// Nearest solid hit along a camera ray, with the index of the solid.
    pub fn first_hit(&self, dir: DVec3, candidates: impl Iterator<Item = usize>) -> Option<(usize, super::scene::Hit)> {
        let mut best: Option<(usize, super::scene::Hit)> = None;
        for i in candidates {
            if let Some(h) = self.placed[i].hit(dir)
                && best.is_none_or(|(_, b)| h.t < b.t)
            {
                best = Some((i, h));
            }
        }
        best
    }

    pub fn tile_candidates(&self, u: usize, v: usize) -> &[u16] {
        &self.tiles[(v / TILE) * self.tiles_x + u / TILE]
    }
}

/// Background radiance along a world ray: table, floor and walls with a little texture.
fn background(origin: DVec3, dir: DVec3) -> (f64, f64, f64) {
    // Table top.
    if dir.y < -1e-6 {
        let t = (TABLE_HEIGHT_MM - origin.y) / dir.y;
        let p = origin + dir * t;
        if t > 0.0 && p.x > TABLE_X.0 && p.x < TABLE_X.1 && p.z > TABLE_Z.0 && p.z < TABLE_Z.1 {
            let grain = 0.5 + 0.5 * (p.x / 9.0 + 2.5 * (p.z / 55.0).sin()).sin();
            return (t, 0.22 + 0.06 * grain, -dir.y);
        }
    }
    // Room box, seen from inside.
    let inv = dir.recip();
    let t0 = (ROOM_MIN - origin) * inv;
    let t1 = (ROOM_MAX - origin) * inv;
    let t = t0.max(t1).min_element().max(1.0);
    let p = origin + dir * t;
    let checker = (((p.x / 300.0).floor() + (p.z / 300.0).floor() + (p.y / 300.0).floor()) as i64).rem_euclid(2) as f64;
    (t, 0.25 + 0.1 * checker, 0.6)
}

/// Renders one 8-bit frame.
pub fn render(
    rays: &CameraRays,
    geometry: &FrameGeometry,
    world_from_camera: DAffine3,
    noise: SensorNoise,
    rng: &mut Rng,
    out: &mut Vec<u8>,
) {
    let cam = &rays.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    out.clear();
    out.resize(w * h, 0);
    let origin = world_from_camera.translation;
    let gaussian = GaussianTable::new(rng);
    let mut cursor = (rng.next_u64() & 0xFFFF) as usize;
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let fall = rays.falloff[i] as f64;
            if fall == 0.0 {
                continue;
            }
            let dir = rays.rays[i];
            let candidates = geometry.tile_candidates(u, v).iter().map(|&k| k as usize);
            let (dist, albedo, cos) = match geometry.first_hit(dir, candidates) {
                Some((k, hit)) => (hit.t, geometry.placed[k].albedo, (-hit.normal.dot(dir)).max(0.0)),
                None => background(origin, world_from_camera.matrix3 * dir),
            };
            // Illuminator at the camera: radiance ~ albedo * cos / d^2 (normalised at 40 cm).
            let irradiance = (400.0 / dist.max(50.0)).powi(2);
            let signal = 255.0 * fall * albedo * (0.06 + 0.94 * cos) * irradiance * 1.15 + 4.0;
            let sigma = (noise.read_sigma * noise.read_sigma + noise.shot_gain * signal).sqrt();
            cursor = cursor.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            let value = signal + sigma * gaussian.at(cursor >> 8);
            out[i] = value.round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// A table of standard normal samples: per-pixel noise without a transcendental per pixel.
struct GaussianTable(Vec<f32>);

impl GaussianTable {
    fn new(rng: &mut Rng) -> Self {
        GaussianTable((0..4096).map(|_| rng.normal() as f32).collect())
    }
    fn at(&self, i: usize) -> f64 {
        self.0[i & 4095] as f64
    }
}

/// Per-landmark visibility code, as stored in ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Visibility {
    Visible = 0,
    OutOfView = 1,
    OccludedByObject = 2,
    OccludedByHand = 3,
}

/// Classifies a landmark (camera frame, mm) seen through `geometry`. `radius` is the size of
/// the solid around the landmark: the first surface hit within it is the landmark's own.
pub fn landmark_visibility(
    cam: &FisheyeCamera,
    geometry: &FrameGeometry,
    point_in_camera: DVec3,
    radius: f64,
) -> Visibility {
    let in_view = cam.project(point_in_camera).is_some_and(|px| cam.in_image(px, 0.0));
    if !in_view {
        return Visibility::OutOfView;
    }
    let dist = point_in_camera.length();
    let dir = point_in_camera / dist;
    match geometry.first_hit(dir, 0..geometry.placed.len()) {
        Some((k, hit)) if (dir * hit.t - point_in_camera).length() > 1.5 * radius + 6.0 && hit.t < dist => {
            match geometry.placed[k].kind {
                SurfaceKind::Object => Visibility::OccludedByObject,
                SurfaceKind::Hand => Visibility::OccludedByHand,
            }
        }
        _ => Visibility::Visible,
    }
}
