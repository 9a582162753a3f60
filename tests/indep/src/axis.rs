//! The parameters of one axis (plain data, SI or unit-suffixed names) and
//! the hidden effects the generator can switch on.

/// One hydraulic FMS axis under the `pressure_rate` controller structure
/// (Vu & Thamm 2011, §4.3.3: displacement, rate and differential-pressure
/// loops, all proportional).
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    // --- digital controller -------------------------------------------
    /// Controller sample rate [Hz].
    pub sample_rate_hz: f64,
    /// Displacement gain: rate demand per displacement error [1/s].
    pub kp_per_s: f64,
    /// Rate gain: pressure demand per rate error [bar/(deg/s)].
    pub kr_bar_per_deg_s: f64,
    /// Pressure gain: drive per pressure error [V/bar].
    pub kpp_v_per_bar: f64,
    /// Cut-off of the 2nd-order Butterworth low-pass on the differenced
    /// displacement that estimates the rate [Hz].
    pub rate_filter_hz: f64,
    /// Drive saturation ± [V]; full spool opening at this drive.
    pub drive_limit_v: f64,
    /// Dither added to the drive: `dither_amp_v·sin(2π·dither_freq_hz·t)`.
    pub dither_freq_hz: f64,
    pub dither_amp_v: f64,
    // --- command limiter ----------------------------------------------
    pub pos_limit_deg: f64,
    pub vel_limit_deg_s: f64,
    pub acc_limit_deg_s2: f64,
    // --- servo valve ----------------------------------------------------
    /// Spool natural frequency [Hz] and damping ratio [-].
    pub spool_freq_hz: f64,
    pub spool_damping: f64,
    /// Flow at full opening and the rated valve drop [m³/s, Pa]:
    /// `Kv = rated_flow / √rated_drop`.
    pub rated_flow_m3_s: f64,
    pub rated_drop_pa: f64,
    /// Null flow-pressure coefficient Kc [m³/(s·Pa)].
    pub kc_m3_per_s_pa: f64,
    /// The pressure–flow law of the metering edges.
    pub flow_law: FlowLaw,
    // --- actuator ---------------------------------------------------------
    /// Supply pressure Ps [Pa].
    pub supply_pa: f64,
    /// Displacement Dm [m³/rad].
    pub dm_m3_per_rad: f64,
    /// Total trapped volume Vt [m³].
    pub volume_m3: f64,
    /// Effective bulk modulus β [Pa].
    pub bulk_modulus_pa: f64,
    // --- load ---------------------------------------------------------------
    /// Total inertia J [kg·m²].
    pub inertia_kg_m2: f64,
    /// Bearing viscous friction B [N·m·s/rad].
    pub viscous_n_m_s_per_rad: f64,
    // --- sensors ------------------------------------------------------------
    pub sensors: Sensors,
}

/// The valve's pressure–flow law [m³/s], with `x` the normalised opening.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FlowLaw {
    /// Turbulent metering edges, `Q = Kv·x·r(Ps − sgn(x)·PL) − Kc·PL`,
    /// with the square root regularised smoothly at small drops:
    /// `r(Δ) = Δ / (Δ² + Δt²)^(1/4)`, which is `√Δ` for `Δ ≫ Δt`, linear
    /// with slope `1/√Δt` at `Δ = 0`, odd in Δ (a drop below zero reverses
    /// the flow with the square root of the excess).
    Orifice { transition_drop_pa: f64 },
    /// A linear valve, `Q = Kv·√Ps·x − Kc·PL` (the no-load flow gain).
    Linear,
}

/// Sensor noise and resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    /// Displacement quantisation step [deg].
    pub pos_quantum_deg: f64,
    /// Displacement noise: standard deviation [deg] and lag-1 correlation.
    pub pos_noise_deg: f64,
    pub pos_noise_lag1: f64,
    /// Differential-pressure noise [Pa] and lag-1 correlation.
    pub dp_noise_pa: f64,
    pub dp_noise_lag1: f64,
    /// Differential-pressure ADC step [Pa].
    pub dp_quantum_pa: f64,
}

impl Axis {
    /// The nominal axis: a representative inner axis with every number a few
    /// to 30 % away from fmscope's defaults (flow +15 %, Kc +30 %, β −17 %,
    /// Vt +13 %, Dm +10 %, J +25 %, B −20 %, Ps −5 %, gains −10 … +13 %,
    /// spool 180 Hz / 0.65), the seed's dither on (350 Hz, 0.15 V), a
    /// 24-bit encoder and coloured sensor noise.
    pub fn nominal() -> Self {
        Self {
            sample_rate_hz: 4000.0,
            kp_per_s: 360.0,
            kr_bar_per_deg_s: 0.56,
            kpp_v_per_bar: 0.017,
            rate_filter_hz: 230.0,
            drive_limit_v: 10.0,
            dither_freq_hz: 350.0,
            dither_amp_v: 0.15,
            pos_limit_deg: 165.0,
            vel_limit_deg_s: 450.0,
            acc_limit_deg_s2: 50_000.0,
            spool_freq_hz: 180.0,
            spool_damping: 0.65,
            rated_flow_m3_s: 46.0 / 60_000.0,
            rated_drop_pa: 70e5,
            kc_m3_per_s_pa: 2.6e-12,
            flow_law: FlowLaw::Orifice {
                transition_drop_pa: 3e5,
            },
            supply_pa: 200e5,
            dm_m3_per_rad: 1.1e-4,
            volume_m3: 1.7e-4,
            bulk_modulus_pa: 1.0e9,
            inertia_kg_m2: 1.25,
            viscous_n_m_s_per_rad: 24.0,
            sensors: Sensors {
                pos_quantum_deg: 360.0 / 16_777_216.0,
                pos_noise_deg: 1.2e-5,
                pos_noise_lag1: 0.6,
                dp_noise_pa: 0.25e5,
                dp_noise_lag1: 0.5,
                dp_quantum_pa: 500e5 / 65_536.0,
            },
        }
    }

    /// Check every number against its physical range: the first bad one
    /// named, with what was expected.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("sample_rate_hz", self.sample_rate_hz),
            ("rate_filter_hz", self.rate_filter_hz),
            ("drive_limit_v", self.drive_limit_v),
            ("dither_freq_hz", self.dither_freq_hz),
            ("pos_limit_deg", self.pos_limit_deg),
            ("vel_limit_deg_s", self.vel_limit_deg_s),
            ("acc_limit_deg_s2", self.acc_limit_deg_s2),
            ("spool_freq_hz", self.spool_freq_hz),
            ("spool_damping", self.spool_damping),
            ("rated_flow_m3_s", self.rated_flow_m3_s),
            ("rated_drop_pa", self.rated_drop_pa),
            ("supply_pa", self.supply_pa),
            ("dm_m3_per_rad", self.dm_m3_per_rad),
            ("volume_m3", self.volume_m3),
            ("bulk_modulus_pa", self.bulk_modulus_pa),
            ("inertia_kg_m2", self.inertia_kg_m2),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("axis.{name} = {v}: expected a finite number > 0"));
            }
        }
        let non_neg = [
            ("kp_per_s", self.kp_per_s),
            ("kr_bar_per_deg_s", self.kr_bar_per_deg_s),
            ("kpp_v_per_bar", self.kpp_v_per_bar),
            ("dither_amp_v", self.dither_amp_v),
            ("kc_m3_per_s_pa", self.kc_m3_per_s_pa),
            ("viscous_n_m_s_per_rad", self.viscous_n_m_s_per_rad),
            ("sensors.pos_quantum_deg", self.sensors.pos_quantum_deg),
            ("sensors.pos_noise_deg", self.sensors.pos_noise_deg),
            ("sensors.dp_noise_pa", self.sensors.dp_noise_pa),
            ("sensors.dp_quantum_pa", self.sensors.dp_quantum_pa),
        ];
        for (name, v) in non_neg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("axis.{name} = {v}: expected a finite number ≥ 0"));
            }
        }
        for (name, v) in [
            ("sensors.pos_noise_lag1", self.sensors.pos_noise_lag1),
            ("sensors.dp_noise_lag1", self.sensors.dp_noise_lag1),
        ] {
            if !(v > -1.0 && v < 1.0) {
                return Err(format!(
                    "axis.{name} = {v}: expected a correlation in (−1, 1)"
                ));
            }
        }
        if self.rate_filter_hz >= 0.5 * self.sample_rate_hz {
            return Err(format!(
                "axis.rate_filter_hz = {}: expected below the Nyquist frequency {}",
                self.rate_filter_hz,
                0.5 * self.sample_rate_hz
            ));
        }
        if let FlowLaw::Orifice { transition_drop_pa } = self.flow_law
            && !(transition_drop_pa.is_finite() && transition_drop_pa > 0.0)
        {
            return Err(format!(
                "axis.flow_law transition_drop_pa = {transition_drop_pa}: expected > 0"
            ));
        }
        Ok(())
    }
}

/// A hidden effect, each in a form other than fmscope's catalogue form.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Valve stiction as the Choudhury et al. (2005) deadband-and-jump map
    /// on the spool command ([`crate::stiction::Choudhury`]); `s_frac`, `j_frac`
    /// in fractions of full drive.
    ChoudhuryStiction { s_frac: f64, j_frac: f64 },
    /// Valve stiction as Kano et al.'s (2004) map ([`crate::stiction::Kano`]).
    KanoStiction { s_frac: f64, j_frac: f64 },
    /// Valve stiction as LuGre friction between spool and sleeve (Canudas
    /// de Wit et al., 1995), a force on the spool, not a map of its
    /// command: with `v = ẋ` [stroke/s] and the bristle deflection `z`
    /// [stroke], `ż = v − σ0·|v|·z/g(v)`, `g(v) = Fc + (Fs − Fc)·exp(−(v/vs)²)`,
    /// `F = σ0·z + σ1·exp(−(v/vs)²)·ż`, all forces in fractions of the
    /// full-drive force, so the spool is `ẍ = ωv²(u − x − F) − 2ζv·ωv·ẋ`.
    /// Unlike the catalogue's Karnopp spool friction it has no stuck state:
    /// the spool creeps on its bristles below breakaway, the friction falls
    /// smoothly from Fs to Fc over vs, and the bristles damp.
    LuGreSpoolStiction {
        static_frac: f64,
        coulomb_frac: f64,
        stribeck_stroke_per_s: f64,
        sigma0_per_stroke: f64,
        sigma1_s_per_stroke: f64,
    },
    /// Smooth load friction, no stick state:
    /// `T = (Tc + (Ts − Tc)·exp(−(ω/ωs)²))·tanh(ω/ωt) + Bv·ω`.
    TanhFriction {
        coulomb_n_m: f64,
        static_n_m: f64,
        stribeck_rad_s: f64,
        /// Width ωt of the tanh (how sharply the friction reverses).
        tanh_rad_s: f64,
        viscous_n_m_s_per_rad: f64,
    },
    /// LuGre load friction (Canudas de Wit, Olsson, Åström & Lischinsky,
    /// IEEE TAC 40, 1995): bristle state z,
    /// `ż = ω − σ0·|ω|·z/g(ω)`, `g(ω) = Tc + (Ts − Tc)·exp(−(ω/ωs)²)`,
    /// `T = σ0·z + σ1·exp(−(ω/ωs)²)·ż + Bv·ω` (the bristle damping fades
    /// with speed, their §IV, so it does not add viscous friction in
    /// sliding).
    LuGreFriction {
        coulomb_n_m: f64,
        static_n_m: f64,
        stribeck_rad_s: f64,
        sigma0_n_m_per_rad: f64,
        sigma1_n_m_s_per_rad: f64,
        viscous_n_m_s_per_rad: f64,
    },
    /// A transport delay of the spool command by the (2,2) Padé
    /// approximant `(1 − sτ/2 + (sτ)²/12)/(1 + sτ/2 + (sτ)²/12)`.
    PadeDelay { delay_s: f64 },
    /// A second-order lag of the differential-pressure transducer:
    /// `ωn²/(s² + 2ζωn·s + ωn²)` (its low-frequency delay is 2ζ/ωn).
    SensorLag2 {
        natural_freq_hz: f64,
        damping_ratio: f64,
    },
    /// Two inertias joined by a torsional spring and damper: the actuator
    /// side `(1 − r)·J` and the table side `r·J`, which the encoder reads;
    /// a share of the bearing friction B acts on the table side.
    TwoInertia {
        table_inertia_frac: f64,
        spring_n_m_per_rad: f64,
        damper_n_m_s_per_rad: f64,
        table_viscous_frac: f64,
    },
    /// Cross-port leakage through a worn clearance, laminar and turbulent
    /// in parallel: `Q = Cl·PL + Ct·PL/(PL² + p0²)^(1/4)`.
    MixedLeakage {
        laminar_m3_per_s_pa: f64,
        turbulent_m3_per_s_sqrt_pa: f64,
        transition_pa: f64,
    },
    /// A valve null offset in the metering geometry: the ports open at
    /// `x = −offset`, so the flow law sees `x + offset` (the spool's
    /// stroke stays ±1).
    PortOffset { offset_frac: f64 },
}

impl Effect {
    /// A short name of the form.
    pub fn form(&self) -> &'static str {
        match self {
            Self::ChoudhuryStiction { .. } => "choudhury_stiction",
            Self::KanoStiction { .. } => "kano_stiction",
            Self::LuGreSpoolStiction { .. } => "lugre_spool_stiction",
            Self::TanhFriction { .. } => "tanh_friction",
            Self::LuGreFriction { .. } => "lugre_friction",
            Self::PadeDelay { .. } => "pade_delay",
            Self::SensorLag2 { .. } => "sensor_lag_2nd_order",
            Self::TwoInertia { .. } => "two_inertia",
            Self::MixedLeakage { .. } => "mixed_leakage",
            Self::PortOffset { .. } => "port_offset",
        }
    }

    /// Which slot it occupies: two effects of one slot cannot be combined.
    pub(crate) fn slot(&self) -> u8 {
        match self {
            Self::ChoudhuryStiction { .. }
            | Self::KanoStiction { .. }
            | Self::LuGreSpoolStiction { .. } => 0,
            Self::TanhFriction { .. } | Self::LuGreFriction { .. } => 1,
            Self::PadeDelay { .. } => 2,
            Self::SensorLag2 { .. } => 3,
            Self::TwoInertia { .. } => 4,
            Self::MixedLeakage { .. } => 5,
            Self::PortOffset { .. } => 6,
        }
    }

    /// Check the parameters: the first bad one named, with what was expected.
    pub fn validate(&self) -> Result<(), String> {
        let form = self.form();
        // Each check passes only for a number in range (NaN fails them all).
        let need = |ok: bool, what: &str, v: f64, expected: &str| {
            if ok {
                Ok(())
            } else {
                Err(format!("effect {form}: {what} = {v}: expected {expected}"))
            }
        };
        match *self {
            Self::ChoudhuryStiction { s_frac, j_frac } | Self::KanoStiction { s_frac, j_frac } => {
                need((0.0..1.0).contains(&s_frac), "s_frac", s_frac, "in [0, 1)")?;
                need(
                    (0.0..=s_frac).contains(&j_frac),
                    "j_frac",
                    j_frac,
                    "in [0, s_frac]",
                )?;
            }
            Self::LuGreSpoolStiction {
                static_frac,
                coulomb_frac,
                stribeck_stroke_per_s,
                sigma0_per_stroke,
                sigma1_s_per_stroke,
            } => {
                need(
                    coulomb_frac > 0.0 && coulomb_frac < 1.0,
                    "coulomb_frac",
                    coulomb_frac,
                    "in (0, 1)",
                )?;
                need(
                    static_frac >= coulomb_frac && static_frac < 1.0,
                    "static_frac",
                    static_frac,
                    "in [coulomb_frac, 1)",
                )?;
                need(
                    stribeck_stroke_per_s > 0.0,
                    "stribeck_stroke_per_s",
                    stribeck_stroke_per_s,
                    "> 0",
                )?;
                need(
                    sigma0_per_stroke > 0.0,
                    "sigma0_per_stroke",
                    sigma0_per_stroke,
                    "> 0",
                )?;
                need(
                    sigma1_s_per_stroke >= 0.0,
                    "sigma1_s_per_stroke",
                    sigma1_s_per_stroke,
                    "≥ 0",
                )?;
            }
            Self::TanhFriction {
                coulomb_n_m,
                static_n_m,
                stribeck_rad_s,
                tanh_rad_s,
                viscous_n_m_s_per_rad,
            } => {
                need(coulomb_n_m >= 0.0, "coulomb_n_m", coulomb_n_m, "≥ 0")?;
                need(
                    static_n_m >= coulomb_n_m,
                    "static_n_m",
                    static_n_m,
                    "≥ coulomb_n_m",
                )?;
                need(
                    stribeck_rad_s > 0.0,
                    "stribeck_rad_s",
                    stribeck_rad_s,
                    "> 0",
                )?;
                need(tanh_rad_s > 0.0, "tanh_rad_s", tanh_rad_s, "> 0")?;
                need(
                    viscous_n_m_s_per_rad >= 0.0,
                    "viscous_n_m_s_per_rad",
                    viscous_n_m_s_per_rad,
                    "≥ 0",
                )?;
            }
            Self::LuGreFriction {
                coulomb_n_m,
                static_n_m,
                stribeck_rad_s,
                sigma0_n_m_per_rad,
                sigma1_n_m_s_per_rad,
                viscous_n_m_s_per_rad,
            } => {
                need(coulomb_n_m > 0.0, "coulomb_n_m", coulomb_n_m, "> 0")?;
                need(
                    static_n_m >= coulomb_n_m,
                    "static_n_m",
                    static_n_m,
                    "≥ coulomb_n_m",
                )?;
                need(
                    stribeck_rad_s > 0.0,
                    "stribeck_rad_s",
                    stribeck_rad_s,
                    "> 0",
                )?;
                need(
                    sigma0_n_m_per_rad > 0.0,
                    "sigma0_n_m_per_rad",
                    sigma0_n_m_per_rad,
                    "> 0",
                )?;
                need(
                    sigma1_n_m_s_per_rad >= 0.0,
                    "sigma1_n_m_s_per_rad",
                    sigma1_n_m_s_per_rad,
                    "≥ 0",
                )?;
                need(
                    viscous_n_m_s_per_rad >= 0.0,
                    "viscous_n_m_s_per_rad",
                    viscous_n_m_s_per_rad,
                    "≥ 0",
                )?;
            }
            Self::PadeDelay { delay_s } => {
                need(
                    delay_s > 0.0 && delay_s < 1.0,
                    "delay_s",
                    delay_s,
                    "in (0, 1) s",
                )?;
            }
            Self::SensorLag2 {
                natural_freq_hz,
                damping_ratio,
            } => {
                need(
                    natural_freq_hz > 0.0,
                    "natural_freq_hz",
                    natural_freq_hz,
                    "> 0",
                )?;
                need(
                    damping_ratio > 0.0 && damping_ratio < 5.0,
                    "damping_ratio",
                    damping_ratio,
                    "in (0, 5)",
                )?;
            }
            Self::TwoInertia {
                table_inertia_frac,
                spring_n_m_per_rad,
                damper_n_m_s_per_rad,
                table_viscous_frac,
            } => {
                need(
                    table_inertia_frac > 0.0 && table_inertia_frac < 1.0,
                    "table_inertia_frac",
                    table_inertia_frac,
                    "in (0, 1)",
                )?;
                need(
                    spring_n_m_per_rad > 0.0,
                    "spring_n_m_per_rad",
                    spring_n_m_per_rad,
                    "> 0",
                )?;
                need(
                    damper_n_m_s_per_rad >= 0.0,
                    "damper_n_m_s_per_rad",
                    damper_n_m_s_per_rad,
                    "≥ 0",
                )?;
                need(
                    (0.0..=1.0).contains(&table_viscous_frac),
                    "table_viscous_frac",
                    table_viscous_frac,
                    "in [0, 1]",
                )?;
            }
            Self::MixedLeakage {
                laminar_m3_per_s_pa,
                turbulent_m3_per_s_sqrt_pa,
                transition_pa,
            } => {
                need(
                    laminar_m3_per_s_pa >= 0.0,
                    "laminar_m3_per_s_pa",
                    laminar_m3_per_s_pa,
                    "≥ 0",
                )?;
                need(
                    turbulent_m3_per_s_sqrt_pa >= 0.0,
                    "turbulent_m3_per_s_sqrt_pa",
                    turbulent_m3_per_s_sqrt_pa,
                    "≥ 0",
                )?;
                need(transition_pa > 0.0, "transition_pa", transition_pa, "> 0")?;
            }
            Self::PortOffset { offset_frac } => {
                need(
                    offset_frac.abs() < 0.5,
                    "offset_frac",
                    offset_frac,
                    "in (−0.5, 0.5)",
                )?;
            }
        }
        Ok(())
    }
}
