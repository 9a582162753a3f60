//! Rotary actuator: the compressibility of the trapped oil.
//!
//! `(Vt/4β)·dPL/dt = Q − Dm·ω − Q_leak(PL)` (Merritt 1967, §6.2), with load
//! pressure `PL = P1 − P2` [Pa], total trapped volume `Vt` [m³], effective
//! bulk modulus `β` [Pa], displacement `Dm` [m³/rad] and cross-port leakage
//! `Q_leak = Ctp·PL` [m³/s], `Ctp` [m³/(s·Pa)] (the `internal_leakage`
//! effect; 0 when off), or its power law ([`Actuator::leakage`]).
//! A blocked actuator (ω = 0, Ctp = 0) therefore builds pressure at
//! `(4β/Vt)·Q`.
//!
//! WARNING: both chambers are lumped at mid-stroke (the usual
//! linearisation of the chamber volumes); external leakage and the pressure
//! dependence of β are not modelled.

/// Actuator with its parameters in SI.
#[derive(Debug, Clone)]
pub struct Actuator {
    /// Displacement Dm [m³/rad].
    pub dm: f64,
    /// Hydraulic capacitance factor 4β/Vt [Pa/m³].
    pub four_beta_over_vt: f64,
    /// Cross-port leakage Ctp [m³/(s·Pa)] (at |PL| = Ps when `leak_exponent` < 1).
    pub ctp: f64,
    /// Flow exponent n of the leak [-]: 1 laminar (`Ctp·PL`), below 1 the
    /// power law of [`crate::Effect::InternalLeakage`].
    pub leak_exponent: f64,
    /// Supply pressure Ps [Pa], the power law's reference.
    pub ps: f64,
}

impl Actuator {
    /// dPL/dt [Pa/s] for valve flow `q` [m³/s], actuator speed `w` [rad/s]
    /// and load pressure `pl` [Pa].
    #[inline]
    pub fn dpl_dt(&self, q: f64, w: f64, pl: f64) -> f64 {
        self.four_beta_over_vt * (q - self.dm * w - self.leakage(pl))
    }

    /// Cross-port leakage flow [m³/s] at load pressure `pl` [Pa].
    #[inline]
    pub fn leakage(&self, pl: f64) -> f64 {
        if self.leak_exponent == crate::model::DEFAULT_LEAKAGE_EXPONENT {
            return self.ctp * pl;
        }
        let pt = crate::model::LEAKAGE_TRANSITION_FRAC * self.ps;
        let r2 = (pl * pl + pt * pt) / (self.ps * self.ps);
        self.ctp * pl * r2.powf(0.5 * (self.leak_exponent - 1.0))
    }

    /// Hydraulic torque [N·m] at load pressure `pl` [Pa].
    #[inline]
    pub fn torque(&self, pl: f64) -> f64 {
        self.dm * pl
    }
}

#[cfg(test)]
mod tests {
    use super::Actuator;

    fn actuator(leak_exponent: f64) -> Actuator {
        Actuator {
            dm: 1e-4,
            four_beta_over_vt: 4.0 * 1.2e9 / 1.5e-4,
            ctp: 4e-12,
            leak_exponent,
            ps: 210e5,
        }
    }

    /// The laminar leak is `Ctp·PL` exactly; the power law is odd, rises
    /// with |PL|, equals `Ctp·Ps` at PL = Ps to the regularisation's
    /// (1 + 1e-4)^((n−1)/2), follows |PL|^n away from null, and keeps the
    /// finite slope `Ctp·(pt/Ps)^(n−1)` at null (10·Ctp for n = ½).
    #[test]
    fn leakage_is_laminar_by_default_and_a_regularised_power_law_below_one() {
        let lam = actuator(1.0);
        for pl in [-50e5, 0.0, 1e3, 123.4e5] {
            assert_eq!(lam.leakage(pl), lam.ctp * pl);
        }
        let a = actuator(0.5);
        let ps = a.ps;
        assert!((a.leakage(ps) / (a.ctp * ps) - 1.0).abs() < 1e-4);
        assert_eq!(a.leakage(-30e5), -a.leakage(30e5));
        let q = |pl: f64| a.leakage(pl);
        // |PL|^n: a quarter of the pressure, half the flow (+0.07 % from
        // the regularisation at 40 and 160 bar).
        let r = q(160e5) / q(40e5);
        assert!((r - 2.0).abs() < 2e-3, "{r}");
        let slope = (q(1.0) - q(-1.0)) / 2.0;
        assert!((slope / (10.0 * a.ctp) - 1.0).abs() < 1e-6, "{slope}");
        assert!((slope / (a.ctp * crate::leakage_null_slope_factor(0.5)) - 1.0).abs() < 1e-6);
        let mut last = f64::MIN;
        for i in -100..=100 {
            let v = q(i as f64 * 2.1e5);
            assert!(v > last);
            last = v;
        }
        // It enters the pressure rate as the laminar leak does.
        assert_eq!(
            a.dpl_dt(1e-4, 0.2, 30e5),
            a.four_beta_over_vt * (1e-4 - a.dm * 0.2 - a.leakage(30e5))
        );
    }
}
