//! `avi-ht`: the project's command-line tool. One module per subcommand; what they do lives in
//! the `avi_ht_tools` library (and `avi_ht_sim`, `avi_htd`), so tests can call it too.

mod args;
mod bench;
mod dataset;
mod detector_dataset;
mod ekf;
mod eval;
mod foxglove;
mod gyro_bias;
mod inspect;
mod record;
mod render;
mod sim;
mod viewer;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "avi-ht", version, about = "AVI-HT vision + IMU hand tracking tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a capture session (glove HID reports, camera frames, ground truth) into an MCAP file.
    Sim(sim::SimArgs),
    /// Draw frames of a recording with the ground-truth skeleton, and a contact sheet of crops.
    Render(render::RenderArgs),
    /// Generate training shards (.npz) with crops, IMU windows and ground truth.
    Dataset(dataset::DatasetArgs),
    /// Generate the hand detector's training shards (.npz): downsampled full frames, both
    /// hands, time with no hand in view, distractors (docs/detector.md).
    DetectorDataset(detector_dataset::DetectorDatasetArgs),
    /// Run the EKF fusion baseline over a split's shards, given the vision model's predictions.
    Ekf(ekf::EkfArgs),
    /// Estimate the glove's gyro biases from a recording of the glove lying still (10 s is
    /// plenty) and write the glove calibration with them.
    GyroBias(gyro_bias::GyroBiasArgs),
    /// The latency harness: run avi-htd on a recording replayed in real time with subscribers
    /// in other processes; end-to-end and per-stage latency, lost poses, CPU and memory.
    Bench(bench::BenchArgs),
    /// One bench subscriber (started by `avi-ht bench`): receives poses, writes what it measured.
    #[command(hide = true)]
    BenchSubscriber(bench::SubscriberArgs),
    /// The receiving end of the IPC comparison (started by `avi-ht bench`).
    #[command(hide = true)]
    BenchIpcPeer(bench::IpcPeerArgs),
    /// Accuracy through the daemon: the test split's sessions replayed through the daemon in
    /// each fusion mode, the published poses scored with the paper's Table 1.
    Eval(eval::EvalArgs),
    /// Print a recording's channels, rates, gaps and duration.
    Inspect(inspect::InspectArgs),
    /// Write a recording as Foxglove shows it: images, transforms, the truth's and the
    /// tracker's hand skeletons in 3D, IMU readings and pose fields to plot (docs/foxglove.md).
    Foxglove(foxglove::FoxgloveArgs),
    /// Record the config's glove and cameras (through `avi-htd --no-tracking`, the same drivers):
    /// the gyro-bias step, a recording for a bug report (docs/recording.md).
    Record(record::RecordArgs),
    /// The live view: serve the daemon's poses and camera preview to Foxglove over a loopback
    /// WebSocket (docs/foxglove.md, "Live view").
    Viewer(viewer::ViewerArgs),
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        // Colour only on a terminal (a log file or a CI log gets plain text).
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match Cli::parse().command {
        Command::Sim(args) => sim::run(args),
        Command::Render(args) => render::run(args),
        Command::Dataset(args) => dataset::run(args),
        Command::DetectorDataset(args) => detector_dataset::run(args),
        Command::Ekf(args) => ekf::run(args),
        Command::GyroBias(args) => gyro_bias::run(args),
        Command::Bench(args) => bench::run(&args),
        Command::BenchSubscriber(args) => bench::run_subscriber(args),
        Command::BenchIpcPeer(args) => bench::run_ipc_peer(args),
        Command::Eval(args) => eval::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Foxglove(args) => foxglove::run(args),
        Command::Viewer(args) => viewer::run(args),
        Command::Record(args) => record::run(args),
    }
}
