//! `fmscope fit --model M.toml LOG... --out FITTED.toml`: fit the model's
//! free parameters (`[[fit.free]]`) subsystem by subsystem, each from its
//! own measured inputs, and write the fitted model.

use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::checking::fit::{FitOptions, FitResult, SUBSYSTEMS, Subsystem};
use indicatif::{ProgressBar, ProgressStyle};

use super::{ModelArgs, read_runs};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Logs to fit on (.csv, .parquet, .mcap).
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Where to write the fitted model (TOML).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Subsystems to fit, in order (default: compensator, valve, load; add
    /// `loop` to refine everything on the whole loop last).
    #[arg(long = "subsystem", value_name = "S", value_parser = parse_subsystem)]
    pub subsystems: Vec<Subsystem>,
    /// The axis to read in files holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Most Levenberg–Marquardt iterations per subsystem.
    #[arg(long, default_value_t = 30)]
    pub max_iterations: usize,
    /// Print the fit results as JSON.
    #[arg(long)]
    pub json: bool,
    /// Switch on an effect of the catalogue and fit its parameters too
    /// (repeatable): `orifice_nonlinearity`, `valve_stiction`,
    /// `load_friction`, `internal_leakage`, `valve_null_bias`,
    /// `transport_delay`, `structural_resonance`, `pressure_sensor_lag`.
    #[arg(long = "add", value_name = "EFFECT")]
    pub add: Vec<String>,
}

pub fn parse_subsystem(s: &str) -> Result<Subsystem, String> {
    SUBSYSTEMS
        .into_iter()
        .find(|x| x.name() == s)
        .ok_or_else(|| {
            format!("unknown subsystem `{s}`: expected compensator, valve, load or loop")
        })
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut model = a.model.load()?;
    for effect in &a.add {
        model = fmscope_analysis::checking::fit::add_effect_for_fit(&model, effect)?;
    }
    if model.fit.free.is_empty() {
        anyhow::bail!(
            "the model marks no parameter as free: add [[fit.free]] tables with path, min and max (see README)"
        );
    }
    let runs = read_runs(&a.logs, a.axis.as_deref())?;
    let subsystems = if a.subsystems.is_empty() {
        vec![Subsystem::Compensator, Subsystem::Valve, Subsystem::Load]
    } else {
        a.subsystems.clone()
    };
    let opts = FitOptions {
        max_iterations: a.max_iterations,
        ..FitOptions::default()
    };
    // The fit loop the service's fit jobs run too.
    let bar = ProgressBar::new(opts.max_iterations as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    let fitted = fmscope_glue::fit_model(
        &model,
        &runs,
        &subsystems,
        &a.add,
        &opts,
        &mut |_, p: fmscope_analysis::checking::fit::Progress| {
            bar.set_prefix(p.subsystem.name());
            bar.set_position(p.iteration as u64);
            bar.set_message(format!("cost {:.4e}", p.cost));
        },
    );
    bar.finish_and_clear();
    let fitted = fitted.map_err(|e| anyhow::anyhow!("{e:#}; {} not written", a.out.display()))?;
    for (sub, why) in &fitted.skipped {
        eprintln!("{}: {why}", sub.name());
    }
    let (model, results): (_, Vec<FitResult>) = (fitted.model, fitted.results);
    std::fs::write(
        &a.out,
        format!(
            "# fitted by fmscope fit from {}\n{}",
            a.logs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            model.to_toml()
        ),
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    for r in &results {
        println!(
            "{}: cost {:.4e} -> {:.4e} in {} iterations, {:.2} s, on {} run(s){}",
            r.subsystem.name(),
            r.cost_start,
            r.cost_end,
            r.iterations,
            r.seconds,
            r.runs.len(),
            if r.converged { "" } else { " (NOT converged)" }
        );
        for p in &r.params {
            println!(
                "  {:<44} {:>12.5e} -> {:>12.5e} ± {:.1e}   [{:.3e}, {:.3e}]{}",
                p.path,
                p.start,
                p.value,
                p.std_error,
                p.min,
                p.max,
                bound_note(p)
            );
        }
        for (run, why) in &r.skipped {
            println!("  skipped {run}: {why}");
        }
        for w in &r.warnings {
            println!("  warning: {w}");
        }
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

/// `  AT ITS UPPER BOUND (95 %: [a, b])` for a parameter at a bound of its
/// box, nothing otherwise: its ± is then not a two-sided error.
pub fn bound_note(p: &fmscope_analysis::checking::fit::ParamEstimate) -> String {
    p.at_bound.map_or(String::new(), |b| {
        format!(
            "  AT ITS {} BOUND (95 %: [{:.3e}, {:.3e}])",
            b.name().to_uppercase(),
            p.interval_95[0],
            p.interval_95[1]
        )
    })
}
