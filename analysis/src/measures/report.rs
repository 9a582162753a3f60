//! One run in, one report out: [`analyse_run`] segments the run, computes
//! every metric of the seed that its channels allow, and says for each item
//! it cannot compute why not.

mod channels;
mod checks;
mod display;
mod dwells;
mod peaks;
mod response;
mod steps;
mod sweep;

use serde::Serialize;

use crate::measures::frf::{
    self, FrequencyResponse, SizingCheck, SpecCheck, SpecInputs, UutEnvelope,
};
use crate::measures::segment::{self, Segment, SegmentOptions, TimeWindow};
use crate::measures::sine;
use crate::measures::step::{StepMetrics, StepOptions};
use crate::measures::stiction::{DwellStiction, StictionOptions};
use crate::metric::Metric;

pub use sweep::{SweepPoints, sweep_points};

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

/// Analyses one run: segmentation, step metrics, frequency response (sine
/// dwells and the local estimate on sweeps), peak rate and acceleration, Eq. 2,
/// sizing, the Fig. 24 specification and stiction. Never panics; every
/// item it cannot compute carries the reason.
pub fn analyse_run(signals: &RunSignals, opts: &ReportOptions) -> RunReport {
    let mut warnings = Vec::new();
    let (t, fs, demand) = match channels::timebase(signals) {
        Ok(c) => c,
        Err(why) => return RunReport::unavailable(&why, warnings),
    };
    let n = t.len();
    let vel = channels::usable("vel", signals.vel, n, &mut warnings);
    let dp = channels::usable("dp", signals.dp, n, &mut warnings);
    let dp_demand = channels::usable("dp_demand", signals.dp_demand, n, &mut warnings);
    let segments = match segments(t, demand, opts, &mut warnings) {
        Ok(s) => s,
        Err(e) => return RunReport::unavailable(&e.to_string(), warnings),
    };
    let pos = match channels::required("pos", signals.pos, t) {
        Ok(p) => p,
        Err(why) => {
            let mut r = RunReport::unavailable(&why, warnings);
            r.segments = segments;
            return r;
        }
    };
    let run = channels::Run {
        t,
        fs,
        demand,
        pos,
        vel,
        dp,
        dp_demand,
    };
    let (steps, largest_step) = steps::step_reports(&run, &segments, opts);
    let peaks = peaks::peaks_of_largest_step(&run, largest_step, &mut warnings);
    let (dwells, stiction) = dwells::dwells_and_stiction(&run, &segments, opts, &mut warnings);
    let (frequency_response, responses) =
        response::responses(&run, &segments, &dwells, opts, &mut warnings);
    RunReport {
        amplitude_dependence: checks::with_eq2_limits(responses, &peaks.acc),
        sizing: checks::sizing(opts.uut.as_ref(), &peaks),
        closed_loop_spec: checks::closed_loop_spec(opts.spec.as_ref(), &frequency_response),
        segments,
        steps,
        frequency_response,
        dwells,
        peak_rate_deg_s: peaks.rate,
        peak_acc_deg_s2: peaks.acc,
        peak_rate_test: peaks.test,
        stiction,
        warnings,
    }
}

/// The run's test segments, from the demand or from the given windows.
fn segments(
    t: &[f64],
    demand: &[f64],
    opts: &ReportOptions,
    warnings: &mut Vec<String>,
) -> Result<Vec<Segment>, crate::error::AnalysisError> {
    match &opts.segmentation {
        Segmentation::Auto => segment::detect_segments(t, demand, &opts.segment),
        Segmentation::Windows(w) => segment::segments_from_windows(t, demand, w, &opts.segment)
            .map(|(s, mut w)| {
                warnings.append(&mut w);
                s
            }),
    }
}
