//! Scene geometry: simple solids that the hand holds and the cameras see.
//! Lengths in mm. Each solid is defined in its own frame; a cylinder's axis is its z axis.

use glam::{DAffine3, DVec3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Sphere {
        radius: f64,
    },
    /// Axis-aligned box in the part frame, with half extents.
    Box {
        half: DVec3,
    },
    /// Capped cylinder along the part's z axis.
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// Segment from `a` to `b` (part frame) swept by a sphere.
    Capsule {
        a: DVec3,
        b: DVec3,
        radius: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    pub object_from_part: DAffine3,
    pub shape: Shape,
    /// Near-infrared reflectance, 0..1.
    pub albedo: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ObjectModel {
    pub name: &'static str,
    pub parts: Vec<Part>,
}

impl Shape {
    /// Centre (part frame) and radius of a sphere that contains the shape.
    pub fn bounding_sphere(&self) -> (DVec3, f64) {
        match *self {
            Shape::Sphere { radius } => (DVec3::ZERO, radius),
            Shape::Box { half } => (DVec3::ZERO, half.length()),
            Shape::Cylinder { radius, half_length } => {
                (DVec3::ZERO, (radius * radius + half_length * half_length).sqrt())
            }
            Shape::Capsule { a, b, radius } => ((a + b) * 0.5, (b - a).length() * 0.5 + radius),
        }
    }
}

pub fn part(shape: Shape, albedo: f64) -> Part {
    Part { object_from_part: DAffine3::IDENTITY, shape, albedo }
}

pub fn part_at(shape: Shape, albedo: f64, object_from_part: DAffine3) -> Part {
    Part { object_from_part, shape, albedo }
}

pub fn cylinder(radius: f64, length: f64) -> Shape {
    Shape::Cylinder { radius, half_length: 0.5 * length }
}

pub fn cuboid(x: f64, y: f64, z: f64) -> Shape {
    Shape::Box { half: DVec3::new(x, y, z) * 0.5 }
}

/// A ray hit: distance along the (unit) ray and the surface normal.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f64,
    pub normal: DVec3,
}

/// Intersects a ray (origin, unit direction, both in the shape's frame) with the shape.
pub fn intersect(shape: &Shape, origin: DVec3, dir: DVec3) -> Option<Hit> {
    match *shape {
        Shape::Sphere { radius } => sphere_hit(origin, dir, DVec3::ZERO, radius),
        Shape::Box { half } => box_hit(origin, dir, half),
        Shape::Cylinder { radius, half_length } => cylinder_hit(origin, dir, radius, half_length),
        Shape::Capsule { a, b, radius } => capsule_hit(origin, dir, a, b, radius),
    }
}

fn sphere_hit(o: DVec3, d: DVec3, c: DVec3, r: f64) -> Option<Hit> {
    let oc = o - c;
    let b = oc.dot(d);
    let disc = b * b - (oc.length_squared() - r * r);
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t = if -b - s > 1e-9 { -b - s } else { -b + s };
    (t > 1e-9).then(|| Hit { t, normal: (o + d * t - c) / r })
}

fn box_hit(o: DVec3, d: DVec3, half: DVec3) -> Option<Hit> {
    let inv = d.recip();
    let t0 = (-half - o) * inv;
    let t1 = (half - o) * inv;
    let tmin = t0.min(t1);
    let tmax = t0.max(t1);
    let near = tmin.max_element();
    let far = tmax.min_element();
    if near > far || far < 1e-9 {
        return None;
    }
    let t = if near > 1e-9 { near } else { far };
    let p = o + d * t;
    let q = p / half;
    let a = q.abs();
    let normal = if a.x >= a.y && a.x >= a.z {
        DVec3::new(q.x.signum(), 0.0, 0.0)
    } else if a.y >= a.z {
        DVec3::new(0.0, q.y.signum(), 0.0)
    } else {
        DVec3::new(0.0, 0.0, q.z.signum())
    };
    Some(Hit { t, normal })
}

fn cylinder_hit(o: DVec3, d: DVec3, r: f64, h: f64) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut keep = |hit: Hit| {
        if best.is_none_or(|b| hit.t < b.t) {
            best = Some(hit);
        }
    };
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-12 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-b - s) / a, (-b + s) / a] {
                let p = o + d * t;
                if t > 1e-9 && p.z.abs() <= h {
                    keep(Hit { t, normal: DVec3::new(p.x, p.y, 0.0) / r });
                }
            }
        }
    }
    if d.z.abs() > 1e-12 {
        for cap in [-h, h] {
            let t = (cap - o.z) / d.z;
            let p = o + d * t;
            if t > 1e-9 && p.x * p.x + p.y * p.y <= r * r {
                keep(Hit { t, normal: DVec3::new(0.0, 0.0, cap.signum()) });
            }
        }
    }
    best
}

fn capsule_hit(o: DVec3, d: DVec3, a: DVec3, b: DVec3, r: f64) -> Option<Hit> {
    let ba = b - a;
    let oa = o - a;
    let baba = ba.dot(ba);
    let bard = ba.dot(d);
    let baoa = ba.dot(oa);
    let rdoa = d.dot(oa);
    let oaoa = oa.dot(oa);
    let aa = baba - bard * bard;
    let bb = baba * rdoa - baoa * bard;
    let cc = baba * oaoa - baoa * baoa - r * r * baba;
    let h = bb * bb - aa * cc;
    if h >= 0.0 && aa > 1e-12 {
        let t = (-bb - h.sqrt()) / aa;
        let y = baoa + t * bard;
        if t > 1e-9 && y > 0.0 && y < baba {
            let p = o + d * t;
            let axis_point = a + ba * (y / baba);
            return Some(Hit { t, normal: (p - axis_point) / r });
        }
    }
    // End caps (also covers a ray starting inside the cylinder part).
    let ha = sphere_hit(o, d, a, r);
    let hb = sphere_hit(o, d, b, r);
    match (ha, hb) {
        (Some(x), Some(y)) => Some(if x.t < y.t { x } else { y }),
        (x, y) => x.or(y),
    }
}

/// A solid placed in a camera frame, ready for ray casting.
#[derive(Debug, Clone, Copy)]
pub struct Placed {
    pub camera_from_part: DAffine3,
    pub part_from_camera: DAffine3,
    pub shape: Shape,
    pub albedo: f64,
    pub kind: SurfaceKind,
    /// Centre and radius of a bounding sphere in the camera frame.
    pub centre: DVec3,
    pub radius: f64,
}

/// What a surface belongs to, for occlusion labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceKind {
    Hand,
    Object,
}

impl Placed {
    pub fn new(camera_from_part: DAffine3, shape: Shape, albedo: f64, kind: SurfaceKind) -> Self {
        let (centre, radius) = shape.bounding_sphere();
        Placed {
            camera_from_part,
            part_from_camera: camera_from_part.inverse(),
            shape,
            albedo,
            kind,
            centre: camera_from_part.transform_point3(centre),
            radius,
        }
    }

    /// Hit of a ray from the camera centre along unit `dir` (camera frame).
    pub fn hit(&self, dir: DVec3) -> Option<Hit> {
        // Cheap reject against the bounding sphere first.
        let b = self.centre.dot(dir);
        if b < -self.radius || self.centre.length_squared() - b * b > self.radius * self.radius {
            return None;
        }
        let o = self.part_from_camera.translation;
        let d = self.part_from_camera.matrix3 * dir;
        intersect(&self.shape, o, d)
            .map(|h| Hit { t: h.t, normal: (self.camera_from_part.matrix3 * h.normal).normalize() })
    }
}
