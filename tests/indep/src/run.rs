//! One closed-loop run: per controller sample, demand → limiter → sensors
//! → controller → stiction map → the plant integrated to the next sample.

use std::collections::BTreeMap;
use std::fmt;

use crate::axis::{Axis, Effect};
use crate::control::{Controller, Limiter};
use crate::demand::TestDemand;
use crate::noise::{Ar1Noise, quantise, stream_seed};
use crate::plant::{PL, Plant, X};
use crate::rk::{Dopri5, N, SolverError, SolverStats};
use crate::stiction::{Choudhury, Kano};

const DEG: f64 = std::f64::consts::PI / 180.0;
const BAR: f64 = 1e5;

/// The log signals every run carries, in the log format's names and units.
pub const LOG_SIGNALS: [(&str, &str); 10] = [
    ("demand_pos", "deg"),
    ("demand_vel", "deg/s"),
    ("demand_acc", "deg/s^2"),
    ("command_pos", "deg"),
    ("command_vel", "deg/s"),
    ("pos", "deg"),
    ("vel", "deg/s"),
    ("dp", "bar"),
    ("dp_demand", "bar"),
    ("drive", "V"),
];

/// Plant internals a run also records (not log signals: the truth behind
/// the sensors).
pub const INTERNAL_SIGNALS: [(&str, &str); 5] = [
    ("true_pos", "deg"),
    ("true_vel", "deg/s"),
    ("true_dp", "bar"),
    ("spool", "1"),
    ("spool_cmd", "1"),
];

/// Options of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Length [s]; the run has `round(duration·fs) + 1` samples.
    pub duration_s: f64,
    /// The case's seed; each run's noise derives from it and the test.
    pub seed: u64,
    /// Relative tolerance of the integrator (absolute tolerances scale
    /// with each state's range).
    pub rtol: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            duration_s: 1.0,
            seed: 1,
            rtol: 1e-7,
        }
    }
}

/// What was simulated: the true parameters of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub axis: Axis,
    pub effects: Vec<Effect>,
    pub seed: u64,
}

/// One run.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The test as given (`step 10`).
    pub test: String,
    /// Sample times [s].
    pub t: Vec<f64>,
    /// [`LOG_SIGNALS`] by name.
    pub signals: BTreeMap<String, Vec<f64>>,
    /// [`INTERNAL_SIGNALS`] by name.
    pub internals: BTreeMap<String, Vec<f64>>,
    pub truth: Truth,
    pub stats: SolverStats,
}

/// Why a run could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum IndepError {
    /// A parameter or the test is invalid.
    Invalid(String),
    /// The simulation left the physical envelope or the solver failed.
    Diverged { t_s: f64, what: String },
}

impl fmt::Display for IndepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid(why) => write!(f, "invalid run: {why}"),
            Self::Diverged { t_s, what } => write!(f, "the run diverged at t = {t_s} s: {what}"),
        }
    }
}

impl std::error::Error for IndepError {}

enum Stiction {
    None,
    Choudhury(Choudhury),
    Kano(Kano),
}

/// Run `test` on `axis` with `effects` on.
pub fn simulate(
    axis: &Axis,
    effects: &[Effect],
    test: &str,
    opts: &RunOptions,
) -> Result<Run, IndepError> {
    axis.validate().map_err(IndepError::Invalid)?;
    for (i, e) in effects.iter().enumerate() {
        e.validate().map_err(IndepError::Invalid)?;
        if effects[..i].iter().any(|o| o.slot() == e.slot()) {
            return Err(IndepError::Invalid(format!(
                "two effects of one kind: {} and another of its slot",
                e.form()
            )));
        }
    }
    if !(opts.duration_s.is_finite() && opts.duration_s > 0.0) {
        return Err(IndepError::Invalid(format!(
            "duration_s = {}: expected a finite number > 0",
            opts.duration_s
        )));
    }
    if !(opts.rtol > 0.0 && opts.rtol < 1e-2) {
        return Err(IndepError::Invalid(format!(
            "rtol = {}: expected in (0, 0.01)",
            opts.rtol
        )));
    }
    let demand = TestDemand::parse(test).map_err(IndepError::Invalid)?;
    let fs = axis.sample_rate_hz;
    let dt = 1.0 / fs;
    let n = (opts.duration_s * fs).round() as usize + 1;

    let mut plant = Plant::new(axis, effects);
    let mut solver = Dopri5::new(opts.rtol, &plant.scales(axis), dt);
    let mut y = [0.0; N];
    let mut limiter = Limiter::new(axis);
    let mut ctrl = Controller::new(axis);
    let s = &axis.sensors;
    let mut pos_noise = Ar1Noise::new(
        s.pos_noise_deg,
        s.pos_noise_lag1,
        stream_seed(opts.seed, test, "pos"),
    );
    let mut dp_noise = Ar1Noise::new(
        s.dp_noise_pa,
        s.dp_noise_lag1,
        stream_seed(opts.seed, test, "dp"),
    );
    let mut stiction = Stiction::None;
    for e in effects {
        match *e {
            Effect::ChoudhuryStiction { s_frac, j_frac } => {
                stiction = Stiction::Choudhury(Choudhury::new(s_frac, j_frac, 0.0))
            }
            Effect::KanoStiction { s_frac, j_frac } => {
                stiction = Stiction::Kano(Kano::new(s_frac, j_frac, 0.0))
            }
            _ => {}
        }
    }

    let mut cols: Vec<Vec<f64>> = (0..LOG_SIGNALS.len())
        .map(|_| Vec::with_capacity(n))
        .collect();
    let mut ints: Vec<Vec<f64>> = (0..INTERNAL_SIGNALS.len())
        .map(|_| Vec::with_capacity(n))
        .collect();
    let mut t_col = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * dt;
        let d = demand.at(t);
        let c = limiter.update(d);
        let true_pos = plant.encoder_rad(&y) / DEG;
        let pos = quantise(true_pos + pos_noise.next_sample(), s.pos_quantum_deg);
        let dp_pa = quantise(
            plant.transducer_pa(&y) + dp_noise.next_sample(),
            s.dp_quantum_pa,
        );
        let out = ctrl.sample(t, c.pos_deg, pos, dp_pa / BAR);
        let u = out.drive_v / axis.drive_limit_v;
        let u_valve = match &mut stiction {
            Stiction::None => u,
            Stiction::Choudhury(m) => m.update(u),
            Stiction::Kano(m) => m.update(u),
        };
        t_col.push(t);
        for (col, v) in cols.iter_mut().zip([
            d.pos_deg,
            d.vel_deg_s,
            d.acc_deg_s2,
            c.pos_deg,
            c.vel_deg_s,
            pos,
            out.vel_deg_s,
            dp_pa / BAR,
            out.dp_demand_bar,
            out.drive_v,
        ]) {
            col.push(v);
        }
        for (col, v) in ints.iter_mut().zip([
            true_pos,
            plant.encoder_vel(&y) / DEG,
            y[PL] / BAR,
            y[X],
            plant.spool_input(&y),
        ]) {
            col.push(v);
        }
        if k + 1 == n {
            break;
        }
        plant.u = u_valve;
        plant.release(&y);
        solver.invalidate();
        solver
            .advance(&mut plant, t, dt, &mut y)
            .map_err(|e| match e {
                SolverError::StepTooSmall { t_s, h_s } => IndepError::Diverged {
                    t_s,
                    what: format!("the step fell to {h_s:e} s"),
                },
                SolverError::NotFinite { t_s, index } => IndepError::Diverged {
                    t_s,
                    what: format!("state {index} is not finite"),
                },
            })?;
        if let Some((what, v)) = plant.out_of_bounds(&y) {
            return Err(IndepError::Diverged {
                t_s: t + dt,
                what: format!("{what} = {v:e}"),
            });
        }
    }
    let signals = LOG_SIGNALS
        .iter()
        .zip(cols)
        .map(|((name, _), c)| (name.to_string(), c))
        .collect();
    let internals = INTERNAL_SIGNALS
        .iter()
        .zip(ints)
        .map(|((name, _), c)| (name.to_string(), c))
        .collect();
    Ok(Run {
        test: test.to_string(),
        t: t_col,
        signals,
        internals,
        truth: Truth {
            axis: axis.clone(),
            effects: effects.to_vec(),
            seed: opts.seed,
        },
        stats: solver.stats,
    })
}
