//! Publishing poses over iceoryx2: one publish-subscribe service per hand and an event that
//! wakes sleeping subscribers, with the settings of `avi_ht_client` (defined once for both sides).

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::prelude::*;

use avi_ht_client::{Hand, HandPose, HandServices, POSE_EVENT, ServiceError};

use avi_ht_core::clock::monotonic_ns;

// The payload's sizes are the core's. The client cannot import them (it depends on nothing of
// ours, README "Layout"), so they are checked here, where both meet.
const _: () = {
    assert!(avi_ht_client::NUM_DOFS == avi_ht_core::hand::NUM_DOFS);
    assert!(avi_ht_client::NUM_LANDMARKS == avi_ht_core::hand::NUM_LANDMARKS);
    assert!(avi_ht_client::NUM_SENSORS == avi_ht_core::glove::NUM_SENSORS);
    assert!(avi_ht_client::NUM_XR_JOINTS == avi_ht_core::hand::XR_JOINT_COUNT);
};

/// Why one pose was not published (the next frame tries again).
#[derive(Debug, Clone, thiserror::Error)]
pub enum PublishError {
    #[error("no sample to loan from the service (are subscribers holding every buffer?): {0:?}")]
    Loan(iceoryx2::port::LoanError),
    #[error("sending the pose failed: {0:?}")]
    Send(iceoryx2::port::SendError),
}

pub struct PosePublisher {
    name: String,
    publisher: Publisher<ipc::Service, HandPose, ()>,
    notifier: Notifier<ipc::Service>,
    sequence: u64,
    /// Poses that could not be sent, and wake-ups that failed (a sleeping subscriber then
    /// sees the pose at its next timeout instead): both count as publish errors.
    publish_errors: u64,
    // Declared last: ports must drop before their node.
    _node: Node<ipc::Service>,
}

impl PosePublisher {
    pub fn new(prefix: &str, hand: Hand) -> Result<Self, ServiceError> {
        let s = HandServices::open("avi-htd", prefix, hand)?;
        let publisher = s.pose.publisher_builder().create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                ServiceError::PublisherTaken { name: s.name.clone() }
            }
            e => s.port_error("publisher", &e),
        })?;
        let notifier = s.event.notifier_builder().create().map_err(|e| s.port_error("notifier", &e))?;
        Ok(PosePublisher { name: s.name, publisher, notifier, sequence: 0, publish_errors: 0, _node: s.node })
    }

    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Stamps sequence and publish time into `pose`, sends it and wakes listeners. A failure is
    /// counted and returned, never fatal: the next frame tries again. Allocation-free.
    pub fn publish(&mut self, pose: &mut HandPose) -> Result<(), PublishError> {
        pose.sequence = self.sequence;
        pose.publish_time_ns = monotonic_ns();
        let sent = self
            .publisher
            .loan_uninit()
            .map_err(PublishError::Loan)
            .and_then(|sample| sample.write_payload(*pose).send().map_err(PublishError::Send));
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

    /// Failed sends and failed wake-ups so far.
    pub fn publish_errors(&self) -> u64 {
        self.publish_errors
    }
}

#[cfg(test)]
mod name_tests {
    use avi_ht_client::{dof, landmark, xr_joint};
    use avi_ht_core::hand::{DOF_NAMES, LANDMARK_NAMES, XR_JOINT_NAMES};

    /// The client's named indices are the hand model's tables, name for name (the client cannot
    /// import them, so they meet here).
    #[test]
    fn the_clients_names_are_the_hand_models() {
        assert_eq!(landmark::NAMES, LANDMARK_NAMES);
        assert_eq!(dof::NAMES, DOF_NAMES);
        assert_eq!(xr_joint::NAMES, XR_JOINT_NAMES);
    }
}
