//! `fmscope metrics LOG...`: the seed's performance measures of each log,
//! as a readable report with pass/fail against the seed's limits, or JSON.

use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::measures::frf::{SpecInputs, UutEnvelope};
use fmscope_analysis::measures::report::{ReportOptions, analyse_run};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Logs to analyse (.csv, .parquet, .mcap).
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// The axis to analyse in a file holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Print JSON (one object per log, in an array) instead of the report.
    #[arg(long)]
    pub json: bool,
    /// UUT peak body rate φ [deg/s] for the sizing check Vmax ≥ 1.1·φ (seed 4.1).
    #[arg(long, value_name = "DEG_S", requires = "uut_acc")]
    pub uut_rate: Option<f64>,
    /// UUT peak body acceleration ω̇ [deg/s²] for Amax ≥ 1.1·ω̇.
    #[arg(long, value_name = "DEG_S2", requires = "uut_rate")]
    pub uut_acc: Option<f64>,
    /// Maximum orientation error ε, a fraction of the demanded amplitude (seed Fig. 24).
    #[arg(long, value_name = "FRACTION", requires = "margin")]
    pub epsilon: Option<f64>,
    /// Error margin Δε, same unit (the seed: 60–80 % of ε).
    #[arg(long, value_name = "FRACTION", requires = "epsilon")]
    pub margin: Option<f64>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let opts = ReportOptions {
        uut: a
            .uut_rate
            .zip(a.uut_acc)
            .map(|(rate_deg_s, acc_deg_s2)| UutEnvelope {
                rate_deg_s,
                acc_deg_s2,
            }),
        spec: a
            .epsilon
            .zip(a.margin)
            .map(|(max_orientation_error, error_margin)| SpecInputs {
                max_orientation_error,
                error_margin,
            }),
        ..ReportOptions::default()
    };
    let mut reports = Vec::new();
    for path in &a.logs {
        let log = fmscope_ingest::read(path, a.axis.as_deref())
            .with_context(|| format!("reading {}", path.display()))?;
        if a.json {
            // The function the service's `/api/v1/runs/{id}/metrics` calls.
            reports.push(fmscope_glue::metrics_entry(
                &log,
                &path.display().to_string(),
                &opts,
            ));
        } else {
            let report = analyse_run(&super::signals_of(&log), &opts);
            println!("== {} (axis {})", path.display(), log.axis);
            for w in &log.warnings {
                println!("   warning: {w}");
            }
            println!("{report}");
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}
