//! Does the fused model run slower when it runs only once per camera frame? Times one ONNX
//! Runtime inference back to back and with a pause between runs (the daemon at 60 Hz sleeps
//! ~14 ms between frames), and with the end of the pause spent spinning instead of sleeping:
//! `cargo run --release --example duty_cycle`.

use std::time::{Duration, Instant};

use avi_htd::inference::{ContractModel, InferenceSettings, ModelInputs, ModelOutputs, load_runtime};

fn main() {
    let env = load_runtime(None).expect("ONNX Runtime (scripts/fetch-onnxruntime)");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/avi_ht_ume.onnx");
    let mut model = ContractModel::load(&env, &path, InferenceSettings::default()).expect("model");
    let mut inputs = ModelInputs::default();
    for (i, v) in inputs.crops.iter_mut().enumerate() {
        *v = (i % 251) as f32 / 251.0;
    }
    inputs.crop_valid = [1.0; 2];
    inputs.crop_intrinsics = [100.0, 47.5, 47.5, 100.0, 47.5, 47.5];
    let mut out = ModelOutputs::default();
    for _ in 0..50 {
        model.run(&inputs, &mut out).unwrap();
    }
    println!("| pause between runs | of it spinning | runs | p50 | p90 | p99 |");
    println!("|---|---|---|---|---|---|");
    // (pause, of which the last part is spent spinning instead of sleeping)
    for (pause_ms, spin_ms) in [(0u64, 0u64), (2, 0), (8, 0), (14, 0), (14, 1), (14, 3)] {
        let mut times = Vec::new();
        for _ in 0..400 {
            if pause_ms > spin_ms {
                std::thread::sleep(Duration::from_millis(pause_ms - spin_ms));
            }
            let spin_until = Instant::now() + Duration::from_millis(spin_ms);
            while Instant::now() < spin_until {
                std::hint::spin_loop();
            }
            let t = Instant::now();
            model.run(&inputs, &mut out).unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
        println!(
            "| {pause_ms} ms | {spin_ms} ms | {} | {:.3} ms | {:.3} ms | {:.3} ms |",
            times.len(),
            q(0.5),
            q(0.9),
            q(0.99)
        );
    }
}
