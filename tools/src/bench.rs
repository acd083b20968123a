//! `avi-ht bench`: the latency harness. It runs the real daemon (`avi-htd`, another process) on
//! a recording replayed at the recorded 60 Hz / 200 Hz, with subscribers in further processes
//! (`avi-ht bench-subscriber`), and gathers: end-to-end latency from mid-exposure to a
//! subscriber holding the pose, publish-to-receive latency, each stage of the daemon (from its
//! run report), poses lost, and the daemon's CPU and memory.

use std::path::Path;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use avi_ht_client::{Hand, PoseSubscriber, ServiceError};

use avi_ht_core::clock::monotonic_ns;
use avi_htd::daemon::timings::LatencySummary;

/// How a bench subscriber waits for poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wait {
    /// Spins on `try_receive` (a game loop polling each frame, at its lowest latency; a core).
    Busy,
    /// Sleeps on the daemon's event between poses (no busy CPU; adds an OS wake-up).
    Event,
}

impl Wait {
    /// The name `avi-ht bench --subscriber` takes.
    pub fn name(self) -> &'static str {
        match self {
            Wait::Busy => "busy",
            Wait::Event => "event",
        }
    }
}

/// What one subscriber measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SubscriberReport {
    pub wait: Wait,
    pub received: u64,
    /// Poses missing between received ones (sequence jumps: this subscriber's buffer overflowed).
    pub sequence_gaps: u64,
    /// Camera frames the daemon said it dropped (sum of `dropped_frames`).
    pub daemon_dropped_frames: u64,
    /// Mid-exposure to this process holding the pose.
    pub capture_to_receive: LatencySummary,
    /// The daemon's publish to this process holding the pose (the IPC itself).
    pub publish_to_receive: LatencySummary,
    /// Capture to receive, per minute of the run (a soak's latency over time: flat or not).
    #[serde(default)]
    pub capture_to_receive_by_minute: Vec<LatencySummary>,
    /// How old the newest pose this process held was at every millisecond of the run (from its
    /// first pose to its last): what a renderer reading the newest pose at an arbitrary instant
    /// sees (`pose_age_at_instants`); its capture time is the camera's mid-exposure, or the
    /// newest glove sample's for a glove-rate pose.
    #[serde(default)]
    pub pose_age_at_instants: Option<LatencySummary>,
    /// The same over the instants whose newest pose said `HAND_PRESENT` (the hand tracked:
    /// glove-rate poses come then; while the hand is lost only the camera's do), and the share
    /// of the instants those are.
    #[serde(default)]
    pub pose_age_with_hand: Option<LatencySummary>,
    #[serde(default)]
    pub instants_with_hand: f64,
}

/// One pose as a subscriber held it, for the ages at instants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    pub receive_ns: u64,
    pub capture_ns: u64,
    pub hand_present: bool,
}

/// The age of the newest pose held at each instant `step_ns` apart from the first receive to
/// the last (`received` in the order received, host ns); with `only_with_hand`, at the instants
/// whose newest pose said `HAND_PRESENT` only.
pub fn pose_age_at_instants(received: &[Held], step_ns: u64, only_with_hand: bool) -> Histogram<u64> {
    let mut ages = histogram();
    let (Some(first), Some(last)) = (received.first(), received.last()) else { return ages };
    let mut newest = 0usize;
    let mut t = first.receive_ns;
    while t <= last.receive_ns {
        while newest + 1 < received.len() && received[newest + 1].receive_ns <= t {
            newest += 1;
        }
        let held = &received[newest];
        if held.hand_present || !only_with_hand {
            ages.saturating_record(t.saturating_sub(held.capture_ns));
        }
        t += step_ns.max(1);
    }
    ages
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid histogram bounds")
}

/// Receives poses until none has come for `idle` after the first one (or `give_up` passes
/// without any). Records the latencies of every pose.
pub fn run_subscriber(
    prefix: &str,
    hand: Hand,
    wait: Wait,
    idle: Duration,
    give_up: Duration,
    ready: impl FnOnce(),
) -> Result<SubscriberReport, ServiceError> {
    let poses = PoseSubscriber::open(prefix, hand)?;
    ready();
    let (mut capture, mut ipc) = (histogram(), histogram());
    let mut by_minute: Vec<Histogram<u64>> = Vec::new();
    let (mut received, mut gaps, mut dropped) = (0u64, 0u64, 0u64);
    let mut last_sequence: Option<u64> = None;
    // Every pose held, for the ages at instants (a bench process: a soak's 100 k poses are
    // 2.4 MB).
    let mut timeline: Vec<Held> = Vec::new();
    let started = Instant::now();
    let mut last_pose = Instant::now();
    loop {
        let pose = match wait {
            Wait::Busy => poses.try_receive()?,
            Wait::Event => poses.wait(Duration::from_millis(50))?,
        };
        let Some(p) = pose else {
            let quiet = if received > 0 { last_pose.elapsed() > idle } else { started.elapsed() > give_up };
            if quiet {
                break;
            }
            if wait == Wait::Busy {
                std::hint::spin_loop();
            }
            continue;
        };
        let now = monotonic_ns();
        last_pose = Instant::now();
        received += 1;
        timeline.push(Held {
            receive_ns: now,
            capture_ns: p.capture_time_ns,
            hand_present: p.has(avi_ht_client::status::HAND_PRESENT),
        });
        capture.saturating_record(now.saturating_sub(p.capture_time_ns));
        let minute = (started.elapsed().as_secs() / 60) as usize;
        if by_minute.len() <= minute {
            // Once a minute: the histogram of the minute that starts.
            by_minute.resize_with(minute + 1, histogram);
        }
        by_minute[minute].saturating_record(now.saturating_sub(p.capture_time_ns));
        ipc.saturating_record(now.saturating_sub(p.publish_time_ns));
        dropped += p.dropped_frames as u64;
        if let Some(last) = last_sequence {
            gaps += p.sequence.saturating_sub(last + 1);
        }
        last_sequence = Some(p.sequence);
    }
    let (all, with_hand) =
        (pose_age_at_instants(&timeline, 1_000_000, false), pose_age_at_instants(&timeline, 1_000_000, true));
    let instants_with_hand = if all.len() > 0 { with_hand.len() as f64 / all.len() as f64 } else { 0.0 };
    let pose_age_with_hand = (with_hand.len() > 0).then(|| LatencySummary::of(&with_hand));
    Ok(SubscriberReport {
        wait,
        received,
        sequence_gaps: gaps,
        daemon_dropped_frames: dropped,
        capture_to_receive: LatencySummary::of(&capture),
        publish_to_receive: LatencySummary::of(&ipc),
        capture_to_receive_by_minute: by_minute.iter().filter(|h| h.len() > 0).map(LatencySummary::of).collect(),
        pose_age_at_instants: (timeline.len() > 1).then(|| LatencySummary::of(&all)),
        pose_age_with_hand,
        instants_with_hand,
    })
}

/// CPU time and memory of a process, from `/proc`.
#[derive(Debug, Clone, Copy, Default)]
pub struct ProcessSample {
    /// User + system CPU time, seconds.
    pub cpu_s: f64,
    /// Resident set size, bytes (includes touched pages of memory-mapped files: a replay's
    /// recording).
    pub rss_bytes: u64,
    /// Resident anonymous memory (heap, stacks): the process's own memory, bytes.
    pub rss_anon_bytes: u64,
    /// Open file descriptors.
    pub fds: u64,
}

/// User + system CPU seconds from a `/proc/.../stat` file.
fn cpu_seconds(stat_path: &str) -> Option<f64> {
    let stat = std::fs::read_to_string(stat_path).ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let after = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = after.split_whitespace().collect();
    // SAFETY: sysconf is always safe to call.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / ticks)
}

/// CPU seconds of each thread of `pid`, by thread name (threads of one name are added up).
pub fn thread_cpu(pid: u32) -> std::collections::BTreeMap<String, f64> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return out };
    for task in tasks.flatten() {
        let dir = task.path();
        let name = std::fs::read_to_string(dir.join("comm")).unwrap_or_default().trim().to_string();
        if let Some(cpu) = cpu_seconds(&dir.join("stat").display().to_string()) {
            *out.entry(name).or_insert(0.0) += cpu;
        }
    }
    out
}

pub fn sample_process(pid: u32) -> Option<ProcessSample> {
    let cpu_s = cpu_seconds(&format!("/proc/{pid}/stat"))?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kib = |key: &str| -> u64 {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count() as u64);
    Some(ProcessSample { cpu_s, rss_bytes: kib("VmRSS:") * 1024, rss_anon_bytes: kib("RssAnon:") * 1024, fds })
}

/// The daemon's CPU use over a steady stretch and its peak memory.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcessReport {
    /// Share of one core used between `steady_from_s` and the end of the replay.
    pub cpu_percent_of_one_core: f64,
    pub steady_from_s: f64,
    pub steady_s: f64,
    /// Peak resident memory, including the memory-mapped recording a replay reads.
    pub peak_rss_mib: f64,
    /// Peak resident anonymous memory: what the daemon itself holds.
    pub peak_rss_anon_mib: f64,
    /// Share of one core per thread name over the same stretch (the replay thread's MCAP
    /// decoding is work a live daemon does not have).
    pub cpu_percent_by_thread: std::collections::BTreeMap<String, f64>,
    /// Resident anonymous memory (MiB) and open file descriptors at the end of each minute of
    /// the run, the last entry at its end: a soak's leaks show as a climb.
    #[serde(default)]
    pub rss_anon_mib_by_minute: Vec<f64>,
    #[serde(default)]
    pub fds_by_minute: Vec<u64>,
}

/// Samples `pid` every 100 ms until it exits; CPU is measured from `steady_after` on (the start
/// loads the models and searches for the hand).
pub fn watch_process(pid: u32, steady_after: Duration, mut exited: impl FnMut() -> bool) -> ProcessReport {
    let started = Instant::now();
    let mut first: Option<(Instant, ProcessSample, std::collections::BTreeMap<String, f64>)> = None;
    let mut last: Option<(Instant, ProcessSample, std::collections::BTreeMap<String, f64>)> = None;
    let (mut peak, mut peak_anon) = (0u64, 0u64);
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    let (mut rss_by_minute, mut fds_by_minute) = (Vec::new(), Vec::new());
    let mut latest: Option<ProcessSample> = None;
    while !exited() {
        if let Some(s) = sample_process(pid) {
            peak = peak.max(s.rss_bytes);
            peak_anon = peak_anon.max(s.rss_anon_bytes);
            let minute = (started.elapsed().as_secs() / 60) as usize;
            if let Some(prev) = latest
                && minute > rss_by_minute.len()
            {
                rss_by_minute.push(mib(prev.rss_anon_bytes));
                fds_by_minute.push(prev.fds);
            }
            latest = Some(s);
            let now = Instant::now();
            let threads = thread_cpu(pid);
            if now.duration_since(started) >= steady_after && first.is_none() {
                first = Some((now, s, threads.clone()));
            }
            // A thread that ended (the replay) keeps its last reading.
            let mut seen = last.map(|l| l.2).unwrap_or_default();
            seen.extend(threads);
            last = Some((now, s, seen));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if let Some(end) = latest {
        rss_by_minute.push(mib(end.rss_anon_bytes));
        fds_by_minute.push(end.fds);
    }
    let mut report = ProcessReport {
        peak_rss_mib: mib(peak),
        peak_rss_anon_mib: mib(peak_anon),
        rss_anon_mib_by_minute: rss_by_minute,
        fds_by_minute,
        ..Default::default()
    };
    if let (Some((t0, a, ta)), Some((t1, b, tb))) = (first, last) {
        let wall = t1.duration_since(t0).as_secs_f64();
        if wall > 0.0 {
            report.cpu_percent_of_one_core = 100.0 * (b.cpu_s - a.cpu_s) / wall;
            for (name, end) in &tb {
                let begin = ta.get(name).copied().unwrap_or(0.0);
                report.cpu_percent_by_thread.insert(name.clone(), 100.0 * (end - begin) / wall);
            }
            report.steady_from_s = t0.duration_since(started).as_secs_f64();
            report.steady_s = wall;
        }
    }
    report
}

/// ONNX Runtime settings a bench run tries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchInference {
    pub intra_threads: usize,
    pub spinning: bool,
}

/// Replay settings of a bench run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchReplay {
    /// The recording played this many times over (a long soak from a short recording).
    pub loops: u32,
    /// A pose for every glove sample between camera frames too (`publish.glove_rate_poses`).
    pub glove_rate_poses: bool,
}

/// The daemon config for a harness run: `recording` replayed at `pace` ("realtime" for the
/// bench, "fast" for `avi-ht eval`), the models in `models`.
pub fn daemon_config(
    recording: &Path,
    models: &Path,
    hand: Hand,
    mode: &str,
    pace: &str,
    replay: BenchReplay,
    inference: BenchInference,
) -> String {
    format!(
        "hand = \"{}\"\nmode = \"{mode}\"\n[source]\nkind = \"replay\"\nrecording = {:?}\npace = \"{pace}\"\nloops = {}\n\
         [inference]\nfused_model = {:?}\nvision_model = {:?}\nimu_model = {:?}\ndetector_model = {:?}\nintra_threads = {}\nspinning = {}\n\
         [publish]\nglove_rate_poses = {}\n",
        hand.name(),
        recording,
        replay.loops,
        models.join("avi_ht_ume.onnx"),
        models.join("umetrack_vision.onnx"),
        models.join("imu_tracker.onnx"),
        models.join("hand_detector.onnx"),
        inference.intra_threads,
        inference.spinning,
        replay.glove_rate_poses,
    )
}

/// What the IPC comparison measured: the same 560-byte pose over iceoryx2 and over a Unix-domain
/// datagram socket, sent alternately by one process and polled by another.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IpcComparison {
    pub messages: u64,
    pub rate_hz: f64,
    pub iceoryx2: LatencySummary,
    pub unix_socket: LatencySummary,
    pub iceoryx2_received: u64,
    pub unix_socket_received: u64,
}

/// The pose's bytes, as they travel over the socket (the payload has no padding: `docs/ipc.md`).
fn pose_bytes(p: &avi_ht_client::HandPose) -> &[u8] {
    // SAFETY: HandPose is repr(C), Copy, with no implicit padding (client/tests/layout.rs), so
    // every byte is initialised; the slice lives no longer than the borrow of `p`.
    unsafe { std::slice::from_raw_parts((p as *const avi_ht_client::HandPose).cast::<u8>(), size_of_val(p)) }
}

/// Why the IPC comparison could not run.
#[derive(Debug, thiserror::Error)]
pub enum IpcBenchError {
    #[error(transparent)]
    Service(#[from] avi_ht_client::ServiceError),
    #[error(transparent)]
    Publish(#[from] avi_htd::daemon::publish::PublishError),
    #[error("unix socket {path}: {source}")]
    Socket { path: String, source: std::io::Error },
    #[error("unix socket: a {0}-byte datagram, not a pose")]
    Datagram(usize),
}

/// Sender side: `messages` poses at `rate_hz`, each over both transports (alternating which goes
/// first), stamped just before each send.
pub fn ipc_send(prefix: &str, socket: &Path, messages: u64, rate_hz: f64) -> Result<(), IpcBenchError> {
    let socket_error = |source| IpcBenchError::Socket { path: socket.display().to_string(), source };
    let mut publisher = avi_htd::daemon::publish::PosePublisher::new(prefix, Hand::Right)?;
    let uds = std::os::unix::net::UnixDatagram::unbound().map_err(socket_error)?;
    let mut pose = avi_ht_client::HandPose::empty();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    for k in 0..messages {
        let due = start + period * k as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let send_uds = |pose: &mut avi_ht_client::HandPose| -> Result<(), IpcBenchError> {
            pose.sequence = k;
            pose.publish_time_ns = monotonic_ns();
            uds.send_to(pose_bytes(pose), socket).map(|_| ()).map_err(socket_error)
        };
        if k % 2 == 0 {
            publisher.publish(&mut pose)?;
            send_uds(&mut pose)?;
        } else {
            send_uds(&mut pose)?;
            publisher.publish(&mut pose)?;
        }
    }
    Ok(())
}

/// Receiver side: polls both transports in one loop until `messages` came on each or `give_up`.
pub fn ipc_receive(
    prefix: &str,
    socket: &Path,
    messages: u64,
    rate_hz: f64,
    give_up: Duration,
    ready: impl FnOnce(),
) -> Result<IpcComparison, IpcBenchError> {
    let socket_error = |source| IpcBenchError::Socket { path: socket.display().to_string(), source };
    let poses = PoseSubscriber::open(prefix, Hand::Right)?;
    std::fs::remove_file(socket).ok();
    let uds = std::os::unix::net::UnixDatagram::bind(socket).map_err(socket_error)?;
    uds.set_nonblocking(true).map_err(socket_error)?;
    ready();
    let (mut h_iox, mut h_uds) = (histogram(), histogram());
    let (mut n_iox, mut n_uds) = (0u64, 0u64);
    // One byte more than a pose, so that a longer datagram shows as one instead of being cut to fit.
    let mut buf = [0u8; size_of::<avi_ht_client::HandPose>() + 1];
    let started = Instant::now();
    while (n_iox < messages || n_uds < messages) && started.elapsed() < give_up {
        if let Some(p) = poses.try_receive()? {
            h_iox.saturating_record(monotonic_ns().saturating_sub(p.publish_time_ns));
            n_iox += 1;
        }
        match uds.recv(&mut buf) {
            Ok(n) if n == size_of::<avi_ht_client::HandPose>() => {
                let now = monotonic_ns();
                let at = std::mem::offset_of!(avi_ht_client::HandPose, publish_time_ns);
                let sent = u64::from_ne_bytes(buf[at..at + 8].try_into().expect("8 bytes"));
                h_uds.saturating_record(now.saturating_sub(sent));
                n_uds += 1;
            }
            Ok(n) => return Err(IpcBenchError::Datagram(n)),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => return Err(socket_error(e)),
        }
    }
    std::fs::remove_file(socket).ok();
    Ok(IpcComparison {
        messages,
        rate_hz,
        iceoryx2: LatencySummary::of(&h_iox),
        unix_socket: LatencySummary::of(&h_uds),
        iceoryx2_received: n_iox,
        unix_socket_received: n_uds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_pose_s_age_at_every_instant() {
        // A pose every 16 ms, each received 10 ms after its capture: at any instant the newest
        // one is 10 to 26 ms old, 18 ms at the median.
        let ms = 1_000_000u64;
        let held = |receive_ns, capture_ns, hand_present| Held { receive_ns, capture_ns, hand_present };
        let received: Vec<Held> =
            (0..100).map(|k| held(1000 * ms + k * 16 * ms + 10 * ms, 1000 * ms + k * 16 * ms, true)).collect();
        let ages = pose_age_at_instants(&received, ms, false);
        assert_eq!(ages.len(), 99 * 16 + 1);
        // (The histogram keeps 3 significant digits.)
        let at = |v: u64| v as f64 / ms as f64;
        assert!((at(ages.min()) - 10.0).abs() < 0.02, "{}", at(ages.min()));
        assert!((25.0..=26.05).contains(&at(ages.max())), "{}", at(ages.max()));
        let p50 = ages.value_at_quantile(0.5) as f64 / ms as f64;
        assert!((17.0..=19.0).contains(&p50), "{p50}");
        // Twice as many poses in between (glove-rate): half the spread.
        let dense: Vec<Held> =
            (0..200).map(|k| held(1000 * ms + k * 8 * ms + 10 * ms, 1000 * ms + k * 8 * ms, true)).collect();
        assert!(at(pose_age_at_instants(&dense, ms, false).max()) <= 18.05);
        assert_eq!(pose_age_at_instants(&[], ms, false).len(), 0);
        // Only the instants whose newest pose has a hand: every other pose without one leaves
        // half of the instants, the same ages.
        let half: Vec<Held> =
            received.iter().enumerate().map(|(k, h)| Held { hand_present: k % 2 == 0, ..*h }).collect();
        let with_hand = pose_age_at_instants(&half, ms, true);
        assert_eq!(with_hand.len(), 50 * 16);
        assert!((at(with_hand.min()) - 10.0).abs() < 0.02 && at(with_hand.max()) <= 26.05);
        assert_eq!(pose_age_at_instants(&half, ms, false).len(), ages.len());
    }
}
