//! Publishing poses over iceoryx2: one publish-subscribe service per hand and an event that
//! wakes sleeping subscribers, with the settings of `avi_ht_client` (defined once for both sides).

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

use avi_ht_client::{Hand, HandPose, HandServices, POSE_EVENT, ServiceError};

use avi_ht_core::clock::monotonic_ns;

pub struct PosePublisher {
    name: String,
    publisher: Publisher<ipc::Service, HandPose, ()>,
    notifier: Notifier<ipc::Service>,
    sequence: u64,
    pub publish_errors: u64,
    // Declared last: ports must drop before their node.
    _node: Node<ipc::Service>,
}

impl PosePublisher {
    pub fn new(prefix: &str, hand: Hand) -> Result<Self, ServiceError> {
        let s = HandServices::open("avi-htd", prefix, hand)?;
        let publisher = s.pose.publisher_builder().create().map_err(|e| s.port_error("publisher", &e))?;
        let notifier = s.event.notifier_builder().create().map_err(|e| s.port_error("notifier", &e))?;
        Ok(PosePublisher { name: s.name, publisher, notifier, sequence: 0, publish_errors: 0, _node: s.node })
    }

    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Stamps sequence and publish time into `pose`, sends it and wakes listeners. A failure is
    /// counted and reported, never fatal: the next frame tries again. Allocation-free.
    pub fn publish(&mut self, pose: &mut HandPose) -> Result<(), String> {
        pose.sequence = self.sequence;
        pose.publish_time_ns = monotonic_ns();
        let sent = self
            .publisher
            .loan_uninit()
            .map_err(|e| format!("loan: {e:?}"))
            .and_then(|sample| sample.write_payload(*pose).send().map_err(|e| format!("send: {e:?}")));
        if let Err(e) = sent {
            self.publish_errors += 1;
            return Err(e);
        }
        self.sequence += 1;
        // No listener is not an error; a failed wake-up only delays a sleeping subscriber.
        if self.notifier.notify_with_custom_event_id(POSE_EVENT).is_err() {
            self.publish_errors += 1;
        }
        Ok(())
    }

    /// Poses published so far.
    pub fn published(&self) -> u64 {
        self.sequence
    }
}
