//! Frequency response by local modelling of the full-record DFT: the local
//! polynomial method (LPM; Pintelon & Schoukens, *System Identification: A
//! Frequency Domain Approach*, 2nd ed. 2012, ch. 7; Pintelon et al., MSSP
//! 24 (2010) 573–595) and its local rational variant (LRM; McKelvey &
//! Guérin, IFAC SYSID 2012). [`local_frf`] is the principal function.
//!
//! The DFTs `U(k)`, `Y(k)` of the whole demand and response records obey
//! exactly, for a linear time-invariant system,
//! `Y(k) = G(k) U(k) + T(k) + V(k)`: `T` is the transient and leakage term
//! (the system's state at the start of the record differs from that at its
//! end), which is a smooth function of frequency with the poles of `G`, and
//! `V` the noise. Around each bin `k`, over the `2n + 1` bins `k + r`,
//! `|r| ≤ n`, the method models
//!
//! `G(k + r) = (Σ_{s≤R} b_s x^s) / (1 + Σ_{1≤s≤D} a_s x^s)` and
//! `T(k + r) = (Σ_{s≤Rt} t_s x^s) / (1 + Σ a_s x^s)`, `x = r / n`,
//!
//! and solves the linear least squares
//! `Y (1 + Σ a_s x^s) = U Σ b_s x^s + Σ t_s x^s` for `b, t, a`; `Ĝ(k) = b_0`.
//! With `D = 0` this is the LPM. Unlike Welch's averaged periodograms there
//! is no window: the transient is estimated and removed, not leaked, so a
//! chirp's FRF has no bin-to-bin ripple. The residual over the window's
//! `q = 2n + 1 − (R + 1) − (Rt + 1) − D` degrees of freedom estimates the
//! noise variance `σ̂²` and hence `var(Ĝ) = σ̂² [(KᴴK)⁻¹]₀₀`.
//!
//! WARNING: the LRM's equation error carries the output noise in its
//! regressors (`Y a_s x^s`), which biases `Ĝ` by a relative amount of the
//! order of 1/SNR of the bin; at the signal-to-noise ratios the report
//! trusts (coherence ≥ 0.9) that is below the estimate's own scatter, and
//! the LPM (`den_degree = 0`) is unbiased.
//! WARNING: `var(Ĝ)` is first order: it treats the regressors as exact and
//! the denominator as 1 over the window.
//!
//! ```
//! use fmscope_analysis::measures::lpm::{LocalOptions, local_frf};
//! // A 2-sample delay of a linear chirp 1 → 21 Hz over 4 s: G = exp(-j 2π f 2/fs),
//! // estimated well inside the sweep.
//! let fs = 1000.0;
//! let u: Vec<f64> = (0..4000)
//!     .map(|i| { let t = i as f64 / fs; (std::f64::consts::PI * (2.0 * t + 5.0 * t * t)).sin() })
//!     .collect();
//! let y: Vec<f64> = (0..4000).map(|i| if i >= 2 { u[i - 2] } else { 0.0 }).collect();
//! let est = local_frf(&u, &y, fs, 3.0, 15.0, &LocalOptions::default()).unwrap();
//! assert!(!est.periodic);
//! assert_eq!(est.estimates.len(), 49); // 0.25 Hz bins
//! for e in &est.estimates {
//!     let want = -2.0 * std::f64::consts::PI * e.freq_hz * 2.0 / fs;
//!     assert!((e.g.norm() - 1.0).abs() < 1e-6 && (e.g.arg() - want).abs() < 1e-6);
//! }
//! ```

use nalgebra::{DMatrix, DVector};
use rustfft::{FftPlanner, num_complex::Complex64};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::{check_finite, check_same_len};

/// Orders and window of the local model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LocalOptions {
    /// Bins on each side of the estimated one, `n` (default 12: windows of
    /// 25 bins, 0.83 Hz on a 30 s record).
    pub half_width: usize,
    /// Degree `R` of the local numerator of `G` (default 1).
    pub num_degree: usize,
    /// Degree `D` of the local denominator shared by `G` and `T` (default
    /// 1, the LRM; 0 is the LPM).
    pub den_degree: usize,
    /// Degree `Rt` of the local numerator of the transient `T` (default 1).
    pub transient_degree: usize,
}

impl Default for LocalOptions {
    /// The LRM with `n = 12`, `R = D = Rt = 1`: on 5–30 s log chirps
    /// through second-order systems (ζ 0.05–0.5) and delays, the smallest
    /// worst-case error of the orders compared (`analysis/README.md`).
    fn default() -> Self {
        Self {
            half_width: 12,
            num_degree: 1,
            den_degree: 1,
            transient_degree: 1,
        }
    }
}

impl LocalOptions {
    /// The LPM (no denominator) with `n = 4`, `R = 2` and a transient
    /// constant over the window (`Rt = 0`; the transient varies on the scale
    /// of the system's poles, far wider than 9 bins): of the LPM orders
    /// compared, the smallest worst-case error on the same chirps.
    pub fn polynomial() -> Self {
        Self {
            half_width: 4,
            num_degree: 2,
            den_degree: 0,
            transient_degree: 0,
        }
    }

    /// Unknowns per window.
    pub fn unknowns(&self) -> usize {
        self.num_degree + 1 + self.transient_degree + 1 + self.den_degree
    }

    /// Bins per window, `2n + 1`.
    pub fn window_bins(&self) -> usize {
        2 * self.half_width + 1
    }

    /// Degrees of freedom of the noise estimate, `2n + 1 − unknowns`.
    pub fn dof(&self) -> usize {
        self.window_bins().saturating_sub(self.unknowns())
    }

    /// The report's name of the estimator: `local_rational` or
    /// `local_polynomial`.
    pub fn name(&self) -> &'static str {
        if self.den_degree == 0 {
            "local_polynomial"
        } else {
            "local_rational"
        }
    }

    fn validate(&self) -> Result<()> {
        if self.half_width == 0 || self.unknowns() > self.window_bins() {
            return Err(AnalysisError::InvalidOption {
                name: "local.half_width",
                value: self.half_width as f64,
                expected: "n >= 1 and 2n + 1 >= (R + 1) + (Rt + 1) + D bins per window",
            });
        }
        Ok(())
    }
}

/// The local estimate at one DFT bin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalEstimate {
    /// Bin frequency `k fs / N` \[Hz\].
    pub freq_hz: f64,
    /// `Ĝ(k)`: the response relative to the demand.
    pub g: Complex64,
    /// `E|Ĝ − G|²` from the residual noise; `None` when the window leaves no
    /// degree of freedom to estimate the noise.
    pub g_var: Option<f64>,
    /// `|U(k)|²`, the demand's periodogram at the bin (unnormalised DFT).
    pub input_power: f64,
    /// Share of the demand's energy over the window that the transient
    /// polynomial (degree `Rt` in `x`) cannot represent, in \[0, 1\]: near 1
    /// where the demand is told apart from the transient, near 0 where it
    /// looks like one (a chirp's last moments, the leakage beyond its
    /// band), and `G` there is not determined by the record.
    pub transient_free_share: f64,
}

/// The local estimates of one record.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalFrf {
    /// The demand is periodic in the record (its lines have empty bins
    /// between them): estimated at the lines, the transient from the empty
    /// bins ([`PERIODIC_TRANSIENT_DEGREE`]).
    pub periodic: bool,
    /// One estimate per bin (periodic: per line), in increasing frequency.
    pub estimates: Vec<LocalEstimate>,
}

/// DFTs of two real records by one complex FFT of `u + j y`.
fn dft_pair(u: &[f64], y: &[f64]) -> (Vec<Complex64>, Vec<Complex64>) {
    let n = u.len();
    let mut z: Vec<Complex64> = u
        .iter()
        .zip(y)
        .map(|(&a, &b)| Complex64::new(a, b))
        .collect();
    FftPlanner::<f64>::new().plan_fft_forward(n).process(&mut z);
    let half = Complex64::new(0.5, 0.0);
    let mj_half = Complex64::new(0.0, -0.5);
    (0..n)
        .map(|k| {
            let a = z[k];
            let b = z[(n - k) % n].conj();
            ((a + b) * half, (a - b) * mj_half)
        })
        .unzip()
}

/// The records' checks (finite, of one length, valid options and sample
/// rate, long enough for one window of positive-frequency bins), and
/// their highest positive-frequency bin below Nyquist.
fn check_record(u: &[f64], y: &[f64], fs_hz: f64, opts: &LocalOptions) -> Result<usize> {
    check_finite("demand", u)?;
    check_finite("response", y)?;
    check_same_len("demand", u, "response", y)?;
    opts.validate()?;
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "fs_hz",
            value: fs_hz,
            expected: "finite and > 0",
        });
    }
    let n = u.len();
    // Positive-frequency bins 1..=k_top, Nyquist excluded.
    let k_top = (n - 1) / 2;
    if k_top < opts.window_bins() {
        return Err(AnalysisError::TooShort {
            what: "local frequency-response estimate",
            needed: format!(
                "{} samples ({} positive-frequency bins per window)",
                2 * opts.window_bins() + 2,
                opts.window_bins()
            ),
            got: format!("{n} samples"),
        });
    }
    Ok(k_top)
}

/// Local estimates of `G` at every DFT bin of the records `u` (demand) and
/// `y` (response), sampled at `fs_hz`, whose frequency lies in
/// `[f_min_hz, f_max_hz]`; DC and Nyquist are never estimated, and windows
/// at the ends of the spectrum are shifted to stay inside it. A bin whose
/// regression is rank-deficient (no demand around it) is left out. When
/// more than half the bins of the band hold no demand ([`EMPTY_BIN_REL`]: a
/// periodic demand, whole periods in the record), only its lines are
/// estimated, the transient from the empty bins around each.
pub fn local_frf(
    u: &[f64],
    y: &[f64],
    fs_hz: f64,
    f_min_hz: f64,
    f_max_hz: f64,
    opts: &LocalOptions,
) -> Result<LocalFrf> {
    let k_top = check_record(u, y, fs_hz, opts)?;
    let n = u.len();
    let df = fs_hz / n as f64;
    let k_lo = ((f_min_hz / df).ceil().max(1.0)) as usize;
    let k_hi = ((f_max_hz / df).floor().min(k_top as f64)) as usize;
    let (uf, yf) = dft_pair(u, y);
    if k_lo > k_hi {
        return Ok(LocalFrf {
            periodic: false,
            estimates: vec![],
        });
    }
    // A periodic demand with whole periods in the record puts nothing
    // between its lines: estimate the transient there instead.
    let peak = (k_lo..=k_hi).map(|k| uf[k].norm_sqr()).fold(0.0, f64::max);
    let empty = |k: usize| uf[k].norm_sqr() <= EMPTY_BIN_REL * peak;
    let n_empty = (k_lo..=k_hi).filter(|&k| empty(k)).count();
    if peak > 0.0 && 2 * n_empty > k_hi - k_lo {
        return Ok(LocalFrf {
            periodic: true,
            estimates: periodic_lines(&uf, &yf, k_lo, k_hi, k_top, df, empty, opts),
        });
    }
    Ok(LocalFrf {
        periodic: false,
        estimates: bin_estimates(&uf, &yf, k_lo, k_hi, k_top, df, opts),
    })
}

/// The local estimate at every bin `k_lo..=k_hi` of the DFTs `uf`, `yf`
/// (an aperiodic demand), each on its window of bins inside `1..=k_top`;
/// a bin whose regression is rank-deficient is left out.
fn bin_estimates(
    uf: &[Complex64],
    yf: &[Complex64],
    k_lo: usize,
    k_hi: usize,
    k_top: usize,
    df: f64,
    opts: &LocalOptions,
) -> Vec<LocalEstimate> {
    let hw = opts.half_width as isize;
    let m = opts.window_bins();
    let p = opts.unknowns();
    let nr = opts.num_degree + 1;
    let nt = opts.transient_degree + 1;
    let mut out = Vec::with_capacity(k_hi.saturating_sub(k_lo) + 1);
    let mut kmat = DMatrix::<Complex64>::zeros(m, p);
    let mut rhs = DVector::<Complex64>::zeros(m);
    let mut tbasis = vec![vec![0.0; m]; nt];
    let mut uw = vec![Complex64::new(0.0, 0.0); m];
    for k in k_lo..=k_hi {
        // Window [first, first + m) inside 1..=k_top, centred on k if it fits.
        let first = (k as isize - hw).clamp(1, (k_top + 1 - m) as isize) as usize;
        for row in 0..m {
            let kk = first + row;
            let x = (kk as isize - k as isize) as f64 / hw as f64;
            let mut xp = 1.0;
            for s in 0..nr.max(nt).max(opts.den_degree + 1) {
                if s < nr {
                    kmat[(row, s)] = uf[kk] * xp;
                }
                if s < nt {
                    kmat[(row, nr + s)] = Complex64::new(xp, 0.0);
                    tbasis[s][row] = xp;
                }
                if s >= 1 && s <= opts.den_degree {
                    kmat[(row, nr + nt + s - 1)] = -yf[kk] * xp;
                }
                xp *= x;
            }
            rhs[row] = yf[kk];
            uw[row] = uf[kk];
        }
        let Some((theta, c00, resid2)) = solve_scaled(&kmat, &rhs) else {
            continue;
        };
        let transient_free_share = outside_share(&tbasis, &uw);
        let dof = opts.dof();
        out.push(LocalEstimate {
            freq_hz: k as f64 * df,
            g: theta[0],
            g_var: (dof > 0).then(|| resid2 / dof as f64 * c00),
            input_power: uf[k].norm_sqr(),
            transient_free_share,
        });
    }
    out
}

/// Degree of the transient polynomial between the lines of a periodic
/// demand (2: the transient's curvature over ±n bins matters once G is not
/// modelled across them; on a 4 s Schroeder multisine through 8 Hz axes
/// (ζ 0.5, 0.05), degree 2 gave the smallest worst-case error of degrees
/// 1 to 3: docs/measurements.md).
pub const PERIODIC_TRANSIENT_DEGREE: usize = 2;

/// A bin whose demand power is at most this share of the band's peak holds
/// no demand (−80 dB: far below any leakage, far above FFT rounding).
pub const EMPTY_BIN_REL: f64 = 1e-8;

/// The local estimate of a periodic demand (Pintelon & Schoukens 2012,
/// §7.2.4): at each line `k`, the transient is the polynomial of degree
/// [`PERIODIC_TRANSIENT_DEGREE`] in `x = r/n` fitted to the empty bins within
/// ±n that are off the lines' grid (the grid's empty bins carry the
/// distortion of a nonlinear axis), and `Ĝ(k) = (Y(k) − T̂(k)) / U(k)`;
/// `var Ĝ = σ̂² (1 + [(BᵀB)⁻¹]₀₀) / |U(k)|²`, `σ̂²` the residual variance
/// over those bins.
#[allow(clippy::too_many_arguments)]
fn periodic_lines(
    uf: &[Complex64],
    yf: &[Complex64],
    k_lo: usize,
    k_hi: usize,
    k_top: usize,
    df: f64,
    empty: impl Fn(usize) -> bool,
    opts: &LocalOptions,
) -> Vec<LocalEstimate> {
    let hw = opts.half_width;
    let nb = PERIODIC_TRANSIENT_DEGREE + 1;
    // The lines lie on a grid of `spacing` bins (the periods in the record);
    // a nonlinear axis puts distortion on that grid's empty bins too, so
    // only bins off the grid measure the transient.
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let spacing = (k_lo..=k_hi).filter(|&k| !empty(k)).fold(0, gcd).max(1);
    let transient_bin = |kk: usize| empty(kk) && (spacing == 1 || !kk.is_multiple_of(spacing));
    let mut out = Vec::new();
    for k in (k_lo..=k_hi).filter(|&k| !empty(k)) {
        let lo = k.saturating_sub(hw).max(1);
        let hi = (k + hw).min(k_top);
        let bins: Vec<usize> = (lo..=hi).filter(|&kk| transient_bin(kk)).collect();
        if bins.len() < nb + 2 {
            continue;
        }
        let mut b = DMatrix::<Complex64>::zeros(bins.len(), nb);
        let mut yv = DVector::<Complex64>::zeros(bins.len());
        for (row, &kk) in bins.iter().enumerate() {
            let x = (kk as f64 - k as f64) / hw as f64;
            let mut xp = 1.0;
            for s in 0..nb {
                b[(row, s)] = Complex64::new(xp, 0.0);
                xp *= x;
            }
            yv[row] = yf[kk];
        }
        let Some((theta, c00, resid2)) = solve_scaled(&b, &yv) else {
            continue;
        };
        let u2 = uf[k].norm_sqr();
        let sigma2 = resid2 / (bins.len() - nb) as f64;
        out.push(LocalEstimate {
            freq_hz: k as f64 * df,
            g: (yf[k] - theta[0]) / uf[k],
            g_var: Some(sigma2 * (1.0 + c00) / u2),
            input_power: u2,
            transient_free_share: 1.0,
        });
    }
    out
}

/// Least squares `K θ ≈ b` with unit-norm columns, by Householder QR:
/// `(θ, [(KᴴK)⁻¹]₀₀, ‖b − Kθ‖²)`, or `None` when a column is zero or `K`
/// is numerically rank-deficient (|R_ii| < 1e-10 max |R_jj|).
fn solve_scaled(
    k: &DMatrix<Complex64>,
    b: &DVector<Complex64>,
) -> Option<(DVector<Complex64>, f64, f64)> {
    let (m, p) = k.shape();
    let scale: Vec<f64> = (0..p).map(|j| k.column(j).norm()).collect();
    if scale.iter().any(|&s| !(s > 0.0 && s.is_finite())) {
        return None;
    }
    let mut ks = k.clone();
    for (j, &s) in scale.iter().enumerate() {
        ks.column_mut(j).scale_mut(1.0 / s);
    }
    let qr = ks.qr();
    let r = qr.r();
    let rmax = (0..p).map(|i| r[(i, i)].norm()).fold(0.0, f64::max);
    if (0..p).any(|i| r[(i, i)].norm() <= 1e-10 * rmax) {
        return None;
    }
    // Qᴴ b without forming Q: its first p entries give θ, the rest the
    // residual.
    let mut qb = b.clone();
    qr.q_tr_mul(&mut qb);
    let theta_s = r.solve_upper_triangular(&qb.rows(0, p).into_owned())?;
    let resid2 = qb.rows(p, m - p).norm_squared();
    // (KsᴴKs)⁻¹ = R⁻¹ R⁻ᴴ, so its [0,0] is ‖R⁻ᴴ e₀‖².
    let mut e0 = DVector::<Complex64>::zeros(p);
    e0[0] = Complex64::new(1.0, 0.0);
    let z = r.adjoint().solve_lower_triangular(&e0)?;
    let c00 = z.norm_squared() / (scale[0] * scale[0]);
    let theta = DVector::from_iterator(p, theta_s.iter().zip(&scale).map(|(t, s)| t / *s));
    Some((theta, c00, resid2))
}

/// Share of `v`'s energy outside the span of the real columns `basis`
/// (orthonormalised here by modified Gram–Schmidt), in \[0, 1\].
fn outside_share(basis: &[Vec<f64>], v: &[Complex64]) -> f64 {
    let energy: f64 = v.iter().map(|z| z.norm_sqr()).sum();
    if energy <= 0.0 || !energy.is_finite() {
        return 0.0;
    }
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(basis.len());
    for b in basis {
        let mut w = b.clone();
        for qi in &q {
            let d: f64 = w.iter().zip(qi).map(|(a, c)| a * c).sum();
            w.iter_mut().zip(qi).for_each(|(a, c)| *a -= d * c);
        }
        let n = w.iter().map(|a| a * a).sum::<f64>().sqrt();
        if n > 1e-12 {
            w.iter_mut().for_each(|a| *a /= n);
            q.push(w);
        }
    }
    let inside: f64 = q
        .iter()
        .map(|qi| {
            qi.iter()
                .zip(v)
                .map(|(a, z)| z * *a)
                .sum::<Complex64>()
                .norm_sqr()
        })
        .sum();
    ((energy - inside) / energy).clamp(0.0, 1.0)
}
