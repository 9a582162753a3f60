//! One module per subcommand, plus the model options they share.

pub mod demo;
pub mod diagnose;
pub mod fit;
pub mod inspect;
pub mod log;
pub mod metrics;
pub mod model;
pub mod simulate;
pub mod validate;

use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::report::RunSignals;
use fmscope_plant::Model;

/// The analysis inputs of a log: its columns by their log-format names.
pub fn signals_of(log: &ingest::RunLog) -> RunSignals<'_> {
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

/// A log as the fit sees it: every signal by name, and its `test` metadata.
pub fn run_data_of(log: &ingest::RunLog, name: &str) -> fmscope_analysis::fit::RunData {
    let mut signals = std::collections::BTreeMap::new();
    for s in log.signals() {
        if s != "t"
            && let Some(c) = log.column(&s)
        {
            signals.insert(s.clone(), c.to_vec());
        }
    }
    fmscope_analysis::fit::RunData {
        name: name.to_string(),
        test: log.meta.get("test").cloned().unwrap_or_default(),
        t: log.t_s().to_vec(),
        signals,
    }
}

/// Read logs for a fit or a validation, each named by its file.
pub fn read_runs(
    paths: &[PathBuf],
    axis: Option<&str>,
) -> anyhow::Result<Vec<fmscope_analysis::fit::RunData>> {
    paths
        .iter()
        .map(|p| {
            let log = ingest::read(p, axis).with_context(|| format!("reading {}", p.display()))?;
            for w in &log.warnings {
                eprintln!("warning: {}: {w}", p.display());
            }
            Ok(run_data_of(&log, &p.display().to_string()))
        })
        .collect()
}

/// How a command gets its model: a file or the default, then overrides.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ModelArgs {
    /// Model file (TOML); default: the documented default axis.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Controller structure of the default model: displacement,
    /// displacement_pressure, pressure_rate or pressure_rate_ff.
    #[arg(long, value_name = "S", conflicts_with = "model")]
    pub structure: Option<String>,
    /// Switch an effect on with its default parameters (repeatable).
    #[arg(long = "effect", value_name = "NAME")]
    pub effects: Vec<String>,
    /// Override one parameter by its dotted path, e.g. load.inertia_kg_m2=2 (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub sets: Vec<String>,
    /// Seed of the sensor noise.
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ModelArgs {
    /// The model these arguments describe, validated.
    pub fn load(&self) -> anyhow::Result<Model> {
        let text = match (&self.model, &self.structure) {
            (Some(path), _) => std::fs::read_to_string(path)
                .with_context(|| format!("reading model file {}", path.display()))?,
            (None, Some(s)) => Model::default_with(s, &["orifice_nonlinearity"])?.to_toml(),
            (None, None) => Model::default_axis().to_toml(),
        };
        let mut sets = Vec::new();
        for s in &self.sets {
            let (path, value) = s
                .split_once('=')
                .with_context(|| format!("--set {s}: expected PATH=VALUE"))?;
            sets.push((path.trim().to_string(), value.trim().to_string()));
        }
        if let Some(seed) = self.seed {
            sets.push(("sensors.seed".into(), seed.to_string()));
        }
        let what = self
            .model
            .as_ref()
            .map_or("the default model".to_string(), |p| p.display().to_string());
        Model::from_toml_with(&text, &sets, &self.effects).with_context(|| format!("in {what}"))
    }
}
