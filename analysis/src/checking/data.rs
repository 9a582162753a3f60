//! What a fit works on and gives back: the subsystems, a run's signals,
//! the shooting (restart) settings, the zero-phase rate, a prediction,
//! the fit's options and its result.

use std::collections::BTreeMap;

use fmscope_plant::subsystem::SpoolRestart;
use fmscope_plant::{Biquad, Model};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::derivative;

/// The four subsystems, in the order a fit visits them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Subsystem {
    Compensator,
    Valve,
    Load,
    Loop,
}

/// Every subsystem, in fitting order.
pub const SUBSYSTEMS: [Subsystem; 4] = [
    Subsystem::Compensator,
    Subsystem::Valve,
    Subsystem::Load,
    Subsystem::Loop,
];

impl Subsystem {
    /// The name used in reports and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Compensator => "compensator",
            Self::Valve => "valve",
            Self::Load => "load",
            Self::Loop => "loop",
        }
    }

    /// The log signals this subsystem needs.
    pub fn required(self) -> &'static [&'static str] {
        match self {
            // `dp_demand` too, for the structures with a pressure loop.
            Self::Compensator => &["command_pos", "command_vel", "pos", "vel", "dp", "drive"],
            Self::Valve => &["drive", "pos", "dp"],
            Self::Load => &["dp", "pos"],
            // `dp` is compared too where it was logged.
            Self::Loop => &["demand_pos", "pos"],
        }
    }

    /// Whether the parameter at `path` belongs to this subsystem's physics.
    pub fn owns(self, path: &str) -> bool {
        const VALVE: [&str; 11] = [
            "valve.",
            "actuator.supply_pressure_bar",
            "actuator.volume_m3",
            "actuator.bulk_modulus_pa",
            "actuator.dm_m3_per_rad",
            "effects.orifice_nonlinearity.",
            "effects.valve_stiction.",
            "effects.valve_null_bias.",
            "effects.transport_delay.",
            "effects.internal_leakage.",
            "effects.pressure_sensor_lag.",
        ];
        const LOAD: [&str; 5] = [
            "load.",
            "actuator.dm_m3_per_rad",
            "effects.load_friction.",
            "effects.structural_resonance.",
            "effects.friction_asymmetry.",
        ];
        match self {
            // The gains, and the dither the compensator adds to the drive
            // (seed Fig. 1: part of the servo amplifier's input).
            Self::Compensator => {
                path.starts_with("controller.structure.")
                    || path == "controller.dither_amp_v"
                    || path == "controller.dither_phase_rad"
            }
            Self::Valve => VALVE.iter().any(|p| path.starts_with(p)),
            Self::Load => LOAD.iter().any(|p| path.starts_with(p)),
            // Everything physical and in the controller, but not the
            // controller's rate (taken from the log) nor the sensors' noise,
            // the integration settings or the run's labels.
            Self::Loop => {
                path != "controller.rate_hz"
                    && !["sensors.", "simulation.", "run.", "fit."]
                        .iter()
                        .any(|p| path.starts_with(p))
            }
        }
    }
}

/// One test run's signals, by their log-format names.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    /// What the run is called in reports (its file name).
    pub name: String,
    /// The `test` metadata of the run (free text), if any.
    pub test: String,
    /// Sample times [s].
    pub t: Vec<f64>,
    /// Every other signal.
    pub signals: BTreeMap<String, Vec<f64>>,
}

impl RunData {
    /// A signal by name.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        if name == "t" {
            return Some(&self.t);
        }
        self.signals.get(name).map(Vec::as_slice)
    }

    /// The inputs of the seed's performance measures
    /// ([`crate::measures::report::analyse_run`]): the run's columns by their
    /// log-format names (the viewer, the CLI, the service and the Python
    /// binding all take them this way).
    pub fn report_signals(&self) -> crate::measures::report::RunSignals<'_> {
        crate::measures::report::RunSignals {
            t: Some(&self.t),
            demand_pos: self.get("demand_pos"),
            pos: self.get("pos"),
            vel: self.get("vel"),
            dp: self.get("dp"),
            dp_demand: self.get("dp_demand"),
            drive: self.get("drive"),
        }
    }

    /// The first signal of `names` that the run lacks.
    pub fn missing(&self, names: &[&'static str]) -> Option<&'static str> {
        names.iter().copied().find(|n| self.get(n).is_none())
    }

    pub(crate) fn need(&self, name: &'static str) -> Result<&[f64]> {
        self.get(name).ok_or(AnalysisError::MissingChannel { name })
    }

    pub(crate) fn fs_hz(&self) -> Result<f64> {
        let n = self.t.len();
        if n < 16 {
            return Err(AnalysisError::TooShort {
                what: "fit run",
                needed: "16 samples".into(),
                got: n.to_string(),
            });
        }
        Ok((n - 1) as f64 / (self.t[n - 1] - self.t[0]))
    }
}

/// Restart horizon of the valve and load subsystems [s]: each restarts its
/// output state from the measurement every 50 ms (multiple shooting): the
/// valve its Δp, the load its rate.
///
/// - Valve: with the rate from the log, Δp integrates any flow error with
///   only the leakage to pull it back, so a free run over seconds drifts on
///   the smallest spool error (a stuck spool's) and rewards whatever damps
///   the drift (leakage) over the right physics.
/// - Load: a free run weighs the fast samples most (a velocity error there
///   persists for the viscous time constant, 0.47 s on EMPS); restarted, each
///   sample's force balance counts alike, and on the EMPS data M, Fv, Fc and
///   the offset land within 1.4 % of the published inverse-model values
///   (free run: Fv −4.3 %, Fc +4.9 %, offset −12 %, the asymmetric friction
///   averaged over the wrong speeds).
///
/// 50 ms is ten spool settling times and a tenth of the EMPS viscous time
/// constant; the flow gain and bulk modulus come out as from a free run
/// (`val_fit_recovers_the_parameters_of_the_simulated_axis`), where 10 and
/// 25 ms let the bulk modulus drift 8–10 %.
pub const SUBSYSTEM_RESTART_S: f64 = 0.05;

/// How the valve and load subsystems are restarted from the measurement
/// (multiple shooting).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shooting {
    /// Restart horizon [s].
    pub horizon_s: f64,
    /// How the valve's spool is restarted from the measured flow balance.
    pub spool: SpoolRestart,
}

impl Shooting {
    /// Every error measure and every fit but a stick-slip's: the Δp (valve)
    /// or the rate (load) restarted every [`SUBSYSTEM_RESTART_S`], the
    /// spool running on.
    pub const STANDARD: Shooting = Shooting {
        horizon_s: SUBSYSTEM_RESTART_S,
        spool: SpoolRestart::Off,
    };

    /// The fit of a valve stiction (either form): Δp and spool restarted
    /// every 2.5 ms. The spool's stick/slip history is a needle in its
    /// levels over 50 ms (a breakaway 1 % high misses a slip the measured
    /// drive only just reached, and the model's spool stays off by the
    /// whole jump for the rest of the horizon: on the hidden-effect suite's
    /// 0.02/0.012 stiction the standard cost is 7.7e-3 at the table's
    /// levels, 2.3 at −1 % and 10.4 at +1 %). Restarted from the measured
    /// flow every 2.5 ms, a missed slip costs 2.5 ms; the cost is a bowl
    /// in all four of the valve's parameters with its least within 1 % of
    /// the table's breakaway, at its flow gain and within 10 % of its bulk
    /// modulus (`tests/examples/bowl_probe.rs`). The error the diagnosis
    /// reports stays the standard measure, so [`fit_added_effect`](super::added::fit_added_effect) fits a
    /// stiction on both and keeps the one of lower standard cost.
    pub const STICK_SLIP: Shooting = Shooting {
        horizon_s: 0.0025,
        spool: SpoolRestart::AtRestarts,
    };
}

/// A restart horizon `restart_s` [s] in samples at `fs_hz` (at least 1).
pub(crate) fn restart_samples(restart_s: f64, fs_hz: f64) -> usize {
    ((restart_s * fs_hz).round() as usize).max(1)
}

/// Cut-off of the zero-phase filter before differentiating the displacement
/// into a rate [Hz]: well above the loop bandwidth, well below the 4 kHz
/// sample rate's noise.
pub const RATE_FILTER_HZ: f64 = 400.0;

/// Rate [deg/s] of `pos` [deg] sampled at `fs_hz`: a 2nd-order Butterworth
/// run forward and backward (zero phase), then a central difference
/// (physics.md, "Identification notes": offline analysis may and should be
/// non-causal).
pub fn zero_phase_rate(pos: &[f64], fs_hz: f64) -> Vec<f64> {
    let y = zero_phase_lowpass(pos, fs_hz, RATE_FILTER_HZ);
    derivative(&y, 1.0 / fs_hz, 1)
}

/// `x` through a 2nd-order Butterworth at `fc_hz`, forward and backward
/// (zero phase), with odd extension at both ends (as scipy's filtfilt) so
/// the filter's start-up transient falls outside the record.
pub fn zero_phase_lowpass(x: &[f64], fs_hz: f64, fc_hz: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let fc = fc_hz.min(0.4 * fs_hz);
    let pad = ((3.0 * fs_hz / fc).ceil() as usize).min(n - 1);
    let mut y = Vec::with_capacity(n + 2 * pad);
    y.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    y.extend_from_slice(x);
    y.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    let pass = |y: &mut Vec<f64>| {
        let mut f = Biquad::lowpass(fc, fs_hz);
        let y0 = y[0];
        for _ in 0..(4 * pad).max(16) {
            f.step(y0);
        }
        for v in y.iter_mut() {
            *v = f.step(*v);
        }
    };
    pass(&mut y);
    y.reverse();
    pass(&mut y);
    y.reverse();
    y[pad..pad + n].to_vec()
}

/// A subsystem's output on one run: what was measured, what the model says,
/// and the subsystem's input (for residual–input correlation).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The output signal's name (`dp`, `rate`, `drive`, `pos`).
    pub signal: &'static str,
    pub measured: Vec<f64>,
    pub predicted: Vec<f64>,
    /// The subsystem's main input, same samples.
    pub input: Vec<f64>,
}

/// Whether the run can drive the whole loop from its demand: an
/// inner-loop test excites the pressure loop with the outer loops open,
/// which a demand replay cannot reproduce. Known by its `test` metadata
/// (`inner-stiction ...`), or by a displacement demand that never moves
/// while the pressure demand does.
pub(crate) fn replayable(run: &RunData) -> bool {
    if run.test.starts_with("inner-stiction") {
        return false;
    }
    let span = |x: &[f64]| {
        let (lo, hi) = x
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
        hi - lo
    };
    match (run.get("demand_pos"), run.get("dp_demand")) {
        (Some(d), Some(pd)) => !(span(d) == 0.0 && span(pd) > 0.0),
        _ => true,
    }
}

/// The runs that can drive `sub`.
pub(crate) fn usable_runs(sub: Subsystem, runs: &[RunData]) -> Vec<&RunData> {
    runs.iter()
        .filter(|r| {
            r.missing(sub.required()).is_none() && (sub != Subsystem::Loop || replayable(r))
        })
        .collect()
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamEstimate {
    pub path: String,
    pub start: f64,
    pub value: f64,
    /// 1σ standard error, in the parameter's unit (optimistic: see the
    /// module's WARNING).
    pub std_error: f64,
    pub min: f64,
    pub max: f64,
    /// The bound the value ends on or near, if any ([`super::bounds`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at_bound: Option<super::bounds::Bound>,
    /// 95 % interval from the standard error, inside the box; one-sided
    /// (to the bound) when `at_bound`.
    pub interval_95: [f64; 2],
}

/// The outcome of fitting one subsystem.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitResult {
    pub subsystem: Subsystem,
    /// Runs fitted on.
    pub runs: Vec<String>,
    /// Runs skipped, with the reason (a missing signal, a test that cannot drive this subsystem).
    pub skipped: Vec<(String, String)>,
    pub params: Vec<ParamEstimate>,
    /// Cost ½‖r‖² of the normalised residuals, before and after.
    pub cost_start: f64,
    pub cost_end: f64,
    pub iterations: usize,
    pub converged: bool,
    /// Identifiability and convergence warnings.
    pub warnings: Vec<String>,
    /// Wall time of the fit [s].
    pub seconds: f64,
}

/// Settings of a fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Most Levenberg–Marquardt iterations (default 30).
    pub max_iterations: usize,
    /// Stop when the cost falls by less than this fraction (default 1e-6).
    pub rel_tolerance: f64,
    /// |correlation| between two parameters above which they are reported
    /// as not separately identifiable (default 0.95).
    pub max_correlation: f64,
    /// A valve stiction fitted on [`Shooting::STICK_SLIP`] restarts instead
    /// of [`Shooting::STANDARD`] (default false; [`fit_added_effect`](super::added::fit_added_effect) fits a
    /// stiction on both).
    pub stick_slip: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            rel_tolerance: 1e-6,
            max_correlation: 0.95,
            stick_slip: false,
        }
    }
}

/// What a long fit reports as it goes.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub subsystem: Subsystem,
    pub iteration: usize,
    pub max_iterations: usize,
    pub cost: f64,
}

/// One over the spread (population standard deviation) of a measurement,
/// 1 when it does not vary: the scale that makes signals of different
/// units weigh alike.
pub(crate) fn inverse_spread(y: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    if sd > 0.0 { 1.0 / sd } else { 1.0 }
}

pub(crate) type Fitted = (
    Model,
    Vec<ParamEstimate>,
    f64,
    f64,
    usize,
    bool,
    Vec<String>,
);

/// The restarts `sub` is fitted with: [`Shooting::STICK_SLIP`] for a valve
/// with `valve_stiction` on when `opts.stick_slip`, else the standard ones.
pub fn fit_shooting(model: &Model, sub: Subsystem, opts: &FitOptions) -> Shooting {
    if opts.stick_slip && sub == Subsystem::Valve && model.effect("valve_stiction").is_some() {
        Shooting::STICK_SLIP
    } else {
        Shooting::STANDARD
    }
}

pub(crate) fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}
