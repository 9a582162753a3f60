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

use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::measures::welch::{WelchOptions, psd};
use crate::metric::Metric;
use crate::signal::{check_finite, check_same_len, mean, sample_rate_hz};

/// Two-sided 99 % quantile of the standard normal distribution: the band of
/// a normalised correlation of white noise is ±`Z_99 / √N`.
pub const Z_99: f64 = 2.576;

/// Two-sided tail `P(|Z| > z)` of the standard normal distribution,
/// `erfc(z / √2)` by Abramowitz & Stegun 7.1.26 (absolute error ≤ 1.5e-7).
fn normal_two_sided_tail(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    (poly * (-x * x).exp()).clamp(0.0, 1.0)
}

/// The `z` that a white residual's normalised correlation exceeds at *any*
/// of `m` lags with probability about `alpha` (Bonferroni: each lag
/// `alpha / m`, two-sided), by bisection; accurate to ≈ 0.01 in `z` for
/// `alpha / m` down to 1e-6 and stops at `z` = 8 below that.
pub fn family_z(alpha: f64, m: usize) -> f64 {
    let p = alpha / m.max(1) as f64;
    let (mut lo, mut hi) = (0.0f64, 8.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if normal_two_sided_tail(mid) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Consistency factor of the median absolute deviation: `1.4826 · MAD` is the
/// standard deviation of Gaussian data.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// Regime name: |velocity| below [`ValidateOptions::near_zero_velocity_frac`]
/// of the run's largest |velocity| (every sample of a run at rest).
pub const NEAR_ZERO_VELOCITY: &str = "near_zero_velocity";
/// Regime name: within ±[`ValidateOptions::reversal_window_s`] of a velocity
/// reversal (sign change with hysteresis), each side at most
/// [`ValidateOptions::reversal_window_gap_frac`] of the gap to the next.
pub const VELOCITY_REVERSAL: &str = "velocity_reversal";
/// Regime name: |Δp| above [`ValidateOptions::pressure_near_supply_frac`] of
/// the supply pressure.
pub const PRESSURE_NEAR_SUPPLY: &str = "pressure_near_supply";
/// Regime name: |drive| at or above [`ValidateOptions::drive_saturation_frac`]
/// of the drive limit.
pub const DRIVE_SATURATION: &str = "drive_saturation";
/// Regime name: within [`ValidateOptions::step_transient_s`] after a demand
/// jump.
pub const STEP_TRANSIENT: &str = "step_transient";
/// Regime name (valve): within ±[`ValidateOptions::reversal_window_s`] of a
/// reversal of the spool command (the drive averaged over one dither
/// period, so the dither's own reversals do not count), each side at most
/// [`ValidateOptions::reversal_window_gap_frac`] of the gap to the next:
/// where a sticking spool holds and jumps.
pub const COMMAND_REVERSAL: &str = "command_reversal";
/// Regime name (valve): |spool command| below
/// [`ValidateOptions::null_region_frac`] of its largest value, where the
/// spool crosses the null (null bias, overlap, the stick band).
pub const NULL_REGION: &str = "null_region";
/// Regime name (load): |velocity| below [`ValidateOptions::low_speed_frac`]
/// of the axis's velocity limit ([`RegimeSignals::vel_limit_deg_s`])
/// (Stribeck and Coulomb friction).
pub const LOW_SPEED: &str = "low_speed";
/// Regime name (load): |velocity| above [`ValidateOptions::high_speed_frac`]
/// of the axis's velocity limit (viscous friction, inertia at speed).
pub const HIGH_SPEED: &str = "high_speed";
/// Regime name: samples in none of the labelled regimes.
pub const OTHER: &str = "other";
/// Regime name of the residual spectrum's band ([`FrequencyBand`]).
pub const FREQUENCY_BAND: &str = "frequency_band";

/// The labelled time-domain regimes of [`RegimeSet::General`] in their
/// fixed order (the order breaks ties in rankings and in interval labels);
/// [`OTHER`] comes after them.
pub const REGIMES: [&str; 5] = [
    NEAR_ZERO_VELOCITY,
    VELOCITY_REVERSAL,
    PRESSURE_NEAR_SUPPLY,
    DRIVE_SATURATION,
    STEP_TRANSIENT,
];

/// The regimes of [`RegimeSet::Valve`]: the valve's own terms, on the spool
/// command and the load pressure.
pub const VALVE_REGIMES: [&str; 4] = [
    COMMAND_REVERSAL,
    NULL_REGION,
    DRIVE_SATURATION,
    PRESSURE_NEAR_SUPPLY,
];

/// The regimes of [`RegimeSet::Load`]: the load's own terms, on velocity.
pub const LOAD_REGIMES: [&str; 3] = [VELOCITY_REVERSAL, LOW_SPEED, HIGH_SPEED];

/// Which regimes label a residual: each subsystem's failures are located in
/// its own terms (issue 10: with a sticking valve the measured velocity
/// reverses most of the time, so velocity regimes tell nothing about the
/// valve).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RegimeSet {
    /// [`REGIMES`]: velocity, pressure, drive and demand (the compensator,
    /// the loop).
    #[default]
    General,
    /// [`VALVE_REGIMES`].
    Valve,
    /// [`LOAD_REGIMES`].
    Load,
}

impl RegimeSet {
    /// The regime names of the set, in their fixed order.
    pub fn names(self) -> &'static [&'static str] {
        match self {
            Self::General => &REGIMES,
            Self::Valve => &VALVE_REGIMES,
            Self::Load => &LOAD_REGIMES,
        }
    }
}

/// The signals that label operating regimes, all sampled on the same `t` as
/// the validated signals. A regime whose signal is `None` is not labelled
/// (it is listed in [`SubsystemValidation::unlabelled_regimes`] with the
/// reason).
#[derive(Debug, Clone, Copy)]
pub struct RegimeSignals<'a> {
    /// Measured rate \[deg/s\]: near-zero velocity, velocity reversal, and
    /// the load's low and high speed.
    pub vel_deg_s: Option<&'a [f64]>,
    /// Measured differential pressure \[bar\]: pressure near supply.
    pub dp_bar: Option<&'a [f64]>,
    /// Servo amplifier drive \[V\]: drive saturation.
    pub drive_v: Option<&'a [f64]>,
    /// Demanded displacement \[deg\]: step transients.
    pub demand_pos_deg: Option<&'a [f64]>,
    /// Spool command [-] (the drive over its limit, the dither averaged
    /// out; see [`spool_command`]): command reversals and the null region.
    pub spool_command: Option<&'a [f64]>,
    /// Which regimes to label.
    pub set: RegimeSet,
    /// Supply pressure Ps \[bar\] (e.g. 210); must be finite and > 0 when
    /// `dp_bar` is given.
    pub supply_pressure_bar: f64,
    /// Drive limit \[V\] (e.g. 10); must be finite and > 0 when `drive_v` is
    /// given.
    pub drive_limit_v: f64,
    /// The axis's velocity limit \[deg/s\] (its command limiter's, e.g.
    /// 500): the load's [`LOW_SPEED`] and [`HIGH_SPEED`] are fractions of
    /// it, so that they are the same speeds in every run (a friction's
    /// Stribeck band is a property of the axis, not of the test: a slow
    /// sine's whole run is slow). 0: the run's own largest |velocity|.
    /// Must be finite and ≥ 0 when `vel_deg_s` is given.
    pub vel_limit_deg_s: f64,
}

impl RegimeSignals<'_> {
    /// No regime signal (every sample counts as [`OTHER`]); Ps = 210 bar, a
    /// 10 V drive limit and no velocity limit (0: each run's own peak),
    /// unused until a signal is set.
    pub fn none() -> Self {
        RegimeSignals {
            vel_deg_s: None,
            dp_bar: None,
            drive_v: None,
            demand_pos_deg: None,
            spool_command: None,
            set: RegimeSet::General,
            supply_pressure_bar: 210.0,
            drive_limit_v: 10.0,
            vel_limit_deg_s: 0.0,
        }
    }
}

/// One subsystem's validation data, all slices of the length of `t`.
#[derive(Debug, Clone, Copy)]
pub struct ValidationInput<'a> {
    /// Subsystem: `"compensator"`, `"valve"`, `"load"` or `"loop"` (free
    /// text, copied into the report).
    pub name: &'a str,
    /// Time \[s\], strictly increasing and uniformly sampled.
    pub t: &'a [f64],
    /// Measured output of the subsystem (its unit is the report's unit).
    pub measured: &'a [f64],
    /// The model's free-run prediction of `measured`, same unit.
    pub predicted: &'a [f64],
    /// The measured input that drove the model (for the cross-correlation).
    pub input: &'a [f64],
    /// Regime signals.
    pub regimes: RegimeSignals<'a>,
}

/// Options of [`validate`]. Every field's default is in its doc.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidateOptions {
    /// Largest lag \[samples\] of the correlation tests (default 50). The run
    /// must hold more than `2 · max_lag` samples, so that every lag's sum
    /// uses at least half of them.
    pub max_lag: usize,
    /// Largest fraction of lags whose correlation may lie outside the 99 %
    /// band for a test to pass (default 0.05: 2 of 50 lags pass, 3 fail;
    /// for a white residual 3 or more of 50 lags fall outside with
    /// probability ≈ 1.4 %).
    pub max_outside_frac: f64,
    /// Family-wise false-alarm probability of the single-lag part of the
    /// correlation tests (default 0.01): a test also fails when any lag
    /// exceeds [`family_z`]`(family_alpha, lags) / √N`, so that one sharp
    /// peak (a missed delay) fails it even when few lags are outside.
    pub family_alpha: f64,
    /// Half-width of the residual's band in robust standard deviations,
    /// `k` in `|e| > k · 1.4826 · MAD(e)` (default 3: a Gaussian residual
    /// leaves it on 0.27 % of its samples).
    ///
    /// WARNING: when more than half of the residual's samples are exactly
    /// equal (a quantised or mostly perfect prediction) the MAD is 0 and every
    /// non-zero residual sample counts as out of band.
    pub band_k: f64,
    /// Out-of-band runs closer than this \[s\] are merged into one interval
    /// (default 0.005 s).
    pub merge_gap_s: f64,
    /// Merged intervals shorter than this \[s\] (`t_end − t_start`) are
    /// dropped (default 0.002 s; a single out-of-band sample has length 0).
    pub min_interval_s: f64,
    /// Near-zero velocity: |vel| < this fraction of max |vel| (default 0.02;
    /// every sample when the velocity is zero throughout).
    pub near_zero_velocity_frac: f64,
    /// Velocity reversal: the velocity counts as positive once above
    /// `+h` and as negative once below `−h`, `h` = this fraction of
    /// max |vel| (default 0.02); a reversal is a change of that state, placed
    /// at the last zero crossing before it (linear interpolation).
    pub reversal_hysteresis_frac: f64,
    /// Velocity and command reversal: samples within ± this \[s\] of a
    /// reversal (default 0.02 s).
    pub reversal_window_s: f64,
    /// Velocity and command reversal: each side of a reversal's window is
    /// at most this fraction of the gap to the neighbouring reversal
    /// (default 0.25, in (0, 0.5]), so that a regime of close reversals
    /// covers at most half of their time (a 1–60 Hz multisine's velocity
    /// reversals merged into 99 % of the run at ±20 ms, a hunting valve's
    /// command turns into 98 %).
    pub reversal_window_gap_frac: f64,
    /// Pressure near supply: |Δp| > this fraction of Ps (default 0.8).
    pub pressure_near_supply_frac: f64,
    /// Null region: |spool command| < this fraction of its largest value
    /// (default 0.05).
    pub null_region_frac: f64,
    /// Command reversal: the spool command turns back by more than this
    /// fraction of its range (default 0.05), so a sticking valve's hunting
    /// does not count as the test's reversals.
    pub command_reversal_frac: f64,
    /// Low speed: |vel| < this fraction of the axis's velocity limit
    /// (default 0.05).
    pub low_speed_frac: f64,
    /// High speed: |vel| > this fraction of the axis's velocity limit
    /// (default 0.5).
    pub high_speed_frac: f64,
    /// Drive saturation: |drive| ≥ this fraction of the drive limit
    /// (default 0.98).
    pub drive_saturation_frac: f64,
    /// Step transient: a demand jump is a sample-to-sample change of the
    /// demand larger than this \[deg\] (default 0.5 deg; a 10 Hz, 7° sine at
    /// 1 kHz changes by at most 0.44 deg per sample).
    pub step_min_jump_deg: f64,
    /// Step transient: samples from a jump to this long \[s\] after it
    /// (default 0.5 s).
    pub step_transient_s: f64,
    /// Welch segment length \[s\] of the residual spectrum (default 0.5 s,
    /// 2 Hz resolution), capped at a quarter of the run; fewer than 16
    /// samples per segment make the band unavailable.
    pub welch_segment_s: f64,
    /// The measurement's noise floor is the median Welch PSD of `measured`
    /// above this fraction of the Nyquist frequency (default 0.5), taken as
    /// white.
    pub noise_floor_from_nyquist_frac: f64,
    /// The residual band is the narrowest contiguous band holding at least
    /// this fraction of the residual's energy above the noise floor
    /// (default 0.8).
    pub band_energy_frac: f64,
    /// A bin counts as above the noise floor only where the residual PSD
    /// exceeds `floor · (1 + band_significance_sd / √segments)` (default 3:
    /// three times the relative standard deviation `1/√segments` of a Welch
    /// estimate of white noise), so that the floor's own scatter is not
    /// reported as a band.
    pub band_significance_sd: f64,
    /// The band is unavailable when the excess energy is below this
    /// fraction of the residual's spectral energy (default 0.01): the
    /// residual is then the measurement noise.
    pub band_min_excess_frac: f64,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        ValidateOptions {
            max_lag: 50,
            max_outside_frac: 0.05,
            family_alpha: 0.01,
            band_k: 3.0,
            merge_gap_s: 0.005,
            min_interval_s: 0.002,
            near_zero_velocity_frac: 0.02,
            reversal_hysteresis_frac: 0.02,
            reversal_window_s: 0.02,
            reversal_window_gap_frac: 0.25,
            pressure_near_supply_frac: 0.8,
            null_region_frac: 0.05,
            command_reversal_frac: 0.05,
            low_speed_frac: 0.05,
            high_speed_frac: 0.5,
            drive_saturation_frac: 0.98,
            step_min_jump_deg: 0.5,
            step_transient_s: 0.5,
            welch_segment_s: 0.5,
            noise_floor_from_nyquist_frac: 0.5,
            band_energy_frac: 0.8,
            band_significance_sd: 3.0,
            band_min_excess_frac: 0.01,
        }
    }
}

/// Residual whiteness: normalised autocorrelation of the mean-removed
/// residual, `R(k) = Σ_{i<N−k} e_i e_{i+k} / Σ e_i²`, lags `1..=max_lag`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Whiteness {
    /// `R(k)` for `k = 1..=max_lag` (index 0 is lag 1).
    pub autocorr: Vec<f64>,
    /// The 99 % band `Z_99 / √N`.
    pub band_99: f64,
    /// Lags with `|R(k)|` above the band.
    pub n_outside: usize,
    /// `n_outside / max_lag`.
    pub outside_frac: f64,
    /// Lag \[samples\] of the largest `|R(k)|`.
    pub worst_lag: i64,
    /// `R` at `worst_lag`.
    pub worst_value: f64,
    /// The family-wise band `family_z(family_alpha, lags) / √N`.
    pub band_family: f64,
    /// `outside_frac ≤ max_outside_frac` and `|worst_value| ≤ band_family`.
    pub pass: bool,
}

/// Residual–input cross-correlation of the mean-removed signals,
/// `C(k) = Σ_i e_{i+k} u_i / √(Σ e² Σ u²)` over the index pairs inside the
/// run, lags `−max_lag..=max_lag`: a positive lag means the residual follows
/// the input by `k` samples (an input effect the model misses).
///
/// The band `Z_99 / √N` holds for any input when the residual is white and
/// independent of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CrossCorrelation {
    /// Lags \[samples\], `−max_lag..=max_lag`.
    pub lags: Vec<i64>,
    /// `C(k)` at each lag.
    pub crosscorr: Vec<f64>,
    /// The 99 % band `Z_99 / √N`.
    pub band_99: f64,
    /// Lags with `|C(k)|` above the band.
    pub n_outside: usize,
    /// `n_outside / (2 max_lag + 1)`.
    pub outside_frac: f64,
    /// Lag \[samples\] of the largest `|C(k)|`.
    pub worst_lag: i64,
    /// `C` at `worst_lag`.
    pub worst_value: f64,
    /// The family-wise band `family_z(family_alpha, lags) / √N`.
    pub band_family: f64,
    /// `outside_frac ≤ max_outside_frac` and `|worst_value| ≤ band_family`.
    pub pass: bool,
}

/// The residual energy of one regime and where the residual leaves its band
/// inside it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegimeShare {
    /// One of [`REGIMES`] or [`OTHER`].
    pub regime: &'static str,
    /// Residual energy on the regime's samples / total residual energy
    /// (`Σ_{i∈regime} e_i² / Σ e_i²`; 0 when the residual is zero). Regimes
    /// overlap, so the shares need not sum to 1; [`OTHER`] holds the samples
    /// of no regime.
    pub energy_share: f64,
    /// Fraction of the samples in the regime: an energy share well above it
    /// means the residual concentrates there.
    pub time_share: f64,
    /// `[t_start_s, t_end_s]` of the out-of-band intervals labelled with this
    /// regime (the regime holding most of the interval's samples), by start.
    pub intervals: Vec<[f64; 2]>,
}

/// A regime that could not be labelled, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnlabelledRegime {
    /// One of [`REGIMES`].
    pub regime: &'static str,
    /// Why (the missing signal).
    pub reason: String,
}

/// Where the residual spectrum holds its energy beyond the measurement's
/// noise floor (the [`FREQUENCY_BAND`] regime).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyBand {
    /// Always [`FREQUENCY_BAND`].
    pub regime: &'static str,
    /// Lower edge \[Hz\] (bin centre).
    pub f_lo_hz: f64,
    /// Upper edge \[Hz\] (bin centre).
    pub f_hi_hz: f64,
    /// Frequency \[Hz\] of the largest excess PSD.
    pub peak_hz: f64,
    /// Fraction of the excess energy inside `[f_lo_hz, f_hi_hz]`.
    pub energy_frac: f64,
    /// Excess energy / total residual spectral energy: how much of the
    /// residual the noise floor does not explain.
    pub excess_frac: f64,
    /// The measurement's noise floor \[unit²/Hz\].
    pub noise_floor_psd: f64,
    /// Welch frequency resolution \[Hz\].
    pub resolution_hz: f64,
}

/// The validation report of one subsystem. Serialises without NaN or null:
/// every item that cannot be computed is `{"status":"unavailable",...}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubsystemValidation {
    /// Subsystem name.
    pub name: String,
    /// Samples.
    pub n_samples: usize,
    /// NRMSE fit `100 · (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)` \[%\] (as MATLAB's
    /// `compare`); unavailable for a constant measurement.
    pub fit_pct: Metric<f64>,
    /// RMS of the residual, in the signal's unit.
    pub rms: f64,
    /// Largest |residual|, in the signal's unit.
    pub max_abs: f64,
    /// Robust scale `1.4826 · MAD(e)` of the residual.
    pub sigma_robust: f64,
    /// Half-width `band_k · sigma_robust` of the band the residual leaves.
    pub band_half_width: f64,
    /// Residual whiteness; unavailable for a zero residual.
    pub whiteness: Metric<Whiteness>,
    /// Residual–input cross-correlation; unavailable for a zero residual or
    /// a constant input.
    pub cross_correlation: Metric<CrossCorrelation>,
    /// Labelled regimes and [`OTHER`], largest energy share first (ties in
    /// the order of [`REGIMES`], then [`OTHER`]).
    pub worst_regimes: Vec<RegimeShare>,
    /// Regimes whose signal was not given.
    pub unlabelled_regimes: Vec<UnlabelledRegime>,
    /// Residual spectrum band beyond the noise floor.
    pub residual_band: Metric<FrequencyBand>,
}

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

/// Median absolute deviation about the median.
fn mad(x: &[f64]) -> f64 {
    let med = median(x.to_vec());
    median(x.iter().map(|v| (v - med).abs()).collect())
}

fn median(mut x: Vec<f64>) -> f64 {
    let n = x.len();
    let (_, &mut hi, _) = x.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        hi
    } else {
        let lo = x[..n / 2].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    }
}

fn demeaned(x: &[f64]) -> Vec<f64> {
    let m = mean(x);
    x.iter().map(|v| v - m).collect()
}

/// `Σ_i a_{i+k} b_i` over the pairs inside the slices (`k` may be negative).
fn lagged_dot(a: &[f64], b: &[f64], k: i64) -> f64 {
    let n = a.len();
    let m = k.unsigned_abs() as usize;
    if k >= 0 {
        a[m..].iter().zip(&b[..n - m]).map(|(x, y)| x * y).sum()
    } else {
        a[..n - m].iter().zip(&b[m..]).map(|(x, y)| x * y).sum()
    }
}

fn worst(lags: &[i64], c: &[f64]) -> (i64, f64) {
    let mut best = (lags[0], c[0]);
    for (&l, &v) in lags.iter().zip(c) {
        if v.abs() > best.1.abs() {
            best = (l, v);
        }
    }
    best
}

fn whiteness(e: &[f64], opts: &ValidateOptions) -> Metric<Whiteness> {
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

fn cross_correlation(e: &[f64], u: &[f64], opts: &ValidateOptions) -> Metric<CrossCorrelation> {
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

/// Membership of each labelled regime of the input's [`RegimeSet`] (in
/// its order; `None` when not labelled) and the reasons for those not
/// labelled.
type Masks = Vec<(&'static str, Option<Vec<bool>>)>;

fn regime_masks(
    v: &ValidationInput,
    fs_hz: f64,
    o: &ValidateOptions,
) -> (Masks, Vec<UnlabelledRegime>) {
    let t = v.t;
    let r = &v.regimes;
    let mut missing = Vec::new();
    let vmax = |x: &[f64]| x.iter().fold(0.0f64, |m, y| m.max(y.abs()));
    let below = |x: &[f64], frac: f64| -> Vec<bool> {
        let m = vmax(x);
        // A signal at zero throughout is below every level.
        x.iter().map(|y| y.abs() < frac * m || m == 0.0).collect()
    };
    let speed_ref = |x: &[f64]| -> f64 {
        if r.vel_limit_deg_s > 0.0 {
            r.vel_limit_deg_s
        } else {
            vmax(x)
        }
    };
    let reversals = |x: &[f64]| -> Vec<bool> {
        let rev = reversal_times_s(t, x, o.reversal_hysteresis_frac * vmax(x));
        reversal_windows_mask(t, &rev, o)
    };
    let masks = r
        .set
        .names()
        .iter()
        .map(|&name| {
            let (signal, needs): (Option<&[f64]>, &str) = match name {
                NEAR_ZERO_VELOCITY | VELOCITY_REVERSAL | LOW_SPEED | HIGH_SPEED => {
                    (r.vel_deg_s, "vel_deg_s")
                }
                PRESSURE_NEAR_SUPPLY => (r.dp_bar, "dp_bar"),
                DRIVE_SATURATION => (r.drive_v, "drive_v"),
                STEP_TRANSIENT => (r.demand_pos_deg, "demand_pos_deg"),
                _ => (r.spool_command, "spool_command"),
            };
            let Some(x) = signal else {
                missing.push(UnlabelledRegime {
                    regime: name,
                    reason: format!("regime signal `{needs}` not given"),
                });
                return (name, None);
            };
            let m = match name {
                NEAR_ZERO_VELOCITY => below(x, o.near_zero_velocity_frac),
                // Speeds of the axis: fractions of its velocity limit.
                LOW_SPEED => {
                    let thr = o.low_speed_frac * speed_ref(x);
                    x.iter().map(|y| y.abs() < thr || thr == 0.0).collect()
                }
                HIGH_SPEED => {
                    let thr = o.high_speed_frac * speed_ref(x);
                    x.iter().map(|y| y.abs() > thr && thr > 0.0).collect()
                }
                VELOCITY_REVERSAL => reversals(x),
                // The command turns back by more than a share of its range
                // (a sticking valve's hunting is not a reversal of the
                // command the test asked for).
                COMMAND_REVERSAL => {
                    let (lo, hi) = x
                        .iter()
                        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
                    let turns = turning_times_s(t, x, o.command_reversal_frac * (hi - lo));
                    reversal_windows_mask(t, &turns, o)
                }
                NULL_REGION => below(x, o.null_region_frac),
                PRESSURE_NEAR_SUPPLY => {
                    let thr = o.pressure_near_supply_frac * r.supply_pressure_bar;
                    x.iter().map(|y| y.abs() > thr).collect()
                }
                DRIVE_SATURATION => {
                    let thr = o.drive_saturation_frac * r.drive_limit_v;
                    x.iter().map(|y| y.abs() >= thr).collect()
                }
                _ => {
                    let jumps: Vec<f64> = x
                        .windows(2)
                        .enumerate()
                        .filter(|(_, w)| (w[1] - w[0]).abs() > o.step_min_jump_deg)
                        .map(|(i, _)| t[i + 1])
                        .collect();
                    // Half a sample before the jump so that its own sample counts.
                    windows_mask(t, &jumps, 0.5 / fs_hz, o.step_transient_s)
                }
            };
            (name, Some(m))
        })
        .collect();
    (masks, missing)
}

/// The spool command [-] of a logged drive [V]: `drive / drive_limit` with
/// the dither averaged out, so that the regimes see the command the
/// controller meant, not the dither's reversals: a centred moving average
/// over exactly one dither period (`fs_hz / dither_hz` samples, fractional,
/// on the piecewise-linear running sum), applied twice (a triangular
/// window of two periods; once leaves a ripple whose rate is as large as a
/// slow command's). Zero phase; the ends use the nearest full window.
/// Without dither (`dither_hz` ≤ 0), the drive over its limit.
pub fn spool_command(drive_v: &[f64], drive_limit_v: f64, fs_hz: f64, dither_hz: f64) -> Vec<f64> {
    let scale = if drive_limit_v > 0.0 {
        1.0 / drive_limit_v
    } else {
        1.0
    };
    let x: Vec<f64> = drive_v.iter().map(|d| d * scale).collect();
    let len = if dither_hz > 0.0 && fs_hz > 0.0 {
        fs_hz / dither_hz
    } else {
        0.0
    };
    let n = x.len();
    if len < 1.5 || n < 2 || len >= (n - 1) as f64 {
        return x;
    }
    let average = |x: &[f64]| -> Vec<f64> {
        // Running sum S(k) = Σ_{i<k} x_i, read between samples linearly.
        let mut prefix = Vec::with_capacity(n + 1);
        prefix.push(0.0);
        for v in x {
            prefix.push(prefix[prefix.len() - 1] + v);
        }
        let at = |u: f64| -> f64 {
            let u = u.clamp(0.0, n as f64);
            let k = (u.floor() as usize).min(n - 1);
            prefix[k] + (u - k as f64) * x[k]
        };
        (0..n)
            .map(|i| {
                let lo = (i as f64 + 0.5 - 0.5 * len).clamp(0.0, n as f64 - len);
                (at(lo + len) - at(lo)) / len
            })
            .collect()
    };
    average(&average(&x))
}

/// Times \[s\] of the turning points of `x` with hysteresis `h`: an
/// extreme counts once `x` has come back from it by more than `h`, placed
/// at the extreme's sample.
pub fn turning_times_s(t: &[f64], x: &[f64], h: f64) -> Vec<f64> {
    let mut out = Vec::new();
    if x.is_empty() || h.is_nan() || h <= 0.0 {
        return out;
    }
    // dir: +1 rising (tracking a maximum), −1 falling, 0 not yet known.
    let (mut dir, mut ext, mut ext_i) = (0i8, x[0], 0usize);
    let (mut lo, mut hi) = ((x[0], 0usize), (x[0], 0usize));
    for (i, &v) in x.iter().enumerate() {
        match dir {
            0 => {
                if v > hi.0 {
                    hi = (v, i);
                }
                if v < lo.0 {
                    lo = (v, i);
                }
                if hi.0 - v > h {
                    (dir, ext, ext_i) = (-1, v, i);
                    out.push(t[hi.1]);
                } else if v - lo.0 > h {
                    (dir, ext, ext_i) = (1, v, i);
                    out.push(t[lo.1]);
                }
            }
            1 => {
                if v > ext {
                    (ext, ext_i) = (v, i);
                } else if ext - v > h {
                    out.push(t[ext_i]);
                    (dir, ext, ext_i) = (-1, v, i);
                }
            }
            _ => {
                if v < ext {
                    (ext, ext_i) = (v, i);
                } else if v - ext > h {
                    out.push(t[ext_i]);
                    (dir, ext, ext_i) = (1, v, i);
                }
            }
        }
    }
    // The first turn of a run that starts moving is its start, not a reversal.
    if let Some(&first) = out.first()
        && first == t[0]
    {
        out.remove(0);
    }
    out
}

/// Times \[s\] of the velocity reversals: the sign state (+ above `h`, −
/// below `−h`) changes; each is placed at the last zero crossing before the
/// change, interpolated linearly.
fn reversal_times_s(t: &[f64], vel: &[f64], h: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut state = 0i8;
    let mut last_cross_s = t[0];
    for i in 0..vel.len() {
        if i > 0 && (vel[i - 1] > 0.0) != (vel[i] > 0.0) {
            let (a, b) = (vel[i - 1], vel[i]);
            let w = if a != b { a / (a - b) } else { 0.0 };
            last_cross_s = t[i - 1] + w.clamp(0.0, 1.0) * (t[i] - t[i - 1]);
        }
        let s = if vel[i] > h {
            1
        } else if vel[i] < -h {
            -1
        } else {
            0
        };
        if s != 0 {
            if state != 0 && s != state {
                out.push(last_cross_s);
            }
            state = s;
        }
    }
    out
}

/// The samples within ±[`ValidateOptions::reversal_window_s`] of each
/// reversal (`centres`, increasing), each side cut to
/// [`ValidateOptions::reversal_window_gap_frac`] of the gap to the
/// neighbouring reversal: reversals closer than the window (a multisine's
/// velocity, a hunting valve's command) then leave part of the time between
/// them out of the regime instead of merging into all of it, where no
/// residual could sit more than the regime's time explains.
fn reversal_windows_mask(t: &[f64], centres: &[f64], o: &ValidateOptions) -> Vec<bool> {
    let (half_s, frac) = (o.reversal_window_s, o.reversal_window_gap_frac);
    let mut m = vec![false; t.len()];
    for (i, &c) in centres.iter().enumerate() {
        let before = i
            .checked_sub(1)
            .map_or(half_s, |j| half_s.min(frac * (c - centres[j])));
        let after = centres
            .get(i + 1)
            .map_or(half_s, |&d| half_s.min(frac * (d - c)));
        mark(&mut m, t, c - before, c + after);
    }
    m
}

/// Samples with `tc − before ≤ t ≤ tc + after` for some centre `tc`
/// (`centres` sorted).
fn windows_mask(t: &[f64], centres: &[f64], before_s: f64, after_s: f64) -> Vec<bool> {
    let mut m = vec![false; t.len()];
    for &c in centres {
        mark(&mut m, t, c - before_s, c + after_s);
    }
    m
}

/// Sets the samples of `t` (increasing) in `[from, to]`.
fn mark(m: &mut [bool], t: &[f64], from: f64, to: f64) {
    let lo = t.partition_point(|&x| x < from);
    let hi = t.partition_point(|&x| x <= to);
    for b in &mut m[lo..hi.max(lo)] {
        *b = true;
    }
}

fn regime_shares(
    t: &[f64],
    e: &[f64],
    energy: f64,
    half_width: f64,
    masks: &Masks,
    o: &ValidateOptions,
) -> Vec<RegimeShare> {
    let n = e.len();
    let other: Vec<bool> = (0..n)
        .map(|i| masks.iter().filter_map(|(_, m)| m.as_ref()).all(|m| !m[i]))
        .collect();
    // Evaluated regimes in the fixed order, `other` last.
    let mut regimes: Vec<(&'static str, &[bool])> = masks
        .iter()
        .filter_map(|(name, m)| m.as_deref().map(|m| (*name, m)))
        .collect();
    regimes.push((OTHER, &other));

    let mut shares: Vec<RegimeShare> = regimes
        .iter()
        .map(|&(regime, m)| {
            // fold from +0: an empty f64 sum is −0.
            let re = e
                .iter()
                .zip(m)
                .filter(|(_, b)| **b)
                .fold(0.0, |acc, (x, _)| acc + x * x);
            let count = m.iter().filter(|b| **b).count();
            RegimeShare {
                regime,
                energy_share: if energy > 0.0 { re / energy } else { 0.0 },
                time_share: count as f64 / n as f64,
                intervals: Vec::new(),
            }
        })
        .collect();

    for (i0, i1) in out_of_band_intervals(t, e, half_width, o) {
        // Label: the regime with most samples in the interval; ties in order.
        let mut best = (0usize, 0usize);
        for (j, (_, m)) in regimes.iter().enumerate() {
            let c = m[i0..=i1].iter().filter(|b| **b).count();
            if c > best.1 {
                best = (j, c);
            }
        }
        shares[best.0].intervals.push([t[i0], t[i1]]);
    }
    // Stable: ties keep the fixed order.
    shares.sort_by(|a, b| b.energy_share.total_cmp(&a.energy_share));
    shares
}

/// Index ranges `[i0, i1]` (inclusive) of the merged out-of-band runs.
fn out_of_band_intervals(
    t: &[f64],
    e: &[f64],
    half_width: f64,
    o: &ValidateOptions,
) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (i, x) in e.iter().enumerate() {
        if x.abs() > half_width {
            match runs.last_mut() {
                Some(last) if t[i] - t[last.1] <= o.merge_gap_s || last.1 + 1 == i => last.1 = i,
                _ => runs.push((i, i)),
            }
        }
    }
    runs.retain(|&(a, b)| t[b] - t[a] >= o.min_interval_s);
    runs
}

fn residual_band(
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
