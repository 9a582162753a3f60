//! The diagnosis's hidden-effect suite, the load's and the actuator's
//! effects: friction, its asymmetry, a resonance (see `diagnose.rs`).

use fmscope_tests::*;

#[test]
fn val_hidden_load_friction_ranks_first() {
    hidden_ranks_first("load_friction");
}

#[test]
fn val_hidden_structural_resonance_ranks_first() {
    hidden_ranks_first("structural_resonance");
}

#[test]
fn val_hidden_friction_asymmetry_ranks_first() {
    hidden_ranks_first("friction_asymmetry");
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
