//! The C header and docs/ipc.md describe the Rust payload byte for byte: compile a C program that
//! prints the size, alignment and every field's offset and size, and compare with the Rust type;
//! compare the document's tables with the Rust type and constants.

use std::mem::{align_of, offset_of, size_of};
use std::path::Path;
use std::process::Command;

use avi_ht_client::HandPose;

/// (field, offset, size) in the Rust type.
macro_rules! fields {
    ($($f:ident),* $(,)?) => {{
        let p = HandPose::empty();
        vec![$((stringify!($f), offset_of!(HandPose, $f), std::mem::size_of_val(&p.$f))),*]
    }};
}

fn rust_layout() -> Vec<(&'static str, usize, usize)> {
    fields!(
        sequence,
        capture_time_ns,
        receive_time_ns,
        publish_time_ns,
        layout_version,
        status,
        hand_side,
        fusion_mode,
        imu_valid_mask,
        hand_present,
        wrist_rotation_xyzw,
        wrist_position_mm,
        joint_angles_rad,
        landmarks_mm,
        landmark_sigma_mm,
        imu_importance,
        dropped_frames,
        cameras_used_mask,
        pose_source,
        reserved,
        vision_capture_time_ns,
        xr_joint_position_mm,
        xr_joint_rotation_xyzw,
        xr_joint_radius_mm,
    )
}

/// The status bits, by the name docs/ipc.md and the C header give them (`status::NAMES`, each
/// name checked against its constant here).
fn status_bits() -> [(&'static str, u32); 12] {
    use avi_ht_client::status::*;
    let bits = [
        ("WRIST_VALID", WRIST_VALID),
        ("FINGERS_VALID", FINGERS_VALID),
        ("HAND_PRESENT", HAND_PRESENT),
        ("GLOVE_MISSING", GLOVE_MISSING),
        ("LEFT_CAMERA_MISSING", LEFT_CAMERA_MISSING),
        ("RIGHT_CAMERA_MISSING", RIGHT_CAMERA_MISSING),
        ("DEGRADED", DEGRADED),
        ("REACQUIRING", REACQUIRING),
        ("IMU_GAP_BRIDGED", IMU_GAP_BRIDGED),
        ("IMU_SENSOR_MISSING", IMU_SENSOR_MISSING),
        ("CLOCK_SETTLING", CLOCK_SETTLING),
        ("HEAD_GRAVITY_MISSING", HEAD_GRAVITY_MISSING),
    ];
    assert_eq!(bits.map(|(n, b)| (b, n)), NAMES, "status::NAMES");
    bits
}

/// Rows `| first | second | ... |` of the Markdown table whose header starts with `header`.
fn docs_table(header: &str) -> Vec<Vec<String>> {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/ipc.md")).unwrap();
    let mut lines = doc.lines().skip_while(|l| !l.starts_with(header));
    assert!(lines.next().is_some(), "docs/ipc.md has no table `{header}`");
    lines
        .skip(1) // the |---| line
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().trim_matches('`').to_string()).collect())
        .collect()
}

#[test]
fn docs_payload_table_matches_the_rust_payload() {
    let rows = docs_table("| field | offset | size |");
    let fields = rust_layout();
    assert_eq!(rows.len(), fields.len(), "docs/ipc.md lists {} fields, the type has {}", rows.len(), fields.len());
    for (row, (name, offset, size)) in rows.iter().zip(&fields) {
        assert_eq!(
            (row[0].as_str(), row[1].parse::<usize>().unwrap(), row[2].parse::<usize>().unwrap()),
            (*name, *offset, *size)
        );
    }
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/ipc.md")).unwrap();
    assert!(doc.contains(&format!("{} bytes, alignment {}", size_of::<HandPose>(), align_of::<HandPose>())));
    assert!(doc.contains(&format!("layout version {}", avi_ht_client::LAYOUT_VERSION)));
}

#[test]
fn docs_status_bits_and_modes_match_the_rust_ones() {
    let rows = docs_table("| bit | name | meaning |");
    let bits: Vec<(String, u32)> = rows.iter().map(|r| (r[1].clone(), 1u32 << r[0].parse::<u32>().unwrap())).collect();
    let expected: Vec<(String, u32)> = status_bits().iter().map(|(n, b)| (n.to_string(), *b)).collect();
    assert_eq!(bits, expected);
    let modes: Vec<(u8, String)> =
        docs_table("| value | name |").iter().map(|r| (r[0].parse().unwrap(), r[1].clone())).collect();
    let expected: Vec<(u8, String)> =
        avi_ht_client::FusionMode::ALL.iter().map(|m| (*m as u8, m.name().to_string())).collect();
    assert_eq!(modes, expected);
}

#[test]
fn docs_service_settings_match_the_rust_ones() {
    use avi_ht_client::settings::*;
    let rows = docs_table("| setting | value | why |");
    let value = |name: &str| rows.iter().find(|r| r[0] == name).unwrap_or_else(|| panic!("no row {name}"))[1].clone();
    assert_eq!(value("history size"), HISTORY_SIZE.to_string());
    assert_eq!(value("subscriber max buffer size"), SUBSCRIBER_MAX_BUFFER_SIZE.to_string());
    assert_eq!(value("max subscribers"), MAX_SUBSCRIBERS.to_string());
    assert_eq!(value("max publishers"), MAX_PUBLISHERS.to_string());
    assert_eq!(value("max nodes"), MAX_NODES.to_string());
    assert_eq!(value("max listeners / notifiers (event)"), format!("{MAX_LISTENERS} / {MAX_NOTIFIERS}"));
    assert_eq!(
        avi_ht_client::pose_service_name(avi_ht_client::DEFAULT_PREFIX, avi_ht_client::Hand::Left),
        "avi-ht/headset/left/pose"
    );
    assert_eq!(avi_ht_client::POSE_EVENT.as_value(), 1);
}

#[test]
fn c_header_matches_the_rust_payload() {
    let fields = rust_layout();
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("include");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let mut program = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include <stdalign.h>\n#include \"avi_ht_pose.h\"\nint main(void) {\n",
    );
    program.push_str("printf(\"size %zu\\n\", sizeof(AviHtHandPose));\n");
    program.push_str("printf(\"align %zu\\n\", alignof(AviHtHandPose));\n");
    for (name, _, _) in &fields {
        program.push_str(&format!(
            "printf(\"{name} %zu %zu\\n\", offsetof(AviHtHandPose, {name}), sizeof(((AviHtHandPose*)0)->{name}));\n"
        ));
    }
    program.push_str("return 0; }\n");
    std::fs::write(dir.join("layout.c"), program).unwrap();
    let exe = dir.join("layout");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-I"])
        .arg(&include)
        .arg(dir.join("layout.c"))
        .arg("-o")
        .arg(&exe)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}`: {e}"));
    assert!(status.success(), "the header does not compile");
    let out = String::from_utf8(Command::new(&exe).output().unwrap().stdout).unwrap();
    let mut lines = out.lines();
    assert_eq!(lines.next().unwrap(), format!("size {}", size_of::<HandPose>()));
    assert_eq!(lines.next().unwrap(), format!("align {}", align_of::<HandPose>()));
    for (name, offset, size) in &fields {
        assert_eq!(lines.next().unwrap(), format!("{name} {offset} {size}"), "field {name}");
    }
    // No implicit padding: the fields tile the struct.
    let covered: usize = fields.iter().map(|f| f.2).sum();
    assert_eq!(covered, size_of::<HandPose>(), "the payload has padding");
}

#[test]
fn header_constants_match_the_rust_ones() {
    let header = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("include/avi_ht_pose.h")).unwrap();
    let value = |name: &str| -> u32 {
        let line =
            header.lines().find(|l| l.starts_with(&format!("#define {name} "))).unwrap_or_else(|| panic!("{name}"));
        let v = line.split_whitespace().nth(2).unwrap().trim_end_matches('u');
        if let Some(shift) = line.split("<<").nth(1) {
            1 << shift.trim().trim_end_matches(')').parse::<u32>().unwrap()
        } else {
            v.parse().unwrap()
        }
    };
    for (name, bit) in status_bits() {
        let name = format!("AVI_HT_{name}");
        assert_eq!(value(&name), bit, "{name}");
    }
    assert_eq!(value("AVI_HT_LAYOUT_VERSION"), avi_ht_client::LAYOUT_VERSION);
    for m in avi_ht_client::FusionMode::ALL {
        let name = format!("AVI_HT_MODE_{}", m.name().to_uppercase().replace('-', "_"));
        assert_eq!(value(&name), m as u32, "{name}");
    }
    assert!(header.contains("\"AviHtHandPose\""));
    assert_eq!(value("AVI_HT_NUM_XR_JOINTS") as usize, avi_ht_client::NUM_XR_JOINTS);
    for s in [avi_ht_client::PoseSource::CameraFrame, avi_ht_client::PoseSource::Glove] {
        let name = format!("AVI_HT_SOURCE_{}", format!("{s:?}").to_uppercase().replace("FRAME", "_FRAME"));
        assert_eq!(value(&name), s as u32, "{name}");
    }
    // Every named index, by the client's names.
    for (prefix, names) in [
        ("AVI_HT_LANDMARK_", &avi_ht_client::landmark::NAMES[..]),
        ("AVI_HT_DOF_", &avi_ht_client::dof::NAMES[..]),
        ("AVI_HT_XR_", &avi_ht_client::xr_joint::NAMES[..]),
    ] {
        for (i, n) in names.iter().enumerate() {
            assert_eq!(value(&format!("{prefix}{n}")) as usize, i, "{prefix}{n}");
        }
        let defined = header.lines().filter(|l| l.starts_with(&format!("#define {prefix}"))).count();
        assert_eq!(defined, names.len(), "{prefix}*: the header defines {defined}");
    }
}

/// `as_bytes` is the documented layout (a field's value at its offset, little-endian) and
/// `from_bytes` takes it back; a short buffer or another layout version is refused.
#[test]
fn a_pose_as_bytes_is_the_documented_layout_and_comes_back_whole() {
    let mut pose = HandPose::empty();
    pose.sequence = 0x0102_0304_0506_0708;
    pose.hand_present = 0.75;
    pose.xr_joint_radius_mm[25] = 9.5;
    let bytes = pose.as_bytes();
    assert_eq!(bytes.len(), 1400);
    assert_eq!(bytes[offset_of!(HandPose, sequence)..][..8], pose.sequence.to_le_bytes());
    assert_eq!(bytes[offset_of!(HandPose, hand_present)..][..4], 0.75f32.to_le_bytes());
    assert_eq!(bytes[offset_of!(HandPose, xr_joint_radius_mm) + 25 * 4..][..4], 9.5f32.to_le_bytes());
    assert_eq!(HandPose::from_bytes(bytes), Some(pose));
    // Unaligned storage reads the same.
    let mut shifted = vec![0u8; 1401];
    shifted[1..].copy_from_slice(bytes);
    assert_eq!(HandPose::from_bytes(&shifted[1..]), Some(pose));
    assert_eq!(HandPose::from_bytes(&bytes[..1399]), None, "short");
    let mut other = bytes.to_vec();
    other[offset_of!(HandPose, layout_version)] = 1;
    assert_eq!(HandPose::from_bytes(&other), None, "layout version 1");
}
