//! The whole-run report: one simulated run through every code path.

use fmscope_analysis::Metric;
use fmscope_analysis::measures::frf::{Estimator, SpecInputs, UutEnvelope};
use fmscope_analysis::measures::rate::{PEAK_RATE_RESAMPLE_HZ, peak_rate_and_acc};
use fmscope_analysis::measures::report::{ReportOptions, RunReport, RunSignals, analyse_run};

use crate::support::{
    Block, Programme, SimRun, TWO_PI, second_order_frf, second_order_step, simulate_run,
};

const WN: f64 = TWO_PI * 12.0;
const ZETA: f64 = 0.4;
const FS: f64 = 2000.0;
const DWELL_F: [f64; 8] = [1.0, 2.0, 5.0, 8.0, 12.0, 16.0, 20.0, 30.0];
/// The chirp's bandwidth against the closed form \[Hz\]: near fb = 16.5 Hz
/// the gain falls 0.098 /Hz, so a gain error of 2e-3 (the local estimate's
/// worst on the analytic chirps is 3e-4) moves fb by 0.02 Hz.
const BW_TOL_HZ: f64 = 0.02;

fn programme() -> Programme {
    let mut b = vec![
        Block::Hold { dur_s: 0.5 },
        Block::Step {
            level_deg: 90.0,
            dur_s: 1.5,
        },
        Block::Step {
            level_deg: 80.0,
            dur_s: 1.5,
        },
        Block::Step {
            level_deg: 0.0,
            dur_s: 1.5,
        },
    ];
    for amp in [1.0, 5.0] {
        for f in DWELL_F {
            b.push(Block::Dwell {
                freq_hz: f,
                amp_deg: amp,
                periods: (20.0 * f).max(12.0),
            });
            b.push(Block::Hold { dur_s: 0.3 });
        }
    }
    b.push(Block::Dwell {
        freq_hz: 1.0,
        amp_deg: 0.25,
        periods: 12.0,
    });
    b.push(Block::Hold { dur_s: 0.5 });
    b.push(Block::Chirp {
        f0_hz: 0.5,
        f1_hz: 40.0,
        amp_deg: 2.0,
        dur_s: 40.0,
    });
    b.push(Block::Hold { dur_s: 0.5 });
    Programme::new(&b)
}

fn signals(r: &SimRun) -> RunSignals<'_> {
    RunSignals {
        t: Some(&r.t),
        demand_pos: Some(&r.demand_pos),
        pos: Some(&r.pos),
        vel: Some(&r.vel),
        dp: Some(&r.dp),
        dp_demand: Some(&r.dp_demand),
        drive: None,
    }
}

fn run() -> (SimRun, RunReport) {
    run_with(Estimator::default())
}

fn run_with(estimator: Estimator) -> (SimRun, RunReport) {
    let r = simulate_run(&programme(), FS, WN, ZETA, 1e-4, 1);
    let opts = ReportOptions {
        estimator,
        uut: Some(UutEnvelope {
            rate_deg_s: 100.0,
            acc_deg_s2: 1e4,
        }),
        spec: Some(SpecInputs {
            max_orientation_error: 0.1,
            error_margin: 0.07,
        }),
        ..ReportOptions::default()
    };
    let rep = analyse_run(&signals(&r), &opts);
    (r, rep)
}

#[test]
fn val_analytic_report_of_a_simulated_second_order_run() {
    let (r, rep) = run();
    // Steps: +90 from rest, then -10, then -80. The first two start from
    // rest (1.5 s holds: decay exp(-ζ wn 1.5) = 1e-20), so the closed-form
    // overshoot exp(-πζ/sqrt(1-ζ²)) = 25.38 % holds for each; 0.5 ms sampling
    // misses the peak by < (wd dt/2)² relative.
    let steps = rep.steps.value().expect("steps");
    assert_eq!(steps.len(), 3, "{steps:#?}");
    let os = 100.0 * (-std::f64::consts::PI * ZETA / (1.0 - ZETA * ZETA).sqrt()).exp();
    for s in steps {
        let m = &s.metrics;
        assert!((m.overshoot_pct.get().unwrap() - os).abs() < 0.01, "{m:#?}");
        // Noise 1e-4° on a settled axis: |sse| is the mean of ~300 noise samples.
        assert!(m.steady_state_error_deg.get().unwrap().abs() < 1e-4);
        assert_eq!(s.overshoot_pass, Metric::Value(false), "25 % > 10 %");
        assert_eq!(s.steady_state_error_pass, Metric::Value(true));
    }
    assert_eq!(steps[0].metrics.amplitude_deg, 90.0);
    assert_eq!(steps[0].metrics.t_start_s, 0.5);
    // Rise time: the closed form's 10–90 % crossing times, to 1e-5 s.
    let bis = |lvl: f64| {
        let (mut lo, mut hi) = (0.0, 0.2);
        for _ in 0..100 {
            let m = 0.5 * (lo + hi);
            if second_order_step(WN, ZETA, m) < lvl {
                lo = m
            } else {
                hi = m
            }
        }
        lo
    };
    let rise = bis(0.9) - bis(0.1);
    assert!((steps[0].metrics.rise_time_s.get().unwrap() - rise).abs() < 1e-5);

    // Peak rate and acceleration from the 90° step, via the logged vel: the
    // same as the 450 Hz routine on that slice (the report picks the right
    // segment and channel), and Vmax near the closed form
    // A wn exp(-ζ wn t*), wd t* = atan(sqrt(1-ζ²)/ζ). The 450 Hz grid (h =
    // 2.2 ms) misses the peak by up to h/2, relative ω²h²/8 = 3.5e-3 with
    // ω² = |r''/r| = wn² at the peak, and the boxcar shaves ω²h²/24 = 1.2e-3:
    // 0.5 % in all, and never above the true peak.
    let i0 = (0.5 * FS) as usize;
    let i1 = (2.0 * FS) as usize;
    let direct = peak_rate_and_acc(&r.t[i0..i1], &r.vel[i0..i1], PEAK_RATE_RESAMPLE_HZ).unwrap();
    assert_eq!(rep.peak_rate_deg_s.get().unwrap(), direct.peak_rate_deg_s);
    assert_eq!(rep.peak_acc_deg_s2.get().unwrap(), direct.peak_acc_deg_s2);
    let wd = WN * (1.0 - ZETA * ZETA).sqrt();
    let ts = ((1.0 - ZETA * ZETA).sqrt() / ZETA).atan() / wd;
    let vmax = 90.0 * WN * (-ZETA * WN * ts).exp();
    let got = rep.peak_rate_deg_s.get().unwrap();
    assert!(got <= vmax && got > (1.0 - 5e-3) * vmax, "{got} vs {vmax}");

    // Frequency response: the dwells at 1° (8 points) and 5° (8 points); the
    // main response is the amplitude with most trusted points (tie: the
    // smaller). Each point matches the closed form to 1e-4 (RK4 at 4 kHz,
    // 1e-4° noise over ≥ 11 periods).
    let fr = rep.frequency_response.value().expect("frequency response");
    assert_eq!(fr.estimator, "sine_dwell");
    assert!((fr.amplitude_deg - 1.0).abs() < 1e-6);
    assert_eq!(fr.points.len(), DWELL_F.len());
    let mut gains = vec![];
    for (p, f) in fr.points.iter().zip(DWELL_F) {
        let (g, ph) = second_order_frf(WN, ZETA, f);
        assert!((p.freq_hz - f).abs() < 1e-6 * f);
        assert!((p.gain.get().unwrap() - g).abs() < 1e-4, "{f} Hz");
        assert!((p.phase_deg.get().unwrap() - ph).abs() < 1e-2, "{f} Hz");
        assert!(p.coherence.get().unwrap() > 0.99);
        gains.push(g);
    }
    // Bandwidth: linear interpolation of the same grid's exact gains.
    let k = gains.iter().position(|&g| g < 0.707).unwrap();
    let fb = DWELL_F[k - 1]
        + (gains[k - 1] - 0.707) / (gains[k - 1] - gains[k]) * (DWELL_F[k] - DWELL_F[k - 1]);
    assert!(
        (fr.bandwidth_hz.get().unwrap() - fb).abs() < 1e-3,
        "{:?} vs {fb}",
        fr.bandwidth_hz
    );
    // Every amplitude's response is listed with its Eq. 2 limit: the dwells
    // at 0.25°, 1° and 5°, and the chirp's local rational estimate.
    let amps: Vec<f64> = rep
        .amplitude_dependence
        .iter()
        .map(|a| a.response.amplitude_deg)
        .collect();
    assert_eq!(amps.len(), 4, "{amps:?}");
    assert!(
        (amps[0] - 0.25).abs() < 1e-6
            && (amps[1] - 1.0).abs() < 1e-6
            && (amps[2] - 5.0).abs() < 1e-6
    );
    let chirp = rep
        .amplitude_dependence
        .iter()
        .find(|a| a.response.estimator == "local_rational")
        .unwrap();
    let amax = rep.peak_acc_deg_s2.get().unwrap();
    // The chirp's amplitude is half its peak-to-peak, 2° less the sampled-peak
    // shortfall (< (π 40/2000)²/2 = 2e-3 relative).
    assert!((chirp.response.amplitude_deg - 2.0).abs() < 4e-3);
    let a = chirp.response.amplitude_deg;
    assert!((chirp.eq2_max_bandwidth_hz.get().unwrap() - (amax / a).sqrt() / TWO_PI).abs() < 1e-9);
    // The chirp's local estimate (0.5–40 Hz, 0.025 Hz bins) gives the
    // closed form's bandwidth to BW_TOL_HZ, and no point outside the chirp.
    let fb_exact = {
        let (mut lo, mut hi) = (5.0, 40.0);
        for _ in 0..100 {
            let m = 0.5 * (lo + hi);
            if second_order_frf(WN, ZETA, m).0 > 0.707 {
                lo = m
            } else {
                hi = m
            }
        }
        lo
    };
    let fb_chirp = chirp.response.bandwidth_hz.get().unwrap();
    eprintln!("chirp bandwidth {fb_chirp} Hz, closed form {fb_exact} Hz");
    assert!(
        (fb_chirp - fb_exact).abs() < BW_TOL_HZ,
        "{fb_chirp} vs {fb_exact}"
    );
    for p in &chirp.response.points {
        assert!((0.5..=40.0).contains(&p.freq_hz), "{} Hz", p.freq_hz);
    }
    // Sizing: Vmax ≈ 1850 °/s ≥ 110, Amax ≥ 1.1e4.
    assert!(rep.sizing.value().unwrap().pass);
    // Fig. 24 with α = 0.03: a 25 %-overshoot axis has a resonance peak far
    // above 1.03 below fb/2: fails on gain.
    let spec = rep.closed_loop_spec.value().unwrap();
    assert!(!spec.gain_pass && !spec.pass);
    // Stiction: the 1 Hz dwells at 1° and 0.25° (the only ones ≤ 1 Hz and
    // ≤ 1°) of a linear axis are essentially never stuck: the start-up
    // transient of a dwell is all that can read as stuck.
    let st = rep.stiction.value().unwrap();
    assert_eq!(st.dwells.len(), 2);
    assert!(
        st.stiction_index_pct.get().unwrap() < 0.5,
        "{:?}",
        st.stiction_index_pct
    );
    assert!(!st.inner_loop.is_empty());
    // The readable report prints verdicts.
    let text = rep.to_string();
    assert!(text.contains("FAIL") && text.contains("PASS") && text.contains("bandwidth"));
}

#[test]
fn inv_json_has_the_issue_keys() {
    let (_, rep) = run();
    let js = serde_json::to_value(&rep).unwrap();
    for k in [
        "t_start_s",
        "amplitude_deg",
        "rise_time_s",
        "overshoot_pct",
        "settling_time_s",
        "steady_state_error_deg",
    ] {
        assert!(js["steps"][0].get(k).is_some(), "steps[].{k}");
    }
    let fr = &js["frequency_response"];
    for k in [
        "bandwidth_hz",
        "resonance_peak",
        "resonance_freq_hz",
        "points",
    ] {
        assert!(fr.get(k).is_some(), "frequency_response.{k}");
    }
    for k in ["freq_hz", "gain", "phase_deg", "coherence", "delay_s"] {
        assert!(fr["points"][0][k].is_number(), "points[].{k}");
    }
    for k in ["peak_rate_deg_s", "peak_acc_deg_s2"] {
        assert!(js[k].is_number(), "{k}");
    }
    assert!(js["stiction"].is_object());
    let text = serde_json::to_string(&rep).unwrap();
    assert!(
        !text.contains("null") && !text.contains("NaN"),
        "no silent non-numbers"
    );
}

#[test]
fn inv_missing_and_bad_channels_give_reasons_not_numbers() {
    let (r, _) = run();
    let o = ReportOptions::default();
    // pos missing: every item that needs it says so by name.
    let rep = analyse_run(
        &RunSignals {
            pos: None,
            ..signals(&r)
        },
        &o,
    );
    assert!(rep.steps.reason().unwrap().contains("`pos` is missing"));
    assert!(rep.frequency_response.reason().unwrap().contains("`pos`"));
    assert!(
        !rep.segments.is_empty(),
        "segmentation needs only the demand"
    );
    // No t, no demand, empty, NaN, mismatched, non-uniform: no panic.
    let rep = analyse_run(&RunSignals::default(), &o);
    assert!(rep.steps.reason().unwrap().contains("`t` is missing"));
    let rep = analyse_run(
        &RunSignals {
            demand_pos: None,
            ..signals(&r)
        },
        &o,
    );
    assert!(rep.peak_rate_deg_s.reason().unwrap().contains("demand_pos"));
    let e: Vec<f64> = vec![];
    let rep = analyse_run(
        &RunSignals {
            t: Some(&e),
            demand_pos: Some(&e),
            pos: Some(&e),
            ..Default::default()
        },
        &o,
    );
    assert!(rep.steps.reason().unwrap().contains("empty"));
    let mut pos = r.pos.clone();
    pos[100] = f64::NAN;
    let rep = analyse_run(
        &RunSignals {
            pos: Some(&pos),
            ..signals(&r)
        },
        &o,
    );
    assert!(rep.steps.reason().unwrap().contains("non-finite"));
    let rep = analyse_run(
        &RunSignals {
            vel: Some(&r.vel[..10]),
            ..signals(&r)
        },
        &o,
    );
    assert!(rep.warnings.iter().any(|w| w.contains("`vel` ignored")));
    assert_eq!(
        rep.peak_rate_test.value().unwrap().rate_source,
        "pos",
        "falls back to differentiating pos"
    );
    let mut t = r.t.clone();
    t[50] += 0.4 / FS;
    let rep = analyse_run(
        &RunSignals {
            t: Some(&t),
            ..signals(&r)
        },
        &o,
    );
    assert!(rep.steps.reason().unwrap().contains("not uniform"));
    // A constant demand: no step, no dwell, no sweep — each says so.
    let flat = vec![0.0; r.t.len()];
    let rep = analyse_run(
        &RunSignals {
            demand_pos: Some(&flat),
            ..signals(&r)
        },
        &o,
    );
    assert_eq!(rep.steps.reason(), Some("no step found in demand_pos"));
    assert!(
        rep.frequency_response
            .reason()
            .unwrap()
            .contains("no sine dwell or sweep")
    );
    assert!(rep.peak_rate_deg_s.reason().unwrap().contains("no step"));
    assert!(
        rep.stiction
            .value()
            .unwrap()
            .stiction_index_pct
            .reason()
            .is_some()
    );
    assert!(serde_json::to_string(&rep).is_ok());
}

#[test]
fn inv_inner_loop_test_with_the_outer_loop_open() {
    // Seed Figs. 2–4: demand_pos holds, a 2 Hz sine drives dp_demand; a
    // healthy valve's Δp follows it (coherent), a stuck one's is noise.
    let fs = 2000.0;
    let t = crate::support::time_grid(24_000, fs);
    let hold = vec![0.0; t.len()];
    let dd: Vec<f64> = t
        .iter()
        .map(|&ti| {
            if (1.0..11.0).contains(&ti) {
                3.0 * (TWO_PI * 2.0 * (ti - 1.0)).sin()
            } else {
                0.0
            }
        })
        .collect();
    let mut nz = crate::support::Noise::new(3);
    let good: Vec<f64> = dd.iter().map(|v| 0.9 * v + 0.05 * nz.gauss()).collect();
    let bad: Vec<f64> = nz.vec(t.len(), 1.0);
    for (dp, coherent) in [(&good, true), (&bad, false)] {
        let sig = RunSignals {
            t: Some(&t),
            demand_pos: Some(&hold),
            pos: Some(&hold),
            dp_demand: Some(&dd),
            dp: Some(dp),
            ..Default::default()
        };
        let rep = analyse_run(&sig, &ReportOptions::default());
        let st = rep.stiction.value().unwrap();
        assert_eq!(st.inner_loop.len(), 1, "{:?}", st.inner_loop);
        let d = &st.inner_loop[0];
        assert!(
            (d.freq_hz - 2.0).abs() < 1e-6 && (d.amplitude_bar.get().unwrap() - 3.0).abs() < 1e-3,
            "{d:?}"
        );
        let c = d.coherence.get().unwrap();
        // 20 periods → 4-period segments, 9 averages: the coherence of
        // independent noise has mean ~1/9 and exceeds 0.5 with probability
        // about 0.5^8 = 0.4 % (fixed seed: deterministic).
        if coherent {
            assert!(c > 0.99, "{c}")
        } else {
            assert!(c < 0.5, "{c}")
        }
    }
}

#[test]
fn inv_garbage_runs_never_panic_nor_print_non_numbers() {
    // Random demands and responses of every length from 0 to 3000 samples,
    // random step trains, huge values, constant and single-sample runs:
    // analyse_run returns a report whose JSON holds no null (NaN/inf).
    let mut nz = crate::support::Noise::new(99);
    let o = ReportOptions::default();
    for (case, n) in [0usize, 1, 2, 3, 7, 20, 64, 500, 3000]
        .into_iter()
        .enumerate()
    {
        let t = crate::support::time_grid(n, 1000.0);
        let noise = nz.vec(n, 10.0);
        let steps: Vec<f64> = (0..n).map(|i| ((i / 37) % 5) as f64 * 7.0 - 10.0).collect();
        let huge: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 1e11 } else { -1e11 })
            .collect();
        let flat = vec![1.0; n];
        for (d, y) in [
            (&noise, &steps),
            (&steps, &noise),
            (&steps, &huge),
            (&huge, &flat),
            (&flat, &flat),
            (&steps, &steps),
        ] {
            let sig = RunSignals {
                t: Some(&t),
                demand_pos: Some(d),
                pos: Some(y),
                vel: Some(y),
                dp: Some(d),
                dp_demand: Some(y),
                drive: None,
            };
            let rep = analyse_run(&sig, &o);
            let js = serde_json::to_string(&rep).unwrap();
            assert!(!js.contains("null"), "case {case} (n = {n}): {js}");
            let _ = rep.to_string();
        }
    }
    // Beyond the plausibility bound: a reason, not an overflow.
    let t = crate::support::time_grid(100, 1000.0);
    let big = vec![1e200; 100];
    let rep = analyse_run(
        &RunSignals {
            t: Some(&t),
            demand_pos: Some(&big),
            pos: Some(&big),
            ..Default::default()
        },
        &o,
    );
    assert!(rep.steps.reason().unwrap().contains("implausibly large"));
}

#[test]
fn inv_a_step_too_short_for_its_metrics_is_listed_with_the_reason() {
    // Two steps, the second held for 8 samples only (above the 5 ms
    // min_hold, below the 20 samples a step segment needs).
    let fs = 1000.0;
    let t = crate::support::time_grid(1200, fs);
    let d: Vec<f64> = t
        .iter()
        .map(|&ti| {
            if ti < 0.1 {
                0.0
            } else if ti < 1.0 {
                5.0
            } else if ti < 1.008 {
                6.0
            } else {
                7.0 + 1.0 * (ti - 1.008)
            }
        })
        .collect();
    let o = ReportOptions {
        segment: fmscope_analysis::measures::segment::SegmentOptions {
            min_hold_s: 0.005,
            ..Default::default()
        },
        ..Default::default()
    };
    let rep = analyse_run(
        &RunSignals {
            t: Some(&t),
            demand_pos: Some(&d),
            pos: Some(&d),
            ..Default::default()
        },
        &o,
    );
    let steps = rep.steps.value().unwrap();
    assert_eq!(steps.len(), 2, "{steps:#?}");
    assert!(steps[0].metrics.rise_time_s.value().is_some());
    let short = &steps[1].metrics;
    assert_eq!((short.t_start_s, short.amplitude_deg), (1.0, 1.0));
    assert!(
        short
            .rise_time_s
            .reason()
            .unwrap()
            .contains("needs at least 20 samples"),
        "{short:?}"
    );
    assert!(short.steady_state_error_deg.value().is_none());
}

#[test]
fn val_scipy_report_sweep_frf_matches_scipy_h1() {
    // End to end: the chirp segment the report found, the segment length it
    // chose (4 s), and its H1 points (the `H1` option) must equal scipy's
    // csd/welch H1 and coherence on the same samples (1e-9: FFT rounding
    // only), on the chirp's band.
    let (r, rep) = run_with(Estimator::H1);
    let seg = rep
        .segments
        .iter()
        .find(|s| {
            matches!(
                s.kind,
                fmscope_analysis::measures::segment::SegmentKind::Sweep { .. }
            )
        })
        .expect("chirp found as a sweep");
    let resp = &rep
        .amplitude_dependence
        .iter()
        .find(|a| a.response.estimator == "welch_h1")
        .unwrap()
        .response;
    let (x, y) = (
        &r.demand_pos[seg.start..seg.end],
        &r.pos[seg.start..seg.end],
    );
    let nperseg = (4.0 * FS) as usize;
    let peer = crate::support::run_python(
        "spectra.py",
        &serde_json::json!({"x": x, "y": y, "fs": FS, "nperseg": nperseg, "noverlap": nperseg / 2}),
        &[],
    );
    let f = crate::support::f64s(&peer["f"]);
    let g = crate::support::f64s(&peer["h1_gain"]);
    let c = crate::support::f64s(&peer["coh"]);
    assert!(resp.points.len() > 100, "{}", resp.points.len());
    for p in &resp.points {
        let k = (p.freq_hz * nperseg as f64 / FS).round() as usize;
        assert!((f[k] - p.freq_hz).abs() < 1e-9);
        let coh = p.coherence.get().unwrap();
        assert!(
            (coh - c[k]).abs() < 1e-9,
            "{} Hz coherence {coh} vs {}",
            p.freq_hz,
            c[k]
        );
        if let Some(gain) = p.gain.get() {
            assert!(
                (gain - g[k]).abs() < 1e-9 * g[k].max(1e-3),
                "{} Hz gain {gain} vs {}",
                p.freq_hz,
                g[k]
            );
        } else {
            assert!(c[k] < 0.9, "withheld only below the coherence threshold");
        }
    }
}
