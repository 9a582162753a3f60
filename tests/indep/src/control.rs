//! The digital side, once per controller sample: command limiter, rate
//! estimate, the `pressure_rate` compensators, dither and drive saturation.
//!
//! Per sample `k` at `t_k = k/fs`, from the measured displacement `θ` [deg]
//! and differential pressure `p` [bar]:
//! - rate: `v = LP(fs·(θ_k − θ_{k−1}))` (0 at k = 0), LP the 2nd-order
//!   Butterworth low-pass by the bilinear transform pre-warped at its
//!   cut-off, in direct form I;
//! - pressure demand: `p_d = kr·(kp·(θ_c − θ) − v)` [bar];
//! - drive: `clamp(kpp·(p_d − p) + A_d·sin(2π·f_d·t_k), ±V_lim)` [V],
//!   held over `[t_k, t_{k+1})`.

use std::f64::consts::{PI, SQRT_2};

use crate::axis::Axis;
use crate::demand::DemandSample;

/// A 2nd-order Butterworth low-pass, direct form I.
#[derive(Debug, Clone)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
    x1: f64,
    x2: f64,
    y1: f64,
    y2: f64,
}

impl Butterworth2 {
    pub fn new(fc_hz: f64, fs_hz: f64) -> Self {
        // Pre-warped analogue cut-off, then s = (z − 1)/(z + 1) scaled by it.
        let k = (PI * fc_hz / fs_hz).tan();
        let k2 = k * k;
        let d = 1.0 + SQRT_2 * k + k2;
        Self {
            b: [k2 / d, 2.0 * k2 / d, k2 / d],
            a: [2.0 * (k2 - 1.0) / d, (1.0 - SQRT_2 * k + k2) / d],
            x1: 0.0,
            x2: 0.0,
            y1: 0.0,
            y2: 0.0,
        }
    }

    pub fn filter(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x1 + self.b[2] * self.x2
            - self.a[0] * self.y1
            - self.a[1] * self.y2;
        self.x2 = self.x1;
        self.x1 = x;
        self.y2 = self.y1;
        self.y1 = y;
        y
    }
}

/// What the controller decided in one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOut {
    pub vel_deg_s: f64,
    pub dp_demand_bar: f64,
    pub drive_v: f64,
}

/// The `pressure_rate` controller.
#[derive(Debug, Clone)]
pub struct Controller {
    fs: f64,
    kp: f64,
    kr: f64,
    kpp: f64,
    lim: f64,
    wd: f64,
    ad: f64,
    prev_pos: Option<f64>,
    lp: Butterworth2,
}

impl Controller {
    pub fn new(a: &Axis) -> Self {
        Self {
            fs: a.sample_rate_hz,
            kp: a.kp_per_s,
            kr: a.kr_bar_per_deg_s,
            kpp: a.kpp_v_per_bar,
            lim: a.drive_limit_v,
            wd: 2.0 * PI * a.dither_freq_hz,
            ad: a.dither_amp_v,
            prev_pos: None,
            lp: Butterworth2::new(a.rate_filter_hz, a.sample_rate_hz),
        }
    }

    pub fn sample(&mut self, t_s: f64, cmd_pos_deg: f64, pos_deg: f64, dp_bar: f64) -> ControlOut {
        let diff = self.prev_pos.map_or(0.0, |p| (pos_deg - p) * self.fs);
        self.prev_pos = Some(pos_deg);
        let v = self.lp.filter(diff);
        let pd = self.kr * (self.kp * (cmd_pos_deg - pos_deg) - v);
        let drive = self.kpp * (pd - dp_bar) + self.ad * (self.wd * t_s).sin();
        ControlOut {
            vel_deg_s: v,
            dp_demand_bar: pd,
            drive_v: drive.clamp(-self.lim, self.lim),
        }
    }
}

/// The command limiter: the command chases the demand with the demand's
/// velocity plus a correction that follows the discrete braking curve
/// `σ(e) = sgn(e)·(√((a·τ)² + 2a|e|) − a·τ)` (`a` 80 % of the acceleration
/// limit, `τ` four samples: the correction is `e/τ` near the target and
/// `√(2a|e|)` far from it), clipped to the velocity limit; the command's
/// acceleration is the velocity change asked for, clipped to the limit, and
/// its displacement the trapezoidal integral of its velocity.
///
/// WARNING: no look-ahead: a demand beyond the envelope is followed late,
/// and a reversing demand can be overshot by up to the braking distance.
#[derive(Debug, Clone)]
pub struct Limiter {
    dt: f64,
    p_lim: f64,
    v_lim: f64,
    a_lim: f64,
    pos: f64,
    vel: f64,
}

impl Limiter {
    pub fn new(a: &Axis) -> Self {
        Self {
            dt: 1.0 / a.sample_rate_hz,
            p_lim: a.pos_limit_deg,
            v_lim: a.vel_limit_deg_s,
            a_lim: a.acc_limit_deg_s2,
            pos: 0.0,
            vel: 0.0,
        }
    }

    pub fn update(&mut self, d: DemandSample) -> DemandSample {
        let target = d.pos_deg.clamp(-self.p_lim, self.p_lim);
        let e = target - self.pos;
        let ab = 0.8 * self.a_lim;
        let at = ab * 4.0 * self.dt;
        let corr = e.signum() * ((at * at + 2.0 * ab * e.abs()).sqrt() - at);
        let v_want = (d.vel_deg_s + corr).clamp(-self.v_lim, self.v_lim);
        let acc = ((v_want - self.vel) / self.dt).clamp(-self.a_lim, self.a_lim);
        let v_new = self.vel + acc * self.dt;
        let mut p_new = self.pos + 0.5 * (self.vel + v_new) * self.dt;
        let mut v_out = v_new;
        if p_new.abs() > self.p_lim {
            p_new = p_new.clamp(-self.p_lim, self.p_lim);
            v_out = 0.0;
        }
        self.pos = p_new;
        self.vel = v_out;
        DemandSample {
            pos_deg: p_new,
            vel_deg_s: v_out,
            acc_deg_s2: acc,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filter has unit DC gain and −3 dB at its cut-off.
    #[test]
    fn butterworth_gain() {
        let gain = |f: f64| {
            let mut lp = Butterworth2::new(230.0, 4000.0);
            let n = 40_000;
            let mut peak: f64 = 0.0;
            for k in 0..n {
                let y = lp.filter((2.0 * PI * f * k as f64 / 4000.0).sin());
                if k > n / 2 {
                    peak = peak.max(y.abs());
                }
            }
            peak
        };
        assert!((gain(0.5) - 1.0).abs() < 1e-3);
        assert!((gain(230.0) - SQRT_2 / 2.0).abs() < 2e-3, "{}", gain(230.0));
    }

    /// A 20° step: the command never leaves the envelope and arrives
    /// without overshoot.
    #[test]
    fn limiter_keeps_the_envelope() {
        let a = Axis::nominal();
        let mut l = Limiter::new(&a);
        let mut peak: f64 = 0.0;
        let mut last = DemandSample::default();
        for _ in 0..4000 {
            last = l.update(DemandSample {
                pos_deg: 20.0,
                ..Default::default()
            });
            assert!(last.vel_deg_s.abs() <= a.vel_limit_deg_s + 1e-9);
            assert!(last.acc_deg_s2.abs() <= a.acc_limit_deg_s2 + 1e-9);
            peak = peak.max(last.pos_deg);
        }
        assert!(peak <= 20.0 + 1e-6, "{peak}");
        assert!((last.pos_deg - 20.0).abs() < 1e-9);
    }
}
