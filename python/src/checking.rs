//! The model against the measurements from Python: validation, fits,
//! the diagnosis and a subsystem's prediction, each the CLI's command of
//! the same name (`fmscope validate`, `fit`, `diagnose`, `predict`).

use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose, diagnose_iterate};
use fmscope_analysis::checking::fit::{FitOptions, RunData};
use polars::prelude::{Column, DataFrame};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};

use crate::arrow::ArrowTable;
use crate::errors::{IntoPy, glue};
use crate::model::PyModel;
use crate::{LogIn, Progress, json_of, logs_in, parse_subsystems, read_runs, record_scene};

/// `fmscope validate --json`: `(json, text, warnings)`.
#[pyfunction]
#[pyo3(signature = (model, logs, subsystems=Vec::new(), axis=None))]
pub(crate) fn validate<'py>(
    py: Python<'py>,
    model: &PyModel,
    logs: &Bound<'py, PyAny>,
    subsystems: Vec<String>,
    axis: Option<String>,
) -> PyResult<Bound<'py, PyTuple>> {
    let subs = parse_subsystems(subsystems).py_err()?;
    let logs = logs_in(logs).py_err()?;
    let m = model.model.clone();
    let (json, text, warnings) = py
        .detach(|| -> anyhow::Result<_> {
            let mut warnings = Vec::new();
            let runs = read_runs(logs, axis.as_deref(), &mut warnings)?;
            let report = fmscope_glue::validate_runs(
                &m,
                &runs,
                &subs,
                &fmscope_analysis::checking::validate::ValidateOptions::default(),
            )?;
            Ok((json_of(&report), report.to_string(), warnings))
        })
        .py_err()?;
    PyTuple::new(
        py,
        [
            json.into_pyobject(py)?.into_any(),
            text.into_pyobject(py)?.into_any(),
            warnings.into_pyobject(py)?,
        ],
    )
}

/// `fmscope fit --json`: fit the free parameters subsystem by subsystem;
/// `(fitted model, results json, notes, warnings)`.
#[pyfunction]
#[pyo3(signature = (model, logs, subsystems=Vec::new(), add=Vec::new(), max_iterations=30, axis=None, progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit<'py>(
    py: Python<'py>,
    model: &PyModel,
    logs: &Bound<'py, PyAny>,
    subsystems: Vec<String>,
    add: Vec<String>,
    max_iterations: usize,
    axis: Option<String>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyTuple>> {
    let subs = parse_subsystems(subsystems).py_err()?;
    let logs = logs_in(logs).py_err()?;
    let progress = Progress(progress);
    let start = model.model.clone();
    let (fitted, results, notes, warnings) = py
        .detach(|| -> anyhow::Result<_> {
            let mut model = start;
            for effect in &add {
                model = fmscope_analysis::checking::fit::add_effect_for_fit(&model, effect)?;
            }
            let mut warnings = Vec::new();
            let runs = read_runs(logs, axis.as_deref(), &mut warnings)?;
            let subsystems = if subs.is_empty() {
                fmscope_glue::DEFAULT_FIT_SUBSYSTEMS.to_vec()
            } else {
                subs
            };
            let opts = FitOptions {
                max_iterations,
                ..FitOptions::default()
            };
            // The fit loop of `fmscope fit` and the service's fit jobs.
            let fitted = fmscope_glue::fit_model(
                &model,
                &runs,
                &subsystems,
                &add,
                &opts,
                &mut |_, p: fmscope_analysis::checking::fit::Progress| {
                    progress.emit(
                        p.subsystem.name(),
                        p.iteration,
                        p.max_iterations,
                        &format!("cost {:.4e}", p.cost),
                    );
                },
            )?;
            let notes: Vec<String> = fitted
                .skipped
                .iter()
                .map(|(sub, why)| format!("{}: {why}", sub.name()))
                .collect();
            let (model, results) = (fitted.model, fitted.results);
            Ok((model, json_of(&results), notes, warnings))
        })
        .py_err()?;
    let fitted = Bound::new(
        py,
        PyModel {
            model: fitted,
            name: format!("{}_fitted", model.name),
        },
    )?;
    PyTuple::new(
        py,
        [
            fitted.into_any(),
            results.into_pyobject(py)?.into_any(),
            notes.into_pyobject(py)?,
            warnings.into_pyobject(py)?,
        ],
    )
}

/// `fmscope diagnose --json`: which effect of the catalogue is the model
/// missing; `(json, how the runs were split, warnings, model with the
/// added effects or None)`. With `save`, the diagnosis is also recorded
/// for rerun (`--save`).
#[pyfunction]
#[pyo3(signature = (model, logs, held_out=None, candidates=Vec::new(), iterate=false, max_rounds=4, max_iterations=30, min_reduction_pct=20.0, axis=None, save=None, progress=None, keep_every_run=false, min_margin_pct=5.0, max_adequate_error=0.05))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn diagnose_<'py>(
    py: Python<'py>,
    model: &PyModel,
    logs: &Bound<'py, PyAny>,
    held_out: Option<&Bound<'py, PyAny>>,
    candidates: Vec<String>,
    iterate: bool,
    max_rounds: usize,
    max_iterations: usize,
    min_reduction_pct: f64,
    axis: Option<String>,
    save: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
    keep_every_run: bool,
    min_margin_pct: f64,
    max_adequate_error: f64,
) -> PyResult<Bound<'py, PyTuple>> {
    let opts = fmscope_glue::diagnose_options(&fmscope_glue::Thresholds {
        min_reduction_pct,
        min_margin_pct,
        max_adequate_error,
        max_iterations,
        keep_every_run,
    })
    .py_err()?;
    check_search(iterate, &candidates, max_rounds)?;
    let logs = logs_in(logs).py_err()?;
    let held = match held_out {
        Some(h) => Some(logs_in(h).py_err()?),
        None => None,
    };
    let m = model.model.clone();
    let search = Search {
        candidates,
        iterate,
        max_rounds,
        progress: Progress(progress),
    };
    let (json, how, warnings, added_model) = py
        .detach(|| search.run(&m, (logs, held), axis.as_deref(), &opts, save.as_ref()))
        .py_err()?;
    let added = match added_model {
        Some(am) => Bound::new(
            py,
            PyModel {
                model: am,
                name: format!("{}_diagnosed", model.name),
            },
        )?
        .into_any(),
        None => py.None().into_bound(py),
    };
    PyTuple::new(
        py,
        [
            json.into_pyobject(py)?.into_any(),
            how.into_pyobject(py)?.into_any(),
            warnings.into_pyobject(py)?,
            added,
        ],
    )
}

/// `--iterate` searches the whole catalogue, at least one round.
fn check_search(iterate: bool, candidates: &[String], max_rounds: usize) -> PyResult<()> {
    if iterate && !candidates.is_empty() {
        return glue(
            "OptionError",
            "--iterate searches the whole catalogue: leave out --candidate",
        )
        .py_err();
    }
    if iterate && max_rounds == 0 {
        return glue("OptionError", "--max-rounds 0: expected at least 1").py_err();
    }
    Ok(())
}

/// What the diagnosis searches: the candidates (empty: the catalogue),
/// once or round by round, and whom it tells of each candidate tried.
struct Search {
    candidates: Vec<String>,
    iterate: bool,
    max_rounds: usize,
    progress: Progress,
}

/// The diagnosis as JSON, how the runs were split, the warnings, and the
/// model with the added effects when one was found.
type Diagnosed = (String, String, Vec<String>, Option<fmscope_plant::Model>);

impl Search {
    /// Reads the logs (and the held-out ones), diagnoses `m` and, with
    /// `save`, records the diagnosis.
    fn run(
        &self,
        m: &fmscope_plant::Model,
        (logs, held): (Vec<LogIn>, Option<Vec<LogIn>>),
        axis: Option<&str>,
        opts: &DiagnoseOptions,
        save: Option<&PathBuf>,
    ) -> anyhow::Result<Diagnosed> {
        let mut warnings = Vec::new();
        let runs = read_runs(logs, axis, &mut warnings)?;
        let (fit_runs, held, how) = match held {
            None => fmscope_glue::split_runs(runs, &m.fit.fitted_on),
            Some(h) if h.is_empty() => fmscope_glue::split_runs(runs, &m.fit.fitted_on),
            Some(h) => (
                runs,
                read_runs(h, axis, &mut warnings)?,
                "held-out logs given with --held-out".into(),
            ),
        };
        let only: Vec<&str> = self.candidates.iter().map(String::as_str).collect();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let total = self.total(m, &only);
        let on_progress = |e: &str| {
            let i = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            self.progress.emit("candidates", i, total, e);
        };
        if self.iterate {
            let it = diagnose_iterate(m, &fit_runs, &held, self.max_rounds, opts, &on_progress)?;
            let added = (!it.added.is_empty()).then(|| it.model.clone());
            return Ok((json_of(&it), how, warnings, added));
        }
        let d = diagnose(m, &fit_runs, &held, &only, opts, &on_progress)?;
        let added = d.found().and_then(|r| r.model.as_deref().cloned());
        if let Some(path) = save {
            record_diagnosis(
                &fmscope_viewer::Sink::Save(path.clone()),
                m,
                &fit_runs,
                &held,
                &d,
                &opts.fit,
            )?;
        }
        Ok((json_of(&d), how, warnings, added))
    }

    /// How many candidates the progress counts to: those asked for, or
    /// the effects `m` lacks, in each round.
    fn total(&self, m: &fmscope_plant::Model, only: &[&str]) -> usize {
        let per_round = if only.is_empty() {
            fmscope_plant::EFFECT_NAMES
                .iter()
                .filter(|e| m.effect(e).is_none())
                .count()
        } else {
            only.len()
        };
        if self.iterate {
            per_round * self.max_rounds
        } else {
            per_round
        }
    }
}

/// The recording of `fmscope diagnose --save`
/// (`cli/src/commands/diagnose.rs::record_diagnosis`).
pub(crate) fn record_diagnosis(
    sink: &fmscope_viewer::Sink,
    model: &fmscope_plant::Model,
    fit_runs: &[RunData],
    held: &[RunData],
    d: &fmscope_analysis::checking::diagnose::Diagnosis,
    fit: &FitOptions,
) -> anyhow::Result<()> {
    let scene = fmscope_glue::diagnosis_scene(model, fit_runs, held, d, fit)?;
    record_scene(sink, &scene)?;
    Ok(())
}

/// A subsystem driven by its measured inputs on one run, as `validate`
/// and `view` compute it (`fit::predict`; the valve and load restarted
/// from the measurement every 50 ms): a table of `t`, then for each
/// output `<signal>` (measured), `<signal>_model` and `<signal>_residual`
/// (measured − model: what the table did that the model did not, the
/// viewer's sign).
#[pyfunction]
#[pyo3(signature = (model, log, subsystem, axis=None))]
pub(crate) fn predict<'py>(
    py: Python<'py>,
    model: &PyModel,
    log: &Bound<'py, PyAny>,
    subsystem: String,
    axis: Option<String>,
) -> PyResult<Bound<'py, ArrowTable>> {
    let sub = parse_subsystems(vec![subsystem]).py_err()?[0];
    let logs = logs_in(PyList::new(py, [log])?.as_any()).py_err()?;
    let m = model.model.clone();
    let frame = py
        .detach(|| -> anyhow::Result<DataFrame> {
            let mut warnings = Vec::new();
            let run = read_runs(logs, axis.as_deref(), &mut warnings)?.remove(0);
            let preds = fmscope_analysis::checking::fit::predict(&m, sub, &run)
                .with_context(|| format!("the {} subsystem on {}", sub.name(), run.name))?;
            let mut cols = vec![Column::new("t".into(), run.t.clone())];
            for p in preds {
                let res: Vec<f64> = p
                    .measured
                    .iter()
                    .zip(&p.predicted)
                    .map(|(measured, model)| measured - model)
                    .collect();
                cols.push(Column::new(p.signal.into(), p.measured));
                cols.push(Column::new(
                    format!("{}_model", p.signal).into(),
                    p.predicted,
                ));
                cols.push(Column::new(format!("{}_residual", p.signal).into(), res));
            }
            Ok(DataFrame::new(run.t.len(), cols)?)
        })
        .py_err()?;
    Bound::new(py, ArrowTable::new(frame))
}
