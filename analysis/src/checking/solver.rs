//! The one solver of the nonlinear subsystems: a bounded
//! Levenberg–Marquardt in the unit box of the free parameters' bounds,
//! its Jacobian by forward differences.

use fmscope_plant::Model;
use nalgebra::{DMatrix, DVector};

use super::data::{
    FitOptions, Fitted, ParamEstimate, Progress, RunData, Subsystem, cost, fit_shooting,
};
use super::predict::{measured_rates, residual_restarted_at, residual_restarted_pair_at};
use crate::error::{AnalysisError, Result};

/// Bounded Levenberg–Marquardt of a subsystem's free parameters.
pub(crate) fn fit_nonlinear(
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
pub(crate) type PairResidual<'a> = dyn Fn(&Model, &Model) -> [Result<Vec<f64>>; 2] + 'a;

/// [`least_squares`] with `pair`, the residuals of two models at once
/// (`[residual(a), residual(b)]` bit for bit, however computed): the
/// Jacobian's columns are costed two at a time.
pub(crate) fn least_squares_paired(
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
