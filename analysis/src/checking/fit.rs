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

use fmscope_plant::Model;

pub use fmscope_plant::subsystem::SpoolRestart;

pub use super::catalogue::{
    EffectForm, add_effect_for_fit, effect_already_present, effect_faint_values, effect_forms,
    unknown_effect,
};
use super::compensator::fit_compensator;
pub use super::data::{
    FitOptions, FitResult, ParamEstimate, Prediction, Progress, RATE_FILTER_HZ, RunData,
    SUBSYSTEM_RESTART_S, SUBSYSTEMS, Shooting, Subsystem, fit_shooting, zero_phase_lowpass,
    zero_phase_rate,
};
use super::data::{cost, replayable};
use super::predict::residual_restarted;
pub use super::predict::{
    predict, predict_restarted, subsystem_cost, subsystem_cost_restarted, subsystem_residual,
};
use super::solver::fit_nonlinear;
pub use super::solver::least_squares;
use crate::error::{AnalysisError, Result};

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
