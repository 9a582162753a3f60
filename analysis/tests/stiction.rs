//! Stiction signatures (seed 2.1.1).

use fmscope_analysis::measures::stiction::{
    StictionOptions, coherence_at, dwell_stiction, stiction_index_pct,
};

use crate::support::{Noise, TWO_PI, time_grid};

/// Backlash-type stick-slip: the axis stays put until the demand is `b`
/// away, then is dragged along at distance `b`.
fn stick_slip(d: &[f64], b: f64) -> Vec<f64> {
    let mut p = d[0];
    d.iter()
        .map(|&x| {
            if (x - p).abs() > b {
                p = x - b * (x - p).signum();
            }
            p
        })
        .collect()
}

#[test]
fn inv_healthy_axis_is_never_stuck() {
    // A linear follower with 5° lag at 1 Hz, 0.25° (the seed's Fig. 5 test).
    let fs = 4000.0;
    let t = time_grid(20_000, fs);
    let (f, a) = (1.0, 0.25);
    let d: Vec<f64> = t.iter().map(|&ti| a * (TWO_PI * f * ti).sin()).collect();
    let p: Vec<f64> = t
        .iter()
        .map(|&ti| 0.98 * a * (TWO_PI * f * ti - 5f64.to_radians()).sin())
        .collect();
    let s = dwell_stiction(&t, &d, &p, f, a, &StictionOptions::default()).unwrap();
    assert_eq!(s.stuck_time_fraction, 0.0);
    assert_eq!(s.stick_episodes, 0);
    assert!(s.breakaway_demand_rate_deg_s.reason().is_some());
}

#[test]
fn val_analytic_stick_slip_stuck_fraction_and_breakaway() {
    // Backlash b = 0.1° on a 0.25°, 1 Hz demand d = A sin θ: after each
    // reversal the axis sticks until the demand has travelled 2b, i.e. from
    // θ = π/2 to θb = π − asin((A − 2b)/A) (and symmetrically). Breakaway
    // demanded rate: 2πfA |cos θb| = 2πfA sqrt(1 − 0.2²) = 1.539 °/s.
    // Expected stuck fraction among samples with |cos θ| > 0.2, by
    // integrating over θ on a fine grid. Tolerance: the velocity estimate
    // spans ±0.5 % of the period, blurring each of the 2 edges per half
    // cycle by that much: 2 × 0.005 / 0.87 ≈ 0.012.
    let fs = 4000.0;
    let (f, a, b) = (1.0, 0.25, 0.1);
    let t = time_grid(4 * 4000 + 1, fs);
    let d: Vec<f64> = t.iter().map(|&ti| a * (TWO_PI * f * ti).sin()).collect();
    let p = stick_slip(&d, b);
    let s = dwell_stiction(&t, &d, &p, f, a, &StictionOptions::default()).unwrap();
    let thb = std::f64::consts::PI - ((a - 2.0 * b) / a).asin();
    let (mut moving, mut stuck) = (0u64, 0u64);
    let m = 1_000_000;
    for i in 0..m {
        let th = std::f64::consts::PI * (0.5 + i as f64 / m as f64); // one half cycle from a peak
        if th.cos().abs() > 0.2 {
            moving += 1;
            if th < thb {
                stuck += 1;
            }
        }
    }
    let expected = stuck as f64 / moving as f64;
    assert!(
        (s.stuck_time_fraction - expected).abs() < 0.012,
        "{} vs {expected}",
        s.stuck_time_fraction
    );
    let vb = TWO_PI * f * a * (1.0f64 - 0.04).sqrt();
    let got = s.breakaway_demand_rate_deg_s.get().unwrap();
    assert!((got - vb).abs() < 0.03 * vb, "breakaway {got} vs {vb}");
    assert!(s.stick_episodes >= 7, "{}", s.stick_episodes);
}

#[test]
fn inv_inner_loop_coherence_separates_clean_from_incoherent() {
    // Seed Figs. 3–4: Δp coherent with the demand at 0.3 V, not at 0.1 V.
    let fs = 2000.0;
    let t = time_grid(20_000, fs);
    let f = 2.0;
    let u: Vec<f64> = t.iter().map(|&ti| (TWO_PI * f * ti).sin()).collect();
    let mut nz = Noise::new(4);
    let clean: Vec<f64> = u.iter().map(|v| 20.0 * v + 0.5 * nz.gauss()).collect();
    let junk: Vec<f64> = nz.vec(u.len(), 5.0);
    assert!(coherence_at(&u, &clean, fs, f).unwrap() > 0.99);
    assert!(coherence_at(&u, &junk, fs, f).unwrap() < 0.5);
    // 3 periods cannot give 8 averages of 2 periods: an error with the reason.
    let e = coherence_at(&u[..3000], &clean[..3000], fs, f).unwrap_err();
    assert!(e.to_string().contains("needs at least"), "{e}");
}

#[test]
fn inv_stiction_index_is_the_time_weighted_stuck_percentage() {
    let fs = 4000.0;
    let t = time_grid(8001, fs);
    let (f, a) = (1.0, 0.25);
    let d: Vec<f64> = t.iter().map(|&ti| a * (TWO_PI * f * ti).sin()).collect();
    let o = StictionOptions::default();
    let healthy = dwell_stiction(&t, &d, &d, f, a, &o).unwrap();
    let sticky = dwell_stiction(&t, &d, &stick_slip(&d, 0.1), f, a, &o).unwrap();
    let sf = sticky.stuck_time_fraction;
    let idx = stiction_index_pct(&[(healthy, 1.0), (sticky, 3.0)])
        .get()
        .unwrap();
    assert!((idx - 100.0 * 0.75 * sf).abs() < 1e-12);
    assert!(stiction_index_pct(&[]).reason().is_some());
}
