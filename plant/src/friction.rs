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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stuck_body_breaks_away_only_above_the_static_level() {
        let mut s = StickSlip::at_rest();
        s.begin_step(0.0, 0.9, 1.0);
        assert!(s.stuck);
        s.begin_step(0.0, -1.1, 1.0);
        assert!(!s.stuck && s.dir == -1.0);
    }

    #[test]
    fn sliding_body_stops_at_zero_velocity_and_sticks_below_breakaway() {
        let mut s = StickSlip {
            stuck: false,
            dir: 1.0,
        };
        let mut v = -1e-6; // crossed zero during the step
        s.end_step(&mut v, 0.5, 1.0);
        assert_eq!(v, 0.0);
        assert!(s.stuck);
        let mut s = StickSlip {
            stuck: false,
            dir: 1.0,
        };
        let mut v = -1e-6;
        s.end_step(&mut v, -2.0, 1.0);
        assert!(!s.stuck && s.dir == -1.0 && v == 0.0);
    }

    #[test]
    fn stribeck_friction_opposes_sliding_and_drops_to_coulomb() {
        let f = Stribeck {
            coulomb: 20.0,
            stat: 30.0,
            vel_s: 0.1,
            viscous: 0.0,
        };
        assert!((f.sliding(1.0, 0.0) - 30.0).abs() < 1e-12);
        assert!((f.sliding(1.0, 1.0) - 20.0).abs() < 1e-9);
        // Friction power F·v ≥ 0: it only dissipates.
        for v in [-2.0, -0.05, 0.05, 2.0] {
            assert!(f.sliding(f64::signum(v), v) * v > 0.0);
        }
    }
}
