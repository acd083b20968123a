//! Accuracy of the glove clock mapping (`timing::ClockMapper`, through `features::ImuStream`, the
//! code the daemon runs) on simulated USB delivery: jitter, scheduling hiccups, lost reports and
//! crystal drift. `cargo run --release --example clock_mapping`.
//!
//! Error = mapped host time of a sample - the true host time of its sampling instant, after the
//! first 2 s (the mapping settles after its first 1-s block). "Naive" is what a tracker without
//! a mapping would use: the receive time of the sample's first report minus the same fixed latency.

use avi_ht_core::camera::CameraRig;
use avi_ht_core::features::{ImuScales, ImuStream};
use avi_ht_core::glove::GloveCalibration;
use avi_ht_core::hand::default_left_hand;
use avi_ht_sim::clock::ClockSpec;
use avi_ht_sim::session::{SessionConfig, SimSession};
use avi_ht_tools::dataset::SIM_GLOVE_FIXED_LATENCY_NS;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p / 100.0).round() as usize]
}

fn main() {
    let glove = GloveCalibration::default_for(&default_left_hand());
    let base = ClockSpec::default();
    let variants = [
        ("default (30 ppm, 150 us jitter, 0.3% hiccups <= 8 ms)", base),
        (
            "harsh (100 ppm, 600 us jitter, 3% hiccups <= 20 ms, 1% loss)",
            ClockSpec {
                drift_ppm_sigma: 100.0,
                host_jitter_mean_s: 600e-6,
                hiccup_probability: 0.03,
                hiccup_max_s: 20e-3,
                report_loss: 0.01,
                ..base
            },
        ),
    ];
    println!(
        "| delivery | sessions | samples | mapped: median | p5..p95 | p99.9 abs | max abs | within a session p0.1..p99.9 | naive: median | p5..p95 | p99.9 abs |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, spec) in variants {
        let (mut mapped, mut naive) = (Vec::new(), Vec::new());
        let sessions = 8;
        let mut within = Vec::new();
        for k in 0..sessions {
            let start = mapped.len();
            let mut config = SessionConfig::new(k % 18, 10 + k as u32, 0, 60.0);
            config.clock = spec;
            let s = SimSession::new(config, &CameraRig::default_rig(), &glove).unwrap();
            let (reports, _) = s.glove_reports();
            let mut stream = ImuStream::new(ImuScales::new(&s.device_info(), &s.glove), SIM_GLOVE_FIXED_LATENCY_NS);
            let first = u16::from_le_bytes([reports[0].bytes[2], reports[0].bytes[3]]) as u64;
            let mut first_receive = std::collections::HashMap::new();
            for r in &reports {
                let seq = u16::from_le_bytes([r.bytes[2], r.bytes[3]]);
                first_receive.entry(seq).or_insert(r.host_receive_ns);
                let Some(sample) = stream.push_report(&r.bytes, r.host_receive_ns) else { continue };
                let t = s.clock.sample_time(sample.sequence - first, 5000);
                if t < 2.0 {
                    continue;
                }
                let truth = s.clock.host_ns(t) as f64;
                mapped.push((sample.host_time_ns as f64 - truth) * 1e-3);
                let received = first_receive.remove(&(sample.sequence as u16)).unwrap_or(r.host_receive_ns);
                naive.push((received as f64 - SIM_GLOVE_FIXED_LATENCY_NS as f64 - truth) * 1e-3);
            }
            // Within a session: the spread around the session's own median (what jitter leaves).
            let mut own: Vec<f64> = mapped[start..].to_vec();
            own.sort_by(f64::total_cmp);
            let median = percentile(&own, 50.0);
            within.extend(own.iter().map(|e| e - median));
        }
        within.sort_by(f64::total_cmp);
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let mut abs: Vec<f64> = v.iter().map(|e| e.abs()).collect();
            abs.sort_by(f64::total_cmp);
            (percentile(v, 50.0), percentile(v, 5.0), percentile(v, 95.0), percentile(&abs, 99.9), *abs.last().unwrap())
        };
        let (m50, m5, m95, m999, mmax) = stats(&mut mapped);
        let (n50, n5, n95, n999, _) = stats(&mut naive);
        println!(
            "| {name} | {sessions} x 60 s | {} | {m50:.0} us | {m5:.0}..{m95:.0} us | {m999:.0} us | {mmax:.0} us | {:.0}..{:.0} us | {n50:.0} us | {n5:.0}..{n95:.0} us | {n999:.0} us |",
            mapped.len(),
            percentile(&within, 0.1),
            percentile(&within, 99.9)
        );
    }
}
