//! The hand detector's shards (`avi-ht detector-dataset`, docs/detector.md): each hand labelled on
//! its own side, both in a two-hand session, with the keypoints where the hand projects.

use avi_ht_core::camera::CameraRig;
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::default_left_hand;
use avi_ht_sim::activities::find_bimanual_activity;
use avi_ht_sim::bimanual::BimanualConfig;
use avi_ht_tools::dataset::Split;
use avi_ht_tools::detector_dataset::{export_bimanual_detector_session, export_detector_session};
use avi_ht_tools::npz::NpzReader;

#[test]
fn each_hand_is_labelled_on_its_own_side_and_a_two_hand_session_labels_both() {
    let tmp = tempfile::tempdir().unwrap();
    let rig = CameraRig::default_rig();
    let glove = GloveCalibration::default_for(&default_left_hand());
    let (index, _) = find_bimanual_activity("bimanual_typing").unwrap();
    let two = export_bimanual_detector_session(
        BimanualConfig::new(index, 1, 7, 2.0),
        &rig,
        &glove,
        6,
        Split::Train,
        tmp.path(),
    )
    .unwrap();
    assert_eq!(two.side, "both");
    assert!(two.views_with_two_hands > 20, "{two:?}");
    let mut z = NpzReader::open(&tmp.path().join(&two.file)).unwrap();
    let present = z.read("present").unwrap();
    let n = two.frames;
    assert_eq!(present.shape, [n, 2, 2]);
    assert_eq!(z.read("cell").unwrap().shape, [n, 2, 2, 2]);
    let keypoints = z.read("keypoints").unwrap();
    assert_eq!(keypoints.shape, [n, 2, 2, 4, 2]);
    assert!(z.read("two_hands").unwrap().data.iter().all(|&v| v == 1.0));
    // Where both hands are shown, the left hand's wrist is left of the right hand's in the image
    // (the hands are 180 mm apart on one keyboard, left on the left).
    let mut both = 0;
    for f in 0..n {
        for v in 0..2 {
            let at = |s: usize| f * 4 + v * 2 + s;
            if present.data[at(0)] == 1.0 && present.data[at(1)] == 1.0 {
                let wrist_x = |s: usize| keypoints.data[(f * 4 + v * 2 + s) * 8];
                assert!(
                    wrist_x(0) < wrist_x(1),
                    "frame {f} view {v}: left wrist at x {} and right at {}",
                    wrist_x(0),
                    wrist_x(1)
                );
                both += 1;
            }
        }
    }
    assert_eq!(both, two.views_with_two_hands);
    // A one-hand session labels only its hand's side.
    let mut config = avi_ht_tools::detector_dataset::detector_session(2, 1, 2.0);
    config.hand_away.clear();
    let side = config.side;
    let one = export_detector_session(config, &rig, &glove, 6, Split::Train, tmp.path()).unwrap();
    let present = NpzReader::open(&tmp.path().join(&one.file)).unwrap().read("present").unwrap();
    let on_side = |s: usize| (0..one.frames * 2).filter(|i| present.data[i * 2 + s] == 1.0).count();
    assert!(on_side(side.index()) > one.frames, "{one:?}");
    assert_eq!(on_side(1 - side.index()), 0);
}
