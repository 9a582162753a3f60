//! The controller structures of the model file, each with its gains and
//! their defaults.

use serde::{Deserialize, Serialize};

use crate::PlantError;

/// The four controller structures of seed 4.3, each with its gains.
///
/// Errors: `e = command_pos − pos` [deg], rate error `command_vel − vel`
/// [deg/s], pressure error `dp_demand − dp` [bar]; the drive is in volts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Structure {
    /// Displacement loop only (seed 4.3.1, Fig. 25): P or PD, optional gain
    /// scheduling by the inverse valve characteristic (Fig. 28).
    Displacement {
        /// Proportional gain [V/deg].
        kp_v_per_deg: f64,
        /// Derivative gain on the rate error [V/(deg/s)].
        kd_v_per_deg_s: f64,
        /// Multiply the drive by 1/sqrt(1 − sgn(drive)·dp/Ps), the inverse of
        /// the orifice characteristic (needs the measured dp).
        gain_scheduling: bool,
    },
    /// Displacement outer (PD), differential pressure inner (PI) (seed 4.3.2).
    DisplacementPressure {
        /// [bar/deg]
        kp_bar_per_deg: f64,
        /// [bar/(deg/s)]
        kd_bar_per_deg_s: f64,
        /// Pressure-loop proportional gain [V/bar].
        kpp_v_per_bar: f64,
        /// Pressure-loop integral gain [V/(bar·s)].
        ki_v_per_bar_s: f64,
    },
    /// Displacement, rate and differential pressure loops, all P (seed 4.3.3).
    PressureRate {
        /// Displacement gain: rate demand per displacement error [1/s].
        kp_per_s: f64,
        /// Rate gain: pressure demand per rate error [bar/(deg/s)].
        kr_bar_per_deg_s: f64,
        /// Pressure gain [V/bar].
        kpp_v_per_bar: f64,
    },
    /// As `pressure_rate` plus demanded-rate feed-forward (seed 4.3.4).
    PressureRateFf {
        /// [1/s]
        kp_per_s: f64,
        /// [bar/(deg/s)]
        kr_bar_per_deg_s: f64,
        /// [V/bar]
        kpp_v_per_bar: f64,
        /// Feed-forward of the command rate into the rate demand [-].
        kff: f64,
    },
}

/// Names of the structures, in the seed's order.
pub const STRUCTURE_NAMES: [&str; 4] = [
    "displacement",
    "displacement_pressure",
    "pressure_rate",
    "pressure_rate_ff",
];

impl Structure {
    /// The structure's name as written in the model file.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Displacement { .. } => STRUCTURE_NAMES[0],
            Self::DisplacementPressure { .. } => STRUCTURE_NAMES[1],
            Self::PressureRate { .. } => STRUCTURE_NAMES[2],
            Self::PressureRateFf { .. } => STRUCTURE_NAMES[3],
        }
    }

    /// The default gains of a structure for the default axis.
    pub fn default_for(name: &str) -> Result<Self, PlantError> {
        Ok(match name {
            "displacement" => Self::Displacement {
                kp_v_per_deg: 1.3,
                kd_v_per_deg_s: 0.0,
                gain_scheduling: false,
            },
            "displacement_pressure" => Self::DisplacementPressure {
                kp_bar_per_deg: 60.0,
                kd_bar_per_deg_s: 0.5,
                kpp_v_per_bar: 0.015,
                ki_v_per_bar_s: 0.2,
            },
            "pressure_rate" => Self::PressureRate {
                kp_per_s: 400.0,
                kr_bar_per_deg_s: 0.5,
                kpp_v_per_bar: 0.015,
            },
            "pressure_rate_ff" => Self::PressureRateFf {
                kp_per_s: 400.0,
                kr_bar_per_deg_s: 0.5,
                kpp_v_per_bar: 0.015,
                kff: 1.0,
            },
            other => {
                return Err(PlantError::UnknownName {
                    what: "structure",
                    name: other.into(),
                    valid: STRUCTURE_NAMES.join(", "),
                });
            }
        })
    }

    /// Whether the structure closes a differential-pressure loop.
    pub fn has_pressure_loop(&self) -> bool {
        !matches!(self, Self::Displacement { .. })
    }
}
