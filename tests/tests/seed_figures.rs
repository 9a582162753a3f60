//! The seed's figures (Vu & Thamm 2011) reproduced on the simulated axis.
//! Each test names the figure; the tolerances say why they are what they are.

use fmscope_plant::Model;
use fmscope_tests::*;

const FS: f64 = 4000.0;

/// Stick-slip of a 1 Hz 0.25° sine after its first second, by the analysis
/// crate's stiction signatures (on the *measured* displacement):
/// (stuck-time fraction, stick episodes, breakaway |demand_vel| [deg/s]).
fn stick_slip(m: &Model) -> (f64, usize, f64) {
    let tr = run(m, "sine 1 0.25", 5.0);
    let t = col(&tr, "t");
    let from = t.partition_point(|&x| x < 1.0);
    let s = fmscope_analysis::measures::stiction::dwell_stiction(
        &t[from..],
        &col(&tr, "demand_pos")[from..],
        &col(&tr, "pos")[from..],
        1.0,
        0.25,
        &fmscope_analysis::measures::stiction::StictionOptions::default(),
    )
    .expect("stiction signatures");
    let v = s
        .breakaway_demand_rate_deg_s
        .value()
        .copied()
        .unwrap_or(0.0);
    (s.stuck_time_fraction, s.stick_episodes, v)
}

/// Fig. 5–8: valve stiction, dither off. The seed's table closed a pressure
/// loop inside the displacement loop (Fig. 1), so `displacement_pressure`.
/// Stuck = |rate| below 10 % of the demanded rate amplitude while the demand
/// moves (above 20 % of it), episodes of at least 5 % of a period (the
/// analysis crate's definition, `analysis/README.md`).
#[test]
fn val_seed_fig05_08_stiction_sticks_at_quarter_degree_not_at_30_deg() {
    let sticky = model(
        "displacement_pressure",
        &["orifice_nonlinearity", "valve_stiction"],
    );
    let clean = model("displacement_pressure", &["orifice_nonlinearity"]);
    // How long each rest lasts depends on where the spool froze, which is
    // sensitive to the exact event times (the noise seed changes them), so
    // average over four seeds.
    let avg = |m: &Model| {
        let runs: Vec<(f64, usize, f64)> = (1..=4)
            .map(|seed| {
                let mut m = m.clone();
                m.sensors.seed = seed;
                stick_slip(&m)
            })
            .collect();
        let k = runs.len() as f64;
        (
            runs.iter().map(|r| r.0).sum::<f64>() / k,
            runs.iter().map(|r| r.1).sum::<usize>() as f64 / k,
            runs.iter().map(|r| r.2).sum::<f64>() / k,
        )
    };
    let (frac, n, v_break) = avg(&sticky);
    let (frac0, n0, _) = avg(&clean);
    eprintln!(
        "fig5-6: sticky valve stuck {:.1} % of the moving-demand time, {n:.2} stick episodes in 4 s, breakaway at |demand_vel| {v_break:.2} deg/s; clean valve stuck {:.1} %, {n0:.2} episodes",
        100.0 * frac,
        100.0 * frac0
    );
    // The stuck time depends on where the spool froze, hence on the noise
    // (it changed when each test of a seed got its own noise sequence; the
    // figures: docs/measurements.md). The seed: no motion below about
    // ±1 deg/s of demanded velocity. The bar is 5 % stuck, against the
    // clean valve's 2 %.
    assert!(frac > 0.05 && frac0 < 0.02, "stuck {frac} vs {frac0}");
    assert!(n >= 2.0 && n0 == 0.0, "{n} vs {n0} episodes");
    assert!(
        (0.7..1.4).contains(&v_break),
        "breakaway demanded velocity {v_break} deg/s"
    );

    // Fig. 7–8: at 30 deg the same sticky axis is sinusoidal.
    let tr = run(&sticky, "sine 1 30", 3.0);
    let i = col(&tr, "t").partition_point(|&x| x < 1.0);
    let c_pos = correlation(&col(&tr, "pos")[i..], &col(&tr, "demand_pos")[i..]);
    let c_vel = correlation(&col(&tr, "vel")[i..], &col(&tr, "demand_vel")[i..]);
    eprintln!("fig7-8: correlation pos {c_pos:.5}, vel {c_vel:.5}");
    assert!(c_pos > 0.995 && c_vel > 0.995, "{c_pos} {c_vel}");
}

/// Fig. 3–4: inner-loop test at 2 Hz, outer loops open: the measured Δp is
/// not coherent with the pressure demand at 0.1 V and coherent at 0.3 V.
#[test]
fn val_seed_fig03_04_inner_loop_coherence_low_at_0v1_high_at_0v3() {
    let m = model(
        "displacement_pressure",
        &["orifice_nonlinearity", "valve_stiction"],
    );
    let coh = |amp: &str| {
        let tr = run(&m, &format!("inner-stiction 2 {amp}"), 8.0);
        fmscope_analysis::measures::stiction::coherence_at(
            col(&tr, "dp_demand"),
            col(&tr, "dp"),
            FS,
            2.0,
        )
        .expect("coherence")
    };
    let (low, high) = (coh("0.1"), coh("0.3"));
    eprintln!("fig3-4: coherence at 2 Hz: {low:.3} at 0.1 V, {high:.3} at 0.3 V");
    // Welch over 2 s segments (4 periods) of 8 s, half overlap: about 7
    // averages, so noise alone gives a coherence near 1/7.
    assert!(low < 0.3, "coherence at 0.1 V {low}");
    assert!(high > 0.9, "coherence at 0.3 V {high}");
}

/// Fig. 29: dither at 350 Hz restores the 1 Hz 0.1° sine despite stiction.
#[test]
fn val_seed_fig29_dither_halves_tracking_error() {
    let mut m = model(
        "displacement_pressure",
        &["orifice_nonlinearity", "valve_stiction"],
    );
    let err = |m: &Model| {
        let tr = run(m, "sine 1 0.1", 4.0);
        rms_diff(col(&tr, "pos"), col(&tr, "demand_pos"), 4000)
    };
    let without = err(&m);
    m.controller.dither_amp_v = 0.2;
    let with = err(&m);
    eprintln!("fig29: rms error {without:.4} deg without dither, {with:.4} deg with");
    assert!(with < 0.5 * without, "{with} vs {without}");
}

const FEEDBACK: [&str; 3] = ["displacement", "displacement_pressure", "pressure_rate"];

/// Fig. 27, 33, 36 and 35: over 10/20/30° steps `pressure_rate` has the
/// smallest spread of overshoot, and on a 1° step the shortest rise and
/// settling of the three feedback structures.
#[test]
fn val_seed_fig27_33_35_36_pressure_rate_is_best() {
    let mut spread = Vec::new();
    let mut one_deg = Vec::new();
    for s in FEEDBACK {
        let m = model(s, &["orifice_nonlinearity"]);
        let os: Vec<f64> = [10, 20, 30]
            .iter()
            .map(|a| step_info(&run(&m, &format!("step {a}"), 1.5), 0.1).1)
            .collect();
        let sp = os.iter().cloned().fold(f64::MIN, f64::max)
            - os.iter().cloned().fold(f64::MAX, f64::min);
        let (rise, _, settle) = step_info(&run(&m, "step 1", 1.5), 0.1);
        eprintln!(
            "{s:22} overshoot 10/20/30 deg {os:.2?} % (spread {sp:.3}); 1 deg: rise {rise:.4} s settle {settle:.4} s"
        );
        spread.push(sp);
        one_deg.push((rise, settle));
    }
    assert!(spread[2] < spread[0] && spread[2] < spread[1], "{spread:?}");
    assert!(
        one_deg[2].0 < one_deg[0].0 && one_deg[2].0 < one_deg[1].0,
        "{one_deg:?}"
    );
    assert!(
        one_deg[2].1 < one_deg[0].1 && one_deg[2].1 < one_deg[1].1,
        "{one_deg:?}"
    );
}

/// Fig. 26 vs 32: a heavier load changes the `displacement` step response
/// more than the `displacement_pressure` one.
#[test]
fn val_seed_fig26_32_heavier_load_hurts_displacement_more() {
    let change = |s: &str| {
        let light = model(s, &["orifice_nonlinearity"]);
        let mut heavy = light.clone();
        heavy.load.inertia_kg_m2 *= 2.0;
        let (r1, o1, s1) = step_info(&run(&light, "step 1", 1.5), 0.1);
        let (r2, o2, s2) = step_info(&run(&heavy, "step 1", 1.5), 0.1);
        // Relative change of rise and settling, absolute of overshoot [%-points].
        let c = ((r2 - r1) / r1).abs() + ((s2 - s1) / s1).abs() + (o2 - o1).abs() / 10.0;
        eprintln!(
            "{s}: rise {r1:.4}->{r2:.4} s, overshoot {o1:.2}->{o2:.2} %, settle {s1:.4}->{s2:.4} s, change {c:.3}"
        );
        c
    };
    let (d, dp) = (change("displacement"), change("displacement_pressure"));
    assert!(
        d > 2.0 * dp,
        "displacement {d} vs displacement_pressure {dp}"
    );
}

/// Fig. 38: rate feed-forward rises faster, and overshoot grows with its gain.
#[test]
fn val_seed_fig38_feedforward_faster_and_overshoot_grows_with_gain() {
    let base = step_info(
        &run(
            &model("pressure_rate", &["orifice_nonlinearity"]),
            "step 1",
            1.5,
        ),
        0.1,
    );
    let mut m = model("pressure_rate_ff", &["orifice_nonlinearity"]);
    let ff = step_info(&run(&m, "step 1", 1.5), 0.1);
    eprintln!(
        "fig38: rise {:.4} s without ff, {:.4} s with the default ff",
        base.0, ff.0
    );
    assert!(ff.0 < base.0);
    let mut last = -1.0;
    for k in [1.0, 2.0, 4.0, 8.0] {
        if let fmscope_plant::Structure::PressureRateFf { kff, .. } = &mut m.controller.structure {
            *kff = k;
        }
        let (_, os, _) = step_info(&run(&m, "step 1", 1.5), 0.1);
        eprintln!("fig38: kff {k}: overshoot {os:.2} %");
        assert!(os > last, "overshoot {os} at kff {k} not above {last}");
        last = os;
    }
    // At the highest gain the response is far outside the seed's 10 % limit.
    assert!(last > 50.0, "{last}");
}

/// Fig. 11: with the orifice law the closed-loop gain and phase at a fixed
/// frequency depend on the excitation amplitude; with a linear valve not.
#[test]
fn val_seed_fig11_orifice_makes_response_amplitude_dependent() {
    let dwell = |m: &Model, amp: f64| {
        let tr = run(m, &format!("sine 8 {amp}"), 1.5);
        let t = col(&tr, "t");
        let i = t.partition_point(|&x| x < 0.5);
        let p = fmscope_analysis::measures::sine::dwell_response(
            &t[i..],
            &col(&tr, "demand_pos")[i..],
            &col(&tr, "pos")[i..],
            8.0,
        )
        .unwrap();
        (p.gain, p.phase_deg)
    };
    let nonlinear = model("displacement", &["orifice_nonlinearity"]);
    let linear = model("displacement", &[]);
    let (g1, p1) = dwell(&nonlinear, 1.0);
    let (g2, p2) = dwell(&nonlinear, 10.0);
    let (l1, q1) = dwell(&linear, 1.0);
    let (l2, q2) = dwell(&linear, 10.0);
    eprintln!(
        "fig11 orifice: gain {g1:.4}->{g2:.4}, phase {p1:.2}->{p2:.2} deg; linear: {l1:.4}->{l2:.4}, {q1:.2}->{q2:.2}"
    );
    // The linear valve: amplitude-independent up to quantisation/noise
    // (1e-5 deg on a 1 deg sine): 0.1 % in gain, 0.1 deg in phase.
    assert!((l2 - l1).abs() < 1e-3 * l1 && (q2 - q1).abs() < 0.1);
    // The orifice law: a change at least ten times that.
    assert!((g2 - g1).abs() > 1e-2 * g1 || (p2 - p1).abs() > 1.0);
}

/// Seed 4.1, Eq. 2: where the axis is acceleration-limited its closed-loop
/// bandwidth falls with the excitation amplitude as (1/2π)·sqrt(Amax/a).
/// The command limiter sets the acceleration limit here (20 000 deg/s²,
/// so that the axis' own ~29 Hz bandwidth and its 500 deg/s rate limit do
/// not bind first); Amax is measured on a 90° step with the limiter on,
/// rate resampled at 450 Hz as the seed does.
#[test]
fn val_seed_eq2_bandwidth_falls_with_amplitude_when_acceleration_limited() {
    use fmscope_analysis::measures::frf::{bandwidth_hz, eq2_max_bandwidth_hz};
    use fmscope_analysis::measures::rate::peak_rate_and_acc;
    let mut m = model("pressure_rate", &["orifice_nonlinearity"]);
    m.limiter.acc_limit_deg_s2 = 20_000.0;
    let step = run(&m, "step 90", 1.5);
    let amax = peak_rate_and_acc(col(&step, "t"), col(&step, "vel"), 450.0)
        .unwrap()
        .peak_acc_deg_s2;
    // The 450 Hz resampling averages the acceleration edges: within 5 % of the limit.
    assert!((amax - 20_000.0).abs() < 0.05 * 20_000.0, "Amax {amax}");
    let mut measured = Vec::new();
    for amp in [1.0, 2.0, 4.0] {
        let freqs: Vec<f64> = (4..=40).map(|f| f as f64).collect();
        let gains: Vec<f64> = freqs
            .iter()
            .map(|&f| {
                let settle = 0.3;
                let tr = run(&m, &format!("sine {f} {amp}"), settle + 8.0 / f);
                let t = col(&tr, "t");
                let i = t.partition_point(|&x| x < settle);
                fmscope_analysis::measures::sine::dwell_response(
                    &t[i..],
                    &col(&tr, "demand_pos")[i..],
                    &col(&tr, "pos")[i..],
                    f,
                )
                .unwrap()
                .gain
            })
            .collect();
        let fb = bandwidth_hz(&freqs, &gains).unwrap();
        let bound = eq2_max_bandwidth_hz(amax, amp).unwrap();
        eprintln!(
            "Eq. 2: amplitude {amp} deg: bandwidth {fb:.2} Hz, Eq. 2 {bound:.2} Hz, ratio {:.3}",
            fb / bound
        );
        // Eq. 2 assumes the full amplitude a at the bandwidth; there the
        // output is only 0.707·a, and a limited acceleration can be a square
        // wave whose fundamental is 4/π larger. So an acceleration-limited
        // axis sits between 1/sqrt(0.707) = 1.19 and sqrt(4/(0.707π)) = 1.34
        // times Eq. 2 (less if its own dynamics also cost gain).
        assert!(fb > 0.9 * bound && fb < 1.34 * bound, "{fb} vs {bound}");
        measured.push(fb / bound);
    }
    // "As Eq. 2 predicts": fb ∝ a^(−1/2). The exponent over 1–4° comes out
    // a little flatter (the axis' own dynamics cost a little gain at 1°,
    // less at 4°; docs/measurements.md).
    let exponent = ((measured[2] * eq2_max_bandwidth_hz(amax, 4.0).unwrap())
        / (measured[0] * eq2_max_bandwidth_hz(amax, 1.0).unwrap()))
    .ln()
        / 4f64.ln();
    eprintln!("Eq. 2: bandwidth ∝ a^{exponent:.3} (Eq. 2: a^-0.5)");
    assert!((-0.55..-0.40).contains(&exponent), "{exponent}");
}
