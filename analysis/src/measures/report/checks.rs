//! The seed's checks of the measures against limits: each amplitude's
//! Eq. 2 bandwidth limit, the 4.1 sizing against a UUT envelope and the
//! Fig. 24 specification of the closed-loop response.

use crate::measures::frf::{
    self, FrequencyResponse, SizingCheck, SpecCheck, SpecInputs, UutEnvelope,
};
use crate::metric::Metric;

use super::AmplitudeResponse;
use super::peaks::Peaks;

/// Each response with the Eq. 2 limit for its amplitude.
pub(super) fn with_eq2_limits(
    responses: Vec<FrequencyResponse>,
    peak_acc_deg_s2: &Metric<f64>,
) -> Vec<AmplitudeResponse> {
    responses
        .into_iter()
        .map(|r| AmplitudeResponse {
            eq2_max_bandwidth_hz: match peak_acc_deg_s2.get() {
                Some(a) => frf::eq2_max_bandwidth_hz(a, r.amplitude_deg).into(),
                None => Metric::unavailable(format!(
                    "Eq. 2 needs the peak acceleration: {}",
                    peak_acc_deg_s2.reason().unwrap_or("")
                )),
            },
            response: r,
        })
        .collect()
}

/// The seed 4.1 sizing, when a UUT envelope is given.
pub(super) fn sizing(uut: Option<&UutEnvelope>, peaks: &Peaks) -> Metric<SizingCheck> {
    match (uut, peaks.rate.get(), peaks.acc.get()) {
        (None, _, _) => Metric::unavailable("no UUT envelope given"),
        (Some(u), Some(v), Some(a)) => Metric::Value(frf::sizing_check(v, a, u)),
        _ => Metric::unavailable(format!(
            "sizing needs the peak rate and acceleration: {}",
            peaks.rate.reason().unwrap_or("")
        )),
    }
}

/// The seed Fig. 24 check of the run's response, when ε and Δε are given.
pub(super) fn closed_loop_spec(
    spec: Option<&SpecInputs>,
    frequency_response: &Metric<FrequencyResponse>,
) -> Metric<SpecCheck> {
    match (spec, frequency_response) {
        (None, _) => Metric::unavailable("no ε and Δε given"),
        (Some(s), Metric::Value(fr)) => frf::closed_loop_spec(fr, s).into(),
        (Some(_), Metric::Unavailable(why)) => Metric::unavailable(why.clone()),
    }
}
