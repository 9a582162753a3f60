//! Stiction signatures (seed 2.1.1, Figs. 3–6): stuck time and breakaway
//! demanded velocity in low-amplitude sine dwells, inner-loop coherence, and
//! one per-run stiction index.

use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::measures::welch::{WelchOptions, cross_spectra};
use crate::metric::Metric;
use crate::signal::{check_finite, check_same_len, check_time, derivative};

/// Thresholds of the stiction signatures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StictionOptions {
    /// Dwells with a demanded amplitude at or below this are "low amplitude"
    /// \[deg\] (default 1.0; the seed's outer-loop test uses 0.25°).
    pub low_amplitude_deg: f64,
    /// The axis is stuck while |measured velocity| is below this fraction of
    /// the demanded velocity amplitude 2πfA (default 0.1).
    pub stuck_rate_fraction: f64,
    /// Only samples where |demanded velocity| exceeds this fraction of 2πfA
    /// count (default 0.2): near the demand's reversals a healthy axis is
    /// slow too, and its phase lag must not read as stuck.
    pub moving_demand_fraction: f64,
    /// Shortest stuck episode that counts as a stick for the breakaway
    /// velocity, as a fraction of the period (default 0.05).
    pub min_stick_period_fraction: f64,
    /// Highest dwell frequency analysed for stuck time and breakaway \[Hz\]
    /// (default 1.0, the seed's outer-loop stiction test). WARNING: the
    /// moving-demand mask assumes the axis lags the demand by less than
    /// about 5°; at higher frequencies a healthy axis's lag reads as stuck.
    pub max_freq_hz: f64,
}

impl Default for StictionOptions {
    fn default() -> Self {
        Self {
            low_amplitude_deg: 1.0,
            stuck_rate_fraction: 0.1,
            moving_demand_fraction: 0.2,
            min_stick_period_fraction: 0.05,
            max_freq_hz: 1.0,
        }
    }
}

/// Stiction signatures of one low-amplitude sine dwell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DwellStiction {
    /// Start of the dwell \[s\].
    pub t_start_s: f64,
    /// Dwell frequency \[Hz\].
    pub freq_hz: f64,
    /// Demanded amplitude \[deg\].
    pub amplitude_deg: f64,
    /// Stuck-time fraction \[0, 1\]: of the samples where the demand moves
    /// (|demanded velocity| > `moving_demand_fraction` 2πfA), the share where
    /// the axis does not (|velocity| < `stuck_rate_fraction` 2πfA).
    pub stuck_time_fraction: f64,
    /// Median |demanded velocity| at the end of stick episodes \[deg/s\]: the
    /// velocity the demand had reached when the axis broke away (seed Fig. 6:
    /// ≈ 1 °/s).
    pub breakaway_demand_rate_deg_s: Metric<f64>,
    /// Number of stick episodes.
    pub stick_episodes: usize,
}

/// Velocities \[deg/s\] of `x` by the symmetric difference over ±0.5 % of the
/// dwell period (zero phase; averages sensor noise).
fn dwell_velocity(x: &[f64], fs_hz: f64, freq_hz: f64) -> Vec<f64> {
    let k = ((0.005 * fs_hz / freq_hz).round() as usize).max(1);
    derivative(x, 1.0 / fs_hz, k)
}

/// Stiction signatures of the dwell `demand`, `pos` \[deg\] sampled at `t`,
/// at `freq_hz` with demanded amplitude `amplitude_deg`.
pub fn dwell_stiction(
    t: &[f64],
    demand: &[f64],
    pos: &[f64],
    freq_hz: f64,
    amplitude_deg: f64,
    opts: &StictionOptions,
) -> Result<DwellStiction> {
    check_time(t)?;
    check_finite("demand_pos", demand)?;
    check_finite("pos", pos)?;
    check_same_len("demand_pos", demand, "pos", pos)?;
    check_same_len("t", t, "pos", pos)?;
    let periods = (t[t.len() - 1] - t[0]) * freq_hz;
    if periods < 1.0 || t.len() < 20 {
        return Err(AnalysisError::TooShort {
            what: "stiction dwell",
            needed: "1 period and 20 samples".into(),
            got: format!("{periods:.2} periods, {} samples", t.len()),
        });
    }
    if !(amplitude_deg > 0.0 && freq_hz > 0.0) {
        return Err(AnalysisError::Degenerate(
            "stiction dwell: zero amplitude or frequency".into(),
        ));
    }
    let fs = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    let vd_amp = 2.0 * std::f64::consts::PI * freq_hz * amplitude_deg;
    let v = dwell_velocity(pos, fs, freq_hz);
    let vd = dwell_velocity(demand, fs, freq_hz);
    let stuck_thr = opts.stuck_rate_fraction * vd_amp;
    let moving_thr = opts.moving_demand_fraction * vd_amp;
    let (mut moving, mut stuck) = (0usize, 0usize);
    for (a, d) in v.iter().zip(&vd) {
        if d.abs() > moving_thr {
            moving += 1;
            if a.abs() < stuck_thr {
                stuck += 1;
            }
        }
    }
    // Stick episodes: runs of |v| < threshold at least min_stick long.
    let min_len = (opts.min_stick_period_fraction * fs / freq_hz).ceil() as usize;
    let mut breakaways = Vec::new();
    let mut run = 0usize;
    for i in 0..v.len() {
        if v[i].abs() < stuck_thr {
            run += 1;
        } else {
            if run >= min_len.max(1) && run < i {
                breakaways.push(vd[i].abs());
            }
            run = 0;
        }
    }
    let stick_episodes = breakaways.len();
    breakaways.sort_by(f64::total_cmp);
    let breakaway_demand_rate_deg_s = if breakaways.is_empty() {
        Metric::unavailable("no stick episode: the axis never stayed stuck for 5 % of a period")
    } else {
        let m = breakaways.len();
        Metric::Value(if m % 2 == 1 {
            breakaways[m / 2]
        } else {
            0.5 * (breakaways[m / 2 - 1] + breakaways[m / 2])
        })
    };
    Ok(DwellStiction {
        t_start_s: t[0],
        freq_hz,
        amplitude_deg,
        stuck_time_fraction: if moving > 0 {
            stuck as f64 / moving as f64
        } else {
            0.0
        },
        breakaway_demand_rate_deg_s,
        stick_episodes,
    })
}

/// Fewest Welch averages for a coherence estimate (with one segment the
/// coherence is 1 whatever the data).
pub const MIN_COHERENCE_SEGMENTS: usize = 8;

/// Magnitude-squared coherence between `input` and `output` at the
/// excitation frequency `freq_hz` (the inner-loop test of seed Figs. 3–4:
/// `dp_demand` → `dp`), from the one Welch estimator. Each segment spans a
/// whole number `m` of periods (2 ≤ m ≤ 4, as many as allow
/// [`MIN_COHERENCE_SEGMENTS`] half-overlapping segments), so the excitation
/// falls on bin `m`; a dwell shorter than 8 segments of 2 periods is too short.
pub fn coherence_at(input: &[f64], output: &[f64], fs_hz: f64, freq_hz: f64) -> Result<f64> {
    check_finite("dp_demand", input)?;
    check_finite("dp", output)?;
    check_same_len("dp_demand", input, "dp", output)?;
    let period = fs_hz / freq_hz;
    let periods_total = input.len() as f64 / period;
    let m = ((2.0 * periods_total / (MIN_COHERENCE_SEGMENTS + 1) as f64).floor()).min(4.0);
    let nperseg = (m * period).round() as usize;
    let needed = (2.0 * period).ceil() as usize;
    if m < 2.0
        || nperseg < needed.max(8)
        || WelchOptions::half_overlap(nperseg).segments(input.len()) < MIN_COHERENCE_SEGMENTS
    {
        return Err(AnalysisError::TooShort {
            what: "coherence at the excitation frequency",
            needed: format!(
                "{} samples ({} segments of 2 periods)",
                needed * (MIN_COHERENCE_SEGMENTS + 1) / 2,
                MIN_COHERENCE_SEGMENTS
            ),
            got: format!("{} samples", input.len()),
        });
    }
    let s = cross_spectra(input, output, fs_hz, &WelchOptions::half_overlap(nperseg))?;
    let k = ((freq_hz * nperseg as f64 / fs_hz).round() as usize).min(s.freq_hz.len() - 1);
    Ok(s.coherence()[k])
}

/// What the per-run stiction index means (reported beside it).
pub const STICTION_INDEX_DEFINITION: &str = "stuck-time fraction of the low-amplitude (<= 1 deg), low-frequency (<= 1 Hz) sine dwells, time-weighted mean, in % of the time the demand moves (0 % = never stuck, 100 % = never moved)";

/// The per-run stiction index \[%\]: the duration-weighted mean of
/// [`DwellStiction::stuck_time_fraction`] over the given dwells, times 100.
/// See [`STICTION_INDEX_DEFINITION`].
pub fn stiction_index_pct(dwells: &[(DwellStiction, f64)]) -> Metric<f64> {
    let w: f64 = dwells.iter().map(|d| d.1).sum();
    if dwells.is_empty() || w <= 0.0 {
        return Metric::unavailable("no low-amplitude sine dwell in the run");
    }
    Metric::Value(
        100.0
            * dwells
                .iter()
                .map(|(d, dur)| d.stuck_time_fraction * dur)
                .sum::<f64>()
            / w,
    )
}
