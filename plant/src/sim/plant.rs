//! The continuous plant (servo valve, actuator, load, pressure sensor)
//! built from a model and its effects, and its state derivative.

use std::f64::consts::PI;

use super::state::{BAR, DEG, LPM, N, P_MEAS, PL, State, TH_M, TH_T, W_M, W_T, X, XD, axpy};
use crate::actuator::Actuator;
use crate::friction::{StickSlip, Stribeck};
use crate::load::{Load, Resonance};
use crate::model::{Effect, Model, StictionForm};
use crate::stiction::{AnchorLaw, AnchoredStiction, CommandStiction, TwoParameterStiction};
use crate::valve::ServoValve;

/// The continuous plant: servo valve, actuator, load, pressure sensor.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    pub(crate) valve: ServoValve,
    pub(crate) actuator: Actuator,
    pub(crate) load: Load,
    /// 1/τ of the pressure sensor lag [1/s], if on.
    pub(crate) sensor_lag_inv_s: Option<f64>,
    /// 1/Jm [1/(kg·m²)].
    inv_jm: f64,
}

impl Plant {
    /// The plant of `m`: its sections, then each effect switched on.
    pub(crate) fn from_model(m: &Model) -> Self {
        let mut plant = Self::without_effects(m);
        for e in &m.effects {
            plant.switch_on(e, m.load.inertia_kg_m2);
        }
        // A two-inertia load leaves only part of the inertia on the actuator.
        plant.inv_jm = 1.0 / plant.load.jm;
        plant
    }

    /// The valve, actuator and rigid load of `m`'s sections, no effect on.
    fn without_effects(m: &Model) -> Self {
        let ps = m.actuator.supply_pressure_bar * BAR;
        let kv = m.valve.rated_flow_lpm / LPM / (m.valve.rated_drop_bar * BAR).sqrt();
        let j = m.load.inertia_kg_m2;
        Self {
            valve: ServoValve {
                wv: 2.0 * PI * m.valve.natural_freq_hz,
                zeta: m.valve.damping_ratio,
                kv,
                kq: kv * ps.sqrt(),
                kc: m.valve.kc_m3_per_s_pa,
                ps,
                orifice: None,
                stiction: None,
                command_stiction: None,
                bias: 0.0,
            },
            actuator: Actuator {
                dm: m.actuator.dm_m3_per_rad,
                four_beta_over_vt: 4.0 * m.actuator.bulk_modulus_pa / m.actuator.volume_m3,
                ctp: 0.0,
                leak_exponent: crate::model::DEFAULT_LEAKAGE_EXPONENT,
                ps,
            },
            load: Load {
                jm: j,
                b: m.load.viscous_n_m_s_per_rad,
                offset: m.load.offset_n_m,
                friction: None,
                resonance: None,
                asymmetry: (0.0, 0.0),
            },
            sensor_lag_inv_s: None,
            inv_jm: 1.0 / j,
        }
    }

    /// Switch effect `e` on, on a load of total inertia `j` [kg·m²].
    fn switch_on(&mut self, e: &Effect, j: f64) {
        match *e {
            Effect::OrificeNonlinearity { laminar_drop_bar } => {
                self.valve.orifice = Some(laminar_drop_bar * BAR)
            }
            Effect::ValveStiction {
                static_frac,
                coulomb_frac,
                form,
            } => self.switch_on_valve_stiction(static_frac, coulomb_frac, form),
            Effect::LoadFriction {
                coulomb_n_m,
                static_n_m,
                stribeck_vel_deg_s,
                viscous_n_m_s_per_rad,
                stribeck_exponent,
            } => {
                self.load.friction = Some(Stribeck {
                    coulomb: coulomb_n_m,
                    stat: static_n_m,
                    vel_s: stribeck_vel_deg_s * DEG,
                    viscous: viscous_n_m_s_per_rad,
                    exponent: stribeck_exponent,
                })
            }
            Effect::InternalLeakage {
                ctp_m3_per_s_pa,
                flow_exponent,
            } => {
                self.actuator.ctp = ctp_m3_per_s_pa;
                self.actuator.leak_exponent = flow_exponent;
            }
            Effect::ValveNullBias { bias_frac } => self.valve.bias = bias_frac,
            Effect::TransportDelay { .. } => {}
            Effect::StructuralResonance {
                freq_hz,
                damping_ratio,
                table_inertia_frac,
            } => {
                let jt = table_inertia_frac * j;
                self.load.jm = j - jt;
                let k = jt * (2.0 * PI * freq_hz).powi(2);
                self.load.resonance = Some(Resonance {
                    jt,
                    k,
                    c: 2.0 * damping_ratio * (k * jt).sqrt(),
                });
            }
            Effect::PressureSensorLag { time_constant_s } => {
                if time_constant_s > 0.0 {
                    self.sensor_lag_inv_s = Some(1.0 / time_constant_s)
                }
            }
            Effect::FrictionAsymmetry {
                coulomb_diff_n_m,
                viscous_diff_n_m_s_per_rad,
            } => self.load.asymmetry = (0.5 * coulomb_diff_n_m, 0.5 * viscous_diff_n_m_s_per_rad),
        }
    }

    /// `valve_stiction` in its form: Karnopp friction on the spool inside
    /// the integrator, or a map on the spool command.
    fn switch_on_valve_stiction(
        &mut self,
        static_frac: f64,
        coulomb_frac: f64,
        form: StictionForm,
    ) {
        let anchored = |law| {
            Some(CommandStiction::Anchored(AnchoredStiction {
                law,
                s: static_frac,
                j: coulomb_frac,
            }))
        };
        let valve = &mut self.valve;
        match form {
            StictionForm::Karnopp => {
                let w2 = valve.wv * valve.wv;
                valve.stiction = Some(Stribeck {
                    coulomb: coulomb_frac * w2,
                    stat: static_frac * w2,
                    // A sharp Stribeck drop: the data-driven
                    // stick-slip models jump straight from
                    // static to sliding.
                    vel_s: 1e-3,
                    viscous: 0.0,
                    exponent: 2.0,
                });
            }
            StictionForm::TwoParameter => {
                valve.command_stiction = Some(CommandStiction::TwoParameter(TwoParameterStiction {
                    fs: static_frac,
                    fd: coulomb_frac,
                }))
            }
            StictionForm::Kano => valve.command_stiction = anchored(AnchorLaw::Kano),
            StictionForm::Choudhury => valve.command_stiction = anchored(AnchorLaw::Choudhury),
        }
    }

    /// Torque applied to the actuator side other than friction and
    /// viscosity: `Dm·PL − T0` (− the spring torque of a two-inertia load).
    #[inline]
    pub(super) fn load_applied(&self, s: &State) -> f64 {
        let t = self.actuator.torque(s[PL]) - self.load.offset;
        match &self.load.resonance {
            Some(r) => t - r.torque(s[TH_M], s[W_M], s[TH_T], s[W_T]),
            None => t,
        }
    }

    /// One classical RK4 step of length `h` from `s`, friction branches fixed.
    #[inline(always)]
    pub(super) fn rk4(&self, s: &State, u: f64, h: f64, sp: &StickSlip, ld: &StickSlip) -> State {
        let k1 = self.deriv(s, u, sp, ld);
        let k2 = self.deriv(&axpy(s, 0.5 * h, &k1), u, sp, ld);
        let k3 = self.deriv(&axpy(s, 0.5 * h, &k2), u, sp, ld);
        let k4 = self.deriv(&axpy(s, h, &k3), u, sp, ld);
        let mut n = *s;
        for i in 0..N {
            n[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        n
    }

    /// The state derivative with spool command `u` and committed stick states.
    #[inline(always)]
    fn deriv(&self, s: &State, u: f64, spool: &StickSlip, load: &StickSlip) -> State {
        let mut d = [0.0; N];
        let spool_moving = !(self.valve.stiction.is_some() && spool.stuck);
        if spool_moving {
            d[X] = s[XD];
            d[XD] = self.valve.spool_accel(s[X], s[XD], u, spool);
        }
        let q = self.valve.flow(s[X], s[PL]);
        d[PL] = self.actuator.dpl_dt(q, s[W_M], s[PL]);
        let load_moving = !(self.load.friction.is_some() && load.stuck);
        let ts = match &self.load.resonance {
            Some(r) => {
                let ts = r.torque(s[TH_M], s[W_M], s[TH_T], s[W_T]);
                d[TH_T] = s[W_T];
                d[W_T] = ts / r.jt;
                ts
            }
            None => 0.0,
        };
        if load_moving {
            let mut torque = self.actuator.torque(s[PL]) - self.load.b * s[W_M] - ts;
            if let Some(f) = &self.load.friction {
                torque -= f.sliding(load.dir, s[W_M]);
            }
            torque -= self.load.offset + self.load.asymmetric(s[W_M]);
            d[TH_M] = s[W_M];
            d[W_M] = torque * self.inv_jm;
        }
        if self.load.resonance.is_none() {
            d[TH_T] = d[TH_M];
            d[W_T] = d[W_M];
        }
        d[P_MEAS] = match self.sensor_lag_inv_s {
            Some(inv) => (s[PL] - s[P_MEAS]) * inv,
            None => d[PL],
        };
        d
    }

    /// The derivative of the hydraulic states only (spool, load pressure,
    /// pressure reading) with the actuator rate `w_m` given from outside
    /// (external load mechanics); the load's entries are zero.
    #[inline(always)]
    pub(super) fn deriv_hydraulic(&self, s: &State, u: f64, spool: &StickSlip, w_m: f64) -> State {
        let mut d = [0.0; N];
        if !(self.valve.stiction.is_some() && spool.stuck) {
            d[X] = s[XD];
            d[XD] = self.valve.spool_accel(s[X], s[XD], u, spool);
        }
        let q = self.valve.flow(s[X], s[PL]);
        d[PL] = self.actuator.dpl_dt(q, w_m, s[PL]);
        d[P_MEAS] = match self.sensor_lag_inv_s {
            Some(inv) => (s[PL] - s[P_MEAS]) * inv,
            None => d[PL],
        };
        d
    }
}
