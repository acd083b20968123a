//! `avi-ht-watch`: prints a hand's poses as they arrive:
//! `cargo run --release -p avi-ht-client --bin avi-ht-watch -- <left|right> [--prefix P]
//! [--count N] [--idle-timeout S] [--poll-hz HZ]` (the Python package's `avi-ht-watch` takes the
//! same arguments).
//! Sleeps on the daemon's event between poses (no busy polling); with `--poll-hz` it reads the
//! newest pose at that rate instead, as a render loop does, and ends with how old the poses
//! were when read.

use std::time::{Duration, Instant};

use avi_ht_client::{DEFAULT_PREFIX, FusionMode, Hand, HandPose, PoseSubscriber, landmark, monotonic_ns, status};
use clap::{Parser, ValueEnum};

#[derive(Clone, Copy, ValueEnum)]
enum Side {
    Left,
    Right,
}

#[derive(Parser)]
#[command(about = "Print AVI-HT hand poses as they arrive.")]
struct Args {
    hand: Side,
    /// The daemon's [publish] service_prefix.
    #[arg(long, default_value = DEFAULT_PREFIX)]
    prefix: String,
    /// Stop after this many poses.
    #[arg(long)]
    count: Option<u64>,
    /// Stop after this many seconds without a pose.
    #[arg(long, default_value_t = 10.0)]
    idle_timeout: f64,
    /// Read the newest pose (`latest()`) this many times a second, as a render loop does,
    /// instead of waiting for each; ends with a summary of the poses' ages when read.
    #[arg(long)]
    poll_hz: Option<f64>,
}

const FLAGS: [(u32, &str); 9] = [
    (status::HAND_PRESENT, "hand"),
    (status::WRIST_VALID, "wrist"),
    (status::FINGERS_VALID, "fingers"),
    (status::GLOVE_MISSING, "no-glove"),
    (status::LEFT_CAMERA_MISSING, "no-left-cam"),
    (status::RIGHT_CAMERA_MISSING, "no-right-cam"),
    (status::DEGRADED, "degraded"),
    (status::REACQUIRING, "acquiring"),
    (status::HEAD_GRAVITY_MISSING, "no-head-gravity"),
];

fn print_pose(p: &HandPose) {
    let latency_us = (p.publish_time_ns.saturating_sub(p.capture_time_ns)) as f64 / 1e3;
    let mode = p.mode().map_or("?", FusionMode::name);
    let flags: Vec<&str> = FLAGS.iter().filter(|(bit, _)| p.status & bit != 0).map(|(_, name)| *name).collect();
    let [x, y, z] = p.wrist_position_mm;
    let tip = p.landmarks_mm[landmark::INDEX_TIP];
    println!(
        "#{:<5} {mode:<6} wrist ({x:7.1} {y:7.1} {z:7.1}) mm  index tip ({:7.1} {:7.1} {:7.1})  capture->publish {latency_us:6.0} us  confidence {:.2} [{}]",
        p.sequence,
        tip[0],
        tip[1],
        tip[2],
        p.hand_present,
        flags.join(" ")
    );
}

/// p50 / p99 / max of `v` (ms), sorted in place.
fn spread(v: &mut [f64]) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    format!("p50 {:.1} / p99 {:.1} / max {:.1} ms", at(0.5), at(0.99), v[v.len() - 1])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // iceoryx2 logs at info to stdout; only its errors concern someone watching poses.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args = Args::parse();
    let hand = match args.hand {
        Side::Left => Hand::Left,
        Side::Right => Hand::Right,
    };
    let poses = PoseSubscriber::open(&args.prefix, hand)?;
    eprintln!("waiting for {} hand poses on {}", hand.name(), avi_ht_client::pose_service_name(&args.prefix, hand));
    let idle_timeout = Duration::from_secs_f64(args.idle_timeout);
    let mut received = 0u64;
    let mut last_pose = Instant::now();
    let (mut reads, mut skipped, mut publish_to_read, mut capture_to_read) = (0u64, 0u64, Vec::new(), Vec::new());
    let period = args.poll_hz.map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut next_read = Instant::now();
    while args.count.is_none_or(|c| received < c) && last_pose.elapsed() < idle_timeout {
        let pose = match period {
            None => poses.wait(Duration::from_millis(200))?,
            Some(period) => {
                next_read += period;
                std::thread::sleep(next_read.saturating_duration_since(Instant::now()));
                reads += 1;
                poses.latest()?.map(|l| {
                    let now = monotonic_ns();
                    skipped += l.skipped;
                    publish_to_read.push(now.saturating_sub(l.pose.publish_time_ns) as f64 / 1e6);
                    capture_to_read.push(now.saturating_sub(l.pose.capture_time_ns) as f64 / 1e6);
                    l.pose
                })
            }
        };
        if let Some(p) = pose {
            last_pose = Instant::now();
            received += 1;
            print_pose(&p);
        }
    }
    if last_pose.elapsed() >= idle_timeout {
        eprintln!("no pose for {:.0} s", args.idle_timeout);
    }
    if let Some(hz) = args.poll_hz {
        println!(
            "summary: {reads} reads at {hz} Hz, {received} new poses ({skipped} skipped), publish->read {}, capture->read {}",
            spread(&mut publish_to_read),
            spread(&mut capture_to_read)
        );
    }
    Ok(())
}
