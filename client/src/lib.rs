//! Subscriber side of the AVI-HT daemon (`avi-htd`): the pose payload, the service names and
//! settings (shared with the daemon), and a subscriber. Contract: `docs/ipc.md`.
//!
//! ```no_run
//! use avi_ht_client::{Hand, PoseSubscriber, DEFAULT_PREFIX};
//! let poses = PoseSubscriber::open(DEFAULT_PREFIX, Hand::Left)?;
//! loop {
//!     if let Some(pose) = poses.wait(std::time::Duration::from_millis(100))? {
//!         println!("{} {:?}", pose.sequence, pose.wrist_position_mm);
//!     }
//! }
//! # Ok::<(), avi_ht_client::ServiceError>(())
//! ```

pub mod domain;
mod names;
pub mod openxr;
mod payload;
pub mod predict;
mod preview;
mod service;
mod subscriber;

pub use names::{dof, landmark, xr_joint};
pub use payload::{
    FusionMode, Hand, HandPose, LAYOUT_VERSION, NUM_DOFS, NUM_LANDMARKS, NUM_SENSORS, NUM_XR_JOINTS, PoseSource, status,
};
pub use preview::{
    CameraPreviewHeader, PREVIEW_LAYOUT_VERSION, PreviewService, open_preview_service, preview_service_name,
    preview_settings,
};
pub use service::{
    DEFAULT_PREFIX, EventService, HandServices, POSE_EVENT, PoseService, ServiceError, create_node, open_event_service,
    open_pose_service, pose_service_name, settings,
};
pub use subscriber::{Latest, PoseSubscriber};

/// Host CLOCK_MONOTONIC now, ns: the clock of every time in a pose (`docs/ipc.md`), so
/// `monotonic_ns() - pose.capture_time_ns` is the pose's age.
pub fn monotonic_ns() -> u64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}
