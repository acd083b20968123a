//! `avi-htd`: the hand-tracking daemon. Reads the glove and the cameras (or replays a
//! recording), tracks, and publishes poses over iceoryx2. Config: `docs/daemon.md`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Parser;

use avi_htd::daemon::{self, Config};

#[derive(Parser)]
#[command(name = "avi-htd", version, about = "AVI-HT hand-tracking daemon")]
struct Args {
    /// The TOML config (docs/daemon.md).
    #[arg(long, short)]
    config: PathBuf,
    /// Replay this recording instead of the config's source.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Replay pacing: realtime or fast (lossless, as fast as tracking goes).
    #[arg(long)]
    pace: Option<String>,
    /// Fusion mode: avi-ht, vision, imu or ekf.
    #[arg(long)]
    mode: Option<String>,
    /// The hand to track: left, right or both (docs/daemon.md, "Two hands").
    #[arg(long)]
    hand: Option<String>,
    /// Service prefix (services are avi-ht/<prefix>/<hand>/pose).
    #[arg(long)]
    service_prefix: Option<String>,
    /// Write the run's counters as JSON here at exit.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Record the live devices' data and the published poses into this MCAP file (replayable
    /// with --replay; docs/recording.md).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Stop recording after this many MiB (the daemon goes on tracking).
    #[arg(long, value_name = "MIB")]
    record_max_mib: Option<u64>,
    /// Stop after this many seconds, as on SIGTERM (the report written, a recording finished):
    /// `--record still.mcap --duration 10` for the gyro-bias step (deploy/README.md).
    #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
    duration: Option<f64>,
    /// Publish the tracked camera frames this many times a second for a live view (`avi-ht
    /// viewer`; docs/foxglove.md, "Live view").
    #[arg(long, value_name = "HZ")]
    camera_preview_hz: Option<f64>,
    /// With --record: record the devices only, without tracking (no model is loaded, nothing is
    /// published): the gyro-bias step, a recording for a bug report. `avi-ht record` runs this.
    #[arg(long, requires = "record")]
    no_tracking: bool,
    /// Check the config and the models, then exit.
    #[arg(long)]
    check: bool,
}

#[derive(Debug, thiserror::Error)]
#[error("`{0}` is not a number of seconds above 0 (and at most 10^7)")]
struct NotSeconds(String);

fn positive_seconds(text: &str) -> Result<f64, NotSeconds> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s <= 1e7 => Ok(s),
        _ => Err(NotSeconds(text.to_string())),
    }
}

static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,ort=warn".into()),
        )
        .with_writer(std::io::stderr)
        // Colour only on a terminal: under systemd stderr is the journal, where escape codes
        // would be stored as text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    // iceoryx2 has its own logger (stdout, info); its warnings and errors are what matter here.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let args = Args::parse();
    let mut config = Config::load(&args.config)?;
    // Command-line overrides are applied, then the whole config is validated again.
    let mut overridden = false;
    let cwd = std::env::current_dir()?;
    if let Some(r) = &args.replay {
        config.source.kind = daemon::SourceKind::Replay;
        config.source.recording = Some(cwd.join(r));
        overridden = true;
    }
    if let Some(p) = &args.pace {
        config.source.pace = p.parse()?;
        overridden = true;
    }
    if let Some(m) = &args.mode {
        config.mode = daemon::config::parse_mode(m)?;
        overridden = true;
    }
    if let Some(h) = &args.hand {
        config.hand = daemon::config::parse_hands(h)?;
        overridden = true;
    }
    if let Some(p) = &args.service_prefix {
        config.publish.service_prefix = p.clone();
        overridden = true;
    }
    if let Some(r) = &args.record {
        config.record.path = Some(cwd.join(r));
        overridden = true;
    }
    if let Some(m) = args.record_max_mib {
        config.record.max_mib = m;
        overridden = true;
    }
    if let Some(hz) = args.camera_preview_hz {
        config.publish.camera_preview_hz = hz;
        overridden = true;
    }
    if overridden {
        config.revalidate(&args.config.display().to_string())?;
    }
    if args.check {
        let report = daemon::check(&config)?;
        println!(
            "{}: OK ({}); memory: {:.0} MiB resident with the models loaded, {:.1} MiB of rings at start",
            args.config.display(),
            report.checked.join(", "),
            report.loaded_mib,
            report.rings_mib
        );
        return Ok(());
    }
    // SAFETY: installing an async-signal-safe handler (it only stores an atomic).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        // The terminal that started it went away: stop as cleanly as on SIGTERM (report included).
        libc::signal(libc::SIGHUP, on_signal as *const () as libc::sighandler_t);
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::Builder::new().name("avi-htd-signals".into()).spawn(move || {
            while !SIGNALLED.load(Ordering::SeqCst) && !stop.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            stop.store(true, Ordering::Relaxed);
        })?;
    }
    let mut notify = daemon::systemd::Notify::from_env();
    let ready = std::cell::Cell::new(false);
    let service = config
        .hands()
        .iter()
        .map(|&h| avi_ht_client::pose_service_name(&config.publish.service_prefix, h))
        .collect::<Vec<_>>()
        .join(" and ");
    let which = match config.hands() {
        [hand] => format!("the {} hand", hand.name()),
        _ => "both hands".to_string(),
    };
    // `--duration` counts from READY (the models loaded, the devices or the replay running), so
    // that a recording holds that much data.
    let duration = args.duration.map(std::time::Duration::from_secs_f64);
    let started = std::cell::Cell::new(None::<std::time::Instant>);
    let tick = || {
        if !ready.get() {
            ready.set(true);
            started.set(Some(std::time::Instant::now()));
            notify.ready();
            notify.status(&format!("tracking {which} ({} mode) on {service}", config.mode.name()));
        }
        notify.watchdog();
        if let (Some(d), Some(t)) = (duration, started.get())
            && t.elapsed() >= d
            && !stop.swap(true, Ordering::Relaxed)
        {
            tracing::info!("--duration {:.1} s reached: stopping", d.as_secs_f64());
        }
    };
    if args.no_tracking {
        let report = daemon::record(&config, stop.clone(), tick);
        notify.stopping();
        stop.store(true, Ordering::Relaxed);
        let report = report.context("avi-htd --no-tracking stopped")?;
        let json = serde_json::to_string_pretty(&report)?;
        eprintln!("{json}");
        if let Some(path) = &args.report {
            std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some(e) = &report.record.error {
            anyhow::bail!("the recording {} is cut short: {e}", report.record.path.display());
        }
        return Ok(());
    }
    let report = daemon::run(&config, stop.clone(), tick);
    notify.stopping();
    stop.store(true, Ordering::Relaxed);
    // A replay cut short still reports what it tracked before the error, then fails.
    let (report, failure) = match report {
        Ok(report) => (report, None),
        Err(daemon::DaemonError::ReplayCut { source, report }) => (*report, Some(source)),
        Err(e) => return Err(e).context("avi-htd stopped"),
    };
    let json = serde_json::to_string_pretty(&report)?;
    eprintln!("{json}");
    if let Some(path) = &args.report {
        std::fs::write(path, &json).with_context(|| format!("writing {}", path.display()))?;
    }
    match failure {
        None => Ok(()),
        Some(e) => {
            Err(e).context("avi-htd stopped: the recording ended in an error (the report counts what came before)")
        }
    }
}
