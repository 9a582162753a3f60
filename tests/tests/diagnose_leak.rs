//! The diagnosis's hidden-effect suite, the actuator's internal leakage in
//! both its forms (see `diagnose.rs`).

use fmscope_analysis::checking::diagnose::Verdict;
use fmscope_tests::*;

#[test]
fn val_hidden_internal_leakage_ranks_first() {
    hidden_ranks_first("internal_leakage");
}

/// A leak between the laminar and the turbulent regimes (the catalogue's
/// power-law form, flow exponent 0.6): `internal_leakage` ranks first and
/// counts, in the `power_law` form, with the exponent and the conductance
/// fitted back, and the flow gain and bulk modulus within 5 %.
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
    // Relative bounds (the fitted values: docs/measurements.md): the
    // exponent and the other two to 5 %, Ctp to 15 % (the conductance at Ps
    // extrapolates the law past the pressures the runs reach, so it trades
    // with n).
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
