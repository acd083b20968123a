//! Pictures for people: camera frames with the skeleton drawn on, and contact sheets.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use glam::DVec2;

use avi_ht_core::hand::{BONES, NUM_LANDMARKS};
use avi_ht_sim::raytrace::Visibility;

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

/// `avi-ht render`: frames of a recording with the ground-truth skeleton, and a contact sheet
/// of the perspective crops that the tracker would feed its network.
pub mod recording_pictures {
    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};

    use glam::{DAffine3, DVec2, DVec3};

    use super::{Rgb, draw_skeleton};
    use avi_ht_core::crop::{CROP_PIXELS, CROP_SIZE, CropCamera, hand_points};
    use avi_ht_core::recording::{CalibrationMessage, GroundTruthMessage, ImageHeader, Recording, topics};
    use avi_ht_sim::raytrace::Visibility;

    #[derive(Debug, thiserror::Error)]
    pub enum RenderError {
        #[error(transparent)]
        Recording(#[from] avi_ht_core::recording::RecordingError),
        #[error(transparent)]
        Picture(#[from] super::PictureError),
        #[error("{0}")]
        Content(String),
    }

    fn visibility(code: u8) -> Visibility {
        match code {
            0 => Visibility::Visible,
            2 => Visibility::OccludedByObject,
            3 => Visibility::OccludedByHand,
            _ => Visibility::OutOfView,
        }
    }

    /// What `render` wrote, and why the recording's messages ended early, if they did (a file
    /// cut off by a crash, a corrupt chunk): what came before the cut is drawn.
    pub struct Rendered {
        pub paths: Vec<PathBuf>,
        pub cut: Option<String>,
    }

    /// Writes `frame_NNNNN.png` for each wanted frame and `crops.png`; returns the paths.
    /// With no frames given, picks six evenly spaced ones. A frame the recording does not have
    /// is an error.
    pub fn render(recording: &Recording, out_dir: &Path, wanted: &[u32]) -> Result<Rendered, RenderError> {
        let mut calibration: Option<CalibrationMessage> = None;
        let mut truths: BTreeMap<u32, GroundTruthMessage> = BTreeMap::new();
        let mut images: BTreeMap<(u32, String), (ImageHeader, Vec<u8>)> = BTreeMap::new();
        let mut total_frames = 0u32;
        let mut cut = None;
        for m in recording.messages()? {
            match m {
                Ok(m) if m.channel.topic == topics::GROUND_TRUTH => total_frames += 1,
                Ok(_) => {}
                Err(e) => {
                    // The error names the file.
                    cut = Some(format!("the messages end after frame {total_frames}: {e}"));
                    break;
                }
            }
        }
        let chosen: Vec<u32> = if wanted.is_empty() {
            (0..6).map(|k| (total_frames.saturating_sub(1)) * (2 * k + 1) / 12).collect()
        } else {
            wanted.to_vec()
        };
        if let Some(&beyond) = chosen.iter().find(|&&f| f >= total_frames) {
            return Err(RenderError::Content(format!(
                "frame {beyond} is not in the recording: it has frames 0 to {}",
                total_frames as i64 - 1
            )));
        }
        for m in recording.messages()?.map_while(Result::ok) {
            if m.channel.topic == topics::CALIBRATION {
                calibration = Some(
                    serde_json::from_slice(&m.data)
                        .map_err(|e| RenderError::Content(format!("bad calibration: {e}")))?,
                );
            } else if m.channel.topic == topics::GROUND_TRUTH {
                let gt: GroundTruthMessage = serde_json::from_slice(&m.data)
                    .map_err(|e| RenderError::Content(format!("bad ground truth: {e}")))?;
                if chosen.contains(&gt.frame_index) {
                    truths.insert(gt.frame_index, gt);
                }
            } else if m.channel.message_encoding == topics::CAMERA_IMAGE_ENCODING
                && let Ok((h, pixels)) = ImageHeader::decode(&m.data)
                && chosen.contains(&h.sequence)
            {
                images.insert((h.sequence, m.channel.topic.clone()), (h, pixels.to_vec()));
            }
        }
        let calibration =
            calibration.ok_or_else(|| RenderError::Content("recording has no /calibration message".into()))?;
        let cameras = &calibration.camera_rig.cameras;
        std::fs::create_dir_all(out_dir)
            .map_err(|source| super::PictureError::Io { path: out_dir.display().to_string(), source })?;
        let mut written = Vec::new();
        let scale = 2;
        let mut sheet = Rgb {
            width: CROP_SIZE * scale * 2 * 3,
            height: CROP_SIZE * scale * chosen.len().div_ceil(3),
            data: vec![],
        };
        sheet.data = vec![0; sheet.width * sheet.height * 3];
        for (slot, frame) in chosen.iter().enumerate() {
            let Some(gt) = truths.get(frame) else { continue };
            let mut pic = Rgb {
                width: cameras.iter().map(|c| c.width as usize).sum(),
                height: cameras.iter().map(|c| c.height as usize).max().unwrap_or(0),
                data: vec![],
            };
            pic.data = vec![0; pic.width * pic.height * 3];
            let rig_from_wrist = DAffine3::from(gt.hand.rig_from_wrist);
            let points_in_rig =
                hand_points(&calibration.hand_model, &gt.hand.joint_angles_rad, rig_from_wrist, calibration.hand_side);
            let mut x = 0;
            for (c, camera) in cameras.iter().enumerate() {
                let Some((header, pixels)) = images.get(&(*frame, topics::camera_image(&camera.name))) else {
                    continue;
                };
                let mut view = Rgb::from_gray(header.width as usize, header.height as usize, pixels);
                // A two-hand recording: the other hand's skeleton on the frame (the crops are the
                // first hand's).
                if let Some(truth) = gt.other_hand.as_ref().and_then(|h| h.cameras.get(c)) {
                    let px: [Option<DVec2>; 21] =
                        std::array::from_fn(|l| camera.project(DVec3::from_array(truth.landmarks_camera_mm[l])));
                    draw_skeleton(&mut view, &px, &truth.visibility.map(visibility));
                }
                if let Some(truth) = gt.hand.cameras.get(c) {
                    let px: [Option<DVec2>; 21] =
                        std::array::from_fn(|l| camera.project(DVec3::from_array(truth.landmarks_camera_mm[l])));
                    let vis = truth.visibility.map(visibility);
                    draw_skeleton(&mut view, &px, &vis);
                    // Crop from the ground-truth pose, with the skeleton drawn in crop pixels.
                    let camera_from_rig = camera.rig_from_camera().inverse();
                    let points = points_in_rig.map(|p| camera_from_rig.transform_point3(p));
                    if let Some(plan) = CropCamera::plan(camera, &points, calibration.hand_side) {
                        let mut crop = [0f32; CROP_PIXELS];
                        plan.sample(camera, pixels, &mut crop);
                        let gray: Vec<u8> = crop.iter().map(|v| (v * 255.0) as u8).collect();
                        let mut big = Rgb { width: CROP_SIZE * scale, height: CROP_SIZE * scale, data: vec![] };
                        big.data = (0..CROP_SIZE * scale * CROP_SIZE * scale)
                            .flat_map(|i| {
                                let g = gray
                                    [(i / (CROP_SIZE * scale) / scale) * CROP_SIZE + (i % (CROP_SIZE * scale)) / scale];
                                [g, g, g]
                            })
                            .collect();
                        let cpx: [Option<DVec2>; 21] = std::array::from_fn(|l| {
                            plan.project(DVec3::from_array(truth.landmarks_camera_mm[l]))
                                .map(|p| (p + DVec2::splat(0.5)) * scale as f64 - DVec2::splat(0.5))
                        });
                        draw_skeleton(&mut big, &cpx, &vis);
                        let (col, row) = (slot % 3, slot / 3);
                        sheet.blit(&big, (col * 2 + c) * CROP_SIZE * scale, row * CROP_SIZE * scale);
                    }
                }
                pic.blit(&view, x, 0);
                x += view.width;
            }
            let path = out_dir.join(format!("frame_{frame:05}.png"));
            pic.write_png(&path)?;
            written.push(path);
        }
        let path = out_dir.join("crops.png");
        sheet.write_png(&path)?;
        written.push(path);
        Ok(Rendered { paths: written, cut })
    }
}
