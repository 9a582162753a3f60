//! The diagnosis's hidden-effect suite, the effects on the drive and the
//! sensors: delays and a lagging pressure sensor (see `diagnose.rs`).

use fmscope_tests::*;

#[test]
fn val_hidden_transport_delay_ranks_first() {
    hidden_ranks_first("transport_delay");
}

#[test]
fn val_hidden_pressure_sensor_lag_ranks_first() {
    hidden_ranks_first("pressure_sensor_lag");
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
