#![no_main]
//! Fuzz target: see `fmscope_ingest::fuzzing::parquet` for what must hold.
//!
//! polars-parquet 0.55.2 panics on some malformed footers (an `expect` in
//! its thrift decoder, `file_metadata_thrift.rs:350`, found by this target).
//! `fmscope_ingest::parquet` contains such a panic with `catch_unwind` and returns
//! `IngestError::Parquet`. libFuzzer's panic hook aborts before an unwind can
//! reach that guard, so this target installs a quiet hook instead; a panic
//! that escapes `ingest` still aborts the run (`fuzz_target!` catches the
//! unwind and aborts), so it is still a finding.

static QUIET_HOOK: std::sync::Once = std::sync::Once::new();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    QUIET_HOOK.call_once(|| std::panic::set_hook(Box::new(|_| {})));
    fmscope_ingest::fuzzing::parquet(data)
});
