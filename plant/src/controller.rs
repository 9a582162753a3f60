//! The digital motion controller (seed Fig. 1, 25, 30, 34, 37), sampled at
//! its own rate. It works in the log's units: displacement [deg], rate
//! [deg/s], differential pressure [bar], drive [V].
//!
//! Per sample: rate estimate from the measured displacement (difference,
//! then a 2nd-order Butterworth low-pass), the structure's compensators,
//! an optional notch, dither, and drive saturation.

use std::f64::consts::PI;

use crate::model::{ControllerParams, Structure};

/// A direct-form-II-transposed biquad.
#[derive(Debug, Clone, Copy)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// 2nd-order Butterworth low-pass at `fc_hz`, sampled at `fs_hz`
    /// (bilinear transform with pre-warping).
    pub fn lowpass(fc_hz: f64, fs_hz: f64) -> Self {
        let k = (PI * fc_hz / fs_hz).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            z: [0.0; 2],
        }
    }

    /// Notch at `f0_hz` with −3 dB width `bw_hz`, sampled at `fs_hz`.
    pub fn notch(f0_hz: f64, bw_hz: f64, fs_hz: f64) -> Self {
        let w0 = 2.0 * PI * f0_hz / fs_hz;
        let q = f0_hz / bw_hz;
        let alpha = w0.sin() / (2.0 * q);
        let c = w0.cos();
        let a0 = 1.0 + alpha;
        Self {
            b: [1.0 / a0, -2.0 * c / a0, 1.0 / a0],
            a: [-2.0 * c / a0, (1.0 - alpha) / a0],
            z: [0.0; 2],
        }
    }

    /// Filter one sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// What the controller saw and decided in one sample.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControlOutput {
    /// Estimated rate [deg/s].
    pub vel_deg_s: f64,
    /// Pressure demand [bar] (NaN-free; 0 for the displacement structure).
    pub dp_demand_bar: f64,
    /// Drive to the servo amplifier, dither included, saturated [V].
    pub drive_v: f64,
}

/// The loop the controller closes in one sample.
#[derive(Debug, Clone, Copy)]
pub enum Mode {
    /// Normal closed-loop tracking of the command.
    Track,
    /// Outer loops open; the pressure demand is given [bar] (seed Fig. 2).
    PressureOnly { dp_demand_bar: f64 },
}

/// Controller state.
#[derive(Debug, Clone)]
pub struct Controller {
    structure: Structure,
    dt_s: f64,
    drive_limit_v: f64,
    ps_bar: f64,
    dither_w: f64,
    dither_amp_v: f64,
    dither_phase_rad: f64,
    rate_filter: Biquad,
    notch: Option<Biquad>,
    prev_pos_deg: Option<f64>,
    integ_v: f64,
}

impl Controller {
    /// A controller at rest, for supply pressure `ps_bar`.
    pub fn new(p: &ControllerParams, ps_bar: f64) -> Self {
        Self {
            structure: p.structure,
            dt_s: 1.0 / p.rate_hz,
            drive_limit_v: p.drive_limit_v,
            ps_bar,
            dither_w: 2.0 * PI * p.dither_freq_hz,
            dither_amp_v: p.dither_amp_v,
            dither_phase_rad: p.dither_phase_rad,
            rate_filter: Biquad::lowpass(p.rate_filter_hz, p.rate_hz),
            notch: p
                .notch
                .as_ref()
                .map(|n| Biquad::notch(n.freq_hz, n.width_hz, p.rate_hz)),
            prev_pos_deg: None,
            integ_v: 0.0,
        }
    }

    /// One controller sample at time `t_s`: command (pos, vel) [deg, deg/s],
    /// measured displacement [deg] and differential pressure [bar].
    pub fn update(
        &mut self,
        t_s: f64,
        cmd_pos_deg: f64,
        cmd_vel_deg_s: f64,
        pos_deg: f64,
        dp_bar: f64,
        mode: Mode,
    ) -> ControlOutput {
        let raw_rate = match self.prev_pos_deg {
            Some(p) => (pos_deg - p) / self.dt_s,
            None => 0.0,
        };
        self.prev_pos_deg = Some(pos_deg);
        let vel = self.rate_filter.step(raw_rate);
        let e = cmd_pos_deg - pos_deg;
        let ps = self.ps_bar;
        let (dp_demand, drive) = match (mode, self.structure) {
            (
                Mode::Track,
                Structure::Displacement {
                    kp_v_per_deg,
                    kd_v_per_deg_s,
                    gain_scheduling,
                },
            ) => {
                let mut d = kp_v_per_deg * e + kd_v_per_deg_s * (cmd_vel_deg_s - vel);
                if gain_scheduling {
                    // Inverse of the orifice law's sqrt(1 − sgn(x)·PL/Ps).
                    let r = (1.0 - d.signum() * dp_bar / ps).max(0.1);
                    d /= r.sqrt();
                }
                (0.0, d)
            }
            (
                Mode::Track,
                Structure::DisplacementPressure {
                    kp_bar_per_deg,
                    kd_bar_per_deg_s,
                    ..
                },
            ) => {
                let pd = kp_bar_per_deg * e + kd_bar_per_deg_s * (cmd_vel_deg_s - vel);

                (pd, self.pressure_law(pd, dp_bar))
            }
            (
                Mode::Track,
                Structure::PressureRate {
                    kp_per_s,
                    kr_bar_per_deg_s,
                    ..
                },
            ) => {
                let pd = kr_bar_per_deg_s * (kp_per_s * e - vel);
                (pd, self.pressure_law(pd, dp_bar))
            }
            (
                Mode::Track,
                Structure::PressureRateFf {
                    kp_per_s,
                    kr_bar_per_deg_s,
                    kff,
                    ..
                },
            ) => {
                let rd = kp_per_s * e + kff * cmd_vel_deg_s;
                let pd = kr_bar_per_deg_s * (rd - vel);
                (pd, self.pressure_law(pd, dp_bar))
            }
            (Mode::PressureOnly { dp_demand_bar }, _) => {
                (dp_demand_bar, self.pressure_law(dp_demand_bar, dp_bar))
            }
        };
        let drive = match &mut self.notch {
            Some(n) => n.step(drive),
            None => drive,
        };
        let dither = if self.dither_amp_v == 0.0 {
            0.0
        } else {
            self.dither_amp_v * (self.dither_w * t_s + self.dither_phase_rad).sin()
        };
        let lim = self.drive_limit_v;
        ControlOutput {
            vel_deg_s: vel,
            dp_demand_bar: dp_demand,
            drive_v: (drive + dither).clamp(-lim, lim),
        }
    }

    /// The pressure compensator: P (pressure_rate) or PI with a clamped
    /// integrator (displacement_pressure) [V].
    fn pressure_law(&mut self, pd_bar: f64, dp_bar: f64) -> f64 {
        let err = pd_bar - dp_bar;
        match self.structure {
            Structure::DisplacementPressure {
                kpp_v_per_bar,
                ki_v_per_bar_s,
                ..
            } => {
                let lim = self.drive_limit_v;
                self.integ_v = (self.integ_v + ki_v_per_bar_s * err * self.dt_s).clamp(-lim, lim);
                kpp_v_per_bar * err + self.integ_v
            }
            Structure::PressureRate { kpp_v_per_bar, .. }
            | Structure::PressureRateFf { kpp_v_per_bar, .. } => kpp_v_per_bar * err,
            // No pressure loop: the simulation refuses the inner-loop test
            // before it gets here; a pure proportional law keeps this total.
            Structure::Displacement { .. } => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state gain of a biquad at `f_hz`, by filtering a sine.
    fn gain(mut b: Biquad, f_hz: f64, fs_hz: f64) -> f64 {
        let n = (fs_hz * 2.0) as usize;
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            let x = (2.0 * PI * f_hz * i as f64 / fs_hz).sin();
            let y = b.step(x);
            if i >= n / 2 {
                num += y * y;
                den += x * x;
            }
        }
        (num / den).sqrt()
    }

    #[test]
    fn butterworth_is_3db_down_at_its_cutoff_and_flat_below() {
        let fs = 4000.0;
        // Bilinear with pre-warping: exactly 1/√2 at fc (to the sine's
        // windowing error, < 1e-3).
        assert!((gain(Biquad::lowpass(250.0, fs), 250.0, fs) - 0.5f64.sqrt()).abs() < 1e-3);
        assert!((gain(Biquad::lowpass(250.0, fs), 10.0, fs) - 1.0).abs() < 1e-3);
        assert!(gain(Biquad::lowpass(250.0, fs), 1000.0, fs) < 0.07);
    }

    #[test]
    fn notch_removes_its_frequency_and_passes_the_rest() {
        let fs = 4000.0;
        assert!(gain(Biquad::notch(120.0, 20.0, fs), 120.0, fs) < 0.01);
        assert!((gain(Biquad::notch(120.0, 20.0, fs), 10.0, fs) - 1.0).abs() < 2e-3);
        assert!((gain(Biquad::notch(120.0, 20.0, fs), 130.0, fs) - 0.5f64.sqrt()).abs() < 0.05);
    }

    #[test]
    fn gain_scheduling_inverts_the_orifice_law() {
        let mut p = crate::Model::default_with("displacement", &[])
            .unwrap()
            .controller;
        p.structure = Structure::Displacement {
            kp_v_per_deg: 1.0,
            kd_v_per_deg_s: 0.0,
            gain_scheduling: true,
        };
        let mut c = Controller::new(&p, 210.0);
        // Error 1 deg, dp = 105 bar aiding the motion: drive × 1/√(1 − 0.5).
        let out = c.update(0.0, 1.0, 0.0, 0.0, 105.0, Mode::Track);
        assert!((out.drive_v - 2f64.sqrt()).abs() < 1e-12, "{}", out.drive_v);
    }
}
