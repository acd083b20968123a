//! The subscriber's reading calls against the daemon's real publisher (iceoryx2 shared memory,
//! this user's private domain): `latest()` gives the newest pose and says how many it skipped,
//! `try_receive()` every pose in order (`docs/ipc.md`, "Subscribing").

use avi_ht_client::{Hand, HandPose, PoseSubscriber};
use avi_htd::daemon::publish::PosePublisher;
use iceoryx2::prelude::*;

#[test]
fn latest_gives_the_newest_pose_and_counts_the_ones_it_skipped() {
    let prefix = format!("ipc{}", std::process::id());
    let subscriber = PoseSubscriber::open(&prefix, Hand::Left).unwrap();
    let mut publisher = PosePublisher::new(&prefix, Hand::Left).unwrap();
    assert!(subscriber.latest().unwrap().is_none(), "nothing published yet");
    let mut pose = HandPose::empty();
    for _ in 0..5 {
        publisher.publish(&mut pose).unwrap();
    }
    let latest = subscriber.latest().unwrap().expect("five were published");
    assert_eq!((latest.pose.sequence, latest.skipped), (4, 4));
    assert!(subscriber.try_receive().unwrap().is_none(), "latest() drained the older ones");
    // One new pose: the newest, nothing skipped.
    publisher.publish(&mut pose).unwrap();
    let latest = subscriber.latest().unwrap().unwrap();
    assert_eq!((latest.pose.sequence, latest.skipped), (5, 0));
    // More than the subscriber's buffer (8): the oldest were overwritten, latest() still the newest.
    for _ in 0..20 {
        publisher.publish(&mut pose).unwrap();
    }
    let latest = subscriber.latest().unwrap().unwrap();
    assert_eq!(latest.pose.sequence, 25);
    assert_eq!(latest.skipped as usize, avi_ht_client::settings::SUBSCRIBER_MAX_BUFFER_SIZE - 1);
    // try_receive: every pose in order.
    for _ in 0..3 {
        publisher.publish(&mut pose).unwrap();
    }
    let seen: Vec<u64> = std::iter::from_fn(|| subscriber.try_receive().unwrap()).map(|p| p.sequence).collect();
    assert_eq!(seen, [26, 27, 28]);
}

/// The payload of layout version 1 (560 bytes), as a daemon of the first release publishes it.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("AviHtHandPose")]
struct FirstReleasePose {
    bytes: [u64; 70],
}

/// A service created with the first release's layout is refused by today's subscriber with an
/// error that says so, and not read as today's poses.
#[test]
fn a_service_of_another_layout_is_refused_by_name() {
    use avi_ht_client::settings::*;
    let prefix = format!("ipcold{}", std::process::id());
    let node = avi_ht_client::create_node("old-daemon").unwrap();
    let name = avi_ht_client::pose_service_name(&prefix, Hand::Right);
    let _old = node
        .service_builder(&ServiceName::new(&name).unwrap())
        .publish_subscribe::<FirstReleasePose>()
        .history_size(HISTORY_SIZE)
        .subscriber_max_buffer_size(SUBSCRIBER_MAX_BUFFER_SIZE)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .enable_safe_overflow(true)
        .create()
        .unwrap();
    let e = PoseSubscriber::open(&prefix, Hand::Right).err().expect("another layout must be refused");
    assert!(matches!(e, avi_ht_client::ServiceError::OtherLayout { .. }), "{e:?}");
    let text = e.to_string();
    assert!(text.contains("another payload layout") && text.contains("version 2, 1400 bytes"), "{text}");
}
