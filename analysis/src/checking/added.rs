//! An effect of the catalogue added to a model and fitted: its starts
//! (the prior values, the faint values, the stiction searches), the fits
//! from each and the needle search.

use fmscope_plant::Model;

use super::catalogue::{EffectForm, effect_forms};
use super::data::{FitOptions, FitResult, Progress, RunData, Shooting, Subsystem, fit_shooting};
use super::fit::fit_subsystem;
use super::predict::subsystem_cost_restarted;
use super::search::{
    effect_starts, polish_stiction_levels, polish_stiction_levels_within, stick_slip_start,
};
use crate::error::{AnalysisError, Result};

/// [`fit_subsystem`] from the `max_fits` of `starts` (the same model at
/// different parameter values) whose cost is lowest before fitting; the fit
/// of lowest final cost, with a note of which start it came from when there
/// were several. The first error is returned if every start fails.
pub fn fit_subsystem_from(
    starts: &[Model],
    max_fits: usize,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    // Costed (one simulation each) only when some starts must be dropped.
    let mut order: Vec<(usize, f64)> = (0..starts.len()).map(|i| (i, 0.0)).collect();
    if starts.len() > max_fits.max(1) {
        for (i, c) in order.iter_mut() {
            let shooting = fit_shooting(&starts[*i], sub, opts);
            *c =
                subsystem_cost_restarted(&starts[*i], sub, runs, shooting).unwrap_or(f64::INFINITY);
        }
        order.sort_by(|a, b| a.1.total_cmp(&b.1));
        order.truncate(max_fits.max(1));
    }
    let mut best: Option<(Model, FitResult)> = None;
    let mut first_err = None;
    for &(i, _) in &order {
        match fit_subsystem(&starts[i], sub, runs, opts, progress) {
            Ok((m, mut r)) => {
                if starts.len() > 1 {
                    r.warnings.push(format!(
                        "fitted from {} of {} starts; this is start {} (cost {:.4e})",
                        order.len(),
                        starts.len(),
                        i + 1,
                        r.cost_end
                    ));
                }
                if best.as_ref().is_none_or(|(_, b)| r.cost_end < b.cost_end) {
                    best = Some((m, r));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match (best, first_err) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "no start to fit from".into(),
        }),
    }
}

/// `model` with the free parameters of `sub` (all but those of `effect`)
/// put back at the values they started from before their first fit
/// ([`fmscope_plant::model::FitSpec::started_from`]); `None` when nothing
/// would change.
pub fn at_prior_start(model: &Model, effect: &str, sub: Subsystem) -> Result<Option<Model>> {
    let own = format!("effects.{effect}.");
    prior_start_where(model, |path| sub.owns(path) && !path.starts_with(&own))
}

/// `model` with every free parameter of `sub` put back at the value it
/// started from before its first fit (as [`at_prior_start`]); `None` when
/// nothing would change.
pub fn subsystem_at_prior_start(model: &Model, sub: Subsystem) -> Result<Option<Model>> {
    prior_start_where(model, |path| sub.owns(path))
}

/// The free parameters whose path passes `keep` back at their prior start.
pub(crate) fn prior_start_where(
    model: &Model,
    keep: impl Fn(&str) -> bool,
) -> Result<Option<Model>> {
    let back: Vec<(&str, f64)> = model
        .fit
        .free
        .iter()
        .filter(|f| keep(&f.path))
        .filter_map(|f| {
            let v0 = *model.fit.started_from.get(&f.path)?;
            let v = model.param(&f.path).ok()?;
            (v0 != v && v0 >= f.min && v0 <= f.max).then_some((f.path.as_str(), v0))
        })
        .collect();
    if back.is_empty() {
        return Ok(None);
    }
    Ok(Some(model.with_params(&back)?))
}

/// Fit `effect`, just switched on in `with` by [`add_effect_for_fit`](super::catalogue::add_effect_for_fit), with
/// everything its subsystem `sub` has free. Starts, per form of the effect
/// ([`effect_forms`]): its catalogue and faint values ([`effect_starts`])
/// and, for the stick-slip frictions, a searched level
/// ([`stick_slip_start`]); each both from `with`'s fitted values and from
/// the values they had before their first fit ([`at_prior_start`]), since a
/// fit made without the effect has bent them to absorb it. The two starts
/// of lowest cost of each form are refined; the fit of lowest final cost
/// wins, its start and form noted in the warnings (a form with more free
/// parameters that contains another, as the leak's power law contains the
/// laminar leak at n = 1, therefore nearly always wins here; the diagnosis
/// scores each form apart and charges the extra parameter in its BIC). The
/// parameters' `start` is their value in `with` with the winning form's
/// overrides.
///
/// A valve stiction is fitted twice, on [`Shooting::STICK_SLIP`] restarts
/// and on the standard ones (Kano's and Choudhury's maps on the standard
/// ones only, [`EffectForm::stick_slip_restarts`]),
/// each from its own cheapest starts, and the fit
/// of lower standard cost wins (the measure the diagnosis scores);
/// the warnings say which. Before that comparison each stick-slip fit has
/// its two levels polished onto the standard measure's needle
/// ([`polish_stiction_levels`]; on the demo's sticky valve this takes the
/// held-out valve error from 0.109 to 0.036), unless it stands more than
/// 20× the standard cost of a fit already polished; a winning
/// standard-restart fit has its breakaway searched (±20 % for the forms
/// whose slips hang on the simulated spool, the polish's ±1.5 % for the
/// maps on the command) and the rest refitted (`needle_search`). Its
/// `cost_end` is on the measure it was fitted on.
pub fn fit_added_effect(
    with: &Model,
    effect: &str,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    fit_added_effect_in(
        with,
        effect,
        effect_forms(effect),
        sub,
        runs,
        opts,
        progress,
    )
}

/// The starts of [`fit_added_effect_in`]: each form of `effect` in `with`
/// (and `with` in each form, before any start is taken from it), from the
/// fitted and from the pre-fit values, on each measure of `measures`.
pub(crate) fn added_effect_starts(
    with: &Model,
    effect: &str,
    forms: &[EffectForm],
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    measures: &[bool],
) -> Result<(Vec<AddedStart>, Vec<Model>)> {
    // (start, whether from the pre-fit values, form, fitted on the stick-slip measure)
    let mut starts: Vec<(Model, bool, usize, bool)> = Vec::new();
    // `with` in each form, before any start is taken from it.
    let mut in_form: Vec<Model> = Vec::new();
    for (fi, form) in forms.iter().enumerate() {
        let mut w = if form.set.is_empty() {
            with.clone()
        } else {
            let set: Vec<(String, String)> = form
                .set
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            let mut m = Model::from_toml_with(&with.to_toml(), &set, &[])?;
            m.fit = with.fit.clone();
            m
        };
        for &(path, min, max) in form.free {
            if !w.fit.free.iter().any(|f| f.path == path) {
                w.fit.free.push(fmscope_plant::FreeParam {
                    path: path.into(),
                    min,
                    max,
                });
            }
        }
        in_form.push(w.clone());
        let prior = at_prior_start(&w, effect, sub)?;
        for (base, is_prior) in [(Some(w), false), (prior, true)] {
            let Some(base) = base else { continue };
            let fixed = effect_starts(&base, effect)?;
            for &stick_slip in measures {
                if stick_slip && measures.len() > 1 && !form.stick_slip_restarts {
                    continue;
                }
                for m in &fixed {
                    starts.push((m.clone(), is_prior, fi, stick_slip));
                }
                let o = FitOptions {
                    stick_slip,
                    ..*opts
                };
                let shooting = fit_shooting(&base, sub, &o);
                if let Some(m) = stick_slip_start(&base, effect, sub, runs, shooting)? {
                    starts.push((m, is_prior, fi, stick_slip));
                }
            }
        }
    }
    Ok((starts, in_form))
}

/// A start of [`fit_added_effect_in`]: (model, whether from the pre-fit
/// values, form, fitted on the stick-slip measure).
pub(crate) type AddedStart = (Model, bool, usize, bool);

/// [`fit_added_effect`] in the given forms only (as [`effect_forms`] lists
/// them; `&[EffectForm::AS_ADDED]`: the effect's form as it is in `with`,
/// which for a valve stiction is fitted on both restarts whatever its form:
/// pass its [`effect_forms`] entry to fit a map on the command on the
/// standard ones only).
pub fn fit_added_effect_in(
    with: &Model,
    effect: &str,
    forms: &[EffectForm],
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, FitResult)> {
    // A valve stiction is fitted twice, on each measure from the starts
    // that measure ranks cheapest: on the stick-slip restarts (a bowl
    // around the table's levels, `Shooting::STICK_SLIP`) and on the
    // standard ones (the measure the diagnosis scores); the fit with the
    // lower standard cost on the fitting runs wins. On data in another
    // form than the catalogue's (the independent generator's Kano map) the
    // stick-slip fit alone cut the held-out error by 30 % where the
    // standard one cuts 50 %; on the catalogue's own form it finds the
    // table's levels to 1 % where the standard fit ends in a neighbouring
    // minimum.
    let measures: &[bool] = if sub == Subsystem::Valve && effect == "valve_stiction" {
        &[true, false]
    } else {
        &[opts.stick_slip]
    };
    let (starts, in_form) = added_effect_starts(with, effect, forms, sub, runs, opts, measures)?;
    let chosen = chosen_starts(&starts, forms.len(), measures, sub, runs, opts);
    // Fits compared on the standard measure whatever they were fitted on.
    let mut best: Option<(Model, FitResult, usize, f64)> = None;
    let mut first_err = None;
    for &i in &chosen {
        let o = FitOptions {
            stick_slip: starts[i].3,
            ..*opts
        };
        match fit_subsystem(&starts[i].0, sub, runs, &o, progress) {
            Ok((mut m, mut r)) => {
                let least = best.as_ref().map(|b| b.3);
                let both = (measures.len() > 1, starts[i].3);
                let c = compared_cost(&mut m, &mut r, both, least, sub, runs);
                if best.as_ref().is_none_or(|(_, _, _, b)| c < *b) {
                    best = Some((m, r, i, c));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    let Some((mut m, mut r, i, c)) = best else {
        return Err(first_err.unwrap_or_else(|| AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "no start to fit from".into(),
        }));
    };
    // The wide search is for the needle of a stiction whose slips hang on
    // the simulated spool; a map on the command slips where the logged
    // drive says (`EffectForm::stick_slip_restarts`), and its least lies
    // within the polish's reach of its fit: on the independent suite's
    // four map stictions the wide scan moved no level by more than 0.5 %.
    let reach = if forms[starts[i].2].stick_slip_restarts {
        0.2
    } else {
        0.015
    };
    if measures.len() > 1
        && !starts[i].3
        && let Some(better) = needle_search(&m, c, reach, sub, runs, opts, progress)
    {
        note_polish(&m, &better, &mut r);
        m = better;
    }
    r.warnings.push(fitted_from_note(
        (chosen.len(), starts.len()),
        &starts[i],
        (measures.len(), forms.len()),
        &m,
        effect,
    ));
    for p in r.params.iter_mut() {
        p.start = in_form[starts[i].2].param(&p.path)?;
    }
    super::bounds::note_bounds_standard(&m, sub, runs, &mut r)?;
    Ok((m, r))
}

/// The cost a fit is compared on among the starts: the standard measure
/// when a stiction is fitted on both (`both.0`), a fit on the stick-slip
/// measure (`both.1`) first polished onto the standard measure's needle
/// (then `m` and `r` are the polished fit's); else the fit's own cost.
/// `least` is the cost of the best fit so far.
fn compared_cost(
    m: &mut Model,
    r: &mut FitResult,
    (both_measures, stick_slip): (bool, bool),
    least: Option<f64>,
    sub: Subsystem,
    runs: &[RunData],
) -> f64 {
    let standard = |m: &Model| {
        subsystem_cost_restarted(m, sub, runs, Shooting::STANDARD)
            .ok()
            .filter(|c| c.is_finite())
            .unwrap_or(f64::INFINITY)
    };
    if both_measures && stick_slip {
        // Near the table's levels: polished onto the standard
        // measure's needle, unless it stands more than
        // `HOPELESS` times the cost of a fit already polished.
        // A search heuristic, not a bound: on the needle 1 %
        // off costs 23–72× the table's levels, so such a fit
        // could gain more than 20×, but it would then have to
        // end below a fit already polished, near another,
        // deeper least. The most a polish gained on the
        // suites was 8.6× (the in-house 0.025/0.015
        // stiction's winner); skipped, the fit keeps its own
        // standard cost and cannot be the one kept.
        const HOPELESS: f64 = 20.0;
        let unpolished = least.map(|least| (least, standard(m)));
        match unpolished {
            Some((least, c)) if c > HOPELESS * least => c,
            _ => match polish_stiction_levels(m, runs) {
                Ok((polished, c)) => {
                    note_polish(m, &polished, r);
                    *m = polished;
                    c
                }
                Err(_) => f64::INFINITY,
            },
        }
    } else if both_measures {
        standard(m)
    } else {
        r.cost_end
    }
}

/// The starts to fit from, as indices into `starts`: the two cheapest of
/// each of the `forms` forms and each measure, each start costed on the
/// measure it is fitted on.
fn chosen_starts(
    starts: &[AddedStart],
    forms: usize,
    measures: &[bool],
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
) -> Vec<usize> {
    let costs: Vec<f64> = starts
        .iter()
        .map(|(m, _, _, stick_slip)| {
            let o = FitOptions {
                stick_slip: *stick_slip,
                ..*opts
            };
            subsystem_cost_restarted(m, sub, runs, fit_shooting(m, sub, &o))
                .ok()
                .filter(|c| c.is_finite())
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let mut order: Vec<usize> = (0..starts.len()).collect();
    order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
    // The two cheapest of each form and measure: a form's starts compete
    // only among themselves (a cheap start of one form must not crowd out
    // the other's best). Refining a third start (the cheapest pre-fit one
    // when neither is) was tried: on the suite's 0.025/0.015 stiction it
    // won on the fitting runs with the bulk modulus dragged to 0.49e9 and
    // cut the held-out error by 26 % instead of 66 %; the stick-slip cost
    // is too sharp for the fitting runs' cost to rank starts that far
    // apart.
    let mut chosen: Vec<usize> = Vec::new();
    for &m in measures {
        for f in 0..forms {
            chosen.extend(
                order
                    .iter()
                    .copied()
                    .filter(|&i| starts[i].2 == f && starts[i].3 == m)
                    .take(2),
            );
        }
    }
    chosen
}

/// The note of where the winning fit started: from how many of the starts,
/// the pre-fit or fitted values, on which measure, in which form.
fn fitted_from_note(
    (chosen, starts): (usize, usize),
    start: &AddedStart,
    (measures, forms): (usize, usize),
    m: &Model,
    effect: &str,
) -> String {
    format!(
        "fitted from {chosen} of {starts} starts; the best started from the {} values{}{}",
        if start.1 {
            "pre-fit (datasheet)"
        } else {
            "fitted"
        },
        match (measures, start.3) {
            (1, _) => "",
            (_, true) => ", fitted on the stick-slip restarts",
            (_, false) => ", fitted on the standard restarts",
        },
        match forms {
            1 => String::new(),
            _ => format!(
                ", in the `{}` form",
                m.effect(effect)
                    .and_then(|e| e.form_name())
                    .unwrap_or("default")
            ),
        }
    )
}

/// A stiction fitted on the standard restarts that won: its breakaway
/// searched ±`reach` (a fraction: 0.2 where the slips hang on the
/// simulated spool) on the standard measure's needle
/// ([`polish_stiction_levels_within`]), the subsystem's other free
/// parameters then refitted with the levels held (a fit off the needle has
/// bent them to absorb the misplaced slips), and the levels polished
/// again. In the two-effect case (0.007/0.0035) the standard fit ended at
/// 0.00617/0.00353, cost 0.146 on the fitting runs where the table's own
/// model costs 0.0033; the wide scan alone found 0.0070072 at 0.033. The
/// model, when this lowers the standard cost `cost` of `m`.
pub(crate) fn needle_search(
    m: &Model,
    cost: f64,
    reach: f64,
    sub: Subsystem,
    runs: &[RunData],
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Option<Model> {
    const LEVELS: [&str; 2] = [
        "effects.valve_stiction.static_frac",
        "effects.valve_stiction.coulomb_frac",
    ];
    let (wide, c1) = polish_stiction_levels_within(m, runs, reach).ok()?;
    if c1 >= cost {
        return None;
    }
    let mut held = wide.clone();
    held.fit.free.retain(|f| !LEVELS.contains(&f.path.as_str()));
    let mut best = (wide, c1);
    if !held.fit.free.is_empty() {
        let o = FitOptions {
            stick_slip: false,
            ..*opts
        };
        if let Ok((mut refit, _)) = fit_subsystem(&held, sub, runs, &o, progress) {
            refit.fit.free = m.fit.free.clone();
            if let Ok((p, c)) = polish_stiction_levels(&refit, runs)
                && c < best.1
            {
                best = (p, c);
            }
        }
    }
    Some(best.0)
}

/// `r`'s values set to `after`'s where a polish moved them from `before`'s,
/// with a warning that says by how much.
pub(crate) fn note_polish(before: &Model, after: &Model, r: &mut FitResult) {
    let mut moved = Vec::new();
    for p in r.params.iter_mut() {
        let (Ok(a), Ok(b)) = (after.param(&p.path), before.param(&p.path)) else {
            continue;
        };
        if a != b {
            p.value = a;
            p.refresh();
            moved.push(format!("{} {:+.2} %", p.path, 100.0 * (a / b - 1.0)));
        }
    }
    if !moved.is_empty() {
        r.warnings.push(format!(
            "polished onto the standard restarts' needle: {}",
            moved.join(", ")
        ));
    }
}
