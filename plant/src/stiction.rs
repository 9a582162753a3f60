//! Data-driven valve stiction on the spool command: maps applied once per
//! controller sample to the normalised spool command `u` (1 = full drive)
//! before a frictionless spool. Three laws of the process-control
//! literature, each with two parameters in fractions of full drive:
//! - [`TwoParameterStiction`] (He et al., 2007) anchors its stick band on
//!   the valve's *output*;
//! - [`AnchoredStiction`] in its [`AnchorLaw::Kano`] (Kano et al., 2004) and
//!   [`AnchorLaw::Choudhury`] (Choudhury et al., 2005) laws anchors on the
//!   *input*: the valve stops where the input stopped or turned, and moves
//!   again once the input has gone a slip band `J` on in the same direction
//!   or a dead-plus-stick band `S` back.
//!
//! [`CommandStiction`] is any of them with its state
//! ([`CommandStictionState`]), as the simulation and the valve subsystem
//! carry it.
//!
//! ## He's two-parameter map
//!
//! He, Wang, Pottmann & Qin, "A curve fitting method for detecting valve
//! stiction in oscillating control loops", Ind. Eng. Chem. Res. 46 (2007)
//! 4549–4560: the valve output `x_s` keeps its last value while the
//! command `u` stays within a stick band `fs` of it; once `|u − x_s| > fs`
//! it slips and lands `fd` behind the command:
//!
//! ```text
//! x_s ← u − sgn(u − x_s)·fd   if |u − x_s| > fs
//! x_s ← x_s                   otherwise
//! ```
//!
//! so the output moves in jumps of `fs − fd` (plus the command's own motion
//! within one sample) and lags a reversing command by a dead band of `fs + fd`
//! in total. `u` and `x_s` are the normalised spool command (1 = full drive);
//! `fs` and `fd` are fractions of it, `0 ≤ fd ≤ fs`.
//!
//! WARNING: the map is discrete: it acts once per controller sample on the
//! zero-order-held command, so the instant of a slip is resolved to one
//! controller period, and its parameters depend on that period only through
//! how far the command moves in one sample.
//! WARNING: it is a phenomenological model of the *stiction signature*
//! (stuck, then a jump), not of the friction force: there is no breakaway
//! force, no Stribeck curve and no dependence on the spool's velocity or on
//! the pressure drop, and the spool that follows it is frictionless.

/// The two-parameter stiction map of He et al. (2007).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoParameterStiction {
    /// Stick band fs [-] of the normalised spool command.
    pub fs: f64,
    /// Slip lag fd [-] of the normalised spool command, `0 ≤ fd ≤ fs`.
    pub fd: f64,
}

impl TwoParameterStiction {
    /// The stuck command after one controller sample: from the last output
    /// `x_s` and the new command `u`.
    #[inline]
    pub fn update(&self, x_s: f64, u: f64) -> f64 {
        let e = u - x_s;
        if e.abs() > self.fs {
            u - e.signum() * self.fd
        } else {
            x_s
        }
    }

    /// The output before the first sample: a valve at rest at null
    /// (`x_s = 0`) that has been held at the command `u0` (the null bias).
    #[inline]
    pub fn at_rest(&self, u0: f64) -> f64 {
        self.update(0.0, u0)
    }
}

/// Which input-anchored deadband-and-jump law ([`AnchoredStiction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnchorLaw {
    /// Kano, Maruta, Kugemoto & Shimizu, "Practical model and detection
    /// algorithm for valve stiction", IFAC DYCOPS 7 (2004): the anchor is
    /// the input where the valve stopped, and it holds while the input
    /// wanders inside the band.
    Kano,
    /// Choudhury, Thornhill & Shah, "Modelling valve stiction", Control
    /// Eng. Practice 13 (2005) 641–658: every halt or turn of the input
    /// re-anchors the valve at the input's last value, so an input that
    /// turns more often than it travels `S` (a dither wider than nothing
    /// but narrower than the band) never moves the valve.
    Choudhury,
}

/// Deadband-and-jump valve stiction anchored on the spool command:
/// `s` = S, the dead band plus stick band (how far the command must come
/// back after a turn before the valve moves), and `j` = J, the slip jump
/// (how far the valve leaps when it breaks free), `0 ≤ J ≤ S`. A moving
/// valve follows its command at `u − d·(S − J)/2`, `d` its direction.
///
/// In the [`AnchorLaw::Kano`] law, per sample, with `d` the direction of
/// the valve's last motion (0 before the first) and `u_s` the anchor:
/// 1. a moving valve whose command halts or turns (`d·Δu ≤ 0`) stops, and
///    `u_s` is the command of the sample before;
/// 2. a stopped valve moves again when `d·(u − u_s) > J` (on in its
///    direction), or turns when `d·(u − u_s) < −S` (back; with `d = 0`,
///    `|u − u_s| > S` either way).
///
/// In the [`AnchorLaw::Choudhury`] law every halt or turn of the command
/// (its step's sign differs from the last step's) re-anchors `u_s` at the
/// sample before, moving or not; the valve then moves once `|u − u_s|`
/// exceeds `J` if the command has kept the direction of the valve's last
/// motion since it last moved, and `S` if it has turned at least once.
///
/// WARNING: like [`TwoParameterStiction`] these are maps of the stiction
/// signature, resolved to one controller sample, with a frictionless spool
/// behind them; with a dither on, the anchor moves at the dither's rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchoredStiction {
    pub law: AnchorLaw,
    /// S, the dead band plus stick band [-] of the normalised command.
    pub s: f64,
    /// J, the slip jump [-], `0 ≤ J ≤ S`.
    pub j: f64,
}

/// The stiction of the spool command in one of its forms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandStiction {
    /// He et al.'s map, anchored on the output.
    TwoParameter(TwoParameterStiction),
    /// Kano's or Choudhury's map, anchored on the input.
    Anchored(AnchoredStiction),
}

/// The state a [`CommandStiction`] carries from one controller sample to
/// the next: He's map keeps only its output; Kano's uses the anchor, the
/// direction of motion and whether it is stuck; Choudhury's also the sign
/// of the command's last step and whether it has turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandStictionState {
    /// The valve's output: the spool command the spool sees [-].
    y: f64,
    /// The command of the last sample [-].
    u_last: f64,
    /// The anchor `u_s` [-].
    anchor: f64,
    /// Direction of the valve's last motion: −1, 0 (none yet) or +1.
    moving_dir: f64,
    /// Sign of the command's last step (Choudhury): −1, 0 or +1.
    step_sign: f64,
    /// Whether the valve is stuck.
    stuck: bool,
    /// Choudhury: the command has turned since the valve last moved.
    turned: bool,
}

impl CommandStictionState {
    /// The spool command of the last sample, after the map.
    #[inline]
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Put the valve's output at `y` (a spool restart from the measured
    /// flow): He's map re-anchors its band there; a stuck anchored valve
    /// holds `y` until the command slips it; a moving one, if its command
    /// keeps on at the next sample, follows it whatever `y` was, and if the
    /// command halts or turns there, sticks at `y`.
    #[inline]
    pub fn put_output(&mut self, y: f64) {
        self.y = y;
    }
}

/// Sign with a zero, as a float: −1, 0 or +1.
#[inline]
fn sign0(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl CommandStiction {
    /// The state of a valve at rest at null that has been held at the
    /// command `u0` (the null bias): one sample from output and anchor 0.
    pub fn at_rest(&self, u0: f64) -> CommandStictionState {
        let mut st = CommandStictionState {
            y: 0.0,
            u_last: 0.0,
            anchor: 0.0,
            moving_dir: 0.0,
            step_sign: 0.0,
            stuck: true,
            turned: true,
        };
        self.update(&mut st, u0);
        st
    }

    /// One controller sample: the new command `u` in, the spool command out.
    pub fn update(&self, st: &mut CommandStictionState, u: f64) -> f64 {
        match *self {
            Self::TwoParameter(m) => st.y = m.update(st.y, u),
            Self::Anchored(m) => m.update(st, u),
        }
        st.u_last = u;
        st.y
    }
}

impl AnchoredStiction {
    fn update(&self, st: &mut CommandStictionState, u: f64) {
        let step = sign0(u - st.u_last);
        match self.law {
            AnchorLaw::Kano => {
                if !st.stuck && st.moving_dir * (u - st.u_last) <= 0.0 {
                    st.stuck = true;
                    st.anchor = st.u_last;
                }
                if st.stuck {
                    let r = u - st.anchor;
                    if st.moving_dir == 0.0 {
                        if r.abs() > self.s {
                            st.moving_dir = sign0(r);
                            st.stuck = false;
                        }
                    } else if st.moving_dir * r > self.j {
                        st.stuck = false;
                    } else if st.moving_dir * r < -self.s {
                        st.moving_dir = -st.moving_dir;
                        st.stuck = false;
                    }
                }
            }
            AnchorLaw::Choudhury => {
                if step != st.step_sign {
                    st.stuck = true;
                    st.anchor = st.u_last;
                    if step != 0.0 && step != st.moving_dir {
                        st.turned = true;
                    }
                }
                if st.stuck && step != 0.0 {
                    let band = if st.turned { self.s } else { self.j };
                    if (u - st.anchor).abs() > band {
                        st.stuck = false;
                        st.turned = false;
                        st.moving_dir = step;
                    }
                }
                st.step_sign = step;
            }
        }
        if !st.stuck {
            st.y = u - st.moving_dir * 0.5 * (self.s - self.j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow sine through the map (fs = 0.02, fd = 0.01, amplitude 0.1,
    /// 4000 samples per period): the output holds while |u − x_s| ≤ fs and,
    /// when it moves, jumps by fs − fd = 0.01 plus at most one sample of the
    /// command's motion (2π·0.1/4000 = 1.6e-4).
    #[test]
    fn two_parameter_stiction_sticks_within_fs_and_jumps_by_fs_minus_fd() {
        let st = TwoParameterStiction { fs: 0.02, fd: 0.01 };
        let n = 8000;
        let du_max = 2.0 * std::f64::consts::PI * 0.1 / 4000.0;
        let mut x = st.at_rest(0.0);
        assert_eq!(x, 0.0);
        let (mut jumps, mut held) = (0, 0);
        for k in 1..=n {
            let u = 0.1 * (2.0 * std::f64::consts::PI * k as f64 / 4000.0).sin();
            let x_new = st.update(x, u);
            if x_new == x {
                held += 1;
                assert!(
                    (u - x).abs() <= st.fs,
                    "held at k = {k} with |u − x_s| > fs"
                );
            } else {
                jumps += 1;
                assert!((u - x).abs() > st.fs);
                let jump = (x_new - x).abs();
                assert!(
                    jump >= 0.01 - 1e-12 && jump <= 0.01 + du_max + 1e-12,
                    "jump {jump} at k = {k}"
                );
                // After the slip the output lags the command by exactly fd.
                assert!(((u - x_new).abs() - st.fd).abs() < 1e-15);
            }
            x = x_new;
        }
        // Slips at u ≈ 0.02, 0.03, …, 0.09 on the first rise (8); after each
        // reversal the dead band fs + fd = 0.03, then one per 0.01: 0.06 down
        // to −0.09 (16), back up (16), down (16), and −0.06 up to 0.00 on the
        // last quarter (7, the last with 3.6e-5 to spare): 63.
        eprintln!("two_parameter map: {jumps} jumps, {held} held");
        assert_eq!(jumps, 63);
        assert_eq!(held + jumps, n);
    }

    /// fs = fd = 0: the map is the identity, bit for bit.
    #[test]
    fn two_parameter_stiction_without_band_is_the_identity() {
        let st = TwoParameterStiction { fs: 0.0, fd: 0.0 };
        let mut x = st.at_rest(0.003);
        assert_eq!(x, 0.003);
        for u in [0.1, -0.2, 0.2, 0.2, 1e-17, 0.0] {
            x = st.update(x, u);
            assert_eq!(x.to_bits(), u.to_bits());
        }
    }
}

#[cfg(test)]
mod anchored_tests {
    use super::*;

    fn map(law: AnchorLaw, s: f64, j: f64) -> CommandStiction {
        CommandStiction::Anchored(AnchoredStiction { law, s, j })
    }

    /// A slow ramp up to 0.4 and back down (steps of 1e-4): moving up the
    /// output lags by (S − J)/2; after the turn it holds until the command
    /// has come back S from the top, then leaps J (within a step) and lags
    /// by (S − J)/2 the other way. Both laws agree on this input.
    #[test]
    fn anchored_maps_hold_through_s_after_a_turn_and_leap_j() {
        let (s, j, du) = (0.04, 0.015, 1e-4);
        for law in [AnchorLaw::Kano, AnchorLaw::Choudhury] {
            let m = map(law, s, j);
            let mut st = m.at_rest(0.0);
            assert_eq!(st.output(), 0.0);
            // The first motion needs S from rest: still at 0 at u = 0.039.
            let mut u = 0.0;
            let mut first_move = None;
            while u < 0.4 {
                u += du;
                let y = m.update(&mut st, u);
                if first_move.is_none() && y != 0.0 {
                    first_move = Some(u);
                }
            }
            let u0 = first_move.expect("moved");
            assert!((u0 - s).abs() < 1.5 * du, "{law:?}: first move at {u0}");
            assert!((st.output() - (u - 0.5 * (s - j))).abs() < 1e-12);
            let top = st.output();
            let top_u = u;
            loop {
                u -= du;
                let y = m.update(&mut st, u);
                if y != top {
                    assert!((top_u - u - s).abs() < 1.5 * du, "{law:?}: slipped at {u}");
                    assert!((top - y - j).abs() < 1.5 * du, "{law:?}: leap {}", top - y);
                    assert!((y - (u + 0.5 * (s - j))).abs() < 1e-12);
                    break;
                }
                assert!(u > 0.0, "{law:?} never slipped");
            }
        }
    }

    /// The laws part on a command that halts and resumes its direction:
    /// both need only J to move on (stick-slip on a stalled command), and
    /// on a dither of 0.02 peak to peak (narrower than S = 0.03) riding a
    /// slow ramp Choudhury re-anchors at every turn and never moves, while
    /// Kano keeps its anchor and moves on with the ramp.
    #[test]
    fn kano_keeps_its_anchor_choudhury_re_anchors_at_every_turn() {
        let (s, j) = (0.03, 0.01);
        // Halt and resume: up to 0.2, 50 samples held, then on up.
        for law in [AnchorLaw::Kano, AnchorLaw::Choudhury] {
            let m = map(law, s, j);
            let mut st = m.at_rest(0.0);
            let mut u = 0.0;
            for _ in 0..2000 {
                u += 1e-4;
                m.update(&mut st, u);
            }
            let held = m.update(&mut st, u);
            for _ in 0..50 {
                assert_eq!(
                    m.update(&mut st, u),
                    held,
                    "{law:?} moved on a halted command"
                );
            }
            let mut resumed_at = None;
            for i in 1..=400 {
                let y = m.update(&mut st, u + 1e-4 * f64::from(i));
                if y != held {
                    resumed_at = Some(1e-4 * f64::from(i));
                    break;
                }
            }
            let r = resumed_at.expect("resumed");
            assert!((r - j).abs() < 1.5e-4, "{law:?} resumed after {r}, J = {j}");
        }
        let kano = map(AnchorLaw::Kano, s, j);
        let chou = map(AnchorLaw::Choudhury, s, j);
        let (mut sk, mut sc) = (kano.at_rest(0.0), chou.at_rest(0.0));
        let (mut yk, mut yc) = (0.0, 0.0);
        for i in 0..6000 {
            let t = f64::from(i);
            let u = if i < 1000 {
                3e-4 * t
            } else {
                0.3 + 2e-5 * (t - 1000.0) + 0.01 * (0.5 * t).sin()
            };
            yk = kano.update(&mut sk, u);
            yc = chou.update(&mut sc, u);
        }
        // The ramp carried the command 0.1 on: Kano followed, Choudhury
        // stayed where the dither caught it.
        assert!(yk > 0.37, "Kano: {yk}");
        assert!(yc < 0.31, "Choudhury: {yc}");
    }

    /// S = J = 0: both laws are the identity once the valve has moved.
    #[test]
    fn anchored_maps_without_band_follow_the_command() {
        for law in [AnchorLaw::Kano, AnchorLaw::Choudhury] {
            let m = map(law, 0.0, 0.0);
            let mut st = m.at_rest(0.0);
            for u in [0.1, -0.2, 0.2, 0.25, -0.3] {
                assert_eq!(m.update(&mut st, u), u, "{law:?}");
            }
        }
    }

    /// A spool restart moves a stuck valve's output and not its anchor; a
    /// moving valve follows its command at the next sample.
    #[test]
    fn a_restart_moves_a_stuck_output_and_not_the_anchor() {
        let m = map(AnchorLaw::Kano, 0.03, 0.01);
        let mut st = m.at_rest(0.0);
        for i in 1..=1000 {
            m.update(&mut st, 1e-4 * f64::from(i));
        }
        // Turn: stuck at the top (0.1 − 0.01 = 0.09).
        assert!((m.update(&mut st, 0.0999) - 0.09).abs() < 1e-12);
        st.put_output(0.085);
        assert_eq!(m.update(&mut st, 0.0995), 0.085);
        // Back by more than S from the anchor 0.1: moving down.
        let y = m.update(&mut st, 0.069);
        assert!((y - (0.069 + 0.01)).abs() < 1e-12, "{y}");
    }
}
