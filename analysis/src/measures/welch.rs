//! Welch's averaged, modified periodogram: the one spectral estimator of the
//! crate, serving the power spectra, the cross-spectrum, the coherence and
//! the H1/H2 frequency-response estimates.
//!
//! Conventions (those of `scipy.signal.csd` / `welch` / `coherence` with their
//! defaults, so the cross-check compares like with like): periodic Hann
//! window, each segment detrended by its mean, one-sided spectral *density*
//! (scaled by `1 / (fs Σw²)`, doubled except at DC and, for even segment
//! lengths, Nyquist), mean over segments, trailing samples that do not fill a
//! segment dropped, and `Pxy = conj(X) · Y`.

use rustfft::{FftPlanner, num_complex::Complex64};
use serde::Serialize;

use crate::error::{AnalysisError, Result};
use crate::signal::{check_finite, check_same_len};

/// Segmentation of the Welch estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct WelchOptions {
    /// Samples per segment (= FFT length).
    pub nperseg: usize,
    /// Samples shared by consecutive segments (< `nperseg`).
    pub noverlap: usize,
}

impl WelchOptions {
    /// `nperseg` samples with 50 % overlap.
    pub fn half_overlap(nperseg: usize) -> Self {
        Self {
            nperseg,
            noverlap: nperseg / 2,
        }
    }

    /// Number of segments a signal of `n` samples yields.
    pub fn segments(&self, n: usize) -> usize {
        if n < self.nperseg || self.nperseg == 0 {
            0
        } else {
            (n - self.nperseg) / (self.nperseg - self.noverlap) + 1
        }
    }
}

/// Averaged auto- and cross-spectral densities of an input `x` and an
/// output `y` \[unit²/Hz\] on the one-sided frequency grid.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossSpectra {
    /// Bin frequencies `k fs / nperseg` \[Hz\], `k = 0..=nperseg/2`.
    pub freq_hz: Vec<f64>,
    /// Input power spectral density.
    pub pxx: Vec<f64>,
    /// Output power spectral density.
    pub pyy: Vec<f64>,
    /// Cross-spectral density `E\[conj(X) Y\]`.
    pub pxy: Vec<Complex64>,
    /// Number of averaged segments.
    pub n_segments: usize,
}

impl CrossSpectra {
    /// Magnitude-squared coherence `|Pxy|² / (Pxx Pyy)`, in \[0, 1\]; 0 where a
    /// power spectrum is zero.
    pub fn coherence(&self) -> Vec<f64> {
        self.pxy
            .iter()
            .zip(self.pxx.iter().zip(&self.pyy))
            .map(|(pxy, (&pxx, &pyy))| {
                let d = pxx * pyy;
                if d > 0.0 {
                    (pxy.norm_sqr() / d).min(1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// H1 estimate `Pxy / Pxx` (unbiased by output noise).
    pub fn h1(&self) -> Vec<Complex64> {
        self.pxy
            .iter()
            .zip(&self.pxx)
            .map(|(&pxy, &pxx)| {
                if pxx > 0.0 {
                    pxy / pxx
                } else {
                    Complex64::new(0.0, 0.0)
                }
            })
            .collect()
    }

    /// H2 estimate `Pyy / Pyx = Pyy / conj(Pxy)` (unbiased by input noise).
    pub fn h2(&self) -> Vec<Complex64> {
        self.pxy
            .iter()
            .zip(&self.pyy)
            .map(|(&pxy, &pyy)| {
                if pxy.norm_sqr() > 0.0 {
                    Complex64::new(pyy, 0.0) / pxy.conj()
                } else {
                    Complex64::new(0.0, 0.0)
                }
            })
            .collect()
    }
}

fn validate(n: usize, fs_hz: f64, opts: &WelchOptions) -> Result<()> {
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(AnalysisError::InvalidOption {
            name: "fs_hz",
            value: fs_hz,
            expected: "finite and > 0",
        });
    }
    if opts.nperseg < 2 || opts.noverlap >= opts.nperseg {
        return Err(AnalysisError::InvalidOption {
            name: "nperseg/noverlap",
            value: opts.nperseg as f64,
            expected: "nperseg >= 2 and noverlap < nperseg",
        });
    }
    if n < opts.nperseg {
        return Err(AnalysisError::TooShort {
            what: "Welch estimate",
            needed: format!("{} samples (one segment)", opts.nperseg),
            got: format!("{n} samples"),
        });
    }
    Ok(())
}

/// The Welch core: spectra of `x` and, if given, of `y` and their cross
/// spectrum (empty `pyy`, `pxy` otherwise).
fn welch_core(x: &[f64], y: Option<&[f64]>, fs_hz: f64, opts: &WelchOptions) -> CrossSpectra {
    let n = opts.nperseg;
    let step = n - opts.noverlap;
    let n_segments = opts.segments(x.len());
    let n_bins = n / 2 + 1;
    let window: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        .collect();
    let w2: f64 = window.iter().map(|w| w * w).sum();
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let mut scratch = vec![Complex64::new(0.0, 0.0); fft.get_inplace_scratch_len()];
    let mut bx = vec![Complex64::new(0.0, 0.0); n];
    let mut by = vec![Complex64::new(0.0, 0.0); n];
    let mut pxx = vec![0.0; n_bins];
    let mut pyy = vec![0.0; if y.is_some() { n_bins } else { 0 }];
    let mut pxy = vec![Complex64::new(0.0, 0.0); if y.is_some() { n_bins } else { 0 }];
    let load = |buf: &mut [Complex64], seg: &[f64]| {
        let m = seg.iter().sum::<f64>() / seg.len() as f64;
        for ((b, &v), &w) in buf.iter_mut().zip(seg).zip(&window) {
            *b = Complex64::new((v - m) * w, 0.0);
        }
    };
    for s in 0..n_segments {
        let r = s * step..s * step + n;
        load(&mut bx, &x[r.clone()]);
        fft.process_with_scratch(&mut bx, &mut scratch);
        if let Some(y) = y {
            load(&mut by, &y[r]);
            fft.process_with_scratch(&mut by, &mut scratch);
            for k in 0..n_bins {
                pxx[k] += bx[k].norm_sqr();
                pyy[k] += by[k].norm_sqr();
                pxy[k] += bx[k].conj() * by[k];
            }
        } else {
            for k in 0..n_bins {
                pxx[k] += bx[k].norm_sqr();
            }
        }
    }
    let scale = 1.0 / (fs_hz * w2 * n_segments.max(1) as f64);
    let last_doubled = if n.is_multiple_of(2) {
        n_bins - 1
    } else {
        n_bins
    };
    for k in 0..n_bins {
        let f = if k > 0 && k < last_doubled { 2.0 } else { 1.0 } * scale;
        pxx[k] *= f;
        if y.is_some() {
            pyy[k] *= f;
            pxy[k] *= f;
        }
    }
    CrossSpectra {
        freq_hz: (0..n_bins).map(|k| k as f64 * fs_hz / n as f64).collect(),
        pxx,
        pyy,
        pxy,
        n_segments,
    }
}

/// Welch power spectral density of `x` sampled at `fs_hz`:
/// `(freq_hz, pxx)` \[unit²/Hz\].
pub fn psd(x: &[f64], fs_hz: f64, opts: &WelchOptions) -> Result<(Vec<f64>, Vec<f64>)> {
    check_finite("x", x)?;
    validate(x.len(), fs_hz, opts)?;
    let s = welch_core(x, None, fs_hz, opts);
    Ok((s.freq_hz, s.pxx))
}

/// Welch auto- and cross-spectra of input `x` and output `y` sampled at
/// `fs_hz`.
pub fn cross_spectra(
    x: &[f64],
    y: &[f64],
    fs_hz: f64,
    opts: &WelchOptions,
) -> Result<CrossSpectra> {
    check_finite("x", x)?;
    check_finite("y", y)?;
    check_same_len("x", x, "y", y)?;
    validate(x.len(), fs_hz, opts)?;
    Ok(welch_core(x, Some(y), fs_hz, opts))
}
