//! Our messages in Foxglove's schemas (`docs/foxglove.md`, "Channels"), written to any
//! [`Sink`]: a file (`avi-ht foxglove`, `super::export`) or the live view's WebSocket server
//! (`avi-ht viewer`, `super::live`). One conversion for both, so that the live view shows what
//! an exported recording shows.

use std::collections::{BTreeMap, HashMap};

use foxglove::Encode;
use foxglove::schemas::{
    CameraCalibration, Color, FrameTransform, LinePrimitive, Point3, Pose, Quaternion, RawImage, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use glam::{DAffine3, DQuat, DVec3};
use serde_json::json;

use avi_ht_client::{HandPose, status};
use avi_ht_core::camera::{CameraRig, FisheyeCamera};
use avi_ht_core::glove::SENSOR_NAMES;
use avi_ht_core::hand::{BONES, NUM_LANDMARKS};
use avi_ht_core::recording::{CalibrationMessage, GroundTruthMessage, HandTruth, HeadPoseMessage, ImageHeader, topics};
use avi_ht_drivers::glove::{DeviceInfo, Reassembler};

use super::FoxgloveError;

/// The frames the transforms connect (`docs/foxglove.md`).
pub const WORLD_FRAME: &str = "world";
pub const RIG_FRAME: &str = "rig";

/// The frame of the camera `name` (its optical centre; +z along the optical axis).
pub fn camera_frame(name: &str) -> String {
    format!("camera_{name}")
}

/// Where converted messages go. `t` is the message's log time (ns); the messages' own
/// timestamps are the same time.
pub trait Sink {
    /// One message in a Foxglove schema on `topic` (its channel made on first use).
    fn log<T: Encode>(&mut self, topic: &str, t: u64, message: &T) -> Result<(), FoxgloveError>;
    /// One JSON message with its JSON schema.
    fn json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        t: u64,
        value: &serde_json::Value,
    ) -> Result<(), FoxgloveError>;
}

/// What the conversion remembers across messages.
#[derive(Default)]
pub struct Converter {
    rig: Option<CameraRig>,
    /// Per glove channel: its reassembler and its device information (the units).
    gloves: HashMap<String, (Reassembler, Option<DeviceInfo>)>,
}

impl Converter {
    /// Converts one message of a recording (`docs/recording.md`); returns false when it could
    /// not be decoded.
    pub fn convert(&mut self, out: &mut impl Sink, topic: &str, t: u64, data: &[u8]) -> Result<bool, FoxgloveError> {
        if topic == topics::CALIBRATION {
            let Ok(calibration) = serde_json::from_slice::<CalibrationMessage>(data) else { return Ok(false) };
            self.rig(out, t, &calibration.camera_rig)?;
            return Ok(true);
        }
        if topic == topics::GROUND_TRUTH {
            let Ok(truth) = serde_json::from_slice::<GroundTruthMessage>(data) else { return Ok(false) };
            let rig_from_world = DAffine3::from(truth.world_from_rig).inverse();
            for hand in truth.hands() {
                let side = hand.hand_side.name();
                let landmarks = truth_landmarks_in_rig(hand, &rig_from_world);
                out.log(
                    &format!("/foxglove/truth/{side}/skeleton"),
                    t,
                    &skeleton(&format!("truth_{side}"), t, &landmarks, TRUTH),
                )?;
            }
            return Ok(true);
        }
        if topic == topics::HEAD_POSE {
            let Ok(head) = HeadPoseMessage::decode(data) else { return Ok(false) };
            let world_from_rig = pose_of(
                DVec3::from_array(head.translation_mm.map(f64::from)),
                quat_wxyz(head.rotation_wxyz.map(f64::from)),
            );
            let transform = frame_transform(WORLD_FRAME, RIG_FRAME, t, &world_from_rig);
            out.log("/foxglove/headset/transform", t, &transform)?;
            return Ok(true);
        }
        if let Some(name) = topic.strip_prefix("/camera/").and_then(|s| s.strip_suffix("/image")) {
            let Ok((header, pixels)) = ImageHeader::decode(data) else { return Ok(false) };
            self.image(out, t, name, header.width, header.height, header.stride as usize, pixels)?;
            return Ok(true);
        }
        if let Some(glove) = glove_channel(topic) {
            let (reassembler, info) =
                self.gloves.entry(glove.prefix.clone()).or_insert_with(|| (Reassembler::new(), None));
            if glove.is_info {
                *info = DeviceInfo::decode(data).ok();
                return Ok(info.is_some());
            }
            let Some(sample) = reassembler.push(data, t) else {
                // A third of a sample (the sample is out when its last report is), or a corrupt one.
                return Ok(avi_ht_drivers::glove::decode_report(data).is_ok());
            };
            let Some(info) = info.as_ref() else { return Ok(true) };
            let (accel, gyro) = (info.accel_mps2_per_lsb(), info.gyro_radps_per_lsb());
            let s = &sample.sample;
            for (i, (raw, name)) in s.sensors.iter().zip(SENSOR_NAMES).enumerate() {
                let v = |x: [i16; 3], k: f64| json!({"x": x[0] as f64 * k, "y": x[1] as f64 * k, "z": x[2] as f64 * k});
                let reading = json!({
                    "sequence": sample.sequence_unwrapped,
                    "device_time_us": sample.device_time_us_unwrapped,
                    "responding": s.fault_mask & (1 << i) == 0,
                    "accel_mps2": v(raw.accel, accel),
                    "gyro_radps": v(raw.gyro, gyro),
                });
                out.json(&format!("{}/imu/{name}", glove.foxglove_prefix), IMU_SCHEMA_NAME, IMU_SCHEMA, t, &reading)?;
            }
            return Ok(true);
        }
        if let Some(side) = topic.strip_prefix("/tracker/").and_then(|s| s.strip_suffix("/pose")) {
            let Some(pose) = HandPose::from_bytes(data) else { return Ok(false) };
            self.pose(out, t, side, &pose)?;
            return Ok(true);
        }
        // JSON channels of ours (the daemon's status) decode as they are.
        Ok(true)
    }

    /// The rig: each camera's transform in it (remembered for the cameras' calibrations).
    pub fn rig(&mut self, out: &mut impl Sink, t: u64, rig: &CameraRig) -> Result<(), FoxgloveError> {
        out.log(&rig_topic("transforms"), t, &rig_transforms(rig, t))?;
        self.rig = Some(rig.clone());
        Ok(())
    }

    /// One camera image: `height` rows of `width` pixels, `stride` bytes apart.
    #[allow(clippy::too_many_arguments)]
    pub fn image(
        &mut self,
        out: &mut impl Sink,
        t: u64,
        name: &str,
        width: u32,
        height: u32,
        stride: usize,
        pixels: &[u8],
    ) -> Result<(), FoxgloveError> {
        let mut packed = Vec::with_capacity(width as usize * height as usize);
        for row in 0..height as usize {
            packed.extend_from_slice(&pixels[row * stride..row * stride + width as usize]);
        }
        let frame = camera_frame(name);
        let image = RawImage {
            timestamp: Some(timestamp(t)),
            frame_id: frame.clone(),
            width,
            height,
            encoding: "mono8".into(),
            step: width,
            data: packed.into(),
        };
        out.log(&format!("/foxglove/camera/{name}/image"), t, &image)?;
        if let Some(rig) = &self.rig {
            if let Some(camera) = rig.cameras.iter().find(|c| c.name == name) {
                out.log(&format!("/foxglove/camera/{name}/calibration"), t, &camera_calibration(camera, t))?;
            }
            // The rig's transforms again with each first camera's frame, so that a viewer
            // that seeks into the file (or joins a live view) has them (they are static).
            if rig.cameras.first().is_some_and(|c| c.name == name) {
                out.log(&rig_topic("transforms"), t, &rig_transforms(rig, t))?;
            }
        }
        Ok(())
    }

    /// One published pose of the hand on `side` (`left` or `right`): its fields to plot, and its
    /// skeleton when it says `HAND_PRESENT`.
    pub fn pose(&mut self, out: &mut impl Sink, t: u64, side: &str, pose: &HandPose) -> Result<(), FoxgloveError> {
        let fields = pose_fields(pose);
        out.json(&format!("/foxglove/tracker/{side}/pose"), POSE_SCHEMA_NAME, POSE_SCHEMA, t, &fields)?;
        let landmarks: Vec<DVec3> = pose.landmarks_mm.iter().map(|l| DVec3::from_array(l.map(f64::from))).collect();
        let mut update = skeleton(&format!("tracked_{side}"), t, &landmarks, TRACKED);
        if !pose.has(status::HAND_PRESENT) {
            // Not the hand: nothing drawn (the fields above still say what the pose was).
            update.entities.clear();
        }
        out.log(&format!("/foxglove/tracker/{side}/skeleton"), t, &update)
    }
}

struct GloveChannel {
    /// The recording's channel prefix (`/glove` or `/glove/<side>`): one glove's stream.
    prefix: String,
    /// Where its readings go (`/foxglove/glove` or `/foxglove/glove/<side>`).
    foxglove_prefix: String,
    is_info: bool,
}

fn glove_channel(topic: &str) -> Option<GloveChannel> {
    let (prefix, is_info) = if let Some(p) = topic.strip_suffix("/hid_report") {
        (p, false)
    } else if let Some(p) = topic.strip_suffix("/device_info") {
        (p, true)
    } else {
        return None;
    };
    prefix.starts_with("/glove").then(|| GloveChannel {
        prefix: prefix.to_string(),
        foxglove_prefix: format!("/foxglove{prefix}"),
        is_info,
    })
}

fn rig_topic(what: &str) -> String {
    format!("/foxglove/rig/{what}")
}

const TRUTH: Color = Color { r: 0.2, g: 0.85, b: 0.3, a: 1.0 };
const TRACKED: Color = Color { r: 1.0, g: 0.45, b: 0.1, a: 1.0 };

fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

fn quat_wxyz(q: [f64; 4]) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
}

fn pose_of(translation_mm: DVec3, rotation: DQuat) -> DAffine3 {
    DAffine3::from_rotation_translation(rotation, translation_mm)
}

/// `parent_from_child` (mm) as Foxglove's transform of `child` in `parent` (metres).
fn frame_transform(parent: &str, child: &str, t: u64, parent_from_child: &DAffine3) -> FrameTransform {
    let (_, rotation, translation) = parent_from_child.to_scale_rotation_translation();
    let m = translation * 1e-3;
    FrameTransform {
        timestamp: Some(timestamp(t)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 { x: m.x, y: m.y, z: m.z }),
        rotation: Some(Quaternion { x: rotation.x, y: rotation.y, z: rotation.z, w: rotation.w }),
    }
}

/// Each camera of the rig in the rig's frame.
fn rig_transforms(rig: &CameraRig, t: u64) -> foxglove::schemas::FrameTransforms {
    let transforms = rig
        .cameras
        .iter()
        .map(|c| {
            let rig_from_camera = pose_of(
                DVec3::from_array(c.rig_from_camera_translation_mm),
                quat_wxyz(c.rig_from_camera_rotation_wxyz),
            );
            frame_transform(RIG_FRAME, &camera_frame(&c.name), t, &rig_from_camera)
        })
        .collect();
    foxglove::schemas::FrameTransforms { transforms }
}

/// The camera's lens as Foxglove projects it: the Kannala-Brandt model (our fisheye's).
fn camera_calibration(c: &FisheyeCamera, t: u64) -> CameraCalibration {
    CameraCalibration {
        timestamp: Some(timestamp(t)),
        frame_id: camera_frame(&c.name),
        width: c.width,
        height: c.height,
        distortion_model: "kannala_brandt".into(),
        d: c.k.to_vec(),
        k: vec![c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }
}

fn truth_landmarks_in_rig(hand: &HandTruth, rig_from_world: &DAffine3) -> Vec<DVec3> {
    hand.landmarks_world_mm.iter().map(|l| rig_from_world.transform_point3(DVec3::from_array(*l))).collect()
}

/// The hand's bones as lines and its landmarks as spheres, in the rig's frame (mm in, metres
/// out). Each lasts 0.1 s, so a hand no longer updated fades from the scene.
fn skeleton(id: &str, t: u64, landmarks_rig_mm: &[DVec3], color: Color) -> SceneUpdate {
    let point = |p: DVec3| Point3 { x: p.x * 1e-3, y: p.y * 1e-3, z: p.z * 1e-3 };
    let mut lines = Vec::new();
    if landmarks_rig_mm.len() == NUM_LANDMARKS {
        let points =
            BONES.iter().flat_map(|&(a, b)| [point(landmarks_rig_mm[a]), point(landmarks_rig_mm[b])]).collect();
        lines.push(LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(identity_pose()),
            thickness: 0.003,
            scale_invariant: false,
            points,
            color: Some(color),
            ..Default::default()
        });
    }
    let spheres = landmarks_rig_mm
        .iter()
        .map(|&p| {
            let c = point(p);
            SpherePrimitive {
                pose: Some(Pose {
                    position: Some(Vector3 { x: c.x, y: c.y, z: c.z }),
                    orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
                }),
                size: Some(Vector3 { x: 0.008, y: 0.008, z: 0.008 }),
                color: Some(color),
            }
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(t)),
            frame_id: RIG_FRAME.into(),
            id: id.into(),
            lifetime: Some(foxglove::schemas::Duration::new(0, 100_000_000)),
            frame_locked: false,
            lines,
            spheres,
            ..Default::default()
        }],
    }
}

fn identity_pose() -> Pose {
    Pose {
        position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
    }
}

/// The pose's fields a plot wants (`docs/ipc.md` for their meaning), the status bits by name.
fn pose_fields(p: &HandPose) -> serde_json::Value {
    let flags: BTreeMap<&str, bool> = status::NAMES.iter().map(|&(bit, name)| (name, p.status & bit != 0)).collect();
    json!({
        "sequence": p.sequence,
        "capture_time_ns": p.capture_time_ns,
        "capture_to_publish_ms": p.publish_time_ns.saturating_sub(p.capture_time_ns) as f64 * 1e-6,
        "status": flags,
        "fusion_mode": p.fusion_mode,
        "pose_source": p.pose_source,
        "hand_present": p.hand_present,
        "wrist_position_mm": {"x": p.wrist_position_mm[0], "y": p.wrist_position_mm[1], "z": p.wrist_position_mm[2]},
        "wrist_rotation": {"x": p.wrist_rotation_xyzw[0], "y": p.wrist_rotation_xyzw[1], "z": p.wrist_rotation_xyzw[2], "w": p.wrist_rotation_xyzw[3]},
        "joint_angles_rad": p.joint_angles_rad,
        "mean_landmark_sigma_mm": p.landmark_sigma_mm.iter().sum::<f32>() / p.landmark_sigma_mm.len() as f32,
        "cameras_used_mask": p.cameras_used_mask,
        "dropped_frames": p.dropped_frames,
    })
}

const IMU_SCHEMA_NAME: &str = "avi_ht.ImuReading";
const IMU_SCHEMA: &str = include_str!("../../../docs/schemas/imu_reading.schema.json");
const POSE_SCHEMA_NAME: &str = "avi_ht.PoseFields";
const POSE_SCHEMA: &str = include_str!("../../../docs/schemas/pose_fields.schema.json");
