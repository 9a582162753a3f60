//! Stick-slip friction shared by the spool (valve stiction) and the load.
//!
//! Karnopp's model (Karnopp, J. Dyn. Sys. Meas. Control 107, 1985): while a
//! body is stuck its velocity is held at zero and nothing moves it until the
//! applied force exceeds the breakaway level; while it slides, friction
//! opposes the direction of sliding. The discrete stick/slip state is
//! committed once per integration step ([`StickSlip::begin_step`] before,
//! [`StickSlip::end_step`] after), so the integrator's stages all see the
//! same friction branch.
//!
//! WARNING: a velocity reversal inside a step is caught at the end of that
//! step (the velocity is set to zero there), so the event time is resolved to
//! one physics step (125 µs by default). This can only remove kinetic
//! energy, never add it.

/// Stick/slip state of one body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StickSlip {
    /// The body is stuck: its velocity is held at zero.
    pub stuck: bool,
    /// Direction of sliding (+1 or −1) while not stuck.
    pub dir: f64,
}

impl StickSlip {
    /// A body at rest, stuck.
    pub fn at_rest() -> Self {
        Self {
            stuck: true,
            dir: 1.0,
        }
    }

    /// Before a step: break away if the applied force exceeds `breakaway`.
    pub fn begin_step(&mut self, vel: f64, applied: f64, breakaway: f64) {
        if self.stuck {
            if applied.abs() > breakaway {
                self.stuck = false;
                self.dir = applied.signum();
            }
        } else if vel != 0.0 {
            self.dir = vel.signum();
        }
    }

    /// After a step: a sliding body whose velocity crossed zero stops there,
    /// and sticks unless the applied force still exceeds `breakaway`.
    pub fn end_step(&mut self, vel: &mut f64, applied: f64, breakaway: f64) {
        if self.stuck {
            *vel = 0.0;
        } else if *vel * self.dir <= 0.0 {
            *vel = 0.0;
            if applied.abs() <= breakaway {
                self.stuck = true;
            } else {
                self.dir = applied.signum();
            }
        }
    }
}

/// Coulomb + Stribeck + viscous friction force of a sliding body:
/// `F = dir·(Fc + (Fs − Fc)·exp(−(v/vs)²)) + Bv·v`
/// (Armstrong-Hélouvry, Dupont & Canudas de Wit, Automatica 30(7), 1994).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stribeck {
    /// Coulomb (sliding) level, in the body's force unit.
    pub coulomb: f64,
    /// Static (breakaway) level ≥ `coulomb`.
    pub stat: f64,
    /// Stribeck velocity, in the body's velocity unit (> 0).
    pub vel_s: f64,
    /// Viscous coefficient.
    pub viscous: f64,
}

impl Stribeck {
    /// Friction force while sliding in direction `dir` at velocity `v`.
    #[inline]
    pub fn sliding(&self, dir: f64, v: f64) -> f64 {
        let r = v / self.vel_s;
        dir * (self.coulomb + (self.stat - self.coulomb) * (-r * r).exp()) + self.viscous * v
    }
}
