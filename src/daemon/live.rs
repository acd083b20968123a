//! The daemon on live devices: the glove (HID, USB hotplug; with `hand = "both"` one glove per
//! hand, each found by the side its device information says) and the cameras (V4L2) named in
//! the config, or anything else behind the hardware traits (`run_links`: what the device tests
//! drive with the protocol's real bytes). One thread per device (`sources::devices`), the
//! fusion loop on the caller's thread.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use avi_ht_core::features::ImuSample;
use avi_ht_core::ring::{Consumer, ring};
use avi_ht_drivers::glove::protocol::DeviceConfig;
use avi_ht_drivers::link::{CameraConnector, GloveConnector, HotplugCounters};

use super::{Config, DaemonError, Pipeline, RunReport, report};
use crate::record::{RecordSettings, RecordTap, Recorder};
use crate::sources::devices::{camera_thread, glove_thread};
use crate::sources::{CameraIngest, GloveIngest};
use crate::tracker::TrackerCalibration;
use avi_ht_core::contract::VIEWS;

/// Runs the daemon on the glove (HID) and the cameras (V4L2) named in the config.
#[cfg(feature = "devices")]
pub fn run_devices(config: &Config, stop: Arc<AtomicBool>, tick: impl FnMut()) -> Result<RunReport, DaemonError> {
    with_devices(config, stop, |calibration, gloves, cameras, hotplug, stop| {
        run_links(config, calibration, gloves, cameras, hotplug, stop, tick)
    })
}

/// Records the glove (HID) and the cameras (V4L2) named in the config without tracking
/// (`record_links`).
#[cfg(feature = "devices")]
pub fn record_devices(
    config: &Config,
    stop: Arc<AtomicBool>,
    tick: impl FnMut(),
) -> Result<RecordOnlyReport, DaemonError> {
    with_devices(config, stop, |calibration, gloves, cameras, hotplug, stop| {
        record_links(config, calibration, gloves, cameras, hotplug, stop, tick)
    })
}

/// The config's devices behind their drivers, with USB hotplug watched while `run` runs.
#[cfg(feature = "devices")]
fn with_devices<R>(
    config: &Config,
    stop: Arc<AtomicBool>,
    run: impl FnOnce(
        TrackerCalibration,
        Vec<Box<dyn GloveConnector>>,
        Vec<Box<dyn CameraConnector>>,
        Arc<HotplugCounters>,
        Arc<AtomicBool>,
    ) -> Result<R, DaemonError>,
) -> Result<R, DaemonError> {
    use avi_ht_drivers::glove::hid::HidGloveConnector;
    let calibration = super::load_device_calibration(config)?;
    let glove_connectors: Vec<Box<dyn GloveConnector>> = match config.hands() {
        // One hand: the glove found (the ingest refuses one of the other side, by name).
        [_] => vec![Box::new(HidGloveConnector::new(&config.glove.serial))],
        hands => hands
            .iter()
            .map(|&h| {
                let side = super::glove_side_of(h);
                Box::new(HidGloveConnector::for_side(&config.glove.serial, side)) as Box<dyn GloveConnector>
            })
            .collect(),
    };
    let mut camera_connectors: Vec<Box<dyn CameraConnector>> = Vec::new();
    for (device, camera) in super::camera_devices(config, &calibration)? {
        camera_connectors.push(Box::new(avi_ht_drivers::camera::v4l2::V4l2Connector::new(
            device,
            camera.width,
            camera.height,
            calibration.rig.frame_rate_hz,
        )));
    }
    let hotplug = Arc::new(HotplugCounters::default());
    let usb_thread = {
        use avi_ht_drivers::glove::usb;
        let (hotplug, stop) = (hotplug.clone(), stop.clone());
        std::thread::Builder::new()
            .name("avi-htd-usb".into())
            .spawn(move || {
                let on_event = |arrived: bool, id: Option<usb::UsbIdentity>| {
                    let id = id.map_or_else(|| "(descriptor unreadable)".to_string(), |i| i.to_string());
                    if arrived {
                        tracing::info!("USB: glove {id} arrived");
                    } else {
                        tracing::warn!("USB: glove {id} removed");
                    }
                };
                if let Err(e) = usb::watch(hotplug, on_event, || !stop.load(Ordering::Relaxed)) {
                    tracing::warn!("USB hotplug unavailable ({e}): the glove is retried on its back-off timer");
                }
            })
            .map_err(|e| DaemonError::Source(format!("cannot start the USB hotplug thread: {e}")))?
    };
    let result = run(calibration, glove_connectors, camera_connectors, hotplug, stop.clone());
    stop.store(true, Ordering::Relaxed);
    let _ = usb_thread.join();
    result
}

/// Runs the daemon on whatever sits behind the hardware traits: one thread per glove (one
/// connector per configured hand, in `config.hands()` order: left first) and one per camera,
/// each reconnecting on its own, and the fusion loop on the caller's thread.
pub fn run_links(
    config: &Config,
    calibration: TrackerCalibration,
    glove_connectors: Vec<Box<dyn GloveConnector>>,
    camera_connectors: Vec<Box<dyn CameraConnector>>,
    hotplug: Arc<HotplugCounters>,
    stop: Arc<AtomicBool>,
    tick: impl FnMut(),
) -> Result<RunReport, DaemonError> {
    check_connectors(config, &calibration, &glove_connectors, &camera_connectors)?;
    // Before any device opens: a recording that cannot be made is an error at once.
    let recorder = start_recorder(config, &calibration)?;
    let tap = recorder.as_ref().and_then(Recorder::tap);
    // No head-tracker driver on this path yet: `head_poses` is dropped, and a model that takes
    // the headset's gravity runs without it (status HEAD_GRAVITY_MISSING).
    let Pipeline { mut fusion, gloves, cameras, head_poses: _ } = Pipeline::build(config, calibration, false)?;
    if let Some(tap) = &tap {
        fusion.record_poses(tap.clone());
    }
    let devices =
        Devices::start(config, glove_connectors, gloves, camera_connectors, cameras, tap.as_ref(), &hotplug, &stop)?;
    let stats = fusion.run(&stop, tick, Duration::from_secs(5), |s| {
        tracing::info!(frames = s.frames, published = s.published, dropped = s.stale_frames_dropped, "running");
        if let Some(tap) = &tap {
            tap.status(s);
        }
    });
    stop.store(true, Ordering::Relaxed);
    let (gloves, cameras) = devices.join()?;
    let mut run = report(config, &fusion, stats, None, &gloves, &cameras);
    // The last counters, then every tap is gone with the threads (and the fusion loop's with
    // it): the writer drains what is queued and closes the file.
    if let Some(tap) = tap {
        tap.status(&run.fusion);
    }
    drop(fusion);
    run.record = recorder.map(finish_recording);
    Ok(run)
}

/// What a recording without tracking did (`avi-htd --record FILE --no-tracking`, `avi-ht
/// record`): printed at exit, written by `--report`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordOnlyReport {
    pub record: crate::record::RecordSummary,
    /// Per glove, `config.hands()` order.
    pub glove_connects: Vec<u64>,
    pub glove_reports: Vec<u64>,
    pub glove_malformed_reports: Vec<u64>,
    pub camera_frames: Vec<u64>,
    pub camera_malformed_frames: Vec<u64>,
}

/// The counters a recording without tracking writes as its status every few seconds.
#[derive(serde::Serialize)]
struct RecordOnlyStatus<'a> {
    glove_reports: &'a [u64],
    camera_frames: &'a [u64],
}

/// Records the devices behind the hardware traits without tracking: the glove's reports and
/// device information and every camera frame, into `record.path`, through the same drivers and
/// threads as a tracking run; no model is loaded and nothing is published. The gyro-bias step
/// and a bug report's recording (`deploy/README.md`).
pub fn record_links(
    config: &Config,
    calibration: TrackerCalibration,
    glove_connectors: Vec<Box<dyn GloveConnector>>,
    camera_connectors: Vec<Box<dyn CameraConnector>>,
    hotplug: Arc<HotplugCounters>,
    stop: Arc<AtomicBool>,
    mut tick: impl FnMut(),
) -> Result<RecordOnlyReport, DaemonError> {
    check_connectors(config, &calibration, &glove_connectors, &camera_connectors)?;
    let Some(recorder) = start_recorder(config, &calibration)? else {
        return Err(DaemonError::Source("nothing to record without tracking: give --record FILE".into()));
    };
    let tap = recorder.tap();
    let mut imu_rings = Vec::new();
    let mut gloves = Vec::new();
    for &hand in config.hands() {
        let (imu_tx, imu_rx) = ring(super::IMU_RING, ImuSample::zeroed);
        let latency_ns = config.glove.fixed_latency_us as i64 * 1000;
        gloves.push(GloveIngest::new(calibration.glove.clone(), super::side_of(hand), latency_ns, imu_tx, false));
        imu_rings.push(imu_rx);
    }
    let (cameras, mut frame_rings) = super::camera_ingests(config, &calibration, false);
    let glove_status: Vec<_> = gloves.iter().map(|g| g.status.clone()).collect();
    let camera_status: Vec<_> = cameras.iter().map(|c| c.status.clone()).collect();
    let devices =
        Devices::start(config, glove_connectors, gloves, camera_connectors, cameras, tap.as_ref(), &hotplug, &stop)?;
    // Reports read and frames received so far, per device.
    let counts = || {
        let reports: Vec<u64> = glove_status.iter().map(|g| g.reports.load(Ordering::Relaxed)).collect();
        let frames: Vec<u64> = camera_status.iter().map(|c| c.frames.load(Ordering::Relaxed)).collect();
        (reports, frames)
    };
    let mut last_status = std::time::Instant::now();
    // Until `stop`, or every driver has ended its stream (links that end: the device tests').
    let ended = |imu: &[Consumer<ImuSample>], frames: &[Consumer<crate::frame::CameraFrame>]| {
        imu.iter().all(Consumer::finished) && frames.iter().all(Consumer::finished)
    };
    while !stop.load(Ordering::Relaxed) && !ended(&imu_rings, &frame_rings) {
        // Nothing tracks: the rings are emptied so that the ingests never count a full one.
        for r in &mut imu_rings {
            while r.pop() {}
        }
        for r in &mut frame_rings {
            while r.pop() {}
        }
        tick();
        if last_status.elapsed() >= Duration::from_secs(5) {
            last_status = std::time::Instant::now();
            let (reports, frames) = counts();
            tracing::info!(?reports, ?frames, "recording");
            if let Some(tap) = &tap {
                tap.status(&RecordOnlyStatus { glove_reports: &reports, camera_frames: &frames });
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    stop.store(true, Ordering::Relaxed);
    let (gloves, cameras) = devices.join()?;
    let (reports, frames) = counts();
    if let Some(tap) = tap {
        tap.status(&RecordOnlyStatus { glove_reports: &reports, camera_frames: &frames });
    }
    Ok(RecordOnlyReport {
        record: finish_recording(recorder),
        glove_connects: gloves.iter().map(|g| g.status.connects.load(Ordering::Relaxed)).collect(),
        glove_reports: reports,
        glove_malformed_reports: gloves.iter().map(|g| g.parser_counts().0).collect(),
        camera_frames: frames,
        camera_malformed_frames: cameras.iter().map(|c| c.status.malformed_frames.load(Ordering::Relaxed)).collect(),
    })
}

/// One glove driver per configured hand and one camera driver per rig camera.
fn check_connectors(
    config: &Config,
    calibration: &TrackerCalibration,
    glove_connectors: &[Box<dyn GloveConnector>],
    camera_connectors: &[Box<dyn CameraConnector>],
) -> Result<(), DaemonError> {
    let hands = config.hands().len();
    if glove_connectors.len() != hands {
        return Err(DaemonError::Source(format!(
            "{} glove drivers for hand = {:?} ({hands} gloves)",
            glove_connectors.len(),
            config.hand.name()
        )));
    }
    let views = calibration.rig.cameras.len().min(VIEWS);
    if camera_connectors.len() != views {
        return Err(DaemonError::Source(format!("{} camera drivers for {views} rig cameras", camera_connectors.len())));
    }
    Ok(())
}

/// `record.path`'s recorder, started (the file created) before any device opens.
fn start_recorder(config: &Config, calibration: &TrackerCalibration) -> Result<Option<Recorder>, DaemonError> {
    let Some(path) = &config.record.path else { return Ok(None) };
    let settings = RecordSettings { path: config.resolve(path), max_bytes: config.record.max_mib << 20 };
    let frame_bytes = calibration.rig.cameras.iter().map(|c| c.width * c.height).max().unwrap_or(0) as usize;
    let hands: Vec<_> = config.hands().iter().copied().map(super::side_of).collect();
    let recorder = Recorder::start(&settings, calibration, &hands, frame_bytes)?;
    tracing::info!("recording into {}", settings.path.display());
    Ok(Some(recorder))
}

/// Ends a recording once every tap is gone (the writer drains and closes the file).
fn finish_recording(recorder: Recorder) -> crate::record::RecordSummary {
    let summary = recorder.finish();
    if let Some(e) = &summary.error {
        tracing::error!("the recording {} is cut short: {e}", summary.path.display());
    }
    tracing::info!(messages = summary.messages, dropped = summary.dropped, "recorded into {}", summary.path.display());
    summary
}

/// The device threads: one per glove, one per camera, each reconnecting on its own.
struct Devices {
    gloves: Vec<JoinHandle<GloveIngest>>,
    cameras: Vec<JoinHandle<CameraIngest>>,
}

impl Devices {
    #[allow(clippy::too_many_arguments)]
    fn start(
        config: &Config,
        glove_connectors: Vec<Box<dyn GloveConnector>>,
        gloves: Vec<GloveIngest>,
        camera_connectors: Vec<Box<dyn CameraConnector>>,
        cameras: Vec<CameraIngest>,
        tap: Option<&RecordTap>,
        hotplug: &Arc<HotplugCounters>,
        stop: &Arc<AtomicBool>,
    ) -> Result<Devices, DaemonError> {
        let device_config = DeviceConfig {
            streaming: true,
            sample_rate_hz: config.glove.sample_rate_hz,
            accel_range_g: config.glove.accel_range_g,
            gyro_range_dps: config.glove.gyro_range_dps,
        };
        // With two gloves each records on its own side's channels.
        let two_gloves = config.hands().len() > 1;
        let mut devices = Devices { gloves: Vec::new(), cameras: Vec::new() };
        for (connector, mut glove) in glove_connectors.into_iter().zip(gloves) {
            let tap = tap.map(|t| if two_gloves { t.for_glove(glove.side()) } else { t.clone() });
            let (stop, hotplug) = (stop.clone(), hotplug.clone());
            let name = format!("avi-htd-glove-{}", glove.side().name());
            devices.gloves.push(
                std::thread::Builder::new()
                    .name(name.clone())
                    .spawn(move || {
                        glove_thread(connector, &mut glove, device_config, &stop, &hotplug, tap);
                        glove
                    })
                    .map_err(|e| DaemonError::Source(format!("cannot start the thread {name}: {e}")))?,
            );
        }
        for (i, (connector, mut ingest)) in camera_connectors.into_iter().zip(cameras).enumerate() {
            let stop = stop.clone();
            let tap = tap.cloned().map(|t| (i, t));
            devices.cameras.push(
                std::thread::Builder::new()
                    .name(format!("avi-htd-camera{i}"))
                    .spawn(move || {
                        camera_thread(connector, &mut ingest, &stop, tap);
                        ingest
                    })
                    .map_err(|e| DaemonError::Source(format!("cannot start camera thread {i}: {e}")))?,
            );
        }
        Ok(devices)
    }

    /// Waits for every device thread (the caller has set `stop`).
    fn join(self) -> Result<(Vec<GloveIngest>, Vec<CameraIngest>), DaemonError> {
        let mut gloves = Vec::new();
        for h in self.gloves {
            gloves.push(h.join().map_err(|_| DaemonError::Source("a glove thread panicked".into()))?);
        }
        let mut cameras = Vec::new();
        for (i, h) in self.cameras.into_iter().enumerate() {
            cameras.push(h.join().map_err(|_| DaemonError::Source(format!("camera thread {i} panicked")))?);
        }
        Ok((gloves, cameras))
    }
}
