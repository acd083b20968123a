//! Writes a simulated session as a recording, in log-time order.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;

use super::session::{FrameTruth, RenderedFrame, SimSession};
use avi_ht_core::recording::{
    CalibrationMessage, CameraTruth, GroundTruthMessage, HeldObjectTruth, ImageHeader, RecordingError, RecordingWriter,
};

/// What was written, for the user and for tests.
#[derive(Debug, Clone, Default)]
pub struct ExportSummary {
    pub glove_reports: usize,
    pub frames: usize,
    pub mean_occlusion_ratio: f64,
}

pub fn ground_truth_message(session: &SimSession, truth: &FrameTruth) -> GroundTruthMessage {
    GroundTruthMessage {
        frame_index: truth.timing.index,
        exposure_mid_ns: truth.timing.exposure_ns,
        activity: session.activity.name.to_string(),
        activity_id: session.config.activity as u32,
        subject: session.config.subject,
        session: session.config.session,
        hand_side: session.config.side,
        phase: format!("{:?}", truth.phase).to_lowercase(),
        joint_angles_rad: truth.angles,
        world_from_wrist: truth.world_from_wrist.into(),
        world_from_rig: truth.world_from_rig.into(),
        rig_from_wrist: truth.rig_from_wrist().into(),
        landmarks_world_mm: truth.landmarks_in_world.map(|p| p.to_array()),
        cameras: truth
            .views
            .iter()
            .zip(&session.cameras.rig.cameras)
            .map(|(v, c)| CameraTruth {
                camera: c.name.clone(),
                landmarks_camera_mm: v.landmarks_in_camera.map(|p| p.to_array()),
                visibility: v.visibility.map(|x| x as u8),
            })
            .collect(),
        occlusion_ratio: truth.occlusion_ratio(),
        held_object: match (truth.world_from_held, session.motion.held_object()) {
            (Some(pose), Some(object)) => {
                Some(HeldObjectTruth { name: object.name.to_string(), world_from_object: pose.into() })
            }
            _ => None,
        },
    }
}

pub fn calibration_message(session: &SimSession) -> CalibrationMessage {
    CalibrationMessage {
        camera_rig: session.cameras.rig.clone(),
        glove: session.glove.clone(),
        hand_side: session.config.side,
        hand_model: session.model.clone(),
    }
}

/// The hand-away intervals (`SessionConfig::hand_away`) as the `hand_away_s` metadata writes
/// them: "2-4.5,7-9", empty for none.
pub fn hand_away_metadata(intervals: &[(f64, f64)]) -> String {
    intervals.iter().map(|(a, b)| format!("{a}-{b}")).collect::<Vec<_>>().join(",")
}

/// Simulates the whole session into `path`. Frames render in parallel, in batches.
pub fn write_recording(session: &SimSession, path: &Path) -> Result<ExportSummary, RecordingError> {
    let names: Vec<String> = session.cameras.rig.cameras.iter().map(|c| c.name.clone()).collect();
    let mut out = RecordingWriter::create(path, &names)?;
    let c = &session.config;
    out.metadata(BTreeMap::from([
        ("activity".to_string(), session.activity.name.to_string()),
        ("activity_id".to_string(), c.activity.to_string()),
        ("subject".to_string(), c.subject.to_string()),
        ("session".to_string(), c.session.to_string()),
        ("seed".to_string(), c.seed.to_string()),
        ("duration_s".to_string(), c.duration_s.to_string()),
        ("hand_side".to_string(), format!("{:?}", c.side).to_lowercase()),
        ("hand_scale".to_string(), session.model.hand_scale.to_string()),
        ("finger_lift_rad".to_string(), c.finger_lift_rad.to_string()),
        ("distal_flex_rad".to_string(), c.distal_flex_rad.to_string()),
        ("hand_away_s".to_string(), hand_away_metadata(&c.hand_away)),
        ("distractors".to_string(), c.distractors.to_string()),
        ("simulator".to_string(), format!("avi-ht {}", env!("CARGO_PKG_VERSION"))),
    ]))?;
    let start = session.clock.host_start_ns;
    out.calibration(start, &calibration_message(session))?;
    out.glove_info(start, &session.device_info().encode())?;

    let (reports, _) = session.glove_reports();
    let head_poses = session.head_poses();
    let timings = session.frame_timings();
    // (next glove report, next head pose): both streams go out in arrival order, interleaved.
    let mut next_report = (0, 0);
    let flush_until =
        |out: &mut RecordingWriter, until_ns: u64, next: &mut (usize, usize)| -> Result<(), RecordingError> {
            loop {
                let report = reports.get(next.0).map(|r| r.host_receive_ns).filter(|&t| t <= until_ns);
                let pose = head_poses.get(next.1).map(|p| p.arrival_ns).filter(|&t| t <= until_ns);
                match (report, pose) {
                    (Some(r), p) if p.is_none_or(|p| r <= p) => {
                        out.glove_report(r, &reports[next.0].bytes)?;
                        next.0 += 1;
                    }
                    (_, Some(p)) => {
                        out.head_pose(p, &head_poses[next.1].pose)?;
                        next.1 += 1;
                    }
                    _ => return Ok(()),
                }
            }
        };
    let mut occlusion = 0.0;
    for batch in timings.chunks(16) {
        let rendered: Vec<RenderedFrame> = batch.par_iter().map(|t| session.render_frame(t)).collect();
        for frame in rendered {
            let t = frame.truth.timing;
            flush_until(&mut out, t.exposure_ns, &mut next_report)?;
            let gt = ground_truth_message(session, &frame.truth);
            occlusion += gt.occlusion_ratio;
            out.ground_truth(&gt)?;
            flush_until(&mut out, t.arrival_ns, &mut next_report)?;
            for (camera, (pixels, rig_camera)) in frame.images.iter().zip(&session.cameras.rig.cameras).enumerate() {
                let header = ImageHeader {
                    width: rig_camera.width,
                    height: rig_camera.height,
                    stride: rig_camera.width,
                    sequence: t.index,
                    exposure_mid_ns: t.exposure_ns,
                    exposure_us: session.cameras.rig.exposure_us,
                    gain_centi: 100,
                    flags: 1,
                };
                out.image(camera, t.arrival_ns, &header, pixels)?;
            }
        }
    }
    flush_until(&mut out, u64::MAX, &mut next_report)?;
    out.finish()?;
    Ok(ExportSummary {
        glove_reports: reports.len(),
        frames: timings.len(),
        mean_occlusion_ratio: occlusion / timings.len().max(1) as f64,
    })
}
