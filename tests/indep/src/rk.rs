//! The Dormand–Prince 5(4) embedded Runge–Kutta pair with adaptive steps.
//!
//! Dormand & Prince, "A family of embedded Runge-Kutta formulae", J. Comp.
//! Appl. Math. 6 (1980) 19–26; step control as in Hairer, Nørsett & Wanner,
//! *Solving Ordinary Differential Equations I* (2nd ed., 1993), §II.4: the
//! 5th-order solution is propagated (local extrapolation), the difference to
//! the embedded 4th-order one estimates the local error, measured per
//! component against `atol_i + rtol·max(|y0_i|, |y1_i|)` in the RMS norm; a
//! step is accepted when that norm is ≤ 1. The next step follows the PI
//! (Lund-stabilised) controller of their §IV.2,
//! `h·clamp(0.9·err^(−0.17)·err_prev^(0.04), 0.2, 10)` after an accepted
//! step and `h·clamp(0.9·err^(−0.2), 0.2, 1)` after a rejected one, which
//! keeps a step held at a stability limit (a stiff friction near zero
//! speed) from being rejected every other time. The last stage of an accepted step is
//! the first of the next (FSAL) as long as the right-hand side has not
//! changed in between.
//!
//! State events: the system may declare one event function `g(y)` (positive
//! while nothing happens). When an accepted step ends with `g < 0`, the
//! crossing is located by the Illinois variant of regula falsi on the step
//! length (each trial a fresh Dormand–Prince step from the step's start), the
//! state is advanced to it and the system applies its jump there.
//!
//! WARNING: a discrete change of the right-hand side (a new controller
//! sample, the end of an event) must be made between calls of
//! [`Dopri5::advance`] or inside [`System::on_event`] /
//! [`System::after_step`], which invalidate the FSAL stage; the integrator
//! cannot see a discontinuity hidden inside the right-hand side.

/// Number of continuous states (unused ones stay at zero).
pub const N: usize = 13;

/// A continuous state vector.
pub type State = [f64; N];

/// What the integrator needs from a system.
pub trait System {
    /// `dy = f(y)` (the system is autonomous between calls of `advance`).
    fn deriv(&self, y: &State, dy: &mut State);
    /// Event function: positive while no event; a step that ends below
    /// zero is cut back to the crossing. Default: no events.
    fn event(&self, _y: &State) -> f64 {
        1.0
    }
    /// Apply the jump of an event located at `y`.
    fn on_event(&mut self, _y: &mut State) {}
    /// How many states the error norm's root mean square is taken over
    /// (the unused ones stay at zero and add nothing to its sum). Default:
    /// all of them.
    fn norm_states(&self) -> usize {
        N
    }
    /// After each accepted step: discrete checks (leaving a stop, ...).
    /// Return true when the right-hand side changed.
    fn after_step(&mut self, _y: &mut State) -> bool {
        false
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolverStats {
    /// Right-hand side evaluations.
    pub evaluations: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// State events located.
    pub events: u64,
    /// Smallest accepted step [s].
    pub min_step_s: f64,
}

/// Why an integration stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverError {
    /// The step fell below `min_step` at `t`.
    StepTooSmall { t_s: f64, h_s: f64 },
    /// A state became NaN or infinite.
    NotFinite { t_s: f64, index: usize },
}

// Butcher tableau of Dormand–Prince 5(4) (stage times 1/5, 3/10, 4/5, 8/9,
// 1, 1: implicit, the systems here are autonomous between samples).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
// 5th-order weights (= the last stage's row: FSAL).
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// 5th minus 4th-order weights: the error estimate.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// The adaptive Dormand–Prince integrator.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance per component (in that component's unit).
    pub atol: State,
    /// Longest step [s].
    pub max_step_s: f64,
    /// Shortest step before giving up [s].
    pub min_step_s: f64,
    h: f64,
    err_prev: f64,
    k1: State,
    k1_valid: bool,
    pub stats: SolverStats,
}

impl Dopri5 {
    /// An integrator with tolerance `rtol` and absolute tolerances
    /// `rtol·scale_i` (`scale_i`: the typical size of component i).
    pub fn new(rtol: f64, scale: &State, max_step_s: f64) -> Self {
        let mut atol = [0.0; N];
        for (a, s) in atol.iter_mut().zip(scale) {
            *a = rtol * s;
        }
        Self {
            rtol,
            atol,
            max_step_s,
            min_step_s: 1e-13,
            h: max_step_s / 4.0,
            err_prev: 1e-4,
            k1: [0.0; N],
            k1_valid: false,
            stats: SolverStats {
                min_step_s: f64::INFINITY,
                ..Default::default()
            },
        }
    }

    /// The right-hand side changed (a new input): recompute the first stage.
    pub fn invalidate(&mut self) {
        self.k1_valid = false;
    }

    /// One trial step of length `h` from `y` (first stage `k1`): the
    /// 5th-order solution, its last stage, and the error norm.
    fn trial<S: System>(&mut self, sys: &S, y: &State, k1: &State, h: f64) -> (State, State, f64) {
        let mut k2 = [0.0; N];
        let mut k3 = [0.0; N];
        let mut k4 = [0.0; N];
        let mut k5 = [0.0; N];
        let mut k6 = [0.0; N];
        let mut k7 = [0.0; N];
        let mut s = [0.0; N];
        for i in 0..N {
            s[i] = y[i] + h * A21 * k1[i];
        }
        sys.deriv(&s, &mut k2);
        for i in 0..N {
            s[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        sys.deriv(&s, &mut k3);
        for i in 0..N {
            s[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        sys.deriv(&s, &mut k4);
        for i in 0..N {
            s[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        sys.deriv(&s, &mut k5);
        for i in 0..N {
            s[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        sys.deriv(&s, &mut k6);
        let mut y1 = [0.0; N];
        for i in 0..N {
            y1[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        }
        sys.deriv(&y1, &mut k7);
        self.stats.evaluations += 6;
        let mut sum = 0.0;
        for i in 0..N {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sc = self.atol[i] + self.rtol * y[i].abs().max(y1[i].abs());
            sum += (e / sc).powi(2);
        }
        (y1, k7, (sum / sys.norm_states() as f64).sqrt())
    }

    /// Integrate `y` over a span of `span_s` seconds.
    pub fn advance<S: System>(
        &mut self,
        sys: &mut S,
        t0_s: f64,
        span_s: f64,
        y: &mut State,
    ) -> Result<(), SolverError> {
        let mut done = 0.0;
        // Spans are short (one controller period); the last step is
        // stretched rather than leaving a sliver below 1e-9 of the span.
        let tiny = 1e-9 * span_s;
        while span_s - done > tiny {
            if !self.k1_valid {
                let mut k = [0.0; N];
                sys.deriv(y, &mut k);
                self.stats.evaluations += 1;
                self.k1 = k;
                self.k1_valid = true;
            }
            let left = span_s - done;
            let h_free = self.h.min(self.max_step_s);
            let h = if h_free >= left - tiny { left } else { h_free };
            let k1 = self.k1;
            let (y1, k7, err) = self.trial(sys, y, &k1, h);
            // A NaN error (a non-finite trial) is a rejection too.
            if err.is_nan() || err > 1.0 {
                self.stats.rejected += 1;
                let f = if err.is_finite() {
                    (0.9 * err.powf(-0.2)).clamp(0.2, 1.0)
                } else {
                    0.2
                };
                self.h = h * f;
                if self.h < self.min_step_s {
                    return Err(SolverError::StepTooSmall {
                        t_s: t0_s + done,
                        h_s: self.h,
                    });
                }
                continue;
            }
            if let Some(i) = y1.iter().position(|v| !v.is_finite()) {
                return Err(SolverError::NotFinite {
                    t_s: t0_s + done + h,
                    index: i,
                });
            }
            if sys.event(&y1) < 0.0 {
                // Locate the crossing on the step length: g(0) > 0 > g(h).
                let (mut a, mut ga) = (0.0, sys.event(y));
                let (mut b, mut gb) = (h, sys.event(&y1));
                let mut side = 0i8;
                let (mut yc, mut tc) = (y1, h);
                for _ in 0..60 {
                    let c = (a * gb - b * ga) / (gb - ga);
                    let c = if c > a && c < b { c } else { 0.5 * (a + b) };
                    let (yt, _, _) = self.trial(sys, y, &k1, c);
                    let gc = sys.event(&yt);
                    (yc, tc) = (yt, c);
                    if gc.abs() < 1e-12 || b - a < 1e-12 {
                        break;
                    }
                    if gc > 0.0 {
                        a = c;
                        ga = gc;
                        if side == 1 {
                            gb *= 0.5;
                        }
                        side = 1;
                    } else {
                        b = c;
                        gb = gc;
                        if side == -1 {
                            ga *= 0.5;
                        }
                        side = -1;
                    }
                }
                *y = yc;
                sys.on_event(y);
                self.stats.events += 1;
                self.stats.accepted += 1;
                self.k1_valid = false;
                done += tc;
                continue;
            }
            *y = y1;
            self.k1 = k7;
            self.stats.accepted += 1;
            self.stats.min_step_s = self.stats.min_step_s.min(h);
            done += h;
            if sys.after_step(y) {
                self.k1_valid = false;
            }
            let e = err.max(1e-10);
            let grow = (0.9 * e.powf(-0.17) * self.err_prev.powf(0.04)).clamp(0.2, 10.0);
            self.err_prev = e.max(1e-4);
            // A step cut short by the span's end does not shrink the next.
            self.h = h_free.max(h) * grow;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẏ = −y and a harmonic oscillator: the error falls with the
    /// tolerance and stays far below it.
    struct Lin;
    impl System for Lin {
        fn deriv(&self, y: &State, dy: &mut State) {
            dy[0] = -y[0];
            dy[1] = y[2];
            dy[2] = -100.0 * y[1];
        }
    }

    #[test]
    fn exact_solutions_within_tolerance() {
        for rtol in [1e-5, 1e-8] {
            let mut y = [0.0; N];
            y[0] = 1.0;
            y[1] = 1.0;
            let mut s = Dopri5::new(rtol, &[1.0; N], 0.1);
            for k in 0..100 {
                s.advance(&mut Lin, k as f64 * 0.01, 0.01, &mut y).unwrap();
            }
            // After 1 s: e^-1 and cos(10).
            assert!((y[0] - (-1f64).exp()).abs() < 10.0 * rtol, "{}", y[0]);
            assert!((y[1] - 10f64.cos()).abs() < 100.0 * rtol, "{}", y[1]);
        }
    }

    /// A falling body hitting the floor: the event is located to 1e-9.
    struct Fall {
        landed: bool,
    }
    impl System for Fall {
        fn deriv(&self, y: &State, dy: &mut State) {
            if !self.landed {
                dy[0] = y[1];
                dy[1] = -9.81;
            }
        }
        fn event(&self, y: &State) -> f64 {
            if self.landed { 1.0 } else { y[0] }
        }
        fn on_event(&mut self, y: &mut State) {
            self.landed = true;
            y[1] = 0.0;
        }
    }

    #[test]
    fn event_located() {
        let mut y = [0.0; N];
        y[0] = 1.0;
        let mut sys = Fall { landed: false };
        let mut s = Dopri5::new(1e-9, &[1.0; N], 0.05);
        s.advance(&mut sys, 0.0, 1.0, &mut y).unwrap();
        assert!(sys.landed);
        assert!(y[0].abs() < 1e-9, "{}", y[0]);
        assert_eq!(s.stats.events, 1);
    }
}
