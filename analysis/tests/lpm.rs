//! The local (rational / polynomial) frequency response of chirps against
//! closed forms, the sweep band, and bad input.

use fmscope_analysis::measures::band::{period_samples, sweep_band_hz};
use fmscope_analysis::measures::frf::{Estimator, FrequencyResponse};
use fmscope_analysis::measures::lpm::{LocalOptions, local_frf};
use fmscope_analysis::measures::report::{ReportOptions, RunSignals, analyse_run};
use fmscope_analysis::{AnalysisError, Metric};
use fmscope_plant::{Model, Procedure, RunOptions, Simulation};

use crate::support::{
    Noise, TWO_PI, log_chirp, second_order_frf, second_order_peak, simulate_second_order, time_grid,
};

/// fmscope's default logging rate \[Hz\].
const FS: f64 = 4000.0;
/// The acceptance chirp: logarithmic, 0.5 → 40 Hz in 30 s, 1°.
const F0: f64 = 0.5;
const F1: f64 = 40.0;
const DUR: f64 = 30.0;
/// Sensor noise on the response \[deg\] (the acceptance 1e-4°).
const NOISE_DEG: f64 = 1e-4;
/// The acceptance bounds between 1 and 30 Hz.
const GAIN_TOL: f64 = 5e-3;
const PHASE_TOL_DEG: f64 = 0.5;

/// RK4 substeps per 4 kHz sample for the "exact" response: 8 (h = 31 µs).
/// At the chirp's top, |ω h| = 2π 40 / 32 000 = 7.9e-3, and the local
/// error of RK4 is ~ (ωh)⁵/120 per step, so the response is exact to far
/// below 1e-8 of its amplitude; `inv_the_reference_response_has_converged`
/// checks it against 16 substeps.
const SUBSTEPS: usize = 8;

fn chirp_t_u() -> (Vec<f64>, Vec<f64>) {
    let t = time_grid((DUR * FS) as usize, FS);
    let c = log_chirp(F0, F1, DUR, 1.0);
    let u = t.iter().map(|&tt| c(tt)).collect();
    (t, u)
}

fn with_noise(y: Vec<f64>, seed: u64) -> Vec<f64> {
    let mut nz = Noise::new(seed);
    y.into_iter().map(|v| v + NOISE_DEG * nz.gauss()).collect()
}

/// The report's response of `(t, u, y)` with the default options.
fn report_response(t: &[f64], u: &[f64], y: &[f64], opts: &ReportOptions) -> FrequencyResponse {
    let rep = analyse_run(
        &RunSignals {
            t: Some(t),
            demand_pos: Some(u),
            pos: Some(y),
            ..Default::default()
        },
        opts,
    );
    rep.frequency_response
        .value()
        .unwrap_or_else(|| panic!("no frequency response: {:?}", rep.frequency_response))
        .clone()
}

/// Largest gain error (relative) and phase error \[deg\] over 1–30 Hz of
/// `fr` against `truth(f) = (gain, phase_deg)`; also checks that every point
/// there is trusted, that 1–30 Hz is covered, and that no point lies outside
/// the chirp's band.
fn errors_1_to_30(fr: &FrequencyResponse, truth: impl Fn(f64) -> (f64, f64)) -> (f64, f64) {
    errors_in(fr, truth, 30.0)
}

/// [`errors_1_to_30`] over 1 Hz to `f_top` Hz.
fn errors_in(fr: &FrequencyResponse, truth: impl Fn(f64) -> (f64, f64), f_top: f64) -> (f64, f64) {
    let (mut eg, mut ep, mut n) = (0.0f64, 0.0f64, 0);
    for p in &fr.points {
        assert!(
            p.freq_hz >= F0 && p.freq_hz <= F1,
            "a point at {} Hz, outside the chirp's {F0}–{F1} Hz",
            p.freq_hz
        );
        if !(1.0..=f_top).contains(&p.freq_hz) {
            continue;
        }
        let (Some(g), Some(ph)) = (p.gain.get(), p.phase_deg.get()) else {
            panic!("{} Hz not trusted: {:?}", p.freq_hz, p.gain);
        };
        let (g0, ph0) = truth(p.freq_hz);
        eg = eg.max((g / g0 - 1.0).abs());
        ep = ep.max((ph - ph0).abs());
        n += 1;
    }
    // 1 Hz to f_top holds (f_top − 1) × 30 + 1 bins of a 30 s record.
    let bins = ((f_top - 1.0) * DUR).round() as usize + 1;
    assert!(n >= bins - 1, "only {n} of {bins} points in 1–{f_top} Hz");
    (eg, ep)
}

fn check_second_order(fn_hz: f64, zeta: f64, seed: u64) -> (f64, f64) {
    let wn = TWO_PI * fn_hz;
    let (t, u) = chirp_t_u();
    let y = with_noise(
        simulate_second_order(wn, zeta, log_chirp(F0, F1, DUR, 1.0), &t, SUBSTEPS),
        seed,
    );
    let fr = report_response(&t, &u, &y, &ReportOptions::default());
    assert_eq!(fr.estimator, "local_rational");
    let (eg, ep) = errors_1_to_30(&fr, |f| second_order_frf(wn, zeta, f));
    let (f_r, m_r) = second_order_peak(wn, zeta);
    let got_f = fr.resonance_freq_hz.get().unwrap();
    let got_m = fr.resonance_peak.get().unwrap();
    eprintln!(
        "local FRF, {fn_hz} Hz ζ {zeta}: max gain error {:.4} %, max phase error {:.4}°; resonance {got_m:.4} at {got_f:.3} Hz (exact {m_r:.4} at {f_r:.3} Hz)",
        100.0 * eg,
        ep
    );
    assert!(eg < GAIN_TOL && ep < PHASE_TOL_DEG, "{eg} {ep}");
    // The acceptance bound on the resonance frequency: 2 %. Its height is a
    // gain, within the gain bound.
    assert!(
        (got_f / f_r - 1.0).abs() < 0.02,
        "resonance at {got_f} vs {f_r}"
    );
    assert!(
        (got_m / m_r - 1.0).abs() < GAIN_TOL,
        "peak {got_m} vs {m_r}"
    );
    // Bandwidth: the gain falls through 0.707 at |dg/df| ≥ 0.05 /Hz for both
    // systems, so the gain bound moves it by < 0.0035/0.05 = 0.07 Hz.
    let fb = {
        let (mut lo, mut hi) = (f_r, 5.0 * fn_hz);
        for _ in 0..100 {
            let m = 0.5 * (lo + hi);
            if second_order_frf(wn, zeta, m).0 > 0.707 {
                lo = m
            } else {
                hi = m
            }
        }
        lo
    };
    let got_fb = fr.bandwidth_hz.get().unwrap();
    assert!((got_fb - fb).abs() < 0.07, "bandwidth {got_fb} vs {fb}");
    (eg, ep)
}

#[test]
fn val_analytic_log_chirp_through_a_second_order_axis() {
    // The acceptance case: ζ 0.5 at 8 Hz (resonance 1.1547 at 5.657 Hz).
    check_second_order(8.0, 0.5, 1);
}

#[test]
fn val_analytic_log_chirp_through_a_lightly_damped_resonance() {
    // ζ 0.05 at 8 Hz: a peak of 10.01 at 7.980 Hz, 0.8 Hz wide at −3 dB
    // (24 bins of the 30 s record), swept through in 0.7 s.
    check_second_order(8.0, 0.05, 2);
}

#[test]
fn val_analytic_log_chirp_through_a_pure_delay() {
    // y(t) = u(t − Td), Td = 5.3 ms (21.2 samples, not a whole number), in
    // closed form: G = exp(−j 2π f Td), phase −360 f Td (−57° at 30 Hz).
    let td = 5.3e-3;
    let (t, u) = chirp_t_u();
    let c = log_chirp(F0, F1, DUR, 1.0);
    let y = with_noise(t.iter().map(|&tt| c(tt - td)).collect(), 3);
    let fr = report_response(&t, &u, &y, &ReportOptions::default());
    let (eg, ep) = errors_1_to_30(&fr, |f| (1.0, -360.0 * f * td));
    eprintln!(
        "local FRF, delay {td} s: max gain error {:.4} %, max phase error {:.4}°",
        100.0 * eg,
        ep
    );
    assert!(eg < GAIN_TOL && ep < PHASE_TOL_DEG, "{eg} {ep}");
    // Eq. 1 on every trusted point: Td = −phase/(360 f), to the phase bound
    // over 360 f (1.4e-4 s at 1 Hz).
    for p in fr
        .points
        .iter()
        .filter(|p| (1.0..=30.0).contains(&p.freq_hz))
    {
        let d = p.delay_s.get().unwrap();
        assert!(
            (d - td).abs() < PHASE_TOL_DEG / (360.0 * p.freq_hz),
            "{} Hz: {d}",
            p.freq_hz
        );
    }
    // Unit gain everywhere: no bandwidth inside the band, with the reason.
    assert!(
        fr.bandwidth_hz
            .reason()
            .unwrap()
            .contains("stays at or above 0.707")
    );
}

#[test]
fn inv_the_reference_response_has_converged() {
    // The "exact" response of the lightly damped case (the stiffest): 8 and
    // 16 RK4 substeps per sample agree to 1e-9°, 1e-8 of the 0.1° response
    // at 30 Hz, far below the 0.5 % being tested.
    let wn = TWO_PI * 8.0;
    let t = time_grid((DUR * FS) as usize, FS);
    let a = simulate_second_order(wn, 0.05, log_chirp(F0, F1, DUR, 1.0), &t, SUBSTEPS);
    let b = simulate_second_order(wn, 0.05, log_chirp(F0, F1, DUR, 1.0), &t, 2 * SUBSTEPS);
    let d = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-9, "8 vs 16 substeps differ by {d}");
}

#[test]
fn val_analytic_local_polynomial_option_on_the_second_order_axis() {
    // The LPM (no denominator, `LocalOptions::polynomial`) on the issue's
    // case, within the same bounds. Its 9-bin window tells the chirp from
    // the transient over a shorter stretch of the record than the LRM's 25
    // bins (2π·2 s/30 s = 0.42 rad of rotation per bin 2 s before the end
    // is 3.8 rad over 9 bins: 75 % of the demand's energy there is
    // transient-free, below the 80 % asked), so it reports up to 27 Hz.
    let wn = TWO_PI * 8.0;
    let (t, u) = chirp_t_u();
    let y = with_noise(
        simulate_second_order(wn, 0.5, log_chirp(F0, F1, DUR, 1.0), &t, SUBSTEPS),
        4,
    );
    let opts = ReportOptions {
        estimator: Estimator::Local(LocalOptions::polynomial()),
        ..ReportOptions::default()
    };
    let fr = report_response(&t, &u, &y, &opts);
    assert_eq!(fr.estimator, "local_polynomial");
    let (eg, ep) = errors_in(&fr, |f| second_order_frf(wn, 0.5, f), 27.0);
    eprintln!(
        "local polynomial FRF, 8 Hz ζ 0.5: max gain error {:.4} %, max phase error {:.4}°",
        100.0 * eg,
        ep
    );
    assert!(eg < GAIN_TOL && ep < PHASE_TOL_DEG, "{eg} {ep}");
}

#[test]
fn inv_no_response_outside_the_chirp_on_the_default_axis() {
    // The demo's sweep: `chirp 0.5 60 1 15` on the default simulated axis.
    // The leakage of the chirp's abrupt start puts demand power below
    // 0.5 Hz, and the report used to find a resonance peak there, below
    // the chirp. No point (and so no resonance, bandwidth or spec check)
    // may lie outside the chirp's 0.5–60 Hz.
    let p = Procedure::parse("chirp 0.5 60 1 15").unwrap();
    let opts = RunOptions {
        duration_s: Some(15.0),
        ..Default::default()
    };
    let trace = Simulation::new(&Model::default_axis(), &p, opts)
        .unwrap()
        .run()
        .unwrap();
    let col = |n: &str| trace.column(n).unwrap();
    let signals = RunSignals {
        t: Some(col("t")),
        demand_pos: Some(col("demand_pos")),
        pos: Some(col("pos")),
        vel: Some(col("vel")),
        dp: Some(col("dp")),
        dp_demand: Some(col("dp_demand")),
        drive: Some(col("drive")),
    };
    // The Welch option reads the same band (its 0.25 Hz bins from 0.5 Hz).
    let welch = analyse_run(
        &signals,
        &ReportOptions {
            estimator: Estimator::H1,
            ..ReportOptions::default()
        },
    );
    let w = welch.frequency_response.value().expect("a sweep response");
    assert_eq!(w.estimator, "welch_h1");
    assert!(w.points.iter().all(|p| (0.5..=60.0).contains(&p.freq_hz)));
    assert!(w.resonance_freq_hz.get().unwrap() >= 0.5);
    let rep = analyse_run(&signals, &ReportOptions::default());
    let fr = rep.frequency_response.value().expect("a sweep response");
    let f_lo = fr.points.first().unwrap().freq_hz;
    let f_hi = fr.points.last().unwrap().freq_hz;
    eprintln!(
        "default axis, chirp 0.5–60 Hz: points {f_lo:.3}–{f_hi:.3} Hz ({}), resonance {:?} at {:?} Hz, bandwidth {:?} Hz",
        fr.points.len(),
        fr.resonance_peak,
        fr.resonance_freq_hz,
        fr.bandwidth_hz
    );
    assert!(f_lo >= 0.5 && f_hi <= 60.0, "{f_lo}–{f_hi} Hz");
    // The chirp's top passes in the record's last 0.7 s, where the demand
    // looks like the transient: left out, and the user is told.
    let said = rep
        .warnings
        .iter()
        .find(|w| w.contains("no response reported from"))
        .expect("a warning for the left-out top of the sweep");
    eprintln!("{said}");
    assert!(said.contains("let the record run on past the end of the sweep"));
    assert!(fr.resonance_freq_hz.get().unwrap() >= 0.5);
    // The low-frequency gain is read at the chirp's start, on a stiff axis:
    // unity within the default axis' low-frequency error (< 1 %).
    assert!((fr.low_frequency_gain.get().unwrap() - 1.0).abs() < 0.01);
}

#[test]
fn val_analytic_sweep_band_of_chirps_and_period_of_a_multisine() {
    let fs = 4000.0;
    // Log chirp up: the band is its own 0.5–40 Hz, read from the
    // half-periods; the edges are extrapolated to the first and last sample
    // (the first half-period alone averages 0.536 Hz), exactly for a log
    // chirp up to the half-periods' mean-versus-midpoint frequency (< 2 %).
    let (t, u_log) = chirp_t_u();
    let b = sweep_band_hz(&t, &u_log).unwrap();
    eprintln!("log chirp 0.5-40 Hz: {b:?}");
    assert!((b.f_lo_hz / 0.5 - 1.0).abs() < 0.02, "{b:?}");
    assert!((b.f_hi_hz / 40.0 - 1.0).abs() < 0.02, "{b:?}");
    // Linear chirp down 50 → 2 Hz over 10 s.
    let t = time_grid((10.0 * fs) as usize, fs);
    let d: Vec<f64> = t
        .iter()
        .map(|&tt| (TWO_PI * (50.0 * tt - 0.5 * 4.8 * tt * tt)).sin())
        .collect();
    let b = sweep_band_hz(&t, &d).unwrap();
    eprintln!("linear chirp 50-2 Hz: {b:?}");
    // Its last whole half-period ends 0.2 s before the record, at 3 Hz, and
    // a linear sweep is concave in log frequency: the log-linear
    // extrapolation to the last sample stops short of 2 Hz (2.38), on the
    // side of reporting too little, never too much.
    assert!(b.f_lo_hz >= 2.0 && b.f_lo_hz < 2.5, "{b:?}");
    assert!((b.f_hi_hz / 50.0 - 1.0).abs() < 0.02, "{b:?}");
    // A Schroeder multisine (1–20 Hz harmonics, 4 periods) is no sweep.
    let t = time_grid((4.0 * fs) as usize, fs);
    let n = 20;
    let d: Vec<f64> = t
        .iter()
        .map(|&tt| {
            (1..=n)
                .map(|k| {
                    let ph = -std::f64::consts::PI * (k * (k - 1)) as f64 / n as f64;
                    (TWO_PI * k as f64 * tt + ph).sin()
                })
                .sum()
        })
        .collect();
    assert!(sweep_band_hz(&t, &d).is_none());
    // ... but periodic: 4000 samples (1 s), also with a part period after
    // the whole ones; a chirp is not.
    assert_eq!(period_samples(&d), Some(4000));
    assert_eq!(period_samples(&d[..10_001]), Some(4000));
    assert_eq!(period_samples(&d[..7_999]), None, "fewer than 2 periods");
    assert_eq!(period_samples(&u_log), None);
    // Too few half-periods, constant, mismatched lengths: none.
    assert!(sweep_band_hz(&t[..100], &d[..100]).is_none());
    assert!(sweep_band_hz(&t, &vec![1.0; t.len()]).is_none());
    assert!(sweep_band_hz(&t[..10], &d[..9]).is_none());
}

#[test]
fn val_analytic_multisine_lines_only() {
    // A periodic multisine (harmonics of 1 Hz up to 30 Hz, 8 whole periods
    // analysed, 0.125 Hz bins) through the 8 Hz, ζ 0.5 axis: only the excited lines
    // are reported (7 of every 8 bins carry no demand), each within the
    // same bounds as a chirp once the start-up transient, estimated from the
    // empty bins around each line, is removed.
    let wn = TWO_PI * 8.0;
    // 8 whole periods and 0.3 s more (the segment seldom ends on a period):
    // the report finds the 1 s period and drops the part period.
    let t = time_grid((8.3 * FS) as usize, FS);
    let n = 30;
    let ms = |tt: f64| -> f64 {
        if tt < 0.0 {
            return 0.0;
        }
        (1..=n)
            .map(|k| {
                let ph = -std::f64::consts::PI * (k * (k - 1)) as f64 / n as f64;
                0.1 * (TWO_PI * k as f64 * tt + ph).sin()
            })
            .sum()
    };
    let u: Vec<f64> = t.iter().map(|&tt| ms(tt)).collect();
    let y = with_noise(simulate_second_order(wn, 0.5, ms, &t, SUBSTEPS), 5);
    let fr = report_response(&t, &u, &y, &ReportOptions::default());
    assert_eq!(fr.estimator, "local_periodic");
    assert_eq!(fr.points.len(), n, "one point per line");
    for (i, p) in fr.points.iter().enumerate() {
        assert!((p.freq_hz - (i + 1) as f64).abs() < 1e-9, "{}", p.freq_hz);
        let (g0, ph0) = second_order_frf(wn, 0.5, p.freq_hz);
        let (g, ph) = (p.gain.get().unwrap(), p.phase_deg.get().unwrap());
        assert!(
            (g / g0 - 1.0).abs() < GAIN_TOL,
            "{} Hz: {g} vs {g0}",
            p.freq_hz
        );
        assert!(
            (ph - ph0).abs() < PHASE_TOL_DEG,
            "{} Hz: {ph} vs {ph0}",
            p.freq_hz
        );
    }
}

#[test]
fn inv_local_frf_rejects_bad_input_with_the_reason() {
    let u = vec![0.0; 100];
    let mut y = vec![0.0; 100];
    let o = LocalOptions::default();
    y[7] = f64::NAN;
    assert!(matches!(
        local_frf(&u, &y, 1000.0, 1.0, 100.0, &o),
        Err(AnalysisError::NonFinite {
            signal: "response",
            index: 7
        })
    ));
    assert!(matches!(
        local_frf(&u, &u[..99], 1000.0, 1.0, 100.0, &o),
        Err(AnalysisError::LengthMismatch { .. })
    ));
    // 25-bin windows need 52 samples.
    let e = local_frf(&u[..40], &u[..40], 1000.0, 1.0, 100.0, &o).unwrap_err();
    assert!(e.to_string().contains("needs at least 52 samples"), "{e}");
    let bad = LocalOptions { half_width: 1, ..o };
    assert!(matches!(
        local_frf(&u, &u, 1000.0, 1.0, 100.0, &bad),
        Err(AnalysisError::InvalidOption {
            name: "local.half_width",
            ..
        })
    ));
    // A demand of zeros determines nothing: no estimate, no NaN.
    assert!(
        local_frf(&u, &u, 1000.0, 1.0, 100.0, &o)
            .unwrap()
            .estimates
            .is_empty()
    );
}

#[test]
fn inv_coherence_of_local_estimates_follows_the_noise() {
    // The 8 Hz, ζ 0.5 axis with 1e-4° noise: every 1–30 Hz point has a
    // coherence above 0.999 (a relative std below 3 %; the errors there are
    // far smaller); with 0.3° noise the top of the band (gain 0.07 at
    // 30 Hz, |U|² 18 dB below the start) falls under 0.9 and is withheld
    // with the reason.
    let wn = TWO_PI * 8.0;
    let (t, u) = chirp_t_u();
    let clean = simulate_second_order(wn, 0.5, log_chirp(F0, F1, DUR, 1.0), &t, SUBSTEPS);
    let fr = report_response(
        &t,
        &u,
        &with_noise(clean.clone(), 6),
        &ReportOptions::default(),
    );
    for p in fr
        .points
        .iter()
        .filter(|p| (1.0..=30.0).contains(&p.freq_hz))
    {
        assert!(
            p.coherence.get().unwrap() > 0.999,
            "{} Hz {:?}",
            p.freq_hz,
            p.coherence
        );
    }
    let mut nz = Noise::new(7);
    let noisy: Vec<f64> = clean.iter().map(|v| v + 0.3 * nz.gauss()).collect();
    let fr = report_response(&t, &u, &noisy, &ReportOptions::default());
    let withheld: Vec<&_> = fr
        .points
        .iter()
        .filter(|p| p.gain.get().is_none())
        .collect();
    assert!(!withheld.is_empty());
    assert!(
        withheld
            .iter()
            .all(|p| matches!(p.coherence, Metric::Value(c) if c < 0.9))
    );
    assert!(
        withheld[0]
            .gain
            .reason()
            .unwrap()
            .contains("below 0.90: point not trusted")
    );
}

#[test]
fn val_periodic_lines_match_the_steady_state_etfe_of_a_nonlinear_axis() {
    // A Wiener axis, the 8 Hz ζ 0.5 system followed by a cubic
    // y + 0.5 y³, driven by the 1–30 Hz multisine: its distortion falls on
    // the 1 Hz grid, also on the empty bins above 30 Hz, which must not be
    // taken for the transient. Truth: the steady-state ETFE Y(k)/U(k) over
    // periods 3–8 (the transient, exp(−ζ wn t), is down to 1e-21 after 2 s),
    // the same linear approximation the lines measure. Bound: 1e-3 relative
    // (the 1e-4° noise is at most 1.6e-4 of a line's response, at 30 Hz:
    // σ√N = 0.018 against |G U| = 0.07 · 1600).
    use rustfft::{FftPlanner, num_complex::Complex64};
    let wn = TWO_PI * 8.0;
    let t = time_grid((8.3 * FS) as usize, FS);
    let n = 30;
    let ms = |tt: f64| -> f64 {
        if tt < 0.0 {
            return 0.0;
        }
        (1..=n)
            .map(|k| {
                let ph = -std::f64::consts::PI * (k * (k - 1)) as f64 / n as f64;
                0.1 * (TWO_PI * k as f64 * tt + ph).sin()
            })
            .sum()
    };
    let u: Vec<f64> = t.iter().map(|&tt| ms(tt)).collect();
    let lin = simulate_second_order(wn, 0.5, ms, &t, SUBSTEPS);
    let y = with_noise(lin.iter().map(|v| v + 0.5 * v * v * v).collect(), 8);
    let fr = report_response(&t, &u, &y, &ReportOptions::default());
    assert_eq!(fr.estimator, "local_periodic");
    let p = FS as usize;
    let dft = |x: &[f64]| {
        let mut z: Vec<Complex64> = x.iter().map(|&v| Complex64::new(v, 0.0)).collect();
        FftPlanner::<f64>::new()
            .plan_fft_forward(z.len())
            .process(&mut z);
        z
    };
    let (us, ys) = (dft(&u[2 * p..8 * p]), dft(&y[2 * p..8 * p]));
    let mut worst = 0.0f64;
    for pt in &fr.points {
        let k = (pt.freq_hz * 6.0).round() as usize;
        let etfe = ys[k] / us[k];
        let g = Complex64::from_polar(
            pt.gain.get().unwrap(),
            pt.phase_deg.get().unwrap().to_radians(),
        );
        worst = worst.max((g / etfe - 1.0).norm());
    }
    eprintln!("periodic lines vs steady-state ETFE, Wiener axis: worst {worst:.2e}");
    assert_eq!(fr.points.len(), n);
    assert!(worst < 1e-3, "{worst}");
}
