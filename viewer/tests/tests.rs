//! Integration tests of fmscope-viewer, one binary. `val_rerun_sdk_*`
//! read what we write with the official Python SDK (rerun-sdk 0.36.3);
//! `val_browser_*` open it in the rerun web viewer in headless Chromium;
//! `inv_*` are bad-input and layout invariants.

mod support;

mod browser;
mod roundtrip;
