//! fmscope-analysis: the performance measures of Vu & Thamm (SPIE 8015,
//! 2011) on sampled signals (`&\[f64\]`), from step metrics to the closed-loop
//! specification. The principal entry point is
//! [`report::analyse_run`], which turns one run's [`report::RunSignals`] into a
//! serialisable [`report::RunReport`]; every item that cannot be measured is a
//! [`metric::Metric::Unavailable`] with its reason, never NaN.
//!
//! ```
//! use fmscope_analysis::sine::dwell_response;
//! let fs = 1000.0;
//! let t: Vec<f64> = (0..2000).map(|i| i as f64 / fs).collect();
//! let u: Vec<f64> = t.iter().map(|t| (2.0 * std::f64::consts::PI * 5.0 * t).sin()).collect();
//! // The output: half the amplitude, 2 ms late.
//! let y: Vec<f64> = t.iter().map(|t| 0.5 * (2.0 * std::f64::consts::PI * 5.0 * (t - 0.002)).sin()).collect();
//! let p = dwell_response(&t, &u, &y, 5.0).unwrap();
//! assert!((p.gain - 0.5).abs() < 1e-9);
//! assert!((p.delay_s - 0.002).abs() < 1e-9);
//! ```

pub mod band;
pub mod diagnose;
pub mod error;
pub mod fit;
pub mod frf;
pub mod lpm;
pub mod metric;
pub mod model_check;
pub mod rate;
pub mod report;
pub mod segment;
pub mod signal;
pub mod sine;
pub mod step;
pub mod stiction;
pub mod stiction_estimate;
pub mod trend;
pub mod validate;
pub mod welch;

pub use error::{AnalysisError, Result};
pub use metric::Metric;
