//! The sine dwells: each fitted after its transient, the low-amplitude ones'
//! stiction signatures, and the inner loop's coherence at them and at the
//! dwells of the pressure demand.

use crate::error::AnalysisError;
use crate::measures::segment::{self, Segment, SegmentKind};
use crate::measures::sine;
use crate::measures::stiction::{self, DwellStiction};
use crate::metric::Metric;

use super::channels::Run;
use super::{DwellReport, InnerLoopDwell, ReportOptions, StictionReport};

/// Every dwell's fitted response and the run's stiction signatures.
pub(super) fn dwells_and_stiction(
    run: &Run,
    segments: &[Segment],
    opts: &ReportOptions,
    warnings: &mut Vec<String>,
) -> (Vec<DwellReport>, Metric<StictionReport>) {
    let mut dwells = Vec::new();
    let mut stiction_dwells: Vec<(DwellStiction, f64)> = Vec::new();
    let mut inner_loop = Vec::new();
    for seg in segments {
        let Some((freq_hz, amplitude_deg)) = sine_dwell(seg) else {
            continue;
        };
        let (f, fitted) = fit_dwell(run, seg, freq_hz, opts);
        match fitted {
            Ok(d) => dwells.push(d),
            Err(e) => warnings.push(format!(
                "sine dwell at {:.3} s ({freq_hz:.3} Hz) skipped: {e}",
                seg.t_start_s
            )),
        }
        if amplitude_deg > opts.stiction.low_amplitude_deg {
            continue;
        }
        // (with room for the fitted frequency's rounding)
        if f <= opts.stiction.max_freq_hz * (1.0 + 1e-6) {
            match stiction::dwell_stiction(
                &run.t[seg.start..seg.end],
                &run.demand[seg.start..seg.end],
                &run.pos[seg.start..seg.end],
                f,
                amplitude_deg,
                &opts.stiction,
            ) {
                Ok(s) => stiction_dwells.push((s, seg.t_end_s - seg.t_start_s)),
                Err(e) => warnings.push(format!("stiction at {:.3} s skipped: {e}", seg.t_start_s)),
            }
        }
        inner_loop.extend(inner_loop_at_dwell(run, seg, f));
    }
    inner_loop.extend(inner_loop_test(run, segments, opts));
    inner_loop.sort_by(|a, b| a.t_start_s.total_cmp(&b.t_start_s));
    let stiction = Metric::Value(StictionReport {
        dwells: stiction_dwells.iter().map(|d| d.0.clone()).collect(),
        inner_loop,
        stiction_index_pct: stiction::stiction_index_pct(&stiction_dwells),
        stiction_index_definition: stiction::STICTION_INDEX_DEFINITION,
    });
    (dwells, stiction)
}

/// A sine dwell's frequency \[Hz\] and amplitude, if the segment is one.
fn sine_dwell(seg: &Segment) -> Option<(f64, f64)> {
    match seg.kind {
        SegmentKind::SineDwell {
            freq_hz,
            amplitude_deg,
        } => Some((freq_hz, amplitude_deg)),
        _ => None,
    }
}

/// The dwell's frequency (fitted, else the segmentation's) and its response
/// fitted after the settling time, which is at least one period and leaves
/// at least 3 periods when it can.
fn fit_dwell(
    run: &Run,
    seg: &Segment,
    freq_hz: f64,
    opts: &ReportOptions,
) -> (f64, Result<DwellReport, AnalysisError>) {
    let period_s = 1.0 / freq_hz;
    let keep_s = (seg.t_end_s - seg.t_start_s) - 3.0 * period_s;
    let skip_s = opts.dwell_settle_s.max(period_s).min(keep_s).max(0.0);
    let skip = (skip_s * run.fs).round() as usize;
    let a = (seg.start + skip).min(seg.end);
    let (ts, ds, ps) = (
        &run.t[a..seg.end],
        &run.demand[a..seg.end],
        &run.pos[a..seg.end],
    );
    let f = sine::estimate_frequency_hz(ts, ds).unwrap_or(freq_hz);
    let fitted = sine::dwell_response(ts, ds, ps, f).map(|p| DwellReport {
        t_start_s: ts[0],
        coherence: stiction::coherence_at(ds, ps, run.fs, f).into(),
        point: p,
    });
    (f, fitted)
}

/// The inner loop at a low-amplitude dwell of the position demand, when the
/// pressure and its demand are logged.
fn inner_loop_at_dwell(run: &Run, seg: &Segment, f: f64) -> Option<InnerLoopDwell> {
    let (dd, dpm) = (run.dp_demand?, run.dp?);
    Some(InnerLoopDwell {
        t_start_s: seg.t_start_s,
        freq_hz: f,
        amplitude_bar: sine::fit_sine(&run.t[seg.start..seg.end], &dd[seg.start..seg.end], f, 1)
            .map(|s| s.amplitudes[0])
            .into(),
        coherence: stiction::coherence_at(
            &dd[seg.start..seg.end],
            &dpm[seg.start..seg.end],
            run.fs,
            f,
        )
        .into(),
    })
}

/// The inner-loop test proper (seed Fig. 2: outer loop open, sine on the
/// pressure demand): the dwells of `dp_demand` where `demand_pos` holds.
fn inner_loop_test(run: &Run, segments: &[Segment], opts: &ReportOptions) -> Vec<InnerLoopDwell> {
    let (Some(dd), Some(dpm)) = (run.dp_demand, run.dp) else {
        return vec![];
    };
    let Ok(segs) = segment::detect_segments(run.t, dd, &opts.segment) else {
        return vec![];
    };
    let mut out = Vec::new();
    for seg in segs {
        let Some((freq_hz, amplitude_deg)) = sine_dwell(&seg) else {
            continue;
        };
        if segments
            .iter()
            .any(|s| s.start < seg.end && seg.start < s.end)
        {
            continue;
        }
        let f = sine::estimate_frequency_hz(&run.t[seg.start..seg.end], &dd[seg.start..seg.end])
            .unwrap_or(freq_hz);
        out.push(InnerLoopDwell {
            t_start_s: seg.t_start_s,
            freq_hz: f,
            amplitude_bar: Metric::Value(amplitude_deg),
            coherence: stiction::coherence_at(
                &dd[seg.start..seg.end],
                &dpm[seg.start..seg.end],
                run.fs,
                f,
            )
            .into(),
        });
    }
    out
}
