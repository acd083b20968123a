//! The camera preview: the frames the daemon tracked, for a developer's live view (`avi-ht
//! viewer`, `docs/foxglove.md`, "Live view"). Off unless the daemon's
//! `publish.camera_preview_hz` is above 0. One publish-subscribe service per camera,
//! `avi-ht/<prefix>/camera/<index>/preview`: the payload is the frame's pixels (mono8, packed
//! rows), the user header says what they are (`docs/ipc.md`, "Camera preview").
//!
//! Defined here, beside the pose services, so that the daemon and any viewer open the service
//! with the same settings (the first process fixes them).

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};

use crate::service::ServiceError;

/// Bumped whenever a field of [`CameraPreviewHeader`] changes.
pub const PREVIEW_LAYOUT_VERSION: u32 = 1;

/// What a preview sample's pixels are.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("AviHtCameraPreviewHeader")]
pub struct CameraPreviewHeader {
    /// [`PREVIEW_LAYOUT_VERSION`].
    pub layout_version: u32,
    /// The camera's index in the rig's calibration (`calib/camera_rig_*.json`, `cameras`).
    pub camera_index: u32,
    pub width: u32,
    pub height: u32,
    /// Host CLOCK_MONOTONIC (ns) at the middle of the exposure: the `capture_time_ns` of the
    /// poses tracked from this frame.
    pub capture_time_ns: u64,
    /// Previews of this camera since the daemon started, from 0 (a gap: previews a viewer
    /// missed, not frames the tracker missed).
    pub sequence: u64,
}

/// Service name of camera `camera`'s preview.
pub fn preview_service_name(prefix: &str, camera: usize) -> String {
    format!("avi-ht/{prefix}/camera/{camera}/preview")
}

/// Preview settings: a viewer wants the newest frame, never a queue of old ones.
pub mod preview_settings {
    pub const HISTORY_SIZE: usize = 1;
    pub const SUBSCRIBER_MAX_BUFFER_SIZE: usize = 2;
    pub const MAX_SUBSCRIBERS: usize = 4;
    pub const MAX_PUBLISHERS: usize = 1;
    pub const MAX_NODES: usize = 8;
}

pub type PreviewService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], CameraPreviewHeader>;

/// Opens (or creates) camera `camera`'s preview service with the shared settings.
pub fn open_preview_service(
    node: &Node<ipc::Service>,
    prefix: &str,
    camera: usize,
) -> Result<PreviewService, ServiceError> {
    let name = preview_service_name(prefix, camera);
    let service_name =
        ServiceName::new(&name).map_err(|e| ServiceError::Name { name: name.clone(), reason: format!("{e:?}") })?;
    node.service_builder(&service_name)
        .publish_subscribe::<[u8]>()
        .user_header::<CameraPreviewHeader>()
        .history_size(preview_settings::HISTORY_SIZE)
        .subscriber_max_buffer_size(preview_settings::SUBSCRIBER_MAX_BUFFER_SIZE)
        .max_subscribers(preview_settings::MAX_SUBSCRIBERS)
        .max_publishers(preview_settings::MAX_PUBLISHERS)
        .max_nodes(preview_settings::MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ) => ServiceError::OtherPreviewLayout { name },
            e => ServiceError::Open { name, reason: format!("{e:?}") },
        })
}
