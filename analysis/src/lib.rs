//! fmscope-analysis: the numerics of fmscope, in two rooms.
//!
//! - [`measures`]: the performance measures of Vu & Thamm (SPIE 8015,
//!   2011) on sampled signals (`&\[f64\]`), from step metrics to the
//!   closed-loop specification, model-free. The principal entry point is
//!   [`measures::report::analyse_run`], which turns one run's
//!   [`measures::report::RunSignals`] into a serialisable
//!   [`measures::report::RunReport`]; every item that cannot be
//!   measured is a [`metric::Metric::Unavailable`] with its reason, never NaN.
//! - [`checking`]: the nonlinear model of the axis against the
//!   measurements, subsystem by subsystem: [`checking::fit`],
//!   [`checking::model_check`] and [`checking::validate`] (where it fails),
//!   [`checking::diagnose`] (which effect is missing).
//!
//! Beside them, over many runs: [`stiction_estimate`] (a run's valve
//! stiction from the fit) and [`trend`] (its growth over months). A room's
//! modules are reached through it (`fmscope_analysis::checking::fit`,
//! `fmscope_analysis::measures::step`): nothing is re-exported at the root,
//! so a caller's imports say which room it uses.
//!
//! ```
//! use fmscope_analysis::measures::sine::dwell_response;
//! let fs = 1000.0;
//! let t: Vec<f64> = (0..2000).map(|i| i as f64 / fs).collect();
//! let u: Vec<f64> = t.iter().map(|t| (2.0 * std::f64::consts::PI * 5.0 * t).sin()).collect();
//! // The output: half the amplitude, 2 ms late.
//! let y: Vec<f64> = t.iter().map(|t| 0.5 * (2.0 * std::f64::consts::PI * 5.0 * (t - 0.002)).sin()).collect();
//! let p = dwell_response(&t, &u, &y, 5.0).unwrap();
//! assert!((p.gain - 0.5).abs() < 1e-9);
//! assert!((p.delay_s - 0.002).abs() < 1e-9);
//! ```

pub mod checking;
pub mod error;
pub mod measures;
pub mod metric;
pub mod signal;
pub mod stiction_estimate;
pub mod trend;

pub use error::{AnalysisError, Result};
pub use metric::Metric;
