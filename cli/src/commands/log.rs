//! `fmscope log --listen 127.0.0.1:PORT --out run.mcap`: live capture.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use fmscope_ingest::live::{EndReason, Logger, LoggerOptions};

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
    /// Also show the capture in a running rerun viewer as it arrives
    /// (default URL rerun+http://127.0.0.1:9876/proxy); fails before
    /// listening when no viewer is there.
    #[arg(
        long,
        value_name = "URL",
        num_args = 0..=1,
        default_missing_value = fmscope_viewer::DEFAULT_URL
    )]
    pub view: Option<String>,
}

/// The live view's thread: draws what the logger taps until the logger
/// ends (the channel closes). Viewer errors end the view, not the capture.
fn live_view(
    url: String,
    rx: std::sync::mpsc::Receiver<fmscope_ingest::live::Tapped>,
) -> std::thread::JoinHandle<anyhow::Result<u64>> {
    std::thread::spawn(move || {
        use fmscope_ingest::live::Tapped;
        let sink = fmscope_viewer::Sink::Connect(url);
        let mut state: Option<(
            fmscope_viewer::RecordingStream,
            fmscope_viewer::stream::Live,
        )> = None;
        for m in rx {
            match m {
                Tapped::Announce { axis, signals } => {
                    let bp = fmscope_viewer::stream::Live::blueprint(&axis, &signals);
                    let rec = fmscope_viewer::open(fmscope_viewer::App::Live, &sink, Some(bp))?;
                    let live = fmscope_viewer::stream::Live::new(&rec, &axis, &signals)?;
                    state = Some((rec, live));
                }
                Tapped::Samples { t_ns, values } => {
                    if let Some((rec, live)) = state.as_mut() {
                        live.push(rec, &t_ns, &values)?;
                    }
                }
            }
        }
        match state {
            Some((rec, live)) => {
                fmscope_viewer::finish(&rec, &sink)?;
                Ok(live.samples())
            }
            None => Ok(0),
        }
    })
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
    // Probe the viewer before listening: no viewer, no capture started.
    let (tap, viewer) = match &args.view {
        Some(url) => {
            fmscope_viewer::probe(url)?;
            let (tx, rx) = std::sync::mpsc::channel();
            (Some(tx), Some(live_view(url.clone(), rx)))
        }
        None => (None, None),
    };
    let opts = LoggerOptions {
        tap,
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
    if let Some(h) = viewer {
        match h.join() {
            Ok(Ok(n)) => println!("live view: {n} samples sent to the viewer"),
            Ok(Err(e)) => eprintln!("warning: the live view stopped: {e:#}"),
            Err(_) => eprintln!("warning: the live view panicked"),
        }
    }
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
