//! The daemon on live devices: the glove (HID, USB hotplug; with `hand = "both"` one glove per
//! hand, each found by the side its device information says) and the cameras (V4L2) named in
//! the config, or anything else behind the hardware traits (`run_links`: what the device tests
//! drive with the protocol's real bytes). One thread per device (`sources::devices`), the
//! fusion loop on the caller's thread.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use avi_ht_drivers::glove::protocol::DeviceConfig;
use avi_ht_drivers::link::{CameraConnector, GloveConnector, HotplugCounters};

use super::{Config, DaemonError, Pipeline, RunReport, report};
use crate::record::{RecordSettings, Recorder};
use crate::sources::devices::{camera_thread, glove_thread};
use crate::sources::{CameraIngest, GloveIngest};
use crate::tracker::TrackerCalibration;
use avi_ht_core::contract::VIEWS;

/// Runs the daemon on the glove (HID) and the cameras (V4L2) named in the config.
#[cfg(feature = "devices")]
pub fn run_devices(config: &Config, stop: Arc<AtomicBool>, tick: impl FnMut()) -> Result<RunReport, DaemonError> {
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
    let report = run_links(config, calibration, glove_connectors, camera_connectors, hotplug, stop.clone(), tick);
    stop.store(true, Ordering::Relaxed);
    let _ = usb_thread.join();
    report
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
    let device_config = DeviceConfig {
        streaming: true,
        sample_rate_hz: config.glove.sample_rate_hz,
        accel_range_g: config.glove.accel_range_g,
        gyro_range_dps: config.glove.gyro_range_dps,
    };
    // Before any device opens: a recording that cannot be made is an error at once.
    let recorder = match &config.record.path {
        Some(path) => {
            let settings = RecordSettings { path: config.resolve(path), max_bytes: config.record.max_mib << 20 };
            let frame_bytes = calibration.rig.cameras.iter().map(|c| c.width * c.height).max().unwrap_or(0) as usize;
            let hands: Vec<_> = config.hands().iter().copied().map(super::side_of).collect();
            let recorder = Recorder::start(&settings, &calibration, &hands, frame_bytes)?;
            tracing::info!("recording into {}", settings.path.display());
            Some(recorder)
        }
        None => None,
    };
    let tap = recorder.as_ref().and_then(Recorder::tap);
    // No head-tracker driver on this path yet: `head_poses` is dropped, and a model that takes
    // the headset's gravity runs without it (status HEAD_GRAVITY_MISSING).
    let Pipeline { mut fusion, gloves, cameras, head_poses: _ } = Pipeline::build(config, calibration, false)?;
    if let Some(tap) = &tap {
        fusion.record_poses(tap.clone());
    }
    let mut glove_handles: Vec<JoinHandle<GloveIngest>> = Vec::new();
    for (connector, mut glove) in glove_connectors.into_iter().zip(gloves) {
        // With two gloves each records on its own side's channels.
        let two_gloves = config.hands().len() > 1;
        let tap = tap.as_ref().map(|t| if two_gloves { t.for_glove(glove.side()) } else { t.clone() });
        let (stop, hotplug) = (stop.clone(), hotplug.clone());
        let name = format!("avi-htd-glove-{}", glove.side().name());
        glove_handles.push(
            std::thread::Builder::new()
                .name(name.clone())
                .spawn(move || {
                    glove_thread(connector, &mut glove, device_config, &stop, &hotplug, tap);
                    glove
                })
                .map_err(|e| DaemonError::Source(format!("cannot start the thread {name}: {e}")))?,
        );
    }
    let mut camera_handles: Vec<JoinHandle<CameraIngest>> = Vec::new();
    for (i, (connector, mut ingest)) in camera_connectors.into_iter().zip(cameras).enumerate() {
        let stop = stop.clone();
        let tap = tap.clone().map(|t| (i, t));
        camera_handles.push(
            std::thread::Builder::new()
                .name(format!("avi-htd-camera{i}"))
                .spawn(move || {
                    camera_thread(connector, &mut ingest, &stop, tap);
                    ingest
                })
                .map_err(|e| DaemonError::Source(format!("cannot start camera thread {i}: {e}")))?,
        );
    }
    let stats = fusion.run(&stop, tick, Duration::from_secs(5), |s| {
        tracing::info!(frames = s.frames, published = s.published, dropped = s.stale_frames_dropped, "running");
        if let Some(tap) = &tap {
            tap.status(s);
        }
    });
    stop.store(true, Ordering::Relaxed);
    let mut gloves = Vec::new();
    for h in glove_handles {
        gloves.push(h.join().map_err(|_| DaemonError::Source("a glove thread panicked".into()))?);
    }
    let mut cameras = Vec::new();
    for (i, h) in camera_handles.into_iter().enumerate() {
        cameras.push(h.join().map_err(|_| DaemonError::Source(format!("camera thread {i} panicked")))?);
    }
    let mut run = report(config, &fusion, stats, None, &gloves, &cameras);
    // The last counters, then every tap is gone with the threads (and the fusion loop's with
    // it): the writer drains what is queued and closes the file.
    if let Some(tap) = tap {
        tap.status(&run.fusion);
    }
    drop(fusion);
    if let Some(recorder) = recorder {
        let summary = recorder.finish();
        if let Some(e) = &summary.error {
            tracing::error!("the recording {} is cut short: {e}", summary.path.display());
        }
        tracing::info!(
            messages = summary.messages,
            dropped = summary.dropped,
            "recorded into {}",
            summary.path.display()
        );
        run.record = Some(summary);
    }
    Ok(run)
}
