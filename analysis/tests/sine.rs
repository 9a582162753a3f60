//! Sine-dwell least-squares fit (seed 2.1.2, 2.2.3, Eq. 1).

use fmscope_analysis::measures::sine::{dwell_response, estimate_frequency_hz, fit_sine};
use serde_json::json;

use crate::support::{
    Noise, TWO_PI, run_python, second_order_frf, simulate_second_order, time_grid,
};

#[test]
fn val_scipy_sine_fit_matches_numpy_lstsq() {
    // A distorted, noisy, offset sinusoid over a non-integer number of
    // periods: numpy's SVD least squares must give the same coefficients.
    let fs = 2000.0;
    let t = time_grid(7321, fs);
    let mut nz = Noise::new(5);
    let f = 3.7;
    let x: Vec<f64> = t
        .iter()
        .map(|&ti| {
            0.3 + 2.0 * (TWO_PI * f * ti + 0.4).sin()
                + 0.2 * (2.0 * TWO_PI * f * ti).cos()
                + 0.05 * (3.0 * TWO_PI * f * ti - 1.0).sin()
                + 0.02 * nz.gauss()
        })
        .collect();
    let ours = fit_sine(&t, &x, f, 4).unwrap();
    let peer = run_python(
        "sine_fit.py",
        &json!({"t": t, "x": x, "freq_hz": f, "harmonics": 4}),
        &[],
    );
    let amps = crate::support::f64s(&peer["amplitudes"]);
    let phs = crate::support::f64s(&peer["phases_deg"]);
    // Normal equations vs SVD: the m×m system has condition ~1 here, so they
    // agree to ~1e-12 relative; 1e-9 leaves room for summation order.
    assert!((ours.offset - peer["offset"].as_f64().unwrap()).abs() < 1e-9);
    for k in 0..4 {
        assert!((ours.amplitudes[k] - amps[k]).abs() < 1e-9, "A{}", k + 1);
        if amps[k] > 1e-3 {
            assert!((ours.phases_deg[k] - phs[k]).abs() < 1e-6, "phi{}", k + 1);
        }
    }
}

#[test]
fn val_analytic_pure_delay_gives_td_exactly() {
    // y(t) = u(t - Td): Eq. 1 gives Td at every frequency where the phase
    // stays within ±180° (f Td < 0.5), to rounding (1e-9 s).
    let fs = 4000.0;
    let td = 0.0037;
    for &f in &[0.5, 1.0, 7.3, 20.0, 60.0, 130.0] {
        let n = (fs * (10.0_f64 / f).max(2.0)) as usize;
        let t = time_grid(n, fs);
        let u: Vec<f64> = t.iter().map(|&ti| 5.0 * (TWO_PI * f * ti).sin()).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&ti| 5.0 * (TWO_PI * f * (ti - td)).sin())
            .collect();
        let p = dwell_response(&t, &u, &y, f).unwrap();
        assert!((p.delay_s - td).abs() < 1e-9, "f={f}: delay {}", p.delay_s);
        assert!((p.gain - 1.0).abs() < 1e-9);
        assert!((p.phase_deg + 360.0 * f * td).abs() < 1e-6);
    }
}

#[test]
fn val_analytic_second_order_dwell_gain_and_phase() {
    // RK4 simulation of a 15 Hz, ζ = 0.3 second-order axis; the first second
    // (transient decays as exp(-ζ wn t) = 6e-13) is skipped. RK4 at 16 kHz
    // errs by (wn h)^4 ~ 1e-9, so gain and phase match to 1e-6.
    let (wn, zeta) = (TWO_PI * 15.0, 0.3);
    let fs = 4000.0;
    for &f in &[1.0, 10.0, 15.0, 25.0, 40.0] {
        let t = time_grid((fs * 3.0) as usize, fs);
        let u = |tt: f64| 2.0 * (TWO_PI * f * tt).sin();
        let y = simulate_second_order(wn, zeta, u, &t, 4);
        let d: Vec<f64> = t.iter().map(|&tt| u(tt)).collect();
        let i0 = fs as usize;
        let p = dwell_response(&t[i0..], &d[i0..], &y[i0..], f).unwrap();
        let (g, ph) = second_order_frf(wn, zeta, f);
        assert!(
            (p.gain - g).abs() < 1e-6 * g,
            "f={f}: gain {} vs {g}",
            p.gain
        );
        assert!(
            (p.phase_deg - ph).abs() < 1e-4,
            "f={f}: phase {} vs {ph}",
            p.phase_deg
        );
        // A linear system has no harmonics.
        assert!(p.output_thd_pct < 1e-4, "thd {}", p.output_thd_pct);
    }
}

#[test]
fn inv_harmonic_distortion_of_a_known_mix() {
    // Fundamental 1, 2nd 0.06, 3rd 0.08: THD = 10 % exactly.
    let fs = 1000.0;
    let t = time_grid(5000, fs);
    let f = 2.0;
    let x: Vec<f64> = t
        .iter()
        .map(|&ti| {
            (TWO_PI * f * ti).sin()
                + 0.06 * (2.0 * TWO_PI * f * ti).sin()
                + 0.08 * (3.0 * TWO_PI * f * ti).cos()
        })
        .collect();
    let s = fit_sine(&t, &x, f, 5).unwrap();
    assert!((s.thd_pct - 10.0).abs() < 1e-9, "thd {}", s.thd_pct);
    assert!(s.residual_rms < 1e-9);
}

#[test]
fn inv_frequency_estimate_recovers_the_demand_frequency() {
    let fs = 4000.0;
    let t = time_grid(30_000, fs);
    for &f in &[0.73, 4.1, 33.3] {
        let x: Vec<f64> = t
            .iter()
            .map(|&ti| 1.5 + 0.25 * (TWO_PI * f * ti + 1.0).sin())
            .collect();
        let fe = estimate_frequency_hz(&t, &x).unwrap();
        assert!((fe - f).abs() < 1e-7 * f, "{fe} vs {f}");
    }
}

#[test]
fn inv_sine_fit_rejects_bad_input() {
    let t = time_grid(1000, 1000.0);
    let x = vec![0.0; 1000];
    assert!(fit_sine(&t, &x, 0.5, 1).is_err(), "less than one period");
    assert!(fit_sine(&t, &x, 600.0, 1).is_err(), "above Nyquist");
    assert!(fit_sine(&t, &x[..10], 5.0, 1).is_err(), "length mismatch");
    assert!(fit_sine(&t, &x, f64::NAN, 1).is_err());
    let mut xn = x.clone();
    xn[3] = f64::INFINITY;
    assert!(fit_sine(&t, &xn, 5.0, 1).is_err());
    // Zero demand: no gain can be formed.
    assert!(dwell_response(&t, &x, &x, 5.0).is_err());
    assert!(
        estimate_frequency_hz(&t, &x).is_err(),
        "constant has no frequency"
    );
}

#[test]
fn inv_sine_fit_on_a_jittered_grid_recovers_the_sinusoid() {
    // Non-uniform sampling takes the sample-by-sample normal equations; an
    // exact sinusoid must still be recovered to rounding.
    let mut nz = Noise::new(8);
    let t: Vec<f64> = (0..3000)
        .map(|i| i as f64 / 1000.0 + 2e-4 * nz.gauss().clamp(-2.0, 2.0))
        .collect();
    let x: Vec<f64> = t
        .iter()
        .map(|&ti| 0.5 + 1.7 * (TWO_PI * 4.0 * (ti - t[0]) + 0.3).sin())
        .collect();
    let s = fit_sine(&t, &x, 4.0, 3).unwrap();
    assert!((s.amplitudes[0] - 1.7).abs() < 1e-9);
    assert!((s.phases_deg[0] - 0.3f64.to_degrees()).abs() < 1e-7);
    assert!((s.offset - 0.5).abs() < 1e-9 && s.thd_pct < 1e-7);
}
