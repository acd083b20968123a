//! `avi-ht foxglove`: a recording as Foxglove shows it (docs/foxglove.md).

use std::path::PathBuf;

use anyhow::{Context, Result};

use avi_ht_tools::foxglove::{FoxgloveOptions, export};

#[derive(clap::Args)]
pub struct FoxgloveArgs {
    /// A recording of ours: simulated (`avi-ht sim`) or live (`avi-htd --record`).
    pub recording: PathBuf,
    /// The MCAP file to write (open it in Foxglove).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Leave out the channels Foxglove cannot decode (raw glove reports, our image and pose
    /// encodings): a smaller file, which no longer replays through the daemon.
    #[arg(long)]
    pub drop_raw: bool,
}

pub fn run(args: FoxgloveArgs) -> Result<()> {
    let FoxgloveArgs { recording, output, drop_raw } = args;
    if recording == output {
        anyhow::bail!("--output {} is the recording itself: name another file", output.display());
    }
    let summary = export(&recording, &output, FoxgloveOptions { drop_raw })
        .with_context(|| format!("exporting {} for Foxglove", recording.display()))?;
    let foxglove: u64 = summary.messages.iter().filter(|(t, _)| t.starts_with("/foxglove/")).map(|(_, n)| n).sum();
    let copied: u64 = summary.messages.iter().filter(|(t, _)| !t.starts_with("/foxglove/")).map(|(_, n)| n).sum();
    println!(
        "wrote {}: {foxglove} messages in Foxglove's schemas, {copied} copied from the recording",
        output.display()
    );
    for (topic, n) in &summary.undecodable {
        println!("  {topic}: {n} messages could not be decoded (copied as recorded)");
    }
    if let Some(why) = &summary.stopped_early {
        println!("  the recording ends early: {why} (everything before it is in the output)");
    }
    Ok(())
}
