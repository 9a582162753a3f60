//! Welch spectra, coherence and H1/H2 against scipy.signal and closed forms.

use fmscope_analysis::measures::welch::{WelchOptions, cross_spectra, psd};
use rustfft::num_complex::Complex64;
use serde_json::json;

use crate::support::{Noise, f64s, filter_second_order, run_python, second_order_frf, time_grid};

#[test]
fn val_scipy_welch_csd_coherence() {
    // Broadband input through a resonant 2nd-order axis plus sensor noise;
    // an odd segment length checks the one-sided doubling rule as well.
    let fs = 1000.0;
    let n = 20_000;
    let t = time_grid(n, fs);
    let mut nz = Noise::new(11);
    let x = nz.vec(n, 1.0);
    let y0 = filter_second_order(2.0 * std::f64::consts::PI * 60.0, 0.2, &t, &x, 2);
    let y: Vec<f64> = y0.iter().map(|v| v + 0.3 * nz.gauss()).collect();
    for opts in [
        WelchOptions::half_overlap(512),
        WelchOptions {
            nperseg: 333,
            noverlap: 100,
        },
    ] {
        let s = cross_spectra(&x, &y, fs, &opts).unwrap();
        let peer = run_python(
            "spectra.py",
            &json!({"x": x, "y": y, "fs": fs, "nperseg": opts.nperseg, "noverlap": opts.noverlap}),
            &[],
        );
        let f = f64s(&peer["f"]);
        assert_eq!(f.len(), s.freq_hz.len());
        // Same arithmetic up to FFT rounding: relative 1e-9 of each
        // spectrum's peak (FFT round-off is ~1e-15 per sample).
        let close = |ours: &[f64], theirs: &[f64], name: &str| {
            let peak = theirs.iter().cloned().fold(0.0, f64::max);
            for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-9 * peak,
                    "{name}[{k}]: {a} vs scipy {b}"
                );
            }
        };
        close(&s.freq_hz, &f, "f");
        close(&s.pxx, &f64s(&peer["pxx"]), "pxx");
        close(&s.pyy, &f64s(&peer["pyy"]), "pyy");
        let re: Vec<f64> = s.pxy.iter().map(|c| c.re).collect();
        let im: Vec<f64> = s.pxy.iter().map(|c| c.im).collect();
        let pre = f64s(&peer["pxy_re"]);
        let pim = f64s(&peer["pxy_im"]);
        let mag: Vec<f64> = pre.iter().zip(&pim).map(|(a, b)| a.hypot(*b)).collect();
        let peak = mag.iter().cloned().fold(0.0, f64::max);
        for k in 0..re.len() {
            assert!((re[k] - pre[k]).abs() <= 1e-9 * peak && (im[k] - pim[k]).abs() <= 1e-9 * peak);
        }
        // Coherence is a ratio in [0, 1]: absolute 1e-9.
        let coh = s.coherence();
        for (k, (a, b)) in coh.iter().zip(f64s(&peer["coh"])).enumerate() {
            assert!((a - b).abs() < 1e-9, "coh[{k}]: {a} vs {b}");
        }
        let (_, pxx_only) = psd(&x, fs, &opts).unwrap();
        assert_eq!(pxx_only, s.pxx, "psd and cross_spectra share the one core");
    }
}

#[test]
fn val_analytic_h1_h2_of_a_second_order_axis() {
    // Noise-free: H1 = H2 = H and coherence 1 up to the segment-length bias:
    // the part of each output segment driven by input before the segment,
    // of relative size τ/T with τ = 1/(ζ wn) = 27 ms the impulse response's
    // decay time and T = 4 s the segment (0.7 %); FOH input holding adds
    // (πf/fs)²/3 < 2e-4. Hence 1 % on the gains, 1° on the phase.
    let (wn, zeta) = (2.0 * std::f64::consts::PI * 20.0, 0.3);
    let fs = 4000.0;
    let n = 200_000;
    let t = time_grid(n, fs);
    let x = Noise::new(3).vec(n, 1.0);
    let y = filter_second_order(wn, zeta, &t, &x, 1);
    let s = cross_spectra(&x, &y, fs, &WelchOptions::half_overlap(16_000)).unwrap();
    let (h1, h2, coh) = (s.h1(), s.h2(), s.coherence());
    for (k, &f) in s.freq_hz.iter().enumerate() {
        if !(1.0..=60.0).contains(&f) {
            continue;
        }
        let (g, ph) = second_order_frf(wn, zeta, f);
        assert!(
            (h1[k].norm() - g).abs() < 0.01 * g,
            "f={f}: |H1| {} vs {g}",
            h1[k].norm()
        );
        assert!((h1[k].arg().to_degrees() - ph).abs() < 1.0, "f={f}: phase");
        assert!(
            (h2[k].norm() - g).abs() < 0.01 * g,
            "f={f}: |H2| {} vs {g}, coh {}",
            h2[k].norm(),
            coh[k]
        );
        assert!(coh[k] > 0.99, "f={f}: coherence {}", coh[k]);
    }
}

#[test]
fn inv_coherence_drops_with_output_noise_as_snr_predicts() {
    // y = x + n with independent white n of variance σ²: γ² = 1/(1+σ²).
    // With K = 499 averages the estimate's spread is ~ sqrt(2/K)(1-γ²) ≈ 0.03.
    let fs = 1000.0;
    let n = 128_000;
    let mut nz = Noise::new(17);
    let x = nz.vec(n, 1.0);
    let y: Vec<f64> = x.iter().map(|v| v + 1.0 * nz.gauss()).collect();
    let s = cross_spectra(&x, &y, fs, &WelchOptions::half_overlap(512)).unwrap();
    assert_eq!(s.n_segments, 499);
    let coh = s.coherence();
    let mean: f64 = coh[1..coh.len() - 1].iter().sum::<f64>() / (coh.len() - 2) as f64;
    assert!((mean - 0.5).abs() < 0.01, "mean coherence {mean}");
}

#[test]
fn inv_welch_rejects_bad_input() {
    let x = vec![1.0; 100];
    let o = WelchOptions::half_overlap(256);
    assert!(
        cross_spectra(&x, &x, 100.0, &o).is_err(),
        "shorter than a segment"
    );
    assert!(cross_spectra(&x, &x[..50], 100.0, &WelchOptions::half_overlap(16)).is_err());
    assert!(psd(&x, f64::NAN, &WelchOptions::half_overlap(16)).is_err());
    assert!(
        psd(
            &x,
            100.0,
            &WelchOptions {
                nperseg: 16,
                noverlap: 16
            }
        )
        .is_err()
    );
    let mut xn = x.clone();
    xn[5] = f64::NAN;
    assert!(psd(&xn, 100.0, &WelchOptions::half_overlap(16)).is_err());
    // A constant signal has zero spectra: coherence 0, H1 0, not NaN.
    let s = cross_spectra(&x, &x, 100.0, &WelchOptions::half_overlap(16)).unwrap();
    assert!(s.coherence().iter().all(|c| *c == 0.0));
    assert!(s.h1().iter().all(|h| h.norm() == 0.0));
}

#[test]
fn inv_h1_and_h2_bias_under_input_and_output_noise() {
    // y = H x_true with H a gain of 2; noise of variance σ² = 0.25 on the
    // measured input biases |H1| by 1/(1+σ²) = 0.8 and leaves H2 unbiased;
    // the same noise on the output biases |H2| by (1 + σ²/4) = 1.0625 and
    // leaves H1 unbiased. 389 averages: estimator scatter ~ 1/sqrt(390) of
    // (1-γ²), below 1 %; tolerance 2 % on band means.
    let n = 200_000;
    let mut nz = Noise::new(31);
    let x_true = nz.vec(n, 1.0);
    let y_true: Vec<f64> = x_true.iter().map(|v| 2.0 * v).collect();
    let x_noisy: Vec<f64> = x_true.iter().map(|v| v + 0.5 * nz.gauss()).collect();
    let y_noisy: Vec<f64> = y_true.iter().map(|v| v + 0.5 * nz.gauss()).collect();
    let o = WelchOptions::half_overlap(1024);
    let mean = |v: Vec<Complex64>| v.iter().map(|c| c.norm()).sum::<f64>() / v.len() as f64;
    let band = |h: Vec<Complex64>| -> Vec<Complex64> { h[1..h.len() - 1].to_vec() };
    let s = cross_spectra(&x_noisy, &y_true, 1000.0, &o).unwrap();
    let (h1, h2) = (mean(band(s.h1())), mean(band(s.h2())));
    assert!(
        (h1 - 2.0 * 0.8).abs() < 0.02 * 1.6,
        "input noise: |H1| {h1}"
    );
    assert!((h2 - 2.0).abs() < 0.02 * 2.0, "input noise: |H2| {h2}");
    let s = cross_spectra(&x_true, &y_noisy, 1000.0, &o).unwrap();
    let (h1, h2) = (mean(band(s.h1())), mean(band(s.h2())));
    assert!((h1 - 2.0).abs() < 0.02 * 2.0, "output noise: |H1| {h1}");
    assert!(
        (h2 - 2.0 * 1.0625).abs() < 0.02 * 2.125,
        "output noise: |H2| {h2}"
    );
}
