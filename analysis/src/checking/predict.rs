//! Each subsystem's prediction from its own measured inputs, and the
//! residuals and costs a fit and a diagnosis compare against the log.

use fmscope_plant::subsystem::{
    LoadRun, ValveRun, simulate_load, simulate_valve_pair_while, simulate_valve_while,
};
use fmscope_plant::{Biquad, Model, Procedure, RunOptions, SampledDemand, Simulation, Structure};

use super::data::{
    Prediction, RunData, Shooting, Subsystem, cost, inverse_spread, replayable, restart_samples,
    usable_runs, zero_phase_rate,
};
use crate::error::{AnalysisError, Result};

/// The subsystem's predictions on one run (the loop gives `pos`, then `dp`).
pub fn predict(model: &Model, sub: Subsystem, run: &RunData) -> Result<Vec<Prediction>> {
    predict_restarted(model, sub, run, Shooting::STANDARD)
}

/// The valve subsystem's Δp prediction on `run` under `shooting`
/// ([`predict_restarted`]), each predicted sample handed to `keep`
/// (sample index, Δp [bar]) as it is simulated; `None` once `keep`
/// returns false ([`simulate_valve_while`]).
pub(crate) fn valve_prediction_while(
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
pub(crate) fn valve_prediction_pair_while(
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
pub(crate) fn valve_run<'a>(
    run: &'a RunData,
    rate: &'a [f64],
    shooting: Shooting,
) -> Result<ValveRun<'a>> {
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
pub(crate) fn measured_rate(sub: Subsystem, run: &RunData) -> Result<Option<Vec<f64>>> {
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
pub(crate) fn predict_restarted_at(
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
        Subsystem::Loop => predict_loop(model, run, fs),
    }
}

/// The whole loop's `pos` (and `dp`) replayed on `run` (sampled at `fs`
/// [Hz]) by the closed-loop simulation, noise-free.
fn predict_loop(model: &Model, run: &RunData, fs: f64) -> Result<Vec<Prediction>> {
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
    // The loop's input is what it is replayed from: the residual's
    // correlation with it is the loop's, not the limiter's.
    let input = replay.pos_deg.clone();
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
        input: input.clone(),
    }];
    if let Some(dp) = run.get("dp") {
        out.push(Prediction {
            signal: "dp",
            measured: dp.to_vec(),
            predicted: take("dp"),
            input,
        });
    }
    Ok(out)
}

/// Cost ½‖r‖² of `sub`'s normalised residual on the runs that can drive it
/// (what [`fit_subsystem`](super::fit::fit_subsystem) minimises).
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

/// A prediction's residual normalised by its measurement's spread and
/// length, so that runs and signals weigh alike.
pub(crate) fn normalised_residual(p: &Prediction) -> impl Iterator<Item = f64> + '_ {
    let n = p.measured.len() as f64;
    let scale = inverse_spread(&p.measured);
    p.predicted
        .iter()
        .zip(&p.measured)
        .map(move |(yh, y)| (yh - y) * scale / n.sqrt())
}

/// Normalised residual of a subsystem over several runs, the runs
/// simulated side by side (on the current rayon pool; the residual is the
/// same, in run order, whatever the number of threads).
pub(crate) fn residual_restarted(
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
pub(crate) fn measured_rates(sub: Subsystem, runs: &[&RunData]) -> Result<Vec<Option<Vec<f64>>>> {
    runs.iter().map(|r| measured_rate(sub, r)).collect()
}

/// [`residual_restarted`] with each run's [`measured_rate`] given.
pub(crate) fn residual_restarted_at(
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
pub(crate) fn residual_restarted_pair_at(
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
pub(crate) fn joined_residual(
    sub: Subsystem,
    predictions: Vec<Result<Vec<Prediction>>>,
) -> Result<Vec<f64>> {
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

/// The factor `1 − sgn(d)·dp/Ps` (floored at 0.1) whose square root the
/// displacement structure's gain scheduling divides by (plant::Controller).
pub(crate) fn schedule(d: f64, dp_bar: f64, ps_bar: f64) -> f64 {
    (1.0 - d.signum() * dp_bar / ps_bar).max(0.1)
}

pub(crate) fn position_error(run: &RunData) -> Result<Vec<f64>> {
    let c = run.need("command_pos")?;
    let p = run.need("pos")?;
    Ok(c.iter().zip(p).map(|(c, p)| c - p).collect())
}

/// The compensator's output from measured inputs and the model's gains:
/// (pressure demand [bar] if the structure has one, drive [V], saturated).
/// With the outer loops open (inner-loop test) the pressure demand is the
/// injected one, as logged, and only the pressure law is predicted.
pub(crate) fn compensator_output(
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
    let pd = if outer_open && model.controller.structure.has_pressure_loop() {
        Some(run.need("dp_demand")?.to_vec())
    } else {
        pressure_law(&model.controller.structure, &e, cv, vel)
    };
    let drive = match (model.controller.structure, &pd) {
        (
            Structure::Displacement {
                kp_v_per_deg,
                kd_v_per_deg_s,
                gain_scheduling,
            },
            _,
        ) => (0..n)
            .map(|i| {
                let mut d = kp_v_per_deg * e[i] + kd_v_per_deg_s * (cv[i] - vel[i]);
                if gain_scheduling {
                    d /= schedule(d, dp[i], ps).sqrt();
                }
                finish(i, d)
            })
            .collect(),
        (
            Structure::DisplacementPressure {
                kpp_v_per_bar,
                ki_v_per_bar_s,
                ..
            },
            Some(pd),
        ) => {
            let mut integ = 0.0;
            (0..n)
                .map(|i| {
                    let err = pd[i] - dp[i];
                    integ = (integ + ki_v_per_bar_s * err * dt).clamp(-lim, lim);
                    finish(i, kpp_v_per_bar * err + integ)
                })
                .collect()
        }
        (Structure::PressureRate { kpp_v_per_bar, .. }, Some(pd))
        | (Structure::PressureRateFf { kpp_v_per_bar, .. }, Some(pd)) => (0..n)
            .map(|i| finish(i, kpp_v_per_bar * (pd[i] - dp[i])))
            .collect(),
        (_, None) => {
            return Err(AnalysisError::Fit {
                subsystem: "compensator",
                reason: "the structure has a pressure loop but no pressure law".into(),
            });
        }
    };
    Ok((pd, drive))
}

/// The pressure demand [bar] the outer loops ask for, from the position
/// error `e` [deg] and the command's and the measured velocity [deg/s];
/// `None` for a structure without a pressure loop.
fn pressure_law(s: &Structure, e: &[f64], cv: &[f64], vel: &[f64]) -> Option<Vec<f64>> {
    let n = e.len();
    match *s {
        Structure::Displacement { .. } => None,
        Structure::DisplacementPressure {
            kp_bar_per_deg,
            kd_bar_per_deg_s,
            ..
        } => Some(
            (0..n)
                .map(|i| kp_bar_per_deg * e[i] + kd_bar_per_deg_s * (cv[i] - vel[i]))
                .collect(),
        ),
        Structure::PressureRate {
            kp_per_s,
            kr_bar_per_deg_s,
            ..
        } => Some(
            (0..n)
                .map(|i| kr_bar_per_deg_s * (kp_per_s * e[i] - vel[i]))
                .collect(),
        ),
        Structure::PressureRateFf {
            kp_per_s,
            kr_bar_per_deg_s,
            kff,
            ..
        } => Some(
            (0..n)
                .map(|i| kr_bar_per_deg_s * (kp_per_s * e[i] + kff * cv[i] - vel[i]))
                .collect(),
        ),
    }
}
