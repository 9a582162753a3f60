//! The model fitted subsystem by subsystem to logs of the
//! simulated axis comes back to the parameters that made the logs.

use fmscope_analysis::checking::fit::{RunData, Subsystem, predict};
use fmscope_plant::FreeParam;
use fmscope_tests::*;

/// The table with a 0.02/0.012 Karnopp stiction and the suite's fitting
/// runs of it (`hidden_effect_case`), made once for the three tests of its
/// costs below.
fn sticky_valve_fit_runs() -> (fmscope_plant::Model, Vec<RunData>) {
    static MADE: std::sync::LazyLock<(fmscope_plant::Model, Vec<RunData>)> =
        std::sync::LazyLock::new(|| {
            let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
                .with_params(&[
                    ("effects.valve_stiction.static_frac", 0.02),
                    ("effects.valve_stiction.coulomb_frac", 0.012),
                ])
                .unwrap();
            let (_, fit_runs, _) = hidden_effect_case(&truth, Some("valve_stiction"));
            (truth, fit_runs)
        });
    MADE.clone()
}

fn free(path: &str, min: f64, max: f64) -> FreeParam {
    FreeParam {
        path: path.into(),
        min,
        max,
    }
}

#[test]
fn val_fit_recovers_the_parameters_of_the_simulated_axis() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let runs = standard_runs(&truth);
    // The start: every free parameter off by 20-40 %.
    let mut start = truth
        .with_params(&[
            ("valve.rated_flow_lpm", 30.0),
            ("actuator.bulk_modulus_pa", 0.8e9),
            ("valve.kc_m3_per_s_pa", 4e-12),
            ("load.inertia_kg_m2", 1.4),
            ("load.viscous_n_m_s_per_rad", 20.0),
            ("controller.structure.kp_per_s", 300.0),
            ("controller.structure.kr_bar_per_deg_s", 0.4),
            ("controller.structure.kpp_v_per_bar", 0.02),
        ])
        .unwrap();
    start.fit.free = vec![
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("valve.kc_m3_per_s_pa", 0.0, 2e-11),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("load.viscous_n_m_s_per_rad", 0.0, 200.0),
        free("controller.structure.kp_per_s", 10.0, 2000.0),
        free("controller.structure.kr_bar_per_deg_s", 0.01, 10.0),
        free("controller.structure.kpp_v_per_bar", 0.001, 0.2),
    ];
    let mut m = start.clone();
    for sub in [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load] {
        let (fitted, res) = fit(&m, sub, &runs).unwrap();
        eprintln!(
            "{}: cost {:.3e} -> {:.3e} in {} iterations, {:.2} s; {:?}",
            sub.name(),
            res.cost_start,
            res.cost_end,
            res.iterations,
            res.seconds,
            res.warnings
        );
        for p in &res.params {
            let t = truth.param(&p.path).unwrap();
            eprintln!(
                "  {:40} start {:.4e} fitted {:.4e} ± {:.1e} truth {:.4e} ({:+.3} %)",
                p.path,
                p.start,
                p.value,
                p.std_error,
                t,
                100.0 * (p.value - t) / t
            );
        }
        m = fitted;
    }
    for (path, tol) in [
        ("controller.structure.kp_per_s", 1e-6),
        ("controller.structure.kr_bar_per_deg_s", 1e-6),
        ("controller.structure.kpp_v_per_bar", 1e-6),
        ("valve.rated_flow_lpm", 0.02),
        ("actuator.bulk_modulus_pa", 0.05),
        ("load.inertia_kg_m2", 0.02),
        ("load.viscous_n_m_s_per_rad", 0.1),
    ] {
        let (got, want) = (m.param(path).unwrap(), truth.param(path).unwrap());
        assert!(((got - want) / want).abs() < tol, "{path}: {got} vs {want}");
    }
}

/// The whole loop (demand → pos and dp) replays the demand through the
/// fitted model: the inertia comes back from closed-loop logs alone.
#[test]
fn val_fit_loop_recovers_inertia_from_closed_loop_logs() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let runs: Vec<_> = [("step 10", 1.0), ("chirp 1 40 1 4", 4.0)]
        .iter()
        .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
        .collect();
    let mut start = truth.with_param("load.inertia_kg_m2", 1.5).unwrap();
    start.fit.free = vec![free("load.inertia_kg_m2", 0.2, 5.0)];
    start.sensors.seed = 7; // the model's noise is not the log's
    let (fitted, res) = fit(&start, Subsystem::Loop, &runs).unwrap();
    let j = fitted.param("load.inertia_kg_m2").unwrap();
    eprintln!(
        "loop: J {j:.4} (truth 1), cost {:.3e} -> {:.3e}, {} iterations, {:.2} s",
        res.cost_start, res.cost_end, res.iterations, res.seconds
    );
    // Same model form as the data; only the noise realisation differs: 0.5 %.
    assert!((j - 1.0).abs() < 5e-3, "{j}");
    // The prediction of the fitted loop follows the logs.
    let p = predict(&fitted, Subsystem::Loop, &runs[1]).unwrap();
    assert_eq!(p[0].signal, "pos");
    let err = rms_diff(&p[0].predicted, &p[0].measured, 0);
    assert!(err < 1e-3, "pos rms {err} deg");
}

/// The loop is replayed from the logged limiter output when the log has
/// it: a model whose limiter differs from the table's (here a velocity
/// limit of 20 °/s against the table's 500, which a 30° step reaches)
/// predicts the same `pos` as the table's own model, and only a log
/// without the command columns is replayed through the model's limiter
/// (and then shows the difference).
#[test]
fn val_loop_replays_the_logged_command_not_the_models_limiter() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let logged = run_data("step 30", &run(&truth, "step 30", 1.0));
    let mut other = truth.clone();
    other.limiter.vel_limit_deg_s = 20.0;
    let pos = |m: &fmscope_plant::Model, r: &RunData| {
        predict(m, Subsystem::Loop, r).unwrap()[0].predicted.clone()
    };
    // The same model on the same logged command: equal to rounding.
    let same = rms_diff(&pos(&other, &logged), &pos(&truth, &logged), 0);
    assert!(same < 1e-9, "{same} deg");
    // Its input (what the residual's correlation is taken against) is
    // the command it was replayed from, not the demand, which the
    // table's limiter shaped into that command.
    let input = &predict(&truth, Subsystem::Loop, &logged).unwrap()[0].input;
    assert_eq!(input, &logged.signals["command_pos"]);
    assert_ne!(input, &logged.signals["demand_pos"]);
    let mut demand_only = logged.clone();
    for c in ["command_pos", "command_vel", "command_acc"] {
        demand_only.signals.remove(c);
    }
    // Through the model's limiter: the truth's replays its own log (its
    // noise aside: < 0.01°), the slow limiter lags the 30° step by
    // degrees.
    let own = rms_diff(&pos(&truth, &demand_only), &logged.signals["pos"], 0);
    let slow = rms_diff(&pos(&other, &demand_only), &logged.signals["pos"], 0);
    assert!(own < 1e-2, "{own} deg");
    assert!(slow > 1.0, "{slow} deg");
}

/// A run without the signals a subsystem needs is skipped with the signal
/// named; a subsystem with no usable run is an error naming what is missing.
#[test]
fn fit_skips_runs_without_the_signals_and_names_them() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let mut a = run_data("with dp", &run(&truth, "step 5", 0.5));
    let mut b = a.clone();
    b.name = "without dp".into();
    b.signals.remove("dp");
    let mut start = truth.clone();
    start.fit.free = vec![free("load.inertia_kg_m2", 0.2, 5.0)];
    let (_, res) = fit(&start, Subsystem::Load, &[a.clone(), b.clone()]).unwrap();
    assert_eq!(res.runs, ["with dp"]);
    assert_eq!(res.skipped[0].0, "without dp");
    assert!(res.skipped[0].1.contains("`dp`"));
    a.signals.remove("dp");
    let e = fit(&start, Subsystem::Load, &[a, b])
        .unwrap_err()
        .to_string();
    assert!(e.contains("load") && e.contains("dp"), "{e}");
    // Bounds that exclude the start value are refused by the model itself.
    let mut bad = truth.clone();
    bad.fit.free = vec![free("load.inertia_kg_m2", 2.0, 5.0)];
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("load.inertia_kg_m2") && e.contains("bounds"),
        "{e}"
    );
}

/// Validation on held-out runs: after fitting on part of the standard test
/// set, every subsystem reproduces runs it has not seen to ≥ 95 %.
/// Fit % is capped by the sensors: 100·(1 − σ_noise/σ_signal), so the
/// held-out runs are the well-excited ones (Δp noise 0.2 bar against
/// several bar of signal); a 1° 5 Hz dwell with ~1.5 bar of Δp could reach
/// only ~88 % for the valve.
#[test]
fn val_fit_validates_at_95_percent_on_held_out_runs() {
    use fmscope_analysis::checking::model_check::check_model;
    use fmscope_analysis::checking::validate::ValidateOptions;
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let fit_runs: Vec<_> = [
        ("step 1", 1.5),
        ("step 10", 1.5),
        ("chirp 0.5 60 1 15", 15.0),
        ("inner-stiction 2 0.3", 8.0),
    ]
    .iter()
    .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
    .collect();
    let mut start = truth
        .with_params(&[
            ("valve.rated_flow_lpm", 30.0),
            ("load.inertia_kg_m2", 1.4),
            ("controller.structure.kp_per_s", 300.0),
        ])
        .unwrap();
    start.fit.free = vec![
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("load.inertia_kg_m2", 0.2, 5.0),
        free("controller.structure.kp_per_s", 10.0, 2000.0),
    ];
    let mut m = start;
    for sub in [Subsystem::Compensator, Subsystem::Valve, Subsystem::Load] {
        m = fit(&m, sub, &fit_runs).unwrap().0;
    }
    m.fit.fitted_on = fit_runs.iter().map(|r| r.name.clone()).collect();
    let mut held = vec![run_data(
        "multisine 1 40 2 4",
        &run(&truth, "multisine 1 40 2 4", 4.0),
    )];
    held.push(run_data("step 20", &run(&truth, "step 20", 1.5)));
    held.push(run_data("step 30", &run(&truth, "step 30", 1.5)));
    held.push(fit_runs[0].clone()); // one fitted-on run: must be marked, not pooled
    let report = check_model(&m, &held, &[], &ValidateOptions::default()).unwrap();
    for s in &report.subsystems {
        let fit = *s.fit_pct.value().unwrap();
        eprintln!("held out: {} fit {fit:.2} % (rms {:.4})", s.name, s.rms);
        assert!(s.held_out);
        assert!(fit >= 95.0, "{}: {fit}", s.name);
        assert!(s.runs.iter().any(|r| r.fitted_on && r.run == "step 1"));
    }
}

/// Logs with one effect more than the model (valve stiction in the data,
/// not in the model): the valve subsystem is the one that fails, and it
/// fails at small openings of its spool command (the null region), where
/// a sticking spool's flow error weighs most in Δp; the compensator stays
/// exact and the load, driven by the measured Δp, does not see it. The
/// control: the same fit on clean data leaves a residual spread evenly
/// over the regimes.
///
/// Each regime's excess is read against what its time explains in each
/// run (`PooledRegime::expected_share`): pooled over the runs' samples
/// instead, a run with a large residual lent its own layout of regimes to
/// the pool, and `other` led, narrowly (for a while ignored as a known
/// failure). The figures: `cargo run --release -p fmscope-tests --example
/// regime_probe` (docs/measurements.md). The sticking valve's loop hunts
/// (it turns far more often in the 1 Hz sine than the clean valve's); the
/// ±20 ms command-reversal windows, each side now at most a quarter of the
/// gap to the next turn (`ValidateOptions::reversal_window_gap_frac`),
/// cover part of the time and hold less than their share. Before that cap
/// the windows covered more and `other` came within a hair of the null
/// region, the size of the shift that once flipped them with another noise
/// stream; now it trails well behind. Clean: `other` stays small. The 0.04
/// and 0.02 bars date from before either change. The independent
/// generator's stictions are the firmer check
/// (`val_indep_valve_regimes_locate_the_stictions_and_not_the_controls`).
#[test]
fn val_validation_locates_a_missing_valve_stiction() {
    use fmscope_analysis::checking::model_check::{ModelCheck, check_model};
    use fmscope_analysis::checking::validate::ValidateOptions;
    let check = |effects: &[&str]| -> ModelCheck {
        let (m, runs) = valve_regime_case(effects);
        check_model(
            &m,
            &runs,
            &[Subsystem::Compensator, Subsystem::Valve, Subsystem::Load],
            &ValidateOptions::default(),
        )
        .unwrap()
    };
    let sticky = check(&["orifice_nonlinearity", "valve_stiction"]);
    let clean = check(&["orifice_nonlinearity"]);
    let fit = |r: &ModelCheck, i: usize| *r.subsystems[i].fit_pct.value().unwrap();
    for (label, r) in [("sticky", &sticky), ("clean", &clean)] {
        eprintln!(
            "{label}: compensator {:.2} %, valve {:.2} %, load {:.2} %",
            fit(r, 0),
            fit(r, 1),
            fit(r, 2)
        );
        for w in r.subsystems[1].worst_regimes.iter().take(2) {
            eprintln!(
                "   valve {:22} energy {:.3} expected {:.3} (time {:.3}) excess {:+.3}",
                w.regime, w.energy_share, w.expected_share, w.time_share, w.excess_share
            );
        }
    }
    // The valve's clean fit is capped by 0.2 bar of Δp noise on these
    // small dwells (the fits: docs/measurements.md).
    assert!(fit(&sticky, 0) > 99.9 && fit(&clean, 0) > 99.9);
    assert!(
        fit(&sticky, 1) < 0.0 && fit(&clean, 1) > 80.0,
        "{} {}",
        fit(&sticky, 1),
        fit(&clean, 1)
    );
    assert!(fit(&sticky, 2) > 90.0, "load {}", fit(&sticky, 2));
    // Where, in the valve's own terms: the spool command's reversals or its
    // null region, where a sticking spool holds, hold 4 %-points more
    // residual energy than their time explains; clean, no regime holds
    // more than 2.
    let worst = sticky.subsystems[1]
        .worst_regimes
        .iter()
        .max_by(|a, b| a.excess_share.total_cmp(&b.excess_share))
        .unwrap();
    assert!(
        ["command_reversal", "null_region"].contains(&worst.regime),
        "{worst:?}"
    );
    assert!(worst.excess_share > 0.04, "{worst:?}");
    assert!(
        clean.subsystems[1].worst_regimes[0].excess_share < 0.02,
        "{:?}",
        clean.subsystems[1].worst_regimes[0]
    );
}

/// Coupled bounds: the Coulomb level may never exceed the breakaway level.
/// A step or a Jacobian probe that would break that is refused, not fatal,
/// and the friction levels come back from the load subsystem.
#[test]
fn val_fit_load_friction_levels_across_an_invalid_region() {
    let truth = model("pressure_rate", &["orifice_nonlinearity", "load_friction"]);
    let runs: Vec<_> = [("sine 1 5", 3.0), ("sine 2 3", 3.0), ("step 10", 1.5)]
        .iter()
        .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
        .collect();
    let mut start = truth
        .with_params(&[
            ("effects.load_friction.coulomb_n_m", 10.0),
            ("effects.load_friction.static_n_m", 10.5),
        ])
        .unwrap();
    start.fit.free = vec![
        free("effects.load_friction.coulomb_n_m", 0.0, 100.0),
        free("effects.load_friction.static_n_m", 0.0, 150.0),
    ];
    let (m, res) = fit(&start, Subsystem::Load, &runs).unwrap();
    let (tc, ts) = (
        m.param("effects.load_friction.coulomb_n_m").unwrap(),
        m.param("effects.load_friction.static_n_m").unwrap(),
    );
    eprintln!(
        "friction: Tc {tc:.3} (20), Ts {ts:.3} (30), {} iterations, warnings {:?}",
        res.iterations, res.warnings
    );
    // Tc shapes every sliding sample: 2 %. Ts acts only at the breakaways: 10 %.
    assert!((tc - 20.0).abs() < 0.4, "{tc}");
    assert!((ts - 30.0).abs() < 3.0, "{ts}");
}

/// The compensator's exact least squares inverts every structure's law, with
/// dither on the drive, saturation (the 90° step), the displacement_pressure
/// integrator clamping, and gain scheduling.
#[test]
fn val_compensator_gains_exact_for_every_structure() {
    let cases: [(&str, bool); 5] = [
        ("displacement", false),
        ("displacement", true),
        ("displacement_pressure", false),
        ("pressure_rate", false),
        ("pressure_rate_ff", false),
    ];
    for (structure, scheduled) in cases {
        let mut truth = model(structure, &["orifice_nonlinearity"]);
        truth.controller.dither_amp_v = 0.1;
        if let fmscope_plant::Structure::Displacement {
            gain_scheduling, ..
        } = &mut truth.controller.structure
        {
            *gain_scheduling = scheduled;
        }
        let runs: Vec<_> = [
            ("peak-rate", 1.0),
            ("step 10", 1.0),
            ("chirp 1 30 1 3", 3.0),
        ]
        .iter()
        .map(|(t, d)| run_data(t, &run(&truth, t, *d)))
        .collect();
        let paths: Vec<String> = {
            let v: toml::Value = toml::Value::try_from(truth.controller.structure).unwrap();
            v.as_table()
                .unwrap()
                .iter()
                .filter(|(_, x)| x.is_float())
                .map(|(k, _)| format!("controller.structure.{k}"))
                .collect()
        };
        let mut start = truth.clone();
        for p in &paths {
            let v = truth.param(p).unwrap();
            start = start.with_param(p, v * 0.7).unwrap();
        }
        start.fit.free = paths
            .iter()
            .map(|p| {
                let v = truth.param(p).unwrap().abs();
                free(p, 0.0, (v * 3.0).max(1e-3))
            })
            .collect();
        let (m, res) = fit(&start, Subsystem::Compensator, &runs).unwrap();
        for p in &paths {
            let (got, want) = (m.param(p).unwrap(), truth.param(p).unwrap());
            let tol = 1e-6 * want.abs().max(1e-9);
            assert!(
                (got - want).abs() <= tol,
                "{structure} (scheduled {scheduled}): {p} {got} vs {want}; {:?}",
                res.warnings
            );
        }
        let p = predict(&m, Subsystem::Compensator, &runs[0]).unwrap();
        let drive = p.iter().find(|x| x.signal == "drive").unwrap();
        let worst = drive
            .predicted
            .iter()
            .zip(&drive.measured)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{structure}: drive off by {worst} V");
    }
}

/// Inner-loop tests alone (outer loops open) fit the pressure law; an outer
/// gain marked free then is refused with the reason.
#[test]
fn val_compensator_pressure_law_from_inner_loop_tests_alone() {
    let truth = model("displacement_pressure", &["orifice_nonlinearity"]);
    let runs = vec![run_data(
        "inner-stiction 2 0.3",
        &run(&truth, "inner-stiction 2 0.3", 4.0),
    )];
    let mut start = truth
        .with_params(&[
            ("controller.structure.kpp_v_per_bar", 0.01),
            ("controller.structure.ki_v_per_bar_s", 0.1),
        ])
        .unwrap();
    start.fit.free = vec![
        free("controller.structure.kpp_v_per_bar", 0.0, 0.1),
        free("controller.structure.ki_v_per_bar_s", 0.0, 2.0),
    ];
    let (m, _) = fit(&start, Subsystem::Compensator, &runs).unwrap();
    for p in [
        "controller.structure.kpp_v_per_bar",
        "controller.structure.ki_v_per_bar_s",
    ] {
        let (got, want) = (m.param(p).unwrap(), truth.param(p).unwrap());
        assert!((got - want).abs() < 1e-6 * want, "{p}: {got} vs {want}");
    }
    start
        .fit
        .free
        .push(free("controller.structure.kp_bar_per_deg", 0.0, 500.0));
    let e = fit(&start, Subsystem::Compensator, &runs)
        .unwrap_err()
        .to_string();
    assert!(e.contains("inner-loop tests alone"), "{e}");
}

/// The cost a valve stiction is fitted with (`Shooting::STICK_SLIP`: Δp
/// and spool restarted from the measurement every 2.5 ms) is a bowl around
/// the table's stick-slip levels, where the 50 ms cost every other fit uses
/// is a needle. Logs of the hidden-effect suite's table with a 0.02/0.012
/// Karnopp stiction (its fitting runs), every other parameter the table's:
/// - STICK_SLIP: the breakaway 1 % off either way costs within 1.5× the
///   table's own, and the least cost of a scan from −10 % to +10 % in 1 %
///   steps lies within 2 % of the table's breakaway;
/// - the 50 ms cost: +1 % costs over 100× the table's own, the reason a
///   fit on it stopped wherever it started (the figures:
///   docs/measurements.md).
#[test]
fn val_the_stick_slip_cost_is_a_bowl_around_the_tables_levels() {
    use fmscope_analysis::checking::fit::{Shooting, subsystem_cost_restarted};
    let path = "effects.valve_stiction.static_frac";
    let (truth, fit_runs) = sticky_valve_fit_runs();
    let cost = |k: i32, s: Shooting| {
        let m = truth
            .with_params(&[(path, 0.02 * (1.0 + 0.01 * k as f64))])
            .unwrap();
        subsystem_cost_restarted(&m, Subsystem::Valve, &fit_runs, s).unwrap()
    };
    let own = cost(0, Shooting::STICK_SLIP);
    let (lo, hi) = (
        cost(-1, Shooting::STICK_SLIP),
        cost(1, Shooting::STICK_SLIP),
    );
    eprintln!(
        "stick-slip cost: −1 % {:.2}×, +1 % {:.2}× the table's",
        lo / own,
        hi / own
    );
    assert!(lo < 1.5 * own && hi < 1.5 * own, "{lo} {own} {hi}");
    let best = (-10..=10)
        .min_by(|&a, &b| cost(a, Shooting::STICK_SLIP).total_cmp(&cost(b, Shooting::STICK_SLIP)))
        .unwrap();
    eprintln!("least stick-slip cost at {best:+} %");
    assert!(best.abs() <= 2, "{best}");
    let needle = cost(1, Shooting::STANDARD) / cost(0, Shooting::STANDARD);
    eprintln!("50 ms cost: +1 % {needle:.0}× the table's");
    assert!(needle > 100.0, "{needle}");
}

/// The polish onto the standard measure's needle: from the table's
/// stiction levels put 0.8 % (breakaway) and 0.6 % (sliding) off, about
/// where the stick-slip bowl's least lies, everything else at the table's,
/// `polish_stiction_levels` lands within 0.3 % of both levels (three
/// scan steps; the needle is about 0.1 % wide) and at a standard cost
/// within 1.5× the table's own (at the start it is over 5×); with the
/// stiction levels not free it changes nothing.
#[test]
fn val_stiction_levels_are_polished_onto_the_standard_needle() {
    use fmscope_analysis::checking::fit::subsystem_cost;
    use fmscope_analysis::checking::search::polish_stiction_levels;
    let (ls, lc) = (
        "effects.valve_stiction.static_frac",
        "effects.valve_stiction.coulomb_frac",
    );
    let (truth, fit_runs) = sticky_valve_fit_runs();
    let own = subsystem_cost(&truth, Subsystem::Valve, &fit_runs).unwrap();
    let mut off = truth
        .with_params(&[(ls, 0.02 * 1.008), (lc, 0.012 * 0.994)])
        .unwrap();
    let before = subsystem_cost(&off, Subsystem::Valve, &fit_runs).unwrap();
    // Not free: left as it is.
    let (same, c) = polish_stiction_levels(&off, &fit_runs).unwrap();
    assert_eq!(same.param(ls).unwrap(), off.param(ls).unwrap());
    assert_eq!(c, before);
    off.fit.free = vec![free(ls, 0.0, 0.1), free(lc, 0.0, 0.1)];
    let (p, after) = polish_stiction_levels(&off, &fit_runs).unwrap();
    let (dl, dc) = (
        p.param(ls).unwrap() / 0.02 - 1.0,
        p.param(lc).unwrap() / 0.012 - 1.0,
    );
    eprintln!(
        "start {:.2}× the table's cost, polished {:.2}×; levels {:+.2} %, {:+.2} %",
        before / own,
        after / own,
        100.0 * dl,
        100.0 * dc
    );
    assert!(before > 5.0 * own, "{before} {own}");
    assert!(after < 1.5 * own, "{after} {own}");
    assert!(dl.abs() < 0.003 && dc.abs() < 0.003, "{dl} {dc}");
}

/// The fit's Jacobian, whose columns are costed two at a time (the valve
/// simulations of each pair side by side), is the one costed column by
/// column: a valve fit of four parameters (two pairs) and one of three
/// (a pair and one alone) end on the same parameters and cost, bit for
/// bit, as `least_squares` on the plain residual; in the second round the
/// Coulomb level starts at the breakaway level, so its first probe (up)
/// is an invalid model and the column goes on alone to the probe down.
#[test]
fn inv_a_fit_with_paired_jacobian_columns_is_the_serial_fit() {
    use fmscope_analysis::checking::fit::{
        FitOptions, Shooting, fit_subsystem, least_squares, subsystem_residual,
    };
    let (truth, fit_runs) = sticky_valve_fit_runs();
    let mut start = truth
        .with_params(&[
            ("valve.rated_flow_lpm", 36.0),
            ("actuator.bulk_modulus_pa", 1.4e9),
            ("effects.valve_stiction.static_frac", 0.015),
            ("effects.valve_stiction.coulomb_frac", 0.01),
        ])
        .unwrap();
    let all = [
        free("valve.rated_flow_lpm", 10.0, 100.0),
        free("actuator.bulk_modulus_pa", 0.3e9, 3e9),
        free("effects.valve_stiction.static_frac", 0.0, 0.1),
        free("effects.valve_stiction.coulomb_frac", 0.0, 0.1),
    ];
    for (n_free, coulomb) in [(4, 0.01), (3, 0.01), (4, 0.015)] {
        start = start
            .with_params(&[("effects.valve_stiction.coulomb_frac", coulomb)])
            .unwrap();
        start.fit.free = all[..n_free].to_vec();
        // At the breakaway level, the Coulomb level's probe up (1e-4 of
        // its span) is an invalid model.
        let probe_up =
            start.with_params(&[("effects.valve_stiction.coulomb_frac", coulomb + 1e-5)]);
        assert_eq!(probe_up.is_err(), coulomb == 0.015, "{coulomb}");
        let opts = FitOptions {
            max_iterations: 4,
            ..Default::default()
        };
        let (_, paired) =
            fit_subsystem(&start, Subsystem::Valve, &fit_runs, &opts, &mut |_| {}).unwrap();
        let residual = |m: &fmscope_plant::Model| {
            subsystem_residual(m, Subsystem::Valve, &fit_runs, Shooting::STANDARD)
        };
        let (_, serial, _, c1, iterations, _, _) = least_squares(
            &start,
            &start.fit.free,
            Subsystem::Valve,
            &residual,
            &opts,
            &mut |_| {},
        )
        .unwrap();
        assert!(iterations >= 2, "{iterations}");
        assert_eq!(
            paired.cost_end.to_bits(),
            c1.to_bits(),
            "{n_free} free, {coulomb}"
        );
        for (a, b) in paired.params.iter().zip(&serial) {
            assert_eq!(
                a.value.to_bits(),
                b.value.to_bits(),
                "{}: {} against {}",
                a.path,
                a.value,
                b.value
            );
        }
        assert!(paired.cost_end < 0.5 * paired.cost_start, "{paired:?}");
    }
}

/// The parallel, pruned scan of the polish and the stick-slip starts
/// (`fit::scan_least`) returns what a serial `if c < best` loop over the
/// same points returns, bit for bit: on breakaway levels across the
/// standard measure's needle, with an invalid point, a point repeated
/// (the first of a tie wins), an incumbent between the costs (only
/// cheaper points count) and one below them all (nothing), whichever
/// point the caller has costed first. Run on the
/// global pool (two threads on CI), so points really are costed at once
/// and dropped against each other's costs.
#[test]
fn inv_scan_least_is_the_serial_scan() {
    use fmscope_analysis::checking::fit::{Shooting, subsystem_cost_restarted};
    use fmscope_analysis::checking::search::scan_least;
    let ls = "effects.valve_stiction.static_frac";
    let (truth, fit_runs) = sticky_valve_fit_runs();
    let mut points: Vec<Option<_>> = [0.9, 0.99, 1.003, 1.0, 0.999, 1.0, 1.2]
        .iter()
        .map(|f| truth.with_params(&[(ls, 0.02 * f)]).ok())
        .collect();
    points.insert(2, None);
    let costs: Vec<f64> = points
        .iter()
        .map(|m| {
            m.as_ref().map_or(f64::INFINITY, |m| {
                subsystem_cost_restarted(m, Subsystem::Valve, &fit_runs, Shooting::STANDARD)
                    .unwrap()
            })
        })
        .collect();
    let serial = |incumbent: f64| {
        let mut best: Option<(usize, f64)> = None;
        for (i, &c) in costs.iter().enumerate() {
            if c < best.map_or(incumbent, |b| b.1) {
                best = Some((i, c));
            }
        }
        best
    };
    // The table's own level (index 4, repeated at 6) is the least.
    assert_eq!(serial(f64::INFINITY).map(|b| b.0), Some(4), "{costs:?}");
    let mut sorted = costs.clone();
    sorted.sort_by(f64::total_cmp);
    let between = 0.5 * (sorted[2] + sorted[3]);
    // Whichever point is costed first (none, the least, the invalid one,
    // the repeat of the least, the 0.9× level, one past the end).
    for first in [None, Some(4), Some(2), Some(6), Some(0), Some(99)] {
        for incumbent in [f64::INFINITY, between, 0.5 * sorted[0]] {
            let got = scan_least(
                &points,
                Subsystem::Valve,
                &fit_runs,
                Shooting::STANDARD,
                incumbent,
                first,
            );
            let want = serial(incumbent);
            assert_eq!(
                got.map(|(i, c)| (i, c.to_bits())),
                want.map(|(i, c)| (i, c.to_bits())),
                "first {first:?}, incumbent {incumbent}: {got:?} against {want:?}"
            );
        }
    }
}
