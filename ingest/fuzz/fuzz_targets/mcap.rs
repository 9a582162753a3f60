#![no_main]
//! Fuzz target: see `fmscope_ingest::fuzzing::mcap` for what must hold.

libfuzzer_sys::fuzz_target!(|data: &[u8]| fmscope_ingest::fuzzing::mcap(data));
