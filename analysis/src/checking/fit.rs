//! Fit the axis model subsystem by subsystem (seed §3, Fig. 16–23), each
//! from its own *measured* inputs, by simulation error (free run), not
//! one-step prediction.
//!
//! | subsystem | inputs (log signals) | output compared |
//! |---|---|---|
//! | `compensator` | `command_pos`, `command_vel`, `pos`, `vel`, `dp` | `dp_demand` and `drive` (linear in the gains: exact least squares) |
//! | `valve` | `drive`, rate = zero-phase derivative of `pos` | `dp` (restarted from the measured `dp` every [`SUBSYSTEM_RESTART_S`]) |
//! | `load` | `dp` | rate = zero-phase derivative of `pos` (restarted from it every [`SUBSYSTEM_RESTART_S`]) |
//! | `loop` | `command_pos` (+ `command_vel`, `command_acc`), the model's limiter off; without them `demand_pos` (+ `demand_vel`, `demand_acc`) through the model's limiter | `pos` and `dp` |
//!
//! The nonlinear subsystems are fitted by a bounded Levenberg–Marquardt on
//! the free parameters of the model file (`[[fit.free]]`), written on
//! nalgebra: no maintained Rust crate combines bounds with the
//! simulation-error residuals used here. Parameters move in the unit box of
//! their bounds; the Jacobian is by forward differences; runs are weighted
//! equally (each run's residual is divided by its output's standard
//! deviation). Standard errors come from `σ²(JᵀJ)⁻¹`.
//!
//! WARNING: the residuals of a free-run fit are correlated in time, so the
//! standard errors are optimistic (a lower bound); compare them between
//! parameters, and read the identifiability warnings.

use std::collections::BTreeMap;

pub use fmscope_plant::subsystem::SpoolRestart;
use fmscope_plant::subsystem::{
    LoadRun, ValveRun, simulate_load, simulate_valve_pair_while, simulate_valve_while,
};
use fmscope_plant::{Biquad, Model, Procedure, RunOptions, SampledDemand, Simulation, Structure};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::derivative;

pub use super::catalogue::{
    EffectForm, add_effect_for_fit, effect_already_present, effect_faint_values, effect_forms,
    unknown_effect,
};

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

    fn need(&self, name: &'static str) -> Result<&[f64]> {
        self.get(name).ok_or(AnalysisError::MissingChannel { name })
    }

    fn fs_hz(&self) -> Result<f64> {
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
    /// reports stays the standard measure, so [`fit_added_effect`] fits a
    /// stiction on both and keeps the one of lower standard cost.
    pub const STICK_SLIP: Shooting = Shooting {
        horizon_s: 0.0025,
        spool: SpoolRestart::AtRestarts,
    };
}

/// A restart horizon `restart_s` [s] in samples at `fs_hz` (at least 1).
fn restart_samples(restart_s: f64, fs_hz: f64) -> usize {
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
fn replayable(run: &RunData) -> bool {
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

/// The subsystem's predictions on one run (the loop gives `pos`, then `dp`).
pub fn predict(model: &Model, sub: Subsystem, run: &RunData) -> Result<Vec<Prediction>> {
    predict_restarted(model, sub, run, Shooting::STANDARD)
}

/// The valve subsystem's Δp prediction on `run` under `shooting`
/// ([`predict_restarted`]), each predicted sample handed to `keep`
/// (sample index, Δp [bar]) as it is simulated; `None` once `keep`
/// returns false ([`simulate_valve_while`]).
fn valve_prediction_while(
    model: &Model,
    run: &RunData,
    rate: &[f64],
    shooting: Shooting,
    keep: &mut dyn FnMut(usize, f64) -> bool,
) -> Result<Option<Vec<f64>>> {
    let r = simulate_valve_while(model, &valve_run(run, rate, shooting)?, keep)?;
    Ok(r.map(|r| r.dp_bar))
}

/// [`valve_prediction_while`] of two models side by side
/// ([`simulate_valve_pair_while`]): each result is the model's alone,
/// bit for bit.
fn valve_prediction_pair_while(
    models: [&Model; 2],
    run: &RunData,
    rate: &[f64],
    shooting: Shooting,
    keep: [&mut dyn FnMut(usize, f64) -> bool; 2],
) -> [Result<Option<Vec<f64>>>; 2] {
    match valve_run(run, rate, shooting) {
        Ok(v) => simulate_valve_pair_while(models, &v, keep)
            .map(|r| r.map(|r| r.map(|r| r.dp_bar)).map_err(AnalysisError::from)),
        Err(e) => [Err(e.clone()), Err(e)],
    }
}

/// The valve subsystem's inputs from `run`, Δp restarted as `shooting`
/// says.
fn valve_run<'a>(run: &'a RunData, rate: &'a [f64], shooting: Shooting) -> Result<ValveRun<'a>> {
    let fs = run.fs_hz()?;
    let dp = run.need("dp")?;
    Ok(ValveRun {
        t_s: &run.t,
        drive_v: run.need("drive")?,
        rate_deg_s: rate,
        initial_dp_bar: dp[0],
        dp_restart: Some((dp, restart_samples(shooting.horizon_s, fs))),
        spool_restart: shooting.spool,
    })
}

/// The measured rate the valve and load subsystems take from a run
/// ([`zero_phase_rate`] of `pos`): the same for every model, so a fit or
/// a scan simulating a run many times filters it once. `None` for the
/// other subsystems, or without `pos`.
fn measured_rate(sub: Subsystem, run: &RunData) -> Result<Option<Vec<f64>>> {
    match (sub, run.get("pos")) {
        (Subsystem::Valve | Subsystem::Load, Some(pos)) => {
            Ok(Some(zero_phase_rate(pos, run.fs_hz()?)))
        }
        _ => Ok(None),
    }
}

/// [`predict`] with the valve and load restarted from the measurement as
/// `shooting` says instead of [`Shooting::STANDARD`].
pub fn predict_restarted(
    model: &Model,
    sub: Subsystem,
    run: &RunData,
    shooting: Shooting,
) -> Result<Vec<Prediction>> {
    predict_restarted_at(model, sub, run, None, shooting)
}

/// [`predict_restarted`] with the run's [`measured_rate`] when the caller
/// has it (`None`: filtered here).
fn predict_restarted_at(
    model: &Model,
    sub: Subsystem,
    run: &RunData,
    rate: Option<&[f64]>,
    shooting: Shooting,
) -> Result<Vec<Prediction>> {
    let restart_s = shooting.horizon_s;
    if let Some(name) = run.missing(sub.required()) {
        return Err(AnalysisError::MissingChannel { name });
    }
    let fs = run.fs_hz()?;
    let filtered;
    let rate = match (rate, sub) {
        (Some(r), _) => r,
        (None, Subsystem::Valve | Subsystem::Load) => {
            filtered = zero_phase_rate(run.need("pos")?, fs);
            &filtered[..]
        }
        (None, _) => &[][..],
    };
    match sub {
        Subsystem::Compensator => {
            let (pd, drive) = compensator_output(model, run, !replayable(run))?;
            let mut out = Vec::new();
            if let Some(pd) = pd {
                out.push(Prediction {
                    signal: "dp_demand",
                    measured: run.need("dp_demand")?.to_vec(),
                    predicted: pd,
                    input: position_error(run)?,
                });
            }
            out.push(Prediction {
                signal: "drive",
                measured: run.need("drive")?.to_vec(),
                predicted: drive,
                input: position_error(run)?,
            });
            Ok(out)
        }
        Subsystem::Valve => Ok(vec![Prediction {
            signal: "dp",
            measured: run.need("dp")?.to_vec(),
            predicted: valve_prediction_while(model, run, rate, shooting, &mut |_, _| true)?
                .expect("a prediction that is never stopped runs to its end"),
            input: run.need("drive")?.to_vec(),
        }]),
        Subsystem::Load => {
            let dp = run.need("dp")?;
            let pos = run.need("pos")?;
            let r = simulate_load(
                model,
                &LoadRun {
                    t_s: &run.t,
                    dp_bar: dp,
                    initial_pos_deg: pos[0],
                    initial_rate_deg_s: rate[0],
                    rate_restart: Some((rate, restart_samples(restart_s, fs))),
                },
            )?;
            Ok(vec![Prediction {
                signal: "rate",
                measured: rate.to_vec(),
                predicted: r.rate_deg_s,
                input: dp.to_vec(),
            }])
        }
        Subsystem::Loop => {
            if !replayable(run) {
                return Err(AnalysisError::Degenerate(format!(
                    "run {}: an inner-loop test (outer loops open) cannot be replayed from its demand",
                    run.name
                )));
            }
            let demand = run.need("demand_pos")?;
            let mut m = model.clone();
            // The limiter's output is logged on most tables: the loop is
            // then replayed from it, so a vendor's limiter (whose algorithm
            // the seed leaves open) is not scored as the loop's error.
            let replay = match run.get("command_pos") {
                Some(cmd) => {
                    m.limiter.enabled = false;
                    SampledDemand {
                        t_s: run.t.clone(),
                        pos_deg: cmd.to_vec(),
                        vel_deg_s: run.get("command_vel").map(<[f64]>::to_vec),
                        acc_deg_s2: run.get("command_acc").map(<[f64]>::to_vec),
                    }
                }
                None => SampledDemand {
                    t_s: run.t.clone(),
                    pos_deg: demand.to_vec(),
                    vel_deg_s: run.get("demand_vel").map(<[f64]>::to_vec),
                    acc_deg_s2: run.get("demand_acc").map(<[f64]>::to_vec),
                },
            };
            let span = run.t[run.t.len() - 1] - run.t[0];
            m.controller.rate_hz = fs.round();
            // The prediction is the expected output: no sensor noise (the
            // log's own noise is independent of any model's), the
            // quantisation kept.
            m.sensors.pos_noise_deg = 0.0;
            m.sensors.dp_noise_bar = 0.0;
            let trace = Simulation::new(
                &m,
                &Procedure::Replay {
                    path: run.name.clone(),
                },
                RunOptions {
                    duration_s: Some(span),
                    replay: Some(replay),
                    ..Default::default()
                },
            )?
            .run()?;
            let n = run.t.len();
            let take = |name: &str| -> Vec<f64> {
                let c = trace.column(name).unwrap_or(&[]);
                let mut v: Vec<f64> = c.iter().take(n).copied().collect();
                let last = v.last().copied().unwrap_or(0.0);
                v.resize(n, last);
                v
            };
            let mut out = vec![Prediction {
                signal: "pos",
                measured: run.need("pos")?.to_vec(),
                predicted: take("pos"),
                input: demand.to_vec(),
            }];
            if let Some(dp) = run.get("dp") {
                out.push(Prediction {
                    signal: "dp",
                    measured: dp.to_vec(),
                    predicted: take("dp"),
                    input: demand.to_vec(),
                });
            }
            Ok(out)
        }
    }
}

/// Least squares `x·θ ≈ y` by SVD, with the 1σ standard error of each
/// coefficient from `σ²·diag((XᵀX)⁻¹)`, `σ² = SSR/(N − p)`.
fn solve_ls(x: &[Vec<f64>], y: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if x.is_empty() {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "no unsaturated samples to fit the gains on".into(),
        });
    }
    let m = DMatrix::from_fn(x.len(), x[0].len(), |i, j| x[i][j]);
    let b = DVector::from_column_slice(y);
    let sol = m
        .clone()
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|e| AnalysisError::Fit {
            subsystem: "compensator",
            reason: format!("least squares failed: {e}"),
        })?;
    let resid = &m * &sol - &b;
    let dof = (x.len() as f64 - x[0].len() as f64).max(1.0);
    let sigma2 = resid.norm_squared() / dof;
    let se = (m.transpose() * &m)
        .try_inverse()
        .map(|inv| {
            (0..x[0].len())
                .map(|k| (sigma2 * inv[(k, k)]).max(0.0).sqrt())
                .collect()
        })
        .unwrap_or_else(|| vec![f64::MAX; x[0].len()]);
    Ok((sol.iter().copied().collect(), se))
}

/// The factor `1 − sgn(d)·dp/Ps` (floored at 0.1) whose square root the
/// displacement structure's gain scheduling divides by (plant::Controller).
fn schedule(d: f64, dp_bar: f64, ps_bar: f64) -> f64 {
    (1.0 - d.signum() * dp_bar / ps_bar).max(0.1)
}

fn position_error(run: &RunData) -> Result<Vec<f64>> {
    let c = run.need("command_pos")?;
    let p = run.need("pos")?;
    Ok(c.iter().zip(p).map(|(c, p)| c - p).collect())
}

/// The compensator's output from measured inputs and the model's gains:
/// (pressure demand [bar] if the structure has one, drive [V], saturated).
/// With the outer loops open (inner-loop test) the pressure demand is the
/// injected one, as logged, and only the pressure law is predicted.
fn compensator_output(
    model: &Model,
    run: &RunData,
    outer_open: bool,
) -> Result<(Option<Vec<f64>>, Vec<f64>)> {
    let e = position_error(run)?;
    let cv = run.need("command_vel")?;
    let vel = run.need("vel")?;
    let dp = run.need("dp")?;
    let dt = 1.0 / run.fs_hz()?;
    let lim = model.controller.drive_limit_v;
    let c = &model.controller;
    let fs = 1.0 / dt;
    // After the law: the notch (if any), the deterministic dither, the
    // saturation, as in plant::Controller.
    let mut notch = c
        .notch
        .as_ref()
        .map(|nt| Biquad::notch(nt.freq_hz, nt.width_hz, fs));
    let t = &run.t;
    let mut finish = |i: usize, d: f64| -> f64 {
        let d = match &mut notch {
            Some(f) => f.step(d),
            None => d,
        };
        let dither = if c.dither_amp_v == 0.0 {
            0.0
        } else {
            c.dither_amp_v
                * (2.0 * std::f64::consts::PI * c.dither_freq_hz * t[i] + c.dither_phase_rad).sin()
        };
        (d + dither).clamp(-lim, lim)
    };
    let ps = model.actuator.supply_pressure_bar;
    let n = e.len();
    Ok(match model.controller.structure {
        Structure::Displacement {
            kp_v_per_deg,
            kd_v_per_deg_s,
            gain_scheduling,
        } => (
            None,
            (0..n)
                .map(|i| {
                    let mut d = kp_v_per_deg * e[i] + kd_v_per_deg_s * (cv[i] - vel[i]);
                    if gain_scheduling {
                        d /= schedule(d, dp[i], ps).sqrt();
                    }
                    finish(i, d)
                })
                .collect(),
        ),
        Structure::DisplacementPressure {
            kp_bar_per_deg,
            kd_bar_per_deg_s,
            kpp_v_per_bar,
            ki_v_per_bar_s,
        } => {
            let pd: Vec<f64> = if outer_open {
                run.need("dp_demand")?.to_vec()
            } else {
                (0..n)
                    .map(|i| kp_bar_per_deg * e[i] + kd_bar_per_deg_s * (cv[i] - vel[i]))
                    .collect()
            };
            let mut integ = 0.0;
            let drive = (0..n)
                .map(|i| {
                    let err = pd[i] - dp[i];
                    integ = (integ + ki_v_per_bar_s * err * dt).clamp(-lim, lim);
                    finish(i, kpp_v_per_bar * err + integ)
                })
                .collect();
            (Some(pd), drive)
        }
        Structure::PressureRate {
            kp_per_s,
            kr_bar_per_deg_s,
            kpp_v_per_bar,
        } => {
            let pd: Vec<f64> = if outer_open {
                run.need("dp_demand")?.to_vec()
            } else {
                (0..n)
                    .map(|i| kr_bar_per_deg_s * (kp_per_s * e[i] - vel[i]))
                    .collect()
            };
            let drive = (0..n)
                .map(|i| finish(i, kpp_v_per_bar * (pd[i] - dp[i])))
                .collect();
            (Some(pd), drive)
        }
        Structure::PressureRateFf {
            kp_per_s,
            kr_bar_per_deg_s,
            kpp_v_per_bar,
            kff,
        } => {
            let pd: Vec<f64> = if outer_open {
                run.need("dp_demand")?.to_vec()
            } else {
                (0..n)
                    .map(|i| kr_bar_per_deg_s * (kp_per_s * e[i] + kff * cv[i] - vel[i]))
                    .collect()
            };
            let drive = (0..n)
                .map(|i| finish(i, kpp_v_per_bar * (pd[i] - dp[i])))
                .collect();
            (Some(pd), drive)
        }
    })
}

/// Cost ½‖r‖² of `sub`'s normalised residual on the runs that can drive it
/// (what [`fit_subsystem`] minimises).
pub fn subsystem_cost(model: &Model, sub: Subsystem, runs: &[RunData]) -> Result<f64> {
    subsystem_cost_restarted(model, sub, runs, Shooting::STANDARD)
}

/// [`subsystem_cost`] restarted as `shooting` says.
pub fn subsystem_cost_restarted(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
) -> Result<f64> {
    Ok(cost(&residual_restarted(
        model,
        sub,
        &usable_runs(sub, runs),
        shooting,
    )?))
}

/// The runs that can drive `sub`.
fn usable_runs(sub: Subsystem, runs: &[RunData]) -> Vec<&RunData> {
    runs.iter()
        .filter(|r| {
            r.missing(sub.required()).is_none() && (sub != Subsystem::Loop || replayable(r))
        })
        .collect()
}

/// The starts for fitting `effect` just added to `model` (by
/// [`add_effect_for_fit`]): its catalogue values, and its faint values
/// ([`effect_faint_values`]) where it has them. The stick-slip frictions
/// also get a searched start ([`stick_slip_start`]).
pub fn effect_starts(model: &Model, effect: &str) -> Result<Vec<Model>> {
    let mut starts = vec![model.clone()];
    let faint = effect_faint_values(effect);
    if !faint.is_empty() {
        starts.push(model.with_params(faint)?);
    }
    Ok(starts)
}

/// For the two stick-slip frictions, the breakaway and sliding levels of
/// least cost of `sub` on `runs`, the other parameters held: a grid of
/// breakaway levels from 0.1× to 4× the catalogue's in 10 % steps with
/// sliding/breakaway ratios 0.25–1 (0.5–1 for the load), then scans around
/// the best point, the level in 2 % steps (±10 %) and the ratio in steps of
/// 0.025 (±0.125). `None` for the other effects. At most about 200
/// simulations of the subsystem, fewer as [`scan_least`] drops points
/// (the grid is costed from its point nearest the model's own levels),
/// each costed with `shooting` (the restarts the start is
/// then fitted with: for a valve stiction [`Shooting::STICK_SLIP`], a bowl
/// around the table's levels, or the standard ones; the load's friction
/// always with the standard restarts, where its subsystem restarts the rate
/// from the measurement and a stuck body is released by the shift).
pub fn stick_slip_start(
    model: &Model,
    effect: &str,
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
) -> Result<Option<Model>> {
    let (breakaway, sliding, lo_ratio): (&str, &str, f64) = match effect {
        "valve_stiction" => (
            "effects.valve_stiction.static_frac",
            "effects.valve_stiction.coulomb_frac",
            0.25,
        ),
        "load_friction" => (
            "effects.load_friction.static_n_m",
            "effects.load_friction.coulomb_n_m",
            0.5,
        ),
        _ => return Ok(None),
    };
    let base = model.param(breakaway)?;
    let at = |level: f64, ratio: f64| -> Option<Model> {
        model
            .with_params(&[(breakaway, level), (sliding, ratio.clamp(0.0, 1.0) * level)])
            .ok()
    };
    // (cost, level, ratio); each scan as a serial `if c < best` loop. A
    // point that is the incumbent's model (a refining scan's centre, or a
    // ratio clamped back onto it) is not simulated again: its cost is the
    // incumbent's, never strictly below.
    let mut best = (f64::INFINITY, base, 0.5);
    let scan = |best: &mut (f64, f64, f64), grid: Vec<(f64, f64)>, first: Option<usize>| {
        let points: Vec<Option<Model>> = grid
            .iter()
            .map(|&(l, r)| {
                let incumbent = best.0.is_finite()
                    && (l, r.clamp(0.0, 1.0)) == (best.1, best.2.clamp(0.0, 1.0));
                if incumbent { None } else { at(l, r) }
            })
            .collect();
        if let Some((i, c)) = scan_least(&points, sub, runs, shooting, best.0, first) {
            *best = (c, grid[i].0, grid[i].1);
        }
    };
    let mut grid = Vec::new();
    let mut level = 0.1 * base;
    while level <= 4.0 * base {
        for k in 0..4 {
            grid.push((level, lo_ratio + (1.0 - lo_ratio) * k as f64 / 3.0));
        }
        level *= 1.1;
    }
    // Costed first: the grid point nearest the model's own levels, which
    // a fitted model has near the least, so the other points are dropped
    // early against it.
    let ratio_now = model.param(sliding)? / base.max(f64::MIN_POSITIVE);
    let nearest = (0..grid.len()).min_by(|&a, &b| {
        let d = |i: usize| {
            let (l, r) = grid[i];
            (l / base).ln().powi(2) + (r - ratio_now).powi(2)
        };
        d(a).total_cmp(&d(b))
    });
    scan(&mut best, grid, nearest);
    for _ in 0..2 {
        let (_, l0, r0) = best;
        scan(
            &mut best,
            (-5..=5)
                .map(|k| (l0 * (1.0 + 0.02 * k as f64), r0))
                .collect(),
            None,
        );
        let (_, l0, r0) = best;
        scan(
            &mut best,
            (-5..=5).map(|k| (l0, r0 + 0.025 * k as f64)).collect(),
            None,
        );
    }
    if !best.0.is_finite() {
        return Ok(None);
    }
    Ok(Some(model.with_params(&[
        (breakaway, best.1),
        (sliding, best.2.clamp(0.0, 1.0) * best.1),
    ])?))
}

/// A valve stiction's two levels polished on the standard restarts: the
/// breakaway level (stick band) and then the sliding/breakaway ratio
/// scanned ±1.5 % in 0.1 % steps around `model`'s, the other held, the
/// level of least [`Shooting::STANDARD`] cost kept, up to ten rounds
/// while one still gains (each moves a level at most 1.5 %: three left
/// the independent generator's hunting Kano valve with its slip jump 2.8 %
/// off and its held-out error at 3.7× its own model's, ten bring both
/// home). On the table's own stick-slip that cost is a
/// needle about 0.1 % wide (0.1 % off costs 1.3–6× the table's levels,
/// 1 % off 23–72×: `cargo run -p fmscope-tests --example needle_probe`),
/// narrower than a least-squares step can land on, while the stick-slip
/// restarts' bowl ([`Shooting::STICK_SLIP`]) puts its least within about
/// 1 % of it. About 620 simulations of the subsystem at most, 62 a round.
/// Returns the
/// polished model (the same when nothing gains) and its standard cost.
pub fn polish_stiction_levels(model: &Model, runs: &[RunData]) -> Result<(Model, f64)> {
    polish_stiction_levels_within(model, runs, 0.015)
}

/// [`polish_stiction_levels`] with the first scan of the breakaway level
/// reaching ±`reach` (a fraction) in the same 0.1 % steps: `0.2` is 401
/// simulations more, for a fit that may have ended well off the needle.
pub fn polish_stiction_levels_within(
    model: &Model,
    runs: &[RunData],
    reach: f64,
) -> Result<(Model, f64)> {
    const LEVEL: &str = "effects.valve_stiction.static_frac";
    const SLIDING: &str = "effects.valve_stiction.coulomb_frac";
    let sub = Subsystem::Valve;
    let bounds = |path: &str| {
        model
            .fit
            .free
            .iter()
            .find(|f| f.path == path)
            .map(|f| (f.min, f.max))
    };
    let (Some(lb), Some(sb)) = (bounds(LEVEL), bounds(SLIDING)) else {
        let c = subsystem_cost(model, sub, runs)?;
        return Ok((model.clone(), c));
    };
    let at = |level: f64, sliding: f64| -> Option<Model> {
        if !(lb.0..=lb.1).contains(&level) || !(sb.0..=sb.1).contains(&sliding) || sliding > level {
            return None;
        }
        model
            .with_params(&[(LEVEL, level), (SLIDING, sliding)])
            .ok()
    };
    // The level pairs of least standard cost below `best`, as a serial
    // `if c < best` scan would find them; the pair `at_best` (whose cost
    // `best` is, when finite) is not simulated again.
    let scan = |grid: &[(f64, f64)], best: f64, at_best: (f64, f64)| -> Option<(f64, f64, f64)> {
        let points: Vec<Option<Model>> = grid
            .iter()
            .map(|&p| {
                if best.is_finite() && p == at_best {
                    None
                } else {
                    at(p.0, p.1)
                }
            })
            .collect();
        scan_least(&points, sub, runs, Shooting::STANDARD, best, None)
            .map(|(i, c)| (c, grid[i].0, grid[i].1))
    };
    let (mut level, mut sliding) = (model.param(LEVEL)?, model.param(SLIDING)?);
    let mut best = at(level, sliding)
        .and_then(|m| subsystem_cost(&m, sub, runs).ok())
        .filter(|c| c.is_finite())
        .unwrap_or(f64::INFINITY);
    let wide = (reach / 0.001).round().clamp(15.0, 1000.0) as i32;
    for round in 0..10 {
        let before = best;
        let (l0, r0) = (level, sliding / level.max(f64::MIN_POSITIVE));
        let steps = if round == 0 { wide } else { 15 };
        let grid: Vec<(f64, f64)> = (-steps..=steps)
            .map(|k| {
                let l = l0 * (1.0 + 0.001 * f64::from(k));
                // The wide scan holds the sliding level (the needle lies
                // along the breakaway), the fine one the ratio.
                (l, if steps > 15 { sliding } else { r0 * l })
            })
            .collect();
        if let Some((c, l, sl)) = scan(&grid, best, (level, sliding)) {
            (best, level, sliding) = (c, l, sl);
        }
        let s0 = sliding;
        let grid: Vec<(f64, f64)> = (-15..=15)
            .map(|k| (level, s0 * (1.0 + 0.001 * f64::from(k))))
            .collect();
        if let Some((c, _, s)) = scan(&grid, best, (level, sliding)) {
            (best, sliding) = (c, s);
        }
        if best >= before {
            break;
        }
    }
    if !best.is_finite() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "the stiction levels cannot be simulated near their fitted values".into(),
        });
    }
    Ok((
        model.with_params(&[(LEVEL, level), (SLIDING, sliding)])?,
        best,
    ))
}

/// [`fit_subsystem`] from the `max_fits` of `starts` (the same model at
/// different parameter values) whose cost is lowest before fitting; the fit
/// of lowest final cost, with a note of which start it came from when there
/// were several. The first error is returned if every start fails.
pub fn fit_subsystem_from(
    starts: &[Model],
    max_fits: usize,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    // Costed (one simulation each) only when some starts must be dropped.
    let mut order: Vec<(usize, f64)> = (0..starts.len()).map(|i| (i, 0.0)).collect();
    if starts.len() > max_fits.max(1) {
        for (i, c) in order.iter_mut() {
            let shooting = fit_shooting(&starts[*i], sub, opts);
            *c =
                subsystem_cost_restarted(&starts[*i], sub, runs, shooting).unwrap_or(f64::INFINITY);
        }
        order.sort_by(|a, b| a.1.total_cmp(&b.1));
        order.truncate(max_fits.max(1));
    }
    let mut best: Option<(Model, FitResult)> = None;
    let mut first_err = None;
    for &(i, _) in &order {
        match fit_subsystem(&starts[i], sub, runs, opts, progress) {
            Ok((m, mut r)) => {
                if starts.len() > 1 {
                    r.warnings.push(format!(
                        "fitted from {} of {} starts; this is start {} (cost {:.4e})",
                        order.len(),
                        starts.len(),
                        i + 1,
                        r.cost_end
                    ));
                }
                if best.as_ref().is_none_or(|(_, b)| r.cost_end < b.cost_end) {
                    best = Some((m, r));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match (best, first_err) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "no start to fit from".into(),
        }),
    }
}

/// `model` with the free parameters of `sub` (all but those of `effect`)
/// put back at the values they started from before their first fit
/// ([`fmscope_plant::model::FitSpec::started_from`]); `None` when nothing
/// would change.
pub fn at_prior_start(model: &Model, effect: &str, sub: Subsystem) -> Result<Option<Model>> {
    let own = format!("effects.{effect}.");
    prior_start_where(model, |path| sub.owns(path) && !path.starts_with(&own))
}

/// `model` with every free parameter of `sub` put back at the value it
/// started from before its first fit (as [`at_prior_start`]); `None` when
/// nothing would change.
pub fn subsystem_at_prior_start(model: &Model, sub: Subsystem) -> Result<Option<Model>> {
    prior_start_where(model, |path| sub.owns(path))
}

/// The free parameters whose path passes `keep` back at their prior start.
fn prior_start_where(model: &Model, keep: impl Fn(&str) -> bool) -> Result<Option<Model>> {
    let back: Vec<(&str, f64)> = model
        .fit
        .free
        .iter()
        .filter(|f| keep(&f.path))
        .filter_map(|f| {
            let v0 = *model.fit.started_from.get(&f.path)?;
            let v = model.param(&f.path).ok()?;
            (v0 != v && v0 >= f.min && v0 <= f.max).then_some((f.path.as_str(), v0))
        })
        .collect();
    if back.is_empty() {
        return Ok(None);
    }
    Ok(Some(model.with_params(&back)?))
}

/// Fit `effect`, just switched on in `with` by [`add_effect_for_fit`], with
/// everything its subsystem `sub` has free. Starts, per form of the effect
/// ([`effect_forms`]): its catalogue and faint values ([`effect_starts`])
/// and, for the stick-slip frictions, a searched level
/// ([`stick_slip_start`]); each both from `with`'s fitted values and from
/// the values they had before their first fit ([`at_prior_start`]), since a
/// fit made without the effect has bent them to absorb it. The two starts
/// of lowest cost of each form are refined; the fit of lowest final cost
/// wins, its start and form noted in the warnings (a form with more free
/// parameters that contains another, as the leak's power law contains the
/// laminar leak at n = 1, therefore nearly always wins here; the diagnosis
/// scores each form apart and charges the extra parameter in its BIC). The
/// parameters' `start` is their value in `with` with the winning form's
/// overrides.
///
/// A valve stiction is fitted twice, on [`Shooting::STICK_SLIP`] restarts
/// and on the standard ones (Kano's and Choudhury's maps on the standard
/// ones only, [`EffectForm::stick_slip_restarts`]),
/// each from its own cheapest starts, and the fit
/// of lower standard cost wins (the measure the diagnosis scores);
/// the warnings say which. Before that comparison each stick-slip fit has
/// its two levels polished onto the standard measure's needle
/// ([`polish_stiction_levels`]; on the demo's sticky valve this takes the
/// held-out valve error from 0.109 to 0.036), unless it stands more than
/// 20× the standard cost of a fit already polished; a winning
/// standard-restart fit has its breakaway searched (±20 % for the forms
/// whose slips hang on the simulated spool, the polish's ±1.5 % for the
/// maps on the command) and the rest refitted (`needle_search`). Its
/// `cost_end` is on the measure it was fitted on.
pub fn fit_added_effect(
    with: &Model,
    effect: &str,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    fit_added_effect_in(
        with,
        effect,
        effect_forms(effect),
        sub,
        runs,
        opts,
        progress,
    )
}

/// The starts of [`fit_added_effect_in`]: each form of `effect` in `with`
/// (and `with` in each form, before any start is taken from it), from the
/// fitted and from the pre-fit values, on each measure of `measures`.
fn added_effect_starts(
    with: &Model,
    effect: &str,
    forms: &[EffectForm],
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    measures: &[bool],
) -> Result<(Vec<AddedStart>, Vec<Model>)> {
    // (start, whether from the pre-fit values, form, fitted on the stick-slip measure)
    let mut starts: Vec<(Model, bool, usize, bool)> = Vec::new();
    // `with` in each form, before any start is taken from it.
    let mut in_form: Vec<Model> = Vec::new();
    for (fi, form) in forms.iter().enumerate() {
        let mut w = if form.set.is_empty() {
            with.clone()
        } else {
            let set: Vec<(String, String)> = form
                .set
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            let mut m = Model::from_toml_with(&with.to_toml(), &set, &[])?;
            m.fit = with.fit.clone();
            m
        };
        for &(path, min, max) in form.free {
            if !w.fit.free.iter().any(|f| f.path == path) {
                w.fit.free.push(fmscope_plant::FreeParam {
                    path: path.into(),
                    min,
                    max,
                });
            }
        }
        in_form.push(w.clone());
        let prior = at_prior_start(&w, effect, sub)?;
        for (base, is_prior) in [(Some(w), false), (prior, true)] {
            let Some(base) = base else { continue };
            let fixed = effect_starts(&base, effect)?;
            for &stick_slip in measures {
                if stick_slip && measures.len() > 1 && !form.stick_slip_restarts {
                    continue;
                }
                for m in &fixed {
                    starts.push((m.clone(), is_prior, fi, stick_slip));
                }
                let o = FitOptions {
                    stick_slip,
                    ..*opts
                };
                let shooting = fit_shooting(&base, sub, &o);
                if let Some(m) = stick_slip_start(&base, effect, sub, runs, shooting)? {
                    starts.push((m, is_prior, fi, stick_slip));
                }
            }
        }
    }
    Ok((starts, in_form))
}

/// A start of [`fit_added_effect_in`]: (model, whether from the pre-fit
/// values, form, fitted on the stick-slip measure).
type AddedStart = (Model, bool, usize, bool);

/// [`fit_added_effect`] in the given forms only (as [`effect_forms`] lists
/// them; `&[EffectForm::AS_ADDED]`: the effect's form as it is in `with`,
/// which for a valve stiction is fitted on both restarts whatever its form:
/// pass its [`effect_forms`] entry to fit a map on the command on the
/// standard ones only).
pub fn fit_added_effect_in(
    with: &Model,
    effect: &str,
    forms: &[EffectForm],
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    // A valve stiction is fitted twice, on each measure from the starts
    // that measure ranks cheapest: on the stick-slip restarts (a bowl
    // around the table's levels, `Shooting::STICK_SLIP`) and on the
    // standard ones (the measure the diagnosis scores); the fit with the
    // lower standard cost on the fitting runs wins. On data in another
    // form than the catalogue's (the independent generator's Kano map) the
    // stick-slip fit alone cut the held-out error by 30 % where the
    // standard one cuts 50 %; on the catalogue's own form it finds the
    // table's levels to 1 % where the standard fit ends in a neighbouring
    // minimum.
    let measures: &[bool] = if sub == Subsystem::Valve && effect == "valve_stiction" {
        &[true, false]
    } else {
        &[opts.stick_slip]
    };
    let (starts, in_form) = added_effect_starts(with, effect, forms, sub, runs, opts, measures)?;
    let costs: Vec<f64> = starts
        .iter()
        .map(|(m, _, _, stick_slip)| {
            let o = FitOptions {
                stick_slip: *stick_slip,
                ..*opts
            };
            subsystem_cost_restarted(m, sub, runs, fit_shooting(m, sub, &o))
                .ok()
                .filter(|c| c.is_finite())
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let mut order: Vec<usize> = (0..starts.len()).collect();
    order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
    // The two cheapest of each form and measure: a form's starts compete
    // only among themselves (a cheap start of one form must not crowd out
    // the other's best). Refining a third start (the cheapest pre-fit one
    // when neither is) was tried: on the suite's 0.025/0.015 stiction it
    // won on the fitting runs with the bulk modulus dragged to 0.49e9 and
    // cut the held-out error by 26 % instead of 66 %; the stick-slip cost
    // is too sharp for the fitting runs' cost to rank starts that far
    // apart.
    let mut chosen: Vec<usize> = Vec::new();
    for &m in measures {
        for f in 0..forms.len() {
            chosen.extend(
                order
                    .iter()
                    .copied()
                    .filter(|&i| starts[i].2 == f && starts[i].3 == m)
                    .take(2),
            );
        }
    }
    // Fits compared on the standard measure whatever they were fitted on.
    let mut best: Option<(Model, FitResult, usize, f64)> = None;
    let mut first_err = None;
    for &i in &chosen {
        let o = FitOptions {
            stick_slip: starts[i].3,
            ..*opts
        };
        match fit_subsystem(&starts[i].0, sub, runs, &o, progress) {
            Ok((mut m, mut r)) => {
                let standard = |m: &Model| {
                    subsystem_cost_restarted(m, sub, runs, Shooting::STANDARD)
                        .ok()
                        .filter(|c| c.is_finite())
                        .unwrap_or(f64::INFINITY)
                };
                let c = if measures.len() > 1 && starts[i].3 {
                    // Near the table's levels: polished onto the standard
                    // measure's needle, unless it stands more than
                    // `HOPELESS` times the cost of a fit already polished.
                    // A search heuristic, not a bound: on the needle 1 %
                    // off costs 23–72× the table's levels, so such a fit
                    // could gain more than 20×, but it would then have to
                    // end below a fit already polished, near another,
                    // deeper least. The most a polish gained on the
                    // suites was 8.6× (the in-house 0.025/0.015
                    // stiction's winner); skipped, the fit keeps its own
                    // standard cost and cannot be the one kept.
                    const HOPELESS: f64 = 20.0;
                    let unpolished = best.as_ref().map(|b| (b.3, standard(&m)));
                    match unpolished {
                        Some((least, c)) if c > HOPELESS * least => c,
                        _ => match polish_stiction_levels(&m, runs) {
                            Ok((polished, c)) => {
                                note_polish(&m, &polished, &mut r);
                                m = polished;
                                c
                            }
                            Err(_) => f64::INFINITY,
                        },
                    }
                } else if measures.len() > 1 {
                    standard(&m)
                } else {
                    r.cost_end
                };
                if best.as_ref().is_none_or(|(_, _, _, b)| c < *b) {
                    best = Some((m, r, i, c));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    let Some((mut m, mut r, i, c)) = best else {
        return Err(first_err.unwrap_or_else(|| AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "no start to fit from".into(),
        }));
    };
    // The wide search is for the needle of a stiction whose slips hang on
    // the simulated spool; a map on the command slips where the logged
    // drive says (`EffectForm::stick_slip_restarts`), and its least lies
    // within the polish's reach of its fit: on the independent suite's
    // four map stictions the wide scan moved no level by more than 0.5 %.
    let reach = if forms[starts[i].2].stick_slip_restarts {
        0.2
    } else {
        0.015
    };
    if measures.len() > 1
        && !starts[i].3
        && let Some(better) = needle_search(&m, c, reach, sub, runs, opts, progress)
    {
        note_polish(&m, &better, &mut r);
        m = better;
    }
    let is_prior = starts[i].1;
    r.warnings.push(format!(
        "fitted from {} of {} starts; the best started from the {} values{}{}",
        chosen.len(),
        starts.len(),
        if is_prior {
            "pre-fit (datasheet)"
        } else {
            "fitted"
        },
        match (measures.len(), starts[i].3) {
            (1, _) => "",
            (_, true) => ", fitted on the stick-slip restarts",
            (_, false) => ", fitted on the standard restarts",
        },
        match forms.len() {
            1 => String::new(),
            _ => format!(
                ", in the `{}` form",
                m.effect(effect)
                    .and_then(|e| e.form_name())
                    .unwrap_or("default")
            ),
        }
    ));
    for p in r.params.iter_mut() {
        p.start = in_form[starts[i].2].param(&p.path)?;
    }
    super::bounds::note_bounds_standard(&m, sub, runs, &mut r)?;
    Ok((m, r))
}

/// A stiction fitted on the standard restarts that won: its breakaway
/// searched ±`reach` (a fraction: 0.2 where the slips hang on the
/// simulated spool) on the standard measure's needle
/// ([`polish_stiction_levels_within`]), the subsystem's other free
/// parameters then refitted with the levels held (a fit off the needle has
/// bent them to absorb the misplaced slips), and the levels polished
/// again. In the two-effect case (0.007/0.0035) the standard fit ended at
/// 0.00617/0.00353, cost 0.146 on the fitting runs where the table's own
/// model costs 0.0033; the wide scan alone found 0.0070072 at 0.033. The
/// model, when this lowers the standard cost `cost` of `m`.
fn needle_search(
    m: &Model,
    cost: f64,
    reach: f64,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Option<Model> {
    const LEVELS: [&str; 2] = [
        "effects.valve_stiction.static_frac",
        "effects.valve_stiction.coulomb_frac",
    ];
    let (wide, c1) = polish_stiction_levels_within(m, runs, reach).ok()?;
    if c1 >= cost {
        return None;
    }
    let mut held = wide.clone();
    held.fit.free.retain(|f| !LEVELS.contains(&f.path.as_str()));
    let mut best = (wide, c1);
    if !held.fit.free.is_empty() {
        let o = FitOptions {
            stick_slip: false,
            ..*opts
        };
        if let Ok((mut refit, _)) = fit_subsystem(&held, sub, runs, &o, progress) {
            refit.fit.free = m.fit.free.clone();
            if let Ok((p, c)) = polish_stiction_levels(&refit, runs)
                && c < best.1
            {
                best = (p, c);
            }
        }
    }
    Some(best.0)
}

/// `r`'s values set to `after`'s where a polish moved them from `before`'s,
/// with a warning that says by how much.
fn note_polish(before: &Model, after: &Model, r: &mut FitResult) {
    let mut moved = Vec::new();
    for p in r.params.iter_mut() {
        let (Ok(a), Ok(b)) = (after.param(&p.path), before.param(&p.path)) else {
            continue;
        };
        if a != b {
            p.value = a;
            p.refresh();
            moved.push(format!("{} {:+.2} %", p.path, 100.0 * (a / b - 1.0)));
        }
    }
    if !moved.is_empty() {
        r.warnings.push(format!(
            "polished onto the standard restarts' needle: {}",
            moved.join(", ")
        ));
    }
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
    /// of [`Shooting::STANDARD`] (default false; [`fit_added_effect`] fits a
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

/// A prediction's residual normalised by its measurement's spread and
/// length, so that runs and signals weigh alike.
fn normalised_residual(p: &Prediction) -> impl Iterator<Item = f64> + '_ {
    let n = p.measured.len() as f64;
    let scale = inverse_spread(&p.measured);
    p.predicted
        .iter()
        .zip(&p.measured)
        .map(move |(yh, y)| (yh - y) * scale / n.sqrt())
}

/// A valve run's normalised residual summed as it is simulated, for a
/// scan that stops the run at the sample where the sum passes its bound
/// ([`scan_least`]; a point dropped mid-run would be dropped at its end).
struct ValveTally<'a> {
    measured: &'a [f64],
    scale: f64,
    root_n: f64,
    /// The squared residual of the runs before this one.
    partial: f64,
    run_sq: f64,
    finite: bool,
    r: Vec<f64>,
    over: &'a dyn Fn(f64) -> bool,
}

impl<'a> ValveTally<'a> {
    fn new(run: &'a RunData, partial: f64, over: &'a dyn Fn(f64) -> bool) -> Option<Self> {
        let measured = run.need("dp").ok()?;
        Some(Self {
            measured,
            scale: inverse_spread(measured),
            root_n: (measured.len() as f64).sqrt(),
            partial,
            run_sq: 0.0,
            finite: true,
            r: Vec::with_capacity(measured.len()),
            over,
        })
    }

    /// Sample `k` predicted at `yh` [bar]: whether to go on.
    fn keep(&mut self, k: usize, yh: f64) -> bool {
        let v = (yh - self.measured[k]) * self.scale / self.root_n;
        self.finite = v.is_finite();
        self.run_sq += v * v;
        self.r.push(v);
        self.finite && !(self.over)(self.partial + self.run_sq)
    }
}

/// The first of `points` (models of `sub`; `None`: not a valid point) of
/// least [`subsystem_cost_restarted`] strictly below `incumbent`, with its
/// cost: what a serial `if c < best` scan started from `incumbent`
/// returns, bit for bit. The points are costed side by side; each point's
/// runs are simulated shortest first and the point is dropped as soon as
/// their partial cost exceeds the least cost found so far (a sum of
/// squares only grows; the margin of 1e-9 covers the rounding of a sum in
/// another order), so a dropped point cannot be the least: for the valve
/// at the very sample where it does ([`simulate_valve_while`]), for the
/// load at the end of a run. A point that is not dropped is costed in the
/// runs' own order, as the cost is. The measured rate each run needs is
/// filtered once for all points. The point `first` (a caller's guess at
/// the least) is costed alone first, then every eighth point, then the
/// others nearest the least of those: the order decides only how soon
/// points are dropped.
pub fn scan_least(
    points: &[Option<Model>],
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
    incumbent: f64,
    first: Option<usize>,
) -> Option<(usize, f64)> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU64, Ordering};
    let usable = usable_runs(sub, runs);
    let mut shortest_first: Vec<usize> = (0..usable.len()).collect();
    shortest_first.sort_by_key(|&i| usable[i].t.len());
    // Costs are ≥ 0, whose bit patterns order as their values.
    let bound = AtomicU64::new(incumbent.max(0.0).to_bits());
    let Ok(rates) = measured_rates(sub, &usable) else {
        return None;
    };
    let over = |sq: f64| 0.5 * sq > f64::from_bits(bound.load(Ordering::Relaxed)) * (1.0 + 1e-9);
    // One run's squared residual of `m` (its residual in `r`), `None` when
    // the point is dropped in it; `partial`: the runs' before.
    let run_sq_of = |m: &Model, i: usize, partial: f64, r: &mut Vec<f64>| -> Option<f64> {
        let run = usable[i];
        if sub == Subsystem::Valve {
            let mut t = ValveTally::new(run, partial, &over)?;
            let stopped =
                valve_prediction_while(m, run, rates[i].as_deref()?, shooting, &mut |k, yh| {
                    t.keep(k, yh)
                })
                .ok()?
                .is_none();
            *r = t.r;
            (!stopped && t.finite).then_some(t.run_sq)
        } else {
            let mut run_sq = 0.0;
            for p in predict_restarted_at(m, sub, run, rates[i].as_deref(), shooting).ok()? {
                r.extend(normalised_residual(&p));
            }
            for v in r.iter() {
                if !v.is_finite() {
                    return None;
                }
                run_sq += v * v;
            }
            Some(run_sq)
        }
    };
    // `cost` of the runs' residuals in their order, without joining them
    // first; the bound lowered to it.
    let costed_in_full = |residuals: &[Vec<f64>]| -> f64 {
        let c = 0.5 * residuals.iter().flatten().map(|v| v * v).sum::<f64>();
        bound.fetch_min(c.to_bits(), Ordering::Relaxed);
        c
    };
    let cost_of = |m: &Option<Model>| -> Option<f64> {
        let m = m.as_ref()?;
        let mut residuals: Vec<Vec<f64>> = vec![Vec::new(); usable.len()];
        let mut partial = 0.0;
        for &i in &shortest_first {
            partial += run_sq_of(m, i, partial, &mut residuals[i])?;
            if over(partial) {
                return None;
            }
        }
        Some(costed_in_full(&residuals))
    };
    // Two points of the valve: each run simulated for both side by side
    // ([`valve_prediction_pair_while`]) while neither is dropped, each
    // point's cost what `cost_of` gives it.
    let cost_two = |a: &Option<Model>, b: &Option<Model>| -> [Option<f64>; 2] {
        let (Some(ma), Some(mb), Subsystem::Valve) = (a, b, sub) else {
            return [cost_of(a), cost_of(b)];
        };
        let mut residuals: [Vec<Vec<f64>>; 2] =
            std::array::from_fn(|_| vec![Vec::new(); usable.len()]);
        let mut partial = [0.0; 2];
        let mut alive = [true; 2];
        for &i in &shortest_first {
            let sq: [Option<f64>; 2] = match alive {
                [true, true] => {
                    let run = usable[i];
                    let (Some(rate), Some(mut ta), Some(mut tb)) = (
                        rates[i].as_deref(),
                        ValveTally::new(run, partial[0], &over),
                        ValveTally::new(run, partial[1], &over),
                    ) else {
                        return [None, None];
                    };
                    let ends = valve_prediction_pair_while(
                        [ma, mb],
                        run,
                        rate,
                        shooting,
                        [&mut |k, yh| ta.keep(k, yh), &mut |k, yh| tb.keep(k, yh)],
                    );
                    let mut sq = [None; 2];
                    for (l, (end, t)) in ends.into_iter().zip([ta, tb]).enumerate() {
                        if matches!(end, Ok(Some(_))) && t.finite {
                            sq[l] = Some(t.run_sq);
                            residuals[l][i] = t.r;
                        }
                    }
                    sq
                }
                [true, false] => [run_sq_of(ma, i, partial[0], &mut residuals[0][i]), None],
                [false, true] => [None, run_sq_of(mb, i, partial[1], &mut residuals[1][i])],
                [false, false] => break,
            };
            for l in 0..2 {
                match sq[l] {
                    Some(v) if alive[l] => {
                        partial[l] += v;
                        alive[l] = !over(partial[l]);
                    }
                    _ => alive[l] = false,
                }
            }
        }
        [0, 1].map(|l| alive[l].then(|| costed_in_full(&residuals[l])))
    };
    // The order of costing decides only how soon points are dropped, never
    // which is least. In the grid's own order a cost that falls towards its
    // least makes nearly every point before the least beat those before it
    // and be costed in full. The caller's `first`, then every `COARSE`-th
    // point, then the others nearest the least of those: the bound is near
    // the least early.
    // (On the stick-slip start's grid, whose ratio varies fastest, the
    // coarse points are all at its first ratio, and index distance is not
    // distance on that grid: a speed choice only.)
    const COARSE: usize = 8;
    let costed = |idx: &[usize]| -> Vec<(usize, Option<f64>)> {
        idx.par_chunks(2)
            .with_max_len(1)
            .flat_map_iter(|pair| match *pair {
                [a, b] => {
                    let [ca, cb] = cost_two(&points[a], &points[b]);
                    vec![(a, ca), (b, cb)]
                }
                _ => pair.iter().map(|&i| (i, cost_of(&points[i]))).collect(),
            })
            .collect()
    };
    let mut costs: Vec<Option<f64>> = vec![None; points.len()];
    let first = first.filter(|&f| f < points.len());
    if let Some(f) = first {
        costs[f] = cost_of(&points[f]);
    }
    let (coarse, mut rest): (Vec<usize>, Vec<usize>) = (0..points.len())
        .filter(|&i| Some(i) != first)
        .partition(|i| i % COARSE == 0);
    for (i, c) in costed(&coarse) {
        costs[i] = c;
    }
    let centre = (0..points.len())
        .filter_map(|i| costs[i].map(|c| (i, c)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(i, _)| i);
    rest.sort_by_key(|&i| i.abs_diff(centre));
    for (i, c) in costed(&rest) {
        costs[i] = c;
    }
    let mut best: Option<(usize, f64)> = None;
    for (i, c) in costs.iter().enumerate() {
        if let Some(c) = *c
            && c < best.map_or(incumbent, |b| b.1)
        {
            best = Some((i, c));
        }
    }
    best
}

/// Normalised residual of a subsystem over several runs, the runs
/// simulated side by side (on the current rayon pool; the residual is the
/// same, in run order, whatever the number of threads).
fn residual_restarted(
    model: &Model,
    sub: Subsystem,
    runs: &[&RunData],
    shooting: Shooting,
) -> Result<Vec<f64>> {
    residual_restarted_at(model, sub, runs, &measured_rates(sub, runs)?, shooting)
}

/// The normalised residual a fit of `sub` minimises on `runs` (those with
/// the subsystem's signals), restarted as `shooting` says: each run's
/// residual divided by its output's spread and the root of its length, the
/// runs in order; its half sum of squares is [`subsystem_cost_restarted`].
pub fn subsystem_residual(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
) -> Result<Vec<f64>> {
    residual_restarted(model, sub, &usable_runs(sub, runs), shooting)
}

/// [`measured_rate`] of each run.
fn measured_rates(sub: Subsystem, runs: &[&RunData]) -> Result<Vec<Option<Vec<f64>>>> {
    runs.iter().map(|r| measured_rate(sub, r)).collect()
}

/// [`residual_restarted`] with each run's [`measured_rate`] given.
fn residual_restarted_at(
    model: &Model,
    sub: Subsystem,
    runs: &[&RunData],
    rates: &[Option<Vec<f64>>],
    shooting: Shooting,
) -> Result<Vec<f64>> {
    use rayon::prelude::*;
    let predictions: Vec<Result<Vec<Prediction>>> = runs
        .par_iter()
        .zip(rates)
        .map(|(run, rate)| predict_restarted_at(model, sub, run, rate.as_deref(), shooting))
        .collect();
    joined_residual(sub, predictions)
}

/// [`residual_restarted_at`] of two models, each what it is alone bit
/// for bit: for the valve each run's two simulations are taken side by
/// side ([`simulate_valve_pair_while`], whose simulations take 0.81–0.91
/// of the time of two).
fn residual_restarted_pair_at(
    models: [&Model; 2],
    sub: Subsystem,
    runs: &[&RunData],
    rates: &[Option<Vec<f64>>],
    shooting: Shooting,
) -> [Result<Vec<f64>>; 2] {
    use rayon::prelude::*;
    if sub != Subsystem::Valve {
        return models.map(|m| residual_restarted_at(m, sub, runs, rates, shooting));
    }
    let pairs: Vec<[Result<Vec<Prediction>>; 2]> = runs
        .par_iter()
        .zip(rates)
        .map(|(run, rate)| {
            let predicted = match (run.missing(sub.required()), rate.as_deref()) {
                (Some(name), _) => {
                    let e = AnalysisError::MissingChannel { name };
                    [Err(e.clone()), Err(e)]
                }
                (None, Some(rate)) => valve_prediction_pair_while(
                    models,
                    run,
                    rate,
                    shooting,
                    [&mut |_, _| true, &mut |_, _| true],
                ),
                (None, None) => {
                    return models.map(|m| predict_restarted_at(m, sub, run, None, shooting));
                }
            };
            predicted.map(|p| {
                Ok(vec![Prediction {
                    signal: "dp",
                    measured: run.need("dp")?.to_vec(),
                    predicted: p?.expect("a prediction that is never stopped runs to its end"),
                    input: run.need("drive")?.to_vec(),
                }])
            })
        })
        .collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for [pa, pb] in pairs {
        a.push(pa);
        b.push(pb);
    }
    [joined_residual(sub, a), joined_residual(sub, b)]
}

/// The runs' predictions joined into one normalised residual, in run
/// order; the first run's error, or a non-finite output, is an error.
fn joined_residual(sub: Subsystem, predictions: Vec<Result<Vec<Prediction>>>) -> Result<Vec<f64>> {
    let mut r = Vec::new();
    for run in predictions {
        for p in run? {
            r.extend(normalised_residual(&p));
        }
    }
    if let Some(i) = r.iter().position(|v| !v.is_finite()) {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: format!("the simulation produced a non-finite output (residual index {i})"),
        });
    }
    Ok(r)
}

/// Fit the free parameters of `model` that belong to `sub` on `runs`.
/// Runs without the subsystem's signals are skipped and named.
pub fn fit_subsystem(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    let started = std::time::Instant::now();
    let mut usable = Vec::new();
    let mut skipped = Vec::new();
    for run in runs {
        if let Some(name) = run.missing(sub.required()) {
            skipped.push((run.name.clone(), format!("no `{name}` signal")));
        } else if sub == Subsystem::Loop && !replayable(run) {
            skipped.push((
                run.name.clone(),
                "inner-loop test: not replayable from its demand".into(),
            ));
        } else {
            usable.push(run);
        }
    }
    if usable.is_empty() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: format!(
                "no run has the signals it needs ({}); skipped: {}",
                sub.required().join(", "),
                skipped
                    .iter()
                    .map(|(r, why)| format!("{r}: {why}"))
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        });
    }
    let names = usable.iter().map(|r| r.name.clone()).collect();
    let (model, params, cost_start, cost_end, iterations, converged, warnings) = match sub {
        Subsystem::Compensator => fit_compensator(model, &usable)?,
        _ => fit_nonlinear(model, sub, &usable, opts, progress)?,
    };
    let mut r = FitResult {
        subsystem: sub,
        runs: names,
        skipped,
        params,
        cost_start,
        cost_end,
        iterations,
        converged,
        warnings,
        seconds: started.elapsed().as_secs_f64(),
    };
    let shooting = fit_shooting(&model, sub, opts);
    let cost_at = |m: &Model| {
        let c = cost(&residual_restarted(m, sub, &usable, shooting).ok()?);
        c.is_finite().then_some(c)
    };
    super::bounds::note_bounds(&model, r.cost_end, &mut r, &cost_at);
    Ok((model, r))
}

type Fitted = (
    Model,
    Vec<ParamEstimate>,
    f64,
    f64,
    usize,
    bool,
    Vec<String>,
);

fn cost(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// The restarts `sub` is fitted with: [`Shooting::STICK_SLIP`] for a valve
/// with `valve_stiction` on when `opts.stick_slip`, else the standard ones.
pub fn fit_shooting(model: &Model, sub: Subsystem, opts: &FitOptions) -> Shooting {
    if opts.stick_slip && sub == Subsystem::Valve && model.effect("valve_stiction").is_some() {
        Shooting::STICK_SLIP
    } else {
        Shooting::STANDARD
    }
}

/// Bounded Levenberg–Marquardt of a subsystem's free parameters.
fn fit_nonlinear(
    model: &Model,
    sub: Subsystem,
    runs: &[&RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fitted> {
    let free: Vec<_> = model
        .fit
        .free
        .iter()
        .filter(|f| sub.owns(&f.path))
        .cloned()
        .collect();
    let rates = measured_rates(sub, runs)?;
    let shooting = fit_shooting(model, sub, opts);
    least_squares_paired(
        model,
        &free,
        sub,
        &|m: &Model| residual_restarted_at(m, sub, runs, &rates, shooting),
        &|a: &Model, b: &Model| residual_restarted_pair_at([a, b], sub, runs, &rates, shooting),
        opts,
        progress,
    )
}

/// Bounded Levenberg–Marquardt on the unit box of the `free` parameters of
/// `model`, minimising ½‖r(model)‖² for any residual function (a subsystem's
/// normalised free-run error, or a caller's own). `sub` only labels
/// progress and errors.
pub fn least_squares(
    model: &Model,
    free: &[fmscope_plant::FreeParam],
    sub: Subsystem,
    residual: &dyn Fn(&Model) -> Result<Vec<f64>>,
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fitted> {
    let pair = |a: &Model, b: &Model| [residual(a), residual(b)];
    least_squares_paired(model, free, sub, residual, &pair, opts, progress)
}

/// The residuals of two models at once.
type PairResidual<'a> = dyn Fn(&Model, &Model) -> [Result<Vec<f64>>; 2] + 'a;

/// [`least_squares`] with `pair`, the residuals of two models at once
/// (`[residual(a), residual(b)]` bit for bit, however computed): the
/// Jacobian's columns are costed two at a time.
fn least_squares_paired(
    model: &Model,
    free: &[fmscope_plant::FreeParam],
    sub: Subsystem,
    residual: &dyn Fn(&Model) -> Result<Vec<f64>>,
    pair: &PairResidual,
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fitted> {
    let r0 = residual(model)?;
    let c0 = cost(&r0);
    if free.is_empty() {
        return Ok((model.clone(), Vec::new(), c0, c0, 0, true, Vec::new()));
    }
    let p = free.len();
    let span: Vec<f64> = free.iter().map(|f| f.max - f.min).collect();
    let start: Vec<f64> = free
        .iter()
        .map(|f| model.param(&f.path))
        .collect::<std::result::Result<_, _>>()?;
    let to_model = |z: &DVector<f64>| -> Result<Model> {
        let vals: Vec<(&str, f64)> = free
            .iter()
            .enumerate()
            .map(|(i, f)| (f.path.as_str(), f.min + z[i].clamp(0.0, 1.0) * span[i]))
            .collect();
        Ok(model.with_params(&vals)?)
    };
    let mut z = DVector::from_iterator(p, (0..p).map(|i| (start[i] - free[i].min) / span[i]));
    let mut r = DVector::from_vec(r0);
    let mut c = c0;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    let mut stalled = false;
    // A probe that leaves the model's valid region (e.g. a Coulomb level
    // above the breakaway level) is tried on the other side, then shorter.
    // Each column's first probe is costed two columns at a time (`pair`);
    // a column whose first probe fails goes on alone, so the Jacobian is
    // the one probing column by column gives.
    let jacobian = |z: &DVector<f64>, r: &DVector<f64>| -> Result<DMatrix<f64>> {
        let mut j = DMatrix::zeros(r.len(), p);
        // The probes of column k in order: moved up, down, then shorter (at
        // a corner of the valid region, Coulomb at 0 under a breakaway at
        // its lower bound, only a short step stays inside); one that the
        // bounds leave where it is is skipped.
        let probes = |k: usize| {
            let first = if z[k] + 1e-4 <= 1.0 { 1e-4 } else { -1e-4 };
            [first, -first, 1e-2 * first, -1e-2 * first, 1e-4 * first]
                .into_iter()
                .filter_map(move |h0| {
                    let mut zk = z.clone();
                    zk[k] = (zk[k] + h0).clamp(0.0, 1.0);
                    let h = zk[k] - z[k];
                    (h != 0.0).then(|| (to_model(&zk), h))
                })
        };
        let mut firsts: Vec<Option<(Result<Vec<f64>>, f64)>> = Vec::with_capacity(p);
        let mut waiting: Option<(usize, Model, f64)> = None;
        for k in 0..p {
            firsts.push(None);
            let Some((m, h)) = probes(k).next() else {
                continue;
            };
            match (m, waiting.take()) {
                (Err(e), w) => {
                    firsts[k] = Some((Err(e), h));
                    waiting = w;
                }
                (Ok(m), None) => waiting = Some((k, m, h)),
                (Ok(m), Some((a, ma, ha))) => {
                    let [ra, rk] = pair(&ma, &m);
                    firsts[a] = Some((ra, ha));
                    firsts[k] = Some((rk, h));
                }
            }
        }
        if let Some((a, ma, ha)) = waiting {
            firsts[a] = Some((residual(&ma), ha));
        }
        for (k, first) in firsts.into_iter().enumerate() {
            let mut last_err = None;
            let mut done = false;
            let rest = probes(k)
                .skip(1)
                .map(|(m, h)| (m.and_then(|m| residual(&m)), h));
            for (rk, h) in first.into_iter().chain(rest) {
                match rk {
                    Ok(rk) => {
                        for i in 0..r.len() {
                            j[(i, k)] = (rk[i] - r[i]) / h;
                        }
                        done = true;
                        break;
                    }
                    Err(e) => last_err = Some(e),
                }
            }
            if !done {
                return Err(AnalysisError::Fit {
                    subsystem: sub.name(),
                    reason: format!(
                        "{}: the model is invalid on both sides of {} ({})",
                        free[k].path,
                        free[k].min + z[k] * span[k],
                        last_err.map_or(String::new(), |e| e.to_string())
                    ),
                });
            }
        }
        Ok(j)
    };
    let mut j = jacobian(&z, &r)?;
    while iterations < opts.max_iterations {
        iterations += 1;
        progress(Progress {
            subsystem: sub,
            iteration: iterations,
            max_iterations: opts.max_iterations,
            cost: c,
        });
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..12 {
            let mut a = jtj.clone();
            for k in 0..p {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let zn = (&z + &step).map(|v| v.clamp(0.0, 1.0));
            // A step into the model's invalid region, or one whose
            // simulation fails, is refused like an uphill step.
            let rn = match to_model(&zn).and_then(|m| residual(&m)) {
                Ok(rn) => DVector::from_vec(rn),
                Err(_) => {
                    lambda *= 10.0;
                    continue;
                }
            };
            let cn = cost(rn.as_slice());
            if cn < c {
                let rel = (c - cn) / c.max(1e-300);
                // A small fall counts as convergence only with a modest
                // damping (not right after a run of refused steps).
                if rel < opts.rel_tolerance && lambda < 1e3 {
                    converged = true;
                }
                z = zn;
                r = rn;
                c = cn;
                lambda = (lambda / 3.0).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            // No downhill step at any damping: a (local) minimum if the
            // gradient is negligible, else a stall (e.g. every trial failed).
            // Projected gradient: a component pushing out of a bound the
            // parameter sits on does not count.
            let gnorm = (0..p)
                .map(|k| {
                    let out = (z[k] <= 0.0 && g[k] > 0.0) || (z[k] >= 1.0 && g[k] < 0.0);
                    if out { 0.0 } else { g[k] * g[k] }
                })
                .sum::<f64>()
                .sqrt();
            converged = gnorm <= 1e-6 * (2.0 * c).sqrt().max(1e-300) * (r.len() as f64).sqrt();
            stalled = !converged;
            break;
        }
        j = jacobian(&z, &r)?;
        if converged {
            break;
        }
    }
    let mut fitted = to_model(&z)?;
    for (f, &v) in free.iter().zip(&start) {
        fitted.fit.started_from.entry(f.path.clone()).or_insert(v);
    }
    // Standard errors and identifiability from the final Jacobian.
    let mut warnings = Vec::new();
    let dof = (r.len() as f64 - p as f64).max(1.0);
    let sigma2 = 2.0 * c / dof;
    let jtj = j.transpose() * &j;
    let svd = jtj.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if smin <= 1e-10 * smax.max(1e-300) {
        warnings.push(format!(
            "the cost is flat along some combination of {}: the data cannot identify them all",
            free.iter()
                .map(|f| f.path.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let cov = jtj.try_inverse().map(|m| m * sigma2);
    let mut params = Vec::new();
    for (i, f) in free.iter().enumerate() {
        let value = f.min + z[i] * span[i];
        let se = cov
            .as_ref()
            .map_or(f64::INFINITY, |cv| cv[(i, i)].max(0.0).sqrt() * span[i]);
        let se = if se.is_finite() { se } else { f64::MAX };
        params.push(ParamEstimate::new(
            &f.path, start[i], value, se, f.min, f.max,
        ));
    }
    if let Some(cv) = &cov {
        for a in 0..p {
            for b in a + 1..p {
                let rho = cv[(a, b)] / (cv[(a, a)] * cv[(b, b)]).sqrt();
                if rho.abs() > opts.max_correlation {
                    warnings.push(format!(
                        "{} and {} are correlated (ρ = {rho:.3}): the data hardly tell them apart",
                        free[a].path, free[b].path
                    ));
                }
            }
        }
    }
    if stalled {
        warnings.push(format!(
            "stopped after {iterations} iterations: no downhill step at any damping, though the gradient is not negligible (cost {c:.3e} from {c0:.3e}); a trial simulation may have failed"
        ));
    } else if !converged {
        warnings.push(format!(
            "did not converge in {} iterations (cost {c:.3e} from {c0:.3e})",
            opts.max_iterations
        ));
    }
    Ok((fitted, params, c0, c, iterations, converged, warnings))
}

/// The compensator is linear in its gains: exact least squares per
/// structure on the samples where the drive is not saturated.
fn fit_compensator(model: &Model, runs: &[&RunData]) -> Result<Fitted> {
    let free: Vec<_> = model
        .fit
        .free
        .iter()
        .filter(|f| Subsystem::Compensator.owns(&f.path))
        .cloned()
        .collect();
    let r0 = residual_restarted(model, Subsystem::Compensator, runs, Shooting::STANDARD)?;
    let c0 = cost(&r0);
    if free.is_empty() {
        return Ok((model.clone(), Vec::new(), c0, c0, 0, true, Vec::new()));
    }
    let lim = model.controller.drive_limit_v;
    let c = &model.controller;
    if c.notch.is_some() {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "exact least squares cannot invert the notch filter on the drive: fix the gains, or fit with the notch off".into(),
        });
    }
    let ps = model.actuator.supply_pressure_bar;
    let structure = model.controller.structure;
    // The dither `a·sin(ωt + φ) = A·sin ωt + B·cos ωt` is linear in (A, B):
    // with its amplitude or phase free, two more regressors of the drive.
    let dither_free = free
        .iter()
        .any(|f| f.path == "controller.dither_amp_v" || f.path == "controller.dither_phase_rad");
    if dither_free
        && matches!(
            structure,
            Structure::Displacement {
                gain_scheduling: true,
                ..
            }
        )
    {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "the dither cannot be fitted by least squares through the displacement structure's gain scheduling: fix controller.dither_amp_v, or fit with gain_scheduling off".into(),
        });
    }
    let w_dither = 2.0 * std::f64::consts::PI * c.dither_freq_hz;
    if dither_free && (w_dither.is_nan() || w_dither <= 0.0) {
        return Err(AnalysisError::Fit {
            subsystem: "compensator",
            reason: "controller.dither_amp_v is free but controller.dither_freq_hz is 0: set the dither's frequency".into(),
        });
    }
    let sc = |t: f64| -> [f64; 2] { [(w_dither * t).sin(), (w_dither * t).cos()] };
    // The displacement_pressure integrator is clamped at ±drive_limit: its
    // law is fitted differenced (independent of the integrator's state),
    // twice, the second time without the samples where it is clamped.
    let mut kpp_pass1: Option<f64> = None;
    let mut pass = 0;
    let (a, sa, b, sb) = loop {
        pass += 1;
        // Regressors of the pressure demand (or of the drive for
        // `displacement`) and of the drive given the pressure error; the
        // drive without its (deterministic) dither.
        let mut xa: Vec<Vec<f64>> = Vec::new();
        let mut ya = Vec::new();
        let mut xb: Vec<Vec<f64>> = Vec::new();
        let mut yb = Vec::new();
        for run in runs.iter() {
            let e = position_error(run)?;
            let (cv, vel, dp) = (run.need("command_vel")?, run.need("vel")?, run.need("dp")?);
            let drive = run.need("drive")?;
            let pd = if structure.has_pressure_loop() {
                run.need("dp_demand")?
            } else {
                drive
            };
            let dt = 1.0 / run.fs_hz()?;
            let outer_closed = replayable(run);
            let (mut prev_law, mut prev_err, mut prev_free) = (0.0, 0.0, false);
            for i in 0..drive.len() {
                let free_drive = drive[i].abs() < 0.98 * lim;
                // Known dither comes off the drive; a free one is fitted.
                let dither = if c.dither_amp_v == 0.0 || dither_free {
                    0.0
                } else {
                    c.dither_amp_v * (w_dither * run.t[i] + c.dither_phase_rad).sin()
                };
                let law = drive[i] - dither;
                let [s_i, c_i] = sc(run.t[i]);
                let with_dither = |mut x: Vec<f64>, d: [f64; 2]| {
                    if dither_free {
                        x.extend(d);
                    }
                    x
                };
                let mut push_a = |x: Vec<f64>, y: f64| {
                    if outer_closed {
                        xa.push(x);
                        ya.push(y);
                    }
                };
                match structure {
                    Structure::Displacement {
                        gain_scheduling, ..
                    } => {
                        if free_drive {
                            let y = if gain_scheduling {
                                law * schedule(law, dp[i], ps).sqrt()
                            } else {
                                law
                            };
                            push_a(with_dither(vec![e[i], cv[i] - vel[i]], [s_i, c_i]), y);
                        }
                    }
                    Structure::DisplacementPressure { .. } => {
                        push_a(vec![e[i], cv[i] - vel[i]], pd[i]);
                        // Differenced: Δdrive = kpp·Δerr + ki·err·dt holds
                        // whatever the integrator's state, except while it
                        // is clamped (pass 2 leaves those samples out).
                        let err = pd[i] - dp[i];
                        let integ_free = |d: f64, er: f64| match kpp_pass1 {
                            Some(kpp) => (d - kpp * er).abs() < 0.99 * lim,
                            None => true,
                        };
                        if i > 0
                            && free_drive
                            && prev_free
                            && integ_free(law, err)
                            && integ_free(prev_law, prev_err)
                        {
                            let [s0, c0] = sc(run.t[i - 1]);
                            xb.push(with_dither(
                                vec![err - prev_err, err * dt],
                                [s_i - s0, c_i - c0],
                            ));
                            yb.push(law - prev_law);
                        }
                        prev_law = law;
                        prev_err = err;
                    }
                    Structure::PressureRate { .. } => {
                        push_a(vec![e[i], vel[i]], pd[i]);
                        if free_drive {
                            xb.push(with_dither(vec![pd[i] - dp[i]], [s_i, c_i]));
                            yb.push(law);
                        }
                    }
                    Structure::PressureRateFf { .. } => {
                        push_a(vec![e[i], cv[i], vel[i]], pd[i]);
                        if free_drive {
                            xb.push(with_dither(vec![pd[i] - dp[i]], [s_i, c_i]));
                            yb.push(law);
                        }
                    }
                }
                prev_free = free_drive;
            }
        }
        // Inner-loop runs alone leave the outer law without samples: then only
        // the pressure law is fitted (and an outer gain marked free is an error).
        let outer_free = free.iter().any(|f| {
            matches!(
                f.path.as_str(),
                "controller.structure.kp_v_per_deg"
                    | "controller.structure.kd_v_per_deg_s"
                    | "controller.structure.kp_bar_per_deg"
                    | "controller.structure.kd_bar_per_deg_s"
                    | "controller.structure.kp_per_s"
                    | "controller.structure.kr_bar_per_deg_s"
                    | "controller.structure.kff"
            )
        });
        let (a, sa) = if xa.is_empty() && !outer_free {
            let keep = |p: &str| model.param(p).unwrap_or(0.0);
            match structure {
                Structure::Displacement { .. } => (
                    vec![
                        keep("controller.structure.kp_v_per_deg"),
                        keep("controller.structure.kd_v_per_deg_s"),
                    ],
                    vec![0.0; 2],
                ),
                Structure::DisplacementPressure { .. } => (
                    vec![
                        keep("controller.structure.kp_bar_per_deg"),
                        keep("controller.structure.kd_bar_per_deg_s"),
                    ],
                    vec![0.0; 2],
                ),
                Structure::PressureRate {
                    kp_per_s,
                    kr_bar_per_deg_s,
                    ..
                } => (
                    vec![kp_per_s * kr_bar_per_deg_s, -kr_bar_per_deg_s],
                    vec![0.0; 2],
                ),
                Structure::PressureRateFf {
                    kp_per_s,
                    kr_bar_per_deg_s,
                    kff,
                    ..
                } => (
                    vec![
                        kp_per_s * kr_bar_per_deg_s,
                        kff * kr_bar_per_deg_s,
                        -kr_bar_per_deg_s,
                    ],
                    vec![0.0; 3],
                ),
            }
        } else if xa.is_empty() {
            return Err(AnalysisError::Fit {
                subsystem: "compensator",
                reason: "the outer-loop gains cannot be fitted on inner-loop tests alone (outer loops open): add a closed-loop run".into(),
            });
        } else {
            solve_ls(&xa, &ya)?
        };
        let (b, sb) = if structure.has_pressure_loop() {
            solve_ls(&xb, &yb)?
        } else {
            (Vec::new(), Vec::new())
        };
        // displacement_pressure: a second pass without the samples where
        // the integrator sits at its clamp (seen with the first pass's kpp).
        match structure {
            Structure::DisplacementPressure { .. } if pass == 1 => kpp_pass1 = Some(b[0]),
            _ => break (a, sa, b, sb),
        }
    };
    // Gains and their standard errors (a ratio's by the delta method,
    // neglecting the covariance of its two coefficients).
    let ratio_se = |num: f64, s_num: f64, den: f64, s_den: f64| {
        ((s_num / den).powi(2) + (num * s_den / (den * den)).powi(2)).sqrt()
    };
    // The dither's (A, B) are the last two coefficients of the drive's
    // equation (of the only one for `displacement`).
    let (ab, sab) = if !dither_free {
        (None, None)
    } else if structure.has_pressure_loop() {
        (
            Some([b[b.len() - 2], b[b.len() - 1]]),
            Some([sb[sb.len() - 2], sb[sb.len() - 1]]),
        )
    } else {
        (
            Some([a[a.len() - 2], a[a.len() - 1]]),
            Some([sa[sa.len() - 2], sa[sa.len() - 1]]),
        )
    };
    let mut gains: Vec<(&str, f64, f64)> = match structure {
        Structure::Displacement { .. } => vec![
            ("controller.structure.kp_v_per_deg", a[0], sa[0]),
            ("controller.structure.kd_v_per_deg_s", a[1], sa[1]),
        ],
        Structure::DisplacementPressure { .. } => vec![
            ("controller.structure.kp_bar_per_deg", a[0], sa[0]),
            ("controller.structure.kd_bar_per_deg_s", a[1], sa[1]),
            ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
            ("controller.structure.ki_v_per_bar_s", b[1], sb[1]),
        ],
        Structure::PressureRate { .. } => {
            let kr = -a[1];
            vec![
                (
                    "controller.structure.kp_per_s",
                    a[0] / kr,
                    ratio_se(a[0], sa[0], kr, sa[1]),
                ),
                ("controller.structure.kr_bar_per_deg_s", kr, sa[1]),
                ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
            ]
        }
        Structure::PressureRateFf { .. } => {
            let kr = -a[2];
            vec![
                (
                    "controller.structure.kp_per_s",
                    a[0] / kr,
                    ratio_se(a[0], sa[0], kr, sa[2]),
                ),
                ("controller.structure.kr_bar_per_deg_s", kr, sa[2]),
                ("controller.structure.kpp_v_per_bar", b[0], sb[0]),
                (
                    "controller.structure.kff",
                    a[1] / kr,
                    ratio_se(a[1], sa[1], kr, sa[2]),
                ),
            ]
        }
    };
    if let (Some([da, db]), Some([sda, sdb])) = (ab, sab) {
        let amp = da.hypot(db);
        let se_amp = if amp > 0.0 {
            ((da * sda).powi(2) + (db * sdb).powi(2)).sqrt() / amp
        } else {
            sda.max(sdb)
        };
        let phase = db.atan2(da);
        let se_phase = if amp > 0.0 {
            ((db * sda).powi(2) + (da * sdb).powi(2)).sqrt() / (amp * amp)
        } else {
            std::f64::consts::PI
        };
        gains.push(("controller.dither_amp_v", amp, se_amp));
        gains.push(("controller.dither_phase_rad", phase, se_phase));
    }
    // Only the gains marked free change; the others keep the model's value.
    let chosen: Vec<(&str, f64, f64)> = gains
        .into_iter()
        .filter(|(p, _, _)| free.iter().any(|f| f.path == *p))
        .collect();
    let mut warnings = Vec::new();
    let mut clamped = Vec::new();
    for (path, v, _) in &chosen {
        let f = free
            .iter()
            .find(|f| f.path == *path)
            .expect("chosen from free");
        if !v.is_finite() {
            return Err(AnalysisError::Fit {
                subsystem: "compensator",
                reason: format!(
                    "{path}: the least-squares gain is not finite (the inputs do not excite it)"
                ),
            });
        }
        if *v < f.min || *v > f.max {
            warnings.push(format!(
                "{path}: least squares gives {v}, outside its bounds [{}, {}]; clamped",
                f.min, f.max
            ));
        }
        clamped.push((*path, v.clamp(f.min, f.max)));
    }
    let fitted = model.with_params(&clamped)?;
    let r1 = residual_restarted(&fitted, Subsystem::Compensator, runs, Shooting::STANDARD)?;
    let params = clamped
        .iter()
        .zip(&chosen)
        .map(|((path, v), (_, _, se))| {
            let f = free.iter().find(|f| f.path == *path).expect("free");
            Ok(ParamEstimate::new(
                path,
                model.param(path)?,
                *v,
                *se,
                f.min,
                f.max,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((fitted, params, c0, cost(&r1), 1, true, warnings))
}
