//! `fmscope trend LOG... [--table T --axis A] [--threshold X] [--json]
//! [--model M.toml] [--save trend.rrd]`: valve stiction over months of
//! runs of one table and axis, and when to change the valve. Glue over
//! `fmscope_analysis::trend`.

use std::collections::BTreeSet;
use std::fmt::Write;
use std::path::PathBuf;

use anyhow::Context;
use fmscope_analysis::checking::fit::RunData;
use fmscope_analysis::stiction_estimate::{EstimateOptions, RunEstimate, estimate_runs};
use fmscope_analysis::trend::{DEFAULT_THRESHOLD, Trend, TrendOptions, trend};

use super::{ModelArgs, SinkArgs, run_data_of};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The runs' logs (.csv, .parquet, .mcap), in any order: they are
    /// ordered by their `started_at` metadata.
    #[arg(required = true, value_name = "LOG")]
    pub logs: Vec<PathBuf>,
    /// The table the trend is of (`table` metadata); logs of other tables
    /// are left out with the reason. Needed when the logs hold several.
    #[arg(long, value_name = "T")]
    pub table: Option<String>,
    /// The axis to read from each log.
    #[arg(long, value_name = "A")]
    pub axis: Option<String>,
    /// Alert and forecast threshold [fraction of the spool span].
    #[arg(long, value_name = "X", default_value_t = DEFAULT_THRESHOLD)]
    pub threshold: f64,
    /// Print the trend as JSON.
    #[arg(long)]
    pub json: bool,
    /// The reference model whose valve subsystem is scanned (default: the
    /// documented default axis); keep one model for a table's whole trend.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Also record the trend for rerun (estimate and band over calendar
    /// time, threshold, forecast).
    #[command(flatten)]
    pub sink: SinkArgs,
}

/// Eight levels of a sparkline, lowest first.
const SPARK: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];

/// One character per run: its estimate on a scale from 0 to `top`, `·` for
/// a run left out.
pub fn sparkline(runs: &[RunEstimate], top: f64) -> String {
    runs.iter()
        .map(|r| match (r.used, r.estimate) {
            (true, Some(v)) => {
                let k = ((v / top) * 8.0).floor().clamp(0.0, 7.0) as usize;
                SPARK[k]
            }
            _ => '·',
        })
        .collect()
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.4}"))
}

/// The trend as text: a table of the runs, a sparkline, the fit, change
/// points, alert and forecast.
pub fn render(tr: &Trend) -> String {
    let mut s = String::new();
    runs_table(&mut s, tr);
    estimate_sparkline(&mut s, tr);
    fit_and_change_points(&mut s, tr);
    alert_and_forecast(&mut s, tr);
    for w in &tr.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}

/// The heading and one row per run, the left-out ones with their reason.
fn runs_table(s: &mut String, tr: &Trend) {
    let _ = writeln!(
        s,
        "valve stiction of table {} axis {} (fraction of the spool span; threshold {})",
        tr.table, tr.axis, tr.threshold
    );
    let _ = writeln!(
        s,
        "{:>3}  {:<20}  {:<28}  {:<24}  {:>8}  {:>15}  {:<9}  note",
        "#", "started_at", "run", "test", "estimate", "interval", "source"
    );
    for (i, r) in tr.runs.iter().enumerate() {
        let interval = match (r.lo, r.hi) {
            (Some(lo), Some(hi)) => format!("{lo:.4}–{hi:.4}"),
            _ => "-".into(),
        };
        let source = serde_json::to_value(r.source)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        let note = match (&r.reason, r.used) {
            (Some(w), false) => format!("left out: {w}"),
            (Some(w), true) => w.clone(),
            (None, _) => String::new(),
        };
        let _ = writeln!(
            s,
            "{:>3}  {:<20}  {:<28}  {:<24}  {:>8}  {:>15}  {:<9}  {note}",
            i + 1,
            r.started_at,
            truncate(&r.run, 28),
            truncate(&r.test, 24),
            fmt_opt(r.estimate),
            interval,
            source
        );
    }
}

/// The used runs' estimates as a sparkline, scaled to show the threshold.
fn estimate_sparkline(s: &mut String, tr: &Trend) {
    let top = tr
        .runs
        .iter()
        .filter(|r| r.used)
        .filter_map(|r| r.estimate)
        .fold(tr.threshold * 1.25, f64::max);
    let _ = writeln!(
        s,
        "\nestimate  {}  (0 to {top:.3}; the threshold is {}; · = left out)",
        sparkline(&tr.runs, top),
        SPARK[((tr.threshold / top) * 8.0).floor().clamp(0.0, 7.0) as usize]
    );
}

/// The Theil–Sen trend, or why there is none, and its change points.
fn fit_and_change_points(s: &mut String, tr: &Trend) {
    match &tr.fit {
        Some(f) => {
            let _ = writeln!(
                s,
                "trend     {:+.3e} of the span per day ({:+.3e} to {:+.3e}, 95 %), Theil–Sen over {} runs since {}; now {:.4}; Kendall τ {:.2}",
                f.slope_per_day,
                f.slope_lo_per_day,
                f.slope_hi_per_day,
                f.runs,
                f.since,
                f.level_at_last,
                f.kendall_tau
            );
        }
        None => {
            let _ = writeln!(s, "trend     none (too few usable runs)");
        }
    }
    for c in &tr.change_points {
        let _ = writeln!(
            s,
            "change    at {} ({}): {:+.2e} → {:+.2e} per day{}",
            c.run,
            c.started_at,
            c.slope_before_per_day,
            c.slope_after_per_day,
            if c.rate_jump {
                ": the growth rate jumped"
            } else {
                ""
            }
        );
    }
}

/// The alert and the forecast, or that there is none.
fn alert_and_forecast(s: &mut String, tr: &Trend) {
    match &tr.alert {
        Some(a) => {
            let _ = writeln!(s, "ALERT     {} ({}): {}", a.run, a.started_at, a.reason);
        }
        None => {
            let _ = writeln!(s, "alert     none");
        }
    }
    match &tr.forecast {
        Some(f) => {
            let _ = writeln!(
                s,
                "forecast  the threshold is crossed on {} (between {} and {}), {:.0} days after the last run; from the {} runs since {}",
                f.crossing_date,
                f.lo_date,
                f.hi_date.as_deref().unwrap_or("not in sight"),
                f.days_from_last,
                f.runs,
                f.since
            );
        }
        None => {
            let _ = writeln!(
                s,
                "forecast  none (the trend does not grow towards the threshold, or has crossed it)"
            );
        }
    }
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(n - 1).collect();
        t.push('…');
        t
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    a.sink.probe()?;
    let reference = a.model.load()?;
    let logs = Logs::read(&a);
    let (table, axis) = logs.table_and_axis(&a)?;
    let mut est = estimate_runs(&logs.inputs, &reference, &EstimateOptions::default())
        .context("estimating the stiction of each run")?;
    est.extend(logs.left_out);
    let tr = trend(
        &table,
        &axis,
        &est,
        &TrendOptions {
            threshold: a.threshold,
            ..Default::default()
        },
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&tr)?);
    } else {
        print!("{}", render(&tr));
    }
    if let Some(sink) = a.sink.chosen() {
        record(&sink, &tr)?;
    }
    Ok(())
}

/// The logs as runs to estimate, and the ones left out with the reason;
/// the tables and axes the used ones are of.
struct Logs {
    inputs: Vec<(RunData, String)>,
    left_out: Vec<RunEstimate>,
    tables: BTreeSet<String>,
    axes: BTreeSet<String>,
}

impl Logs {
    /// Reads each log; one that cannot be read, or is of another table
    /// than the one asked for, is left out.
    fn read(a: &Args) -> Logs {
        let mut logs = Logs {
            inputs: Vec::new(),
            left_out: Vec::new(),
            tables: BTreeSet::new(),
            axes: BTreeSet::new(),
        };
        for path in &a.logs {
            let name = path.display().to_string();
            match fmscope_ingest::read(path, a.axis.as_deref()) {
                Ok(log) => logs.add(a, &name, &log),
                Err(e) => {
                    let empty = RunData {
                        name: name.clone(),
                        test: String::new(),
                        t: Vec::new(),
                        signals: Default::default(),
                    };
                    logs.left_out.push(RunEstimate::unusable(
                        &empty,
                        "",
                        format!("cannot be read: {e}"),
                    ));
                }
            }
        }
        logs
    }

    fn add(&mut self, a: &Args, name: &str, log: &fmscope_ingest::RunLog) {
        for w in &log.warnings {
            eprintln!("warning: {name}: {w}");
        }
        let table = log.meta.get("table").cloned().unwrap_or_default();
        let started_at = log.meta.get("started_at").cloned().unwrap_or_default();
        let run = run_data_of(log, name);
        if let Some(t) = &a.table
            && &table != t
        {
            self.left_out.push(RunEstimate::unusable(
                &run,
                &started_at,
                format!(
                    "of table {:?}, not {t:?}",
                    if table.is_empty() {
                        "(none)"
                    } else {
                        table.as_str()
                    }
                ),
            ));
            return;
        }
        self.tables.insert(table);
        self.axes.insert(log.axis.clone());
        self.inputs.push((run, started_at));
    }

    /// The table and axis the trend is of: the ones asked for, else the
    /// logs' only one; an error when the logs hold several.
    fn table_and_axis(&self, a: &Args) -> anyhow::Result<(String, String)> {
        let (tables, axes) = (&self.tables, &self.axes);
        if a.table.is_none() && tables.len() > 1 {
            anyhow::bail!(
                "the logs are of {} tables ({}): choose one with --table",
                tables.len(),
                tables
                    .iter()
                    .map(|t| format!("{t:?}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        if a.axis.is_none() && axes.len() > 1 {
            anyhow::bail!(
                "the logs are of {} axes ({}): choose one with --axis",
                axes.len(),
                axes.iter().cloned().collect::<Vec<_>>().join(", ")
            );
        }
        let table = a
            .table
            .clone()
            .or_else(|| tables.iter().next().cloned())
            .unwrap_or_default();
        let axis = a
            .axis
            .clone()
            .or_else(|| axes.iter().next().cloned())
            .unwrap_or_default();
        Ok((table, axis))
    }
}

/// The trend recorded for rerun to `sink`.
fn record(sink: &fmscope_viewer::Sink, tr: &Trend) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let rec = fmscope_viewer::open(
        fmscope_viewer::App::Trend,
        sink,
        Some(fmscope_viewer::trend::blueprint()),
    )?;
    fmscope_viewer::trend::record(&rec, tr)?;
    fmscope_viewer::finish(&rec, sink)?;
    drop(rec);
    eprintln!(
        "{}",
        super::sink_line(sink, started.elapsed().as_secs_f64())
    );
    Ok(())
}
