//! The simulated rig: IMU physics through the real byte path, clocks, faults, determinism,
//! activities and occlusion.

use avi_ht_core::camera::CameraRig;
use avi_ht_core::features::{ImuScales, ImuStream};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::{HandSide, default_left_hand};
use avi_ht_drivers::glove::Reassembler;
use avi_ht_drivers::glove::protocol::GloveSide;
use avi_ht_sim::activities::{
    activities, activity_names, bimanual_activities, bimanual_activity_names, find_bimanual_activity,
};
use avi_ht_sim::bimanual::{BimanualConfig, BimanualSession, HandsPresent};
use avi_ht_sim::imu::true_imu;
use avi_ht_sim::raytrace::Visibility;
use avi_ht_sim::session::{SessionConfig, SimSession};

fn session(activity: usize, seconds: f64) -> SimSession {
    let glove = GloveCalibration::default_for(&default_left_hand());
    SimSession::new(SessionConfig::new(activity, 1, 0, seconds), &CameraRig::default_rig(), &glove).unwrap()
}

#[test]
fn there_are_at_least_17_named_activities_each_with_an_object() {
    let all = activities();
    assert!(all.len() >= 17);
    let mut names = activity_names();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), all.len(), "names are unique");
    assert!(all.iter().all(|a| a.held.is_some() || !a.fixtures.is_empty()));
}

#[test]
fn glove_bytes_decode_to_the_true_motion_within_the_error_model() {
    // Sim -> HID reports -> real parser -> physical units, compared with the true kinematics.
    let s = session(0, 4.0);
    let (reports, imu) = s.glove_reports();
    let scales = ImuScales::new(&s.device_info(), &s.glove);
    let mut reassembler = Reassembler::new();
    let period_us = 5000;
    let mut checked = 0;
    let (mut accel_err_sum, mut gyro_err_sum) = (0.0, 0.0);
    let biases = imu.gyro_biases();
    for r in &reports {
        let Some(sample) = reassembler.push(&r.bytes, r.host_receive_ns) else { continue };
        let k = sample.sample.sequence as u64;
        let t = s.clock.sample_time(k, period_us);
        let truth = true_imu(&s.motion, &s.glove, t);
        let measured = scales.convert(&sample, 0);
        for i in 0..12 {
            let a_err = (measured.accel[i].as_dvec3() - truth[i].specific_force).length();
            // Turn-on biases drift slowly, so compare against the initial bias.
            let g_err = (measured.gyro[i].as_dvec3() - biases[i] - truth[i].angular_rate).length();
            assert!(a_err < 1.5 + 0.08 * truth[i].specific_force.length(), "accel error {a_err} at t={t}");
            // Misalignment (1.5 deg per axis) and scale error (0.5%) grow with the rate.
            assert!(g_err < 0.08 + 0.08 * truth[i].angular_rate.length(), "gyro error {g_err} at t={t}");
            accel_err_sum += a_err;
            gyro_err_sum += g_err;
            checked += 1;
        }
    }
    assert!(checked > 12 * 700, "checked {checked}");
    assert!(accel_err_sum / (checked as f64) < 0.6);
    assert!(gyro_err_sum / (checked as f64) < 0.05);
    assert_eq!(reassembler.stats().corrupt, 0);
}

#[test]
fn a_still_sensor_reads_gravity_and_fast_motion_reads_more() {
    let writing = session(5, 6.0);
    let hammering = session(9, 6.0);
    let mut max_force: f64 = 0.0;
    let mut near_g = 0;
    let n = 600;
    for k in 0..n {
        let t = 0.01 * k as f64;
        let f = true_imu(&writing.motion, &writing.glove, t)[0].specific_force.length();
        max_force = max_force.max(true_imu(&hammering.motion, &hammering.glove, t)[5].specific_force.length());
        if (f - 9.80665).abs() < 1.5 {
            near_g += 1;
        }
    }
    // Writing, the hand back mostly reads about 1 g; a fingertip swinging a hammer reads well above it.
    assert!(near_g > n * 6 / 10, "{near_g} of {n} near 1 g");
    assert!(max_force > 15.0, "max specific force {max_force}");
}

#[test]
fn reports_arrive_in_order_with_realistic_latency_and_rate() {
    let s = session(3, 10.0);
    let (reports, _) = s.glove_reports();
    assert!(reports.windows(2).all(|w| w[1].host_receive_ns > w[0].host_receive_ns));
    let span_s = (reports.last().unwrap().host_receive_ns - reports[0].host_receive_ns) as f64 * 1e-9;
    let rate = reports.len() as f64 / span_s;
    assert!((590.0..610.0).contains(&rate), "report rate {rate}");
    // The clock mapper recovers sample instants to well under a sample period.
    let mut stream =
        ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), avi_ht_tools::dataset::SIM_GLOVE_FIXED_LATENCY_NS);
    let mut errors = Vec::new();
    for r in &reports {
        if let Some(sample) = stream.push_report(&r.bytes, r.host_receive_ns) {
            let truth = s.clock.host_ns(s.clock.sample_time(sample.sequence - reports_first_sequence(&reports), 5000));
            if sample.host_time_ns > 0
                && s.clock.sample_time(0, 5000) + 2.0 < (sample.host_time_ns - s.clock.host_start_ns) as f64 * 1e-9
            {
                errors.push((sample.host_time_ns as f64 - truth as f64) * 1e-3);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let q = |p: usize| errors[errors.len() * p / 100];
    println!(
        "clock mapping error (mapped - true sample time): p5 {:.0} us, median {:.0} us, p95 {:.0} us",
        q(5),
        q(50),
        q(95)
    );
    // The USB frame phase is an unobservable constant (< 1 ms); the jitter on top is filtered out.
    assert!(q(50).abs() < 1500.0, "clock mapping median error {} us", q(50));
    assert!(q(95) - q(5) < 300.0, "clock mapping spread {} us", q(95) - q(5));
}

fn reports_first_sequence(reports: &[avi_ht_sim::session::TimedReport]) -> u64 {
    u16::from_le_bytes([reports[0].bytes[2], reports[0].bytes[3]]) as u64
}

#[test]
fn a_dropped_sensor_sets_its_fault_bit_only_during_the_dropout() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = SessionConfig::new(2, 0, 0, 3.0);
    config.sensor_dropouts = vec![(5, 1.0, 2.0)];
    config.clock.report_loss = 0.0;
    let s = SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    let (reports, _) = s.glove_reports();
    let mut r = Reassembler::new();
    let (mut faulted, mut healthy) = (0, 0);
    for rep in &reports {
        if let Some(sample) = r.push(&rep.bytes, rep.host_receive_ns) {
            let t = s.clock.sample_time(sample.sequence_unwrapped - reports_first_sequence(&reports), 5000);
            let bit = sample.sample.fault_mask & (1 << 5) != 0;
            if (1.0..2.0).contains(&t) {
                assert!(bit && sample.sample.sensors[5].accel == [0; 3], "t={t}");
                faulted += 1;
            } else {
                assert!(!bit, "t={t}");
                healthy += 1;
            }
            assert_eq!(sample.sample.fault_mask & !(1 << 5), 0);
        }
    }
    assert!(faulted > 150 && healthy > 350);
}

#[test]
fn the_head_tracker_reports_at_200_hz_after_a_short_latency_and_says_when_it_lost_tracking() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = SessionConfig::new(4, 1, 0, 3.0);
    config.head_tracking_lost = vec![(1.0, 1.5)];
    let s = SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    let poses = s.head_poses();
    assert!((595..=601).contains(&poses.len()), "{}", poses.len());
    assert!(poses.windows(2).all(|w| w[0].arrival_ns <= w[1].arrival_ns), "in arrival order");
    let start = s.clock.host_start_ns;
    for p in &poses {
        let latency_ms = (p.arrival_ns - p.pose.time_ns) as f64 * 1e-6;
        assert!((2.0..6.0).contains(&latency_ms), "{latency_ms} ms");
        let t = (p.pose.time_ns - start) as f64 * 1e-9;
        assert_eq!(p.pose.is_tracking(), !(1.0..1.5).contains(&t), "at {t:.3} s");
    }
    // Deterministic: asking again gives the same poses.
    assert_eq!(
        s.head_poses().iter().map(|p| p.pose).collect::<Vec<_>>(),
        poses.iter().map(|p| p.pose).collect::<Vec<_>>()
    );
}

#[test]
fn sessions_are_deterministic_in_their_seed() {
    let a = session(6, 2.0);
    let b = session(6, 2.0);
    let (ra, _) = a.glove_reports();
    let (rb, _) = b.glove_reports();
    assert_eq!(ra.len(), rb.len());
    assert!(ra.iter().zip(&rb).all(|(x, y)| x.bytes == y.bytes && x.host_receive_ns == y.host_receive_ns));
    let t = a.frame_timings()[30];
    assert_eq!(a.render_frame(&t).images, b.render_frame(&t).images);
    let mut other = SessionConfig::new(6, 1, 0, 2.0);
    other.seed ^= 1;
    let c = SimSession::new(other, &CameraRig::default_rig(), &a.glove).unwrap();
    assert_ne!(c.glove_reports().0[0].bytes, ra[0].bytes);
}

#[test]
fn grasping_occludes_fingers_and_rendering_shows_the_hand() {
    // Across a cutting session the held knife hides landmarks in some frames and not others,
    // and the hand's pixels are brighter than the dark room behind them.
    let s = session(0, 12.0);
    let timings = s.frame_timings();
    let mut ratios = Vec::new();
    let mut object_occlusions = 0;
    for t in timings.iter().step_by(20) {
        let f = s.render_frame(t);
        ratios.push(f.truth.occlusion_ratio());
        object_occlusions += f.truth.views.iter().flat_map(|v| v.visibility).filter(|v| *v as u8 == 2).count();
        let cam = &s.cameras.rig.cameras[0];
        let wrist = f.truth.views[0].landmarks_in_camera[20];
        if let Some(px) = cam.project(wrist)
            && cam.in_image(px, 2.0)
            && f.truth.views[0].visibility[20] as u8 == 0
        {
            let v = f.images[0][px.y.round() as usize * cam.width as usize + px.x.round() as usize];
            assert!(v > 25, "palm pixel {v} too dark");
        }
        assert_eq!(f.images[0][0], 0, "corners outside the fisheye circle are black");
    }
    let (lo, hi) = ratios.iter().fold((1.0f64, 0.0f64), |(l, h), r| (l.min(*r), h.max(*r)));
    assert!(object_occlusions > 0, "the knife never hid a landmark");
    assert!(hi - lo > 0.15, "occlusion does not vary: {lo}..{hi}");
}

#[test]
fn bad_session_configs_are_refused_with_the_reason() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let err = SimSession::new(SessionConfig::new(99, 0, 0, 1.0), &rig, &glove).err().unwrap().to_string();
    assert!(err.contains("99"), "{err}");
    let err = SimSession::new(SessionConfig::new(0, 0, 0, -1.0), &rig, &glove).err().unwrap().to_string();
    assert!(err.contains("duration"), "{err}");
    let mut c = SessionConfig::new(0, 0, 0, 1.0);
    c.sensor_dropouts = vec![(12, 0.0, 1.0)];
    let err = SimSession::new(c, &rig, &glove).err().unwrap().to_string();
    assert!(err.contains("sensor 12"), "{err}");
}

#[test]
fn fingers_lift_off_a_held_object_only_while_it_is_manipulated() {
    use avi_ht_sim::motion::Phase;
    use avi_ht_sim::session::SessionError;
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let with_lift = |lift: f64| {
        let mut config = SessionConfig::new(0, 1, 0, 20.0);
        config.finger_lift_rad = lift;
        SimSession::new(config, &rig, &glove)
    };
    let (still, lifting) = (with_lift(0.0).unwrap(), with_lift(0.45).unwrap());
    // Flexion DoFs: thumb CMC flexion, MCP, IP; per long finger MCP, PIP, DIP flexion.
    let flexion: Vec<usize> = [0, 2, 3].into_iter().chain((1..5).flat_map(|f| 4 * f + 1..4 * f + 4)).collect();
    let (mut largest, mut manipulating) = (0.0f64, 0);
    for k in 0..2000 {
        let t = k as f64 * 0.01;
        let (a, b) = (still.motion.state_at(t), lifting.motion.state_at(t));
        assert_eq!((a.world_from_wrist, a.phase), (b.world_from_wrist, b.phase), "only the fingers change");
        if a.phase != Phase::Manipulate {
            assert_eq!(a.angles, b.angles, "{t} s, {:?}: no lift-off without manipulation", a.phase);
            continue;
        }
        manipulating += 1;
        for j in 0..a.angles.len() {
            let lifted = a.angles[j] - b.angles[j];
            if flexion.contains(&j) {
                // One-sided: a finger lifts off the object, never presses into it.
                assert!(lifted >= 0.0, "{t} s, DoF {j}: flexed further by {}", -lifted);
                largest = largest.max(lifted);
            } else {
                assert_eq!(a.angles[j], b.angles[j], "{t} s, DoF {j} is not a flexion");
            }
        }
    }
    assert!(manipulating > 500, "{manipulating}");
    assert!(largest > 0.2, "largest lift-off {largest} rad");
    for bad in [f64::NAN, -0.1, 5.0] {
        assert!(matches!(with_lift(bad), Err(SessionError::BadFingerLift(_))), "{bad}");
    }
}

#[test]
fn distal_joints_flex_apart_from_the_knuckle_unless_set_to_lockstep() {
    use avi_ht_sim::session::{DEFAULT_DISTAL_FLEX_RAD, SessionError};
    // On by default: what the committed models are trained on (docs/simulator.md).
    assert_eq!(SessionConfig::new(3, 2, 0, 20.0).distal_flex_rad, DEFAULT_DISTAL_FLEX_RAD);
    assert!(DEFAULT_DISTAL_FLEX_RAD > 0.0);
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let with_distal = |rad: f64| {
        let mut config = SessionConfig::new(3, 2, 0, 20.0);
        config.distal_flex_rad = rad;
        SimSession::new(config, &rig, &glove)
    };
    let (lockstep, apart) = (with_distal(0.0).unwrap(), with_distal(0.5).unwrap());
    // Distal DoFs: the thumb's IP; per long finger PIP and DIP.
    let distal: Vec<usize> = std::iter::once(3).chain((1..5).flat_map(|f| [4 * f + 2, 4 * f + 3])).collect();
    let mut moved = vec![0.0f64; distal.len()];
    for k in 0..2000 {
        let t = k as f64 * 0.01;
        let (a, b) = (lockstep.motion.state_at(t), apart.motion.state_at(t));
        assert_eq!((a.world_from_wrist, a.phase), (b.world_from_wrist, b.phase), "only the fingers change");
        for j in 0..a.angles.len() {
            match distal.iter().position(|&d| d == j) {
                Some(i) => moved[i] = moved[i].max((a.angles[j] - b.angles[j]).abs()),
                // The MCPs (and everything proximal) stay exactly where the lockstep hand has them.
                None => assert_eq!(a.angles[j], b.angles[j], "{t} s, DoF {j} is not distal"),
            }
        }
    }
    // Every distal joint moves on its own, by a visible amount.
    for (i, &j) in distal.iter().enumerate() {
        assert!(moved[i] > 0.15, "DoF {j} moved at most {} rad", moved[i]);
    }
    for bad in [f64::NAN, -0.1, 1.5] {
        assert!(matches!(with_distal(bad), Err(SessionError::BadDistalFlex(_))), "{bad}");
    }
}

#[test]
fn a_hand_sent_away_leaves_every_view_and_comes_back() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let count = |f: &avi_ht_sim::session::RenderedFrame, visible: bool| -> usize {
        f.truth.views.iter().flat_map(|v| v.visibility).filter(|v| (*v as u8 == 1) != visible).count()
    };
    // Both hands, every subject (their heads pitch differently), a held and a free activity.
    for (subject, activity, side) in [
        (0, 0, avi_ht_core::hand::HandSide::Right),
        (2, 3, avi_ht_core::hand::HandSide::Left),
        (4, 4, avi_ht_core::hand::HandSide::Right),
        (5, 12, avi_ht_core::hand::HandSide::Left),
    ] {
        let mut config = SessionConfig::new(activity, subject, 0, 6.0);
        config.side = side;
        config.hand_away = vec![(2.0, 4.5)];
        let s = SimSession::new(config, &rig, &glove).unwrap();
        let (mut before, mut away, mut after) = (0, 0, 0);
        for t in s.frame_timings() {
            let (e, f) = (t.exposure_s, || s.render_frame(&t));
            if e < 1.9 && t.index % 15 == 0 {
                before += count(&f(), true);
            } else if (2.7..3.8).contains(&e) && t.index % 5 == 0 {
                let frame = f();
                let seen = count(&frame, true);
                assert_eq!(seen, 0, "subject {subject} {side:?}: {seen} landmark views in sight at {e:.2} s");
                away += 1;
            } else if e > 5.0 && t.index % 15 == 0 {
                after += count(&f(), true);
            }
        }
        assert!(away > 5 && before > 0 && after > 0, "subject {subject}: before {before}, away {away}, after {after}");
    }
    // The wrist's path stays smooth: the glove sees a movement, not a jump.
    let mut config = SessionConfig::new(0, 1, 0, 6.0);
    config.hand_away = vec![(2.0, 4.5)];
    let s = SimSession::new(config, &rig, &glove).unwrap();
    let dt = 0.005;
    let speed = |t: f64| {
        let a = s.motion.state_at(t).world_from_wrist.translation;
        let b = s.motion.state_at(t + dt).world_from_wrist.translation;
        (b - a).length() / dt / 1000.0
    };
    let fastest = (0..1200).map(|k| speed(k as f64 * dt)).fold(0.0, f64::max);
    assert!(fastest < 4.0, "the wrist moves at up to {fastest:.1} m/s");
}

#[test]
fn a_hand_away_interval_too_short_to_go_and_come_back_is_refused() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = SessionConfig::new(0, 0, 0, 5.0);
    config.hand_away = vec![(2.0, 2.5)];
    let err = SimSession::new(config, &CameraRig::default_rig(), &glove).err().unwrap().to_string();
    assert!(err.contains("hand away") && err.contains("2..2.5"), "{err}");
}

#[test]
fn a_session_can_start_with_no_hand_in_view() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let mut config = SessionConfig::new(2, 1, 0, 4.0);
    config.hand_away = vec![(0.0, 2.0)];
    let s = SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    let in_sight = |f: &avi_ht_sim::session::RenderedFrame| {
        f.truth.views.iter().flat_map(|v| v.visibility).filter(|v| *v as u8 != 1).count()
    };
    let timings = s.frame_timings();
    let first = s.render_frame(&timings[0]);
    assert_eq!(in_sight(&first), 0, "the first frame shows no hand");
    let late = timings.iter().rev().find(|t| t.exposure_s < 3.5).unwrap();
    assert!(in_sight(&s.render_frame(late)) > 10, "the hand has come back by 3.5 s");
}

#[test]
fn distractors_are_seen_by_the_cameras_and_are_not_the_hand() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let frame_with = |distractors: u32| {
        let mut config = SessionConfig::new(7, 3, 0, 3.0);
        config.hand_away = vec![(0.0, 3.0)]; // only the scene is in view
        config.distractors = distractors;
        let s = SimSession::new(config, &rig, &glove).unwrap();
        let t = s.frame_timings()[90];
        s.render_frame(&t)
    };
    let (plain, busy) = (frame_with(0), frame_with(6));
    let changed: usize = plain
        .images
        .iter()
        .zip(&busy.images)
        .map(|(a, b)| a.iter().zip(b).filter(|(x, y)| (**x as i32 - **y as i32).abs() > 40).count())
        .sum();
    assert!(changed > 2000, "distractors changed {changed} pixels");
    // The ground truth is the hand's alone: the distractors are no landmark.
    assert_eq!(plain.truth.landmarks_in_world, busy.truth.landmarks_in_world);
    let mut config = SessionConfig::new(7, 3, 0, 3.0);
    config.distractors = 7;
    let err = SimSession::new(config, &rig, &glove).err().unwrap().to_string();
    assert!(err.contains("7 distractors") && err.contains("at most 6"), "{err}");
}

// Two hands (`avi_ht_sim::bimanual`).

fn bimanual(name: &str, present: HandsPresent, subject: u32, seconds: f64) -> BimanualSession {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let (index, _) = find_bimanual_activity(name).unwrap();
    let mut config = BimanualConfig::new(index, subject, 0, seconds);
    config.present = present;
    BimanualSession::new(config, &CameraRig::default_rig(), &glove).unwrap()
}

#[test]
fn bimanual_activities_have_unique_names_and_a_role_for_each_hand() {
    let all = bimanual_activities();
    assert!(all.len() >= 6);
    let mut names = bimanual_activity_names();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), all.len());
    // None shares a name with a one-handed activity: a name says how many hands.
    assert!(names.iter().all(|n| !activity_names().contains(n)));
    // Every task has an object to hold or to work on.
    for a in &all {
        assert!(
            HandSide::BOTH
                .iter()
                .any(|&s| a.role(s).activity.held.is_some() || !a.role(s).activity.fixtures.is_empty()),
            "{}",
            a.name
        );
    }
}

#[test]
fn each_glove_of_a_bimanual_session_streams_its_own_hand_with_its_own_serial_and_clock() {
    let s = bimanual("bimanual_twisting_bottle_cap", HandsPresent::Both, 1, 3.0);
    let [left, right] = &s.hands;
    let (li, ri) = (left.device_info(), right.device_info());
    assert_eq!((li.side, ri.side), (GloveSide::Left, GloveSide::Right));
    assert_ne!(li.serial, ri.serial, "two gloves of one session share a serial");
    // One host clock, two device clocks.
    assert_eq!(left.clock.host_start_ns, right.clock.host_start_ns);
    assert_ne!(left.clock.device_start_us, right.clock.device_start_us);
    for hand in [left, right] {
        // Each glove's bytes decode to its own hand's true motion (the other hand moves apart).
        let (reports, _) = hand.glove_reports();
        let scales = ImuScales::new(&hand.device_info(), &hand.glove);
        let mut reassembler = Reassembler::new();
        let other = if hand.config.side == HandSide::Left { right } else { left };
        let (mut own_err, mut other_err, mut n) = (0.0, 0.0, 0);
        for r in &reports {
            let Some(sample) = reassembler.push(&r.bytes, r.host_receive_ns) else { continue };
            let t = hand.clock.sample_time(sample.sample.sequence as u64, 5000);
            let measured = scales.convert(&sample, 0).accel[0].as_dvec3();
            own_err += (measured - true_imu(&hand.motion, &hand.glove, t)[0].specific_force).length();
            other_err += (measured - true_imu(&other.motion, &other.glove, t)[0].specific_force).length();
            n += 1;
        }
        assert!(n > 550, "{:?}: {n} samples", hand.config.side);
        let (own, other) = (own_err / n as f64, other_err / n as f64);
        assert!(
            own < 0.6 && other > 2.0 * own,
            "{:?}: {own:.2} m/s2 off its hand, {other:.2} off the other",
            hand.config.side
        );
    }
}

#[test]
fn one_hand_alone_at_a_bimanual_task_moves_as_it_does_beside_the_other() {
    let both = bimanual("bimanual_opening_jar", HandsPresent::Both, 2, 2.0);
    let alone = bimanual("bimanual_opening_jar", HandsPresent::Only(HandSide::Left), 2, 2.0);
    assert_eq!(alone.config.present_sides(), vec![HandSide::Left]);
    let timings = both.frame_timings();
    assert_eq!(timings.len(), alone.frame_timings().len());
    let head = |s: &BimanualSession| s.head_poses().iter().map(|p| (p.arrival_ns, p.pose.encode())).collect::<Vec<_>>();
    assert_eq!(head(&both), head(&alone), "the head is the scene's, not a hand's");
    let glove =
        |s: &BimanualSession| s.hand(HandSide::Left).glove_reports().0.iter().map(|r| r.bytes).collect::<Vec<_>>();
    assert_eq!(glove(&both), glove(&alone));
    let t = timings[60];
    let (b, a) = (both.render_frame(&t), alone.render_frame(&t));
    assert_eq!((b.hands.len(), a.hands.len()), (2, 1));
    assert_eq!((b.hands[0].phase, b.hands[1].landmarks_in_world), (b.hands[0].phase, a.hands[0].landmarks_in_world));
    assert_eq!(b.hands[1].angles, a.hands[0].angles);
    assert_ne!(b.images, a.images, "the right hand is in one picture and not the other");
}

#[test]
fn the_other_hand_occludes_landmarks_it_is_in_front_of() {
    // A landmark is "occluded by the hand" more often with the other hand in the scene: on some
    // frames the other hand is the first thing in front of a landmark that, with it gone, is
    // seen or hidden by an object.
    for name in ["bimanual_opening_jar", "bimanual_peeling_fruit"] {
        let both = bimanual(name, HandsPresent::Both, 3, 6.0);
        let alone = bimanual(name, HandsPresent::Only(HandSide::Left), 3, 6.0);
        let by_hand = |f: &avi_ht_sim::session::FrameTruth| {
            f.views.iter().flat_map(|v| v.visibility).filter(|v| matches!(v, Visibility::OccludedByHand)).count()
        };
        let (mut with, mut without, mut hidden_by_other) = (0, 0, 0);
        for t in both.frame_timings().iter().step_by(12) {
            let (b, a) = (both.render_frame(t), alone.render_frame(t));
            let (left_with, left_alone) = (&b.hands[1], &a.hands[0]);
            with += by_hand(left_with);
            without += by_hand(left_alone);
            for (vb, va) in left_with.views.iter().zip(&left_alone.views) {
                hidden_by_other += vb
                    .visibility
                    .iter()
                    .zip(&va.visibility)
                    .filter(|(x, y)| {
                        matches!(x, Visibility::OccludedByHand) && !matches!(y, Visibility::OccludedByHand)
                    })
                    .count();
            }
        }
        assert!(
            with > without && hidden_by_other > 0,
            "{name}: {with} occluded by a hand with both, {without} alone, {hidden_by_other} by the other"
        );
    }
}

#[test]
fn both_hands_sent_away_leave_every_view() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let (index, _) = find_bimanual_activity("bimanual_typing").unwrap();
    let mut config = BimanualConfig::new(index, 4, 0, 5.0);
    for side in HandSide::BOTH {
        config.hand_mut(side).hand_away = vec![(1.0, 4.0)];
    }
    let s = BimanualSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
    let seen = |f: &avi_ht_sim::bimanual::BimanualFrame| {
        f.hands.iter().flat_map(|h| &h.views).flat_map(|v| v.visibility).filter(|v| *v as u8 != 1).count()
    };
    let timings = s.frame_timings();
    let at = |sec: f64| timings.iter().find(|t| t.exposure_s >= sec).unwrap();
    assert!(seen(&s.render_frame(at(0.5))) > 20);
    for sec in [2.0, 2.5, 3.0] {
        assert_eq!(seen(&s.render_frame(at(sec))), 0, "a hand is in view at {sec} s");
    }
}

#[test]
fn bad_bimanual_configs_are_refused_with_the_reason() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let rig = CameraRig::default_rig();
    let refused = |config: BimanualConfig| BimanualSession::new(config, &rig, &glove).err().unwrap().to_string();
    let err = refused(BimanualConfig::new(99, 0, 0, 1.0));
    assert!(err.contains("bimanual activity index 99"), "{err}");
    let mut c = BimanualConfig::new(0, 0, 0, 1.0);
    c.hand_mut(HandSide::Left).subject = 3;
    let err = refused(c);
    assert!(err.contains("subjects differ") && err.contains("3 for the left"), "{err}");
    let mut c = BimanualConfig::new(0, 0, 0, 1.0);
    c.hand_mut(HandSide::Left).distractors = 2;
    let err = refused(c);
    assert!(err.contains("distractors") && err.contains("right hand's settings"), "{err}");
    let mut c = BimanualConfig::new(0, 0, 0, 1.0);
    c.hand_mut(HandSide::Left).sensor_dropouts = vec![(12, 0.0, 0.5)];
    let err = refused(c);
    assert!(err.contains("left hand") && err.contains("sensor 12"), "{err}");
}
