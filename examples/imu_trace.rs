//! Writes simulated glove IMU traces with our orientation filter's gravity estimate and the true
//! gravity, one `.npz` per session, for comparing filters (`scripts/compare-gravity`):
//! `cargo run --release --example imu_trace -- OUT_DIR`.
//!
//! Arrays: `t_s` (N), `accel_mps2` and `gyro_radps` (N, 12, 3: what the glove reads, sensor
//! axes, after unit conversion), `ours` (N, 12, 3: `ImuFeatureBuilder`'s gravity direction,
//! the code the daemon and the dataset run), `truth` (N, 12, 3: true gravity direction in the
//! sensor frame), `valid` (N, 12), `rate_hz` (1).

use std::path::PathBuf;

use avi_ht_core::camera::CameraRig;
use avi_ht_core::features::{ImuFeatureBuilder, ImuScales, ImuStream};
use avi_ht_core::glove::{GloveCalibration, NUM_SENSORS};
use avi_ht_core::hand::{HandSide, default_left_hand};
use avi_ht_sim::activities::activities;
use avi_ht_sim::imu::{GRAVITY_IN_WORLD, sensor_poses};
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::dataset::SIM_GLOVE_FIXED_LATENCY_NS;
use avi_ht_tools::npz::NpzWriter;

/// (activity, subject, side, seconds): one of each kind of manipulation, both hands.
const SESSIONS: [(usize, u32, HandSide, f64); 6] = [
    (0, 5, HandSide::Right, 30.0),
    (4, 5, HandSide::Left, 30.0),
    (9, 5, HandSide::Right, 30.0),
    (12, 5, HandSide::Right, 30.0),
    (15, 5, HandSide::Left, 30.0),
    (17, 5, HandSide::Right, 30.0),
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "out/gravity".into()));
    std::fs::create_dir_all(&out)?;
    let glove = GloveCalibration::default_for(&default_left_hand());
    let names = activities();
    for (activity, subject, side, seconds) in SESSIONS {
        let mut config = SessionConfig::new(activity, subject, 0, seconds);
        config.side = side;
        let s = SimSession::new(config, &CameraRig::default_rig(), &glove)?;
        let (reports, _) = s.glove_reports();
        let mut stream = ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), SIM_GLOVE_FIXED_LATENCY_NS);
        let mut builder = ImuFeatureBuilder::new(&s.glove, side);
        let (mut t_s, mut accel, mut gyro, mut ours, mut truth, mut valid) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut first_sequence = None;
        for r in &reports {
            let Some(sample) = stream.push_report(&r.bytes, r.host_receive_ns) else { continue };
            builder.push(&sample);
            let k = sample.sequence - *first_sequence.get_or_insert(sample.sequence);
            let t = s.clock.sample_time(k, 5000);
            let poses = sensor_poses(&s.motion, &s.glove, t);
            let estimate = builder.newest_gravity_in_sensors();
            t_s.push(t);
            for i in 0..NUM_SENSORS {
                accel.extend(sample.accel[i].to_array());
                gyro.extend(sample.gyro[i].to_array());
                ours.extend(estimate[i].to_array());
                let g = poses[i].matrix3.transpose() * GRAVITY_IN_WORLD.normalize();
                truth.extend(g.as_vec3().to_array());
                valid.push(u8::from(sample.valid_mask & (1 << i) != 0));
            }
        }
        let n = t_s.len();
        let name = format!("{}_{:?}", names[activity].name, side).to_lowercase();
        let path = out.join(format!("{name}.npz"));
        let mut npz = NpzWriter::create(&path)?;
        npz.add("t_s", &[n], &t_s)?;
        npz.add("accel_mps2", &[n, NUM_SENSORS, 3], &accel)?;
        npz.add("gyro_radps", &[n, NUM_SENSORS, 3], &gyro)?;
        npz.add("ours", &[n, NUM_SENSORS, 3], &ours)?;
        npz.add("truth", &[n, NUM_SENSORS, 3], &truth)?;
        npz.add("valid", &[n, NUM_SENSORS], &valid)?;
        npz.add("rate_hz", &[1], &[s.config.imu.rate_hz])?;
        npz.finish()?;
        println!("wrote {} ({n} samples)", path.display());
    }
    Ok(())
}
