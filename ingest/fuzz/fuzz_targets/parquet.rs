#![no_main]
//! Fuzz target: see `ingest::fuzzing::parquet` for what must hold.

libfuzzer_sys::fuzz_target!(|data: &[u8]| ingest::fuzzing::parquet(data));
