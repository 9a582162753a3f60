//! The residual's own tests: whiteness, cross-correlation with the input,
//! and the frequency band where its spectrum stands above the noise floor.

use super::types::{
    CrossCorrelation, FREQUENCY_BAND, FrequencyBand, ValidateOptions, Whiteness, Z_99, family_z,
};
use crate::measures::welch::{WelchOptions, psd};
use crate::metric::Metric;
use crate::signal::mean;

/// Median absolute deviation about the median.
pub(crate) fn mad(x: &[f64]) -> f64 {
    let med = median(x.to_vec());
    median(x.iter().map(|v| (v - med).abs()).collect())
}

pub(crate) fn median(mut x: Vec<f64>) -> f64 {
    let n = x.len();
    let (_, &mut hi, _) = x.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        hi
    } else {
        let lo = x[..n / 2].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    }
}

pub(crate) fn demeaned(x: &[f64]) -> Vec<f64> {
    let m = mean(x);
    x.iter().map(|v| v - m).collect()
}

/// `Σ_i a_{i+k} b_i` over the pairs inside the slices (`k` may be negative).
pub(crate) fn lagged_dot(a: &[f64], b: &[f64], k: i64) -> f64 {
    let n = a.len();
    let m = k.unsigned_abs() as usize;
    if k >= 0 {
        a[m..].iter().zip(&b[..n - m]).map(|(x, y)| x * y).sum()
    } else {
        a[..n - m].iter().zip(&b[m..]).map(|(x, y)| x * y).sum()
    }
}

pub(crate) fn worst(lags: &[i64], c: &[f64]) -> (i64, f64) {
    let mut best = (lags[0], c[0]);
    for (&l, &v) in lags.iter().zip(c) {
        if v.abs() > best.1.abs() {
            best = (l, v);
        }
    }
    best
}

pub(crate) fn whiteness(e: &[f64], opts: &ValidateOptions) -> Metric<Whiteness> {
    let e = demeaned(e);
    let r0: f64 = e.iter().map(|v| v * v).sum();
    if r0 <= 0.0 || !r0.is_finite() {
        return Metric::unavailable(
            "whiteness undefined: the residual is constant (a perfect prediction up to an offset)",
        );
    }
    let band_99 = Z_99 / (e.len() as f64).sqrt();
    let lags: Vec<i64> = (1..=opts.max_lag as i64).collect();
    let autocorr: Vec<f64> = lags.iter().map(|&k| lagged_dot(&e, &e, k) / r0).collect();
    let n_outside = autocorr.iter().filter(|c| c.abs() > band_99).count();
    let outside_frac = n_outside as f64 / lags.len() as f64;
    let (worst_lag, worst_value) = worst(&lags, &autocorr);
    let band_family = family_z(opts.family_alpha, lags.len()) / (e.len() as f64).sqrt();
    Metric::Value(Whiteness {
        autocorr,
        band_99,
        n_outside,
        outside_frac,
        worst_lag,
        worst_value,
        band_family,
        pass: outside_frac <= opts.max_outside_frac && worst_value.abs() <= band_family,
    })
}

pub(crate) fn cross_correlation(
    e: &[f64],
    u: &[f64],
    opts: &ValidateOptions,
) -> Metric<CrossCorrelation> {
    let e = demeaned(e);
    let u = demeaned(u);
    let ee: f64 = e.iter().map(|v| v * v).sum();
    let uu: f64 = u.iter().map(|v| v * v).sum();
    if ee <= 0.0 {
        return Metric::unavailable(
            "cross-correlation undefined: the residual is constant (a perfect prediction up to an offset)",
        );
    }
    if uu <= 0.0 {
        return Metric::unavailable("cross-correlation undefined: the input is constant");
    }
    let norm = (ee * uu).sqrt();
    let m = opts.max_lag as i64;
    let lags: Vec<i64> = (-m..=m).collect();
    let crosscorr: Vec<f64> = lags.iter().map(|&k| lagged_dot(&e, &u, k) / norm).collect();
    let band_99 = Z_99 / (e.len() as f64).sqrt();
    let n_outside = crosscorr.iter().filter(|c| c.abs() > band_99).count();
    let outside_frac = n_outside as f64 / lags.len() as f64;
    let (worst_lag, worst_value) = worst(&lags, &crosscorr);
    let band_family = family_z(opts.family_alpha, lags.len()) / (e.len() as f64).sqrt();
    Metric::Value(CrossCorrelation {
        lags,
        crosscorr,
        band_99,
        n_outside,
        outside_frac,
        worst_lag,
        worst_value,
        band_family,
        pass: outside_frac <= opts.max_outside_frac && worst_value.abs() <= band_family,
    })
}

pub(crate) fn residual_band(
    e: &[f64],
    measured: &[f64],
    fs_hz: f64,
    o: &ValidateOptions,
) -> Metric<FrequencyBand> {
    let n = e.len();
    let nperseg = ((o.welch_segment_s * fs_hz).round() as usize).min(n / 4);
    if nperseg < 16 {
        return Metric::unavailable(format!(
            "residual spectrum: a Welch segment would hold {nperseg} samples (needs 16; \
             welch_segment_s = {} s at {fs_hz:.1} Hz, at most a quarter of {n} samples)",
            o.welch_segment_s
        ));
    }
    let wopts = WelchOptions::half_overlap(nperseg);
    let (f, pee) = match psd(e, fs_hz, &wopts) {
        Ok(s) => s,
        Err(err) => return Metric::unavailable(format!("residual spectrum: {err}")),
    };
    let (_, pyy) = match psd(measured, fs_hz, &wopts) {
        Ok(s) => s,
        Err(err) => return Metric::unavailable(format!("measured spectrum: {err}")),
    };
    let f_from = o.noise_floor_from_nyquist_frac * fs_hz / 2.0;
    let floor_bins: Vec<f64> = f
        .iter()
        .zip(&pyy)
        .filter(|(f, _)| **f > f_from)
        .map(|(_, p)| *p)
        .collect();
    let noise_floor_psd = if floor_bins.is_empty() {
        0.0
    } else {
        median(floor_bins)
    };
    // DC is excluded: Welch removes each segment's mean.
    let n_segments = wopts.segments(n).max(1);
    let significant = noise_floor_psd * (1.0 + o.band_significance_sd / (n_segments as f64).sqrt());
    let excess: Vec<f64> = pee
        .iter()
        .enumerate()
        .map(|(k, &p)| {
            if k == 0 || p <= significant {
                0.0
            } else {
                p - noise_floor_psd
            }
        })
        .collect();
    let total_excess: f64 = excess.iter().sum();
    let total: f64 = pee.iter().skip(1).sum();
    // Finite inputs give finite sums.
    if total <= 0.0 {
        return Metric::unavailable("residual spectrum: no energy away from DC");
    }
    if total_excess <= o.band_min_excess_frac * total {
        return Metric::unavailable(format!(
            "residual spectrum: {:.2} % of it lies significantly above the measurement's noise \
             floor ({noise_floor_psd:.3e} /Hz), below the {:.2} % needed for a band: the \
             residual is measurement noise",
            100.0 * total_excess / total,
            100.0 * o.band_min_excess_frac
        ));
    }
    // Narrowest contiguous run of bins holding band_energy_frac of the excess
    // (two pointers over the bins; the first narrowest wins).
    let need = o.band_energy_frac * total_excess;
    let (mut lo, mut sum) = (0usize, 0.0f64);
    let mut best: Option<(usize, usize, f64)> = None;
    for hi in 0..excess.len() {
        sum += excess[hi];
        while lo < hi && sum - excess[lo] >= need {
            sum -= excess[lo];
            lo += 1;
        }
        // Round-off of the running sum: accept within 1e-12 of the target.
        if sum >= need * (1.0 - 1e-12) && best.is_none_or(|(a, b, _)| hi - lo < b - a) {
            best = Some((lo, hi, sum));
        }
    }
    let (a, b, _) = best.expect("the whole spectrum holds all the excess energy");
    let in_band: f64 = excess[a..=b].iter().sum();
    let peak = (0..excess.len())
        .max_by(|&i, &j| excess[i].total_cmp(&excess[j]))
        .unwrap_or(0);
    Metric::Value(FrequencyBand {
        regime: FREQUENCY_BAND,
        f_lo_hz: f[a],
        f_hi_hz: f[b],
        peak_hz: f[peak],
        energy_frac: in_band / total_excess,
        excess_frac: (total_excess / total).min(1.0),
        noise_floor_psd,
        resolution_hz: fs_hz / nperseg as f64,
    })
}
