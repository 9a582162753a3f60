//! Integration tests of the ingest crate, one module per topic.

mod bad_input;
mod common;
mod conformance;
mod fuzz_corpus;
mod live;
mod memory;
mod parquet_fast;
mod roundtrip;
mod synthetic_mcap;
