//! Data-driven valve stiction on the spool command: the deadband-and-jump
//! maps of the process-control literature, applied once per controller
//! sample to the normalised spool command `u` (drive / drive limit, dither
//! included; 1 = full drive) before the spool dynamics. Both have two
//! parameters in fractions of full drive: `S`, the deadband plus stickband
//! (how far the input must travel back after a reversal before the valve
//! moves), and `J`, the slip jump (how far the output leaps when it breaks
//! free); a moving valve lags its input by `(S − J)/2`.
//!
//! WARNING: both are phenomenological maps of the stiction signature, not
//! friction forces: the instant of a slip is resolved to one controller
//! sample, and the spool behind them is frictionless.

/// Sign with a zero: −1, 0 or +1.
fn sgn(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// Choudhury, Thornhill & Shah, "Modelling valve stiction", Control Eng.
/// Practice 13 (2005) 641–658. The valve sticks whenever its input halts or
/// changes direction, at the input's previous value `x_ss`; it stays stuck
/// until the input has moved away from `x_ss` by more than `J` (the input
/// halted and then resumed the valve's direction) or `S` (it reversed),
/// then slips to `x − sgn(v)·(S − J)/2`, and follows at that offset while
/// the input keeps its direction. Every change of direction while stuck
/// re-anchors `x_ss` (the property Kano et al. later changed): an input that
/// reverses more often than it travels `S` never moves the valve.
#[derive(Debug, Clone, PartialEq)]
pub struct Choudhury {
    s: f64,
    j: f64,
    x_prev: f64,
    /// Direction of the input's last sample (0: halted).
    v_old: i8,
    /// Direction of the valve's last motion.
    moved: i8,
    stuck: bool,
    /// The input has changed direction since the valve last moved.
    reversed: bool,
    x_ss: f64,
    y: f64,
}

impl Choudhury {
    /// A valve at rest at input and output `x0`, stuck.
    pub fn new(s: f64, j: f64, x0: f64) -> Self {
        Self {
            s,
            j,
            x_prev: x0,
            v_old: 0,
            moved: 0,
            stuck: true,
            reversed: true,
            x_ss: x0,
            y: x0,
        }
    }

    /// The valve output for input `x` of this sample.
    pub fn update(&mut self, x: f64) -> f64 {
        let v = sgn(x - self.x_prev);
        if v != self.v_old {
            // Halted or reversed: stick here.
            self.stuck = true;
            self.x_ss = self.x_prev;
            if v != 0 && v != self.moved {
                self.reversed = true;
            }
        }
        if self.stuck {
            let band = if self.reversed { self.s } else { self.j };
            if v != 0 && (x - self.x_ss).abs() > band {
                self.stuck = false;
                self.reversed = false;
            }
        }
        if !self.stuck {
            self.y = x - f64::from(v) * 0.5 * (self.s - self.j);
            self.moved = v;
        }
        self.v_old = v;
        self.x_prev = x;
        self.y
    }
}

/// Kano, Maruta, Kugemoto & Shimizu, "Practical model and detection
/// algorithm for valve stiction", IFAC DYCOPS (2004). Unlike
/// [`Choudhury`], the point where the valve stopped (`u_s`) is kept while it
/// is stuck, however the input wanders inside the band: the valve moves again
/// once the input has gone past `u_s` by more than `J` in the direction of
/// the last motion, or back by more than `S`, and then follows at
/// `u − d·(S − J)/2` (`d`: direction of motion).
#[derive(Debug, Clone, PartialEq)]
pub struct Kano {
    s: f64,
    j: f64,
    u_prev: f64,
    /// Direction of the last motion (0 before the first).
    d: i8,
    stopped: bool,
    u_s: f64,
    y: f64,
}

impl Kano {
    /// A valve at rest at input and output `u0`, stopped.
    pub fn new(s: f64, j: f64, u0: f64) -> Self {
        Self {
            s,
            j,
            u_prev: u0,
            d: 0,
            stopped: true,
            u_s: u0,
            y: u0,
        }
    }

    /// The valve output for input `u` of this sample.
    pub fn update(&mut self, u: f64) -> f64 {
        let du = u - self.u_prev;
        if !self.stopped && f64::from(self.d) * du <= 0.0 {
            // Reversed or halted: stop where the last sample left it.
            self.stopped = true;
            self.u_s = self.u_prev;
        }
        if self.stopped {
            let r = u - self.u_s;
            if self.d == 0 {
                if r.abs() > self.s {
                    self.d = sgn(r);
                    self.stopped = false;
                }
            } else {
                let along = f64::from(self.d) * r;
                if along > self.j {
                    self.stopped = false;
                } else if along < -self.s {
                    self.d = -self.d;
                    self.stopped = false;
                }
            }
        }
        if !self.stopped {
            self.y = u - f64::from(self.d) * 0.5 * (self.s - self.j);
        }
        self.u_prev = u;
        self.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow triangle through both maps: the output stays put over a
    /// reversal until the input has come back by S, then jumps by J.
    fn check_reversal(mut f: impl FnMut(f64) -> f64, s: f64, j: f64) {
        let du = 1e-4;
        let mut u: f64 = 0.0;
        // Up to 0.5 (moving up, lag (S−J)/2).
        let mut y = 0.0;
        while u < 0.5 {
            u += du;
            y = f(u);
        }
        assert!((y - (u - 0.5 * (s - j))).abs() < 1e-12, "{y}");
        // Back down: stuck until u < 0.5 − S.
        let top = y;
        loop {
            u -= du;
            let yn = f(u);
            if yn != top {
                assert!((0.5 - u - s).abs() < 2.0 * du, "slipped at {u}");
                // The jump: to u + (S−J)/2, J below where it stuck (within a step).
                assert!((top - yn - j).abs() < 2.0 * du, "jump {}", top - yn);
                break;
            }
            assert!(u > 0.0, "never slipped");
        }
    }

    #[test]
    fn choudhury_deadband_and_jump() {
        let (s, j) = (0.05, 0.02);
        let mut m = Choudhury::new(s, j, 0.0);
        check_reversal(|u| m.update(u), s, j);
    }

    #[test]
    fn kano_deadband_and_jump() {
        let (s, j) = (0.05, 0.02);
        let mut m = Kano::new(s, j, 0.0);
        check_reversal(|u| m.update(u), s, j);
    }

    /// The two differ on an input that wanders inside the band: a
    /// back-and-forth of amplitude below S on a slow ramp. Choudhury
    /// re-anchors at every reversal and never moves; Kano keeps its anchor
    /// and breaks free once the ramp has carried the input J past it.
    #[test]
    fn wandering_input_separates_the_two() {
        let (s, j) = (0.05, 0.02);
        let mut c = Choudhury::new(s, j, 0.0);
        let mut k = Kano::new(s, j, 0.0);
        let (mut yc, mut yk) = (0.0, 0.0);
        for i in 0..4000 {
            let t = i as f64;
            let u = 0.3 + 1e-5 * t + 0.015 * (0.3 * t).sin();
            // Let both start moving first: a ramp up to 0.3.
            let u = if i < 100 { 0.003 * t } else { u };
            yc = c.update(u);
            yk = k.update(u);
        }
        assert!(yc < 0.31, "Choudhury moved with the ramp: {yc}");
        assert!(yk > 0.31, "Kano stayed: {yk}");
    }
}
