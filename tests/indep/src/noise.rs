//! Sensor noise: coloured (first-order autoregressive) Gaussian noise and
//! uniform quantisation, from a reproducible stream per run and sensor.
//!
//! `n[k] = ρ·n[k−1] + σ·√(1 − ρ²)·w[k]`, `w` standard normal, started from
//! the stationary distribution (`n[0] = σ·w[0]`), so every sample has
//! standard deviation σ and neighbouring samples correlate by ρ: the
//! spectrum falls by `(1 + ρ)²/(1 − ρ)²` from DC to Nyquist (16 for
//! ρ = 0.6) instead of being flat.
//!
//! WARNING: the quantiser rounds to the nearest step with no dither of its
//! own; its error is not independent of the signal for slow signals.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// FNV-1a of a text (a stable, platform-independent hash).
pub fn fnv1a(text: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// SplitMix64 finaliser: spreads nearby seeds over the whole range.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of one sensor's stream in one run: from the case's seed, the
/// test text and the sensor's name, so that every run of a case (and
/// every sensor) draws different noise, and the same run draws the same.
pub fn stream_seed(seed: u64, test: &str, sensor: &str) -> u64 {
    mix(mix(seed) ^ fnv1a(test) ^ fnv1a(sensor).rotate_left(17))
}

/// AR(1) Gaussian noise of standard deviation `sigma` and lag-1
/// correlation `rho`.
#[derive(Debug, Clone)]
pub struct Ar1Noise {
    rho: f64,
    innovation: f64,
    sigma: f64,
    state: Option<f64>,
    rng: Pcg64Mcg,
}

impl Ar1Noise {
    pub fn new(sigma: f64, rho: f64, seed: u64) -> Self {
        Self {
            rho,
            innovation: sigma * (1.0 - rho * rho).sqrt(),
            sigma,
            state: None,
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }

    /// The next sample.
    pub fn next_sample(&mut self) -> f64 {
        let w: f64 = StandardNormal.sample(&mut self.rng);
        let n = match self.state {
            None => self.sigma * w,
            Some(p) => self.rho * p + self.innovation * w,
        };
        self.state = Some(n);
        n
    }
}

/// Round to the nearest multiple of `step` (none when `step` is 0).
pub fn quantise(x: f64, step: f64) -> f64 {
    if step > 0.0 {
        (x / step).round() * step
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ar1_has_its_sigma_and_correlation() {
        let mut n = Ar1Noise::new(2.0, 0.6, 7);
        let x: Vec<f64> = (0..200_000).map(|_| n.next_sample()).collect();
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64;
        let c1 =
            x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>() / (x.len() - 1) as f64 / var;
        // 200 000 samples: the estimates' standard errors are ~0.3 % and
        // ~0.002; 2 % and 0.01 leave room.
        assert!((var.sqrt() - 2.0).abs() < 0.04, "{}", var.sqrt());
        assert!((c1 - 0.6).abs() < 0.01, "{c1}");
    }

    #[test]
    fn streams_differ_by_test_and_sensor_and_repeat() {
        let a = stream_seed(3, "step 10", "pos");
        assert_eq!(a, stream_seed(3, "step 10", "pos"));
        assert_ne!(a, stream_seed(3, "step 20", "pos"));
        assert_ne!(a, stream_seed(3, "step 10", "dp"));
        assert_ne!(a, stream_seed(4, "step 10", "pos"));
    }
}
