//! Validation on load: every parameter of a model against its physical
//! range, the fit's bounds against the parameters they free.

use super::{ControllerParams, Effect, Model, Structure};
use crate::PlantError;

impl Model {
    /// Check every parameter against its physical range.
    pub fn validate(&self) -> Result<(), PlantError> {
        self.validate_fit_bounds()?;
        self.validate_effects_unique()?;
        self.controller.validate()?;
        self.controller.structure.validate()?;
        self.validate_hardware()?;
        for e in &self.effects {
            e.validate(self.actuator.supply_pressure_bar)?;
        }
        Ok(())
    }

    /// Each free parameter exists, has finite ordered bounds and starts
    /// inside them.
    fn validate_fit_bounds(&self) -> Result<(), PlantError> {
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
        Ok(())
    }

    /// No effect is switched on twice.
    fn validate_effects_unique(&self) -> Result<(), PlantError> {
        let mut seen: Vec<&str> = Vec::new();
        for e in &self.effects {
            if seen.contains(&e.name()) {
                return Err(PlantError::DuplicateEffect(e.name().into()));
            }
            seen.push(e.name());
        }
        Ok(())
    }

    /// The sections of the axis' hardware: limiter, amplifier, valve,
    /// actuator, load, sensors, and the integration step.
    fn validate_hardware(&self) -> Result<(), PlantError> {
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
        Ok(())
    }
}

impl ControllerParams {
    /// The sampling, the drive, the rate filter, the dither and the notch
    /// against the controller rate.
    fn validate(&self) -> Result<(), PlantError> {
        let c = self;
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
        Ok(())
    }
}

impl Structure {
    /// The structure's gains: none negative, the feed-forward at most 100.
    fn validate(&self) -> Result<(), PlantError> {
        match self {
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
        Ok(())
    }
}

impl Effect {
    /// The effect's parameters against their ranges (the orifice's laminar
    /// region against the supply pressure `supply_bar`).
    fn validate(&self, supply_bar: f64) -> Result<(), PlantError> {
        match self {
            Effect::OrificeNonlinearity { laminar_drop_bar } => check(
                "effects.orifice_nonlinearity.laminar_drop_bar",
                *laminar_drop_bar,
                1e-6,
                0.5 * supply_bar,
            ),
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
                )
            }
            Effect::LoadFriction {
                coulomb_n_m,
                static_n_m,
                stribeck_vel_deg_s,
                viscous_n_m_s_per_rad,
                stribeck_exponent,
            } => validate_load_friction(
                *coulomb_n_m,
                *static_n_m,
                *stribeck_vel_deg_s,
                *viscous_n_m_s_per_rad,
                *stribeck_exponent,
            ),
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
                )
            }
            Effect::ValveNullBias { bias_frac } => {
                check("effects.valve_null_bias.bias_frac", *bias_frac, -0.5, 0.5)
            }
            Effect::TransportDelay { delay_s } => {
                check("effects.transport_delay.delay_s", *delay_s, 0.0, 0.1)
            }
            Effect::StructuralResonance {
                freq_hz,
                damping_ratio,
                table_inertia_frac,
            } => validate_structural_resonance(*freq_hz, *damping_ratio, *table_inertia_frac),
            Effect::PressureSensorLag { time_constant_s } => check(
                "effects.pressure_sensor_lag.time_constant_s",
                *time_constant_s,
                0.0,
                0.1,
            ),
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
                )
            }
        }
    }
}

/// The Stribeck curve of `load_friction`: levels not negative, the
/// breakaway torque not below the sliding one, the drop's shape within the
/// measured range.
fn validate_load_friction(
    coulomb_n_m: f64,
    static_n_m: f64,
    stribeck_vel_deg_s: f64,
    viscous_n_m_s_per_rad: f64,
    stribeck_exponent: f64,
) -> Result<(), PlantError> {
    non_negative("effects.load_friction.coulomb_n_m", coulomb_n_m)?;
    check(
        "effects.load_friction.static_n_m",
        static_n_m,
        coulomb_n_m,
        f64::MAX,
    )?;
    positive(
        "effects.load_friction.stribeck_vel_deg_s",
        stribeck_vel_deg_s,
    )?;
    non_negative(
        "effects.load_friction.viscous_n_m_s_per_rad",
        viscous_n_m_s_per_rad,
    )?;
    check(
        "effects.load_friction.stribeck_exponent",
        stribeck_exponent,
        0.5,
        4.0,
    )
}

/// The two-inertia load of `structural_resonance`: its frequency, damping
/// and inertia split.
fn validate_structural_resonance(
    freq_hz: f64,
    damping_ratio: f64,
    table_inertia_frac: f64,
) -> Result<(), PlantError> {
    check("effects.structural_resonance.freq_hz", freq_hz, 1.0, 2000.0)?;
    check(
        "effects.structural_resonance.damping_ratio",
        damping_ratio,
        0.0,
        2.0,
    )?;
    check(
        "effects.structural_resonance.table_inertia_frac",
        table_inertia_frac,
        0.01,
        0.99,
    )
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
