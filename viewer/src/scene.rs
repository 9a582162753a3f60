//! [`Scene`]: what a recording shows, computed without rerun, then written.

use fmscope_analysis::AnalysisError;
use fmscope_analysis::checking::fit::{RunData, SUBSYSTEMS, Subsystem};
use fmscope_analysis::checking::model_check::{axis_speed_deg_s, check_run_at_speed};
use fmscope_analysis::checking::validate::{SubsystemValidation, ValidateOptions};
use fmscope_analysis::measures::frf::SpecInputs;
use fmscope_analysis::measures::report::{ReportOptions, RunReport, RunSignals, analyse_run};
use fmscope_analysis::metric::Metric;
use fmscope_plant::Model;

use crate::paths;

/// A model to compare with the runs, under the label the recording shows.
#[derive(Debug, Clone)]
pub struct ModelInput {
    /// Short name (`baseline`, `+valve_stiction`, a file stem): the legend
    /// and the entity-path part.
    pub label: String,
    pub model: Model,
}

impl ModelInput {
    pub fn new(label: impl Into<String>, model: Model) -> Self {
        ModelInput {
            label: label.into(),
            model,
        }
    }
}

/// What to compute. Every field's default is in its doc.
#[derive(Debug, Clone)]
pub struct SceneOptions {
    /// Subsystems to simulate (default: all four).
    pub subsystems: Vec<Subsystem>,
    /// Residual tests and regime labels (default: the analysis defaults).
    pub validate: ValidateOptions,
    /// The seed's measures (default: the analysis defaults, with the
    /// Fig. 24 specification at ε = 0.1, Δε = 0.07, 70 % of ε, the middle
    /// of the seed's 60–80 %: α = 0.03).
    pub report: ReportOptions,
    /// Whether `report.spec` is that assumed default (the measures then say
    /// so, and how to give the table's own).
    pub spec_assumed: bool,
    /// The tab the recording opens on (default: the first subsystem
    /// simulated when models are given, else the signals).
    pub first_tab: Option<Tab>,
    /// Compute the seed's measures of each run (default true).
    pub measures: bool,
}

/// A tab of the recording's layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// A subsystem: demand, measurement and models, residuals, failure lane.
    Subsystem(Subsystem),
    /// The measured signals.
    Signals,
    /// The seed's measures and the Bode plot.
    Measures,
    /// Models, fit and diagnosis.
    Documents,
}

/// The Fig. 24 specification the viewer assumes when none is given.
pub const ASSUMED_SPEC: SpecInputs = SpecInputs {
    max_orientation_error: 0.1,
    error_margin: 0.07,
};

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            subsystems: SUBSYSTEMS.to_vec(),
            validate: ValidateOptions::default(),
            report: ReportOptions {
                spec: Some(ASSUMED_SPEC),
                ..ReportOptions::default()
            },
            spec_assumed: true,
            first_tab: None,
            measures: true,
        }
    }
}

/// The measurement a subsystem's output is compared with.
#[derive(Debug, Clone, PartialEq)]
pub enum Measured {
    /// The run's own column of that name (drawn from `signals/<name>`).
    Signal(&'static str),
    /// Derived from the log (the load's rate: the zero-phase derivative of
    /// `pos`), drawn from `<output>/measured`.
    Derived(Vec<f64>),
}

/// One model's simulation of one output.
#[derive(Debug, Clone)]
pub struct ModelTrace {
    pub label: String,
    /// Index of the model in [`Scene::models`] (its colour).
    pub model_index: usize,
    /// Simulated from the run's measured inputs.
    pub predicted: Vec<f64>,
    /// Measured − simulated.
    pub residual: Vec<f64>,
    /// The residual tests and the out-of-band intervals, or why not.
    pub validation: std::result::Result<SubsystemValidation, String>,
}

/// One output of a subsystem (`dp`, `rate`, `drive`, `dp_demand`, `pos`).
#[derive(Debug, Clone)]
pub struct OutputScene {
    pub signal: &'static str,
    pub measured: Measured,
    pub models: Vec<ModelTrace>,
}

/// One subsystem on one run.
#[derive(Debug, Clone)]
pub struct SubsystemScene {
    pub sub: Subsystem,
    pub outputs: Vec<OutputScene>,
    /// Models that could not drive it on this run, with the reason (a
    /// missing signal names it).
    pub unavailable: Vec<(String, String)>,
}

/// One run with everything computed on it.
#[derive(Debug, Clone)]
pub struct RunScene<'a> {
    /// Entity-path part (from the run's name).
    pub key: String,
    pub data: &'a RunData,
    /// The seed's measures.
    pub report: Option<RunReport>,
    pub subsystems: Vec<SubsystemScene>,
    /// Log-format signals this run lacks that some view draws.
    pub missing_signals: Vec<&'static str>,
}

/// Markdown documents shown beside the runs.
#[derive(Debug, Clone, Default)]
pub struct Documents {
    /// The fit table ([`crate::docs::fit_table`]).
    pub fit: Option<String>,
    /// The diagnosis ranking ([`crate::docs::diagnosis`]).
    pub diagnosis: Option<String>,
}

/// What the recording says of a model: its label, controller structure,
/// effects and the runs it was fitted on.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSummary {
    pub label: String,
    pub structure: String,
    pub effects: Vec<String>,
    pub fitted_on: Vec<String>,
    /// A hash of the model's file (its TOML), 16 hex digits: two
    /// recordings of the same label name the same model only when equal.
    pub file_hash: String,
}

impl ModelSummary {
    pub fn of(label: &str, model: &Model) -> Self {
        ModelSummary {
            label: label.to_string(),
            structure: model.controller.structure.name().to_string(),
            effects: model.effects.iter().map(|e| e.name().to_string()).collect(),
            fitted_on: model.fit.fitted_on.clone(),
            file_hash: {
                let mut h = crate::identity::Hasher::new();
                h.text(&model.to_toml());
                format!("{:016x}", h.finish())
            },
        }
    }
}

/// Everything a recording shows.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    pub runs: Vec<RunScene<'a>>,
    /// Model labels, in the order given (made unique).
    pub models: Vec<String>,
    /// Each model's structure, effects and the runs it was fitted on, by
    /// label, in the order of `models`.
    pub model_summaries: Vec<ModelSummary>,
    pub documents: Documents,
    /// Peak acceleration Amax over all runs [deg/s²] and the run it came
    /// from, for the Eq. 2 limit of runs without their own peak-rate step.
    pub peak_acc: Option<(f64, String)>,
    pub options: SceneOptions,
    /// Everything a view cannot show, in words (also in the recording).
    pub warnings: Vec<String>,
}

/// Signals the views draw, by log-format name (`docs/log-format.md`).
pub(crate) const VIEW_SIGNALS: [&str; 8] = [
    "demand_pos",
    "command_pos",
    "pos",
    "vel",
    "dp",
    "dp_demand",
    "drive",
    "command_vel",
];

fn signals_of(r: &RunData) -> RunSignals<'_> {
    r.report_signals()
}

fn unique_labels(models: &[ModelInput]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for m in models {
        let base = paths::entity_key(&m.label);
        let mut l = base.clone();
        let mut k = 2;
        while out.contains(&l) {
            l = format!("{base}_{k}");
            k += 1;
        }
        out.push(l);
    }
    out
}

/// Per model: per run, per subsystem, the outputs or the reason.
type ModelResults = Vec<Vec<std::result::Result<Vec<(OutputScene, ModelTrace)>, String>>>;

fn simulate(
    model: &Model,
    label: &str,
    index: usize,
    runs: &[RunData],
    opts: &SceneOptions,
) -> ModelResults {
    // The load's speeds labelled alike in every run, as `check_model` does.
    let speed = axis_speed_deg_s(model, runs);
    runs.iter()
        .map(|run| {
            opts.subsystems
                .iter()
                .map(|&sub| {
                    let checked = check_run_at_speed(model, sub, run, speed, &opts.validate)
                        .map_err(|e| {
                            match e {
                                // Say what the subsystem needs when a signal is missing.
                                AnalysisError::MissingChannel { .. } => format!(
                                    "{e} (the {} subsystem needs {})",
                                    sub.name(),
                                    sub.required().join(", ")
                                ),
                                e => e.to_string(),
                            }
                        })?;
                    Ok(checked
                        .into_iter()
                        .map(|(p, v)| {
                            let residual: Vec<f64> = p
                                .measured
                                .iter()
                                .zip(&p.predicted)
                                .map(|(y, yh)| y - yh)
                                .collect();
                            let measured = match run.get(p.signal) {
                                Some(col) if col == p.measured.as_slice() => {
                                    Measured::Signal(p.signal)
                                }
                                _ => Measured::Derived(p.measured),
                            };
                            (
                                OutputScene {
                                    signal: p.signal,
                                    measured,
                                    models: Vec::new(),
                                },
                                ModelTrace {
                                    label: label.to_string(),
                                    model_index: index,
                                    predicted: p.predicted,
                                    residual,
                                    validation: v.map_err(|e| e.to_string()),
                                },
                            )
                        })
                        .collect())
                })
                .collect()
        })
        .collect()
}

impl<'a> Scene<'a> {
    /// Simulates every subsystem of every model on every run from the
    /// run's measured inputs (the models in parallel), validates each
    /// output, and computes the seed's measures. Never fails: whatever
    /// cannot be computed is in [`Scene::warnings`] and in the recording.
    pub fn compute(runs: &'a [RunData], models: &[ModelInput], opts: &SceneOptions) -> Self {
        let labels = unique_labels(models);
        let results: Vec<ModelResults> = std::thread::scope(|s| {
            let handles: Vec<_> = models
                .iter()
                .zip(&labels)
                .enumerate()
                .map(|(i, (m, l))| s.spawn(move || simulate(&m.model, l, i, runs, opts)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a model's simulation panicked"))
                .collect()
        });
        let mut warnings = Vec::new();
        let mut keys: Vec<String> = Vec::new();
        let mut scenes = Vec::new();
        for (ri, run) in runs.iter().enumerate() {
            let base = paths::entity_key(&run.name);
            let mut key = base.clone();
            let mut k = 2;
            while keys.contains(&key) {
                key = format!("{base}_{k}");
                k += 1;
            }
            keys.push(key.clone());
            let mut subsystems = Vec::new();
            for (si, &sub) in opts.subsystems.iter().enumerate() {
                let mut ss = SubsystemScene {
                    sub,
                    outputs: Vec::new(),
                    unavailable: Vec::new(),
                };
                for (mi, res) in results.iter().enumerate() {
                    match &res[ri][si] {
                        Ok(outs) => {
                            for (o, tr) in outs {
                                match ss.outputs.iter_mut().find(|x| x.signal == o.signal) {
                                    Some(x) => x.models.push(tr.clone()),
                                    None => {
                                        let mut o = o.clone();
                                        o.models.push(tr.clone());
                                        ss.outputs.push(o);
                                    }
                                }
                            }
                        }
                        Err(why) => {
                            warnings.push(format!(
                                "run {}: the {} view of model {} is empty: {why}",
                                run.name,
                                sub.name(),
                                labels[mi],
                            ));
                            ss.unavailable.push((labels[mi].clone(), why.clone()));
                        }
                    }
                }
                subsystems.push(ss);
            }
            let missing_signals: Vec<&'static str> = VIEW_SIGNALS
                .iter()
                .copied()
                .filter(|s| run.get(s).is_none())
                .collect();
            let report = opts
                .measures
                .then(|| analyse_run(&signals_of(run), &opts.report));
            scenes.push(RunScene {
                key,
                data: run,
                report,
                subsystems,
                missing_signals,
            });
        }
        let peak_acc = scenes
            .iter()
            .filter_map(|r| {
                r.report
                    .as_ref()
                    .and_then(|rep| rep.peak_acc_deg_s2.get())
                    .map(|a| (a, r.data.name.clone()))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        let model_summaries = models
            .iter()
            .zip(&labels)
            .map(|(m, l)| ModelSummary::of(l, &m.model))
            .collect();
        Scene {
            runs: scenes,
            models: labels,
            model_summaries,
            documents: Documents::default(),
            peak_acc,
            options: opts.clone(),
            warnings,
        }
    }

    /// Adds the fit table and the diagnosis documents.
    pub fn with_documents(mut self, documents: Documents) -> Self {
        self.documents = documents;
        self
    }
}

/// How far a failing interval lifts its lane.
pub(crate) const LANE_HIGH: f64 = 0.8;

/// The measurement's colour: a mid grey, readable on the viewer's light
/// and dark themes alike.
pub(crate) const MEASURED: [u8; 3] = [115, 115, 115];

/// Model colours, by index (cycled).
pub(crate) const MODEL_COLORS: [[u8; 3]; 5] = [
    [66, 146, 245],
    [255, 150, 30],
    [70, 190, 100],
    [235, 80, 70],
    [180, 110, 230],
];

pub(crate) fn model_color(i: usize) -> [u8; 3] {
    MODEL_COLORS[i % MODEL_COLORS.len()]
}

/// Rows of a metric for a document: the value formatted, or "n/a (why)".
pub(crate) fn fmt_metric(m: &Metric<f64>, f: impl Fn(f64) -> String) -> String {
    match m {
        Metric::Value(v) => f(*v),
        Metric::Unavailable(why) => format!("n/a ({why})"),
    }
}
