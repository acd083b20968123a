//! `avi-ht record`: the glove and cameras of a config into a recording, without tracking. The
//! tools are built without the device drivers (README, "Layout": no USB stack in `avi-ht`), so
//! this runs `avi-htd --record FILE --no-tracking`, the daemon beside this program, which reads
//! the devices through the same drivers and config as when it tracks (`docs/recording.md`,
//! "Live recordings").

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

#[derive(clap::Args)]
pub struct RecordArgs {
    /// The daemon's config: its glove, cameras and calibration (`deploy/avi-htd.toml`).
    #[arg(long, short)]
    pub config: PathBuf,
    /// The MCAP file to write (replay it with `avi-htd --replay`; `avi-ht foxglove` to view it).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Stop recording after this many MiB (two 640 x 512 cameras write about 37.5 MiB/s).
    #[arg(long)]
    pub max_mib: Option<u64>,
    /// Write what was recorded (messages, dropped, per device) as JSON here.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// The daemon's command line for `args` (the daemon checks every value).
pub fn daemon_args(args: &RecordArgs) -> Vec<String> {
    let mut a = vec![
        "--config".to_string(),
        args.config.display().to_string(),
        "--record".to_string(),
        args.output.display().to_string(),
        "--no-tracking".to_string(),
    ];
    if let Some(d) = args.duration {
        a.extend(["--duration".to_string(), d.to_string()]);
    }
    if let Some(m) = args.max_mib {
        a.extend(["--record-max-mib".to_string(), m.to_string()]);
    }
    if let Some(r) = &args.report {
        a.extend(["--report".to_string(), r.display().to_string()]);
    }
    a
}

pub fn run(args: RecordArgs) -> Result<()> {
    let exe = std::env::current_exe()?;
    let daemon = exe.with_file_name("avi-htd");
    if !daemon.is_file() {
        bail!(
            "avi-htd not found next to {} (it records the devices: cargo build --release --bin avi-htd, or install the package)",
            exe.display()
        );
    }
    // SIGINT reaches the daemon too (same process group): it stops and finishes the file.
    let status = Command::new(&daemon)
        .args(daemon_args(&args))
        .status()
        .with_context(|| format!("starting {}", daemon.display()))?;
    if !status.success() {
        bail!("{} --no-tracking failed ({status}): its error is above", daemon.display());
    }
    println!("recorded {}", args.output.display());
    Ok(())
}
