//! MuJoCo steps the load: [`MujocoLoad`] compiles the MJCF of
//! [`crate::mjcf::AxisMechanics`] with MuJoCo 3.17.0 (through `mujoco-rs`)
//! and advances it under a given hydraulic torque, either alone (driven by a
//! torque history, for the verification) or inside the closed loop as the
//! plant's [`LoadMechanics`].
//!
//! Per step of length `h`: `ctrl` = Dm·Δp, the torques MJCF cannot say
//! (Stribeck drop, offset, friction asymmetry; see [`crate::mjcf`]) as
//! `qfrc_applied` on the actuator hinge from the rate at the step's start,
//! then one `mj_step` with MuJoCo's `implicitfast` integrator (a step that
//! differs from the model's time step swaps in a copy of the model with
//! that step: the transport delay splits a controller period in two).
//!
//! **The angles handed to the plant are MuJoCo's less its half-step
//! lead.** MuJoCo's step is semi-implicit (symplectic) Euler: the rate
//! first, `v₁ = v₀ + h·a(q₀, v₀, τ)`, then the angle with the new rate,
//! `q₁ = q₀ + h·v₁`. Under a constant acceleration from rest that gives
//! `qₙ = a·tₙ²/2 + (h/2)·vₙ`: the angle is the staggered (leapfrog) angle
//! at `tₙ + h/2`, and read as the angle at `tₙ` it leads the plant's RK4 by
//! `h/2·ω` (62.5 µs at the plant's 125 µs step). Inside the closed loop that
//! lead is a time shift between the load pressure and the motion, which the
//! diagnosis read as a `pressure_sensor_lag` on data with nothing hidden.
//! Each step therefore books the lead, `e₁ = e₀ + (h/2)·(v₁ − v₀)` (from
//! MuJoCo's `q₁ = q₀ + h·v₁`, `q − e` is exactly the trapezoidal integral of
//! MuJoCo's rates, second order, and stays right when the step changes
//! length or a stop or friction stops the load), [`MujocoLoad::state`]
//! reports `q − e`, and a reset starts MuJoCo `e = (h/2)·v` ahead. MuJoCo's
//! own dynamics are untouched: its spring, friction and limit forces act
//! on its staggered angle, as in any MuJoCo model.
//!
//! WARNING: the applied torques are explicit (evaluated at the step's
//! start); the asymmetry torque is faded in over |ω| < 1e-3 rad/s so that
//! it acts only while the load moves, as in the plant.

use fmscope_plant::{
    LoadMechanics, LoadState, Model, PlantError, Procedure, RunOptions, Simulation, Trace,
};
use mujoco_rs::prelude::*;

use crate::mjcf::{AxisMechanics, MjcfError, MjcfOptions};

/// MuJoCo steps per physics step of the plant in [`simulate`] (see
/// [`MujocoLoad::with_substeps`]).
pub const DEFAULT_SUBSTEPS: usize = 1;

/// The rate below which the load counts as at rest for the asymmetry
/// torque [rad/s] (MuJoCo's friction creep is ~1e-7 rad/s).
pub const MOVING_RAD_S: f64 = 1e-3;

/// Why MuJoCo could not take or step the model.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Mjcf(#[from] MjcfError),
    #[error("MuJoCo refused the generated MJCF: {0}")]
    Compile(String),
    #[error("MuJoCo model has no joint `{0}`")]
    NoJoint(&'static str),
    #[error(transparent)]
    Plant(#[from] PlantError),
}

/// Run `test` on `model` with the load stepped by MuJoCo inside the closed
/// loop (stops and time step as [`MjcfOptions::default`]): the
/// plant's controller, valve, actuator pressure and sensors, MuJoCo's
/// mechanics. The run's metadata names MuJoCo under `load_mechanics`.
pub fn simulate(model: &Model, test: &Procedure, opts: RunOptions) -> Result<Trace, EngineError> {
    simulate_with_substeps(model, test, opts, DEFAULT_SUBSTEPS)
}

/// [`simulate`] with `substeps` MuJoCo steps per physics step of the plant.
pub fn simulate_with_substeps(
    model: &Model,
    test: &Procedure,
    opts: RunOptions,
    substeps: usize,
) -> Result<Trace, EngineError> {
    let load = MujocoLoad::from_model(model, &MjcfOptions::default())?.with_substeps(substeps);
    let trace = Simulation::new(model, test, opts)?
        .with_load_mechanics(Box::new(load))?
        .run()?;
    Ok(trace)
}

/// The load of a model, compiled and stepped by MuJoCo.
pub struct MujocoLoad {
    data: MjData<Box<MjModel>>,
    /// A copy of the model for a step other than the current one.
    spare: Option<Box<MjModel>>,
    axis: AxisMechanics,
    /// qpos / dof index of the actuator hinge and of the twist (two-inertia).
    q_axis: usize,
    q_twist: Option<usize>,
    /// MuJoCo's angle lead over the trapezoidal integral of its rates, of
    /// the actuator hinge and of the twist [rad] (module docs).
    lead_rad: [f64; 2],
    /// MuJoCo steps per step of the plant ([`MujocoLoad::with_substeps`]).
    substeps: usize,
}

impl MujocoLoad {
    /// The load of `model` as MuJoCo steps it.
    pub fn from_model(model: &Model, opts: &MjcfOptions) -> Result<Self, EngineError> {
        Self::new(AxisMechanics::from_model(model, opts)?)
    }

    /// Compile `axis`'s MJCF.
    pub fn new(axis: AxisMechanics) -> Result<Self, EngineError> {
        let xml = axis.mjcf_for_stepper();
        let model =
            MjModel::from_xml_string(&xml).map_err(|e| EngineError::Compile(e.to_string()))?;
        let joint = |name: &'static str| -> Result<usize, EngineError> {
            let id = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
                .ok_or(EngineError::NoJoint(name))?;
            Ok(model.jnt_dofadr()[id] as usize)
        };
        let q_axis = joint("axis")?;
        let q_twist = match axis.resonance {
            Some(_) => Some(joint("twist")?),
            None => None,
        };
        let spare = Some(Box::new(model.clone()));
        Ok(Self {
            data: MjData::new(Box::new(model)),
            spare,
            axis,
            q_axis,
            q_twist,
            lead_rad: [0.0; 2],
            substeps: 1,
        })
    }

    /// Take `n` MuJoCo steps of `h/n` for each step `h` of the plant, the
    /// hydraulic torque held, the applied torques re-evaluated each time
    /// (`n` = 0 counts as 1). MuJoCo's first-order errors (the implicit
    /// damping's lag, the soft constraints' slip) shrink as `h/n`.
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.substeps = n.max(1);
        self
    }

    /// MuJoCo steps per step of the plant.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The mechanics it was built from.
    pub fn axis(&self) -> &AxisMechanics {
        &self.axis
    }

    /// The compiled MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data (state, forces).
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// The current angles and rates, at the same instant: MuJoCo's angles
    /// less their half-step lead (module docs).
    pub fn state(&self) -> LoadState {
        let raw = self.raw_state();
        let [e_m, e_tw] = self.lead_rad;
        LoadState {
            actuator_angle_rad: raw.actuator_angle_rad - e_m,
            table_angle_rad: raw.table_angle_rad - e_m - e_tw,
            ..raw
        }
    }

    /// MuJoCo's own angles (half a step ahead of its rates) and rates.
    pub fn raw_state(&self) -> LoadState {
        let (q, v) = (self.data.qpos(), self.data.qvel());
        let (th_m, w_m) = (q[self.q_axis], v[self.q_axis]);
        let (th_t, w_t) = match self.q_twist {
            Some(i) => (th_m + q[i], w_m + v[i]),
            None => (th_m, w_m),
        };
        LoadState {
            actuator_angle_rad: th_m,
            actuator_rate_rad_s: w_m,
            table_angle_rad: th_t,
            table_rate_rad_s: w_t,
        }
    }

    /// The rates of the actuator hinge and of the twist [rad/s].
    fn dof_rates(&self) -> [f64; 2] {
        let v = self.data.qvel();
        [v[self.q_axis], self.q_twist.map_or(0.0, |i| v[i])]
    }

    /// The generalised torque on the actuator hinge that MJCF cannot say
    /// [N·m], at actuator rate `w` [rad/s]: the Stribeck drop as an aid
    /// that vanishes at rest, minus the offset and the asymmetry torque.
    pub fn applied_n_m(&self, w: f64) -> f64 {
        let mut t = -self.axis.offset_n_m;
        if let Some(f) = self.axis.friction
            && f.stat > f.coulomb
            && w != 0.0
        {
            let r = (w / f.vel_s).abs();
            let drop = if f.exponent == 2.0 {
                (-r * r).exp()
            } else {
                (-r.powf(f.exponent)).exp()
            };
            t += (f.stat - f.coulomb) * (1.0 - drop) * w.signum();
        }
        let (dc, dv) = self.axis.asymmetry;
        if (dc, dv) != (0.0, 0.0) {
            t -= (dc + dv * w.abs()) * (w.abs() / MOVING_RAD_S).min(1.0);
        }
        t
    }

    /// Use time step `h_s` for the next steps.
    fn set_timestep(&mut self, h_s: f64) {
        if self.data.model().opt().timestep == h_s {
            return;
        }
        if let Some(mut spare) = self.spare.take() {
            spare.opt_mut().timestep = h_s;
            self.spare = Some(self.data.swap_model(spare));
        }
    }

    /// Number of MuJoCo's "bad acceleration" warnings so far (it resets
    /// the state when one happens).
    fn bad_qacc(&self) -> i32 {
        self.data.ffi().warning[mujoco_rs::mujoco_c::mjtWarning::mjWARN_BADQACC as usize].number
    }
}

impl LoadMechanics for MujocoLoad {
    fn name(&self) -> String {
        format!(
            "MuJoCo 3.17.0 (mujoco-rs 7.0.0, implicitfast, {} step(s) per plant step)",
            self.substeps
        )
    }

    fn reset(&mut self, s: LoadState) -> Result<(), String> {
        self.data.reset();
        let (ia, it) = (self.q_axis, self.q_twist);
        // MuJoCo starts half a step ahead of `s` (module docs).
        let half_h = 0.5 * self.axis.timestep_s / self.substeps as f64;
        let w_tw = s.table_rate_rad_s - s.actuator_rate_rad_s;
        self.lead_rad = [
            half_h * s.actuator_rate_rad_s,
            if it.is_some() { half_h * w_tw } else { 0.0 },
        ];
        {
            let q = self.data.qpos_mut();
            q[ia] = s.actuator_angle_rad + self.lead_rad[0];
            if let Some(i) = it {
                q[i] = s.table_angle_rad - s.actuator_angle_rad + self.lead_rad[1];
            }
        }
        let v = self.data.qvel_mut();
        v[ia] = s.actuator_rate_rad_s;
        if let Some(i) = it {
            v[i] = s.table_rate_rad_s - s.actuator_rate_rad_s;
        }
        Ok(())
    }

    fn step(&mut self, torque_n_m: f64, h_s: f64) -> Result<LoadState, String> {
        let n = self.substeps;
        let h = h_s / n as f64;
        self.set_timestep(h);
        let before = self.bad_qacc();
        let w = self.data.qvel()[self.q_axis];
        for _ in 0..n {
            let applied = self.applied_n_m(self.data.qvel()[self.q_axis]);
            self.data.ctrl_mut()[0] = torque_n_m;
            self.data.qfrc_applied_mut()[self.q_axis] = applied;
            let v0 = self.dof_rates();
            self.data.step();
            let v1 = self.dof_rates();
            for i in 0..2 {
                self.lead_rad[i] += 0.5 * h * (v1[i] - v0[i]);
            }
        }
        let s = self.state();
        if self.bad_qacc() != before
            || ![
                s.actuator_angle_rad,
                s.actuator_rate_rad_s,
                s.table_angle_rad,
                s.table_rate_rad_s,
            ]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(format!(
                "MuJoCo's acceleration became non-finite or huge (torque {torque_n_m} N·m, rate {w} rad/s, step {h_s} s)"
            ));
        }
        Ok(s)
    }
}
