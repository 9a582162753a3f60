#![no_main]
//! Fuzz target: see `ingest::fuzzing::csv` for what must hold.

libfuzzer_sys::fuzz_target!(|data: &[u8]| ingest::fuzzing::csv(data));
