//! The C header describes the Rust payload byte for byte: compile a C program that prints the
//! size, alignment and every field's offset and size, and compare with the Rust type.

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
        reserved,
    )
}

#[test]
fn c_header_matches_the_rust_payload() {
    let fields = rust_layout();
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("include");
    let dir = std::env::temp_dir().join(format!("avi-ht-c-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn header_constants_match_the_rust_ones() {
    let header = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("include/avi_ht_pose.h")).unwrap();
    let value = |name: &str| -> u32 {
        let line = header.lines().find(|l| l.starts_with(&format!("#define {name} "))).unwrap_or_else(|| panic!("{name}"));
        let v = line.split_whitespace().nth(2).unwrap().trim_end_matches('u');
        if let Some(shift) = line.split("<<").nth(1) {
            1 << shift.trim().trim_end_matches(')').parse::<u32>().unwrap()
        } else {
            v.parse().unwrap()
        }
    };
    use avi_ht_client::status::*;
    for (name, bit) in [
        ("AVI_HT_WRIST_VALID", WRIST_VALID),
        ("AVI_HT_FINGERS_VALID", FINGERS_VALID),
        ("AVI_HT_HAND_PRESENT", HAND_PRESENT),
        ("AVI_HT_GLOVE_MISSING", GLOVE_MISSING),
        ("AVI_HT_LEFT_CAMERA_MISSING", LEFT_CAMERA_MISSING),
        ("AVI_HT_RIGHT_CAMERA_MISSING", RIGHT_CAMERA_MISSING),
        ("AVI_HT_DEGRADED", DEGRADED),
        ("AVI_HT_REACQUIRING", REACQUIRING),
        ("AVI_HT_IMU_GAP_BRIDGED", IMU_GAP_BRIDGED),
        ("AVI_HT_IMU_SENSOR_MISSING", IMU_SENSOR_MISSING),
        ("AVI_HT_CLOCK_SETTLING", CLOCK_SETTLING),
    ] {
        assert_eq!(value(name), bit, "{name}");
    }
    assert_eq!(value("AVI_HT_LAYOUT_VERSION"), avi_ht_client::LAYOUT_VERSION);
    for m in avi_ht_client::FusionMode::ALL {
        let name = format!("AVI_HT_MODE_{}", m.name().to_uppercase().replace('-', "_"));
        assert_eq!(value(&name), m as u32, "{name}");
    }
    assert!(header.contains("\"AviHtHandPose\""));
}
