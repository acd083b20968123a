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
mod service;
mod subscriber;

pub use names::{dof, landmark, xr_joint};
pub use payload::{
    FusionMode, Hand, HandPose, LAYOUT_VERSION, NUM_DOFS, NUM_LANDMARKS, NUM_SENSORS, NUM_XR_JOINTS, PoseSource, status,
};
pub use service::{
    DEFAULT_PREFIX, EventService, HandServices, POSE_EVENT, PoseService, ServiceError, create_node, open_event_service,
    open_pose_service, pose_service_name, settings,
};
pub use subscriber::{Latest, PoseSubscriber};
