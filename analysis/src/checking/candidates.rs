//! The candidates of a diagnosis, fitted and scored: each effect the
//! model lacks added in each of its forms ([`try_one`]), the form chosen on
//! the fitting runs and scored on the held-out ones, and each effect it
//! has tried removed ([`question_all`]).

use rayon::prelude::*;

use fmscope_plant::{EFFECT_NAMES, Model};

use super::added::fit_added_effect_in;
use super::catalogue::{EffectForm, add_effect_for_fit, effect_forms};
use super::diagnose::{
    Baseline, Baselines, DiagnoseOptions, Evidence, Ranked, Skipped, SubsystemError,
    effect_subsystem,
};
use super::fit::{RunData, Subsystem};
use super::question::{Questioned, Scorer, question};
use super::score::{MeasuredStats, bic, mean_sq, on_common_runs, residuals, where_it_helps};
use crate::error::{AnalysisError, Result};

/// What every candidate of one diagnosis is fitted and scored against.
pub(crate) struct Candidates<'a> {
    pub model: &'a Model,
    pub fit_runs: &'a [RunData],
    pub held_runs: &'a [RunData],
    pub stats: &'a MeasuredStats,
    pub opts: &'a DiagnoseOptions,
    pub base: &'a Baselines,
}

/// An effect with several forms is fitted in each, and the form is chosen
/// on the fitting runs alone, by the lowest BIC there (the extra parameter
/// of a form that contains another, as the leak's power law contains the
/// laminar leak, is charged); the held-out runs then score that one form,
/// once. Choosing by the held-out cut would score the form on the very
/// runs that chose it.
pub(crate) fn try_one(c: &Candidates, effect: &'static str) -> std::result::Result<Ranked, String> {
    let mut best: Option<Ranked> = None;
    let mut first_err = None;
    let forms: Vec<_> = effect_forms(effect)
        .par_iter()
        .map(|form| try_form(c, effect, form))
        .collect();
    let mut tried = Vec::new();
    for r in forms {
        match r {
            Ok(r) => {
                tried.push(format!(
                    "{} {:.1}",
                    r.form.unwrap_or("default"),
                    r.evidence.bic_after
                ));
                if best
                    .as_ref()
                    .is_none_or(|b| r.evidence.bic_after < b.evidence.bic_after)
                {
                    best = Some(r);
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    if let Some(b) = best.as_mut()
        && tried.len() > 1
    {
        b.evidence.warnings.push(format!(
            "form chosen on the fitting runs by BIC: {}",
            tried.join(", ")
        ));
    }
    best.ok_or_else(|| first_err.unwrap_or_else(|| "no form to fit".into()))
}

/// One candidate in one of its forms: added, refitted on the fitting runs,
/// scored on the held-out ones against the baseline.
fn try_form(
    c: &Candidates,
    effect: &'static str,
    form: &EffectForm,
) -> std::result::Result<Ranked, String> {
    let Candidates {
        model,
        fit_runs,
        held_runs,
        stats,
        opts,
        base: baseline,
    } = *c;
    let sub = effect_subsystem(effect).map_err(|e| e.to_string())?;
    let (base, ms0, n_eff) = match &baseline
        .iter()
        .find(|(s, _)| *s == sub)
        .expect("all four")
        .1
    {
        Ok(b) => (&b.0, b.1, b.2),
        Err(why) => return Err(why.clone()),
    };
    let (with, fit) = add_effect_for_fit(model, effect)
        .and_then(|w| {
            fit_added_effect_in(
                &w,
                effect,
                std::slice::from_ref(form),
                sub,
                fit_runs,
                &opts.fit,
                &mut |_| {},
            )
        })
        .map_err(|e| e.to_string())?;
    let (base, after, common_warning) =
        on_common_runs(model, &with, sub, held_runs, stats, base).map_err(|e| e.to_string())?;
    let base = base.as_ref();
    let mut warnings = fit.warnings;
    warnings.extend(common_warning);
    let ms1 = mean_sq(&residuals(&with, sub, fit_runs));
    if !(ms0.is_finite() && ms1.is_finite()) {
        return Err(format!(
            "fit of the {} subsystem: the residual on the fitting runs is not finite",
            sub.name()
        ));
    }
    let added = with.fit.free.len() - model.fit.free.len();
    // The regime losing the most residual energy.
    let (regime, removed, excess, concentration) = where_it_helps(base, &after);
    let mut per_subsystem = vec![SubsystemError {
        subsystem: sub.name(),
        error_before: base.error,
        error_after: after.error,
    }];
    per_subsystem.extend(loop_error(c, &with, &mut warnings));
    let reduction_pct = if base.error > 0.0 {
        100.0 * (base.error - after.error) / base.error
    } else {
        0.0
    };
    let (bic_before, bic_after) = (bic(ms0, n_eff, 0), bic(ms1, n_eff, added));
    Ok(Ranked {
        effect,
        subsystem: sub.name(),
        error_before: base.error,
        error_after: after.error,
        reduction_pct,
        significant: reduction_pct >= 100.0 * opts.min_reduction && bic_after < bic_before,
        evidence: Evidence {
            regime,
            regime_removed_pct: removed,
            regime_excess_before: excess,
            regime_concentration: concentration,
            bic_before,
            bic_after,
            effective_samples: n_eff,
            added_params: added,
            per_subsystem,
            warnings,
        },
        params: fit.params,
        form: with.effect(effect).and_then(|e| e.form_name()),
        model: Some(Box::new(with)),
    })
}

/// Every effect of the model (that a subsystem owns) tried removed
/// ([`question`]), side by side; those that could not be, as skipped.
pub(crate) fn question_all(c: &Candidates) -> (Vec<Questioned>, Vec<Skipped>) {
    let baseline = |sub: Subsystem| -> Result<&Baseline> {
        let (_, b) = c.base.iter().find(|(s, _)| *s == sub).expect("all four");
        b.as_ref().map_err(|why| AnalysisError::Fit {
            subsystem: sub.name(),
            reason: why.clone(),
        })
    };
    let held = |sub: Subsystem, m: &Model| -> Result<(f64, f64, Option<String>)> {
        let (b, a, w) = on_common_runs(c.model, m, sub, c.held_runs, c.stats, &baseline(sub)?.0)?;
        Ok((b.error, a.error, w))
    };
    let fit_ms = |sub: Subsystem, m: &Model| mean_sq(&residuals(m, sub, c.fit_runs));
    let terms = |sub: Subsystem| baseline(sub).map(|b| (b.1, b.2));
    let scorer = Scorer {
        held: &held,
        fit_ms: &fit_ms,
        baseline_terms: &terms,
    };
    let present: Vec<&'static str> = EFFECT_NAMES
        .iter()
        .copied()
        .filter(|e| c.model.effect(e).is_some())
        .collect();
    let results: Vec<_> = present
        .par_iter()
        .with_max_len(1)
        .map(|&e| (e, question(c.model, e, c.fit_runs, &scorer, c.opts)))
        .collect();
    let (mut questioned, mut skipped) = (Vec::new(), Vec::new());
    for (effect, r) in results {
        match r {
            Ok(q) => questioned.push(q),
            Err(e) => skipped.push(Skipped {
                effect,
                reason: format!("tried removed: {e}"),
            }),
        }
    }
    (questioned, skipped)
}

/// The whole loop's held-out error before and after a candidate (`with`),
/// where the baseline could be scored on it; why not, in `warnings`.
fn loop_error(c: &Candidates, with: &Model, warnings: &mut Vec<String>) -> Option<SubsystemError> {
    let (_, before) = c.base.iter().find(|(s, _)| *s == Subsystem::Loop)?;
    let before = &before.as_ref().ok()?.0;
    match on_common_runs(c.model, with, Subsystem::Loop, c.held_runs, c.stats, before) {
        Ok((b, a, w)) => {
            warnings.extend(w);
            Some(SubsystemError {
                subsystem: Subsystem::Loop.name(),
                error_before: b.error,
                error_after: a.error,
            })
        }
        Err(e) => {
            warnings.push(format!(
                "the whole loop's held-out error could not be compared: {e}"
            ));
            None
        }
    }
}
