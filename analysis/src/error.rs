//! The one error type of the crate.

use thiserror::Error;

/// Why an analysis could not produce a number.
///
/// Every variant carries the numbers that make the message checkable; the
/// report turns these into per-item `{"status":"unavailable","reason":...}`.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AnalysisError {
    /// A slice that must hold samples is empty.
    #[error("signal `{signal}` is empty")]
    Empty { signal: &'static str },
    /// Two signals that must be sampled together differ in length.
    #[error("signal `{a}` has {len_a} samples but `{b}` has {len_b}")]
    LengthMismatch {
        a: &'static str,
        len_a: usize,
        b: &'static str,
        len_b: usize,
    },
    /// A NaN, infinite or implausibly large (> 1e12) sample.
    #[error(
        "signal `{signal}` has a non-finite or implausibly large (> 1e12) sample at index {index}"
    )]
    NonFinite { signal: &'static str, index: usize },
    /// Time does not increase strictly.
    #[error("time `t` does not increase strictly at index {index}")]
    TimeNotIncreasing { index: usize },
    /// Sample intervals vary more than the FFT-based methods allow.
    #[error(
        "sampling is not uniform: interval {dt_s:.3e} s at index {index} differs from the mean {mean_dt_s:.3e} s by more than {tolerance_pct} %"
    )]
    NonUniformSampling {
        index: usize,
        dt_s: f64,
        mean_dt_s: f64,
        tolerance_pct: f64,
    },
    /// A segment holds fewer samples or periods than the method needs.
    #[error("{what}: needs at least {needed}, got {got}")]
    TooShort {
        what: &'static str,
        needed: String,
        got: String,
    },
    /// A required channel of the log is absent.
    #[error("channel `{name}` is missing from the log")]
    MissingChannel { name: &'static str },
    /// An option is out of its valid range.
    #[error("option `{name}` = {value} is invalid: {expected}")]
    InvalidOption {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// The data hold no usable information for the metric.
    #[error("{0}")]
    Degenerate(String),
    /// The model refused a parameter or its simulation failed.
    #[error(transparent)]
    Plant(#[from] fmscope_plant::PlantError),
    /// A fit could not be done or did not converge.
    #[error("fit of the {subsystem} subsystem: {reason}")]
    Fit {
        subsystem: &'static str,
        reason: String,
    },
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, AnalysisError>;
