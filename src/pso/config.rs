//! Swarm settings, the search box and the result record.

use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, Error, Result};

/// Settings of one swarm run. Unknown keys are rejected when deserialising; missing keys take
/// the [`Default`] values.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PsoConfig {
    /// Swarm size P (paper: 50 or 100).
    pub particles: usize,
    /// Maximum number of velocity/position updates (the initial evaluation is not counted).
    pub iterations: usize,
    /// Inertia weight `w` on the previous velocity.
    pub inertia: f64,
    /// Cognitive coefficient `c_p` (pull towards the particle's own best).
    pub c_p: f64,
    /// Social coefficient `c_g` (pull towards the swarm's best).
    pub c_g: f64,
    /// Velocity limit per dimension, as a fraction of that dimension's bound range.
    pub velocity_clamp: f64,
    /// Stop when the best cost improved by less than `tol` (absolute) over the last
    /// `patience` iterations; 0 disables this test.
    pub tol: f64,
    /// Window, in iterations, of the `tol` test.
    pub patience: usize,
    /// Stop as soon as the best cost is ≤ this value.
    pub target_cost: Option<f64>,
    /// Seed of all random streams.
    pub seed: u64,
}

impl Default for PsoConfig {
    fn default() -> Self {
        PsoConfig {
            particles: 50,
            iterations: 100,
            inertia: 0.7,
            c_p: 0.5,
            c_g: 0.9,
            velocity_clamp: 0.2,
            tol: 0.0,
            patience: 20,
            target_cost: None,
            seed: 0,
        }
    }
}

/// A field out of range: [`Error::Config`] naming it, as `TrainConfig::validate` reports.
fn bad(key: &str, reason: impl Into<String>) -> Error {
    Error::Config { key: key.into(), reason: reason.into() }
}

fn finite_non_negative(what: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(what, format!("must be finite and >= 0, got {v}")))
    }
}

impl PsoConfig {
    /// [`PsoConfig::validate`] plus the iteration limit, for runs whose loop this crate drives
    /// (an ask/tell [`crate::pso::Swarm`] is driven, and stopped, by its caller).
    pub fn validate_run(&self) -> Result<()> {
        self.validate()?;
        crate::limits::check_count("PsoConfig.iterations", self.iterations, crate::limits::MAX_ITERATIONS)
    }

    /// Checks every field; a bad value is [`Error::Config`] naming the field, a size above
    /// its limit [`Error::Resource`].
    pub fn validate(&self) -> Result<()> {
        if self.particles == 0 {
            return Err(bad("PsoConfig.particles", "must be >= 1, got 0"));
        }
        if self.iterations == 0 {
            return Err(bad("PsoConfig.iterations", "must be >= 1, got 0"));
        }
        crate::limits::check_count("PsoConfig.particles", self.particles, crate::limits::MAX_PARTICLES)?;
        finite_non_negative("PsoConfig.inertia", self.inertia)?;
        finite_non_negative("PsoConfig.c_p", self.c_p)?;
        finite_non_negative("PsoConfig.c_g", self.c_g)?;
        if !(self.velocity_clamp.is_finite() && self.velocity_clamp > 0.0) {
            return Err(bad(
                "PsoConfig.velocity_clamp",
                format!("must be finite and > 0, got {}", self.velocity_clamp),
            ));
        }
        finite_non_negative("PsoConfig.tol", self.tol)?;
        if self.tol > 0.0 && self.patience == 0 {
            return Err(bad("PsoConfig.patience", "must be >= 1 when tol > 0, got 0"));
        }
        if let Some(t) = self.target_cost {
            if t.is_nan() {
                return Err(bad("PsoConfig.target_cost", "must not be NaN"));
            }
        }
        Ok(())
    }
}

/// An axis-aligned search box: `lower[j] <= x[j] <= upper[j]` for every dimension `j`.
/// Always valid: non-empty, equal lengths, finite, `lower <= upper` (equal pins a dimension).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawBounds")]
pub struct Bounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Unchecked form used only to validate deserialised bounds.
#[derive(Deserialize)]
struct RawBounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl TryFrom<RawBounds> for Bounds {
    type Error = Error;
    fn try_from(r: RawBounds) -> Result<Self> {
        Bounds::new(r.lower, r.upper)
    }
}

impl Bounds {
    /// Checks and builds a box; errors name the bad dimension and its values.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Self> {
        if lower.is_empty() {
            return Err(Error::invalid("Bounds", "no dimensions (lower is empty)"));
        }
        if lower.len() != upper.len() {
            return Err(Error::shape(
                "Bounds.upper",
                format!("{} values (as many as lower)", lower.len()),
                format!("{} values", upper.len()),
            ));
        }
        ensure_finite("Bounds.lower", &lower)?;
        ensure_finite("Bounds.upper", &upper)?;
        if let Some(j) = (0..lower.len()).find(|&j| lower[j] > upper[j]) {
            return Err(Error::invalid(
                format!("Bounds dimension {j}"),
                format!("lower {} > upper {}", lower[j], upper[j]),
            ));
        }
        if let Some(j) = (0..lower.len()).find(|&j| !(upper[j] - lower[j]).is_finite()) {
            return Err(Error::invalid(
                format!("Bounds dimension {j}"),
                format!("range {} .. {} is too wide (upper − lower overflows)", lower[j], upper[j]),
            ));
        }
        Ok(Bounds { lower, upper })
    }

    /// The same interval `[lo, hi]` in each of `d` dimensions.
    pub fn uniform(d: usize, lo: f64, hi: f64) -> Result<Self> {
        Bounds::new(vec![lo; d], vec![hi; d])
    }

    /// Number of dimensions d.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Lower corner (d values).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper corner (d values).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Whether the d-vector `x` lies inside the closed box.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter().zip(self.lower.iter().zip(&self.upper)).all(|(v, (lo, hi))| *lo <= *v && *v <= *hi)
    }

    /// Clamps the d-vector `x` into the box in place.
    pub fn clamp(&self, x: &mut [f64]) {
        for (v, (lo, hi)) in x.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *v = v.clamp(*lo, *hi);
        }
    }
}

/// Outcome of one swarm run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PsoResult {
    /// Best position found (d values).
    pub best_x: Vec<f64>,
    /// Its cost (+inf if every evaluation was NaN or +inf).
    pub best_cost: f64,
    /// Updates performed (≤ `PsoConfig::iterations`; fewer on early stop).
    pub iterations: usize,
    /// Objective evaluations, `(iterations + 1) · particles`.
    pub evaluations: usize,
    /// Best cost after initialisation (`[0]`) and after each update; non-increasing,
    /// `iterations + 1` entries.
    pub history: Vec<f64>,
    /// Whether a stopping test (`target_cost` or `tol`) fired before the iteration limit.
    pub converged: bool,
}
