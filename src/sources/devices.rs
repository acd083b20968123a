//! Live device threads: one per device, each (re)connecting through its connector, reading
//! bytes and pushing them through the shared ingest into its ring. A device that fails is
//! reopened with back-off; the fusion thread sees it missing meanwhile and degrades.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use avi_ht_drivers::glove::protocol::{DeviceConfig, INFO_FEATURE_ID, REPORT_LEN};
use avi_ht_drivers::link::{CameraConnector, GloveConnector, HotplugCounters, LinkError};

use super::camera_ingest::FrameMeta;
use super::{CameraIngest, GloveIngest};
use crate::record::RecordTap;
use avi_ht_core::clock::monotonic_ns;
use avi_ht_core::recording::ImageHeader;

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
/// `hotplug.arrivals` cuts a back-off short when the glove is plugged back in. With `record`,
/// every report read (and the device information) is also recorded as read.
pub fn glove_thread(
    mut connector: Box<dyn GloveConnector>,
    ingest: &mut GloveIngest,
    device_config: DeviceConfig,
    stop: &AtomicBool,
    hotplug: &HotplugCounters,
    record: Option<RecordTap>,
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
            if let Some(tap) = &record {
                tap.glove_info(monotonic_ns(), &info[..n]);
            }
            ingest.connect(&info[..n]).map_err(|e| LinkError::Unusable(e.to_string()))?;
            link.send_feature_report(&device_config.encode())?;
            tracing::info!("glove connected");
            backoff = BACKOFF_MIN;
            while !stop.load(Ordering::Relaxed) {
                let n = link.read_report(&mut report, Duration::from_millis(50))?;
                if n > 0 {
                    let receive_ns = monotonic_ns();
                    if let Some(tap) = &record {
                        tap.glove_report(receive_ns, &report[..n]);
                    }
                    ingest.push_report(&report[..n], receive_ns);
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

/// A camera thread: connect, stream frames into the ring; on loss, again. With `record`, every
/// frame is also recorded as camera `index`, as delivered (one of another size too: the
/// replay's ingest refuses it as this one does).
pub fn camera_thread(
    mut connector: Box<dyn CameraConnector>,
    ingest: &mut CameraIngest,
    stop: &AtomicBool,
    record: Option<(usize, RecordTap)>,
) {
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
                    if let Some((index, tap)) = &record {
                        record_frame(tap, *index, &meta, pixels);
                    }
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

/// A frame into the recording as the replay reads it back (`docs/recording.md`): the device's
/// exposure time with flag bit 0 when it gave one, else 0 and the replay takes the arrival.
fn record_frame(tap: &RecordTap, camera: usize, meta: &FrameMeta, pixels: &[u8]) {
    let (w, h, stride) = (meta.width as usize, meta.height as usize, meta.stride as usize);
    if stride < w || pixels.len() < stride * h {
        return; // malformed: the ingest counts it; nothing a replay could read
    }
    let header = ImageHeader {
        width: meta.width,
        height: meta.height,
        stride: meta.stride,
        sequence: meta.sequence,
        exposure_mid_ns: meta.device_exposure_mid_ns.unwrap_or(0),
        exposure_us: 0,
        gain_centi: 0,
        flags: u16::from(meta.device_exposure_mid_ns.is_some()),
    };
    tap.image(camera, meta.receive_ns, header, pixels);
}
