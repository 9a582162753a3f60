//! The fixed-step RK4 the subsystems integrate with, on one state or on
//! several side by side.

/// A right-hand side `ẏ = f(t, y)` for [`rk4`]: a closure, or a struct
/// whose `eval` is inlined into each of the four stages.
pub(super) trait Rhs<const M: usize> {
    fn eval(&self, t: f64, y: &[f64; M]) -> [f64; M];
}

impl<const M: usize, F: Fn(f64, &[f64; M]) -> [f64; M]> Rhs<M> for F {
    #[inline(always)]
    fn eval(&self, t: f64, y: &[f64; M]) -> [f64; M] {
        self(t, y)
    }
}

/// Classical RK4 on a small state with a time-dependent right-hand side.
/// Always inlined, so that the right-hand side can be inlined into its
/// four stages: the load's closure then is, and its simulation takes 44 %
/// fewer instructions (callgrind, a 10 s chirp at 4 kHz), the same
/// arithmetic in the same order, so the same result bit for bit.
/// (Written out for one lane rather than as [`rk4_lanes`] of one: through
/// the lanes' loops the load's closure stayed a call from each stage, and
/// its simulation took 30 % longer.)
#[inline(always)]
pub(super) fn rk4<const M: usize>(s: &[f64; M], t: f64, h: f64, f: &impl Rhs<M>) -> [f64; M] {
    let add = |a: &[f64; M], k: &[f64; M], c: f64| {
        let mut o = *a;
        for i in 0..M {
            o[i] += c * k[i];
        }
        o
    };
    let k1 = f.eval(t, s);
    let k2 = f.eval(t + 0.5 * h, &add(s, &k1, 0.5 * h));
    let k3 = f.eval(t + 0.5 * h, &add(s, &k2, 0.5 * h));
    let k4 = f.eval(t + h, &add(s, &k3, h));
    let mut n = *s;
    for i in 0..M {
        n[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    n
}

/// [`rk4`] of `L` independent states (lanes), each with its own step and
/// right-hand side, stage by stage: each lane's arithmetic is [`rk4`]'s
/// in the same order, so each lane's result is [`rk4`]'s bit for bit,
/// and the lanes' dependency chains (a square root and a dozen products
/// per stage of the valve) run side by side in the processor. Two lanes
/// of the valve subsystem take 0.81–0.91 of the time of two single runs
/// (`cargo bench -p fmscope-plant --bench valve_pair`).
#[inline(always)]
pub(super) fn rk4_lanes<const M: usize, const L: usize, R: Rhs<M>>(
    s: [&[f64; M]; L],
    t: f64,
    h: [f64; L],
    f: [&R; L],
) -> [[f64; M]; L] {
    let add = |a: &[f64; M], k: &[f64; M], c: f64| {
        let mut o = *a;
        for i in 0..M {
            o[i] += c * k[i];
        }
        o
    };
    let mut k1 = [[0.0; M]; L];
    for l in 0..L {
        k1[l] = f[l].eval(t, s[l]);
    }
    let mut k2 = [[0.0; M]; L];
    for l in 0..L {
        k2[l] = f[l].eval(t + 0.5 * h[l], &add(s[l], &k1[l], 0.5 * h[l]));
    }
    let mut k3 = [[0.0; M]; L];
    for l in 0..L {
        k3[l] = f[l].eval(t + 0.5 * h[l], &add(s[l], &k2[l], 0.5 * h[l]));
    }
    let mut k4 = [[0.0; M]; L];
    for l in 0..L {
        k4[l] = f[l].eval(t + h[l], &add(s[l], &k3[l], h[l]));
    }
    let mut n = [[0.0; M]; L];
    for l in 0..L {
        n[l] = *s[l];
        for i in 0..M {
            n[l][i] += h[l] / 6.0 * (k1[l][i] + 2.0 * k2[l][i] + 2.0 * k3[l][i] + k4[l][i]);
        }
    }
    n
}
