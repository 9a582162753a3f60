//! Input checks and the small sampled-signal helpers every method shares.

use crate::error::{AnalysisError, Result};

/// Largest magnitude accepted for any sample (1e12, in the signal's unit):
/// far beyond any physical angle, rate, pressure or time of a run, and small
/// enough that sums of squares of millions of samples stay finite.
pub const MAX_ABS_SAMPLE: f64 = 1e12;

/// Fails unless `x` is non-empty and every sample is finite and within
/// ±[`MAX_ABS_SAMPLE`].
pub fn check_finite(signal: &'static str, x: &[f64]) -> Result<()> {
    if x.is_empty() {
        return Err(AnalysisError::Empty { signal });
    }
    match x
        .iter()
        .position(|v| !v.is_finite() || v.abs() > MAX_ABS_SAMPLE)
    {
        Some(index) => Err(AnalysisError::NonFinite { signal, index }),
        None => Ok(()),
    }
}

/// Fails unless both slices have the same length.
pub fn check_same_len(a: &'static str, xa: &[f64], b: &'static str, xb: &[f64]) -> Result<()> {
    if xa.len() != xb.len() {
        return Err(AnalysisError::LengthMismatch {
            a,
            len_a: xa.len(),
            b,
            len_b: xb.len(),
        });
    }
    Ok(())
}

/// Fails unless `t` is finite and strictly increasing.
pub fn check_time(t: &[f64]) -> Result<()> {
    check_finite("t", t)?;
    match t.windows(2).position(|w| w[1] <= w[0]) {
        Some(i) => Err(AnalysisError::TimeNotIncreasing { index: i + 1 }),
        None => Ok(()),
    }
}

/// Largest relative deviation of one sample interval from the mean interval
/// that the FFT-based methods accept (10 %).
pub const UNIFORM_TOLERANCE: f64 = 0.10;

/// Sample rate \[Hz\] of a uniformly sampled time vector `t` \[s\]:
/// `(n - 1) / (t_last - t_first)`. Fails on fewer than two samples or when one
/// interval deviates from the mean by more than [`UNIFORM_TOLERANCE`].
pub fn sample_rate_hz(t: &[f64]) -> Result<f64> {
    check_time(t)?;
    if t.len() < 2 {
        return Err(AnalysisError::TooShort {
            what: "sample rate",
            needed: "2 samples".into(),
            got: format!("{} sample", t.len()),
        });
    }
    let mean_dt_s = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    for (i, w) in t.windows(2).enumerate() {
        let dt_s = w[1] - w[0];
        if ((dt_s - mean_dt_s) / mean_dt_s).abs() > UNIFORM_TOLERANCE {
            return Err(AnalysisError::NonUniformSampling {
                index: i + 1,
                dt_s,
                mean_dt_s,
                tolerance_pct: UNIFORM_TOLERANCE * 100.0,
            });
        }
    }
    Ok(1.0 / mean_dt_s)
}

/// Linear interpolation of `(t, x)` at `t_new` (held constant outside `t`).
/// `t` must be strictly increasing and as long as `x`.
pub fn interp_linear(t: &[f64], x: &[f64], t_new: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(t_new.len());
    let mut j = 0usize;
    let n = t.len();
    for &tq in t_new {
        if tq <= t[0] {
            out.push(x[0]);
            continue;
        }
        if tq >= t[n - 1] {
            out.push(x[n - 1]);
            continue;
        }
        while j + 1 < n && t[j + 1] < tq {
            j += 1;
        }
        // Now t[j] < tq <= t[j + 1] (or j restarted for a non-sorted query).
        if t[j] > tq {
            j = t.partition_point(|&v| v < tq).saturating_sub(1);
        }
        let w = (tq - t[j]) / (t[j + 1] - t[j]);
        out.push(x[j] + w * (x[j + 1] - x[j]));
    }
    out
}

/// Zero-phase derivative of a uniformly sampled `x` (interval `dt_s`) by the
/// symmetric difference over ±`half_width` samples,
/// `(x\[i+k\] - x\[i-k\]) / (2 k dt)`, one-sided at the ends. A wider `half_width`
/// averages sensor noise (the offline analysis may be non-causal,
/// `physics.md`, identification notes).
pub fn derivative(x: &[f64], dt_s: f64, half_width: usize) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let k = half_width.max(1);
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(k);
            let hi = (i + k).min(n - 1);
            (x[hi] - x[lo]) / ((hi - lo) as f64 * dt_s)
        })
        .collect()
}

/// Arithmetic mean (0 for an empty slice).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Index of the first `t\[i\] >= t_s` (len if none).
pub fn index_at(t: &[f64], t_s: f64) -> usize {
    t.partition_point(|&v| v < t_s)
}
