//! `avi-ht viewer` as Foxglove meets it: a WebSocket client speaking Foxglove's protocol
//! (`foxglove.sdk.v1`) connects, subscribes to what the viewer advertises and decodes it with the
//! official schemas, while a publisher (the daemon's own `PosePublisher` and `CameraPreview`)
//! sends poses and camera frames over iceoryx2. Also: a non-loopback address is refused, and a
//! preview of another layout is counted and not shown.

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, TcpStream};
use std::time::{Duration, Instant};

use foxglove::Decode;
use foxglove::schemas::{RawImage, SceneUpdate};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use avi_ht_client::{CameraPreviewHeader, Hand, HandPose, create_node, open_preview_service, status};
use avi_ht_core::camera::CameraRig;
use avi_ht_tools::foxglove::live::{Viewer, ViewerError, ViewerSettings};
use avi_htd::daemon::preview::CameraPreview;
use avi_htd::daemon::publish::PosePublisher;

fn settings(prefix: &str, rig: Option<CameraRig>) -> ViewerSettings {
    ViewerSettings {
        prefix: prefix.to_string(),
        hands: vec![Hand::Left],
        rig,
        cameras: 2,
        bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
        port: 0,
    }
}

fn prefix(test: &str) -> String {
    format!("viewer-{test}-{}", std::process::id())
}

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn connect(port: u16) -> Client {
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (client, response) = tungstenite::connect(request).unwrap();
    assert_eq!(response.headers().get("Sec-WebSocket-Protocol").unwrap(), "foxglove.sdk.v1");
    if let MaybeTlsStream::Plain(s) = client.get_ref() {
        s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    }
    client
}

/// What the client saw: channels by id (topic), and the last message of each topic.
#[derive(Default)]
struct Seen {
    topics: HashMap<u64, String>,
    subscriptions: HashMap<u32, String>,
    last: HashMap<String, (u64, Vec<u8>)>,
}

impl Seen {
    /// Reads what the server sent (until a read times out), subscribing to every channel whose
    /// topic is in `wanted` as it is advertised.
    fn read(&mut self, client: &mut Client, wanted: &[&str]) {
        loop {
            let message = match client.read() {
                Ok(m) => m,
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) =>
                {
                    return;
                }
                Err(e) => panic!("reading from the viewer: {e}"),
            };
            match message {
                Message::Text(text) => {
                    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
                    if v["op"] != "advertise" {
                        continue;
                    }
                    let mut subscribe = Vec::new();
                    for channel in v["channels"].as_array().unwrap() {
                        let (id, topic) = (channel["id"].as_u64().unwrap(), channel["topic"].as_str().unwrap());
                        self.topics.insert(id, topic.to_string());
                        if wanted.contains(&topic) {
                            let sub = self.subscriptions.len() as u32 + 1;
                            self.subscriptions.insert(sub, topic.to_string());
                            subscribe.push(serde_json::json!({"id": sub, "channelId": id}));
                        }
                    }
                    if !subscribe.is_empty() {
                        let op = serde_json::json!({"op": "subscribe", "subscriptions": subscribe});
                        client.send(Message::Text(op.to_string().into())).unwrap();
                    }
                }
                Message::Binary(data) if data.first() == Some(&1) => {
                    let sub = u32::from_le_bytes(data[1..5].try_into().unwrap());
                    let log_time = u64::from_le_bytes(data[5..13].try_into().unwrap());
                    if let Some(topic) = self.subscriptions.get(&sub) {
                        self.last.insert(topic.clone(), (log_time, data[13..].to_vec()));
                    }
                }
                _ => {}
            }
        }
    }
}

fn tracked_pose() -> HandPose {
    let mut pose = HandPose::empty();
    pose.status = status::HAND_PRESENT | status::WRIST_VALID;
    pose.hand_side = 0;
    pose.hand_present = 0.9;
    pose.capture_time_ns = avi_ht_client::monotonic_ns();
    pose.wrist_position_mm = [10.0, -20.0, 350.0];
    for (i, l) in pose.landmarks_mm.iter_mut().enumerate() {
        *l = [i as f32, 2.0 * i as f32, 300.0];
    }
    pose
}

#[test]
fn foxglove_receives_the_published_poses_and_camera_frames_decoded_with_the_official_schemas() {
    let prefix = prefix("live");
    let rig = CameraRig::default_rig();
    let names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
    let (w, h) = (rig.cameras[0].width, rig.cameras[0].height);
    let mut viewer = Viewer::start(&settings(&prefix, Some(rig.clone()))).unwrap();
    let mut publisher = PosePublisher::new(&prefix, Hand::Left).unwrap();
    let sizes: Vec<(u32, u32)> = rig.cameras.iter().map(|c| (c.width, c.height)).collect();
    let mut preview = CameraPreview::new(&prefix, &sizes, 240.0).unwrap();
    let mut client = connect(viewer.port());

    let image_topic = format!("/foxglove/camera/{}/image", names[1]);
    let wanted = ["/foxglove/tracker/left/pose", "/foxglove/tracker/left/skeleton", image_topic.as_str()];
    let mut seen = Seen::default();
    let mut frame = avi_htd::frame::CameraFrame::with_capacity(w, h);
    for (i, p) in frame.pixels.iter_mut().enumerate() {
        *p = (i % 253) as u8;
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut published = None;
    while wanted.iter().any(|t| !seen.last.contains_key(*t)) {
        assert!(Instant::now() < deadline, "the client saw only {:?} of {wanted:?}", seen.last.keys());
        let mut pose = tracked_pose();
        publisher.publish(&mut pose).unwrap();
        published = Some(pose);
        // A frame a period later each time (the preview's rate is by exposure time).
        frame.exposure_mid_ns = avi_ht_client::monotonic_ns();
        preview.offer(1, &frame);
        viewer.poll().unwrap();
        seen.read(&mut client, &wanted);
    }
    let published = published.unwrap();
    assert!(viewer.counts().poses > 0 && viewer.counts().previews > 0, "{:?}", viewer.counts());

    // The pose's fields, as the JSON schema says.
    let (log_time, data) = &seen.last["/foxglove/tracker/left/pose"];
    let fields: serde_json::Value = serde_json::from_slice(data).unwrap();
    assert!(fields["sequence"].as_u64().unwrap() <= published.sequence);
    assert_eq!(fields["wrist_position_mm"]["z"].as_f64().unwrap(), 350.0);
    assert_eq!(fields["status"]["HAND_PRESENT"], true);
    // Foxglove's times are since the Unix epoch (ours are monotonic): within a minute of now.
    let unix_now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    assert!(log_time.abs_diff(unix_now) < 60_000_000_000, "log time {log_time} vs now {unix_now}");

    // The skeleton: 21 spheres at the landmarks (metres), in the rig's frame.
    let skeleton = SceneUpdate::decode(&seen.last["/foxglove/tracker/left/skeleton"].1[..]).unwrap();
    let entity = &skeleton.entities[0];
    assert_eq!(entity.frame_id, "rig");
    assert_eq!(entity.spheres.len(), 21);
    let p = entity.spheres[3].pose.as_ref().unwrap().position.as_ref().unwrap();
    assert!((p.x - 0.003).abs() < 1e-9 && (p.y - 0.006).abs() < 1e-9 && (p.z - 0.3).abs() < 1e-9);

    // The second camera's frame, every pixel, in its camera's frame.
    let image = RawImage::decode(&seen.last[&image_topic].1[..]).unwrap();
    assert_eq!((image.width, image.height, image.encoding.as_str()), (w, h, "mono8"));
    assert_eq!(image.frame_id, format!("camera_{}", names[1]));
    assert_eq!(&image.data[..], &frame.pixels[..]);
    // With the rig: the transforms and this camera's lens were advertised too.
    let advertised: Vec<&String> = seen.topics.values().collect();
    for topic in ["/foxglove/rig/transforms".to_string(), format!("/foxglove/camera/{}/calibration", names[1])] {
        assert!(advertised.contains(&&topic), "{topic} not advertised: {advertised:?}");
    }
    viewer.stop();
}

#[test]
fn a_pose_without_a_hand_draws_no_skeleton() {
    let prefix = prefix("nohand");
    let mut viewer = Viewer::start(&settings(&prefix, None)).unwrap();
    let mut publisher = PosePublisher::new(&prefix, Hand::Left).unwrap();
    let mut client = connect(viewer.port());
    let wanted = ["/foxglove/tracker/left/skeleton"];
    let mut seen = Seen::default();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !seen.last.contains_key(wanted[0]) {
        assert!(Instant::now() < deadline, "no skeleton message");
        let mut pose = tracked_pose();
        pose.status = 0;
        publisher.publish(&mut pose).unwrap();
        viewer.poll().unwrap();
        seen.read(&mut client, &wanted);
    }
    let skeleton = SceneUpdate::decode(&seen.last[wanted[0]].1[..]).unwrap();
    assert!(skeleton.entities.is_empty(), "{skeleton:?}");
    viewer.stop();
}

#[test]
fn an_address_other_than_loopback_is_refused() {
    let mut s = settings(&prefix("bind"), None);
    s.bind = IpAddr::V4(Ipv4Addr::UNSPECIFIED);
    let Err(e) = Viewer::start(&s) else { panic!("0.0.0.0 accepted") };
    assert!(matches!(e, ViewerError::NotLoopback(_)), "{e}");
    let text = e.to_string();
    assert!(text.contains("0.0.0.0") && text.contains("loopback") && text.contains("ssh -L"), "{text}");
}

#[test]
fn a_preview_of_another_layout_is_counted_and_not_shown() {
    let prefix = prefix("layout");
    let mut viewer = Viewer::start(&settings(&prefix, None)).unwrap();
    let node = create_node("viewer-test-publisher").unwrap();
    let service = open_preview_service(&node, &prefix, 0).unwrap();
    let publisher = service.publisher_builder().initial_max_slice_len(16).create().unwrap();
    let mut sample = publisher.loan_slice_uninit(16).unwrap();
    *sample.user_header_mut() =
        CameraPreviewHeader { layout_version: 99, camera_index: 0, width: 4, height: 4, ..Default::default() };
    sample.write_from_slice(&[7u8; 16]).send().unwrap();
    viewer.poll().unwrap();
    assert_eq!((viewer.counts().previews, viewer.counts().other_layout_previews), (0, 1), "{:?}", viewer.counts());
    assert!(!viewer.counts().messages.keys().any(|t| t.contains("/camera/")), "{:?}", viewer.counts().messages);
    viewer.stop();
}
