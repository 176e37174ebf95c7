//! Seeded random streams. Every stream is derived from `(seed, index...)` by a SplitMix64
//! hash, so a particle, batch or sample draws the same numbers whichever thread runs it.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// The project's one generator type: portable across platforms and rand releases.
pub type Rng = Xoshiro256PlusPlus;

#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A generator for the stream `(seed, a, b)`; distinct tuples give independent streams.
pub fn stream(seed: u64, a: u64, b: u64) -> Rng {
    let h = splitmix64(splitmix64(splitmix64(seed) ^ a.wrapping_mul(0xD6E8_FEB8_6659_FD93)) ^ b);
    Rng::seed_from_u64(h)
}

/// Uniform sample in `[lo, hi)`.
#[inline]
pub fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// Standard normal sample (Box–Muller; one of the pair is discarded for simplicity).
#[inline]
pub fn normal(rng: &mut Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..4).map(|_| uniform(&mut stream(1, 2, 3), 0.0, 1.0)).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let x = uniform(&mut stream(1, 2, 3), 0.0, 1.0);
        let y = uniform(&mut stream(1, 2, 4), 0.0, 1.0);
        assert!((x - y).abs() > 1e-12);
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = stream(7, 0, 0);
        let n = 200_000;
        let s: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let mean = s.iter().sum::<f64>() / n as f64;
        let var = s.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }
}
