//! Resource bounds, stated once: every size that drives an allocation or a loop is checked
//! here where it enters (configs' `validate`, `Dataset::generate`, `IkModel::predict`,
//! loaders), **before** anything is allocated, and a request whose memory would exceed the
//! budget is refused with [`Error::Resource`] saying how much it would need.
//!
//! The memory budget defaults to half of the physical memory (`MemTotal` of
//! `/proc/meminfo`; 8 GiB where that cannot be read); the environment variable
//! `GANPSO_MEMORY_BUDGET` (bytes, read on first use) or [`set_memory_budget`] (Python:
//! `gp.set_memory_budget`) replace it.

use crate::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};

/// Samples of one dataset (`Dataset::generate`, `.npz` files).
pub const MAX_DATASET: usize = 10_000_000;
/// Generator samples per target (`predict`'s `n_samples`, `solve`'s `candidates`).
pub const MAX_SAMPLES: usize = 100_000;
/// Solutions returned per target.
pub const MAX_SOLUTIONS: usize = 10_000;
/// Exploration seeds per solution found (`solve`'s `explore`).
pub const MAX_EXPLORE: usize = 10_000;
/// Particles of one swarm.
pub const MAX_PARTICLES: usize = 1_000_000;
/// Iterations of one swarm.
pub const MAX_ITERATIONS: usize = 1_000_000;
/// Width of one hidden layer (also the tuner's `width_max`).
pub const MAX_HIDDEN_WIDTH: usize = 16_384;
/// Hidden layers of one network.
pub const MAX_HIDDEN_LAYERS: usize = 64;
/// Dimension of the generator's noise z.
pub const MAX_NOISE_DIM: usize = 4_096;
/// Minibatch size.
pub const MAX_BATCH_SIZE: usize = 1_000_000;
/// Training epochs.
pub const MAX_EPOCHS: usize = 100_000_000;
/// Points of one trajectory.
pub const MAX_TRAJECTORY: usize = 1_000_000;
/// Targets of one call (`predict`, `solve`).
pub const MAX_TARGETS: usize = 100_000_000;

/// Largest |coordinate| and size (m) of any geometry: robot links, tool and base offsets,
/// joint limits, obstacles, the ground. Beyond it f64 distance queries lose all precision
/// (and parry's EPA can fail), so larger values are refused, not computed wrongly.
pub const MAX_LENGTH: f64 = 1e6;

/// Largest size (m) of one shape: obstacle radii and box half extents, capsule radii.
/// Distances to larger boxes lose millimetres in parry's queries (measured: exact to 1e-10 m
/// up to half extents of 6e5 m, 3 mm off at 7e5 m), so the accepted range stops well below.
pub const MAX_SIZE: f64 = 1e5;

/// Every value finite with |v| ≤ [`MAX_LENGTH`].
pub fn check_coords(what: &str, values: &[f64]) -> Result<()> {
    crate::error::ensure_finite(what, values)?;
    match values.iter().position(|v| v.abs() > MAX_LENGTH) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            what,
            format!("{:e} (value {i}) is outside the accepted range ±{MAX_LENGTH:e} m", values[i]),
        )),
    }
}

/// A size in (0, [`MAX_SIZE`]] (or [0, MAX_SIZE] with `zero_ok`).
pub fn check_size(what: &str, v: f64, zero_ok: bool) -> Result<()> {
    let low_ok = if zero_ok { v >= 0.0 } else { v > 0.0 };
    if v.is_finite() && low_ok && v <= MAX_SIZE {
        Ok(())
    } else {
        let lo = if zero_ok { "[0" } else { "(0" };
        Err(Error::invalid(what, format!("must be in {lo}, {MAX_SIZE:e}] m, got {v}")))
    }
}

/// Default budget where `/proc/meminfo` cannot be read.
const FALLBACK_BUDGET: u64 = 8 << 30;
/// 0 = not yet initialised.
static BUDGET: AtomicU64 = AtomicU64::new(0);

fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

fn default_budget() -> u64 {
    if let Some(b) = std::env::var("GANPSO_MEMORY_BUDGET").ok().and_then(|s| s.trim().parse::<u64>().ok()) {
        if b > 0 {
            return b;
        }
    }
    physical_memory().map_or(FALLBACK_BUDGET, |m| m / 2)
}

/// The memory budget (bytes) one request may use.
pub fn memory_budget() -> u64 {
    match BUDGET.load(Ordering::Relaxed) {
        0 => {
            let b = default_budget();
            BUDGET.store(b, Ordering::Relaxed);
            b
        }
        b => b,
    }
}

/// Sets the memory budget (bytes, > 0) for every later request.
pub fn set_memory_budget(bytes: u64) -> Result<()> {
    if bytes == 0 {
        return Err(Error::invalid("memory budget", "must be > 0 bytes"));
    }
    BUDGET.store(bytes, Ordering::Relaxed);
    Ok(())
}

fn human(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..=1_048_575 => format!("{bytes} B"),
        1_048_576..=1_073_741_823 => format!("{:.1} MiB", b / 1_048_576.0),
        _ => format!("{:.1} GiB", b / 1_073_741_824.0),
    }
}

/// Refuses a request of `n_bytes` (None = overflows u64) above the memory budget.
pub fn check_bytes(what: &str, n_bytes: Option<u64>) -> Result<()> {
    let budget = memory_budget();
    match n_bytes {
        Some(n) if n <= budget => Ok(()),
        Some(n) => Err(Error::Resource {
            what: what.into(),
            reason: format!(
                "would need {} ({n} bytes), more than the memory budget of {} ({budget} bytes; \
                 set GANPSO_MEMORY_BUDGET or gp.set_memory_budget to change it)",
                human(n),
                human(budget)
            ),
        }),
        None => Err(Error::Resource {
            what: what.into(),
            reason: format!("would need more than 2^64 bytes (memory budget {})", human(budget)),
        }),
    }
}

/// Refuses a count above its stated limit.
pub fn check_count(what: &str, n: usize, max: usize) -> Result<()> {
    if n <= max {
        Ok(())
    } else {
        Err(Error::Resource { what: what.into(), reason: format!("{n} exceeds the limit of {max}") })
    }
}

/// `a · b · … · bytes_each` as u64, None on overflow.
pub fn bytes_of(counts: &[usize], bytes_each: usize) -> Option<u64> {
    counts.iter().try_fold(bytes_each as u64, |acc, &c| acc.checked_mul(c as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_bytes() {
        assert!(check_count("n", 10, 10).is_ok());
        let e = check_count("n", 11, 10).unwrap_err();
        assert!(matches!(e, Error::Resource { .. }) && e.to_string().contains("limit of 10"), "{e}");
        assert_eq!(bytes_of(&[2, 3], 8), Some(48));
        assert_eq!(bytes_of(&[usize::MAX, 3], 8), None);
        assert!(check_bytes("x", None).is_err());
        let e = check_bytes("dataset", Some(u64::MAX)).unwrap_err();
        assert!(e.to_string().contains("would need"), "{e}");
        assert!(check_bytes("x", Some(1)).is_ok());
        assert!(memory_budget() > 0);
        assert!(set_memory_budget(0).is_err());
    }
}
