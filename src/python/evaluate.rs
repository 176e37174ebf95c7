//! `evaluate` (mirrors `evaluate.rs`): the same evaluation as `ganpso eval --json`.

use super::conv::{to_py, Targets};
use super::gan::PyIkModel;
use super::signals::interruptible;
use crate::evaluate::{evaluate_held_out, evaluate_poses, evaluate_with, AnyEvaluation, TIMED_POSES};
use crate::solver::SolveConfig;
use pyo3::prelude::*;

/// Evaluates `model` on held-out targets: the raw generator (one sample per target; for a pose
/// model one per mode code of every target) and the
/// refined solver, exactly as `ganpso eval --model M --n N --seed S --n-solutions K
/// --explore E --json` (same defaults; same dict, errors in mm). Targets are `n` collision-free
/// samples of the model's robot drawn with `seed`, or `x` when given: positions (N, 3), or
/// for a pose model poses (N, 4, 4) / position + quaternion (N, 7) (the first 200 timed one
/// by one). Keys: targets,
/// n_solutions, raw and refined (mean_mm, median_mm, p95_mm, max_mm, grmse_percent,
/// collision_rate, centroid_gap_mm, coverage — None unless paper-arm-structured),
/// reachable_fraction, mean_solutions, unflagged_collisions, solve_seconds (wall clock).
/// A pose model's dict (held-out poses: FK of the samples) has instead: targets,
/// n_solutions, raw (samples_per_pose — one per mode code —, median_mm, mean_mm, median_deg,
/// mean_deg, outside_limits — the share of raw samples still outside the limits after
/// decoding's whole turn and Euler flip, clamped onto them —, colliding, code0_median_mm / code0_median_deg — code 0's samples
/// alone, what predict(pose, 1) returns),
/// generator and uniform (the solver seeded by the generator / by uniform draws: success,
/// mean_solutions, first_median_us, first_p99_us, batch_per_s, unflagged_invalid),
/// diversity (targets, samples, kernel_sigma, mmd2_raw, mmd2_floor: PAIK's MMD against a
/// reference set of IK solutions) and, for UR-structured arms, branch_coverage,
/// branch_coverage_at_distinct, branch_coverage_generator (None otherwise).
#[pyfunction]
#[pyo3(signature = (model, n=1000, seed=999, n_solutions=8, explore=8, x=None))]
pub fn evaluate<'py>(
    py: Python<'py>,
    model: &PyIkModel,
    #[pyo3(from_py_with = super::conv::count)] n: usize,
    #[pyo3(from_py_with = super::conv::seed)] seed: u64,
    #[pyo3(from_py_with = super::conv::count)] n_solutions: usize,
    #[pyo3(from_py_with = super::conv::count)] explore: usize,
    x: Option<Targets>,
) -> PyResult<Bound<'py, PyAny>> {
    let m = &model.inner;
    let sc = SolveConfig { n_solutions, explore, ..SolveConfig::default() };
    let ev = interruptible(py, false, || match &x {
        Some(Targets::Positions(b)) => evaluate_with(m, &b.data, &sc).map(AnyEvaluation::Position),
        // (A position model is refused by its first step, the raw samples.)
        Some(Targets::Poses { poses, .. }) => {
            evaluate_poses(m, poses, &sc, TIMED_POSES).map(AnyEvaluation::Pose)
        }
        None => evaluate_held_out(m, n, seed, &sc),
    })??;
    to_py(py, &ev)
}
