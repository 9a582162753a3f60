//! The stiction trend of a table as a recording: on a calendar timeline
//! (`date`), each used run's estimate with its interval band, the
//! threshold, the Theil–Sen line and the forecast to the crossing with its
//! earliest and latest lines; a document with the table of runs (the left
//! out ones with their reason), the change points, the alert and the
//! forecast. Open it with `rerun trend.rrd`.

use fmscope_analysis::trend::{Trend, parse_time};
use rerun::blueprint::{Blueprint, TextDocumentView, TimeSeriesView, Vertical};
use rerun::{RecordingStream, Scalars, SeriesLines, SeriesPoints, TextDocument, TimeColumn};

use crate::error::Result;

/// The calendar timeline of a trend recording.
pub const DATE_TIMELINE: &str = "date";

/// Entity of the plot (every series is under it).
pub const PLOT: &str = "trend/stiction";

/// Entity of the document.
pub const DOCUMENT: &str = "trend/runs";

const ESTIMATE: [u8; 3] = [31, 119, 180];
const BAND: [u8; 3] = [140, 180, 220];
const THRESHOLD: [u8; 3] = [214, 39, 40];
const FIT: [u8; 3] = [90, 90, 90];
const FORECAST: [u8; 3] = [255, 127, 14];

/// How a trend recording opens: the plot above, the runs below.
pub fn blueprint() -> Blueprint {
    Blueprint::new(Vertical::new([
        TimeSeriesView::new("valve stiction [fraction of the spool span]")
            .with_origin(PLOT)
            .into(),
        TextDocumentView::new("runs").with_origin(DOCUMENT).into(),
    ]))
}

fn secs(s: &str) -> Option<f64> {
    parse_time(s).map(|t| t.timestamp_millis() as f64 / 1000.0)
}

/// One series: its style statically, its points in one column.
fn series(
    rec: &RecordingStream,
    entity: &str,
    name: &str,
    color: [u8; 3],
    points: bool,
    ts: &[f64],
    vs: &[f64],
) -> Result<()> {
    if ts.is_empty() {
        return Ok(());
    }
    if points {
        rec.log_static(
            entity,
            &SeriesPoints::new()
                .with_names([name])
                .with_colors([color])
                .with_marker_sizes([4.0_f32]),
        )?;
    } else {
        rec.log_static(
            entity,
            &SeriesLines::new()
                .with_names([name])
                .with_colors([color])
                .with_widths([1.5_f32]),
        )?;
    }
    rec.send_columns(
        entity,
        [TimeColumn::new_timestamp_secs_since_epoch(
            DATE_TIMELINE,
            ts.iter().copied(),
        )],
        Scalars::new(vs.iter().copied()).columns_of_unit_batches()?,
    )?;
    Ok(())
}

/// The markdown document of a trend.
pub fn document(tr: &Trend) -> String {
    let mut md = format!(
        "# Valve stiction of table {} axis {}\n\nFraction of the spool span; threshold {}.\n\n| # | started_at | run | test | estimate | interval | source | note |\n|---|---|---|---|---|---|---|---|\n",
        tr.table, tr.axis, tr.threshold
    );
    for (i, r) in tr.runs.iter().enumerate() {
        let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {}–{} | {:?} | {}{} |\n",
            i + 1,
            r.started_at,
            r.run,
            r.test,
            f(r.estimate),
            f(r.lo),
            f(r.hi),
            r.source,
            if r.used { "" } else { "left out: " },
            r.reason.as_deref().unwrap_or("").replace('|', "/")
        ));
    }
    if let Some(fit) = &tr.fit {
        md.push_str(&format!(
            "\n**Trend**: {:+.3e} per day ({:+.3e} to {:+.3e}), Theil–Sen over {} runs since {}.\n",
            fit.slope_per_day, fit.slope_lo_per_day, fit.slope_hi_per_day, fit.runs, fit.since
        ));
    }
    for c in &tr.change_points {
        md.push_str(&format!(
            "\n**Change point** at {} ({}): {:+.2e} → {:+.2e} per day.\n",
            c.run, c.started_at, c.slope_before_per_day, c.slope_after_per_day
        ));
    }
    md.push_str(&match &tr.alert {
        Some(a) => format!("\n**ALERT** {} ({}): {}\n", a.run, a.started_at, a.reason),
        None => "\nNo alert.\n".into(),
    });
    md.push_str(&match &tr.forecast {
        Some(f) => format!(
            "\n**Forecast**: the threshold is crossed on {} (between {} and {}).\n",
            f.crossing_date,
            f.lo_date,
            f.hi_date.as_deref().unwrap_or("not in sight")
        ),
        None => {
            "\nNo forecast (the trend does not grow towards the threshold, or has crossed it).\n"
                .into()
        }
    });
    md
}

/// Writes the trend to `rec`.
pub fn record(rec: &RecordingStream, tr: &Trend) -> Result<()> {
    rec.log_static(DOCUMENT, &TextDocument::from_markdown(document(tr)))?;
    let used = Used::of(tr);
    used.record(rec)?;
    let (Some(first), Some(last)) = (used.ts.first().copied(), used.ts.last().copied()) else {
        return Ok(());
    };
    series(
        rec,
        &format!("{PLOT}/threshold"),
        "threshold",
        THRESHOLD,
        false,
        &[first, plot_end(tr, last)],
        &[tr.threshold, tr.threshold],
    )?;
    record_fit(rec, tr, last)?;
    record_forecast(rec, tr, last, used.estimate.last().copied())
}

/// The used runs that have a date, an estimate and its interval, as
/// columns.
struct Used {
    ts: Vec<f64>,
    estimate: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Used {
    fn of(tr: &Trend) -> Used {
        let used: Vec<(f64, f64, f64, f64)> = tr
            .runs
            .iter()
            .filter(|r| r.used)
            .filter_map(|r| Some((secs(&r.started_at)?, r.estimate?, r.lo?, r.hi?)))
            .collect();
        Used {
            ts: used.iter().map(|u| u.0).collect(),
            estimate: used.iter().map(|u| u.1).collect(),
            lo: used.iter().map(|u| u.2).collect(),
            hi: used.iter().map(|u| u.3).collect(),
        }
    }

    /// The estimates as points and their interval as two lines.
    fn record(&self, rec: &RecordingStream) -> Result<()> {
        let ts = &self.ts;
        series(
            rec,
            &format!("{PLOT}/estimate"),
            "estimate",
            ESTIMATE,
            true,
            ts,
            &self.estimate,
        )?;
        series(
            rec,
            &format!("{PLOT}/band/lo"),
            "interval lo",
            BAND,
            false,
            ts,
            &self.lo,
        )?;
        series(
            rec,
            &format!("{PLOT}/band/hi"),
            "interval hi",
            BAND,
            false,
            ts,
            &self.hi,
        )
    }
}

/// Where the plot ends: the last run, or the latest forecast date beyond
/// it.
fn plot_end(tr: &Trend, last: f64) -> f64 {
    let mut end = last;
    if let Some(f) = &tr.forecast {
        for d in [Some(&f.crossing_date), Some(&f.lo_date), f.hi_date.as_ref()]
            .into_iter()
            .flatten()
        {
            if let Some(s) = secs(d) {
                end = end.max(s);
            }
        }
    }
    end
}

/// The Theil–Sen line from the first run it uses to the last run.
fn record_fit(rec: &RecordingStream, tr: &Trend, last: f64) -> Result<()> {
    if let Some(fit) = &tr.fit
        && let Some(since) = secs(&fit.since)
    {
        let level_at = |t: f64| fit.level_at_last - fit.slope_per_day * (last - t) / 86_400.0;
        series(
            rec,
            &format!("{PLOT}/fit"),
            "Theil–Sen",
            FIT,
            false,
            &[since, last],
            &[level_at(since), fit.level_at_last],
        )?;
    }
    Ok(())
}

/// Lines from the last level (the fit's, else the last estimate) to the
/// threshold at the forecast crossing and its earliest and latest dates.
fn record_forecast(
    rec: &RecordingStream,
    tr: &Trend,
    last: f64,
    last_estimate: Option<f64>,
) -> Result<()> {
    if let Some(f) = &tr.forecast {
        let from = tr
            .fit
            .as_ref()
            .map_or(last_estimate.unwrap_or(0.0), |f| f.level_at_last);
        for (name, date) in [
            ("forecast", Some(&f.crossing_date)),
            ("forecast earliest", Some(&f.lo_date)),
            ("forecast latest", f.hi_date.as_ref()),
        ] {
            if let Some(s) = date.and_then(|d| secs(d.as_str())) {
                series(
                    rec,
                    &format!("{PLOT}/{}", name.replace(' ', "_")),
                    name,
                    FORECAST,
                    false,
                    &[last, s],
                    &[from, tr.threshold],
                )?;
            }
        }
    }
    Ok(())
}
