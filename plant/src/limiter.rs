//! Command limiter (seed 2.1, Fig. 1): turns the demand into a command that
//! never leaves the axis' displacement, velocity and acceleration envelope.
//!
//! Per controller period `dt` the command acceleration is piecewise constant,
//! so command velocity is its exact integral and command displacement the
//! exact (trapezoidal) integral of the velocity: the three are consistent.
//! The command aims at the demand with the demand's own velocity as
//! feed-forward, plus a correction that follows the braking curve
//! `sqrt(2·a·|e|)` far from the target and removes half the remaining error
//! per period near it, so a step arrives without overshoot.
//!
//! WARNING: the limiter is time-optimal only in the braking phase; it does not
//! look ahead at a demand that will turn, so a demand faster than the envelope
//! is followed with a lag, as on a real table.

use crate::model::LimiterParams;
use crate::procedure::Demand;

/// Braking uses this share of the acceleration limit, so the discrete braking
/// curve never asks for more than the limit.
const BRAKE_SHARE: f64 = 0.95;

/// State of the limiter: the last command.
#[derive(Debug, Clone)]
pub struct CommandLimiter {
    pos_limit_deg: f64,
    vel_limit_deg_s: f64,
    acc_limit_deg_s2: f64,
    dt_s: f64,
    cmd: Demand,
}

impl CommandLimiter {
    /// A limiter at rest at displacement 0, stepped every `dt_s`.
    pub fn new(p: &LimiterParams, dt_s: f64) -> Self {
        Self {
            pos_limit_deg: p.pos_limit_deg,
            vel_limit_deg_s: p.vel_limit_deg_s,
            acc_limit_deg_s2: p.acc_limit_deg_s2,
            dt_s,
            cmd: Demand::default(),
        }
    }

    /// The command for this period, given the demand of this period.
    pub fn update(&mut self, d: Demand) -> Demand {
        let dt = self.dt_s;
        let a_max = self.acc_limit_deg_s2;
        let v_max = self.vel_limit_deg_s;
        let inside = d.pos_deg.abs() <= self.pos_limit_deg;
        let target = d.pos_deg.clamp(-self.pos_limit_deg, self.pos_limit_deg);
        let v_ref = if inside {
            d.vel_deg_s.clamp(-v_max, v_max)
        } else {
            0.0
        };
        let Demand {
            pos_deg: p,
            vel_deg_s: v,
            ..
        } = self.cmd;
        // Error against where the command would be with its present velocity.
        let e = target - (p + 0.5 * (v + v_ref) * dt);
        let corr = e.signum() * (e.abs() / dt).min((2.0 * BRAKE_SHARE * a_max * e.abs()).sqrt());
        let v_des = (v_ref + corr).clamp(-v_max, v_max);
        let a = ((v_des - v) / dt).clamp(-a_max, a_max);
        let v_new = v + a * dt;
        let p_new = p + 0.5 * (v + v_new) * dt;
        self.cmd = Demand {
            pos_deg: p_new,
            vel_deg_s: v_new,
            acc_deg_s2: a,
        };
        self.cmd
    }
}
