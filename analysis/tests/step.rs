//! Step metrics (seed 2.2.2).

use fmscope_analysis::measures::step::{
    StepLevels, StepOptions, step_metrics, step_metrics_with_levels,
};
use serde_json::json;

use crate::support::{Noise, run_python, second_order_step, time_grid};

/// One synthetic step from zero at t = 0: second-order response of size
/// `size`, plus Gaussian noise of `sigma`.
fn case(
    wn: f64,
    zeta: f64,
    size: f64,
    fs: f64,
    dur: f64,
    sigma: f64,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let t = time_grid((dur * fs) as usize, fs);
    let mut noise = Noise::new(seed);
    let y = t
        .iter()
        .map(|&ti| size * second_order_step(wn, zeta, ti) + sigma * noise.gauss())
        .collect();
    (t, y)
}

#[test]
fn val_python_control_step_info_rise_settling_overshoot() {
    // Cases: underdamped to overdamped, negative step, and one with noise
    // small enough (0.05 % of the step) to stay inside the ±1 % band.
    let w = 2.0 * std::f64::consts::PI * 8.0;
    let cases = [
        (w, 0.2, 1.0, 0.0),
        (w, 0.5, 2.0, 0.0),
        (w, 0.7, 10.0, 0.0),
        (w, 1.3, 5.0, 0.0),
        (w, 0.4, -3.0, 0.0),
        (w, 0.6, 20.0, 0.01),
    ];
    let fs = 2000.0;
    let dt = 1.0 / fs;
    let opts = StepOptions::default();
    let mut ours = vec![];
    let mut payload = vec![];
    for (i, &(wn, zeta, size, sigma)) in cases.iter().enumerate() {
        let (t, y) = case(wn, zeta, size, fs, 2.0, sigma, i as u64 + 1);
        let final_value = size; // passed to both: python-control takes yfinal
        let m = step_metrics_with_levels(
            &t,
            &y,
            0.0,
            StepLevels {
                initial: 0.0,
                final_value,
                demand_initial: 0.0,
                demand_final: size,
            },
            &opts,
        )
        .unwrap();
        payload
            .push(json!({"t": t, "y": y, "yfinal": final_value, "threshold": opts.settling_band}));
        ours.push(m);
    }
    let peer = run_python("step_info.py", &json!({ "cases": payload }), &[]);
    let results = peer["results"].as_array().unwrap();
    for (i, (m, r)) in ours.iter().zip(results).enumerate() {
        // python-control takes the first sample at or past a level (no
        // interpolation); ours interpolates between that sample and the one
        // before, so the two differ by less than one sample interval.
        let rise = m.rise_time_s.get().unwrap();
        let settle = m.settling_time_s.get().unwrap();
        let os = m.overshoot_pct.get().unwrap();
        let (pr, ps, po) = (
            r["RiseTime"].as_f64().unwrap(),
            r["SettlingTime"].as_f64().unwrap(),
            r["Overshoot"].as_f64().unwrap(),
        );
        assert!(
            (rise - pr).abs() < dt,
            "case {i}: rise {rise} vs python-control {pr}"
        );
        assert!(
            (settle - ps).abs() < dt,
            "case {i}: settling {settle} vs python-control {ps}"
        );
        // Overshoot: same samples, same formula; only rounding differs.
        assert!(
            (os - po).abs() < 1e-9,
            "case {i}: overshoot {os} vs python-control {po}"
        );
    }
}

#[test]
fn val_python_control_matlab_settling_equals_2pct_band_from_zero() {
    // For a step from zero without >100 % overshoot, the peak error is the
    // step itself (at t = 0), so MATLAB's 2 %-of-peak-error settling equals
    // python-control's ±2 % band: an independent check of the labelled
    // MATLAB definition.
    let fs = 2000.0;
    let (t, y) = case(2.0 * std::f64::consts::PI * 5.0, 0.35, 4.0, fs, 3.0, 0.0, 9);
    let levels = StepLevels {
        initial: 0.0,
        final_value: 4.0,
        demand_initial: 0.0,
        demand_final: 4.0,
    };
    let m = step_metrics_with_levels(&t, &y, 0.0, levels, &StepOptions::default()).unwrap();
    let peer = run_python(
        "step_info.py",
        &json!({"cases": [{"t": t, "y": y, "yfinal": 4.0, "threshold": 0.02}]}),
        &[],
    );
    let ps = peer["results"][0]["SettlingTime"].as_f64().unwrap();
    let ours = m.settling_time_matlab_s.get().unwrap();
    assert!(
        (ours - ps).abs() < 1.0 / fs,
        "MATLAB settling {ours} vs python-control 2 % {ps}"
    );
    // And the seed's ±1 % settling is strictly later for this oscillatory response.
    assert!(m.settling_time_s.get().unwrap() > ours);
}

/// Instant in [lo, hi] where `f` crosses zero, by bisection (f(lo), f(hi) of
/// opposite sign).
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let flo = f(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) > 0.0) == (flo > 0.0) {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn val_analytic_second_order_overshoot_rise_settling() {
    let (wn, zeta) = (2.0 * std::f64::consts::PI * 10.0, 0.5);
    let fs = 10_000.0;
    let (t, y) = case(wn, zeta, 1.0, fs, 1.5, 0.0, 0);
    let levels = StepLevels {
        initial: 0.0,
        final_value: 1.0,
        demand_initial: 0.0,
        demand_final: 1.0,
    };
    let m = step_metrics_with_levels(&t, &y, 0.0, levels, &StepOptions::default()).unwrap();
    // Overshoot = exp(-πζ/sqrt(1-ζ²)) = 16.303 %; the sampled peak misses the
    // true peak by at most half a sample: relative error ≤ (wd dt/2)² ≈ 7e-5.
    let os_exact = 100.0 * (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    let os = m.overshoot_pct.get().unwrap();
    assert!((os - os_exact).abs() < 1e-3, "overshoot {os} vs {os_exact}");
    // Rise time from the closed form by bisection; linear interpolation
    // between 0.1 ms samples errs by ~dt² y''/(8 y') < 1e-7 s.
    let s = |tt: f64| second_order_step(wn, zeta, tt);
    let tp = std::f64::consts::PI / (wn * (1.0 - zeta * zeta).sqrt());
    let t10 = bisect(|tt| s(tt) - 0.1, 0.0, tp);
    let t90 = bisect(|tt| s(tt) - 0.9, 0.0, tp);
    let rise = m.rise_time_s.get().unwrap();
    assert!(
        (rise - (t90 - t10)).abs() < 1e-6,
        "rise {rise} vs {}",
        t90 - t10
    );
    // Settling: the last crossing of |y - 1| = 0.01, located by scanning the
    // closed form on a 1 µs grid and bisecting.
    let e = |tt: f64| (s(tt) - 1.0).abs() - 0.01;
    let mut last = 0.0;
    let mut tt = 0.0;
    while tt < 1.4 {
        if e(tt) > 0.0 && e(tt + 1e-6) <= 0.0 {
            last = bisect(e, tt, tt + 1e-6);
        }
        tt += 1e-6;
    }
    let settle = m.settling_time_s.get().unwrap();
    assert!((settle - last).abs() < 1e-6, "settling {settle} vs {last}");
}

#[test]
fn inv_negative_step_from_offset_equals_positive_step_from_zero() {
    let fs = 4000.0;
    let (t, y) = case(60.0, 0.45, 2.0, fs, 1.0, 0.0, 0);
    let opts = StepOptions::default();
    // Pre-step level is passed explicitly; the segment starts at the step.
    let up = step_metrics(&t, &y, 0.0, 0.0, 2.0, &opts).unwrap();
    let down_y: Vec<f64> = y.iter().map(|v| 30.0 - v).collect();
    let down = step_metrics(&t, &down_y, 30.0, 30.0, 28.0, &opts).unwrap();
    for (a, b) in [
        (up.rise_time_s.get(), down.rise_time_s.get()),
        (up.overshoot_pct.get(), down.overshoot_pct.get()),
        (up.settling_time_s.get(), down.settling_time_s.get()),
    ] {
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "{a} vs {b}");
    }
    assert_eq!(down.amplitude_deg, -2.0);
    // Steady-state error: demanded minus final, sign follows the axis.
    let sse_up = up.steady_state_error_deg.get().unwrap();
    let sse_down = down.steady_state_error_deg.get().unwrap();
    assert!((sse_up + sse_down).abs() < 1e-9);
}

#[test]
fn inv_steady_state_error_of_a_short_step() {
    // The axis settles at 95 % of a 10° step: error 0.5° = 5 %.
    let fs = 1000.0;
    let t = time_grid(2000, fs);
    let y: Vec<f64> = t
        .iter()
        .map(|&ti| 9.5 * second_order_step(40.0, 0.9, ti))
        .collect();
    let m = step_metrics(&t, &y, 0.0, 0.0, 10.0, &StepOptions::default()).unwrap();
    assert!((m.steady_state_error_deg.get().unwrap() - 0.5).abs() < 1e-6);
    assert!((m.steady_state_error_pct.get().unwrap() - 5.0).abs() < 1e-4);
}

#[test]
fn inv_bad_input_is_an_error_or_a_reason_never_a_number() {
    let o = StepOptions::default();
    let t = time_grid(100, 100.0);
    assert!(step_metrics(&[], &[], 0.0, 0.0, 1.0, &o).is_err());
    assert!(step_metrics(&t, &t[..50], 0.0, 0.0, 1.0, &o).is_err());
    let mut nan = vec![1.0; 100];
    nan[7] = f64::NAN;
    assert!(step_metrics(&t, &nan, 0.0, 0.0, 1.0, &o).is_err());
    assert!(
        step_metrics(&t[..10], &nan[..10], 0.0, 0.0, 1.0, &o).is_err(),
        "too short"
    );
    // Constant response: the axis did not move; time metrics say why.
    let flat = vec![0.0; 100];
    let m = step_metrics(&t, &flat, 0.0, 0.0, 1.0, &o).unwrap();
    assert!(m.rise_time_s.reason().unwrap().contains("did not move"));
    assert!(m.overshoot_pct.value().is_none());
    assert!((m.steady_state_error_deg.get().unwrap() - 1.0).abs() < 1e-12);
    // Still rising at the end: never settles inside the segment.
    let ramp: Vec<f64> = (0..100).map(|i| i as f64 / 99.0).collect();
    let m = step_metrics(&t, &ramp, 0.0, 0.0, 1.0, &o).unwrap();
    assert!(
        m.settling_time_s.reason().is_some(),
        "{:?}",
        m.settling_time_s
    );
    // Serialised as {"status":"unavailable","reason":...}, never NaN.
    let js = serde_json::to_value(&m.settling_time_s).unwrap();
    assert_eq!(js["status"], "unavailable");
}
