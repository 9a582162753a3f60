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
//! WARNING: the applied torques are explicit (evaluated at the step's
//! start); the asymmetry torque is faded in over |ω| < 1e-3 rad/s so that
//! it acts only while the load moves, as in the plant.

use fmscope_plant::{
    LoadMechanics, LoadState, Model, PlantError, Procedure, RunOptions, Simulation, Trace,
};
use mujoco_rs::prelude::*;

use crate::mjcf::{AxisMechanics, MjcfError, MjcfOptions};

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
    let load = MujocoLoad::from_model(model, &MjcfOptions::default())?;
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
}

impl MujocoLoad {
    /// The load of `model` as MuJoCo steps it.
    pub fn from_model(model: &Model, opts: &MjcfOptions) -> Result<Self, EngineError> {
        Self::new(AxisMechanics::from_model(model, opts)?)
    }

    /// Compile `axis`'s MJCF.
    pub fn new(axis: AxisMechanics) -> Result<Self, EngineError> {
        let xml = axis.mjcf();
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
        })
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

    /// The current angles and rates.
    pub fn state(&self) -> LoadState {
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
        "MuJoCo 3.17.0 (mujoco-rs 7.0.0, implicitfast)".into()
    }

    fn reset(&mut self, s: LoadState) -> Result<(), String> {
        self.data.reset();
        let (ia, it) = (self.q_axis, self.q_twist);
        {
            let q = self.data.qpos_mut();
            q[ia] = s.actuator_angle_rad;
            if let Some(i) = it {
                q[i] = s.table_angle_rad - s.actuator_angle_rad;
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
        self.set_timestep(h_s);
        let w = self.data.qvel()[self.q_axis];
        let applied = self.applied_n_m(w);
        self.data.ctrl_mut()[0] = torque_n_m;
        self.data.qfrc_applied_mut()[self.q_axis] = applied;
        let before = self.bad_qacc();
        self.data.step();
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
