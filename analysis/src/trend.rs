//! Valve stiction over months of runs: a robust trend of the per-run
//! estimates ([`crate::stiction_estimate`]) of one table and axis, ordered by
//! their `started_at`, with change points, an alert and a forecast of when
//! the valve crosses a threshold. The principal function is [`trend`].
//!
//! - **Fit**: Theil–Sen (the median of the pairwise slopes; Sen, JASA 63,
//!   1968), with the slope's 95 % interval from the distribution of
//!   Kendall's S (Sen's order statistics of the pairwise slopes), on the
//!   runs after the last change point.
//! - **Change points**: binary segmentation with a Theil–Sen line on each
//!   side; a split counts when it lowers `n·ln(SAD)` (Laplace likelihood of
//!   the absolute deviations) by more than [`TrendOptions::change_penalty`]
//!   · ln n, each side holding [`TrendOptions::min_segment`] runs or more.
//! - **Alert**: the first run whose estimate is above the threshold; if
//!   none is, a change point where the growth rate jumped
//!   ([`TrendOptions::rate_jump_factor`] times, its lower bound above 0).
//! - **Forecast**: where the Theil–Sen line of the most recent runs of the
//!   last segment ([`TrendOptions::forecast_runs`]) reaches the threshold,
//!   with the dates where the lines of its slope's bounds, through its
//!   median point moved by the median's standard error, reach it.
//!
//! Small robust statistics written here (a median, pairwise slopes and a
//! normal quantile): no maintained Rust crate offers Theil–Sen with Sen's
//! interval, and the few lines do not justify a dependency.

use chrono::{DateTime, SecondsFormat, Utc};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::stiction_estimate::RunEstimate;

/// Threshold of the alert and the forecast by default [fraction of the spool
/// span]: 0.02, the level of the seed's dither (0.2 V of a 10 V drive):
/// above it the dither no longer breaks the spool loose at each reversal
/// (the demo's sticky valve is 0.02/0.012).
pub const DEFAULT_THRESHOLD: f64 = 0.02;

/// Settings of [`trend`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrendOptions {
    /// Alert and forecast threshold [fraction of the spool span].
    pub threshold: f64,
    /// Fewest used runs for a fit (default 3).
    pub min_runs: usize,
    /// Fewest runs on each side of a change point (default 5).
    pub min_segment: usize,
    /// BIC-like penalty per change point, times ln n (default 4: the
    /// slope, the intercept and the location, plus one for safety: 0 false
    /// change points over the 20 flat years of the false-alarm sweep).
    pub change_penalty: f64,
    /// A change point alerts when the slope after it is at least this many
    /// times the slope before (default 3) and its lower bound is above 0.
    pub rate_jump_factor: f64,
    /// The forecast's line is fitted on this many of the most recent runs
    /// of the last segment (default 8): a clogging valve's growth speeds
    /// up, and a line through the whole history (its flat start included)
    /// forecasts late (on the simulated year, a forecast at half-time from
    /// all 12 runs said day 278, 246–570, for a crossing on day 236).
    pub forecast_runs: usize,
}

impl Default for TrendOptions {
    fn default() -> Self {
        Self {
            threshold: DEFAULT_THRESHOLD,
            min_runs: 3,
            min_segment: 5,
            change_penalty: 4.0,
            rate_jump_factor: 3.0,
            forecast_runs: 8,
        }
    }
}

/// The robust line of the runs since the last change point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrendFit {
    /// Always `theil_sen`.
    pub method: &'static str,
    /// Runs fitted.
    pub runs: usize,
    /// First run fitted (its `started_at`).
    pub since: String,
    /// Growth of the estimate [fraction of the span per day].
    pub slope_per_day: f64,
    /// 95 % interval of the slope [per day].
    pub slope_lo_per_day: f64,
    pub slope_hi_per_day: f64,
    /// The line's value at the last run [fraction of the span].
    pub level_at_last: f64,
    /// Kendall's τ of the estimates against time over all used runs.
    pub kendall_tau: f64,
}

/// A change of the growth rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChangePoint {
    /// The first run of the new segment.
    pub run: String,
    pub started_at: String,
    pub slope_before_per_day: f64,
    pub slope_after_per_day: f64,
    /// Whether the growth rate jumped (see [`TrendOptions::rate_jump_factor`]).
    pub rate_jump: bool,
}

/// Why the table needs attention.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alert {
    pub run: String,
    pub started_at: String,
    /// `threshold` or `rate_jump`.
    pub kind: &'static str,
    pub reason: String,
}

/// When the estimate will cross the threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Forecast {
    /// RFC 3339.
    pub crossing_date: String,
    /// Earliest (the slope's upper bound).
    pub lo_date: String,
    /// Latest (the slope's lower bound); `None` if that bound does not grow.
    pub hi_date: Option<String>,
    /// Days from the last run to the crossing.
    pub days_from_last: f64,
    /// Runs the forecast's line is fitted on: the most recent ones.
    pub runs: usize,
    /// The first of them (its `started_at`).
    pub since: String,
}

/// The trend of one table and axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trend {
    pub table: String,
    pub axis: String,
    /// [fraction of the spool span].
    pub threshold: f64,
    /// Every run, in `started_at` order (then by name), used or not.
    pub runs: Vec<RunEstimate>,
    /// `None` with fewer than [`TrendOptions::min_runs`] used runs.
    pub fit: Option<TrendFit>,
    pub change_points: Vec<ChangePoint>,
    pub alert: Option<Alert>,
    /// `None` when the fit does not grow or has crossed already.
    pub forecast: Option<Forecast>,
    pub warnings: Vec<String>,
}

/// An RFC 3339 instant.
pub fn parse_time(s: &str) -> Option<DateTime<Utc>> {
    DateTime::parse_from_rfc3339(s.trim())
        .ok()
        .map(|d| d.with_timezone(&Utc))
}

/// An instant as RFC 3339 to the second, in UTC.
pub fn format_time(t: DateTime<Utc>) -> String {
    t.to_rfc3339_opts(SecondsFormat::Secs, true)
}

/// The RFC 3339 instant `days` days (to the second) after the instant
/// `start`; `None` when `start` is not RFC 3339 or the result is out of
/// range.
pub fn days_after(start: &str, days: f64) -> Option<String> {
    let t = parse_time(start)?;
    let secs = (days * 86_400.0).round();
    if !secs.is_finite() || secs.abs() > 1e12 {
        return None;
    }
    Some(format_time(t + chrono::Duration::try_seconds(secs as i64)?))
}

/// Median of a slice (NaN-free); 0 for an empty one.
pub fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len();
    if m % 2 == 1 {
        v[m / 2]
    } else {
        0.5 * (v[m / 2 - 1] + v[m / 2])
    }
}

/// Theil–Sen line of `y` on `x`: (slope, intercept, slope_lo, slope_hi),
/// the interval at 95 % by Sen's method. Pairs with equal `x` are skipped.
pub fn theil_sen(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64, f64)> {
    let n = x.len();
    let mut s = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            let dx = x[j] - x[i];
            if dx.abs() > 0.0 {
                s.push((y[j] - y[i]) / dx);
            }
        }
    }
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let slope = median(&s);
    let r: Vec<f64> = x.iter().zip(y).map(|(a, b)| b - slope * a).collect();
    let intercept = median(&r);
    // Var(S) of Kendall's S without ties; the interval's ranks.
    let nf = n as f64;
    let var_s = nf * (nf - 1.0) * (2.0 * nf + 5.0) / 18.0;
    let c = 1.959_964 * var_s.sqrt();
    let nn = s.len() as f64;
    let lo_rank = ((nn - c) / 2.0).floor();
    let hi_rank = ((nn + c) / 2.0).ceil();
    let at = |r: f64| s[(r.max(1.0) as usize - 1).min(s.len() - 1)];
    Some((slope, intercept, at(lo_rank), at(hi_rank)))
}

/// Kendall's τ-a of `y` against `x`.
pub fn kendall_tau(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len();
    if n < 2 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            s += ((x[j] - x[i]) * (y[j] - y[i])).signum();
        }
    }
    s / (n * (n - 1) / 2) as f64
}

/// Sum of absolute deviations from the Theil–Sen line.
fn sad(x: &[f64], y: &[f64]) -> f64 {
    match theil_sen(x, y) {
        Some((b, a, _, _)) => x.iter().zip(y).map(|(u, v)| (v - a - b * u).abs()).sum(),
        None => {
            let m = median(y);
            y.iter().map(|v| (v - m).abs()).sum()
        }
    }
}

/// Change points of `y` on `x` by binary segmentation (indices of the first
/// point of each new segment, increasing). `half` is each point's stated
/// half-interval: a quarter of their sum is added to both sides' deviations,
/// so that a line fitting within the runs' own uncertainty better than
/// another is not a change; and the two sides' slope intervals must not
/// overlap (a change point is a change of the growth rate).
fn change_points(x: &[f64], y: &[f64], half: &[f64], opts: &TrendOptions) -> Vec<usize> {
    fn split(
        x: &[f64],
        y: &[f64],
        half: &[f64],
        off: usize,
        opts: &TrendOptions,
        out: &mut Vec<usize>,
    ) {
        let n = x.len();
        let m = opts.min_segment.max(2);
        if n < 2 * m {
            return;
        }
        let floor = 0.25 * half.iter().sum::<f64>() + 1e-12;
        let whole = sad(x, y) + floor;
        let mut best: Option<(usize, f64)> = None;
        for k in m..=n - m {
            let s = sad(&x[..k], &y[..k]) + sad(&x[k..], &y[k..]) + floor;
            if best.is_none_or(|(_, b)| s < b) {
                best = Some((k, s));
            }
        }
        let Some((k, s)) = best else { return };
        let nf = n as f64;
        if nf * (whole / s).ln() <= opts.change_penalty * nf.ln() {
            return;
        }
        let (Some(a), Some(b)) = (theil_sen(&x[..k], &y[..k]), theil_sen(&x[k..], &y[k..])) else {
            return;
        };
        if !(b.2 > a.3 || b.3 < a.2) {
            return;
        }
        split(&x[..k], &y[..k], &half[..k], off, opts, out);
        out.push(off + k);
        split(&x[k..], &y[k..], &half[k..], off + k, opts, out);
    }
    let mut out = Vec::new();
    split(x, y, half, 0, opts, &mut out);
    out
}

/// The trend of `estimates` (one table and axis): runs ordered by
/// `started_at` (then by name), a run without a readable `started_at` left
/// out with the reason; the fit, change points, alert and forecast on the
/// used runs. Fails only on invalid options.
pub fn trend(
    table: &str,
    axis: &str,
    estimates: &[RunEstimate],
    opts: &TrendOptions,
) -> Result<Trend> {
    if !(opts.threshold.is_finite() && opts.threshold > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "threshold",
            value: opts.threshold,
            expected: "a fraction of the spool span above 0",
        });
    }
    let runs = placed_in_time(estimates);
    let used: Vec<Used> = runs
        .iter()
        .filter_map(|(t, e)| match (t, e.used, e.estimate) {
            (Some(t), true, Some(v)) => Some((*t, e, v)),
            _ => None,
        })
        .collect();
    let mut warnings = Vec::new();
    let left_out = runs.len() - used.len();
    if left_out > 0 {
        warnings.push(format!(
            "{left_out} of {} runs left out (see each run's reason)",
            runs.len()
        ));
    }
    let mut out = Trend {
        table: table.to_string(),
        axis: axis.to_string(),
        threshold: opts.threshold,
        runs: runs.iter().map(|(_, e)| e.clone()).collect(),
        fit: None,
        change_points: Vec::new(),
        alert: threshold_alert(&used, opts.threshold),
        forecast: None,
        warnings,
    };
    if used.len() < opts.min_runs.max(2) {
        out.warnings.push(format!(
            "{} usable runs: a trend needs at least {}",
            used.len(),
            opts.min_runs.max(2)
        ));
        return Ok(out);
    }
    fit_used_runs(&used, opts, &mut out);
    Ok(out)
}

/// A used run: its instant, its estimate and the estimated value.
type Used<'a> = (DateTime<Utc>, &'a RunEstimate, f64);

/// The runs in `started_at` order (then by name), each with its instant;
/// a run whose `started_at` cannot be read is no longer used, with the
/// reason.
fn placed_in_time(estimates: &[RunEstimate]) -> Vec<(Option<DateTime<Utc>>, RunEstimate)> {
    let mut runs: Vec<(Option<DateTime<Utc>>, RunEstimate)> = estimates
        .iter()
        .map(|e| {
            let t = parse_time(&e.started_at);
            let mut e = e.clone();
            if t.is_none() && e.used {
                e.used = false;
                e.reason = Some(if e.started_at.is_empty() {
                    "no `started_at` metadata: the run cannot be placed in time, left out".into()
                } else {
                    format!(
                        "`started_at` = {:?} is not an RFC 3339 instant (e.g. 2026-03-04T09:12:00Z), left out",
                        e.started_at
                    )
                });
            }
            (t, e)
        })
        .collect();
    runs.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.run.cmp(&b.1.run)));
    runs
}

/// The alert on the threshold: the first used run above it.
fn threshold_alert(used: &[Used], threshold: f64) -> Option<Alert> {
    let (t, e, v) = used.iter().find(|(_, _, v)| *v > threshold)?;
    Some(Alert {
        run: e.run.clone(),
        started_at: format_time(*t),
        kind: "threshold",
        reason: format!(
            "stiction {v:.4} of the spool span ({:.4}–{:.4}) is over the threshold {}: change the valve",
            e.lo.unwrap_or(*v),
            e.hi.unwrap_or(*v),
            threshold
        ),
    })
}

/// The change points, the alert on a rate jump when none is on the
/// threshold, the fit of the last segment and the forecast, on enough used
/// runs.
fn fit_used_runs(used: &[Used], opts: &TrendOptions, out: &mut Trend) {
    let t0 = used[0].0;
    let days: Vec<f64> = used
        .iter()
        .map(|(t, _, _)| (*t - t0).num_milliseconds() as f64 / 86_400_000.0)
        .collect();
    let y: Vec<f64> = used.iter().map(|u| u.2).collect();
    let half: Vec<f64> = used
        .iter()
        .map(|u| match (u.1.lo, u.1.hi) {
            (Some(lo), Some(hi)) => 0.5 * (hi - lo),
            _ => 0.0,
        })
        .collect();
    let cps = change_points(&days, &y, &half, opts);
    let mut bounds = vec![0];
    bounds.extend(&cps);
    bounds.push(used.len());
    out.change_points = changes_of_rate(used, &days, &y, &bounds, opts.rate_jump_factor);
    if out.alert.is_none() {
        out.alert = rate_jump_alert(&out.change_points);
    }
    // The fit and the forecast are on the last segment.
    let a = *bounds[bounds.len() - 2..].first().unwrap_or(&0);
    let Some(fit) = last_segment_fit(used, &days, &y, a) else {
        out.warnings
            .push("the last segment's runs share one instant: no slope".into());
        return;
    };
    out.fit = Some(fit);
    out.forecast = forecast(used, &days, &y, a, opts);
}

/// The change of slope at each change point (`bounds` holds 0, the change
/// points and the number of runs), a rate jump where the new slope is
/// `rate_jump_factor` times the old one and its lower bound above 0.
fn changes_of_rate(
    used: &[Used],
    days: &[f64],
    y: &[f64],
    bounds: &[usize],
    rate_jump_factor: f64,
) -> Vec<ChangePoint> {
    let mut out = Vec::new();
    for w in 0..bounds.len().saturating_sub(2) {
        let (a, b, c) = (bounds[w], bounds[w + 1], bounds[w + 2]);
        let before = theil_sen(&days[a..b], &y[a..b]);
        let after = theil_sen(&days[b..c], &y[b..c]);
        let (Some(before), Some(after)) = (before, after) else {
            continue;
        };
        let floor = 1e-7; // per day: 0.0000365 of the span a year
        let rate_jump = after.0 >= rate_jump_factor * before.0.max(floor) && after.2 > 0.0;
        out.push(ChangePoint {
            run: used[b].1.run.clone(),
            started_at: format_time(used[b].0),
            slope_before_per_day: before.0,
            slope_after_per_day: after.0,
            rate_jump,
        });
    }
    out
}

/// The alert on the first change point where the growth rate jumped.
fn rate_jump_alert(change_points: &[ChangePoint]) -> Option<Alert> {
    let cp = change_points.iter().find(|c| c.rate_jump)?;
    Some(Alert {
        run: cp.run.clone(),
        started_at: cp.started_at.clone(),
        kind: "rate_jump",
        reason: format!(
            "the stiction's growth jumped from {:.2e} to {:.2e} of the span per day",
            cp.slope_before_per_day, cp.slope_after_per_day
        ),
    })
}

/// The Theil–Sen fit of the runs from `a` on; `None` when they share one
/// instant.
fn last_segment_fit(used: &[Used], days: &[f64], y: &[f64], a: usize) -> Option<TrendFit> {
    let (xs, ys) = (&days[a..], &y[a..]);
    let (slope, intercept, s_lo, s_hi) = theil_sen(xs, ys)?;
    let last = days[days.len() - 1];
    Some(TrendFit {
        method: "theil_sen",
        runs: xs.len(),
        since: format_time(used[a].0),
        slope_per_day: slope,
        slope_lo_per_day: s_lo,
        slope_hi_per_day: s_hi,
        level_at_last: intercept + slope * last,
        kendall_tau: kendall_tau(days, y),
    })
}

/// The forecast: where the recent growth (the last `forecast_runs` of the
/// segment from `a`) reaches the threshold, with the dates of its bounds;
/// `None` when it does not grow, has crossed already or crosses beyond any
/// date.
fn forecast(
    used: &[Used],
    days: &[f64],
    y: &[f64],
    a: usize,
    opts: &TrendOptions,
) -> Option<Forecast> {
    let last = days[days.len() - 1];
    let f0 = a.max(days.len().saturating_sub(opts.forecast_runs.max(3)));
    let (fx, fy) = (&days[f0..], &y[f0..]);
    let (fb, fa, fb_lo, fb_hi) = theil_sen(fx, fy)?;
    if !(fb > 0.0 && fa + fb * last < opts.threshold) {
        return None;
    }
    let t0 = used[0].0;
    let day_of = |d: f64| t0 + chrono::Duration::seconds((d * 86_400.0).round() as i64);
    let cross = (opts.threshold - fa) / fb;
    // The bounds' lines through the median point, moved by the median's
    // standard error (1.2533 · 1.4826 · MAD / √n).
    let (xm, ym) = (median(fx), median(fy));
    let res: Vec<f64> = fx.iter().zip(fy).map(|(u, v)| v - fa - fb * u).collect();
    let mad = median(&res.iter().map(|r| r.abs()).collect::<Vec<_>>());
    let se = 1.2533 * 1.4826 * mad / (fx.len() as f64).sqrt();
    let through = |b: f64, y0: f64| (b > 0.0).then(|| xm + (opts.threshold - y0) / b);
    let lo = through(fb_hi, ym + se)
        .unwrap_or(cross)
        .min(cross)
        .max(last);
    let hi = through(fb_lo, ym - se).map(|h| h.max(cross));
    // Days beyond ~270 years do not fit a date; say "not in sight".
    let ok = |d: f64| d.is_finite() && d < 1e5;
    ok(cross).then(|| Forecast {
        crossing_date: format_time(day_of(cross)),
        lo_date: format_time(day_of(lo)),
        hi_date: hi.filter(|h| ok(*h)).map(|h| format_time(day_of(h))),
        days_from_last: cross - last,
        runs: fx.len(),
        since: format_time(used[f0].0),
    })
}

/// The whole path from logs to trend: each run's estimate on `reference`
/// ([`crate::stiction_estimate::estimate_runs`], on every core), then
/// [`trend`]. `runs` are `(run, started_at)`.
pub fn trend_of_runs(
    table: &str,
    axis: &str,
    runs: &[(crate::checking::fit::RunData, String)],
    reference: &fmscope_plant::Model,
    estimate: &crate::stiction_estimate::EstimateOptions,
    opts: &TrendOptions,
) -> Result<Trend> {
    let est = crate::stiction_estimate::estimate_runs(runs, reference, estimate)?;
    trend(table, axis, &est, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stiction_estimate::EstimateSource;

    #[test]
    fn days_after_crosses_months_and_leap_days() {
        // 2028 is a leap year: 60 days after 2028-01-01 is 1 March (Feb
        // has 29 days); half a day adds 12 h.
        assert_eq!(
            days_after("2028-01-01T09:00:00Z", 60.5).as_deref(),
            Some("2028-03-01T21:00:00Z")
        );
        assert_eq!(days_after("not a date", 1.0), None);
        assert_eq!(days_after("2028-01-01T09:00:00Z", f64::NAN), None);
    }

    fn est(name: &str, at: &str, v: f64) -> RunEstimate {
        RunEstimate {
            run: name.into(),
            started_at: at.into(),
            test: "sine 1 5".into(),
            estimate: Some(v),
            lo: Some(v - 0.001),
            hi: Some(v + 0.001),
            source: EstimateSource::Fit,
            used: true,
            reason: None,
            reversals: 8,
            window_estimates: vec![v; 4],
            dither_amp_v: Some(0.2),
            stuck_time_pct: None,
        }
    }

    /// An exact line with one outlier: Theil–Sen's slope is the line's to
    /// 1e-12 (the outlier moves at most a few of the 45 pairwise slopes).
    #[test]
    fn theil_sen_ignores_an_outlier() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let mut y: Vec<f64> = x.iter().map(|x| 0.5 + 2.0 * x).collect();
        y[3] = 100.0;
        let (b, a, lo, hi) = theil_sen(&x, &y).unwrap();
        assert!(
            (b - 2.0).abs() < 1e-12 && (a - 0.5).abs() < 1e-12,
            "{b} {a}"
        );
        assert!(lo <= 2.0 && hi >= 2.0);
    }

    /// Weekly runs growing 1e-4 per day from 0.005: the fit's slope is
    /// exact, the threshold alert fires on the first run above 0.02 (day
    /// 150.5 → the run of day 154, the 23rd), the forecast made on the runs
    /// before it crosses on day 150 ± 0 (an exact line has a zero-width
    /// interval of slopes).
    #[test]
    fn an_exact_line_alerts_and_forecasts_exactly() {
        let t0 = parse_time("2026-01-05T09:00:00Z").unwrap();
        let runs: Vec<RunEstimate> = (0..40)
            .map(|k| {
                let d = 7.0 * k as f64;
                let at = format_time(t0 + chrono::Duration::days(7 * k));
                est(&format!("r{k:02}"), &at, 0.005 + 1e-4 * d)
            })
            .collect();
        let tr = trend("fms-1", "inner", &runs, &TrendOptions::default()).unwrap();
        let fit = tr.fit.as_ref().unwrap();
        assert!((fit.slope_per_day - 1e-4).abs() < 1e-12);
        assert!(tr.change_points.is_empty(), "{:?}", tr.change_points);
        let a = tr.alert.as_ref().unwrap();
        assert_eq!((a.kind, a.run.as_str()), ("threshold", "r22"));
        let early = trend("fms-1", "inner", &runs[..20], &TrendOptions::default()).unwrap();
        let f = early.forecast.unwrap();
        assert_eq!(
            f.crossing_date,
            format_time(t0 + chrono::Duration::days(150))
        );
        assert_eq!(f.lo_date, f.crossing_date);
        assert_eq!(f.hi_date.as_deref(), Some(f.crossing_date.as_str()));
    }

    /// Flat, then growing: one change point at the onset, found at the
    /// onset's run; shuffled input gives the same trend.
    #[test]
    fn a_kink_is_one_change_point_and_order_does_not_matter() {
        let t0 = parse_time("2026-01-05T09:00:00Z").unwrap();
        let runs: Vec<RunEstimate> = (0..30)
            .map(|k| {
                let d = 7.0 * k as f64;
                let v = 0.002 + if k >= 12 { 2e-4 * (d - 84.0) } else { 0.0 };
                let jitter = 1e-4 * ((k * 7919) % 11) as f64 / 11.0;
                let at = format_time(t0 + chrono::Duration::days(7 * k));
                est(&format!("r{k:02}"), &at, v + jitter)
            })
            .collect();
        let tr = trend("fms-1", "inner", &runs, &TrendOptions::default()).unwrap();
        assert_eq!(tr.change_points.len(), 1, "{:?}", tr.change_points);
        let cp = &tr.change_points[0];
        assert!(["r12", "r13"].contains(&cp.run.as_str()), "{cp:?}");
        assert!(cp.rate_jump);
        let mut shuffled = runs.clone();
        shuffled.reverse();
        shuffled.swap(3, 17);
        let tr2 = trend("fms-1", "inner", &shuffled, &TrendOptions::default()).unwrap();
        assert_eq!(tr, tr2);
    }

    /// A run without `started_at` is left out with the reason.
    #[test]
    fn a_run_without_started_at_is_left_out() {
        let runs = vec![
            est("a", "2026-01-01T00:00:00Z", 0.01),
            est("b", "", 0.01),
            est("c", "yesterday", 0.01),
            est("d", "2026-01-08T00:00:00Z", 0.011),
            est("e", "2026-01-15T00:00:00+01:00", 0.012),
        ];
        let tr = trend("t", "a", &runs, &TrendOptions::default()).unwrap();
        let b = tr.runs.iter().find(|r| r.run == "b").unwrap();
        assert!(!b.used && b.reason.as_ref().unwrap().contains("started_at"));
        let c = tr.runs.iter().find(|r| r.run == "c").unwrap();
        assert!(!c.used && c.reason.as_ref().unwrap().contains("RFC 3339"));
        assert_eq!(tr.fit.as_ref().unwrap().runs, 3);
        let json = serde_json::to_value(&tr).unwrap();
        for key in [
            "table",
            "axis",
            "threshold",
            "runs",
            "fit",
            "change_points",
            "alert",
            "forecast",
        ] {
            assert!(json.get(key).is_some(), "{key}");
        }
    }
}
