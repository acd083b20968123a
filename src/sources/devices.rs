//! Live devices: one thread per device, each (re)connecting through its connector, reading
//! bytes and pushing them through the shared ingest into its ring. A device that fails is
//! reopened with back-off; the fusion thread sees it missing meanwhile and degrades.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use avi_ht_drivers::glove::protocol::{DeviceConfig, INFO_FEATURE_ID, REPORT_LEN};
use avi_ht_drivers::glove::usb::{self, HotplugCounters};
use avi_ht_drivers::link::{CameraConnector, GloveConnector, LinkError};

use super::camera_ingest::FrameMeta;
use super::{CameraIngest, GloveIngest, monotonic_ns};
use crate::daemon::{Config, DaemonError, Pipeline, RunReport};
use crate::tracker::TrackerCalibration;

/// Back-off between reconnect attempts: doubles from 50 ms to 1 s.
const BACKOFF_MIN: Duration = Duration::from_millis(50);
const BACKOFF_MAX: Duration = Duration::from_secs(1);

/// Sleeps `d` in small steps; returns early on `stop` or when `arrivals` moves (a USB hotplug
/// arrival: the device is back, so try now rather than at the end of the back-off).
fn sleep_unless_stopped(stop: &AtomicBool, d: Duration, arrivals: &AtomicU64) {
    let step = Duration::from_millis(10);
    let mut left = d;
    let seen = arrivals.load(Ordering::Acquire);
    while !left.is_zero() && !stop.load(Ordering::Relaxed) && arrivals.load(Ordering::Acquire) == seen {
        let s = left.min(step);
        std::thread::sleep(s);
        left -= s;
    }
}

/// The glove thread: connect, read the device information, configure, stream; on loss, again.
/// Returns when `stop` is set or the connector reports the end of a recorded stream.
/// `hotplug.arrivals` cuts a back-off short when the glove is plugged back in.
pub fn glove_thread(
    mut connector: Box<dyn GloveConnector>,
    ingest: &mut GloveIngest,
    device_config: DeviceConfig,
    stop: &AtomicBool,
    hotplug: &HotplugCounters,
) {
    let mut backoff = BACKOFF_MIN;
    let mut last_error: Option<LinkError> = None;
    let mut report = [0u8; REPORT_LEN];
    while !stop.load(Ordering::Relaxed) {
        let session = (|| -> Result<(), LinkError> {
            let mut link = connector.connect()?;
            let mut info = [0u8; REPORT_LEN];
            info[0] = INFO_FEATURE_ID;
            let n = link.get_feature_report(&mut info)?;
            ingest.connect(&info[..n]).map_err(|e| LinkError::Unusable(e.to_string()))?;
            link.send_feature_report(&device_config.encode())?;
            tracing::info!("glove connected");
            backoff = BACKOFF_MIN;
            while !stop.load(Ordering::Relaxed) {
                let n = link.read_report(&mut report, Duration::from_millis(50))?;
                if n > 0 {
                    ingest.push_report(&report[..n], monotonic_ns());
                }
            }
            Ok(())
        })();
        ingest.disconnect();
        match session {
            Ok(()) => break,
            Err(LinkError::EndOfStream) => break,
            Err(e) => {
                if last_error.as_ref() != Some(&e) {
                    tracing::warn!("glove: {e}; reconnecting");
                    last_error = Some(e);
                }
                sleep_unless_stopped(stop, backoff, &hotplug.arrivals);
                backoff = (backoff * 2).min(BACKOFF_MAX);
            }
        }
    }
    ingest.close();
}

/// A camera thread: connect, stream frames into the ring; on loss, again.
pub fn camera_thread(mut connector: Box<dyn CameraConnector>, ingest: &mut CameraIngest, stop: &AtomicBool) {
    let mut backoff = BACKOFF_MIN;
    let mut last_error: Option<LinkError> = None;
    let name = connector.describe();
    while !stop.load(Ordering::Relaxed) {
        let session = (|| -> Result<(), LinkError> {
            let mut link = connector.connect()?;
            ingest.status.connected.store(true, Ordering::Release);
            tracing::info!("camera {name} streaming");
            backoff = BACKOFF_MIN;
            while !stop.load(Ordering::Relaxed) {
                link.next_frame(Duration::from_millis(100), &mut |info, pixels| {
                    let receive_ns = monotonic_ns();
                    let meta = FrameMeta {
                        sequence: info.sequence,
                        device_exposure_mid_ns: info.monotonic_timestamp_ns.map(|t| {
                            // A start-of-exposure stamp moves to the middle; an end-of-frame stamp
                            // is left to the monotonic check against the receive time.
                            if info.timestamp_is_start_of_exposure { t + ingest.half_exposure_ns() } else { t }
                        }),
                        receive_ns,
                        width: info.width,
                        height: info.height,
                        stride: info.stride,
                    };
                    ingest.push_frame(meta, pixels);
                })?;
            }
            Ok(())
        })();
        ingest.status.connected.store(false, Ordering::Release);
        match session {
            Ok(()) | Err(LinkError::EndOfStream) => break,
            Err(e) => {
                if last_error.as_ref() != Some(&e) {
                    tracing::warn!("camera {name}: {e}; reconnecting");
                    last_error = Some(e);
                }
                sleep_unless_stopped(stop, backoff, &AtomicU64::new(0));
                backoff = (backoff * 2).min(BACKOFF_MAX);
            }
        }
    }
    ingest.close();
}

/// Runs the daemon on the glove (HID) and the cameras (V4L2) named in the config.
pub fn run_devices(config: &Config, stop: Arc<AtomicBool>, tick: impl FnMut()) -> Result<RunReport, DaemonError> {
    let calibration = crate::daemon::load_device_calibration(config)?;
    let glove_connector: Box<dyn GloveConnector> =
        Box::new(avi_ht_drivers::glove::hid::HidGloveConnector::new(&config.glove.serial));
    let mut camera_connectors: Vec<Box<dyn CameraConnector>> = Vec::new();
    for (i, camera) in calibration.rig.cameras.iter().take(crate::tracker::VIEWS).enumerate() {
        let Some(device) = config.cameras.devices.get(i) else {
            return Err(DaemonError::Source(format!(
                "cameras.devices has {} entries, the rig has camera {:?} at index {i}",
                config.cameras.devices.len(),
                camera.name
            )));
        };
        camera_connectors.push(Box::new(avi_ht_drivers::camera::v4l2::V4l2Connector::new(
            device,
            camera.width,
            camera.height,
            calibration.rig.frame_rate_hz,
        )));
    }
    let hotplug = Arc::new(HotplugCounters::default());
    let usb_thread = {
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
    let report = run_links(config, calibration, glove_connector, camera_connectors, hotplug, stop.clone(), tick);
    stop.store(true, Ordering::Relaxed);
    let _ = usb_thread.join();
    report
}

/// Runs the daemon on whatever sits behind the hardware traits: one thread for the glove and one
/// per camera, each reconnecting on its own, and the fusion loop on the caller's thread.
pub fn run_links(
    config: &Config,
    calibration: TrackerCalibration,
    glove_connector: Box<dyn GloveConnector>,
    camera_connectors: Vec<Box<dyn CameraConnector>>,
    hotplug: Arc<HotplugCounters>,
    stop: Arc<AtomicBool>,
    tick: impl FnMut(),
) -> Result<RunReport, DaemonError> {
    let views = calibration.rig.cameras.len().min(crate::tracker::VIEWS);
    if camera_connectors.len() != views {
        return Err(DaemonError::Source(format!("{} camera drivers for {views} rig cameras", camera_connectors.len())));
    }
    let device_config = DeviceConfig {
        streaming: true,
        sample_rate_hz: config.glove.sample_rate_hz,
        accel_range_g: config.glove.accel_range_g,
        gyro_range_dps: config.glove.gyro_range_dps,
    };
    // No head-tracker driver on this path yet: `head_poses` is dropped, and a model that takes
    // the headset's gravity runs without it (status HEAD_GRAVITY_MISSING).
    let Pipeline { mut fusion, glove, cameras, head_poses: _ } = Pipeline::build(config, calibration, false)?;
    let glove_thread_handle = {
        let stop = stop.clone();
        let mut glove = glove;
        std::thread::Builder::new()
            .name("avi-htd-glove".into())
            .spawn(move || {
                glove_thread(glove_connector, &mut glove, device_config, &stop, &hotplug);
                glove
            })
            .map_err(|e| DaemonError::Source(format!("cannot start the glove thread: {e}")))?
    };
    let mut camera_handles: Vec<JoinHandle<CameraIngest>> = Vec::new();
    for (i, (connector, mut ingest)) in camera_connectors.into_iter().zip(cameras).enumerate() {
        let stop = stop.clone();
        camera_handles.push(
            std::thread::Builder::new()
                .name(format!("avi-htd-camera{i}"))
                .spawn(move || {
                    camera_thread(connector, &mut ingest, &stop);
                    ingest
                })
                .map_err(|e| DaemonError::Source(format!("cannot start camera thread {i}: {e}")))?,
        );
    }
    let stats = fusion.run(&stop, tick, Duration::from_secs(5), |s| {
        tracing::info!(frames = s.frames, published = s.published, dropped = s.stale_frames_dropped, "running");
    });
    stop.store(true, Ordering::Relaxed);
    let glove = glove_thread_handle.join().map_err(|_| DaemonError::Source("the glove thread panicked".into()))?;
    let mut cameras = Vec::new();
    for (i, h) in camera_handles.into_iter().enumerate() {
        cameras.push(h.join().map_err(|_| DaemonError::Source(format!("camera thread {i} panicked")))?);
    }
    Ok(crate::daemon::report(config, &fusion, stats, None, &glove, &cameras))
}
