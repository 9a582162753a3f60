//! The closed-loop simulation: controller samples at its own rate, the
//! continuous plant integrated between them with fixed-step RK4.
//!
//! Continuous state (SI): spool `x`, `ẋ`; load pressure `PL` [Pa]; actuator
//! side `θm` [rad], `ωm` [rad/s]; table side `θt`, `ωt` (two-inertia load
//! only); lagged pressure reading `Ps_meas` [Pa] (sensor lag only). The
//! discrete stick/slip states of spool and load are committed once per step;
//! the stuck spool command of the `two_parameter` stiction form once per
//! controller sample.
//! Same model, test and seed give bit-identical output.

use std::f64::consts::PI;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::PlantError;
use crate::actuator::Actuator;
use crate::controller::{Controller, Mode};
use crate::friction::{StickSlip, Stribeck};
use crate::limiter::CommandLimiter;
use crate::load::{Load, Resonance};
use crate::mechanics::{LoadMechanics, LoadState};
use crate::model::{Effect, Model, StictionForm};
use crate::procedure::{Generator, Procedure, SampledDemand};
use crate::stiction::{
    AnchorLaw, AnchoredStiction, CommandStiction, CommandStictionState, TwoParameterStiction,
};
use crate::trace::{SIGNALS, Signal, Trace};
use crate::valve::ServoValve;

const BAR: f64 = 1e5;
const DEG: f64 = PI / 180.0;
/// m³/s → L/min.
const LPM: f64 = 60_000.0;

/// Indices into the continuous state.
const X: usize = 0;
const XD: usize = 1;
const PL: usize = 2;
const TH_M: usize = 3;
const W_M: usize = 4;
const TH_T: usize = 5;
const W_T: usize = 6;
const P_MEAS: usize = 7;
const N: usize = 8;
const STATE_NAMES: [&str; N] = [
    "spool_pos",
    "spool_vel",
    "load_pressure",
    "actuator_angle",
    "actuator_rate",
    "table_angle",
    "table_rate",
    "pressure_reading",
];

type State = [f64; N];

/// Options of one run besides the model and the test.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Length of the run [s]; default: the test's own.
    pub duration_s: Option<f64>,
    /// Demand samples of a `replay FILE` test, read by the caller.
    pub replay: Option<SampledDemand>,
    /// Open loop: hold the drive at this value [V] instead of running the
    /// controller (physical-invariant tests, valve characterisation).
    pub open_loop_drive_v: Option<f64>,
    /// Open loop with a drive profile [V], one value per controller sample
    /// (held after its end); takes precedence over `open_loop_drive_v`.
    pub open_loop_drive_profile_v: Option<Vec<f64>>,
    /// Initial rate of the load [deg/s] (default 0: at rest).
    pub initial_rate_deg_s: f64,
    /// Initial load pressure [bar] (default 0).
    pub initial_dp_bar: f64,
}

/// The continuous plant: servo valve, actuator, load, pressure sensor.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    pub(crate) valve: ServoValve,
    pub(crate) actuator: Actuator,
    pub(crate) load: Load,
    /// 1/τ of the pressure sensor lag [1/s], if on.
    pub(crate) sensor_lag_inv_s: Option<f64>,
    /// 1/Jm [1/(kg·m²)].
    inv_jm: f64,
}

/// The load of `model` in SI, as the plant integrates it (inertias, the
/// viscous friction, the offset, the `load_friction`, `structural_resonance`
/// and `friction_asymmetry` effects): for external mechanics that must
/// reproduce the same load (`fmscope-mujoco`).
pub fn load_of(model: &Model) -> Load {
    Plant::from_model(model).load
}

/// A zero-order-held signal delayed by `delay_periods = n + f` sample
/// periods (`0 ≤ f < 1`) changes once inside each period, at fraction `f`:
/// the parts of the period as (samples back, fraction of the period).
#[inline]
pub(crate) fn delay_segments(delay_periods: f64) -> [(f64, f64); 2] {
    let n = delay_periods.floor();
    let f = delay_periods - n;
    [(n + 1.0, f), (n, 1.0 - f)]
}

impl Plant {
    pub(crate) fn from_model(m: &Model) -> Self {
        let ps = m.actuator.supply_pressure_bar * BAR;
        let kv = m.valve.rated_flow_lpm / LPM / (m.valve.rated_drop_bar * BAR).sqrt();
        let j = m.load.inertia_kg_m2;
        let mut valve = ServoValve {
            wv: 2.0 * PI * m.valve.natural_freq_hz,
            zeta: m.valve.damping_ratio,
            kv,
            kq: kv * ps.sqrt(),
            kc: m.valve.kc_m3_per_s_pa,
            ps,
            orifice: None,
            stiction: None,
            command_stiction: None,
            bias: 0.0,
        };
        let mut actuator = Actuator {
            dm: m.actuator.dm_m3_per_rad,
            four_beta_over_vt: 4.0 * m.actuator.bulk_modulus_pa / m.actuator.volume_m3,
            ctp: 0.0,
            leak_exponent: crate::model::DEFAULT_LEAKAGE_EXPONENT,
            ps,
        };
        let mut load = Load {
            jm: j,
            b: m.load.viscous_n_m_s_per_rad,
            offset: m.load.offset_n_m,
            friction: None,
            resonance: None,
            asymmetry: (0.0, 0.0),
        };
        let mut sensor_lag_inv_s = None;
        for e in &m.effects {
            match *e {
                Effect::OrificeNonlinearity { laminar_drop_bar } => {
                    valve.orifice = Some(laminar_drop_bar * BAR)
                }
                Effect::ValveStiction {
                    static_frac,
                    coulomb_frac,
                    form,
                } => {
                    let anchored = |law| {
                        Some(CommandStiction::Anchored(AnchoredStiction {
                            law,
                            s: static_frac,
                            j: coulomb_frac,
                        }))
                    };
                    match form {
                        StictionForm::Karnopp => {
                            let w2 = valve.wv * valve.wv;
                            valve.stiction = Some(Stribeck {
                                coulomb: coulomb_frac * w2,
                                stat: static_frac * w2,
                                // A sharp Stribeck drop: the data-driven
                                // stick-slip models jump straight from
                                // static to sliding.
                                vel_s: 1e-3,
                                viscous: 0.0,
                                exponent: 2.0,
                            });
                        }
                        StictionForm::TwoParameter => {
                            valve.command_stiction =
                                Some(CommandStiction::TwoParameter(TwoParameterStiction {
                                    fs: static_frac,
                                    fd: coulomb_frac,
                                }))
                        }
                        StictionForm::Kano => valve.command_stiction = anchored(AnchorLaw::Kano),
                        StictionForm::Choudhury => {
                            valve.command_stiction = anchored(AnchorLaw::Choudhury)
                        }
                    }
                }
                Effect::LoadFriction {
                    coulomb_n_m,
                    static_n_m,
                    stribeck_vel_deg_s,
                    viscous_n_m_s_per_rad,
                    stribeck_exponent,
                } => {
                    load.friction = Some(Stribeck {
                        coulomb: coulomb_n_m,
                        stat: static_n_m,
                        vel_s: stribeck_vel_deg_s * DEG,
                        viscous: viscous_n_m_s_per_rad,
                        exponent: stribeck_exponent,
                    })
                }
                Effect::InternalLeakage {
                    ctp_m3_per_s_pa,
                    flow_exponent,
                } => {
                    actuator.ctp = ctp_m3_per_s_pa;
                    actuator.leak_exponent = flow_exponent;
                }
                Effect::ValveNullBias { bias_frac } => valve.bias = bias_frac,
                Effect::TransportDelay { .. } => {}
                Effect::StructuralResonance {
                    freq_hz,
                    damping_ratio,
                    table_inertia_frac,
                } => {
                    let jt = table_inertia_frac * j;
                    load.jm = j - jt;
                    let k = jt * (2.0 * PI * freq_hz).powi(2);
                    load.resonance = Some(Resonance {
                        jt,
                        k,
                        c: 2.0 * damping_ratio * (k * jt).sqrt(),
                    });
                }
                Effect::PressureSensorLag { time_constant_s } => {
                    if time_constant_s > 0.0 {
                        sensor_lag_inv_s = Some(1.0 / time_constant_s)
                    }
                }
                Effect::FrictionAsymmetry {
                    coulomb_diff_n_m,
                    viscous_diff_n_m_s_per_rad,
                } => load.asymmetry = (0.5 * coulomb_diff_n_m, 0.5 * viscous_diff_n_m_s_per_rad),
            }
        }
        Self {
            inv_jm: 1.0 / load.jm,
            valve,
            actuator,
            load,
            sensor_lag_inv_s,
        }
    }

    /// Torque applied to the actuator side other than friction and
    /// viscosity: `Dm·PL − T0` (− the spring torque of a two-inertia load).
    #[inline]
    fn load_applied(&self, s: &State) -> f64 {
        let t = self.actuator.torque(s[PL]) - self.load.offset;
        match &self.load.resonance {
            Some(r) => t - r.torque(s[TH_M], s[W_M], s[TH_T], s[W_T]),
            None => t,
        }
    }

    /// One classical RK4 step of length `h` from `s`, friction branches fixed.
    #[inline(always)]
    fn rk4(&self, s: &State, u: f64, h: f64, sp: &StickSlip, ld: &StickSlip) -> State {
        let k1 = self.deriv(s, u, sp, ld);
        let k2 = self.deriv(&axpy(s, 0.5 * h, &k1), u, sp, ld);
        let k3 = self.deriv(&axpy(s, 0.5 * h, &k2), u, sp, ld);
        let k4 = self.deriv(&axpy(s, h, &k3), u, sp, ld);
        let mut n = *s;
        for i in 0..N {
            n[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        n
    }

    /// The state derivative with spool command `u` and committed stick states.
    #[inline(always)]
    fn deriv(&self, s: &State, u: f64, spool: &StickSlip, load: &StickSlip) -> State {
        let mut d = [0.0; N];
        let spool_moving = !(self.valve.stiction.is_some() && spool.stuck);
        if spool_moving {
            d[X] = s[XD];
            d[XD] = self.valve.spool_accel(s[X], s[XD], u, spool);
        }
        let q = self.valve.flow(s[X], s[PL]);
        d[PL] = self.actuator.dpl_dt(q, s[W_M], s[PL]);
        let load_moving = !(self.load.friction.is_some() && load.stuck);
        let ts = match &self.load.resonance {
            Some(r) => {
                let ts = r.torque(s[TH_M], s[W_M], s[TH_T], s[W_T]);
                d[TH_T] = s[W_T];
                d[W_T] = ts / r.jt;
                ts
            }
            None => 0.0,
        };
        if load_moving {
            let mut torque = self.actuator.torque(s[PL]) - self.load.b * s[W_M] - ts;
            if let Some(f) = &self.load.friction {
                torque -= f.sliding(load.dir, s[W_M]);
            }
            torque -= self.load.offset + self.load.asymmetric(s[W_M]);
            d[TH_M] = s[W_M];
            d[W_M] = torque * self.inv_jm;
        }
        if self.load.resonance.is_none() {
            d[TH_T] = d[TH_M];
            d[W_T] = d[W_M];
        }
        d[P_MEAS] = match self.sensor_lag_inv_s {
            Some(inv) => (s[PL] - s[P_MEAS]) * inv,
            None => d[PL],
        };
        d
    }

    /// The derivative of the hydraulic states only (spool, load pressure,
    /// pressure reading) with the actuator rate `w_m` given from outside
    /// (external load mechanics); the load's entries are zero.
    #[inline(always)]
    fn deriv_hydraulic(&self, s: &State, u: f64, spool: &StickSlip, w_m: f64) -> State {
        let mut d = [0.0; N];
        if !(self.valve.stiction.is_some() && spool.stuck) {
            d[X] = s[XD];
            d[XD] = self.valve.spool_accel(s[X], s[XD], u, spool);
        }
        let q = self.valve.flow(s[X], s[PL]);
        d[PL] = self.actuator.dpl_dt(q, w_m, s[PL]);
        d[P_MEAS] = match self.sensor_lag_inv_s {
            Some(inv) => (s[PL] - s[P_MEAS]) * inv,
            None => d[PL],
        };
        d
    }
}

/// Load mechanics stepped outside the plant.
struct External {
    mechanics: Box<dyn LoadMechanics + Send>,
    /// The first error the mechanics reported; the run stops with it.
    error: Option<String>,
}

/// One hydraulic FMS axis in closed loop, running one test.
///
/// ```
/// use fmscope_plant::{Model, Procedure, RunOptions, Simulation};
/// let model = Model::default_axis();
/// let test = Procedure::parse("step 1").unwrap();
/// let trace = Simulation::new(&model, &test, RunOptions::default()).unwrap().run().unwrap();
/// let pos = trace.column("pos").unwrap();
/// assert!((pos[pos.len() - 1] - 1.0).abs() < 0.01);
/// ```
pub struct Simulation {
    plant: Plant,
    controller: Controller,
    limiter: Option<CommandLimiter>,
    generator: Generator,
    mode_inner: Option<(f64, f64)>,
    open_loop_drive_v: Option<f64>,
    open_loop_profile_v: Option<Vec<f64>>,
    state: State,
    spool_slip: StickSlip,
    load_slip: StickSlip,
    rng: Pcg64Mcg,
    fs_hz: f64,
    n_samples: usize,
    k: usize,
    substeps: usize,
    h_s: f64,
    max_step_s: f64,
    drive_limit_v: f64,
    current_ma_per_v: f64,
    pos_resolution_deg: f64,
    pos_noise_deg: f64,
    dp_noise_bar: f64,
    ps_bar: f64,
    /// Delay of the drive path [s] and the history of drives (ring buffer).
    delay_s: f64,
    drive_hist: Vec<f64>,
    /// Stiction of the spool command (`two_parameter`, `kano`,
    /// `choudhury`): the map's state after the last controller sample, and
    /// the history of its output (ring buffer beside `drive_hist`; empty
    /// when no such form is on).
    stuck_cmd: Option<CommandStictionState>,
    stuck_cmd_hist: Vec<f64>,
    has_dp_demand: bool,
    meta: Vec<(String, String)>,
    /// External load mechanics ([`Simulation::with_load_mechanics`]).
    external: Option<External>,
}

impl Simulation {
    /// Build a run of `test` on `model`.
    pub fn new(model: &Model, test: &Procedure, opts: RunOptions) -> Result<Self, PlantError> {
        model.validate()?;
        let fs_hz = model.controller.rate_hz;
        // A demand above half the controller rate cannot be sampled.
        let top_hz = match test {
            Procedure::Sine { freq_hz, .. } | Procedure::InnerStiction { freq_hz, .. } => *freq_hz,
            Procedure::Chirp { f1_hz, .. } | Procedure::Multisine { f1_hz, .. } => *f1_hz,
            _ => 0.0,
        };
        if top_hz >= 0.5 * fs_hz {
            return Err(PlantError::Test {
                arg: test_label(test),
                reason: format!(
                    "its highest frequency {top_hz} Hz is not below half the controller rate ({} Hz)",
                    0.5 * fs_hz
                ),
                grammar: crate::procedure::GRAMMAR,
            });
        }
        let generator = Generator::new(test, opts.replay.as_ref())?;
        let duration_s = opts
            .duration_s
            .or_else(|| generator.sampled_span_s())
            .unwrap_or_else(|| test.default_duration_s());
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
            return Err(PlantError::Range {
                key: if opts.duration_s.is_some() {
                    "--duration".into()
                } else {
                    format!("the duration of `{}`", test_label(test))
                },
                value: duration_s,
                expected: "a duration in (0, 86400] s".into(),
            });
        }
        let mode_inner = match test {
            Procedure::InnerStiction { freq_hz, amp_v } => {
                if !model.controller.structure.has_pressure_loop() {
                    return Err(PlantError::Test {
                        arg: "inner-stiction".into(),
                        reason: format!(
                            "the `{}` structure has no pressure loop to excite; use displacement_pressure, pressure_rate or pressure_rate_ff",
                            model.controller.structure.name()
                        ),
                        grammar: crate::procedure::GRAMMAR,
                    });
                }
                Some((
                    2.0 * PI * freq_hz,
                    amp_v * model.controller.pressure_scale_bar_per_v,
                ))
            }
            _ => None,
        };
        let plant = Plant::from_model(model);
        let period = 1.0 / fs_hz;
        let max_step_s = model.stable_step_s();
        let substeps = (period / max_step_s).ceil().max(1.0) as usize;
        let delay_s = model.transport_delay_s();
        let hist_len = (delay_s * fs_hz).ceil() as usize + 2;
        let (stuck_cmd, stuck_cmd_hist) = match plant.valve.command_stiction {
            Some(st) => (Some(st.at_rest(plant.valve.bias)), vec![0.0; hist_len]),
            None => (None, Vec::new()),
        };
        let limiter = (model.limiter.enabled && !test.bypasses_limiter())
            .then(|| CommandLimiter::new(&model.limiter, period));
        let has_dp_demand = model.controller.structure.has_pressure_loop();
        let effects: Vec<&str> = model.effects.iter().map(|e| e.name()).collect();
        for (key, v) in [
            ("open_loop_drive_v", opts.open_loop_drive_v.unwrap_or(0.0)),
            ("initial_rate_deg_s", opts.initial_rate_deg_s),
            ("initial_dp_bar", opts.initial_dp_bar),
        ] {
            if !v.is_finite() {
                return Err(PlantError::Range {
                    key: key.into(),
                    value: v,
                    expected: "a finite value".into(),
                });
            }
        }
        if let Some(i) = opts
            .open_loop_drive_profile_v
            .as_ref()
            .and_then(|p| p.iter().position(|v| !v.is_finite()))
        {
            return Err(PlantError::Range {
                key: format!("open_loop_drive_profile_v[{i}]"),
                value: f64::NAN,
                expected: "a finite drive [V]".into(),
            });
        }
        let mut state = [0.0; N];
        state[W_M] = opts.initial_rate_deg_s * DEG;
        state[W_T] = state[W_M];
        state[PL] = opts.initial_dp_bar * BAR;
        state[P_MEAS] = state[PL];
        let mut load_slip = StickSlip::at_rest();
        if state[W_M] != 0.0 {
            load_slip = StickSlip {
                stuck: false,
                dir: state[W_M].signum(),
            };
        }
        let meta = vec![
            ("table".into(), model.run.table.clone()),
            ("axis".into(), model.run.axis.clone()),
            ("started_at".into(), model.run.started_at.clone()),
            ("test".into(), test_label(test)),
            (
                "structure".into(),
                model.controller.structure.name().to_string(),
            ),
            (
                "notes".into(),
                format!(
                    "simulated by fmscope-plant {}; effects: {}; seed {}",
                    env!("CARGO_PKG_VERSION"),
                    if effects.is_empty() {
                        "none".to_string()
                    } else {
                        effects.join(",")
                    },
                    model.sensors.seed
                ),
            ),
            ("effects".into(), effects.join(",")),
            ("seed".into(), model.sensors.seed.to_string()),
            ("controller_rate_hz".into(), fs_hz.to_string()),
        ];
        Ok(Self {
            plant,
            controller: Controller::new(&model.controller, model.actuator.supply_pressure_bar),
            limiter,
            generator,
            mode_inner,
            open_loop_drive_v: opts.open_loop_drive_v,
            open_loop_profile_v: opts.open_loop_drive_profile_v,
            state,
            spool_slip: StickSlip::at_rest(),
            load_slip,
            rng: Pcg64Mcg::seed_from_u64(noise_stream(model.sensors.seed, &test_label(test))),
            fs_hz,
            n_samples: (duration_s * fs_hz).round() as usize + 1,
            k: 0,
            substeps,
            h_s: period / substeps as f64,
            max_step_s,
            drive_limit_v: model.controller.drive_limit_v,
            current_ma_per_v: model.amplifier.rated_current_ma / model.controller.drive_limit_v,
            pos_resolution_deg: model.sensors.pos_resolution_deg,
            pos_noise_deg: model.sensors.pos_noise_deg,
            dp_noise_bar: model.sensors.dp_noise_bar,
            ps_bar: model.actuator.supply_pressure_bar,
            delay_s,
            drive_hist: vec![0.0; hist_len],
            stuck_cmd,
            stuck_cmd_hist,
            has_dp_demand,
            meta,
            external: None,
        })
    }

    /// Let `mechanics` step the load instead of the plant's own integrator
    /// (see [`LoadMechanics`]): the plant keeps the controller, the valve,
    /// the actuator pressure and the sensors, and the model's load section
    /// and load effects are the mechanics' to honour. They start from the
    /// run's initial state (at rest unless `initial_rate_deg_s` is set).
    pub fn with_load_mechanics(
        mut self,
        mut mechanics: Box<dyn LoadMechanics + Send>,
    ) -> Result<Self, PlantError> {
        let s = &self.state;
        mechanics
            .reset(LoadState {
                actuator_angle_rad: s[TH_M],
                actuator_rate_rad_s: s[W_M],
                table_angle_rad: s[TH_T],
                table_rate_rad_s: s[W_T],
            })
            .map_err(|reason| PlantError::Input {
                what: "external load mechanics",
                reason,
            })?;
        self.meta.push(("load_mechanics".into(), mechanics.name()));
        self.external = Some(External {
            mechanics,
            error: None,
        });
        Ok(self)
    }

    /// Number of controller samples the run will produce.
    pub fn len(&self) -> usize {
        self.n_samples
    }

    /// Whether the run produces no samples (never, for a valid duration).
    pub fn is_empty(&self) -> bool {
        self.n_samples == 0
    }

    /// The signals every sample carries, in order.
    pub fn signals(&self) -> Vec<Signal> {
        SIGNALS
            .iter()
            .copied()
            .filter(|s| self.has_dp_demand || s.name != "dp_demand")
            .collect()
    }

    /// Run metadata (log-format.md keys, then extras), in a fixed order.
    pub fn metadata(&self) -> &[(String, String)] {
        &self.meta
    }

    /// Advance one controller period; the values of [`Simulation::signals`]
    /// at the sample's time, or `None` after the last sample.
    pub fn step(&mut self) -> Result<Option<Vec<f64>>, PlantError> {
        let mut row = [0.0; SIGNALS.len()];
        if !self.step_into(&mut row)? {
            return Ok(None);
        }
        Ok(Some(
            SIGNALS
                .iter()
                .zip(row)
                .filter(|(s, _)| self.has_dp_demand || s.name != "dp_demand")
                .map(|(_, v)| v)
                .collect(),
        ))
    }

    /// Run to the end and collect every signal. A run whose columns would
    /// take more than 4 GiB is refused: step through it with
    /// [`Simulation::step`] (or `fmscope simulate --stream`) instead.
    pub fn run(mut self) -> Result<Trace, PlantError> {
        let bytes = self.n_samples as f64 * SIGNALS.len() as f64 * 8.0;
        if bytes > 4.0 * 1024.0 * 1024.0 * 1024.0 {
            return Err(PlantError::Range {
                key: "--duration".into(),
                value: self.n_samples as f64 / self.fs_hz,
                expected: format!(
                    "a run whose {} columns fit in 4 GiB (this one needs {:.1} GiB); stream a longer one",
                    SIGNALS.len(),
                    bytes / 1024f64.powi(3)
                ),
            });
        }
        let mut columns: Vec<Vec<f64>> = (0..SIGNALS.len())
            .map(|_| Vec::with_capacity(self.n_samples))
            .collect();
        let mut row = [0.0; SIGNALS.len()];
        while self.step_into(&mut row)? {
            for (c, v) in columns.iter_mut().zip(row) {
                c.push(v);
            }
        }
        let signals = self.signals();
        let columns = SIGNALS
            .iter()
            .zip(columns)
            .filter(|(s, _)| self.has_dp_demand || s.name != "dp_demand")
            .map(|(_, c)| c)
            .collect();
        Ok(Trace::new(signals, columns, self.meta))
    }

    /// One controller sample into `row` (all of [`SIGNALS`]); false at the end.
    fn step_into(&mut self, row: &mut [f64; SIGNALS.len()]) -> Result<bool, PlantError> {
        if self.k >= self.n_samples {
            return Ok(false);
        }
        let t = self.k as f64 / self.fs_hz;
        if let Some(reason) = self.external.as_mut().and_then(|e| e.error.take()) {
            return Err(PlantError::Input {
                what: "external load mechanics",
                reason: format!("at t = {t:.6} s: {reason}"),
            });
        }
        self.check_state(t)?;
        let demand = self.generator.at(t);
        if !(demand.pos_deg.is_finite()
            && demand.vel_deg_s.is_finite()
            && demand.acc_deg_s2.is_finite())
        {
            return Err(PlantError::Diverged {
                t_s: t,
                state: "demand",
                value: demand.pos_deg,
                why: "the test's demand is not finite (check its amplitude and frequency)",
            });
        }
        let cmd = match &mut self.limiter {
            Some(l) => l.update(demand),
            None => demand,
        };
        let s = self.state;
        let true_pos_deg = s[TH_T] / DEG;
        let mut pos = true_pos_deg + self.pos_noise_deg * self.gauss();
        if self.pos_resolution_deg > 0.0 {
            pos = (pos / self.pos_resolution_deg).round() * self.pos_resolution_deg;
        }
        let dp = s[P_MEAS] / BAR + self.dp_noise_bar * self.gauss();
        let mode = match self.mode_inner {
            Some((w, amp_bar)) => Mode::PressureOnly {
                dp_demand_bar: amp_bar * (w * t).sin(),
            },
            None => Mode::Track,
        };
        let mut out = self
            .controller
            .update(t, cmd.pos_deg, cmd.vel_deg_s, pos, dp, mode);
        let open = match &self.open_loop_profile_v {
            Some(p) if !p.is_empty() => Some(p[self.k.min(p.len() - 1)]),
            _ => self.open_loop_drive_v,
        };
        if let Some(v) = open {
            out.drive_v = v.clamp(-self.drive_limit_v, self.drive_limit_v);
            out.dp_demand_bar = 0.0;
        }
        if let Some((state, value)) = [
            ("controller drive", out.drive_v),
            ("controller pressure demand", out.dp_demand_bar),
            ("controller rate estimate", out.vel_deg_s),
        ]
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        {
            return Err(PlantError::Diverged {
                t_s: t,
                state,
                value,
                why: "the compensator's pressure demand, drive or rate estimate is not finite (check the controller gains)",
            });
        }
        let n_hist = self.drive_hist.len();
        self.drive_hist[self.k % n_hist] = out.drive_v;
        let u = self.valve_command(out.drive_v);
        if let (Some(st), Some(state)) = (self.plant.valve.command_stiction, &mut self.stuck_cmd) {
            self.stuck_cmd_hist[self.k % n_hist] = st.update(state, u);
        }
        let q = self.plant.valve.flow(s[X], s[PL]);
        *row = [
            t,
            demand.pos_deg,
            demand.vel_deg_s,
            demand.acc_deg_s2,
            cmd.pos_deg,
            cmd.vel_deg_s,
            cmd.acc_deg_s2,
            pos,
            out.vel_deg_s,
            dp,
            out.dp_demand_bar,
            out.drive_v,
            out.drive_v * self.current_ma_per_v,
            self.ps_bar,
            s[X],
            q * LPM,
            true_pos_deg,
            s[W_T] / DEG,
            s[PL] / BAR,
        ];
        self.integrate_period();
        self.k += 1;
        Ok(true)
    }

    /// Integrate the plant over one controller period. The valve sees the
    /// controller's zero-order-held drive `delay` later; with a delay of
    /// `n + f` periods (`0 ≤ f < 1`) that drive changes once inside the
    /// period, at fraction `f`, so the period is split there and each part
    /// integrated with its own drive: a delay that is not a whole number of
    /// samples is exact, not rounded to the physics step.
    #[inline]
    fn integrate_period(&mut self) {
        if self.delay_s == 0.0 {
            let u = self.spool_command(self.k as f64);
            for _ in 0..self.substeps {
                self.rk4(u, self.h_s);
            }
            return;
        }
        let period = 1.0 / self.fs_hz;
        for (back, frac) in delay_segments(self.delay_s * self.fs_hz) {
            let len_s = frac * period;
            if len_s <= 1e-12 * period {
                continue;
            }
            let u = self.spool_command(self.k as f64 - back);
            let steps = (len_s / self.max_step_s).ceil().max(1.0) as usize;
            let h = len_s / steps as f64;
            for _ in 0..steps {
                self.rk4(u, h);
            }
        }
    }

    /// Normalised spool command from a drive [V] (null bias included).
    #[inline]
    fn valve_command(&self, drive_v: f64) -> f64 {
        drive_v / self.drive_limit_v + self.plant.valve.bias
    }

    /// The spool command the valve sees from controller sample `m` (a whole
    /// number; negative: before the run, drive 0): the valve command of that
    /// sample's drive, or its stuck command in a form on the command.
    #[inline]
    fn spool_command(&self, m: f64) -> f64 {
        let n = self.drive_hist.len();
        match self.plant.valve.command_stiction {
            None if m < 0.0 => self.valve_command(0.0),
            None => self.valve_command(self.drive_hist[m as usize % n]),
            Some(st) if m < 0.0 => st.at_rest(self.plant.valve.bias).output(),
            Some(_) => self.stuck_cmd_hist[m as usize % n],
        }
    }

    /// One RK4 step of the continuous plant, with the stick/slip states
    /// committed before and after it.
    fn rk4(&mut self, u: f64, h: f64) {
        if self.external.is_some() {
            self.cosim_step(u, h);
            return;
        }
        self.rk4_located(u, h, 2);
    }

    /// One physics step with external load mechanics, split as Strang
    /// (Störmer–Verlet) splitting does: the hydraulic states (valve,
    /// pressure, reading) by RK4 over the first half step with the actuator
    /// rate held at its start, the mechanics over the whole step under the
    /// hydraulic torque of that half-step pressure, then the hydraulic
    /// states over the second half with the new rate held (see
    /// [`LoadMechanics`]).
    fn cosim_step(&mut self, u: f64, h: f64) {
        let p = &self.plant;
        let s = self.state;
        let Some(ext) = self.external.as_mut() else {
            return;
        };
        if ext.error.is_some() {
            return;
        }
        if p.valve.stiction.is_some() {
            let applied = p.valve.spool_applied(s[X], u);
            self.spool_slip
                .begin_step(s[XD], applied, p.valve.spool_breakaway());
        }
        let sp = self.spool_slip;
        let half = |y: &State, w: f64| -> State {
            let hh = 0.5 * h;
            let k1 = p.deriv_hydraulic(y, u, &sp, w);
            let k2 = p.deriv_hydraulic(&axpy(y, 0.5 * hh, &k1), u, &sp, w);
            let k3 = p.deriv_hydraulic(&axpy(y, 0.5 * hh, &k2), u, &sp, w);
            let k4 = p.deriv_hydraulic(&axpy(y, hh, &k3), u, &sp, w);
            let mut n = *y;
            for i in [X, XD, PL, P_MEAS] {
                n[i] += hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            n
        };
        let mut n = half(&s, s[W_M]);
        match ext.mechanics.step(p.actuator.torque(n[PL]), h) {
            Ok(l) => {
                n[TH_M] = l.actuator_angle_rad;
                n[W_M] = l.actuator_rate_rad_s;
                n[TH_T] = l.table_angle_rad;
                n[W_T] = l.table_rate_rad_s;
            }
            Err(e) => ext.error = Some(e),
        }
        let mut n = half(&n, n[W_M]);
        self.finish_spool(&mut n, u);
        self.state = n;
    }

    /// One RK4 step with the stick/slip states committed before it. When a
    /// sliding body's velocity crosses zero inside the step, the crossing
    /// time is located (linear interpolation of that velocity), the step is
    /// redone up to it, the body stops there (and sticks unless the applied
    /// force still breaks it away), and the rest of the step is integrated
    /// anew — up to `depth` events per step.
    fn rk4_located(&mut self, u: f64, h: f64, depth: u8) {
        let p = &self.plant;
        let s = self.state;
        let (has_spool, has_load) = (p.valve.stiction.is_some(), p.load.friction.is_some());
        if has_spool {
            let applied = p.valve.spool_applied(s[X], u);
            self.spool_slip
                .begin_step(s[XD], applied, p.valve.spool_breakaway());
        }
        if has_load {
            self.load_slip
                .begin_step(s[W_M], p.load_applied(&s), p.load.breakaway());
        }
        let (sp, ld) = (self.spool_slip, self.load_slip);
        let mut n = p.rk4(&s, u, h, &sp, &ld);
        if depth > 0 {
            // Fraction of the step at which a sliding body's velocity hits zero.
            let crossing = |on: bool, slip: &StickSlip, v0: f64, v1: f64| -> Option<f64> {
                (on && !slip.stuck && v0 * slip.dir > 0.0 && v1 * slip.dir <= 0.0)
                    .then(|| v0 / (v0 - v1))
            };
            let f = [
                crossing(has_spool, &sp, s[XD], n[XD]),
                crossing(has_load, &ld, s[W_M], n[W_M]),
            ]
            .into_iter()
            .flatten()
            .fold(f64::INFINITY, f64::min);
            if f > 1e-3 && f < 1.0 - 1e-3 {
                let tau = f * h;
                let mut e = p.rk4(&s, u, tau, &sp, &ld);
                // Land exactly on the event for the body that caused it.
                if crossing(has_spool, &sp, s[XD], n[XD]).is_some_and(|g| g == f) {
                    e[XD] = 0.0;
                }
                if crossing(has_load, &ld, s[W_M], n[W_M]).is_some_and(|g| g == f) {
                    e[W_M] = 0.0;
                }
                self.finish_step(&mut e, u);
                self.state = e;
                self.rk4_located(u, h - tau, depth - 1);
                return;
            }
        }
        self.finish_step(&mut n, u);
        self.state = n;
    }

    /// End of a step of the spool: its stroke end stops, then its
    /// stick/slip commits.
    #[inline]
    fn finish_spool(&mut self, n: &mut State, u: f64) {
        let p = &self.plant;
        if n[X].abs() > 1.0 {
            n[X] = n[X].clamp(-1.0, 1.0);
            n[XD] = 0.0;
        }
        if p.valve.stiction.is_some() {
            let applied = p.valve.spool_applied(n[X], u);
            self.spool_slip
                .end_step(&mut n[XD], applied, p.valve.spool_breakaway());
        }
    }

    /// End of a step: stroke end stops, then the stick/slip commits.
    #[inline]
    fn finish_step(&mut self, n: &mut State, u: f64) {
        self.finish_spool(n, u);
        let p = &self.plant;
        if p.load.friction.is_some() {
            let applied = p.load_applied(n);
            self.load_slip
                .end_step(&mut n[W_M], applied, p.load.breakaway());
            if p.load.resonance.is_none() {
                n[W_T] = n[W_M];
            }
        }
    }

    #[inline]
    fn gauss(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// Stop with the time and the state that left the physical envelope.
    #[inline]
    fn check_state(&self, t_s: f64) -> Result<(), PlantError> {
        // Fast path: one pass that the compiler vectorises.
        let ps = self.ps_bar * BAR;
        let s = &self.state;
        if s[X].abs() <= 1.0 + 1e-9
            && s[XD].abs() <= 1e7
            && s[PL].abs() <= 4.0 * ps
            && s[P_MEAS].abs() <= 4.0 * ps
            && s[W_M].abs() <= 2000.0
            && s[W_T].abs() <= 2000.0
            && s[TH_M].abs() <= 1e7
            && s[TH_T].abs() <= 1e7
        {
            return Ok(());
        }
        self.diverged(t_s, ps)
    }

    #[cold]
    fn diverged(&self, t_s: f64, ps: f64) -> Result<(), PlantError> {
        for (i, &v) in self.state.iter().enumerate() {
            let (limit, why) = match i {
                X => (1.0 + 1e-9, "spool beyond its stroke"),
                XD => (1e7, "spool velocity beyond any physical value"),
                PL | P_MEAS => (4.0 * ps, "pressure above four times the supply pressure"),
                W_M | W_T => (2000.0, "rate above 2000 rad/s"),
                _ => (1e7, "angle beyond 1e7 rad"),
            };
            if !v.is_finite() {
                return Err(PlantError::Diverged {
                    t_s,
                    state: STATE_NAMES[i],
                    value: v,
                    why: "not finite",
                });
            }
            if v.abs() > limit {
                return Err(PlantError::Diverged {
                    t_s,
                    state: STATE_NAMES[i],
                    value: v,
                    why,
                });
            }
        }
        Ok(())
    }
}

#[inline]
fn axpy(s: &State, h: f64, k: &State) -> State {
    let mut o = *s;
    for i in 0..N {
        o[i] += h * k[i];
    }
    o
}

/// The noise stream of one run: the model's seed mixed with the test's
/// label (FNV-1a, then SplitMix64's finaliser), so the runs of one seed
/// (the fit's and the held-out ones) draw independent noise, and one seed
/// and test give the same stream on every machine and Rust version.
pub(crate) fn noise_stream(seed: u64, test_label: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in test_label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = seed ^ h;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn test_label(p: &Procedure) -> String {
    match p {
        Procedure::Step { amp_deg } => format!("step {amp_deg} deg"),
        Procedure::Sine { freq_hz, amp_deg } => format!("sine {freq_hz} Hz {amp_deg} deg"),
        Procedure::Chirp {
            f0_hz,
            f1_hz,
            amp_deg,
            duration_s,
        } => format!("chirp {f0_hz}-{f1_hz} Hz {amp_deg} deg {duration_s} s"),
        Procedure::Multisine {
            f0_hz,
            f1_hz,
            amp_deg,
            duration_s,
        } => format!("multisine {f0_hz}-{f1_hz} Hz {amp_deg} deg {duration_s} s"),
        Procedure::PeakRate => "peak-rate (90 deg step, limiter off)".into(),
        Procedure::InnerStiction { freq_hz, amp_v } => {
            format!("inner-stiction {freq_hz} Hz {amp_v} V (outer loops open)")
        }
        Procedure::Replay { path } => format!("replay {path}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::subsystem::{LoadRun, ValveRun, simulate_load, simulate_valve};

    /// FNV-1a over the bits of every value of every column, in order: equal
    /// hashes mean bit-identical output.
    fn fnv(columns: &[Vec<f64>]) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for c in columns {
            for v in c {
                for b in v.to_bits().to_le_bytes() {
                    h ^= b as u64;
                    h = h.wrapping_mul(0x0000_0100_0000_01b3);
                }
            }
        }
        h
    }

    fn run(model: &Model, test: &str, duration_s: f64) -> Trace {
        let opts = RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        };
        Simulation::new(model, &Procedure::parse(test).unwrap(), opts)
            .unwrap()
            .run()
            .unwrap()
    }

    fn col<'a>(t: &'a Trace, name: &str) -> &'a [f64] {
        t.column(name).unwrap()
    }

    fn with_stiction(fs: f64, fd: f64, form: StictionForm) -> Model {
        let mut m =
            Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
                .unwrap();
        m.effects[1] = Effect::ValveStiction {
            static_frac: fs,
            coulomb_frac: fd,
            form,
        };
        m.validate().unwrap();
        m
    }

    /// RMS of `pos − command_pos` [deg] over the second half of a run.
    fn rms_tracking_error_deg(t: &Trace) -> f64 {
        let (pos, cmd) = (col(t, "true_pos"), col(t, "command_pos"));
        let half = pos.len() / 2;
        let ss: f64 = pos[half..]
            .iter()
            .zip(&cmd[half..])
            .map(|(p, c)| (p - c).powi(2))
            .sum();
        (ss / (pos.len() - half) as f64).sqrt()
    }

    /// The default axis with both stick-slip effects in their default forms
    /// (no `form`, no `stribeck_exponent` in the file) gives, bit for bit,
    /// the output of main at 262c796, before the forms existed (the whole
    /// runs' hashes retaken when each test got its own noise stream): FNV-1a of
    /// every column of `step 10` and `sine 1 30` (1 s each) and of the two
    /// subsystem simulations. Hashes taken on x86_64 Linux (glibc `exp`,
    /// `sin`); another libm may round those differently, hence the cfg.
    #[test]
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    fn regress_default_forms_are_bit_identical_to_before_the_forms() {
        let m = Model::default_with(
            "pressure_rate",
            &["orifice_nonlinearity", "valve_stiction", "load_friction"],
        )
        .unwrap();
        assert_eq!(
            fnv(run(&m, "step 10", 1.0).columns()),
            0x1b4f_9425_e9ce_1a84
        );
        assert_eq!(
            fnv(run(&m, "sine 1 30", 1.0).columns()),
            0x6c0a_54e1_eb14_0051
        );
        let n = 2000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
        let drive: Vec<f64> = t.iter().map(|t| 2.0 * (2.0 * PI * 5.0 * t).sin()).collect();
        let rate: Vec<f64> = t
            .iter()
            .map(|t| 20.0 * (2.0 * PI * 5.0 * t).cos())
            .collect();
        let r = simulate_valve(
            &m,
            &ValveRun {
                t_s: &t,
                drive_v: &drive,
                rate_deg_s: &rate,
                initial_dp_bar: 0.0,
                dp_restart: None,
                spool_restart: crate::subsystem::SpoolRestart::Off,
            },
        )
        .unwrap();
        // The valve's hash is of f851b65, where `simulate_valve` began to locate
        // spool stick-slip events inside a step as the whole axis does.
        assert_eq!(fnv(&[r.dp_bar, r.spool]), 0x51aa_6b84_cf59_c71d);
        let dp: Vec<f64> = t
            .iter()
            .map(|t| 30.0 * (2.0 * PI * 2.0 * t).sin())
            .collect();
        let l = simulate_load(
            &m,
            &LoadRun {
                t_s: &t,
                dp_bar: &dp,
                initial_pos_deg: 0.0,
                initial_rate_deg_s: 0.0,
                rate_restart: None,
            },
        )
        .unwrap();
        // The load's hash is of the commit where `simulate_load` began to
        // locate stick-slip events inside a step as the whole axis does.
        assert_eq!(fnv(&[l.pos_deg, l.rate_deg_s]), 0x9a48_50a5_fa21_6076);
    }

    /// Two tests of one seed draw independent noise:
    /// before the step (t < 0.1 s) `step 1` and `step 2` are the same motion,
    /// so their measurement errors `pos − true_pos` (noise + quantisation)
    /// differ only by the noise stream. Their correlation over the 400
    /// pre-step samples is within ±0.25 (5σ of a zero correlation at
    /// n = 400 is 0.25; one shared stream gives exactly 1), and a repeated
    /// test gives its own stream back bit for bit.
    #[test]
    fn inv_each_test_of_a_seed_draws_its_own_noise() {
        let m = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let err = |t: &Trace| -> Vec<f64> {
            let (p, q) = (col(t, "pos"), col(t, "true_pos"));
            p.iter().zip(q).take(400).map(|(p, q)| p - q).collect()
        };
        let (a, b) = (err(&run(&m, "step 1", 0.2)), err(&run(&m, "step 2", 0.2)));
        let again = err(&run(&m, "step 1", 0.2));
        assert!(
            a.iter()
                .zip(&again)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (ma, mb) = (mean(&a), mean(&b));
        let cov: f64 = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
        let r = cov / (var(&a, ma) * var(&b, mb)).sqrt();
        eprintln!("noise correlation of step 1 and step 2 (seed 1): {r:.3}");
        assert!(r.abs() < 0.25, "correlation {r}");
    }

    /// `two_parameter` stiction (fs = 0.02, fd = 0.01) on a slow sine
    /// (0.5 Hz, 0.5 deg, 4 s): the stuck spool command makes the position
    /// error several times that of the clean valve; the run is finite and
    /// the same bit for bit when repeated.
    #[test]
    fn two_parameter_stiction_degrades_tracking_deterministically() {
        let clean = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let sticky = with_stiction(0.02, 0.01, StictionForm::TwoParameter);
        let test = "sine 0.5 0.5";
        let a = run(&sticky, test, 4.0);
        let b = run(&sticky, test, 4.0);
        for (ca, cb) in a.columns().iter().zip(b.columns()) {
            assert!(ca.iter().zip(cb).all(|(x, y)| x.to_bits() == y.to_bits()));
            assert!(ca.iter().all(|v| v.is_finite()));
        }
        let e_clean = rms_tracking_error_deg(&run(&clean, test, 4.0));
        let e_sticky = rms_tracking_error_deg(&a);
        eprintln!("two_parameter: RMS error {e_sticky:.3e} deg, clean {e_clean:.3e} deg");
        assert!(e_sticky > 3.0 * e_clean, "{e_sticky} vs {e_clean}");
        // The spool rests between slips: it holds still (|Δx| < 1e-9 per
        // sample) far more often than the clean valve's.
        let still = |t: &Trace| {
            let x = col(t, "spool_pos");
            x.windows(2).filter(|w| (w[1] - w[0]).abs() < 1e-9).count() as f64
                / (x.len() - 1) as f64
        };
        let (s_sticky, s_clean) = (still(&a), still(&run(&clean, test, 4.0)));
        eprintln!("two_parameter: spool still {s_sticky:.3}, clean {s_clean:.3}");
        assert!(s_sticky > 0.3 && s_clean < 0.05, "{s_sticky} vs {s_clean}");
    }

    /// With fs = fd = 0 the `two_parameter` map is the identity and the
    /// spool is frictionless: the run equals the clean valve's bit for bit.
    #[test]
    fn two_parameter_stiction_without_band_is_the_clean_valve() {
        let clean = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let zero = with_stiction(0.0, 0.0, StictionForm::TwoParameter);
        let (a, b) = (run(&clean, "sine 2 1", 0.5), run(&zero, "sine 2 1", 0.5));
        assert_eq!(fnv(a.columns()), fnv(b.columns()));
    }
}
