//! The actuator and load in free run (Δp in, displacement and rate out).

use super::rk4::rk4;
use super::*;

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
    check_restart("load subsystem", "rate", run.rate_restart, t.len())?;
    let plant = Plant::from_model(model);
    let steps = (period / model.stable_step_s()).ceil().max(1.0) as usize;
    let mut body = LoadBody::at(&plant, run, period, steps);
    let n = t.len();
    let mut out = LoadResponse {
        pos_deg: Vec::with_capacity(n),
        rate_deg_s: Vec::with_capacity(n),
    };
    for (k, &t_k) in t.iter().enumerate() {
        if let Some((w, every)) = run.rate_restart
            && k > 0
            && k % every == 0
            && w[k].is_finite()
        {
            body.restart_rate(w[k] * DEG);
        }
        out.pos_deg.push(body.s[2] / DEG);
        out.rate_deg_s.push(body.s[3] / DEG);
        if !body.s.iter().all(|v| v.is_finite()) || body.s[1].abs() > 2000.0 {
            return Err(PlantError::Diverged {
                t_s: t_k,
                state: "actuator_rate",
                value: body.s[1],
                why: "the load subsystem left the physical envelope",
            });
        }
        if k + 1 == n {
            break;
        }
        for j in 0..steps {
            body.step(k, j);
        }
    }
    Ok(out)
}

/// The actuator and load as [`simulate_load`] carries them from step to
/// step: the state (θm, ωm, θt, ωt), the load's stick/slip state and what
/// every step reads.
struct LoadBody<'a> {
    load: &'a crate::Load,
    act: &'a crate::Actuator,
    inv_jm: f64,
    dp_bar: &'a [f64],
    period: f64,
    steps: usize,
    h: f64,
    s: [f64; 4],
    slip: StickSlip,
}

impl<'a> LoadBody<'a> {
    /// At the run's initial displacement and rate: stuck when at rest.
    fn at(plant: &'a Plant, run: &LoadRun<'a>, period: f64, steps: usize) -> Self {
        let (p0, w0) = (run.initial_pos_deg * DEG, run.initial_rate_deg_s * DEG);
        let slip = if w0 == 0.0 {
            StickSlip::at_rest()
        } else {
            StickSlip {
                stuck: false,
                dir: w0.signum(),
            }
        };
        Self {
            load: &plant.load,
            act: &plant.actuator,
            inv_jm: 1.0 / plant.load.jm,
            dp_bar: run.dp_bar,
            period,
            steps,
            h: period / steps as f64,
            s: [p0, w0, p0, w0],
            slip,
        }
    }

    /// A multiple-shooting restart: both sides' rates shifted so that the
    /// table's is the measured `w` [rad/s]; a stuck body the shift moves
    /// is released.
    fn restart_rate(&mut self, w: f64) {
        let shift = w - self.s[3];
        self.s[1] += shift;
        self.s[3] += shift;
        if self.slip.stuck && self.s[1] != 0.0 {
            self.slip = StickSlip {
                stuck: false,
                dir: self.s[1].signum(),
            };
        }
    }

    /// The load pressure [Pa] a share `a` of the way from sample `k` to the
    /// next, interpolated linearly.
    fn pl(&self, k: usize, a: f64) -> f64 {
        let k1 = (k + 1).min(self.dp_bar.len() - 1);
        (self.dp_bar[k] + a * (self.dp_bar[k1] - self.dp_bar[k])) * BAR
    }

    /// The resonance's spring torque at `y` (0 for a rigid load).
    fn spring(&self, y: &[f64; 4]) -> f64 {
        self.load
            .resonance
            .map_or(0.0, |r| r.torque(y[0], y[1], y[2], y[3]))
    }

    /// The torque on the actuator side before friction at `y`, a share
    /// `a` of sample `k`'s period done.
    fn applied(&self, k: usize, a: f64, y: &[f64; 4]) -> f64 {
        self.act.torque(self.pl(k, a)) - self.load.offset - self.spring(y)
    }

    /// The state's derivative `tau` into a step that starts a share `th0`
    /// of sample `k`'s period done, the stick/slip state `sp` held.
    #[inline(always)]
    fn rhs(&self, k: usize, th0: f64, sp: StickSlip, tau: f64, y: &[f64; 4]) -> [f64; 4] {
        let load = self.load;
        let torque_h = self.act.torque(self.pl(k, th0 + tau / self.period));
        let ts = self.spring(y);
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
            (y[1], tq * self.inv_jm)
        } else {
            (0.0, 0.0)
        };
        if load.resonance.is_some() {
            [dth_m, dw_m, dth_t, dw_t]
        } else {
            [dth_m, dw_m, dth_m, dw_m]
        }
    }

    /// Step `j` of sample `k`, its stick/slip event located inside it as in
    /// the whole-axis simulation (`Simulation::rk4_located`, up to two
    /// events per step), so the load follows the same trajectory for the
    /// same Δp: an unlocated event sticks the load up to a step late, an
    /// error that a fit absorbs into the other parameters.
    fn step(&mut self, k: usize, j: usize) {
        let friction = self.load.friction.is_some();
        let mut theta = j as f64 / self.steps as f64; // fraction of the period done
        let (mut left, mut depth) = (self.h, 2u8);
        loop {
            if friction {
                let applied = self.applied(k, theta, &self.s);
                self.slip
                    .begin_step(self.s[1], applied, self.load.breakaway());
            }
            let (sp, th0, s) = (self.slip, theta, self.s);
            let f = |tau: f64, y: &[f64; 4]| -> [f64; 4] { self.rhs(k, th0, sp, tau, y) };
            let mut next = rk4(&s, 0.0, left, &f);
            let mut step = left;
            let crossing = friction && !sp.stuck && s[1] * sp.dir > 0.0 && next[1] * sp.dir <= 0.0;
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
            if friction {
                let applied = self.applied(k, th0 + step / self.period, &next);
                self.slip
                    .end_step(&mut next[1], applied, self.load.breakaway());
                if self.load.resonance.is_none() {
                    next[3] = next[1];
                }
            }
            self.s = next;
            theta += step / self.period;
            if !located {
                break;
            }
            left -= step;
            depth -= 1;
        }
    }
}
