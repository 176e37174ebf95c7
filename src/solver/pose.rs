//! Full-pose solving: seeds (generator samples conditioned on the pose, or — the ablation —
//! uniform draws / the zero pose) → Levenberg–Marquardt on the 6-D residual within the joint
//! limits → collision filter → distinct solutions (wrapped joint distance), then exploration
//! around the solutions found (the self-motion of a redundant arm, neighbouring branches).
//! Parallel over targets; every random draw comes from a stream keyed by (seed, target,
//! sample), so results do not depend on the thread count.

use super::{collect, global_swarm, Cand, Distinct, Refine, Sampler, Seeds, Solutions, SolveConfig};
use crate::gan::{pose_cond, IkModel, Target};
use crate::kinematics::{dls_pose, into_limits, pose_error, project_null_space, Frame, PosePolish};
use crate::refine::{RefineConfig, Refiner};
use crate::rng::{normal, stream, tag, uniform};
use crate::robot::Robot;
use crate::Result;
use rayon::prelude::*;

/// Restarts tried (after the seeds) when no seed polished to a valid solution…
const FALLBACK_TRIES: usize = 64;
/// …in rounds of this many (see `PoseSearch::target`).
const FALLBACK_ROUND: usize = 8;

/// Swarms over the joint box on the pose cost with the collision penalty (the paper's W on
/// pose targets), tried last when neither the seeds nor the restarts gave a valid solution.
const SWARMS: usize = 2;

/// Iterations every seed gets before the unfinished ones are continued (see `polish_seeds`).
const QUICK_ITERS: usize = 12;

/// Uniform seeds per unit of `explore` once the local exploration is done.
const GLOBAL_PER_EXPLORE: usize = 4;

/// Self-motion step (largest joint change) in units of the `distinct` threshold: just over
/// it, so that a walk puts about one solution per `distinct` of self-motion (the polish back
/// onto the pose moves a step of a few mrad by far less than the 5 % margin). 20 Panda poses,
/// 1 000 asked at 0.005: 18 of them reach 1 000, against 10 with steps of 1.5 · `distinct`
/// and at least 0.01 rad (2 · `distinct` there).
const WALK_STEP: f64 = 1.05;
/// Polish iterations of a self-motion step (it starts next to the pose: a step that needs
/// more is one off the manifold, and ends its walker).
const WALK_ITERS: usize = 12;
/// Null-space steps (per direction) and their size (rad, largest joint change) that move a
/// colliding exact solution of a redundant arm out of collision (`PoseSearch::escape`).
const ESCAPE_STEPS: usize = 4;
const ESCAPE_STEP: f64 = 0.15;
/// Steps up the clearance gradient tried first (see `PoseSearch::escape`).
const ESCAPE_ASCENT_STEPS: usize = 8;
/// Smallest self-motion step (rad): for `distinct = 0` and thresholds below about 1 mrad.
const WALK_MIN_STEP: f64 = 0.001;

/// Seeds per target when `candidates = 0`: four per solution asked, at most 64 — the
/// self-motion walk, not more seeds, supplies a large `n_solutions` on a redundant arm — and
/// with generator seeds at least one per mode code (`codes`; 0 otherwise). The seeds are
/// drawn and polished one by one until enough are solved, so the extra codes cost nothing on
/// a pose the first ones solve; on a pose near a limit, where the first codes' sections of
/// the self-motion lie outside it, the other codes come before any seed's long polish
/// (Panda, 3 000 poses, one at a time: over 50 µs 0.90 % against 1.57 % of them with 4 seeds).
fn default_seeds(n_solutions: usize, codes: usize) -> usize {
    (4 * n_solutions.clamp(1, 16)).max(codes)
}

/// Solves IK for pose targets. An unreachable pose yields NaN rows and `reachable = false`
/// after a bounded search (seeds + [`FALLBACK_TRIES`] restarts).
pub fn solve_poses(model: &IkModel, poses: &[Frame], cfg: &SolveConfig) -> Result<Solutions> {
    cfg.validate()?;
    cfg.validate_pose()?;
    if cfg.seeds == Seeds::Generator {
        model.expect_target(Target::Pose)?;
    }
    if poses.is_empty() {
        // No targets, no work: an empty result, as `predict` and `fk` give for an empty batch.
        return Ok(collect(Vec::new(), model.dof(), cfg));
    }
    let rc = cfg.refine_config.as_ref().unwrap_or(&model.config.refine);
    // Validated here; the swarm itself is built only for a target that needs it.
    let wide = global_swarm(rc, 1e-3, 60);
    wide.validate()?;
    let codes = if cfg.seeds == Seeds::Generator { model.codes() } else { 0 };
    let samples = if cfg.candidates == 0 { default_seeds(cfg.n_solutions, codes) } else { cfg.candidates };
    super::check_solve_bytes(model, poses.len(), cfg, samples)?;
    let search = PoseSearch {
        robot: &model.robot,
        cfg,
        polish: cfg.pose_polish(),
        samples,
        distinct: cfg.distinct_for(model.dof(), true),
        swarm: Some(wide),
    };
    if let [pose] = poses {
        // One target: on this thread (a pool hand-off costs more than a fast solve).
        crate::cancel::check("solve")?;
        let one = search.target(pose, 0, &mut Sampler::new(model, cfg.seed));
        return Ok(collect(vec![one], model.dof(), cfg));
    }
    let per_target: Vec<(Vec<Cand>, usize)> = (0..poses.len())
        .into_par_iter()
        .map_init(
            || Sampler::new(model, cfg.seed),
            |s, i| crate::cancel::check("solve").map(|()| search.target(&poses[i], i, s)),
        )
        .collect::<Result<_>>()?;
    Ok(collect(per_target, model.dof(), cfg))
}

/// Uniform draws in the joint box for target `i`, restart `s`: stream `(seed ^ SOLVE_FALLBACK, i, s)`.
fn uniform_seed(robot: &Robot, seed: u64, i: usize, s: usize, q: &mut [f64]) {
    let mut r = stream(seed ^ tag::SOLVE_FALLBACK, i as u64, s as u64);
    for (v, l) in q.iter_mut().zip(robot.limits()) {
        *v = uniform(&mut r, l[0], l[1]);
    }
}

struct PoseSearch<'a> {
    robot: &'a Robot,
    cfg: &'a SolveConfig,
    polish: PosePolish,
    samples: usize,
    /// `cfg.distinct_for` this arm's pose targets.
    distinct: f64,
    /// The (validated) settings of the last-resort swarm ([`SWARMS`]); `None` skips it.
    swarm: Option<RefineConfig>,
}

impl PoseSearch<'_> {
    /// Polishes `q` in place; the candidate if it is exact and collision-free.
    fn polish(&self, target: &Frame, q: &mut [f64]) -> Option<Cand> {
        self.polish_with(target, q, &self.polish)
    }

    fn polish_with(&self, target: &Frame, q: &mut [f64], p: &PosePolish) -> Option<Cand> {
        let (error, rot) = dls_pose(self.robot, target, q, p);
        if error > self.cfg.tol || rot > self.cfg.tol_rot || self.robot.in_collision(q) {
            return None;
        }
        Some(Cand { q: q.to_vec(), error, rot, collision: false })
    }

    fn seed(&self, sampler: &mut Sampler, cond: &[f64], i: usize, s: usize, q: &mut [f64]) {
        match self.cfg.seeds {
            Seeds::Generator => sampler.sample(cond, i, s, q),
            Seeds::Zero if s == 0 => {
                for (v, l) in q.iter_mut().zip(self.robot.limits()) {
                    *v = 0.0f64.clamp(l[0], l[1]);
                }
            }
            Seeds::Uniform | Seeds::Zero => uniform_seed(self.robot, self.cfg.seed, i, s, q),
        }
    }

    fn target(&self, target: &Frame, i: usize, sampler: &mut Sampler) -> (Vec<Cand>, usize) {
        if self.robot.beyond_reach(&target.pos) {
            return (Vec::new(), 0); // unreachable, answered without search
        }
        let k = self.cfg.n_solutions;
        let full = pose_cond(target);
        let cond = &full[..sampler.model.config.cond_dim()];
        let mut cands = Distinct::new(self.distinct);
        let mut q = vec![0.0; self.robot.dof()];
        if self.cfg.refine == Refine::None {
            return (self.raw(target, cond, i, sampler, cands, &mut q), 0);
        }
        let first = |s: usize, q: &mut [f64], sm: &mut Sampler| self.seed(sm, cond, i, s, q);
        self.polish_seeds(target, 0..self.samples, first, sampler, &mut cands, &mut q);
        // No seed polished to a valid solution: rounds of restarts, half of them further
        // generator samples (cheap and usually close), half uniform draws (the poses whose
        // samples all land in one wrong basin), each round polished in two stages.
        let mut round = 0;
        while cands.is_empty() && round * FALLBACK_ROUND < FALLBACK_TRIES {
            let r = round * FALLBACK_ROUND..(round + 1) * FALLBACK_ROUND;
            let restart = |t: usize, q: &mut [f64], sm: &mut Sampler| {
                if self.cfg.seeds == Seeds::Generator && t.is_multiple_of(2) {
                    sm.sample(cond, i, self.samples + t / 2, q);
                } else {
                    uniform_seed(self.robot, self.cfg.seed, i, self.samples + t, q);
                }
            };
            self.polish_seeds(target, r, restart, sampler, &mut cands, &mut q);
            round += 1;
        }
        let mut evaluations = 0;
        // (`Refiner::new` only validates the settings, which `solve_poses` did.)
        let swarm = match (cands.is_empty(), &self.swarm) {
            (true, Some(wide)) => Refiner::new(self.robot, wide, self.cfg.seed ^ tag::SOLVE_SWARM).ok(),
            _ => None,
        };
        if let Some(swarm) = swarm {
            for t in 0..SWARMS {
                let rf = swarm.refine_pose(target, &q, (i * SWARMS + t) as u64, &self.polish);
                evaluations += rf.evaluations;
                if rf.error <= self.cfg.tol && rf.rot <= self.cfg.tol_rot && rf.clearance >= 0.0 {
                    cands.push_new(Cand { q: rf.q, error: rf.error, rot: rf.rot, collision: false });
                    break;
                }
            }
        }
        let seeded = cands.len();
        self.walk(target, i, &mut cands, 0);
        if self.cfg.explore > 0 && cands.len() < k {
            let before = cands.len();
            self.explore(target, i, &mut cands, seeded);
            self.explore_globally(target, i, &mut cands, &mut q);
            self.walk(target, i, &mut cands, before);
        }
        let mut cands = cands.into_vec();
        cands.sort_by(|a, b| a.error.total_cmp(&b.error));
        cands.truncate(k);
        (cands, evaluations)
    }

    /// `refine = none`: the seeds as they are, flagged (pose errors, collision), one per
    /// distinct configuration, at most `n_solutions`, in draw order.
    fn raw(
        &self,
        target: &Frame,
        cond: &[f64],
        i: usize,
        sampler: &mut Sampler,
        mut cands: Distinct,
        q: &mut [f64],
    ) -> Vec<Cand> {
        for s in 0..self.samples {
            self.seed(sampler, cond, i, s, q);
            let (error, rot) = pose_error(target, &self.robot.fk(q));
            cands.keep(Cand { q: q.to_vec(), error, rot, collision: self.robot.in_collision(q) });
        }
        let mut cands = cands.into_vec();
        cands.truncate(self.cfg.n_solutions);
        cands
    }

    /// The seeds `draw(s, q)` for `s` in `range`, polished in two stages: every seed gets
    /// [`QUICK_ITERS`] iterations (most good seeds converge within them), then the unfinished
    /// ones — most promising (lowest weighted pose error) first — get the rest of
    /// `pose_iters`. Stops at `n_solutions`.
    fn polish_seeds(
        &self,
        target: &Frame,
        range: std::ops::Range<usize>,
        mut draw: impl FnMut(usize, &mut [f64], &mut Sampler),
        sampler: &mut Sampler,
        cands: &mut Distinct,
        q: &mut [f64],
    ) {
        let k = self.cfg.n_solutions;
        let quick = PosePolish { iters: self.polish.iters.min(QUICK_ITERS), ..self.polish };
        let rest = PosePolish { iters: self.polish.iters - quick.iters, ..self.polish };
        let mut pending: Vec<(f64, Vec<f64>)> = Vec::new();
        for s in range {
            draw(s, q, sampler);
            let (e, r) = dls_pose(self.robot, target, q, &quick);
            if e <= self.cfg.tol && r <= self.cfg.tol_rot {
                if let Some(c) = self.collision_free(target, q, e, r) {
                    cands.keep(c);
                    if cands.len() >= k {
                        return;
                    }
                }
            } else if rest.iters > 0 {
                pending.push((e * e + (self.polish.length * r).powi(2), q.to_vec()));
            }
        }
        pending.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, mut p) in pending {
            let (e, r) = dls_pose(self.robot, target, &mut p, &rest);
            if e > self.cfg.tol || r > self.cfg.tol_rot {
                continue;
            }
            if let Some(c) = self.collision_free(target, &p, e, r) {
                cands.keep(c);
                if cands.len() >= k {
                    return;
                }
            }
        }
    }

    /// The exact solution `q` as a candidate if it is collision-free; on a redundant arm a
    /// colliding one is first moved along its self-motion (see [`Self::escape`]).
    fn collision_free(&self, target: &Frame, q: &[f64], e: f64, r: f64) -> Option<Cand> {
        if !self.robot.in_collision(q) {
            return Some(Cand { q: q.to_vec(), error: e, rot: r, collision: false });
        }
        self.escape(target, q)
    }

    /// Moves an exact but colliding solution of a redundant arm (dof > 6) along the
    /// Jacobian's null space — the hand stays on the pose — out of collision. First up the
    /// clearance: each step follows the clearance gradient projected onto the null space (the
    /// self-motion that separates the closest pair fastest), up to [`ESCAPE_ASCENT_STEPS`];
    /// then, where that gradient gives no direction (crossing capsule axes) or the ascent
    /// stalls, a fixed direction each way, up to [`ESCAPE_STEPS`]. Steps are [`ESCAPE_STEP`]
    /// rad (largest joint change), each polished back onto the pose; a path is given up when
    /// a step fails or the clearance shrinks. The first exact collision-free configuration.
    fn escape(&self, target: &Frame, q: &[f64]) -> Option<Cand> {
        let n = self.robot.dof();
        if n <= 6 {
            return None;
        }
        let start = self.robot.clearance(q);
        let ascent = |x: &[f64], dir: &mut Vec<f64>| {
            dir.resize(n, 0.0);
            self.robot.clearance_gradient(x, dir);
        };
        if let Some(c) = self.escape_path(target, (q, start), ESCAPE_ASCENT_STEPS, ascent) {
            return Some(c);
        }
        for sign in [1.0, -1.0] {
            // A fixed generic direction: its projection is the (one-dimensional, for 7 joints)
            // self-motion, so the result does not depend on any random stream.
            let fixed = |_: &[f64], dir: &mut Vec<f64>| {
                if dir.is_empty() {
                    *dir = (0..n).map(|k| sign * (1.0 + 0.1 * k as f64)).collect();
                }
            };
            if let Some(c) = self.escape_path(target, (q, start), ESCAPE_STEPS, fixed) {
                return Some(c);
            }
        }
        None
    }

    /// One escape path from `q` (with its clearance): up to `steps` null-space steps along
    /// `direction(x, dir)` (which sets `dir` at each step, or leaves the projected previous
    /// one), each polished back onto the pose; stops at the first step that fails or loses
    /// clearance.
    fn escape_path(
        &self,
        target: &Frame,
        (q, start): (&[f64], f64),
        steps: usize,
        mut direction: impl FnMut(&[f64], &mut Vec<f64>),
    ) -> Option<Cand> {
        let p = PosePolish { iters: self.polish.iters.min(WALK_ITERS), ..self.polish };
        let (mut x, mut clearance) = (q.to_vec(), start);
        let mut dir = Vec::new();
        for _ in 0..steps {
            direction(&x, &mut dir);
            let Some(mut next) = self.null_step(&x, &mut dir, ESCAPE_STEP) else { break };
            let (e, r) = dls_pose(self.robot, target, &mut next, &p);
            if e > self.cfg.tol || r > self.cfg.tol_rot {
                break;
            }
            // in_collision(q) ≡ clearance(q) < 0: one query gives both.
            let c = self.robot.clearance(&next);
            if c >= 0.0 {
                return Some(Cand { q: next, error: e, rot: r, collision: false });
            }
            if c < clearance {
                break;
            }
            (x, clearance) = (next, c);
        }
        None
    }

    /// Polished seeds around the first `sources` solutions (drawn with `explore_spread`);
    /// keeps the new distinct ones.
    fn explore(&self, target: &Frame, i: usize, cands: &mut Distinct, sources: usize) {
        let cfg = self.cfg;
        for fi in 0..sources {
            for e in 0..cfg.explore {
                let mut r = stream(cfg.seed ^ tag::SOLVE_EXPLORE, i as u64, (fi * cfg.explore + e) as u64);
                let mut q: Vec<f64> = cands
                    .get(fi)
                    .q
                    .iter()
                    .zip(self.robot.limits())
                    .map(|(v, l)| (v + cfg.explore_spread * normal(&mut r)).clamp(l[0], l[1]))
                    .collect();
                if let Some(c) = self.polish(target, &mut q) {
                    if cands.push_new(c) && cands.len() >= cfg.n_solutions {
                        return;
                    }
                }
            }
        }
    }

    /// Uniform seeds in the joint box ([`GLOBAL_PER_EXPLORE`] · `explore` of them, streams
    /// after the fallback's), polished: the branches no seed or local draw led to (an
    /// elbow or wrist flip is far from every solution found).
    fn explore_globally(&self, target: &Frame, i: usize, cands: &mut Distinct, q: &mut [f64]) {
        let first = self.samples + FALLBACK_TRIES;
        for s in 0..GLOBAL_PER_EXPLORE * self.cfg.explore {
            uniform_seed(self.robot, self.cfg.seed, i, first + s, q);
            if let Some(c) = self.polish(target, q) {
                if cands.push_new(c) && cands.len() >= self.cfg.n_solutions {
                    return;
                }
            }
        }
    }

    /// The self-motion of a redundant arm (dof > 6): from every solution at index ≥ `from`,
    /// two walkers step along the Jacobian's null space (opposite initial directions, drawn
    /// from the stream `(seed ^ SOLVE_WALK, i, solution)`, then continued by projection), each
    /// step of [`WALK_STEP`] · `distinct` (largest joint change) polished back onto the pose;
    /// a walker stops at its first step that fails, collides or is not distinct (a loop
    /// closed, a limit reached, another walker's ground). Walkers advance in turns, so the
    /// branches grow evenly; at most `2·n_solutions + 2·walkers` steps.
    fn walk(&self, target: &Frame, i: usize, cands: &mut Distinct, from: usize) {
        let (n, k) = (self.robot.dof(), self.cfg.n_solutions);
        if n <= 6 || cands.len() >= k {
            return;
        }
        let h = (WALK_STEP * self.distinct).max(WALK_MIN_STEP);
        let mut walkers: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for s in from..cands.len() {
            let mut r = stream(self.cfg.seed ^ tag::SOLVE_WALK, i as u64, s as u64);
            let dir: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
            let back: Vec<f64> = dir.iter().map(|v| -v).collect();
            walkers.push((cands.get(s).q.clone(), dir));
            walkers.push((cands.get(s).q.clone(), back));
        }
        let mut budget = 2 * k + walkers.len();
        while !walkers.is_empty() && cands.len() < k && budget > 0 {
            walkers.retain_mut(|(q, dir)| {
                if cands.len() >= k || budget == 0 {
                    return true;
                }
                budget -= 1;
                self.step(target, q, dir, h, cands)
            });
        }
    }

    /// `q` moved by `h` (largest joint change, into the limits) along `dir` projected onto
    /// the Jacobian's null space at `q` (`dir` is left projected); `None` when no self-motion
    /// is left in `dir`.
    fn null_step(&self, q: &[f64], dir: &mut [f64], h: f64) -> Option<Vec<f64>> {
        if !project_null_space(self.robot, q, dir) {
            return None;
        }
        let big = dir.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        Some(
            q.iter()
                .zip(dir.iter())
                .zip(self.robot.limits())
                .map(|((v, d), l)| into_limits(v + h * d / big, *l))
                .collect(),
        )
    }

    /// One walker step (see [`Self::walk`]); whether the walker goes on.
    fn step(&self, target: &Frame, q: &mut Vec<f64>, dir: &mut [f64], h: f64, cands: &mut Distinct) -> bool {
        let Some(mut next) = self.null_step(q, dir, h) else { return false };
        let p = PosePolish { iters: self.polish.iters.min(WALK_ITERS), ..self.polish };
        let added = self.polish_with(target, &mut next, &p).is_some_and(|c| cands.push_new(c));
        if added {
            *q = next;
        }
        added
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform};

    #[test]
    fn default_seeds_are_four_per_solution_and_at_least_one_per_code() {
        assert_eq!(default_seeds(1, 0), 4);
        assert_eq!(default_seeds(1, 8), 8, "every code of an 8-code model");
        assert_eq!(default_seeds(3, 8), 12);
        assert_eq!(default_seeds(1000, 8), 64, "the walk, not more seeds, gives many solutions");
        assert_eq!(default_seeds(1, 64), 64);
    }

    /// Colliding configurations of the Panda, their own poses as targets: the escape along
    /// the self-motion returns exact, in-limit, collision-free solutions for many of them
    /// (those whose self-motion leaves the collision), and nothing for a 6-joint arm.
    #[test]
    fn escape_moves_colliding_solutions_out_of_collision_along_the_self_motion() {
        let robot = crate::robot::preset("panda").unwrap();
        let cfg = SolveConfig::default();
        let search = PoseSearch {
            robot: &robot,
            cfg: &cfg,
            polish: cfg.pose_polish(),
            samples: 4,
            distinct: cfg.distinct_for(robot.dof(), true),
            swarm: None,
        };
        let mut r = stream(41, 0, 0);
        let (mut tried, mut escaped) = (0, 0);
        while tried < 60 {
            let q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
            if !robot.in_collision(&q) {
                continue;
            }
            tried += 1;
            let target = robot.fk(&q);
            if let Some(c) = search.escape(&target, &q) {
                escaped += 1;
                let (ep, er) = crate::kinematics::pose_error(&target, &robot.fk(&c.q));
                assert!(ep <= 1e-6 && er <= 1e-6, "not exact: {ep} m, {er} rad");
                assert!(!robot.in_collision(&c.q) && robot.check_limits(&c.q).is_ok());
            }
        }
        eprintln!("escaped {escaped} of {tried}");
        assert!(escaped >= 6, "only {escaped} of {tried} colliding solutions escaped");
        let ur5 = crate::robot::preset("ur5").unwrap();
        let s6 = PoseSearch {
            robot: &ur5,
            cfg: &cfg,
            polish: cfg.pose_polish(),
            samples: 4,
            distinct: cfg.distinct_for(ur5.dof(), true),
            swarm: None,
        };
        let q = [0.0, -3.0, 2.9, 0.0, 0.0, 0.0];
        assert!(s6.escape(&ur5.fk(&q), &q).is_none());
    }

    /// The last-resort swarm on the pose cost: from the zero pose, most random reachable
    /// Panda poses are found exactly and collision-free; every result is in the limits.
    #[test]
    fn swarm_on_the_pose_cost_reaches_poses_from_a_far_start() {
        let robot = crate::robot::preset("panda").unwrap();
        let mut rc =
            crate::refine::RefineConfig { spread: std::f64::consts::PI, accept: 1e-3, ..Default::default() };
        rc.pso.iterations = 60;
        let swarm = Refiner::new(&robot, &rc, 9).unwrap();
        let polish = SolveConfig::default().pose_polish();
        let data = crate::dataset::Dataset::generate(&robot, 20, 3, true).unwrap();
        let mut found = 0;
        for (t, q) in data.q.chunks(7).enumerate() {
            let target = robot.fk(q);
            let rf = swarm.refine_pose(&target, &[0.0; 7], t as u64, &polish);
            assert!(rf.evaluations > 0 && robot.check_limits(&rf.q).is_ok());
            let (ep, er) = crate::kinematics::pose_error(&target, &robot.fk(&rf.q));
            assert!((ep - rf.error).abs() < 1e-12 && (er - rf.rot).abs() < 1e-12);
            if rf.error <= 1e-6 && rf.rot <= 1e-6 && rf.clearance >= 0.0 {
                found += 1;
            }
        }
        eprintln!("swarm found {found} of 20");
        assert!(found >= 10, "only {found} of 20 poses");
    }
}
