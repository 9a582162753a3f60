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
/// `F = dir·(Fc + (Fs − Fc)·exp(−|v/vs|^δ)) + Bv·v`
/// (Armstrong-Hélouvry, Dupont & Canudas de Wit, Automatica 30(7), 1994;
/// shapes δ from 0.5 to 2 are used for measured Stribeck curves). At
/// `v = vs` the drop has gone `1 − e⁻¹` of the way to Fc for any δ; a small
/// δ drops faster below vs and slower above it.
///
/// WARNING: the Stribeck curve is static (no frictional memory or
/// pre-sliding displacement, as in the LuGre model); δ = 2 is computed as
/// `exp(−r·r)`, any other δ as `exp(−|r|.powf(δ))`.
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
    /// Shape δ of the Stribeck drop [-], 0.5–4; 2 = Gaussian.
    pub exponent: f64,
}

impl Stribeck {
    /// Friction force while sliding in direction `dir` at velocity `v`.
    #[inline]
    pub fn sliding(&self, dir: f64, v: f64) -> f64 {
        let r = v / self.vel_s;
        // δ = 2 keeps the original arithmetic, so its output is bit for bit
        // what it was before δ existed.
        let a = if self.exponent == 2.0 {
            r * r
        } else {
            r.abs().powf(self.exponent)
        };
        // e^−745.2 already rounds to 0: the guard changes no bit, and
        // spares libm's underflow path (errno, a tenth of a stiction
        // fit's time when the spool slides far above its Stribeck speed).
        let drop = if a > 745.2 { 0.0 } else { (-a).exp() };
        dir * (self.coulomb + (self.stat - self.coulomb) * drop) + self.viscous * v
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
            exponent: 2.0,
        };
        assert!((f.sliding(1.0, 0.0) - 30.0).abs() < 1e-12);
        assert!((f.sliding(1.0, 1.0) - 20.0).abs() < 1e-9);
        // Friction power F·v ≥ 0: it only dissipates.
        for v in [-2.0, -0.05, 0.05, 2.0] {
            assert!(f.sliding(f64::signum(v), v) * v > 0.0);
        }
    }

    fn stribeck(exponent: f64) -> Stribeck {
        Stribeck {
            coulomb: 20.0,
            stat: 30.0,
            vel_s: 0.1,
            viscous: 0.0,
            exponent,
        }
    }

    /// At v = vs the drop is e⁻¹ of the way back for every shape δ:
    /// F = Fc + (Fs − Fc)·e⁻¹ = 23.678794411714423 N·m here.
    #[test]
    fn stribeck_drop_at_the_stribeck_velocity_is_one_over_e_for_any_exponent() {
        let want = 20.0 + 10.0 * (-1.0f64).exp();
        for delta in [0.5, 1.0, 1.5, 2.0, 3.0, 4.0] {
            let f = stribeck(delta);
            for dir in [1.0, -1.0] {
                let got = f.sliding(dir, dir * 0.1);
                assert!((got - dir * want).abs() < 1e-12, "δ = {delta}: {got}");
            }
        }
    }

    /// At v = vs/2 the drop is exp(−0.5^δ): exp(−0.5) = 0.6065 for δ = 1
    /// (26.065 N·m), exp(−0.25) = 0.7788 for δ = 2 (27.788 N·m).
    #[test]
    fn stribeck_shape_at_half_the_stribeck_velocity() {
        for (delta, drop) in [(1.0, (-0.5f64).exp()), (2.0, (-0.25f64).exp())] {
            let got = stribeck(delta).sliding(1.0, 0.05);
            assert!(
                (got - (20.0 + 10.0 * drop)).abs() < 1e-12,
                "δ = {delta}: {got}"
            );
        }
        assert!((stribeck(1.0).sliding(1.0, 0.05) - 26.065306597126334).abs() < 1e-12);
        assert!((stribeck(2.0).sliding(1.0, 0.05) - 27.78800783071405).abs() < 1e-12);
    }

    /// δ = 2 is the pre-δ formula bit for bit, including the viscous term.
    #[test]
    fn regress_stribeck_exponent_two_is_the_gaussian_formula_bit_for_bit() {
        let f = Stribeck {
            viscous: 3.0,
            ..stribeck(2.0)
        };
        for v in [-3.0, -0.1, -0.0371, 0.0, 1e-9, 0.05, 0.1234567, 7.0] {
            let r: f64 = v / f.vel_s;
            let old = f64::signum(v) * (f.coulomb + (f.stat - f.coulomb) * (-r * r).exp())
                + f.viscous * v;
            assert_eq!(
                f.sliding(f64::signum(v), v).to_bits(),
                old.to_bits(),
                "v = {v}"
            );
        }
    }
}
