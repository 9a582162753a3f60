//! A second, independently written simulator of one hydraulic FMS axis, to
//! test fmscope on logs it did not write. [`simulate`] runs the
//! `pressure_rate` loop of Vu & Thamm (SPIE 8015, 2011) on an [`Axis`] with
//! any [`Effect`]s on and returns a [`Run`]: the log signals in the log
//! format's names and units, the plant's internals, and the true parameters.
//!
//! It shares no code with `fmscope-plant` and depends on no fmscope crate:
//! its own adaptive Dormand–Prince integrator with state events
//! ([`rk`]), its own controller and limiter ([`control`]), coloured and
//! quantised sensor noise ([`noise`]), and each effect in a form other than
//! fmscope's catalogue's (README.md in this folder lists them).
//!
//! ```
//! use fmscope_indep::{Axis, Effect, RunOptions, simulate};
//!
//! let axis = Axis::nominal();
//! let sticky = [Effect::KanoStiction { s_frac: 0.03, j_frac: 0.01 }];
//! let opts = RunOptions { duration_s: 0.5, seed: 3, ..Default::default() };
//! let run = simulate(&axis, &sticky, "sine 1 5", &opts).unwrap();
//! assert_eq!(run.t.len(), 2001); // 0.5 s at 4 kHz
//! assert!(run.signals["pos"].iter().all(|p| p.is_finite()));
//! ```

pub mod axis;
pub mod control;
pub mod demand;
pub mod noise;
pub mod plant;
pub mod rk;
pub mod run;
pub mod stiction;

pub use axis::{Axis, Effect, FlowLaw, Sensors};
pub use demand::{STEP_TIME_S, TestDemand};
pub use rk::SolverStats;
pub use run::{INTERNAL_SIGNALS, IndepError, LOG_SIGNALS, Run, RunOptions, Truth, simulate};
