//! `avi-ht bench`: the latency harness (avi-htd and subscriber processes, `BENCHMARKS.md`),
//! and the hidden helper commands it starts in other processes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::args::{load_glove, parse_activity};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::hand::HandSide;
use avi_ht_sim::session::{SessionConfig, SimSession};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Recording to replay (default: simulate one of --duration seconds).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Seconds to simulate when no recording is given.
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    #[arg(long, default_value = "cutting_with_knife")]
    pub activity: String,
    /// One subscriber process per value: busy (polling) or event (sleeping).
    #[arg(long = "subscriber", value_enum, default_values_t = [WaitArg::Busy, WaitArg::Event])]
    pub subscribers: Vec<WaitArg>,
    /// Fusion mode of the daemon.
    #[arg(long, default_value = "avi-ht")]
    pub mode: String,
    /// Folder with the committed models.
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// The daemon's CPU use is measured from this many seconds after its start (model
    /// loading and the first hand search are left out).
    #[arg(long, default_value_t = 3.0)]
    pub steady_after: f64,
    /// Poses for the side-by-side IPC comparison (iceoryx2 vs a Unix-domain socket, 60 Hz;
    /// 0 skips it).
    #[arg(long, default_value_t = 600)]
    pub ipc_messages: u64,
    /// Play the recording this many times over (a long soak run from a short recording).
    #[arg(long, default_value_t = 1)]
    pub loops: u32,
    /// The daemon's ONNX Runtime intra-op threads.
    #[arg(long, default_value_t = 1)]
    pub intra_threads: usize,
    /// Let ONNX Runtime's threads spin between runs.
    #[arg(long)]
    pub spinning: bool,
    /// A pose for every glove sample between camera frames too (`publish.glove_rate_poses`).
    #[arg(long)]
    pub glove_rate_poses: bool,
    /// A daemon setting for the run, section.key=value (docs/daemon.md; repeatable), e.g.
    /// --set publish.glove_poses_while_tracking=false.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    #[arg(short, long, default_value = "out/bench")]
    pub output: PathBuf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum WaitArg {
    Busy,
    Event,
}

impl From<WaitArg> for avi_ht_tools::bench::Wait {
    fn from(w: WaitArg) -> Self {
        match w {
            WaitArg::Busy => avi_ht_tools::bench::Wait::Busy,
            WaitArg::Event => avi_ht_tools::bench::Wait::Event,
        }
    }
}

#[derive(clap::Args)]
pub struct SubscriberArgs {
    #[arg(long)]
    pub prefix: String,
    #[arg(long, value_enum)]
    pub wait: WaitArg,
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(clap::Args)]
pub struct IpcPeerArgs {
    #[arg(long)]
    pub prefix: String,
    #[arg(long)]
    pub socket: PathBuf,
    #[arg(long)]
    pub messages: u64,
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `avi-ht bench-subscriber`: one bench subscriber, receiving poses and writing what it measured.
pub fn run_subscriber(args: SubscriberArgs) -> Result<()> {
    let SubscriberArgs { prefix, wait, output } = args;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let report = avi_ht_tools::bench::run_subscriber(
        &prefix,
        avi_ht_client::Hand::Right,
        wait.into(),
        std::time::Duration::from_millis(1500),
        std::time::Duration::from_secs(120),
        || println!("ready"),
    )?;
    std::fs::write(&output, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", output.display()))?;
    Ok(())
}

/// `avi-ht bench-ipc-peer`: the receiving end of the IPC comparison.
pub fn run_ipc_peer(args: IpcPeerArgs) -> Result<()> {
    let IpcPeerArgs { prefix, socket, messages, output } = args;
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let give_up = std::time::Duration::from_secs_f64(messages as f64 / IPC_RATE_HZ + 30.0);
    let report =
        avi_ht_tools::bench::ipc_receive(&prefix, &socket, messages, IPC_RATE_HZ, give_up, || println!("ready"))?;
    std::fs::write(&output, serde_json::to_string_pretty(&report)?)?;
    Ok(())
}

/// `avi-ht bench`: see `avi_ht_tools::bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let BenchArgs { duration, subscribers, models, output, .. } = args;
    let (duration, output) = (*duration, output.as_path());
    let (activity, mode) = (args.activity.as_str(), args.mode.as_str());
    let steady_after = std::time::Duration::from_secs_f64(args.steady_after.max(0.0));
    let ipc_messages = args.ipc_messages;
    let inference = avi_ht_tools::bench::BenchInference { intra_threads: args.intra_threads, spinning: args.spinning };
    use std::process::{Command as Process, Stdio};
    std::fs::create_dir_all(output).with_context(|| format!("creating {}", output.display()))?;
    let recording = match args.recording.clone() {
        Some(r) => r,
        None => {
            let path = output.join("bench-session.mcap");
            let mut config = SessionConfig::new(parse_activity(activity)?, 5, 0, duration);
            config.side = HandSide::Right;
            let sim = SimSession::new(config, &CameraRig::default_rig(), &load_glove(None)?)?;
            eprintln!("simulating {duration} s of {activity} into {}", path.display());
            avi_ht_sim::export::write_recording(&sim, &path)?;
            path
        }
    };
    let recording = std::fs::canonicalize(&recording).with_context(|| format!("recording {}", recording.display()))?;
    let models = std::fs::canonicalize(models).with_context(|| format!("models folder {}", models.display()))?;
    let config_path = output.join("avi-htd.toml");
    let config = avi_ht_tools::bench::daemon_config(
        &recording,
        &models,
        avi_ht_client::Hand::Right,
        mode,
        "realtime",
        avi_ht_tools::bench::BenchReplay { loops: args.loops, glove_rate_poses: args.glove_rate_poses },
        inference,
    );
    let config = avi_ht_tools::eval::daemon_run::with_overrides(&config, &crate::args::parse_overrides(&args.set)?)?;
    std::fs::write(&config_path, config)?;
    let exe = std::env::current_exe()?;
    let daemon_exe = exe.with_file_name("avi-htd");
    if !daemon_exe.is_file() {
        bail!("avi-htd not found next to {} (cargo build --release --bin avi-htd)", exe.display());
    }
    let prefix = format!("bench{}", std::process::id());

    // Subscribers first, so that every pose has someone to go to.
    let mut subs = Vec::new();
    for (i, wait) in subscribers.iter().enumerate() {
        let out = output.join(format!("subscriber-{i}.json"));
        std::fs::remove_file(&out).ok();
        let wait_name = avi_ht_tools::bench::Wait::from(*wait).name();
        let child = spawn_ready(
            Process::new(&exe).args(["bench-subscriber", "--prefix", &prefix, "--wait", wait_name, "-o"]).arg(&out),
            &format!("bench subscriber {i}"),
        )?;
        subs.push((child, out));
    }
    let report_path = output.join("daemon-report.json");
    std::fs::remove_file(&report_path).ok();
    let log = std::fs::File::create(output.join("daemon.log"))?;
    let mut daemon = Process::new(&daemon_exe)
        .arg("--config")
        .arg(&config_path)
        .args(["--service-prefix", &prefix, "--report"])
        .arg(&report_path)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .context("starting avi-htd")?;
    let started = Instant::now();
    let pid = daemon.id();
    let mut status = None;
    // Real time: the replay takes the recording's length once per loop.
    let replay_s = recording_seconds(&recording).unwrap_or(duration) * args.loops.max(1) as f64;
    let bar = avi_ht_tools::progress::Progress::new("bench", replay_s.ceil() as u64, "s replayed");
    let process = avi_ht_tools::bench::watch_process(pid, steady_after, || {
        bar.set_position(started.elapsed().as_secs());
        status = daemon.try_wait().ok().flatten();
        status.is_some()
    });
    bar.finish();
    let status = match status {
        Some(s) => s,
        None => daemon.wait()?,
    };
    if !status.success() {
        bail!("avi-htd failed ({status}); its log: {}", output.join("daemon.log").display());
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut subscriber_reports = Vec::new();
    for (mut child, out) in subs {
        child.wait()?;
        let text = std::fs::read_to_string(&out).with_context(|| format!("reading {}", out.display()))?;
        subscriber_reports.push(serde_json::from_str::<avi_ht_tools::bench::SubscriberReport>(&text)?);
    }
    let daemon_report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report_path)?)?;
    let published = daemon_report["fusion"]["published"].as_u64().unwrap_or(0);
    let frames: u64 =
        daemon_report["camera_frames"].as_array().map_or(0, |c| c.iter().filter_map(|v| v.as_u64()).max().unwrap_or(0));
    let bench = serde_json::json!({
        "recording": recording,
        "mode": mode,
        "wall_s": wall_s,
        "camera_frames": frames,
        "published": published,
        "stale_frames_dropped": daemon_report["fusion"]["stale_frames_dropped"],
        "daemon_process": process,
        "stages": daemon_report["timings"],
        "subscribers": subscriber_reports,
        "daemon_report": daemon_report,
    });
    // The same payload over iceoryx2 and a Unix-domain socket, side by side, between two processes.
    let ipc = if ipc_messages > 0 {
        let socket = output.join(format!("ipc-{}.sock", std::process::id()));
        let ipc_out = output.join("ipc.json");
        let ipc_prefix = format!("{prefix}ipc");
        let mut peer = spawn_ready(
            Process::new(&exe)
                .args(["bench-ipc-peer", "--prefix", &ipc_prefix, "--socket"])
                .arg(&socket)
                .args(["--messages", &ipc_messages.to_string(), "-o"])
                .arg(&ipc_out),
            "the IPC peer",
        )?;
        avi_ht_tools::bench::ipc_send(&ipc_prefix, &socket, ipc_messages, IPC_RATE_HZ)?;
        if !peer.wait()?.success() {
            bail!("the IPC peer failed");
        }
        Some(serde_json::from_str::<avi_ht_tools::bench::IpcComparison>(&std::fs::read_to_string(&ipc_out)?)?)
    } else {
        None
    };
    let mut bench = bench;
    bench["ipc_comparison"] = serde_json::to_value(&ipc)?;
    let json_path = output.join("bench.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&bench)?)?;

    println!("avi-ht bench: {} camera frames replayed in real time, {published} poses published", frames);
    println!(
        "daemon: {:.1}% of one core (steady, after {:.0} s), peak RSS {:.1} MiB ({:.1} MiB its own; the rest is the memory-mapped recording)",
        process.cpu_percent_of_one_core, process.steady_from_s, process.peak_rss_mib, process.peak_rss_anon_mib
    );
    let threads: Vec<String> = process
        .cpu_percent_by_thread
        .iter()
        .filter(|(_, p)| **p >= 0.05)
        .map(|(name, p)| format!("{name} {p:.1}%"))
        .collect();
    println!("daemon threads: {}", threads.join(", "));
    if process.rss_anon_mib_by_minute.len() >= 3 {
        // A soak: what the first and the last minute held (a leak climbs between them).
        let (rss, fds) = (&process.rss_anon_mib_by_minute, &process.fds_by_minute);
        println!(
            "soak, {} minutes: daemon's own RSS {:.1} -> {:.1} MiB (max {:.1}), open fds {} -> {} (max {})",
            rss.len(),
            rss[0],
            rss[rss.len() - 1],
            rss.iter().cloned().fold(0.0, f64::max),
            fds[0],
            fds[fds.len() - 1],
            fds.iter().max().unwrap_or(&0)
        );
        for (i, s) in subscriber_reports.iter().enumerate() {
            let m = &s.capture_to_receive_by_minute;
            if let (Some(first), Some(last)) = (m.first(), m.last()) {
                println!(
                    "soak, sub {i}: capture->recv p50 {:.0} -> {:.0} us, p99 {:.0} -> {:.0} us (first -> last minute)",
                    first.p50_us, last.p50_us, first.p99_us, last.p99_us
                );
            }
        }
    }
    println!(
        "{:<28} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (us)", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    let row = |name: &str, s: &avi_htd::daemon::timings::LatencySummary| {
        println!(
            "{name:<28} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            s.count, s.p50_us, s.p90_us, s.p99_us, s.p99_9_us, s.max_us
        );
    };
    let stages: avi_htd::daemon::timings::StageSummaries = serde_json::from_value(daemon_report["timings"].clone())?;
    row("stage: queue", &stages.queue);
    row("stage: imu_window", &stages.imu_window);
    row("stage: crop", &stages.crop);
    row("stage: inference", &stages.inference);
    row("stage: track", &stages.track);
    row("stage: publish", &stages.publish);
    row("daemon: receive->publish", &stages.receive_to_publish);
    row("daemon: capture->publish", &stages.capture_to_publish);
    for (i, s) in subscriber_reports.iter().enumerate() {
        let wait = s.wait.name();
        row(&format!("sub {i} ({wait}): publish->recv"), &s.publish_to_receive);
        row(&format!("sub {i} ({wait}): capture->recv"), &s.capture_to_receive);
        if let Some(age) = &s.pose_age_at_instants {
            row(&format!("sub {i} ({wait}): age at any ms"), age);
        }
        if let Some(age) = &s.pose_age_with_hand {
            let share = 100.0 * s.instants_with_hand;
            row(&format!("sub {i} ({wait}): age, hand ({share:.0}%)"), age);
        }
        println!("sub {i} ({wait}): received {} of {published}, {} sequence gaps", s.received, s.sequence_gaps);
    }
    if let Some(c) = &ipc {
        println!(
            "IPC side by side, {} poses at {} Hz, busy-polling receiver in another process:",
            c.messages, c.rate_hz
        );
        row("iceoryx2: publish->recv", &c.iceoryx2);
        row("unix socket: send->recv", &c.unix_socket);
    }
    let curve = |label: String, l: &avi_htd::daemon::timings::LatencySummary| avi_ht_tools::plot::Series {
        label,
        values_us: vec![l.p50_us, l.p90_us, l.p99_us, l.p99_9_us, l.max_us],
    };
    let mut series = vec![
        curve("daemon: frame arrival -> published".into(), &stages.receive_to_publish),
        curve("daemon: inference".into(), &stages.inference),
        curve("daemon: mid-exposure -> published".into(), &stages.capture_to_publish),
    ];
    for (i, s) in subscriber_reports.iter().enumerate() {
        let wait = s.wait.name();
        series.push(curve(format!("subscriber {i} ({wait}): publish -> holding it"), &s.publish_to_receive));
    }
    if let Some(c) = &ipc {
        series.push(curve("ipc comparison: iceoryx2".into(), &c.iceoryx2));
        series.push(curve("ipc comparison: unix socket".into(), &c.unix_socket));
    }
    let png = output.join("bench.png");
    avi_ht_tools::plot::percentile_chart(
        &png,
        &format!("avi-ht bench: {published} poses, mode {mode}, latency percentiles"),
        &series,
    )?;
    println!("wrote {}", json_path.display());
    println!("wrote {}", png.display());
    Ok(())
}

/// Starts a helper process of the bench and waits for its "ready" line (it has subscribed).
fn spawn_ready(command: &mut std::process::Command, what: &str) -> Result<std::process::Child> {
    use std::io::BufRead;
    let mut child = command.stdout(std::process::Stdio::piped()).spawn().with_context(|| format!("starting {what}"))?;
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().expect("stdout is piped")).read_line(&mut line)?;
    if line.trim() != "ready" {
        bail!("{what} did not start: {line:?}");
    }
    Ok(child)
}

/// Rate of the IPC comparison: the camera rate.
const IPC_RATE_HZ: f64 = 60.0;

/// The recording's length (first to last message), if its summary says.
fn recording_seconds(path: &std::path::Path) -> Option<f64> {
    let summary = avi_ht_core::recording::Recording::open(path).ok()?.summary().ok()??;
    let stats = summary.stats?;
    Some(stats.message_end_time.saturating_sub(stats.message_start_time) as f64 * 1e-9)
}
