//! Integration tests of the ingest crate, one module per topic.

mod bad_input;
mod common;
mod conformance;
mod live;
mod roundtrip;
