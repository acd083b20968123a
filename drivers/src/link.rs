//! The hardware boundary: the few operations the daemon needs from a glove and a camera. Real
//! devices implement them (`glove::hid`, `camera::v4l2`); tests implement them with recorded or
//! simulated bytes, so everything above this line runs the same code with and without hardware.

use std::sync::atomic::AtomicU64;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// No such device now (not plugged in, or gone): try again later.
    #[error("device not found: {0}")]
    NotFound(String),
    /// The device exists but may not be opened (udev rules, group membership).
    #[error("permission denied opening {0} (see deploy/README.md: udev rules and groups)")]
    Permission(String),
    /// The device went away or failed mid-stream: close and reopen.
    #[error("device lost: {0}")]
    Lost(String),
    /// The device answered something this driver cannot use.
    #[error("device unusable: {0}")]
    Unusable(String),
    /// A recorded source has no more data.
    #[error("end of stream")]
    EndOfStream,
}

/// An open glove (HID): feature reports and input reports, as raw bytes with the report id first.
pub trait GloveLink: Send {
    /// GET_REPORT of feature `buf[0]`; returns the bytes written to `buf` (id included).
    fn get_feature_report(&mut self, buf: &mut [u8]) -> Result<usize, LinkError>;
    /// SET_REPORT of a feature report (`data[0]` is its id).
    fn send_feature_report(&mut self, data: &[u8]) -> Result<(), LinkError>;
    /// Waits up to `timeout` for one input report; Ok(0) on timeout.
    fn read_report(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError>;
}

/// Opens the glove, again after each loss.
pub trait GloveConnector: Send {
    fn connect(&mut self) -> Result<Box<dyn GloveLink>, LinkError>;
}

/// One frame as a camera driver delivers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    pub sequence: u32,
    /// Driver timestamp, ns, if the driver says it is CLOCK_MONOTONIC.
    pub monotonic_timestamp_ns: Option<u64>,
    /// The timestamp marks the start of the exposure (else the end of the frame).
    pub timestamp_is_start_of_exposure: bool,
    pub width: u32,
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
}

/// An open, streaming camera.
pub trait CameraLink: Send {
    /// Waits up to `timeout` for the next frame and lends its bytes to `f` (the driver's buffer,
    /// valid only during the call). Ok(false) on timeout.
    fn next_frame(&mut self, timeout: Duration, f: &mut dyn FnMut(&FrameInfo, &[u8])) -> Result<bool, LinkError>;
}

pub trait CameraConnector: Send {
    fn connect(&mut self) -> Result<Box<dyn CameraLink>, LinkError>;
    /// For logs: which device this is.
    fn describe(&self) -> String;
}

/// USB hotplug events seen (`glove::usb` counts them where it is built): counts arrivals and
/// removals; the glove thread compares `arrivals` to know a device came.
#[derive(Debug, Default)]
pub struct HotplugCounters {
    pub arrivals: AtomicU64,
    pub removals: AtomicU64,
}
