//! Closed-loop frequency response from a set of points: bandwidth,
//! resonance peak, low-frequency gain, Eq. 1 delays (seed 2.2.3), the
//! Eq. 2 bandwidth limit and the sizing and closed-loop specification checks
//! of seed section 4.

use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::measures::lpm::{LocalEstimate, LocalOptions};
use crate::measures::sine::{delay_from_phase_s, wrap_deg};
use crate::measures::welch::CrossSpectra;
use crate::metric::Metric;

/// Gain at which the bandwidth is read: 0.707 (seed 2.2.3, −3 dB).
pub const BANDWIDTH_GAIN: f64 = 0.707;

/// One raw estimate of the closed-loop response at a frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ResponsePoint {
    /// Frequency \[Hz\].
    pub freq_hz: f64,
    /// |measured| / |demanded|.
    pub gain: f64,
    /// Phase of measured relative to demanded \[deg\] (any branch).
    pub phase_deg: f64,
    /// Magnitude-squared coherence at this frequency (Welch), its local
    /// counterpart `|Ĝ|² / (|Ĝ|² + var Ĝ)` ([`local_points`]), or why there
    /// is none.
    pub coherence: Metric<f64>,
}

/// One reported point: gain, phase, delay, or the reason they are withheld.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrfPoint {
    /// Frequency \[Hz\].
    pub freq_hz: f64,
    /// Gain |measured| / |demanded| (seed 2.2.3).
    pub gain: Metric<f64>,
    /// Phase \[deg\], unwrapped across frequency from the lowest trusted point.
    pub phase_deg: Metric<f64>,
    /// Coherence, as in [`ResponsePoint::coherence`].
    pub coherence: Metric<f64>,
    /// Time delay \[s\] by seed Eq. 1, `Td = -phase_deg / (360 f)`.
    pub delay_s: Metric<f64>,
}

/// Summary of a closed-loop frequency response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyResponse {
    /// How the points were estimated (`sine_dwell`, `local_rational`,
    /// `local_polynomial`, `local_periodic`, `welch_h1`, `welch_h2`).
    pub estimator: &'static str,
    /// Demanded amplitude \[deg\] the points belong to (dwells: fundamental
    /// amplitude; sweeps: half the peak-to-peak demand).
    pub amplitude_deg: f64,
    /// The points, in increasing frequency.
    pub points: Vec<FrfPoint>,
    /// Bandwidth \[Hz\]: first frequency where the gain falls to 0.707,
    /// interpolated linearly between the bracketing points (seed 2.2.3).
    pub bandwidth_hz: Metric<f64>,
    /// Resonance peak: maximum gain (seed 2.2.3), refined by a parabola
    /// through the largest point and its neighbours (see [`resonance`]).
    pub resonance_peak: Metric<f64>,
    /// Frequency of the resonance peak \[Hz\].
    pub resonance_freq_hz: Metric<f64>,
    /// Low-frequency gain: the gain at the lowest trusted point (seed 4.2:
    /// it sets the steady-state error).
    pub low_frequency_gain: Metric<f64>,
}

/// Unwraps a sequence of phases \[deg\] so that consecutive values differ by
/// at most 180°; the first is wrapped into (−180, 180].
pub fn unwrap_phase_deg(phases: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(phases.len());
    let mut prev: Option<f64> = None;
    for &p in phases {
        let v = match prev {
            None => wrap_deg(p),
            Some(q) => q + wrap_deg(p - q),
        };
        out.push(v);
        prev = Some(v);
    }
    out
}

/// Summarises `points` (any order) for one amplitude; points whose coherence
/// is below `min_coherence` are reported with the reason instead of a gain
/// and are not used for bandwidth, resonance or low-frequency gain. A point
/// without a coherence estimate (a dwell too short for the Welch averages)
/// is kept; its `coherence` field says why there is none.
pub fn summarise(
    estimator: &'static str,
    amplitude_deg: f64,
    points: &[ResponsePoint],
    min_coherence: f64,
) -> FrequencyResponse {
    let mut pts: Vec<&ResponsePoint> = points
        .iter()
        .filter(|p| p.freq_hz.is_finite() && p.gain.is_finite() && p.phase_deg.is_finite())
        .collect();
    pts.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    let trusted: Vec<bool> = pts
        .iter()
        .map(|p| p.coherence.get().is_none_or(|c| c >= min_coherence))
        .collect();
    let good: Vec<&ResponsePoint> = pts
        .iter()
        .zip(&trusted)
        .filter(|(_, t)| **t)
        .map(|(p, _)| *p)
        .collect();
    let unwrapped = unwrap_phase_deg(&good.iter().map(|p| p.phase_deg).collect::<Vec<_>>());
    let mut gi = 0;
    let out_points: Vec<FrfPoint> = pts
        .iter()
        .zip(&trusted)
        .map(|(p, &ok)| {
            if ok {
                let ph = unwrapped[gi];
                gi += 1;
                FrfPoint {
                    freq_hz: p.freq_hz,
                    gain: Metric::Value(p.gain),
                    phase_deg: Metric::Value(ph),
                    coherence: p.coherence.clone(),
                    delay_s: Metric::Value(delay_from_phase_s(ph, p.freq_hz)),
                }
            } else {
                let why = format!(
                    "coherence {:.3} below {:.2}: point not trusted",
                    p.coherence.get().unwrap_or(0.0),
                    min_coherence
                );
                FrfPoint {
                    freq_hz: p.freq_hz,
                    gain: Metric::unavailable(&why),
                    phase_deg: Metric::unavailable(&why),
                    coherence: p.coherence.clone(),
                    delay_s: Metric::unavailable(why),
                }
            }
        })
        .collect();
    let f: Vec<f64> = good.iter().map(|p| p.freq_hz).collect();
    let g: Vec<f64> = good.iter().map(|p| p.gain).collect();
    let (resonance_peak, resonance_freq_hz) = match resonance(&f, &g) {
        Ok((peak, fr)) => (Metric::Value(peak), Metric::Value(fr)),
        Err(e) => (
            Metric::unavailable(e.to_string()),
            Metric::unavailable(e.to_string()),
        ),
    };
    FrequencyResponse {
        estimator,
        amplitude_deg,
        points: out_points,
        bandwidth_hz: bandwidth_hz(&f, &g).into(),
        resonance_peak,
        resonance_freq_hz,
        low_frequency_gain: g
            .first()
            .map(|&v| Metric::Value(v))
            .unwrap_or_else(|| Metric::unavailable("no trusted point")),
    }
}

/// Bandwidth \[Hz\] from gains `g` at increasing frequencies `f`: the first
/// downward crossing of [`BANDWIDTH_GAIN`], linearly interpolated (seed 2.2.3).
pub fn bandwidth_hz(f: &[f64], g: &[f64]) -> Result<f64> {
    if f.is_empty() {
        return Err(AnalysisError::Degenerate(
            "bandwidth: no trusted point".into(),
        ));
    }
    if g[0] < BANDWIDTH_GAIN {
        return Err(AnalysisError::Degenerate(format!(
            "bandwidth: the gain is already {:.3} < 0.707 at the lowest frequency {:.3} Hz",
            g[0], f[0]
        )));
    }
    for i in 1..f.len() {
        if g[i] < BANDWIDTH_GAIN {
            let w = (g[i - 1] - BANDWIDTH_GAIN) / (g[i - 1] - g[i]);
            return Ok(f[i - 1] + w * (f[i] - f[i - 1]));
        }
    }
    Err(AnalysisError::Degenerate(format!(
        "bandwidth: the gain stays at or above 0.707 up to the highest frequency measured, {:.3} Hz",
        f[f.len() - 1]
    )))
}

/// Resonance peak (maximum gain) and its frequency \[Hz\]; a parabola through
/// the largest point and its two neighbours refines both when the maximum
/// is interior and the neighbours are spaced within a factor 2.
pub fn resonance(f: &[f64], g: &[f64]) -> Result<(f64, f64)> {
    let Some(i) = (0..g.len()).max_by(|&a, &b| g[a].total_cmp(&g[b])) else {
        return Err(AnalysisError::Degenerate(
            "resonance: no trusted point".into(),
        ));
    };
    if i == 0 || i + 1 == g.len() {
        return Ok((g[i], f[i]));
    }
    // Parabola through (f[i-1], g[i-1]), (f[i], g[i]), (f[i+1], g[i+1]),
    // only where the neighbours are spaced within a factor 2 of each other:
    // on a lopsided grid the vertex can land far from any data and invent a
    // peak well above every point.
    let (x0, x1, x2) = (f[i - 1], f[i], f[i + 1]);
    let ratio = (x2 - x1) / (x1 - x0);
    if !(0.5..=2.0).contains(&ratio) {
        return Ok((g[i], f[i]));
    }
    let (y0, y1, y2) = (g[i - 1], g[i], g[i + 1]);
    let d01 = (y1 - y0) / (x1 - x0);
    let d12 = (y2 - y1) / (x2 - x1);
    let a = (d12 - d01) / (x2 - x0);
    if a >= 0.0 {
        return Ok((g[i], f[i]));
    }
    let b = d01 - a * (x0 + x1);
    let xv = (-b / (2.0 * a)).clamp(x0, x2);
    let yv = y1 + (xv - x1) * (d01 + a * (xv - x0));
    Ok((yv.max(g[i]), xv))
}

/// Which estimate of a sweep's frequency response to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// Local modelling of the full-record DFT ([`crate::measures::lpm`]): the
    /// transient and leakage are estimated and removed, so a chirp's
    /// response has no bin-to-bin ripple. The default, as the local rational
    /// method ([`LocalOptions::default`]).
    Local(LocalOptions),
    /// Welch `H1 = Pxy / Pxx`: unbiased by noise on the output (the measured
    /// position), biased low by noise on the input; leaks a chirp's
    /// non-stationary power across its segments (a gain ripple on a 30 s
    /// log chirp: docs/measurements.md).
    H1,
    /// Welch `H2 = Pyy / Pyx`: unbiased by noise on the input, biased high by
    /// noise on the output.
    H2,
}

impl Default for Estimator {
    fn default() -> Self {
        Estimator::Local(LocalOptions::default())
    }
}

impl Estimator {
    /// The name used in reports (`local_rational`, `local_polynomial`,
    /// `welch_h1`, `welch_h2`).
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Local(o) => o.name(),
            Estimator::H1 => "welch_h1",
            Estimator::H2 => "welch_h2",
        }
    }
}

/// Relative demand level below which a bin counts as not excited: its
/// power at least `1e-3` (−30 dB) of the peak over the band.
pub const MIN_EXCITATION_REL: f64 = 1e-3;

/// Raw points of the chosen Welch estimate at the bins in
/// `\[f_min_hz, f_max_hz\]` where the input carries excitation: its PSD at
/// least [`MIN_EXCITATION_REL`] of its peak over that band. (`H2` gives
/// H2; any other estimator H1.)
pub fn welch_points(
    s: &CrossSpectra,
    f_min_hz: f64,
    f_max_hz: f64,
    estimator: Estimator,
) -> Vec<ResponsePoint> {
    let band: Vec<usize> = (1..s.freq_hz.len())
        .filter(|&k| s.freq_hz[k] >= f_min_hz && s.freq_hz[k] <= f_max_hz)
        .collect();
    let peak = band.iter().map(|&k| s.pxx[k]).fold(0.0, f64::max);
    let h = match estimator {
        Estimator::H2 => s.h2(),
        _ => s.h1(),
    };
    let coh = s.coherence();
    band.into_iter()
        .filter(|&k| peak > 0.0 && s.pxx[k] >= MIN_EXCITATION_REL * peak)
        .map(|k| ResponsePoint {
            freq_hz: s.freq_hz[k],
            gain: h[k].norm(),
            phase_deg: h[k].arg().to_degrees(),
            coherence: Metric::Value(coh[k]),
        })
        .collect()
}

/// Smallest share of the demand's energy over a local window that the
/// transient term cannot represent for the bin to count as excited
/// ([`LocalEstimate::transient_free_share`]): 0.8. On log chirps of 15 and
/// 30 s through second-order axes, bins above 0.85 were close to the truth
/// and those below 0.5 far off (the chirp's last moments, whose content
/// the transient absorbs; docs/measurements.md).
pub const MIN_TRANSIENT_FREE_SHARE: f64 = 0.8;

/// Raw points of local estimates ([`crate::measures::lpm::local_frf`]) at the bins
/// where the demand carries excitation: `|U(k)|²` at least
/// [`MIN_EXCITATION_REL`] of its peak over the estimates, and at least
/// [`MIN_TRANSIENT_FREE_SHARE`] of the demand over the window told apart
/// from a transient.
///
/// The coherence of a local estimate is `|Ĝ|² / (|Ĝ|² + var Ĝ)`, with
/// `var Ĝ` the estimate's variance from the window's residual noise. Where
/// the demand's content at the bin is well separated from the transient
/// this is the magnitude-squared coherence `|ĜU|² / (|ĜU|² + σ²)` (the share
/// of the output explained by the demand); it falls where the demand
/// resembles a transient (a chirp's first and last moments), so that such
/// bins are not trusted either.
pub fn local_points(est: &[LocalEstimate]) -> Vec<ResponsePoint> {
    let peak = est.iter().map(|e| e.input_power).fold(0.0, f64::max);
    est.iter()
        .filter(|e| {
            peak > 0.0
                && e.input_power >= MIN_EXCITATION_REL * peak
                && e.transient_free_share >= MIN_TRANSIENT_FREE_SHARE
        })
        .map(|e| {
            let g2 = e.g.norm_sqr();
            ResponsePoint {
                freq_hz: e.freq_hz,
                gain: e.g.norm(),
                phase_deg: e.g.arg().to_degrees(),
                coherence: match e.g_var {
                    Some(v) if g2 + v > 0.0 => Metric::Value(g2 / (g2 + v)),
                    Some(_) => Metric::Value(0.0),
                    None => Metric::unavailable(
                        "the local model leaves no degree of freedom to estimate the noise",
                    ),
                },
            }
        })
        .collect()
}

/// [`welch_points`] with [`Estimator::H1`].
pub fn h1_points(s: &CrossSpectra, f_min_hz: f64, f_max_hz: f64) -> Vec<ResponsePoint> {
    welch_points(s, f_min_hz, f_max_hz, Estimator::H1)
}

/// Maximum closed-loop bandwidth \[Hz\] for excitation amplitude
/// `amplitude_deg` given the peak acceleration `peak_acc_deg_s2`, seed Eq. 2:
/// `fb ≤ (1/2π) sqrt(Amax / a)`.
pub fn eq2_max_bandwidth_hz(peak_acc_deg_s2: f64, amplitude_deg: f64) -> Result<f64> {
    if !(amplitude_deg.is_finite() && amplitude_deg > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "amplitude_deg",
            value: amplitude_deg,
            expected: "finite and > 0",
        });
    }
    if !(peak_acc_deg_s2.is_finite() && peak_acc_deg_s2 > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "peak_acc_deg_s2",
            value: peak_acc_deg_s2,
            expected: "finite and > 0",
        });
    }
    Ok((peak_acc_deg_s2 / amplitude_deg).sqrt() / (2.0 * std::f64::consts::PI))
}

/// The UUT's peak body rate and acceleration (seed 4.1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UutEnvelope {
    /// Peak body rate φ \[deg/s\].
    pub rate_deg_s: f64,
    /// Peak body acceleration ω̇ \[deg/s²\].
    pub acc_deg_s2: f64,
}

/// Sizing check of seed 4.1: `Vmax ≥ 1.1 φ` and `Amax ≥ 1.1 ω̇`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SizingCheck {
    /// Required peak rate 1.1 φ \[deg/s\].
    pub required_rate_deg_s: f64,
    /// Required peak acceleration 1.1 ω̇ \[deg/s²\].
    pub required_acc_deg_s2: f64,
    /// Measured Vmax \[deg/s\].
    pub peak_rate_deg_s: f64,
    /// Measured Amax \[deg/s²\].
    pub peak_acc_deg_s2: f64,
    /// `Vmax ≥ 1.1 φ`.
    pub rate_pass: bool,
    /// `Amax ≥ 1.1 ω̇`.
    pub acc_pass: bool,
    /// Both.
    pub pass: bool,
}

/// Seed 4.1 sizing check of a measured `Vmax`, `Amax` against `uut`.
pub fn sizing_check(peak_rate_deg_s: f64, peak_acc_deg_s2: f64, uut: &UutEnvelope) -> SizingCheck {
    let required_rate_deg_s = 1.1 * uut.rate_deg_s;
    let required_acc_deg_s2 = 1.1 * uut.acc_deg_s2;
    let rate_pass = peak_rate_deg_s >= required_rate_deg_s;
    let acc_pass = peak_acc_deg_s2 >= required_acc_deg_s2;
    SizingCheck {
        required_rate_deg_s,
        required_acc_deg_s2,
        peak_rate_deg_s,
        peak_acc_deg_s2,
        rate_pass,
        acc_pass,
        pass: rate_pass && acc_pass,
    }
}

/// Inputs of the closed-loop specification of seed Fig. 24.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpecInputs {
    /// Maximum orientation error ε, as a fraction of the demanded amplitude.
    pub max_orientation_error: f64,
    /// Error margin Δε, same unit (the seed suggests 60–80 % of ε).
    pub error_margin: f64,
}

/// Outcome of the seed Fig. 24 check:
/// `| |H(f)| − 1 | ≤ α = ε − Δε` for `f < 0.5 fb`, and phase lag < 90° for
/// `f < fb`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpecCheck {
    /// Gain tolerance α = ε − Δε.
    pub alpha: f64,
    /// Bandwidth fb used \[Hz\].
    pub bandwidth_hz: f64,
    /// Points checked for gain (f < 0.5 fb) and phase (f < fb).
    pub gain_points: usize,
    /// Points checked for phase.
    pub phase_points: usize,
    /// Gain criterion met.
    pub gain_pass: bool,
    /// Phase criterion met.
    pub phase_pass: bool,
    /// Both.
    pub pass: bool,
    /// Frequency \[Hz\] of the worst point: largest of `| |H|−1 | / α` (gain
    /// band) and `lag / 90°` (phase band).
    pub worst_freq_hz: f64,
    /// Which criterion the worst point is judged by (`gain` or `phase`).
    pub worst_criterion: &'static str,
    /// That ratio (> 1 fails).
    pub worst_ratio: f64,
}

/// Seed Fig. 24 check of a summarised response.
pub fn closed_loop_spec(fr: &FrequencyResponse, spec: &SpecInputs) -> Result<SpecCheck> {
    let alpha = spec.max_orientation_error - spec.error_margin;
    if !(spec.max_orientation_error.is_finite() && spec.error_margin.is_finite() && alpha > 0.0)
        || spec.error_margin < 0.0
    {
        return Err(AnalysisError::InvalidOption {
            name: "error_margin",
            value: spec.error_margin,
            expected: "0 <= Δε < ε (α = ε − Δε must be > 0)",
        });
    }
    let fb = fr.bandwidth_hz.get().ok_or_else(|| {
        AnalysisError::Degenerate(format!(
            "closed-loop specification needs the bandwidth: {}",
            fr.bandwidth_hz.reason().unwrap_or("")
        ))
    })?;
    let mut worst = (0.0f64, f64::NAN, "gain");
    let (mut ng, mut np, mut gain_pass, mut phase_pass) = (0, 0, true, true);
    for p in &fr.points {
        let (Some(g), Some(ph)) = (p.gain.get(), p.phase_deg.get()) else {
            continue;
        };
        if p.freq_hz < 0.5 * fb {
            ng += 1;
            let r = (g - 1.0).abs() / alpha;
            gain_pass &= r <= 1.0;
            if r > worst.0 || worst.1.is_nan() {
                worst = (r, p.freq_hz, "gain");
            }
        }
        if p.freq_hz < fb {
            np += 1;
            let r = (-ph).max(0.0) / 90.0;
            phase_pass &= -ph < 90.0;
            if r > worst.0 {
                worst = (r, p.freq_hz, "phase");
            }
        }
    }
    if ng == 0 {
        return Err(AnalysisError::TooShort {
            what: "closed-loop specification",
            needed: "a trusted point below half the bandwidth".into(),
            got: format!("none below {:.3} Hz", 0.5 * fb),
        });
    }
    Ok(SpecCheck {
        alpha,
        bandwidth_hz: fb,
        gain_points: ng,
        phase_points: np,
        gain_pass,
        phase_pass,
        pass: gain_pass && phase_pass,
        worst_freq_hz: worst.1,
        worst_criterion: worst.2,
        worst_ratio: worst.0,
    })
}
