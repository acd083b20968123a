//! The services the daemon offers, defined once for the daemon and every subscriber: the first
//! process that creates a service fixes its settings, so both sides must ask for the same.

use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};

use crate::payload::{Hand, HandPose};

/// Service name of a hand's poses (publish-subscribe) and of its wake-up event (same name,
/// event pattern): `avi-ht/<prefix>/<hand>/pose`. The prefix separates several daemons (and
/// tests) on one machine; the default is "headset".
pub fn pose_service_name(prefix: &str, hand: Hand) -> String {
    format!("avi-ht/{prefix}/{}/pose", hand.name())
}

pub const DEFAULT_PREFIX: &str = "headset";

/// Publish-subscribe settings.
pub mod settings {
    /// A late subscriber gets the newest pose at once.
    pub const HISTORY_SIZE: usize = 1;
    /// Poses a subscriber may leave unread; older ones are overwritten (never blocks the daemon).
    pub const SUBSCRIBER_MAX_BUFFER_SIZE: usize = 8;
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// One daemon per service: a second publisher is refused, so two daemons started on one
    /// prefix and hand cannot interleave their poses. A daemon killed with SIGKILL leaves a dead
    /// node whose publisher the next node's creation removes (iceoryx2 cleans dead nodes when a
    /// node is created), so a restart finds the slot free.
    pub const MAX_PUBLISHERS: usize = 1;
    pub const MAX_NODES: usize = 20;
    pub const MAX_LISTENERS: usize = 16;
    pub const MAX_NOTIFIERS: usize = 2;
}

/// The event id the daemon notifies after each published pose.
pub const POSE_EVENT: EventId = EventId::new(1);

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("invalid service name {name:?}: {reason}")]
    Name { name: String, reason: String },
    #[error("cannot open or create service {name}: {reason}")]
    Open { name: String, reason: String },
    #[error("cannot create a {port} port on {name}: {reason}")]
    Port { name: String, port: &'static str, reason: String },
    #[error(
        "{name} already has its publisher: another avi-htd is running with this service prefix and \
         hand (stop it, or give this one another publish.service_prefix)"
    )]
    PublisherTaken { name: String },
    #[error(
        "{name} carries another payload layout than this client's (version {}, {} bytes): is the \
         daemon, or a subscriber that created the service, of another release? (docs/ipc.md, \
         \"Layout versions\")",
        crate::LAYOUT_VERSION,
        std::mem::size_of::<HandPose>()
    )]
    OtherLayout { name: String },
    #[error(
        "{name} carries another camera preview layout than this client's (version {}): is the daemon \
         of another release? (docs/ipc.md, \"Camera preview\")",
        crate::PREVIEW_LAYOUT_VERSION
    )]
    OtherPreviewLayout { name: String },
    #[error(transparent)]
    Domain(#[from] crate::domain::DomainError),
    #[error("cannot create the iceoryx2 node: {0}")]
    Node(String),
    #[error("receiving from {name} failed: {reason}")]
    Receive { name: String, reason: String },
}

pub type PoseService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, HandPose, ()>;
pub type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(|e| ServiceError::Name { name: name.to_string(), reason: format!("{e:?}") })
}

/// Opens (or creates) the pose service of `hand` with the shared settings.
pub fn open_pose_service(node: &Node<ipc::Service>, prefix: &str, hand: Hand) -> Result<PoseService, ServiceError> {
    let name = pose_service_name(prefix, hand);
    node.service_builder(&service_name(&name)?)
        .publish_subscribe::<HandPose>()
        .history_size(settings::HISTORY_SIZE)
        .subscriber_max_buffer_size(settings::SUBSCRIBER_MAX_BUFFER_SIZE)
        .max_subscribers(settings::MAX_SUBSCRIBERS)
        .max_publishers(settings::MAX_PUBLISHERS)
        .max_nodes(settings::MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ) => ServiceError::OtherLayout { name },
            e => ServiceError::Open { name, reason: format!("{e:?}") },
        })
}

/// Opens (or creates) the wake-up event of `hand`'s pose service.
pub fn open_event_service(node: &Node<ipc::Service>, prefix: &str, hand: Hand) -> Result<EventService, ServiceError> {
    let name = pose_service_name(prefix, hand);
    node.service_builder(&service_name(&name)?)
        .event()
        .max_listeners(settings::MAX_LISTENERS)
        .max_notifiers(settings::MAX_NOTIFIERS)
        .max_nodes(settings::MAX_NODES)
        .open_or_create()
        .map_err(|e| ServiceError::Open { name, reason: format!("{e:?}") })
}

/// A node and both services of one hand, opened the same way by the daemon and by subscribers.
pub struct HandServices {
    pub name: String,
    pub node: Node<ipc::Service>,
    pub pose: PoseService,
    pub event: EventService,
}

impl HandServices {
    pub fn open(node_name: &str, prefix: &str, hand: Hand) -> Result<Self, ServiceError> {
        let node = create_node(node_name)?;
        let pose = open_pose_service(&node, prefix, hand)?;
        let event = open_event_service(&node, prefix, hand)?;
        Ok(HandServices { name: pose_service_name(prefix, hand), node, pose, event })
    }

    /// The error for a `port` (publisher, subscriber, listener, notifier) that could not be made.
    pub fn port_error(&self, port: &'static str, e: &dyn std::fmt::Debug) -> ServiceError {
        ServiceError::Port { name: self.name.clone(), port, reason: format!("{e:?}") }
    }
}

/// A node in this user's private domain (`crate::domain`) that does not install signal
/// handlers (the host application owns its signals).
pub fn create_node(name: &str) -> Result<Node<ipc::Service>, ServiceError> {
    let domain = crate::domain::domain()?;
    let node_name = NodeName::new(name).map_err(|e| ServiceError::Node(format!("{e:?}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&domain.config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| ServiceError::Node(format!("{e:?}")))?;
    crate::domain::restrict_management_segment(domain)?;
    Ok(node)
}
