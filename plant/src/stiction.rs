//! Data-driven two-parameter valve stiction on the spool command.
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
