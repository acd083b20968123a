//! Where sensor data enters the daemon: the device drivers (hardware behind the small traits of
//! `avi_ht_drivers`) and the MCAP replay, all feeding the same parsers and the same rings.
//!
//! Every item is stamped with host CLOCK_MONOTONIC the moment it enters (`avi_ht_core::clock`).

pub mod camera_ingest;
pub mod devices;
pub mod glove_ingest;
pub mod replay;

pub use crate::frame::CameraFrame;
pub use camera_ingest::CameraIngest;
pub use glove_ingest::GloveIngest;
