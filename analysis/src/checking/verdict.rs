//! The verdict of a diagnosis, from the ranked candidates and every
//! subsystem's baseline on the held-out runs. `adequate` is a claim about
//! the whole axis: it needs all four subsystems (compensator, valve, load,
//! loop) scored on held-out runs, each within
//! [`DiagnoseOptions::max_adequate_error`] of its noise floor, and no
//! candidate that counts. A subsystem the held-out runs cannot score is
//! named in the verdict (`undecided`), never passed over.

use serde::Serialize;

use super::diagnose::{DiagnoseOptions, Ranked};
use super::fit::{SUBSYSTEMS, Subsystem};
use super::question::{Questioned, unsupported_note};
use super::score::DominantRun;
use super::validate::OTHER;

/// The verdict of a diagnosis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The first-ranked effect cuts the held-out error significantly, or a
    /// subsystem fails and no effect of the catalogue fixes it.
    MissingEffect,
    /// No candidate improves the held-out error meaningfully, and every
    /// subsystem is scored and within its bar.
    Adequate,
    /// The data cannot tell (too little of it, two candidates alike, or a
    /// subsystem the held-out runs cannot score).
    Undecided,
    /// An effect the model has is wrong for this table: without it,
    /// refitted, the held-out error falls as much as an added effect's
    /// must to count ([`super::question`]).
    UnsupportedEffect,
}

impl Verdict {
    /// The verdict as the JSON spells it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::MissingEffect => "missing_effect",
            Verdict::Adequate => "adequate",
            Verdict::Undecided => "undecided",
            Verdict::UnsupportedEffect => "unsupported_effect",
        }
    }
}

/// One subsystem of the baseline model on the held-out runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubsystemScore {
    pub subsystem: &'static str,
    /// Held-out error beyond the noise (the diagnosis module's measure);
    /// `None` when the held-out runs cannot score it (`unscored` says why).
    pub error: Option<f64>,
    /// Held-out RMS residual over the measurement noise's RMS, outputs
    /// pooled: 1 at the noise floor. The compensator's prediction takes the
    /// same noisy measurements as the logged controller, so its residual
    /// carries no sensor noise and this may be below 1.
    pub over_noise: Option<f64>,
    /// Whether `error` is at most [`DiagnoseOptions::max_adequate_error`].
    pub within: bool,
    /// Why the held-out runs cannot score it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unscored: Option<String>,
    /// The regime holding the most residual energy beyond its expected
    /// share (`other` when none does), and that excess (−1 … 1).
    pub regime: &'static str,
    pub regime_excess: f64,
    /// The fitting run that outweighs the others in this subsystem's
    /// baseline fit, if one does (valve and load).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dominant_run: Option<DominantRun>,
}

impl SubsystemScore {
    /// A subsystem the held-out runs cannot score, and why.
    pub fn unscored(sub: Subsystem, why: String) -> Self {
        SubsystemScore {
            subsystem: sub.name(),
            error: None,
            over_noise: None,
            within: false,
            unscored: Some(why),
            regime: OTHER,
            regime_excess: 0.0,
            dominant_run: None,
        }
    }
}

/// A subsystem whose held-out error stays far above its noise floor with
/// every candidate tried: the missing effect is not in the catalogue (or
/// two are missing at once).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unexplained {
    pub subsystem: &'static str,
    /// The baseline's held-out error beyond the noise.
    pub error: f64,
    /// The lowest error any candidate reached on this subsystem, on the
    /// baseline's runs: a candidate scored with the baseline on fewer runs
    /// (one of them could not be simulated on the others) counts by its cut
    /// there, applied to the baseline's error.
    pub best_candidate_error: f64,
    /// The regime holding the most residual energy beyond its expected
    /// share (its time in each run; `other` when none does).
    pub regime: &'static str,
    /// That regime's energy share minus its expected share (−1 … 1).
    pub regime_excess: f64,
    /// The fitting run that outweighs all the others together in the
    /// baseline's fit of this subsystem, if one does: the run to look at
    /// first, since the fitted parameters bent to it.
    pub dominant_run: Option<DominantRun>,
}

/// The subsystems whose baseline fails ([`DiagnoseOptions::max_adequate_error`])
/// and that no candidate brings below the bar: for the valve and the load
/// their own candidates, for the compensator and the loop any candidate's
/// error there ([`super::diagnose::Evidence::per_subsystem`]).
pub(crate) fn unexplained(
    subsystems: &[SubsystemScore],
    ranking: &[Ranked],
    opts: &DiagnoseOptions,
) -> Vec<Unexplained> {
    let mut out = Vec::new();
    for s in subsystems {
        let Some(error) = s.error else { continue };
        if error <= opts.max_adequate_error {
            continue;
        }
        let best = ranking
            .iter()
            .filter_map(|r| {
                let e = r
                    .evidence
                    .per_subsystem
                    .iter()
                    .find(|e| e.subsystem == s.subsystem)?;
                Some(on_the_baselines_runs(e.error_before, e.error_after, error))
            })
            .fold(error, f64::min);
        if best <= opts.max_adequate_error {
            continue;
        }
        out.push(Unexplained {
            subsystem: s.subsystem,
            error,
            best_candidate_error: best,
            regime: s.regime,
            regime_excess: s.regime_excess,
            dominant_run: s.dominant_run.clone(),
        });
    }
    out
}

/// A candidate's held-out error after, on the runs the baseline's
/// `baseline_error` was scored on: `after` when the candidate was scored
/// against that very score (`before` is it), else its relative cut applied
/// to it. A baseline without error on the common runs failed only on a run
/// left out there: the candidate's cut says nothing of it, and the
/// baseline's error stands.
pub(crate) fn on_the_baselines_runs(before: f64, after: f64, baseline_error: f64) -> f64 {
    if before == baseline_error {
        after
    } else if before <= 0.0 {
        baseline_error
    } else {
        after * baseline_error / before
    }
}

/// The verdict and its reason: a wrong effect first (its removal cuts as
/// much as the best counting addition, or more: a wrong law makes other
/// effects look missing), then [`added_verdict`]; the effects the data do
/// not support are named after either.
pub(crate) fn verdict(
    ranking: &[Ranked],
    questioned: &[Questioned],
    unexplained: &[Unexplained],
    subsystems: &[SubsystemScore],
    opts: &DiagnoseOptions,
) -> (Verdict, String) {
    let best_addition = ranking
        .iter()
        .filter(|r| r.significant)
        .map(|r| r.reduction_pct)
        .fold(f64::NEG_INFINITY, f64::max);
    let (verdict, reason) = match wrong_effect(questioned) {
        Some(q) if q.removal_cut_pct() >= best_addition => (
            Verdict::UnsupportedEffect,
            format!(
                "the data do not support {}: without it, the {} subsystem refitted, its held-out error falls from {:.4} to {:.4} ({:.1} %); BIC {:.0} -> {:.0}; remove it and diagnose again",
                q.effect,
                q.subsystem,
                q.error_with,
                q.error_without,
                q.removal_cut_pct(),
                q.bic_with,
                q.bic_without
            ),
        ),
        _ => added_verdict(ranking, unexplained, subsystems, opts),
    };
    let named = match verdict {
        Verdict::UnsupportedEffect => wrong_effect(questioned).map(|q| q.effect),
        _ => None,
    };
    let others: Vec<Questioned> = questioned
        .iter()
        .filter(|q| Some(q.effect) != named)
        .cloned()
        .collect();
    match unsupported_note(&others) {
        Some(note) => (verdict, format!("{reason}; {note}")),
        None => (verdict, reason),
    }
}

/// The effect whose removal counts with the largest cut, if one does.
pub(crate) fn wrong_effect(questioned: &[Questioned]) -> Option<&Questioned> {
    questioned
        .iter()
        .filter(|q| q.removal_counts)
        .max_by(|a, b| a.removal_cut_pct().total_cmp(&b.removal_cut_pct()))
}

/// The verdict from the candidates added, and its reason.
fn added_verdict(
    ranking: &[Ranked],
    unexplained: &[Unexplained],
    subsystems: &[SubsystemScore],
    opts: &DiagnoseOptions,
) -> (Verdict, String) {
    let counting: Vec<&Ranked> = ranking.iter().filter(|r| r.significant).collect();
    // Only candidates of the same subsystem compete for the same residual:
    // two counting ones in different subsystems are two missing effects
    // (the next is found by `diagnose_iterate`), not a doubt.
    let rival = counting
        .first()
        .and_then(|b| counting.iter().skip(1).find(|r| r.subsystem == b.subsystem));
    match (counting.first(), rival) {
        (None, _) if !unexplained.is_empty() => (
            Verdict::MissingEffect,
            unexplained
                .iter()
                .map(|u| not_in_the_catalogue(u, opts))
                .collect::<Vec<_>>()
                .join("; "),
        ),
        (None, _) => match ranking.first() {
            None => (
                Verdict::Undecided,
                "no candidate could be scored (see skipped)".into(),
            ),
            Some(best) => {
                let none = format!(
                    "no effect cuts the held-out error by {:.0} % or more with a lower BIC (best: {} on the {} subsystem, {:.1} %)",
                    100.0 * opts.min_reduction,
                    best.effect,
                    best.subsystem,
                    best.reduction_pct
                );
                let unscored = unscored(subsystems);
                if unscored.is_empty() {
                    (
                        Verdict::Adequate,
                        format!(
                            "{none}; every subsystem within its bar: {}",
                            errors(subsystems)
                        ),
                    )
                } else {
                    (
                        Verdict::Undecided,
                        format!(
                            "{none}, but `adequate` needs every subsystem scored on the held-out runs: {}; add held-out runs that drive them",
                            unscored.join("; ")
                        ),
                    )
                }
            }
        },
        (Some(best), Some(second))
            if best.reduction_pct - second.reduction_pct < opts.min_margin_pct =>
        {
            (
                Verdict::Undecided,
                format!(
                    "{} and {} cut the held-out error alike ({:.1} % and {:.1} %, less than {} %-points apart): these runs cannot tell them apart; add runs that excite them differently",
                    best.effect,
                    second.effect,
                    best.reduction_pct,
                    second.reduction_pct,
                    opts.min_margin_pct
                ),
            )
        }
        (Some(best), _) => (
            Verdict::MissingEffect,
            format!(
                "adding {} cuts the held-out {} error from {:.4} to {:.4} ({:.1} %), mostly at {} ({:.0} % of its residual removed); BIC {:.0} -> {:.0}",
                best.effect,
                best.subsystem,
                best.error_before,
                best.error_after,
                best.reduction_pct,
                best.evidence.regime,
                best.evidence.regime_removed_pct,
                best.evidence.bic_before,
                best.evidence.bic_after
            ),
        ),
    }
}

/// The subsystems that could not be scored, with why, in the fit's order;
/// a subsystem missing from `subsystems` counts as unscored.
fn unscored(subsystems: &[SubsystemScore]) -> Vec<String> {
    SUBSYSTEMS
        .iter()
        .filter_map(
            |sub| match subsystems.iter().find(|s| s.subsystem == sub.name()) {
                Some(SubsystemScore { error: Some(_), .. }) => None,
                Some(SubsystemScore {
                    unscored: Some(why),
                    ..
                }) => Some(format!(
                    "the {} subsystem is not scored ({why})",
                    sub.name()
                )),
                _ => Some(format!("the {} subsystem is not scored", sub.name())),
            },
        )
        .collect()
}

/// `compensator 0.0010, valve 0.0123, ...`
fn errors(subsystems: &[SubsystemScore]) -> String {
    subsystems
        .iter()
        .filter_map(|s| Some(format!("{} {:.4}", s.subsystem, s.error?)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn not_in_the_catalogue(u: &Unexplained, opts: &DiagnoseOptions) -> String {
    format!(
        "the {} subsystem fails (held-out error beyond noise {:.4} > {}) and no effect of the catalogue fixes it (best {:.4}): its missing effect is not in the catalogue; its residual sits most at {}{}{}",
        u.subsystem,
        u.error,
        opts.max_adequate_error,
        u.best_candidate_error,
        u.regime,
        if u.regime == OTHER {
            " (no labelled regime holds more than its time explains)".to_string()
        } else {
            format!(
                " ({:+.1} %-points of the residual energy beyond what its time explains)",
                100.0 * u.regime_excess
            )
        },
        u.dominant_run.as_ref().map_or(String::new(), |d| format!(
            "; the baseline's fit bent to fitting run {d}: look at that run first"
        ))
    )
}
