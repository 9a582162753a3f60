//! The load: table and unit under test on the actuator shaft.
//!
//! Rigid (default): `J·ω̇ = Dm·PL − B·ω − T_f(ω) − T0`, with `T0` the
//! constant load torque `load.offset_n_m` (signed, against positive motion).
//! With `structural_resonance`, two inertias joined by a torsional spring:
//! `Jm·ω̇m = Dm·PL − B·ωm − T_f(ωm) − T0 − Ts`, `Jt·ω̇t = Ts`,
//! `Ts = k·(θm − θt) + c·(ωm − ωt)`, with `Jt = r·J`, `Jm = (1 − r)·J`,
//! `k = Jt·(2π·f)²` (the table-side frequency with the actuator held) and
//! `c = 2ζ·√(k·Jt)`. The displacement sensor measures the table side θt.
//! `T_f` is the `load_friction` effect: Karnopp stick-slip with a
//! Coulomb + Stribeck + viscous sliding law, acting at the actuator. A stuck
//! load breaks away when `|Dm·PL − T0 − Ts|` exceeds the static level, so a
//! constant torque `|T0|` below it holds a body at rest.
//!
//! `friction_asymmetry` adds `ΔFc/2 + (ΔFv/2)·|ωm|` to the friction while
//! the actuator side moves.
//!
//! WARNING: one torsional mode only; bearing friction is viscous unless
//! `load_friction` is on; `T0` acts at the actuator side and does not
//! depend on position (no gravity torque varying with the angle).

use crate::friction::Stribeck;

/// Load with its parameters in SI.
#[derive(Debug, Clone)]
pub struct Load {
    /// Actuator-side inertia [kg·m²] (the whole inertia when rigid).
    pub jm: f64,
    /// Bearing viscous friction B [N·m·s/rad].
    pub b: f64,
    /// Constant load torque T0 [N·m], against positive motion.
    pub offset: f64,
    /// Friction of the `load_friction` effect [N·m, rad/s].
    pub friction: Option<Stribeck>,
    /// Two-inertia resonance: (table inertia Jt [kg·m²], k [N·m/rad], c [N·m·s/rad]).
    pub resonance: Option<Resonance>,
    /// The `friction_asymmetry` effect: (ΔFc/2 [N·m], ΔFv/2 [N·m·s/rad]),
    /// zero without it.
    pub asymmetry: (f64, f64),
}

/// The torsional mode of the two-inertia load.
#[derive(Debug, Clone, Copy)]
pub struct Resonance {
    /// Table-side inertia Jt [kg·m²].
    pub jt: f64,
    /// Spring stiffness k [N·m/rad].
    pub k: f64,
    /// Spring damping c [N·m·s/rad].
    pub c: f64,
}

impl Resonance {
    /// Spring torque [N·m] from actuator side (θm, ωm) to table side (θt, ωt).
    #[inline]
    pub fn torque(&self, th_m: f64, w_m: f64, th_t: f64, w_t: f64) -> f64 {
        self.k * (th_m - th_t) + self.c * (w_m - w_t)
    }
}

impl Load {
    /// The direction-dependent part of the friction [N·m] at actuator speed
    /// `w` [rad/s] while moving: `ΔFc/2 + (ΔFv/2)·|w|` (0 without
    /// `friction_asymmetry`).
    #[inline]
    pub fn asymmetric(&self, w: f64) -> f64 {
        self.asymmetry.0 + self.asymmetry.1 * w.abs()
    }

    /// Breakaway torque of the load friction [N·m] (0 without friction).
    #[inline]
    pub fn breakaway(&self) -> f64 {
        self.friction.map_or(0.0, |f| f.stat)
    }
}
