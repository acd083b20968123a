//! The subscriber's reading calls against the daemon's real publisher (iceoryx2 shared memory,
//! this user's private domain): `latest()` gives the newest pose and says how many it skipped,
//! `try_receive()` every pose in order (`docs/ipc.md`, "Subscribing").

use avi_ht_client::{Hand, HandPose, PoseSubscriber};
use avi_htd::daemon::publish::PosePublisher;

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
