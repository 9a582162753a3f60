//! The largest physics step that integrates a model stably, from its
//! fastest modes.

use super::{Effect, Model, leakage_null_slope_factor};

impl Model {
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
}
