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

mod envelope;
mod integrate;
mod plant;
mod setup;
mod state;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::PlantError;
use crate::controller::{Controller, Mode};
use crate::friction::StickSlip;
use crate::limiter::CommandLimiter;
use crate::load::Load;
use crate::mechanics::{LoadMechanics, LoadState};
use crate::model::Model;
use crate::procedure::{Generator, Procedure, SampledDemand};
use crate::stiction::CommandStictionState;
use crate::trace::{SIGNALS, Signal, Trace};
pub(crate) use integrate::delay_segments;
pub(crate) use plant::Plant;
use state::{BAR, DEG, LPM, P_MEAS, PL, State, TH_M, TH_T, W_M, W_T, X};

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

/// The load of `model` in SI, as the plant integrates it (inertias, the
/// viscous friction, the offset, the `load_friction`, `structural_resonance`
/// and `friction_asymmetry` effects): for external mechanics that must
/// reproduce the same load (`fmscope-mujoco`).
pub fn load_of(model: &Model) -> Load {
    Plant::from_model(model).load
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
        setup::check_sampled(test, fs_hz)?;
        let generator = Generator::new(test, opts.replay.as_ref())?;
        let duration_s = setup::duration_s(test, &opts, &generator)?;
        let mode_inner = setup::inner_excitation(model, test)?;
        setup::check_options(&opts)?;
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
        let (state, load_slip) = setup::initial_state(&opts);
        let seed = setup::noise_stream(model.sensors.seed, &setup::test_label(test));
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
            rng: Pcg64Mcg::seed_from_u64(seed),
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
            has_dp_demand: model.controller.structure.has_pressure_loop(),
            meta: setup::metadata(model, test, fs_hz),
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
        envelope::check_demand(t, &demand)?;
        let cmd = match &mut self.limiter {
            Some(l) => l.update(demand),
            None => demand,
        };
        let s = self.state;
        let true_pos_deg = s[TH_T] / DEG;
        let (pos, dp) = self.measure(true_pos_deg);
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
        envelope::check_control(t, &out)?;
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

    /// The sensors' readings of the displacement `true_pos_deg` [deg]
    /// (noise, then quantisation) and of the lagged pressure [bar].
    #[inline]
    fn measure(&mut self, true_pos_deg: f64) -> (f64, f64) {
        let mut pos = true_pos_deg + self.pos_noise_deg * self.gauss();
        if self.pos_resolution_deg > 0.0 {
            pos = (pos / self.pos_resolution_deg).round() * self.pos_resolution_deg;
        }
        let dp = self.state[P_MEAS] / BAR + self.dp_noise_bar * self.gauss();
        (pos, dp)
    }

    #[inline]
    fn gauss(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::model::{Effect, StictionForm};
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
