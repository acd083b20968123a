//! `avi-ht eval --frames-csv`: every scored frame of every mode as one CSV row, so that where and
//! how a mode loses the hand can be looked into frame by frame (columns: `docs/daemon.md`,
//! "Per-frame table").

use std::io::Write;
use std::path::Path;

use avi_ht_client::HandPose;

use super::truth::TruthFrame;

/// The CSV's first line; `docs/daemon.md` lists the same columns.
pub const HEADER: &str = "mode,session,frame_index,shard_frame,occlusion,mkpe_mm,mkpe_t_mm,wrist_error_mm,\
hand_present,status,fusion_mode,cameras_used,mean_sigma_mm,wrist_x_mm,wrist_y_mm,wrist_z_mm,\
true_wrist_x_mm,true_wrist_y_mm,true_wrist_z_mm,wrist_rotation_error_deg,hand_in_view,wrist_in_view";

/// What a row shows of the frame and its published pose, besides its errors.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameDetail {
    pub frame_index: u32,
    pub occlusion: f32,
    pub hand_present: f32,
    pub status: u32,
    pub fusion_mode: u8,
    pub cameras_used: u32,
    /// Mean of the pose's per-landmark sigma, mm.
    pub mean_sigma_mm: f32,
    pub wrist_mm: [f32; 3],
    pub true_wrist_mm: [f32; 3],
    /// Angle of the rotation between the published and the true wrist orientation, degrees.
    pub wrist_rotation_error_deg: f32,
    /// Some landmark (or the wrist) inside some camera's view (truth, visible or occluded).
    pub hand_in_view: bool,
    pub wrist_in_view: bool,
}

impl FrameDetail {
    pub fn new(truth: &TruthFrame, pose: &HandPose) -> Self {
        let sigma = &pose.landmark_sigma_mm;
        FrameDetail {
            frame_index: truth.frame_index,
            occlusion: truth.occlusion_ratio as f32,
            hand_present: pose.hand_present,
            status: pose.status,
            fusion_mode: pose.fusion_mode,
            cameras_used: pose.cameras_used_mask,
            mean_sigma_mm: sigma.iter().sum::<f32>() / sigma.len() as f32,
            wrist_mm: pose.wrist_position_mm,
            true_wrist_mm: truth.rig_from_wrist.translation.as_vec3().to_array(),
            wrist_rotation_error_deg: rotation_error_deg(truth, pose),
            hand_in_view: truth.in_view,
            wrist_in_view: truth.wrist_in_view,
        }
    }
}

/// The angle between the pose's wrist orientation and the truth's, degrees (a non-unit or
/// non-finite published quaternion is normalised; NaN stays NaN).
fn rotation_error_deg(truth: &TruthFrame, pose: &HandPose) -> f32 {
    let [x, y, z, w] = pose.wrist_rotation_xyzw.map(f64::from);
    let published = glam::DQuat::from_xyzw(x, y, z, w).normalize();
    let true_rotation = glam::DQuat::from_mat3(&truth.rig_from_wrist.matrix3).normalize();
    published.angle_between(true_rotation).to_degrees() as f32
}

/// One scored frame: its session, errors and detail.
pub struct FrameRow<'a> {
    pub session: &'a str,
    pub shard_frame: bool,
    /// Mean landmark error with the published wrist (None: a mode without a wrist), mm.
    pub mkpe_mm: Option<f64>,
    /// Mean landmark error with the true wrist, mm.
    pub mkpe_t_mm: f64,
    pub wrist_error_mm: Option<f64>,
    pub detail: &'a FrameDetail,
}

/// The rows of one fusion mode.
pub struct ModeFrames<'a> {
    pub mode: &'a str,
    pub rows: Vec<FrameRow<'a>>,
}

/// Writes `runs` to `path` as CSV (a missing value is an empty field).
pub fn write_csv(path: &Path, runs: &[ModeFrames]) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    write_rows(&mut out, runs)?;
    out.flush()
}

fn write_rows(out: &mut impl Write, runs: &[ModeFrames]) -> std::io::Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    writeln!(out, "{HEADER}")?;
    for run in runs {
        for r in &run.rows {
            let d = r.detail;
            let [x, y, z] = d.wrist_mm;
            let [tx, ty, tz] = d.true_wrist_mm;
            writeln!(
                out,
                "{},{},{},{},{:.3},{},{:.3},{},{:.4},{},{},{},{:.3},{x:.2},{y:.2},{z:.2},{tx:.2},{ty:.2},{tz:.2},{:.2},{},{}",
                run.mode,
                r.session,
                d.frame_index,
                u8::from(r.shard_frame),
                d.occlusion,
                opt(r.mkpe_mm),
                r.mkpe_t_mm,
                opt(r.wrist_error_mm),
                d.hand_present,
                d.status,
                d.fusion_mode,
                d.cameras_used,
                d.mean_sigma_mm,
                d.wrist_rotation_error_deg,
                u8::from(d.hand_in_view),
                u8::from(d.wrist_in_view),
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_has_the_headers_columns_and_a_missing_wrist_is_an_empty_field() {
        let detail = FrameDetail {
            frame_index: 61,
            occlusion: 0.25,
            hand_present: 0.9,
            status: 0b111,
            fusion_mode: 3,
            cameras_used: 0b11,
            mean_sigma_mm: 7.5,
            wrist_mm: [1.0, -2.0, -300.0],
            true_wrist_mm: [1.5, -2.0, -310.0],
            wrist_rotation_error_deg: 4.5,
            hand_in_view: true,
            wrist_in_view: false,
        };
        let runs = [
            ModeFrames {
                mode: "avi-ht",
                rows: vec![FrameRow {
                    session: "opening_jar_s04_n00",
                    shard_frame: true,
                    mkpe_mm: Some(12.0),
                    mkpe_t_mm: 2.5,
                    wrist_error_mm: Some(10.01),
                    detail: &detail,
                }],
            },
            ModeFrames {
                mode: "imu",
                rows: vec![FrameRow {
                    session: "opening_jar_s04_n00",
                    shard_frame: false,
                    mkpe_mm: None,
                    mkpe_t_mm: 2.0,
                    wrist_error_mm: None,
                    detail: &detail,
                }],
            },
        ];
        let mut bytes = Vec::new();
        write_rows(&mut bytes, &runs).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[0], HEADER);
        let columns = HEADER.split(',').count();
        let first: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(first.len(), columns);
        let at = |name: &str| HEADER.split(',').position(|c| c == name).unwrap();
        assert_eq!(first[at("mode")], "avi-ht");
        assert_eq!(first[at("frame_index")], "61");
        assert_eq!(first[at("wrist_error_mm")], "10.010");
        assert_eq!(first[at("true_wrist_z_mm")], "-310.00");
        let second: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(second.len(), columns);
        assert_eq!((second[at("mkpe_mm")], second[at("wrist_error_mm")]), ("", ""));
        assert_eq!(second[at("shard_frame")], "0");
        assert_eq!(first[at("wrist_rotation_error_deg")], "4.50");
        assert_eq!((first[at("hand_in_view")], first[at("wrist_in_view")]), ("1", "0"));
    }

    #[test]
    fn the_rotation_error_is_the_angle_between_the_published_and_the_true_wrist() {
        use glam::{DAffine3, DQuat, DVec3};
        let truth = TruthFrame {
            frame_index: 0,
            angles: [0.0; avi_ht_core::hand::NUM_DOFS],
            rig_from_wrist: DAffine3::from_quat(DQuat::from_rotation_x(0.3)),
            landmarks_in_rig: [DVec3::ZERO; avi_ht_core::hand::NUM_LANDMARKS],
            occlusion_ratio: 0.0,
            in_view: true,
            wrist_in_view: true,
        };
        let mut pose = HandPose::empty();
        let q = DQuat::from_rotation_x(0.3) * DQuat::from_rotation_z(20f64.to_radians());
        // Published as a (non-unit) multiple: the angle is the same.
        pose.wrist_rotation_xyzw = [q.x, q.y, q.z, q.w].map(|c| (2.0 * c) as f32);
        assert!((rotation_error_deg(&truth, &pose) - 20.0).abs() < 1e-3);
        pose.wrist_rotation_xyzw = [q.x, q.y, q.z, q.w].map(|c| -c as f32);
        assert!((rotation_error_deg(&truth, &pose) - 20.0).abs() < 1e-3, "q and -q are one rotation");
    }
}
