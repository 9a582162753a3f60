//! The test procedures, as demand generators: the same grammar and meaning
//! as fmscope's `--test` (angles in degrees, frequencies in Hz, times in s):
//!
//! - `step A`: the demand jumps from 0 to `A` at [`STEP_TIME_S`] (velocity
//!   and acceleration demands stay 0);
//! - `sine F A`: `A·sin(2πFt)` from t = 0;
//! - `chirp F0 F1 A D`: `A·sin φ(t)` with the instantaneous frequency rising
//!   geometrically, `f(t) = F0·(F1/F0)^(t/D)`, so
//!   `φ(t) = 2π·F0·D·((F1/F0)^(t/D) − 1)/ln(F1/F0)`; after `D` it goes on
//!   at `F1`;
//! - `multisine F0 F1 A D`: the harmonics `k·F0`, `k = 1 … ⌊F1/F0⌋`, of
//!   equal amplitude with Schroeder's phases `φ_k = −π·k·(k − 1)/K`
//!   (Schroeder, IEEE Trans. Inf. Theory 16, 1970), scaled so that its peak
//!   over one period is `A`; periodic in `1/F0` (`D` is the run length the
//!   caller uses).

use std::f64::consts::PI;

/// Time of the step of `step A` [s] (the same as fmscope's, so that runs
/// of either line up).
pub const STEP_TIME_S: f64 = 0.1;

/// A demand sample [deg, deg/s, deg/s²].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DemandSample {
    pub pos_deg: f64,
    pub vel_deg_s: f64,
    pub acc_deg_s2: f64,
}

/// One test procedure.
#[derive(Debug, Clone, PartialEq)]
pub enum TestDemand {
    Step {
        amp_deg: f64,
    },
    Sine {
        freq_hz: f64,
        amp_deg: f64,
    },
    Chirp {
        f0_hz: f64,
        f1_hz: f64,
        amp_deg: f64,
        duration_s: f64,
    },
    Multisine {
        f0_hz: f64,
        amp_deg: f64,
        /// Harmonic numbers and phases.
        phases: Vec<(f64, f64)>,
        /// 1 / the unscaled sum's peak.
        scale: f64,
    },
}

fn number(word: Option<&str>, what: &str, test: &str) -> Result<f64, String> {
    let w = word.ok_or_else(|| format!("test `{test}`: {what} is missing"))?;
    let v: f64 = w
        .parse()
        .map_err(|_| format!("test `{test}`: {what} `{w}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("test `{test}`: {what} must be finite, got {w}"));
    }
    Ok(v)
}

fn positive(v: f64, what: &str, test: &str) -> Result<f64, String> {
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("test `{test}`: {what} must be > 0, got {v}"))
    }
}

impl TestDemand {
    /// Parse the grammar.
    pub fn parse(test: &str) -> Result<Self, String> {
        let mut w = test.split_whitespace();
        let kind = w
            .next()
            .ok_or_else(|| "empty test; expected `step A`, `sine F A`, `chirp F0 F1 A D` or `multisine F0 F1 A D`".to_string())?;
        let d = match kind {
            "step" => Self::Step {
                amp_deg: number(w.next(), "the amplitude [deg]", test)?,
            },
            "sine" => Self::Sine {
                freq_hz: positive(
                    number(w.next(), "the frequency [Hz]", test)?,
                    "the frequency",
                    test,
                )?,
                amp_deg: number(w.next(), "the amplitude [deg]", test)?,
            },
            "chirp" | "multisine" => {
                let f0 = positive(number(w.next(), "F0 [Hz]", test)?, "F0", test)?;
                let f1 = positive(number(w.next(), "F1 [Hz]", test)?, "F1", test)?;
                let amp = number(w.next(), "the amplitude [deg]", test)?;
                let dur = positive(
                    number(w.next(), "the duration [s]", test)?,
                    "the duration",
                    test,
                )?;
                if f1 < f0 {
                    return Err(format!("test `{test}`: F1 ({f1}) must be ≥ F0 ({f0})"));
                }
                if kind == "chirp" {
                    Self::Chirp {
                        f0_hz: f0,
                        f1_hz: f1,
                        amp_deg: amp,
                        duration_s: dur,
                    }
                } else {
                    Self::multisine(f0, f1, amp)
                }
            }
            other => {
                return Err(format!(
                    "test `{test}`: unknown procedure `{other}`; expected step, sine, chirp or multisine"
                ));
            }
        };
        if let Some(extra) = w.next() {
            return Err(format!("test `{test}`: unexpected `{extra}` at the end"));
        }
        Ok(d)
    }

    fn multisine(f0: f64, f1: f64, amp: f64) -> Self {
        let k_max = ((f1 / f0) + 1e-9).floor().max(1.0) as usize;
        let kf = k_max as f64;
        let phases: Vec<(f64, f64)> = (1..=k_max)
            .map(|k| {
                let k = k as f64;
                (k, -PI * k * (k - 1.0) / kf)
            })
            .collect();
        // Peak of the unit-amplitude sum over one period, on a grid fine
        // enough for its highest harmonic (64 points per cycle of it).
        let n = (64 * k_max).max(4096);
        let peak = (0..n)
            .map(|i| {
                let th = 2.0 * PI * i as f64 / n as f64;
                phases
                    .iter()
                    .map(|(k, p)| (k * th + p).sin())
                    .sum::<f64>()
                    .abs()
            })
            .fold(0.0, f64::max);
        Self::Multisine {
            f0_hz: f0,
            amp_deg: amp,
            phases,
            scale: 1.0 / peak,
        }
    }

    /// The demand at time `t_s`.
    pub fn at(&self, t_s: f64) -> DemandSample {
        match self {
            Self::Step { amp_deg } => DemandSample {
                pos_deg: if t_s >= STEP_TIME_S { *amp_deg } else { 0.0 },
                ..Default::default()
            },
            Self::Sine { freq_hz, amp_deg } => {
                let w = 2.0 * PI * freq_hz;
                let (s, c) = (w * t_s).sin_cos();
                DemandSample {
                    pos_deg: amp_deg * s,
                    vel_deg_s: amp_deg * w * c,
                    acc_deg_s2: -amp_deg * w * w * s,
                }
            }
            Self::Chirp {
                f0_hz,
                f1_hz,
                amp_deg,
                duration_s,
            } => {
                let ratio = f1_hz / f0_hz;
                let (phi, dphi, ddphi) = if ratio <= 1.0 + 1e-12 {
                    (2.0 * PI * f0_hz * t_s, 2.0 * PI * f0_hz, 0.0)
                } else {
                    let l = ratio.ln();
                    let sweep = |t: f64| {
                        let g = ratio.powf(t / duration_s);
                        (
                            2.0 * PI * f0_hz * duration_s * (g - 1.0) / l,
                            2.0 * PI * f0_hz * g,
                            2.0 * PI * f0_hz * g * l / duration_s,
                        )
                    };
                    if t_s <= *duration_s {
                        sweep(t_s)
                    } else {
                        let (p_end, _, _) = sweep(*duration_s);
                        (
                            p_end + 2.0 * PI * f1_hz * (t_s - duration_s),
                            2.0 * PI * f1_hz,
                            0.0,
                        )
                    }
                };
                let (s, c) = phi.sin_cos();
                DemandSample {
                    pos_deg: amp_deg * s,
                    vel_deg_s: amp_deg * c * dphi,
                    acc_deg_s2: amp_deg * (c * ddphi - s * dphi * dphi),
                }
            }
            Self::Multisine {
                f0_hz,
                amp_deg,
                phases,
                scale,
            } => {
                let w0 = 2.0 * PI * f0_hz;
                let a = amp_deg * scale;
                let mut d = DemandSample::default();
                for (k, p) in phases {
                    let w = k * w0;
                    let (s, c) = (w * t_s + p).sin_cos();
                    d.pos_deg += a * s;
                    d.vel_deg_s += a * w * c;
                    d.acc_deg_s2 -= a * w * w * s;
                }
                d
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammar_and_errors() {
        assert_eq!(
            TestDemand::parse("step 10").unwrap(),
            TestDemand::Step { amp_deg: 10.0 }
        );
        for bad in [
            "",
            "step",
            "sine 1",
            "sine x 1",
            "chirp 5 1 1 5",
            "ramp 1",
            "step 1 2",
            "sine -1 1",
        ] {
            let e = TestDemand::parse(bad).unwrap_err();
            assert!(e.contains("test") || e.contains("empty"), "{bad}: {e}");
        }
    }

    /// The chirp's velocity is the derivative of its position, and its
    /// frequency at D is F1.
    #[test]
    fn chirp_is_consistent() {
        let c = TestDemand::parse("chirp 1 80 1 5").unwrap();
        let h = 1e-6;
        for t in [0.3, 2.0, 4.9, 6.0] {
            let d = c.at(t);
            let num = (c.at(t + h).pos_deg - c.at(t - h).pos_deg) / (2.0 * h);
            assert!(
                (num - d.vel_deg_s).abs() < 1e-4 * (1.0 + d.vel_deg_s.abs()),
                "{t}"
            );
        }
    }

    /// The multisine peaks at A and repeats with 1/F0.
    #[test]
    fn multisine_peak_and_period() {
        let m = TestDemand::parse("multisine 1 60 1.5 4").unwrap();
        let peak = (0..100_000)
            .map(|i| m.at(i as f64 * 1e-5).pos_deg.abs())
            .fold(0.0, f64::max);
        assert!((peak - 1.5).abs() < 0.01, "{peak}");
        assert!((m.at(0.37).pos_deg - m.at(1.37).pos_deg).abs() < 1e-9);
    }
}
