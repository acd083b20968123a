//! `avi-ht-watch`: prints a hand's poses, or both hands', as they arrive:
//! `cargo run --release -p avi-ht-client --bin avi-ht-watch -- <left|right|both> [--prefix P]
//! [--count N] [--idle-timeout S] [--poll-hz HZ]` (the Python package's `avi-ht-watch` takes the
//! same arguments).
//! Sleeps on the daemon's event between poses (no busy polling; with both hands, on the left
//! hand's event for at most 5 ms, then both services are drained); with `--poll-hz` it reads the
//! newest pose of each hand at that rate instead, as a render loop does, and ends with how old
//! the poses were when read.

use std::time::{Duration, Instant};

use avi_ht_client::{DEFAULT_PREFIX, FusionMode, Hand, HandPose, PoseSubscriber, landmark, monotonic_ns, status};
use clap::{Parser, ValueEnum};

#[derive(Clone, Copy, ValueEnum)]
enum Side {
    Left,
    Right,
    /// Both hands (a daemon with `hand = "both"`), each line starting with its hand.
    Both,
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

fn print_pose(p: &HandPose, with_side: bool) {
    let latency_us = (p.publish_time_ns.saturating_sub(p.capture_time_ns)) as f64 / 1e3;
    let mode = p.mode().map_or("?", FusionMode::name);
    let flags: Vec<&str> = FLAGS.iter().filter(|(bit, _)| p.status & bit != 0).map(|(_, name)| *name).collect();
    let [x, y, z] = p.wrist_position_mm;
    let tip = p.landmarks_mm[landmark::INDEX_TIP];
    let side = match (with_side, p.hand_side) {
        (false, _) => "",
        (true, 0) => "left  ",
        (true, _) => "right ",
    };
    println!(
        "{side}#{:<5} {mode:<6} wrist ({x:7.1} {y:7.1} {z:7.1}) mm  index tip ({:7.1} {:7.1} {:7.1})  capture->publish {latency_us:6.0} us  confidence {:.2} [{}]",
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
    let hands = match args.hand {
        Side::Left => vec![Hand::Left],
        Side::Right => vec![Hand::Right],
        Side::Both => vec![Hand::Left, Hand::Right],
    };
    let with_side = hands.len() > 1;
    let subscribers = hands.iter().map(|h| PoseSubscriber::open(&args.prefix, *h)).collect::<Result<Vec<_>, _>>()?;
    for hand in &hands {
        eprintln!(
            "waiting for {} hand poses on {}",
            hand.name(),
            avi_ht_client::pose_service_name(&args.prefix, *hand)
        );
    }
    let idle_timeout = Duration::from_secs_f64(args.idle_timeout);
    let mut received = 0u64;
    let mut last_pose = Instant::now();
    let (mut reads, mut skipped, mut publish_to_read, mut capture_to_read) = (0u64, 0u64, Vec::new(), Vec::new());
    let period = args.poll_hz.map(|hz| Duration::from_secs_f64(1.0 / hz));
    let mut next_read = Instant::now();
    let mut arrived = Vec::with_capacity(2 * subscribers.len());
    while args.count.is_none_or(|c| received < c) && last_pose.elapsed() < idle_timeout {
        arrived.clear();
        match period {
            None if subscribers.len() == 1 => arrived.extend(subscribers[0].wait(Duration::from_millis(200))?),
            None => {
                // Woken by the left hand's event (a daemon tracking both publishes both every
                // frame), or after 5 ms for a right hand published alone.
                arrived.extend(subscribers[0].wait(Duration::from_millis(5))?);
                for s in &subscribers {
                    while let Some(p) = s.try_receive()? {
                        arrived.push(p);
                    }
                }
            }
            Some(period) => {
                next_read += period;
                std::thread::sleep(next_read.saturating_duration_since(Instant::now()));
                reads += 1;
                for s in &subscribers {
                    if let Some(l) = s.latest()? {
                        let now = monotonic_ns();
                        skipped += l.skipped;
                        publish_to_read.push(now.saturating_sub(l.pose.publish_time_ns) as f64 / 1e6);
                        capture_to_read.push(now.saturating_sub(l.pose.capture_time_ns) as f64 / 1e6);
                        arrived.push(l.pose);
                    }
                }
            }
        }
        for p in &arrived {
            if args.count.is_some_and(|c| received >= c) {
                break;
            }
            last_pose = Instant::now();
            received += 1;
            print_pose(p, with_side);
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
