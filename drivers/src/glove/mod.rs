//! The AVI-HT glove: 12 six-axis IMUs behind a USB full-speed HID interface.

pub mod handedness;
#[cfg(feature = "hid")]
pub mod hid;
pub mod protocol;
pub mod reassembler;
#[cfg(feature = "usb")]
pub mod usb;

pub use protocol::{
    DeviceConfig, DeviceInfo, DeviceSample, FeatureError, GloveSide, RawSensor, ReportError, ReportPart, decode_report,
    encode_sample,
};
pub use reassembler::{GloveSample, Reassembler, StreamStats};
