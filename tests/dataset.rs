//! Training shards: the documented arrays with the documented shapes and sane contents.

use std::collections::BTreeMap;
use std::io::Read;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::default_left_hand;
use avi_ht_sim::bimanual::BimanualConfig;
use avi_ht_sim::session::SessionConfig;
use avi_ht_tools::dataset::{DatasetConfig, Split, export_bimanual_session, export_session, generate, split_of};

/// Minimal .npy reader: (descr, shape, data bytes).
fn read_npz(path: &std::path::Path) -> BTreeMap<String, (String, Vec<usize>, Vec<u8>)> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).unwrap();
        let name = f.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0, "header is 64-byte aligned");
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        let descr = header.split("'descr': '").nth(1).unwrap().split('\'').next().unwrap().to_string();
        let shape_text = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
        let shape: Vec<usize> =
            shape_text.split(',').filter(|s| !s.trim().is_empty()).map(|s| s.trim().parse().unwrap()).collect();
        out.insert(name, (descr, shape, bytes[10 + len..].to_vec()));
    }
    out
}

#[test]
fn a_shard_holds_the_documented_arrays() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let glove = GloveCalibration::default_for(&default_left_hand());
    let summary =
        export_session(SessionConfig::new(14, 3, 0, 3.0), &CameraRig::default_rig(), &glove, 6, Split::Val, &dir)
            .unwrap();
    assert_eq!(summary.frames, 20); // frames 6, 12, ... after the 1-s warm-up, within 3 s
    assert_eq!(summary.frames_without_imu_window, 0);
    let arrays = read_npz(&dir.join(&summary.file));
    let n = summary.frames;
    let expect: [(&str, &str, Vec<usize>); 21] = [
        ("crops", "|u1", vec![n, 2, 96, 96]),
        ("crop_intrinsics", "<f4", vec![n, 2, 3]),
        ("rig_from_crop", "<f4", vec![n, 2, 4, 4]),
        ("crop_valid", "|u1", vec![n, 2]),
        ("imu_window", "<f4", vec![n, 14, 23, 3]),
        ("imu_valid", "|u1", vec![n, 12]),
        ("gravity_in_rig", "<f4", vec![n, 3]),
        ("joint_angles", "<f4", vec![n, 22]),
        ("rig_from_wrist", "<f4", vec![n, 4, 4]),
        ("landmarks_rig", "<f4", vec![n, 21, 3]),
        ("landmarks_camera", "<f4", vec![n, 2, 21, 3]),
        ("visibility", "|u1", vec![n, 2, 21]),
        ("occlusion_ratio", "<f4", vec![n]),
        ("world_from_rig", "<f4", vec![n, 4, 4]),
        ("exposure_ns", "<u8", vec![n]),
        ("frame_index", "<u4", vec![n]),
        ("activity", "<u2", vec![n]),
        ("subject", "<u2", vec![n]),
        ("session", "<u2", vec![n]),
        ("hand_side", "|u1", vec![n]),
        ("hand_scale", "<f4", vec![n]),
    ];
    for (name, descr, shape) in &expect {
        let (d, s, data) = arrays.get(*name).unwrap_or_else(|| panic!("missing {name}"));
        assert_eq!((d.as_str(), s), (*descr, shape), "{name}");
        let item = match &descr[1..] {
            "u1" => 1,
            "u2" => 2,
            "u4" | "f4" => 4,
            _ => 8,
        };
        assert_eq!(data.len(), shape.iter().product::<usize>() * item, "{name} size");
    }
    assert_eq!(arrays.len(), 21, "no undocumented arrays");
    // Crops are not blank, and the frame indices step by the stride.
    let crops = &arrays["crops"].2;
    let mean = crops.iter().map(|&v| v as f64).sum::<f64>() / crops.len() as f64;
    assert!(mean > 15.0, "crops look empty: mean {mean}");
    let frames: Vec<u32> =
        arrays["frame_index"].2.chunks(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    assert!(frames.windows(2).all(|w| w[1] - w[0] == 6));
    // rig_from_wrist is a rigid transform with its translation in front of the headset (-z).
    let m: Vec<f32> =
        arrays["rig_from_wrist"].2.chunks(4).take(16).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    assert!(m[11] < -150.0 && m[15] == 1.0, "{m:?}");
}

#[test]
fn splits_are_by_subject_and_the_manifest_lists_every_shard() {
    assert_eq!(split_of(5, &[4], &[5]), Split::Test);
    assert_eq!(split_of(4, &[4], &[5]), Split::Val);
    assert_eq!(split_of(0, &[4], &[5]), Split::Train);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let config = DatasetConfig {
        subjects: 2,
        val_subjects: vec![],
        test_subjects: vec![1],
        sessions_per_activity: 1,
        seconds_per_session: 1.6,
        frame_stride: 12,
        activities: vec![0, 7],
        ..DatasetConfig::default()
    };
    let mut seen = 0;
    let manifest = generate(
        &config,
        &CameraRig::default_rig(),
        &GloveCalibration::default_for(&default_left_hand()),
        &dir,
        |_| seen += 1,
    )
    .unwrap();
    assert_eq!((seen, manifest.shards.len()), (4, 4));
    assert!(manifest.shards.iter().all(|s| (s.subject == 1) == (s.split == Split::Test)));
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["format"], "avi-ht-shards/1");
    assert_eq!(json["activities"][7], "drinking_from_cup");
    assert_eq!(json["frames"].as_u64().unwrap() as usize, manifest.shards.iter().map(|s| s.frames).sum::<usize>());
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// For every valid crop of a shard: how far (px) the centroid of the frame's true landmarks
/// projects from the crop's middle (47.5, 47.5), through the shard's `rig_from_crop` and
/// `crop_intrinsics` (`docs/dataset.md`).
fn centroid_offsets_px(shard: &BTreeMap<String, (String, Vec<usize>, Vec<u8>)>) -> Vec<f32> {
    let (rig_from_crop, intrinsics) = (f32s(&shard["rig_from_crop"].2), f32s(&shard["crop_intrinsics"].2));
    let (landmarks, valid) = (f32s(&shard["landmarks_rig"].2), &shard["crop_valid"].2);
    let mut offsets = Vec::new();
    for frame in 0..valid.len() / 2 {
        let l = &landmarks[frame * 63..(frame + 1) * 63];
        let c: [f32; 3] = std::array::from_fn(|k| (0..21).map(|j| l[3 * j + k]).sum::<f32>() / 21.0);
        for view in 0..2 {
            if valid[2 * frame + view] == 0 {
                continue;
            }
            let m = &rig_from_crop[(2 * frame + view) * 16..(2 * frame + view + 1) * 16];
            let d = [c[0] - m[3], c[1] - m[7], c[2] - m[11]];
            // crop_from_rig = R^T (p - t): column k of R dotted with d.
            let p: [f32; 3] = std::array::from_fn(|k| m[k] * d[0] + m[4 + k] * d[1] + m[8 + k] * d[2]);
            let k = &intrinsics[(2 * frame + view) * 3..(2 * frame + view + 1) * 3];
            let (u, v) = (p[0] / p[2] * k[0] + k[1], p[1] / p[2] * k[0] + k[2]);
            offsets.push(((u - 47.5).powi(2) + (v - 47.5).powi(2)).sqrt());
        }
    }
    offsets
}

/// `avi-ht dataset --bimanual`: a bimanual session gives a shard per hand, each with its own
/// side, truth, crops and glove, named by the bimanual activity's id.
#[test]
fn a_bimanual_session_gives_a_shard_per_hand_with_its_own_truth_and_glove() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let glove = GloveCalibration::default_for(&default_left_hand());
    let config = BimanualConfig::new(0, 3, 0, 2.2);
    let [left, right] =
        export_bimanual_session(config, &CameraRig::default_rig(), &glove, 6, Split::Train, &dir).unwrap();
    assert_eq!((left.frames, right.frames), (12, 12)); // 10 Hz from the 1-s warm-up to 2.2 s
    assert!(left.file.contains("_left_") && right.file.contains("_right_"), "{} {}", left.file, right.file);
    assert_eq!((left.frames_without_imu_window, right.frames_without_imu_window), (0, 0));
    let (l, r) = (read_npz(&dir.join(&left.file)), read_npz(&dir.join(&right.file)));
    assert_eq!(l.len(), 21, "the one-hand shard's arrays");
    assert_eq!((l["hand_side"].2[0], r["hand_side"].2[0]), (0, 1));
    let id = |a: &BTreeMap<String, (String, Vec<usize>, Vec<u8>)>| {
        u16::from_le_bytes([a["activity"].2[0], a["activity"].2[1]])
    };
    assert_eq!((id(&l), id(&r)), (100, 100), "BIMANUAL_ID_BASE + 0");
    // Two hands apart in the rig: the wrists (rig_from_wrist's translation) are far apart.
    let (lw, rw) = (f32s(&l["rig_from_wrist"].2), f32s(&r["rig_from_wrist"].2));
    let apart = ((lw[3] - rw[3]).powi(2) + (lw[7] - rw[7]).powi(2) + (lw[11] - rw[11]).powi(2)).sqrt();
    assert!(apart > 100.0, "wrists {apart} mm apart");
    // Each hand's crops are its own: centred on its own hand (the centroid of its true landmarks
    // lands near the crop's middle, as in a one-hand shard: ~8 px median, under 20 px), whichever
    // hand's session carries the cameras' head motion. And each glove its own.
    for (side, shard) in [("left", &l), ("right", &r)] {
        let off = centroid_offsets_px(shard);
        assert!(off.len() > 12 && off.iter().all(|d| *d < 30.0), "{side}: centroid {off:?} px from the crops' middle");
    }
    assert_ne!(l["crops"].2, r["crops"].2);
    assert_ne!(l["imu_window"].2, r["imu_window"].2);
    assert!(l["crop_valid"].2.iter().chain(&r["crop_valid"].2).filter(|v| **v == 1).count() > 24);
}

#[test]
fn the_bimanual_shards_are_counted_and_named_in_the_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let config = DatasetConfig {
        subjects: 1,
        val_subjects: vec![],
        test_subjects: vec![],
        seconds_per_session: 1.3,
        frame_stride: 12,
        activities: vec![0],
        bimanual: true,
        ..DatasetConfig::default()
    };
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut seen = 0;
    let manifest = generate(&config, &CameraRig::default_rig(), &glove, &dir, |_| seen += 1).unwrap();
    assert_eq!((seen, manifest.shards.len(), config.shards()), (13, 13, 13), "1 one-hand + 2 x 6 bimanual");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(json["bimanual"], true);
    assert_eq!(json["bimanual_id_base"], 100);
    assert_eq!(json["bimanual_activities"][0], "bimanual_opening_jar");
    assert_eq!(manifest.shards.iter().filter(|s| s.activity.starts_with("bimanual_")).count(), 12);
    // Without the one-hand sessions: the bimanual shards alone, the same ones.
    let only = tempfile::tempdir().unwrap();
    let config = DatasetConfig { one_hand: false, ..config };
    let alone = generate(&config, &CameraRig::default_rig(), &glove, only.path(), |_| {}).unwrap();
    assert_eq!((alone.shards.len(), config.shards()), (12, 12));
    let file = &alone.shards[3].file;
    assert_eq!(std::fs::read(only.path().join(file)).unwrap(), std::fs::read(dir.join(file)).unwrap(), "{file}");
}
