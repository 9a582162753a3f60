//! The servo valve and actuator pressure in free run (drive and measured
//! rate in, Δp out), alone or two models side by side.

use super::rk4::{Rhs, rk4, rk4_lanes};
use super::*;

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
