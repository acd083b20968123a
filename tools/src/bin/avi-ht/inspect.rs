//! `avi-ht inspect`: Print a recording's channels, rates, gaps and duration.

use std::path::PathBuf;

use anyhow::Result;

use avi_ht_core::recording::Recording;

#[derive(clap::Args)]
pub struct InspectArgs {
    pub recording: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: InspectArgs) -> Result<()> {
    let InspectArgs { recording, json } = args;
    let rec = Recording::open(&recording)?;
    let report = avi_ht_tools::inspect::inspect(&rec)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
