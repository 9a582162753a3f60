//! The integration of the continuous plant over one controller period:
//! the delayed drive, the spool command, the RK4 steps with their
//! stick-slip events located, and the split step with external mechanics.

use super::Simulation;
use super::state::{P_MEAS, PL, State, TH_M, TH_T, W_M, W_T, X, XD, axpy};
use crate::friction::StickSlip;

/// A zero-order-held signal delayed by `delay_periods = n + f` sample
/// periods (`0 ≤ f < 1`) changes once inside each period, at fraction `f`:
/// the parts of the period as (samples back, fraction of the period).
#[inline]
pub(crate) fn delay_segments(delay_periods: f64) -> [(f64, f64); 2] {
    let n = delay_periods.floor();
    let f = delay_periods - n;
    [(n + 1.0, f), (n, 1.0 - f)]
}

impl Simulation {
    /// Integrate the plant over one controller period. The valve sees the
    /// controller's zero-order-held drive `delay` later; with a delay of
    /// `n + f` periods (`0 ≤ f < 1`) that drive changes once inside the
    /// period, at fraction `f`, so the period is split there and each part
    /// integrated with its own drive: a delay that is not a whole number of
    /// samples is exact, not rounded to the physics step.
    #[inline]
    pub(super) fn integrate_period(&mut self) {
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
    pub(super) fn valve_command(&self, drive_v: f64) -> f64 {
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
}
