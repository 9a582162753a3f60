//! The held-out measure a diagnosis scores with: a subsystem's error
//! beyond the measurement noise (the noise read from each measurement
//! itself), the residual per regime, the run a fit bends to, and the BIC
//! with the residual's correlation length.

use serde::Serialize;

use fmscope_plant::Model;

use crate::checking::fit::{RunData, Subsystem, predict};
use crate::checking::model_check::check_model;
use crate::checking::validate::ValidateOptions;
use crate::error::{AnalysisError, Result};
use crate::metric::Metric;

/// A fitting run whose share of a fit's cost is above one half: it alone
/// weighs more than every other fitting run together.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DominantRun {
    pub run: String,
    /// Its share of the cost: its squared NRMSE over the sum of every
    /// fitting run's (the fit weighs each run's squared NRMSE alike).
    pub share: f64,
    /// Its NRMSE: residual RMS over the measurement's spread (the outputs
    /// pooled).
    pub nrmse: f64,
    /// The largest NRMSE among the other fitting runs.
    pub others_max_nrmse: f64,
}

impl std::fmt::Display for DominantRun {
    /// `` `step 10` (89 % of the fit's cost, NRMSE 15.129; the other runs at most 4.280) ``
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` ({:.0} % of the fit's cost, NRMSE {:.3}; the other runs at most {:.3})",
            self.run,
            100.0 * self.share,
            self.nrmse,
            self.others_max_nrmse
        )
    }
}

/// Held-out score of a subsystem: its error beyond the measurement noise,
/// and the residual energy per regime (normalised units) with the regimes'
/// excess shares.
#[derive(Debug, Clone)]
pub(crate) struct Score {
    pub(crate) error: f64,
    /// RMS residual over the noise's RMS, outputs pooled (`None` without noise).
    pub(crate) over_noise: Option<f64>,
    /// (regime, residual energy, excess share, expected share: the share of
    /// the energy its time in each run explains, `PooledRegime::expected_share`).
    pub(crate) regimes: Vec<(&'static str, f64, f64, f64)>,
    /// Total residual energy in the same units.
    pub(crate) total_energy: f64,
    /// Held-out runs the model could not be scored on, with why.
    pub(crate) skipped: Vec<(String, String)>,
}

/// Per held-out run and output signal: (samples, variance, noise variance
/// from [`noise_variance`]) of the measurement, which no model changes.
pub(crate) type MeasuredStats = std::collections::HashMap<(String, &'static str), (f64, f64, f64)>;

/// [`MeasuredStats`] of every output of `subs` on `held`, computed once per
/// diagnosis (the measured side of any model's prediction: the baseline's).
pub(crate) fn measured_stats(model: &Model, subs: &[Subsystem], held: &[RunData]) -> MeasuredStats {
    let mut out = MeasuredStats::new();
    for &sub in subs {
        for run in held {
            for p in predict(model, sub, run).into_iter().flatten() {
                let n = p.measured.len() as f64;
                let mean = p.measured.iter().sum::<f64>() / n;
                let var = p.measured.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n;
                out.insert(
                    (run.name.clone(), p.signal),
                    (n, var, noise_variance(&p.measured)),
                );
            }
        }
    }
    out
}

/// Variance of the white measurement noise on `y`, from its second
/// difference: `y[k+1] − 2y[k] + y[k−1]` of white noise has variance 6σ²,
/// while a signal smooth at the sample rate contributes little; the median
/// absolute value (robust: transients are few) over `0.6745·√6`.
pub fn noise_variance(y: &[f64]) -> f64 {
    if y.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = y
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    let sigma = *m / (0.674_489_75 * 6f64.sqrt());
    sigma * sigma
}

/// `sub`'s held-out error beyond the noise:
/// `√(Σ max(0, SSE − N·σ²) / Σ N·var)` over the outputs (run and signal),
/// σ² each output's own noise variance ([`noise_variance`]), var its
/// spread. A model that explains everything but the noise scores 0, so an
/// effect's reduction is not capped by the noise floor; pooling the
/// energies (rather than averaging per-run ratios) lets each run weigh by
/// its excitation, so a barely excited dwell whose Δp is mostly noise does
/// not set the floor of every candidate.
pub(crate) fn score(
    model: &Model,
    sub: Subsystem,
    held: &[RunData],
    stats: &MeasuredStats,
) -> Result<Score> {
    let mut m = model.clone();
    m.fit.fitted_on.clear();
    let c = check_model(&m, held, &[sub], &ValidateOptions::default())?;
    let s = &c.subsystems[0];
    if let Metric::Unavailable(why) = &s.fit_pct {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: format!("the held-out runs cannot score it: {why}"),
        });
    }
    let (mut excess, mut spread, mut sse, mut floor) = (0.0, 0.0, 0.0, 0.0);
    for rc in &s.runs {
        let Some(&(n, var, noise)) = stats.get(&(rc.run.clone(), rc.signal)) else {
            continue;
        };
        if var <= 0.0 {
            continue;
        }
        let mse = rc.validation.rms * rc.validation.rms;
        excess += (mse - noise).max(0.0) * n;
        spread += var * n;
        sse += mse * n;
        floor += noise * n;
    }
    let over_noise = (floor > 0.0).then(|| (sse / floor).sqrt());
    let error = if spread > 0.0 {
        (excess / spread).sqrt()
    } else {
        0.0
    };
    if !error.is_finite() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "the held-out error is not finite".into(),
        });
    }
    // Residual energy per regime in the pooled normalised units of
    // model_check (fit % → total energy ∝ (1 − fit)²).
    let total = match &s.fit_pct {
        Metric::Value(f) => (1.0 - f / 100.0).powi(2),
        Metric::Unavailable(_) => 0.0,
    };
    Ok(Score {
        error,
        over_noise,
        regimes: s
            .worst_regimes
            .iter()
            .map(|r| {
                (
                    r.regime,
                    r.energy_share * total,
                    r.excess_share,
                    r.expected_share,
                )
            })
            .collect(),
        total_energy: total,
        skipped: s.skipped.clone(),
    })
}

/// `model`'s held-out error beyond the noise on `sub`, the measure the
/// diagnosis scores every candidate with (`error_before`, `error_after`):
/// for a reference such as the generator's own model of a test case, the
/// floor an added effect should reach. Scored on the held-out runs
/// `model` can simulate (a run it leaves the physical envelope on is left
/// out, as the diagnosis leaves it out of a candidate's own score).
pub fn held_out_error(model: &Model, sub: Subsystem, held: &[RunData]) -> Result<f64> {
    let stats = measured_stats(model, &[sub], held);
    Ok(score(model, sub, held, &stats)?.error)
}

/// The baseline's and a candidate's held-out scores on the same runs.
/// [`score`] leaves out a run a model cannot simulate, so when the two
/// models leave out different runs, each would be scored on a set of its
/// own: a candidate that cannot simulate the hardest run would drop it
/// and look better, and one that can simulate a run the baseline cannot
/// would be charged for it. Then both are scored again on the runs both
/// can simulate, and the warning names the runs left out and why. `before`
/// is the baseline's score on all of `held`.
pub(crate) fn on_common_runs<'a>(
    model: &Model,
    with: &Model,
    sub: Subsystem,
    held: &[RunData],
    stats: &MeasuredStats,
    before: &'a Score,
) -> Result<(std::borrow::Cow<'a, Score>, Score, Option<String>)> {
    use std::borrow::Cow;
    let after = score(with, sub, held, stats)?;
    let names = |s: &Score| {
        let mut v: Vec<String> = s.skipped.iter().map(|(r, _)| r.clone()).collect();
        v.sort();
        v.dedup();
        v
    };
    if names(before) == names(&after) {
        return Ok((Cow::Borrowed(before), after, None));
    }
    let why = |who: &str, s: &Score, run: &str| {
        s.skipped
            .iter()
            .find(|(r, _)| r == run)
            .map(|(_, w)| format!("`{run}` ({who} cannot be scored on it: {w})"))
    };
    let left_out: Vec<String> = held
        .iter()
        .filter_map(|r| {
            why("the baseline", before, &r.name).or_else(|| why("the candidate", &after, &r.name))
        })
        .collect();
    let common: Vec<RunData> = held
        .iter()
        .filter(|r| {
            !before.skipped.iter().any(|(n, _)| *n == r.name)
                && !after.skipped.iter().any(|(n, _)| *n == r.name)
        })
        .cloned()
        .collect();
    if common.is_empty() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: format!(
                "no held-out run scores both the baseline and the candidate: {}",
                left_out.join("; ")
            ),
        });
    }
    let warning = format!(
        "the {} subsystem is scored, before and after, on the {} of the {} held-out runs both models can simulate; left out: {}",
        sub.name(),
        common.len(),
        held.len(),
        left_out.join("; ")
    );
    Ok((
        Cow::Owned(score(model, sub, &common, stats)?),
        score(with, sub, &common, stats)?,
        Some(warning),
    ))
}

/// The [`DominantRun`] among `residuals` (per run and output, as
/// [`residuals`] gives them), if there is one among at least three runs
/// (with two, one of them always holds half).
pub(crate) fn dominant_run(residuals: &[(String, Vec<f64>)]) -> Option<DominantRun> {
    // Per run: (name, Σ squared normalised residual, samples), outputs pooled.
    let mut per_run: Vec<(&str, f64, usize)> = Vec::new();
    for (run, e) in residuals {
        let sq: f64 = e.iter().map(|v| v * v).sum();
        match per_run.iter_mut().find(|r| r.0 == run.as_str()) {
            Some(r) => {
                r.1 += sq;
                r.2 += e.len();
            }
            None => per_run.push((run, sq, e.len())),
        }
    }
    let per_run: Vec<(&str, f64)> = per_run
        .into_iter()
        .filter(|r| r.2 > 0)
        .map(|(run, sq, n)| (run, sq / n as f64))
        .collect();
    if per_run.len() < 3 {
        return None;
    }
    let total: f64 = per_run.iter().map(|r| r.1).sum();
    let (i, top) = per_run
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
    if !(total.is_finite() && total > 0.0 && top.1 / total > 0.5) {
        return None;
    }
    let others_max = per_run
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != i)
        .map(|(_, r)| r.1)
        .fold(0.0, f64::max);
    Some(DominantRun {
        run: top.0.to_string(),
        share: top.1 / total,
        nrmse: top.1.sqrt(),
        others_max_nrmse: others_max.sqrt(),
    })
}

/// Where a candidate's improvement sits: (regime, share of that regime's
/// residual energy removed [%], the baseline's excess share there, the
/// concentration), see [`Evidence::regime`].
pub(crate) fn where_it_helps(before: &Score, after: &Score) -> (&'static str, f64, f64, f64) {
    let removed_total = before.total_energy - after.total_energy;
    let energy_after = |name: &str| {
        after
            .regimes
            .iter()
            .find(|r| r.0 == name)
            .map_or(0.0, |r| r.1)
    };
    let removed_pct = |e0: f64, name: &str| {
        if e0 > 0.0 {
            100.0 * (e0 - energy_after(name)) / e0
        } else {
            0.0
        }
    };
    if removed_total > 0.0 {
        let best = before
            .regimes
            .iter()
            .filter(|r| r.0 != crate::checking::validate::OTHER && r.3 > 0.0)
            .map(|r| (r, (r.1 - energy_after(r.0)) / removed_total / r.3))
            .filter(|(_, c)| *c > 1.0)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((r, c)) = best {
            return (r.0, removed_pct(r.1, r.0), r.2, c);
        }
    }
    match before
        .regimes
        .iter()
        .find(|r| r.0 == crate::checking::validate::OTHER)
    {
        Some(r) if removed_total > 0.0 => {
            let c = if r.3 > 0.0 {
                (r.1 - energy_after(r.0)) / removed_total / r.3
            } else {
                0.0
            };
            (r.0, removed_pct(r.1, r.0), r.2, c)
        }
        _ => (crate::checking::validate::OTHER, 0.0, 0.0, 0.0),
    }
}

/// Normalised residual of `sub` on `runs` (each run's output over its
/// spread), per run and output, with the run's name; runs `model` cannot
/// be simulated on are left out.
pub(crate) fn residuals(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
) -> Vec<(String, Vec<f64>)> {
    runs.iter()
        .filter_map(|run| Some((run, predict(model, sub, run).ok()?)))
        .flat_map(|(run, preds)| {
            preds.into_iter().map(move |p| {
                let k = crate::checking::data::inverse_spread(&p.measured);
                let e = p
                    .predicted
                    .iter()
                    .zip(&p.measured)
                    .map(|(a, b)| (a - b) * k)
                    .collect();
                (run.name.clone(), e)
            })
        })
        .collect()
}

/// Correlation length of a residual [samples]: `1 + 2·Σρ(k)` over the lags
/// before the first non-positive autocorrelation (the initial positive
/// sequence), at least 1. The autocorrelation is taken by FFT.
pub(crate) fn correlation_length(e: &[f64]) -> f64 {
    use rustfft::{FftPlanner, num_complex::Complex64};
    let n = e.len();
    if n < 4 {
        return 1.0;
    }
    let mean = e.iter().sum::<f64>() / n as f64;
    let m = (2 * n).next_power_of_two();
    let mut x: Vec<Complex64> = e.iter().map(|v| Complex64::new(v - mean, 0.0)).collect();
    x.resize(m, Complex64::new(0.0, 0.0));
    let mut planner = FftPlanner::<f64>::new();
    planner.plan_fft_forward(m).process(&mut x);
    for v in x.iter_mut() {
        *v = Complex64::new(v.norm_sqr(), 0.0);
    }
    planner.plan_fft_inverse(m).process(&mut x);
    let c0 = x[0].re;
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut tau = 1.0;
    for v in &x[1..n / 2] {
        let rho = v.re / c0;
        if rho <= 0.0 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau.max(1.0)
}

/// BIC of a Gaussian residual with `n_eff` independent samples: `n·ln(RSS/N)
/// + k·ln n`, RSS/N the mean squared normalised residual.
pub(crate) fn bic(mean_sq: f64, n_eff: f64, k: usize) -> f64 {
    n_eff * mean_sq.max(1e-300).ln() + k as f64 * n_eff.max(1.0).ln()
}

pub(crate) fn mean_sq(r: &[(String, Vec<f64>)]) -> f64 {
    let (s, n) = r
        .iter()
        .flat_map(|(_, e)| e)
        .fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

pub(crate) fn duration_s(runs: &[RunData]) -> f64 {
    runs.iter()
        .map(|r| match (r.t.first(), r.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        })
        .sum()
}
