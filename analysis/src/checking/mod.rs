//! The second room: checking the nonlinear model of the axis against the
//! measurements, subsystem by subsystem (seed §3): the fit of a model's
//! free parameters ([`fit`]; the stiction searches in [`search`], an effect
//! added and fitted in [`added`]), its validation on held-out runs and where it
//! fails ([`model_check`], [`validate`]), and which physical effect of the
//! catalogue is missing ([`diagnose`], its held-out measure in [`score`],
//! its verdict in [`verdict`]). The
//! catalogue's effects as a fit takes them (bounds, starts, forms) are in
//! [`catalogue`]; how a fitted value stands against its bounds in
//! [`bounds`]. Each takes a `fmscope_plant::Model` and the runs' signals.

pub mod added;
pub mod bounds;
mod candidates;
pub mod catalogue;
mod compensator;
mod data;
pub mod diagnose;
pub mod fit;
pub mod model_check;
mod predict;
pub mod question;
pub mod score;
pub mod search;
mod solver;
pub mod validate;
pub mod verdict;
