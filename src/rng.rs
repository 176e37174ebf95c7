//! Seeded random streams. Every stream is derived from `(seed, index...)` by a SplitMix64
//! hash, so a particle, batch or sample draws the same numbers whichever thread runs it.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// Stream tags: every random process of the crate, in one table, so two processes never
/// draw from the same stream by accident. A tag is mixed into the seed (`seed ^ TAG`) or
/// used as a stream index, as each process's doc says; the values are fixed forever (they
/// define what a seed means — changing one changes every result of that process).
pub mod tag {
    /// Dataset sampling: stream `(seed, block, DATASET)`.
    pub const DATASET: u64 = 0xDA7A;
    /// Generator / discriminator weight initialisation: stream `(seed, 0, INIT_*)`.
    pub const INIT_GENERATOR: u64 = 0x6E4;
    pub const INIT_DISCRIMINATOR: u64 = 0xD15;
    /// `IkModel::predict` noise: stream `(seed ^ PREDICT, target, sample)`.
    pub const PREDICT: u64 = 0x9E01;
    /// Training: epoch permutation, minibatch noise, validation noise, refinement swarms.
    pub const TRAIN_PERMUTATION: u64 = 0x7E4A;
    pub const TRAIN_NOISE: u64 = 0x2015;
    pub const TRAIN_VALIDATION: u64 = 0x7A1;
    pub const TRAIN_REFINE: u64 = 0x4EF1;
    /// Solver: generator samples, their refinement, the wide fallback swarm, exploration.
    pub const SOLVE_SAMPLE: u64 = 0x501E;
    pub const SOLVE_REFINE: u64 = 0x5E1F;
    pub const SOLVE_FALLBACK: u64 = 0xFA11;
    pub const SOLVE_EXPLORE: u64 = 0xE4_9103;
    /// Pose solver: initial directions of the self-motion walk; the last-resort swarms.
    pub const SOLVE_WALK: u64 = 0x3A1C_57E9;
    pub const SOLVE_SWARM: u64 = 0x5_3A4B;
    /// Evaluation: the uniform seeds of the reference IK solutions (diversity).
    pub const EVAL_REFERENCE: u64 = 0xEF_4EF0;
    /// Refinement: the seed particles drawn around a sample.
    pub const REFINE_SEEDS: u64 = 0x005E_ED0F_5EED;

    /// The allowed-collision pass over random configurations of a URDF robot.
    pub const NEVER_COLLIDING: u64 = 0xAC_3000;
    /// Training's end with `order_codes`: the targets the codes are ranked on, dataset
    /// stream `(seed ^ CODE_ORDER, block, DATASET)`, and their samples' noise.
    pub const CODE_ORDER: u64 = 0xC0DE_0DE5;
    /// The correction pass: its initialisation, the fit's samples, permutations.
    pub const CORRECT: u64 = 0xC0_4EC7;

    /// Every tag, for the distinctness test.
    pub const ALL: [u64; 20] = [
        CORRECT,
        SOLVE_SWARM,
        CODE_ORDER,
        NEVER_COLLIDING,
        DATASET,
        INIT_GENERATOR,
        INIT_DISCRIMINATOR,
        PREDICT,
        TRAIN_PERMUTATION,
        TRAIN_NOISE,
        TRAIN_VALIDATION,
        TRAIN_REFINE,
        SOLVE_SAMPLE,
        SOLVE_REFINE,
        SOLVE_FALLBACK,
        SOLVE_EXPLORE,
        SOLVE_WALK,
        EVAL_REFERENCE,
        REFINE_SEEDS,
        0, // the swarm's own streams `(seed, swarm, particle)` use the seed unmixed
    ];
}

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

/// A uniformly random permutation of `0..n` drawn from `r` (Fisher–Yates).
pub fn permutation(n: usize, r: &mut Rng) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = r.random_range(0..=i);
        p.swap(i, j);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_tags_are_distinct() {
        let mut t = tag::ALL.to_vec();
        t.sort_unstable();
        t.dedup();
        assert_eq!(t.len(), tag::ALL.len());
    }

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
