//! Subsystems of the axis driven by *measured* inputs, in free run (seed §3,
//! Fig. 16–23): the servo valve and actuator pressure (drive and measured
//! rate → Δp) and the actuator and load (Δp → displacement and rate). Each
//! composes the same physical elements as [`crate::Simulation`]
//! ([`crate::ServoValve`], [`crate::Actuator`], [`crate::Load`],
//! [`crate::StickSlip`]), so a parameter fitted here is the parameter of the
//! whole-axis model.
//!
//! Inputs are sampled at the controller rate; between samples the drive is
//! held (zero-order, delayed by `transport_delay` exactly) and the measured
//! rate or Δp is interpolated linearly. The forms of `valve_stiction` on
//! the command (`two_parameter`, `kano`, `choudhury`) act on the drive
//! samples exactly as in the whole-axis run (once per sample, before the
//! delay and the spool).

use std::f64::consts::PI;

use crate::PlantError;
use crate::friction::StickSlip;
use crate::model::Model;
use crate::sim::{Plant, delay_segments};

const BAR: f64 = 1e5;
const DEG: f64 = PI / 180.0;

/// Measured inputs of the valve subsystem.
#[derive(Debug, Clone, Copy)]
pub struct ValveRun<'a> {
    /// Sample times [s], uniformly spaced.
    pub t_s: &'a [f64],
    /// Drive to the servo amplifier [V] (log signal `drive`).
    pub drive_v: &'a [f64],
    /// Actuator rate [deg/s]: a zero-phase derivative of the measured
    /// displacement is best (physics.md, "Identification notes").
    pub rate_deg_s: &'a [f64],
    /// Δp at the first sample [bar] (the measured value is a good start).
    pub initial_dp_bar: f64,
    /// Multiple shooting: `(measured Δp [bar], n)` restarts the
    /// transducer's reading at the measured Δp every `n` samples, the
    /// pressure shifted with it and the spool running on; `None` is a free
    /// run. With the rate taken from the log, Δp integrates any flow error
    /// with nothing but the leakage to pull it back, so a free run drifts on
    /// the smallest spool error; a restart keeps the comparison on the flow.
    pub dp_restart: Option<(&'a [f64], usize)>,
    /// With `dp_restart`: how the spool is restarted from the measured
    /// flow balance, `Q = (Vt/4β)·dΔp/dt + Dm·ω + Q_leak(Δp)` inverted through
    /// the valve's flow law (the slope of the measured Δp fitted over
    /// ±[`SPOOL_RESTART_HALF_WINDOW_S`]); with a form on the command the
    /// map's output is put there too (He's map re-anchors on it; an
    /// anchored valve keeps it only while stuck,
    /// [`crate::CommandStictionState::put_output`]). The spool's velocity and its stick/slip
    /// state run on. Without it a spool that sticks a little longer or
    /// shorter than the measured one stays off by its whole jump until the
    /// next slip, and a stiction parameter's cost is a needle.
    pub spool_restart: SpoolRestart,
}

/// How [`simulate_valve`] restarts the spool from the measured flow.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SpoolRestart {
    /// The spool runs on; only Δp restarts.
    #[default]
    Off,
    /// At every Δp restart the spool is put where the flow says: a missed
    /// slip costs one restart horizon, but every restart moves the spool by
    /// the noise of the measured slope, which a stuck spool then keeps.
    AtRestarts,
}

/// Half-width of the window over which the measured Δp's slope is fitted
/// for a spool restart [s]: 1 ms (9 samples at 4 kHz), a tenth of a spool
/// settling time and short against the 50 ms horizon; on 0.2 bar of noise
/// the slope's standard error is about 100 bar/s.
pub const SPOOL_RESTART_HALF_WINDOW_S: f64 = 1e-3;

/// Least-squares slope of `y` over samples `k − w ..= k + w` (clipped to
/// the series), per sample.
fn local_slope(y: &[f64], k: usize, w: usize) -> f64 {
    let (a, b) = (k.saturating_sub(w), (k + w).min(y.len() - 1));
    if b <= a {
        return 0.0;
    }
    let m = (b - a + 1) as f64;
    let xm = (a + b) as f64 / 2.0;
    let ym = y[a..=b].iter().sum::<f64>() / m;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y[a..=b].iter().enumerate() {
        let dx = (a + i) as f64 - xm;
        sxy += dx * (v - ym);
        sxx += dx * dx;
    }
    sxy / sxx
}

/// Free-run output of the valve subsystem at the input samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ValveResponse {
    /// Δp as the transducer reads it (lag included, noise not) [bar].
    pub dp_bar: Vec<f64>,
    /// Spool position, normalised [-].
    pub spool: Vec<f64>,
}

/// Measured inputs of the load subsystem.
#[derive(Debug, Clone, Copy)]
pub struct LoadRun<'a> {
    /// Sample times [s], uniformly spaced.
    pub t_s: &'a [f64],
    /// Load pressure Δp [bar] (log signal `dp`).
    pub dp_bar: &'a [f64],
    /// Displacement at the first sample [deg].
    pub initial_pos_deg: f64,
    /// Rate at the first sample [deg/s].
    pub initial_rate_deg_s: f64,
    /// Multiple shooting: `(measured rate [deg/s], n)` restarts the table's
    /// rate at the measured one every `n` samples (the actuator side shifted
    /// with it, a stuck body released when the shift moves it); `None` is a
    /// free run.
    pub rate_restart: Option<(&'a [f64], usize)>,
}

/// Free-run output of the load subsystem at the input samples.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadResponse {
    /// Table displacement [deg].
    pub pos_deg: Vec<f64>,
    /// Table rate [deg/s].
    pub rate_deg_s: Vec<f64>,
}

/// Check the inputs: equal lengths, ≥ 2 samples, uniform finite time.
fn check_inputs(what: &'static str, t: &[f64], cols: &[(&str, &[f64])]) -> Result<f64, PlantError> {
    let bad = |reason: String| PlantError::Input { what, reason };
    if t.len() < 2 {
        return Err(bad(format!("needs at least 2 samples, got {}", t.len())));
    }
    for (name, c) in cols {
        if c.len() != t.len() {
            return Err(bad(format!(
                "`{name}` has {} samples, `t` has {}",
                c.len(),
                t.len()
            )));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("`{name}` is not finite at row {i}")));
        }
    }
    let period = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if !(period.is_finite() && period > 0.0) {
        return Err(bad("`t` must increase".into()));
    }
    for i in 1..t.len() {
        let dt = t[i] - t[i - 1];
        if (dt - period).abs() > 1e-3 * period {
            return Err(bad(format!(
                "`t` is not uniformly sampled at row {i} (step {dt} s, mean {period} s)"
            )));
        }
    }
    Ok(period)
}

/// Check a multiple-shooting restart: as many samples as `t` (`n`) and a
/// horizon of at least one sample.
fn check_restart(
    what: &'static str,
    signal: &str,
    restart: Option<(&[f64], usize)>,
    n: usize,
) -> Result<(), PlantError> {
    match restart {
        Some((x, every)) if x.len() != n || every == 0 => Err(PlantError::Input {
            what,
            reason: format!(
                "the restart {signal} has {} samples (`t` has {n}) and a horizon of {every} samples (> 0 expected)",
                x.len()
            ),
        }),
        _ => Ok(()),
    }
}

mod load;
mod rk4;
#[cfg(test)]
mod tests;
mod valve;

pub use load::simulate_load;
pub use valve::{simulate_valve, simulate_valve_pair_while, simulate_valve_while};
