//! What a validation takes (the run's signals, its regimes, the options)
//! and gives (the fit, the residual tests, the regimes, the band).

use serde::Serialize;

use crate::metric::Metric;

/// Two-sided 99 % quantile of the standard normal distribution: the band of
/// a normalised correlation of white noise is ±`Z_99 / √N`.
pub const Z_99: f64 = 2.576;

/// Two-sided tail `P(|Z| > z)` of the standard normal distribution,
/// `erfc(z / √2)` by Abramowitz & Stegun 7.1.26 (absolute error ≤ 1.5e-7).
pub(crate) fn normal_two_sided_tail(z: f64) -> f64 {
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
/// its own terms (with a sticking valve the measured velocity reverses
/// most of the time, so velocity regimes tell nothing about the valve).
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
    /// out; see [`spool_command`](super::spool_command)): command reversals and the null region.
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

/// Options of [`validate`](super::validate). Every field's default is in its doc.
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
