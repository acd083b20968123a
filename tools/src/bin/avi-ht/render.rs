//! `avi-ht render`: Draw frames of a recording with the ground-truth skeleton, and a contact sheet of crops.

use std::path::PathBuf;

use anyhow::Result;

use avi_ht_core::recording::Recording;

#[derive(clap::Args)]
pub struct RenderArgs {
    pub recording: PathBuf,
    /// Frame indices to draw (default: six evenly spaced): `--frame 3 10` or `--frame 3 --frame 10`.
    #[arg(long = "frame", num_args = 1..)]
    pub frames: Vec<u32>,
    #[arg(short, long, default_value = "render")]
    pub output: PathBuf,
}

pub fn run(args: RenderArgs) -> Result<()> {
    let RenderArgs { recording, frames, output } = args;
    let rec = Recording::open(&recording)?;
    let rendered = avi_ht_tools::viz::recording_pictures::render(&rec, &output, &frames)?;
    for path in &rendered.paths {
        println!("wrote {}", path.display());
    }
    if let Some(cut) = rendered.cut {
        eprintln!("warning: {cut} (drawn up to there)");
    }
    Ok(())
}
