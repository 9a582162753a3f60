//! The continuous plant between controller samples: servo valve spool,
//! metering edges, oil compressibility, load, and the continuous parts of
//! the hidden effects (Padé delay, transducer lag, LuGre bristles).
//!
//! State (SI): spool `x` [-] and `ẋ/ωv` [-]; load pressure `PL` [Pa];
//! actuator side `θm` [rad], `ωm` [rad/s]; table side `θt`, `ωt` (two
//! inertias only); LuGre bristle deflection `z` [rad] (load) and `z_v`
//! [stroke] (spool, [`Effect::LuGreSpoolStiction`]); transducer lag
//! output `p_s` [Pa] and `ṗ_s/ωn` [Pa]; Padé states `w`, `ρ` [-] (scaled
//! so every state is of the order of its physical range).
//!
//! Equations (Merritt, *Hydraulic Control Systems*, 1967, §5–6; Jelali &
//! Kroll, *Hydraulic Servo-systems*, 2003, §3):
//! - spool: `ẍ = ωv²(u − x − F_v) − 2ζv·ωv·ẋ` (`F_v` the LuGre spool
//!   friction when on, else 0), stroke ±1 (a state event stops it
//!   at an end; it leaves when `u` points back inside);
//! - valve: `Q = Kv·x'·r(Ps − sgn(x')·PL) − Kc·PL`, `x' = x + offset`
//!   ([`crate::FlowLaw`]);
//! - oil: `(Vt/4β)·ṖL = Q − Dm·ωm − Q_leak(PL)`;
//! - load: `J·ω̇ = Dm·PL − B·ω − T_f`; two inertias:
//!   `Jm·ω̇m = Dm·PL − (1 − s)·B·ωm − T_f − T_k`, `Jt·ω̇t = T_k − s·B·ωt`,
//!   `T_k = k(θm − θt) + c(ωm − ωt)`.
//!
//! WARNING: chamber volumes are lumped at mid-stroke; no flow forces on the
//! spool; no external leakage; β does not depend on pressure.

use crate::axis::{Axis, Effect, FlowLaw};
use crate::rk::{N, State, System};

pub const X: usize = 0;
pub const XD: usize = 1;
pub const PL: usize = 2;
pub const THM: usize = 3;
pub const WM: usize = 4;
pub const THT: usize = 5;
pub const WT: usize = 6;
pub const Z: usize = 7;
pub const PS1: usize = 8;
pub const PS2: usize = 9;
pub const PW: usize = 10;
pub const PR: usize = 11;
pub const ZV: usize = 12;

/// How far past the null [-] the null event may be located.
const NULL_BAND: f64 = 1e-12;

#[derive(Debug, Clone, Copy)]
enum Friction {
    None,
    Tanh {
        tc: f64,
        ts: f64,
        ws: f64,
        wt: f64,
        bv: f64,
    },
    LuGre {
        tc: f64,
        ts: f64,
        ws: f64,
        s0: f64,
        s1: f64,
        bv: f64,
    },
}

/// The plant in SI with the spool command of the current sample.
#[derive(Debug, Clone)]
pub struct Plant {
    wv: f64,
    zv: f64,
    kv: f64,
    kc: f64,
    ps: f64,
    /// Δt² of the regularised root; `None`: linear valve.
    dt2: Option<f64>,
    offset: f64,
    c_h: f64,
    dm: f64,
    leak: Option<(f64, f64, f64)>,
    /// Actuator-side inertia (the whole J when rigid).
    jm: f64,
    /// (Jt, k, c, Bt) of a two-inertia load.
    two: Option<(f64, f64, f64, f64)>,
    bm: f64,
    friction: Friction,
    lag: Option<(f64, f64)>,
    /// Padé: (a1 = 6/τ, a0/a1 = 2/τ).
    pade: Option<(f64, f64)>,
    /// LuGre spool friction: (Fs, Fc, vs, σ0, σ1).
    spool_lugre: Option<(f64, f64, f64, f64, f64)>,
    /// Spool command of this sample (after any stiction map) [-].
    pub u: f64,
    /// At a stroke end: +1, −1, or 0 when free.
    pub stop: i8,
    /// Side of the metering edges' null the opening `x + offset` is on
    /// (±1): the orifice law has a kink there, located as a state event.
    side: f64,
}

impl Plant {
    pub fn new(a: &Axis, effects: &[Effect]) -> Self {
        let two_pi = 2.0 * std::f64::consts::PI;
        let kv = a.rated_flow_m3_s / a.rated_drop_pa.sqrt();
        let mut p = Self {
            wv: two_pi * a.spool_freq_hz,
            zv: a.spool_damping,
            kv,
            kc: a.kc_m3_per_s_pa,
            ps: a.supply_pa,
            dt2: match a.flow_law {
                FlowLaw::Orifice { transition_drop_pa } => Some(transition_drop_pa.powi(2)),
                FlowLaw::Linear => None,
            },
            offset: 0.0,
            c_h: 4.0 * a.bulk_modulus_pa / a.volume_m3,
            dm: a.dm_m3_per_rad,
            leak: None,
            jm: a.inertia_kg_m2,
            two: None,
            bm: a.viscous_n_m_s_per_rad,
            friction: Friction::None,
            lag: None,
            pade: None,
            spool_lugre: None,
            u: 0.0,
            stop: 0,
            side: 1.0,
        };
        for e in effects {
            match *e {
                Effect::TanhFriction {
                    coulomb_n_m,
                    static_n_m,
                    stribeck_rad_s,
                    tanh_rad_s,
                    viscous_n_m_s_per_rad,
                } => {
                    p.friction = Friction::Tanh {
                        tc: coulomb_n_m,
                        ts: static_n_m,
                        ws: stribeck_rad_s,
                        wt: tanh_rad_s,
                        bv: viscous_n_m_s_per_rad,
                    }
                }
                Effect::LuGreFriction {
                    coulomb_n_m,
                    static_n_m,
                    stribeck_rad_s,
                    sigma0_n_m_per_rad,
                    sigma1_n_m_s_per_rad,
                    viscous_n_m_s_per_rad,
                } => {
                    p.friction = Friction::LuGre {
                        tc: coulomb_n_m,
                        ts: static_n_m,
                        ws: stribeck_rad_s,
                        s0: sigma0_n_m_per_rad,
                        s1: sigma1_n_m_s_per_rad,
                        bv: viscous_n_m_s_per_rad,
                    }
                }
                Effect::PadeDelay { delay_s } => p.pade = Some((6.0 / delay_s, 2.0 / delay_s)),
                Effect::SensorLag2 {
                    natural_freq_hz,
                    damping_ratio,
                } => p.lag = Some((two_pi * natural_freq_hz, damping_ratio)),
                Effect::TwoInertia {
                    table_inertia_frac,
                    spring_n_m_per_rad,
                    damper_n_m_s_per_rad,
                    table_viscous_frac,
                } => {
                    let j = a.inertia_kg_m2;
                    p.jm = (1.0 - table_inertia_frac) * j;
                    p.bm = (1.0 - table_viscous_frac) * a.viscous_n_m_s_per_rad;
                    p.two = Some((
                        table_inertia_frac * j,
                        spring_n_m_per_rad,
                        damper_n_m_s_per_rad,
                        table_viscous_frac * a.viscous_n_m_s_per_rad,
                    ));
                }
                Effect::MixedLeakage {
                    laminar_m3_per_s_pa,
                    turbulent_m3_per_s_sqrt_pa,
                    transition_pa,
                } => {
                    p.leak = Some((
                        laminar_m3_per_s_pa,
                        turbulent_m3_per_s_sqrt_pa,
                        transition_pa * transition_pa,
                    ))
                }
                Effect::PortOffset { offset_frac } => p.offset = offset_frac,
                Effect::LuGreSpoolStiction {
                    static_frac,
                    coulomb_frac,
                    stribeck_stroke_per_s,
                    sigma0_per_stroke,
                    sigma1_s_per_stroke,
                } => {
                    p.spool_lugre = Some((
                        static_frac,
                        coulomb_frac,
                        stribeck_stroke_per_s,
                        sigma0_per_stroke,
                        sigma1_s_per_stroke,
                    ))
                }
                Effect::ChoudhuryStiction { .. } | Effect::KanoStiction { .. } => {}
            }
        }
        p
    }

    /// Typical size of each state, for the absolute tolerances.
    pub fn scales(&self, a: &Axis) -> State {
        let mut s = [1.0; N];
        s[X] = 1.0;
        s[XD] = 1.0;
        s[PL] = a.supply_pa;
        s[THM] = 0.1;
        s[WM] = 1.0;
        s[THT] = 0.1;
        s[WT] = 1.0;
        s[Z] = match self.friction {
            Friction::LuGre { tc, s0, .. } => tc / s0,
            _ => 1.0,
        };
        s[PS1] = a.supply_pa;
        s[PS2] = a.supply_pa;
        s[PW] = 1.0;
        s[PR] = 1.0;
        s[ZV] = self.spool_lugre.map_or(1.0, |(_, fc, _, s0, _)| fc / s0);
        s
    }

    /// The command the spool sees (through the Padé delay when on).
    pub fn spool_input(&self, y: &State) -> f64 {
        match self.pade {
            // y = u − 2w.
            Some(_) => self.u - 2.0 * y[PW],
            None => self.u,
        }
    }

    /// Valve load flow [m³/s] at state `y`.
    pub fn flow(&self, y: &State) -> f64 {
        let x = y[X] + self.offset;
        let pl = y[PL];
        let q = match self.dt2 {
            Some(dt2) => {
                let drop = if x >= 0.0 { self.ps - pl } else { self.ps + pl };
                self.kv * x * drop / (drop * drop + dt2).sqrt().sqrt()
            }
            None => self.kv * self.ps.sqrt() * x,
        };
        q - self.kc * pl
    }

    /// The friction torque on the actuator side [N·m] and the bristle rate.
    fn friction(&self, w: f64, z: f64) -> (f64, f64) {
        match self.friction {
            Friction::None => (0.0, 0.0),
            Friction::Tanh { tc, ts, ws, wt, bv } => {
                let r = w / ws;
                (
                    (tc + (ts - tc) * (-r * r).exp()) * (w / wt).tanh() + bv * w,
                    0.0,
                )
            }
            Friction::LuGre {
                tc,
                ts,
                ws,
                s0,
                s1,
                bv,
            } => {
                let r = w / ws;
                let e = (-r * r).exp();
                let g = tc + (ts - tc) * e;
                let zd = w - s0 * w.abs() * z / g;
                (s0 * z + s1 * e * zd + bv * w, zd)
            }
        }
    }

    /// The displacement the encoder reads [rad].
    pub fn encoder_rad(&self, y: &State) -> f64 {
        if self.two.is_some() { y[THT] } else { y[THM] }
    }

    /// The encoder side's velocity [rad/s].
    pub fn encoder_vel(&self, y: &State) -> f64 {
        if self.two.is_some() { y[WT] } else { y[WM] }
    }

    /// The pressure the transducer reads before its noise [Pa].
    pub fn transducer_pa(&self, y: &State) -> f64 {
        if self.lag.is_some() { y[PS1] } else { y[PL] }
    }

    /// Whether the state has left every physical bound (a diverged run).
    pub fn out_of_bounds(&self, y: &State) -> Option<(&'static str, f64)> {
        if y[PL].abs() > 3.0 * self.ps {
            return Some(("load pressure [Pa]", y[PL]));
        }
        if y[WM].abs() > 1e3 {
            return Some(("actuator speed [rad/s]", y[WM]));
        }
        None
    }
}

impl System for Plant {
    fn deriv(&self, y: &State, dy: &mut State) {
        let u = self.spool_input(y);
        if self.stop == 0 {
            // The spool friction and the bristles' rate (LuGre only).
            let (f, zd) = match self.spool_lugre {
                Some((fs, fc, vs, s0, s1)) => {
                    let v = self.wv * y[XD];
                    let e = (-(v / vs).powi(2)).exp();
                    let g = fc + (fs - fc) * e;
                    let zd = v - s0 * v.abs() * y[ZV] / g;
                    (s0 * y[ZV] + s1 * e * zd, zd)
                }
                None => (0.0, 0.0),
            };
            dy[X] = self.wv * y[XD];
            dy[XD] = self.wv * (u - y[X] - f) - 2.0 * self.zv * self.wv * y[XD];
            dy[ZV] = zd;
        } else {
            dy[X] = 0.0;
            dy[XD] = 0.0;
            dy[ZV] = 0.0;
        }
        let pl = y[PL];
        let mut leak = 0.0;
        if let Some((cl, ct, p02)) = self.leak {
            leak = cl * pl + ct * pl / (pl * pl + p02).sqrt().sqrt();
        }
        dy[PL] = self.c_h * (self.flow(y) - self.dm * y[WM] - leak);
        let (tf, zd) = self.friction(y[WM], y[Z]);
        dy[Z] = zd;
        let drive = self.dm * pl - self.bm * y[WM] - tf;
        dy[THM] = y[WM];
        match self.two {
            None => {
                dy[WM] = drive / self.jm;
                dy[THT] = 0.0;
                dy[WT] = 0.0;
            }
            Some((jt, k, c, bt)) => {
                let tk = k * (y[THM] - y[THT]) + c * (y[WM] - y[WT]);
                dy[WM] = (drive - tk) / self.jm;
                dy[THT] = y[WT];
                dy[WT] = (tk - bt * y[WT]) / jt;
            }
        }
        match self.lag {
            Some((wn, zeta)) => {
                dy[PS1] = wn * y[PS2];
                dy[PS2] = wn * (pl - y[PS1]) - 2.0 * zeta * wn * y[PS2];
            }
            None => {
                dy[PS1] = 0.0;
                dy[PS2] = 0.0;
            }
        }
        match self.pade {
            // w = a1·s/(s² + a1·s + a0)·u with ρ = r/a1:
            // ẇ = a1(u − w − ρ), ρ̇ = (a0/a1)·w.
            Some((a1, a0_a1)) => {
                dy[PW] = a1 * (self.u - y[PW] - y[PR]);
                dy[PR] = a0_a1 * y[PW];
            }
            None => {
                dy[PW] = 0.0;
                dy[PR] = 0.0;
            }
        }
    }

    /// Two events: the spool reaching a stroke end, and (orifice law only)
    /// the opening crossing the null, where `∂Q/∂x` jumps from
    /// `Kv·r(Ps − PL)` to `Kv·r(Ps + PL)`: a step across that kink would
    /// lose the method's order (without the event, a hundredfold tighter
    /// tolerance bought little: docs/measurements.md).
    fn event(&self, y: &State) -> f64 {
        if self.stop != 0 {
            return 1.0;
        }
        let g_stop = 1.0 - y[X].abs();
        match self.dt2 {
            // Positive on the current side and up to 1e-12 past the null.
            Some(_) => g_stop.min(self.side * (y[X] + self.offset) + NULL_BAND),
            None => g_stop,
        }
    }

    fn on_event(&mut self, y: &mut State) {
        if y[X].abs() > 0.5 {
            self.stop = if y[X] > 0.0 { 1 } else { -1 };
            y[X] = f64::from(self.stop);
            y[XD] = 0.0;
        } else {
            // At the null: snap onto it (an error below 1e-9 of the stroke,
            // far inside the tolerance) and take the side it is moving to.
            y[X] = -self.offset;
            self.side = if y[XD] >= 0.0 { 1.0 } else { -1.0 };
        }
    }

    fn after_step(&mut self, y: &mut State) -> bool {
        self.release(y)
    }

    /// Every state but the spool's bristles when the LuGre spool friction
    /// is off: they came last (state 13), and counting the zero they stay
    /// at would have widened every other case's steps and changed its logs
    /// (the LuGre load friction at Tc = 15 N·m then read as beyond the
    /// catalogue; docs/measurements.md).
    fn norm_states(&self) -> usize {
        if self.spool_lugre.is_some() { N } else { N - 1 }
    }
}

impl Plant {
    /// Leave a stroke end when the command points back inside. True when it did.
    pub fn release(&mut self, y: &State) -> bool {
        if self.stop != 0 && f64::from(self.stop) * (self.spool_input(y) - y[X]) < 0.0 {
            self.stop = 0;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rk::Dopri5;

    /// A blocked actuator (ω held at 0 by a huge inertia) with the spool
    /// fully open builds pressure at (4β/Vt)·Q at first.
    #[test]
    fn blocked_actuator_pressure_rate() {
        let mut a = Axis::nominal();
        a.inertia_kg_m2 = 1e12;
        let mut p = Plant::new(&a, &[]);
        let mut y = [0.0; N];
        y[X] = 1.0;
        p.stop = 1;
        p.u = 1.0;
        let q0 = p.flow(&y);
        let mut s = Dopri5::new(1e-10, &p.scales(&a), 1e-4);
        s.advance(&mut p, 0.0, 1e-6, &mut y).unwrap();
        let rate = y[PL] / 1e-6;
        let expect = 4.0 * a.bulk_modulus_pa / a.volume_m3 * q0;
        assert!((rate / expect - 1.0).abs() < 1e-3, "{rate} vs {expect}");
    }

    /// LuGre spool friction (Fs = 0.02, Fc = 0.012, vs = 0.05 stroke/s,
    /// σ0 = 300 per stroke) under a command ramped from rest at 0.05 per
    /// second, the spool's own spring the only other force:
    /// - on its bristles at first: `x = u/(1 + σ0)` within 10 % below
    ///   0.1·Fs (the bristles' slow slip is LuGre's pre-sliding creep,
    ///   which grows towards the breakaway; docs/measurements.md);
    /// - held: under 1 % of the command's travel below 0.9·Fs;
    /// - it breaks away between 0.9 and 1.05·Fs and leaps at least
    ///   0.9·(Fs − Fc) (the friction falls to Fc as it slides);
    /// - then sticks and slips: the command leads the spool by between
    ///   0.5·Fc and 1.1·Fs to the end.
    #[test]
    fn lugre_spool_holds_on_its_bristles_then_breaks_away() {
        let a = Axis::nominal();
        let (fs, fc, s0) = (0.02, 0.012, 300.0);
        let wv = 2.0 * std::f64::consts::PI * a.spool_freq_hz;
        let e = Effect::LuGreSpoolStiction {
            static_frac: fs,
            coulomb_frac: fc,
            stribeck_stroke_per_s: 0.05,
            sigma0_per_stroke: s0,
            sigma1_s_per_stroke: (1.0 + s0).sqrt() / wv,
        };
        // The load held (a huge inertia): only the spool matters here.
        let mut a = a;
        a.inertia_kg_m2 = 1e12;
        let mut p = Plant::new(&a, &[e]);
        let mut y: State = [0.0; N];
        let dt = 2.5e-4;
        let mut s = Dopri5::new(1e-8, &p.scales(&a), dt);
        let mut broke_at = None;
        for k in 0..4000 {
            let t = k as f64 * dt;
            let u = 0.05 * t;
            p.u = u;
            s.invalidate();
            s.advance(&mut p, t, dt, &mut y).unwrap();
            // The spool after a step at command u (the bristle mode, at
            // about 3.1 kHz = 180 Hz·√301, settles well inside one).
            if u > 0.01 * fs && u < 0.1 * fs {
                let r = y[X] * (1.0 + s0) / u;
                assert!(
                    (r - 1.0).abs() < 0.1,
                    "bristle stiffness off by {r} at u = {u}"
                );
            }
            if u > 0.0 && u < 0.9 * fs {
                assert!(y[X] < 0.01 * u, "crept {} at u = {u}", y[X]);
            }
            match broke_at {
                None if y[X] > 0.1 * u => {
                    broke_at = Some(u);
                    // The leap: within 20 ms of breaking away.
                    let mut y2 = y;
                    let mut p2 = p.clone();
                    let mut s2 = Dopri5::new(1e-8, &p.scales(&a), dt);
                    for j in 1..=80 {
                        p2.u = u + 0.05 * j as f64 * dt;
                        s2.invalidate();
                        s2.advance(&mut p2, t + j as f64 * dt, dt, &mut y2).unwrap();
                    }
                    assert!(y2[X] > 0.9 * (fs - fc), "leapt only to {}", y2[X]);
                }
                Some(_) => {
                    let lead = u - y[X];
                    assert!(lead > 0.5 * fc && lead < 1.1 * fs, "lead {lead} at u = {u}");
                }
                None => {}
            }
        }
        let u_break = broke_at.expect("broke away");
        assert!(
            u_break > 0.9 * fs && u_break < 1.05 * fs,
            "broke away at u = {u_break}"
        );
    }

    /// The Padé delay's steady state passes the command unchanged, and its
    /// phase at low frequency is that of the delay: a 20 Hz sine through a
    /// 1 ms delay lags 7.2°, to 0.1 %.
    #[test]
    fn pade_phase_matches_the_delay() {
        let a = Axis::nominal();
        let tau = 1e-3;
        let p0 = Plant::new(&a, &[Effect::PadeDelay { delay_s: tau }]);
        let (a1, a0_a1) = p0.pade.unwrap();
        // Transfer function at s = jω: (s² − a1 s + a0)/(s² + a1 s + a0).
        let w = 2.0 * std::f64::consts::PI * 20.0;
        let a0 = a0_a1 * a1;
        let num = (a0 - w * w, -a1 * w);
        let den = (a0 - w * w, a1 * w);
        let phase = num.1.atan2(num.0) - den.1.atan2(den.0);
        assert!((phase / (-w * tau) - 1.0).abs() < 1e-3, "{phase}");
    }
}
