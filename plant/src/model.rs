//! The typed model file: every parameter of one simulated axis, with its unit
//! in its name, a documented default for a representative inner axis, and
//! validation on load.
//!
//! The file is TOML; unknown keys are refused (`deny_unknown_fields`), each
//! effect is switched on by listing it under `[[effects]]` with its own
//! parameters, and `--set path=value` edits any scalar by its dotted path
//! (`load.inertia_kg_m2=2`, `effects.valve_stiction.static_frac=0.004`,
//! `controller.structure.kp_per_s=80`, `effects.valve_stiction.form=two_parameter`).

mod effect;
mod fit;
mod params;
mod stable_step;
mod structure;
mod validate;

use serde::{Deserialize, Serialize};

use crate::PlantError;
pub use crate::defaults::{DEFAULT_LEAKAGE_EXPONENT, DEFAULT_STRIBECK_EXPONENT};
pub use effect::{
    EFFECT_NAMES, Effect, LEAKAGE_TRANSITION_FRAC, StictionForm, leakage_null_slope_factor,
};
pub use fit::{FitSpec, FreeParam};
pub use params::{
    ActuatorParams, AmplifierParams, ControllerParams, LimiterParams, LoadParams, NotchParams,
    SensorParams, SimulationParams, ValveParams,
};
pub use structure::{STRUCTURE_NAMES, Structure};

/// The first line of a model file fmscope writes (`fmscope model`, the
/// binding's `Model.save`): what the numbers are and where each is
/// described, for a reader who has the file and not the source.
pub const MODEL_FILE_HEADER: &str = "# fmscope model file: SI physics, units in every name; each parameter is described in fmscope's docs/plant.md (the model file)\n";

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
}
