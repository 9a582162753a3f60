//! Subsystems of the axis driven by *measured* inputs, in free run (seed §3,
//! Fig. 16–23): the servo valve and actuator pressure (drive and measured
//! rate → Δp) and the actuator and load (Δp → displacement and rate). Each
//! composes the same physical elements as [`crate::Simulation`]
//! ([`crate::ServoValve`], [`crate::Actuator`], [`crate::Load`],
//! [`crate::StickSlip`]), so a parameter fitted here is the parameter of the
//! whole-axis model.
//!
//! Inputs are sampled at the controller rate; between samples the drive is
//! held (zero-order, delayed by `transport_delay` exactly) and the measured
//! rate or Δp is interpolated linearly. The forms of `valve_stiction` on
//! the command (`two_parameter`, `kano`, `choudhury`) act on the drive
//! samples exactly as in the whole-axis run (once per sample, before the
//! delay and the spool).

use std::f64::consts::PI;

use crate::PlantError;
use crate::friction::StickSlip;
use crate::model::Model;
use crate::sim::{Plant, delay_segments};

const BAR: f64 = 1e5;
const DEG: f64 = PI / 180.0;

/// Measured inputs of the valve subsystem.
#[derive(Debug, Clone, Copy)]
pub struct ValveRun<'a> {
    /// Sample times [s], uniformly spaced.
    pub t_s: &'a [f64],
    /// Drive to the servo amplifier [V] (log signal `drive`).
    pub drive_v: &'a [f64],
    /// Actuator rate [deg/s]: a zero-phase derivative of the measured
    /// displacement is best (physics.md, "Identification notes").
    pub rate_deg_s: &'a [f64],
    /// Δp at the first sample [bar] (the measured value is a good start).
    pub initial_dp_bar: f64,
    /// Multiple shooting: `(measured Δp [bar], n)` restarts the
    /// transducer's reading at the measured Δp every `n` samples, the
    /// pressure shifted with it and the spool running on; `None` is a free
    /// run. With the rate taken from the log, Δp integrates any flow error
    /// with nothing but the leakage to pull it back, so a free run drifts on
    /// the smallest spool error; a restart keeps the comparison on the flow.
    pub dp_restart: Option<(&'a [f64], usize)>,
    /// With `dp_restart`: how the spool is restarted from the measured
    /// flow balance, `Q = (Vt/4β)·dΔp/dt + Dm·ω + Q_leak(Δp)` inverted through
    /// the valve's flow law (the slope of the measured Δp fitted over
    /// ±[`SPOOL_RESTART_HALF_WINDOW_S`]); with a form on the command the
    /// map's output is put there too (He's map re-anchors on it; an
    /// anchored valve keeps it only while stuck,
    /// [`crate::CommandStictionState::put_output`]). The spool's velocity and its stick/slip
    /// state run on. Without it a spool that sticks a little longer or
    /// shorter than the measured one stays off by its whole jump until the
    /// next slip, and a stiction parameter's cost is a needle.
    pub spool_restart: SpoolRestart,
}

/// How [`simulate_valve`] restarts the spool from the measured flow.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SpoolRestart {
    /// The spool runs on; only Δp restarts.
    #[default]
    Off,
    /// At every Δp restart the spool is put where the flow says: a missed
    /// slip costs one restart horizon, but every restart moves the spool by
    /// the noise of the measured slope, which a stuck spool then keeps.
    AtRestarts,
}

/// Half-width of the window over which the measured Δp's slope is fitted
/// for a spool restart [s]: 1 ms (9 samples at 4 kHz), a tenth of a spool
/// settling time and short against the 50 ms horizon; on 0.2 bar of noise
/// the slope's standard error is about 100 bar/s.
pub const SPOOL_RESTART_HALF_WINDOW_S: f64 = 1e-3;

/// Least-squares slope of `y` over samples `k − w ..= k + w` (clipped to
/// the series), per sample.
fn local_slope(y: &[f64], k: usize, w: usize) -> f64 {
    let (a, b) = (k.saturating_sub(w), (k + w).min(y.len() - 1));
    if b <= a {
        return 0.0;
    }
    let m = (b - a + 1) as f64;
    let xm = (a + b) as f64 / 2.0;
    let ym = y[a..=b].iter().sum::<f64>() / m;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y[a..=b].iter().enumerate() {
        let dx = (a + i) as f64 - xm;
        sxy += dx * (v - ym);
        sxx += dx * dx;
    }
    sxy / sxx
}

/// Free-run output of the valve subsystem at the input samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ValveResponse {
    /// Δp as the transducer reads it (lag included, noise not) [bar].
    pub dp_bar: Vec<f64>,
    /// Spool position, normalised [-].
    pub spool: Vec<f64>,
}

/// Measured inputs of the load subsystem.
#[derive(Debug, Clone, Copy)]
pub struct LoadRun<'a> {
    /// Sample times [s], uniformly spaced.
    pub t_s: &'a [f64],
    /// Load pressure Δp [bar] (log signal `dp`).
    pub dp_bar: &'a [f64],
    /// Displacement at the first sample [deg].
    pub initial_pos_deg: f64,
    /// Rate at the first sample [deg/s].
    pub initial_rate_deg_s: f64,
    /// Multiple shooting: `(measured rate [deg/s], n)` restarts the table's
    /// rate at the measured one every `n` samples (the actuator side shifted
    /// with it, a stuck body released when the shift moves it); `None` is a
    /// free run.
    pub rate_restart: Option<(&'a [f64], usize)>,
}

/// Free-run output of the load subsystem at the input samples.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadResponse {
    /// Table displacement [deg].
    pub pos_deg: Vec<f64>,
    /// Table rate [deg/s].
    pub rate_deg_s: Vec<f64>,
}

/// Check the inputs: equal lengths, ≥ 2 samples, uniform finite time.
fn check_inputs(what: &'static str, t: &[f64], cols: &[(&str, &[f64])]) -> Result<f64, PlantError> {
    let bad = |reason: String| PlantError::Input { what, reason };
    if t.len() < 2 {
        return Err(bad(format!("needs at least 2 samples, got {}", t.len())));
    }
    for (name, c) in cols {
        if c.len() != t.len() {
            return Err(bad(format!(
                "`{name}` has {} samples, `t` has {}",
                c.len(),
                t.len()
            )));
        }
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("`{name}` is not finite at row {i}")));
        }
    }
    let period = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if !(period.is_finite() && period > 0.0) {
        return Err(bad("`t` must increase".into()));
    }
    for i in 1..t.len() {
        let dt = t[i] - t[i - 1];
        if (dt - period).abs() > 1e-3 * period {
            return Err(bad(format!(
                "`t` is not uniformly sampled at row {i} (step {dt} s, mean {period} s)"
            )));
        }
    }
    Ok(period)
}

/// Check a multiple-shooting restart: as many samples as `t` (`n`) and a
/// horizon of at least one sample.
fn check_restart(
    what: &'static str,
    signal: &str,
    restart: Option<(&[f64], usize)>,
    n: usize,
) -> Result<(), PlantError> {
    match restart {
        Some((x, every)) if x.len() != n || every == 0 => Err(PlantError::Input {
            what,
            reason: format!(
                "the restart {signal} has {} samples (`t` has {n}) and a horizon of {every} samples (> 0 expected)",
                x.len()
            ),
        }),
        _ => Ok(()),
    }
}

/// A right-hand side `ẏ = f(t, y)` for [`rk4`]: a closure, or a struct
/// whose `eval` is inlined into each of the four stages.
trait Rhs<const M: usize> {
    fn eval(&self, t: f64, y: &[f64; M]) -> [f64; M];
}

impl<const M: usize, F: Fn(f64, &[f64; M]) -> [f64; M]> Rhs<M> for F {
    #[inline(always)]
    fn eval(&self, t: f64, y: &[f64; M]) -> [f64; M] {
        self(t, y)
    }
}

/// Classical RK4 on a small state with a time-dependent right-hand side.
/// Always inlined, so that the right-hand side can be inlined into its
/// four stages: the load's closure then is, and its simulation takes 44 %
/// fewer instructions (callgrind, a 10 s chirp at 4 kHz), the same
/// arithmetic in the same order, so the same result bit for bit.
/// (Written out for one lane rather than as [`rk4_lanes`] of one: through
/// the lanes' loops the load's closure stayed a call from each stage, and
/// its simulation took 30 % longer.)
#[inline(always)]
fn rk4<const M: usize>(s: &[f64; M], t: f64, h: f64, f: &impl Rhs<M>) -> [f64; M] {
    let add = |a: &[f64; M], k: &[f64; M], c: f64| {
        let mut o = *a;
        for i in 0..M {
            o[i] += c * k[i];
        }
        o
    };
    let k1 = f.eval(t, s);
    let k2 = f.eval(t + 0.5 * h, &add(s, &k1, 0.5 * h));
    let k3 = f.eval(t + 0.5 * h, &add(s, &k2, 0.5 * h));
    let k4 = f.eval(t + h, &add(s, &k3, h));
    let mut n = *s;
    for i in 0..M {
        n[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    n
}

/// [`rk4`] of `L` independent states (lanes), each with its own step and
/// right-hand side, stage by stage: each lane's arithmetic is [`rk4`]'s
/// in the same order, so each lane's result is [`rk4`]'s bit for bit,
/// and the lanes' dependency chains (a square root and a dozen products
/// per stage of the valve) run side by side in the processor. Two lanes
/// of the valve subsystem take 0.81–0.91 of the time of two single runs
/// (`cargo bench -p fmscope-plant --bench valve_pair`).
#[inline(always)]
fn rk4_lanes<const M: usize, const L: usize, R: Rhs<M>>(
    s: [&[f64; M]; L],
    t: f64,
    h: [f64; L],
    f: [&R; L],
) -> [[f64; M]; L] {
    let add = |a: &[f64; M], k: &[f64; M], c: f64| {
        let mut o = *a;
        for i in 0..M {
            o[i] += c * k[i];
        }
        o
    };
    let mut k1 = [[0.0; M]; L];
    for l in 0..L {
        k1[l] = f[l].eval(t, s[l]);
    }
    let mut k2 = [[0.0; M]; L];
    for l in 0..L {
        k2[l] = f[l].eval(t + 0.5 * h[l], &add(s[l], &k1[l], 0.5 * h[l]));
    }
    let mut k3 = [[0.0; M]; L];
    for l in 0..L {
        k3[l] = f[l].eval(t + 0.5 * h[l], &add(s[l], &k2[l], 0.5 * h[l]));
    }
    let mut k4 = [[0.0; M]; L];
    for l in 0..L {
        k4[l] = f[l].eval(t + h[l], &add(s[l], &k3[l], h[l]));
    }
    let mut n = [[0.0; M]; L];
    for l in 0..L {
        n[l] = *s[l];
        for i in 0..M {
            n[l][i] += h[l] / 6.0 * (k1[l][i] + 2.0 * k2[l][i] + 2.0 * k3[l][i] + k4[l][i]);
        }
    }
    n
}

/// The valve subsystem's right-hand side over one step of sample `k`:
/// spool, load pressure and transducer reading, the spool's stick/slip
/// state and command `u` held over the step, the measured rate
/// interpolated linearly from sample `k` (`theta`: the share of the
/// period done when the step starts). A struct whose `eval` is always
/// inlined, where a closure's body stayed a call from each of the eight
/// stages of a located step: 17 % fewer instructions per simulation, the
/// result the same bit for bit.
struct ValveRhs<'a> {
    valve: &'a crate::ServoValve,
    act: &'a crate::Actuator,
    lag_inv: Option<f64>,
    slip: StickSlip,
    u: f64,
    rate: &'a [f64],
    k: usize,
    theta: f64,
    period: f64,
}

impl Rhs<4> for ValveRhs<'_> {
    #[inline(always)]
    fn eval(&self, tau: f64, y: &[f64; 4]) -> [f64; 4] {
        let (valve, sp) = (self.valve, &self.slip);
        let (k, a) = (self.k, self.theta + tau / self.period);
        let k1 = (k + 1).min(self.rate.len() - 1);
        let w = (self.rate[k] + a * (self.rate[k1] - self.rate[k])) * DEG;
        let stuck = valve.stiction.is_some() && sp.stuck;
        let (dx, dxd) = if stuck {
            (0.0, 0.0)
        } else {
            (y[1], valve.spool_accel(y[0], y[1], self.u, sp))
        };
        let dpl = self.act.dpl_dt(valve.flow(y[0], y[2]), w, y[2]);
        let dmeas = match self.lag_inv {
            Some(inv) => (y[2] - y[3]) * inv,
            None => dpl,
        };
        [dx, dxd, dpl, dmeas]
    }
}

/// Servo valve and actuator pressure in free run: the measured drive moves
/// the spool, the measured rate takes its flow, Δp integrates the rest.
/// State: spool x, ẋ, load pressure PL [Pa], transducer reading [Pa]; with
/// a stiction form on the command, the map's output at each sample.
pub fn simulate_valve(model: &Model, run: &ValveRun) -> Result<ValveResponse, PlantError> {
    simulate_valve_while(model, run, &mut |_, _| true)
        .map(|r| r.expect("a simulation that is never stopped runs to its end"))
}

/// [`simulate_valve`], handing each sample's reading as it is recorded
/// (sample index, Δp [bar]) to `keep`, and stopped, with `None`, as soon
/// as `keep` returns false: a caller that only needs to know whether a
/// model's error stays under a bound (a scan over parameter values) stops
/// at the sample where it no longer does. The samples handed over are
/// those [`simulate_valve`] returns, bit for bit; on a run that leaves the
/// physical envelope, `keep` is handed the sample the divergence is found
/// at (it may not be finite) before the error is returned.
pub fn simulate_valve_while(
    model: &Model,
    run: &ValveRun,
    keep: &mut dyn FnMut(usize, f64) -> bool,
) -> Result<Option<ValveResponse>, PlantError> {
    ValveFixed::checked(model, run).and_then(|fx| fx.run_alone(run, keep))
}

/// [`simulate_valve_while`] of two models on the same run, side by side:
/// each result (and each sample handed to its `keep`) is what
/// [`simulate_valve_while`] gives that model alone, bit for bit. The RK4
/// steps of both are taken together ([`rk4_lanes`]), in 0.81–0.91 of the
/// time of the two runs one after the other (`valve_pair` bench), but
/// 1.06–1.15 of it in phases when the machine measured was slow for all
/// code. A model stopped by its `keep`, or failed, leaves the other to
/// run on alone.
pub fn simulate_valve_pair_while(
    models: [&Model; 2],
    run: &ValveRun,
    keep: [&mut dyn FnMut(usize, f64) -> bool; 2],
) -> [Result<Option<ValveResponse>, PlantError>; 2] {
    let [ka, kb] = keep;
    match models.map(|m| ValveFixed::checked(m, run)) {
        [Ok(fa), Ok(fb)] => ValveFixed::run_pair([&fa, &fb], run, [ka, kb]),
        [a, b] => [
            a.and_then(|fx| fx.run_alone(run, ka)),
            b.and_then(|fx| fx.run_alone(run, kb)),
        ],
    }
}

/// What a valve subsystem simulation holds fixed: one model's plant on one
/// run.
struct ValveFixed {
    plant: Plant,
    lag_inv: Option<f64>,
    drive_limit: f64,
    period: f64,
    half_window: usize,
    /// Each sample's RK4 steps in order: (samples back of the drive held
    /// over it, step [s]). The period is split where the delayed drive
    /// changes (`delay_segments`), each part into steps no longer than the
    /// model's stable step.
    steps: Vec<(f64, f64)>,
}

/// What a valve subsystem simulation carries from step to step.
struct ValveState {
    s: [f64; 4],
    slip: StickSlip,
    /// The spool command of each drive sample so far, through the stiction
    /// map on the command when such a form is on.
    stuck: Vec<f64>,
    map_state: Option<crate::CommandStictionState>,
    out: ValveResponse,
    /// The fraction of the current period done.
    theta: f64,
}

/// How a sample ended for one simulation.
enum SampleEnd {
    /// Step on to the next sample.
    Go,
    /// `keep` refused the sample.
    Stopped,
    /// The last sample is recorded.
    Done,
}

impl ValveFixed {
    /// The model validated and the run checked (in this order), then
    /// [`Self::new`].
    fn checked(model: &Model, run: &ValveRun) -> Result<Self, PlantError> {
        model.validate()?;
        let period = check_inputs(
            "valve subsystem",
            run.t_s,
            &[("drive", run.drive_v), ("rate", run.rate_deg_s)],
        )?;
        check_restart("valve subsystem", "Δp", run.dp_restart, run.t_s.len())?;
        Ok(Self::new(model, period))
    }

    fn new(model: &Model, period: f64) -> Self {
        let plant = Plant::from_model(model);
        let lag_inv = plant.sensor_lag_inv_s;
        let max_step = model.stable_step_s();
        let mut steps = Vec::new();
        for (back, frac) in delay_segments(model.transport_delay_s() / period) {
            if frac <= 1e-12 {
                continue;
            }
            let n = (frac * period / max_step).ceil().max(1.0) as usize;
            let h = frac * period / n as f64;
            steps.extend(std::iter::repeat_n((back, h), n));
        }
        Self {
            plant,
            lag_inv,
            drive_limit: model.controller.drive_limit_v,
            period,
            half_window: ((SPOOL_RESTART_HALF_WINDOW_S / period).round() as usize).max(1),
            steps,
        }
    }

    /// The spool command of a drive sample (before any map on the command).
    #[inline(always)]
    fn command(&self, drive: f64) -> f64 {
        drive / self.drive_limit + self.plant.valve.bias
    }

    fn start(&self, run: &ValveRun) -> ValveState {
        let (valve, n) = (&self.plant.valve, run.t_s.len());
        ValveState {
            s: [0.0, 0.0, run.initial_dp_bar * BAR, run.initial_dp_bar * BAR],
            slip: StickSlip::at_rest(),
            stuck: Vec::with_capacity(n),
            map_state: valve.command_stiction.map(|st| st.at_rest(valve.bias)),
            out: ValveResponse {
                dp_bar: Vec::with_capacity(n),
                spool: Vec::with_capacity(n),
            },
            theta: 0.0,
        }
    }

    /// Sample `k`: the restarts, the command map, the recorded reading
    /// handed to `keep`, the envelope check.
    fn sample(
        &self,
        st: &mut ValveState,
        run: &ValveRun,
        k: usize,
        keep: &mut dyn FnMut(usize, f64) -> bool,
    ) -> Result<SampleEnd, PlantError> {
        let (valve, act, period) = (&self.plant.valve, &self.plant.actuator, self.period);
        let s = &mut st.s;
        if let Some((dp, every)) = run.dp_restart
            && k > 0
            && k.is_multiple_of(every)
            && dp[k].is_finite()
        {
            // The reading restarts at the measured Δp; the pressure keeps
            // its lead over the reading (the transducer lag's state), so a
            // lagged transducer is not reset to lag-free.
            let shift = dp[k] * BAR - s[3];
            s[2] += shift;
            s[3] += shift;
            if run.spool_restart == SpoolRestart::AtRestarts {
                // Where the measured flow balance puts the spool.
                let pl = dp[k] * BAR;
                let q = local_slope(dp, k, self.half_window) * BAR / period / act.four_beta_over_vt
                    + act.dm * run.rate_deg_s[k] * DEG
                    + act.leakage(pl);
                let x = valve.spool_for_flow(q, pl);
                if x.is_finite() {
                    s[0] = x;
                    // The frictionless spool of a form on the command
                    // settles on the map's output: it is where the spool is.
                    if let Some(ms) = st.map_state.as_mut() {
                        ms.put_output(x);
                    }
                }
            }
        }
        // The spool command of each drive sample, through the stiction map
        // on the command when such a form is on (the same map, start and
        // order as `Simulation`), updated sample by sample so that a spool
        // restart can move the stuck command.
        if let (Some(cs), Some(ms)) = (valve.command_stiction, st.map_state.as_mut()) {
            st.stuck.push(cs.update(ms, self.command(run.drive_v[k])));
        }
        st.out.dp_bar.push(s[3] / BAR);
        st.out.spool.push(s[0]);
        if !keep(k, s[3] / BAR) {
            return Ok(SampleEnd::Stopped);
        }
        if !s.iter().all(|v| v.is_finite()) || s[2].abs() > 4.0 * valve.ps {
            return Err(PlantError::Diverged {
                t_s: run.t_s[k],
                state: "load_pressure",
                value: s[2],
                why: "the valve subsystem left the physical envelope",
            });
        }
        st.theta = 0.0;
        Ok(if k + 1 == run.t_s.len() {
            SampleEnd::Done
        } else {
            SampleEnd::Go
        })
    }

    /// The spool command held over the steps of sample `k` that take the
    /// drive `back` samples back.
    #[inline(always)]
    fn held_command(&self, st: &ValveState, run: &ValveRun, k: usize, back: f64) -> f64 {
        let valve = &self.plant.valve;
        let m = k as f64 - back;
        match valve.command_stiction {
            None if m < 0.0 => self.command(0.0),
            None => self.command(run.drive_v[m as usize]),
            Some(cs) if m < 0.0 => cs.at_rest(valve.bias).output(),
            Some(_) => st.stuck[m as usize],
        }
    }

    /// The right-hand side of a step from the state now, the spool's
    /// stick/slip state begun.
    #[inline(always)]
    fn begin_step<'f>(
        &'f self,
        st: &mut ValveState,
        rate: &'f [f64],
        k: usize,
        u: f64,
    ) -> ValveRhs<'f> {
        let valve = &self.plant.valve;
        if valve.stiction.is_some() {
            st.slip.begin_step(
                st.s[1],
                valve.spool_applied(st.s[0], u),
                valve.spool_breakaway(),
            );
        }
        ValveRhs {
            valve,
            act: &self.plant.actuator,
            lag_inv: self.lag_inv,
            slip: st.slip,
            u,
            rate,
            k,
            theta: st.theta,
            period: self.period,
        }
    }

    /// Ends a step of `left` [s] whose RK4 gives `next`: a spool
    /// stick/slip event inside it is located (the step retaken to it, up to
    /// `depth` more times) as in the whole-axis simulation
    /// (`Simulation::rk4_located`), so the spool follows the same
    /// trajectory for the same drive. The step taken when it was cut at an
    /// event (the rest of `left` is then still to go), else `None`.
    #[inline(always)]
    fn end_step(
        &self,
        st: &mut ValveState,
        f: &ValveRhs,
        next: [f64; 4],
        left: f64,
        depth: u8,
    ) -> Option<f64> {
        let (s, sp) = (&st.s, f.slip);
        if self.plant.valve.stiction.is_some()
            && !sp.stuck
            && s[1] * sp.dir > 0.0
            && next[1] * sp.dir <= 0.0
        {
            let frac = s[1] / (s[1] - next[1]);
            if depth > 0 && frac > 1e-3 && frac < 1.0 - 1e-3 {
                return Some(self.end_located(st, f, frac * left));
            }
        }
        self.finish_step(st, f.u, next, left);
        None
    }

    /// The step retaken to the spool's event at `step` [s] (rare: out of
    /// line, so that the steps without one stay compact).
    #[cold]
    #[inline(never)]
    fn end_located(&self, st: &mut ValveState, f: &ValveRhs, step: f64) -> f64 {
        let mut next = rk4(&st.s, 0.0, step, f);
        next[1] = 0.0;
        self.finish_step(st, f.u, next, step);
        step
    }

    /// The spool held to its stroke, its stick/slip state ended, the state
    /// moved on by `step` [s].
    #[inline(always)]
    fn finish_step(&self, st: &mut ValveState, u: f64, mut next: [f64; 4], step: f64) {
        let valve = &self.plant.valve;
        if next[0].abs() > 1.0 {
            next[0] = next[0].clamp(-1.0, 1.0);
            next[1] = 0.0;
        }
        if valve.stiction.is_some() {
            let applied = valve.spool_applied(next[0], u);
            st.slip
                .end_step(&mut next[1], applied, valve.spool_breakaway());
        }
        st.s = next;
        st.theta += step / self.period;
    }

    /// A step of `left` [s] under command `u`, each event in it located.
    #[inline(always)]
    fn step(&self, st: &mut ValveState, rate: &[f64], k: usize, u: f64, left: f64, depth: u8) {
        let (mut left, mut depth) = (left, depth);
        loop {
            let f = self.begin_step(st, rate, k, u);
            let next = rk4(&st.s, 0.0, left, &f);
            match self.end_step(st, &f, next, left, depth) {
                Some(step) => {
                    left -= step;
                    depth -= 1;
                }
                None => break,
            }
        }
    }

    /// [`Self::step`] out of line: the rest of a paired step cut at an
    /// event.
    #[cold]
    #[inline(never)]
    fn step_rest(&self, st: &mut ValveState, rate: &[f64], k: usize, u: f64, left: f64) {
        self.step(st, rate, k, u, left, 1);
    }

    /// A whole simulation, alone.
    fn run_alone(
        &self,
        run: &ValveRun,
        keep: &mut dyn FnMut(usize, f64) -> bool,
    ) -> Result<Option<ValveResponse>, PlantError> {
        self.run_from(&mut self.start(run), run, 0, keep)
    }

    /// The samples from `k0` on of a simulation at its state before sample
    /// `k0`, alone.
    fn run_from(
        &self,
        st: &mut ValveState,
        run: &ValveRun,
        k0: usize,
        keep: &mut dyn FnMut(usize, f64) -> bool,
    ) -> Result<Option<ValveResponse>, PlantError> {
        for k in k0.. {
            match self.sample(st, run, k, keep)? {
                SampleEnd::Go => self.steps_alone(st, run, k, 0),
                end => return Ok(Self::ended(st, end)),
            }
        }
        unreachable!("the last sample ends the run")
    }

    /// What a simulation that ended gives: its response when it ran to
    /// its last sample, `None` when its caller stopped it.
    fn ended(st: &mut ValveState, end: SampleEnd) -> Option<ValveResponse> {
        matches!(end, SampleEnd::Done).then(|| std::mem::take(&mut st.out))
    }

    /// Sample `k`'s steps from the `from`-th on, alone.
    #[inline(always)]
    fn steps_alone(&self, st: &mut ValveState, run: &ValveRun, k: usize, from: usize) {
        for &(back, h) in &self.steps[from.min(self.steps.len())..] {
            let u = self.held_command(st, run, k, back);
            self.step(st, run.rate_deg_s, k, u, h, 2);
        }
    }

    /// Two simulations side by side, step by step while both run on (a
    /// step cut at a spool event finished by each alone); once one ends,
    /// the other runs on alone.
    fn run_pair(
        [fa, fb]: [&Self; 2],
        run: &ValveRun,
        [ka, kb]: [&mut dyn FnMut(usize, f64) -> bool; 2],
    ) -> [Result<Option<ValveResponse>, PlantError>; 2] {
        let rate = run.rate_deg_s;
        let (mut sa, mut sb) = (fa.start(run), fb.start(run));
        for k in 0.. {
            let ea = fa.sample(&mut sa, run, k, ka);
            let eb = fb.sample(&mut sb, run, k, kb);
            if let (Ok(SampleEnd::Go), Ok(SampleEnd::Go)) = (&ea, &eb) {
                for (&(back_a, ha), &(back_b, hb)) in fa.steps.iter().zip(&fb.steps) {
                    let ua = fa.held_command(&sa, run, k, back_a);
                    let ub = fb.held_command(&sb, run, k, back_b);
                    let f_a = fa.begin_step(&mut sa, rate, k, ua);
                    let f_b = fb.begin_step(&mut sb, rate, k, ub);
                    let [na, nb] = rk4_lanes([&sa.s, &sb.s], 0.0, [ha, hb], [&f_a, &f_b]);
                    if let Some(step) = fa.end_step(&mut sa, &f_a, na, ha, 2) {
                        fa.step_rest(&mut sa, rate, k, ua, ha - step);
                    }
                    if let Some(step) = fb.end_step(&mut sb, &f_b, nb, hb, 2) {
                        fb.step_rest(&mut sb, rate, k, ub, hb - step);
                    }
                }
                let paired = fa.steps.len().min(fb.steps.len());
                fa.steps_alone(&mut sa, run, k, paired);
                fb.steps_alone(&mut sb, run, k, paired);
                continue;
            }
            let rest = |fx: &Self,
                        st: &mut ValveState,
                        end: Result<SampleEnd, PlantError>,
                        keep: &mut dyn FnMut(usize, f64) -> bool| match end?
            {
                SampleEnd::Go => {
                    fx.steps_alone(st, run, k, 0);
                    fx.run_from(st, run, k + 1, keep)
                }
                end => Ok(Self::ended(st, end)),
            };
            return [rest(fa, &mut sa, ea, ka), rest(fb, &mut sb, eb, kb)];
        }
        unreachable!("the last sample ends both runs")
    }
}

/// Actuator and load in free run: the measured Δp drives the inertia(s)
/// against viscous friction, the constant load torque `load.offset_n_m` and
/// the `load_friction` effect (`J·ω̇ = Dm·PL − B·ω − T_f(ω) − T0`, see
/// [`crate::Load`]).
/// State: actuator side θm, ωm; table side θt, ωt (rigid: equal).
pub fn simulate_load(model: &Model, run: &LoadRun) -> Result<LoadResponse, PlantError> {
    model.validate()?;
    let t = run.t_s;
    let period = check_inputs("load subsystem", t, &[("dp", run.dp_bar)])?;
    if !(run.initial_pos_deg.is_finite() && run.initial_rate_deg_s.is_finite()) {
        return Err(PlantError::Input {
            what: "load subsystem",
            reason: "the initial displacement and rate must be finite".into(),
        });
    }
    let plant = Plant::from_model(model);
    let (load, act) = (&plant.load, &plant.actuator);
    let inv_jm = 1.0 / load.jm;
    let n = t.len();
    let steps = (period / model.stable_step_s()).ceil().max(1.0) as usize;
    let h = period / steps as f64;
    let (p0, w0) = (run.initial_pos_deg * DEG, run.initial_rate_deg_s * DEG);
    let mut s = [p0, w0, p0, w0];
    let mut slip = if w0 == 0.0 {
        StickSlip::at_rest()
    } else {
        StickSlip {
            stuck: false,
            dir: w0.signum(),
        }
    };
    let mut out = LoadResponse {
        pos_deg: Vec::with_capacity(n),
        rate_deg_s: Vec::with_capacity(n),
    };
    let pl = |k: usize, a: f64| -> f64 {
        let k1 = (k + 1).min(n - 1);
        (run.dp_bar[k] + a * (run.dp_bar[k1] - run.dp_bar[k])) * BAR
    };
    let spring = |y: &[f64; 4]| {
        load.resonance
            .map_or(0.0, |r| r.torque(y[0], y[1], y[2], y[3]))
    };
    check_restart("load subsystem", "rate", run.rate_restart, n)?;
    for (k, &t_k) in t.iter().enumerate() {
        if let Some((w, every)) = run.rate_restart
            && k > 0
            && k % every == 0
            && w[k].is_finite()
        {
            let shift = w[k] * DEG - s[3];
            s[1] += shift;
            s[3] += shift;
            if slip.stuck && s[1] != 0.0 {
                slip = StickSlip {
                    stuck: false,
                    dir: s[1].signum(),
                };
            }
        }
        out.pos_deg.push(s[2] / DEG);
        out.rate_deg_s.push(s[3] / DEG);
        if !s.iter().all(|v| v.is_finite()) || s[1].abs() > 2000.0 {
            return Err(PlantError::Diverged {
                t_s: t_k,
                state: "actuator_rate",
                value: s[1],
                why: "the load subsystem left the physical envelope",
            });
        }
        if k + 1 == n {
            break;
        }
        for j in 0..steps {
            // One step, its stick/slip event located inside it as in the
            // whole-axis simulation (`Simulation::rk4_located`, up to two
            // events per step), so the load follows the same trajectory for
            // the same Δp: an unlocated event sticks the load up to a step
            // late, an error that a fit absorbs into the other parameters.
            let mut theta = j as f64 / steps as f64; // fraction of the period done
            let (mut left, mut depth) = (h, 2u8);
            loop {
                if load.friction.is_some() {
                    let applied = act.torque(pl(k, theta)) - load.offset - spring(&s);
                    slip.begin_step(s[1], applied, load.breakaway());
                }
                let sp = slip;
                let th0 = theta;
                let f = |tau: f64, y: &[f64; 4]| -> [f64; 4] {
                    let torque_h = act.torque(pl(k, th0 + tau / period));
                    let ts = spring(y);
                    let (dth_t, dw_t) = match &load.resonance {
                        Some(r) => (y[3], ts / r.jt),
                        None => (0.0, 0.0),
                    };
                    let moving = !(load.friction.is_some() && sp.stuck);
                    let (dth_m, dw_m) = if moving {
                        let mut tq = torque_h - load.b * y[1] - ts;
                        if let Some(fr) = &load.friction {
                            tq -= fr.sliding(sp.dir, y[1]);
                        }
                        tq -= load.offset + load.asymmetric(y[1]);
                        (y[1], tq * inv_jm)
                    } else {
                        (0.0, 0.0)
                    };
                    if load.resonance.is_some() {
                        [dth_m, dw_m, dth_t, dw_t]
                    } else {
                        [dth_m, dw_m, dth_m, dw_m]
                    }
                };
                let mut next = rk4(&s, 0.0, left, &f);
                let mut step = left;
                let crossing = load.friction.is_some()
                    && !sp.stuck
                    && s[1] * sp.dir > 0.0
                    && next[1] * sp.dir <= 0.0;
                let frac = if crossing {
                    s[1] / (s[1] - next[1])
                } else {
                    1.0
                };
                let located = depth > 0 && frac > 1e-3 && frac < 1.0 - 1e-3;
                if located {
                    step = frac * left;
                    next = rk4(&s, 0.0, step, &f);
                    next[1] = 0.0;
                }
                if load.friction.is_some() {
                    let applied =
                        act.torque(pl(k, th0 + step / period)) - load.offset - spring(&next);
                    slip.end_step(&mut next[1], applied, load.breakaway());
                    if load.resonance.is_none() {
                        next[3] = next[1];
                    }
                }
                s = next;
                theta += step / period;
                if !located {
                    break;
                }
                left -= step;
                depth -= 1;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Effect, StictionForm};
    use crate::{Procedure, RunOptions, Simulation};

    /// The default axis with `two_parameter` stiction (fs = 0.02, fd =
    /// 0.01), a null bias, a delay of 1.2 controller periods and the
    /// transducer lag; the load held by a breakaway torque it never reaches,
    /// so the valve subsystem's measured rate (0) is exact.
    fn held_load_model() -> Model {
        held_load_model_in(StictionForm::TwoParameter)
    }

    /// [`held_load_model`] with its stiction in `form` (the levels 0.02 and
    /// 0.01: fs and fd, or S and J).
    fn held_load_model_in(form_in: StictionForm) -> Model {
        let mut m = Model::default_with(
            "pressure_rate",
            &[
                "orifice_nonlinearity",
                "valve_stiction",
                "valve_null_bias",
                "transport_delay",
                "pressure_sensor_lag",
                "load_friction",
            ],
        )
        .unwrap();
        for e in &mut m.effects {
            match e {
                Effect::ValveStiction {
                    static_frac,
                    coulomb_frac,
                    form,
                } => (*static_frac, *coulomb_frac, *form) = (0.02, 0.01, form_in),
                Effect::TransportDelay { delay_s } => *delay_s = 0.3e-3,
                Effect::LoadFriction { static_n_m, .. } => *static_n_m = 1e6,
                _ => {}
            }
        }
        m.sensors.dp_noise_bar = 0.0;
        m.validate().unwrap();
        m
    }

    /// Open-loop drive: a 2 Hz, 3 V sine plus a 37 Hz, 0.4 V one [V].
    fn drive_profile(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let t = k as f64 / 4000.0;
                3.0 * (2.0 * PI * 2.0 * t).sin() + 0.4 * (2.0 * PI * 37.0 * t).sin()
            })
            .collect()
    }

    fn valve_alone(m: &Model, drive: &[f64]) -> ValveResponse {
        let t: Vec<f64> = (0..drive.len()).map(|k| k as f64 / 4000.0).collect();
        let rate = vec![0.0; drive.len()];
        simulate_valve(
            m,
            &ValveRun {
                t_s: &t,
                drive_v: drive,
                rate_deg_s: &rate,
                initial_dp_bar: 0.0,
                dp_restart: None,
                spool_restart: SpoolRestart::Off,
            },
        )
        .unwrap()
    }

    /// `simulate_valve` with a stiction form on the command
    /// (`two_parameter`, `kano`, `choudhury`) reproduces the whole axis'
    /// valve (same drive, open loop, load held): spool to 1e-12 and Δp
    /// reading to 1e-9 bar over 0.5 s (measured: 0, bit for bit).
    #[test]
    fn val_simulation_command_stiction_valve_subsystem_matches_the_whole_axis() {
        let n = 2000;
        let drive = drive_profile(n);
        let opts = RunOptions {
            duration_s: Some((n - 1) as f64 / 4000.0),
            open_loop_drive_profile_v: Some(drive.clone()),
            ..Default::default()
        };
        for form in [
            StictionForm::TwoParameter,
            StictionForm::Kano,
            StictionForm::Choudhury,
        ] {
            let m = held_load_model_in(form);
            let axis = Simulation::new(&m, &Procedure::parse("step 1").unwrap(), opts.clone())
                .unwrap()
                .run()
                .unwrap();
            assert_eq!(axis.len(), n);
            assert!(axis.column("true_vel").unwrap().iter().all(|&v| v == 0.0));
            let alone = valve_alone(&m, &drive);
            let max_diff = |a: &[f64], b: &[f64]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max)
            };
            let d_spool = max_diff(&alone.spool, axis.column("spool_pos").unwrap());
            let d_dp = max_diff(&alone.dp_bar, axis.column("dp").unwrap());
            eprintln!("{form:?} valve: subsystem vs axis: spool {d_spool:.1e}, dp {d_dp:.1e} bar");
            assert!(d_spool < 1e-12 && d_dp < 1e-9, "{form:?}: {d_spool} {d_dp}");
            // And the stiction does act, on the order of its band. He's map
            // lags the command by more than its slip lag fd = 0.01
            // somewhere, Kano's and Choudhury's by more than their moving
            // lag (S − J)/2 = 0.005. Above: He's fs plus the 37 Hz sine's
            // motion in one sample (2.3e-3), times the spool's 4.6 % step
            // overshoot at ζ = 0.7 (a margin, not a bound on its response to
            // any input): 0.0234, as before; Kano's (S + J)/2 = 0.015, the
            // most a stuck Kano valve lags (the command within S back and J
            // on of its anchor), plus both sines' motion in a sample
            // (3.3e-3), times the same: 0.0192. Choudhury's re-anchoring at
            // every turn bounds nothing; its 0.0296 (S + (S − J)/2 = 0.025
            // plus a sample's motion, times the same) checks only that it
            // stays of the band's order on this drive (measured 0.0181).
            let (lo, hi) = match form {
                StictionForm::TwoParameter => (0.01, 0.0234),
                StictionForm::Kano => (0.005, 0.0192),
                StictionForm::Choudhury => (0.005, 0.0296),
                StictionForm::Karnopp => unreachable!("a form on the command"),
            };
            let mut clean = m.clone();
            clean.effects.retain(|e| e.name() != "valve_stiction");
            let lag = max_diff(&alone.spool, &valve_alone(&clean, &drive).spool);
            eprintln!("{form:?} valve: largest spool lag behind the clean valve {lag:.4}");
            assert!(lag > lo && lag < hi, "{form:?}: {lag}");
        }
    }

    /// fs = fd = 0: the `two_parameter` valve subsystem is the clean one,
    /// bit for bit.
    #[test]
    fn two_parameter_valve_subsystem_without_band_is_the_clean_valve() {
        let mut m = held_load_model();
        let clean = {
            let mut c = m.clone();
            c.effects.retain(|e| e.name() != "valve_stiction");
            c
        };
        for e in &mut m.effects {
            if let Effect::ValveStiction {
                static_frac,
                coulomb_frac,
                ..
            } = e
            {
                (*static_frac, *coulomb_frac) = (0.0, 0.0);
            }
        }
        let drive = drive_profile(1000);
        assert_eq!(valve_alone(&m, &drive), valve_alone(&clean, &drive));
    }

    /// A load with the constant torque `load.offset_n_m` = T0 and nothing
    /// else (no Δp, no viscous friction, no load friction).
    fn offset_load(t0: f64) -> Model {
        let mut m = Model::default_with("pressure_rate", &[]).unwrap();
        m.load.inertia_kg_m2 = 2.0;
        m.load.viscous_n_m_s_per_rad = 0.0;
        m.load.offset_n_m = t0;
        m.validate().unwrap();
        m
    }

    /// The load alone under Δp = 0 for 0.5 s at 4 kHz, from `rate0` [deg/s].
    fn free_load(m: &Model, rate0: f64) -> LoadResponse {
        let n = 2001;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
        let dp = vec![0.0; n];
        simulate_load(
            m,
            &LoadRun {
                t_s: &t,
                dp_bar: &dp,
                initial_pos_deg: 0.0,
                initial_rate_deg_s: rate0,
                rate_restart: None,
            },
        )
        .unwrap()
    }

    /// `J·ω̇ = −T0` with no drive: the rate falls (T0 > 0) or rises (T0 <
    /// 0) linearly at T0/J, to 1e-6 relative, and the displacement is its
    /// integral.
    #[test]
    fn inv_offset_torque_accelerates_a_free_load_at_minus_t0_over_j() {
        for t0 in [3.0, -3.0] {
            let m = offset_load(t0);
            let r = free_load(&m, 100.0);
            let acc_deg_s2 = -t0 / m.load.inertia_kg_m2 / DEG;
            let t_end = 0.5;
            let want_rate = 100.0 + acc_deg_s2 * t_end;
            let want_pos = 100.0 * t_end + 0.5 * acc_deg_s2 * t_end * t_end;
            let (rate, pos) = (r.rate_deg_s[2000], r.pos_deg[2000]);
            assert!(
                ((rate - want_rate) / want_rate).abs() < 1e-6,
                "T0 = {t0}: rate {rate}, want {want_rate}"
            );
            assert!(
                ((pos - want_pos) / want_pos).abs() < 1e-6,
                "T0 = {t0}: pos {pos}, want {want_pos}"
            );
        }
    }

    /// A free load coasting against pure Coulomb friction (Tc = Ts = 20
    /// N·m, no viscous term, Δp = 0) stops where the sliding law says:
    /// after `t* = J·ω0/Tc` (mid-step here), at `θ* = J·ω0²/(2·Tc)`, and
    /// stays there. With the stop located inside the step (as the whole
    /// axis locates it) RK4 is exact on the constant deceleration, so the
    /// rest position holds to 1e-9 deg; an unlocated stop lets the friction
    /// run on to the end of its step and ends up to `Tc/(2J)·h²` short
    /// (1e-5 deg here), and at a reversal it pushes the wrong way for the
    /// rest of the step (before the location, a load with friction scored
    /// 0.0139 against its own simulation's 0.0018 on the two-effect case).
    #[test]
    fn val_coulomb_stop_of_a_coasting_load_is_located_inside_the_step() {
        let mut m = offset_load(0.0);
        m.add_effect("load_friction").unwrap();
        for e in &mut m.effects {
            if let Effect::LoadFriction {
                coulomb_n_m,
                static_n_m,
                viscous_n_m_s_per_rad,
                ..
            } = e
            {
                (*coulomb_n_m, *static_n_m, *viscous_n_m_s_per_rad) = (20.0, 20.0, 0.0);
            }
        }
        m.validate().unwrap();
        let w0 = 100.0 * DEG;
        let (j, tc) = (m.load.inertia_kg_m2, 20.0);
        let t_stop = j * w0 / tc;
        // The stop falls between samples (not on a step boundary).
        assert!((t_stop * 4000.0).fract() > 0.05, "{t_stop}");
        let r = free_load(&m, 100.0);
        let want_deg = j * w0 * w0 / (2.0 * tc) / DEG;
        let k_stop = (t_stop * 4000.0).ceil() as usize;
        for k in k_stop..r.pos_deg.len() {
            assert_eq!(r.rate_deg_s[k], 0.0, "sample {k} moves");
            assert!(
                (r.pos_deg[k] - want_deg).abs() < 1e-9,
                "sample {k}: {} deg, want {want_deg}",
                r.pos_deg[k]
            );
        }
        // Before the stop, the rate falls at Tc/J.
        let k = k_stop - 10;
        let want_rate = (w0 - tc / j * k as f64 / 4000.0) / DEG;
        assert!(
            (r.rate_deg_s[k] - want_rate).abs() < 1e-9,
            "{}",
            r.rate_deg_s[k]
        );
    }

    /// A body at rest stays stuck under a constant torque T0 when the
    /// breakaway level is at least |T0|, in the load subsystem and in the
    /// whole axis (drive 0, so Δp stays 0 while the load does not move);
    /// and breaks away when it is below.
    #[test]
    fn inv_offset_torque_below_breakaway_leaves_a_body_at_rest() {
        let with_friction = |t0: f64, stat: f64| {
            let mut m = offset_load(t0);
            m.add_effect("load_friction").unwrap();
            for e in &mut m.effects {
                if let Effect::LoadFriction {
                    coulomb_n_m,
                    static_n_m,
                    ..
                } = e
                {
                    (*coulomb_n_m, *static_n_m) = (0.5 * stat, stat);
                }
            }
            m.validate().unwrap();
            m
        };
        for t0 in [5.0, -5.0] {
            let stuck = with_friction(t0, t0.abs());
            let r = free_load(&stuck, 0.0);
            assert!(r.rate_deg_s.iter().all(|&v| v == 0.0), "T0 = {t0}");
            assert!(r.pos_deg.iter().all(|&v| v == 0.0), "T0 = {t0}");
            let n = 2000;
            let opts = RunOptions {
                duration_s: Some((n - 1) as f64 / 4000.0),
                open_loop_drive_profile_v: Some(vec![0.0; n]),
                ..Default::default()
            };
            let axis = Simulation::new(&stuck, &Procedure::parse("step 1").unwrap(), opts.clone())
                .unwrap()
                .run()
                .unwrap();
            assert!(
                axis.column("true_vel").unwrap().iter().all(|&v| v == 0.0),
                "T0 = {t0}: the whole axis moved"
            );
            // Below |T0| it breaks away, in the direction of −T0.
            let slips = with_friction(t0, 0.8 * t0.abs());
            let r = free_load(&slips, 0.0);
            assert!(
                r.rate_deg_s[2000] * t0 < 0.0,
                "T0 = {t0}: {}",
                r.rate_deg_s[2000]
            );
            let axis = Simulation::new(&slips, &Procedure::parse("step 1").unwrap(), opts)
                .unwrap()
                .run()
                .unwrap();
            let v = axis.column("true_vel").unwrap();
            assert!(v[n - 1] * t0 < 0.0, "T0 = {t0}: whole axis {}", v[n - 1]);
        }
    }

    /// The spool restart inverts the flow balance: the whole axis with the
    /// catalogue's Karnopp stiction on a 1 Hz, 5° sine, noise-free, its
    /// true Δp and rate fed to the valve subsystem restarted every 50 ms
    /// (200 samples). At each restart the subsystem's spool is the axis'
    /// spool to 2e-3 of the stroke (a seventh of the stick band 0.014;
    /// measured 6.4e-4: the slope of Δp fitted over ±1 ms against its
    /// instant value). With the breakaway 3 % high, the free-running spool
    /// misses a slip and is off by most of a jump (fs − fd = 0.007;
    /// measured 6.6e-3) at some restart; restarted, it is put back within
    /// the same 2e-3.
    #[test]
    fn val_spool_restart_puts_the_spool_where_the_flow_says() {
        let mut m =
            Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
                .unwrap();
        m.sensors.dp_noise_bar = 0.0;
        m.sensors.pos_noise_deg = 0.0;
        let p = Procedure::parse("sine 1 5").unwrap();
        let opts = RunOptions {
            duration_s: Some(1.0),
            ..Default::default()
        };
        let tr = Simulation::new(&m, &p, opts).unwrap().run().unwrap();
        let c = |name: &str| tr.column(name).unwrap();
        let worst = |model: &Model, spool_restart: SpoolRestart| -> f64 {
            let v = simulate_valve(
                model,
                &ValveRun {
                    t_s: c("t"),
                    drive_v: c("drive"),
                    rate_deg_s: c("true_vel"),
                    initial_dp_bar: c("true_dp")[0],
                    dp_restart: Some((c("true_dp"), 200)),
                    spool_restart,
                },
            )
            .unwrap();
            (200..v.spool.len())
                .step_by(200)
                .map(|k| (v.spool[k] - c("spool_pos")[k]).abs())
                .fold(0.0, f64::max)
        };
        let path = "effects.valve_stiction.static_frac";
        let high = m
            .with_params(&[(path, 1.03 * m.param(path).unwrap())])
            .unwrap();
        let (own, high_with, high_without) = (
            worst(&m, SpoolRestart::AtRestarts),
            worst(&high, SpoolRestart::AtRestarts),
            worst(&high, SpoolRestart::Off),
        );
        eprintln!(
            "spool at the restarts: {own:.2e}; breakaway 3 % high: {high_with:.2e} restarted, {high_without:.2e} free"
        );
        assert!(own < 2e-3, "{own}");
        assert!(high_with < 2e-3, "{high_with}");
        assert!(high_without > 5e-3, "{high_without}");
    }

    /// The flow law inverted: every spool position of the stroke comes
    /// back from its flow to 1e-12 at several load pressures (up to within
    /// 0.1 % of supply, where the orifice's drop is laminar), with and
    /// without the orifice law, and a flow beyond the open valve's gives
    /// the stop.
    #[test]
    fn inv_spool_for_flow_inverts_the_flow_law() {
        for effects in [&["orifice_nonlinearity"][..], &[]] {
            let m = Model::default_with("pressure_rate", effects).unwrap();
            spool_for_flow_inverts(&Plant::from_model(&m).valve);
        }
    }

    fn spool_for_flow_inverts(valve: &crate::valve::ServoValve) {
        let ps_bar = valve.ps / BAR;
        for pl_bar in [
            -0.999 * ps_bar,
            -150.0,
            -20.0,
            0.0,
            35.0,
            150.0,
            0.999 * ps_bar,
        ] {
            let pl = pl_bar * BAR;
            for i in -20..=20 {
                let x = i as f64 / 20.0;
                let back = valve.spool_for_flow(valve.flow(x, pl), pl);
                assert!((back - x).abs() < 1e-12, "x {x} at {pl_bar} bar: {back}");
            }
            assert_eq!(
                valve.spool_for_flow(2.0 * valve.flow(1.0, pl).abs() + 1.0, pl),
                1.0
            );
            assert_eq!(
                valve.spool_for_flow(-2.0 * valve.flow(-1.0, pl).abs() - 1.0, pl),
                -1.0
            );
        }
        assert_eq!(valve.spool_for_flow(f64::NAN, 0.0), 0.0);
    }

    /// Multiple shooting: at every restart sample the output equals the
    /// measurement it restarts from (the valve's Δp without a transducer
    /// lag, the load's rate), whatever the free run had drifted to; a
    /// restart series of the wrong length is refused, naming it.
    #[test]
    fn restarts_put_the_output_back_on_the_measurement() {
        let m = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
        let n = 400;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
        let drive: Vec<f64> = t
            .iter()
            .map(|t| 0.5 * (2.0 * PI * 20.0 * t).sin())
            .collect();
        let zero = vec![0.0; n];
        // A "measured" Δp and rate unrelated to the drive, so a free run
        // would not follow them.
        let meas: Vec<f64> = t
            .iter()
            .map(|t| 50.0 * (2.0 * PI * 7.0 * t).cos())
            .collect();
        let v = simulate_valve(
            &m,
            &ValveRun {
                t_s: &t,
                drive_v: &drive,
                rate_deg_s: &zero,
                initial_dp_bar: 0.0,
                dp_restart: Some((&meas, 40)),
                spool_restart: SpoolRestart::Off,
            },
        )
        .unwrap();
        let l = simulate_load(
            &m,
            &LoadRun {
                t_s: &t,
                dp_bar: &zero,
                initial_pos_deg: 0.0,
                initial_rate_deg_s: 0.0,
                rate_restart: Some((&meas, 40)),
            },
        )
        .unwrap();
        for k in (40..n).step_by(40) {
            assert!(
                (v.dp_bar[k] - meas[k]).abs() < 1e-9,
                "valve {k}: {}",
                v.dp_bar[k]
            );
            assert!(
                (l.rate_deg_s[k] - meas[k]).abs() < 1e-9,
                "load {k}: {}",
                l.rate_deg_s[k]
            );
        }
        // Between restarts the free run departs from the measurement.
        assert!((v.dp_bar[39] - meas[39]).abs() > 1.0, "{}", v.dp_bar[39]);
        let err = simulate_valve(
            &m,
            &ValveRun {
                t_s: &t,
                drive_v: &drive,
                rate_deg_s: &zero,
                initial_dp_bar: 0.0,
                dp_restart: Some((&meas[..10], 40)),
                spool_restart: SpoolRestart::Off,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("restart Δp has 10 samples"), "{err}");
    }

    /// `simulate_valve_while` hands over every sample in order, exactly
    /// what `simulate_valve` returns, and stops at the first refusal: a
    /// scan that stops a model mid-run has seen its true outputs.
    #[test]
    fn a_valve_run_stopped_by_its_caller_hands_over_the_samples_of_the_whole_run() {
        let m = Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"])
            .unwrap();
        let n = 800;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
        let drive: Vec<f64> = t.iter().map(|t| 0.4 * (2.0 * PI * 9.0 * t).sin()).collect();
        let rate: Vec<f64> = t.iter().map(|t| 5.0 * (2.0 * PI * 9.0 * t).cos()).collect();
        let meas: Vec<f64> = t
            .iter()
            .map(|t| 20.0 * (2.0 * PI * 9.0 * t).sin())
            .collect();
        let run = ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &rate,
            initial_dp_bar: 0.0,
            dp_restart: Some((&meas, 10)),
            spool_restart: SpoolRestart::AtRestarts,
        };
        let whole = simulate_valve(&m, &run).unwrap();
        let mut seen = Vec::new();
        let all = simulate_valve_while(&m, &run, &mut |k, dp| {
            assert_eq!(k, seen.len(), "samples in order");
            seen.push(dp);
            true
        })
        .unwrap()
        .expect("never stopped");
        assert_eq!(all.dp_bar, whole.dp_bar);
        assert_eq!(seen, whole.dp_bar);
        let stop_at = 333;
        let mut calls = 0;
        let stopped = simulate_valve_while(&m, &run, &mut |k, dp| {
            assert_eq!(dp.to_bits(), whole.dp_bar[k].to_bits(), "sample {k}");
            calls += 1;
            k < stop_at
        })
        .unwrap();
        assert!(stopped.is_none());
        assert_eq!(calls, stop_at + 1, "nothing is simulated past the refusal");
    }

    /// Two models simulated side by side give, each, what it gives alone,
    /// bit for bit: the karnopp spool (events located inside steps), the
    /// three forms on the command, delays that split the period
    /// differently (steps paired across unlike lists), a model without
    /// stiction, an invalid model (its error, the other lane unharmed),
    /// both restarts; one lane stopped by its caller leaves the other to
    /// run on, and is handed exactly the samples it would be alone.
    #[test]
    fn two_valve_runs_side_by_side_are_each_the_run_alone() {
        let karnopp = |stat: f64, coul: f64| {
            Model::default_with(
                "pressure_rate",
                &[
                    "orifice_nonlinearity",
                    "valve_stiction",
                    "pressure_sensor_lag",
                ],
            )
            .unwrap()
            .with_params(&[
                ("effects.valve_stiction.static_frac", stat),
                ("effects.valve_stiction.coulomb_frac", coul),
            ])
            .unwrap()
        };
        let delayed = |form: StictionForm, delay_s: f64| {
            let mut m = held_load_model_in(form);
            for e in &mut m.effects {
                if let Effect::TransportDelay { delay_s: d } = e {
                    *d = delay_s;
                }
            }
            m
        };
        let mut invalid = karnopp(0.01, 0.006);
        invalid.valve.natural_freq_hz = -1.0;
        assert!(invalid.validate().is_err());
        let models = [
            karnopp(0.01, 0.006),
            karnopp(0.02, 0.004),
            Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap(),
            delayed(StictionForm::TwoParameter, 0.3e-3),
            delayed(StictionForm::Kano, 0.8e-3),
            delayed(StictionForm::Choudhury, 0.0),
            invalid,
        ];
        let n = 1200;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
        let drive = drive_profile(n);
        let rate: Vec<f64> = t.iter().map(|t| 5.0 * (2.0 * PI * 2.0 * t).cos()).collect();
        let meas: Vec<f64> = t
            .iter()
            .map(|t| 20.0 * (2.0 * PI * 2.0 * t).sin())
            .collect();
        for spool_restart in [SpoolRestart::Off, SpoolRestart::AtRestarts] {
            let run = ValveRun {
                t_s: &t,
                drive_v: &drive,
                rate_deg_s: &rate,
                initial_dp_bar: 0.0,
                dp_restart: Some((&meas, 20)),
                spool_restart,
            };
            let alone: Vec<_> = models.iter().map(|m| simulate_valve(m, &run)).collect();
            assert!(alone[..6].iter().all(Result::is_ok));
            for (a, ma) in models.iter().enumerate() {
                for (b, mb) in models.iter().enumerate() {
                    let [ra, rb] = simulate_valve_pair_while(
                        [ma, mb],
                        &run,
                        [&mut |_, _| true, &mut |_, _| true],
                    );
                    assert_eq!(ra.map(Option::unwrap), alone[a], "{a} beside {b}");
                    assert_eq!(rb.map(Option::unwrap), alone[b], "{b} beside {a}");
                }
            }
            // Lane 0 stopped at sample 333; lane 1 runs on alone.
            let whole = [alone[0].clone().unwrap(), alone[4].clone().unwrap()];
            let (mut seen0, mut seen1) = (Vec::new(), Vec::new());
            let [r0, r1] = simulate_valve_pair_while(
                [&models[0], &models[4]],
                &run,
                [
                    &mut |k, dp: f64| {
                        seen0.push((k, dp.to_bits()));
                        k < 333
                    },
                    &mut |k, dp: f64| {
                        seen1.push((k, dp.to_bits()));
                        true
                    },
                ],
            );
            assert_eq!(r0.unwrap(), None);
            assert_eq!(r1.unwrap().as_ref(), Some(&whole[1]));
            let bits = |w: &ValveResponse, m: usize| -> Vec<(usize, u64)> {
                w.dp_bar[..m]
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k, v.to_bits()))
                    .collect()
            };
            assert_eq!(seen0, bits(&whole[0], 334));
            assert_eq!(seen1, bits(&whole[1], n));
        }
        // A motor of a hundred times the displacement takes more flow than
        // the valve passes at any drop: its load pressure runs out of the
        // envelope mid-run (no restart pulls it back), the same error as
        // alone, and the model beside it runs on to its own end.
        let mut huge = models[0].clone();
        huge.actuator.dm_m3_per_rad *= 100.0;
        let free_run = ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &rate,
            initial_dp_bar: 0.0,
            dp_restart: None,
            spool_restart: SpoolRestart::Off,
        };
        let err = simulate_valve(&huge, &free_run).unwrap_err();
        let PlantError::Diverged { t_s, .. } = err else {
            panic!("{err}");
        };
        assert!(t_s > 0.0 && t_s < t[n - 1], "{t_s}");
        let other = simulate_valve(&models[3], &free_run).unwrap();
        for pair in [[&huge, &models[3]], [&models[3], &huge]] {
            let both =
                simulate_valve_pair_while(pair, &free_run, [&mut |_, _| true, &mut |_, _| true]);
            let (e, o) = if std::ptr::eq(pair[0], &huge) {
                (&both[0], &both[1])
            } else {
                (&both[1], &both[0])
            };
            assert_eq!(e.as_ref().unwrap_err(), &err);
            assert_eq!(o.as_ref().unwrap().as_ref(), Some(&other));
        }
    }
}
