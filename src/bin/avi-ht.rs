//! `avi-ht`: the project's command-line tool.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};

use avi_ht::camera::CameraRig;
use avi_ht::fusion::ekf::{EkfSettings, STATE};
use avi_ht::glove::GloveCalibration;
use avi_ht::hand::{HandModel, HandSide};
use avi_ht::recording::Recording;
use avi_ht::sim::activities::activity_names;
use avi_ht::sim::session::{SessionConfig, SimSession};

#[derive(Parser)]
#[command(name = "avi-ht", version, about = "AVI-HT vision + IMU hand tracking tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Side {
    Left,
    Right,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Recording to replay (default: simulate one of --duration seconds).
    #[arg(long)]
    recording: Option<PathBuf>,
    /// Seconds to simulate when no recording is given.
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    #[arg(long, default_value = "cutting_with_knife")]
    activity: String,
    /// One subscriber process per value: busy (polling) or event (sleeping).
    #[arg(long = "subscriber", value_enum, default_values_t = [WaitArg::Busy, WaitArg::Event])]
    subscribers: Vec<WaitArg>,
    /// Fusion mode of the daemon.
    #[arg(long, default_value = "avi-ht")]
    mode: String,
    /// Folder with the committed models.
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// The daemon's CPU use is measured from this many seconds after its start (model
    /// loading and the first hand search are left out).
    #[arg(long, default_value_t = 3.0)]
    steady_after: f64,
    /// Poses for the side-by-side IPC comparison (iceoryx2 vs a Unix-domain socket, 60 Hz;
    /// 0 skips it).
    #[arg(long, default_value_t = 600)]
    ipc_messages: u64,
    /// Play the recording this many times over (a long soak run from a short recording).
    #[arg(long, default_value_t = 1)]
    loops: u32,
    /// The daemon's ONNX Runtime intra-op threads.
    #[arg(long, default_value_t = 1)]
    intra_threads: usize,
    /// Let ONNX Runtime's threads spin between runs.
    #[arg(long)]
    spinning: bool,
    #[arg(short, long, default_value = "out/bench")]
    output: PathBuf,
}

#[derive(Clone, Copy, ValueEnum)]
enum WaitArg {
    Busy,
    Event,
}

impl From<WaitArg> for avi_ht::bench::Wait {
    fn from(w: WaitArg) -> Self {
        match w {
            WaitArg::Busy => avi_ht::bench::Wait::Busy,
            WaitArg::Event => avi_ht::bench::Wait::Event,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a capture session (glove HID reports, camera frames, ground truth) into an MCAP file.
    Sim {
        /// Activity name (see --list) or index.
        #[arg(long, default_value = "cutting_with_knife")]
        activity: String,
        #[arg(long, default_value_t = 0)]
        subject: u32,
        #[arg(long, default_value_t = 0)]
        session: u32,
        /// Seconds of capture.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        #[arg(long, value_enum, default_value_t = Side::Right)]
        hand: Side,
        /// Override the seed derived from activity, subject and session.
        #[arg(long)]
        seed: Option<u64>,
        /// Make sensor N stop answering from A to B seconds: N@A-B (repeatable).
        #[arg(long = "drop-sensor", value_name = "N@A-B")]
        drop_sensor: Vec<String>,
        /// The headset's tracking is lost from A to B seconds: its poses say "not tracking" (repeatable).
        #[arg(long = "head-tracking-lost", value_name = "A-B")]
        head_tracking_lost: Vec<String>,
        /// Share of glove reports lost on the wire.
        #[arg(long)]
        report_loss: Option<f64>,
        /// The hand holds perfectly still (a recording for `avi-ht gyro-bias`).
        #[arg(long)]
        still: bool,
        /// Camera rig calibration (default: the built-in rig, as in calib/camera_rig_default.json).
        #[arg(long)]
        rig: Option<PathBuf>,
        /// Glove calibration (default: the built-in glove, as in calib/glove_default.json, fitted
        /// to the hand model).
        #[arg(long)]
        glove: Option<PathBuf>,
        /// The subject's own hand model, UmeTrack-style JSON (default: ours, scaled per subject).
        #[arg(long)]
        hand_model: Option<PathBuf>,
        #[arg(short, long, default_value = "session.mcap")]
        output: PathBuf,
        /// List the activities and exit.
        #[arg(long)]
        list: bool,
    },
    /// Draw frames of a recording with the ground-truth skeleton, and a contact sheet of crops.
    Render {
        recording: PathBuf,
        /// Frame indices to draw (default: six evenly spaced).
        #[arg(long = "frame")]
        frames: Vec<u32>,
        #[arg(short, long, default_value = "render")]
        output: PathBuf,
    },
    /// Generate training shards (.npz) with crops, IMU windows and ground truth.
    Dataset {
        #[arg(short, long, default_value = "out/dataset")]
        output: PathBuf,
        #[arg(long, default_value_t = 6)]
        subjects: u32,
        /// Subjects held out for validation (comma separated).
        #[arg(long, value_delimiter = ',', default_value = "4")]
        val_subjects: Vec<u32>,
        /// Subjects held out for testing (comma separated).
        #[arg(long, value_delimiter = ',', default_value = "5")]
        test_subjects: Vec<u32>,
        #[arg(long, default_value_t = 1)]
        sessions: u32,
        /// Seconds per session.
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Keep every Nth camera frame (6: 10 Hz of the 60 Hz stream).
        #[arg(long, default_value_t = 6)]
        stride: u32,
        /// Only these activities (names or indices, comma separated).
        #[arg(long, value_delimiter = ',')]
        activities: Vec<String>,
        /// Only the subjects of these splits (train, val, test; comma separated).
        #[arg(long, value_delimiter = ',')]
        splits: Vec<String>,
        /// Factor on the simulated IMU white-noise densities (the noise sensitivity study).
        #[arg(long, default_value_t = 1.0)]
        imu_noise_scale: f64,
        /// Factor on the simulated IMU turn-on biases and bias random walks (the same study).
        #[arg(long, default_value_t = 1.0)]
        imu_bias_scale: f64,
        /// Fingers lift off a held object while it is manipulated, rad per unit squared noise
        /// (docs/simulator.md; 0 = none, the default and what the committed models are trained on).
        #[arg(long, default_value_t = avi_ht::sim::session::DEFAULT_FINGER_LIFT_RAD)]
        finger_lift: f64,
        /// Distal finger joints (PIP, DIP, the thumb's IP) flex independently of the MCP by this
        /// much, rad (docs/simulator.md; the default is what the committed models are trained on;
        /// 0 = lockstep).
        #[arg(long, default_value_t = avi_ht::sim::session::DEFAULT_DISTAL_FLEX_RAD)]
        distal_flex: f64,
    },
    /// Run the EKF fusion baseline over a split's shards, given the vision model's predictions.
    Ekf {
        /// Dataset directory (with manifest.json).
        #[arg(long, default_value = "out/dataset")]
        data: PathBuf,
        #[arg(long, default_value = "test")]
        split: String,
        /// Directory with one .npz of vision predictions (joint_angles, rig_from_wrist) per shard.
        #[arg(long)]
        predictions: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// Random-walk variance of each angle, rad^2/s.
        #[arg(long, default_value_t = EkfSettings::default().process_var_per_s)]
        process_var: f64,
        /// Variance of a gravity-direction component.
        #[arg(long, default_value_t = EkfSettings::default().gravity_var)]
        gravity_var: f64,
        /// Variance of the vision angles, rad^2: one value, or 20 comma-separated (per finger DoF).
        #[arg(long, value_delimiter = ',', default_value = "0.01")]
        vision_var: Vec<f64>,
        /// With the shards' headset gravity, turn the vision wrist's tilt this share of the way
        /// towards the glove's (0 to 1; 0: the wrist is vision's).
        #[arg(long, default_value_t = 0.0)]
        wrist_tilt_share: f64,
        /// Only the first N shards of the split (quick checks).
        #[arg(long)]
        max_shards: Option<usize>,
    },
    /// Estimate the glove's gyro biases from a recording of the glove lying still (10 s is
    /// plenty) and write the glove calibration with them.
    GyroBias {
        recording: PathBuf,
        /// Glove calibration to update (default: the recording's, else the built-in one).
        #[arg(long)]
        glove: Option<PathBuf>,
        /// Where to write the updated glove calibration (may be the --glove file).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The latency harness: run avi-htd on a recording replayed in real time with subscribers
    /// in other processes; end-to-end and per-stage latency, lost poses, CPU and memory.
    Bench(BenchArgs),
    /// One bench subscriber (started by `avi-ht bench`): receives poses, writes what it measured.
    #[command(hide = true)]
    BenchSubscriber {
        #[arg(long)]
        prefix: String,
        #[arg(long, value_enum)]
        wait: WaitArg,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The receiving end of the IPC comparison (started by `avi-ht bench`).
    #[command(hide = true)]
    BenchIpcPeer {
        #[arg(long)]
        prefix: String,
        #[arg(long)]
        socket: PathBuf,
        #[arg(long)]
        messages: u64,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Accuracy through the daemon: the test split's sessions replayed through the daemon in
    /// each fusion mode, the published poses scored with the paper's Table 1.
    Eval {
        /// Test subjects (comma separated; the dataset's test split is subject 5).
        #[arg(long, value_delimiter = ',', default_value = "5")]
        subjects: Vec<u32>,
        /// Only these activities (names or indices, comma separated; default all 18).
        #[arg(long, value_delimiter = ',')]
        activities: Vec<String>,
        /// Seconds per session (the dataset's is 30).
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Fusion modes to evaluate (comma separated).
        #[arg(long, value_delimiter = ',', default_value = "vision,ekf,imu,avi-ht")]
        modes: Vec<String>,
        /// Folder with the models.
        #[arg(long, default_value = "models")]
        models: PathBuf,
        /// Where the simulated recordings are kept and reused.
        #[arg(long, default_value = "out/eval/recordings")]
        recordings: PathBuf,
        /// A daemon setting for the run, section.key=value (docs/daemon.md; repeatable), e.g.
        /// --set inference.state_rate_hz=60.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// `models/evaluate`'s results, for the side-by-side table (skipped if missing).
        #[arg(long, default_value = "models/eval/results.json")]
        python_results: PathBuf,
        /// Also write every scored frame of every mode as CSV, into OUTPUT/frames.csv
        /// (columns: docs/daemon.md, "Per-frame table").
        #[arg(long)]
        frames_csv: bool,
        #[arg(short, long, default_value = "out/eval-daemon")]
        output: PathBuf,
    },
    /// Print a recording's channels, rates, gaps and duration.
    Inspect {
        recording: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn parse_activity(name: &str) -> Result<usize> {
    let names = activity_names();
    if let Ok(i) = name.parse::<usize>()
        && i < names.len()
    {
        return Ok(i);
    }
    names
        .iter()
        .position(|n| *n == name)
        .with_context(|| format!("unknown activity `{name}`; known: {}", names.join(", ")))
}

fn parse_dropout(spec: &str) -> Result<(usize, f64, f64)> {
    let bad = || format!("--drop-sensor `{spec}` must look like N@A-B, e.g. 5@2.0-4.5");
    let (sensor, range) = spec.split_once('@').with_context(bad)?;
    let sensor = sensor.parse().with_context(bad)?;
    let (a, b) = parse_interval(range, "--drop-sensor", spec)?;
    Ok((sensor, a, b))
}

/// "A-B" seconds, A before B; `flag` and `spec` name the argument in errors.
fn parse_interval(range: &str, flag: &str, spec: &str) -> Result<(f64, f64)> {
    let bad = || format!("{flag} `{spec}`: the interval must look like A-B in seconds, e.g. 2.0-4.5");
    let (a, b) = range.split_once('-').with_context(bad)?;
    let (a, b) = (a.parse::<f64>().with_context(bad)?, b.parse::<f64>().with_context(bad)?);
    if !(a < b) {
        bail!("{flag} `{spec}`: start must be before end");
    }
    Ok((a, b))
}

/// Calibration file given on the command line, else the committed default, else built in.
fn load_rig(path: Option<PathBuf>) -> Result<CameraRig> {
    match path {
        Some(p) => CameraRig::load(&p).with_context(|| format!("loading camera rig {}", p.display())),
        None => Ok(CameraRig::default_rig()),
    }
}

fn load_glove(path: Option<PathBuf>) -> Result<GloveCalibration> {
    match path {
        Some(p) => GloveCalibration::load(&p).with_context(|| format!("loading glove calibration {}", p.display())),
        None => Ok(GloveCalibration::default_for(&avi_ht::hand::default_left_hand())),
    }
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Sim { list: true, .. } => {
            for (i, n) in activity_names().iter().enumerate() {
                println!("{i:>2} {n}");
            }
        }
        Command::Sim {
            activity,
            subject,
            session,
            duration,
            hand,
            seed,
            drop_sensor,
            head_tracking_lost,
            report_loss,
            still,
            rig,
            glove,
            hand_model,
            output,
            list: _,
        } => {
            let mut config = SessionConfig::new(parse_activity(&activity)?, subject, session, duration);
            config.side = match hand {
                Side::Left => HandSide::Left,
                Side::Right => HandSide::Right,
            };
            if let Some(s) = seed {
                config.seed = s;
            }
            if let Some(loss) = report_loss {
                if !(0.0..=1.0).contains(&loss) {
                    bail!("--report-loss {loss} must be between 0 and 1");
                }
                config.clock.report_loss = loss;
            }
            config.still = still;
            config.sensor_dropouts = drop_sensor.iter().map(|s| parse_dropout(s)).collect::<Result<_>>()?;
            config.head_tracking_lost = head_tracking_lost
                .iter()
                .map(|s| parse_interval(s, "--head-tracking-lost", s))
                .collect::<Result<_>>()?;
            if let Some(path) = &hand_model {
                config.hand_model =
                    Some(HandModel::load(path).with_context(|| format!("loading hand model {}", path.display()))?);
            }
            let glove = match (glove, &config.hand_model) {
                (Some(path), _) => load_glove(Some(path))?,
                (None, Some(model)) => GloveCalibration::default_for(model),
                (None, None) => load_glove(None)?,
            };
            let sim = SimSession::new(config, &load_rig(rig)?, &glove)?;
            let started = Instant::now();
            let summary = avi_ht::sim::export::write_recording(&sim, &output)
                .with_context(|| format!("writing {}", output.display()))?;
            let wall = started.elapsed().as_secs_f64();
            println!(
                "wrote {}: {} s of {} (subject {}, hand scale {:.3}), {} glove reports, {} stereo frames, mean occlusion {:.2}; {:.1} s wall ({:.1} frames/s)",
                output.display(),
                duration,
                sim.activity.name,
                sim.subject.id,
                sim.model.hand_scale,
                summary.glove_reports,
                summary.frames,
                summary.mean_occlusion_ratio,
                wall,
                summary.frames as f64 / wall
            );
        }
        Command::Render { recording, frames, output } => {
            let rec = Recording::open(&recording)?;
            for path in avi_ht::viz::recording_pictures::render(&rec, &output, &frames)? {
                println!("wrote {}", path.display());
            }
        }
        Command::Ekf {
            data,
            split,
            predictions,
            output,
            process_var,
            gravity_var,
            vision_var,
            wrist_tilt_share,
            max_shards,
        } => {
            parse_split(&split)?;
            let vision_var: [f64; STATE] = match vision_var.len() {
                1 => [vision_var[0]; STATE],
                STATE => std::array::from_fn(|i| vision_var[i]),
                n => bail!("--vision-var takes 1 or {STATE} values, got {n}"),
            };
            for (name, v) in [("--process-var", process_var), ("--gravity-var", gravity_var)]
                .into_iter()
                .chain(vision_var.iter().map(|&v| ("--vision-var", v)))
            {
                if !(v.is_finite() && v > 0.0) {
                    bail!("{name} must be a positive number, got {v}");
                }
            }
            let manifest_path = data.join("manifest.json");
            let manifest: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(&manifest_path)
                    .with_context(|| format!("cannot read {}", manifest_path.display()))?,
            )
            .with_context(|| format!("{} is not JSON", manifest_path.display()))?;
            let shards = manifest["shards"].as_array().context("manifest.json has no `shards` list")?;
            std::fs::create_dir_all(&output).with_context(|| format!("cannot create {}", output.display()))?;
            if !(0.0..=1.0).contains(&wrist_tilt_share) {
                bail!("--wrist-tilt-share must be between 0 and 1, got {wrist_tilt_share}");
            }
            let settings =
                EkfSettings { process_var_per_s: process_var, gravity_var, wrist_tilt_share, ..EkfSettings::default() };
            let model = avi_ht::hand::default_left_hand();
            let glove = load_glove(None)?;
            let started = Instant::now();
            let mut frames = 0;
            for shard in shards.iter().filter(|s| s["split"] == split.as_str()).take(max_shards.unwrap_or(usize::MAX)) {
                let file = shard["file"].as_str().context("manifest shard without `file`")?;
                let result = avi_ht::fusion::offline::fuse_shard(
                    &data.join(file),
                    &predictions.join(file),
                    &output.join(file),
                    &model,
                    &glove,
                    settings,
                    &vision_var,
                )?;
                frames += result.frames;
            }
            println!("fused {frames} frames in {:.2} s -> {}", started.elapsed().as_secs_f64(), output.display());
        }
        Command::Dataset {
            output,
            subjects,
            val_subjects,
            test_subjects,
            sessions,
            seconds,
            stride,
            activities,
            splits,
            imu_noise_scale,
            imu_bias_scale,
            finger_lift,
            distal_flex,
        } => {
            if !(0.0..=100.0).contains(&imu_noise_scale) {
                bail!("--imu-noise-scale must be between 0 and 100, got {imu_noise_scale}");
            }
            if !(0.0..=100.0).contains(&imu_bias_scale) {
                bail!("--imu-bias-scale must be between 0 and 100, got {imu_bias_scale}");
            }
            if !(0.0..=2.0).contains(&finger_lift) {
                bail!("--finger-lift must be between 0 and 2 rad, got {finger_lift}");
            }
            if !(0.0..=1.0).contains(&distal_flex) {
                bail!("--distal-flex must be between 0 and 1 rad, got {distal_flex}");
            }
            let config = avi_ht::dataset::DatasetConfig {
                subjects,
                val_subjects,
                test_subjects,
                sessions_per_activity: sessions,
                seconds_per_session: seconds,
                frame_stride: stride,
                activities: activities.iter().map(|a| parse_activity(a)).collect::<Result<_>>()?,
                splits: splits.iter().map(|s| parse_split(s)).collect::<Result<_>>()?,
                imu_noise_scale,
                imu_bias_scale,
                finger_lift_rad: finger_lift,
                distal_flex_rad: distal_flex,
            };
            let rig = load_rig(None)?;
            let glove = load_glove(None)?;
            let started = Instant::now();
            let manifest = avi_ht::dataset::generate(&config, &rig, &glove, &output, |s| {
                println!(
                    "{:>7.1} s  {:<5} {:<40} {:>4} frames  occlusion {:.2}  (no IMU window {}, views without crop {})",
                    started.elapsed().as_secs_f64(),
                    format!("{:?}", s.split).to_lowercase(),
                    s.file,
                    s.frames,
                    s.mean_occlusion_ratio,
                    s.frames_without_imu_window,
                    s.views_without_crop
                );
            })?;
            println!(
                "wrote {} shards, {} frames, {:.1} MB to {} in {:.1} s ({:.1} frames/s)",
                manifest.shards.len(),
                manifest.frames,
                manifest.bytes as f64 / 1e6,
                output.display(),
                manifest.wall_s,
                manifest.frames_per_s
            );
        }
        Command::GyroBias { recording, glove, output } => {
            let rec = Recording::open(&recording)?;
            let mut calibration = match glove {
                Some(p) => load_glove(Some(p))?,
                None => match avi_ht::sources::replay::recorded_calibration(&rec)? {
                    Some(c) => c.glove,
                    None => load_glove(None)?,
                },
            };
            let estimate = avi_ht::calibrate::estimate_gyro_bias(&rec, &calibration)?;
            println!(
                "{}: {:.1} s of {:.1} s still, {} samples per sensor",
                recording.display(),
                estimate.still_s,
                estimate.total_s,
                estimate.samples
            );
            println!("sensor              bias x/y/z (deg/s)          +- (deg/s)");
            for (i, (b, se)) in estimate.bias_radps.iter().zip(&estimate.standard_error_radps).enumerate() {
                let d = b.map(f64::to_degrees);
                println!(
                    "{i:>2} {:<16} {:>8.3} {:>8.3} {:>8.3}   {:.4}",
                    avi_ht::glove::SENSOR_NAMES[i],
                    d[0],
                    d[1],
                    d[2],
                    se.to_degrees()
                );
            }
            calibration.gyro_bias_radps = estimate.bias_radps.to_vec();
            std::fs::write(&output, calibration.to_json_string())
                .with_context(|| format!("writing {}", output.display()))?;
            println!("wrote {}", output.display());
        }
        Command::Bench(args) => run_bench(&args)?,
        Command::BenchIpcPeer { prefix, socket, messages, output } => {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
            let give_up = std::time::Duration::from_secs_f64(messages as f64 / IPC_RATE_HZ + 30.0);
            let report =
                avi_ht::bench::ipc_receive(&prefix, &socket, messages, IPC_RATE_HZ, give_up, || println!("ready"))
                    .map_err(anyhow::Error::msg)?;
            std::fs::write(&output, serde_json::to_string_pretty(&report)?)?;
        }
        Command::BenchSubscriber { prefix, wait, output } => {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
            let report = avi_ht::bench::run_subscriber(
                &prefix,
                avi_ht_client::Hand::Right,
                wait.into(),
                std::time::Duration::from_millis(1500),
                std::time::Duration::from_secs(120),
                || println!("ready"),
            )?;
            std::fs::write(&output, serde_json::to_string_pretty(&report)?)
                .with_context(|| format!("writing {}", output.display()))?;
        }
        Command::Eval {
            subjects,
            activities,
            seconds,
            modes,
            models,
            recordings,
            set,
            python_results,
            frames_csv,
            output,
        } => {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
            if !(seconds > 2.0 && seconds <= 3600.0) {
                bail!("--seconds must be more than 2 (the first second is warm-up) and at most 3600, got {seconds}");
            }
            let config = avi_ht::eval::EvalConfig {
                subjects,
                activities: activities.iter().map(|a| parse_activity(a)).collect::<Result<_>>()?,
                seconds,
                modes,
                models,
                recordings,
                overrides: set
                    .iter()
                    .map(|kv| match kv.split_once('=') {
                        Some((k, v)) => Ok((k.trim().to_string(), v.trim().to_string())),
                        None => bail!("--set {kv:?}: expected section.key=value"),
                    })
                    .collect::<Result<_>>()?,
                frames_csv: frames_csv.then(|| output.join("frames.csv")),
                ..Default::default()
            };
            if frames_csv {
                std::fs::create_dir_all(&output).with_context(|| format!("creating {}", output.display()))?;
            }
            let started = Instant::now();
            let report = avi_ht::eval::evaluate(&config, &load_rig(None)?, &load_glove(None)?, |line| {
                eprintln!("{:>7.1} s  {line}", started.elapsed().as_secs_f64())
            })?;
            // Python's tables score the dataset's test split, which the defaults are: compare only
            // on the same frames.
            let split = avi_ht::eval::EvalConfig::default();
            let same_frames = (&config.subjects, &config.activities, config.seconds)
                == (&split.subjects, &split.activities, split.seconds);
            let python = std::fs::read_to_string(&python_results).ok().and_then(|text| {
                let tables = serde_json::from_str::<serde_json::Value>(&text).ok().and_then(|v| {
                    avi_ht::eval::report::PythonTables::from_json(&python_results.display().to_string(), &v)
                });
                if tables.is_none() {
                    eprintln!(
                        "warning: {} has no models/evaluate tables (test_frames, table, table_heavy): not compared",
                        python_results.display()
                    );
                }
                tables.filter(|_| same_frames)
            });
            let command = format!("avi-ht {}", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
            let md = avi_ht::eval::report::markdown(&report, python.as_ref(), &command);
            std::fs::create_dir_all(&output).with_context(|| format!("creating {}", output.display()))?;
            std::fs::write(output.join("results.md"), &md)?;
            std::fs::write(output.join("results.json"), serde_json::to_string_pretty(&report)?)?;
            print!("{md}");
            println!("wrote {} and results.json", output.join("results.md").display());
            if let Some(e) = &report.frames_csv_error {
                bail!("--frames-csv: {e} (results.md and results.json were written)");
            }
        }
        Command::Inspect { recording, json } => {
            let rec = Recording::open(&recording)?;
            let report = avi_ht::inspect::inspect(&rec)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
        }
    }
    Ok(())
}

fn parse_split(name: &str) -> Result<avi_ht::dataset::Split> {
    use avi_ht::dataset::Split;
    match name {
        "train" => Ok(Split::Train),
        "val" => Ok(Split::Val),
        "test" => Ok(Split::Test),
        other => bail!("unknown split '{other}' in --splits (expected train, val or test)"),
    }
}

/// `avi-ht bench`: see `avi_ht::bench`.
fn run_bench(args: &BenchArgs) -> Result<()> {
    let BenchArgs { duration, subscribers, models, output, .. } = args;
    let (duration, output) = (*duration, output.as_path());
    let (activity, mode) = (args.activity.as_str(), args.mode.as_str());
    let steady_after = std::time::Duration::from_secs_f64(args.steady_after.max(0.0));
    let ipc_messages = args.ipc_messages;
    let inference = avi_ht::bench::BenchInference { intra_threads: args.intra_threads, spinning: args.spinning };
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
            avi_ht::sim::export::write_recording(&sim, &path)?;
            path
        }
    };
    let recording = std::fs::canonicalize(&recording).with_context(|| format!("recording {}", recording.display()))?;
    let models = std::fs::canonicalize(models).with_context(|| format!("models folder {}", models.display()))?;
    let config_path = output.join("avi-htd.toml");
    std::fs::write(
        &config_path,
        avi_ht::bench::daemon_config(
            &recording,
            &models,
            avi_ht_client::Hand::Right,
            mode,
            "realtime",
            avi_ht::bench::BenchReplay { loops: args.loops },
            inference,
        ),
    )?;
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
        let wait_name = avi_ht::bench::Wait::from(*wait).name();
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
    let process = avi_ht::bench::watch_process(pid, steady_after, || {
        status = daemon.try_wait().ok().flatten();
        status.is_some()
    });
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
        subscriber_reports.push(serde_json::from_str::<avi_ht::bench::SubscriberReport>(&text)?);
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
        avi_ht::bench::ipc_send(&ipc_prefix, &socket, ipc_messages, IPC_RATE_HZ).map_err(anyhow::Error::msg)?;
        if !peer.wait()?.success() {
            bail!("the IPC peer failed");
        }
        Some(serde_json::from_str::<avi_ht::bench::IpcComparison>(&std::fs::read_to_string(&ipc_out)?)?)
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
    println!(
        "{:<28} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (us)", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    let row = |name: &str, s: &avi_ht::daemon::timings::LatencySummary| {
        println!(
            "{name:<28} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            s.count, s.p50_us, s.p90_us, s.p99_us, s.p99_9_us, s.max_us
        );
    };
    let stages: avi_ht::daemon::timings::StageSummaries = serde_json::from_value(daemon_report["timings"].clone())?;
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
    let curve = |label: String, l: &avi_ht::daemon::timings::LatencySummary| avi_ht::plot::Series {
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
    avi_ht::plot::percentile_chart(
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
