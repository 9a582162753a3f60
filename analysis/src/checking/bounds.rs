//! A fitted parameter against its bounds. A value that ends on, or within
//! reach of, a bound of its `[[fit.free]]` box is not a two-sided estimate:
//! the data may want it further, and a standard error taken there (where
//! the fit could not move on) says nothing of how far. Such a parameter is
//! marked [`Bound`], given a one-sided interval that runs to the bound, and
//! named in a warning; the warning says whether the cost is no higher at
//! the bound itself (the data's answer lies at or beyond it: widen the
//! bound if the physics allows) or only that the bound is near.

use serde::Serialize;

use fmscope_plant::Model;

use super::data::{FitResult, ParamEstimate, RunData, Subsystem};
use super::predict::subsystem_cost;
use crate::error::Result;

/// The side of its box a fitted parameter ends at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    Lower,
    Upper,
}

impl Bound {
    pub fn name(self) -> &'static str {
        match self {
            Bound::Lower => "lower",
            Bound::Upper => "upper",
        }
    }
}

/// Within this share of the box's span of a bound, a value is at the
/// bound: closer than the finite-difference steps and the polish of a fit
/// can tell apart, whatever its standard error claims.
pub const NEAR_SPAN: f64 = 0.01;

/// Within this many standard errors of a bound, a value is at the bound:
/// its two-sided interval would cross it.
pub const NEAR_SIGMA: f64 = 2.0;

/// Normal quantiles of the two-sided and of the one-sided 95 % interval.
const Z_TWO_SIDED: f64 = 1.959_963_985;
const Z_ONE_SIDED: f64 = 1.644_853_627;

/// Every bound warning starts so ([`note_bounds`] replaces them all).
const WARNING_HEAD: &str = "at its bound: ";

impl ParamEstimate {
    /// An estimate of `value` ± `std_error` (1σ) in `[min, max]`, its
    /// [`Bound`] and interval set ([`ParamEstimate::refresh`]).
    pub fn new(path: &str, start: f64, value: f64, std_error: f64, min: f64, max: f64) -> Self {
        let mut p = ParamEstimate {
            path: path.to_string(),
            start,
            value,
            std_error,
            min,
            max,
            at_bound: None,
            interval_95: [min, max],
        };
        p.refresh();
        p
    }

    /// Recomputes [`ParamEstimate::at_bound`] and the 95 % interval from
    /// the value, the standard error and the box (after a polish moved the
    /// value). An unknown standard error (not finite, or `f64::MAX`) gives
    /// the whole box, and only the span's reach marks a bound.
    pub fn refresh(&mut self) {
        let span = self.max - self.min;
        let known = self.std_error.is_finite() && self.std_error < f64::MAX;
        let se = if known {
            self.std_error.max(0.0)
        } else {
            f64::INFINITY
        };
        let reach = (NEAR_SPAN * span).max(if known { NEAR_SIGMA * se } else { 0.0 });
        let (to_lo, to_hi) = (self.value - self.min, self.max - self.value);
        self.at_bound = if to_hi.min(to_lo) > reach {
            None
        } else if to_hi <= to_lo {
            Some(Bound::Upper)
        } else {
            Some(Bound::Lower)
        };
        let clip = |v: f64| v.clamp(self.min, self.max);
        self.interval_95 = match self.at_bound {
            None => [
                clip(self.value - Z_TWO_SIDED * se),
                clip(self.value + Z_TWO_SIDED * se),
            ],
            Some(Bound::Upper) => [clip(self.value - Z_ONE_SIDED * se), self.max],
            Some(Bound::Lower) => [self.min, clip(self.value + Z_ONE_SIDED * se)],
        };
    }
}

/// Marks every parameter of `r` against its bounds and replaces `r`'s bound
/// warnings by one per parameter at a bound. `cost_at` costs `model` (the
/// fitted model, of cost `cost`) with one parameter moved onto its bound,
/// on the same measure; `None` where that cannot be costed (the warning
/// then says only that the bound is near). Idempotent: a fit that polishes
/// its values after the first call calls it again.
pub fn note_bounds(
    model: &Model,
    cost: f64,
    r: &mut FitResult,
    cost_at: &dyn Fn(&Model) -> Option<f64>,
) {
    r.warnings.retain(|w| !w.starts_with(WARNING_HEAD));
    for p in r.params.iter_mut() {
        p.refresh();
        let Some(side) = p.at_bound else { continue };
        let edge = match side {
            Bound::Lower => p.min,
            Bound::Upper => p.max,
        };
        let beyond = if p.value == edge {
            Some(true)
        } else {
            model
                .with_params(&[(p.path.as_str(), edge)])
                .ok()
                .and_then(|m| cost_at(&m))
                .map(|c| c <= cost * (1.0 + 1e-9))
        };
        r.warnings.push(format!(
            "{WARNING_HEAD}{} ends at {:.6e}, {} its {} bound {:.6e}; its 95 % interval is one-sided, [{:.6e}, {:.6e}]; {}",
            p.path,
            p.value,
            if p.value == edge { "on" } else { "near" },
            side.name(),
            edge,
            p.interval_95[0],
            p.interval_95[1],
            match beyond {
                Some(true) => "the cost is no higher on the bound: the data's answer lies on it or beyond; widen the bound in [[fit.free]] if the physics allows",
                Some(false) => "the cost rises on the bound, so the least is inside, but closer to it than the fit can resolve",
                None => "the cost on the bound could not be taken",
            }
        ));
    }
}

/// [`note_bounds`] on the standard measure ([`subsystem_cost`]), the one
/// a polish of the stiction levels leaves a fit's values on.
pub fn note_bounds_standard(
    model: &Model,
    sub: Subsystem,
    runs: &[RunData],
    r: &mut FitResult,
) -> Result<()> {
    let cost_at = |m: &Model| subsystem_cost(m, sub, runs).ok().filter(|c| c.is_finite());
    note_bounds(model, subsystem_cost(model, sub, runs)?, r, &cost_at);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interior_value_has_a_two_sided_interval_clipped_to_its_box() {
        let p = ParamEstimate::new("a", 0.0, 0.5, 0.1, 0.0, 1.0);
        assert_eq!(p.at_bound, None);
        assert!((p.interval_95[0] - (0.5 - 0.196)).abs() < 1e-3);
        assert!((p.interval_95[1] - (0.5 + 0.196)).abs() < 1e-3);
        // 0.45 from the upper bound, σ 0.3: the two-sided interval would
        // cross it, so the value is at the bound.
        let q = ParamEstimate::new("a", 0.0, 0.55, 0.3, 0.0, 1.0);
        assert_eq!(q.at_bound, Some(Bound::Upper));
    }

    #[test]
    fn a_value_within_a_hundredth_of_the_span_is_at_its_bound_however_small_its_error() {
        // The diagnosis's stiction ended at 0.0597 of [1e-5, 0.06] with a
        // standard error of 1e-5, reported as an ordinary estimate.
        let p = ParamEstimate::new("s", 0.02, 0.0597, 1e-5, 1e-5, 0.06);
        assert_eq!(p.at_bound, Some(Bound::Upper));
        assert_eq!(p.interval_95[1], 0.06);
        assert!((p.interval_95[0] - (0.0597 - 1.645e-5)).abs() < 1e-8);
        let q = ParamEstimate::new("s", 0.02, 2e-4, 1e-5, 1e-5, 0.06);
        assert_eq!(q.at_bound, Some(Bound::Lower));
        assert_eq!(q.interval_95[0], 1e-5);
        // Just outside the 1 % reach, with a small error: interior.
        let r = ParamEstimate::new("s", 0.02, 0.0593, 1e-5, 1e-5, 0.06);
        assert_eq!(r.at_bound, None);
    }

    #[test]
    fn an_unknown_error_gives_the_whole_box() {
        let p = ParamEstimate::new("a", 0.0, 0.5, f64::MAX, 0.0, 1.0);
        assert_eq!(p.interval_95, [0.0, 1.0]);
    }
}
