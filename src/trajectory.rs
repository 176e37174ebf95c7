//! Motion paths (paper Figs. 8, 10, 11): a Cartesian path — positions, or full poses for a
//! pose model — → a continuous, collision-free joint trajectory that stays on one IK branch
//! unless it must switch, with joint velocities from the damped pseudo-inverse of eq. 24
//! (of the linear velocity, or of the full twist along a pose path).

use crate::gan::IkModel;
use crate::kinematics::{
    check_batch, dls_pose, dls_position, joint_velocities, pose_error, rotation_vector, Frame, PosePolish,
};
use crate::solver::{solve, solve_poses, SolveConfig};
use crate::{Error, Result};
use nalgebra::Vector3;

/// The waypoints of a path: positions (T×3, m) or poses.
#[derive(Clone, Copy)]
enum Waypoints<'a> {
    Positions(&'a [f64]),
    Poses(&'a [Frame]),
}

impl Waypoints<'_> {
    fn len(&self) -> usize {
        match self {
            Waypoints::Positions(p) => p.len() / 3,
            Waypoints::Poses(p) => p.len(),
        }
    }

    fn position(&self, t: usize) -> Vector3<f64> {
        match self {
            Waypoints::Positions(p) => Vector3::new(p[3 * t], p[3 * t + 1], p[3 * t + 2]),
            Waypoints::Poses(p) => p[t].pos,
        }
    }

    /// Polishes `q` onto waypoint `t`; whether it is within the tolerances.
    fn polish(&self, model: &IkModel, t: usize, q: &mut [f64], cfg: &TrajectoryConfig) -> bool {
        match self {
            Waypoints::Positions(_) => dls_position(&model.robot, &self.position(t), q, 30, 1e-13) <= cfg.tol,
            Waypoints::Poses(p) => {
                let pp = PosePolish {
                    iters: 30,
                    tol_pos: 1e-3 * cfg.tol,
                    tol_rot: 1e-3 * cfg.tol_rot,
                    length: 0.2,
                };
                let (e, r) = dls_pose(&model.robot, &p[t], q, &pp);
                e <= cfg.tol && r <= cfg.tol_rot
            }
        }
    }

    /// The model's valid solutions of waypoint `t`.
    fn solutions(&self, model: &IkModel, t: usize, sc: &SolveConfig) -> Result<crate::solver::Solutions> {
        match self {
            Waypoints::Positions(p) => solve(model, &p[3 * t..3 * t + 3], sc),
            Waypoints::Poses(p) => solve_poses(model, &p[t..t + 1], sc),
        }
    }

    /// (position error m, orientation error rad — NaN on a position path) of `q` at `t`.
    fn errors(&self, model: &IkModel, t: usize, q: &[f64]) -> (f64, f64) {
        match self {
            Waypoints::Positions(_) => ((model.robot.position(q) - self.position(t)).norm(), f64::NAN),
            Waypoints::Poses(p) => pose_error(&p[t], &model.robot.fk(q)),
        }
    }

    /// The path's velocity at `t` by central differences (one-sided at the ends): linear
    /// (3) on a position path, the twist (linear, then angular) on a pose path.
    fn velocity(&self, t: usize, dt: f64) -> Vec<f64> {
        let (a, b) = (t.saturating_sub(1), (t + 1).min(self.len() - 1));
        let span = (b - a) as f64 * dt;
        let v = (self.position(b) - self.position(a)) / span;
        match self {
            Waypoints::Positions(_) => v.iter().copied().collect(),
            Waypoints::Poses(p) => {
                let w = rotation_vector(&(p[b].rot * p[a].rot.transpose())) / span;
                v.iter().chain(w.iter()).copied().collect()
            }
        }
    }
}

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
    /// Pose paths: largest orientation error (rad) of a waypoint.
    pub tol_rot: f64,
    pub seed: u64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig { dt: 0.01, max_step: 0.2, tol: 1e-6, tol_rot: 1e-6, seed: 0 }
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
    /// T orientation errors (rad) along a pose path; NaN along a position path.
    pub rot_error: Vec<f64>,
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
    path: Waypoints,
    start: &[f64],
    cfg: &TrajectoryConfig,
    sols: &mut dyn FnMut(usize) -> Vec<Vec<f64>>,
) -> (Vec<f64>, Vec<usize>, f64, usize) {
    let robot = &model.robot;
    let d = robot.dof();
    let t_n = path.len();
    let mut q = Vec::with_capacity(t_n * d);
    q.extend_from_slice(start);
    let mut switches = Vec::new();
    let mut max_step = 0.0f64;
    let mut failures = 0;
    for t in 1..t_n {
        if crate::cancel::requested() {
            break; // `trajectory` returns Cancelled before reading the short run
        }
        let prev: Vec<f64> = q[(t - 1) * d..t * d].to_vec();
        // Continuation: polish from the previous waypoint.
        let mut cand = if prev[0].is_nan() { vec![f64::NAN; d] } else { prev.clone() };
        let ok = !cand[0].is_nan()
            && path.polish(model, t, &mut cand, cfg)
            && !robot.in_collision(&cand)
            && joint_step(&cand, &prev) <= cfg.max_step;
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
    along(model, Waypoints::Positions(path), cfg)
}

/// [`trajectory`] along a path of poses (a pose model): each waypoint within `tol` m and
/// `tol_rot` rad, joint velocities from the path's twist.
pub fn trajectory_poses(model: &IkModel, path: &[Frame], cfg: &TrajectoryConfig) -> Result<Trajectory> {
    if path.len() < 2 {
        return Err(Error::shape("path", "(T, 4, 4) with T >= 2", format!("({}, 4, 4)", path.len())));
    }
    if !(cfg.tol_rot.is_finite() && cfg.tol_rot > 0.0) {
        return Err(Error::invalid("tol_rot", format!("must be finite and > 0, got {}", cfg.tol_rot)));
    }
    along(model, Waypoints::Poses(path), cfg)
}

fn along(model: &IkModel, path: Waypoints, cfg: &TrajectoryConfig) -> Result<Trajectory> {
    let t_n = path.len();
    crate::limits::check_count("path length", t_n, crate::limits::MAX_TRAJECTORY)?;
    if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
        return Err(Error::invalid("dt", format!("must be finite and > 0, got {}", cfg.dt)));
    }
    if !(cfg.max_step.is_finite() && cfg.max_step > 0.0) {
        return Err(Error::invalid("max_step", format!("must be finite and > 0, got {}", cfg.max_step)));
    }
    let d = model.robot.dof();
    let sc = SolveConfig {
        n_solutions: 8,
        seed: cfg.seed,
        tol: cfg.tol,
        tol_rot: cfg.tol_rot,
        ..Default::default()
    };
    let first = path.solutions(model, 0, &sc)?;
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
            let s = path.solutions(model, t, &sc).ok();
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
    finish(model, path, cfg, q, switches, max_step)
}

/// Errors, collision flags and joint velocities of the chosen joint path.
fn finish(
    model: &IkModel,
    path: Waypoints,
    cfg: &TrajectoryConfig,
    q: Vec<f64>,
    switches: Vec<usize>,
    max_step: f64,
) -> Result<Trajectory> {
    let (robot, t_n) = (&model.robot, path.len());
    let d = robot.dof();
    let mut qdot = vec![0.0; t_n * d];
    let (mut error, mut rot_error) = (vec![f64::NAN; t_n], vec![f64::NAN; t_n]);
    let mut collision = vec![false; t_n];
    for t in 0..t_n {
        let qt = &q[t * d..(t + 1) * d];
        if qt[0].is_nan() {
            qdot[t * d..(t + 1) * d].fill(f64::NAN);
            continue;
        }
        (error[t], rot_error[t]) = path.errors(model, t, qt);
        collision[t] = robot.in_collision(qt);
        let v = joint_velocities(robot, qt, &path.velocity(t, cfg.dt))?;
        qdot[t * d..(t + 1) * d].copy_from_slice(&v);
    }
    Ok(Trajectory { q, qdot, error, rot_error, collision, switches, max_step })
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

    #[test]
    fn pose_path_of_a_redundant_arm_is_continuous_exact_and_free() {
        // An untrained generator: its seeds are poor, the fallback finds the start; along the
        // path the continuation does the work.
        let m = crate::gan::testing::untrained_pose_model("panda");
        let robot = &m.robot;
        let start = robot.fk(&[0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.4]);
        let t_n = 60;
        let path: Vec<Frame> = (0..t_n)
            .map(|t| {
                let s = t as f64 / (t_n - 1) as f64;
                let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.4 * s).into_inner();
                Frame { rot: turn * start.rot, pos: start.pos + Vector3::new(0.0, 0.15 * s, -0.05 * s) }
            })
            .collect();
        let dt = 0.02;
        let tr = trajectory_poses(&m, &path, &TrajectoryConfig { dt, ..Default::default() }).unwrap();
        assert!(tr.switches.is_empty(), "switches at {:?}", tr.switches);
        assert!(tr.max_step <= 0.2);
        for (t, target) in path.iter().enumerate() {
            let q = &tr.q[7 * t..7 * t + 7];
            let (e, r) = pose_error(target, &robot.fk(q));
            assert!(
                e <= 1e-6
                    && r <= 1e-6
                    && (e - tr.error[t]).abs() < 1e-15
                    && (r - tr.rot_error[t]).abs() < 1e-15
            );
            assert!(!tr.collision[t] && !robot.in_collision(q) && robot.check_limits(q).is_ok());
        }
        // qdot reproduces the path's twist through the Jacobian (mid-path, central difference).
        let t = t_n / 2;
        let mut j = vec![0.0; 42];
        robot.jacobian(&tr.q[7 * t..7 * t + 7], &mut j);
        let twist: Vec<f64> =
            (0..6).map(|r| (0..7).map(|k| j[r * 7 + k] * tr.qdot[7 * t + k]).sum()).collect();
        let want = Waypoints::Poses(&path).velocity(t, dt);
        for (a, b) in twist.iter().zip(&want) {
            assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "twist {twist:?} vs path {want:?}");
        }
        assert!(trajectory_poses(&m, &path[..1], &TrajectoryConfig::default()).is_err());
    }
}
