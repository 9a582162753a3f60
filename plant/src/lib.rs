//! The simulated axis (placeholder while the workspace is laid).
