//! The catalogue of physical effects, each with its parameters, their
//! defaults and the forms an effect may take.

use serde::{Deserialize, Serialize};

use crate::PlantError;
use crate::defaults::{DEFAULT_LEAKAGE_EXPONENT, DEFAULT_STRIBECK_EXPONENT};

/// The catalogue of physical effects, each switched on by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Effect {
    /// Square-root pressure-flow law of the orifice (seed 2.1.2); off = linear valve.
    OrificeNonlinearity {
        /// Pressure drop below which the law turns laminar (regularises the
        /// infinite slope of the square root at zero drop) [bar]. Default 2.
        laminar_drop_bar: f64,
    },
    /// Stick-slip of the spool (seed 2.1.1), in one of four forms
    /// ([`StictionForm`]): by default Karnopp static + Coulomb friction
    /// between spool and sleeve, in fractions of the full-drive force; or
    /// one of three data-driven maps on the spool command, He et al.'s
    /// (2007) anchored on the valve's output, Kano et al.'s (2004) and
    /// Choudhury et al.'s (2005) anchored on its input. The two parameters
    /// mean, per form:
    /// - `karnopp`: `static_frac` = breakaway force / full-drive force,
    ///   `coulomb_frac` = sliding force / full-drive force;
    /// - `two_parameter`: `static_frac` = fs, the stick band of the
    ///   normalised spool command, `coulomb_frac` = fd, the lag the command
    ///   keeps behind its input after a slip (the jump is fs − fd);
    /// - `kano`, `choudhury`: `static_frac` = S, the dead band plus stick
    ///   band the command must come back after a turn, `coulomb_frac` = J,
    ///   the slip jump (a moving valve lags by (S − J)/2).
    ValveStiction {
        /// Breakaway level (`karnopp`), stick band fs (`two_parameter`) or
        /// band S (`kano`, `choudhury`) [-]. Default 0.014.
        static_frac: f64,
        /// Sliding level (`karnopp`), slip lag fd (`two_parameter`) or slip
        /// jump J (`kano`, `choudhury`) [-], ≤ `static_frac`. Default 0.007.
        coulomb_frac: f64,
        /// Which law. Default `karnopp` (and then left out of the file).
        #[serde(default, skip_serializing_if = "StictionForm::is_default")]
        form: StictionForm,
    },
    /// Coulomb + Stribeck + viscous friction on the load (Karnopp stick-slip):
    /// sliding torque `Tc + (Ts − Tc)·exp(−|v/vs|^δ) + Bv·v`.
    LoadFriction {
        /// Sliding friction torque Tc [N·m]. Default 20.
        coulomb_n_m: f64,
        /// Breakaway torque Ts ≥ Tc [N·m]. Default 30.
        static_n_m: f64,
        /// Stribeck velocity vs [deg/s]. Default 2.
        stribeck_vel_deg_s: f64,
        /// Extra viscous friction Bv [N·m·s/rad]. Default 10.
        viscous_n_m_s_per_rad: f64,
        /// Shape δ of the Stribeck drop [-], in [0.5, 4]: 2 is the Gaussian
        /// drop, 1 the exponential one (0.5–2 are used for measured curves;
        /// Armstrong-Hélouvry et al., Automatica 30(7), 1994). Default 2
        /// (and then left out of the file).
        #[serde(
            default = "default_stribeck_exponent",
            skip_serializing_if = "is_default_stribeck_exponent"
        )]
        stribeck_exponent: f64,
    },
    /// Cross-port leakage across the actuator. Laminar by default,
    /// `Q = Ctp·PL` (a clearance seal, Hagen–Poiseuille); with a flow
    /// exponent n < 1 the power law of a leak between the laminar and the
    /// turbulent (orifice, n = ½) regimes,
    /// `Q = Ctp·PL·((PL² + pt²)/Ps²)^((n−1)/2)` (the leakage law of the
    /// airtightness and seal-testing literature, `Q = C·Δp^n`, ISO 9972),
    /// regularised below `pt` = [`LEAKAGE_TRANSITION_FRAC`]·Ps, where a
    /// clearance flow turns laminar, so that its slope stays finite at null.
    /// `Ctp` is then the conductance at |PL| = Ps.
    InternalLeakage {
        /// Ctp [m³/(s·Pa)]. Default 5e-12.
        ctp_m3_per_s_pa: f64,
        /// Flow exponent n [-], in [0.5, 1]: 1 laminar, ½ turbulent.
        /// Default 1 (and then left out of the file).
        #[serde(
            default = "default_leakage_exponent",
            skip_serializing_if = "is_default_leakage_exponent"
        )]
        flow_exponent: f64,
    },
    /// Spool null offset: a constant added to the normalised spool command.
    ValveNullBias {
        /// Fraction of the spool span [-]. Default 0.01.
        bias_frac: f64,
    },
    /// Pure delay in the drive path (controller → valve).
    TransportDelay {
        /// [s]; need not be a whole number of controller periods. Default 0.5e-3.
        delay_s: f64,
    },
    /// Two-inertia load: actuator side and table side joined by a torsional
    /// spring; the displacement sensor sits on the table side.
    StructuralResonance {
        /// Table-side natural frequency with the actuator side held [Hz]. Default 120.
        freq_hz: f64,
        /// Damping ratio of the spring [-]. Default 0.05.
        damping_ratio: f64,
        /// Share of the total inertia on the table side [-], (0, 1). Default 0.6.
        table_inertia_frac: f64,
    },
    /// First-order lag of the differential-pressure transducer.
    PressureSensorLag {
        /// [s]. Default 0.5e-3.
        time_constant_s: f64,
    },
    /// Friction that differs by direction (bearings and seals rarely wear
    /// alike both ways): Coulomb and viscous levels `Fc± = Fc ± ΔFc/2`,
    /// `Fv± = Fv ± ΔFv/2` for positive and negative motion, on top of the
    /// load's symmetric friction. Written against the symmetric part it adds
    /// `ΔFc/2 + (ΔFv/2)·|ω|` while the load moves, in both directions (so
    /// `ΔFc` acts like `load.offset_n_m` while sliding; it differs only in
    /// not holding a body at rest). Janot et al. (EMPS, 2019) publish such an
    /// asymmetric model of their axis.
    FrictionAsymmetry {
        /// ΔFc = Fc+ − Fc− [N·m]. Default 1.
        coulomb_diff_n_m: f64,
        /// ΔFv = Fv+ − Fv− [N·m·s/rad]. Default −20.
        viscous_diff_n_m_s_per_rad: f64,
    },
}

/// The law of the `valve_stiction` effect (`form = "..."` in the model file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StictionForm {
    /// Karnopp static + Coulomb friction on the spool, integrated with the
    /// spool dynamics (see [`crate::ServoValve`], [`crate::StickSlip`]).
    #[default]
    Karnopp,
    /// He, Wang, Pottmann & Qin (2007): a stick band fs and a slip lag fd on
    /// the normalised spool command, once per controller sample, before the
    /// plain second-order spool (see [`crate::TwoParameterStiction`]).
    TwoParameter,
    /// Kano, Maruta, Kugemoto & Shimizu (2004): a band S back and a jump J
    /// on, anchored where the spool command stopped (see
    /// [`crate::AnchoredStiction`]), once per controller sample.
    Kano,
    /// Choudhury, Thornhill & Shah (2005): as `kano`, but every halt or
    /// turn of the spool command re-anchors the valve.
    Choudhury,
}

impl StictionForm {
    /// Whether this is the default form (`karnopp`).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// The `internal_leakage` power law's laminar transition `pt` as a share of
/// the supply pressure: 1 % (2.1 bar at 210 bar), the order at which the
/// orifice law's own laminar region ends (`orifice_nonlinearity`'s 2 bar).
pub const LEAKAGE_TRANSITION_FRAC: f64 = 0.01;

fn default_leakage_exponent() -> f64 {
    DEFAULT_LEAKAGE_EXPONENT
}

fn is_default_leakage_exponent(v: &f64) -> bool {
    *v == DEFAULT_LEAKAGE_EXPONENT
}

/// The `internal_leakage` slope at null over `Ctp`: `(pt/Ps)^(n−1)`
/// (1 for the laminar leak).
pub fn leakage_null_slope_factor(flow_exponent: f64) -> f64 {
    if flow_exponent == DEFAULT_LEAKAGE_EXPONENT {
        1.0
    } else {
        LEAKAGE_TRANSITION_FRAC.powf(flow_exponent - 1.0)
    }
}

fn default_stribeck_exponent() -> f64 {
    DEFAULT_STRIBECK_EXPONENT
}

fn is_default_stribeck_exponent(v: &f64) -> bool {
    *v == DEFAULT_STRIBECK_EXPONENT
}

/// Names of the effects of the catalogue, in a fixed order.
pub const EFFECT_NAMES: [&str; 9] = [
    "orifice_nonlinearity",
    "valve_stiction",
    "load_friction",
    "internal_leakage",
    "valve_null_bias",
    "transport_delay",
    "structural_resonance",
    "pressure_sensor_lag",
    "friction_asymmetry",
];

impl Effect {
    /// The law of an effect that comes in more than one form
    /// (`valve_stiction`: `karnopp`, `two_parameter`, `kano` or `choudhury`; `internal_leakage`:
    /// `laminar` or `power_law`, by its flow exponent); `None` for the others.
    pub fn form_name(&self) -> Option<&'static str> {
        match self {
            Self::ValveStiction { form, .. } => Some(match form {
                StictionForm::Karnopp => "karnopp",
                StictionForm::TwoParameter => "two_parameter",
                StictionForm::Kano => "kano",
                StictionForm::Choudhury => "choudhury",
            }),
            Self::InternalLeakage { flow_exponent, .. } => {
                Some(if *flow_exponent == DEFAULT_LEAKAGE_EXPONENT {
                    "laminar"
                } else {
                    "power_law"
                })
            }
            _ => None,
        }
    }

    /// The effect's catalogue name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::OrificeNonlinearity { .. } => EFFECT_NAMES[0],
            Self::ValveStiction { .. } => EFFECT_NAMES[1],
            Self::LoadFriction { .. } => EFFECT_NAMES[2],
            Self::InternalLeakage { .. } => EFFECT_NAMES[3],
            Self::ValveNullBias { .. } => EFFECT_NAMES[4],
            Self::TransportDelay { .. } => EFFECT_NAMES[5],
            Self::StructuralResonance { .. } => EFFECT_NAMES[6],
            Self::PressureSensorLag { .. } => EFFECT_NAMES[7],
            Self::FrictionAsymmetry { .. } => EFFECT_NAMES[8],
        }
    }

    /// An effect with its documented default parameters.
    pub fn default_for(name: &str) -> Result<Self, PlantError> {
        Ok(match name {
            "orifice_nonlinearity" => Self::OrificeNonlinearity {
                laminar_drop_bar: 2.0,
            },
            "valve_stiction" => Self::ValveStiction {
                static_frac: 0.014,
                coulomb_frac: 0.007,
                form: StictionForm::Karnopp,
            },
            "load_friction" => Self::LoadFriction {
                coulomb_n_m: 20.0,
                static_n_m: 30.0,
                stribeck_vel_deg_s: 2.0,
                viscous_n_m_s_per_rad: 10.0,
                stribeck_exponent: DEFAULT_STRIBECK_EXPONENT,
            },
            "internal_leakage" => Self::InternalLeakage {
                ctp_m3_per_s_pa: 5e-12,
                flow_exponent: DEFAULT_LEAKAGE_EXPONENT,
            },
            "valve_null_bias" => Self::ValveNullBias { bias_frac: 0.01 },
            "transport_delay" => Self::TransportDelay { delay_s: 0.5e-3 },
            "structural_resonance" => Self::StructuralResonance {
                freq_hz: 120.0,
                damping_ratio: 0.05,
                table_inertia_frac: 0.6,
            },
            "pressure_sensor_lag" => Self::PressureSensorLag {
                time_constant_s: 0.5e-3,
            },
            "friction_asymmetry" => Self::FrictionAsymmetry {
                coulomb_diff_n_m: 1.0,
                viscous_diff_n_m_s_per_rad: -20.0,
            },
            other => {
                return Err(PlantError::UnknownName {
                    what: "effect",
                    name: other.into(),
                    valid: EFFECT_NAMES.join(", "),
                });
            }
        })
    }
}
