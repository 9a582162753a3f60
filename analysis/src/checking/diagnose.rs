//! Which physical effect is the model missing? For every effect of the
//! catalogue that the model lacks: switch it on ([`add_effect_for_fit`]),
//! refit its parameters together with the subsystem's own free parameters
//! (those it couples to) on the fitting runs, score the subsystem on
//! held-out runs, and rank the candidates by the held-out error reduction.
//! A candidate only counts when it also passes a parsimony test (BIC on the
//! fitting runs, with the residual's autocorrelation taken into account).
//!
//! Error of a subsystem: its RMS error on the held-out runs beyond the
//! measurement noise over the outputs' spread, energies pooled over runs,
//! the noise variance estimated from each measurement itself; a model right
//! but for the noise scores 0.
//!
//! WARNING: each candidate is tried alone on the baseline model. Two
//! missing effects show as the larger one first; add it and diagnose again.

use rayon::prelude::*;
use serde::Serialize;

use fmscope_plant::{EFFECT_NAMES, Model};

use crate::checking::added::{fit_added_effect_in, subsystem_at_prior_start};
use crate::checking::fit::{
    EffectForm, FitOptions, ParamEstimate, RunData, SUBSYSTEMS, Subsystem, add_effect_for_fit,
    effect_already_present, effect_forms, fit_subsystem, unknown_effect,
};
use crate::error::{AnalysisError, Result};

use super::candidates::{Candidates, question_all, try_one};
use super::question::Questioned;
pub use super::score::{DominantRun, held_out_error, noise_variance};
use super::score::{
    MeasuredStats, Score, correlation_length, dominant_run, duration_s, mean_sq, measured_stats,
    residuals, score,
};
pub use super::verdict::{SubsystemScore, Unexplained, Verdict};
use super::verdict::{unexplained, verdict};

/// The subsystem whose physics an effect of the catalogue belongs to (where
/// a diagnosis fits and scores it).
pub fn effect_subsystem(effect: &str) -> Result<Subsystem> {
    // The subsystem that owns the effect's parameters (`Subsystem::owns`).
    let path = format!("effects.{effect}.");
    [Subsystem::Valve, Subsystem::Load]
        .into_iter()
        .find(|s| EFFECT_NAMES.contains(&effect) && s.owns(&path))
        .ok_or_else(|| unknown_effect(effect))
}

/// Error of one subsystem before and after a candidate, on the held-out runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubsystemError {
    pub subsystem: &'static str,
    /// Held-out error beyond the noise of the baseline model (see the module doc).
    pub error_before: f64,
    /// The same with the candidate added and refitted.
    pub error_after: f64,
}

/// Why a candidate is believed: where its improvement sits and whether it
/// pays for its parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evidence {
    /// The labelled regime of the subsystem's held-out residual where the
    /// candidate's improvement concentrates most (`near_zero_velocity`,
    /// `velocity_reversal`, `pressure_near_supply`, `drive_saturation`,
    /// `step_transient`): the largest share of the energy it removes over
    /// the regime's expected share (its share of each run's time, weighted
    /// by the baseline's residual energy in each run), when above 1; else
    /// `other` (the improvement is spread over the run).
    pub regime: &'static str,
    /// Share of that regime's residual energy the candidate removes [%].
    pub regime_removed_pct: f64,
    /// Share of the baseline's held-out residual energy that sat in that
    /// regime beyond its expected share (`excess_share`, −1 … 1).
    pub regime_excess_before: f64,
    /// Share of the removed energy that was in that regime over the
    /// regime's expected share (about 1: spread evenly; 0 for `other` when
    /// nothing was removed). The expected share weights each run by the
    /// baseline's residual, not by the energy removed from it: an
    /// approximation when the candidate helps one run much more than the
    /// others.
    pub regime_concentration: f64,
    /// BIC on the fitting runs before and after (lower is better), with the
    /// effective sample count below.
    pub bic_before: f64,
    pub bic_after: f64,
    /// Effective number of independent residual samples on the fitting runs
    /// (samples / the baseline residual's correlation length).
    pub effective_samples: f64,
    /// Parameters the candidate adds.
    pub added_params: usize,
    /// Held-out error per subsystem (the effect's own first, then the
    /// whole loop where the runs allow it).
    pub per_subsystem: Vec<SubsystemError>,
    /// Fit warnings (bounds reached, parameters hard to tell apart).
    pub warnings: Vec<String>,
}

/// One candidate effect, scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ranked {
    /// A catalogue name.
    pub effect: &'static str,
    /// The subsystem it acts in, fitted and scored.
    pub subsystem: &'static str,
    /// Held-out error of that subsystem beyond the noise (module doc), before and after.
    pub error_before: f64,
    pub error_after: f64,
    /// `100·(before − after)/before`; negative when the candidate makes
    /// the held-out error worse.
    pub reduction_pct: f64,
    /// Whether it passed the significance and parsimony tests.
    pub significant: bool,
    pub evidence: Evidence,
    /// Fitted parameters with their (optimistic) 1σ errors: the effect's
    /// own and the subsystem's free parameters it was refitted with.
    pub params: Vec<ParamEstimate>,
    /// The form the effect was fitted in, for an effect with several
    /// (`valve_stiction`: `karnopp`, `two_parameter`, `kano` or
    /// `choudhury`; `internal_leakage`: `laminar` or `power_law`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub form: Option<&'static str>,
    /// The model with the effect added and refitted (not serialised).
    #[serde(skip)]
    pub model: Option<Box<Model>>,
}

/// The outcome of a diagnosis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    pub verdict: Verdict,
    /// Why, in words.
    pub reason: String,
    /// Every scored candidate, best first.
    pub ranking: Vec<Ranked>,
    /// Every effect the model has, tried removed ([`super::question`]).
    pub questioned: Vec<Questioned>,
    /// Candidates that could not be scored, with the reason.
    pub skipped: Vec<Skipped>,
    /// Subsystems that no candidate brings near their noise floor (see
    /// [`DiagnoseOptions::max_adequate_error`]); with no counting candidate
    /// the verdict is then `missing_effect` with `effect` none: not in the
    /// catalogue.
    pub unexplained: Vec<Unexplained>,
    /// Every subsystem of the baseline on the held-out runs, in the fit's
    /// order; `adequate` needs each scored and within its bar.
    pub subsystems: Vec<SubsystemScore>,
    /// Runs fitted on and runs scored on.
    pub fit_runs: Vec<String>,
    pub held_out_runs: Vec<String>,
    /// The fitting run this diagnosis left out, when it did (see
    /// [`DiagnoseOptions::leave_out_dominant`]); `fit_runs` are then the
    /// others and the baseline is refitted on them.
    pub left_out: Option<LeftOut>,
}

impl Diagnosis {
    /// The effect the verdict names: with `missing_effect`, the first
    /// counting candidate of the ranking (not always its first entry: a
    /// larger cut that fails the BIC ranks above it); `None` otherwise,
    /// and with `missing_effect` not in the catalogue.
    pub fn found(&self) -> Option<&Ranked> {
        if self.verdict != Verdict::MissingEffect {
            return None;
        }
        self.ranking.iter().find(|r| r.significant)
    }

    /// The effect the verdict finds wrong: with `unsupported_effect`, the
    /// model's effect whose removal cuts the held-out error most; `None`
    /// otherwise.
    pub fn unsupported(&self) -> Option<&Questioned> {
        match self.verdict {
            Verdict::UnsupportedEffect => super::verdict::wrong_effect(&self.questioned),
            _ => None,
        }
    }
}

/// A fitting run left out of a diagnosis: the run a failing subsystem's
/// baseline fit bent to ([`DominantRun`]), which no effect of the
/// catalogue explained with it in.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeftOut {
    pub subsystem: &'static str,
    pub run: DominantRun,
    /// Whether the subsystem's baseline was refitted from the values its
    /// parameters had before their first fit (`fit.started_from`), or,
    /// the model recording none, from its fitted values.
    pub refit_from_prior_start: bool,
    /// Warnings of that refit (bounds reached, no convergence, ...).
    pub refit_warnings: Vec<String>,
    /// The diagnosis with every fitting run, before the run was left out.
    pub with_it: Box<Diagnosis>,
    /// The refitted baseline the diagnosis was made from (not serialised).
    #[serde(skip)]
    pub baseline: Box<Model>,
}

/// A candidate that could not be scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skipped {
    pub effect: &'static str,
    pub reason: String,
}

/// Settings of a diagnosis. Every field's default is in its doc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnoseOptions {
    /// A candidate counts only when it cuts the held-out error of its
    /// subsystem by at least this share (default 0.2: a fifth; the
    /// hidden-effect suite's true effects cut it by half or more, and the
    /// best spurious candidate on clean data by under 5 %).
    pub min_reduction: f64,
    /// The first candidate must beat the second counting one by this many
    /// %-points of reduction, else the verdict is `undecided` (default 5).
    pub min_margin_pct: f64,
    /// Least held-out data [s] for a verdict (default 1 s).
    pub min_held_out_s: f64,
    /// Held-out error beyond the noise (module doc) above which a
    /// subsystem fails: with no candidate bringing it below, the verdict is
    /// never `adequate` (default 0.05: 5 % of the output's spread left
    /// unexplained beyond the noise, a fit of about 95 %; a right model
    /// scores 0.002–0.003 on the hidden-effect suite, the EMPS load with
    /// friction 0.008).
    pub max_adequate_error: f64,
    /// Threads the diagnosis runs on: candidates, their forms and each
    /// cost's runs side by side (default: the machine's cores, at most 8;
    /// the outcome is the same on any number).
    pub threads: usize,
    /// Settings of each candidate's refit (default 30 iterations, as a fit).
    pub fit: FitOptions,
    /// When a subsystem fails, no candidate counts and one fitting run
    /// outweighs all the others in its baseline fit ([`DominantRun`]):
    /// leave that run out, refit the subsystem's baseline on the others
    /// (from the values it started from before its first fit, when the
    /// model records them) and diagnose again; the second diagnosis is the
    /// verdict only when an effect of that subsystem counts in it, and then
    /// it says which run it left out (default on).
    pub leave_out_dominant: bool,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        Self {
            min_reduction: 0.2,
            min_margin_pct: 5.0,
            min_held_out_s: 1.0,
            max_adequate_error: 0.05,
            threads: std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(8),
            fit: FitOptions {
                max_iterations: 30,
                ..FitOptions::default()
            },
            leave_out_dominant: true,
        }
    }
}

/// Add `effect` to `model` and refit it with its subsystem's free
/// parameters on `runs` ([`fit_added_effect`](crate::checking::added::fit_added_effect)): the model with the effect,
/// and the fit. Refuses an effect that is
/// not in the catalogue or already on, listing the valid names.
pub fn add_and_fit(
    model: &Model,
    effect: &str,
    runs: &[RunData],
    opts: &FitOptions,
) -> Result<(Model, crate::checking::fit::FitResult)> {
    add_and_fit_in_form(model, effect, None, runs, opts)
}

/// [`add_and_fit`] in the form named `form` only ([`Ranked::form`]: the
/// one a diagnosis scored); `None`, or a name no form has: every form.
pub fn add_and_fit_in_form(
    model: &Model,
    effect: &str,
    form: Option<&str>,
    runs: &[RunData],
    opts: &FitOptions,
) -> Result<(Model, crate::checking::fit::FitResult)> {
    let sub = effect_subsystem(effect)?;
    let with = add_effect_for_fit(model, effect)?;
    let all = effect_forms(effect);
    let named: Vec<EffectForm> = all
        .iter()
        .copied()
        .filter(|f| form.is_some() && f.name == form)
        .collect();
    let forms = if named.is_empty() { all } else { &named[..] };
    fit_added_effect_in(&with, effect, forms, sub, runs, opts, &mut |_| {})
}

/// A subsystem's baseline: its held-out score, the mean squared normalised
/// residual on the fitting runs and their effective sample count.
pub(crate) type Baseline = (Score, f64, f64, Option<DominantRun>);

/// Diagnose `model` (already fitted) on `fit_runs`, scoring every
/// candidate on `held_runs`: the effects of the catalogue it lacks, or only
/// those named in `only` (an unknown name, or one already in the model, is
/// refused with the valid names). `progress` hears each effect's name as
/// its candidate finishes.
pub fn diagnose(
    model: &Model,
    fit_runs: &[RunData],
    held_runs: &[RunData],
    only: &[&str],
    opts: &DiagnoseOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Diagnosis> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .thread_name(|i| format!("fmscope-diagnose-{i}"))
        .build()
        .map_err(|e| {
            AnalysisError::Degenerate(format!(
                "the diagnosis cannot start its {} threads: {e}",
                opts.threads
            ))
        })?;
    pool.install(|| {
        diagnose_on_pool(&Request {
            model,
            fit_runs,
            held_runs,
            only,
            opts,
            progress,
        })
    })
}

/// What one diagnosis is asked: [`diagnose`]'s arguments, passed on as one.
#[derive(Clone, Copy)]
struct Request<'a> {
    model: &'a Model,
    fit_runs: &'a [RunData],
    held_runs: &'a [RunData],
    only: &'a [&'a str],
    opts: &'a DiagnoseOptions,
    progress: &'a (dyn Fn(&str) + Sync),
}

/// Why the runs cannot give a verdict (none to fit on or to score on, or
/// too little held out), or `None`; an error for an invalid option.
fn too_little_data(
    fit_runs: &[RunData],
    held_runs: &[RunData],
    opts: &DiagnoseOptions,
) -> Result<Option<String>> {
    if !(opts.min_reduction > 0.0 && opts.min_reduction < 1.0) {
        return Err(AnalysisError::InvalidOption {
            name: "min_reduction",
            value: opts.min_reduction,
            expected: "a share in (0, 1)",
        });
    }
    if fit_runs.is_empty() || held_runs.is_empty() {
        return Ok(Some(format!(
            "a diagnosis needs runs to fit on and other runs to score on; got {} to fit on and {} held out",
            fit_runs.len(),
            held_runs.len()
        )));
    }
    let held_s = duration_s(held_runs);
    if held_s < opts.min_held_out_s {
        return Ok(Some(format!(
            "only {held_s:.2} s of held-out data; a verdict needs at least {} s",
            opts.min_held_out_s
        )));
    }
    Ok(None)
}

/// The effects a diagnosis tries: those of `only` (refusing a name not in
/// the catalogue or already on), or every effect the model lacks.
fn candidate_names(model: &Model, only: &[&str]) -> Result<Vec<&'static str>> {
    if only.is_empty() {
        return Ok(EFFECT_NAMES
            .iter()
            .copied()
            .filter(|e| model.effect(e).is_none())
            .collect());
    }
    let mut candidates = Vec::new();
    for c in only {
        let Some(name) = EFFECT_NAMES.iter().copied().find(|e| e == c) else {
            return Err(unknown_effect(c));
        };
        if model.effect(name).is_some() {
            return Err(effect_already_present(model, name));
        }
        if !candidates.contains(&name) {
            candidates.push(name);
        }
    }
    Ok(candidates)
}

/// [`diagnose`] on the current rayon pool.
fn diagnose_on_pool(req: &Request) -> Result<Diagnosis> {
    let Request {
        model,
        fit_runs,
        held_runs,
        only,
        opts,
        progress,
    } = *req;
    let names = |r: &[RunData]| r.iter().map(|r| r.name.clone()).collect::<Vec<_>>();
    let undecided = |reason: String| Diagnosis {
        verdict: Verdict::Undecided,
        reason,
        ranking: Vec::new(),
        questioned: Vec::new(),
        skipped: Vec::new(),
        unexplained: Vec::new(),
        subsystems: Vec::new(),
        fit_runs: names(fit_runs),
        held_out_runs: names(held_runs),
        left_out: None,
    };
    if let Some(why) = too_little_data(fit_runs, held_runs, opts)? {
        return Ok(undecided(why));
    }
    let candidates = candidate_names(model, only)?;
    if candidates.is_empty() {
        return Ok(undecided(
            "the model already has every effect of the catalogue: nothing to add".into(),
        ));
    }
    let stats = measured_stats(model, &SUBSYSTEMS, held_runs);
    let base = baselines(model, fit_runs, held_runs, &stats);
    let ctx = Candidates {
        model,
        fit_runs,
        held_runs,
        stats: &stats,
        opts,
        base: &base,
    };
    // Candidates are independent: fitted side by side on the pool, each a
    // task of its own (a stiction's fits take several times the others'),
    // beside the effects the model has, each tried removed.
    let (results, (questioned, mut skipped)) = rayon::join(
        || {
            candidates
                .par_iter()
                .with_max_len(1)
                .map(|&effect| {
                    let r = try_one(&ctx, effect);
                    progress(effect);
                    (effect, r)
                })
                .collect::<Vec<_>>()
        },
        || question_all(&ctx),
    );
    let mut ranking = Vec::new();
    for (effect, r) in results {
        match r {
            Ok(r) => ranking.push(r),
            Err(reason) => skipped.push(Skipped { effect, reason }),
        }
    }
    ranking.sort_by(|a, b| b.reduction_pct.total_cmp(&a.reduction_pct));
    let subsystems: Vec<SubsystemScore> = base
        .iter()
        .map(|(sub, b)| subsystem_score(*sub, b, opts))
        .collect();
    let unexplained = unexplained(&subsystems, &ranking, opts);
    let (verdict, reason) = verdict(&ranking, &questioned, &unexplained, &subsystems, opts);
    let first = Diagnosis {
        verdict,
        reason,
        ranking,
        questioned,
        skipped,
        unexplained,
        subsystems,
        fit_runs: names(fit_runs),
        held_out_runs: names(held_runs),
        left_out: None,
    };
    if opts.leave_out_dominant {
        without_dominant_run(first, req)
    } else {
        Ok(first)
    }
}

/// Every subsystem's baseline, in the fit's order: its held-out score and,
/// for the valve and the load (where candidates are fitted), the BIC terms
/// on the fitting runs and the run its fit bent to; or why it has none.
pub(crate) type Baselines = Vec<(Subsystem, std::result::Result<Baseline, String>)>;

fn baselines(
    model: &Model,
    fit_runs: &[RunData],
    held_runs: &[RunData],
    stats: &MeasuredStats,
) -> Baselines {
    let one = |sub: Subsystem| -> Result<Baseline> {
        let s = score(model, sub, held_runs, stats)?;
        if !matches!(sub, Subsystem::Valve | Subsystem::Load) {
            return Ok((s, f64::NAN, f64::NAN, None));
        }
        let r = residuals(model, sub, fit_runs);
        if r.is_empty() {
            return Err(AnalysisError::Fit {
                subsystem: sub.name(),
                reason: format!(
                    "no fitting run has the signals it needs ({})",
                    sub.required().join(", ")
                ),
            });
        }
        let n_eff: f64 = r
            .iter()
            .map(|(_, e)| e.len() as f64 / correlation_length(e))
            .sum();
        Ok((s, mean_sq(&r), n_eff, dominant_run(&r)))
    };
    SUBSYSTEMS
        .iter()
        .map(|&sub| (sub, one(sub).map_err(|e| e.to_string())))
        .collect()
}

/// A subsystem's [`SubsystemScore`] from its baseline.
fn subsystem_score(
    sub: Subsystem,
    b: &std::result::Result<Baseline, String>,
    opts: &DiagnoseOptions,
) -> SubsystemScore {
    let (score, _, _, dominant) = match b {
        Ok(b) => b,
        Err(why) => return SubsystemScore::unscored(sub, why.clone()),
    };
    let (regime, regime_excess) = score
        .regimes
        .iter()
        .filter(|r| r.0 != crate::checking::validate::OTHER && r.2 > 0.0)
        .max_by(|a, b| a.2.total_cmp(&b.2))
        .map_or((crate::checking::validate::OTHER, 0.0), |r| (r.0, r.2));
    SubsystemScore {
        subsystem: sub.name(),
        error: Some(score.error),
        over_noise: score.over_noise,
        within: score.error <= opts.max_adequate_error,
        unscored: None,
        regime,
        regime_excess,
        dominant_run: dominant.clone(),
    }
}

/// [`DiagnoseOptions::leave_out_dominant`]: `first` (the diagnosis with
/// every fitting run), or the diagnosis without the run a failing
/// subsystem's baseline fit bent to when a candidate counts there.
fn without_dominant_run(mut first: Diagnosis, req: &Request) -> Result<Diagnosis> {
    let Request {
        model,
        fit_runs,
        opts,
        ..
    } = *req;
    if first.verdict != Verdict::MissingEffect || first.ranking.iter().any(|r| r.significant) {
        return Ok(first);
    }
    let Some((sub, dominant)) = first.unexplained.iter().find_map(|u| {
        let sub = [Subsystem::Valve, Subsystem::Load]
            .into_iter()
            .find(|s| s.name() == u.subsystem)?;
        Some((sub, u.dominant_run.clone()?))
    }) else {
        return Ok(first);
    };
    let others: Vec<RunData> = fit_runs
        .iter()
        .filter(|r| r.name != dominant.run)
        .cloned()
        .collect();
    let run = dominant.run.clone();
    let refit = subsystem_at_prior_start(model, sub).and_then(|prior| {
        let from_prior = prior.is_some();
        let start = prior.unwrap_or_else(|| model.clone());
        let (mut m, r) = fit_subsystem(&start, sub, &others, &opts.fit, &mut |_| {})?;
        m.fit.fitted_on = others.iter().map(|r| r.name.clone()).collect();
        // Its warnings already say when it did not converge.
        Ok((m, from_prior, r.warnings))
    });
    let second = refit.and_then(|(m, from_prior, warnings)| {
        let once = DiagnoseOptions {
            leave_out_dominant: false,
            ..*opts
        };
        let d = diagnose_on_pool(&Request {
            model: &m,
            fit_runs: &others,
            opts: &once,
            ..*req
        })?;
        Ok((d, m, from_prior, warnings))
    });
    match second {
        // Only an effect of the failing subsystem that counts replaces the
        // first verdict (leaving the run out changes every subsystem's
        // refits, but the run was the failing subsystem's problem).
        Ok((mut d, m, from_prior, warnings))
            if d.ranking
                .iter()
                .any(|r| r.significant && r.subsystem == sub.name()) =>
        {
            d.reason = format!(
                "with fitting run `{run}` left out (the baseline's {sub} fit bent to it, {share:.0} % of its cost, and with it in no effect of the catalogue counts; the {sub} baseline refitted on the other runs from {start}): {}; `{run}` itself stays beyond the catalogue",
                d.reason,
                sub = sub.name(),
                share = 100.0 * dominant.share,
                start = if from_prior {
                    "the values it started from before its first fit"
                } else {
                    "its fitted values (the model records no earlier ones)"
                }
            );
            d.left_out = Some(LeftOut {
                subsystem: sub.name(),
                run: dominant,
                refit_from_prior_start: from_prior,
                refit_warnings: warnings,
                with_it: Box::new(first),
                baseline: Box::new(m),
            });
            Ok(d)
        }
        Ok((d, ..)) => {
            first.reason = format!(
                "{}; with `{run}` left out and the {} baseline refitted on the other runs, no effect of the {} subsystem counts either ({})",
                first.reason,
                sub.name(),
                sub.name(),
                d.reason
            );
            Ok(first)
        }
        Err(e) => {
            first.reason = format!(
                "{}; the diagnosis without `{run}` could not be made: {e}",
                first.reason
            );
            Ok(first)
        }
    }
}

/// The outcome of [`diagnose_iterate`]: effects added one after the other.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Iterated {
    /// The last diagnosis's verdict (`adequate` when every missing effect
    /// was found and added).
    pub verdict: Verdict,
    /// Why the iteration stopped, in words.
    pub reason: String,
    /// The effects added, in order.
    pub added: Vec<&'static str>,
    /// The effects removed, in order (a round whose verdict is
    /// `unsupported_effect` removes it and goes on).
    pub removed: Vec<&'static str>,
    /// One diagnosis per round, the first on the model as given.
    pub iterations: Vec<Diagnosis>,
    /// The model with every added effect, refitted (not serialised).
    #[serde(skip)]
    pub model: Model,
}

/// Diagnose, add the first-ranked counting effect with its refit, and
/// diagnose again, until no candidate counts (or `max_rounds` rounds, or
/// the catalogue is exhausted): for tables with more than one effect
/// missing, where a single diagnosis names only the largest. A run a
/// round left out ([`Diagnosis::left_out`]) stays out of the later rounds,
/// whose models were fitted without it, and they leave no other run out:
/// one run at most is set aside, however many rounds there are.
pub fn diagnose_iterate(
    model: &Model,
    fit_runs: &[RunData],
    held_runs: &[RunData],
    max_rounds: usize,
    opts: &DiagnoseOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<Iterated> {
    let mut m = model.clone();
    let (mut added, mut removed) = (Vec::new(), Vec::new());
    let mut iterations = Vec::new();
    let mut fit_now: Vec<RunData> = fit_runs.to_vec();
    let mut round_opts = *opts;
    let reason = loop {
        let d = diagnose(&m, &fit_now, held_runs, &[], &round_opts, progress)?;
        if d.left_out.is_some() {
            fit_now.retain(|r| d.fit_runs.contains(&r.name));
            round_opts.leave_out_dominant = false;
        }
        let next = match d.unsupported() {
            Some(q) => q.model.as_deref().cloned().map(|mm| (q.effect, mm, false)),
            None => d.found().and_then(|top| {
                top.model
                    .as_deref()
                    .cloned()
                    .map(|mm| (top.effect, mm, true))
            }),
        };
        let stop = match &next {
            None => Some(d.reason.clone()),
            Some((effect, ..)) if iterations.len() + 1 >= max_rounds => Some(format!(
                "stopped after {max_rounds} rounds with {effect} still counting"
            )),
            Some(_) => None,
        };
        iterations.push(d);
        if let Some((effect, mm, add)) = next {
            if add {
                added.push(effect);
            } else {
                removed.push(effect);
            }
            m = mm;
        }
        if let Some(why) = stop {
            break why;
        }
    };
    let verdict = iterations.last().map_or(Verdict::Undecided, |d| d.verdict);
    Ok(Iterated {
        verdict,
        reason,
        added,
        removed,
        iterations,
        model: m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checking::score::{on_common_runs, where_it_helps};

    #[test]
    fn correlation_length_of_white_noise_is_one_and_of_a_slow_ar1_is_long() {
        // A deterministic pseudo-random sequence (LCG) for white noise.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let white: Vec<f64> = (0..20000).map(|_| rnd()).collect();
        let tw = correlation_length(&white);
        assert!(tw < 1.2, "white: {tw}");
        // AR(1) with a = 0.9: τ = (1 + a)/(1 − a) = 19.
        let mut x = 0.0;
        let ar: Vec<f64> = (0..200000)
            .map(|_| {
                x = 0.9 * x + rnd();
                x
            })
            .collect();
        let ta = correlation_length(&ar);
        // Truncation at the first negative lag and sampling noise: ±15 %.
        assert!((ta - 19.0).abs() < 0.15 * 19.0, "AR(1): {ta}");
    }

    fn ranked(effect: &'static str, reduction_pct: f64, significant: bool) -> Ranked {
        Ranked {
            effect,
            subsystem: "valve",
            error_before: 1.0,
            error_after: 1.0 - reduction_pct / 100.0,
            reduction_pct,
            significant,
            evidence: Evidence {
                regime: "other",
                regime_removed_pct: 0.0,
                regime_excess_before: 0.0,
                regime_concentration: 0.0,
                bic_before: 0.0,
                bic_after: -1.0,
                effective_samples: 100.0,
                added_params: 1,
                per_subsystem: Vec::new(),
                warnings: Vec::new(),
            },
            params: Vec::new(),
            form: None,
            model: None,
        }
    }

    /// Two counting candidates within the margin: `undecided`, naming both;
    /// apart by more: the first is the missing effect; none counting:
    /// `adequate`, even when a candidate beneath the bar leads.
    #[test]
    fn verdict_follows_the_margin_and_the_threshold() {
        let o = DiagnoseOptions::default();
        let (v, why) = verdict(
            &[
                ranked("transport_delay", 62.0, true),
                ranked("pressure_sensor_lag", 58.5, true),
            ],
            &[],
            &[],
            &scored(),
            &o,
        );
        assert_eq!(v, Verdict::Undecided);
        assert!(
            why.contains("transport_delay and pressure_sensor_lag"),
            "{why}"
        );
        let (v, _) = verdict(
            &[
                ranked("transport_delay", 62.0, true),
                ranked("pressure_sensor_lag", 56.0, true),
            ],
            &[],
            &[],
            &scored(),
            &o,
        );
        assert_eq!(v, Verdict::MissingEffect);
        // A second candidate that does not count leaves no doubt.
        let (v, _) = verdict(
            &[
                ranked("transport_delay", 62.0, true),
                ranked("pressure_sensor_lag", 61.0, false),
            ],
            &[],
            &[],
            &scored(),
            &o,
        );
        assert_eq!(v, Verdict::MissingEffect);
        let (v, why) = verdict(
            &[ranked("internal_leakage", 12.0, false)],
            &[],
            &[],
            &scored(),
            &o,
        );
        assert_eq!(v, Verdict::Adequate);
        assert!(why.contains("internal_leakage"), "{why}");
        assert_eq!(verdict(&[], &[], &[], &scored(), &o).0, Verdict::Undecided);
        // A failing subsystem that no candidate fixes is never `adequate`.
        let u = Unexplained {
            subsystem: "load",
            error: 0.3,
            best_candidate_error: 0.28,
            regime: "velocity_reversal",
            regime_excess: 0.2,
            dominant_run: None,
        };
        let (v, why) = verdict(
            &[ranked("load_friction", 7.0, false)],
            &[],
            std::slice::from_ref(&u),
            &scored(),
            &o,
        );
        assert_eq!(v, Verdict::MissingEffect);
        assert!(
            why.contains("load subsystem fails")
                && why.contains("not in the catalogue")
                && !why.contains("bent to"),
            "{why}"
        );
        // With a fitting run that outweighs the others, the reason names it.
        let u = Unexplained {
            dominant_run: Some(DominantRun {
                run: "step 10".into(),
                share: 0.97,
                nrmse: 17.0,
                others_max_nrmse: 0.5,
            }),
            ..u
        };
        let (_, why) = verdict(&[], &[], &[u], &scored(), &o);
        assert!(
            why.contains(
                "bent to fitting run `step 10` (97 % of the fit's cost, NRMSE 17.000; the other runs at most 0.500)"
            ),
            "{why}"
        );
    }

    /// A candidate scored on the common runs only (the baseline on all of
    /// them at 0.30, both on the common ones at 0.10 → 0.04: a 60 % cut)
    /// does not fix the subsystem by its 0.04 on fewer runs: read on the
    /// baseline's runs it reaches 0.12, above the 0.05 bar. The same
    /// candidate scored on the baseline's own runs reaches its own 0.04.
    #[test]
    fn a_candidate_on_fewer_runs_is_read_on_the_baselines_runs() {
        let o = DiagnoseOptions::default();
        let mut subsystems = scored();
        subsystems[1].error = Some(0.3);
        subsystems[1].regime = "null_region";
        let mut r = ranked("valve_stiction", 60.0, false);
        r.error_before = 0.10;
        r.error_after = 0.04;
        r.evidence.per_subsystem = vec![SubsystemError {
            subsystem: "valve",
            error_before: 0.10,
            error_after: 0.04,
        }];
        let u = unexplained(&subsystems, std::slice::from_ref(&r), &o);
        assert_eq!(u.len(), 1, "{u:?}");
        assert!((u[0].best_candidate_error - 0.12).abs() < 1e-12, "{u:?}");
        assert_eq!(u[0].regime, "null_region");
        r.evidence.per_subsystem[0].error_before = 0.3;
        assert!(unexplained(&subsystems, &[r], &o).is_empty());
    }

    /// `adequate` is a claim about all four subsystems: with one of them
    /// unscored the verdict is `undecided` and names it with its reason;
    /// with the loop failing and no candidate bringing it under the bar, it
    /// is a missing effect beyond the catalogue, named in the loop; a
    /// candidate whose own loop error is under the bar clears it.
    #[test]
    fn adequate_needs_every_subsystem_scored_and_within_its_bar() {
        let o = DiagnoseOptions::default();
        let weak = [ranked("internal_leakage", 3.0, false)];
        let (v, why) = verdict(&weak, &[], &[], &scored(), &o);
        assert_eq!(v, Verdict::Adequate, "{why}");
        assert!(
            why.contains("compensator 0.0100") && why.contains("loop 0.0100"),
            "{why}"
        );
        let mut some = scored();
        some[3] = SubsystemScore::unscored(Subsystem::Loop, "no held-out run is replayable".into());
        let (v, why) = verdict(&weak, &[], &[], &some, &o);
        assert_eq!(v, Verdict::Undecided, "{why}");
        assert!(
            why.contains("the loop subsystem is not scored (no held-out run is replayable)"),
            "{why}"
        );
        // A list without the compensator at all: unscored too.
        let (v, why) = verdict(&weak, &[], &[], &scored()[1..], &o);
        assert_eq!(v, Verdict::Undecided, "{why}");
        assert!(
            why.contains("the compensator subsystem is not scored"),
            "{why}"
        );

        let mut failing = scored();
        failing[3].error = Some(0.2);
        failing[3].within = false;
        let mut r = ranked("internal_leakage", 3.0, false);
        r.evidence.per_subsystem = vec![SubsystemError {
            subsystem: "loop",
            error_before: 0.2,
            error_after: 0.15,
        }];
        let u = unexplained(&failing, std::slice::from_ref(&r), &o);
        assert_eq!(u.len(), 1, "{u:?}");
        assert_eq!((u[0].subsystem, u[0].best_candidate_error), ("loop", 0.15));
        let (v, why) = verdict(std::slice::from_ref(&r), &[], &u, &failing, &o);
        assert_eq!(v, Verdict::MissingEffect, "{why}");
        assert!(why.contains("the loop subsystem fails"), "{why}");
        r.evidence.per_subsystem[0].error_after = 0.04;
        assert!(unexplained(&failing, &[r], &o).is_empty());
    }

    /// Every subsystem scored and within the bar (the verdict's own
    /// tests are in `verdict`).
    fn scored() -> Vec<SubsystemScore> {
        SUBSYSTEMS
            .iter()
            .map(|s| SubsystemScore {
                error: Some(0.01),
                over_noise: Some(1.1),
                within: true,
                unscored: None,
                ..SubsystemScore::unscored(*s, String::new())
            })
            .collect()
    }

    /// The improvement sits where it removes more energy than the regime's
    /// expected share explains; spread evenly, it is `other`.
    #[test]
    fn evidence_names_the_regime_the_improvement_concentrates_in() {
        let score = |rev: f64, other: f64| Score {
            over_noise: None,
            error: (rev + other).sqrt(),
            regimes: vec![
                ("velocity_reversal", rev, 0.0, 0.1),
                ("other", other, 0.0, 0.9),
            ],
            total_energy: rev + other,
            skipped: Vec::new(),
        };
        // 0.45 of the 0.5 removed (90 %) in 10 % of the time.
        let (r, pct, _, c) = where_it_helps(&score(0.5, 0.5), &score(0.05, 0.45));
        assert_eq!(r, "velocity_reversal");
        assert!(
            (pct - 90.0).abs() < 1e-9 && (c - 9.0).abs() < 1e-9,
            "{pct} {c}"
        );
        // Removed in proportion to time: 10 % of it at the reversals.
        let (r, _, _, c) = where_it_helps(&score(0.1, 0.9), &score(0.05, 0.45));
        assert_eq!(r, "other");
        assert!((c - 1.0).abs() < 1e-9, "{c}");
        // Nothing removed.
        assert_eq!(
            where_it_helps(&score(0.1, 0.9), &score(0.2, 0.9)).0,
            "other"
        );
    }

    /// A simulated 1 s sine of the default axis as a log.
    fn sine_run(model: &Model, name: &str) -> RunData {
        let p = fmscope_plant::Procedure::parse("sine 1 3").unwrap();
        let run = fmscope_plant::RunOptions {
            duration_s: Some(1.0),
            ..Default::default()
        };
        let tr = fmscope_plant::Simulation::new(model, &p, run)
            .unwrap()
            .run()
            .unwrap();
        let mut signals = std::collections::BTreeMap::new();
        let mut t = Vec::new();
        for (s, c) in tr.signals().iter().zip(tr.columns()) {
            if s.name == "t" {
                t = c.clone();
            } else {
                signals.insert(s.name.to_string(), c.clone());
            }
        }
        RunData {
            name: name.into(),
            test: "sine 1 3".into(),
            t,
            signals,
        }
    }

    /// Held out: a sine both models can simulate, and a run that only the
    /// leaky candidate can: the table driven at 900 °/s with the valve at
    /// null (and a measured Δp of ±20 bar at 3 Hz), which a leak-free
    /// valve subsystem can only answer by compressing the oil past 4×
    /// supply within one 50 ms restart (4β/Vt·Dm·ω·50 ms is 5.4× supply at
    /// this axis's defaults), while a leak of 1e-10 m³/(s·Pa) settles near
    /// Dm·ω/Ctp. The candidate would be charged for the run the baseline
    /// drops (its residual energy; the error counts only runs the baseline
    /// predicts); both are scored on the sine alone, with a warning naming
    /// the run left out.
    #[test]
    fn baseline_and_candidate_are_scored_on_the_same_held_out_runs() {
        let model = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let leaky = add_effect_for_fit(&model, "internal_leakage")
            .unwrap()
            .with_params(&[("effects.internal_leakage.ctp_m3_per_s_pa", 1e-10)])
            .unwrap();
        let sine = sine_run(&model, "sine");
        let mut slew = sine.clone();
        slew.name = "slew".into();
        let n = slew.t.len();
        let t = slew.t.clone();
        slew.signals.insert("drive".into(), vec![0.0; n]);
        slew.signals.insert(
            "dp".into(),
            t.iter()
                .map(|t| 20.0 * (std::f64::consts::TAU * 3.0 * t).sin())
                .collect(),
        );
        slew.signals
            .insert("pos".into(), t.iter().map(|t| 900.0 * t).collect());
        let held = vec![sine.clone(), slew];
        let subs = [Subsystem::Valve];
        let stats = measured_stats(&model, &subs, &held);
        let before = score(&model, Subsystem::Valve, &held, &stats).unwrap();
        let alone = score(&leaky, Subsystem::Valve, &held, &stats).unwrap();
        // The case is what it says: only the baseline drops the slew.
        let dropped = |s: &Score| s.skipped.iter().map(|r| r.0.clone()).collect::<Vec<_>>();
        assert_eq!(dropped(&before), ["slew"], "{:?}", before.skipped);
        assert!(alone.skipped.is_empty(), "{:?}", alone.skipped);
        let (b, a, w) =
            on_common_runs(&model, &leaky, Subsystem::Valve, &held, &stats, &before).unwrap();
        let sine_only = [sine];
        let want_after = score(&leaky, Subsystem::Valve, &sine_only, &stats).unwrap();
        assert_eq!(a.error, want_after.error);
        assert_eq!(a.total_energy, want_after.total_energy);
        assert_eq!(a.regimes, want_after.regimes);
        assert_eq!(
            b.error, before.error,
            "the baseline was on the sine alone already"
        );
        assert!(
            a.total_energy < alone.total_energy,
            "the slew's energy is left out: {} {}",
            a.total_energy,
            alone.total_energy
        );
        let w = w.expect("a warning");
        assert!(
            w.contains("`slew`")
                && w.contains("the baseline cannot")
                && w.contains("1 of the 2 held-out runs"),
            "{w}"
        );
        // The same runs: no rescoring, no warning.
        let (_, a2, w2) =
            on_common_runs(&model, &model, Subsystem::Valve, &held, &stats, &before).unwrap();
        assert!(w2.is_none() && a2.error == before.error);
    }

    /// Three runs of the model itself fit it to the noise, and none
    /// dominates (each holds a third); one whose measured Δp is off by a 50 bar sine (a run the
    /// model cannot follow) holds nearly all the cost and is named, with
    /// its NRMSE and the others' largest.
    #[test]
    fn a_fitting_run_that_outweighs_the_others_is_named() {
        let model = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let runs: Vec<RunData> = ["a", "b", "c"]
            .iter()
            .map(|n| sine_run(&model, n))
            .collect();
        let d = dominant_run(&residuals(&model, Subsystem::Valve, &runs));
        assert!(d.is_none(), "{d:?}");
        let mut bad = runs.clone();
        let t = bad[1].t.clone();
        for (dp, t) in bad[1].signals.get_mut("dp").unwrap().iter_mut().zip(&t) {
            *dp += 50.0 * (std::f64::consts::TAU * 7.0 * t).sin();
        }
        let d = dominant_run(&residuals(&model, Subsystem::Valve, &bad)).expect("run b dominates");
        assert_eq!(d.run, "b");
        // b's residual is the 50 bar sine, which also makes most of its
        // spread (NRMSE measured 0.85, share 0.86); the others' 0.25 is
        // the Δp noise over the 1 s sine's small spread.
        assert!(
            d.share > 0.75 && d.nrmse > 3.0 * d.others_max_nrmse,
            "{d:?}"
        );
        // Two runs are too few to say (one always holds at least half).
        assert!(dominant_run(&residuals(&model, Subsystem::Valve, &bad[..2])).is_none());
    }

    /// The effect a diagnosis names is its first counting candidate, as
    /// the verdict's reason says, even when a larger cut that fails the
    /// BIC ranks above it; none when nothing counts or the verdict is not
    /// `missing_effect`.
    #[test]
    fn the_found_effect_is_the_first_counting_one_the_verdict_names() {
        let o = DiagnoseOptions::default();
        let ranking = vec![
            ranked("valve_stiction", 60.0, false),
            ranked("internal_leakage", 40.0, true),
        ];
        let (verdict, reason) = verdict(&ranking, &[], &[], &scored(), &o);
        let d = Diagnosis {
            verdict,
            reason,
            ranking,
            questioned: Vec::new(),
            skipped: Vec::new(),
            unexplained: Vec::new(),
            subsystems: scored(),
            fit_runs: Vec::new(),
            held_out_runs: Vec::new(),
            left_out: None,
        };
        assert_eq!(d.verdict, Verdict::MissingEffect);
        assert_eq!(d.found().map(|r| r.effect), Some("internal_leakage"));
        assert!(d.reason.contains("internal_leakage"), "{}", d.reason);
        let none_counts = Diagnosis {
            ranking: vec![ranked("valve_stiction", 60.0, false)],
            ..d.clone()
        };
        assert!(none_counts.found().is_none());
        let adequate = Diagnosis {
            verdict: Verdict::Adequate,
            ..d
        };
        assert!(adequate.found().is_none());
    }

    #[test]
    fn every_catalogue_effect_has_a_subsystem_and_a_bad_name_lists_them() {
        for e in EFFECT_NAMES {
            let want = if matches!(
                e,
                "load_friction" | "structural_resonance" | "friction_asymmetry"
            ) {
                Subsystem::Load
            } else {
                Subsystem::Valve
            };
            assert_eq!(effect_subsystem(e).unwrap(), want, "{e}");
        }
        let err = effect_subsystem("backlash").unwrap_err().to_string();
        assert!(err.contains("backlash") && err.contains("valve_stiction, load_friction"));
    }
}
