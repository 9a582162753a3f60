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
mod tests;
