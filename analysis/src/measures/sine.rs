//! Sine-dwell frequency response by least squares at the excitation frequency
//! (seed sections 2.1.2 and 2.2.3).
//!
//! The model fitted to a signal `x(t)` over a dwell is
//! `x(t) ≈ c + Σ_{k=1..K} (a_k cos(2πkft) + b_k sin(2πkft))`; the fundamental
//! (`k = 1`) gives the amplitude and phase, the harmonics `k ≥ 2` the
//! harmonic distortion.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::{check_finite, check_same_len, check_time};

/// Least-squares fit of a sinusoid and its harmonics at a known frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SineFit {
    /// Fitted frequency \[Hz\].
    pub freq_hz: f64,
    /// Mean level `c` \[signal unit\].
    pub offset: f64,
    /// Amplitude of harmonic `k` at index `k - 1` \[signal unit\]:
    /// `sqrt(a_k² + b_k²)`.
    pub amplitudes: Vec<f64>,
    /// Phase of harmonic `k` at index `k - 1` \[deg\], of the model
    /// `A_k sin(2πkf(t - t_0) + φ_k)` with `t_0` the first sample time.
    pub phases_deg: Vec<f64>,
    /// Total harmonic distortion \[%\]: `sqrt(Σ_{k≥2} A_k²) / A_1 * 100`
    /// (0 when only the fundamental was fitted).
    pub thd_pct: f64,
    /// RMS of the fit residual \[signal unit\].
    pub residual_rms: f64,
}

/// Fits `x(t)` (both slices of equal length) at `freq_hz` with
/// `n_harmonics ≥ 1` harmonics (1 = fundamental only) and a constant.
///
/// Needs at least one full period of data and `2 n_harmonics + 1` samples
/// more than unknowns; the highest harmonic must lie below the Nyquist
/// frequency.
pub fn fit_sine(t: &[f64], x: &[f64], freq_hz: f64, n_harmonics: usize) -> Result<SineFit> {
    let mut fits = fit_sines(t, &[x], freq_hz, n_harmonics)?;
    Ok(fits.remove(0))
}

/// [`fit_sine`] of several signals sampled at the same `t`: the regressors
/// and the normal matrix are built once and shared.
pub fn fit_sines(
    t: &[f64],
    xs: &[&[f64]],
    freq_hz: f64,
    n_harmonics: usize,
) -> Result<Vec<SineFit>> {
    check_fit(t, xs, freq_hz, n_harmonics)?;
    let m = 2 * n_harmonics + 1;
    let (ata, aty) = normal_equations(t, xs, freq_hz, n_harmonics);
    let ata = DMatrix::<f64>::from_fn(m, m, |a, b| ata[a.min(b) * m + a.max(b)]);
    let chol = ata
        .clone()
        .cholesky()
        .ok_or_else(|| AnalysisError::Degenerate("sine fit: singular normal equations".into()))?;
    Ok(xs
        .iter()
        .enumerate()
        .map(|(j, x)| {
            let aty = DVector::<f64>::from_column_slice(&aty[j * m..(j + 1) * m]);
            solved(&chol, &ata, &aty, x, freq_hz, n_harmonics)
        })
        .collect())
}

/// The fit's inputs: finite signals of the length of a valid `t`, a
/// frequency above 0 with its highest harmonic below Nyquist, at least one
/// period and twice as many samples as unknowns.
fn check_fit(t: &[f64], xs: &[&[f64]], freq_hz: f64, n_harmonics: usize) -> Result<()> {
    check_time(t)?;
    for x in xs {
        check_finite("signal", x)?;
        check_same_len("t", t, "signal", x)?;
    }
    if !(freq_hz.is_finite() && freq_hz > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "freq_hz",
            value: freq_hz,
            expected: "finite and > 0",
        });
    }
    if n_harmonics == 0 {
        return Err(AnalysisError::InvalidOption {
            name: "n_harmonics",
            value: 0.0,
            expected: ">= 1",
        });
    }
    let m = 2 * n_harmonics + 1;
    let n = t.len();
    let duration_s = t[n - 1] - t[0];
    let periods = duration_s * freq_hz;
    if n < 2 * m || periods < 1.0 {
        return Err(AnalysisError::TooShort {
            what: "sine fit",
            needed: format!("1 period and {} samples", 2 * m),
            got: format!("{periods:.2} periods, {n} samples"),
        });
    }
    let fs_hz = (n - 1) as f64 / duration_s;
    if n_harmonics as f64 * freq_hz >= 0.5 * fs_hz {
        return Err(AnalysisError::InvalidOption {
            name: "freq_hz",
            value: freq_hz,
            expected: "highest fitted harmonic below the Nyquist frequency",
        });
    }
    Ok(())
}

/// The normal equations of the fit: the upper triangle of AᵀA (m × m, row
/// major, `m = 2 n_harmonics + 1`) and Aᵀx of each signal, one after the
/// other.
///
/// On a uniform grid (the usual case) AᵀA is formed in
/// closed form from the Dirichlet sums Σ cos(qθ_i), Σ sin(qθ_i),
/// q = 0..2K (products of harmonics are sums of harmonics), and the
/// fundamental advances by a fixed rotation, re-anchored to an exact
/// sin_cos every 256 samples so rounding cannot accumulate; otherwise AᵀA
/// is accumulated sample by sample. The regressors are bounded and
/// near-orthogonal over >= 1 period: the m x m system is well conditioned.
fn normal_equations(
    t: &[f64],
    xs: &[&[f64]],
    freq_hz: f64,
    n_harmonics: usize,
) -> (Vec<f64>, Vec<f64>) {
    let m = 2 * n_harmonics + 1;
    let n = t.len();
    let duration_s = t[n - 1] - t[0];
    let w = 2.0 * std::f64::consts::PI * freq_hz;
    let t0 = t[0];
    let dt = duration_s / (n - 1) as f64;
    let uniform = t
        .iter()
        .enumerate()
        .all(|(i, &ti)| (ti - t0 - i as f64 * dt).abs() <= 1e-9 * dt);
    let (sd, cd) = (w * dt).sin_cos();
    let mut ata = vec![0.0; m * m];
    let mut aty = vec![0.0; m * xs.len()];
    let mut row = vec![0.0; m];
    let (mut s1, mut c1) = (0.0f64, 1.0f64);
    for (i, &ti) in t.iter().enumerate() {
        if !uniform || i % 256 == 0 {
            (s1, c1) = (w * (ti - t0)).sin_cos();
        }
        row[0] = 1.0;
        let (mut ck, mut sk) = (c1, s1);
        for k in 0..n_harmonics {
            row[1 + 2 * k] = ck;
            row[2 + 2 * k] = sk;
            let c_next = ck * c1 - sk * s1;
            sk = sk * c1 + ck * s1;
            ck = c_next;
        }
        if !uniform {
            for a in 0..m {
                let ra = row[a];
                for b in a..m {
                    ata[a * m + b] += ra * row[b];
                }
            }
        }
        for (j, x) in xs.iter().enumerate() {
            let xi = x[i];
            for a in 0..m {
                aty[j * m + a] += row[a] * xi;
            }
        }
        // Next sample's fundamental by rotation.
        let c_next = c1 * cd - s1 * sd;
        s1 = s1 * cd + c1 * sd;
        c1 = c_next;
    }
    if uniform {
        closed_form_ata(&mut ata, n, w * dt, n_harmonics);
    }
    (ata, aty)
}

/// The fit of one signal `x` from its Aᵀx and the factored AᵀA.
fn solved(
    chol: &Cholesky<f64, Dyn>,
    ata: &DMatrix<f64>,
    aty: &DVector<f64>,
    x: &[f64],
    freq_hz: f64,
    n_harmonics: usize,
) -> SineFit {
    let coef = chol.solve(aty);
    // Residual from the normal equations: |x|² - 2 c·Aᵀx + cᵀAᵀAc.
    let xx: f64 = x.iter().map(|v| v * v).sum();
    let rss = (xx - 2.0 * coef.dot(aty) + coef.dot(&(ata * &coef))).max(0.0);
    let amplitudes: Vec<f64> = (0..n_harmonics)
        .map(|k| coef[1 + 2 * k].hypot(coef[2 + 2 * k]))
        .collect();
    // a cos + b sin = A sin(θ + φ) with φ = atan2(a, b).
    let phases_deg: Vec<f64> = (0..n_harmonics)
        .map(|k| coef[1 + 2 * k].atan2(coef[2 + 2 * k]).to_degrees())
        .collect();
    let harm: f64 = amplitudes.iter().skip(1).map(|a| a * a).sum::<f64>().sqrt();
    let thd_pct = if amplitudes[0] > 0.0 {
        harm / amplitudes[0] * 100.0
    } else {
        0.0
    };
    SineFit {
        freq_hz,
        offset: coef[0],
        amplitudes,
        phases_deg,
        thd_pct,
        residual_rms: (rss / x.len() as f64).sqrt(),
    }
}

/// Upper triangle of AᵀA for the regressors `\[1, cos(hθ_i), sin(hθ_i)\]`,
/// `h = 1..=k`, `θ_i = i φ`, `i = 0..n`, from the sums
/// `C_q = Σ cos(qθ_i) = sin(nqφ/2) / sin(qφ/2) · cos((n-1)qφ/2)` and
/// `S_q` likewise with sin (`C_q = n`, `S_q = 0` where `qφ` is a multiple of
/// 2π), using `cos a cos b = (C_{a-b} + C_{a+b})/2`,
/// `sin a sin b = (C_{a-b} - C_{a+b})/2`, `cos a sin b = (S_{a+b} + S_{b-a})/2`.
fn closed_form_ata(ata: &mut [f64], n: usize, phi: f64, k: usize) {
    let m = 2 * k + 1;
    let nf = n as f64;
    let sums: Vec<(f64, f64)> = (0..=2 * k)
        .map(|q| {
            let x = q as f64 * phi;
            let half = (0.5 * x).sin();
            if half.abs() < 1e-12 {
                // x is a multiple of 2π: every cos(qθ_i) is 1, every sin 0.
                (nf, 0.0)
            } else {
                let r = (0.5 * nf * x).sin() / half;
                let c = 0.5 * (nf - 1.0) * x;
                (r * c.cos(), r * c.sin())
            }
        })
        .collect();
    let cs = |q: i64| -> f64 { sums[q.unsigned_abs() as usize].0 };
    let ss = |q: i64| -> f64 { q.signum() as f64 * sums[q.unsigned_abs() as usize].1 };
    // Index of cos h / sin h in the row.
    let ci = |h: usize| 2 * h - 1;
    let si = |h: usize| 2 * h;
    ata[0] = nf;
    for a in 1..=k {
        ata[ci(a)] = cs(a as i64);
        ata[si(a)] = ss(a as i64);
        for b in a..=k {
            let (ai, bi) = (a as i64, b as i64);
            ata[ci(a) * m + ci(b)] = 0.5 * (cs(ai - bi) + cs(ai + bi));
            ata[si(a) * m + si(b)] = 0.5 * (cs(ai - bi) - cs(ai + bi));
            // cos a · sin b, and for b > a also sin a · cos b.
            ata[ci(a) * m + si(b)] = 0.5 * (ss(ai + bi) + ss(bi - ai));
            if b > a {
                ata[si(a) * m + ci(b)] = 0.5 * (ss(ai + bi) + ss(ai - bi));
            }
        }
    }
}

/// Wraps an angle \[deg\] into (-180, 180].
pub fn wrap_deg(a: f64) -> f64 {
    let r = a.rem_euclid(360.0);
    if r > 180.0 { r - 360.0 } else { r }
}

/// Time delay \[s\] from the phase shift at one frequency, seed Eq. 1:
/// `Td = -phase_deg / (360 f_hz)`.
pub fn delay_from_phase_s(phase_deg: f64, freq_hz: f64) -> f64 {
    -phase_deg / (360.0 * freq_hz)
}

/// Closed-loop response at one sine-dwell frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DwellPoint {
    /// Excitation frequency \[Hz\].
    pub freq_hz: f64,
    /// Demanded amplitude \[deg\] (fundamental of the demand).
    pub demand_amplitude_deg: f64,
    /// Gain: measured over demanded fundamental amplitude (seed 2.1.2).
    pub gain: f64,
    /// Phase of the measured relative to the demanded fundamental \[deg\],
    /// wrapped into (-180, 180] (a set of dwells is unwrapped across
    /// frequency by [`crate::measures::frf::unwrap_phase_deg`]).
    pub phase_deg: f64,
    /// Seed Eq. 1 delay of this single dwell from the wrapped phase \[s\].
    pub delay_s: f64,
    /// Harmonic distortion of the measured response \[%\] (harmonics 2..K).
    pub output_thd_pct: f64,
    /// Harmonic distortion of the demand \[%\] (a check that it was a sine).
    pub demand_thd_pct: f64,
}

/// Number of harmonics fitted for the distortion of a dwell (fundamental
/// included), capped by the Nyquist frequency.
pub const DWELL_HARMONICS: usize = 5;

/// Gain and phase of `output` relative to `demand` (both sampled at `t`) at
/// `freq_hz`, each fitted with [`fit_sine`]; distortion from up to
/// [`DWELL_HARMONICS`] harmonics below Nyquist.
pub fn dwell_response(
    t: &[f64],
    demand: &[f64],
    output: &[f64],
    freq_hz: f64,
) -> Result<DwellPoint> {
    check_same_len("demand_pos", demand, "pos", output)?;
    check_time(t)?;
    if t.len() < 2 {
        return Err(AnalysisError::TooShort {
            what: "sine dwell",
            needed: "2 samples".into(),
            got: format!("{}", t.len()),
        });
    }
    let fs_hz = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    let k_max = ((0.5 * fs_hz / freq_hz).ceil() as usize).saturating_sub(1);
    let k = DWELL_HARMONICS.min(k_max).max(1);
    let mut fits = fit_sines(t, &[demand, output], freq_hz, k)?;
    let y = fits.pop().expect("two fits");
    let u = fits.pop().expect("two fits");
    if u.amplitudes[0] <= 0.0 {
        return Err(AnalysisError::Degenerate(
            "sine dwell: the demand has no component at the excitation frequency".into(),
        ));
    }
    let phase_deg = wrap_deg(y.phases_deg[0] - u.phases_deg[0]);
    Ok(DwellPoint {
        freq_hz,
        demand_amplitude_deg: u.amplitudes[0],
        gain: y.amplitudes[0] / u.amplitudes[0],
        phase_deg,
        delay_s: delay_from_phase_s(phase_deg, freq_hz),
        output_thd_pct: y.thd_pct,
        demand_thd_pct: u.thd_pct,
    })
}

/// Frequency \[Hz\] of a sampled sinusoid: first the mean-crossing rate, then
/// refined by a golden-section search for the least residual of a
/// fundamental-only [`fit_sine`] (on at most ~4096 evenly strided samples)
/// within a quarter of the spectral main lobe (`f / periods`) of that
/// estimate.
pub fn estimate_frequency_hz(t: &[f64], x: &[f64]) -> Result<f64> {
    check_time(t)?;
    check_finite("demand_pos", x)?;
    check_same_len("t", t, "demand_pos", x)?;
    let c = crate::signal::mean(x);
    let ups: Vec<f64> = (1..x.len())
        .filter(|&i| x[i - 1] < c && x[i] >= c)
        .map(|i| {
            let w = (c - x[i - 1]) / (x[i] - x[i - 1]);
            t[i - 1] + w * (t[i] - t[i - 1])
        })
        .collect();
    if ups.len() < 2 {
        return Err(AnalysisError::TooShort {
            what: "frequency estimate",
            needed: "2 upward mean crossings".into(),
            got: format!("{}", ups.len()),
        });
    }
    let f0 = (ups.len() - 1) as f64 / (ups[ups.len() - 1] - ups[0]);
    // The search fits a strided subset of at most ~4096 samples, keeping at
    // least 8 samples per period: the least-squares optimum of a sinusoid
    // does not need every sample, and a long dwell stays cheap.
    let fs = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    let stride = (t.len() / 4096)
        .min((fs / (8.0 * f0)).floor() as usize)
        .max(1);
    let ts: Vec<f64> = t.iter().step_by(stride).copied().collect();
    let xs: Vec<f64> = x.iter().step_by(stride).copied().collect();
    let cost = |f: f64| {
        fit_sine(&ts, &xs, f, 1)
            .map(|s| s.residual_rms)
            .unwrap_or(f64::INFINITY)
    };
    // Search within a quarter of the main lobe of the record's spectral
    // window (width f0 / periods) around the crossing-rate estimate.
    let periods = f0 * (t[t.len() - 1] - t[0]);
    let half = 0.25 * f0 / periods.max(1.0);
    let (mut a, mut b) = (f0 - half, f0 + half);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c1, mut c2) = (b - g * (b - a), a + g * (b - a));
    let (mut f1, mut f2) = (cost(c1), cost(c2));
    for _ in 0..60 {
        if f1 < f2 {
            b = c2;
            c2 = c1;
            f2 = f1;
            c1 = b - g * (b - a);
            f1 = cost(c1);
        } else {
            a = c1;
            c1 = c2;
            f1 = f2;
            c2 = a + g * (b - a);
            f2 = cost(c2);
        }
        // 1e-7 of the main lobe: a phase error below 1e-7 cycle at the ends.
        if (b - a) < 1e-7 * f0 / periods.max(1.0) {
            break;
        }
    }
    Ok(0.5 * (a + b))
}
