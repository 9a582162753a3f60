//! Peak rate and acceleration (seed 2.2.1) from the run's largest step.

use crate::measures::rate::{self, PEAK_RATE_RESAMPLE_HZ};
use crate::metric::Metric;
use crate::signal::derivative;

use super::PeakRateTest;
use super::channels::Run;
use super::steps::LargestStep;

/// Vmax, Amax and the test they come from.
pub(super) struct Peaks {
    pub rate: Metric<f64>,
    pub acc: Metric<f64>,
    pub test: Metric<PeakRateTest>,
}

impl Peaks {
    fn unavailable(why: &str) -> Self {
        Peaks {
            rate: Metric::unavailable(why),
            acc: Metric::unavailable(why),
            test: Metric::unavailable(why),
        }
    }
}

/// The peaks of the largest step's rate: the logged `vel` if usable, else
/// `pos` differentiated. A step well under the seed's 90° is warned of.
pub(super) fn peaks_of_largest_step(
    run: &Run,
    largest: LargestStep,
    warnings: &mut Vec<String>,
) -> Peaks {
    let Some((seg, amp)) = largest else {
        return Peaks::unavailable("no step found in demand_pos (the seed's test is a 90° step)");
    };
    let (src, rate_sig): (&'static str, Vec<f64>) = match run.vel {
        Some(v) => ("vel", v[seg.start..seg.end].to_vec()),
        None => (
            "pos",
            derivative(&run.pos[seg.start..seg.end], 1.0 / run.fs, 1),
        ),
    };
    if amp.abs() < 45.0 {
        warnings.push(format!(
            "peak rate and acceleration come from a {amp:.2}° step; the seed's test uses 90°"
        ));
    }
    match rate::peak_rate_and_acc(&run.t[seg.start..seg.end], &rate_sig, PEAK_RATE_RESAMPLE_HZ) {
        Ok(p) => Peaks {
            rate: Metric::Value(p.peak_rate_deg_s),
            acc: Metric::Value(p.peak_acc_deg_s2),
            test: Metric::Value(PeakRateTest {
                t_start_s: seg.t_start_s,
                amplitude_deg: amp,
                rate_source: src,
                resample_hz: p.resample_hz,
            }),
        },
        Err(e) => Peaks::unavailable(&e.to_string()),
    }
}
