//! The diagnosis's hidden-effect suite, the valve's effects that act on the
//! spool or the orifice (see `diagnose.rs` for the suite's rules).

use fmscope_tests::*;

#[test]
fn val_hidden_orifice_nonlinearity_ranks_first() {
    hidden_ranks_first("orifice_nonlinearity");
}

#[test]
fn val_hidden_valve_stiction_ranks_first() {
    hidden_ranks_first("valve_stiction");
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
