//! Where sensor data enters the daemon: the device drivers (hardware behind the small traits of
//! `avi_ht_drivers`) and the MCAP replay, all feeding the same parsers and the same rings.
//!
//! Every item is stamped with host CLOCK_MONOTONIC the moment it enters (`monotonic_ns`).

pub mod camera_ingest;
pub mod devices;
pub mod glove_ingest;
pub mod replay;

pub use camera_ingest::{CameraFrame, CameraIngest};
pub use glove_ingest::GloveIngest;

/// Host CLOCK_MONOTONIC now, ns: the clock every timestamp in the daemon is on.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec we pass; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
