//! Segmenting a run into test segments from the demand: steps, sine dwells
//! and sweeps (chirps, multisines, HWIL profiles), or by given time windows.
//!
//! The demand (`demand_pos`, before the limiter) is noise-free, so it is
//! classified sample by sample: *flat* where it changes by at most
//! [`SegmentOptions::flat_tol_deg`] per sample, a *step* where it jumps by
//! more than [`SegmentOptions::min_step_deg`] into a flat hold of at least
//! [`SegmentOptions::min_hold_s`], and *moving* elsewhere. A moving stretch
//! is cut at its crossings of its mid-range level; runs of at least
//! [`SegmentOptions::min_dwell_periods`] periods whose half-periods agree
//! within [`SegmentOptions::dwell_tolerance`] without drifting (a chirp
//! drifts, [`SegmentOptions::dwell_drift_tolerance`]) and whose half-cycle
//! peaks agree within [`SegmentOptions::dwell_amplitude_tolerance`] are sine
//! dwells, the rest sweeps.

use serde::Serialize;

use crate::error::Result;
use crate::signal::{check_finite, check_same_len, check_time, index_at};

/// What a segment is.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SegmentKind {
    /// A step of the demand at the segment's first sample.
    Step {
        /// Demand before the step \[deg\].
        demand_before_deg: f64,
        /// Demand after the step \[deg\].
        demand_after_deg: f64,
    },
    /// A sinusoidal demand at one frequency and amplitude.
    SineDwell {
        /// Frequency from the crossing rate \[Hz\] (refined by the fit later).
        freq_hz: f64,
        /// Half the peak-to-peak demand \[deg\].
        amplitude_deg: f64,
    },
    /// Any other moving demand: broadband analysis only.
    Sweep {
        /// Half the peak-to-peak demand \[deg\].
        amplitude_deg: f64,
    },
}

/// One test segment: samples `[start, end)` of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Segment {
    /// What it is.
    #[serde(flatten)]
    pub kind: SegmentKind,
    /// First sample index.
    pub start: usize,
    /// One past the last sample index.
    pub end: usize,
    /// Time of the first sample \[s\].
    pub t_start_s: f64,
    /// Time of the last sample \[s\].
    pub t_end_s: f64,
}

/// Thresholds of the automatic segmentation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentOptions {
    /// Largest per-sample change of a flat demand \[deg\] (default 1e-9).
    pub flat_tol_deg: f64,
    /// Smallest jump that counts as a step \[deg\] (default 1e-3).
    pub min_step_deg: f64,
    /// Shortest flat hold after a jump for it to be a step \[s\] (default 0.05).
    pub min_hold_s: f64,
    /// Fewest whole periods of a sine dwell (default 3).
    pub min_dwell_periods: usize,
    /// Relative agreement of each half-period of a dwell with its first
    /// (default 0.01; linear interpolation of the crossings errs by up to
    /// ~`(2π f/fs)³/24 / π` of a half-period, 4e-4 at `fs / 20`).
    pub dwell_tolerance: f64,
    /// Largest relative drift of the half-periods over a dwell: the least
    /// squares slope of half-period against its index times the count, over
    /// the mean (default 2e-4). A chirp is locally sine-like but its
    /// half-periods drift (the last 0.2 s of a 0.3 Hz/s chirp ending at 60 Hz:
    /// 1e-3); a dwell's drift only by crossing-interpolation scatter, below
    /// 1e-5 up to `fs / 80`.
    pub dwell_drift_tolerance: f64,
    /// Relative agreement of the half-cycle peaks within a dwell (default
    /// 0.02: sampled peaks of a sine at `f` miss the true peak by up to
    /// `(π f / fs)² / 2`, 1.2 % at `fs / 20`).
    pub dwell_amplitude_tolerance: f64,
    /// Shortest moving stretch outside dwells that is kept as a sweep \[s\]
    /// (default 1.0); shorter ones (ramps into a dwell) are dropped.
    pub min_sweep_s: f64,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            flat_tol_deg: 1e-9,
            min_step_deg: 1e-3,
            min_hold_s: 0.05,
            min_dwell_periods: 3,
            dwell_tolerance: 0.01,
            dwell_drift_tolerance: 2e-4,
            dwell_amplitude_tolerance: 0.02,
            min_sweep_s: 1.0,
        }
    }
}

/// A user-given time window and what to treat it as.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimeWindow {
    /// Start \[s\].
    pub t_start_s: f64,
    /// End \[s\].
    pub t_end_s: f64,
    /// What the window holds.
    pub kind: WindowKind,
}

/// What a [`TimeWindow`] holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowKind {
    /// Segment the window automatically.
    Auto,
    /// One step: at the largest demand jump in the window.
    Step,
    /// One sine dwell over the whole window.
    SineDwell,
    /// One sweep over the whole window.
    Sweep,
}

/// Relative drift of half-period durations `h.0` over the run: least-squares
/// slope against the index, times the count, over the mean.
fn drift(h: &[(f64, f64)]) -> f64 {
    let m = h.len() as f64;
    let xm = 0.5 * (m - 1.0);
    let ym = h.iter().map(|v| v.0).sum::<f64>() / m;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in h.iter().enumerate() {
        let dx = i as f64 - xm;
        sxy += dx * (v.0 - ym);
        sxx += dx * dx;
    }
    if sxx == 0.0 {
        0.0
    } else {
        (sxy / sxx * m / ym).abs()
    }
}

/// Half the peak-to-peak value of `x`.
fn half_peak_to_peak(x: &[f64]) -> f64 {
    let (mn, mx) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    0.5 * (mx - mn)
}

fn is_flat(d: &[f64], i: usize, tol: f64) -> bool {
    i > 0 && (d[i] - d[i - 1]).abs() <= tol
}

/// Automatic segmentation of the whole run (see the module doc).
pub fn detect_segments(t: &[f64], demand: &[f64], opts: &SegmentOptions) -> Result<Vec<Segment>> {
    check_time(t)?;
    check_finite("demand_pos", demand)?;
    check_same_len("t", t, "demand_pos", demand)?;
    Ok(detect_range(t, demand, 0, t.len(), opts))
}

/// Consecutive flat sample differences that make a hold: a sine sampled
/// symmetrically about its peak has one zero difference there, which must
/// not cut the sine in two.
const MIN_HOLD_SAMPLES: usize = 3;

fn detect_range(t: &[f64], d: &[f64], lo: usize, hi: usize, opts: &SegmentOptions) -> Vec<Segment> {
    let mut out = Vec::new();
    // hold[i]: sample i ends a flat difference that belongs to a run of at
    // least MIN_HOLD_SAMPLES flat differences.
    let mut hold = vec![false; hi];
    let mut i = lo + 1;
    while i < hi {
        if is_flat(d, i, opts.flat_tol_deg) {
            let mut j = i;
            while j < hi && is_flat(d, j, opts.flat_tol_deg) {
                j += 1;
            }
            if j - i >= MIN_HOLD_SAMPLES {
                hold[i..j].iter_mut().for_each(|h| *h = true);
            }
            i = j;
        } else {
            i += 1;
        }
    }
    let mut i = lo + 1;
    let mut moving_start: Option<usize> = None;
    let flush = |out: &mut Vec<Segment>, a: usize, b: usize| {
        if b > a + 2 {
            classify_moving(t, d, a, b, opts, out);
        }
    };
    while i < hi {
        let jump = (d[i] - d[i - 1]).abs();
        // A jump is a step only out of a hold, or when it dwarfs the motion
        // just before it (a step straight out of a sine); a moving demand
        // that stops is not a step.
        let before = if i >= 2 {
            (d[i - 1] - d[i - 2]).abs()
        } else {
            0.0
        };
        if jump > opts.min_step_deg && (before <= opts.flat_tol_deg || jump > 10.0 * before) {
            // Step if a flat hold of at least min_hold_s follows.
            let mut j = i + 1;
            while j < hi && is_flat(d, j, opts.flat_tol_deg) {
                j += 1;
            }
            if t[j - 1] - t[i] >= opts.min_hold_s {
                if let Some(a) = moving_start.take() {
                    flush(&mut out, a, i);
                }
                out.push(Segment {
                    kind: SegmentKind::Step {
                        demand_before_deg: d[i - 1],
                        demand_after_deg: d[i],
                    },
                    start: i,
                    end: j,
                    t_start_s: t[i],
                    t_end_s: t[j - 1],
                });
                i = j;
                continue;
            }
        }
        if hold[i] {
            if let Some(a) = moving_start.take() {
                flush(&mut out, a, i);
            }
        } else if moving_start.is_none() {
            moving_start = Some(i - 1);
        }
        i += 1;
    }
    if let Some(a) = moving_start {
        flush(&mut out, a, hi);
    }
    out
}

/// Cuts the moving stretch `[a, b)` into dwells and sweeps.
fn classify_moving(
    t: &[f64],
    d: &[f64],
    a: usize,
    b: usize,
    opts: &SegmentOptions,
    out: &mut Vec<Segment>,
) {
    let seg = &d[a..b];
    let (mn, mx) = seg
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let mid = 0.5 * (mn + mx);
    // Crossing sample indices (first sample on the new side) and instants.
    let mut cross: Vec<(usize, f64)> = Vec::new();
    // A sine that starts rising exactly at its mid level (the usual
    // generator start) crosses at its first sample.
    if b > a + 1 && (d[a] - mid).abs() <= 1e-9 * (mx - mn) && d[a + 1] > d[a] {
        cross.push((a, t[a]));
    }
    for i in a + 1..b {
        let (p, q) = (d[i - 1] - mid, d[i] - mid);
        if (p < 0.0 && q >= 0.0) || (p >= 0.0 && q < 0.0) {
            let w = p / (p - q);
            cross.push((i, t[i - 1] + w * (t[i] - t[i - 1])));
        }
    }
    // Half-period j spans crossings j..j+1, with duration h and peak |d-mid|.
    let halves: Vec<(f64, f64)> = cross
        .windows(2)
        .map(|w| {
            let pk = d[w[0].0..w[1].0]
                .iter()
                .map(|v| (v - mid).abs())
                .fold(0.0, f64::max);
            (w[1].1 - w[0].1, pk)
        })
        .collect();
    let tol = opts.dwell_tolerance;
    let mut dwells: Vec<(usize, usize)> = Vec::new(); // half-period index ranges [j0, j1)
    let mut j0 = 0;
    while j0 < halves.len() {
        let (h0, p0) = halves[j0];
        let mut j1 = j0 + 1;
        while j1 < halves.len()
            && ((halves[j1].0 - h0) / h0).abs() <= tol
            && ((halves[j1].1 - p0) / p0.max(1e-300)).abs() <= opts.dwell_amplitude_tolerance
        {
            j1 += 1;
        }
        if j1 - j0 >= 2 * opts.min_dwell_periods
            && drift(&halves[j0..j1]) <= opts.dwell_drift_tolerance
        {
            // Keep an even number of half-periods: whole periods.
            let j1e = j0 + 2 * ((j1 - j0) / 2);
            dwells.push((j0, j1e));
            j0 = j1e;
        } else {
            j0 += 1;
        }
    }
    let mut cursor = a;
    let sweep = |out: &mut Vec<Segment>, s: usize, e: usize| {
        if e > s + 2 && t[e - 1] - t[s] >= opts.min_sweep_s {
            let amp = half_peak_to_peak(&d[s..e]);
            out.push(Segment {
                kind: SegmentKind::Sweep { amplitude_deg: amp },
                start: s,
                end: e,
                t_start_s: t[s],
                t_end_s: t[e - 1],
            });
        }
    };
    for (j0, j1) in dwells {
        let (s, e) = (cross[j0].0, cross[j1].0);
        sweep(out, cursor, s);
        let half_mean: f64 = halves[j0..j1].iter().map(|h| h.0).sum::<f64>() / (j1 - j0) as f64;
        let (mn, mx) = d[s..e]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        out.push(Segment {
            kind: SegmentKind::SineDwell {
                freq_hz: 0.5 / half_mean,
                amplitude_deg: 0.5 * (mx - mn),
            },
            start: s,
            end: e,
            t_start_s: t[s],
            t_end_s: t[e - 1],
        });
        cursor = e;
    }
    sweep(out, cursor, b);
}

/// Segments from user-given windows: each window becomes one segment of
/// its kind (`Auto` windows are segmented automatically inside). Windows
/// outside the run, holding fewer than 3 samples, or sine-dwell windows
/// whose demand has no frequency, are skipped and named in the returned
/// warnings.
pub fn segments_from_windows(
    t: &[f64],
    demand: &[f64],
    windows: &[TimeWindow],
    opts: &SegmentOptions,
) -> Result<(Vec<Segment>, Vec<String>)> {
    check_time(t)?;
    check_finite("demand_pos", demand)?;
    check_same_len("t", t, "demand_pos", demand)?;
    let mut out = Vec::new();
    let mut warnings = Vec::new();
    for w in windows {
        let (s, e) = (
            index_at(t, w.t_start_s),
            index_at(t, w.t_end_s).min(t.len()),
        );
        if w.t_end_s.partial_cmp(&w.t_start_s) != Some(std::cmp::Ordering::Greater) || e < s + 3 {
            warnings.push(format!(
                "window {:.3}–{:.3} s holds fewer than 3 samples of the run: skipped",
                w.t_start_s, w.t_end_s
            ));
            continue;
        }
        let seg = &demand[s..e];
        let amp = half_peak_to_peak(seg);
        match w.kind {
            WindowKind::Auto => out.extend(detect_range(t, demand, s, e, opts)),
            WindowKind::Step => {
                let k = (s + 1..e)
                    .max_by(|&a, &b| {
                        (demand[a] - demand[a - 1])
                            .abs()
                            .total_cmp(&(demand[b] - demand[b - 1]).abs())
                    })
                    .unwrap_or(s + 1);
                out.push(Segment {
                    kind: SegmentKind::Step {
                        demand_before_deg: demand[k - 1],
                        demand_after_deg: demand[k],
                    },
                    start: k,
                    end: e,
                    t_start_s: t[k],
                    t_end_s: t[e - 1],
                });
            }
            WindowKind::SineDwell => {
                match crate::measures::sine::estimate_frequency_hz(&t[s..e], seg) {
                    Ok(freq_hz) => out.push(Segment {
                        kind: SegmentKind::SineDwell {
                            freq_hz,
                            amplitude_deg: amp,
                        },
                        start: s,
                        end: e,
                        t_start_s: t[s],
                        t_end_s: t[e - 1],
                    }),
                    Err(err) => warnings.push(format!(
                        "sine-dwell window {:.3}–{:.3} s skipped: {err}",
                        w.t_start_s, w.t_end_s
                    )),
                }
            }
            WindowKind::Sweep => out.push(Segment {
                kind: SegmentKind::Sweep { amplitude_deg: amp },
                start: s,
                end: e,
                t_start_s: t[s],
                t_end_s: t[e - 1],
            }),
        }
    }
    Ok((out, warnings))
}
