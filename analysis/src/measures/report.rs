//! One run in, one report out: [`analyse_run`] segments the run, computes
//! every metric of the seed that its channels allow, and says for each item
//! it cannot compute why not.

use std::fmt;

use serde::Serialize;

use crate::error::AnalysisError;
use crate::measures::band;
use crate::measures::frf::{
    self, FrequencyResponse, ResponsePoint, SizingCheck, SpecCheck, SpecInputs, UutEnvelope,
};
use crate::measures::lpm;
use crate::measures::rate::{self, PEAK_RATE_RESAMPLE_HZ};
use crate::measures::segment::{self, Segment, SegmentKind, SegmentOptions, TimeWindow};
use crate::measures::sine;
use crate::measures::step::{self, StepMetrics, StepOptions};
use crate::measures::stiction::{self, DwellStiction, StictionOptions};
use crate::measures::welch::WelchOptions;
use crate::metric::Metric;
use crate::signal::{check_finite, check_same_len, derivative, mean, sample_rate_hz};

/// The channels of one run (names and units of `log-format.md`), borrowed;
/// `None` where the log lacks the channel. All present slices must have the
/// length of `t`.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunSignals<'a> {
    /// Time \[s\], strictly increasing, uniformly sampled.
    pub t: Option<&'a [f64]>,
    /// Demanded displacement \[deg\].
    pub demand_pos: Option<&'a [f64]>,
    /// Measured displacement \[deg\].
    pub pos: Option<&'a [f64]>,
    /// Estimated rate \[deg/s\].
    pub vel: Option<&'a [f64]>,
    /// Measured differential pressure \[bar\].
    pub dp: Option<&'a [f64]>,
    /// Pressure demand of the inner loop \[bar\].
    pub dp_demand: Option<&'a [f64]>,
    /// Servo amplifier input \[V\]. Accepted for completeness; no metric of
    /// this crate uses it yet.
    pub drive: Option<&'a [f64]>,
}

/// How the run is cut into test segments.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Segmentation {
    /// From the demand ([`segment::detect_segments`]).
    #[default]
    Auto,
    /// From given windows ([`segment::segments_from_windows`]).
    Windows(Vec<TimeWindow>),
}

/// Options of [`analyse_run`]; the defaults are the seed's definitions and
/// limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Segmentation.
    pub segmentation: Segmentation,
    /// Thresholds of the automatic segmentation.
    pub segment: SegmentOptions,
    /// Step-metric definitions.
    pub step: StepOptions,
    /// Frequency-response points with a lower coherence are not trusted
    /// (default 0.9).
    pub min_coherence: f64,
    /// Time skipped at the start of each dwell for the transient \[s\]
    /// (default 0.5 s, at least one period; less if fewer than 3 periods
    /// would remain). A transient decaying as `exp(-ζ wn t)` is down to
    /// 5e-5 after 0.5 s for `ζ fn ≥ 3.2 Hz`.
    pub dwell_settle_s: f64,
    /// Welch segment length for sweeps \[s\] with the Welch estimators
    /// (default 4 s: 0.25 Hz bins); cut down so that at least 8 segments are
    /// averaged.
    pub welch_segment_s: f64,
    /// Estimate for sweeps (default: the local rational method on the full
    /// record, [`frf::Estimator::Local`]).
    pub estimator: frf::Estimator,
    /// Seed 2.2.2 desirable limit on overshoot \[%\] (default 10).
    pub max_overshoot_pct: f64,
    /// Seed 2.2.2 desirable limit on steady-state error \[% of step\] (default 10).
    pub max_steady_state_error_pct: f64,
    /// UUT envelope for the seed 4.1 sizing check (none: not checked).
    pub uut: Option<UutEnvelope>,
    /// ε and Δε for the seed Fig. 24 check (none: not checked).
    pub spec: Option<SpecInputs>,
    /// Stiction thresholds.
    pub stiction: StictionOptions,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            segmentation: Segmentation::Auto,
            segment: SegmentOptions::default(),
            step: StepOptions::default(),
            min_coherence: 0.9,
            dwell_settle_s: 0.5,
            welch_segment_s: 4.0,
            estimator: frf::Estimator::default(),
            max_overshoot_pct: 10.0,
            max_steady_state_error_pct: 10.0,
            uut: None,
            spec: None,
            stiction: StictionOptions::default(),
        }
    }
}

/// One step with its pass/fail against the seed's desirable limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepReport {
    /// The metrics (seed 2.2.2).
    #[serde(flatten)]
    pub metrics: StepMetrics,
    /// Overshoot below the limit (seed: < 10 %).
    pub overshoot_pass: Metric<bool>,
    /// |Steady-state error| below the limit (seed: < 10 % of the step).
    pub steady_state_error_pass: Metric<bool>,
}

/// One fitted sine dwell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DwellReport {
    /// Start of the analysed part (after the settling periods) \[s\].
    pub t_start_s: f64,
    /// The fitted response.
    #[serde(flatten)]
    pub point: sine::DwellPoint,
    /// Coherence demand → pos at the dwell frequency.
    pub coherence: Metric<f64>,
}

/// The response at one demanded amplitude, with its Eq. 2 limit
/// (seed Fig. 11, section 4.1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AmplitudeResponse {
    /// The response.
    #[serde(flatten)]
    pub response: FrequencyResponse,
    /// Seed Eq. 2 maximum bandwidth for this amplitude \[Hz\].
    pub eq2_max_bandwidth_hz: Metric<f64>,
}

/// The inner-loop stiction test at one dwell of `dp_demand` (seed Figs. 3–4).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InnerLoopDwell {
    /// Start \[s\].
    pub t_start_s: f64,
    /// Frequency \[Hz\].
    pub freq_hz: f64,
    /// Amplitude of `dp_demand` \[bar\] (fundamental at the frequency).
    pub amplitude_bar: Metric<f64>,
    /// Coherence `dp_demand` → `dp` at the frequency.
    pub coherence: Metric<f64>,
}

/// Stiction signatures of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StictionReport {
    /// Per low-amplitude dwell of `demand_pos`.
    pub dwells: Vec<DwellStiction>,
    /// Inner-loop coherence at the dwells of `dp_demand` and at the
    /// low-amplitude dwells of `demand_pos`.
    pub inner_loop: Vec<InnerLoopDwell>,
    /// The per-run stiction index \[%\]; see `stiction_index_definition`.
    pub stiction_index_pct: Metric<f64>,
    /// Definition and unit of the index.
    pub stiction_index_definition: &'static str,
}

/// The 90° step test that gave the peak rate and acceleration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeakRateTest {
    /// Step instant \[s\].
    pub t_start_s: f64,
    /// Demanded step \[deg\] (the seed uses 90°).
    pub amplitude_deg: f64,
    /// `vel` (the logged estimate) or `pos` (differentiated here).
    pub rate_source: &'static str,
    /// Resampling rate \[Hz\] before differentiating.
    pub resample_hz: f64,
}

/// Everything measured on one run. JSON keys are the documented ones (docs/measures.md); each item is a
/// value or `{"status":"unavailable","reason":...}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// Test segments found.
    pub segments: Vec<Segment>,
    /// Step metrics per step.
    pub steps: Metric<Vec<StepReport>>,
    /// The closed-loop frequency response: the dwell amplitude with most
    /// points, else the longest-supported sweep.
    pub frequency_response: Metric<FrequencyResponse>,
    /// Every amplitude's response (seed Fig. 11) with its Eq. 2 limit.
    pub amplitude_dependence: Vec<AmplitudeResponse>,
    /// The fitted dwells.
    pub dwells: Vec<DwellReport>,
    /// Vmax \[deg/s\] from the largest step (seed 2.2.1).
    pub peak_rate_deg_s: Metric<f64>,
    /// Amax \[deg/s²\] from the largest step (seed 2.2.1).
    pub peak_acc_deg_s2: Metric<f64>,
    /// Where the peaks came from.
    pub peak_rate_test: Metric<PeakRateTest>,
    /// Seed 4.1 sizing check.
    pub sizing: Metric<SizingCheck>,
    /// Seed Fig. 24 specification check on `frequency_response`.
    pub closed_loop_spec: Metric<SpecCheck>,
    /// Stiction signatures.
    pub stiction: Metric<StictionReport>,
    /// Soft problems met on the way.
    pub warnings: Vec<String>,
}

impl RunReport {
    fn unavailable(reason: &str, warnings: Vec<String>) -> Self {
        let u = || reason.to_string();
        RunReport {
            segments: vec![],
            steps: Metric::Unavailable(u()),
            frequency_response: Metric::Unavailable(u()),
            amplitude_dependence: vec![],
            dwells: vec![],
            peak_rate_deg_s: Metric::Unavailable(u()),
            peak_acc_deg_s2: Metric::Unavailable(u()),
            peak_rate_test: Metric::Unavailable(u()),
            sizing: Metric::Unavailable(u()),
            closed_loop_spec: Metric::Unavailable(u()),
            stiction: Metric::Unavailable(u()),
            warnings,
        }
    }
}

/// An optional channel, kept only if it has the length of `t` and finite
/// samples; otherwise dropped with a warning.
fn usable<'a>(
    name: &'static str,
    x: Option<&'a [f64]>,
    n: usize,
    warnings: &mut Vec<String>,
) -> Option<&'a [f64]> {
    let x = x?;
    let bad = if x.len() != n {
        Some(
            AnalysisError::LengthMismatch {
                a: name,
                len_a: x.len(),
                b: "t",
                len_b: n,
            }
            .to_string(),
        )
    } else {
        check_finite(name, x).err().map(|e| e.to_string())
    };
    match bad {
        Some(why) => {
            warnings.push(format!("channel `{name}` ignored: {why}"));
            None
        }
        None => Some(x),
    }
}

fn required<'a>(name: &'static str, x: Option<&'a [f64]>, t: &[f64]) -> Result<&'a [f64], String> {
    let x = x.ok_or_else(|| AnalysisError::MissingChannel { name }.to_string())?;
    check_same_len(name, x, "t", t).map_err(|e| e.to_string())?;
    check_finite(name, x).map_err(|e| e.to_string())?;
    Ok(x)
}

/// The raw frequency-response points of one sweep segment, with the band
/// they come from and what was left out.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoints {
    /// How they were estimated (`local_rational`, `local_polynomial`,
    /// `local_periodic` for a periodic demand, `welch_h1`, `welch_h2`).
    pub estimator: &'static str,
    /// The points, in increasing frequency.
    pub points: Vec<ResponsePoint>,
    /// The sweep's own band, when the demand is one monotone sweep.
    pub band: Option<band::SweepBand>,
    /// Parts of the band left out because the demand there cannot be told
    /// from the transient (a chirp's first or last moments), said for the
    /// user.
    pub left_out: Vec<String>,
}

/// The raw frequency-response points of one sweep segment (`t`, demand
/// `u`, response `y`) by `opts.estimator`, only at frequencies the demand
/// excites: inside the sweep's own band when the demand is one monotone
/// sweep ([`band::sweep_band_hz`]), where the demand's power is at least
/// [`frf::MIN_EXCITATION_REL`] of its peak, and (local estimate) where at
/// least [`frf::MIN_TRANSIENT_FREE_SHARE`] of the demand around the bin is
/// told apart from the transient. A periodic demand
/// ([`band::period_samples`]) is estimated on its whole periods only (the
/// trailing part period is dropped) and at its lines.
pub fn sweep_points(
    t: &[f64],
    u: &[f64],
    y: &[f64],
    fs: f64,
    opts: &ReportOptions,
) -> Result<SweepPoints, AnalysisError> {
    let band = band::sweep_band_hz(t, u);
    let (f_lo, f_hi) = band.map_or((0.0, 0.5 * fs), |b| (b.f_lo_hz, b.f_hi_hz));
    let len = u.len();
    match opts.estimator {
        frf::Estimator::Local(lo) => {
            // A periodic demand (a multisine) is estimated on its whole
            // periods, so that its DFT is empty between the lines.
            let whole = match band {
                None => band::period_samples(u).map_or(len, |p| len / p * p),
                Some(_) => len,
            };
            let lf = lpm::local_frf(&u[..whole], &y[..whole], fs, f_lo, f_hi, &lo)?;
            let est = &lf.estimates;
            let points = frf::local_points(est);
            let mut left_out = Vec::new();
            if let (Some(first), Some(last)) = (points.first(), points.last()) {
                let peak = est.iter().map(|e| e.input_power).fold(0.0, f64::max);
                let excited = est
                    .iter()
                    .filter(|e| e.input_power >= frf::MIN_EXCITATION_REL * peak);
                let (mut below, mut above) = (None::<f64>, None::<f64>);
                for e in excited {
                    if e.freq_hz < first.freq_hz {
                        below = Some(below.map_or(e.freq_hz, |v| v.min(e.freq_hz)));
                    }
                    if e.freq_hz > last.freq_hz {
                        above = Some(above.map_or(e.freq_hz, |v| v.max(e.freq_hz)));
                    }
                }
                let why = "the demand there is too close to an end of the record to be told from the transient";
                if let Some(a) = above {
                    left_out.push(format!(
                        "no response reported from {:.2} to {a:.2} Hz: {why} (a sweep's last moments); let the record run on past the end of the sweep",
                        last.freq_hz
                    ));
                }
                if let Some(b) = below {
                    left_out.push(format!(
                        "no response reported from {b:.2} to {:.2} Hz: {why} (a sweep's first moments); start the record before the sweep",
                        first.freq_hz
                    ));
                }
            }
            Ok(SweepPoints {
                estimator: if lf.periodic {
                    "local_periodic"
                } else {
                    lo.name()
                },
                points,
                band,
                left_out,
            })
        }
        est @ (frf::Estimator::H1 | frf::Estimator::H2) => {
            let nperseg = ((opts.welch_segment_s * fs).round() as usize).min(2 * len / 9);
            if nperseg < 64 {
                return Err(AnalysisError::TooShort {
                    what: "Welch estimate of a sweep",
                    needed: "8 segments of 64 samples".into(),
                    got: format!("{len} samples"),
                });
            }
            let s = crate::measures::welch::cross_spectra(
                u,
                y,
                fs,
                &WelchOptions::half_overlap(nperseg),
            )?;
            Ok(SweepPoints {
                estimator: est.name(),
                points: frf::welch_points(&s, f_lo.max(fs / nperseg as f64), f_hi, est),
                band,
                left_out: vec![],
            })
        }
    }
}

/// Analyses one run: segmentation, step metrics, frequency response (sine
/// dwells and the local estimate on sweeps), peak rate and acceleration, Eq. 2,
/// sizing, the Fig. 24 specification and stiction. Never panics; every
/// item it cannot compute carries the reason.
pub fn analyse_run(signals: &RunSignals, opts: &ReportOptions) -> RunReport {
    let mut warnings = Vec::new();
    let Some(t) = signals.t else {
        return RunReport::unavailable(
            &AnalysisError::MissingChannel { name: "t" }.to_string(),
            warnings,
        );
    };
    let fs = match sample_rate_hz(t) {
        Ok(fs) => fs,
        Err(e) => return RunReport::unavailable(&e.to_string(), warnings),
    };
    let demand = match required("demand_pos", signals.demand_pos, t) {
        Ok(d) => d,
        Err(e) => return RunReport::unavailable(&e, warnings),
    };
    let pos = required("pos", signals.pos, t);
    let n = t.len();
    let vel = usable("vel", signals.vel, n, &mut warnings);
    let dp = usable("dp", signals.dp, n, &mut warnings);
    let dp_demand = usable("dp_demand", signals.dp_demand, n, &mut warnings);

    let segments = match &opts.segmentation {
        Segmentation::Auto => segment::detect_segments(t, demand, &opts.segment),
        Segmentation::Windows(w) => segment::segments_from_windows(t, demand, w, &opts.segment)
            .map(|(s, mut w)| {
                warnings.append(&mut w);
                s
            }),
    };
    let segments = match segments {
        Ok(s) => s,
        Err(e) => return RunReport::unavailable(&e.to_string(), warnings),
    };
    let pos = match pos {
        Ok(p) => p,
        Err(why) => {
            let mut r = RunReport::unavailable(&why, warnings);
            r.segments = segments;
            return r;
        }
    };

    // Steps.
    let mut steps = Vec::new();
    let mut largest_step: Option<&Segment> = None;
    for (k, seg) in segments.iter().enumerate() {
        let SegmentKind::Step {
            demand_before_deg,
            demand_after_deg,
        } = seg.kind
        else {
            continue;
        };
        // The level before the step: the end of the hold before it, or of the
        // previous step when the two are contiguous; straight out of a moving
        // demand, the last sample before the step.
        let lo = match k.checked_sub(1).map(|j| &segments[j]) {
            None => 0,
            Some(p) if p.end < seg.start => p.end,
            Some(p) if matches!(p.kind, SegmentKind::Step { .. }) => p.start,
            Some(_) => seg.start - 1,
        };
        let pre = &pos[lo.min(seg.start - 1)..seg.start];
        let n_pre = ((pre.len() as f64 * opts.step.final_window_fraction).ceil() as usize)
            .clamp(1, pre.len());
        let initial = mean(&pre[pre.len() - n_pre..]);
        let m = step::step_metrics(
            &t[seg.start..seg.end],
            &pos[seg.start..seg.end],
            initial,
            demand_before_deg,
            demand_after_deg,
            &opts.step,
        );
        match m {
            Ok(m) => {
                let overshoot_pass = match m.overshoot_pct.get() {
                    Some(v) => Metric::Value(v < opts.max_overshoot_pct),
                    None => Metric::unavailable("overshoot unavailable"),
                };
                let steady_state_error_pass = match m.steady_state_error_pct.get() {
                    Some(v) => Metric::Value(v.abs() < opts.max_steady_state_error_pct),
                    None => Metric::unavailable("steady-state error unavailable"),
                };
                steps.push(StepReport {
                    metrics: m,
                    overshoot_pass,
                    steady_state_error_pass,
                });
            }
            Err(e) => {
                let why = e.to_string();
                let u = || Metric::unavailable(&why);
                steps.push(StepReport {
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
                });
            }
        }
        let amp = (demand_after_deg - demand_before_deg).abs();
        if largest_step.is_none_or(|s| match s.kind {
            SegmentKind::Step {
                demand_before_deg: b,
                demand_after_deg: a,
            } => amp > (a - b).abs(),
            _ => false,
        }) {
            largest_step = Some(seg);
        }
    }
    let steps = if steps.is_empty() {
        Metric::unavailable("no step found in demand_pos")
    } else {
        Metric::Value(steps)
    };

    // Peak rate and acceleration from the largest step.
    let (peak_rate_deg_s, peak_acc_deg_s2, peak_rate_test) = match largest_step {
        None => {
            let why = "no step found in demand_pos (the seed's test is a 90° step)";
            (
                Metric::unavailable(why),
                Metric::unavailable(why),
                Metric::unavailable(why),
            )
        }
        Some(seg) => {
            let (src, rate_sig): (&'static str, Vec<f64>) = match vel {
                Some(v) => ("vel", v[seg.start..seg.end].to_vec()),
                None => ("pos", derivative(&pos[seg.start..seg.end], 1.0 / fs, 1)),
            };
            let amp = match seg.kind {
                SegmentKind::Step {
                    demand_before_deg: b,
                    demand_after_deg: a,
                } => a - b,
                _ => 0.0,
            };
            if amp.abs() < 45.0 {
                warnings.push(format!(
                    "peak rate and acceleration come from a {amp:.2}° step; the seed's test uses 90°"
                ));
            }
            match rate::peak_rate_and_acc(&t[seg.start..seg.end], &rate_sig, PEAK_RATE_RESAMPLE_HZ)
            {
                Ok(p) => (
                    Metric::Value(p.peak_rate_deg_s),
                    Metric::Value(p.peak_acc_deg_s2),
                    Metric::Value(PeakRateTest {
                        t_start_s: seg.t_start_s,
                        amplitude_deg: amp,
                        rate_source: src,
                        resample_hz: p.resample_hz,
                    }),
                ),
                Err(e) => {
                    let w = e.to_string();
                    (
                        Metric::unavailable(&w),
                        Metric::unavailable(&w),
                        Metric::unavailable(w),
                    )
                }
            }
        }
    };

    // Sine dwells.
    let mut dwells = Vec::new();
    let mut stiction_dwells = Vec::new();
    let mut inner_loop = Vec::new();
    for seg in &segments {
        let SegmentKind::SineDwell {
            freq_hz,
            amplitude_deg,
        } = seg.kind
        else {
            continue;
        };
        let period_s = 1.0 / freq_hz;
        let keep_s = (seg.t_end_s - seg.t_start_s) - 3.0 * period_s;
        let skip_s = opts.dwell_settle_s.max(period_s).min(keep_s).max(0.0);
        let skip = (skip_s * fs).round() as usize;
        let a = (seg.start + skip).min(seg.end);
        let (ts, ds, ps) = (&t[a..seg.end], &demand[a..seg.end], &pos[a..seg.end]);
        let f = sine::estimate_frequency_hz(ts, ds).unwrap_or(freq_hz);
        match sine::dwell_response(ts, ds, ps, f) {
            Ok(p) => dwells.push(DwellReport {
                t_start_s: ts[0],
                coherence: stiction::coherence_at(ds, ps, fs, f).into(),
                point: p,
            }),
            Err(e) => warnings.push(format!(
                "sine dwell at {:.3} s ({freq_hz:.3} Hz) skipped: {e}",
                seg.t_start_s
            )),
        }
        if amplitude_deg <= opts.stiction.low_amplitude_deg {
            let r = &t[seg.start..seg.end];
            // (with room for the fitted frequency's rounding)
            if f <= opts.stiction.max_freq_hz * (1.0 + 1e-6) {
                match stiction::dwell_stiction(
                    r,
                    &demand[seg.start..seg.end],
                    &pos[seg.start..seg.end],
                    f,
                    amplitude_deg,
                    &opts.stiction,
                ) {
                    Ok(s) => stiction_dwells.push((s, seg.t_end_s - seg.t_start_s)),
                    Err(e) => {
                        warnings.push(format!("stiction at {:.3} s skipped: {e}", seg.t_start_s))
                    }
                }
            }
            if let (Some(dd), Some(dpm)) = (dp_demand, dp) {
                inner_loop.push(InnerLoopDwell {
                    t_start_s: seg.t_start_s,
                    freq_hz: f,
                    amplitude_bar: sine::fit_sine(r, &dd[seg.start..seg.end], f, 1)
                        .map(|s| s.amplitudes[0])
                        .into(),
                    coherence: stiction::coherence_at(
                        &dd[seg.start..seg.end],
                        &dpm[seg.start..seg.end],
                        fs,
                        f,
                    )
                    .into(),
                });
            }
        }
    }
    // Inner-loop test proper (seed Fig. 2: outer loop open, sine on the
    // pressure demand): dwells of `dp_demand` where `demand_pos` holds.
    if let (Some(dd), Some(dpm)) = (dp_demand, dp)
        && let Ok(segs) = segment::detect_segments(t, dd, &opts.segment)
    {
        for seg in segs {
            let SegmentKind::SineDwell {
                freq_hz,
                amplitude_deg,
            } = seg.kind
            else {
                continue;
            };
            if segments
                .iter()
                .any(|s| s.start < seg.end && seg.start < s.end)
            {
                continue;
            }
            let f = sine::estimate_frequency_hz(&t[seg.start..seg.end], &dd[seg.start..seg.end])
                .unwrap_or(freq_hz);
            inner_loop.push(InnerLoopDwell {
                t_start_s: seg.t_start_s,
                freq_hz: f,
                amplitude_bar: Metric::Value(amplitude_deg),
                coherence: stiction::coherence_at(
                    &dd[seg.start..seg.end],
                    &dpm[seg.start..seg.end],
                    fs,
                    f,
                )
                .into(),
            });
        }
    }
    inner_loop.sort_by(|a, b| a.t_start_s.total_cmp(&b.t_start_s));
    let stiction = Metric::Value(StictionReport {
        dwells: stiction_dwells.iter().map(|d| d.0.clone()).collect(),
        inner_loop,
        stiction_index_pct: stiction::stiction_index_pct(&stiction_dwells),
        stiction_index_definition: stiction::STICTION_INDEX_DEFINITION,
    });

    // Group dwells by amplitude (5 %), one response per amplitude.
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
    let mut responses: Vec<FrequencyResponse> = groups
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
            frf::summarise("sine_dwell", amp, &pts, opts.min_coherence)
        })
        .collect();
    let n_dwell_groups = responses.len();
    // Sweeps: the local estimate (default) or Welch, on the band the sweep
    // excites.
    for seg in &segments {
        let SegmentKind::Sweep { amplitude_deg } = seg.kind else {
            continue;
        };
        match sweep_points(
            &t[seg.start..seg.end],
            &demand[seg.start..seg.end],
            &pos[seg.start..seg.end],
            fs,
            opts,
        ) {
            Ok(SweepPoints {
                estimator,
                points: pts,
                left_out,
                ..
            }) => {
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
                    continue;
                }
                for w in left_out {
                    warnings.push(format!("sweep at {:.3} s: {w}", seg.t_start_s));
                }
                responses.push(frf::summarise(
                    estimator,
                    amplitude_deg,
                    &pts,
                    opts.min_coherence,
                ));
            }
            Err(e) => warnings.push(format!("sweep at {:.3} s skipped: {e}", seg.t_start_s)),
        }
    }
    let count_trusted =
        |r: &FrequencyResponse| r.points.iter().filter(|p| p.gain.value().is_some()).count();
    let main = if n_dwell_groups > 0 {
        (0..n_dwell_groups).max_by_key(|&i| (count_trusted(&responses[i]), std::cmp::Reverse(i)))
    } else {
        (0..responses.len()).max_by_key(|&i| (count_trusted(&responses[i]), std::cmp::Reverse(i)))
    };
    let frequency_response = match main {
        Some(i) => Metric::Value(responses[i].clone()),
        None => Metric::unavailable("no sine dwell or sweep found in demand_pos"),
    };
    let amplitude_dependence = responses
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
        .collect();
    let sizing = match (&opts.uut, peak_rate_deg_s.get(), peak_acc_deg_s2.get()) {
        (None, _, _) => Metric::unavailable("no UUT envelope given"),
        (Some(u), Some(v), Some(a)) => Metric::Value(frf::sizing_check(v, a, u)),
        _ => Metric::unavailable(format!(
            "sizing needs the peak rate and acceleration: {}",
            peak_rate_deg_s.reason().unwrap_or("")
        )),
    };
    let closed_loop_spec = match (&opts.spec, &frequency_response) {
        (None, _) => Metric::unavailable("no ε and Δε given"),
        (Some(s), Metric::Value(fr)) => frf::closed_loop_spec(fr, s).into(),
        (Some(_), Metric::Unavailable(why)) => Metric::unavailable(why.clone()),
    };
    RunReport {
        segments,
        steps,
        frequency_response,
        amplitude_dependence,
        dwells,
        peak_rate_deg_s,
        peak_acc_deg_s2,
        peak_rate_test,
        sizing,
        closed_loop_spec,
        stiction,
        warnings,
    }
}

fn num(m: &Metric<f64>, unit: &str, digits: usize) -> String {
    match m {
        Metric::Value(v) => format!("{v:.digits$}{unit}"),
        Metric::Unavailable(r) => format!("unavailable ({r})"),
    }
}

fn verdict(m: &Metric<bool>) -> &'static str {
    match m {
        Metric::Value(true) => "PASS",
        Metric::Value(false) => "FAIL",
        Metric::Unavailable(_) => "n/a",
    }
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Segments: {}", self.segments.len())?;
        writeln!(
            f,
            "Step response (seed 2.2.2; limits: overshoot < 10 %, steady-state error < 10 % of step)"
        )?;
        match &self.steps {
            Metric::Unavailable(r) => writeln!(f, "  unavailable ({r})")?,
            Metric::Value(steps) => {
                for s in steps {
                    let m = &s.metrics;
                    writeln!(
                        f,
                        "  step at {:.3} s, {:+.3} deg:",
                        m.t_start_s, m.amplitude_deg
                    )?;
                    writeln!(
                        f,
                        "    rise time 10-90 %     {}",
                        num(&m.rise_time_s, " s", 4)
                    )?;
                    writeln!(
                        f,
                        "    overshoot             {}  [{}]",
                        num(&m.overshoot_pct, " %", 2),
                        verdict(&s.overshoot_pass)
                    )?;
                    writeln!(
                        f,
                        "    settling ±1 %         {}",
                        num(&m.settling_time_s, " s", 4)
                    )?;
                    writeln!(
                        f,
                        "    settling (MATLAB 2 % of peak error) {}",
                        num(&m.settling_time_matlab_s, " s", 4)
                    )?;
                    writeln!(
                        f,
                        "    steady-state error    {} ({})  [{}]",
                        num(&m.steady_state_error_deg, " deg", 4),
                        num(&m.steady_state_error_pct, " %", 2),
                        verdict(&s.steady_state_error_pass)
                    )?;
                }
            }
        }
        writeln!(f, "Frequency response (seed 2.2.3)")?;
        match &self.frequency_response {
            Metric::Unavailable(r) => writeln!(f, "  unavailable ({r})")?,
            Metric::Value(fr) => {
                writeln!(
                    f,
                    "  estimator {}, amplitude {:.3} deg, {} points",
                    fr.estimator,
                    fr.amplitude_deg,
                    fr.points.len()
                )?;
                writeln!(
                    f,
                    "  bandwidth (gain 0.707)  {}",
                    num(&fr.bandwidth_hz, " Hz", 3)
                )?;
                writeln!(
                    f,
                    "  resonance peak          {} at {}",
                    num(&fr.resonance_peak, "", 3),
                    num(&fr.resonance_freq_hz, " Hz", 3)
                )?;
                writeln!(
                    f,
                    "  low-frequency gain      {}",
                    num(&fr.low_frequency_gain, "", 4)
                )?;
                if fr.points.len() <= 40 {
                    writeln!(f, "    freq_hz    gain   phase_deg  delay_ms  coherence")?;
                    for p in &fr.points {
                        match (p.gain.get(), p.phase_deg.get(), p.delay_s.get()) {
                            (Some(g), Some(ph), Some(d)) => writeln!(
                                f,
                                "    {:8.3} {:7.4} {:10.2} {:9.3}  {}",
                                p.freq_hz,
                                g,
                                ph,
                                d * 1e3,
                                num(&p.coherence, "", 3)
                            )?,
                            _ => writeln!(
                                f,
                                "    {:8.3}  {}",
                                p.freq_hz,
                                p.gain.reason().unwrap_or("")
                            )?,
                        }
                    }
                }
            }
        }
        for a in &self.amplitude_dependence {
            writeln!(
                f,
                "  amplitude {:.3} deg ({}): bandwidth {}, Eq. 2 limit {}",
                a.response.amplitude_deg,
                a.response.estimator,
                num(&a.response.bandwidth_hz, " Hz", 3),
                num(&a.eq2_max_bandwidth_hz, " Hz", 3)
            )?;
        }
        writeln!(f, "Peak rate and acceleration (seed 2.2.1, 450 Hz)")?;
        writeln!(f, "  Vmax {}", num(&self.peak_rate_deg_s, " deg/s", 2))?;
        writeln!(f, "  Amax {}", num(&self.peak_acc_deg_s2, " deg/s^2", 1))?;
        match &self.sizing {
            Metric::Value(s) => writeln!(
                f,
                "Sizing (seed 4.1): Vmax >= {:.2} deg/s [{}], Amax >= {:.1} deg/s^2 [{}]",
                s.required_rate_deg_s,
                if s.rate_pass { "PASS" } else { "FAIL" },
                s.required_acc_deg_s2,
                if s.acc_pass { "PASS" } else { "FAIL" }
            )?,
            Metric::Unavailable(r) => writeln!(f, "Sizing (seed 4.1): unavailable ({r})")?,
        }
        match &self.closed_loop_spec {
            Metric::Value(s) => writeln!(
                f,
                "Closed-loop spec (seed Fig. 24, α = {:.4}): gain [{}], phase [{}], worst at {:.3} Hz ({} ratio {:.3}) => {}",
                s.alpha,
                if s.gain_pass { "PASS" } else { "FAIL" },
                if s.phase_pass { "PASS" } else { "FAIL" },
                s.worst_freq_hz,
                s.worst_criterion,
                s.worst_ratio,
                if s.pass { "PASS" } else { "FAIL" }
            )?,
            Metric::Unavailable(r) => {
                writeln!(f, "Closed-loop spec (seed Fig. 24): unavailable ({r})")?
            }
        }
        match &self.stiction {
            Metric::Value(s) => {
                writeln!(
                    f,
                    "Stiction (seed 2.1.1): index {}",
                    num(&s.stiction_index_pct, " %", 2)
                )?;
                for d in &s.dwells {
                    writeln!(
                        f,
                        "  dwell {:.3} s, {:.3} Hz, {:.3} deg: stuck {:.1} %, breakaway demand rate {}",
                        d.t_start_s,
                        d.freq_hz,
                        d.amplitude_deg,
                        100.0 * d.stuck_time_fraction,
                        num(&d.breakaway_demand_rate_deg_s, " deg/s", 3)
                    )?;
                }
                for d in &s.inner_loop {
                    writeln!(
                        f,
                        "  inner loop {:.3} s, {:.3} Hz, {}: coherence {}",
                        d.t_start_s,
                        d.freq_hz,
                        num(&d.amplitude_bar, " bar", 3),
                        num(&d.coherence, "", 3)
                    )?;
                }
            }
            Metric::Unavailable(r) => writeln!(f, "Stiction: unavailable ({r})")?,
        }
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}
