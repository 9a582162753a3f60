//! The other half of a diagnosis: does the data support every effect the
//! model already has? Each is tried removed: the model without it, its
//! subsystem's remaining free parameters refitted on the fitting runs, and
//! scored on the held-out runs against the model with it. An effect whose
//! removal does not raise the held-out error by the share a candidate must
//! cut to count ([`DiagnoseOptions::min_reduction`]), with a lower BIC, is
//! `not supported by the data`; one whose removal cuts the error by that
//! share is wrong for this table (a linear valve modelled with the orifice
//! law), and the verdict says so before any effect is added. While the
//! subsystem fails with the effect in (its held-out error above
//! [`DiagnoseOptions::max_adequate_error`]), an effect whose removal does
//! not count cannot be judged: a missing effect's error swamps what it
//! does (a sticky valve's baseline fails whether the orifice law is in or
//! not), so it is reported as not judged rather than as unsupported.

use serde::Serialize;

use fmscope_plant::Model;

use super::diagnose::{DiagnoseOptions, effect_subsystem};
use super::fit::{RunData, Subsystem, fit_subsystem};
use super::score::bic;
use crate::error::{AnalysisError, Result};

/// An effect of the model, tried removed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Questioned {
    pub effect: &'static str,
    /// The subsystem it acts in, refitted and scored.
    pub subsystem: &'static str,
    /// Held-out error beyond the noise with the effect (the baseline's)
    /// and without it, the subsystem refitted.
    pub error_with: f64,
    pub error_without: f64,
    /// `100·(without − with)/without`: the share of the error the effect
    /// removes; negative when the table is better modelled without it.
    pub support_pct: f64,
    /// BIC on the fitting runs with and without it (lower is better).
    pub bic_with: f64,
    pub bic_without: f64,
    /// Whether the data support it: it cuts the error of the model without
    /// it by [`DiagnoseOptions::min_reduction`] or more, with a lower BIC.
    pub supported: bool,
    /// Whether removing it counts as a candidate would: it cuts the
    /// held-out error of the model with it by that share, with a lower BIC.
    pub removal_counts: bool,
    /// Whether the data can judge it: its subsystem is within
    /// [`DiagnoseOptions::max_adequate_error`] with it, or its removal
    /// counts. `supported` says nothing when this is false.
    pub judged: bool,
    /// The refit's warnings.
    pub warnings: Vec<String>,
    /// The model without the effect, refitted (not serialised).
    #[serde(skip)]
    pub model: Option<Box<Model>>,
}

impl Questioned {
    /// `100·(with − without)/with`: the cut removing it makes.
    pub fn removal_cut_pct(&self) -> f64 {
        if self.error_with > 0.0 {
            100.0 * (self.error_with - self.error_without) / self.error_with
        } else {
            0.0
        }
    }
}

/// `model` without `effect`: its entry and its parameters' `[[fit.free]]`
/// lines gone. Refuses an effect the model does not have.
pub fn remove_effect(model: &Model, effect: &str) -> Result<Model> {
    if model.effect(effect).is_none() {
        return Err(AnalysisError::Fit {
            subsystem: "model",
            reason: format!(
                "`{effect}` is not in the model; its effects: {}",
                model
                    .effects
                    .iter()
                    .map(|e| e.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    }
    let mut m = model.clone();
    m.effects.retain(|e| e.name() != effect);
    let own = format!("effects.{effect}.");
    m.fit.free.retain(|f| !f.path.starts_with(&own));
    m.validate()?;
    Ok(m)
}

/// How the diagnosis scores a model on a subsystem, as it scores its
/// candidates: the held-out errors of the baseline and of `model` on the
/// runs both can simulate (with a warning naming those left out), and the
/// mean squared normalised residual on the fitting runs.
pub(crate) struct Scorer<'a> {
    pub held: &'a (dyn Fn(Subsystem, &Model) -> Result<(f64, f64, Option<String>)> + Sync),
    pub fit_ms: &'a (dyn Fn(Subsystem, &Model) -> f64 + Sync),
    /// The baseline's mean squared residual and effective sample count on
    /// the fitting runs, per subsystem.
    pub baseline_terms: &'a (dyn Fn(Subsystem) -> Result<(f64, f64)> + Sync),
}

/// `effect` of `model` tried removed (module doc).
pub(crate) fn question(
    model: &Model,
    effect: &'static str,
    fit_runs: &[RunData],
    s: &Scorer,
    opts: &DiagnoseOptions,
) -> Result<Questioned> {
    let sub = effect_subsystem(effect)?;
    let without = remove_effect(model, effect)?;
    let (without, r) = fit_subsystem(&without, sub, fit_runs, &opts.fit, &mut |_| {})?;
    let (error_with, error_without, common) = (s.held)(sub, &without)?;
    let (ms_with, n_eff) = (s.baseline_terms)(sub)?;
    let ms_without = (s.fit_ms)(sub, &without);
    if !ms_without.is_finite() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: format!("without {effect}, the residual on the fitting runs is not finite"),
        });
    }
    let k = model.fit.free.len() - without.fit.free.len();
    let (bic_with, bic_without) = (bic(ms_with, n_eff, k), bic(ms_without, n_eff, 0));
    let support_pct = if error_without > 0.0 {
        100.0 * (error_without - error_with) / error_without
    } else {
        0.0
    };
    let mut warnings = r.warnings;
    warnings.extend(common);
    let q = Questioned {
        effect,
        subsystem: sub.name(),
        error_with,
        error_without,
        support_pct,
        bic_with,
        bic_without,
        supported: support_pct >= 100.0 * opts.min_reduction && bic_with < bic_without,
        removal_counts: false,
        judged: false,
        warnings,
        model: Some(Box::new(without)),
    };
    let removal_counts =
        q.removal_cut_pct() >= 100.0 * opts.min_reduction && bic_without < bic_with;
    Ok(Questioned {
        removal_counts,
        judged: removal_counts || error_with <= opts.max_adequate_error,
        ..q
    })
}

/// `orifice_nonlinearity is not supported by the data (held-out valve error
/// 0.0123 with it, 0.0119 without)` for each effect the data judge and do
/// not support, joined.
pub fn unsupported_note(questioned: &[Questioned]) -> Option<String> {
    let v: Vec<String> = questioned
        .iter()
        .filter(|q| q.judged && !q.supported)
        .map(|q| {
            format!(
                "{} is not supported by the data (held-out {} error {:.4} with it, {:.4} without)",
                q.effect, q.subsystem, q.error_with, q.error_without
            )
        })
        .collect();
    (!v.is_empty()).then(|| v.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn asked(effect: &'static str, error_with: f64, supported: bool, judged: bool) -> Questioned {
        Questioned {
            effect,
            subsystem: "valve",
            error_with,
            error_without: error_with * 0.99,
            support_pct: -1.0,
            bic_with: 0.0,
            bic_without: -1.0,
            supported,
            removal_counts: false,
            judged,
            warnings: Vec::new(),
            model: None,
        }
    }

    /// The reason names an effect the data judge and do not support; one
    /// its failing subsystem cannot judge (the demo's orifice law beside a
    /// missing stiction, 0.92 with it and 0.91 without) and one the data
    /// support are not named.
    #[test]
    fn only_a_judged_unsupported_effect_is_named() {
        let note = unsupported_note(&[
            asked("orifice_nonlinearity", 0.9167, false, false),
            asked("internal_leakage", 0.01, false, true),
            asked("valve_null_bias", 0.01, true, true),
        ])
        .expect("one to name");
        assert_eq!(
            note,
            "internal_leakage is not supported by the data (held-out valve error 0.0100 with it, 0.0099 without)"
        );
        assert!(unsupported_note(&[asked("orifice_nonlinearity", 0.9167, false, false)]).is_none());
    }

    #[test]
    fn an_effect_is_removed_with_its_free_parameters_and_a_missing_one_refused() {
        let mut m = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        m = super::super::fit::add_effect_for_fit(&m, "valve_stiction").unwrap();
        assert!(
            m.fit
                .free
                .iter()
                .any(|f| f.path.starts_with("effects.valve_stiction."))
        );
        let w = remove_effect(&m, "valve_stiction").unwrap();
        assert!(w.effect("valve_stiction").is_none());
        assert!(w.effect("orifice_nonlinearity").is_some());
        assert!(
            !w.fit
                .free
                .iter()
                .any(|f| f.path.starts_with("effects.valve_stiction."))
        );
        let err = remove_effect(&w, "valve_stiction").unwrap_err().to_string();
        assert!(
            err.contains("`valve_stiction` is not in the model")
                && err.contains("orifice_nonlinearity"),
            "{err}"
        );
    }
}
