//! Pictures for people: camera frames with the skeleton drawn on, and contact sheets.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use glam::DVec2;

use crate::hand::{BONES, NUM_LANDMARKS};
use crate::sim::raytrace::Visibility;

#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("cannot write {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("PNG encoding of {path} failed: {source}")]
    Png { path: String, source: png::EncodingError },
}

/// An 8-bit RGB picture.
pub struct Rgb {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl Rgb {
    pub fn from_gray(width: usize, height: usize, gray: &[u8]) -> Self {
        Rgb { width, height, data: gray.iter().flat_map(|&g| [g, g, g]).collect() }
    }

    pub fn put(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = 3 * (y as usize * self.width + x as usize);
            self.data[i..i + 3].copy_from_slice(&color);
        }
    }

    pub fn line(&mut self, a: DVec2, b: DVec2, color: [u8; 3]) {
        let steps = (b - a).abs().max_element().ceil().max(1.0) as usize;
        for s in 0..=steps {
            let p = a + (b - a) * (s as f64 / steps as f64);
            self.put(p.x.round() as i64, p.y.round() as i64, color);
        }
    }

    pub fn dot(&mut self, c: DVec2, radius: i64, color: [u8; 3]) {
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy <= radius * radius {
                    self.put(c.x.round() as i64 + dx, c.y.round() as i64 + dy, color);
                }
            }
        }
    }

    /// Copies `other` into this picture at (x, y).
    pub fn blit(&mut self, other: &Rgb, x: usize, y: usize) {
        for row in 0..other.height.min(self.height.saturating_sub(y)) {
            let n = other.width.min(self.width.saturating_sub(x)) * 3;
            let src = row * other.width * 3;
            let dst = ((y + row) * self.width + x) * 3;
            self.data[dst..dst + n].copy_from_slice(&other.data[src..src + n]);
        }
    }

    pub fn write_png(&self, path: &Path) -> Result<(), PictureError> {
        write_png(path, self.width as u32, self.height as u32, png::ColorType::Rgb, &self.data)
    }
}

pub fn write_png(path: &Path, width: u32, height: u32, color: png::ColorType, data: &[u8]) -> Result<(), PictureError> {
    let name = path.display().to_string();
    let file = File::create(path).map_err(|source| PictureError::Io { path: name.clone(), source })?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let png_err = |source| PictureError::Png { path: name.clone(), source };
    let mut writer = encoder.write_header().map_err(png_err)?;
    writer.write_image_data(data).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

pub const COLOR_VISIBLE: [u8; 3] = [60, 230, 90];
pub const COLOR_OCCLUDED_BY_OBJECT: [u8; 3] = [240, 60, 60];
pub const COLOR_OCCLUDED_BY_HAND: [u8; 3] = [250, 170, 40];

fn color_of(v: Visibility) -> Option<[u8; 3]> {
    match v {
        Visibility::Visible => Some(COLOR_VISIBLE),
        Visibility::OccludedByObject => Some(COLOR_OCCLUDED_BY_OBJECT),
        Visibility::OccludedByHand => Some(COLOR_OCCLUDED_BY_HAND),
        Visibility::OutOfView => None,
    }
}

/// Draws the 21-landmark skeleton, each landmark coloured by its visibility.
pub fn draw_skeleton(pic: &mut Rgb, pixels: &[Option<DVec2>; NUM_LANDMARKS], visibility: &[Visibility; NUM_LANDMARKS]) {
    for &(a, b) in BONES.iter() {
        if let (Some(pa), Some(pb)) = (pixels[a], pixels[b]) {
            let occluded = visibility[a] != Visibility::Visible || visibility[b] != Visibility::Visible;
            pic.line(pa, pb, if occluded { [150, 150, 255] } else { [255, 255, 255] });
        }
    }
    for l in 0..NUM_LANDMARKS {
        if let (Some(p), Some(c)) = (pixels[l], color_of(visibility[l])) {
            pic.dot(p, 2, c);
        }
    }
}
