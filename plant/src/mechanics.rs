//! The seam for load mechanics stepped outside the plant's integrator.
//!
//! By default the load (rigid or two-inertia, friction, offset) is part of
//! the plant's own state vector and integrated with RK4 together with the
//! valve and the actuator pressure. A [`LoadMechanics`] given to
//! [`crate::Simulation::with_load_mechanics`] replaces that: the plant then
//! integrates only the valve, the actuator pressure and the pressure sensor,
//! and hands the hydraulic torque `Dm·PL` to the external mechanics once per
//! physics step (co-simulation), which returns the angles and rates. This is
//! how an independent rigid-body engine (MuJoCo, in `fmscope-mujoco`) steps
//! the load inside the closed loop.
//!
//! Coupling, per physics step of length `h` (Strang splitting, as the
//! Störmer–Verlet scheme splits a spring and a mass): the pressure (and the
//! valve) over `h/2` with the actuator rate held, the mechanics over `h`
//! under the torque of that half-step pressure, the pressure over the
//! second `h/2` with the new rate. For the hydraulic spring and the load's
//! mass this is second order and adds no energy (a first version, pressure
//! first with the rate extrapolated, then the load under the mean torque,
//! pumped energy into the lightly damped two-inertia mode and left the
//! closed loop ringing); its error is measured in `fmscope-mujoco`'s tests
//! against the plant's own path.
//!
//! WARNING: with external mechanics, the model's load section and load
//! effects are the external engine's to honour; the plant does not apply
//! them. Spool stick-slip events are committed at the ends of steps (not
//! located inside them, as the plant's own path does).

/// Angles and rates of the load [rad, rad/s]: the actuator side and the
/// table side (equal for a rigid load).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadState {
    /// Actuator-side angle θm [rad].
    pub actuator_angle_rad: f64,
    /// Actuator-side rate ωm [rad/s].
    pub actuator_rate_rad_s: f64,
    /// Table-side angle θt [rad] (what the displacement sensor reads).
    pub table_angle_rad: f64,
    /// Table-side rate ωt [rad/s].
    pub table_rate_rad_s: f64,
}

/// Load mechanics stepped by someone else than the plant.
pub trait LoadMechanics {
    /// What steps the load, for the run's metadata (`load_mechanics`).
    fn name(&self) -> String {
        "external".into()
    }
    /// Start from `state` (called once, when attached to a simulation).
    fn reset(&mut self, state: LoadState) -> Result<(), String>;
    /// Advance by `h_s` [s] with the hydraulic torque `torque_n_m` = Dm·PL
    /// [N·m] on the actuator side, held over the step; the state at its end.
    /// An error (the engine diverged, say) stops the run with its message.
    fn step(&mut self, torque_n_m: f64, h_s: f64) -> Result<LoadState, String>;
}
