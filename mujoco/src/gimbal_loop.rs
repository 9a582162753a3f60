//! The three-axis gimbal in closed loop: each axis with its own
//! fmscope controller, servo valve and actuator (the plant's
//! [`Simulation`], unchanged), the three nested frames stepped together by
//! MuJoCo's forward dynamics inside the loop.
//!
//! **How three one-axis simulations share one MuJoCo model.** Each axis
//! runs its own [`Simulation`] on its own thread, with an [`AxisLink`] as
//! its [`LoadMechanics`]. Per physics step the plant hands its link the
//! hydraulic torque `Dm·PL` and the step's length; the link posts them and
//! waits. When every axis has posted, the last one to arrive steps MuJoCo
//! up to the earliest of the posted step ends (each axis' torque held over
//! it, as `qfrc_applied` on its hinge) and answers the axes whose step ends
//! there; the others post again only after their answer. Axes with the same
//! physics step (the same controller rate and stable step) thus advance in
//! lock step, and axes with different ones at the union of their step
//! boundaries; no axis ever sees another's future. Angles are booked less
//! MuJoCo's half-step lead exactly as [`crate::engine::MujocoLoad`] books
//! them (its module docs say why).
//!
//! **Coupling torque.** Per MuJoCo step, from the mass matrix `M(q)` and
//! the bias forces `c(q, q̇)` (Coriolis, gyroscopic, gravity) at the step's
//! start and the step's mean acceleration `a = Δq̇/h`: axis `i` feels
//! `cᵢ + Σⱼ Mᵢⱼ aⱼ − J0ᵢ aᵢ` beyond what its one-axis model (inertia `J0ᵢ`,
//! the mass-matrix diagonal at zero angles) accounts for: the same
//! definition as [`crate::gimbal::AxisTorques::coupling_n_m`], here for the
//! motion the closed loop actually made.
//!
//! **Without the coupling** ([`simulate_uncoupled`]): each axis as the
//! one-axis plant with its own integrator and its zero-pose inertia, the
//! same model, demand and noise stream (the seed and test label are the
//! same, so the sensors draw the same noise): the difference in tracking
//! error between the two runs is the coupling's.
//!
//! **Each axis its own noise.** The plant's noise stream mixes the model's
//! seed with the test's label, so three axes from one model file running
//! one test would read the same sensor noise, correlated across the
//! gimbal as no three encoders are. Both runs therefore give each axis its
//! model's seed mixed with the axis's name ([`axis_noise_seed`]).
//!
//! WARNING: the frames are rigid and frictionless in MuJoCo (viscous
//! damping only): an axis model with `load_friction`, `structural_resonance`,
//! `friction_asymmetry` or a load offset is refused, not approximated; the
//! axes start at rest at zero angles.

use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};

use fmscope_plant::{
    LoadMechanics, LoadState, Model, Procedure, RunOptions, SampledDemand, Simulation, Trace,
};
use mujoco_rs::prelude::*;
use serde::Deserialize;

use crate::engine::EngineError;
use crate::gimbal::{AXES, Frame, Gimbal};

/// Step ends closer than this are one instant [s] (steps are ≥ µs; the
/// accumulated rounding of a 10-minute run's step sums is ~1e-10 s).
const SAME_INSTANT_S: f64 = 1e-9;

/// The load effects the rigid MuJoCo frames do not have.
const LOAD_EFFECTS: [&str; 3] = [
    "load_friction",
    "structural_resonance",
    "friction_asymmetry",
];

/// Why a gimbal file or run is refused.
#[derive(Debug, thiserror::Error)]
pub enum GimbalError {
    #[error("gimbal file: {0}")]
    Parse(String),
    #[error("gimbal axis `{axis}`: {reason}")]
    Axis { axis: &'static str, reason: String },
    #[error(transparent)]
    Engine(#[from] EngineError),
}

/// One axis' section of a gimbal file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSection {
    /// Mass of the frame [kg].
    pub mass_kg: f64,
    /// Principal inertias about the frame's centre of mass, along the
    /// world's x, y, z at zero angles [kg·m²].
    pub inertia_kg_m2: [f64; 3],
    /// Centre of mass relative to the axes' intersection [m]; default 0.
    #[serde(default)]
    pub com_m: [f64; 3],
    /// A model file for this axis' controller, valve and actuator, relative
    /// to the gimbal file; default: the default axis sized to this axis'
    /// zero-pose inertia ([`sized_axis_model`]). Its `load.inertia_kg_m2`
    /// is replaced by the gimbal's zero-pose inertia.
    pub model: Option<String>,
}

/// A gimbal file (`fmscope simulate --gimbal G.toml`).
///
/// ```toml
/// gravity_m_s2 = 9.81
/// [outer]
/// mass_kg = 200.0
/// inertia_kg_m2 = [60.0, 60.0, 80.0]
/// [middle]
/// mass_kg = 100.0
/// inertia_kg_m2 = [20.0, 25.0, 20.0]
/// [inner]
/// mass_kg = 30.0
/// inertia_kg_m2 = [1.5, 3.0, 3.0]
/// com_m = [0.0, 0.005, 0.0]
/// model = "inner.toml"
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GimbalFile {
    /// Gravity along −z [m/s²]; default 0.
    #[serde(default)]
    pub gravity_m_s2: f64,
    /// The `table` metadata of the log; default `fms-gimbal`.
    pub table: Option<String>,
    pub outer: AxisSection,
    pub middle: AxisSection,
    pub inner: AxisSection,
}

impl GimbalFile {
    /// Parse and check a gimbal file's text.
    pub fn from_toml(text: &str) -> Result<Self, GimbalError> {
        let g: Self = toml::from_str(text).map_err(|e| GimbalError::Parse(e.to_string()))?;
        if !(g.gravity_m_s2.is_finite() && g.gravity_m_s2 >= 0.0) {
            return Err(GimbalError::Parse(format!(
                "gravity_m_s2 = {}: expected a finite value ≥ 0",
                g.gravity_m_s2
            )));
        }
        for (axis, s) in g.sections() {
            let bad = |reason: String| GimbalError::Axis { axis, reason };
            if !(s.mass_kg.is_finite() && s.mass_kg > 0.0) {
                return Err(bad(format!("mass_kg = {}: expected > 0", s.mass_kg)));
            }
            if let Some(v) = s
                .inertia_kg_m2
                .iter()
                .find(|v| !(v.is_finite() && **v > 0.0))
            {
                return Err(bad(format!(
                    "inertia_kg_m2 has {v}: expected three values > 0"
                )));
            }
            let [a, b, c] = s.inertia_kg_m2;
            if a + b < c || b + c < a || a + c < b {
                return Err(bad(format!(
                    "inertia_kg_m2 = [{a}, {b}, {c}] breaks the triangle inequality (no rigid body has it)"
                )));
            }
            if let Some(v) = s.com_m.iter().find(|v| !v.is_finite()) {
                return Err(bad(format!("com_m has {v}: expected finite values")));
            }
        }
        Ok(g)
    }

    /// The sections with their axis names, outermost first.
    pub fn sections(&self) -> [(&'static str, &AxisSection); 3] {
        [
            (AXES[0].0, &self.outer),
            (AXES[1].0, &self.middle),
            (AXES[2].0, &self.inner),
        ]
    }

    /// The mechanics of the three frames.
    pub fn gimbal(&self) -> Gimbal {
        let f = |s: &AxisSection| Frame {
            mass_kg: s.mass_kg,
            inertia_kg_m2: s.inertia_kg_m2,
            com_m: s.com_m,
        };
        Gimbal {
            outer: f(&self.outer),
            middle: f(&self.middle),
            inner: f(&self.inner),
            gravity_m_s2: self.gravity_m_s2,
        }
    }

    /// The three axis models: each axis' model file (read by `read`, a
    /// path relative to `dir`) or the default axis sized to its inertia,
    /// with the zero-pose inertia of `g` and the axis' name.
    pub fn axis_models(
        &self,
        dir: &Path,
        mut read: impl FnMut(&Path) -> Result<String, String>,
    ) -> Result<[Model; 3], GimbalError> {
        let j0 = crate::gimbal::GimbalDynamics::new(&self.gimbal())?.zero_pose_inertia_kg_m2();
        let mut out = Vec::with_capacity(3);
        for (i, (axis, s)) in self.sections().into_iter().enumerate() {
            let bad = |reason: String| GimbalError::Axis { axis, reason };
            let mut m = match &s.model {
                None => sized_axis_model(&Model::default_axis(), j0[i]),
                Some(p) => {
                    let path = dir.join(p);
                    let text = read(&path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
                    let mut m = Model::from_toml(&text)
                        .map_err(|e| bad(format!("{}: {e}", path.display())))?;
                    m.load.inertia_kg_m2 = j0[i];
                    m
                }
            };
            m.run.axis = axis.into();
            if let Some(t) = &self.table {
                m.run.table = t.clone();
            } else {
                m.run.table = "fms-gimbal".into();
            }
            check_axis_model(axis, &m)?;
            out.push(m);
        }
        Ok(out.try_into().expect("three axes"))
    }
}

impl GimbalFile {
    /// The gimbal of this file as MJCF to open on its own
    /// ([`Gimbal::mjcf_with_motors`]): each hinge damped by its axis
    /// model's viscous friction, each motor limited to its actuator's
    /// stall torque `Dm·Ps` (displacement times supply pressure).
    pub fn mjcf(&self, models: &[Model; 3]) -> String {
        let damping = std::array::from_fn(|i| models[i].load.viscous_n_m_s_per_rad);
        let stall = std::array::from_fn(|i| {
            let a = &models[i].actuator;
            a.dm_m3_per_rad * a.supply_pressure_bar * 1e5
        });
        self.gimbal().mjcf_with_motors(damping, stall)
    }
}

/// `base` resized to a load of inertia `inertia_kg_m2` with the same
/// dynamics in degrees, bar and volts: actuator displacement, oil volume,
/// valve flow and leakage and the viscous friction all scale with the
/// inertia, so torque per bar, flow per degree per second and the hydraulic
/// natural frequency are unchanged and `base`'s controller gains fit.
pub fn sized_axis_model(base: &Model, inertia_kg_m2: f64) -> Model {
    let mut m = base.clone();
    let s = inertia_kg_m2 / base.load.inertia_kg_m2;
    m.load.inertia_kg_m2 = inertia_kg_m2;
    m.load.viscous_n_m_s_per_rad *= s;
    m.actuator.dm_m3_per_rad *= s;
    m.actuator.volume_m3 *= s;
    m.valve.rated_flow_lpm *= s;
    m.valve.kc_m3_per_s_pa *= s;
    for e in &mut m.effects {
        if let fmscope_plant::Effect::InternalLeakage {
            ctp_m3_per_s_pa, ..
        } = e
        {
            *ctp_m3_per_s_pa *= s;
        }
    }
    m
}

/// Refuse what the rigid frames cannot honour.
fn check_axis_model(axis: &'static str, m: &Model) -> Result<(), GimbalError> {
    let bad = |reason: String| GimbalError::Axis { axis, reason };
    m.validate().map_err(|e| bad(e.to_string()))?;
    if let Some(e) = LOAD_EFFECTS.iter().find(|e| m.effect(e).is_some()) {
        return Err(bad(format!(
            "effect `{e}` is a load effect, which the gimbal's rigid MuJoCo frames do not model; switch it off for this axis"
        )));
    }
    if m.load.offset_n_m != 0.0 {
        return Err(bad(format!(
            "load.offset_n_m = {}: the gimbal's torques on the frames come from MuJoCo (com_m, gravity_m_s2); set it to 0",
            m.load.offset_n_m
        )));
    }
    Ok(())
}

/// One axis' demand: a test procedure, with its samples for `replay`.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisDemand {
    pub test: Procedure,
    pub replay: Option<SampledDemand>,
}

impl AxisDemand {
    /// A generated test (`sine 2 5`, ...).
    pub fn test(test: Procedure) -> Self {
        Self { test, replay: None }
    }

    /// Sampled demand, named `label` in the run's `test` metadata.
    pub fn sampled(label: &str, s: SampledDemand) -> Self {
        Self {
            test: Procedure::Replay { path: label.into() },
            replay: Some(s),
        }
    }

    /// Hold zero for `duration_s`.
    pub fn hold(duration_s: f64) -> Self {
        Self::sampled(
            "hold 0",
            SampledDemand {
                t_s: vec![0.0, duration_s],
                pos_deg: vec![0.0; 2],
                vel_deg_s: Some(vec![0.0; 2]),
                acc_deg_s2: Some(vec![0.0; 2]),
            },
        )
    }
}

/// One closed-loop run of the gimbal.
pub struct GimbalRun {
    /// Each axis' run, outermost first (`axis` metadata: outer, middle,
    /// inner), with MuJoCo named under `load_mechanics`.
    pub traces: [Trace; 3],
    /// Per axis, at each controller sample: the hydraulic torque `Dm·PL`
    /// and the coupling torque over the physics step that starts there
    /// [N·m] (module docs).
    pub actuator_torque_n_m: [Vec<f64>; 3],
    pub coupling_n_m: [Vec<f64>; 3],
}

/// The per-axis figures of a coupled run beside its uncoupled twin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisSummary {
    /// Peak |Dm·PL| and peak |coupling| over the run [N·m].
    pub peak_actuator_n_m: f64,
    pub peak_coupling_n_m: f64,
    /// RMS of `true_pos − demand_pos` [deg], with the coupling (MuJoCo
    /// frames) and without (the one-axis plant).
    pub rms_error_coupled_deg: f64,
    pub rms_error_uncoupled_deg: f64,
    /// RMS of the difference of the two runs' `true_pos` [deg]: the
    /// tracking error the coupling adds.
    pub rms_coupling_error_deg: f64,
}

impl AxisSummary {
    /// Peak coupling as a percentage of the peak actuator torque.
    pub fn coupling_pct(&self) -> f64 {
        100.0 * self.peak_coupling_n_m / self.peak_actuator_n_m
    }
}

/// Summarise each axis from sample `from` on (to leave a start-up out).
pub fn summarise(coupled: &GimbalRun, uncoupled: &[Trace; 3], from: usize) -> [AxisSummary; 3] {
    std::array::from_fn(|i| {
        let c = &coupled.traces[i];
        let u = &uncoupled[i];
        let col = |t: &Trace, n: &str| t.column(n).expect("the plant logs it")[from..].to_vec();
        let (pc, pu, d) = (col(c, "true_pos"), col(u, "true_pos"), col(c, "demand_pos"));
        let rms = |a: &[f64], b: &[f64]| {
            (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
        };
        let peak = |v: &[f64]| v[from..].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        AxisSummary {
            peak_actuator_n_m: peak(&coupled.actuator_torque_n_m[i]),
            peak_coupling_n_m: peak(&coupled.coupling_n_m[i]),
            rms_error_coupled_deg: rms(&pc, &d),
            rms_error_uncoupled_deg: rms(&pu, &d),
            rms_coupling_error_deg: rms(&pc, &pu),
        }
    })
}

/// The demands' run options: the same duration on every axis.
fn options(d: &AxisDemand, duration_s: Option<f64>) -> RunOptions {
    RunOptions {
        duration_s,
        replay: d.replay.clone(),
        ..Default::default()
    }
}

/// The noise seed axis `axis` of a gimbal runs with: its model's `seed`
/// mixed with the axis's name (FNV-1a), so that the three axes draw
/// independent sensor noise whatever seeds their model files give (the
/// same seed included), and every run of one gimbal file draws the same.
pub fn axis_noise_seed(seed: u64, axis: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in axis.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    seed ^ h
}

/// `models` with each axis's noise seed its own ([`axis_noise_seed`]).
fn with_own_noise(models: &[Model; 3]) -> [Model; 3] {
    std::array::from_fn(|i| {
        let mut m = models[i].clone();
        m.sensors.seed = axis_noise_seed(m.sensors.seed, AXES[i].0);
        m
    })
}

/// Each axis alone, as the one-axis plant with its own integrator: the
/// run without the coupling.
pub fn simulate_uncoupled(
    models: &[Model; 3],
    demands: &[AxisDemand; 3],
    duration_s: Option<f64>,
) -> Result<[Trace; 3], EngineError> {
    let models = &with_own_noise(models);
    let mut out = Vec::with_capacity(3);
    for (m, d) in models.iter().zip(demands) {
        out.push(Simulation::new(m, &d.test, options(d, duration_s))?.run()?);
    }
    let mut out = out.into_iter();
    Ok(std::array::from_fn(|_| out.next().expect("three axes")))
}

/// The gimbal `g` in closed loop: axis `i` runs `models[i]` (controller,
/// valve, actuator, sensors; its load inertia should be the gimbal's
/// zero-pose inertia, which only the uncoupled twin uses) on `demands[i]`,
/// the frames stepped by MuJoCo. All axes must share the controller rate
/// and run for the same time.
pub fn simulate(
    g: &Gimbal,
    models: &[Model; 3],
    demands: &[AxisDemand; 3],
    duration_s: Option<f64>,
) -> Result<GimbalRun, GimbalError> {
    let models = &with_own_noise(models);
    for (i, m) in models.iter().enumerate() {
        check_axis_model(AXES[i].0, m)?;
        if m.controller.rate_hz != models[0].controller.rate_hz {
            return Err(GimbalError::Axis {
                axis: AXES[i].0,
                reason: format!(
                    "controller.rate_hz = {} differs from the outer axis' {}: the three axes log on one time base",
                    m.controller.rate_hz, models[0].controller.rate_hz
                ),
            });
        }
    }
    let damping = std::array::from_fn(|i| models[i].load.viscous_n_m_s_per_rad);
    let shared = Arc::new(Shared {
        coord: Mutex::new(Coordinator::new(g, damping)?),
        turn: Condvar::new(),
    });
    let mut sims = Vec::with_capacity(3);
    for (i, (m, d)) in models.iter().zip(demands).enumerate() {
        let sim = Simulation::new(m, &d.test, options(d, duration_s))
            .map_err(EngineError::from)?
            .with_load_mechanics(Box::new(AxisLink {
                axis: i,
                t_s: 0.0,
                shared: Arc::clone(&shared),
            }))
            .map_err(EngineError::from)?;
        sims.push(sim);
    }
    let lens: Vec<usize> = sims.iter().map(Simulation::len).collect();
    if lens.iter().any(|n| *n != lens[0]) {
        return Err(GimbalError::Axis {
            axis: AXES[lens.iter().position(|n| *n != lens[0]).unwrap_or(0)].0,
            reason: format!(
                "its run has {lens:?} samples (outer, middle, inner): give every axis the same duration"
            ),
        });
    }
    let results: Vec<Result<Trace, fmscope_plant::PlantError>> = std::thread::scope(|s| {
        let handles: Vec<_> = sims
            .into_iter()
            .enumerate()
            .map(|(i, sim)| {
                let shared = Arc::clone(&shared);
                s.spawn(move || {
                    let r = sim.run();
                    let mut c = shared.coord.lock().unwrap_or_else(|p| p.into_inner());
                    c.finished[i] = true;
                    if let Err(e) = &r
                        && c.error.is_none()
                    {
                        c.error = Some(format!("the {} axis stopped: {e}", AXES[i].0));
                    }
                    shared.turn.notify_all();
                    r
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("an axis thread panicked"))
            .collect()
    });
    let mut traces = Vec::with_capacity(3);
    for r in results {
        traces.push(r.map_err(EngineError::from)?);
    }
    let mut traces = traces.into_iter();
    let traces: [Trace; 3] = std::array::from_fn(|_| traces.next().expect("three axes"));
    let c = shared.coord.lock().unwrap_or_else(|p| p.into_inner());
    // Per controller sample: the physics step starting at its time.
    let fs = models[0].controller.rate_hz;
    let n = traces[0].len();
    let mut idx = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let t = k as f64 / fs;
        while j + 1 < c.log_t_s.len() && c.log_t_s[j] < t - SAME_INSTANT_S {
            j += 1;
        }
        idx.push(j);
    }
    let pick = |v: &Vec<f64>| idx.iter().map(|&j| v[j]).collect::<Vec<f64>>();
    Ok(GimbalRun {
        actuator_torque_n_m: std::array::from_fn(|i| pick(&c.log_torque[i])),
        coupling_n_m: std::array::from_fn(|i| pick(&c.log_coupling[i])),
        traces,
    })
}

/// The MuJoCo model and the axes' posted steps, behind one lock.
struct Shared {
    coord: Mutex<Coordinator>,
    turn: Condvar,
}

struct Coordinator {
    data: MjData<Box<MjModel>>,
    spare: Option<Box<MjModel>>,
    zero_pose_kg_m2: [f64; 3],
    t_s: f64,
    /// Each axis' posted step: its end [s] and its torque [N·m].
    pending: [Option<(f64, f64)>; 3],
    /// The state each axis was last answered with.
    answer: [LoadState; 3],
    lead_rad: [f64; 3],
    finished: [bool; 3],
    error: Option<String>,
    /// Per MuJoCo step: its start, the torques and the coupling.
    log_t_s: Vec<f64>,
    log_torque: [Vec<f64>; 3],
    log_coupling: [Vec<f64>; 3],
}

impl Coordinator {
    fn new(g: &Gimbal, damping: [f64; 3]) -> Result<Self, EngineError> {
        let model = MjModel::from_xml_string(&g.mjcf_with_damping(damping))
            .map_err(|e| EngineError::Compile(e.to_string()))?;
        let zero = crate::gimbal::GimbalDynamics::new(g)?.zero_pose_inertia_kg_m2();
        let spare = Some(Box::new(model.clone()));
        Ok(Self {
            data: MjData::new(Box::new(model)),
            spare,
            zero_pose_kg_m2: zero,
            t_s: 0.0,
            pending: [None; 3],
            answer: [LoadState::default(); 3],
            lead_rad: [0.0; 3],
            finished: [false; 3],
            error: None,
            log_t_s: Vec::new(),
            log_torque: Default::default(),
            log_coupling: Default::default(),
        })
    }

    /// Step MuJoCo to the earliest posted step end and answer the axes
    /// whose step ends there.
    fn advance(&mut self) {
        if let Some(i) = (0..3).find(|&i| self.finished[i]) {
            self.error = Some(format!(
                "the {} axis' run ended while another still ran: give every axis the same duration",
                AXES[i].0
            ));
            return;
        }
        let t1 = self
            .pending
            .iter()
            .flatten()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min);
        let h = t1 - self.t_s;
        if h > SAME_INSTANT_S {
            if self.data.model().opt().timestep != h
                && let Some(mut spare) = self.spare.take()
            {
                spare.opt_mut().timestep = h;
                self.spare = Some(self.data.swap_model(spare));
            }
            let torque: [f64; 3] = std::array::from_fn(|i| self.pending[i].map_or(0.0, |p| p.1));
            self.data.qfrc_applied_mut().copy_from_slice(&torque);
            let v0: [f64; 3] = self.data.qvel()[..3].try_into().expect("three hinges");
            let bad_before = self.bad_qacc();
            self.data.step();
            let v1: [f64; 3] = self.data.qvel()[..3].try_into().expect("three hinges");
            // M and c are of the step's start (mj_step's mj_forward).
            let mut m = [0.0; 9];
            let _ = self.data.full_m(&mut m);
            let c = self.data.qfrc_bias();
            let a: [f64; 3] = std::array::from_fn(|i| (v1[i] - v0[i]) / h);
            self.log_t_s.push(self.t_s);
            for i in 0..3 {
                self.lead_rad[i] += 0.5 * h * (v1[i] - v0[i]);
                let ma: f64 = (0..3).map(|j| m[3 * i + j] * a[j]).sum();
                self.log_torque[i].push(torque[i]);
                self.log_coupling[i].push(c[i] + ma - self.zero_pose_kg_m2[i] * a[i]);
            }
            let q = self.data.qpos();
            if self.bad_qacc() != bad_before || !q.iter().chain(&v1).all(|v| v.is_finite()) {
                self.error = Some(format!(
                    "MuJoCo's gimbal acceleration became non-finite or huge at t = {:.6} s (torques {torque:?} N·m)",
                    self.t_s
                ));
                return;
            }
        }
        self.t_s = t1;
        let (q, v) = (self.data.qpos(), self.data.qvel());
        for i in 0..3 {
            if let Some((end, _)) = self.pending[i]
                && (end - t1).abs() <= SAME_INSTANT_S
            {
                let th = q[i] - self.lead_rad[i];
                self.answer[i] = LoadState {
                    actuator_angle_rad: th,
                    actuator_rate_rad_s: v[i],
                    table_angle_rad: th,
                    table_rate_rad_s: v[i],
                };
                self.pending[i] = None;
            }
        }
    }

    fn bad_qacc(&self) -> i32 {
        self.data.ffi().warning[mujoco_rs::mujoco_c::mjtWarning::mjWARN_BADQACC as usize].number
    }
}

/// One axis' view of the shared gimbal: the plant's load mechanics.
struct AxisLink {
    axis: usize,
    /// This axis' time: the end of its last answered step [s].
    t_s: f64,
    shared: Arc<Shared>,
}

impl LoadMechanics for AxisLink {
    fn name(&self) -> String {
        format!(
            "MuJoCo 3.17.0 (mujoco-rs 7.0.0, implicitfast): the {} hinge of the three-axis gimbal",
            AXES[self.axis].0
        )
    }

    fn reset(&mut self, s: LoadState) -> Result<(), String> {
        if s != LoadState::default() {
            return Err("the gimbal's axes start at rest at zero angles".into());
        }
        self.t_s = 0.0;
        Ok(())
    }

    fn step(&mut self, torque_n_m: f64, h_s: f64) -> Result<LoadState, String> {
        let end = self.t_s + h_s;
        let mut c = self.shared.coord.lock().map_err(|e| e.to_string())?;
        c.pending[self.axis] = Some((end, torque_n_m));
        loop {
            if let Some(e) = &c.error {
                return Err(e.clone());
            }
            if c.pending[self.axis].is_none() {
                self.t_s = end;
                return Ok(c.answer[self.axis]);
            }
            if (0..3).all(|i| c.pending[i].is_some() || c.finished[i]) {
                c.advance();
                self.shared.turn.notify_all();
                continue;
            }
            c = self.shared.turn.wait(c).map_err(|e| e.to_string())?;
        }
    }
}
