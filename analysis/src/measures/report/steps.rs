//! The step segments' metrics, judged against the seed's desirable limits,
//! and the largest step, which is the seed's peak-rate test.

use crate::measures::segment::{Segment, SegmentKind};
use crate::measures::step::{self, StepMetrics};
use crate::metric::Metric;
use crate::signal::mean;

use super::channels::Run;
use super::{ReportOptions, StepReport};

/// The largest step of a run, with its signed demanded amplitude \[deg\].
pub(super) type LargestStep<'s> = Option<(&'s Segment, f64)>;

/// Every step's report (unavailable when the run has no step) and the
/// largest step.
pub(super) fn step_reports<'s>(
    run: &Run,
    segments: &'s [Segment],
    opts: &ReportOptions,
) -> (Metric<Vec<StepReport>>, LargestStep<'s>) {
    let mut steps = Vec::new();
    let mut largest: LargestStep<'s> = None;
    for (k, seg) in segments.iter().enumerate() {
        let SegmentKind::Step {
            demand_before_deg,
            demand_after_deg,
        } = seg.kind
        else {
            continue;
        };
        let initial = level_before(run.pos, segments, k, opts.step.final_window_fraction);
        steps.push(step_report(
            run,
            seg,
            initial,
            (demand_before_deg, demand_after_deg),
            opts,
        ));
        let amp = demand_after_deg - demand_before_deg;
        if largest.is_none_or(|(_, a)| amp.abs() > a.abs()) {
            largest = Some((seg, amp));
        }
    }
    let steps = if steps.is_empty() {
        Metric::unavailable("no step found in demand_pos")
    } else {
        Metric::Value(steps)
    };
    (steps, largest)
}

/// The level of `pos` before step `k`: the mean over the last
/// `final_window_fraction` of the stretch before it.
fn level_before(pos: &[f64], segments: &[Segment], k: usize, final_window_fraction: f64) -> f64 {
    let seg = &segments[k];
    // The stretch before the step: the end of the hold before it, or of the
    // previous step when the two are contiguous; straight out of a moving
    // demand, the last sample before the step.
    let lo = match k.checked_sub(1).map(|j| &segments[j]) {
        None => 0,
        Some(p) if p.end < seg.start => p.end,
        Some(p) if matches!(p.kind, SegmentKind::Step { .. }) => p.start,
        Some(_) => seg.start - 1,
    };
    let pre = &pos[lo.min(seg.start - 1)..seg.start];
    let n_pre = ((pre.len() as f64 * final_window_fraction).ceil() as usize).clamp(1, pre.len());
    mean(&pre[pre.len() - n_pre..])
}

/// One step's metrics from `initial` and its verdicts, or every metric
/// unavailable with the reason.
fn step_report(
    run: &Run,
    seg: &Segment,
    initial: f64,
    (demand_before_deg, demand_after_deg): (f64, f64),
    opts: &ReportOptions,
) -> StepReport {
    let m = step::step_metrics(
        &run.t[seg.start..seg.end],
        &run.pos[seg.start..seg.end],
        initial,
        demand_before_deg,
        demand_after_deg,
        &opts.step,
    );
    match m {
        Ok(m) => judged(m, opts),
        Err(e) => {
            let why = e.to_string();
            let u = || Metric::unavailable(&why);
            StepReport {
                metrics: StepMetrics {
                    t_start_s: seg.t_start_s,
                    amplitude_deg: demand_after_deg - demand_before_deg,
                    initial_deg: initial,
                    final_deg: initial,
                    rise_time_s: u(),
                    overshoot_pct: u(),
                    settling_time_s: u(),
                    settling_time_matlab_s: u(),
                    steady_state_error_deg: u(),
                    steady_state_error_pct: u(),
                },
                overshoot_pass: Metric::unavailable(&why),
                steady_state_error_pass: Metric::unavailable(&why),
            }
        }
    }
}

/// The metrics with their verdicts against the limits of `opts`.
fn judged(m: StepMetrics, opts: &ReportOptions) -> StepReport {
    let overshoot_pass = match m.overshoot_pct.get() {
        Some(v) => Metric::Value(v < opts.max_overshoot_pct),
        None => Metric::unavailable("overshoot unavailable"),
    };
    let steady_state_error_pass = match m.steady_state_error_pct.get() {
        Some(v) => Metric::Value(v.abs() < opts.max_steady_state_error_pct),
        None => Metric::unavailable("steady-state error unavailable"),
    };
    StepReport {
        metrics: m,
        overshoot_pass,
        steady_state_error_pass,
    }
}
