//! Live device threads: one per device, each (re)connecting through its connector, reading
//! bytes and pushing them through the shared ingest into its ring. A device that fails is
//! reopened with back-off; the fusion thread sees it missing meanwhile and degrades.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use avi_ht_drivers::glove::protocol::{DeviceConfig, INFO_FEATURE_ID, REPORT_LEN};
use avi_ht_drivers::link::{CameraConnector, GloveConnector, HotplugCounters, LinkError};

use super::camera_ingest::FrameMeta;
use super::{CameraIngest, GloveIngest};
use avi_ht_core::clock::monotonic_ns;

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
