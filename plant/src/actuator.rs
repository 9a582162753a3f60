//! Rotary actuator: the compressibility of the trapped oil.
//!
//! `(Vt/4β)·dPL/dt = Q − Dm·ω − Ctp·PL` (Merritt 1967, §6.2), with load
//! pressure `PL = P1 − P2` [Pa], total trapped volume `Vt` [m³], effective
//! bulk modulus `β` [Pa], displacement `Dm` [m³/rad] and cross-port leakage
//! `Ctp` [m³/(s·Pa)] (the `internal_leakage` effect; 0 when off).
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
    /// Cross-port leakage Ctp [m³/(s·Pa)].
    pub ctp: f64,
}

impl Actuator {
    /// dPL/dt [Pa/s] for valve flow `q` [m³/s], actuator speed `w` [rad/s]
    /// and load pressure `pl` [Pa].
    #[inline]
    pub fn dpl_dt(&self, q: f64, w: f64, pl: f64) -> f64 {
        self.four_beta_over_vt * (q - self.dm * w - self.ctp * pl)
    }

    /// Hydraulic torque [N·m] at load pressure `pl` [Pa].
    #[inline]
    pub fn torque(&self, pl: f64) -> f64 {
        self.dm * pl
    }
}
