//! `fmscope view LOG... [--model M.toml]... [--save OUT.rrd | --connect [URL] | --spawn]`:
//! the runs as a rerun recording: measured signals, each model's
//! simulation of every subsystem overlaid on the measurement, residuals,
//! where each model fails, and the seed's measures. Several models are
//! drawn side by side (before and after).

use std::path::PathBuf;

use fmscope_analysis::checking::fit::Subsystem;
use fmscope_analysis::measures::frf::SpecInputs;
use fmscope_viewer::{Scene, SceneOptions, Tab};

use super::{SinkArgs, default_rrd, model_input, read_runs, record_scene};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Logs to show (.csv, .parquet, .mcap).
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Model files to compare with the logs (repeatable: side by side,
    /// e.g. the baseline and the model with an effect added).
    #[arg(long = "model", value_name = "M.toml")]
    pub models: Vec<PathBuf>,
    /// Subsystems to simulate (default: all four).
    #[arg(long = "subsystem", value_name = "S", value_parser = super::fit::parse_subsystem)]
    pub subsystems: Vec<Subsystem>,
    /// The axis to read in files holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Maximum orientation error ε for the Fig. 24 band, a fraction of the
    /// demanded amplitude (default 0.1, assumed and said so).
    #[arg(long, value_name = "FRACTION", requires = "margin")]
    pub epsilon: Option<f64>,
    /// Error margin Δε, same unit (default 0.07).
    #[arg(long, value_name = "FRACTION", requires = "epsilon")]
    pub margin: Option<f64>,
    /// The tab the recording opens on: a subsystem (compensator, valve,
    /// load, loop), signals, measures or documents (default: the first
    /// subsystem when a model is given, else the signals).
    #[arg(long, value_name = "TAB", value_parser = parse_tab)]
    pub open_on: Option<Tab>,
    #[command(flatten)]
    pub sink: SinkArgs,
}

/// A tab by name.
pub fn parse_tab(s: &str) -> Result<Tab, String> {
    Ok(match s {
        "signals" => Tab::Signals,
        "measures" => Tab::Measures,
        "documents" => Tab::Documents,
        _ => Tab::Subsystem(super::fit::parse_subsystem(s).map_err(|_| {
            format!("unknown tab `{s}`: expected compensator, valve, load, loop, signals, measures or documents")
        })?),
    })
}

/// The scene options of `--subsystem`, `--epsilon` and `--margin`.
pub fn scene_options(
    subsystems: &[Subsystem],
    epsilon: Option<f64>,
    margin: Option<f64>,
) -> SceneOptions {
    let mut o = SceneOptions::default();
    if !subsystems.is_empty() {
        o.subsystems = subsystems.to_vec();
    }
    if let (Some(e), Some(m)) = (epsilon, margin) {
        o.report.spec = Some(SpecInputs {
            max_orientation_error: e,
            error_margin: m,
        });
        o.spec_assumed = false;
    }
    o
}

pub fn run(a: Args) -> anyhow::Result<()> {
    a.sink.probe()?;
    let models = a
        .models
        .iter()
        .map(|p| model_input(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let runs = read_runs(&a.logs, a.axis.as_deref())?;
    let mut opts = scene_options(&a.subsystems, a.epsilon, a.margin);
    opts.first_tab = a.open_on;
    let sink = a.sink.or_save(default_rrd(&a.logs[0]));
    let scene = Scene::compute(&runs, &models, &opts);
    println!("{}", record_scene(&sink, &scene)?);
    Ok(())
}
