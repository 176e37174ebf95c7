//! One evaluation of a model on held-out targets: the raw generator and the refined solver,
//! with the metrics of the design (errors in mm in the report).

use crate::gan::IkModel;
use crate::metrics::{
    branch_coverage, centroid_gap, collision_rate, error_stats, position_errors, ErrorStats,
};
use crate::solver::{solve, Refine, SolveConfig};
use crate::Result;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Metrics of one set of configurations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub mean_mm: f64,
    pub median_mm: f64,
    pub p95_mm: f64,
    pub max_mm: f64,
    pub grmse_percent: f64,
    pub collision_rate: f64,
    pub centroid_gap_mm: f64,
    /// Branch coverage (paper-arm only; NaN otherwise).
    pub coverage: f64,
}

/// Raw generator vs refined solver on the same targets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub targets: usize,
    pub n_solutions: usize,
    /// One raw generator sample per target (coverage over `n_solutions` raw samples).
    pub raw: Report,
    /// Valid solutions returned by `solve` (refine = pso).
    pub refined: Report,
    pub reachable_fraction: f64,
    pub mean_solutions: f64,
    /// Returned rows not flagged as colliding that do collide (must be 0).
    pub unflagged_collisions: usize,
    /// Seconds to solve all targets (batch, all threads).
    pub solve_seconds: f64,
}

fn report(model: &IkModel, x: &[f64], q: &[f64], cov_q: &[f64]) -> Result<Report> {
    let robot = &model.robot;
    let e = position_errors(robot, x, q)?;
    let s: ErrorStats = error_stats(&e);
    let coverage =
        if robot.is_paper_arm_structure() { branch_coverage(robot, x, cov_q, 0.1, 1e-3)? } else { f64::NAN };
    Ok(Report {
        mean_mm: s.mean * 1e3,
        median_mm: s.median * 1e3,
        p95_mm: s.p95 * 1e3,
        max_mm: s.max * 1e3,
        grmse_percent: 100.0 * s.rmse / robot.reach(),
        collision_rate: collision_rate(robot, q),
        centroid_gap_mm: centroid_gap(robot, x, q) * 1e3,
        coverage,
    })
}

/// Evaluates `model` on targets `x` (N×3).
pub fn evaluate(model: &IkModel, x: &[f64], n_solutions: usize, seed: u64) -> Result<Evaluation> {
    evaluate_with(model, x, &SolveConfig { n_solutions, refine: Refine::Pso, seed, ..Default::default() })
}

/// [`evaluate`] with explicit solver settings (`refine` must be `Pso`). Errors on no targets.
pub fn evaluate_with(model: &IkModel, x: &[f64], sc: &SolveConfig) -> Result<Evaluation> {
    let (n_solutions, seed) = (sc.n_solutions, sc.seed);
    let d = model.dof();
    let n = crate::kinematics::check_batch("x", x, 3)?;
    if n == 0 {
        return Err(crate::Error::invalid("x", "no targets to evaluate"));
    }
    let raw1 = model.predict(x, 1, seed)?;
    let rawk = model.predict(x, n_solutions, seed)?;
    let raw = report(model, x, &raw1, &rawk)?;
    let t = Instant::now();
    let sol = solve(model, x, sc)?;
    let solve_seconds = t.elapsed().as_secs_f64();
    let refined = report(model, x, &sol.q, &sol.q)?;
    let unflagged = sol
        .q
        .chunks_exact(d)
        .zip(&sol.collision)
        .filter(|(q, c)| !q[0].is_nan() && !**c && model.robot.in_collision(q))
        .count();
    let valid = sol.valid.iter().filter(|v| **v).count();
    Ok(Evaluation {
        targets: n,
        n_solutions,
        raw,
        refined,
        reachable_fraction: sol.reachable.iter().filter(|r| **r).count() as f64 / n as f64,
        mean_solutions: valid as f64 / n as f64,
        unflagged_collisions: unflagged,
        solve_seconds,
    })
}
