//! The glue the command line, the service and the Python binding share, so
//! that all three give the same numbers for the same files: a log's
//! analysis inputs, the metrics report, the fit loop over subsystems, the
//! diagnosis split and its recording. The CLI calls these
//! (`cli/src/commands`), and so do the service's upload and jobs
//! (`service/`) and the binding (`python/src/lib.rs`). A crate of its own,
//! with no HTTP or Python in it, so that each leaf may depend on it
//! (`tests/tests/it/layering.rs`).

use std::collections::BTreeMap;

use fmscope_analysis::checking::added::fit_added_effect;
use fmscope_analysis::checking::diagnose::{
    DiagnoseOptions, Diagnosis, add_and_fit_in_form, effect_subsystem,
};
use fmscope_analysis::checking::fit::{
    FitOptions, FitResult, Progress, RunData, Subsystem, fit_subsystem,
};
use fmscope_analysis::checking::model_check::{ModelCheck, check_model};
use fmscope_analysis::checking::validate::ValidateOptions;
use fmscope_analysis::measures::report::{ReportOptions, RunSignals, analyse_run};
use fmscope_plant::Model;

/// The refusals the glue itself makes (before or after it calls the
/// analysis), as a type, so that each leaf can tell them apart (the Python
/// binding raises `FitError` and `UnusableRunsError` for them).
#[derive(Debug)]
pub enum GlueError {
    /// Nothing to fit: no free parameter, one no chosen subsystem owns, or
    /// every subsystem's fit failed.
    Fit(String),
    /// No subsystem could be checked on the logs given.
    UnusableRuns(String),
    /// A threshold or setting out of its range, named by its flag.
    Option(String),
}

impl std::fmt::Display for GlueError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GlueError::Fit(m) | GlueError::UnusableRuns(m) | GlueError::Option(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for GlueError {}

/// A simulated run as a log table: its columns by the log's names and
/// units, its metadata, on the axis the metadata names (`inner` when it
/// names none), as `fmscope simulate`, the demo and the binding write it.
pub fn runlog_of(
    trace: fmscope_plant::Trace,
) -> Result<fmscope_ingest::RunLog, fmscope_ingest::IngestError> {
    let (columns, meta) = trace.into_named_columns();
    let axis = meta.get("axis").cloned().unwrap_or_else(|| "inner".into());
    fmscope_ingest::RunLog::from_columns(axis, meta, columns)
}

/// The analysis inputs of a log: its columns by their log-format names.
pub fn signals_of(log: &fmscope_ingest::RunLog) -> RunSignals<'_> {
    RunSignals {
        t: Some(log.t_s()),
        demand_pos: log.column("demand_pos"),
        pos: log.column("pos"),
        vel: log.column("vel"),
        dp: log.column("dp"),
        dp_demand: log.column("dp_demand"),
        drive: log.column("drive"),
    }
}

/// `fmscope validate`: every chosen subsystem (all when none is) of
/// `model` checked on `runs`; refused ([`GlueError::UnusableRuns`],
/// naming each subsystem and why) when no subsystem could be checked on
/// any of them.
pub fn validate_runs(
    model: &Model,
    runs: &[RunData],
    subsystems: &[Subsystem],
    opts: &ValidateOptions,
) -> anyhow::Result<ModelCheck> {
    let report = check_model(model, runs, subsystems, opts)?;
    if report.subsystems.iter().all(|s| s.runs.is_empty()) {
        let why: Vec<String> = report
            .subsystems
            .iter()
            .flat_map(|s| {
                s.skipped
                    .iter()
                    .map(move |(r, w)| format!("{} on {r}: {w}", s.name))
            })
            .collect();
        return Err(GlueError::UnusableRuns(format!(
            "no subsystem could be checked on these logs: {}",
            why.join("; ")
        ))
        .into());
    }
    Ok(report)
}

/// A log as the fit sees it: every signal by name, and its `test` metadata.
pub fn run_data_of(log: &fmscope_ingest::RunLog, name: &str) -> RunData {
    let mut signals = BTreeMap::new();
    for s in log.signals() {
        if s != "t"
            && let Some(c) = log.column(&s)
        {
            signals.insert(s.clone(), c.to_vec());
        }
    }
    RunData {
        name: name.to_string(),
        test: log.meta.get("test").cloned().unwrap_or_default(),
        t: log.t_s().to_vec(),
        signals,
    }
}

/// One entry of `fmscope metrics --json`: `{"log", "axis", "report"}`,
/// the seed's performance measures of `log`, labelled `label`.
pub fn metrics_entry(
    log: &fmscope_ingest::RunLog,
    label: &str,
    opts: &ReportOptions,
) -> serde_json::Value {
    let report = analyse_run(&signals_of(log), opts);
    serde_json::json!({
        "log": label,
        "axis": log.axis,
        "report": report,
    })
}

/// The subsystems `fmscope fit` fits when none is named, in order.
pub const DEFAULT_FIT_SUBSYSTEMS: [Subsystem; 3] =
    [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load];

/// What [`fit_model`] did.
pub struct Fitted {
    /// The model with every fitted subsystem's parameters, and
    /// `fit.fitted_on` the runs some subsystem used (in the order given).
    pub model: Model,
    pub results: Vec<FitResult>,
    /// Subsystems not fitted, with the reason (no free parameter, or the
    /// fit's error).
    pub skipped: Vec<(Subsystem, String)>,
}

/// Fits `model`'s free parameters subsystem by subsystem, each from its own
/// measured inputs, as `fmscope fit` does; an effect of `added` is fitted
/// from several starts (`fit_added_effect`). `progress` hears each
/// iteration with the index of the subsystem in `subsystems`.
///
/// Errors: a free parameter that no chosen subsystem owns (naming the one
/// that would fit it), no free parameter at all, nothing fitted.
pub fn fit_model(
    model: &Model,
    runs: &[RunData],
    subsystems: &[Subsystem],
    added: &[String],
    opts: &FitOptions,
    progress: &mut dyn FnMut(usize, Progress),
) -> anyhow::Result<Fitted> {
    let mut model = model.clone();
    let refuse = |m: String| -> anyhow::Error { GlueError::Fit(m).into() };
    if model.fit.free.is_empty() {
        return Err(refuse(
            "the model marks no parameter as free: add [[fit.free]] tables with path, min and max (see README)".into(),
        ));
    }
    for f in &model.fit.free {
        if subsystems.iter().any(|s| s.owns(&f.path)) {
            continue;
        }
        let owner = fmscope_analysis::checking::fit::SUBSYSTEMS
            .iter()
            .find(|s| s.owns(&f.path));
        return Err(refuse(match owner {
            Some(o) => format!(
                "free parameter {}: no subsystem fitted here owns it ({}); the {} subsystem fits it: add --subsystem {}, or remove it from [[fit.free]]",
                f.path,
                subsystems
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", "),
                o.name(),
                o.name()
            ),
            None => format!(
                "free parameter {}: no subsystem fits it (noise, integration and run settings are not fitted); remove it from [[fit.free]]",
                f.path
            ),
        }));
    }
    let mut results = Vec::new();
    let mut skipped = Vec::new();
    for (k, &sub) in subsystems.iter().enumerate() {
        if !model.fit.free.iter().any(|f| sub.owns(&f.path)) {
            skipped.push((sub, "no free parameter, not fitted".to_string()));
            continue;
        }
        let effect = added
            .iter()
            .find(|e| effect_subsystem(e).is_ok_and(|s| s == sub));
        let mut on_progress = |p: Progress| progress(k, p);
        let fitted = match effect {
            Some(e) => fit_added_effect(&model, e, sub, runs, opts, &mut on_progress),
            None => fit_subsystem(&model, sub, runs, opts, &mut on_progress),
        };
        match fitted {
            Ok((m, res)) => {
                model = m;
                results.push(res);
            }
            Err(e) => skipped.push((sub, format!("skipped: {e}"))),
        }
    }
    if results.is_empty() {
        let why: Vec<String> = skipped
            .iter()
            .map(|(s, w)| format!("{}: {w}", s.name()))
            .collect();
        return Err(refuse(format!("nothing was fitted ({})", why.join("; "))));
    }
    model.fit.fitted_on = runs
        .iter()
        .map(|r| r.name.clone())
        .filter(|name| results.iter().any(|res| res.runs.contains(name)))
        .collect();
    Ok(Fitted {
        model,
        results,
        skipped,
    })
}

/// What a user sets of a diagnosis (the CLI's flags, the binding's
/// arguments, the service's defaults); [`Thresholds::default`] is the
/// analysis's own defaults (`DiagnoseOptions::default`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Least held-out error reduction for an effect to count [%].
    pub min_reduction_pct: f64,
    /// %-points the first counting effect must beat the next of its
    /// subsystem by.
    pub min_margin_pct: f64,
    /// Held-out error beyond the noise above which a subsystem fails.
    pub max_adequate_error: f64,
    /// Iterations of each candidate's refit.
    pub max_iterations: usize,
    /// Never leave a dominant fitting run out.
    pub keep_every_run: bool,
}

impl Default for Thresholds {
    fn default() -> Self {
        let d = DiagnoseOptions::default();
        Self {
            min_reduction_pct: 100.0 * d.min_reduction,
            min_margin_pct: d.min_margin_pct,
            max_adequate_error: d.max_adequate_error,
            max_iterations: d.fit.max_iterations,
            keep_every_run: !d.leave_out_dominant,
        }
    }
}

/// The diagnosis's options from `t`, each threshold checked against its
/// range and refused by its flag's name.
pub fn diagnose_options(t: &Thresholds) -> Result<DiagnoseOptions, GlueError> {
    let bad = |flag: &str, v: f64, expected: &str| {
        Err(GlueError::Option(format!(
            "--{flag} {v}: expected {expected}"
        )))
    };
    if !(t.min_reduction_pct > 0.0 && t.min_reduction_pct < 100.0) {
        return bad(
            "min-reduction-pct",
            t.min_reduction_pct,
            "a value in (0, 100)",
        );
    }
    if !(t.min_margin_pct >= 0.0 && t.min_margin_pct < 100.0) {
        return bad("min-margin-pct", t.min_margin_pct, "a value in [0, 100)");
    }
    if !(t.max_adequate_error > 0.0 && t.max_adequate_error < 1.0) {
        return bad(
            "max-adequate-error",
            t.max_adequate_error,
            "a share of the output's spread in (0, 1)",
        );
    }
    if t.max_iterations == 0 {
        return bad("max-iterations", 0.0, "at least 1");
    }
    let d = DiagnoseOptions::default();
    Ok(DiagnoseOptions {
        min_reduction: t.min_reduction_pct / 100.0,
        min_margin_pct: t.min_margin_pct,
        max_adequate_error: t.max_adequate_error,
        fit: FitOptions {
            max_iterations: t.max_iterations,
            ..d.fit
        },
        leave_out_dominant: !t.keep_every_run,
        ..d
    })
}

/// Split `runs` into (fit, held-out): the model's `fitted_on` names first,
/// else every second run held out. Returns how it split, in words.
pub fn split_runs(
    runs: Vec<RunData>,
    fitted_on: &[String],
) -> (Vec<RunData>, Vec<RunData>, String) {
    let named = runs.iter().filter(|r| fitted_on.contains(&r.name)).count();
    if named > 0 && named < runs.len() {
        let (fit, held) = runs.into_iter().partition(|r| fitted_on.contains(&r.name));
        return (
            fit,
            held,
            "fit on the runs the model names in fit.fitted_on".into(),
        );
    }
    let (mut fit, mut held) = (Vec::new(), Vec::new());
    for (i, r) in runs.into_iter().enumerate() {
        if i % 2 == 1 {
            held.push(r)
        } else {
            fit.push(r)
        }
    }
    (
        fit,
        held,
        "the model's fit.fitted_on does not split these logs: every second log held out".into(),
    )
}

/// The recording of a diagnosis: the held-out runs (or the fit runs when
/// none is held out) with the baseline and, when an effect counts, the
/// model with it added and refitted, side by side; the ranking and the
/// refit's fit table as documents; the effect's subsystem first. When the
/// diagnosis left a fitting run out ([`Diagnosis::left_out`]), the
/// baseline is the one it refitted without that run, and the effect is
/// refitted without it too, as it was scored.
pub fn diagnosis_scene<'a>(
    model: &Model,
    fit_runs: &'a [RunData],
    held: &'a [RunData],
    d: &Diagnosis,
    fit: &FitOptions,
) -> anyhow::Result<fmscope_viewer::Scene<'a>> {
    let (model, fit_on): (&Model, Vec<RunData>) = match &d.left_out {
        Some(l) => (
            &l.baseline,
            fit_runs
                .iter()
                .filter(|r| r.name != l.run.run)
                .cloned()
                .collect(),
        ),
        None => (model, fit_runs.to_vec()),
    };
    let mut models = vec![fmscope_viewer::ModelInput::new("baseline", model.clone())];
    let mut opts = fmscope_viewer::SceneOptions::default();
    let mut fits = Vec::new();
    if let Some(best) = d.found() {
        // Refitted here, so that the recording holds the fit's table.
        // In the form the diagnosis scored.
        let (fixed, r) = add_and_fit_in_form(model, best.effect, best.form, &fit_on, fit)?;
        fits.push(r);
        models.push(fmscope_viewer::ModelInput::new(
            format!("with_{}", best.effect),
            fixed,
        ));
        opts.first_tab = Some(fmscope_viewer::Tab::Subsystem(effect_subsystem(
            best.effect,
        )?));
    }
    let runs = if held.is_empty() { fit_runs } else { held };
    Ok(
        fmscope_viewer::Scene::compute(runs, &models, &opts).with_documents(
            fmscope_viewer::Documents {
                fit: (!fits.is_empty()).then(|| fmscope_viewer::docs::fit_table(&fits)),
                diagnosis: Some(fmscope_viewer::docs::diagnosis(d)),
            },
        ),
    )
}

/// Records `scene` into the .rrd file `path` (its view warnings returned).
pub fn save_scene(
    path: &std::path::Path,
    scene: &fmscope_viewer::Scene,
) -> anyhow::Result<Vec<String>> {
    let sink = fmscope_viewer::Sink::Save(path.to_path_buf());
    let rec = fmscope_viewer::open_scene(&sink, scene)?;
    scene.record(&rec)?;
    fmscope_viewer::finish(&rec, &sink)?;
    drop(rec);
    Ok(scene.warnings.clone())
}
