//! The band a sweep excites, read from the demand itself: [`sweep_band_hz`]
//! follows a chirp's instantaneous frequency through its half-periods, so
//! no frequency-response bin below a chirp's start or above its end is
//! reported (the leakage of its abrupt start and end puts demand power
//! there, 13 dB below the band at 0.6 f0 for a log chirp, which a level
//! threshold cannot tell from the band's own 1/f fall). Demands that are not
//! one monotone sweep (multisines, HWIL profiles) have no such band; their
//! bins are selected by the demand's level and the estimate's coherence.

use serde::Serialize;

/// The instantaneous-frequency range of a monotone sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepBand {
    /// Lowest instantaneous frequency \[Hz\].
    pub f_lo_hz: f64,
    /// Highest instantaneous frequency \[Hz\].
    pub f_hi_hz: f64,
}

/// Fewest half-periods for a demand to be judged a sweep.
pub const MIN_SWEEP_HALF_PERIODS: usize = 8;

/// Largest factor by which one half-period's frequency may fall below the
/// highest frequency before it in an up-sweep (or rise above the lowest in a
/// down-sweep): 1.2, far more than the crossing interpolation's jitter and
/// far less than a multisine's irregular crossings.
pub const MONOTONE_TOLERANCE: f64 = 1.2;

/// Largest factor by which an edge of the band may be extrapolated beyond
/// the nearest half-period's frequency (1.5: the horizon is at most 1.5
/// half-periods).
pub const MAX_EDGE_EXTRAPOLATION: f64 = 1.5;

/// The band `[f_lo, f_hi]` that the demand `d` (sampled at `t`) sweeps, if
/// it is one monotone sweep, up or down; `None` otherwise (and for
/// mismatched lengths or a non-finite sample).
///
/// Crossings of the mid-range level, interpolated linearly, cut the demand
/// into half-periods of frequency `1 / (2 h)`, each the mean instantaneous
/// frequency over the half-period. The sequence must be monotone within
/// [`MONOTONE_TOLERANCE`]; the band's edges are the frequencies at the
/// segment's first and last samples, extrapolated log-linearly in time from
/// the first (last) three half-periods (exact for a log chirp, and within
/// the curvature of the sweep law otherwise: a linear sweep is concave in
/// log frequency, so its low edge comes out high, on the safe side), and
/// never beyond the half-periods' own range by more than a factor
/// [`MAX_EDGE_EXTRAPOLATION`].
pub fn sweep_band_hz(t: &[f64], d: &[f64]) -> Option<SweepBand> {
    if t.len() != d.len() || t.len() < 3 || t.iter().chain(d).any(|v| !v.is_finite()) {
        return None;
    }
    let (mn, mx) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if mx <= mn {
        return None;
    }
    let mid = 0.5 * (mn + mx);
    let mut cross: Vec<f64> = Vec::new();
    // A sweep that starts at (or a rounding above) its mid level, rising
    // (the usual generator start), crosses at its first sample; one that
    // starts a rounding below it is caught by the loop.
    if d[0] >= mid && d[0] - mid <= 1e-9 * (mx - mn) && d[1] > d[0] {
        cross.push(t[0]);
    }
    for i in 1..d.len() {
        let (p, q) = (d[i - 1] - mid, d[i] - mid);
        if (p < 0.0 && q >= 0.0) || (p >= 0.0 && q < 0.0) {
            cross.push(t[i - 1] + p / (p - q) * (t[i] - t[i - 1]));
        }
    }
    // (mid time, ln frequency) of each half-period.
    let halves: Vec<(f64, f64)> = cross
        .windows(2)
        .map(|w| (0.5 * (w[0] + w[1]), (0.5 / (w[1] - w[0])).ln()))
        .collect();
    if halves.len() < MIN_SWEEP_HALF_PERIODS {
        return None;
    }
    let tol = MONOTONE_TOLERANCE.ln();
    let up = halves[halves.len() - 1].1 >= halves[0].1;
    let mut extreme = halves[0].1;
    for h in &halves[1..] {
        let ok = if up {
            h.1 >= extreme - tol
        } else {
            h.1 <= extreme + tol
        };
        if !ok {
            return None;
        }
        extreme = if up {
            extreme.max(h.1)
        } else {
            extreme.min(h.1)
        };
    }
    // Log-linear extrapolation to time `at` from the half-periods `h`
    // (least squares over them), limited to MAX_EDGE_EXTRAPOLATION.
    let extrapolate = |h: &[(f64, f64)], at: f64| {
        let m = h.len() as f64;
        let tm = h.iter().map(|v| v.0).sum::<f64>() / m;
        let gm = h.iter().map(|v| v.1).sum::<f64>() / m;
        let (sxy, sxx) = h.iter().fold((0.0, 0.0), |(a, b), v| {
            (a + (v.0 - tm) * (v.1 - gm), b + (v.0 - tm) * (v.0 - tm))
        });
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let g = gm + slope * (at - tm);
        let span = MAX_EDGE_EXTRAPOLATION.ln();
        let nearest = if (at - h[0].0).abs() < (at - h[h.len() - 1].0).abs() {
            h[0].1
        } else {
            h[h.len() - 1].1
        };
        g.clamp(nearest - span, nearest + span)
    };
    let g_start = extrapolate(&halves[..3], t[0]);
    let g_end = extrapolate(&halves[halves.len() - 3..], t[t.len() - 1]);
    let lo_seen = halves.iter().map(|h| h.1).fold(f64::INFINITY, f64::min);
    let hi_seen = halves.iter().map(|h| h.1).fold(f64::NEG_INFINITY, f64::max);
    let (g_lo, g_hi) = if up {
        (g_start.min(lo_seen), g_end.max(hi_seen))
    } else {
        (g_end.min(lo_seen), g_start.max(hi_seen))
    };
    Some(SweepBand {
        f_lo_hz: g_lo.exp(),
        f_hi_hz: g_hi.exp(),
    })
}

/// Largest `1 − r` of the normalised correlation between the demand and its
/// shift by `P` samples for `P` to be a candidate period (1e-9; checked
/// exactly afterwards).
const PERIOD_CORRELATION_TOL: f64 = 1e-9;

/// Largest mean squared difference between the demand and its shift by one
/// period, relative to the demand's variance, for it to count as periodic
/// (1e-12: a computed demand repeats to rounding; a smooth non-periodic one
/// differs by (ω P/fs)² ≫ 1e-12 at any shift that correlates to 1e-9).
const PERIOD_EXACT_TOL: f64 = 1e-12;

/// The period of `d` in samples, if `d` repeats exactly (to rounding) with
/// a period `P` that fits at least twice: the smallest such `P`. Found from
/// the autocorrelation (FFT) and checked sample by sample. A periodic
/// demand analysed on whole periods has empty DFT bins between its lines,
/// where the transient can be measured ([`crate::measures::lpm::local_frf`]).
pub fn period_samples(d: &[f64]) -> Option<usize> {
    use rustfft::{FftPlanner, num_complex::Complex64};
    let n = d.len();
    if n < 8 || d.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = d.iter().map(|v| v - mean).collect();
    let energy: f64 = x.iter().map(|v| v * v).sum();
    if energy <= 0.0 {
        return None;
    }
    let m = (2 * n).next_power_of_two();
    let mut buf: Vec<Complex64> = x
        .iter()
        .map(|&v| Complex64::new(v, 0.0))
        .chain(std::iter::repeat(Complex64::new(0.0, 0.0)))
        .take(m)
        .collect();
    let mut planner = FftPlanner::<f64>::new();
    planner.plan_fft_forward(m).process(&mut buf);
    buf.iter_mut()
        .for_each(|z| *z = Complex64::new(z.norm_sqr(), 0.0));
    planner.plan_fft_inverse(m).process(&mut buf);
    // prefix[i] = Σ_{j<i} x_j²
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for v in &x {
        prefix.push(prefix[prefix.len() - 1] + v * v);
    }
    for p in 1..=n / 2 {
        let head = prefix[n - p];
        let tail = prefix[n] - prefix[p];
        if head <= 0.0 || tail <= 0.0 {
            continue;
        }
        let r = buf[p].re / m as f64 / (head * tail).sqrt();
        if r < 1.0 - PERIOD_CORRELATION_TOL {
            continue;
        }
        let diff: f64 = (0..n - p).map(|i| (x[i + p] - x[i]).powi(2)).sum();
        if diff <= PERIOD_EXACT_TOL * energy * (n - p) as f64 / n as f64 {
            return Some(p);
        }
    }
    None
}
