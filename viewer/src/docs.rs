//! Markdown documents of a recording: the models, each subsystem's fit per
//! model, the fit table and the diagnosis ranking. Pure functions of the
//! analysis results (tested without rerun).

use fmscope_analysis::checking::diagnose::{Diagnosis, Verdict};
use fmscope_analysis::checking::fit::{FitResult, RunData};
use fmscope_analysis::metric::Metric;

use crate::scene::{Measured, ModelSummary, SubsystemScene, fmt_metric};

/// The models side by side: label, structure, effects, fitted on.
pub fn models(models: &[ModelSummary]) -> String {
    let mut s = String::from("# Models\n\n");
    if models.is_empty() {
        s.push_str("No model given: the recording shows the measured signals and the seed's measures only (add `--model M.toml`).\n");
        return s;
    }
    s.push_str("| label | structure | effects | fitted on |\n|---|---|---|---|\n");
    for m in models {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            m.label,
            m.structure,
            if m.effects.is_empty() {
                "none".to_string()
            } else {
                m.effects.join(", ")
            },
            if m.fitted_on.is_empty() {
                "(not recorded)".to_string()
            } else {
                m.fitted_on.join(", ")
            }
        ));
    }
    s
}

/// One subsystem on one run: per output and model the fit %, RMS, largest
/// error, band, whiteness and where the residual concentrates; or why a
/// model could not be simulated.
pub fn subsystem_summary(run: &RunData, ss: &SubsystemScene) -> String {
    let sub = ss.sub.name();
    let mut s = format!("# {sub} on {}\n\n", run.name);
    s.push_str(&format!(
        "Driven by the measured {}; each model's simulation overlaid on the measurement it predicts.\n\n",
        match sub {
            "compensator" => "command, position, rate and Δp",
            "valve" => "drive and rate (restarted from the measured Δp every 50 ms)",
            "load" => "Δp (restarted from the measured rate every 50 ms)",
            _ => "demand (free run)",
        }
    ));
    for (label, why) in &ss.unavailable {
        s.push_str(&format!("**{label}: not shown.** {why}.\n\n"));
    }
    if ss.outputs.is_empty() {
        return s;
    }
    s.push_str("| output | model | fit % | RMS | max \\|e\\| | band ± | white | out of band | worst regime (excess) |\n|---|---|---|---|---|---|---|---|---|\n");
    for o in &ss.outputs {
        let what = match &o.measured {
            Measured::Signal(n) => format!("`{n}`"),
            Measured::Derived(_) => format!("`{}` (from `pos`)", o.signal),
        };
        for m in &o.models {
            match &m.validation {
                Ok(v) => {
                    let white = match &v.whiteness {
                        Metric::Value(w) => if w.pass { "yes" } else { "**no**" }.to_string(),
                        Metric::Unavailable(_) => "-".into(),
                    };
                    let n_iv: usize = v.worst_regimes.iter().map(|r| r.intervals.len()).sum();
                    let worst = v
                        .worst_regimes
                        .iter()
                        .map(|r| (r.regime, r.energy_share - r.time_share))
                        .max_by(|a, b| a.1.total_cmp(&b.1))
                        .map_or("-".into(), |(r, e)| {
                            format!("{r} ({:+.1} %-pts)", 100.0 * e)
                        });
                    s.push_str(&format!(
                        "| {what} | {} | {} | {:.4} | {:.4} | {:.4} | {white} | {n_iv} | {worst} |\n",
                        m.label,
                        fmt_metric(&v.fit_pct, |f| format!("{f:.1}")),
                        v.rms,
                        v.max_abs,
                        v.band_half_width,
                    ));
                }
                Err(why) => s.push_str(&format!(
                    "| {what} | {} | n/a ({why}) | | | | | | |\n",
                    m.label
                )),
            }
        }
    }
    s
}

/// The fit table: per subsystem the parameters with start, value, 1σ
/// error and bounds, the cost, and every warning.
pub fn fit_table(fits: &[FitResult]) -> String {
    let mut s = String::from("# Fit\n\n");
    if fits.is_empty() {
        s.push_str("No fit in this recording.\n");
        return s;
    }
    for f in fits {
        s.push_str(&format!(
            "## {} — {} run(s), cost {:.4e} → {:.4e} in {} iteration(s){}\n\n",
            f.subsystem.name(),
            f.runs.len(),
            f.cost_start,
            f.cost_end,
            f.iterations,
            if f.converged { "" } else { " (not converged)" }
        ));
        s.push_str("| parameter | start | fitted | ± 1σ | bounds |\n|---|---|---|---|---|\n");
        for p in &f.params {
            s.push_str(&format!(
                "| `{}` | {:.5e} | {:.5e} | {:.2e} | [{:.3e}, {:.3e}] |\n",
                p.path, p.start, p.value, p.std_error, p.min, p.max
            ));
        }
        for w in &f.warnings {
            s.push_str(&format!("\n- warning: {w}"));
        }
        for (r, why) in &f.skipped {
            s.push_str(&format!("\n- skipped {r}: {why}"));
        }
        s.push_str("\n\n");
    }
    s.push_str("Standard errors are optimistic: the residuals of a simulation-error fit are correlated in time.\n");
    s
}

/// The diagnosis ranking, best first, with the verdict and the fitted
/// parameters of the first.
pub fn diagnosis(d: &Diagnosis) -> String {
    let v = match d.verdict {
        Verdict::MissingEffect => "missing effect",
        Verdict::Adequate => "adequate",
        Verdict::Undecided => "undecided",
        Verdict::UnsupportedEffect => "unsupported effect",
    };
    let mut s = format!(
        "# Diagnosis: {v}\n\n{}\n\nFitted on {} run(s), scored on {} held-out run(s).\n\n",
        d.reason,
        d.fit_runs.len(),
        d.held_out_runs.len()
    );
    s.push_str("| # | effect | subsystem | error before | error after | reduction | counts | regime | BIC before → after |\n|---|---|---|---|---|---|---|---|---|\n");
    for (i, r) in d.ranking.iter().enumerate() {
        s.push_str(&format!(
            "| {} | `{}` | {} | {:.4} | {:.4} | {:.1} % | {} | {} | {:.0} → {:.0} |\n",
            i + 1,
            r.effect,
            r.subsystem,
            r.error_before,
            r.error_after,
            r.reduction_pct,
            if r.significant { "**yes**" } else { "no" },
            r.evidence.regime,
            r.evidence.bic_before,
            r.evidence.bic_after
        ));
    }
    for sk in &d.skipped {
        s.push_str(&format!("\n- `{}` skipped: {}", sk.effect, sk.reason));
    }
    if let Some(best) = d
        .ranking
        .first()
        .filter(|_| d.verdict == Verdict::MissingEffect)
    {
        s.push_str(&format!(
            "\n\n## `{}` fitted\n\n| parameter | start | fitted | ± 1σ |\n|---|---|---|---|\n",
            best.effect
        ));
        for p in &best.params {
            s.push_str(&format!(
                "| `{}` | {:.5e} | {:.5e} | {:.2e} |\n",
                p.path, p.start, p.value, p.std_error
            ));
        }
        for w in &best.evidence.warnings {
            s.push_str(&format!("\n- warning: {w}"));
        }
    }
    s.push('\n');
    s
}
