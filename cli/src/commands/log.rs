//! `fmscope log --listen 127.0.0.1:PORT --out run.mcap`: live capture.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use ingest::live::{EndReason, Logger, LoggerOptions};

#[derive(clap::Args)]
pub struct Args {
    /// UDP address to receive the controller's telemetry on.
    #[arg(long)]
    pub listen: SocketAddr,
    /// The MCAP file to write (chunked, as it goes).
    #[arg(long)]
    pub out: PathBuf,
    /// Close a chunk at least every this many samples.
    #[arg(long, default_value_t = 1000)]
    pub flush_samples: usize,
    /// ... and at least every this many milliseconds.
    #[arg(long, default_value_t = 250)]
    pub flush_ms: u64,
    /// Stop when nothing arrived for this many seconds (after the first packet).
    #[arg(long)]
    pub idle_timeout_s: Option<f64>,
    /// Stop after this many seconds in all.
    #[arg(long)]
    pub max_duration_s: Option<f64>,
    /// Run metadata, `key=value` (repeatable): table, test, structure, notes, ...
    #[arg(long = "meta", value_name = "KEY=VALUE")]
    pub meta: Vec<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut meta = BTreeMap::new();
    for kv in &args.meta {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--meta `{kv}`: expected KEY=VALUE");
        };
        meta.insert(k.to_string(), v.to_string());
    }
    let secs = |s: Option<f64>| s.filter(|s| *s > 0.0).map(Duration::from_secs_f64);
    // Ctrl-C ends the capture the way an End packet does: the last chunk,
    // the index and the footer are written.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, std::sync::atomic::Ordering::Relaxed))
            .context("installing the Ctrl-C handler")?;
    }
    let opts = LoggerOptions {
        stop: Some(stop),
        flush_samples: args.flush_samples.max(1),
        flush_ms: args.flush_ms,
        idle_timeout: secs(args.idle_timeout_s),
        max_duration: secs(args.max_duration_s),
        meta,
        ..Default::default()
    };
    let logger = Logger::bind(args.listen, opts)?;
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}")
            .context("progress template")?,
    );
    bar.set_message(format!("listening on {}", logger.local_addr()?));
    bar.enable_steady_tick(Duration::from_millis(200));
    let report = logger.run(&args.out, |s| {
        bar.set_message(format!(
            "{} samples written, {} missing, {} out of order, {} duplicate, {} bad packets, {} chunks",
            s.samples_written, s.samples_missing, s.out_of_order, s.duplicates, s.bad_packets, s.chunks_flushed
        ));
    })?;
    bar.finish();
    let s = &report.stats;
    let why = match report.ended_by {
        EndReason::EndPacket => "the sender's End packet",
        EndReason::IdleTimeout => "idle timeout",
        EndReason::Stopped => "Ctrl-C (the file was finished cleanly)",
        EndReason::MaxDuration => "maximum duration",
    };
    println!("stopped by {why}; wrote {}", args.out.display());
    println!(
        "samples: {} written, {} missing{}",
        s.samples_written,
        s.samples_missing,
        report
            .total_announced
            .map(|n| format!(" (sender sent {n})"))
            .unwrap_or_default()
    );
    println!(
        "packets: {} received, {} out of order (kept), {} duplicate (dropped), {} bad (dropped), {} before the announce (dropped)",
        s.packets, s.out_of_order, s.duplicates, s.bad_packets, s.before_announce
    );
    for (a, b) in report.gaps.iter().take(20) {
        println!("  missing samples {a}..{b} ({} samples)", b - a);
    }
    if report.gaps.len() > 20 {
        println!("  ... {} more gaps", report.gaps.len() - 20);
    }
    if let Some(b) = &report.first_bad_packet {
        println!("first bad packet: {b}");
    }
    Ok(())
}
