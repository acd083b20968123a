//! `avi-htd --record FILE`: what the live devices delivered (the glove's HID reports and device
//! information, every camera frame), the calibration the daemon ran with, and the poses it
//! published, into one MCAP recording that the replay reads back (`docs/recording.md`).
//!
//! The device and fusion threads hand copies to a writer thread through a bounded channel and
//! never wait for it: when the writer falls behind (a slow disk), items are dropped and counted,
//! the frame path is not slowed. Camera frames travel in buffers the writer hands back, so the
//! steady state allocates nothing. A size limit ends the recording (not the daemon).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};

use avi_ht_client::HandPose;
use avi_ht_core::hand::HandSide;
use avi_ht_core::recording::{CalibrationMessage, ImageHeader, RecordingError, RecordingWriter};
use avi_ht_drivers::glove::protocol::REPORT_LEN;

use crate::tracker::TrackerCalibration;

/// Items the channel holds: ~2 s of glove reports, frames and poses at 200/120/60 per second.
/// A slot is the size of the largest item, a pose (1.4 kB): 1.5 MB in all, allocated at start.
const QUEUE: usize = 1024;
/// Camera buffers in flight between the camera threads and the writer (~0.2 s of two cameras).
const FRAME_BUFFERS: usize = 24;

/// What `--record` asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSettings {
    pub path: PathBuf,
    /// Stop recording once this many bytes of messages were written (before compression).
    pub max_bytes: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("--record {path}: {source}")]
    Create { path: String, source: RecordingError },
    #[error("--record: cannot start the recording thread: {0}")]
    Thread(std::io::Error),
}

/// Which glove a glove item came from: `None` in a one-hand recording (the one-glove channels),
/// the glove's side in a two-hand one (`/glove/<side>/...`, `docs/recording.md`).
type GloveSide = Option<HandSide>;

enum Item {
    GloveInfo { glove: GloveSide, host_ns: u64, len: usize, bytes: [u8; REPORT_LEN] },
    GloveReport { glove: GloveSide, host_ns: u64, len: usize, bytes: [u8; REPORT_LEN] },
    Image { camera: usize, arrival_ns: u64, header: ImageHeader, pixels: Vec<u8> },
    Pose { log_ns: u64, pose: HandPose },
    Status { host_ns: u64, json: Vec<u8> },
}

/// Counters of a recording, for the daemon's report.
#[derive(Debug, Default)]
pub struct RecordCounters {
    pub written: AtomicU64,
    /// Items dropped because the writer was behind (or out of frame buffers).
    pub dropped: AtomicU64,
    pub bytes: AtomicU64,
    /// The size limit was reached: nothing more is recorded.
    pub full: AtomicBool,
}

/// The handle the device and fusion threads record through (cheap to clone).
#[derive(Clone)]
pub struct RecordTap {
    items: Sender<Item>,
    /// Free frame buffers: taken by the camera threads, given back by the writer (or by the
    /// tap itself when the item could not be queued).
    free: Receiver<Vec<u8>>,
    give_back: Sender<Vec<u8>>,
    counters: Arc<RecordCounters>,
    /// The glove this tap's glove items come from (`for_glove`).
    glove: GloveSide,
}

impl RecordTap {
    /// A tap whose glove items are the glove on `side`'s, for a two-hand recording.
    pub fn for_glove(&self, side: HandSide) -> RecordTap {
        RecordTap { glove: Some(side), ..self.clone() }
    }

    fn send(&self, item: Item) {
        if self.counters.full.load(Ordering::Relaxed) {
            return;
        }
        match self.items.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(item) | TrySendError::Disconnected(item)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                if let Item::Image { pixels, .. } = item {
                    let _ = self.give_back.try_send(pixels);
                }
            }
        }
    }

    /// The glove's device-information report, as read at a connect.
    pub fn glove_info(&self, host_ns: u64, report: &[u8]) {
        let (len, bytes) = fixed(report);
        self.send(Item::GloveInfo { glove: self.glove, host_ns, len, bytes });
    }

    /// One glove input report, as read.
    pub fn glove_report(&self, host_ns: u64, report: &[u8]) {
        let (len, bytes) = fixed(report);
        self.send(Item::GloveReport { glove: self.glove, host_ns, len, bytes });
    }

    /// One camera frame: `rows` of `width` bytes each `stride` apart, packed into a buffer from
    /// the pool (none free: the frame is dropped from the recording and counted).
    pub fn image(&self, camera: usize, arrival_ns: u64, header: ImageHeader, pixels: &[u8]) {
        if self.counters.full.load(Ordering::Relaxed) {
            return;
        }
        let Ok(mut buffer) = self.free.try_recv() else {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let (w, h, stride) = (header.width as usize, header.height as usize, header.stride as usize);
        buffer.clear();
        for row in 0..h {
            buffer.extend_from_slice(&pixels[row * stride..row * stride + w]);
        }
        let header = ImageHeader { stride: header.width, ..header };
        self.send(Item::Image { camera, arrival_ns, header, pixels: buffer });
    }

    /// The daemon's counters, serialised (every few seconds; the JSON is allocated, off the
    /// frame path). Anything `serde` can write as JSON; the daemon gives its `FusionStats`.
    pub fn status(&self, stats: &impl serde::Serialize) {
        if let Ok(json) = serde_json::to_vec(stats) {
            self.send(Item::Status { host_ns: avi_ht_core::clock::monotonic_ns(), json });
        }
    }

    /// A published pose, logged at its publish time (copied into the queue's slot: no
    /// allocation on the fusion thread).
    pub fn pose(&self, pose: &HandPose) {
        self.send(Item::Pose { log_ns: pose.publish_time_ns, pose: *pose });
    }
}

fn fixed(report: &[u8]) -> (usize, [u8; REPORT_LEN]) {
    let len = report.len().min(REPORT_LEN);
    let mut bytes = [0u8; REPORT_LEN];
    bytes[..len].copy_from_slice(&report[..len]);
    (len, bytes)
}

/// A recording in progress: the writer thread and the tap that feeds it.
pub struct Recorder {
    tap: Option<RecordTap>,
    writer: Option<JoinHandle<Result<(), RecordingError>>>,
    counters: Arc<RecordCounters>,
    path: PathBuf,
}

impl Recorder {
    /// Creates the file (an error names it) and starts the writer thread; the calibration goes
    /// in first, so that the replay tracks with what the daemon tracked with. `hands`: the hands
    /// the daemon tracks, first the one the calibration is said to be of; with two, each glove's
    /// tap is `RecordTap::for_glove`.
    pub fn start(
        settings: &RecordSettings,
        calibration: &TrackerCalibration,
        hands: &[HandSide],
        frame_bytes: usize,
    ) -> Result<Recorder, RecordError> {
        let side = hands.first().copied().unwrap_or(calibration.side);
        let other_hand = hands.get(1).copied();
        let names: Vec<String> = calibration.rig.cameras.iter().map(|c| c.name.clone()).collect();
        let create_error = |source| RecordError::Create { path: settings.path.display().to_string(), source };
        let mut writer = RecordingWriter::create(&settings.path, &names).map_err(create_error)?;
        let message = CalibrationMessage {
            camera_rig: calibration.rig.clone(),
            glove: calibration.glove.clone(),
            hand_side: side,
            hand_model: calibration.hand.clone(),
            other_hand_side: other_hand,
        };
        let now = avi_ht_core::clock::monotonic_ns();
        writer.calibration(now, &message).map_err(create_error)?;
        writer.metadata(live_metadata(calibration, side, other_hand)).map_err(create_error)?;
        let (items, received) = bounded(QUEUE);
        let (pool, free) = bounded(FRAME_BUFFERS);
        for _ in 0..FRAME_BUFFERS {
            let _ = pool.send(Vec::with_capacity(frame_bytes));
        }
        let counters = Arc::new(RecordCounters::default());
        let max_bytes = settings.max_bytes;
        let thread_counters = counters.clone();
        let give_back = pool.clone();
        let writer = std::thread::Builder::new()
            .name("avi-htd-record".into())
            .spawn(move || write_all(writer, received, pool, &thread_counters, max_bytes))
            .map_err(RecordError::Thread)?;
        Ok(Recorder {
            tap: Some(RecordTap { items, free, give_back, counters: counters.clone(), glove: None }),
            writer: Some(writer),
            counters,
            path: settings.path.clone(),
        })
    }

    pub fn tap(&self) -> Option<RecordTap> {
        self.tap.clone()
    }

    /// Ends the recording once every tap is dropped (the device threads have stopped): the
    /// writer drains what is queued and closes the file. A recording that failed (a full disk)
    /// says why in the summary: tracking went on, and the run's report is not lost to it.
    pub fn finish(mut self) -> RecordSummary {
        self.tap = None;
        let error = match self.writer.take().map(JoinHandle::join) {
            Some(Ok(Ok(()))) | None => None,
            Some(Ok(Err(e))) => Some(e.to_string()),
            Some(Err(_)) => Some("the recording thread panicked".to_string()),
        };
        RecordSummary {
            path: self.path.clone(),
            messages: self.counters.written.load(Ordering::Relaxed),
            dropped: self.counters.dropped.load(Ordering::Relaxed),
            bytes: self.counters.bytes.load(Ordering::Relaxed),
            size_limit_reached: self.counters.full.load(Ordering::Relaxed) && error.is_none(),
            error,
        }
    }
}

/// What a finished recording holds (the daemon's report, `record`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordSummary {
    pub path: PathBuf,
    pub messages: u64,
    pub dropped: u64,
    pub bytes: u64,
    pub size_limit_reached: bool,
    /// Why the recording stopped early (the file is then cut off there), if it did.
    pub error: Option<String>,
}

fn live_metadata(
    calibration: &TrackerCalibration,
    side: HandSide,
    other_hand: Option<HandSide>,
) -> std::collections::BTreeMap<String, String> {
    // As the simulator writes it: the hand, or "both".
    let side = if other_hand.is_some() { "both" } else { side.name() };
    std::collections::BTreeMap::from([
        ("hand_side".to_string(), side.to_string()),
        ("hand_scale".to_string(), calibration.hand.hand_scale.to_string()),
        ("recorder".to_string(), format!("avi-htd {}", env!("CARGO_PKG_VERSION"))),
    ])
}

fn write_all(
    mut writer: RecordingWriter,
    items: Receiver<Item>,
    pool: Sender<Vec<u8>>,
    counters: &RecordCounters,
    max_bytes: u64,
) -> Result<(), RecordingError> {
    let mut warned = false;
    for item in items.iter() {
        if counters.full.load(Ordering::Relaxed) {
            if let Item::Image { pixels, .. } = item {
                let _ = pool.try_send(pixels);
            }
            continue;
        }
        match write_one(&mut writer, item, &pool) {
            Ok(bytes) => {
                counters.written.fetch_add(1, Ordering::Relaxed);
                let total = counters.bytes.fetch_add(bytes as u64, Ordering::Relaxed) + bytes as u64;
                if total >= max_bytes && !warned {
                    warned = true;
                    counters.full.store(true, Ordering::Relaxed);
                    tracing::warn!("recording reached its size limit ({max_bytes} bytes): nothing more is recorded");
                }
            }
            Err(e) => {
                // Nothing more is written (the taps stop sending); tracking goes on.
                counters.full.store(true, Ordering::Relaxed);
                tracing::error!("recording stopped: {e}");
                return Err(e);
            }
        }
    }
    writer.finish()
}

/// Writes one item; returns its message bytes.
fn write_one(writer: &mut RecordingWriter, item: Item, pool: &Sender<Vec<u8>>) -> Result<usize, RecordingError> {
    let bytes = match item {
        Item::GloveInfo { glove, host_ns, len, bytes } => {
            match glove {
                Some(side) => writer.glove_info_of(side, host_ns, &bytes[..len])?,
                None => writer.glove_info(host_ns, &bytes[..len])?,
            }
            len
        }
        Item::GloveReport { glove, host_ns, len, bytes } => {
            match glove {
                Some(side) => writer.glove_report_of(side, host_ns, &bytes[..len])?,
                None => writer.glove_report(host_ns, &bytes[..len])?,
            }
            len
        }
        Item::Image { camera, arrival_ns, header, pixels } => {
            writer.image(camera, arrival_ns, &header, &pixels)?;
            let n = pixels.len();
            let _ = pool.try_send(pixels);
            n
        }
        Item::Pose { log_ns, pose } => {
            let hand = if pose.hand_side == 0 { "left" } else { "right" };
            writer.pose(hand, log_ns, pose.as_bytes())?;
            std::mem::size_of::<HandPose>()
        }
        Item::Status { host_ns, json } => {
            writer.daemon_status(host_ns, &json)?;
            json.len()
        }
    };
    Ok(bytes)
}

/// Whether `path` can be a new recording: its folder exists (checked at start, before any
/// device opens, so that a typo is an error at once).
pub fn check_path(path: &Path) -> Result<(), RecordError> {
    let folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if folder.is_dir() {
        Ok(())
    } else {
        Err(RecordError::Create {
            path: path.display().to_string(),
            source: RecordingError::Io {
                path: folder.display().to_string(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder"),
            },
        })
    }
}
