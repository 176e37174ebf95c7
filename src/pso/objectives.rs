//! Objectives: the batch trait, adaptors for closures, and the classic test functions.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::Bounds;
use crate::error::{Error, Result};

/// A cost function scoring a whole swarm at once.
///
/// `x` holds P positions of `d` values each (P×d, row-major); write P costs to `out`.
/// Lower is better; NaN is treated as +inf. An `Err` aborts the run and is returned unchanged.
pub trait BatchObjective: Sync {
    /// Scores the swarm; may use rayon internally. Called by [`minimize`](super::minimize).
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()>;

    /// Sequential variant, called by [`minimize_seq`](super::minimize_seq) and
    /// [`minimize_many`](super::minimize_many) (which already run one swarm per thread).
    /// Override it when `evaluate` is parallel; by default it calls `evaluate`.
    fn evaluate_seq(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        self.evaluate(x, d, out)
    }
}

impl<T: BatchObjective + ?Sized> BatchObjective for &T {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate(x, d, out)
    }
    fn evaluate_seq(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate_seq(x, d, out)
    }
}

impl<T: BatchObjective + ?Sized> BatchObjective for Box<T> {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate(x, d, out)
    }
    fn evaluate_seq(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate_seq(x, d, out)
    }
}

impl<T: BatchObjective + ?Sized + Send> BatchObjective for Arc<T> {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate(x, d, out)
    }
    fn evaluate_seq(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (**self).evaluate_seq(x, d, out)
    }
}

/// Checks the batch layout: `d >= 1` and `x.len() == out.len() · d`.
fn check_batch(x: &[f64], d: usize, out: &[f64]) -> Result<()> {
    if d == 0 || x.len() != out.len() * d {
        return Err(Error::shape(
            "objective input",
            format!("{}×{d} values", out.len()),
            format!("{} values", x.len()),
        ));
    }
    Ok(())
}

/// Adaptor for an infallible per-particle cost `f(x_i) -> cost`; `evaluate` scores particles
/// in parallel with rayon (each cost depends only on its own row, so the result is the same
/// on any number of threads), `evaluate_seq` in a plain loop.
#[derive(Clone, Copy, Debug)]
pub struct PerParticle<F>(pub F);

impl<F: Fn(&[f64]) -> f64 + Sync> BatchObjective for PerParticle<F> {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        check_batch(x, d, out)?;
        x.par_chunks(d).zip(out.par_iter_mut()).for_each(|(xi, o)| *o = (self.0)(xi));
        Ok(())
    }

    fn evaluate_seq(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        check_batch(x, d, out)?;
        for (xi, o) in x.chunks_exact(d).zip(out.iter_mut()) {
            *o = (self.0)(xi);
        }
        Ok(())
    }
}

/// Adaptor for a batch closure `f(x: P×d, d, out: P) -> Result<()>` (e.g. a vectorised or
/// foreign objective). Both entry points call the closure as is.
#[derive(Clone, Copy, Debug)]
pub struct BatchFn<F>(pub F);

impl<F: Fn(&[f64], usize, &mut [f64]) -> Result<()> + Sync> BatchObjective for BatchFn<F> {
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        (self.0)(x, d, out)
    }
}

/// The classic benchmark functions; each has minimum 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Builtin {
    /// Σ x_j², minimum at 0.
    Sphere,
    /// Σ 100(x_{j+1} − x_j²)² + (1 − x_j)², minimum at (1, …, 1); needs d ≥ 2.
    Rosenbrock,
    /// 10d + Σ x_j² − 10 cos(2π x_j), minimum at 0; many local minima.
    Rastrigin,
}

impl Builtin {
    /// All built-ins, in name order of [`Builtin::NAMES`].
    pub const ALL: [Builtin; 3] = [Builtin::Sphere, Builtin::Rosenbrock, Builtin::Rastrigin];
    /// Valid names for [`Builtin::from_name`].
    pub const NAMES: [&'static str; 3] = ["sphere", "rosenbrock", "rastrigin"];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Builtin::Sphere => "sphere",
            Builtin::Rosenbrock => "rosenbrock",
            Builtin::Rastrigin => "rastrigin",
        }
    }

    /// Looks a built-in up by name (case-insensitive); the error lists the valid names.
    pub fn from_name(name: &str) -> Result<Self> {
        Builtin::ALL.into_iter().find(|b| b.name().eq_ignore_ascii_case(name.trim())).ok_or_else(|| {
            Error::invalid(
                "objective",
                format!("unknown builtin {name:?}; valid names: {}", Builtin::NAMES.join(", ")),
            )
        })
    }

    /// Position of the global minimum in `d` dimensions.
    pub fn argmin(self, d: usize) -> Vec<f64> {
        match self {
            Builtin::Rosenbrock => vec![1.0; d],
            Builtin::Sphere | Builtin::Rastrigin => vec![0.0; d],
        }
    }

    /// Cost of one position.
    pub fn cost(self, x: &[f64]) -> f64 {
        match self {
            Builtin::Sphere => x.iter().map(|v| v * v).sum(),
            Builtin::Rosenbrock => x
                .windows(2)
                .map(|w| {
                    let a = w[1] - w[0] * w[0];
                    let b = 1.0 - w[0];
                    100.0 * a * a + b * b
                })
                .sum(),
            Builtin::Rastrigin => {
                x.iter().map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos() + 10.0).sum()
            }
        }
    }
}

impl FromStr for Builtin {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Builtin::from_name(s)
    }
}

impl fmt::Display for Builtin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl BatchObjective for Builtin {
    // Cheap functions: a plain loop beats rayon dispatch at swarm sizes of interest.
    fn evaluate(&self, x: &[f64], d: usize, out: &mut [f64]) -> Result<()> {
        check_batch(x, d, out)?;
        if *self == Builtin::Rosenbrock && d < 2 {
            return Err(Error::invalid("rosenbrock", format!("needs d >= 2, got {d}")));
        }
        for (xi, o) in x.chunks_exact(d).zip(out.iter_mut()) {
            *o = self.cost(xi);
        }
        Ok(())
    }
}

/// The standard search box of a built-in in `d` dimensions: sphere and rastrigin ±5.12,
/// rosenbrock ±2.048.
pub fn builtin_bounds(kind: Builtin, d: usize) -> Result<Bounds> {
    let r = match kind {
        Builtin::Sphere | Builtin::Rastrigin => 5.12,
        Builtin::Rosenbrock => 2.048,
    };
    Bounds::uniform(d, -r, r)
}
