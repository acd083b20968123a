//! Every committed fuzzing input (`fuzz/corpus/<target>/`: the seeds from the simulator and the
//! deploy files, and whatever the fuzzers kept as new coverage; `fuzz/artifacts/` once held
//! crashes, and those inputs join the corpus when fixed) goes through its entry point in
//! `avi_htd::fuzzing` on the stable toolchain: a regression of any parser on any of them fails
//! here, in CI, without libFuzzer.

use std::path::PathBuf;

#[test]
fn every_corpus_input_passes_its_parser() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz").join("corpus");
    let mut total = 0;
    for (name, entry) in avi_htd::fuzzing::TARGETS {
        let dir = root.join(name);
        let mut inputs: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (scripts/fuzz-seeds makes the seeds)", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "{name}: no corpus");
        for input in &inputs {
            let bytes = std::fs::read(input).unwrap();
            let outcome = std::panic::catch_unwind(|| entry(&bytes));
            assert!(outcome.is_ok(), "{name} panicked on {}", input.display());
        }
        total += inputs.len();
    }
    assert!(total >= 15, "{total} inputs in all: the seeds alone are 18");
}
