//! Step-response metrics of one step (seed section 2.2.2).
//!
//! All metrics are computed on the normalised response
//! `z(t) = (y(t) - y_initial) / (y_final - y_initial)`, which runs from 0 to 1
//! for positive and negative steps and for steps from any offset alike.
//! Crossing instants are interpolated linearly between samples.

use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::metric::Metric;
use crate::signal::{check_finite, check_same_len, check_time, mean};

/// Options of the step metrics; the defaults are the seed's definitions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepOptions {
    /// Half-width of the settling band as a fraction of the step size
    /// (default 0.01: seed 2.2.2, "within ±1 % of its final value").
    pub settling_band: f64,
    /// MATLAB `stepinfo` settling threshold as a fraction of the peak error
    /// `max |y - y_final|` (default 0.02). Reported separately, labelled.
    pub matlab_settling_threshold: f64,
    /// Fraction of the segment, at its end, whose mean is the final value
    /// (default 0.1).
    pub final_window_fraction: f64,
}

impl Default for StepOptions {
    fn default() -> Self {
        Self {
            settling_band: 0.01,
            matlab_settling_threshold: 0.02,
            final_window_fraction: 0.1,
        }
    }
}

/// Metrics of one step response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepMetrics {
    /// Instant of the demanded step \[s\].
    pub t_start_s: f64,
    /// Demanded step size, signed \[deg\] (`demand after - demand before`).
    pub amplitude_deg: f64,
    /// Measured level before the step \[deg\].
    pub initial_deg: f64,
    /// Measured final value \[deg\]: mean over the last
    /// [`StepOptions::final_window_fraction`] of the segment (the initial
    /// level where the segment was too short for any metric).
    pub final_deg: f64,
    /// Rise time \[s\]: from 10 % to 90 % of the final value, measured from the
    /// initial level (seed 2.2.2; equals the seed's "of its final value" for
    /// a step from zero).
    pub rise_time_s: Metric<f64>,
    /// Overshoot \[%\]: `(peak - final) / (final - initial) * 100`, 0 when the
    /// response never passes its final value (seed 2.2.2, `physics.md`).
    pub overshoot_pct: Metric<f64>,
    /// Settling time \[s\] after the step instant: last entry into the band
    /// `±settling_band * |final - initial|` around the final value (seed
    /// 2.2.2: ±1 %; equals python-control's `step_info` with
    /// `SettlingTimeThreshold = 0.01` for a step from zero).
    pub settling_time_s: Metric<f64>,
    /// MATLAB `stepinfo` settling time \[s\]: last entry into
    /// `|y - final| <= 0.02 * max |y - final|` (2 % of the peak error). Not the
    /// seed's definition; reported for comparison only.
    pub settling_time_matlab_s: Metric<f64>,
    /// Steady-state error \[deg\]: demanded final value minus measured final
    /// value (seed 2.2.2).
    pub steady_state_error_deg: Metric<f64>,
    /// Steady-state error as a percentage of the demanded step size.
    pub steady_state_error_pct: Metric<f64>,
}

/// Levels that define one step: the measured initial and final values and
/// the demanded final value \[deg\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLevels {
    /// Measured level before the step.
    pub initial: f64,
    /// Measured final value.
    pub final_value: f64,
    /// Demanded level before the step.
    pub demand_initial: f64,
    /// Demanded level after the step.
    pub demand_final: f64,
}

/// Interpolated instant where `f` crosses `level` between samples `i-1` and
/// `i` (with `f(i-1)` on one side and `f(i)` on the other or on it).
fn crossing(t: &[f64], f: &[f64], i: usize, level: f64) -> f64 {
    if i == 0 {
        return t[0];
    }
    let (a, b) = (f[i - 1], f[i]);
    if b == a {
        return t[i];
    }
    let w = ((level - a) / (b - a)).clamp(0.0, 1.0);
    t[i - 1] + w * (t[i] - t[i - 1])
}

/// Settling instant: the last entry of `err` into `err <= limit`.
/// `Ok(None)` if the response is outside the band at its last sample.
fn last_entry(t: &[f64], err: &[f64], limit: f64) -> Option<f64> {
    match err.iter().rposition(|&e| e > limit) {
        None => Some(t[0]),
        Some(j) if j + 1 == err.len() => None,
        Some(j) => Some(crossing(t, err, j + 1, limit)),
    }
}

/// Step metrics of the response `y` \[deg\] sampled at `t` \[s\], from the step
/// instant `t_step_s` to the end of the slice, given the step's levels.
///
/// This is the core used by [`step_metrics`] and by the cross-check against
/// python-control, which needs the final value passed in explicitly.
pub fn step_metrics_with_levels(
    t: &[f64],
    y: &[f64],
    t_step_s: f64,
    levels: StepLevels,
    opts: &StepOptions,
) -> Result<StepMetrics> {
    check_time(t)?;
    check_finite("pos", y)?;
    check_same_len("t", t, "pos", y)?;
    if y.len() < 3 {
        return Err(AnalysisError::TooShort {
            what: "step segment",
            needed: "3 samples".into(),
            got: format!("{} samples", y.len()),
        });
    }
    let amplitude_deg = levels.demand_final - levels.demand_initial;
    let span = levels.final_value - levels.initial;
    let base = StepMetrics {
        t_start_s: t_step_s,
        amplitude_deg,
        initial_deg: levels.initial,
        final_deg: levels.final_value,
        rise_time_s: Metric::unavailable("no step"),
        overshoot_pct: Metric::unavailable("no step"),
        settling_time_s: Metric::unavailable("no step"),
        settling_time_matlab_s: Metric::unavailable("no step"),
        steady_state_error_deg: Metric::Value(levels.demand_final - levels.final_value),
        steady_state_error_pct: if amplitude_deg != 0.0 {
            Metric::Value((levels.demand_final - levels.final_value) / amplitude_deg.abs() * 100.0)
        } else {
            Metric::unavailable("demanded step size is zero")
        },
    };
    // A response that moved less than 1e-9 of the demanded step (or not at
    // all) has no 10/90 % levels: the time metrics are undefined.
    if span.abs() <= 1e-9 * amplitude_deg.abs().max(1e-300) {
        let why = format!(
            "the response did not move (final - initial = {span:.3e} deg for a demanded step of {amplitude_deg:.3e} deg)"
        );
        return Ok(StepMetrics {
            rise_time_s: Metric::unavailable(&why),
            overshoot_pct: Metric::unavailable(&why),
            settling_time_s: Metric::unavailable(&why),
            settling_time_matlab_s: Metric::unavailable(why),
            ..base
        });
    }
    let z: Vec<f64> = y.iter().map(|&v| (v - levels.initial) / span).collect();

    let first_at = |level: f64| z.iter().position(|&v| v >= level);
    let rise_time_s = match (first_at(0.1), first_at(0.9)) {
        (Some(i10), Some(i90)) => {
            Metric::Value(crossing(t, &z, i90, 0.9) - crossing(t, &z, i10, 0.1))
        }
        _ => Metric::unavailable("the response never reached 90 % of its final value"),
    };

    let peak = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let overshoot_pct = Metric::Value(((peak - 1.0) * 100.0).max(0.0));

    let err: Vec<f64> = z.iter().map(|&v| (v - 1.0).abs()).collect();
    let n_final = ((y.len() as f64 * opts.final_window_fraction).ceil() as usize).clamp(1, y.len());
    let t_final_window = t[y.len() - n_final];
    let settle = |limit: f64, name: &str| -> Metric<f64> {
        match last_entry(t, &err, limit) {
            None => Metric::unavailable(format!(
                "{name}: the response is outside the band at the end of the segment"
            )),
            Some(ts) if ts > t_final_window => Metric::unavailable(format!(
                "{name}: the response leaves the band inside the final-value window (last {:.0} % of the segment): noise or drift exceeds the band, or the segment is too short",
                opts.final_window_fraction * 100.0
            )),
            Some(ts) => Metric::Value(ts - t_step_s),
        }
    };
    let settling_time_s = settle(opts.settling_band, "±1 % settling");
    let peak_err = err.iter().cloned().fold(0.0, f64::max);
    let settling_time_matlab_s = settle(
        opts.matlab_settling_threshold * peak_err,
        "MATLAB 2 %-of-peak-error settling",
    );
    Ok(StepMetrics {
        rise_time_s,
        overshoot_pct,
        settling_time_s,
        settling_time_matlab_s,
        ..base
    })
}

/// Step metrics of one step segment: `t`, `pos` \[deg\] from the step instant
/// (the first sample) to the end of the segment; `initial_deg` the measured
/// level before the step; `demand_initial_deg`, `demand_final_deg` the
/// demanded levels. The final value is the mean of the last
/// [`StepOptions::final_window_fraction`] of the segment.
pub fn step_metrics(
    t: &[f64],
    pos: &[f64],
    initial_deg: f64,
    demand_initial_deg: f64,
    demand_final_deg: f64,
    opts: &StepOptions,
) -> Result<StepMetrics> {
    check_finite("pos", pos)?;
    check_time(t)?;
    check_same_len("t", t, "pos", pos)?;
    if !(opts.final_window_fraction > 0.0 && opts.final_window_fraction <= 0.5) {
        return Err(AnalysisError::InvalidOption {
            name: "final_window_fraction",
            value: opts.final_window_fraction,
            expected: "in (0, 0.5]",
        });
    }
    if pos.len() < 20 {
        return Err(AnalysisError::TooShort {
            what: "step segment",
            needed: "20 samples".into(),
            got: format!("{} samples", pos.len()),
        });
    }
    let n_final = ((pos.len() as f64 * opts.final_window_fraction).ceil() as usize).max(1);
    let final_value = mean(&pos[pos.len() - n_final..]);
    step_metrics_with_levels(
        t,
        pos,
        t[0],
        StepLevels {
            initial: initial_deg,
            final_value,
            demand_initial: demand_initial_deg,
            demand_final: demand_final_deg,
        },
        opts,
    )
}
