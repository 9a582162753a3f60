//! `fmscope inspect LOG [--axis A] [--json]`.

use std::path::PathBuf;

use anyhow::Context;
use serde_json::{Value, json};

#[derive(clap::Args)]
pub struct Args {
    /// The log: .mcap, .parquet or .csv.
    pub log: PathBuf,
    /// Only this axis (default: every axis in the file).
    #[arg(long)]
    pub axis: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

fn describe(log: &fmscope_ingest::RunLog) -> Value {
    let t = log.t_s();
    let signals: Vec<Value> = log
        .signals()
        .iter()
        .map(|name| {
            let col = log.column_with_gaps(name).unwrap_or_default();
            let present = col.iter().filter(|v| v.is_some()).count();
            json!({
                "name": name,
                "unit": fmscope_ingest::unit_of(name),
                "samples": present,
                "missing": col.len() - present,
            })
        })
        .collect();
    let sources: Vec<Value> = log
        .sources
        .iter()
        .map(|s| {
            json!({
                "name": s.name,
                "samples": s.samples,
                "rate_hz": s.rate_hz(),
                "signals": s.signals,
            })
        })
        .collect();
    json!({
        "axis": log.axis,
        "rows": log.len(),
        "t_start_s": t[0],
        "t_end_s": t[t.len() - 1],
        "span_s": t[t.len() - 1] - t[0],
        "meta": log.meta,
        "sources": sources,
        "signals": signals,
        "warnings": log.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let logs = match &args.axis {
        Some(a) => vec![fmscope_ingest::read(&args.log, Some(a))?],
        None => fmscope_ingest::read_all(&args.log)?,
    };
    let axes: Vec<Value> = logs.iter().map(describe).collect();
    if args.json {
        let doc = json!({"file": args.log.display().to_string(), "axes": axes});
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).context("serialising the report")?
        );
        return Ok(());
    }
    println!("file: {}", args.log.display());
    for a in &axes {
        println!(
            "axis {}: {} rows, t {} s .. {} s (span {:.6} s)",
            a["axis"].as_str().unwrap_or(""),
            a["rows"],
            a["t_start_s"],
            a["t_end_s"],
            a["span_s"].as_f64().unwrap_or(0.0)
        );
        println!("  metadata:");
        for (k, v) in a["meta"].as_object().into_iter().flatten() {
            println!("    {k}: {}", v.as_str().unwrap_or(""));
        }
        println!("  sources:");
        for s in a["sources"].as_array().into_iter().flatten() {
            let rate = s["rate_hz"]
                .as_f64()
                .map_or("-".to_string(), |r| format!("{r:.3} Hz"));
            let sig: Vec<&str> = s["signals"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_str())
                .collect();
            println!(
                "    {}: {} samples at {rate}: {}",
                s["name"].as_str().unwrap_or(""),
                s["samples"],
                sig.join(", ")
            );
        }
        println!("  signals:");
        println!(
            "    {:<20} {:<8} {:>10} {:>10}",
            "name", "unit", "samples", "missing"
        );
        for s in a["signals"].as_array().into_iter().flatten() {
            println!(
                "    {:<20} {:<8} {:>10} {:>10}",
                s["name"].as_str().unwrap_or(""),
                s["unit"].as_str().unwrap_or("?"),
                s["samples"].as_u64().unwrap_or(0),
                s["missing"].as_u64().unwrap_or(0)
            );
        }
        let w = a["warnings"].as_array().cloned().unwrap_or_default();
        println!("  warnings ({}):", w.len());
        for x in w {
            println!("    {}", x.as_str().unwrap_or(""));
        }
    }
    Ok(())
}
