//! The diagnosis on data with a hidden effect (`val_hidden_*`): the
//! simulated table runs with one effect of the catalogue on, at two
//! magnitudes away from the catalogue's defaults and with their own noise
//! seeds; the engineer's model lacks it and has its flow gain, bulk modulus,
//! inertia and viscous friction fitted on the table's logs. The hidden
//! effect must rank first and cut the held-out error of its subsystem by at
//! least half; with nothing hidden the verdict is `adequate`. Then the same
//! with data made by *other forms* of the effects than the catalogue's
//! (`val_mismatch_*`), and the refusals (`bad_*`).
//!
//! The confusion matrix over the whole suite:
//! `cargo run --release -p fmscope-tests --example confusion`.

use fmscope_analysis::checking::diagnose::{DiagnoseOptions, Verdict, diagnose};
use fmscope_tests::*;

/// Every case of `hidden`: it ranks first, counts, and halves the error.
fn hidden_ranks_first(hidden: &'static str) {
    for c in hidden_cases(Some(hidden)) {
        let d = diagnose_case(&c);
        for r in &d.ranking {
            eprintln!(
                "{hidden} [{}]: {:<22} {:.4} -> {:.4} ({:+.1} %){}",
                c.label,
                r.effect,
                r.error_before,
                r.error_after,
                r.reduction_pct,
                if r.significant { "" } else { " n.s." }
            );
        }
        assert_eq!(
            d.verdict,
            Verdict::MissingEffect,
            "{}: {}",
            c.label,
            d.reason
        );
        let top = &d.ranking[0];
        assert_eq!(top.effect, hidden, "{}: {}", c.label, d.reason);
        // The bar: the held-out error of the subsystem where it acts
        // falls by at least half.
        assert!(top.reduction_pct >= 50.0, "{}: {top:?}", c.label);
        assert!(top.error_after < 0.5 * top.error_before);
        // A laminar leak is not read as curved: in either form the
        // exponent stays near 1 (the power law contains the laminar leak).
        if let Some(n) = top
            .params
            .iter()
            .find(|p| p.path == "effects.internal_leakage.flow_exponent")
        {
            assert!(n.value > 0.95, "{}: {n:?}", c.label);
        }
        // Its fitted parameters are finite and inside their bounds.
        for p in &top.params {
            assert!(
                p.value.is_finite() && p.value >= p.min && p.value <= p.max,
                "{p:?}"
            );
        }
    }
}

#[test]
fn val_hidden_orifice_nonlinearity_ranks_first() {
    hidden_ranks_first("orifice_nonlinearity");
}

#[test]
fn val_hidden_valve_stiction_ranks_first() {
    hidden_ranks_first("valve_stiction");
}

#[test]
fn val_hidden_load_friction_ranks_first() {
    hidden_ranks_first("load_friction");
}

#[test]
fn val_hidden_internal_leakage_ranks_first() {
    hidden_ranks_first("internal_leakage");
}

#[test]
fn val_hidden_valve_null_bias_ranks_first() {
    hidden_ranks_first("valve_null_bias");
}

#[test]
fn val_hidden_transport_delay_ranks_first() {
    hidden_ranks_first("transport_delay");
}

#[test]
fn val_hidden_structural_resonance_ranks_first() {
    hidden_ranks_first("structural_resonance");
}

#[test]
fn val_hidden_pressure_sensor_lag_ranks_first() {
    hidden_ranks_first("pressure_sensor_lag");
}

#[test]
fn val_hidden_friction_asymmetry_ranks_first() {
    hidden_ranks_first("friction_asymmetry");
}

/// Nothing hidden: no candidate cuts the held-out error by the 20 %
/// threshold; the best spurious one stays under 5 % (measured ≤ 1 %).
#[test]
fn val_hidden_nothing_is_adequate() {
    for c in hidden_cases(None) {
        let d = diagnose_case(&c);
        eprintln!(
            "[{}] {:?}: {} (best {} {:+.2} %)",
            c.label, d.verdict, d.reason, d.ranking[0].effect, d.ranking[0].reduction_pct
        );
        assert_eq!(d.verdict, Verdict::Adequate, "{}", d.reason);
        assert!(
            d.ranking.iter().all(|r| r.reduction_pct < 5.0),
            "{:?}",
            d.ranking
        );
    }
}

/// A diagnosis of a table whose effect has another form than the
/// catalogue's: the catalogue's form must still rank first.
fn mismatch_ranks(truth: &fmscope_plant::Model, hidden: &'static str, expect: &str) {
    let (m, fit_runs, held) = hidden_effect_case(truth, Some(hidden));
    let d = diagnose_all(&m, &fit_runs, &held);
    for r in d.ranking.iter().take(3) {
        eprintln!(
            "{expect}: {:<22} {:.4} -> {:.4} ({:+.1} %)",
            r.effect, r.error_before, r.error_after, r.reduction_pct
        );
    }
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    assert_eq!(d.ranking[0].effect, hidden, "{expect}: {}", d.reason);
    // The catalogue's form need not fit another form as well as its own:
    // the bar is the diagnosis (first, and counting), not halving the error.
    // Measured: two-parameter stiction 28.7 %, exponential Stribeck 86.4 %,
    // 1.48-sample delay 99.3 %.
    assert!(d.ranking[0].significant, "{expect}: {:?}", d.ranking[0]);
}

/// The data-driven two-parameter stiction of He et al. (2007) acting on the
/// spool command, not the catalogue's Karnopp friction on the spool.
#[test]
fn val_mismatch_two_parameter_stiction_is_diagnosed_as_valve_stiction() {
    let mut truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]);
    truth = fmscope_plant::Model::from_toml_with(
        &truth.to_toml(),
        &[
            ("effects.valve_stiction.form".into(), "two_parameter".into()),
            ("effects.valve_stiction.static_frac".into(), "0.01".into()),
            ("effects.valve_stiction.coulomb_frac".into(), "0.005".into()),
        ],
        &[],
    )
    .unwrap();
    truth.sensors.seed = 31;
    mismatch_ranks(&truth, "valve_stiction", "two-parameter stiction");
}

/// A Stribeck curve of another shape: `exp(−|v/vs|)` (exponent 1) instead
/// of the catalogue's Gaussian, with a wider Stribeck velocity.
#[test]
fn val_mismatch_exponential_stribeck_is_diagnosed_as_load_friction() {
    let mut truth = model("pressure_rate", &["orifice_nonlinearity", "load_friction"]);
    truth = truth
        .with_params(&[
            ("effects.load_friction.stribeck_exponent", 1.0),
            ("effects.load_friction.stribeck_vel_deg_s", 5.0),
            ("effects.load_friction.coulomb_n_m", 15.0),
            ("effects.load_friction.static_n_m", 35.0),
        ])
        .unwrap();
    truth.sensors.seed = 32;
    mismatch_ranks(&truth, "load_friction", "exponential Stribeck");
}

/// A delay of 1.48 controller periods (0.37 ms at 4 kHz): not a whole
/// number of samples.
#[test]
fn val_mismatch_fractional_delay_is_diagnosed_as_transport_delay() {
    let mut truth = model(
        "pressure_rate",
        &["orifice_nonlinearity", "transport_delay"],
    );
    truth = truth
        .with_param("effects.transport_delay.delay_s", 0.37e-3)
        .unwrap();
    truth.sensors.seed = 33;
    mismatch_ranks(&truth, "transport_delay", "1.48-sample delay");
}

/// A leak between the laminar and the turbulent regimes (the catalogue's
/// power-law form, flow exponent 0.6): `internal_leakage` ranks first and
/// counts, in the `power_law` form, with the exponent and the conductance
/// fitted back, and the flow gain and bulk modulus within the 5 %.
#[test]
fn val_power_law_leak_is_diagnosed_in_its_form_with_its_exponent() {
    let mut truth = model(
        "pressure_rate",
        &["orifice_nonlinearity", "internal_leakage"],
    );
    truth = truth
        .with_params(&[
            ("effects.internal_leakage.ctp_m3_per_s_pa", 3e-12),
            ("effects.internal_leakage.flow_exponent", 0.6),
        ])
        .unwrap();
    truth.sensors.seed = 34;
    let (m, fit_runs, held) = hidden_effect_case(&truth, Some("internal_leakage"));
    let d = diagnose_all(&m, &fit_runs, &held);
    eprintln!("{}", d.reason);
    assert_eq!(d.verdict, Verdict::MissingEffect, "{}", d.reason);
    let top = d.found().expect("an effect that counts");
    assert_eq!(top.effect, "internal_leakage", "{}", d.reason);
    assert_eq!(top.form, Some("power_law"), "{}", d.reason);
    let fitted = top.model.as_ref().expect("the fitted model");
    // Measured 2026-12-22: n 0.5990, Ctp 2.998e-12, flow gain +0.02 %, bulk
    // modulus +0.71 %. Relative bounds: the exponent and the other two to
    // 5 %, Ctp to 15 % (the conductance at Ps extrapolates the law past the
    // pressures the runs reach, so it trades with n).
    for (path, tol) in [
        ("effects.internal_leakage.flow_exponent", 0.05),
        ("effects.internal_leakage.ctp_m3_per_s_pa", 0.15),
        ("valve.rated_flow_lpm", 0.05),
        ("actuator.bulk_modulus_pa", 0.05),
    ] {
        let (got, want) = (fitted.param(path).unwrap(), truth.param(path).unwrap());
        eprintln!("{path}: {got:.4e} (table {want:.4e})");
        assert!(
            (got / want - 1.0).abs() < tol,
            "{path}: {got} against {want}"
        );
    }
}

/// Two effects missing at once (valve stiction and load friction, each in
/// its own subsystem): `diagnose_iterate` adds one per round and reaches
/// `adequate` with both found, in two rounds and a third that confirms.
///
/// Measured 2026-12-22: round 1 adds `valve_stiction` (0.8054 -> 0.0023,
/// −99.7 %; the table's own model scores 0.0045 here, `floor_probe`),
/// round 2 `load_friction` (0.2008 -> 0.0017), round 3 is `adequate`.
/// Before the standard fit's breakaway was searched on the needle
/// (`fit::polish_stiction_levels_within`) the valve stopped at 0.078,
/// above `max_adequate_error` (0.05), and the verdict stayed
/// `missing_effect` (a known failure, ignored until now). The wide search
/// was worked out on this case (`polish_probe`), so this test shows it
/// works here, not that it generalises: the demo's and the independent
/// generator's stiction cases are the checks it did not see.
#[test]
fn val_two_hidden_effects_are_found_by_iterating() {
    use fmscope_analysis::checking::diagnose::{DiagnoseOptions, diagnose_iterate};
    let truth = two_hidden_effects_truth();
    let (m, fit_runs, held) = hidden_effects_case(&truth, &["valve_stiction", "load_friction"]);
    let it = diagnose_iterate(
        &m,
        &fit_runs,
        &held,
        4,
        &DiagnoseOptions::default(),
        &|_| {},
    )
    .expect("iterated diagnosis");
    for (i, d) in it.iterations.iter().enumerate() {
        eprintln!("{}", round_line(i + 1, d));
    }
    let mut added = it.added.clone();
    added.sort();
    assert_eq!(added, ["load_friction", "valve_stiction"], "{}", it.reason);
    assert_eq!(it.verdict, Verdict::Adequate, "{}", it.reason);
    assert_eq!(it.iterations.len(), 3);
}

/// Too little held-out data: `undecided`, with the reason, no ranking.
#[test]
fn bad_too_little_held_out_data_is_undecided() {
    let truth = model("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]);
    let (m, fit_runs, _) = hidden_effect_case(&truth, Some("valve_stiction"));
    let held = vec![run_data("step 20", &run(&truth, "step 20", 0.5))];
    let d = diagnose_all(&m, &fit_runs, &held);
    assert_eq!(d.verdict, Verdict::Undecided);
    assert!(d.reason.contains("0.50 s of held-out data"), "{}", d.reason);
    assert!(d.ranking.is_empty());
    let d = diagnose_all(&m, &fit_runs, &[]);
    assert_eq!(d.verdict, Verdict::Undecided);
    assert!(d.reason.contains("0 held out"), "{}", d.reason);
}

/// Held-out logs that lack the signals both subsystems need (no `dp`):
/// nothing can be scored, every candidate is skipped with the reason, and
/// the verdict is `undecided` rather than a guess.
#[test]
fn bad_held_out_logs_without_the_signals_are_undecided() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let fit_runs = vec![run_data("step 10", &run(&truth, "step 10", 1.5))];
    let mut held = run_data("step 20", &run(&truth, "step 20", 1.5));
    held.signals.remove("dp");
    let d = diagnose_all(&truth, &fit_runs, &[held]);
    assert_eq!(d.verdict, Verdict::Undecided, "{}", d.reason);
    assert!(d.ranking.is_empty());
    // Every candidate but the orifice law already in the model.
    assert_eq!(d.skipped.len(), 8, "{:?}", d.skipped);
    assert!(
        d.skipped.iter().all(|s| s.reason.contains("`dp`")),
        "{:?}",
        d.skipped
    );
}

/// A candidate that is not in the catalogue, or already in the model, is
/// refused with the valid names.
#[test]
fn bad_unknown_or_present_candidate_is_refused_with_the_names() {
    let truth = model("pressure_rate", &["orifice_nonlinearity"]);
    let runs = vec![run_data("step 10", &run(&truth, "step 10", 1.5))];
    let refusal = |only: &[&str]| -> String {
        diagnose(
            &truth,
            &runs,
            &runs,
            only,
            &DiagnoseOptions::default(),
            &|_| {},
        )
        .unwrap_err()
        .to_string()
    };
    let err = refusal(&["cavitation"]);
    assert!(
        err.contains("cavitation") && err.contains("valve_stiction, load_friction"),
        "{err}"
    );
    let err = refusal(&["orifice_nonlinearity"]);
    assert!(
        err.contains("already in the model")
            && err.contains("valve_stiction")
            && !err.contains("lacks: orifice"),
        "{err}"
    );
}
