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
    let unit = Unit {
        model,
        free,
        span,
        sub,
        residual,
        pair,
    };
    let to_model = |z: &DVector<f64>| unit.to_model(z);
    let mut z = DVector::from_iterator(p, (0..p).map(|i| (start[i] - free[i].min) / unit.span[i]));
    let mut r = DVector::from_vec(r0);
    let mut c = c0;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    let mut stalled = false;
    let mut j = unit.jacobian(&z, &r)?;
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
        let step = unit.downhill(&z, &jtj, &g, c, &mut lambda, opts);
        let improved = step.is_some();
        if let Some((zn, rn, cn, small)) = step {
            converged = small;
            (z, r, c) = (zn, rn, cn);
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
        j = unit.jacobian(&z, &r)?;
        if converged {
            break;
        }
    }
    let mut fitted = to_model(&z)?;
    for (f, &v) in free.iter().zip(&start) {
        fitted.fit.started_from.entry(f.path.clone()).or_insert(v);
    }
    let (params, warnings) = estimates(
        &unit,
        &start,
        &z,
        &j,
        (c0, c),
        (iterations, converged, stalled),
        opts,
    );
    Ok((fitted, params, c0, c, iterations, converged, warnings))
}

/// The unit box a fit moves in: the free parameters with their spans, and
/// the residuals it costs a point of the box with.
struct Unit<'a> {
    model: &'a Model,
    free: &'a [fmscope_plant::FreeParam],
    span: Vec<f64>,
    sub: Subsystem,
    residual: &'a dyn Fn(&Model) -> Result<Vec<f64>>,
    pair: &'a PairResidual<'a>,
}

impl Unit<'_> {
    /// The model at point `z` of the box (each coordinate clamped into it).
    fn to_model(&self, z: &DVector<f64>) -> Result<Model> {
        let vals: Vec<(&str, f64)> = self
            .free
            .iter()
            .enumerate()
            .map(|(i, f)| (f.path.as_str(), f.min + z[i].clamp(0.0, 1.0) * self.span[i]))
            .collect();
        Ok(self.model.with_params(&vals)?)
    }
    /// The first damped Gauss–Newton step from `z` (cost `c`, the normal
    /// equations `jtj`, gradient `g`) that lowers the cost, trying up to
    /// twelve dampings from `lambda` up (`lambda` left at the next one to
    /// try): the new point, its residual and cost, and whether the fall
    /// was small enough to call the fit converged; `None` when no damping
    /// gives one. A step into the model's invalid region, or one whose
    /// simulation fails, is refused like an uphill step.
    fn downhill(
        &self,
        z: &DVector<f64>,
        jtj: &DMatrix<f64>,
        g: &DVector<f64>,
        c: f64,
        lambda: &mut f64,
        opts: &FitOptions,
    ) -> Option<(DVector<f64>, DVector<f64>, f64, bool)> {
        for _ in 0..12 {
            let mut a = jtj.clone();
            for k in 0..z.len() {
                a[(k, k)] += *lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-g)) else {
                *lambda *= 10.0;
                continue;
            };
            let zn = (z + &step).map(|v| v.clamp(0.0, 1.0));
            let rn = match self.to_model(&zn).and_then(|m| (self.residual)(&m)) {
                Ok(rn) => DVector::from_vec(rn),
                Err(_) => {
                    *lambda *= 10.0;
                    continue;
                }
            };
            let cn = cost(rn.as_slice());
            if cn < c {
                let rel = (c - cn) / c.max(1e-300);
                // A small fall counts as convergence only with a modest
                // damping (not right after a run of refused steps).
                let small = rel < opts.rel_tolerance && *lambda < 1e3;
                *lambda = (*lambda / 3.0).max(1e-9);
                return Some((zn, rn, cn, small));
            }
            *lambda *= 4.0;
        }
        None
    }

    // A probe that leaves the model's valid region (e.g. a Coulomb level
    // above the breakaway level) is tried on the other side, then shorter.
    // Each column's first probe is costed two columns at a time (`pair`);
    // a column whose first probe fails goes on alone, so the Jacobian is
    // the one probing column by column gives.
    fn jacobian(&self, z: &DVector<f64>, r: &DVector<f64>) -> Result<DMatrix<f64>> {
        let p = self.free.len();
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
                    (h != 0.0).then(|| (self.to_model(&zk), h))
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
                    let [ra, rk] = (self.pair)(&ma, &m);
                    firsts[a] = Some((ra, ha));
                    firsts[k] = Some((rk, h));
                }
            }
        }
        if let Some((a, ma, ha)) = waiting {
            firsts[a] = Some(((self.residual)(&ma), ha));
        }
        for (k, first) in firsts.into_iter().enumerate() {
            let mut last_err = None;
            let mut done = false;
            let rest = probes(k)
                .skip(1)
                .map(|(m, h)| (m.and_then(|m| (self.residual)(&m)), h));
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
                    subsystem: self.sub.name(),
                    reason: format!(
                        "{}: the model is invalid on both sides of {} ({})",
                        self.free[k].path,
                        self.free[k].min + z[k] * self.span[k],
                        last_err.map_or(String::new(), |e| e.to_string())
                    ),
                });
            }
        }
        Ok(j)
    }
}

/// The fitted values with their standard errors (from the final Jacobian
/// `j` at `z`), and the warnings: a flat or correlated direction, a stall,
/// no convergence. `costs` is (start, end); `run` is (iterations,
/// converged, stalled).
fn estimates(
    unit: &Unit,
    start: &[f64],
    z: &DVector<f64>,
    j: &DMatrix<f64>,
    (c0, c): (f64, f64),
    (iterations, converged, stalled): (usize, bool, bool),
    opts: &FitOptions,
) -> (Vec<ParamEstimate>, Vec<String>) {
    let p = unit.free.len();
    let n = j.nrows();
    // Standard errors and identifiability from the final Jacobian.
    let mut warnings = Vec::new();
    let dof = (n as f64 - p as f64).max(1.0);
    let sigma2 = 2.0 * c / dof;
    let jtj = j.transpose() * j;
    let svd = jtj.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if smin <= 1e-10 * smax.max(1e-300) {
        warnings.push(format!(
            "the cost is flat along some combination of {}: the data cannot identify them all",
            unit.free
                .iter()
                .map(|f| f.path.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let cov = jtj.try_inverse().map(|m| m * sigma2);
    let mut params = Vec::new();
    for (i, f) in unit.free.iter().enumerate() {
        let value = f.min + z[i] * unit.span[i];
        let se = cov.as_ref().map_or(f64::INFINITY, |cv| {
            cv[(i, i)].max(0.0).sqrt() * unit.span[i]
        });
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
                        unit.free[a].path, unit.free[b].path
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
    (params, warnings)
}
