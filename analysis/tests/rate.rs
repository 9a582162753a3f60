//! Peak rate and acceleration (seed 2.2.1).

use fmscope_analysis::measures::rate::{PEAK_RATE_RESAMPLE_HZ, peak_rate_and_acc};

use crate::support::time_grid;

#[test]
fn val_analytic_half_sine_rate_pulse() {
    // Rate V sin(π t / T) on [0, T], zero after: peak rate V, peak
    // acceleration V π / T. At 450 Hz the grid misses the rate peak by at
    // most h/2 (relative error (π h / 2T)²/2 = 1.2e-4 for T = 0.5 s) and the
    // 9-sample boxcar of 4 kHz samples shrinks a 1 Hz sine by
    // (π f h)²/6 < 1e-5; the central difference errs by (π h/T)²/6 < 1e-4.
    let fs = 4000.0;
    let (v, tp) = (300.0, 0.5);
    let t = time_grid(8000, fs);
    let r: Vec<f64> = t
        .iter()
        .map(|&ti| {
            if ti < tp {
                v * (std::f64::consts::PI * ti / tp).sin()
            } else {
                0.0
            }
        })
        .collect();
    let p = peak_rate_and_acc(&t, &r, PEAK_RATE_RESAMPLE_HZ).unwrap();
    assert!(
        (p.peak_rate_deg_s - v).abs() < 3e-4 * v,
        "{}",
        p.peak_rate_deg_s
    );
    let a = v * std::f64::consts::PI / tp;
    assert!(
        (p.peak_acc_deg_s2 - a).abs() < 1e-3 * a,
        "{} vs {a}",
        p.peak_acc_deg_s2
    );
    assert_eq!(p.n_resampled, 900);
}

#[test]
fn inv_450_hz_resampling_tames_a_single_sample_glitch() {
    // One 4 kHz sample of +1000 °/s in a smooth 100 °/s rate: differentiated
    // at 4 kHz it reads 4e6 °/s²; boxcar-resampled at 450 Hz the glitch is
    // averaged over ~9 samples and differentiated over 2/450 s: < 1e5 °/s².
    let fs = 4000.0;
    let t = time_grid(4000, fs);
    let mut r = vec![100.0; 4000];
    r[2001] += 1000.0;
    let native = peak_rate_and_acc(&t, &r, fs).unwrap();
    let seed = peak_rate_and_acc(&t, &r, PEAK_RATE_RESAMPLE_HZ).unwrap();
    assert!(native.peak_acc_deg_s2 > 1.9e6, "{}", native.peak_acc_deg_s2);
    assert!(seed.peak_acc_deg_s2 < 1e5, "{}", seed.peak_acc_deg_s2);
    assert!(seed.peak_rate_deg_s < 250.0);
}

#[test]
fn inv_peak_rate_rejects_bad_input() {
    let t = time_grid(100, 4000.0);
    assert!(peak_rate_and_acc(&t, &[1.0; 99], 450.0).is_err());
    assert!(
        peak_rate_and_acc(&t[..2], &[1.0; 2], 450.0).is_err(),
        "shorter than 3 samples at 450 Hz"
    );
    assert!(peak_rate_and_acc(&t, &[1.0; 100], 0.0).is_err());
    let mut r = vec![1.0; 100];
    r[3] = f64::NAN;
    assert!(peak_rate_and_acc(&t, &r, 450.0).is_err());
}
