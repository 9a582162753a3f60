//! What a fit may change: the free parameters of the model file and the
//! datasheet's untrusted ones as a default set of them.

use serde::{Deserialize, Serialize};

use super::{Model, Structure};

/// The free parameters of a fit (`[[fit.free]]` tables in the model file).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    /// Free parameters, by dotted path, with bounds in the parameter's unit.
    #[serde(default)]
    pub free: Vec<FreeParam>,
    /// The runs the parameters were last fitted on (written by `fmscope fit`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fitted_on: Vec<String>,
    /// The value each free parameter had before its first fit (the
    /// datasheet's), by dotted path; written by a fit, kept by later fits.
    /// A diagnosis refits a candidate from these as well as from the fitted
    /// values: a fit made without an effect has bent the other parameters to
    /// absorb it.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub started_from: std::collections::BTreeMap<String, f64>,
}

impl FitSpec {
    /// No free parameter.
    pub fn is_empty(&self) -> bool {
        self.free.is_empty() && self.fitted_on.is_empty() && self.started_from.is_empty()
    }
}

/// One free parameter: its dotted path (as `--set` takes it) and bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FreeParam {
    /// Dotted path, e.g. `valve.rated_flow_lpm` or `effects.valve_stiction.static_frac`.
    pub path: String,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl Model {
    /// The datasheet parameters a test engineer does not trust to better
    /// than a factor of two, as free parameters with the bounds one would
    /// choose (`fmscope model --default --free`): the valve's rated flow
    /// and leakage coefficient, the bulk modulus (hoses and entrained air
    /// lower it), the inertia (the unit under test's is rarely known), the
    /// viscous friction, the structure's gains and the dither's amplitude
    /// and phase (the table's dither runs on its own clock).
    pub fn datasheet_free(&self) -> Vec<FreeParam> {
        let fp = |path: &str, min: f64, max: f64| FreeParam {
            path: path.into(),
            min,
            max,
        };
        let around = |path: &str, lo: f64, hi: f64| {
            let v = self.param(path).unwrap_or(0.0);
            fp(path, v * lo, v * hi)
        };
        let mut out = vec![
            around("valve.rated_flow_lpm", 0.5, 2.0),
            fp(
                "valve.kc_m3_per_s_pa",
                0.0,
                (10.0 * self.valve.kc_m3_per_s_pa).max(1e-11),
            ),
            around("actuator.bulk_modulus_pa", 0.25, 1.75),
            around("load.inertia_kg_m2", 0.5, 2.0),
            fp(
                "load.viscous_n_m_s_per_rad",
                0.0,
                (4.0 * self.load.viscous_n_m_s_per_rad).max(10.0),
            ),
        ];
        let gains: &[&str] = match self.controller.structure {
            Structure::Displacement { .. } => &["kp_v_per_deg", "kd_v_per_deg_s"],
            Structure::DisplacementPressure { .. } => &[
                "kp_bar_per_deg",
                "kd_bar_per_deg_s",
                "kpp_v_per_bar",
                "ki_v_per_bar_s",
            ],
            Structure::PressureRate { .. } => &["kp_per_s", "kr_bar_per_deg_s", "kpp_v_per_bar"],
            Structure::PressureRateFf { .. } => {
                &["kp_per_s", "kr_bar_per_deg_s", "kpp_v_per_bar", "kff"]
            }
        };
        for g in gains {
            let path = format!("controller.structure.{g}");
            let v = self.param(&path).unwrap_or(0.0);
            // A gain at 0 (no derivative action) may grow to a small one.
            let (lo, hi) = if v > 0.0 {
                (0.5 * v, 2.0 * v)
            } else {
                (0.0, 1.0)
            };
            out.push(fp(&path, lo, hi));
        }
        out.push(fp(
            "controller.dither_amp_v",
            0.0,
            (2.0 * self.controller.dither_amp_v).max(0.5),
        ));
        out.push(fp(
            "controller.dither_phase_rad",
            -std::f64::consts::PI,
            std::f64::consts::PI,
        ));
        out
    }
}
