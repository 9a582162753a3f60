//! Frequency-response summary: bandwidth, resonance, Eq. 1 delays, Eq. 2,
//! sizing and the Fig. 24 specification.

use fmscope_analysis::Metric;
use fmscope_analysis::measures::frf::{
    ResponsePoint, SpecInputs, UutEnvelope, closed_loop_spec, eq2_max_bandwidth_hz, h1_points,
    sizing_check, summarise, unwrap_phase_deg,
};
use fmscope_analysis::measures::sine::dwell_response;
use fmscope_analysis::measures::welch::{WelchOptions, cross_spectra};

use crate::support::{Noise, TWO_PI, second_order_frf, simulate_second_order, time_grid};

/// Frequency where the analytic gain of the 2nd-order system is 0.707
/// (above resonance), by bisection.
fn analytic_bandwidth(wn: f64, zeta: f64) -> f64 {
    let (mut lo, mut hi) = (wn / TWO_PI, 10.0 * wn / TWO_PI);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if second_order_frf(wn, zeta, mid).0 > 0.707 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn val_analytic_second_order_bandwidth_and_resonance_from_dwells() {
    // Dwells every 0.5 Hz from 1 to 40 Hz on an RK4-simulated 15 Hz, ζ = 0.3
    // axis. Closed forms: Mr = 1/(2ζ sqrt(1-ζ²)) = 1.7471 at
    // fr = fn sqrt(1-2ζ²) = 13.583 Hz; fb by bisection on |H| = 0.707.
    let (wn, zeta) = (TWO_PI * 15.0, 0.3);
    let fs = 2000.0;
    let mut pts = vec![];
    for k in 0..79 {
        let f = 1.0 + 0.5 * k as f64;
        let dur = 1.0 + (4.0 / f).max(0.5);
        let t = time_grid((fs * dur) as usize, fs);
        let u = |tt: f64| (TWO_PI * f * tt).sin();
        let y = simulate_second_order(wn, zeta, u, &t, 4);
        let d: Vec<f64> = t.iter().map(|&tt| u(tt)).collect();
        let i0 = fs as usize; // skip 1 s: transient down to exp(-28) = 7e-13
        let p = dwell_response(&t[i0..], &d[i0..], &y[i0..], f).unwrap();
        pts.push(ResponsePoint {
            freq_hz: f,
            gain: p.gain,
            phase_deg: p.phase_deg,
            coherence: Metric::unavailable("dwell"),
        });
    }
    let fr = summarise("sine_dwell", 1.0, &pts, 0.9);
    let mr = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt());
    let f_r = 15.0 * (1.0 - 2.0 * zeta * zeta).sqrt();
    let fb = analytic_bandwidth(wn, zeta);
    // Linear interpolation over Δf = 0.5 Hz errs by at most
    // g'' Δf²/8 / |g'|; at fb, g' = -0.0886 /Hz and g'' = 0.0160 /Hz²
    // (closed form), so by < 5.7e-3 Hz; the parabola
    // through the three points nearest the peak errs by < 0.2 % in height and
    // 0.05 Hz in place (third-derivative term over ±0.5 Hz).
    let got_fb = fr.bandwidth_hz.get().unwrap();
    assert!((got_fb - fb).abs() < 5.7e-3, "bandwidth {got_fb} vs {fb}");
    let got_mr = fr.resonance_peak.get().unwrap();
    assert!(
        (got_mr - mr).abs() < 2e-3 * mr,
        "resonance {got_mr} vs {mr}"
    );
    let got_fr = fr.resonance_freq_hz.get().unwrap();
    assert!(
        (got_fr - f_r).abs() < 0.05,
        "resonance at {got_fr} vs {f_r}"
    );
    assert!(
        (fr.low_frequency_gain.get().unwrap() - second_order_frf(wn, zeta, 1.0).0).abs() < 1e-6
    );
    // Unwrapped phase runs continuously towards -180°, and Eq. 1 holds per point.
    for p in &fr.points {
        let ph = p.phase_deg.get().unwrap();
        let (_, exact) = second_order_frf(wn, zeta, p.freq_hz);
        assert!(
            (ph - exact).abs() < 1e-3,
            "{} Hz: {ph} vs {exact}",
            p.freq_hz
        );
        assert!((p.delay_s.get().unwrap() + ph / (360.0 * p.freq_hz)).abs() < 1e-15);
    }
}

#[test]
fn val_analytic_pure_delay_welch_h1_gives_td() {
    // y[n] = x[n - 12] at 4 kHz: Td = 3 ms. H1's phase is -360 f Td in
    // expectation; with 97 averages of 4000-sample segments the scatter of
    // the phase is ~ sqrt((1-γ²)/(2Kγ²)) rad with 1-γ² ≈ 2D/N = 0.6 %, i.e.
    // ~0.3°, which at f ≥ 20 Hz is < 0.05 ms of delay. The delay is read
    // from the *unwrapped* phase (360 f Td reaches 540° at 500 Hz).
    let fs = 4000.0;
    let n = 200_000;
    let x = Noise::new(21).vec(n, 1.0);
    let d = 12;
    let y: Vec<f64> = (0..n)
        .map(|i| if i >= d { x[i - d] } else { 0.0 })
        .collect();
    let s = cross_spectra(&x, &y, fs, &WelchOptions::half_overlap(4000)).unwrap();
    let fr = summarise("welch_h1", 1.0, &h1_points(&s, 1.0, 500.0), 0.9);
    let td = d as f64 / fs;
    let mut checked = 0;
    for p in fr.points.iter().filter(|p| p.freq_hz >= 20.0) {
        let dl = p.delay_s.get().unwrap();
        assert!(
            (dl - td).abs() < 5e-5,
            "{} Hz: delay {dl} vs {td}",
            p.freq_hz
        );
        checked += 1;
    }
    assert!(checked > 400);
    // A pure delay has unit gain: no bandwidth inside the band, with a reason.
    assert!(
        fr.bandwidth_hz
            .reason()
            .unwrap()
            .contains("stays at or above 0.707")
    );
}

#[test]
fn inv_low_coherence_points_are_withheld_with_reason() {
    let p = |f: f64, g: f64, c: f64| ResponsePoint {
        freq_hz: f,
        gain: g,
        phase_deg: -10.0 * f,
        coherence: Metric::Value(c),
    };
    // The 3 Hz point would fake a bandwidth of ~2.5 Hz; its coherence is low.
    let pts = vec![
        p(1.0, 1.0, 0.99),
        p(2.0, 1.0, 0.99),
        p(3.0, 0.2, 0.3),
        p(4.0, 0.9, 0.99),
        p(5.0, 0.5, 0.99),
    ];
    let fr = summarise("welch_h1", 1.0, &pts, 0.9);
    let bad = &fr.points[2];
    assert!(
        bad.gain
            .reason()
            .unwrap()
            .contains("coherence 0.300 below 0.90")
    );
    assert!(bad.delay_s.value().is_none());
    // Bandwidth from 4 Hz (0.9) to 5 Hz (0.5): 4 + 0.193/0.4 = 4.4825 Hz.
    assert!((fr.bandwidth_hz.get().unwrap() - (4.0 + (0.9 - 0.707) / 0.4)).abs() < 1e-12);
    // Gain already low at the first point: a reason, not a number.
    let fr = summarise("x", 1.0, &[p(1.0, 0.5, 1.0), p(2.0, 0.4, 1.0)], 0.9);
    assert!(fr.bandwidth_hz.reason().unwrap().contains("already"));
    let fr = summarise("x", 1.0, &[], 0.9);
    assert!(fr.resonance_peak.value().is_none() && fr.low_frequency_gain.value().is_none());
}

#[test]
fn inv_phase_unwrap_keeps_steps_below_180() {
    let u = unwrap_phase_deg(&[-170.0, 170.0, 100.0, -10.0, -170.0]);
    assert_eq!(u, vec![-170.0, -190.0, -260.0, -370.0, -530.0]);
}

#[test]
fn val_analytic_eq2_bandwidth_limit() {
    // Eq. 2: fb = sqrt(Amax/a)/2π. At that frequency a sine of amplitude a
    // needs exactly Amax: a (2π fb)² = Amax.
    let (amax, a) = (4.0e4, 2.5);
    let fb = eq2_max_bandwidth_hz(amax, a).unwrap();
    assert!((fb - (amax / a).sqrt() / TWO_PI).abs() < 1e-12);
    assert!((a * (TWO_PI * fb).powi(2) - amax).abs() < 1e-8 * amax);
    // Quadrupling the amplitude halves the limit (seed 4.1: bandwidth falls
    // with amplitude).
    assert!((eq2_max_bandwidth_hz(amax, 4.0 * a).unwrap() - 0.5 * fb).abs() < 1e-12);
    assert!(eq2_max_bandwidth_hz(amax, 0.0).is_err());
    assert!(eq2_max_bandwidth_hz(f64::NAN, 1.0).is_err());
}

#[test]
fn inv_sizing_check_applies_the_10_pct_margin() {
    let uut = UutEnvelope {
        rate_deg_s: 100.0,
        acc_deg_s2: 1000.0,
    };
    let s = sizing_check(110.0 + 1e-9, 1100.0 + 1e-9, &uut);
    assert!(s.rate_pass && s.acc_pass && s.pass);
    let s = sizing_check(109.9, 5000.0, &uut);
    assert!(!s.rate_pass && s.acc_pass && !s.pass);
    assert!((s.required_rate_deg_s - 110.0).abs() < 1e-12);
}

#[test]
fn inv_closed_loop_spec_finds_the_worst_frequency() {
    // ε = 0.1, Δε = 0.07 → α = 0.03. Bandwidth 10 Hz: gain checked below
    // 5 Hz, phase below 10 Hz.
    let p = |f: f64, g: f64, ph: f64| ResponsePoint {
        freq_hz: f,
        gain: g,
        phase_deg: ph,
        coherence: Metric::Value(1.0),
    };
    let spec = SpecInputs {
        max_orientation_error: 0.1,
        error_margin: 0.07,
    };
    let mk = |g3: f64, ph10: f64| {
        summarise(
            "x",
            1.0,
            &[
                p(1.0, 1.0, -5.0),
                p(3.0, g3, -20.0),
                p(4.0, 1.01, -30.0),
                p(8.0, 0.9, -60.0),
                p(10.0, 0.8, ph10),
                p(11.0, 0.6, -120.0),
            ],
            0.9,
        )
    };
    let fr = mk(1.02, -80.0);
    let fb = fr.bandwidth_hz.get().unwrap();
    assert!((fb - (10.0 + (0.8 - 0.707) / 0.2)).abs() < 1e-12);
    let c = closed_loop_spec(&fr, &spec).unwrap();
    assert!(c.pass, "{c:?}");
    assert!((c.alpha - 0.03).abs() < 1e-15);
    // Gain 1.04 at 3 Hz: |1.04 - 1| / 0.03 = 1.33 > 1 fails, worst at 3 Hz.
    let c = closed_loop_spec(&mk(1.04, -80.0), &spec).unwrap();
    assert!(!c.gain_pass && c.phase_pass && !c.pass);
    assert_eq!((c.worst_freq_hz, c.worst_criterion), (3.0, "gain"));
    assert!((c.worst_ratio - 0.04 / 0.03).abs() < 1e-9);
    // fb = 10.465 Hz, so 10 Hz is in the phase band: a 100° lag there
    // fails the phase criterion (ratio 100/90), while 11 Hz (120°) is above fb.
    let c = closed_loop_spec(&mk(1.0, -100.0), &spec).unwrap();
    assert!(!c.phase_pass);
    assert_eq!((c.worst_freq_hz, c.worst_criterion), (10.0, "phase"));
    assert!((c.worst_ratio - 100.0 / 90.0).abs() < 1e-12);
    assert_eq!(c.phase_points, 5);
    // Δε ≥ ε leaves no tolerance: an input error, not a verdict.
    assert!(
        closed_loop_spec(
            &fr,
            &SpecInputs {
                max_orientation_error: 0.1,
                error_margin: 0.1
            }
        )
        .is_err()
    );
}

#[test]
fn inv_resonance_refinement_never_invents_a_peak_on_a_lopsided_grid() {
    use fmscope_analysis::measures::frf::resonance;
    // A parabola through (1, 1.0), (2, 1.5), (10, 1.49) peaks at 2.39 near
    // 6 Hz, far above every point: the refinement must decline.
    assert_eq!(
        resonance(&[1.0, 2.0, 10.0], &[1.0, 1.5, 1.49]).unwrap(),
        (1.5, 2.0)
    );
    // On an even grid the parabola through samples of a parabola is exact.
    let g = |f: f64| 2.0 - 0.1 * (f - 5.3) * (f - 5.3);
    let (pk, fr) = resonance(&[4.0, 5.0, 6.0], &[g(4.0), g(5.0), g(6.0)]).unwrap();
    assert!((pk - 2.0).abs() < 1e-12 && (fr - 5.3).abs() < 1e-12);
    assert!(resonance(&[], &[]).is_err());
}
