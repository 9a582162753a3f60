//! How well a subsystem model matches its measurement, and where it fails
//! (seed 3, Figs. 16–23; `physics.md`, "Subsystem-by-subsystem validation").
//!
//! [`validate`] takes one subsystem's measured output, the model's free-run
//! prediction of it, the subsystem's measured input and a few regime signals,
//! and returns a [`SubsystemValidation`]: the NRMSE fit, the residual's size,
//! the residual whiteness and residual–input cross-correlation tests with
//! their 99 % bands, the operating regimes that hold most of the residual
//! energy with the time intervals where the residual leaves its band, and the
//! frequency band of the residual spectrum beyond the measurement's noise
//! floor.
//!
//! The residual is `e = measured − predicted`, in the signal's unit.
//!
//! ```
//! use fmscope_analysis::checking::validate::{validate, RegimeSignals, ValidateOptions, ValidationInput};
//! let fs_hz = 1000.0;
//! let t: Vec<f64> = (0..4000).map(|i| i as f64 / fs_hz).collect();
//! let y: Vec<f64> = t.iter().map(|t| (2.0 * std::f64::consts::PI * t).sin()).collect();
//! let y_hat: Vec<f64> = y.iter().map(|y| 0.9 * y).collect();
//! let v = ValidationInput {
//!     name: "load",
//!     t: &t,
//!     measured: &y,
//!     predicted: &y_hat,
//!     input: &y,
//!     regimes: RegimeSignals::none(),
//! };
//! let r = validate(&v, &ValidateOptions::default()).unwrap();
//! assert!((r.fit_pct.get().unwrap() - 90.0).abs() < 1e-9);
//! ```

use std::fmt;

use crate::error::{AnalysisError, Result};
use crate::metric::Metric;
use crate::signal::{check_finite, check_same_len, mean, sample_rate_hz};

mod regimes;
mod residual;
mod types;

use regimes::{regime_masks, regime_shares};
pub use regimes::{spool_command, turning_times_s};
use residual::{cross_correlation, mad, residual_band, whiteness};
pub use types::{
    COMMAND_REVERSAL, CrossCorrelation, DRIVE_SATURATION, FREQUENCY_BAND, FrequencyBand,
    HIGH_SPEED, LOAD_REGIMES, LOW_SPEED, MAD_TO_SIGMA, NEAR_ZERO_VELOCITY, NULL_REGION, OTHER,
    PRESSURE_NEAR_SUPPLY, REGIMES, RegimeSet, RegimeShare, RegimeSignals, STEP_TRANSIENT,
    SubsystemValidation, UnlabelledRegime, VALVE_REGIMES, VELOCITY_REVERSAL, ValidateOptions,
    ValidationInput, Whiteness, Z_99, family_z,
};

fn check_frac(name: &'static str, v: f64, lo_open: f64, hi: f64) -> Result<()> {
    if v.is_finite() && v > lo_open && v <= hi {
        Ok(())
    } else {
        Err(AnalysisError::InvalidOption {
            name,
            value: v,
            expected: "finite, in its documented range",
        })
    }
}

fn check_options(o: &ValidateOptions) -> Result<()> {
    if o.max_lag == 0 {
        return Err(AnalysisError::InvalidOption {
            name: "max_lag",
            value: 0.0,
            expected: ">= 1 sample",
        });
    }
    // (name, value, open lower bound, upper bound)
    for (name, v, lo_open, hi) in [
        ("max_outside_frac", o.max_outside_frac, -1e-300, 1.0),
        ("family_alpha", o.family_alpha, 0.0, 1.0),
        ("band_k", o.band_k, 0.0, 1e6),
        ("merge_gap_s", o.merge_gap_s, -1e-300, 1e9),
        ("min_interval_s", o.min_interval_s, -1e-300, 1e9),
        (
            "near_zero_velocity_frac",
            o.near_zero_velocity_frac,
            0.0,
            1.0,
        ),
        (
            "reversal_hysteresis_frac",
            o.reversal_hysteresis_frac,
            0.0,
            1.0,
        ),
        ("reversal_window_s", o.reversal_window_s, 0.0, 1e9),
        (
            "reversal_window_gap_frac",
            o.reversal_window_gap_frac,
            0.0,
            0.5,
        ),
        ("null_region_frac", o.null_region_frac, 0.0, 1.0),
        ("command_reversal_frac", o.command_reversal_frac, 0.0, 1.0),
        ("low_speed_frac", o.low_speed_frac, 0.0, 10.0),
        ("high_speed_frac", o.high_speed_frac, 0.0, 10.0),
        (
            "pressure_near_supply_frac",
            o.pressure_near_supply_frac,
            0.0,
            10.0,
        ),
        ("drive_saturation_frac", o.drive_saturation_frac, 0.0, 10.0),
        ("step_min_jump_deg", o.step_min_jump_deg, 0.0, 1e9),
        ("step_transient_s", o.step_transient_s, 0.0, 1e9),
        ("welch_segment_s", o.welch_segment_s, 0.0, 1e9),
        (
            "noise_floor_from_nyquist_frac",
            o.noise_floor_from_nyquist_frac,
            -1e-300,
            0.99,
        ),
        ("band_energy_frac", o.band_energy_frac, 0.0, 1.0),
        ("band_significance_sd", o.band_significance_sd, -1e-300, 1e6),
        ("band_min_excess_frac", o.band_min_excess_frac, -1e-300, 1.0),
    ] {
        check_frac(name, v, lo_open, hi)?;
    }
    if o.low_speed_frac >= o.high_speed_frac {
        return Err(AnalysisError::InvalidOption {
            name: "low_speed_frac",
            value: o.low_speed_frac,
            expected: "below high_speed_frac",
        });
    }
    Ok(())
}

/// Validates one subsystem: see [`SubsystemValidation`] for what is reported
/// and [`ValidateOptions`] for every threshold.
///
/// Errors: any slice empty, of another length than `t`, non-finite or beyond
/// ±1e12; `t` not strictly increasing or not uniform; no more than
/// `2 · max_lag` samples; an option out of range (or `low_speed_frac` not
/// below `high_speed_frac`); Ps or the drive limit not finite and positive
/// while its signal is given; the velocity limit not finite and ≥ 0 while
/// the velocity is given.
pub fn validate(v: &ValidationInput, opts: &ValidateOptions) -> Result<SubsystemValidation> {
    check_options(opts)?;
    let fs_hz = sample_rate_hz(v.t)?;
    let n = v.t.len();
    for (name, x) in [
        ("measured", v.measured),
        ("predicted", v.predicted),
        ("input", v.input),
    ] {
        check_same_len("t", v.t, name, x)?;
        check_finite(name, x)?;
    }
    let r = &v.regimes;
    for (name, x) in [
        ("vel_deg_s", r.vel_deg_s),
        ("dp_bar", r.dp_bar),
        ("drive_v", r.drive_v),
        ("demand_pos_deg", r.demand_pos_deg),
        ("spool_command", r.spool_command),
    ] {
        if let Some(x) = x {
            check_same_len("t", v.t, name, x)?;
            check_finite(name, x)?;
        }
    }
    if r.dp_bar.is_some() {
        check_frac("supply_pressure_bar", r.supply_pressure_bar, 0.0, 1e6)?;
    }
    if r.drive_v.is_some() {
        check_frac("drive_limit_v", r.drive_limit_v, 0.0, 1e6)?;
    }
    if r.vel_deg_s.is_some() && !(r.vel_limit_deg_s.is_finite() && r.vel_limit_deg_s >= 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "vel_limit_deg_s",
            value: r.vel_limit_deg_s,
            expected: "finite and >= 0 (0: the run's largest |velocity|)",
        });
    }
    if n <= 2 * opts.max_lag {
        return Err(AnalysisError::TooShort {
            what: "residual correlation tests",
            needed: format!("more than 2 · max_lag = {} samples", 2 * opts.max_lag),
            got: format!("{n} samples"),
        });
    }

    let e: Vec<f64> = v
        .measured
        .iter()
        .zip(v.predicted)
        .map(|(y, p)| y - p)
        .collect();
    let energy: f64 = e.iter().map(|x| x * x).sum();
    let rms = (energy / n as f64).sqrt();
    let max_abs = e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let fit_pct = fit_percent(v.measured, energy);

    let sigma_robust = MAD_TO_SIGMA * mad(&e);
    let band_half_width = opts.band_k * sigma_robust;

    let whiteness = whiteness(&e, opts);
    let cross_correlation = cross_correlation(&e, v.input, opts);

    let (masks, unlabelled_regimes) = regime_masks(v, fs_hz, opts);
    let worst_regimes = regime_shares(v.t, &e, energy, band_half_width, &masks, opts);
    let residual_band = residual_band(&e, v.measured, fs_hz, opts);

    Ok(SubsystemValidation {
        name: v.name.to_string(),
        n_samples: n,
        fit_pct,
        rms,
        max_abs,
        sigma_robust,
        band_half_width,
        whiteness,
        cross_correlation,
        worst_regimes,
        unlabelled_regimes,
        residual_band,
    })
}

fn fit_percent(y: &[f64], residual_energy: f64) -> Metric<f64> {
    let m = mean(y);
    let spread: f64 = y.iter().map(|v| (v - m) * (v - m)).sum::<f64>().sqrt();
    let scale: f64 = y.iter().map(|v| v * v).sum::<f64>().sqrt();
    if spread == 0.0 || spread <= 1e-12 * scale {
        return Metric::unavailable(format!(
            "fit % undefined: the measured signal is constant (‖y − mean(y)‖ = {spread:.3e})"
        ));
    }
    Metric::finite(
        100.0 * (1.0 - residual_energy.sqrt() / spread),
        "fit % of the prediction",
    )
}

/// How many intervals per regime the text report shows.
const SHOWN_INTERVALS: usize = 3;

fn pass_fail(p: bool) -> &'static str {
    if p { "pass" } else { "FAIL" }
}

impl fmt::Display for SubsystemValidation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "subsystem {} ({} samples)", self.name, self.n_samples)?;
        match &self.fit_pct {
            Metric::Value(v) => writeln!(f, "  fit              {v:.2} %")?,
            Metric::Unavailable(r) => writeln!(f, "  fit              unavailable: {r}")?,
        }
        writeln!(
            f,
            "  residual         rms {:.4e}, max |e| {:.4e}, band ±{:.4e} ({}·robust σ)",
            self.rms,
            self.max_abs,
            self.band_half_width,
            if self.sigma_robust > 0.0 {
                format!("{:.1}", self.band_half_width / self.sigma_robust)
            } else {
                "k".to_string()
            }
        )?;
        match &self.whiteness {
            Metric::Value(w) => writeln!(
                f,
                "  whiteness        {}: {}/{} lags outside ±{:.4}, family band ±{:.4} (worst R({}) = {:.3})",
                pass_fail(w.pass),
                w.n_outside,
                w.autocorr.len(),
                w.band_99,
                w.band_family,
                w.worst_lag,
                w.worst_value
            )?,
            Metric::Unavailable(r) => writeln!(f, "  whiteness        unavailable: {r}")?,
        }
        match &self.cross_correlation {
            Metric::Value(c) => writeln!(
                f,
                "  cross-corr input {}: {}/{} lags outside ±{:.4}, family band ±{:.4} (worst C({}) = {:.3})",
                pass_fail(c.pass),
                c.n_outside,
                c.lags.len(),
                c.band_99,
                c.band_family,
                c.worst_lag,
                c.worst_value
            )?,
            Metric::Unavailable(r) => writeln!(f, "  cross-corr input unavailable: {r}")?,
        }
        writeln!(f, "  worst regimes (energy share / time share, intervals):")?;
        for s in &self.worst_regimes {
            write!(
                f,
                "    {:<22} {:6.1} % / {:5.1} %",
                s.regime,
                100.0 * s.energy_share,
                100.0 * s.time_share
            )?;
            if !s.intervals.is_empty() {
                write!(f, "  {} interval(s):", s.intervals.len())?;
                for iv in s.intervals.iter().take(SHOWN_INTERVALS) {
                    write!(f, " [{:.3}, {:.3}] s", iv[0], iv[1])?;
                }
                if s.intervals.len() > SHOWN_INTERVALS {
                    write!(f, " …")?;
                }
            }
            writeln!(f)?;
        }
        for u in &self.unlabelled_regimes {
            writeln!(f, "    {:<22} not labelled: {}", u.regime, u.reason)?;
        }
        match &self.residual_band {
            Metric::Value(b) => writeln!(
                f,
                "  residual band    {:.1}–{:.1} Hz (peak {:.1} Hz) holds {:.0} % of the energy above the noise floor; {:.0} % of the residual is above it",
                b.f_lo_hz,
                b.f_hi_hz,
                b.peak_hz,
                100.0 * b.energy_frac,
                100.0 * b.excess_frac
            ),
            Metric::Unavailable(r) => writeln!(f, "  residual band    unavailable: {r}"),
        }
    }
}
