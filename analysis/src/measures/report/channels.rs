//! The run's channels as the measures take them: each checked for length
//! and finite samples, the needed ones with a reason when they fail, the
//! optional ones dropped with a warning.

use crate::error::AnalysisError;
use crate::signal::{check_finite, check_same_len, sample_rate_hz};

use super::RunSignals;

/// The checked channels of a run that can be measured.
pub(super) struct Run<'a> {
    pub t: &'a [f64],
    /// Sample rate of `t` \[Hz\].
    pub fs: f64,
    pub demand: &'a [f64],
    pub pos: &'a [f64],
    pub vel: Option<&'a [f64]>,
    pub dp: Option<&'a [f64]>,
    pub dp_demand: Option<&'a [f64]>,
}

/// Time, its sample rate and the demand, which anything measured needs.
pub(super) fn timebase<'a>(
    signals: &RunSignals<'a>,
) -> Result<(&'a [f64], f64, &'a [f64]), String> {
    let t = signals
        .t
        .ok_or_else(|| AnalysisError::MissingChannel { name: "t" }.to_string())?;
    let fs = sample_rate_hz(t).map_err(|e| e.to_string())?;
    let demand = required("demand_pos", signals.demand_pos, t)?;
    Ok((t, fs, demand))
}

/// An optional channel, kept only if it has the length of `t` and finite
/// samples; otherwise dropped with a warning.
pub(super) fn usable<'a>(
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

/// A needed channel, or the reason it cannot be used.
pub(super) fn required<'a>(
    name: &'static str,
    x: Option<&'a [f64]>,
    t: &[f64],
) -> Result<&'a [f64], String> {
    let x = x.ok_or_else(|| AnalysisError::MissingChannel { name }.to_string())?;
    check_same_len(name, x, "t", t).map_err(|e| e.to_string())?;
    check_finite(name, x).map_err(|e| e.to_string())?;
    Ok(x)
}
