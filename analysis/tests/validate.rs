//! Subsystem validation report: fit %, residual whiteness and cross-correlation
//! against closed forms and numpy, regime attribution on synthetic runs with
//! a known injected error, and bad input.

use fmscope_analysis::AnalysisError;
use fmscope_analysis::checking::validate::{
    CrossCorrelation, DRIVE_SATURATION, OTHER, PRESSURE_NEAR_SUPPLY, REGIMES, RegimeSignals,
    SubsystemValidation, VELOCITY_REVERSAL, ValidateOptions, ValidationInput, Whiteness, family_z,
    validate,
};
use serde_json::json;

use crate::support::{Noise, TWO_PI, f64s, run_python, time_grid};

fn input<'a>(
    t: &'a [f64],
    measured: &'a [f64],
    predicted: &'a [f64],
    u: &'a [f64],
    regimes: RegimeSignals<'a>,
) -> ValidationInput<'a> {
    ValidationInput {
        name: "valve",
        t,
        measured,
        predicted,
        input: u,
        regimes,
    }
}

fn whiteness(r: &SubsystemValidation) -> &Whiteness {
    r.whiteness.value().expect("whiteness available")
}

fn xcorr(r: &SubsystemValidation) -> &CrossCorrelation {
    r.cross_correlation
        .value()
        .expect("cross-correlation available")
}

/// The JSON of a report never holds NaN or null (serde_json writes NaN as null).
fn assert_clean_json(r: &SubsystemValidation) -> String {
    let s = serde_json::to_string(r).expect("serialise");
    assert!(!s.contains("null") && !s.contains("NaN"), "{s}");
    s
}

#[test]
fn val_analytic_perfect_prediction_fit_100_rms_0_no_intervals() {
    let fs = 1000.0;
    let t = time_grid(3000, fs);
    let y: Vec<f64> = t.iter().map(|t| 5.0 * (TWO_PI * 2.0 * t).sin()).collect();
    let vel: Vec<f64> = t.iter().map(|t| (TWO_PI * 2.0 * t).cos()).collect();
    let regimes = RegimeSignals {
        vel_deg_s: Some(&vel),
        ..RegimeSignals::none()
    };
    let r = validate(&input(&t, &y, &y, &y, regimes), &ValidateOptions::default()).unwrap();
    assert_eq!(r.fit_pct.get(), Some(100.0));
    assert_eq!(r.rms, 0.0);
    assert_eq!(r.max_abs, 0.0);
    assert!(r.worst_regimes.iter().all(|s| s.intervals.is_empty()));
    assert!(r.worst_regimes.iter().all(|s| s.energy_share == 0.0));
    // A zero residual has no correlation to test: a reason, not NaN.
    assert!(r.whiteness.reason().unwrap().contains("constant"));
    assert!(r.cross_correlation.reason().is_some());
    assert!(r.residual_band.reason().is_some());
    assert_clean_json(&r);
}

#[test]
fn val_analytic_fit_of_nine_tenths_sine_is_90_pct() {
    // Whole periods: mean(y) = 0 up to round-off, ‖y − 0.9y‖ = 0.1‖y‖.
    let fs = 1000.0;
    let t = time_grid(5000, fs);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 3.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().map(|v| 0.9 * v).collect();
    let r = validate(
        &input(&t, &y, &p, &y, RegimeSignals::none()),
        &ValidateOptions::default(),
    )
    .unwrap();
    // Round-off of sums of 5000 terms: 1e-9 %.
    assert!((r.fit_pct.get().unwrap() - 90.0).abs() < 1e-9, "{}", r);
    // rms of 0.1 sin = 0.1/√2, max 0.1 (the grid hits the peaks at 3 Hz/1 kHz
    // only to within cos(2π·3/1000 / 2) − 1 ≈ 4e-5 relative).
    assert!((r.rms - 0.1 / 2f64.sqrt()).abs() < 1e-12);
    assert!((r.max_abs - 0.1).abs() < 1e-5);
}

#[test]
fn val_analytic_white_residual_passes_with_one_pct_of_lags_outside() {
    let fs = 1000.0;
    let n = 200_000;
    let t = time_grid(n, fs);
    let mut nz = Noise::new(7);
    let e = nz.vec(n, 0.3);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 1.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().zip(&e).map(|(y, e)| y - e).collect();
    let u = nz.vec(n, 1.0);
    // 2000 lags: about 20 expected outside the 99 % band (binomial sd ≈ 4.5);
    // 8..=36 is ±2.7 sd, so a correct band fails this with < 1 % probability
    // (and the seed is fixed).
    let opts = ValidateOptions {
        max_lag: 2000,
        ..Default::default()
    };
    let r = validate(&input(&t, &y, &p, &u, RegimeSignals::none()), &opts).unwrap();
    let w = whiteness(&r);
    assert!((w.band_99 - 2.576 / (n as f64).sqrt()).abs() < 1e-15);
    assert!((8..=36).contains(&w.n_outside), "{} outside", w.n_outside);
    assert!(w.pass);
    let c = xcorr(&r);
    assert_eq!(c.lags.len(), 4001);
    // 4001 lags: ≈ 40 expected, sd ≈ 6.3; 20..=60 is ±3.2 sd.
    assert!((20..=60).contains(&c.n_outside), "{} outside", c.n_outside);
    assert!(c.pass);
    // The test generator sums 4 uniforms (Irwin–Hall, lighter tails than a
    // Gaussian), for which 1.4826·MAD is ≈ 3.3 % above σ; sampling sd of
    // the MAD here ≈ 0.3 %: 0.29..0.32 holds both.
    assert!(
        r.sigma_robust > 0.29 && r.sigma_robust < 0.32,
        "{}",
        r.sigma_robust
    );
}

#[test]
fn val_analytic_low_pass_residual_fails_whiteness_with_r1_equal_a() {
    // e[i] = a e[i−1] + w[i]: R(k) = a^k for a stationary AR(1).
    let fs = 1000.0;
    let n = 50_000;
    let a = 0.9;
    let t = time_grid(n, fs);
    let mut nz = Noise::new(3);
    let mut e = vec![0.0; n];
    for i in 1..n {
        e[i] = a * e[i - 1] + (1.0 - a) * nz.gauss();
    }
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 1.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().zip(&e).map(|(y, e)| y - e).collect();
    let u = nz.vec(n, 1.0);
    let r = validate(
        &input(&t, &y, &p, &u, RegimeSignals::none()),
        &ValidateOptions::default(),
    )
    .unwrap();
    let w = whiteness(&r);
    assert!(!w.pass);
    assert_eq!(w.worst_lag, 1);
    // The sd of the estimate of R(1) for AR(1) is ≈ √((1 − a²)/N) ≈ 0.002;
    // 0.01 is 5 sd.
    assert!((w.autocorr[0] - a).abs() < 0.01, "{}", w.autocorr[0]);
    assert!(
        (w.autocorr[9] - a.powi(10)).abs() < 0.03,
        "{}",
        w.autocorr[9]
    );
    // The filtered residual is independent of the input: that test passes.
    assert!(xcorr(&r).pass);
    assert!(r.to_string().contains("whiteness        FAIL"));
}

#[test]
fn val_analytic_residual_following_input_by_7_samples_peaks_at_lag_7() {
    let fs = 1000.0;
    let n = 20_000;
    let lag = 7;
    let t = time_grid(n, fs);
    let mut nz = Noise::new(5);
    let u = nz.vec(n, 1.0);
    let w = nz.vec(n, 1.0);
    // e = 0.5 u[i − 7] + w: C(7) = 0.5 / √(0.25 + 1) ≈ 0.447 for unit white u, w.
    let e: Vec<f64> = (0..n)
        .map(|i| if i >= lag { 0.5 * u[i - lag] } else { 0.0 } + w[i])
        .collect();
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 1.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().zip(&e).map(|(y, e)| y - e).collect();
    let r = validate(
        &input(&t, &y, &p, &u, RegimeSignals::none()),
        &ValidateOptions::default(),
    )
    .unwrap();
    let c = xcorr(&r);
    assert!(!c.pass);
    assert_eq!(c.worst_lag, lag as i64);
    let expect = 0.5 / 1.25f64.sqrt();
    // Estimation sd ≈ 1/√N ≈ 0.007; 0.03 is > 4 sd.
    assert!((c.worst_value - expect).abs() < 0.03, "{}", c.worst_value);
    // The residual itself stays white (u and w white): whiteness passes.
    assert!(whiteness(&r).pass);
    assert!(r.to_string().contains("cross-corr input FAIL"));
}

#[test]
fn val_analytic_family_band_is_bonferroni_normal_quantile() {
    // One lag: the 99 % two-sided quantile 2.5758; 100 lags: per-lag 1e-4,
    // quantile 3.8906 (normal tables). Tolerance 0.005 in z (the erfc
    // approximation's 1.5e-7 absolute error moves z by < 0.001 here).
    assert!((family_z(0.01, 1) - 2.5758).abs() < 0.005);
    assert!((family_z(0.01, 100) - 3.8906).abs() < 0.005);
}

#[test]
fn val_numpy_correlate_autocorrelation_and_crosscorrelation() {
    let fs = 500.0;
    let n = 3000;
    let t = time_grid(n, fs);
    let mut nz = Noise::new(21);
    let u: Vec<f64> = (0..n)
        .map(|i| (TWO_PI * 4.0 * t[i]).sin() + 0.3 * nz.gauss())
        .collect();
    let mut e = vec![0.0; n];
    for i in 1..n {
        e[i] = 0.6 * e[i - 1] + 0.2 * nz.gauss() + if i >= 3 { 0.1 * u[i - 3] } else { 0.0 };
    }
    // A non-zero mean: both sides remove it.
    let y: Vec<f64> = (0..n).map(|i| 2.0 + (TWO_PI * 1.5 * t[i]).cos()).collect();
    let p: Vec<f64> = y.iter().zip(&e).map(|(y, e)| y - e - 0.05).collect();
    let opts = ValidateOptions {
        max_lag: 40,
        ..Default::default()
    };
    let r = validate(&input(&t, &y, &p, &u, RegimeSignals::none()), &opts).unwrap();
    let resid: Vec<f64> = y.iter().zip(&p).map(|(y, p)| y - p).collect();
    let peer = run_python(
        "correlation.py",
        &json!({"e": resid, "u": u, "max_lag": opts.max_lag}),
        &[],
    );
    let ac = f64s(&peer["autocorr"]);
    let cc = f64s(&peer["crosscorr"]);
    let lags: Vec<i64> = f64s(&peer["lags"]).iter().map(|v| *v as i64).collect();
    let w = whiteness(&r);
    let c = xcorr(&r);
    assert_eq!(ac.len(), w.autocorr.len());
    assert_eq!(lags, c.lags);
    // Same sums in another order: 1e-12 absolute on correlations in [−1, 1].
    for (a, b) in w.autocorr.iter().zip(&ac) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    for (a, b) in c.crosscorr.iter().zip(&cc) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

/// A 10 s run at 1 kHz with a 0.5 Hz sine velocity (reversals every second),
/// its Δp and drive, and a measured signal carrying white sensor noise of
/// `noise_sigma`; the prediction is the noise-free signal minus an `error`
/// that the caller injects, so the residual is noise + error.
struct Run {
    t: Vec<f64>,
    vel: Vec<f64>,
    dp: Vec<f64>,
    drive: Vec<f64>,
    y: Vec<f64>,
    noise: Vec<f64>,
}

fn run(dp_amp_bar: f64, drive_amp_v: f64, noise_sigma: f64) -> Run {
    let fs = 1000.0;
    let n = 10_000;
    let t = time_grid(n, fs);
    // vel ∝ sin(πt): zero (and reversing) at t = 1, 2, …, 9 s.
    let vel: Vec<f64> = t.iter().map(|t| 100.0 * (TWO_PI * 0.5 * t).sin()).collect();
    // Δp and drive in quadrature with vel: their peaks fall between the
    // reversals, at t = 0.5, 1.5, … s.
    let dp: Vec<f64> = t
        .iter()
        .map(|t| dp_amp_bar * (TWO_PI * 0.5 * t).cos())
        .collect();
    let drive: Vec<f64> = t
        .iter()
        .map(|t| (drive_amp_v * (TWO_PI * 0.5 * t).cos()).clamp(-10.0, 10.0))
        .collect();
    let y: Vec<f64> = t.iter().map(|t| 3.0 * (TWO_PI * 0.5 * t).cos()).collect();
    let noise = Noise::new(99).vec(n, noise_sigma);
    Run {
        t,
        vel,
        dp,
        drive,
        y,
        noise,
    }
}

fn validate_run(r: &Run, error: &[f64]) -> SubsystemValidation {
    let measured: Vec<f64> = r.y.iter().zip(&r.noise).map(|(y, w)| y + w).collect();
    let p: Vec<f64> = r.y.iter().zip(error).map(|(y, e)| y - e).collect();
    let regimes = RegimeSignals {
        vel_deg_s: Some(&r.vel),
        dp_bar: Some(&r.dp),
        drive_v: Some(&r.drive),
        demand_pos_deg: None,
        supply_pressure_bar: 210.0,
        drive_limit_v: 10.0,
        ..RegimeSignals::none()
    };
    let out = validate(
        &input(&r.t, &measured, &p, &r.drive, regimes),
        &ValidateOptions::default(),
    )
    .unwrap();
    assert_clean_json(&out);
    out
}

#[test]
fn val_analytic_error_at_reversals_ranks_velocity_reversal_first() {
    let r = run(100.0, 5.0, 0.01);
    // A 200 Hz burst of amplitude 0.5 within ±15 ms of each reversal
    // (inside the default ±20 ms window).
    let error: Vec<f64> =
        r.t.iter()
            .map(|&t| {
                let k = t.round();
                if (1.0..=9.0).contains(&k) && (t - k).abs() <= 0.015 {
                    0.5 * (TWO_PI * 200.0 * t).sin()
                } else {
                    0.0
                }
            })
            .collect();
    let out = validate_run(&r, &error);
    let first = &out.worst_regimes[0];
    assert_eq!(first.regime, VELOCITY_REVERSAL, "{out}");
    // Noise energy outside the windows: 0.01² · 10 000 = 1 against the
    // bursts' 9 · 31 · 0.125 ≈ 35: ≥ 0.95 is safe.
    assert!(first.energy_share > 0.95, "{out}");
    // One interval per reversal, each within ±20 ms of it (the window), its
    // centre within 3 ms (the burst is symmetric; the first/last flagged
    // sample of a 200 Hz burst sit within a quarter period = 1.25 ms of its
    // ends).
    assert_eq!(first.intervals.len(), 9, "{out}");
    for (k, iv) in first.intervals.iter().enumerate() {
        let tk = (k + 1) as f64;
        assert!(iv[0] >= tk - 0.020 && iv[1] <= tk + 0.020, "{iv:?}");
        assert!((0.5 * (iv[0] + iv[1]) - tk).abs() < 0.003, "{iv:?}");
    }
    // Nothing of it lies in pressure or drive saturation (never reached).
    for s in &out.worst_regimes {
        if s.regime == PRESSURE_NEAR_SUPPLY || s.regime == DRIVE_SATURATION {
            assert_eq!(s.time_share, 0.0);
            assert!(s.intervals.is_empty());
        }
    }
}

#[test]
fn inv_noisy_velocity_reverses_once_per_sign_change_thanks_to_hysteresis() {
    // Rate noise σ = 0.5 deg/s makes the raw sign chatter near each zero
    // crossing; with the ±2 deg/s hysteresis each of the 9 reversals is
    // counted once, so 9 windows of ±20 ms are labelled, and the
    // error injected at the reversals still ranks them first.
    let mut r = run(100.0, 5.0, 0.01);
    let mut nz = Noise::new(12);
    for v in &mut r.vel {
        *v += 0.5 * nz.gauss();
    }
    let raw_sign_changes = r
        .vel
        .windows(2)
        .filter(|w| (w[0] > 0.0) != (w[1] > 0.0))
        .count();
    // More raw sign changes than the 9 reversals (21 with this seed).
    assert!(raw_sign_changes > 9, "{raw_sign_changes}");
    let error: Vec<f64> =
        r.t.iter()
            .map(|&t| {
                let k = t.round();
                if (1.0..=9.0).contains(&k) && (t - k).abs() <= 0.01 {
                    0.5
                } else {
                    0.0
                }
            })
            .collect();
    let out = validate_run(&r, &error);
    let rev = out
        .worst_regimes
        .iter()
        .find(|s| s.regime == VELOCITY_REVERSAL)
        .unwrap();
    // Windows 1 s apart never overlap; a ±20 ms window about an
    // interpolated crossing holds 40 or 41 of the 1 ms samples: 9 · 40 to
    // 9 · 41 of 10 000 (chatter counted as reversals would add windows).
    let count = (rev.time_share * 10_000.0).round() as usize;
    assert!((360..=369).contains(&count), "{count}");
    assert_eq!(out.worst_regimes[0].regime, VELOCITY_REVERSAL, "{out}");
    // Each reversal sits at a raw zero crossing where |vel| < 2 deg/s, i.e.
    // within ±6.4 ms of the true one: the ±10 ms error lies inside its
    // ±20 ms window when the offset is < 10 ms, so all the error is inside.
    assert!(rev.energy_share > 0.95, "{out}");
    assert_eq!(rev.intervals.len(), 9);
}

/// Reversals closer than the ±20 ms window (a 25 Hz velocity reverses
/// every 20 ms) do not merge into the whole run: each side of a window
/// is at most a quarter of the gap, 5 ms, so the regime holds half the
/// time (±5 ms of 20 ms) and an error at the reversals shows; with the
/// cap at half the gap the windows tile the run and nothing can.
#[test]
fn inv_close_reversals_cover_half_their_time_not_all_of_it() {
    let fs = 1000.0;
    let n = 2000;
    let t = time_grid(n, fs);
    // Half a sample late, so that every zero crossing, and every window's
    // edge, falls midway between two samples.
    let vel: Vec<f64> = t
        .iter()
        .map(|t| 100.0 * (TWO_PI * 25.0 * (t + 0.5 / fs)).sin())
        .collect();
    let noise = Noise::new(5).vec(n, 0.01);
    // The error where |vel| < 70 % of its peak: within ±4.9 ms of a reversal.
    let p: Vec<f64> = (0..n)
        .map(|i| vel[i] - noise[i] - if vel[i].abs() < 70.0 { 0.5 } else { 0.0 })
        .collect();
    let rev = |gap_frac: f64| {
        let opts = ValidateOptions {
            reversal_window_gap_frac: gap_frac,
            ..Default::default()
        };
        let regimes = RegimeSignals {
            vel_deg_s: Some(&vel),
            ..RegimeSignals::none()
        };
        let out = validate(&input(&t, &vel, &p, &vel, regimes), &opts).unwrap();
        let r = out
            .worst_regimes
            .iter()
            .find(|s| s.regime == VELOCITY_REVERSAL)
            .unwrap()
            .clone();
        (r.time_share, r.energy_share - r.time_share)
    };
    let (time, excess) = rev(0.25);
    // 10 samples of each 20 (±5 ms about a crossing midway between two
    // samples); the first and last windows keep their whole 20 ms outer
    // side (about 30 samples more of 2000).
    assert!((time - 0.5).abs() < 0.025, "{time}");
    assert!(excess > 0.3, "the reversals' error shows: {excess}");
    let (time, excess) = rev(0.5);
    assert!(time > 0.99, "{time}");
    assert!(excess.abs() < 0.01, "{excess}");
    let bad = ValidateOptions {
        reversal_window_gap_frac: 0.6,
        ..Default::default()
    };
    let regimes = RegimeSignals {
        vel_deg_s: Some(&vel),
        ..RegimeSignals::none()
    };
    assert!(matches!(
        validate(&input(&t, &vel, &p, &vel, regimes), &bad),
        Err(AnalysisError::InvalidOption {
            name: "reversal_window_gap_frac",
            ..
        })
    ));
}

#[test]
fn val_analytic_error_while_drive_saturated_ranks_drive_saturation_first() {
    // 12 V demanded, clipped at 10 V: |drive| ≥ 9.8 V where |cos(πt)| ≥
    // 0.8167, i.e. within ±acos(0.8167)/π = ±0.196 s of t = 0, 1, …, 10 s:
    // 39.1 % of the time.
    let r = run(100.0, 12.0, 0.01);
    let error: Vec<f64> = r
        .drive
        .iter()
        .zip(&r.t)
        .map(|(d, t)| {
            if d.abs() >= 9.8 {
                0.3 * (TWO_PI * 90.0 * t).sin()
            } else {
                0.0
            }
        })
        .collect();
    let out = validate_run(&r, &error);
    let first = &out.worst_regimes[0];
    assert_eq!(first.regime, DRIVE_SATURATION, "{out}");
    assert!(first.energy_share > 0.95, "{out}");
    // 1 ms sampling: ±0.002 of the closed form.
    assert!(
        (first.time_share - 0.391).abs() < 0.002,
        "{}",
        first.time_share
    );
    // One interval per saturated stretch (t ≈ 0, 1, …, 10 s, the first and
    // last cut by the run's ends), each inside it (±0.196 s about its
    // whole second, + 1 ms sampling).
    assert_eq!(first.intervals.len(), 11, "{out}");
    for (k, iv) in first.intervals.iter().enumerate() {
        let c = k as f64;
        assert!(iv[0] >= c - 0.197 && iv[1] <= c + 0.197, "{iv:?}");
    }
}

#[test]
fn val_analytic_error_near_supply_pressure_ranks_pressure_first() {
    // |Δp| = 200 |cos(πt)| > 168 bar where |cos| > 0.84: within
    // ±acos(0.84)/π = ±0.183 s of t = 0, 1, …, 10 s, 36.5 % of the time.
    let r = run(200.0, 5.0, 0.01);
    let error: Vec<f64> =
        r.dp.iter()
            .zip(&r.t)
            .map(|(dp, t)| {
                if dp.abs() > 0.8 * 210.0 {
                    0.3 * (TWO_PI * 90.0 * t).sin()
                } else {
                    0.0
                }
            })
            .collect();
    let out = validate_run(&r, &error);
    let first = &out.worst_regimes[0];
    assert_eq!(first.regime, PRESSURE_NEAR_SUPPLY, "{out}");
    assert!(first.energy_share > 0.95, "{out}");
    assert!(
        (first.time_share - 0.365).abs() < 0.002,
        "{}",
        first.time_share
    );
    assert_eq!(first.intervals.len(), 11, "{out}");
    for (k, iv) in first.intervals.iter().enumerate() {
        let c = k as f64;
        assert!(iv[0] >= c - 0.184 && iv[1] <= c + 0.184, "{iv:?}");
    }
}

#[test]
fn val_analytic_error_in_40_60_hz_band_gives_residual_band_inside_it() {
    // Sensor noise σ = 0.2 over 0–500 Hz (variance 0.04) against the error's
    // 41 · 0.05² / 2 = 0.051: without the noise floor the band would spread
    // over the whole spectrum.
    let r = run(100.0, 5.0, 0.2);
    // 41 sines 40, 40.5, …, 60 Hz with fixed pseudo-random phases.
    let mut nz = Noise::new(4);
    let phases: Vec<f64> = (0..41).map(|_| nz.gauss()).collect();
    let error: Vec<f64> =
        r.t.iter()
            .map(|&t| {
                phases
                    .iter()
                    .enumerate()
                    .map(|(j, ph)| 0.05 * (TWO_PI * (40.0 + 0.5 * j as f64) * t + ph).sin())
                    .sum()
            })
            .collect();
    let out = validate_run(&r, &error);
    let b = out.residual_band.value().expect("band");
    // Welch resolution 2 Hz (0.5 s segments); the Hann main lobe spreads a
    // line over ±2 bins = ±4 Hz, so the band may reach 4 Hz past each edge.
    assert_eq!(b.resolution_hz, 2.0);
    assert!(b.f_lo_hz >= 36.0 && b.f_hi_hz <= 64.0, "{b:?}");
    // 80 % of a flat 40–60 Hz spectrum spans ≥ 16 Hz; minus the lobes, ≥ 12.
    assert!(b.f_hi_hz - b.f_lo_hz >= 12.0, "{b:?}");
    assert!(b.peak_hz >= 38.0 && b.peak_hz <= 62.0);
    assert!(b.energy_frac >= 0.8);
    // The floor is the noise's density 2σ²/fs = 8e-5 /Hz (one-sided), within
    // the ±15 % of a median over ≈ 125 Welch bins of 39 averaged segments.
    assert!((b.noise_floor_psd / 8e-5 - 1.0).abs() < 0.15, "{b:?}");
    // The excess is the error's share 0.051 / 0.091 = 0.56 of the residual;
    // ±0.1 for the floor's estimate and the lobes.
    assert!((b.excess_frac - 0.56).abs() < 0.1, "{b:?}");
}

#[test]
fn inv_residual_of_pure_measurement_noise_has_no_band() {
    // The model is exact; the residual is the measured signal's white noise,
    // whose spectrum is the noise floor itself: no band, with the reason.
    let r = run(100.0, 5.0, 0.2);
    let out = validate_run(&r, &vec![0.0; r.t.len()]);
    let why = out.residual_band.reason().expect("no band");
    assert!(why.contains("measurement noise"), "{why}");
    // ... while the same noise plus a 90 Hz line of an eighth of its power
    // (0.005 against 0.04) is found: the Hann window spreads the line over
    // ≈ 3 Hz (1.5 bins of 2 Hz), ≈ 1.7e-3 /Hz, 20 times the 8e-5 /Hz floor;
    // the band lies within the main lobe, ±2 bins = ±4 Hz.
    let line: Vec<f64> =
        r.t.iter()
            .map(|t| 0.1 * (TWO_PI * 90.0 * t).sin())
            .collect();
    let out = validate_run(&r, &line);
    let b = out.residual_band.value().expect("band");
    assert!(b.f_lo_hz >= 86.0 && b.f_hi_hz <= 94.0, "{b:?}");
}

#[test]
fn inv_shares_are_per_regime_fractions_of_total_energy() {
    // With an error everywhere, each regime's energy share equals the share
    // of the squared residual on its samples computed here by hand, and the
    // `other` share is that of the samples in no regime.
    let r = run(200.0, 12.0, 0.01);
    let error: Vec<f64> =
        r.t.iter()
            .map(|t| 0.2 * (TWO_PI * 33.0 * t).sin())
            .collect();
    let out = validate_run(&r, &error);
    let e: Vec<f64> = (0..r.t.len()).map(|i| r.noise[i] + error[i]).collect();
    let total: f64 = e.iter().map(|x| x * x).sum();
    let by_hand = |pick: &dyn Fn(usize) -> bool| -> f64 {
        (0..e.len())
            .filter(|&i| pick(i))
            .map(|i| e[i] * e[i])
            .sum::<f64>()
            / total
    };
    let share = |name: &str| {
        out.worst_regimes
            .iter()
            .find(|s| s.regime == name)
            .unwrap()
            .energy_share
    };
    let dp_in = |i: usize| r.dp[i].abs() > 168.0;
    let drive_in = |i: usize| r.drive[i].abs() >= 9.8;
    assert!((share(PRESSURE_NEAR_SUPPLY) - by_hand(&dp_in)).abs() < 1e-12);
    assert!((share(DRIVE_SATURATION) - by_hand(&drive_in)).abs() < 1e-12);
    // Shares overlap (drive saturation and Δp peaks coincide here), so they
    // sum to more than 1.
    let sum: f64 = out.worst_regimes.iter().map(|s| s.energy_share).sum();
    assert!(sum > 1.0);
    // Sorted, largest first.
    assert!(
        out.worst_regimes
            .windows(2)
            .all(|w| w[0].energy_share >= w[1].energy_share)
    );
    assert!(out.worst_regimes.iter().any(|s| s.regime == OTHER));
    assert!(out.unlabelled_regimes.len() == 1); // step_transient: no demand
}

#[test]
fn inv_step_transient_labels_the_half_second_after_a_demand_jump() {
    let fs = 1000.0;
    let n = 4000;
    let t = time_grid(n, fs);
    let demand: Vec<f64> = t
        .iter()
        .map(|&t| if t >= 1.0 { 10.0 } else { 0.0 })
        .collect();
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 1.0 * t).sin()).collect();
    let noise = Noise::new(8).vec(n, 0.01);
    // Error from 1.0 to 1.3 s after the jump at 1.0 s.
    let p: Vec<f64> = (0..n)
        .map(|i| {
            let err = if (1.0..1.3).contains(&t[i]) { 0.5 } else { 0.0 };
            y[i] - noise[i] - err
        })
        .collect();
    let regimes = RegimeSignals {
        demand_pos_deg: Some(&demand),
        ..RegimeSignals::none()
    };
    let out = validate(&input(&t, &y, &p, &y, regimes), &ValidateOptions::default()).unwrap();
    let first = &out.worst_regimes[0];
    assert_eq!(first.regime, "step_transient", "{out}");
    // 501 samples of 4000 in [1.0, 1.5] s.
    assert!((first.time_share - 501.0 / 4000.0).abs() < 1e-12);
    assert_eq!(first.intervals.len(), 1);
    assert!((first.intervals[0][0] - 1.0).abs() < 1e-9);
    assert!((first.intervals[0][1] - 1.299).abs() < 1e-9);
}

#[test]
fn inv_axis_at_rest_is_near_zero_velocity_everywhere_without_reversals() {
    let fs = 1000.0;
    let t = time_grid(1000, fs);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 3.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().map(|v| 0.7 * v).collect();
    let vel = vec![0.0; 1000];
    let regimes = RegimeSignals {
        vel_deg_s: Some(&vel),
        ..RegimeSignals::none()
    };
    let out = validate(&input(&t, &y, &p, &y, regimes), &ValidateOptions::default()).unwrap();
    let share = |name: &str| {
        out.worst_regimes
            .iter()
            .find(|s| s.regime == name)
            .unwrap()
            .clone()
    };
    assert_eq!(share("near_zero_velocity").time_share, 1.0);
    assert_eq!(share("near_zero_velocity").energy_share, 1.0);
    assert_eq!(share(VELOCITY_REVERSAL).time_share, 0.0);
    assert_eq!(share(OTHER).energy_share, 0.0);
}

/// The load's speeds are the axis's: with a velocity limit given, a slow
/// sine (peak 10 deg/s on an axis of 500 deg/s) is low speed throughout
/// (below 5 % = 25 deg/s), never high speed; without one, its own peak is
/// the reference and the same run is high speed above 5 deg/s.
#[test]
fn inv_load_speeds_are_fractions_of_the_axis_velocity_limit() {
    use fmscope_analysis::checking::validate::{HIGH_SPEED, LOW_SPEED, RegimeSet};
    let fs = 1000.0;
    let n = 4000;
    let t = time_grid(n, fs);
    let vel: Vec<f64> = t.iter().map(|t| 10.0 * (TWO_PI * 1.0 * t).sin()).collect();
    let noise = Noise::new(11).vec(n, 0.01);
    // The error sits at the sine's peaks (|vel| > 9 deg/s).
    let p: Vec<f64> = (0..n)
        .map(|i| vel[i] - noise[i] - if vel[i].abs() > 9.0 { 0.5 } else { 0.0 })
        .collect();
    let share = |limit: f64| {
        let regimes = RegimeSignals {
            vel_deg_s: Some(&vel),
            set: RegimeSet::Load,
            vel_limit_deg_s: limit,
            ..RegimeSignals::none()
        };
        let out = validate(
            &input(&t, &vel, &p, &vel, regimes),
            &ValidateOptions::default(),
        )
        .unwrap();
        let get = |name: &str| {
            let r = out.worst_regimes.iter().find(|s| s.regime == name).unwrap();
            (r.time_share, r.energy_share)
        };
        (get(LOW_SPEED), get(HIGH_SPEED), out.worst_regimes[0].regime)
    };
    let (low, high, _) = share(500.0);
    assert_eq!(low, (1.0, 1.0), "every sample below 25 deg/s");
    assert_eq!(high.0, 0.0);
    let (low, high, top) = share(0.0);
    // |sin| > 1/2 for two thirds of the period; |sin| < 0.05 for 3.2 %.
    assert!((high.0 - 2.0 / 3.0).abs() < 0.01, "{high:?}");
    assert!(high.1 > 0.99, "the peaks' error is high speed: {high:?}");
    assert!((low.0 - 0.032).abs() < 0.005, "{low:?}");
    assert_eq!(top, HIGH_SPEED);
}

#[test]
fn inv_report_json_names_regimes_and_orders_them_by_share() {
    // The serialised report keeps the struct's names, the exact regime
    // strings, and the sorted order (no map order reaches the output).
    let r = run(100.0, 5.0, 0.01);
    let error: Vec<f64> = r
        .vel
        .iter()
        .map(|v| if v.abs() < 2.0 { 2.0 } else { 0.0 })
        .collect();
    let out = validate_run(&r, &error);
    let j: serde_json::Value = serde_json::from_str(&assert_clean_json(&out)).unwrap();
    let names: Vec<&str> = j["worst_regimes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["regime"].as_str().unwrap())
        .collect();
    // The error sits where |vel| < 2 deg/s = 2 % of 100: near-zero velocity
    // holds all of it; the reversal windows (±20 ms ⊃ ±6.4 ms) hold the 9 at
    // t = 1..9 s but not those at the run's ends (t = 0 and 10 s, no sign
    // change), so they rank second.
    assert_eq!(&names[..2], &["near_zero_velocity", "velocity_reversal"]);
    // Error energy 2² · 128 samples = 512 against the noise's 0.01² · 10⁴ = 1.
    assert!(j["worst_regimes"][0]["energy_share"].as_f64().unwrap() > 0.99);
    assert_eq!(j["name"], "valve");
    assert!(j["whiteness"]["band_99"].is_f64());
    assert!(j["residual_band"]["f_lo_hz"].is_f64());
    // Intervals: near-zero velocity holds every sample of each, reversal at
    // most as many; ties go to the fixed order: all 11 are labelled
    // near_zero_velocity.
    let intervals = |k: usize| j["worst_regimes"][k]["intervals"].as_array().unwrap().len();
    assert_eq!(intervals(0), 11);
    assert_eq!(intervals(1), 0);
}

#[test]
fn inv_non_uniform_sampling_is_an_error() {
    let mut t = time_grid(500, 1000.0);
    for (i, v) in t.iter_mut().enumerate().skip(250) {
        *v += 0.0005 * (i - 249) as f64;
    }
    let y: Vec<f64> = (0..500).map(|i| (i as f64 * 0.05).sin()).collect();
    assert!(matches!(
        validate(
            &input(&t, &y, &y, &y, RegimeSignals::none()),
            &ValidateOptions::default()
        ),
        Err(AnalysisError::NonUniformSampling { .. })
    ));
}

#[test]
fn inv_no_regime_signal_counts_everything_as_other_and_says_why() {
    let fs = 1000.0;
    let t = time_grid(2000, fs);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 2.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().map(|v| 0.8 * v).collect();
    let out = validate(
        &input(&t, &y, &p, &y, RegimeSignals::none()),
        &ValidateOptions::default(),
    )
    .unwrap();
    assert_eq!(out.worst_regimes.len(), 1);
    assert_eq!(out.worst_regimes[0].regime, OTHER);
    assert_eq!(out.worst_regimes[0].energy_share, 1.0);
    let missing: Vec<&str> = out.unlabelled_regimes.iter().map(|u| u.regime).collect();
    assert_eq!(missing, REGIMES.to_vec());
    assert!(out.unlabelled_regimes[0].reason.contains("vel_deg_s"));
    let text = out.to_string();
    assert!(text.contains("not labelled: regime signal `drive_v` not given"));
    assert_clean_json(&out);
}

#[test]
fn inv_constant_measurement_gives_fit_reason_not_nan() {
    let fs = 1000.0;
    let t = time_grid(2000, fs);
    let y = vec![3.0; 2000];
    let mut nz = Noise::new(1);
    let p: Vec<f64> = y.iter().map(|v| v + 0.1 * nz.gauss()).collect();
    let u = nz.vec(2000, 1.0);
    let out = validate(
        &input(&t, &y, &p, &u, RegimeSignals::none()),
        &ValidateOptions::default(),
    )
    .unwrap();
    assert!(out.fit_pct.reason().unwrap().contains("constant"));
    // The rest of the report still stands.
    assert!(out.rms > 0.09 && out.rms < 0.11);
    let s = assert_clean_json(&out);
    assert!(s.contains("\"fit_pct\":{\"status\":\"unavailable\""));
    assert!(out.to_string().contains("fit              unavailable"));
}

#[test]
fn inv_bad_input_is_an_error_never_a_panic() {
    let fs = 1000.0;
    let t = time_grid(200, fs);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 5.0 * t).sin()).collect();
    let short = &y[..150];
    let opts = ValidateOptions::default();
    let none = RegimeSignals::none();
    // Length mismatch: predicted, input, a regime signal.
    assert!(matches!(
        validate(&input(&t, &y, short, &y, none), &opts),
        Err(AnalysisError::LengthMismatch { b: "predicted", .. })
    ));
    assert!(matches!(
        validate(&input(&t, &y, &y, short, none), &opts),
        Err(AnalysisError::LengthMismatch { b: "input", .. })
    ));
    let bad_vel = RegimeSignals {
        vel_deg_s: Some(short),
        ..none
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, bad_vel), &opts),
        Err(AnalysisError::LengthMismatch { b: "vel_deg_s", .. })
    ));
    // Non-finite samples.
    let mut nan = y.clone();
    nan[17] = f64::NAN;
    assert!(matches!(
        validate(&input(&t, &y, &nan, &y, none), &opts),
        Err(AnalysisError::NonFinite {
            signal: "predicted",
            index: 17
        })
    ));
    let mut inf = y.clone();
    inf[3] = f64::INFINITY;
    let bad_dp = RegimeSignals {
        dp_bar: Some(&inf),
        ..none
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, bad_dp), &opts),
        Err(AnalysisError::NonFinite {
            signal: "dp_bar",
            index: 3
        })
    ));
    // Too few samples for the lags: 200 samples, max_lag 100 needs > 200.
    let many_lags = ValidateOptions {
        max_lag: 100,
        ..Default::default()
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, none), &many_lags),
        Err(AnalysisError::TooShort { .. })
    ));
    // Empty signals.
    assert!(matches!(
        validate(&input(&[], &[], &[], &[], none), &opts),
        Err(AnalysisError::Empty { .. })
    ));
    // Invalid options and regime constants.
    let zero_k = ValidateOptions {
        band_k: 0.0,
        ..Default::default()
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, none), &zero_k),
        Err(AnalysisError::InvalidOption { name: "band_k", .. })
    ));
    let no_lag = ValidateOptions {
        max_lag: 0,
        ..Default::default()
    };
    assert!(validate(&input(&t, &y, &y, &y, none), &no_lag).is_err());
    let bad_ps = RegimeSignals {
        dp_bar: Some(&y),
        supply_pressure_bar: f64::NAN,
        ..none
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, bad_ps), &opts),
        Err(AnalysisError::InvalidOption {
            name: "supply_pressure_bar",
            ..
        })
    ));
    let bad_vel_limit = RegimeSignals {
        vel_deg_s: Some(&y),
        vel_limit_deg_s: -1.0,
        ..none
    };
    assert!(matches!(
        validate(&input(&t, &y, &y, &y, bad_vel_limit), &opts),
        Err(AnalysisError::InvalidOption {
            name: "vel_limit_deg_s",
            ..
        })
    ));
    // Time not increasing.
    let mut tb = t.clone();
    tb[50] = tb[49];
    assert!(matches!(
        validate(&input(&tb, &y, &y, &y, none), &opts),
        Err(AnalysisError::TimeNotIncreasing { index: 50 })
    ));
}

#[test]
fn inv_short_run_leaves_band_unavailable_with_reason() {
    // 60 samples pass the lag check of max_lag 20 (> 40), but the Welch
    // segment is capped at a quarter of the run, 15 samples < 16.
    let fs = 1000.0;
    let t = time_grid(60, fs);
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 20.0 * t).sin()).collect();
    let p: Vec<f64> = y.iter().map(|v| 0.5 * v).collect();
    let opts = ValidateOptions {
        max_lag: 20,
        ..Default::default()
    };
    let out = validate(&input(&t, &y, &p, &y, RegimeSignals::none()), &opts).unwrap();
    assert!(out.residual_band.reason().unwrap().contains("needs 16"));
    assert_clean_json(&out);
}

/// The valve's regimes on its spool command: a 1 Hz command under a 350 Hz
/// dither reverses 700 times a second, but its command (the drive averaged
/// over one dither period) only twice; an error injected within 20 ms of
/// those two reversals ranks `command_reversal` first, and the dither's
/// own reversals are not counted (the regime covers 2 × 40 ms per second,
/// 8 % of the time, not all of it).
#[test]
fn val_analytic_error_at_spool_command_reversals_ranks_command_reversal_first() {
    use fmscope_analysis::checking::validate::{
        COMMAND_REVERSAL, RegimeSet, VALVE_REGIMES, spool_command,
    };
    let fs = 4000.0;
    let t = time_grid(8000, fs);
    let drive: Vec<f64> = t
        .iter()
        .map(|t| 2.0 * (TWO_PI * 1.0 * t).sin() + 0.2 * (TWO_PI * 350.0 * t).sin())
        .collect();
    let cmd = spool_command(&drive, 10.0, fs, 350.0);
    // The dither is gone from the command: within 2e-3 of 0.2·sin(2πt)
    // (what is left of the 0.02 dither after two exact one-period averages
    // is the sampling's; the 1 Hz command itself loses 1e-4 of its size).
    for (c, t) in cmd.iter().zip(&t).skip(20).take(7960) {
        assert!((c - 0.2 * (TWO_PI * t).sin()).abs() < 2e-3, "{c} at {t}");
    }
    let y: Vec<f64> = t.iter().map(|t| (TWO_PI * 3.0 * t).sin()).collect();
    // Error within 20 ms of the command's reversals (t = 0.25, 0.75, ... s).
    let p: Vec<f64> = y
        .iter()
        .zip(&t)
        .map(|(v, t)| {
            let phase = (t - 0.25).rem_euclid(0.5);
            if !(0.02..=0.48).contains(&phase) {
                v + 0.3
            } else {
                *v
            }
        })
        .collect();
    let regimes = RegimeSignals {
        drive_v: Some(&drive),
        spool_command: Some(&cmd),
        set: RegimeSet::Valve,
        ..RegimeSignals::none()
    };
    let out = validate(
        &input(&t, &y, &p, &drive, regimes),
        &ValidateOptions::default(),
    )
    .unwrap();
    let names: Vec<&str> = out.worst_regimes.iter().map(|r| r.regime).collect();
    for r in VALVE_REGIMES
        .iter()
        .filter(|r| **r != "pressure_near_supply")
    {
        assert!(names.contains(r), "{r} labelled: {names:?}");
    }
    let first = &out.worst_regimes[0];
    assert_eq!(first.regime, COMMAND_REVERSAL, "{out}");
    assert!(
        first.time_share < 0.12,
        "dither reversals counted: {first:?}"
    );
}
