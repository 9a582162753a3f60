//! The closed-loop frequency response: one per dwell amplitude and one per
//! sweep, and the one reported as the run's.

use std::cmp::Reverse;

use crate::measures::frf::{self, FrequencyResponse, ResponsePoint};
use crate::measures::segment::{Segment, SegmentKind};
use crate::metric::Metric;

use super::channels::Run;
use super::sweep::{SweepPoints, sweep_points};
use super::{DwellReport, ReportOptions};

/// The run's response (the dwell amplitude with most trusted points, else
/// the sweep with most) and every response: the dwell amplitudes', then the
/// sweeps'.
pub(super) fn responses(
    run: &Run,
    segments: &[Segment],
    dwells: &[DwellReport],
    opts: &ReportOptions,
    warnings: &mut Vec<String>,
) -> (Metric<FrequencyResponse>, Vec<FrequencyResponse>) {
    let mut responses = dwell_responses(dwells, opts.min_coherence);
    let n_dwell_groups = responses.len();
    for seg in segments {
        let SegmentKind::Sweep { amplitude_deg } = seg.kind else {
            continue;
        };
        responses.extend(sweep_response(run, seg, amplitude_deg, opts, warnings));
    }
    let count_trusted =
        |r: &FrequencyResponse| r.points.iter().filter(|p| p.gain.value().is_some()).count();
    let candidates = if n_dwell_groups > 0 {
        0..n_dwell_groups
    } else {
        0..responses.len()
    };
    let main = candidates.max_by_key(|&i| (count_trusted(&responses[i]), Reverse(i)));
    let frequency_response = match main {
        Some(i) => Metric::Value(responses[i].clone()),
        None => Metric::unavailable("no sine dwell or sweep found in demand_pos"),
    };
    (frequency_response, responses)
}

/// One response per demanded amplitude of the dwells, in increasing
/// amplitude.
fn dwell_responses(dwells: &[DwellReport], min_coherence: f64) -> Vec<FrequencyResponse> {
    amplitude_groups(dwells)
        .iter()
        .map(|g| {
            let pts: Vec<ResponsePoint> = g
                .iter()
                .map(|&i| ResponsePoint {
                    freq_hz: dwells[i].point.freq_hz,
                    gain: dwells[i].point.gain,
                    phase_deg: dwells[i].point.phase_deg,
                    coherence: dwells[i].coherence.clone(),
                })
                .collect();
            let amp = g
                .iter()
                .map(|&i| dwells[i].point.demand_amplitude_deg)
                .sum::<f64>()
                / g.len() as f64;
            frf::summarise("sine_dwell", amp, &pts, min_coherence)
        })
        .collect()
}

/// The dwells grouped by demanded amplitude: each group spans at most 5 %
/// above its smallest.
fn amplitude_groups(dwells: &[DwellReport]) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..dwells.len()).collect();
    order.sort_by(|&a, &b| {
        dwells[a]
            .point
            .demand_amplitude_deg
            .total_cmp(&dwells[b].point.demand_amplitude_deg)
    });
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in order {
        let a = dwells[i].point.demand_amplitude_deg;
        match groups.last_mut() {
            Some(g) if a <= 1.05 * dwells[g[0]].point.demand_amplitude_deg => g.push(i),
            _ => groups.push(vec![i]),
        }
    }
    groups
}

/// A sweep's response on the band it excites, or none (with a warning) when
/// it cannot be estimated or excites too narrow a band to be a sweep.
fn sweep_response(
    run: &Run,
    seg: &Segment,
    amplitude_deg: f64,
    opts: &ReportOptions,
    warnings: &mut Vec<String>,
) -> Option<FrequencyResponse> {
    let r = seg.start..seg.end;
    let SweepPoints {
        estimator,
        points: pts,
        left_out,
        ..
    } = match sweep_points(
        &run.t[r.clone()],
        &run.demand[r.clone()],
        &run.pos[r],
        run.fs,
        opts,
    ) {
        Ok(s) => s,
        Err(e) => {
            warnings.push(format!("sweep at {:.3} s skipped: {e}", seg.t_start_s));
            return None;
        }
    };
    // A sweep excites a band; a demand whose power sits in a few
    // neighbouring bins is a short dwell seen through leakage,
    // and its "response" there would be invented.
    let (f_lo, f_hi) = pts.iter().fold((f64::MAX, 0.0_f64), |(lo, hi), p| {
        (lo.min(p.freq_hz), hi.max(p.freq_hz))
    });
    if pts.len() < 4 || f_hi < 2.0 * f_lo {
        warnings.push(format!(
            "segment at {:.3} s skipped as a sweep: its demand excites only {:.2}–{:.2} Hz ({} bins); a sine dwell needs more periods to be fitted",
            seg.t_start_s,
            f_lo.min(f_hi),
            f_hi,
            pts.len()
        ));
        return None;
    }
    for w in left_out {
        warnings.push(format!("sweep at {:.3} s: {w}", seg.t_start_s));
    }
    Some(frf::summarise(
        estimator,
        amplitude_deg,
        &pts,
        opts.min_coherence,
    ))
}
