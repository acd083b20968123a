//! Writes a simulated session (one hand, or a bimanual one) as a recording, in log-time order.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;

use super::activities::BIMANUAL_ID_BASE;
use super::bimanual::{BimanualFrame, BimanualSession};
use super::head_tracker::TimedHeadPose;
use super::session::{FrameTiming, FrameTruth, SimSession, TimedReport};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::hand::HandSide;
use avi_ht_core::recording::{
    CalibrationMessage, CameraTruth, GroundTruthMessage, HandTruth, HeldObjectTruth, ImageHeader, RecordingError,
    RecordingWriter,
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
        world_from_rig: truth.world_from_rig.into(),
        hand: hand_truth(session, truth),
        other_hand: None,
    }
}

/// A frame of a bimanual session: the first hand present at the top level, the other (if both
/// are in the scene) as `other_hand`.
pub fn bimanual_ground_truth_message(session: &BimanualSession, frame: &BimanualFrame) -> GroundTruthMessage {
    let sides = session.config.present_sides();
    let first = &frame.hands[0];
    let head = session.head();
    GroundTruthMessage {
        frame_index: first.timing.index,
        exposure_mid_ns: first.timing.exposure_ns,
        activity: session.activity.name.to_string(),
        activity_id: BIMANUAL_ID_BASE + session.config.activity as u32,
        subject: head.config.subject,
        session: head.config.session,
        world_from_rig: first.world_from_rig.into(),
        hand: hand_truth(session.hand(sides[0]), first),
        other_hand: sides.get(1).map(|&side| hand_truth(session.hand(side), &frame.hands[1])),
    }
}

/// One hand's truth; `session` is that hand's (its side, its held object, the rig's cameras).
fn hand_truth(session: &SimSession, truth: &FrameTruth) -> HandTruth {
    HandTruth {
        hand_side: session.config.side,
        phase: format!("{:?}", truth.phase).to_lowercase(),
        joint_angles_rad: truth.angles,
        world_from_wrist: truth.world_from_wrist.into(),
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
        other_hand_side: None,
    }
}

/// The hand-away intervals (`SessionConfig::hand_away`) as the `hand_away_s` metadata writes
/// them: "2-4.5,7-9", empty for none.
pub fn hand_away_metadata(intervals: &[(f64, f64)]) -> String {
    intervals.iter().map(|(a, b)| format!("{a}-{b}")).collect::<Vec<_>>().join(",")
}

fn session_metadata(session: &SimSession, hand_side: &str) -> BTreeMap<String, String> {
    let c = &session.config;
    BTreeMap::from([
        ("activity".to_string(), session.activity.name.to_string()),
        ("activity_id".to_string(), c.activity.to_string()),
        ("subject".to_string(), c.subject.to_string()),
        ("session".to_string(), c.session.to_string()),
        ("seed".to_string(), c.seed.to_string()),
        ("duration_s".to_string(), c.duration_s.to_string()),
        ("hand_side".to_string(), hand_side.to_string()),
        ("hand_scale".to_string(), session.model.hand_scale.to_string()),
        ("finger_lift_rad".to_string(), c.finger_lift_rad.to_string()),
        ("distal_flex_rad".to_string(), c.distal_flex_rad.to_string()),
        ("hand_away_s".to_string(), hand_away_metadata(&c.hand_away)),
        ("distractors".to_string(), c.distractors.to_string()),
        ("simulator".to_string(), format!("avi-ht {}", env!("CARGO_PKG_VERSION"))),
    ])
}

/// Simulates the whole session into `path`. Frames render in parallel, in batches.
pub fn write_recording(session: &SimSession, path: &Path) -> Result<ExportSummary, RecordingError> {
    let names: Vec<String> = session.cameras.rig.cameras.iter().map(|c| c.name.clone()).collect();
    let mut out = RecordingWriter::create(path, &names)?;
    out.metadata(session_metadata(session, session.config.side.name()))?;
    let start = session.clock.host_start_ns;
    out.calibration(start, &calibration_message(session))?;
    let glove =
        GloveStream { side: None, info: session.device_info().encode().to_vec(), reports: session.glove_reports().0 };
    let written = write_streams(
        &mut out,
        start,
        std::slice::from_ref(&glove),
        &session.head_poses(),
        &session.frame_timings(),
        &session.cameras.rig,
        |t| {
            let frame = session.render_frame(t);
            (ground_truth_message(session, &frame.truth), frame.images)
        },
    )?;
    out.finish()?;
    Ok(written)
}

/// Simulates a bimanual session into `path`: with both hands, a two-glove recording (each
/// glove on its hand's channels, `docs/recording.md`); with one, a one-hand recording.
pub fn write_bimanual_recording(session: &BimanualSession, path: &Path) -> Result<ExportSummary, RecordingError> {
    let head = session.head();
    let names: Vec<String> = head.cameras.rig.cameras.iter().map(|c| c.name.clone()).collect();
    let mut out = RecordingWriter::create(path, &names)?;
    let sides = session.config.present_sides();
    let first = session.hand(sides[0]);
    let both = sides.len() == 2;
    let mut metadata = session_metadata(first, if both { "both" } else { sides[0].name() });
    metadata.insert("activity".to_string(), session.activity.name.to_string());
    metadata.insert("activity_id".to_string(), (BIMANUAL_ID_BASE + session.config.activity as u32).to_string());
    metadata.insert("seed".to_string(), head.config.seed.to_string());
    metadata.insert("distractors".to_string(), head.config.distractors.to_string());
    if both {
        let other = &session.hand(sides[1]).config;
        metadata.insert("other_hand_away_s".to_string(), hand_away_metadata(&other.hand_away));
    }
    out.metadata(metadata)?;
    let start = head.clock.host_start_ns;
    out.calibration(
        start,
        &CalibrationMessage { other_hand_side: sides.get(1).copied(), ..calibration_message(first) },
    )?;
    let gloves: Vec<GloveStream> = sides
        .iter()
        .map(|&side| {
            let hand = session.hand(side);
            GloveStream {
                side: both.then_some(side),
                info: hand.device_info().encode().to_vec(),
                reports: hand.glove_reports().0,
            }
        })
        .collect();
    let written = write_streams(
        &mut out,
        start,
        &gloves,
        &session.head_poses(),
        &session.frame_timings(),
        &head.cameras.rig,
        |t| {
            let frame = session.render_frame(t);
            (bimanual_ground_truth_message(session, &frame), frame.images)
        },
    )?;
    out.finish()?;
    Ok(written)
}

/// One glove's data in a recording.
struct GloveStream {
    /// None: a one-glove recording's channels; Some(side): a two-glove recording's, of that hand.
    side: Option<HandSide>,
    info: Vec<u8>,
    reports: Vec<TimedReport>,
}

/// Writes the gloves' device information at `start_ns`, then every glove report, head pose,
/// ground truth and image in log-time order (the gloves' reports and the head poses
/// interleaved by arrival; a report before a pose at the same time). Frames are rendered
/// (`render`: ground truth and images) in parallel, in batches of 16.
fn write_streams(
    out: &mut RecordingWriter,
    start_ns: u64,
    gloves: &[GloveStream],
    head_poses: &[TimedHeadPose],
    timings: &[FrameTiming],
    rig: &CameraRig,
    render: impl Fn(&FrameTiming) -> (GroundTruthMessage, Vec<Vec<u8>>) + Sync,
) -> Result<ExportSummary, RecordingError> {
    for glove in gloves {
        match glove.side {
            None => out.glove_info(start_ns, &glove.info)?,
            Some(side) => out.glove_info_of(side, start_ns, &glove.info)?,
        }
    }
    // The next report of each glove, and the next head pose.
    let mut next_report = vec![0usize; gloves.len()];
    let mut next_pose = 0usize;
    let mut flush_until = |out: &mut RecordingWriter, until_ns: u64| -> Result<(), RecordingError> {
        loop {
            let report = (0..gloves.len())
                .filter_map(|g| gloves[g].reports.get(next_report[g]).map(|r| (r.host_receive_ns, g)))
                .filter(|&(t, _)| t <= until_ns)
                .min();
            let pose = head_poses.get(next_pose).map(|p| p.arrival_ns).filter(|&t| t <= until_ns);
            match (report, pose) {
                (Some((t, g)), p) if p.is_none_or(|p| t <= p) => {
                    let bytes = &gloves[g].reports[next_report[g]].bytes;
                    match gloves[g].side {
                        None => out.glove_report(t, bytes)?,
                        Some(side) => out.glove_report_of(side, t, bytes)?,
                    }
                    next_report[g] += 1;
                }
                (_, Some(p)) => {
                    out.head_pose(p, &head_poses[next_pose].pose)?;
                    next_pose += 1;
                }
                _ => return Ok(()),
            }
        }
    };
    let mut occlusion = 0.0;
    for batch in timings.chunks(16) {
        let rendered: Vec<(GroundTruthMessage, Vec<Vec<u8>>)> = batch.par_iter().map(&render).collect();
        for (t, (gt, images)) in batch.iter().zip(rendered) {
            flush_until(out, t.exposure_ns)?;
            occlusion += gt.hand.occlusion_ratio;
            out.ground_truth(&gt)?;
            flush_until(out, t.arrival_ns)?;
            for (camera, (pixels, rig_camera)) in images.iter().zip(&rig.cameras).enumerate() {
                let header = ImageHeader {
                    width: rig_camera.width,
                    height: rig_camera.height,
                    stride: rig_camera.width,
                    sequence: t.index,
                    exposure_mid_ns: t.exposure_ns,
                    exposure_us: rig.exposure_us,
                    gain_centi: 100,
                    flags: 1,
                };
                out.image(camera, t.arrival_ns, &header, pixels)?;
            }
        }
    }
    flush_until(out, u64::MAX)?;
    Ok(ExportSummary {
        glove_reports: gloves.iter().map(|g| g.reports.len()).sum(),
        frames: timings.len(),
        mean_occlusion_ratio: occlusion / timings.len().max(1) as f64,
    })
}
