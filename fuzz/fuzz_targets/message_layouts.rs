//! `avi_htd::fuzzing::message_layouts` under libFuzzer (`scripts/fuzz`).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| avi_htd::fuzzing::message_layouts(data));
