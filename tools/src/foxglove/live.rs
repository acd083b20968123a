//! `avi-ht viewer`: the live view for development (`docs/foxglove.md`, "Live view"). A
//! subscriber like any app: it reads the daemon's poses (both hands) and, when the daemon
//! publishes it (`publish.camera_preview_hz`), its camera preview over iceoryx2, converts them
//! as `avi-ht foxglove` converts a recording (`super::Converter`), and serves them to Foxglove
//! with the `foxglove` crate's WebSocket server on a loopback address.
//!
//! Why a process of its own and not a server inside `avi-htd`: the daemon opens no network
//! socket and links no viewer (`tests/architecture.rs`), a viewer that stalls or crashes cannot
//! touch tracking, and the live view needs no daemon restart.

use std::collections::{BTreeMap, HashMap};
use std::net::IpAddr;
use std::sync::Arc;

use foxglove::{Encode, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use avi_ht_client::{
    CameraPreviewHeader, Hand, PREVIEW_LAYOUT_VERSION, PoseSubscriber, ServiceError, create_node, open_preview_service,
};
use avi_ht_core::camera::CameraRig;
use avi_ht_core::recording::topics;

use super::{Converter, FoxgloveError, Sink};

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error(
        "--bind {0}: the live view shows the cameras' images, so it listens on a loopback address only \
         (127.0.0.1 or ::1); from another machine, tunnel it: ssh -L 8765:127.0.0.1:8765 <headset>"
    )]
    NotLoopback(IpAddr),
    #[error("cannot start the Foxglove WebSocket server on {bind}:{port}: {reason}")]
    Server { bind: IpAddr, port: u16, reason: String },
    #[error(transparent)]
    Service(#[from] ServiceError),
    #[error(transparent)]
    Foxglove(#[from] FoxgloveError),
}

/// What the viewer subscribes to and where it listens.
#[derive(Debug, Clone)]
pub struct ViewerSettings {
    /// The daemon's `publish.service_prefix`.
    pub prefix: String,
    pub hands: Vec<Hand>,
    /// The daemon's rig (its cameras' names, lenses and places); without it the images are
    /// named by index and have no calibration or transforms.
    pub rig: Option<CameraRig>,
    /// Cameras whose preview to show (index order of the rig).
    pub cameras: usize,
    pub bind: IpAddr,
    /// 0: any free port (`Viewer::port` says which).
    pub port: u16,
}

/// What the viewer forwarded.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ViewerCounts {
    pub poses: u64,
    pub previews: u64,
    /// Previews of another layout version (a daemon of another release), not shown.
    pub other_layout_previews: u64,
    /// Messages sent to the WebSocket server, by Foxglove topic.
    pub messages: BTreeMap<String, u64>,
}

type PreviewSubscriber = Subscriber<ipc::Service, [u8], CameraPreviewHeader>;

pub struct Viewer {
    server: Option<WebSocketServerHandle>,
    sink: LiveSink,
    converter: Converter,
    names: Vec<String>,
    poses: Vec<(Hand, PoseSubscriber)>,
    previews: Vec<PreviewSubscriber>,
    prefix: String,
    /// CLOCK_REALTIME minus CLOCK_MONOTONIC (ns) at start: our times are monotonic, Foxglove's
    /// are since the Unix epoch.
    unix_offset_ns: u64,
    counts: ViewerCounts,
    // Declared last: ports must drop before their node.
    _node: Node<ipc::Service>,
}

impl Viewer {
    /// Subscribes and starts the server (it runs on its own threads until `stop`).
    pub fn start(settings: &ViewerSettings) -> Result<Viewer, ViewerError> {
        if !settings.bind.is_loopback() {
            return Err(ViewerError::NotLoopback(settings.bind));
        }
        let poses = settings
            .hands
            .iter()
            .map(|&h| PoseSubscriber::open(&settings.prefix, h).map(|s| (h, s)))
            .collect::<Result<Vec<_>, _>>()?;
        let node = create_node("avi-ht-viewer")?;
        let mut previews = Vec::with_capacity(settings.cameras);
        for camera in 0..settings.cameras {
            let service = open_preview_service(&node, &settings.prefix, camera)?;
            let name = avi_ht_client::preview_service_name(&settings.prefix, camera);
            let subscriber = service.subscriber_builder().create().map_err(|e| ServiceError::Port {
                name,
                port: "subscriber",
                reason: format!("{e:?}"),
            })?;
            previews.push(subscriber);
        }
        let context = foxglove::Context::new();
        let server = context
            .websocket_server()
            .name(format!("avi-ht viewer ({})", settings.prefix))
            .bind(settings.bind.to_string(), settings.port)
            .start_blocking()
            .map_err(|e| ViewerError::Server { bind: settings.bind, port: settings.port, reason: e.to_string() })?;
        let names = match &settings.rig {
            Some(rig) => rig.cameras.iter().map(|c| c.name.clone()).collect(),
            None => (0..settings.cameras).map(|i| i.to_string()).collect(),
        };
        let unix_offset_ns = unix_now_ns().saturating_sub(avi_ht_client::monotonic_ns());
        let mut viewer = Viewer {
            server: Some(server),
            sink: LiveSink::new(context),
            converter: Converter::default(),
            names,
            poses,
            previews,
            prefix: settings.prefix.clone(),
            unix_offset_ns,
            counts: ViewerCounts::default(),
            _node: node,
        };
        if let Some(rig) = &settings.rig {
            let t = viewer.unix_time(avi_ht_client::monotonic_ns());
            viewer.converter.rig(&mut viewer.sink, t, rig)?;
        }
        Ok(viewer)
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Poses and camera previews forwarded so far (cheap: for a loop's checks).
    pub fn forwarded(&self) -> (u64, u64) {
        (self.counts.poses, self.counts.previews)
    }

    /// What the viewer has forwarded so far, with the messages sent by topic.
    pub fn counts(&self) -> ViewerCounts {
        ViewerCounts { messages: self.sink.sent(), ..self.counts.clone() }
    }

    /// Foxglove clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, WebSocketServerHandle::client_count)
    }

    fn unix_time(&self, monotonic_ns: u64) -> u64 {
        monotonic_ns.saturating_add(self.unix_offset_ns)
    }

    /// Forwards every pose and preview that came since the last call; returns how many.
    pub fn poll(&mut self) -> Result<usize, ViewerError> {
        let mut forwarded = 0;
        for (hand, subscriber) in &self.poses {
            while let Some(pose) = subscriber.try_receive()? {
                let t = pose.publish_time_ns.saturating_add(self.unix_offset_ns);
                self.converter.pose(&mut self.sink, t, hand.name(), &pose)?;
                self.counts.poses += 1;
                forwarded += 1;
            }
        }
        for (index, subscriber) in self.previews.iter().enumerate() {
            // The newest only: a viewer wants what the camera sees now.
            let mut newest = None;
            loop {
                match subscriber.receive() {
                    Ok(Some(sample)) => newest = Some(sample),
                    Ok(None) => break,
                    Err(e) => {
                        let name = avi_ht_client::preview_service_name(&self.prefix, index);
                        return Err(ServiceError::Receive { name, reason: format!("{e:?}") }.into());
                    }
                }
            }
            let Some(sample) = newest else { continue };
            let header = *sample.user_header();
            let pixels = sample.payload();
            let n = header.width as usize * header.height as usize;
            if header.layout_version != PREVIEW_LAYOUT_VERSION || pixels.len() < n {
                self.counts.other_layout_previews += 1;
                continue;
            }
            let name = self.names.get(index).cloned().unwrap_or_else(|| index.to_string());
            let t = header.capture_time_ns.saturating_add(self.unix_offset_ns);
            self.converter.image(
                &mut self.sink,
                t,
                &name,
                header.width,
                header.height,
                header.width as usize,
                pixels,
            )?;
            self.counts.previews += 1;
            forwarded += 1;
        }
        Ok(forwarded)
    }

    /// Stops the server (its clients are disconnected).
    pub fn stop(mut self) {
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
    }
}

fn unix_now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The WebSocket server's side of [`Sink`]: a channel per topic in the server's context, made
/// (with its schema) on the topic's first message, and the messages sent on it.
struct LiveSink {
    context: Arc<foxglove::Context>,
    channels: HashMap<String, (Arc<RawChannel>, u64)>,
    buffer: Vec<u8>,
}

impl LiveSink {
    fn new(context: Arc<foxglove::Context>) -> LiveSink {
        LiveSink { context, channels: HashMap::new(), buffer: Vec::new() }
    }

    /// Sends `self.buffer` on `topic`'s channel; `schema` is asked for only to make the channel.
    fn send(
        &mut self,
        topic: &str,
        schema: impl FnOnce() -> Option<Schema>,
        encoding: impl FnOnce() -> String,
        t: u64,
    ) -> Result<(), FoxgloveError> {
        let meta = PartialMetadata { log_time: Some(t) };
        if let Some((channel, sent)) = self.channels.get_mut(topic) {
            channel.log_with_meta(&self.buffer, meta);
            *sent += 1;
            return Ok(());
        }
        let channel = self
            .context
            .channel_builder(topic)
            .schema(schema())
            .message_encoding(encoding())
            .build_raw()
            .map_err(|e| FoxgloveError::Encode { schema: "channel", message: format!("{topic}: {e}") })?;
        channel.log_with_meta(&self.buffer, meta);
        self.channels.insert(topic.to_string(), (channel, 1));
        Ok(())
    }

    /// Messages sent, by topic.
    fn sent(&self) -> BTreeMap<String, u64> {
        self.channels.iter().map(|(topic, (_, n))| (topic.clone(), *n)).collect()
    }
}

impl Sink for LiveSink {
    fn log<T: Encode>(&mut self, topic: &str, t: u64, message: &T) -> Result<(), FoxgloveError> {
        self.buffer.clear();
        message
            .encode(&mut self.buffer)
            .map_err(|e| FoxgloveError::Encode { schema: std::any::type_name::<T>(), message: e.to_string() })?;
        self.send(topic, T::get_schema, T::get_message_encoding, t)
    }

    fn json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        t: u64,
        value: &serde_json::Value,
    ) -> Result<(), FoxgloveError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, value)
            .map_err(|e| FoxgloveError::Encode { schema: "json", message: e.to_string() })?;
        let schema = || Some(Schema::new(schema_name, topics::JSON_SCHEMA, schema.as_bytes().to_vec()));
        self.send(topic, schema, || topics::JSON.to_string(), t)
    }
}
