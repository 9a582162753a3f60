//! A sweep segment's raw frequency-response points, by the local estimate or
//! Welch, only where the demand excites the axis.

use crate::error::AnalysisError;
use crate::measures::band;
use crate::measures::frf::{self, ResponsePoint};
use crate::measures::lpm::{self, LocalEstimate, LocalOptions};
use crate::measures::welch::{self, WelchOptions};

use super::ReportOptions;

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
    match opts.estimator {
        frf::Estimator::Local(lo) => local_sweep_points(u, y, fs, (f_lo, f_hi), band, &lo),
        est @ (frf::Estimator::H1 | frf::Estimator::H2) => {
            welch_sweep_points(u, y, fs, (f_lo, f_hi), band, est, opts.welch_segment_s)
        }
    }
}

/// The local estimate's points on the band, with the excited parts of it
/// left out for the transient.
fn local_sweep_points(
    u: &[f64],
    y: &[f64],
    fs: f64,
    (f_lo, f_hi): (f64, f64),
    band: Option<band::SweepBand>,
    lo: &LocalOptions,
) -> Result<SweepPoints, AnalysisError> {
    let len = u.len();
    // A periodic demand (a multisine) is estimated on its whole
    // periods, so that its DFT is empty between the lines.
    let whole = match band {
        None => band::period_samples(u).map_or(len, |p| len / p * p),
        Some(_) => len,
    };
    let lf = lpm::local_frf(&u[..whole], &y[..whole], fs, f_lo, f_hi, lo)?;
    let points = frf::local_points(&lf.estimates);
    let left_out = left_out_for_the_transient(&lf.estimates, &points);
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

/// The excited frequencies below the first point and above the last, said
/// for the user: the demand there sits too close to an end of the record.
fn left_out_for_the_transient(est: &[LocalEstimate], points: &[ResponsePoint]) -> Vec<String> {
    let mut left_out = Vec::new();
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return left_out;
    };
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
    left_out
}

/// Welch's H1 or H2 on the band, with segments of `segment_s` cut down so
/// that at least 8 are averaged.
fn welch_sweep_points(
    u: &[f64],
    y: &[f64],
    fs: f64,
    (f_lo, f_hi): (f64, f64),
    band: Option<band::SweepBand>,
    est: frf::Estimator,
    segment_s: f64,
) -> Result<SweepPoints, AnalysisError> {
    let len = u.len();
    let nperseg = ((segment_s * fs).round() as usize).min(2 * len / 9);
    if nperseg < 64 {
        return Err(AnalysisError::TooShort {
            what: "Welch estimate of a sweep",
            needed: "8 segments of 64 samples".into(),
            got: format!("{len} samples"),
        });
    }
    let s = welch::cross_spectra(u, y, fs, &WelchOptions::half_overlap(nperseg))?;
    Ok(SweepPoints {
        estimator: est.name(),
        points: frf::welch_points(&s, f_lo.max(fs / nperseg as f64), f_hi, est),
        band,
        left_out: vec![],
    })
}
