//! The typed model file: every parameter of one simulated axis, with its unit
//! in its name, a documented default for a representative inner axis, and
//! validation on load.
//!
//! The file is TOML; unknown keys are refused (`deny_unknown_fields`), each
//! effect is switched on by listing it under `[[effects]]` with its own
//! parameters, and `--set path=value` edits any scalar by its dotted path
//! (`load.inertia_kg_m2=2`, `effects.valve_stiction.static_frac=0.004`,
//! `controller.structure.kp_per_s=80`, `effects.valve_stiction.form=two_parameter`).

use serde::{Deserialize, Serialize};

use crate::PlantError;
pub use crate::defaults::{DEFAULT_LEAKAGE_EXPONENT, DEFAULT_STRIBECK_EXPONENT};

/// One simulated axis: controller, servo amplifier, servo valve, actuator,
/// load, sensors and the effects switched on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Run metadata written into every log of this axis.
    #[serde(default)]
    pub run: RunInfo,
    pub limiter: LimiterParams,
    pub controller: ControllerParams,
    pub amplifier: AmplifierParams,
    pub valve: ValveParams,
    pub actuator: ActuatorParams,
    pub load: LoadParams,
    pub sensors: SensorParams,
    #[serde(default)]
    pub simulation: SimulationParams,
    /// Physical effects switched on, each with its parameters.
    #[serde(default)]
    pub effects: Vec<Effect>,
    /// Which parameters a fit may change, with their bounds.
    #[serde(default, skip_serializing_if = "FitSpec::is_empty")]
    pub fit: FitSpec,
}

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

/// Run metadata (log-format.md "Run metadata").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    pub table: String,
    pub axis: String,
    /// RFC 3339 start of the run. Default: a fixed instant, so that runs are
    /// deterministic; the CLI may set it.
    pub started_at: String,
}

impl Default for RunInfo {
    fn default() -> Self {
        Self {
            table: "fms-sim".into(),
            axis: "inner".into(),
            started_at: "2026-01-01T00:00:00Z".into(),
        }
    }
}

/// Command limiter (seed 2.1, Fig. 1): keeps the command inside the axis'
/// displacement, velocity and acceleration envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimiterParams {
    /// Off: command = demand (the peak-rate test switches it off).
    pub enabled: bool,
    /// Displacement limit, ± [deg]. Default 170.
    pub pos_limit_deg: f64,
    /// Velocity limit, ± [deg/s]. Default 500.
    pub vel_limit_deg_s: f64,
    /// Acceleration limit, ± [deg/s²]. Default 60 000.
    pub acc_limit_deg_s2: f64,
}

/// The motion controller: sampled at `rate_hz`, separate from the physics step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    /// Controller sample rate [Hz], 1–10 kHz. Default 4000.
    pub rate_hz: f64,
    /// Drive saturation, ± [V]. Default 10.
    pub drive_limit_v: f64,
    /// Cut-off of the 2nd-order Butterworth filter on the differenced
    /// displacement that estimates the rate [Hz]. Default 250.
    pub rate_filter_hz: f64,
    /// Scale of the pressure demand in volts, for the inner-loop stiction
    /// test's amplitude [bar/V] (10 V = supply pressure). Default 21.
    pub pressure_scale_bar_per_v: f64,
    /// Dither superimposed on the drive: frequency [Hz] (seed: 300–400).
    pub dither_freq_hz: f64,
    /// Dither amplitude [V]; 0 = off. Default 0.
    pub dither_amp_v: f64,
    /// Dither phase at t = 0 [rad]: the dither is `amp·sin(2π·f·t + phase)`.
    /// Default 0 (and then left out of the file); a table's dither runs on
    /// its own clock, so a fit of the compensator estimates it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dither_phase_rad: f64,
    /// Optional notch filter on the drive against a structural resonance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notch: Option<NotchParams>,
    /// Which loops are closed, with their gains.
    pub structure: Structure,
}

/// A second-order notch (bilinear, pre-warped) on the drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NotchParams {
    /// Centre frequency [Hz].
    pub freq_hz: f64,
    /// −3 dB width [Hz].
    pub width_hz: f64,
}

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

/// Servo amplifier: drive voltage → valve current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmplifierParams {
    /// Valve current at full drive (`drive_limit_v`) [mA]. Default 15.
    pub rated_current_ma: f64,
}

/// Two-stage servo valve: spool dynamics and the flow law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Spool natural frequency [Hz] (typ. 100–300). Default 200.
    pub natural_freq_hz: f64,
    /// Spool damping ratio [-]. Default 0.7.
    pub damping_ratio: f64,
    /// Rated flow at full opening [L/min]. Default 40.
    pub rated_flow_lpm: f64,
    /// Valve pressure drop at which the rated flow is given [bar]. Default 70.
    pub rated_drop_bar: f64,
    /// Null flow-pressure coefficient Kc (leakage of a real critically-centred
    /// spool) [m³/(s·Pa)]. Default 2e-12.
    pub kc_m3_per_s_pa: f64,
}

/// Rotary actuator with its trapped oil.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Volumetric displacement Dm [m³/rad]. Default 1e-4.
    pub dm_m3_per_rad: f64,
    /// Total trapped volume of both chambers Vt [m³]. Default 1.5e-4.
    pub volume_m3: f64,
    /// Effective bulk modulus β [Pa]. Default 1.2e9.
    pub bulk_modulus_pa: f64,
    /// Supply pressure Ps [bar]. Default 210.
    pub supply_pressure_bar: f64,
}

/// The load on the axis (table + unit under test).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadParams {
    /// Total inertia J [kg·m²]. Default 1.
    pub inertia_kg_m2: f64,
    /// Bearing viscous friction B [N·m·s/rad]. Default 30.
    pub viscous_n_m_s_per_rad: f64,
    /// Constant load torque T0 [N·m], signed, acting against positive
    /// motion: `J·ω̇ = Dm·PL − B·ω − T_f(ω) − T0` (an unbalanced table, a
    /// cable drag, the `offset` of the EMPS benchmark). Default 0 (and then
    /// left out of the file, so files without it read and print as before).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub offset_n_m: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Sensors: displacement (Inductosyn/resolver) and differential pressure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Displacement quantisation step [deg]; 0 = none. Default 2e-5.
    pub pos_resolution_deg: f64,
    /// Displacement noise, 1σ [deg]. Default 1e-5.
    pub pos_noise_deg: f64,
    /// Differential-pressure noise, 1σ [bar]. Default 0.2.
    pub dp_noise_bar: f64,
    /// Seed of the noise generator: same model, seed and test, same output
    /// bit for bit. Each test draws its own stream from the seed and the
    /// test's label, so two runs of one seed share no noise.
    pub seed: u64,
}

/// Integration settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationParams {
    /// Largest physics step [s]; the controller period is split into the
    /// fewest equal RK4 steps not longer than this. Default 125e-6 (two
    /// steps per 4 kHz period): against 15.6 µs steps it changes `pos` by
    /// < 3e-6 deg and `dp` by < 3e-3 bar on the peak-rate step, far below
    /// the sensor noise (`cargo run --release -p fmscope-plant --example
    /// stepsize`). Stick-slip events are resolved to one step.
    pub max_step_s: f64,
}

impl Default for SimulationParams {
    fn default() -> Self {
        Self { max_step_s: 125e-6 }
    }
}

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

impl Model {
    /// The documented default: a representative inner axis (physics.md
    /// "Orders of magnitude") under `structure`, with exactly `effects` on.
    pub fn default_with(structure: &str, effects: &[&str]) -> Result<Self, PlantError> {
        let mut model = Self {
            run: RunInfo::default(),
            limiter: LimiterParams {
                enabled: true,
                pos_limit_deg: 170.0,
                vel_limit_deg_s: 500.0,
                acc_limit_deg_s2: 60_000.0,
            },
            controller: ControllerParams {
                rate_hz: 4000.0,
                drive_limit_v: 10.0,
                rate_filter_hz: 250.0,
                pressure_scale_bar_per_v: 21.0,
                dither_freq_hz: 350.0,
                dither_amp_v: 0.0,
                dither_phase_rad: 0.0,
                notch: None,
                structure: Structure::default_for(structure)?,
            },
            amplifier: AmplifierParams {
                rated_current_ma: 15.0,
            },
            valve: ValveParams {
                natural_freq_hz: 200.0,
                damping_ratio: 0.7,
                rated_flow_lpm: 40.0,
                rated_drop_bar: 70.0,
                kc_m3_per_s_pa: 2e-12,
            },
            actuator: ActuatorParams {
                dm_m3_per_rad: 1e-4,
                volume_m3: 1.5e-4,
                bulk_modulus_pa: 1.2e9,
                supply_pressure_bar: 210.0,
            },
            load: LoadParams {
                inertia_kg_m2: 1.0,
                viscous_n_m_s_per_rad: 30.0,
                offset_n_m: 0.0,
            },
            sensors: SensorParams {
                pos_resolution_deg: 2e-5,
                pos_noise_deg: 1e-5,
                dp_noise_bar: 0.2,
                seed: 1,
            },
            simulation: SimulationParams::default(),
            effects: Vec::new(),
            fit: FitSpec::default(),
        };
        for name in effects {
            model.add_effect(name)?;
        }
        model.validate()?;
        Ok(model)
    }

    /// The default axis: `pressure_rate` (the seed's recommendation) with the
    /// orifice nonlinearity on, as every real servo valve has it.
    pub fn default_axis() -> Self {
        Self::default_with("pressure_rate", &["orifice_nonlinearity"])
            .expect("the default model is valid")
    }

    /// Parse and validate a model file.
    pub fn from_toml(text: &str) -> Result<Self, PlantError> {
        let model: Self = toml::from_str(text).map_err(|e| PlantError::Parse(e.to_string()))?;
        model.validate()?;
        Ok(model)
    }

    /// Parse, apply `--set path=value` overrides and `--effect` names, validate.
    pub fn from_toml_with(
        text: &str,
        sets: &[(String, String)],
        effects: &[String],
    ) -> Result<Self, PlantError> {
        let mut value: toml::Value =
            toml::from_str(text).map_err(|e| PlantError::Parse(e.to_string()))?;
        // Effects first, so that `--set effects.NAME.x=` may tune one just added.
        let mut model: Self = value
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| PlantError::Parse(e.to_string()))?;
        for name in effects {
            model.add_effect(name)?;
        }
        if !effects.is_empty() {
            value = toml::Value::try_from(&model).map_err(|e| PlantError::Parse(e.to_string()))?;
        }
        for (path, raw) in sets {
            crate::overrides::set_path(&mut value, path, raw)?;
        }
        let model: Self = value
            .try_into()
            .map_err(|e: toml::de::Error| PlantError::Parse(e.to_string()))?;
        model.validate()?;
        Ok(model)
    }

    /// The model as TOML, the way `fmscope model` prints it.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a model always serialises")
    }

    /// Switch an effect on with its default parameters.
    pub fn add_effect(&mut self, name: &str) -> Result<(), PlantError> {
        let effect = Effect::default_for(name)?;
        if self.effect(name).is_some() {
            return Err(PlantError::DuplicateEffect(name.into()));
        }
        self.effects.push(effect);
        Ok(())
    }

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

    /// The value of a numeric parameter by its dotted path (an optional
    /// effect parameter left out of the file, such as
    /// `effects.load_friction.stribeck_exponent`, reads as its default).
    /// Numbers only: `effects.valve_stiction.form` is refused as not a number.
    pub fn param(&self, path: &str) -> Result<f64, PlantError> {
        let value = toml::Value::try_from(self).map_err(|e| PlantError::Parse(e.to_string()))?;
        crate::overrides::get_path(&value, path)
    }

    /// A copy with the numeric parameter at `path` set to `value`, validated.
    pub fn with_param(&self, path: &str, value: f64) -> Result<Self, PlantError> {
        self.with_params(&[(path, value)])
    }

    /// A copy with several numeric parameters set, validated once.
    pub fn with_params(&self, params: &[(&str, f64)]) -> Result<Self, PlantError> {
        let mut v = toml::Value::try_from(self).map_err(|e| PlantError::Parse(e.to_string()))?;
        for (path, value) in params {
            crate::overrides::set_number(&mut v, path, *value)?;
        }
        let model: Self = v
            .try_into()
            .map_err(|e: toml::de::Error| PlantError::Parse(e.to_string()))?;
        model.validate()?;
        Ok(model)
    }

    /// The largest physics step [s] that integrates this model stably with
    /// RK4 (and keeps its modes within a few steps per radian): `simulation.max_step_s`, shortened where a fast
    /// mode needs it (2/ω for the spool, the hydraulic and the structural
    /// modes, ω(ζ + √(ζ² − 1)) for an overdamped spool; 2.5/λ for the real
    /// decays: the stiffest pressure decay including the orifice law's
    /// laminar region at full opening, the sensor lag, the structural damper
    /// and the viscous friction on the motor side). RK4's stability limit is
    /// 2.78/λ. WARNING: coupled modes may be up to 1.4 times faster than the
    /// fastest uncoupled one; the margin covers it.
    pub fn stable_step_s(&self) -> f64 {
        let pi2 = 2.0 * std::f64::consts::PI;
        let wv = pi2 * self.valve.natural_freq_hz;
        let c4 = 4.0 * self.actuator.bulk_modulus_pa / self.actuator.volume_m3;
        let dm = self.actuator.dm_m3_per_rad;
        let j = self.load.inertia_kg_m2;
        let mut jm = j;
        let mut w_struct: f64 = 0.0;
        if let Some(Effect::StructuralResonance {
            freq_hz,
            table_inertia_frac,
            ..
        }) = self.effect("structural_resonance")
        {
            let jt = table_inertia_frac * j;
            jm = j - jt;
            let k = jt * (pi2 * freq_hz).powi(2);
            w_struct = (k * (1.0 / jm + 1.0 / jt)).sqrt();
        }
        let wh = (c4 * dm * dm / jm).sqrt();
        // An overdamped pair's fast real root is ω(ζ + √(ζ² − 1)).
        let fastest = |w: f64, zeta: f64| {
            if zeta > 1.0 {
                w * (zeta + (zeta * zeta - 1.0).sqrt())
            } else {
                w
            }
        };
        let wv = fastest(wv, self.valve.damping_ratio);
        // The structural damper and the viscous friction are real decays of
        // the motor side (which may hold only a small share of J).
        let mut damper = 0.0;
        if let Some(Effect::StructuralResonance {
            freq_hz,
            damping_ratio,
            table_inertia_frac,
        }) = self.effect("structural_resonance")
        {
            let jt = table_inertia_frac * j;
            let k = jt * (pi2 * freq_hz).powi(2);
            let c = 2.0 * damping_ratio * (k * jt).sqrt();
            damper = c * (1.0 / (j - jt) + 1.0 / jt);
        }
        let bv = match self.effect("load_friction") {
            Some(Effect::LoadFriction {
                viscous_n_m_s_per_rad,
                ..
            }) => *viscous_n_m_s_per_rad,
            _ => 0.0,
        };
        let viscous = (self.load.viscous_n_m_s_per_rad + bv) / jm;
        let kv = self.valve.rated_flow_lpm / 60_000.0 / (self.valve.rated_drop_bar * 1e5).sqrt();
        let orifice_stiffness = match self.effect("orifice_nonlinearity") {
            Some(Effect::OrificeNonlinearity { laminar_drop_bar }) => {
                kv / (laminar_drop_bar * 1e5).sqrt()
            }
            _ => 0.0,
        };
        // The leak's largest slope, at null.
        let ctp = match self.effect("internal_leakage") {
            Some(Effect::InternalLeakage {
                ctp_m3_per_s_pa,
                flow_exponent,
            }) => ctp_m3_per_s_pa * leakage_null_slope_factor(*flow_exponent),
            _ => 0.0,
        };
        let lam = c4 * (self.valve.kc_m3_per_s_pa + ctp + orifice_stiffness);
        let lag = match self.effect("pressure_sensor_lag") {
            Some(Effect::PressureSensorLag { time_constant_s }) if *time_constant_s > 0.0 => {
                1.0 / time_constant_s
            }
            _ => 0.0,
        };
        let mut h = self.simulation.max_step_s;
        for (limit, rate) in [
            (2.0, wv),
            (2.0, wh),
            (2.0, w_struct),
            (2.5, lam),
            (2.5, lag),
            (2.5, damper),
            (2.5, viscous),
        ] {
            if rate > 0.0 {
                h = h.min(limit / rate);
            }
        }
        h
    }

    /// The drive-path delay [s] (0 unless `transport_delay` is on).
    pub fn transport_delay_s(&self) -> f64 {
        match self.effect("transport_delay") {
            Some(Effect::TransportDelay { delay_s }) => *delay_s,
            _ => 0.0,
        }
    }

    /// The effect of that name, if it is on.
    pub fn effect(&self, name: &str) -> Option<&Effect> {
        self.effects.iter().find(|e| e.name() == name)
    }

    /// Check every parameter against its physical range.
    pub fn validate(&self) -> Result<(), PlantError> {
        for f in &self.fit.free {
            let start = self.param(&f.path).map_err(|e| match e {
                PlantError::Override { reason, .. } => PlantError::Override {
                    path: format!("fit.free `{}`", f.path),
                    reason,
                },
                other => other,
            })?;
            if !(f.min.is_finite() && f.max.is_finite() && f.min < f.max) {
                return Err(range(
                    &format!("fit.free `{}` bounds", f.path),
                    f.min,
                    format!("finite bounds with min < max (max = {})", f.max),
                ));
            }
            if !(f.min..=f.max).contains(&start) {
                return Err(range(
                    &f.path,
                    start,
                    format!("a start value inside its fit bounds [{}, {}]", f.min, f.max),
                ));
            }
        }
        let mut seen: Vec<&str> = Vec::new();
        for e in &self.effects {
            if seen.contains(&e.name()) {
                return Err(PlantError::DuplicateEffect(e.name().into()));
            }
            seen.push(e.name());
        }
        let c = &self.controller;
        check("controller.rate_hz", c.rate_hz, 1000.0, 10_000.0)?;
        positive("controller.drive_limit_v", c.drive_limit_v)?;
        check(
            "controller.rate_filter_hz",
            c.rate_filter_hz,
            1.0,
            0.45 * c.rate_hz,
        )?;
        positive(
            "controller.pressure_scale_bar_per_v",
            c.pressure_scale_bar_per_v,
        )?;
        non_negative("controller.dither_amp_v", c.dither_amp_v)?;
        finite("controller.dither_phase_rad", c.dither_phase_rad)?;
        check(
            "controller.dither_freq_hz",
            c.dither_freq_hz,
            1.0,
            0.5 * c.rate_hz,
        )?;
        if let Some(n) = &c.notch {
            check("controller.notch.freq_hz", n.freq_hz, 1.0, 0.45 * c.rate_hz)?;
            check("controller.notch.width_hz", n.width_hz, 0.1, n.freq_hz)?;
        }
        match &c.structure {
            Structure::Displacement {
                kp_v_per_deg,
                kd_v_per_deg_s,
                ..
            } => {
                non_negative("controller.structure.kp_v_per_deg", *kp_v_per_deg)?;
                non_negative("controller.structure.kd_v_per_deg_s", *kd_v_per_deg_s)?;
            }
            Structure::DisplacementPressure {
                kp_bar_per_deg,
                kd_bar_per_deg_s,
                kpp_v_per_bar,
                ki_v_per_bar_s,
            } => {
                non_negative("controller.structure.kp_bar_per_deg", *kp_bar_per_deg)?;
                non_negative("controller.structure.kd_bar_per_deg_s", *kd_bar_per_deg_s)?;
                non_negative("controller.structure.kpp_v_per_bar", *kpp_v_per_bar)?;
                non_negative("controller.structure.ki_v_per_bar_s", *ki_v_per_bar_s)?;
            }
            Structure::PressureRate {
                kp_per_s,
                kr_bar_per_deg_s,
                kpp_v_per_bar,
            } => {
                non_negative("controller.structure.kp_per_s", *kp_per_s)?;
                non_negative("controller.structure.kr_bar_per_deg_s", *kr_bar_per_deg_s)?;
                non_negative("controller.structure.kpp_v_per_bar", *kpp_v_per_bar)?;
            }
            Structure::PressureRateFf {
                kp_per_s,
                kr_bar_per_deg_s,
                kpp_v_per_bar,
                kff,
            } => {
                non_negative("controller.structure.kp_per_s", *kp_per_s)?;
                non_negative("controller.structure.kr_bar_per_deg_s", *kr_bar_per_deg_s)?;
                non_negative("controller.structure.kpp_v_per_bar", *kpp_v_per_bar)?;
                check("controller.structure.kff", *kff, 0.0, 100.0)?;
            }
        }
        let l = &self.limiter;
        positive("limiter.pos_limit_deg", l.pos_limit_deg)?;
        positive("limiter.vel_limit_deg_s", l.vel_limit_deg_s)?;
        positive("limiter.acc_limit_deg_s2", l.acc_limit_deg_s2)?;
        positive(
            "amplifier.rated_current_ma",
            self.amplifier.rated_current_ma,
        )?;
        let v = &self.valve;
        check("valve.natural_freq_hz", v.natural_freq_hz, 1.0, 5000.0)?;
        check("valve.damping_ratio", v.damping_ratio, 0.05, 5.0)?;
        positive("valve.rated_flow_lpm", v.rated_flow_lpm)?;
        positive("valve.rated_drop_bar", v.rated_drop_bar)?;
        non_negative("valve.kc_m3_per_s_pa", v.kc_m3_per_s_pa)?;
        let a = &self.actuator;
        positive("actuator.dm_m3_per_rad", a.dm_m3_per_rad)?;
        positive("actuator.volume_m3", a.volume_m3)?;
        positive("actuator.bulk_modulus_pa", a.bulk_modulus_pa)?;
        positive("actuator.supply_pressure_bar", a.supply_pressure_bar)?;
        positive("load.inertia_kg_m2", self.load.inertia_kg_m2)?;
        non_negative(
            "load.viscous_n_m_s_per_rad",
            self.load.viscous_n_m_s_per_rad,
        )?;
        finite("load.offset_n_m", self.load.offset_n_m)?;
        let s = &self.sensors;
        non_negative("sensors.pos_resolution_deg", s.pos_resolution_deg)?;
        non_negative("sensors.pos_noise_deg", s.pos_noise_deg)?;
        non_negative("sensors.dp_noise_bar", s.dp_noise_bar)?;
        check(
            "simulation.max_step_s",
            self.simulation.max_step_s,
            1e-7,
            1e-3,
        )?;
        for e in &self.effects {
            match e {
                Effect::OrificeNonlinearity { laminar_drop_bar } => check(
                    "effects.orifice_nonlinearity.laminar_drop_bar",
                    *laminar_drop_bar,
                    1e-6,
                    0.5 * a.supply_pressure_bar,
                )?,
                Effect::ValveStiction {
                    static_frac,
                    coulomb_frac,
                    ..
                } => {
                    check("effects.valve_stiction.static_frac", *static_frac, 0.0, 0.5)?;
                    check(
                        "effects.valve_stiction.coulomb_frac",
                        *coulomb_frac,
                        0.0,
                        *static_frac,
                    )?;
                }
                Effect::LoadFriction {
                    coulomb_n_m,
                    static_n_m,
                    stribeck_vel_deg_s,
                    viscous_n_m_s_per_rad,
                    stribeck_exponent,
                } => {
                    non_negative("effects.load_friction.coulomb_n_m", *coulomb_n_m)?;
                    check(
                        "effects.load_friction.static_n_m",
                        *static_n_m,
                        *coulomb_n_m,
                        f64::MAX,
                    )?;
                    positive(
                        "effects.load_friction.stribeck_vel_deg_s",
                        *stribeck_vel_deg_s,
                    )?;
                    non_negative(
                        "effects.load_friction.viscous_n_m_s_per_rad",
                        *viscous_n_m_s_per_rad,
                    )?;
                    check(
                        "effects.load_friction.stribeck_exponent",
                        *stribeck_exponent,
                        0.5,
                        4.0,
                    )?;
                }
                Effect::InternalLeakage {
                    ctp_m3_per_s_pa,
                    flow_exponent,
                } => {
                    non_negative("effects.internal_leakage.ctp_m3_per_s_pa", *ctp_m3_per_s_pa)?;
                    check(
                        "effects.internal_leakage.flow_exponent",
                        *flow_exponent,
                        0.5,
                        1.0,
                    )?;
                }
                Effect::ValveNullBias { bias_frac } => {
                    check("effects.valve_null_bias.bias_frac", *bias_frac, -0.5, 0.5)?
                }
                Effect::TransportDelay { delay_s } => {
                    check("effects.transport_delay.delay_s", *delay_s, 0.0, 0.1)?
                }
                Effect::StructuralResonance {
                    freq_hz,
                    damping_ratio,
                    table_inertia_frac,
                } => {
                    check(
                        "effects.structural_resonance.freq_hz",
                        *freq_hz,
                        1.0,
                        2000.0,
                    )?;
                    check(
                        "effects.structural_resonance.damping_ratio",
                        *damping_ratio,
                        0.0,
                        2.0,
                    )?;
                    check(
                        "effects.structural_resonance.table_inertia_frac",
                        *table_inertia_frac,
                        0.01,
                        0.99,
                    )?;
                }
                Effect::PressureSensorLag { time_constant_s } => check(
                    "effects.pressure_sensor_lag.time_constant_s",
                    *time_constant_s,
                    0.0,
                    0.1,
                )?,
                Effect::FrictionAsymmetry {
                    coulomb_diff_n_m,
                    viscous_diff_n_m_s_per_rad,
                } => {
                    finite(
                        "effects.friction_asymmetry.coulomb_diff_n_m",
                        *coulomb_diff_n_m,
                    )?;
                    finite(
                        "effects.friction_asymmetry.viscous_diff_n_m_s_per_rad",
                        *viscous_diff_n_m_s_per_rad,
                    )?;
                }
            }
        }
        Ok(())
    }
}

fn check(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), PlantError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else if hi == f64::MAX {
        Err(range(key, value, format!("a finite value ≥ {lo}")))
    } else {
        Err(range(key, value, format!("a finite value in [{lo}, {hi}]")))
    }
}

fn finite(key: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(range(key, value, "a finite value".into()))
    }
}

fn positive(key: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(range(key, value, "a finite value > 0".into()))
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(range(key, value, "a finite value ≥ 0".into()))
    }
}

fn range(key: &str, value: f64, expected: String) -> PlantError {
    PlantError::Range {
        key: key.into(),
        value,
        expected,
    }
}
