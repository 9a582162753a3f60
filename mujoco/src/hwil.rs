//! The gimbal's demands: a missile's body rates (an HWIL profile) turned
//! into the three axes' angles, and the seed's Fig. 24 specification motion.
//!
//! **Body rates to gimbal angles.** The gimbal's frames turn about z
//! (outer), y (middle) and x (inner), nested, so the unit under test's
//! attitude is `R = Rz(ψ)·Ry(θ)·Rx(φ)`: the z-y-x Euler angles are the axes'
//! angles (outer ψ, middle θ, inner φ), and the body rates (p, q, r) about
//! the unit's own x, y, z give the axes' rates by the Euler kinematics
//! `φ̇ = p + tanθ·(q sinφ + r cosφ)`, `θ̇ = q cosφ − r sinφ`,
//! `ψ̇ = (q sinφ + r cosφ)/cosθ`, integrated here with RK4 on the profile's
//! rates linearly interpolated. A pitch near ±90° (gimbal lock) is refused.
//!
//! **The profile file** (not a run log: body rates of the airframe, not an
//! axis' signals): CSV, `#` comment lines, a header with `t_s`, `p_deg_s`,
//! `q_deg_s`, `r_deg_s` (any order, other columns ignored), `.` decimals.
//!
//! **Fig. 24.** The seed's Fig. 24 is the closed-loop frequency-response
//! specification: the gain within 1 ± α up to half the bandwidth `fb`, the
//! lag under 90° up to `fb`, with `fb = (1/2π)·√(Amax/a)` (Eq. 2) for an
//! excitation amplitude `a` and peak acceleration `Amax`. Its motion is the
//! edge of that band: each axis a sine of amplitude `a` at `fb/2`
//! ([`fig24`]), all three at once, `Amax` the axis' limiter acceleration.

use std::f64::consts::PI;

use fmscope_plant::{Model, Procedure, SampledDemand};

use crate::gimbal_loop::AxisDemand;

const DEG: f64 = PI / 180.0;

/// The largest |pitch| accepted [deg]: tanθ and 1/cosθ grow without bound
/// at 90°.
pub const MAX_PITCH_DEG: f64 = 80.0;

/// Why a profile is refused.
#[derive(Debug, thiserror::Error)]
pub enum HwilError {
    #[error("HWIL profile {file}: {reason}")]
    Profile { file: String, reason: String },
}

/// A missile's body rates [deg/s] about its x (roll p), y (pitch q) and
/// z (yaw r) axes at times `t_s` [s].
#[derive(Debug, Clone, PartialEq)]
pub struct BodyRates {
    pub t_s: Vec<f64>,
    pub p_deg_s: Vec<f64>,
    pub q_deg_s: Vec<f64>,
    pub r_deg_s: Vec<f64>,
}

impl BodyRates {
    /// Parse a profile's CSV text; `file` names it in errors.
    pub fn from_csv(text: &str, file: &str) -> Result<Self, HwilError> {
        let bad = |reason: String| HwilError::Profile {
            file: file.into(),
            reason,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines.next().ok_or_else(|| bad("no header line".into()))?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let col = |n: &str| {
            names.iter().position(|h| *h == n).ok_or_else(|| {
                bad(format!(
                    "no `{n}` column (header: `{header}`); expected t_s, p_deg_s, q_deg_s, r_deg_s"
                ))
            })
        };
        let idx = [
            col("t_s")?,
            col("p_deg_s")?,
            col("q_deg_s")?,
            col("r_deg_s")?,
        ];
        let mut cols: [Vec<f64>; 4] = Default::default();
        for (no, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            for (c, &i) in cols.iter_mut().zip(&idx) {
                let v = fields
                    .get(i)
                    .and_then(|f| f.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "line {}: `{}` is not a finite number",
                            no + 1,
                            names[i]
                        ))
                    })?;
                c.push(v);
            }
            let t = &cols[0];
            if t.len() > 1 && t[t.len() - 1] <= t[t.len() - 2] {
                return Err(bad(format!(
                    "line {}: `t_s` is not strictly increasing",
                    no + 1
                )));
            }
        }
        if cols[0].len() < 2 {
            return Err(bad(format!(
                "{} sample(s); at least 2 needed",
                cols[0].len()
            )));
        }
        let [t_s, p_deg_s, q_deg_s, r_deg_s] = cols;
        Ok(Self {
            t_s,
            p_deg_s,
            q_deg_s,
            r_deg_s,
        })
    }

    /// The body rates at `t` [rad/s], linearly interpolated (held outside).
    fn at(&self, t: f64) -> [f64; 3] {
        let n = self.t_s.len();
        let j = self.t_s.partition_point(|&x| x <= t).clamp(1, n - 1);
        let a = ((t - self.t_s[j - 1]) / (self.t_s[j] - self.t_s[j - 1])).clamp(0.0, 1.0);
        let lerp = |y: &[f64]| (y[j - 1] + a * (y[j] - y[j - 1])) * DEG;
        [
            lerp(&self.p_deg_s),
            lerp(&self.q_deg_s),
            lerp(&self.r_deg_s),
        ]
    }

    /// The gimbal's demands (outer ψ, middle θ, inner φ), sampled every
    /// `dt_s` from the profile's first time, from rest at zero angles;
    /// `file` names the profile in the tests' labels and errors.
    pub fn gimbal_demands(&self, dt_s: f64, file: &str) -> Result<[AxisDemand; 3], HwilError> {
        let t0 = self.t_s[0];
        let span = self.t_s[self.t_s.len() - 1] - t0;
        let n = (span / dt_s).round() as usize;
        // Euler angle rates [φ̇, θ̇, ψ̇] at attitude e = [φ, θ, ψ].
        let f = |t: f64, e: [f64; 3]| -> [f64; 3] {
            let [p, q, r] = self.at(t);
            let (sf, cf) = e[0].sin_cos();
            let (st, ct) = e[1].sin_cos();
            let u = q * sf + r * cf;
            [p + st / ct * u, q * cf - r * sf, u / ct]
        };
        let mut e = [0.0_f64; 3];
        let (mut t_s, mut ang, mut rate) = (
            Vec::new(),
            [(); 3].map(|_| Vec::new()),
            [(); 3].map(|_| Vec::new()),
        );
        for k in 0..=n {
            let t = t0 + k as f64 * dt_s;
            if e[1].abs() > MAX_PITCH_DEG * DEG {
                return Err(HwilError::Profile {
                    file: file.into(),
                    reason: format!(
                        "the pitch (middle axis) reaches {:.1}° at t = {t:.3} s: beyond ±{MAX_PITCH_DEG}° the z-y-x gimbal nears its lock",
                        e[1] / DEG
                    ),
                });
            }
            let d = f(t, e);
            t_s.push(t - t0);
            // Outer = ψ (index 2), middle = θ (1), inner = φ (0).
            for (axis, i) in [2, 1, 0].into_iter().enumerate() {
                ang[axis].push(e[i] / DEG);
                rate[axis].push(d[i] / DEG);
            }
            let h = dt_s;
            let add = |a: [f64; 3], k: [f64; 3], s: f64| std::array::from_fn(|i| a[i] + s * k[i]);
            let k1 = d;
            let k2 = f(t + 0.5 * h, add(e, k1, 0.5 * h));
            let k3 = f(t + 0.5 * h, add(e, k2, 0.5 * h));
            let k4 = f(t + h, add(e, k3, h));
            e = std::array::from_fn(|i| {
                e[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
        let names = ["outer ψ", "middle θ", "inner φ"];
        Ok(std::array::from_fn(|axis| {
            AxisDemand::sampled(
                &format!("hwil {file} ({})", names[axis]),
                SampledDemand {
                    t_s: t_s.clone(),
                    pos_deg: ang[axis].clone(),
                    vel_deg_s: Some(rate[axis].clone()),
                    acc_deg_s2: None,
                },
            )
        }))
    }
}

/// The Fig. 24 specification motion for the axes `models` at amplitude
/// `amp_deg`: each axis a sine at half its Eq. 2 bandwidth, `Amax` its
/// limiter's acceleration limit; the frequencies [Hz] beside.
pub fn fig24(models: &[Model; 3], amp_deg: f64) -> ([AxisDemand; 3], [f64; 3]) {
    let f: [f64; 3] = std::array::from_fn(|i| {
        0.5 * (models[i].limiter.acc_limit_deg_s2 / amp_deg).sqrt() / (2.0 * PI)
    });
    (
        std::array::from_fn(|i| {
            AxisDemand::test(Procedure::Sine {
                freq_hz: f[i],
                amp_deg,
            })
        }),
        f,
    )
}
