//! `fmscope._fmscope`: the native half of the `fmscope` Python package.
//! Glue only, and the same glue as the CLI's (`cli/src/commands/*.rs`):
//! every function calls the library functions the matching subcommand
//! calls, with the same defaults and the same checks, and where the CLI
//! assembles them (a log's analysis inputs, the fit loop, validation's
//! refusal, the diagnosis split and recording) it calls the same
//! `fmscope_glue` functions, so that Python, the service and `fmscope ...
//! --json` give the same numbers. Results cross as the JSON
//! the CLI prints (`serde_json` of the same structs) and frames as Arrow C
//! streams; `fmscope/__init__.py` wraps both in typed objects.
//!
//! Every long call releases the GIL; progress goes to an optional
//! callback `progress(stage, done, total, message)`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::checking::fit::{RunData, SUBSYSTEMS, Subsystem};
use fmscope_analysis::measures::frf::{SpecInputs, UutEnvelope};
use fmscope_analysis::measures::report::{ReportOptions, analyse_run};
use fmscope_glue::run_data_of;
use fmscope_plant::{Procedure, RunOptions, SampledDemand, Simulation};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

mod arrow;
mod checking;
mod errors;
mod model;

use arrow::{ArrowTable, columns_of};
use errors::{IntoPy, glue};
use model::PyModel;

/// Progress of a long call, to a Python callable (or nowhere).
pub(crate) struct Progress(Option<Py<PyAny>>);

impl Progress {
    fn emit(&self, stage: &str, done: usize, total: usize, message: &str) {
        if let Some(cb) = &self.0 {
            Python::attach(|py| {
                if let Err(e) = cb.call1(py, (stage, done, total, message)) {
                    e.write_unraisable(py, Some(cb.bind(py)));
                }
            });
        }
    }
}

/// A log argument: a file to read, or a table handed over from Python.
enum LogIn {
    Path(PathBuf),
    Run(RunData, BTreeMap<String, String>),
}

/// The logs of a call: each a path, or a `(name, test, table)` tuple (a
/// frame from `read_log` or `simulate`), in order. Tables are read here,
/// with the GIL held; files later, without it.
pub(crate) fn logs_in(logs: &Bound<'_, PyAny>) -> anyhow::Result<Vec<LogIn>> {
    let mut out = Vec::new();
    for item in logs.try_iter().map_err(|e| anyhow::anyhow!("{e}"))? {
        let item = item.map_err(|e| anyhow::anyhow!("{e}"))?;
        if let Ok(t) = item.cast::<PyTuple>() {
            let name: String = t.get_item(0)?.extract()?;
            let test: String = t.get_item(1)?.extract()?;
            let cols = columns_of(&t.get_item(2)?).with_context(|| format!("log {name}"))?;
            let meta: BTreeMap<String, String> = if t.len() > 3 {
                t.get_item(3)?.extract()?
            } else {
                BTreeMap::new()
            };
            out.push(LogIn::Run(run_data_of_columns(&name, &test, cols)?, meta));
        } else {
            let p: PathBuf = item.extract().map_err(|_| {
                anyhow::Error::new(errors::Glue {
                    kind: "FrameError",
                    message: format!(
                        "a log is a path or a frame from read_log/simulate, got {}",
                        item.get_type()
                            .name()
                            .map_or("?".to_string(), |n| n.to_string())
                    ),
                })
            })?;
            out.push(LogIn::Path(p));
        }
    }
    Ok(out)
}

/// A table's columns as a log, checked as `RunLog::from_columns` checks
/// them, then as the analysis sees it: a column with missing values (a
/// slower channel's gaps) is left out, as the CLI leaves it out of a file.
fn run_data_of_columns(
    name: &str,
    test: &str,
    cols: Vec<arrow::Column>,
) -> anyhow::Result<RunData> {
    let cols = cols
        .into_iter()
        .filter(|c| c.missing == 0 || fmscope_ingest::REQUIRED.contains(&c.name.as_str()))
        .map(|c| (c.name, c.values))
        .collect();
    let mut meta = BTreeMap::new();
    if !test.is_empty() {
        meta.insert("test".to_string(), test.to_string());
    }
    let log = fmscope_ingest::RunLog::from_columns("inner", meta, cols)
        .with_context(|| format!("log {name}"))?;
    Ok(run_data_of(&log, name))
}

/// Read the paths (`cli/src/commands/mod.rs::read_runs`: the same context
/// and the same warnings).
pub(crate) fn read_runs(
    logs: Vec<LogIn>,
    axis: Option<&str>,
    warnings: &mut Vec<String>,
) -> anyhow::Result<Vec<RunData>> {
    Ok(read_runs_meta(logs, axis, warnings)?
        .into_iter()
        .map(|(r, _)| r)
        .collect())
}

/// [`read_runs`] with each log's metadata.
pub(crate) fn read_runs_meta(
    logs: Vec<LogIn>,
    axis: Option<&str>,
    warnings: &mut Vec<String>,
) -> anyhow::Result<Vec<(RunData, BTreeMap<String, String>)>> {
    logs.into_iter()
        .map(|l| match l {
            LogIn::Run(r, meta) => Ok((r, meta)),
            LogIn::Path(p) => {
                let log = fmscope_ingest::read(&p, axis)
                    .with_context(|| format!("reading {}", p.display()))?;
                warnings.extend(log.warnings.iter().map(|w| w.to_string()));
                Ok((
                    run_data_of(&log, &p.display().to_string()),
                    log.meta.clone(),
                ))
            }
        })
        .collect()
}

pub(crate) fn json_of<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("results serialise")
}

fn dict_of<'py>(py: Python<'py>, m: &BTreeMap<String, String>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in m {
        d.set_item(k, v)?;
    }
    Ok(d)
}

pub(crate) fn parse_subsystems(names: Vec<String>) -> anyhow::Result<Vec<Subsystem>> {
    names
        .iter()
        .map(|s| {
            SUBSYSTEMS.into_iter().find(|x| x.name() == s).map_or_else(
                || {
                    glue(
                        "OptionError",
                        format!(
                            "unknown subsystem `{s}`: expected compensator, valve, load or loop"
                        ),
                    )
                },
                Ok,
            )
        })
        .collect()
}

/// `fmscope inspect`'s reading of one log: `(table, axis, meta, warnings,
/// sources)`.
#[pyfunction]
#[pyo3(signature = (path, axis=None))]
fn read_log<'py>(
    py: Python<'py>,
    path: PathBuf,
    axis: Option<String>,
) -> PyResult<Bound<'py, PyTuple>> {
    let log = py
        .detach(|| {
            fmscope_ingest::read(&path, axis.as_deref())
                .with_context(|| format!("reading {}", path.display()))
        })
        .py_err()?;
    let warnings: Vec<String> = log.warnings.iter().map(|w| w.to_string()).collect();
    let sources = PyList::empty(py);
    for s in &log.sources {
        let d = PyDict::new(py);
        d.set_item("name", &s.name)?;
        d.set_item("samples", s.samples)?;
        d.set_item("rate_hz", s.rate_hz())?;
        d.set_item("signals", &s.signals)?;
        sources.append(d)?;
    }
    let meta = dict_of(py, &log.meta)?;
    let axis = log.axis.clone();
    let table = Bound::new(py, ArrowTable::new(log.frame))?;
    PyTuple::new(
        py,
        [
            table.into_any(),
            axis.into_pyobject(py)?.into_any(),
            meta.into_any(),
            warnings.into_pyobject(py)?,
            sources.into_any(),
        ],
    )
}

/// Write a table as a log (.csv, .parquet or .mcap), checked as
/// `RunLog::from_columns` checks it.
#[pyfunction]
#[pyo3(signature = (table, path, axis, meta))]
fn write_log(
    py: Python<'_>,
    table: &Bound<'_, PyAny>,
    path: PathBuf,
    axis: String,
    meta: BTreeMap<String, String>,
) -> PyResult<()> {
    let cols: Vec<(String, Vec<f64>)> = columns_of(table)
        .with_context(|| format!("writing {}", path.display()))
        .py_err()?
        .into_iter()
        .map(|c| (c.name, c.values))
        .collect();
    py.detach(|| -> anyhow::Result<()> {
        let log = fmscope_ingest::RunLog::from_columns(axis, meta, cols)
            .with_context(|| format!("writing {}", path.display()))?;
        fmscope_ingest::write(&path, &[log])
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    })
    .py_err()
}

/// `fmscope simulate`: run `test` on the model (with `sensors.seed` set
/// to `seed` as `--seed` sets it); `(table, meta)`.
#[pyfunction]
#[pyo3(signature = (model, test, seed=None, duration=None, progress=None))]
fn simulate<'py>(
    py: Python<'py>,
    model: &PyModel,
    test: &str,
    seed: Option<u64>,
    duration: Option<f64>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyTuple>> {
    let mut m = model.model.clone();
    if let Some(seed) = seed {
        m = fmscope_plant::Model::from_toml_with(
            &m.to_toml(),
            &[("sensors.seed".into(), seed.to_string())],
            &[],
        )
        .with_context(|| format!("in {}", model.name))
        .py_err()?;
    }
    let progress = Progress(progress);
    let test = test.to_string();
    let log = py
        .detach(|| -> anyhow::Result<fmscope_ingest::RunLog> {
            let procedure = Procedure::parse(&test)?;
            let replay = match &procedure {
                Procedure::Replay { path } => Some(read_demand(std::path::Path::new(path))?),
                _ => None,
            };
            let sim = Simulation::new(
                &m,
                &procedure,
                RunOptions {
                    duration_s: duration,
                    replay,
                    ..Default::default()
                },
            )?;
            progress.emit("simulate", 0, sim.len(), &test);
            let n = sim.len();
            // The log `fmscope simulate` writes.
            let trace = sim.run()?;
            progress.emit("simulate", n, n, &test);
            Ok(fmscope_glue::runlog_of(trace)?)
        })
        .py_err()?;
    let meta = dict_of(py, &log.meta)?;
    let table = Bound::new(py, ArrowTable::new(log.frame))?;
    PyTuple::new(py, [table.into_any(), meta.into_any()])
}

/// The demand columns of a log, for `replay FILE`.
fn read_demand(path: &std::path::Path) -> anyhow::Result<SampledDemand> {
    let log =
        fmscope_ingest::read(path, None).with_context(|| format!("replay {}", path.display()))?;
    let get = |name: &str| log.column(name).map(<[f64]>::to_vec);
    Ok(SampledDemand {
        t_s: log.t_s().to_vec(),
        pos_deg: match get("demand_pos") {
            Some(p) => p,
            None => {
                return glue(
                    "MissingSignalError",
                    format!("replay {}: no `demand_pos` column", path.display()),
                );
            }
        },
        vel_deg_s: get("demand_vel"),
        acc_deg_s2: get("demand_acc"),
    })
}

/// `fmscope metrics --json`: the seed's measures of each log;
/// `[(name, axis, report_json, report_text)]` and the read warnings.
#[pyfunction]
#[pyo3(signature = (logs, axis=None, uut_rate=None, uut_acc=None, epsilon=None, margin=None))]
fn metrics<'py>(
    py: Python<'py>,
    logs: &Bound<'py, PyAny>,
    axis: Option<String>,
    uut_rate: Option<f64>,
    uut_acc: Option<f64>,
    epsilon: Option<f64>,
    margin: Option<f64>,
) -> PyResult<Bound<'py, PyTuple>> {
    let opts = ReportOptions {
        uut: uut_rate
            .zip(uut_acc)
            .map(|(rate_deg_s, acc_deg_s2)| UutEnvelope {
                rate_deg_s,
                acc_deg_s2,
            }),
        spec: epsilon
            .zip(margin)
            .map(|(max_orientation_error, error_margin)| SpecInputs {
                max_orientation_error,
                error_margin,
            }),
        ..ReportOptions::default()
    };
    if uut_rate.is_some() != uut_acc.is_some() || epsilon.is_some() != margin.is_some() {
        return glue(
            "OptionError",
            "give uut_rate with uut_acc, and epsilon with margin",
        )
        .py_err();
    }
    let logs = logs_in(logs).py_err()?;
    let (reports, warnings) = py
        .detach(|| -> anyhow::Result<_> {
            let mut warnings = Vec::new();
            let runs = read_runs(logs, axis.as_deref(), &mut warnings)?;
            let reports: Vec<(String, String, String)> = runs
                .iter()
                .map(|r| {
                    let signals = r.report_signals();
                    let rep = analyse_run(&signals, &opts);
                    (r.name.clone(), json_of(&rep), rep.to_string())
                })
                .collect();
            Ok((reports, warnings))
        })
        .py_err()?;
    PyTuple::new(
        py,
        [
            reports.into_pyobject(py)?.into_any(),
            warnings.into_pyobject(py)?,
        ],
    )
}

/// Opens a recording on `sink`, writes `scene`, flushes
/// (`cli/src/commands/mod.rs::record_scene`); the views that cannot be
/// drawn are returned as warnings.
pub(crate) fn record_scene(
    sink: &fmscope_viewer::Sink,
    scene: &fmscope_viewer::Scene,
) -> anyhow::Result<Vec<String>> {
    let rec = fmscope_viewer::open_scene(sink, scene)?;
    scene.record(&rec)?;
    fmscope_viewer::finish(&rec, sink)?;
    drop(rec);
    Ok(scene.warnings.clone())
}

/// `fmscope view`: the runs as a rerun recording, each model against the
/// measurement subsystem by subsystem. `save` writes an .rrd file;
/// `connect` streams to a viewer at that URL; `spawn` starts one.
/// Returns the warnings of the views that cannot be drawn.
#[pyfunction]
#[pyo3(signature = (logs, models=Vec::new(), save=None, connect=None, spawn=false, subsystems=Vec::new(), epsilon=None, margin=None, open_on=None, axis=None))]
#[allow(clippy::too_many_arguments)]
fn record<'py>(
    py: Python<'py>,
    logs: &Bound<'py, PyAny>,
    models: Vec<PyModel>,
    save: Option<PathBuf>,
    connect: Option<String>,
    spawn: bool,
    subsystems: Vec<String>,
    epsilon: Option<f64>,
    margin: Option<f64>,
    open_on: Option<String>,
    axis: Option<String>,
) -> PyResult<Vec<String>> {
    let sink = match (save, connect, spawn) {
        (Some(p), None, false) => fmscope_viewer::Sink::Save(p),
        (None, Some(u), false) => fmscope_viewer::Sink::Connect(u),
        (None, None, true) => fmscope_viewer::Sink::Spawn,
        _ => {
            return glue(
                "OptionError",
                "say one of save=PATH, connect=URL or spawn=True",
            )
            .py_err();
        }
    };
    if let fmscope_viewer::Sink::Connect(u) = &sink {
        fmscope_viewer::probe(u).py_err()?;
    }
    let subs = parse_subsystems(subsystems).py_err()?;
    let tab = match open_on.as_deref() {
        None => None,
        Some("signals") => Some(fmscope_viewer::Tab::Signals),
        Some("measures") => Some(fmscope_viewer::Tab::Measures),
        Some("documents") => Some(fmscope_viewer::Tab::Documents),
        Some(s) => match parse_subsystems(vec![s.to_string()]) {
            Ok(v) => Some(fmscope_viewer::Tab::Subsystem(v[0])),
            Err(_) => {
                return glue(
                    "OptionError",
                    format!(
                        "unknown tab `{s}`: expected compensator, valve, load, loop, signals, measures or documents"
                    ),
                )
                .py_err();
            }
        },
    };
    let logs = logs_in(logs).py_err()?;
    let inputs: Vec<fmscope_viewer::ModelInput> = models
        .iter()
        .map(|m| {
            fmscope_viewer::ModelInput::new(fmscope_viewer::entity_key(&m.name), m.model.clone())
        })
        .collect();
    py.detach(|| -> anyhow::Result<Vec<String>> {
        let mut warnings = Vec::new();
        let runs = read_runs(logs, axis.as_deref(), &mut warnings)?;
        let mut opts = fmscope_viewer::SceneOptions::default();
        if !subs.is_empty() {
            opts.subsystems = subs;
        }
        if let (Some(e), Some(m)) = (epsilon, margin) {
            opts.report.spec = Some(SpecInputs {
                max_orientation_error: e,
                error_margin: m,
            });
            opts.spec_assumed = false;
        }
        opts.first_tab = tab;
        let scene = fmscope_viewer::Scene::compute(&runs, &inputs, &opts);
        warnings.extend(record_scene(&sink, &scene)?);
        Ok(warnings)
    })
    .py_err()
}

/// The valve's stiction over runs (`fmscope_analysis::trend`):
/// each run's estimate on the reference `model` (`valve_stiction` added
/// if it lacks it), then the robust trend of one table and axis ordered by
/// `started_at`, its change points, alert and forecast. Runs of another
/// table or axis than the first run's (or than `table`/`axis` given) are
/// refused, naming them. `(json, warnings)`.
#[pyfunction]
#[pyo3(signature = (model, logs, threshold=None, table=None, axis=None, progress=None))]
fn trend<'py>(
    py: Python<'py>,
    model: &PyModel,
    logs: &Bound<'py, PyAny>,
    threshold: Option<f64>,
    table: Option<String>,
    axis: Option<String>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyTuple>> {
    use fmscope_analysis::stiction_estimate::{EstimateOptions, estimate_runs};
    use fmscope_analysis::trend::{TrendOptions, trend};
    let logs = logs_in(logs).py_err()?;
    let m = model.model.clone();
    let progress = Progress(progress);
    let (json, warnings) = py
        .detach(|| -> anyhow::Result<_> {
            let mut warnings = Vec::new();
            let runs = read_runs_meta(logs, axis.as_deref(), &mut warnings)?;
            if runs.is_empty() {
                return glue("UnusableRunsError", "no log given");
            }
            let key = |meta: &BTreeMap<String, String>, k: &str| {
                meta.get(k).cloned().unwrap_or_default()
            };
            let table = table.unwrap_or_else(|| key(&runs[0].1, "table"));
            let axis = axis.unwrap_or_else(|| key(&runs[0].1, "axis"));
            let other: Vec<String> = runs
                .iter()
                .filter(|(_, meta)| key(meta, "table") != table || key(meta, "axis") != axis)
                .map(|(r, meta)| {
                    format!("{} (table `{}`, axis `{}`)", r.name, key(meta, "table"), key(meta, "axis"))
                })
                .collect();
            if !other.is_empty() {
                return glue(
                    "TrendError",
                    format!(
                        "a trend is of one table and axis (`{table}`, `{axis}`); these logs are of another: {}",
                        other.join(", ")
                    ),
                );
            }
            let inputs: Vec<(RunData, String)> = runs
                .into_iter()
                .map(|(r, meta)| {
                    let at = key(&meta, "started_at");
                    (r, at)
                })
                .collect();
            progress.emit("estimate", 0, inputs.len(), "stiction per run");
            let est = estimate_runs(&inputs, &m, &EstimateOptions::default())?;
            progress.emit("estimate", inputs.len(), inputs.len(), "stiction per run");
            let opts = TrendOptions {
                threshold: threshold.unwrap_or(fmscope_analysis::trend::DEFAULT_THRESHOLD),
                ..TrendOptions::default()
            };
            let tr = trend(&table, &axis, &est, &opts)?;
            Ok((json_of(&tr), warnings))
        })
        .py_err()?;
    PyTuple::new(
        py,
        [
            json.into_pyobject(py)?.into_any(),
            warnings.into_pyobject(py)?,
        ],
    )
}

/// The names of the effect catalogue and of the controller structures.
#[pyfunction]
fn catalogue() -> (Vec<&'static str>, Vec<&'static str>) {
    (
        fmscope_plant::EFFECT_NAMES.to_vec(),
        fmscope_plant::STRUCTURE_NAMES.to_vec(),
    )
}

#[pymodule]
fn _fmscope(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add_class::<ArrowTable>()?;
    m.add_function(wrap_pyfunction!(read_log, m)?)?;
    m.add_function(wrap_pyfunction!(write_log, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(checking::validate, m)?)?;
    m.add_function(wrap_pyfunction!(checking::fit, m)?)?;
    m.add("diagnose", wrap_pyfunction!(checking::diagnose_, m)?)?;
    m.add_function(wrap_pyfunction!(record, m)?)?;
    m.add_function(wrap_pyfunction!(checking::predict, m)?)?;
    m.add_function(wrap_pyfunction!(trend, m)?)?;
    m.add_function(wrap_pyfunction!(catalogue, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
