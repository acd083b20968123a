use avi_ht_core::hand::*;
use avi_ht_core::json::JsonFile;
use glam::{DAffine3, DQuat, DVec3};

struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_pose(model: &HandModel, rng: &mut Lcg) -> [f64; NUM_DOFS] {
    std::array::from_fn(|j| {
        let [lo, hi] = model.joint_limits[j];
        lo + (hi - lo) * rng.uniform()
    })
}

fn random_wrist(rng: &mut Lcg) -> DAffine3 {
    let q = DQuat::from_euler(glam::EulerRot::XYZ, rng.uniform() * 6.0, rng.uniform() * 6.0, rng.uniform() * 6.0);
    DAffine3::from_rotation_translation(q, DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 500.0)
}

#[test]
fn rest_pose_reproduces_rest_landmarks() {
    let model = default_left_hand().scaled(1.07);
    let lm = model.landmarks(&[0.0; NUM_DOFS], DAffine3::IDENTITY, HandSide::Left);
    for (l, p) in lm.iter().enumerate() {
        assert!((*p - model.landmark_rest(l)).length() < 1e-9, "landmark {}", LANDMARK_NAMES[l]);
    }
}

#[test]
fn default_hand_has_plausible_anatomy() {
    let model = default_left_hand();
    model.validate().unwrap();
    let lm = model.landmarks(&[0.0; NUM_DOFS], DAffine3::IDENTITY, HandSide::Left);
    let hand_length = lm[2].x; // wrist at origin to middle fingertip
    assert!((175.0..200.0).contains(&hand_length), "hand length {hand_length}");
    // Thumb towards +z, fingers ordered from thumb side to little-finger side.
    assert!(lm[0].z > lm[1].z && lm[1].z > lm[2].z && lm[2].z > lm[3].z && lm[3].z > lm[4].z);
    // Flexing every finger moves the tips towards the palm (-y).
    let mut flexed = [0.0; NUM_DOFS];
    for f in 0..4 {
        flexed[5 + 4 * f] = 0.8;
        flexed[6 + 4 * f] = 0.8;
    }
    flexed[2] = 0.6;
    let lf = model.landmarks(&flexed, DAffine3::IDENTITY, HandSide::Left);
    for tip in FINGERTIPS {
        assert!(lf[tip].y < lm[tip].y - 10.0, "{} did not flex towards the palm", LANDMARK_NAMES[tip]);
    }
}

#[test]
fn bone_lengths_are_invariant_under_random_poses() {
    let model = default_left_hand().scaled(0.9);
    let rest = model.landmarks(&[0.0; NUM_DOFS], DAffine3::IDENTITY, HandSide::Left);
    let mut rng = Lcg(7);
    for _ in 0..200 {
        let pose = random_pose(&model, &mut rng);
        for side in [HandSide::Left, HandSide::Right] {
            let lm = model.landmarks(&pose, random_wrist(&mut rng), side);
            for &(i, k) in BONES.iter().skip(1) {
                let a = (rest[i] - rest[k]).length();
                let b = (lm[i] - lm[k]).length();
                assert!((a - b).abs() < 1e-9, "bone {i}-{k}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn right_hand_is_the_mirror_image_of_the_left() {
    let model = default_left_hand();
    let mut rng = Lcg(8);
    for _ in 0..50 {
        let pose = random_pose(&model, &mut rng);
        let left = model.landmarks(&pose, DAffine3::IDENTITY, HandSide::Left);
        let right = model.landmarks(&pose, DAffine3::IDENTITY, HandSide::Right);
        for (l, r) in left.iter().zip(&right) {
            assert!((DVec3::new(-l.x, l.y, l.z) - *r).length() < 1e-9);
        }
        // Right-hand frames stay proper rotations.
        for f in model.skinning_frames(&pose, DAffine3::IDENTITY, HandSide::Right) {
            assert!((f.matrix3.determinant() - 1.0).abs() < 1e-9);
        }
    }
}

#[test]
fn json_round_trip_is_exact_and_bad_files_are_named() {
    let model = default_left_hand();
    let text = model.to_json_string();
    assert_eq!(HandModel::from_json_str(&text).unwrap(), model);

    let mut short = model.clone();
    short.joint_limits.pop();
    let err = HandModel::from_json_str(&serde_json::to_string(&short).unwrap()).unwrap_err();
    assert!(err.to_string().contains("joint_limits"), "{err}");

    let mut cyclic = model.clone();
    cyclic.joint_parent[20] = 3;
    let err = HandModel::from_json_str(&serde_json::to_string(&cyclic).unwrap()).unwrap_err();
    assert!(err.to_string().contains("cycle"), "{err}");

    let mut not_unit = model.clone();
    not_unit.joint_rotation_axes[6] = [0.0, 2.0, 0.0];
    let err = not_unit.validate().unwrap_err();
    assert!(err.to_string().contains("joint_rotation_axes`[6]"), "{err}");

    assert!(HandModel::from_json_str("{\"hand_scale\": 1.0}").is_err());

    // UmeTrack's released files write the index fields as floats (`255.0`): read as integers;
    // a fraction is refused by name.
    let mut as_floats: serde_json::Value = serde_json::from_str(&model.to_json_string()).unwrap();
    for field in
        ["joint_frame_index", "joint_parent", "joint_first_child", "joint_next_sibling", "landmark_rest_bone_indices"]
    {
        fn floats(v: &mut serde_json::Value) {
            match v {
                serde_json::Value::Array(items) => items.iter_mut().for_each(floats),
                serde_json::Value::Number(n) => *v = serde_json::json!(n.as_f64().unwrap()),
                _ => {}
            }
        }
        floats(&mut as_floats[field]);
    }
    let text = as_floats.to_string();
    assert!(text.contains("255.0"), "the fields are floats now");
    assert_eq!(HandModel::from_json_str(&text).unwrap(), model);
    as_floats["joint_parent"][3] = serde_json::json!(2.5);
    let err = HandModel::from_json_str(&as_floats.to_string()).unwrap_err().to_string();
    assert!(err.contains("2.5 is not a whole"), "{err}");

    // Values that would overflow the forward kinematics (an issue-25 finding: x1e30 published
    // infinite landmarks).
    let mut huge = model.clone();
    for p in &mut huge.landmark_rest_positions {
        p[0] *= 1e30;
    }
    let err = huge.validate().unwrap_err();
    assert!(err.to_string().contains("landmark_rest_positions`[0]"), "{err}");
    let mut huge_joint = model.clone();
    huge_joint.joint_rest_positions[2][1] = f64::INFINITY;
    assert!(huge_joint.validate().unwrap_err().to_string().contains("joint_rest_positions`[2]"));
    let mut scale = model.clone();
    scale.hand_scale = 1e30;
    assert!(scale.validate().unwrap_err().to_string().contains("hand_scale"));
    let mut limits = model.clone();
    limits.joint_limits[5] = [-1e9, 1e9];
    assert!(limits.validate().unwrap_err().to_string().contains("joint_limits`[5]"));
}

#[test]
fn committed_default_hand_files_match_the_code() {
    let root = env!("CARGO_MANIFEST_DIR");
    let left = HandModel::load(std::path::Path::new(&format!("{root}/calib/hand_model_default_left.json"))).unwrap();
    assert_eq!(left, default_left_hand());
}

#[test]
fn joint_axes_agree_with_finite_differences_of_fk() {
    // For a landmark downstream of joint j, d(landmark)/d(theta_j) = axis_j x (landmark - point_j),
    // with the axis and point carried to the world by the joint's parent transform.
    let model = default_left_hand().scaled(1.1);
    let mut rng = Lcg(9);
    let h = 1e-6;
    for _ in 0..20 {
        let pose = random_pose(&model, &mut rng);
        let wrist = random_wrist(&mut rng);
        let lm = model.landmarks(&pose, wrist, HandSide::Left);
        let joints = model.joint_transforms(&pose);
        for j in 0..NUM_DOFS {
            let mut plus = pose;
            plus[j] += h;
            let mut minus = pose;
            minus[j] -= h;
            let lp = model.landmarks(&plus, wrist, HandSide::Left);
            let lmn = model.landmarks(&minus, wrist, HandSide::Left);
            // The joint's own transform fixes its axis and point, so it serves as the carrier.
            let world_from_joint = wrist * joints[j];
            let axis = world_from_joint.transform_vector3(model.joint_axis(j));
            let point = world_from_joint.transform_point3(model.joint_point(j));
            for l in 0..NUM_LANDMARKS {
                let numeric = (lp[l] - lmn[l]) / (2.0 * h);
                if numeric.length() < 1e-6 {
                    continue; // landmark not driven by this joint
                }
                let analytic = axis.cross(lm[l] - point);
                assert!(
                    (numeric - analytic).length() < 1e-4 * (1.0 + analytic.length()),
                    "joint {} landmark {}: {numeric} vs {analytic}",
                    DOF_NAMES[j],
                    LANDMARK_NAMES[l]
                );
            }
        }
    }
}

#[test]
fn limits_clamp_and_neutral_pose_is_their_midpoint() {
    let model = default_left_hand();
    let mut a = [10.0; NUM_DOFS];
    model.clamp_to_limits(&mut a);
    for j in 0..NUM_DOFS {
        assert_eq!(a[j], model.joint_limits[j][1]);
    }
    let n = model.neutral_pose();
    assert!((n[5] - 0.6).abs() < 1e-12 && n[20] == 0.0 && n[21] == 0.0);
}

#[test]
fn committed_fk_parity_fixture_matches_the_code() {
    use avi_ht_core::hand::parity::{FK_PARITY_FIXTURE, fk_parity_cases};
    let root = env!("CARGO_MANIFEST_DIR");
    let committed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{root}/{FK_PARITY_FIXTURE}")).unwrap()).unwrap();
    let cases = serde_json::to_value(fk_parity_cases(&default_left_hand(), 16, 20261213)).unwrap();
    let (a, b) = (committed.as_array().unwrap(), cases.as_array().unwrap());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["side"], y["side"]);
        let close = |u: &serde_json::Value, v: &serde_json::Value| {
            let flat = |w: &serde_json::Value| -> Vec<f64> {
                serde_json::to_string(w)
                    .unwrap()
                    .split(|c: char| "[], ".contains(c))
                    .filter(|s| !s.is_empty())
                    .map(|s| s.parse().unwrap())
                    .collect()
            };
            let (fu, fv) = (flat(u), flat(v));
            fu.len() == fv.len() && fu.iter().zip(&fv).all(|(p, q)| (p - q).abs() < 1e-9)
        };
        for key in ["hand_scale", "joint_angles", "world_from_wrist", "landmarks"] {
            assert!(
                close(&x[key], &y[key]),
                "fixture field {key} differs from the code; rerun `cargo run --example write_fk_fixture`"
            );
        }
    }
}
