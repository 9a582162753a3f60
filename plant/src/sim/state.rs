//! The continuous state's layout (SI) and the units the plant converts
//! the model's into, with the one vector operation the integrator needs.

use std::f64::consts::PI;

pub(super) const BAR: f64 = 1e5;
pub(super) const DEG: f64 = PI / 180.0;
/// m³/s → L/min.
pub(super) const LPM: f64 = 60_000.0;

/// Indices into the continuous state.
pub(super) const X: usize = 0;
pub(super) const XD: usize = 1;
pub(super) const PL: usize = 2;
pub(super) const TH_M: usize = 3;
pub(super) const W_M: usize = 4;
pub(super) const TH_T: usize = 5;
pub(super) const W_T: usize = 6;
pub(super) const P_MEAS: usize = 7;
pub(super) const N: usize = 8;
pub(super) const STATE_NAMES: [&str; N] = [
    "spool_pos",
    "spool_vel",
    "load_pressure",
    "actuator_angle",
    "actuator_rate",
    "table_angle",
    "table_rate",
    "pressure_reading",
];

pub(super) type State = [f64; N];

#[inline]
pub(super) fn axpy(s: &State, h: f64, k: &State) -> State {
    let mut o = *s;
    for i in 0..N {
        o[i] += h * k[i];
    }
    o
}
