//! `avi_htd::fuzzing::glove_reports` under libFuzzer (`scripts/fuzz`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| avi_htd::fuzzing::glove_reports(data));
