//! A subscriber for one hand: take the newest pose with [`PoseSubscriber::latest`] (a render
//! loop, once per display frame), every pose in order with [`PoseSubscriber::try_receive`]
//! (recording, filtering), or sleep until the daemon's event with [`PoseSubscriber::wait`].

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::payload::{Hand, HandPose, LAYOUT_VERSION};
use crate::service::{HandServices, ServiceError};

/// The newest pose and how many unread older ones were dropped to reach it.
#[derive(Debug, Clone, Copy)]
pub struct Latest {
    pub pose: HandPose,
    pub skipped: u64,
}

pub struct PoseSubscriber {
    name: String,
    subscriber: Subscriber<ipc::Service, HandPose, ()>,
    listener: Listener<ipc::Service>,
    // Declared last: ports must drop before their node.
    _node: Node<ipc::Service>,
}

impl PoseSubscriber {
    /// Subscribes to `hand` of the daemon whose service prefix is `prefix`
    /// ([`crate::DEFAULT_PREFIX`] unless the daemon's config says otherwise). Works before the
    /// daemon runs: the service is created and the daemon joins it.
    pub fn open(prefix: &str, hand: Hand) -> Result<Self, ServiceError> {
        let s = HandServices::open("avi-ht-subscriber", prefix, hand)?;
        let subscriber = s.pose.subscriber_builder().create().map_err(|e| s.port_error("subscriber", &e))?;
        let listener = s.event.listener_builder().create().map_err(|e| s.port_error("listener", &e))?;
        Ok(PoseSubscriber { name: s.name, subscriber, listener, _node: s.node })
    }

    /// The oldest unread pose, if any. Poses of another layout version are skipped.
    pub fn try_receive(&self) -> Result<Option<HandPose>, ServiceError> {
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|e| ServiceError::Receive { name: self.name.clone(), reason: format!("{e:?}") })?;
            match sample {
                None => return Ok(None),
                Some(s) if s.payload().layout_version == LAYOUT_VERSION => return Ok(Some(*s.payload())),
                Some(_) => continue,
            }
        }
    }

    /// The newest unread pose, if any, with how many older unread ones it skipped (they are
    /// dropped). A renderer that reads the hand once per display frame wants this: the oldest
    /// buffered pose (`try_receive`) can be up to eight camera frames old (`docs/ipc.md`).
    pub fn latest(&self) -> Result<Option<Latest>, ServiceError> {
        let mut newest: Option<Latest> = None;
        while let Some(pose) = self.try_receive()? {
            let skipped = newest.map_or(0, |n| n.skipped + 1);
            newest = Some(Latest { pose, skipped });
        }
        Ok(newest)
    }

    /// Sleeps until the daemon signals a new pose or `timeout` passes; then returns the oldest
    /// unread pose, if any. A signal that interrupts the sleep ends it early (`Ok`, maybe `None`).
    pub fn wait(&self, timeout: Duration) -> Result<Option<HandPose>, ServiceError> {
        if let Some(pose) = self.try_receive()? {
            return Ok(Some(pose));
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            // A signal woke the sleep (SIGCONT after a debugger or a suspended terminal stopped
            // the process, or a signal the application handles): an early wake-up, not a failure.
            // The application's own handler decides whether to stop.
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(ServiceError::Receive { name: self.name.clone(), reason: format!("{e:?}") }),
        }
        self.try_receive()
    }
}
