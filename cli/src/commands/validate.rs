//! `fmscope validate --model M.toml LOG... [--json]`: each subsystem driven
//! by its measured inputs, compared with its measured output: fit, residual
//! tests, and where the model fails.

use std::path::PathBuf;

use fmscope_analysis::checking::fit::Subsystem;
use fmscope_analysis::checking::validate::ValidateOptions;

use super::{ModelArgs, read_runs};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Logs to validate on (.csv, .parquet, .mcap).
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// Subsystems to check (default: all four).
    #[arg(long = "subsystem", value_name = "S", value_parser = super::fit::parse_subsystem)]
    pub subsystems: Vec<Subsystem>,
    /// The axis to read in files holding several.
    #[arg(long)]
    pub axis: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let model = a.model.load()?;
    let runs = read_runs(&a.logs, a.axis.as_deref())?;
    let report =
        fmscope_glue::validate_runs(&model, &runs, &a.subsystems, &ValidateOptions::default())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
