//! One recording through the daemon: `daemon::run_replay` (what `avi-htd` runs on a replay:
//! replay source -> parsers -> rings -> features -> crops -> ONNX Runtime -> iceoryx2
//! publisher, plus the caller's `ReplayExtras`) at the fast, lossless pace, and a subscriber on
//! the caller's thread that keeps every pose it receives.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use avi_ht_client::{Hand, HandPose, PoseSubscriber};

use crate::bench::{BenchInference, BenchReplay, daemon_config};
use avi_htd::daemon::{Config, ReplayExtras, RunReport};

#[derive(Debug, thiserror::Error)]
pub enum DaemonRunError {
    #[error("daemon config: {0}")]
    Config(String),
    #[error("subscriber: {0}")]
    Subscribe(#[from] avi_ht_client::ServiceError),
    #[error("the daemon stopped: {0}")]
    Daemon(#[from] avi_htd::daemon::DaemonError),
    #[error("the daemon thread panicked")]
    Panicked,
    #[error("cannot start the daemon thread: {0}")]
    Spawn(std::io::Error),
}

/// What one replay through the daemon gave.
pub struct DaemonRun {
    /// Every pose the subscriber received, in order.
    pub poses: Vec<HandPose>,
    pub report: RunReport,
    /// Poses the subscriber missed (sequence jumps: its buffer overflowed).
    pub sequence_gaps: u64,
    /// Start of the daemon (model loading included) to its last pose.
    pub wall_s: f64,
}

/// `text` (a daemon config) with `section.key = value` settings replaced or added.
pub fn with_overrides(text: &str, overrides: &[(String, String)]) -> Result<String, DaemonRunError> {
    let bad = |m: String| DaemonRunError::Config(m);
    let mut table: toml::Table = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    for (key, value) in overrides {
        let parsed: toml::Table =
            toml::from_str(&format!("v = {value}")).map_err(|e| bad(format!("`{key}` = {value}: {e}")))?;
        let value = parsed.get("v").cloned().ok_or_else(|| bad(format!("`{key}`: no value")))?;
        let mut parts: Vec<&str> = key.split('.').collect();
        let leaf = parts.pop().filter(|l| !l.is_empty()).ok_or_else(|| bad(format!("`{key}`: not a setting")))?;
        let mut at = &mut table;
        for part in parts {
            at = at
                .entry(part)
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| bad(format!("`{key}`: `{part}` is not a section")))?;
        }
        at.insert(leaf.to_string(), value);
    }
    toml::to_string(&table).map_err(|e| bad(e.to_string()))
}

/// Replays `recording` through the daemon in `mode` with the models in `models`, publishing on
/// `avi-ht/<prefix>/right/pose`. `overrides` are config settings `section.key = TOML value`
/// (`docs/daemon.md`), applied on top; `extras` what a replay may add (faults, truth crops).
pub fn replay_through_daemon(
    recording: &Path,
    models: &Path,
    mode: &str,
    prefix: &str,
    overrides: &[(String, String)],
    extras: ReplayExtras,
) -> Result<DaemonRun, DaemonRunError> {
    replay_hand_through_daemon(recording, models, mode, Hand::Right, prefix, overrides, extras)
}

/// `replay_through_daemon` for the hand `hand` (a one-hand recording of it, or that hand of a
/// two-hand one), publishing on `avi-ht/<prefix>/<hand>/pose`.
pub fn replay_hand_through_daemon(
    recording: &Path,
    models: &Path,
    mode: &str,
    hand: Hand,
    prefix: &str,
    overrides: &[(String, String)],
    extras: ReplayExtras,
) -> Result<DaemonRun, DaemonRunError> {
    let text = daemon_config(
        recording,
        models,
        hand,
        mode,
        "fast",
        BenchReplay { loops: 1, glove_rate_poses: false },
        BenchInference { intra_threads: 1, spinning: false },
    );
    let text = with_overrides(&text, overrides)?;
    let mut config =
        Config::from_toml(&text, "avi-ht eval", Path::new(".")).map_err(|e| DaemonRunError::Config(e.to_string()))?;
    config.publish.service_prefix = prefix.to_string();
    config.revalidate("avi-ht eval").map_err(|e| DaemonRunError::Config(e.to_string()))?;

    // Subscribed before the daemon starts, so that no pose goes unseen.
    let subscriber = PoseSubscriber::open(prefix, hand)?;
    let stop = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let daemon = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("avi-ht-eval-daemon".into())
            .spawn(move || avi_htd::daemon::run_replay(&config, extras, stop, || {}))
            .map_err(DaemonRunError::Spawn)?
    };
    let mut poses: Vec<HandPose> = Vec::with_capacity(4096);
    let mut gaps = 0u64;
    let mut keep = |p: HandPose, poses: &mut Vec<HandPose>| {
        if let Some(last) = poses.last() {
            gaps += p.sequence.saturating_sub(last.sequence + 1);
        }
        poses.push(p);
    };
    // Sleeping on the daemon's event leaves both cores to the daemon; the subscriber's buffer
    // (8 poses) is far more than the wake-up takes.
    while !daemon.is_finished() {
        if let Some(p) = subscriber.wait(Duration::from_millis(20))? {
            keep(p, &mut poses);
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    while let Some(p) = subscriber.try_receive()? {
        keep(p, &mut poses);
    }
    let report = daemon.join().map_err(|_| DaemonRunError::Panicked)??;
    Ok(DaemonRun { poses, report, sequence_gaps: gaps, wall_s })
}

/// Replays `recording` through the daemon with `hand = "both"` (`docs/daemon.md`, "Two hands")
/// and keeps both hands' poses: one `DaemonRun` per hand, left first, each with the run's report
/// holding that hand's counts in `fusion`.
pub fn replay_both_hands_through_daemon(
    recording: &Path,
    models: &Path,
    mode: &str,
    prefix: &str,
    overrides: &[(String, String)],
) -> Result<[DaemonRun; 2], DaemonRunError> {
    let text = daemon_config(
        recording,
        models,
        Hand::Right,
        mode,
        "fast",
        BenchReplay { loops: 1, glove_rate_poses: false },
        BenchInference { intra_threads: 1, spinning: false },
    );
    let mut overrides = overrides.to_vec();
    overrides.push(("hand".into(), "\"both\"".into()));
    let text = with_overrides(&text, &overrides)?;
    let mut config =
        Config::from_toml(&text, "avi-ht eval", Path::new(".")).map_err(|e| DaemonRunError::Config(e.to_string()))?;
    config.publish.service_prefix = prefix.to_string();
    config.revalidate("avi-ht eval").map_err(|e| DaemonRunError::Config(e.to_string()))?;
    let subscribers = [PoseSubscriber::open(prefix, Hand::Left)?, PoseSubscriber::open(prefix, Hand::Right)?];
    let stop = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let daemon = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("avi-ht-eval-daemon".into())
            .spawn(move || avi_htd::daemon::run_replay(&config, ReplayExtras::default(), stop, || {}))
            .map_err(DaemonRunError::Spawn)?
    };
    let mut poses: [Vec<HandPose>; 2] = [Vec::with_capacity(4096), Vec::with_capacity(4096)];
    let mut gaps = [0u64; 2];
    let mut drain = |poses: &mut [Vec<HandPose>; 2], first: Option<HandPose>| -> Result<(), DaemonRunError> {
        let mut keep = |k: usize, p: HandPose| {
            if let Some(last) = poses[k].last() {
                gaps[k] += p.sequence.saturating_sub(last.sequence + 1);
            }
            poses[k].push(p);
        };
        if let Some(p) = first {
            keep(0, p);
        }
        for (k, s) in subscribers.iter().enumerate() {
            while let Some(p) = s.try_receive()? {
                keep(k, p);
            }
        }
        Ok(())
    };
    // Woken by the left hand's poses (every frame publishes both), then both drained.
    while !daemon.is_finished() {
        let first = subscribers[0].wait(Duration::from_millis(5))?;
        drain(&mut poses, first)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    drain(&mut poses, None)?;
    let report = daemon.join().map_err(|_| DaemonRunError::Panicked)??;
    let [left, right] = poses;
    let mut right_report = report.clone();
    if let Some(other) = &report.other_hand {
        right_report.fusion = other.fusion.clone();
    }
    Ok([
        DaemonRun { poses: left, report, sequence_gaps: gaps[0], wall_s },
        DaemonRun { poses: right, report: right_report, sequence_gaps: gaps[1], wall_s },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_and_add_settings_and_name_bad_ones() {
        let base = "mode = \"vision\"\n[inference]\nintra_threads = 1\n";
        let set = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let text = with_overrides(base, &set("inference.intra_threads", "2")).unwrap();
        let t: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(t["inference"]["intra_threads"].as_integer(), Some(2));
        let text = with_overrides(base, &set("tracking.max_wrist_distance_mm", "900.0")).unwrap();
        let t: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(t["tracking"]["max_wrist_distance_mm"].as_float(), Some(900.0));
        assert_eq!(t["mode"].as_str(), Some("vision"));
        let err = with_overrides(base, &set("mode.x", "1")).unwrap_err().to_string();
        assert!(err.contains("`mode.x`") && err.contains("`mode` is not a section"), "{err}");
        let err = with_overrides(base, &set("tracking.max_wrist_distance_mm", "forty")).unwrap_err().to_string();
        assert!(err.contains("`tracking.max_wrist_distance_mm` = forty"), "{err}");
    }
}
