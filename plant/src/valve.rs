//! Two-stage servo valve: spool dynamics and the pressure-flow law.
//!
//! Spool, normalised `x ∈ [−1, 1]` (1 = fully open), commanded by the
//! normalised current `u = drive/drive_limit + bias`:
//! `ẍ = ωv²(u − x) − 2ζv·ωv·ẋ − f_spool` (Merritt, *Hydraulic Control
//! Systems*, 1967, §5; Jelali & Kroll, *Hydraulic Servo-systems*, 2003, §3.3),
//! where `f_spool` is the spool friction of the `valve_stiction` effect in
//! its default `karnopp` form (Karnopp static + Coulomb, in units of the
//! full-drive force ωv²). In its forms on the command (`two_parameter`,
//! `kano`, `choudhury`) the spool is frictionless (`f_spool = 0`) and `u` is
//! replaced by the map's output ([`crate::CommandStiction`]), updated once
//! per controller sample.
//!
//! Load flow of a critically-centred 4-way valve [m³/s]:
//! - `orifice_nonlinearity` on (turbulent orifices):
//!   `Q = Kv·x·√(Ps − sgn(x)·PL) − Kc·PL`, `Kv = Q_rated/√Δp_rated`;
//! - off (linear valve): `Q = Kq·x − Kc·PL`, `Kq = Kv·√Ps` (the no-load
//!   flow gain of the same valve).
//!
//! WARNING: the square root is made laminar (linear in the drop) below
//! `laminar_drop_bar`, to bound its slope at zero drop; beyond `PL = Ps`
//! the flow reverses with the square root of the excess.
//! WARNING: the spool is clamped to its stroke ±1 with zero velocity at the
//! stops; flow forces on the spool and overlap/underlap are not modelled.

use crate::friction::{StickSlip, Stribeck};
use crate::stiction::CommandStiction;

/// Servo valve with its parameters in SI.
#[derive(Debug, Clone)]
pub struct ServoValve {
    /// Spool natural frequency ωv [rad/s].
    pub wv: f64,
    /// Spool damping ratio ζv [-].
    pub zeta: f64,
    /// Orifice coefficient Kv [m³/(s·√Pa)].
    pub kv: f64,
    /// Linear flow gain Kq [m³/s] per unit spool.
    pub kq: f64,
    /// Null flow-pressure coefficient Kc [m³/(s·Pa)].
    pub kc: f64,
    /// Supply pressure Ps [Pa].
    pub ps: f64,
    /// Laminar transition drop [Pa] when the orifice law is on.
    pub orifice: Option<f64>,
    /// Spool friction (valve_stiction, `karnopp` form), in units of ωv²
    /// (force per full drive).
    pub stiction: Option<Stribeck>,
    /// Stiction of the spool command (valve_stiction, `two_parameter`,
    /// `kano` or `choudhury` form), applied once per controller sample
    /// before the spool.
    pub command_stiction: Option<CommandStiction>,
    /// Null bias added to the normalised command [-].
    pub bias: f64,
}

impl ServoValve {
    /// Force on the spool from the torque motor and feedback spring, per unit
    /// mass (its static friction acts against this).
    #[inline]
    pub fn spool_applied(&self, x: f64, u: f64) -> f64 {
        self.wv * self.wv * (u - x)
    }

    /// Breakaway level of the spool friction (same unit as `spool_applied`).
    #[inline]
    pub fn spool_breakaway(&self) -> f64 {
        self.stiction.map_or(0.0, |s| s.stat)
    }

    /// Spool acceleration [1/s²] for spool `x`, velocity `xd`, command `u`.
    #[inline]
    pub fn spool_accel(&self, x: f64, xd: f64, u: f64, slip: &StickSlip) -> f64 {
        let mut a = self.spool_applied(x, u) - 2.0 * self.zeta * self.wv * xd;
        if let Some(f) = &self.stiction {
            if slip.stuck {
                return 0.0;
            }
            a -= f.sliding(slip.dir, xd);
        }
        a
    }

    /// The spool position `x ∈ [−1, 1]` that passes the load flow `q`
    /// [m³/s] at load pressure `pl` [Pa]: [`Self::flow`] inverted. On each
    /// side of the null the flow is linear in `x` (the drop across the
    /// metering orifice is fixed by the side and `pl`), so where that drop
    /// is positive (`|pl| < Ps`) the side's line is solved directly;
    /// elsewhere by bisection (it increases with `x` wherever the drop is
    /// positive). A flow beyond what the open valve passes gives the stop
    /// it lies beyond.
    pub fn spool_for_flow(&self, q: f64, pl: f64) -> f64 {
        let (mut lo, mut hi) = (-1.0, 1.0);
        if !q.is_finite() || self.flow(hi, pl) <= q {
            return if q.is_nan() { 0.0 } else { hi };
        }
        if self.flow(lo, pl) >= q {
            return lo;
        }
        // The flow through the spool per unit of opening on the side the
        // flow `target` needs (the orifice's drop is fixed by that side).
        let target = q + self.kc * pl;
        let gain = match self.orifice {
            None => self.kq,
            Some(p_lam) => {
                let drop = self.ps - target.signum() * pl;
                if drop.abs() >= p_lam {
                    self.kv * drop.signum() * drop.abs().sqrt()
                } else {
                    self.kv * drop / p_lam.sqrt()
                }
            }
        };
        if gain > 0.0 {
            let x = target / gain;
            if x.is_finite() && x.abs() <= 1.0 {
                return x;
            }
        }
        // 60 halvings: 2 / 2^60 ≈ 2e-18 of the stroke.
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.flow(mid, pl) < q {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Load flow [m³/s] at spool `x` and load pressure `pl` [Pa].
    #[inline]
    pub fn flow(&self, x: f64, pl: f64) -> f64 {
        let q = match self.orifice {
            Some(p_lam) => {
                let drop = self.ps - x.signum() * pl;
                let root = if drop.abs() >= p_lam {
                    drop.signum() * drop.abs().sqrt()
                } else {
                    drop / p_lam.sqrt()
                };
                self.kv * x * root
            }
            None => self.kq * x,
        };
        q - self.kc * pl
    }
}
