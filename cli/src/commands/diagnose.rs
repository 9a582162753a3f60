//! `fmscope diagnose --model M.toml LOG... [--json]`: which effect of the
//! catalogue is the model missing? Each candidate is added, refitted on the
//! runs the model was fitted on and scored on the others (see
//! `fmscope_analysis::checking::diagnose`).

use std::path::PathBuf;

use fmscope_analysis::checking::diagnose::{Diagnosis, Iterated, diagnose, diagnose_iterate};
use fmscope_analysis::checking::fit::{FitOptions, RunData};
use indicatif::{ProgressBar, ProgressStyle};

use super::{ModelArgs, read_runs};

/// Records the diagnosis (`fmscope_glue::diagnosis_scene`, as the
/// service's diagnose jobs do) on `sink`.
pub fn record_diagnosis(
    sink: &fmscope_viewer::Sink,
    model: &fmscope_plant::Model,
    fit_runs: &[RunData],
    held: &[RunData],
    d: &Diagnosis,
    fit: &FitOptions,
) -> anyhow::Result<()> {
    let scene = fmscope_glue::diagnosis_scene(model, fit_runs, held, d, fit)?;
    eprintln!("{}", super::record_scene(sink, &scene)?);
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Logs (.csv, .parquet, .mcap). Those the model names in
    /// `fit.fitted_on` are fitted on and the others held out; when that
    /// does not split them, every second log is held out.
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Logs to hold out (score on), overriding the split above: one or
    /// more after the flag (`--held-out a.csv b.csv`), or the flag repeated.
    #[arg(long = "held-out", value_name = "LOG", num_args = 1..)]
    pub held_out: Vec<PathBuf>,
    /// Two or more effects missing: add the first-ranked counting effect,
    /// refit, and diagnose again until none counts (JSON: `{verdict, added,
    /// iterations}`).
    #[arg(long)]
    pub iterate: bool,
    /// Most rounds of `--iterate`.
    #[arg(long, default_value_t = 4, requires = "iterate")]
    pub max_rounds: usize,
    /// Try only these effects (repeatable; default: every effect of the
    /// catalogue the model lacks).
    #[arg(long = "candidate", value_name = "EFFECT")]
    pub candidates: Vec<String>,
    /// The axis to read in files holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Most Levenberg–Marquardt iterations per candidate.
    #[arg(long, default_value_t = 30)]
    pub max_iterations: usize,
    /// Least held-out error reduction for an effect to count [%]. A true
    /// effect cuts its subsystem's error by half or more; a spurious one on
    /// a clean table by a few %.
    #[arg(long, default_value_t = 20.0)]
    pub min_reduction_pct: f64,
    /// %-points by which the first counting effect must beat the next one
    /// of its subsystem; closer, the verdict is `undecided` (the runs
    /// cannot tell the two apart).
    #[arg(long, default_value_t = 5.0)]
    pub min_margin_pct: f64,
    /// Held-out error beyond the noise (a share of the output's spread)
    /// above which a subsystem fails: `adequate` needs all four subsystems
    /// scored and at most this (0.05: a fit of about 95 % beyond the noise).
    #[arg(long, default_value_t = 0.05)]
    pub max_adequate_error: f64,
    /// Never leave a fitting run out. By default, when a subsystem fails,
    /// no effect counts and one fitting run outweighs all the others in
    /// the baseline's fit, that run is left out, the subsystem's baseline
    /// refitted on the others and the diagnosis made again; its verdict
    /// stands only if an effect counts there (`left_out` says which run).
    #[arg(long)]
    pub keep_every_run: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Also record the diagnosis for rerun: the held-out runs with the
    /// baseline and the model with the first-ranked effect added and
    /// refitted side by side, the ranking and the refit's table.
    #[command(flatten)]
    pub sink: super::SinkArgs,
}

pub use fmscope_glue::split_runs;

pub fn run(a: Args) -> anyhow::Result<()> {
    a.sink.probe()?;
    let model = a.model.load()?;
    let opts = fmscope_glue::diagnose_options(&fmscope_glue::Thresholds {
        min_reduction_pct: a.min_reduction_pct,
        min_margin_pct: a.min_margin_pct,
        max_adequate_error: a.max_adequate_error,
        max_iterations: a.max_iterations,
        keep_every_run: a.keep_every_run,
    })?;
    let runs = read_runs(&a.logs, a.axis.as_deref())?;
    let (fit_runs, held, how) = if a.held_out.is_empty() {
        split_runs(runs, &model.fit.fitted_on)
    } else {
        let held = read_runs(&a.held_out, a.axis.as_deref())?;
        (runs, held, "held-out logs given with --held-out".into())
    };
    let only: Vec<&str> = a.candidates.iter().map(String::as_str).collect();
    let bar = ProgressBar::new(if only.is_empty() {
        fmscope_plant::EFFECT_NAMES
            .iter()
            .filter(|e| model.effect(e).is_none())
            .count() as u64
    } else {
        only.len() as u64
    });
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    bar.set_prefix("candidates");
    eprintln!("{how}");
    eprintln!(
        "fitted on: {}\nheld out:  {}",
        names(&fit_runs),
        names(&held)
    );
    if a.iterate {
        if !only.is_empty() {
            anyhow::bail!("--iterate searches the whole catalogue: leave out --candidate");
        }
        if a.max_rounds == 0 {
            anyhow::bail!("--max-rounds 0: expected at least 1");
        }
        bar.set_length(bar.length().unwrap_or(0) * a.max_rounds as u64);
        let it = diagnose_iterate(&model, &fit_runs, &held, a.max_rounds, &opts, &|e| {
            bar.inc(1);
            bar.set_message(e.to_string());
        });
        bar.finish_and_clear();
        let it = it?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&it)?);
        } else {
            print_iterated(&it);
        }
        return Ok(());
    }
    let d = diagnose(&model, &fit_runs, &held, &only, &opts, &|e| {
        bar.inc(1);
        bar.set_message(e.to_string());
    });
    bar.finish_and_clear();
    let d = d?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
    } else {
        print_diagnosis(&d);
    }
    if let Some(sink) = a.sink.chosen() {
        // Into stderr with --json, so that stdout stays one JSON document.
        record_diagnosis(&sink, &model, &fit_runs, &held, &d, &opts.fit)?;
    }
    Ok(())
}

fn names(runs: &[RunData]) -> String {
    runs.iter()
        .map(|r| r.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Each round of an iterated diagnosis, then what was added.
pub fn print_iterated(it: &Iterated) {
    for (i, d) in it.iterations.iter().enumerate() {
        println!("round {}:", i + 1);
        print_diagnosis(d);
    }
    let list = |v: &[&str]| {
        if v.is_empty() {
            "nothing".to_string()
        } else {
            v.join(", ")
        }
    };
    println!("added: {}", list(&it.added));
    if !it.removed.is_empty() {
        println!("removed: {}", list(&it.removed));
    }
}

/// The diagnosis as a table, best first.
pub fn print_diagnosis(d: &Diagnosis) {
    println!(
        "fitted on {} run(s), scored on {} held-out run(s)",
        d.fit_runs.len(),
        d.held_out_runs.len()
    );
    if let Some(l) = &d.left_out {
        println!(
            "left out of the fit: {}: the baseline's {} fit bent to it, and with it in no effect counted ({}); the {} baseline refitted without it from {}{}",
            l.run,
            l.subsystem,
            l.with_it.reason,
            l.subsystem,
            if l.refit_from_prior_start {
                "its pre-fit values"
            } else {
                "its fitted values"
            },
            if l.refit_warnings.is_empty() {
                String::new()
            } else {
                format!(" (warnings: {})", l.refit_warnings.join("; "))
            }
        );
    }
    println!(
        "  {:<22} {:<7} {:>10} {:>10} {:>9}  {:<20} evidence",
        "effect", "subsys", "err before", "err after", "reduction", "regime"
    );
    for r in &d.ranking {
        println!(
            "  {:<22} {:<7} {:>10.4} {:>10.4} {:>8.1}%  {:<20} {:.1}x its expected share, {:.0} % of its residual removed; BIC {:.0} -> {:.0}{}",
            r.effect,
            r.subsystem,
            r.error_before,
            r.error_after,
            r.reduction_pct,
            r.evidence.regime,
            r.evidence.regime_concentration,
            r.evidence.regime_removed_pct,
            r.evidence.bic_before,
            r.evidence.bic_after,
            if r.significant {
                ""
            } else {
                " (does not count)"
            }
        );
    }
    for s in &d.skipped {
        println!("  {:<22} skipped: {}", s.effect, s.reason);
    }
    print_checks(d);
    for u in &d.unexplained {
        println!(
            "  {:<22} fails beyond the catalogue: error {:.4} (best candidate {:.4}), residual most at {}",
            u.subsystem, u.error, u.best_candidate_error, u.regime
        );
        if let Some(d) = &u.dominant_run {
            println!("  {:<22} its fit bent to run {d}", "");
        }
    }
    if let Some(best) = d.found() {
        let was = if d.left_out.is_some() {
            "was: the baseline refitted without the left-out run"
        } else {
            "was: the baseline"
        };
        match best.form {
            Some(f) => println!("  {} fitted ({f} form; {was}):", best.effect),
            None => println!("  {} fitted ({was}):", best.effect),
        }
        for p in &best.params {
            println!(
                "    {:<46} {:>12.5e} ± {:.1e} (was {:.5e}){}",
                p.path,
                p.value,
                p.std_error,
                p.start,
                super::fit::bound_note(p)
            );
        }
    }
    println!("verdict: {}: {}", d.verdict.name(), d.reason);
}

/// The effects the model has, tried removed, and each subsystem's baseline
/// against its bar.
fn print_checks(d: &Diagnosis) {
    for q in &d.questioned {
        println!(
            "  {:<22} {:<7} {:>10.4} {:>10.4} {:>8.1}%  tried removed: {}",
            q.effect,
            q.subsystem,
            q.error_with,
            q.error_without,
            q.removal_cut_pct(),
            if q.removal_counts {
                "wrong for this table (its removal counts)"
            } else if !q.judged {
                "cannot be judged while its subsystem fails"
            } else if q.supported {
                "supported by the data"
            } else {
                "not supported by the data"
            }
        );
    }
    for s in &d.subsystems {
        match (s.error, &s.unscored) {
            (Some(e), _) => println!(
                "  {:<22} held-out error beyond noise {e:.4} ({}){}",
                s.subsystem,
                if s.within { "within its bar" } else { "fails" },
                s.over_noise
                    .map_or(String::new(), |r| format!(", {r:.2}x the noise's RMS"))
            ),
            (None, why) => println!(
                "  {:<22} not scored: {}",
                s.subsystem,
                why.as_deref().unwrap_or("no reason given")
            ),
        }
    }
}
