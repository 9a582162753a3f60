//! One module per subcommand, plus the model options they share.

pub mod demo;
pub mod diagnose;
pub mod fit;
pub mod inspect;
pub mod log;
pub mod metrics;
pub mod mjcf;
pub mod model;
pub mod replay;
pub mod serve;
pub mod simulate;
pub mod trend;
pub mod validate;
pub mod view;

use std::path::PathBuf;

use anyhow::Context;
use fmscope_plant::Model;

// The glue the service and the Python binding share, so that all give the
// same numbers.
pub use fmscope_glue::{run_data_of, signals_of};

/// Read logs for a fit or a validation, each named by its file.
pub fn read_runs(
    paths: &[PathBuf],
    axis: Option<&str>,
) -> anyhow::Result<Vec<fmscope_analysis::checking::fit::RunData>> {
    paths
        .iter()
        .map(|p| {
            let log = fmscope_ingest::read(p, axis)
                .with_context(|| format!("reading {}", p.display()))?;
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

/// Where a recording goes: `--save OUT.rrd` (the default, with a name the
/// command chooses), `--connect [URL]` to a running viewer, or `--spawn`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SinkArgs {
    /// Write the recording to this .rrd file; open it with `rerun FILE.rrd`.
    #[arg(long, value_name = "OUT.rrd", conflicts_with_all = ["connect", "spawn"])]
    pub save: Option<PathBuf>,
    /// Stream to a running rerun viewer (default URL rerun+http://127.0.0.1:9876/proxy,
    /// where `rerun` listens); fails at once when nothing listens there.
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = fmscope_viewer::DEFAULT_URL,
        conflicts_with = "spawn"
    )]
    pub connect: Option<String>,
    /// Start a rerun viewer (`rerun` on PATH, e.g. from `pip install rerun-sdk==0.36.3`) and stream to it.
    #[arg(long)]
    pub spawn: bool,
}

impl SinkArgs {
    /// The sink asked for, or `None` when none was.
    pub fn chosen(&self) -> Option<fmscope_viewer::Sink> {
        if let Some(p) = &self.save {
            Some(fmscope_viewer::Sink::Save(p.clone()))
        } else if let Some(u) = &self.connect {
            Some(fmscope_viewer::Sink::Connect(u.clone()))
        } else if self.spawn {
            Some(fmscope_viewer::Sink::Spawn)
        } else {
            None
        }
    }

    /// Fails at once when `--connect` names an address where no viewer
    /// listens: before reading logs or simulating anything.
    pub fn probe(&self) -> anyhow::Result<()> {
        if let Some(u) = &self.connect {
            fmscope_viewer::probe(u)?;
        }
        Ok(())
    }

    /// The sink asked for, else saving to `default`.
    pub fn or_save(&self, default: PathBuf) -> fmscope_viewer::Sink {
        self.chosen().unwrap_or(fmscope_viewer::Sink::Save(default))
    }
}

/// Opens a recording on `sink`, writes `scene` and flushes: the warnings
/// of views that cannot be drawn go to stderr; returns where it went (for
/// a file its size and how to open it), in words.
pub fn record_scene(
    sink: &fmscope_viewer::Sink,
    scene: &fmscope_viewer::Scene,
) -> anyhow::Result<String> {
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let started = std::time::Instant::now();
    let rec = fmscope_viewer::open_scene(sink, scene)?;
    scene.record(&rec)?;
    fmscope_viewer::finish(&rec, sink)?;
    drop(rec);
    Ok(sink_line(sink, started.elapsed().as_secs_f64()))
}

/// Where a recording went, in words.
pub fn sink_line(sink: &fmscope_viewer::Sink, seconds: f64) -> String {
    match sink {
        fmscope_viewer::Sink::Save(p) => {
            let mb = std::fs::metadata(p).map_or(0.0, |m| m.len() as f64 / 1e6);
            format!(
                "wrote {} ({mb:.1} MB in {seconds:.2} s); open it with:\n  rerun {}",
                p.display(),
                p.display()
            )
        }
        fmscope_viewer::Sink::Connect(u) => format!("sent to the viewer at {u} in {seconds:.2} s"),
        fmscope_viewer::Sink::Spawn => format!("sent to the spawned viewer in {seconds:.2} s"),
    }
}

/// A model file, checked, under the label of its file stem.
pub fn model_input(path: &std::path::Path) -> anyhow::Result<fmscope_viewer::ModelInput> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading model file {}", path.display()))?;
    let model =
        Model::from_toml_with(&text, &[], &[]).with_context(|| format!("in {}", path.display()))?;
    Ok(fmscope_viewer::ModelInput::new(
        fmscope_viewer::entity_key(&path.display().to_string()),
        model,
    ))
}

/// `OUT.rrd` in the current folder, named after the first log.
pub fn default_rrd(first_log: &std::path::Path) -> PathBuf {
    PathBuf::from(format!(
        "{}.rrd",
        fmscope_viewer::entity_key(&first_log.display().to_string())
    ))
}
