//! Peak rate and acceleration from the 90° step test (seed 2.2.1).

use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::{check_finite, check_same_len, check_time, interp_linear};

/// Rate at which the estimated rate is resampled before it is
/// differentiated to acceleration: 450 Hz (seed 2.2.1, "to avoid any spike
/// due to sensor glitch in the estimated rate").
pub const PEAK_RATE_RESAMPLE_HZ: f64 = 450.0;

/// Peak rate and acceleration of one step response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeakRateAcc {
    /// Largest |rate| on the resampled grid \[deg/s\] (Vmax).
    pub peak_rate_deg_s: f64,
    /// Largest |d rate / dt| on the resampled grid \[deg/s²\] (Amax).
    pub peak_acc_deg_s2: f64,
    /// Resampling rate \[Hz\].
    pub resample_hz: f64,
    /// Samples on the resampled grid.
    pub n_resampled: usize,
}

/// Resamples `rate` \[deg/s\] (at times `t` \[s\]) onto a uniform grid at
/// `resample_hz` starting at `t\[0\]`. When the original rate is more than 1.5
/// times faster, each new sample is the mean of the (linearly interpolated)
/// rate over ±half a new interval — a continuous boxcar, exact for the
/// piecewise-linear signal, which also averages a glitch away; otherwise
/// plain linear interpolation. Before `t\[0\]` and after the last sample the
/// rate is held.
pub fn resample_rate(t: &[f64], rate: &[f64], resample_hz: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    check_time(t)?;
    check_finite("vel", rate)?;
    check_same_len("t", t, "vel", rate)?;
    if !(resample_hz.is_finite() && resample_hz > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "resample_hz",
            value: resample_hz,
            expected: "finite and > 0",
        });
    }
    let n = t.len();
    let h = 1.0 / resample_hz;
    let n_new = ((t[n - 1] - t[0]) / h).floor() as usize + 1;
    let grid: Vec<f64> = (0..n_new).map(|k| t[0] + k as f64 * h).collect();
    let fs = if n > 1 {
        (n - 1) as f64 / (t[n - 1] - t[0])
    } else {
        0.0
    };
    if fs <= 1.5 * resample_hz {
        let out = interp_linear(t, rate, &grid);
        return Ok((grid, out));
    }
    // Running integral of the piecewise-linear rate at the samples.
    let mut cum = vec![0.0; n];
    for i in 1..n {
        cum[i] = cum[i - 1] + 0.5 * (rate[i] + rate[i - 1]) * (t[i] - t[i - 1]);
    }
    let mut j = 0usize;
    let mut integral = |tau: f64| -> f64 {
        if tau <= t[0] {
            return (tau - t[0]) * rate[0];
        }
        if tau >= t[n - 1] {
            return cum[n - 1] + (tau - t[n - 1]) * rate[n - 1];
        }
        while t[j + 1] < tau {
            j += 1;
        }
        while t[j] > tau {
            j -= 1;
        }
        let s = tau - t[j];
        let slope = (rate[j + 1] - rate[j]) / (t[j + 1] - t[j]);
        cum[j] + rate[j] * s + 0.5 * slope * s * s
    };
    let out = grid
        .iter()
        .map(|&tk| {
            let lo = integral(tk - 0.5 * h);
            let hi = integral(tk + 0.5 * h);
            (hi - lo) / h
        })
        .collect();
    Ok((grid, out))
}

/// Peak rate and acceleration of a step response from its estimated rate
/// `rate_deg_s` at times `t` (seed 2.2.1): rate resampled at `resample_hz`
/// by [`resample_rate`], acceleration by central differences on that grid.
pub fn peak_rate_and_acc(t: &[f64], rate_deg_s: &[f64], resample_hz: f64) -> Result<PeakRateAcc> {
    let (_, r) = resample_rate(t, rate_deg_s, resample_hz)?;
    if r.len() < 3 {
        return Err(AnalysisError::TooShort {
            what: "peak rate and acceleration",
            needed: format!("3 samples at {resample_hz} Hz"),
            got: format!("{}", r.len()),
        });
    }
    let h = 1.0 / resample_hz;
    let acc = crate::signal::derivative(&r, h, 1);
    Ok(PeakRateAcc {
        peak_rate_deg_s: r.iter().map(|v| v.abs()).fold(0.0, f64::max),
        peak_acc_deg_s2: acc.iter().map(|v| v.abs()).fold(0.0, f64::max),
        resample_hz,
        n_resampled: r.len(),
    })
}
