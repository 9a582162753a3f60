//! The seed's test procedures (seed 2.1.1, 2.2, 4.3) as demand generators.
//!
//! Grammar of `--test` (angles in degrees, frequencies in Hz, times in s):
//! `step AMP_DEG`, `sine FREQ_HZ AMP_DEG`, `chirp F0_HZ F1_HZ AMP_DEG DURATION_S`,
//! `multisine F0_HZ F1_HZ AMP_DEG DURATION_S`, `peak-rate`,
//! `inner-stiction FREQ_HZ AMP_V`, `replay FILE`.

use std::f64::consts::PI;

use crate::PlantError;

/// The grammar, as shown in error messages.
pub const GRAMMAR: &str = "`step AMP_DEG`, `sine FREQ_HZ AMP_DEG`, `chirp F0_HZ F1_HZ AMP_DEG DURATION_S`, \
`multisine F0_HZ F1_HZ AMP_DEG DURATION_S`, `peak-rate`, `inner-stiction FREQ_HZ AMP_V`, `replay FILE`";

/// Time of the step in `step` and `peak-rate` [s].
pub const STEP_TIME_S: f64 = 0.1;

/// One test procedure.
#[derive(Debug, Clone, PartialEq)]
pub enum Procedure {
    /// Step of `amp_deg` at [`STEP_TIME_S`] (seed 2.2.2).
    Step { amp_deg: f64 },
    /// Sine dwell `amp_deg·sin(2π f t)` (seed 2.1.1, 2.2.3).
    Sine { freq_hz: f64, amp_deg: f64 },
    /// Logarithmic sweep from `f0_hz` to `f1_hz` over `duration_s`.
    Chirp {
        f0_hz: f64,
        f1_hz: f64,
        amp_deg: f64,
        duration_s: f64,
    },
    /// Schroeder-phased multisine on the harmonics of `f0_hz` up to `f1_hz`,
    /// scaled to a peak of `amp_deg`; periodic with period 1/f0.
    Multisine {
        f0_hz: f64,
        f1_hz: f64,
        amp_deg: f64,
        duration_s: f64,
    },
    /// The 90° step with the limiter off (seed 2.2.1).
    PeakRate,
    /// Outer loops open, sine of `amp_v` (pressure-demand volts) on the
    /// pressure loop (seed Fig. 2–4).
    InnerStiction { freq_hz: f64, amp_v: f64 },
    /// The demand columns of a log (an HWIL profile); the CLI reads the file
    /// and hands over the samples, the plant does no I/O.
    Replay { path: String },
}

impl Procedure {
    /// Parse the `--test` grammar.
    pub fn parse(arg: &str) -> Result<Self, PlantError> {
        let all: Vec<&str> = arg.split_whitespace().collect();
        let Some((&verb, rest)) = all.split_first() else {
            return Err(test_error(arg, "empty test".into()));
        };
        let w = Words { arg, verb, rest };
        Ok(match verb {
            "step" => {
                let v = w.nums(1, &["AMP_DEG"])?;
                if v[0] == 0.0 {
                    return Err(w.bad("AMP_DEG must not be 0".into()));
                }
                Self::Step { amp_deg: v[0] }
            }
            "sine" => {
                let v = w.nums(2, &["FREQ_HZ", "AMP_DEG"])?;
                Self::Sine {
                    freq_hz: w.positive(v[0], "FREQ_HZ")?,
                    amp_deg: w.positive(v[1], "AMP_DEG")?,
                }
            }
            "chirp" | "multisine" => w.sweep()?,
            "peak-rate" => {
                w.nums(0, &[])?;
                Self::PeakRate
            }
            "inner-stiction" => {
                let v = w.nums(2, &["FREQ_HZ", "AMP_V"])?;
                Self::InnerStiction {
                    freq_hz: w.positive(v[0], "FREQ_HZ")?,
                    amp_v: w.positive(v[1], "AMP_V")?,
                }
            }
            "replay" => {
                if rest.len() != 1 {
                    return Err(w.bad("`replay` takes one FILE".into()));
                }
                Self::Replay {
                    path: rest[0].into(),
                }
            }
            other => return Err(w.bad(format!("unknown test `{other}`"))),
        })
    }

    /// Default duration of the test [s].
    pub fn default_duration_s(&self) -> f64 {
        match self {
            Self::Step { .. } | Self::PeakRate => 1.0,
            Self::Sine { freq_hz, .. } | Self::InnerStiction { freq_hz, .. } => {
                (5.0 / freq_hz).max(2.0)
            }
            Self::Chirp { duration_s, .. } | Self::Multisine { duration_s, .. } => *duration_s,
            Self::Replay { .. } => 0.0,
        }
    }

    /// Whether the command limiter is bypassed (peak-rate test).
    pub fn bypasses_limiter(&self) -> bool {
        matches!(self, Self::PeakRate)
    }
}

/// A `--test` argument's error, with the grammar.
fn test_error(arg: &str, reason: String) -> PlantError {
    PlantError::Test {
        arg: arg.into(),
        reason,
        grammar: GRAMMAR,
    }
}

/// The words of one `--test` argument: its verb and the arguments after it.
struct Words<'a> {
    arg: &'a str,
    verb: &'a str,
    rest: &'a [&'a str],
}

impl Words<'_> {
    fn bad(&self, reason: String) -> PlantError {
        test_error(self.arg, reason)
    }

    /// Exactly `n` finite numbers, named `names` in the messages.
    fn nums(&self, n: usize, names: &[&str]) -> Result<Vec<f64>, PlantError> {
        if self.rest.len() != n {
            return Err(self.bad(format!(
                "`{}` takes {n} argument(s) ({}), got {}",
                self.verb,
                names.join(" "),
                self.rest.len()
            )));
        }
        self.rest
            .iter()
            .zip(names)
            .map(|(w, name)| match w.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(self.bad(format!("{name} `{w}` is not a finite number"))),
            })
            .collect()
    }

    fn positive(&self, v: f64, name: &str) -> Result<f64, PlantError> {
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.bad(format!("{name} must be > 0, got {v}")))
        }
    }

    /// `chirp` or `multisine`: a band, an amplitude and a duration; a
    /// multisine's duration holds a whole period of its fundamental and its
    /// band a bounded number of harmonics.
    fn sweep(&self) -> Result<Procedure, PlantError> {
        let v = self.nums(4, &["F0_HZ", "F1_HZ", "AMP_DEG", "DURATION_S"])?;
        let (f0_hz, f1_hz) = (self.positive(v[0], "F0_HZ")?, self.positive(v[1], "F1_HZ")?);
        if f1_hz <= f0_hz {
            return Err(self.bad(format!("F1_HZ ({f1_hz}) must exceed F0_HZ ({f0_hz})")));
        }
        let amp_deg = self.positive(v[2], "AMP_DEG")?;
        let duration_s = self.positive(v[3], "DURATION_S")?;
        if self.verb == "chirp" {
            return Ok(Procedure::Chirp {
                f0_hz,
                f1_hz,
                amp_deg,
                duration_s,
            });
        }
        if duration_s * f0_hz < 1.0 {
            return Err(self.bad(format!(
                "DURATION_S must hold at least one period 1/F0_HZ = {} s",
                1.0 / f0_hz
            )));
        }
        if f1_hz / f0_hz > 5000.0 {
            return Err(self.bad("at most 5000 harmonics of F0_HZ up to F1_HZ".into()));
        }
        Ok(Procedure::Multisine {
            f0_hz,
            f1_hz,
            amp_deg,
            duration_s,
        })
    }
}

/// A demand sample: displacement [deg], velocity [deg/s], acceleration [deg/s²].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Demand {
    pub pos_deg: f64,
    pub vel_deg_s: f64,
    pub acc_deg_s2: f64,
}

/// A demand profile given as samples (from `replay FILE`).
#[derive(Debug, Clone, PartialEq)]
pub struct SampledDemand {
    pub t_s: Vec<f64>,
    pub pos_deg: Vec<f64>,
    /// Optional; differenced from `pos_deg` when absent.
    pub vel_deg_s: Option<Vec<f64>>,
    /// Optional; differenced from the velocity when absent.
    pub acc_deg_s2: Option<Vec<f64>>,
}

/// Evaluates a procedure's demand at any time.
#[derive(Debug, Clone)]
pub(crate) enum Generator {
    Step {
        amp_deg: f64,
        t_step_s: f64,
    },
    Sine {
        w: f64,
        amp_deg: f64,
    },
    Chirp {
        f0_hz: f64,
        k: f64,
        amp_deg: f64,
        /// End of the sweep [s]; after it the demand goes on at f1.
        end_s: f64,
    },
    Multisine {
        w0: f64,
        phases: Vec<f64>,
        scale: f64,
    },
    /// No displacement demand (inner-loop test).
    Zero,
    Sampled {
        t_s: Vec<f64>,
        pos: Vec<f64>,
        vel: Vec<f64>,
        acc: Vec<f64>,
    },
}

impl Generator {
    pub(crate) fn new(p: &Procedure, replay: Option<&SampledDemand>) -> Result<Self, PlantError> {
        Ok(match p {
            Procedure::Step { amp_deg } => Self::Step {
                amp_deg: *amp_deg,
                t_step_s: STEP_TIME_S,
            },
            Procedure::PeakRate => Self::Step {
                amp_deg: 90.0,
                t_step_s: STEP_TIME_S,
            },
            Procedure::Sine { freq_hz, amp_deg } => Self::Sine {
                w: 2.0 * PI * freq_hz,
                amp_deg: *amp_deg,
            },
            Procedure::Chirp {
                f0_hz,
                f1_hz,
                amp_deg,
                duration_s: d,
            } => Self::Chirp {
                f0_hz: *f0_hz,
                k: (f1_hz / f0_hz).ln() / d,
                amp_deg: *amp_deg,
                end_s: *d,
            },
            Procedure::Multisine {
                f0_hz,
                f1_hz,
                amp_deg,
                ..
            } => {
                let n = (f1_hz / f0_hz).floor() as usize;
                // Schroeder phases keep the crest factor low.
                let phases: Vec<f64> = (1..=n)
                    .map(|k| -PI * (k * (k - 1)) as f64 / n as f64)
                    .collect();
                let w0 = 2.0 * PI * f0_hz;
                let mut g = Self::Multisine {
                    w0,
                    phases,
                    scale: 1.0,
                };
                // Scale so that the peak over one period is `amp_deg`.
                let period = 1.0 / f0_hz;
                let m = 8192.max(16 * n);
                let peak = (0..m)
                    .map(|i| g.at(period * i as f64 / m as f64).pos_deg.abs())
                    .fold(0.0_f64, f64::max);
                if let Self::Multisine { scale, .. } = &mut g {
                    *scale = amp_deg / peak;
                }
                g
            }
            Procedure::InnerStiction { .. } => Self::Zero,
            Procedure::Replay { path } => {
                let s = replay.ok_or_else(|| PlantError::Test {
                    arg: format!("replay {path}"),
                    reason: "the demand samples of the file were not supplied".into(),
                    grammar: GRAMMAR,
                })?;
                Self::sampled(s, path)?
            }
        })
    }

    fn sampled(s: &SampledDemand, path: &str) -> Result<Self, PlantError> {
        let bad = |reason: String| PlantError::Test {
            arg: format!("replay {path}"),
            reason,
            grammar: GRAMMAR,
        };
        let n = s.t_s.len();
        if n < 2 || s.pos_deg.len() != n {
            return Err(bad(format!(
                "needs at least 2 samples of `t` and `demand_pos` of equal length (got {} and {})",
                n,
                s.pos_deg.len()
            )));
        }
        for i in 0..n {
            if !s.t_s[i].is_finite() || !s.pos_deg[i].is_finite() {
                return Err(bad(format!("non-finite `t` or `demand_pos` at row {i}")));
            }
            if i > 0 && s.t_s[i] <= s.t_s[i - 1] {
                return Err(bad(format!("`t` is not strictly increasing at row {i}")));
            }
        }
        let diff = |y: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                    (y[b] - y[a]) / (s.t_s[b] - s.t_s[a])
                })
                .collect()
        };
        let checked = |v: &Option<Vec<f64>>, name: &str| -> Result<Option<Vec<f64>>, PlantError> {
            match v {
                Some(v) if v.len() != n => {
                    Err(bad(format!("`{name}` has {} rows, `t` has {n}", v.len())))
                }
                Some(v) if v.iter().any(|x| !x.is_finite()) => {
                    Err(bad(format!("`{name}` has a non-finite value")))
                }
                other => Ok(other.clone()),
            }
        };
        let vel = checked(&s.vel_deg_s, "demand_vel")?.unwrap_or_else(|| diff(&s.pos_deg));
        let acc = checked(&s.acc_deg_s2, "demand_acc")?.unwrap_or_else(|| diff(&vel));
        // Replay starts at the file's first time.
        let t0 = s.t_s[0];
        Ok(Self::Sampled {
            t_s: s.t_s.iter().map(|t| t - t0).collect(),
            pos: s.pos_deg.clone(),
            vel,
            acc,
        })
    }

    /// Span of a sampled profile [s].
    pub(crate) fn sampled_span_s(&self) -> Option<f64> {
        match self {
            Self::Sampled { t_s, .. } => t_s.last().copied(),
            _ => None,
        }
    }

    /// The demand at time `t` [s].
    pub(crate) fn at(&self, t: f64) -> Demand {
        match self {
            Self::Step { amp_deg, t_step_s } => Demand {
                pos_deg: if t >= *t_step_s { *amp_deg } else { 0.0 },
                ..Demand::default()
            },
            Self::Sine { w, amp_deg } => {
                let (s, c) = (w * t).sin_cos();
                Demand {
                    pos_deg: amp_deg * s,
                    vel_deg_s: amp_deg * w * c,
                    acc_deg_s2: -amp_deg * w * w * s,
                }
            }
            Self::Chirp {
                f0_hz,
                k,
                amp_deg,
                end_s,
            } => {
                // phase φ(t) = 2π f0 (e^{kt} − 1)/k, instantaneous f = f0 e^{kt};
                // after the sweep, a sine at f1 continuing its phase.
                let tc = t.min(*end_s);
                let e = (k * tc).exp();
                let dphi = 2.0 * PI * f0_hz * e;
                let phi = 2.0 * PI * f0_hz * (e - 1.0) / k + dphi * (t - tc);
                let ddphi = if t > *end_s { 0.0 } else { dphi * k };
                let (s, c) = phi.sin_cos();
                Demand {
                    pos_deg: amp_deg * s,
                    vel_deg_s: amp_deg * c * dphi,
                    acc_deg_s2: amp_deg * (c * ddphi - s * dphi * dphi),
                }
            }
            Self::Multisine { w0, phases, scale } => {
                let mut d = Demand::default();
                for (i, ph) in phases.iter().enumerate() {
                    let w = w0 * (i + 1) as f64;
                    let (s, c) = (w * t + ph).sin_cos();
                    d.pos_deg += scale * s;
                    d.vel_deg_s += scale * w * c;
                    d.acc_deg_s2 -= scale * w * w * s;
                }
                d
            }
            Self::Zero => Demand::default(),
            Self::Sampled { t_s, pos, vel, acc } => {
                let n = t_s.len();
                if t <= t_s[0] {
                    return Demand {
                        pos_deg: pos[0],
                        vel_deg_s: vel[0],
                        acc_deg_s2: acc[0],
                    };
                }
                if t >= t_s[n - 1] {
                    return Demand {
                        pos_deg: pos[n - 1],
                        vel_deg_s: 0.0,
                        acc_deg_s2: 0.0,
                    };
                }
                let j = t_s.partition_point(|&x| x <= t).clamp(1, n - 1);
                let a = (t - t_s[j - 1]) / (t_s[j] - t_s[j - 1]);
                let lerp = |y: &[f64]| y[j - 1] + a * (y[j] - y[j - 1]);
                Demand {
                    pos_deg: lerp(pos),
                    vel_deg_s: lerp(vel),
                    acc_deg_s2: lerp(acc),
                }
            }
        }
    }
}

/// Runs to fit a model on for a diagnosis (`fmscope diagnose`, the
/// hidden-effect suite, the demo), as `--test` strings with their length
/// [s]: a small and a large step, a chirp through the loop's bandwidth and
/// slow sines (reversals at low speed, where friction and stiction show).
/// 11.5 s. No inner-loop run: with the outer loops open the light table
/// barely loads the actuator, so Δp stays within the transducer noise and
/// neither the valve nor the load is excited.
pub const DIAGNOSIS_FIT_SET: [(&str, f64); 4] = [
    ("step 10", 1.5),
    ("chirp 1 80 1 5", 5.0),
    ("sine 1 5", 3.0),
    ("sine 2 3", 2.0),
];

/// Runs a diagnosis scores on, held out from [`DIAGNOSIS_FIT_SET`]: other
/// amplitudes, frequencies and a multisine. 8.5 s.
pub const DIAGNOSIS_HELD_SET: [(&str, f64); 3] = [
    ("multisine 1 60 1.5 4", 4.0),
    ("sine 1 3", 3.0),
    ("step 20", 1.5),
];

/// The seed's standard test set (2.1.1, 2.2.1–2.2.3, 4.3) as `--test`
/// strings with the length of each run [s]: steps of 1, 10, 20 and 30°, the
/// peak-rate step, the outer-loop stiction pair (1 Hz at 0.25° and 30°), the
/// inner-loop stiction pair (2 Hz at 0.1 V and 0.3 V; structures with a
/// pressure loop only), a 0.5–60 Hz sweep and three sine dwells. 50 s in all.
pub const STANDARD_TEST_SET: [(&str, f64); 13] = [
    ("step 1", 1.5),
    ("step 10", 1.5),
    ("step 20", 1.5),
    ("step 30", 1.5),
    ("peak-rate", 1.0),
    ("sine 1 0.25", 4.0),
    ("sine 1 30", 4.0),
    ("inner-stiction 2 0.1", 8.0),
    ("inner-stiction 2 0.3", 8.0),
    ("chirp 0.5 60 1 15", 15.0),
    ("sine 5 1", 1.0),
    ("sine 20 1", 1.0),
    ("sine 40 1", 1.0),
];
