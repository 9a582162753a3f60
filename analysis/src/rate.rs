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
    /// Largest |rate| on the resampled grid [deg/s] (Vmax).
    pub peak_rate_deg_s: f64,
    /// Largest |d rate / dt| on the resampled grid [deg/s²] (Amax).
    pub peak_acc_deg_s2: f64,
    /// Resampling rate [Hz].
    pub resample_hz: f64,
    /// Samples on the resampled grid.
    pub n_resampled: usize,
}

/// Resamples `rate` [deg/s] (at times `t` [s]) onto a uniform grid at
/// `resample_hz`: each new sample is the mean of the original samples within
/// ±half a new interval when the original rate is more than 1.5 times faster
/// (a boxcar that also averages a glitch away), linear interpolation
/// otherwise.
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
    let h = 1.0 / resample_hz;
    let n_new = ((t[t.len() - 1] - t[0]) / h).floor() as usize + 1;
    let grid: Vec<f64> = (0..n_new).map(|k| t[0] + k as f64 * h).collect();
    let fs = if t.len() > 1 {
        (t.len() - 1) as f64 / (t[t.len() - 1] - t[0])
    } else {
        0.0
    };
    if fs > 1.5 * resample_hz {
        let mut out = Vec::with_capacity(n_new);
        let mut lo = 0usize;
        for &tk in &grid {
            while lo < t.len() && t[lo] < tk - 0.5 * h {
                lo += 1;
            }
            let mut hi = lo;
            let mut sum = 0.0;
            while hi < t.len() && t[hi] < tk + 0.5 * h {
                sum += rate[hi];
                hi += 1;
            }
            out.push(if hi > lo {
                sum / (hi - lo) as f64
            } else {
                interp_linear(t, rate, &[tk])[0]
            });
        }
        Ok((grid, out))
    } else {
        let out = interp_linear(t, rate, &grid);
        Ok((grid, out))
    }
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
