//! `fmscope replay LOG [--model M.toml]... [--speed X] --connect [URL]`:
//! streams a logged run to a viewer at its recorded pace (or X times it),
//! each model's simulation alongside.

use std::path::PathBuf;

use fmscope_viewer::{Scene, Sink};

use super::{SinkArgs, model_input, read_runs, sink_line};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The log to replay (.csv, .parquet, .mcap).
    #[arg(value_name = "LOG")]
    pub log: PathBuf,
    /// Model files simulated alongside (repeatable).
    #[arg(long = "model", value_name = "M.toml")]
    pub models: Vec<PathBuf>,
    /// Times the recorded pace (default 1: real time).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// The axis to read in files holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Default: --connect to the viewer at rerun+http://127.0.0.1:9876/proxy.
    #[command(flatten)]
    pub sink: SinkArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.speed.is_nan() || a.speed <= 0.0 {
        anyhow::bail!("--speed {}: expected a factor > 0 (1 = real time)", a.speed);
    }
    let sink = a
        .sink
        .chosen()
        .unwrap_or(Sink::Connect(fmscope_viewer::DEFAULT_URL.into()));
    if let Sink::Connect(u) = &sink {
        fmscope_viewer::probe(u)?;
    }
    let models = a
        .models
        .iter()
        .map(|p| model_input(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let runs = read_runs(std::slice::from_ref(&a.log), a.axis.as_deref())?;
    let scene = Scene::compute(&runs, &models, &super::view::scene_options(&[], None, None));
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    // Probe and open before the replay starts: no viewer, no wait.
    let rec = fmscope_viewer::open_scene(&sink, &scene)?;
    let span = runs[0].t.last().copied().unwrap_or(0.0) - runs[0].t[0];
    eprintln!(
        "replaying {} ({span:.1} s of run) at {}× the recorded pace",
        a.log.display(),
        a.speed
    );
    let took = fmscope_viewer::stream::replay(&rec, &scene, a.speed, |_, _| {})?;
    fmscope_viewer::finish(&rec, &sink)?;
    drop(rec);
    println!("{}", sink_line(&sink, took.as_secs_f64()));
    Ok(())
}
