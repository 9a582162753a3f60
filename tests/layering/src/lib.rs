//! No code: the rules are the test target `tests/layering.rs`, which reads
//! the workspace's manifests through `cargo metadata` and `cargo tree`.
