//! Prints a hand's poses as they arrive:
//! `cargo run -p avi-ht-client --example watch -- <left|right> [--prefix P] [--count N]`
//! (the same arguments as `client/python/avi_ht_pose.py`). Sleeps on the daemon's event between
//! poses (no busy polling).

use std::time::Duration;

use avi_ht_client::{DEFAULT_PREFIX, FusionMode, Hand, PoseSubscriber, status};

const USAGE: &str = "usage: watch <left|right> [--prefix PREFIX] [--count N]";

/// (hand, prefix, count) from the command line, or the message to print and exit with.
fn parse(args: &[String]) -> Result<(Hand, String, Option<u64>), String> {
    let (mut hand, mut prefix, mut count) = (None, DEFAULT_PREFIX.to_string(), None);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "-h" | "--help" => return Err(USAGE.into()),
            "left" if hand.is_none() => hand = Some(Hand::Left),
            "right" if hand.is_none() => hand = Some(Hand::Right),
            "--prefix" => prefix = it.next().ok_or(format!("--prefix needs a value\n{USAGE}"))?.clone(),
            "--count" => {
                let n = it.next().ok_or(format!("--count needs a value\n{USAGE}"))?;
                count = Some(n.parse().map_err(|_| format!("--count {n:?} is not a number\n{USAGE}"))?);
            }
            other => return Err(format!("unexpected argument {other:?} (the hand is left or right)\n{USAGE}")),
        }
    }
    Ok((hand.ok_or(format!("which hand?\n{USAGE}"))?, prefix, count))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // iceoryx2 logs at info to stdout; only its errors concern someone watching poses.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (hand, prefix, count) = match parse(&args) {
        Ok(parsed) => parsed,
        Err(message) => {
            eprintln!("{message}");
            std::process::exit(if args.iter().any(|a| a == "-h" || a == "--help") { 0 } else { 2 });
        }
    };
    let prefix = prefix.as_str();
    let poses = PoseSubscriber::open(prefix, hand)?;
    eprintln!("waiting for {} hand poses on avi-ht/{prefix}/{}/pose", hand.name(), hand.name());
    let mut received = 0u64;
    let mut idle = Duration::ZERO;
    while count.is_none_or(|c| received < c) {
        let Some(p) = poses.wait(Duration::from_millis(200))? else {
            idle += Duration::from_millis(200);
            if idle >= Duration::from_secs(10) {
                eprintln!("no pose for 10 s");
                break;
            }
            continue;
        };
        idle = Duration::ZERO;
        received += 1;
        let latency_us = (p.publish_time_ns.saturating_sub(p.capture_time_ns)) as f64 / 1e3;
        let mode = p.mode().map_or("?", FusionMode::name);
        let flags: Vec<&str> = [
            (status::HAND_PRESENT, "hand"),
            (status::WRIST_VALID, "wrist"),
            (status::FINGERS_VALID, "fingers"),
            (status::GLOVE_MISSING, "no-glove"),
            (status::LEFT_CAMERA_MISSING, "no-left-cam"),
            (status::RIGHT_CAMERA_MISSING, "no-right-cam"),
            (status::DEGRADED, "degraded"),
            (status::REACQUIRING, "acquiring"),
            (status::HEAD_GRAVITY_MISSING, "no-head-gravity"),
        ]
        .iter()
        .filter(|(bit, _)| p.status & bit != 0)
        .map(|(_, name)| *name)
        .collect();
        let [x, y, z] = p.wrist_position_mm;
        let index_tip = p.landmarks_mm[avi_ht_client::landmark::INDEX_TIP];
        println!(
            "#{:<5} {:<6} wrist ({x:7.1} {y:7.1} {z:7.1}) mm  index tip ({:7.1} {:7.1} {:7.1})  capture->publish {latency_us:6.0} us  confidence {:.2} [{}]",
            p.sequence,
            mode,
            index_tip[0],
            index_tip[1],
            index_tip[2],
            p.hand_present,
            flags.join(" ")
        );
    }
    Ok(())
}
