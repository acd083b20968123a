//! `avi-ht viewer`: the live view for Foxglove (docs/foxglove.md, "Live view").

use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use avi_ht_tools::foxglove::live::{Viewer, ViewerSettings};
use avi_htd::daemon::Config;

#[derive(clap::Args)]
pub struct ViewerArgs {
    /// The daemon's config: its service prefix, hands and cameras (the same file `avi-htd -c`
    /// runs with).
    #[arg(long, short)]
    pub config: PathBuf,
    /// Loopback address to listen on (the view shows camera images: nothing else is allowed).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// Port for Foxglove's "Open connection" (Foxglove WebSocket, ws://<bind>:<port>); 0: any.
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

pub fn run(args: ViewerArgs) -> Result<()> {
    let config = Config::load(&args.config)?;
    let rig = avi_htd::daemon::configured_rig(&config)
        .map_err(|e| tracing::warn!("no camera rig from {} ({e}): cameras named by index", args.config.display()))
        .ok();
    let cameras = rig.as_ref().map_or(2, |r| r.cameras.len().min(2));
    let settings = ViewerSettings {
        prefix: config.publish.service_prefix.clone(),
        hands: config.hands().to_vec(),
        rig,
        cameras,
        bind: args.bind,
        port: args.port,
    };
    let mut viewer = Viewer::start(&settings).context("avi-ht viewer")?;
    // SAFETY: installing an async-signal-safe handler (it only stores an atomic).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    println!(
        "Foxglove live view of avi-ht/{}: in Foxglove, Open connection -> Foxglove WebSocket -> ws://{}:{}",
        settings.prefix,
        args.bind,
        viewer.port()
    );
    let start = Instant::now();
    let mut last_line = Instant::now();
    let mut first_pose = None;
    let mut hinted = false;
    while !STOP.load(Ordering::SeqCst) && args.duration.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
        let forwarded = viewer.poll()?;
        let (poses, previews) = viewer.forwarded();
        // Poses but no images for a while: the daemon was started without the preview.
        if poses > 0 && first_pose.is_none() {
            first_pose = Some(Instant::now());
        }
        if !hinted && previews == 0 && first_pose.is_some_and(|t| t.elapsed() > Duration::from_secs(3)) {
            hinted = true;
            println!("  poses but no images: start avi-htd with --camera-preview-hz 15 (publish.camera_preview_hz)");
        }
        if forwarded == 0 {
            // Poses come at 60-200 Hz: 2 ms keeps the view current without spinning a core.
            std::thread::sleep(Duration::from_millis(2));
        }
        if last_line.elapsed() >= Duration::from_secs(10) {
            last_line = Instant::now();
            eprintln!("viewer: {} clients, {poses} poses, {previews} camera previews so far", viewer.clients());
        }
    }
    println!("{}", serde_json::to_string_pretty(&viewer.counts())?);
    viewer.stop();
    Ok(())
}
