//! The stiction trend of a table and axis (`analysis::trend`):
//! each run's valve-stiction estimate is made when it is uploaded (on the
//! default axis as the reference model: the nominal table) and stored; the
//! trend, its alert and forecast are computed from the stored estimates on
//! each request, so they follow the runs as they arrive. Its route is
//! `api::trend`.

use fmscope_analysis::stiction_estimate::{
    EstimateOptions, EstimateSource, RunEstimate, estimate_stiction,
};
use fmscope_analysis::trend::{Trend, TrendOptions, trend};
use serde_json::Value;

use crate::App;

/// The stiction estimate of a log just read (JSON of a `RunEstimate`).
pub fn estimate(log: &fmscope_ingest::RunLog, started_at: &str) -> anyhow::Result<Value> {
    // Named as the run will be once stored is not known yet: the file's
    // name goes in, the trend names runs by `run<ID>` (set when read back).
    let data = fmscope_glue::run_data_of(log, "");
    let est = estimate_stiction(
        &data,
        started_at,
        &fmscope_plant::Model::default_axis(),
        &EstimateOptions::default(),
    )?;
    Ok(serde_json::to_value(&est)?)
}

fn f(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// A stored estimate back as the analysis' type.
pub fn from_json(v: &Value, run: String) -> RunEstimate {
    let s = |k: &str| v[k].as_str().unwrap_or_default().to_string();
    RunEstimate {
        run,
        started_at: s("started_at"),
        test: s("test"),
        estimate: f(&v["estimate"]),
        lo: f(&v["lo"]),
        hi: f(&v["hi"]),
        source: match v["source"].as_str() {
            Some("fit") => EstimateSource::Fit,
            Some("signature") => EstimateSource::Signature,
            _ => EstimateSource::None,
        },
        used: v["used"].as_bool().unwrap_or(false),
        reason: v["reason"].as_str().map(str::to_string),
        reversals: v["reversals"].as_u64().unwrap_or(0) as usize,
        window_estimates: v["window_estimates"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default(),
        dither_amp_v: f(&v["dither_amp_v"]),
        stuck_time_pct: f(&v["stuck_time_pct"]),
    }
}

/// The trend of a table and axis, from the stored runs.
pub fn compute(
    app: &App,
    table: &str,
    axis: &str,
    threshold: Option<f64>,
) -> anyhow::Result<Trend> {
    let rows = app.catalog.stiction_estimates_with_ids(table, axis)?;
    let est: Vec<RunEstimate> = rows
        .iter()
        .map(|(id, v)| from_json(v, crate::jobs::run_label(*id)))
        .collect();
    let opts = TrendOptions {
        threshold: threshold.unwrap_or(fmscope_analysis::trend::DEFAULT_THRESHOLD),
        ..TrendOptions::default()
    };
    Ok(trend(table, axis, &est, &opts)?)
}
