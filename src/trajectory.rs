//! Motion paths (paper Figs. 8, 10, 11): a Cartesian path → a continuous, collision-free
//! joint trajectory that stays on one IK branch unless it must switch, with joint velocities
//! from the damped pseudo-inverse of eq. 24.

use crate::gan::IkModel;
use crate::kinematics::{check_batch, dls_position, joint_velocities};
use crate::solver::{solve, SolveConfig};
use crate::{Error, Result};
use nalgebra::Vector3;

/// Options of [`trajectory`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryConfig {
    /// Time step between waypoints (s).
    pub dt: f64,
    /// Largest joint step (rad, any joint) between consecutive waypoints on one branch; a
    /// larger step counts as a branch switch.
    pub max_step: f64,
    /// Largest position error (m) of a waypoint.
    pub tol: f64,
    pub seed: u64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig { dt: 0.01, max_step: 0.2, tol: 1e-6, seed: 0 }
    }
}

/// A joint trajectory along a path of T waypoints.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// T×dof joint values; NaN rows where a waypoint has no valid solution.
    pub q: Vec<f64>,
    /// T×dof joint velocities (rad/s) from eq. 24 with the path's finite-difference velocity.
    pub qdot: Vec<f64>,
    /// T position errors (m).
    pub error: Vec<f64>,
    /// T collision flags.
    pub collision: Vec<bool>,
    /// Waypoint indices where the trajectory had to switch branch (a step > max_step).
    pub switches: Vec<usize>,
    /// Largest joint step between consecutive waypoints outside the switches (rad).
    pub max_step: f64,
}

/// Largest per-joint change (rad), not wrapped: a joint with hard limits cannot pass from
/// +π to −π without turning through the whole range, so that counts as a full turn.
fn joint_step(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn follow(
    model: &IkModel,
    path: &[f64],
    start: &[f64],
    cfg: &TrajectoryConfig,
    sols: &mut dyn FnMut(usize) -> Vec<Vec<f64>>,
) -> (Vec<f64>, Vec<usize>, f64, usize) {
    let robot = &model.robot;
    let d = robot.dof();
    let t_n = path.len() / 3;
    let mut q = Vec::with_capacity(t_n * d);
    q.extend_from_slice(start);
    let mut switches = Vec::new();
    let mut max_step = 0.0f64;
    let mut failures = 0;
    for t in 1..t_n {
        if crate::cancel::requested() {
            break; // `trajectory` returns Cancelled before reading the short run
        }
        let x = Vector3::new(path[3 * t], path[3 * t + 1], path[3 * t + 2]);
        let prev: Vec<f64> = q[(t - 1) * d..t * d].to_vec();
        // Continuation: polish from the previous waypoint.
        let mut cand = if prev[0].is_nan() { vec![f64::NAN; d] } else { prev.clone() };
        let ok = !cand[0].is_nan() && {
            let e = dls_position(robot, &x, &mut cand, 30, 1e-13);
            e <= cfg.tol && !robot.in_collision(&cand) && joint_step(&cand, &prev) <= cfg.max_step
        };
        if ok {
            max_step = max_step.max(joint_step(&cand, &prev));
            q.extend_from_slice(&cand);
            continue;
        }
        // Otherwise: all solutions here, the nearest to the previous waypoint.
        let all = sols(t);
        let best = all.into_iter().min_by(|a, b| {
            let da = if prev[0].is_nan() { 0.0 } else { joint_step(a, &prev) };
            let db = if prev[0].is_nan() { 0.0 } else { joint_step(b, &prev) };
            da.total_cmp(&db)
        });
        match best {
            Some(b) => {
                let step = if prev[0].is_nan() { 0.0 } else { joint_step(&b, &prev) };
                if step > cfg.max_step {
                    switches.push(t);
                } else {
                    max_step = max_step.max(step);
                }
                q.extend_from_slice(&b);
            }
            None => {
                failures += 1;
                q.extend(std::iter::repeat_n(f64::NAN, d));
            }
        }
    }
    (q, switches, max_step, failures)
}

/// Follows `path` (T×3, m) with the model's solutions: every start branch is tried and the
/// trajectory with the fewest unsolved waypoints, then fewest switches, then least joint
/// motion is kept.
pub fn trajectory(model: &IkModel, path: &[f64], cfg: &TrajectoryConfig) -> Result<Trajectory> {
    let t_n = check_batch("path", path, 3)?;
    if t_n < 2 {
        return Err(Error::shape("path", "(T, 3) with T >= 2", format!("({t_n}, 3)")));
    }
    crate::limits::check_count("path length", t_n, crate::limits::MAX_TRAJECTORY)?;
    if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
        return Err(Error::invalid("dt", format!("must be finite and > 0, got {}", cfg.dt)));
    }
    if !(cfg.max_step.is_finite() && cfg.max_step > 0.0) {
        return Err(Error::invalid("max_step", format!("must be finite and > 0, got {}", cfg.max_step)));
    }
    let robot = &model.robot;
    let d = robot.dof();
    let sc = SolveConfig { n_solutions: 8, seed: cfg.seed, tol: cfg.tol, ..Default::default() };
    let first = solve(model, &path[..3], &sc)?;
    let starts: Vec<Vec<f64>> =
        (0..first.k).filter(|&s| first.valid[s]).map(|s| first.q[s * d..(s + 1) * d].to_vec()).collect();
    if starts.is_empty() {
        return Err(Error::invalid(
            "path",
            "no valid solution at the first waypoint (unreachable or colliding)",
        ));
    }
    let mut cache: Vec<Option<Vec<Vec<f64>>>> = vec![None; t_n];
    let mut sols = |t: usize| -> Vec<Vec<f64>> {
        if cache[t].is_none() {
            let s = solve(model, &path[3 * t..3 * t + 3], &sc).ok();
            let v = s
                .map(|s| (0..s.k).filter(|&j| s.valid[j]).map(|j| s.q[j * d..(j + 1) * d].to_vec()).collect())
                .unwrap_or_default();
            cache[t] = Some(v);
        }
        cache[t].clone().unwrap()
    };
    // (joint values, switches, largest step, unsolved waypoints, total motion)
    type Run = (Vec<f64>, Vec<usize>, f64, usize, f64);
    let mut best: Option<Run> = None;
    for s in &starts {
        let (q, sw, ms, fail) = follow(model, path, s, cfg, &mut sols);
        let motion: f64 = q
            .chunks_exact(d)
            .zip(q.chunks_exact(d).skip(1))
            .map(|(a, b)| joint_step(a, b))
            .filter(|v| v.is_finite())
            .sum();
        let key = (fail, sw.len(), motion);
        let better = match &best {
            None => true,
            Some((_, bsw, _, bfail, bmot)) => {
                (key.0, key.1) < (*bfail, bsw.len())
                    || ((key.0, key.1) == (*bfail, bsw.len()) && key.2 < *bmot)
            }
        };
        if better {
            best = Some((q, sw, ms, fail, motion));
        }
    }
    crate::cancel::check("trajectory")?; // a cancelled solve above left waypoints unsolved
    let (q, switches, max_step, _, _) = best.expect("at least one start");
    let mut qdot = vec![0.0; t_n * d];
    let mut error = vec![f64::NAN; t_n];
    let mut collision = vec![false; t_n];
    for t in 0..t_n {
        let qt = &q[t * d..(t + 1) * d];
        if qt[0].is_nan() {
            qdot[t * d..(t + 1) * d].fill(f64::NAN);
            continue;
        }
        let x = Vector3::new(path[3 * t], path[3 * t + 1], path[3 * t + 2]);
        error[t] = (robot.position(qt) - x).norm();
        collision[t] = robot.in_collision(qt);
        let (a, b) = (t.saturating_sub(1), (t + 1).min(t_n - 1));
        let span = (b - a) as f64 * cfg.dt;
        let xdot: Vec<f64> = (0..3).map(|k| (path[3 * b + k] - path[3 * a + k]) / span).collect();
        let v = joint_velocities(robot, qt, &xdot)?;
        qdot[t * d..(t + 1) * d].copy_from_slice(&v);
    }
    Ok(Trajectory { q, qdot, error, collision, switches, max_step })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gan::testing::trained;
    use crate::metrics::joint_distance;

    #[test]
    fn trajectories_on_a_line_and_a_circle_are_continuous_exact_and_free() {
        let m = trained();
        let t_n = 200;
        let line: Vec<f64> = (0..t_n)
            .flat_map(|t| {
                let s = t as f64 / (t_n - 1) as f64;
                [0.08, -0.05 + 0.1 * s, 0.08]
            })
            .collect();
        let circle: Vec<f64> = (0..t_n)
            .flat_map(|t| {
                let a = std::f64::consts::TAU * t as f64 / (t_n - 1) as f64;
                [0.09 + 0.03 * a.cos(), 0.03 * a.sin(), 0.07]
            })
            .collect();
        for (name, path) in [("line", line), ("circle", circle)] {
            let tr = trajectory(m, &path, &TrajectoryConfig::default()).unwrap();
            assert!(tr.switches.is_empty(), "{name}: switches at {:?}", tr.switches);
            assert!(tr.max_step <= 0.2, "{name}: step {}", tr.max_step);
            for t in 0..t_n {
                assert!(tr.error[t] <= 1e-6, "{name} waypoint {t}: error {}", tr.error[t]);
                assert!(!tr.collision[t] && !m.robot.in_collision(&tr.q[3 * t..3 * t + 3]));
            }
            assert!(tr.qdot.iter().all(|v| v.is_finite()));
            let jumps =
                tr.q.chunks_exact(3)
                    .zip(tr.q.chunks_exact(3).skip(1))
                    .map(|(a, b)| joint_distance(a, b))
                    .fold(0.0, f64::max);
            eprintln!("{name}: largest joint step {jumps:.4} rad");
        }
        assert!(trajectory(m, &[0.1, 0.0, 0.05], &TrajectoryConfig::default()).is_err());
        assert!(trajectory(m, &[1.0, 0.0, 0.0, 1.0, 0.1, 0.0], &TrajectoryConfig::default()).is_err());
    }
}
