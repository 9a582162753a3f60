//! The first room: the seed's measures of a run (Vu & Thamm 2011, §2 and
//! §4): step metrics (rise time, settling band), dwells and Eq. 1, the
//! frequency response of a sweep and its bandwidth, Eq. 2, the Fig. 24
//! specification, peak rate and acceleration, and the model-free stiction
//! signatures. Model-free: each function takes sampled signals (`&[f64]`)
//! and nothing of the axis' model. The entry point is
//! [`report::analyse_run`].

pub mod band;
pub mod frf;
pub mod lpm;
pub mod rate;
pub mod report;
pub mod segment;
pub mod sine;
pub mod step;
pub mod stiction;
pub mod welch;
