//! Shared test support: deterministic signals, a second-order system, and the
//! runner of the Python peers.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

pub const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// Uniform time grid of `n` samples at `fs_hz` from 0.
pub fn time_grid(n: usize, fs_hz: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 / fs_hz).collect()
}

/// Deterministic Gaussian-ish noise (xorshift64*, sum of 4 uniforms, scaled
/// to unit variance).
pub struct Noise(u64);
impl Noise {
    pub fn new(seed: u64) -> Self {
        Noise(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn gauss(&mut self) -> f64 {
        // Sum of 4 U(0,1): mean 2, variance 1/3.
        let s: f64 = (0..4).map(|_| self.uniform()).sum();
        (s - 2.0) * 3f64.sqrt()
    }
    pub fn vec(&mut self, n: usize, sigma: f64) -> Vec<f64> {
        (0..n).map(|_| sigma * self.gauss()).collect()
    }
}

/// Closed-form unit step response of `wn² / (s² + 2ζ wn s + wn²)` at `t ≥ 0`.
pub fn second_order_step(wn: f64, zeta: f64, t: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    if zeta < 1.0 {
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
    } else if zeta == 1.0 {
        1.0 - (-wn * t).exp() * (1.0 + wn * t)
    } else {
        let r = (zeta * zeta - 1.0).sqrt();
        let (p1, p2) = (wn * (zeta - r), wn * (zeta + r));
        1.0 - (p2 * (-p1 * t).exp() - p1 * (-p2 * t).exp()) / (p2 - p1)
    }
}

/// Analytic frequency response of `wn² / (s² + 2ζ wn s + wn²)` at `f_hz`:
/// (gain, phase_deg in (-180, 0]).
pub fn second_order_frf(wn: f64, zeta: f64, f_hz: f64) -> (f64, f64) {
    let w = TWO_PI * f_hz;
    let re = wn * wn - w * w;
    let im = 2.0 * zeta * wn * w;
    let gain = wn * wn / (re * re + im * im).sqrt();
    (gain, -im.atan2(re).to_degrees())
}

/// RK4 simulation of `x'' = wn² (u(t) - x) - 2ζ wn x'` from rest, sampled at
/// `t` (uniform), `substeps` RK4 steps per sample, `u` evaluated in
/// continuous time.
pub fn simulate_second_order(
    wn: f64,
    zeta: f64,
    u: impl Fn(f64) -> f64,
    t: &[f64],
    substeps: usize,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(t.len());
    let (mut x, mut v) = (0.0f64, 0.0f64);
    let f = |tt: f64, x: f64, v: f64| (v, wn * wn * (u(tt) - x) - 2.0 * zeta * wn * v);
    out.push(x);
    for w in t.windows(2) {
        let h = (w[1] - w[0]) / substeps as f64;
        let mut tt = w[0];
        for _ in 0..substeps {
            let (k1x, k1v) = f(tt, x, v);
            let (k2x, k2v) = f(tt + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v);
            let (k3x, k3v) = f(tt + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v);
            let (k4x, k4v) = f(tt + h, x + h * k3x, v + h * k3v);
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            tt += h;
        }
        out.push(x);
    }
    out
}

/// Discrete second-order filter of a sampled input (the same ODE, input held
/// linearly between samples), used where the input is only known at samples.
pub fn filter_second_order(wn: f64, zeta: f64, t: &[f64], u: &[f64], substeps: usize) -> Vec<f64> {
    let dt = t[1] - t[0];
    let t0 = t[0];
    let n = u.len();
    simulate_second_order(
        wn,
        zeta,
        |tt| {
            let p = ((tt - t0) / dt).max(0.0);
            let i = (p.floor() as usize).min(n - 1);
            let j = (i + 1).min(n - 1);
            let w = p - i as f64;
            u[i] + w * (u[j] - u[i])
        },
        t,
        substeps,
    )
}

/// Runs the committed Python peer `analysis/tests/py/<script>` with `stdin`
/// as its standard input and extra `args`, and parses its JSON output. Panics
/// (fails the test) when python3 or a package is missing, saying to run
/// `scripts/setup`: a cross-check never skips silently.
pub fn run_python(script: &str, stdin: &serde_json::Value, args: &[&str]) -> serde_json::Value {
    let path: PathBuf = [env!("CARGO_MANIFEST_DIR"), "tests", "py", script]
        .iter()
        .collect();
    let mut child = Command::new("python3")
        .arg(&path)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("cannot start python3 ({e}): install Python 3 and run scripts/setup")
        });
    let body = serde_json::to_vec(stdin).expect("serialise peer input");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(&body)
        .expect("write to python3");
    let out = child.wait_with_output().expect("wait for python3");
    assert!(
        out.status.success(),
        "Python peer {script} failed ({}): {} -- run scripts/setup to install the packages of requirements-test.txt",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("peer printed JSON")
}

/// `v` as a Vec<f64> (panics on a non-array).
pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// One block of a synthetic test programme (demand in deg).
#[derive(Debug, Clone, Copy)]
pub enum Block {
    /// Hold the current level for `dur_s`.
    Hold { dur_s: f64 },
    /// Step to `level_deg`, then hold for `dur_s`.
    Step { level_deg: f64, dur_s: f64 },
    /// `periods` of `amp_deg sin(2π f (t - t0))` about the current level.
    Dwell {
        freq_hz: f64,
        amp_deg: f64,
        periods: f64,
    },
    /// Linear chirp `f0 → f1` over `dur_s` about the current level.
    Chirp {
        f0_hz: f64,
        f1_hz: f64,
        amp_deg: f64,
        dur_s: f64,
    },
}

/// A test programme as a continuous-time demand.
pub struct Programme {
    /// (start time, level before, block)
    blocks: Vec<(f64, f64, Block)>,
    pub duration_s: f64,
}

impl Programme {
    pub fn new(blocks: &[Block]) -> Self {
        let (mut t0, mut level) = (0.0, 0.0);
        let mut out = Vec::new();
        for &b in blocks {
            out.push((t0, level, b));
            t0 += match b {
                Block::Hold { dur_s } => dur_s,
                Block::Step { level_deg, dur_s } => {
                    level = level_deg;
                    dur_s
                }
                Block::Dwell {
                    freq_hz, periods, ..
                } => periods / freq_hz,
                Block::Chirp { dur_s, .. } => dur_s,
            };
        }
        Programme {
            blocks: out,
            duration_s: t0,
        }
    }

    /// The demand at time `t` [deg].
    pub fn demand(&self, t: f64) -> f64 {
        let i = self.blocks.partition_point(|b| b.0 <= t).saturating_sub(1);
        let (t0, level, b) = self.blocks[i];
        let tau = t - t0;
        match b {
            Block::Hold { .. } => level,
            Block::Step { level_deg, .. } => level_deg,
            Block::Dwell {
                freq_hz, amp_deg, ..
            } => level + amp_deg * (TWO_PI * freq_hz * tau).sin(),
            Block::Chirp {
                f0_hz,
                f1_hz,
                amp_deg,
                dur_s,
            } => {
                let k = (f1_hz - f0_hz) / dur_s;
                level + amp_deg * (TWO_PI * (f0_hz * tau + 0.5 * k * tau * tau)).sin()
            }
        }
    }
}

/// A simulated run: channels at `fs_hz` of a second-order axis (`wn`, `zeta`)
/// following `prog`, with `pos` noise `sigma_deg`; `dp_demand` and `dp` from a
/// stand-in inner loop (`dp_demand` = 50 bar/deg × error, `dp` = 0.9 ×
/// dp_demand plus 0.2 bar noise).
pub struct SimRun {
    pub t: Vec<f64>,
    pub demand_pos: Vec<f64>,
    pub pos: Vec<f64>,
    pub vel: Vec<f64>,
    pub dp_demand: Vec<f64>,
    pub dp: Vec<f64>,
}

pub fn simulate_run(
    prog: &Programme,
    fs_hz: f64,
    wn: f64,
    zeta: f64,
    sigma_deg: f64,
    seed: u64,
) -> SimRun {
    let n = (prog.duration_s * fs_hz).floor() as usize;
    let t = time_grid(n, fs_hz);
    let demand_pos: Vec<f64> = t.iter().map(|&ti| prog.demand(ti)).collect();
    // RK4 with the demand in continuous time, two steps per sample.
    let (mut x, mut v) = (0.0f64, 0.0f64);
    let mut pos = Vec::with_capacity(n);
    let mut vel = Vec::with_capacity(n);
    let f = |tt: f64, x: f64, v: f64| (v, wn * wn * (prog.demand(tt) - x) - 2.0 * zeta * wn * v);
    let h = 0.5 / fs_hz;
    for &ti in &t {
        pos.push(x);
        vel.push(v);
        let mut tt = ti;
        for _ in 0..2 {
            // The demand is piecewise: evaluate the right-hand limit at a
            // block start so a step at a sample acts from that sample on.
            let (k1x, k1v) = f(tt, x, v);
            let (k2x, k2v) = f(tt + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v);
            let (k3x, k3v) = f(tt + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v);
            let (k4x, k4v) = f(tt + h * (1.0 - 1e-12), x + h * k3x, v + h * k3v);
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            tt += h;
        }
    }
    let mut nz = Noise::new(seed);
    let pos: Vec<f64> = pos
        .into_iter()
        .map(|p| p + sigma_deg * nz.gauss())
        .collect();
    let dp_demand: Vec<f64> = demand_pos
        .iter()
        .zip(&pos)
        .map(|(d, p)| 50.0 * (d - p))
        .collect();
    let dp: Vec<f64> = dp_demand
        .iter()
        .map(|p| 0.9 * p + 0.2 * nz.gauss())
        .collect();
    SimRun {
        t,
        demand_pos,
        pos,
        vel,
        dp_demand,
        dp,
    }
}

/// Logarithmic chirp `amp sin(2π f0 (e^{kt} − 1)/k)`, `k = ln(f1/f0)/dur`,
/// zero before `t = 0` (the plant's `chirp` procedure over its duration).
pub fn log_chirp(f0_hz: f64, f1_hz: f64, dur_s: f64, amp: f64) -> impl Fn(f64) -> f64 {
    let k = (f1_hz / f0_hz).ln() / dur_s;
    move |t: f64| {
        if t < 0.0 {
            0.0
        } else {
            amp * (TWO_PI * f0_hz * ((k * t).exp() - 1.0) / k).sin()
        }
    }
}

/// Frequency \[Hz\] of the resonance peak of `wn² / (s² + 2ζ wn s + wn²)`,
/// `fn sqrt(1 − 2ζ²)`, and its height `1 / (2ζ sqrt(1 − ζ²))` (ζ < 1/√2).
pub fn second_order_peak(wn: f64, zeta: f64) -> (f64, f64) {
    (
        wn / TWO_PI * (1.0 - 2.0 * zeta * zeta).sqrt(),
        1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt()),
    )
}
