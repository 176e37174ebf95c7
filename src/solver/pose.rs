//! Full-pose solving: seeds (generator samples conditioned on the pose, or — the ablation —
//! uniform draws / the zero pose) → Levenberg–Marquardt on the 6-D residual within the joint
//! limits → collision filter → distinct solutions (wrapped joint distance), then exploration
//! around the solutions found (the self-motion of a redundant arm, neighbouring branches).
//! Parallel over targets; every random draw comes from a stream keyed by (seed, target,
//! sample), so results do not depend on the thread count.

use super::{collect, Cand, Distinct, Sampler, Seeds, Solutions, SolveConfig};
use crate::gan::{pose_cond, IkModel, Target};
use crate::kinematics::{dls_pose, into_limits, project_null_space, Frame, PosePolish};
use crate::rng::{normal, stream, tag, uniform};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;

/// Uniform restarts tried (after the seeds) when no seed polished to a valid solution.
const FALLBACK_TRIES: usize = 64;

/// Iterations every seed gets before the unfinished ones are continued (see `polish_seeds`).
const QUICK_ITERS: usize = 12;

/// Uniform seeds per unit of `explore` once the local exploration is done.
const GLOBAL_PER_EXPLORE: usize = 4;

/// Self-motion step (largest joint change) in units of the `distinct` threshold.
const WALK_STEP: f64 = 1.5;
/// Polish iterations of a self-motion step (it starts next to the pose: a step that needs
/// more is one off the manifold, and ends its walker).
const WALK_ITERS: usize = 12;
/// Smallest self-motion step (rad), for `distinct = 0`.
const WALK_MIN_STEP: f64 = 0.01;

/// Seeds per target when `candidates = 0`: four per solution asked, at most 64 — the
/// self-motion walk, not more seeds, supplies a large `n_solutions` on a redundant arm.
fn default_seeds(n_solutions: usize) -> usize {
    4 * n_solutions.clamp(1, 16)
}

/// Solves IK for pose targets. An unreachable pose yields NaN rows and `reachable = false`
/// after a bounded search (seeds + [`FALLBACK_TRIES`] restarts).
pub fn solve_poses(model: &IkModel, poses: &[Frame], cfg: &SolveConfig) -> Result<Solutions> {
    if poses.is_empty() {
        return Err(Error::shape("poses", "(N, 4, 4) with N >= 1", "(0, 4, 4)"));
    }
    cfg.validate()?;
    cfg.validate_pose()?;
    if cfg.seeds == Seeds::Generator {
        model.expect_target(Target::Pose)?;
    }
    let search = PoseSearch {
        robot: &model.robot,
        cfg,
        polish: cfg.pose_polish(),
        samples: if cfg.candidates == 0 { default_seeds(cfg.n_solutions) } else { cfg.candidates },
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

    fn seed(&self, sampler: &mut Sampler, cond: &[f64; 9], i: usize, s: usize, q: &mut [f64]) {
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
        let cond = pose_cond(target);
        let mut cands = Distinct::new(self.cfg.distinct);
        let mut q = vec![0.0; self.robot.dof()];
        self.polish_seeds(target, &cond, i, sampler, &mut cands, &mut q);
        if cands.is_empty() {
            for s in 0..FALLBACK_TRIES {
                uniform_seed(self.robot, self.cfg.seed, i, self.samples + s, &mut q);
                if let Some(c) = self.polish(target, &mut q) {
                    cands.push_new(c);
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
        (cands, 0)
    }

    /// The seeds, polished in two stages: every seed gets [`QUICK_ITERS`] iterations (most
    /// good seeds converge within them), then the unfinished ones — most promising (lowest
    /// weighted pose error) first — get the rest of `pose_iters`. Stops at `n_solutions`.
    fn polish_seeds(
        &self,
        target: &Frame,
        cond: &[f64; 9],
        i: usize,
        sampler: &mut Sampler,
        cands: &mut Distinct,
        q: &mut [f64],
    ) {
        let k = self.cfg.n_solutions;
        let quick = PosePolish { iters: self.polish.iters.min(QUICK_ITERS), ..self.polish };
        let rest = PosePolish { iters: self.polish.iters - quick.iters, ..self.polish };
        let mut pending: Vec<(f64, Vec<f64>)> = Vec::new();
        for s in 0..self.samples {
            self.seed(sampler, cond, i, s, q);
            let (e, r) = dls_pose(self.robot, target, q, &quick);
            if e <= self.cfg.tol && r <= self.cfg.tol_rot {
                if !self.robot.in_collision(q) {
                    cands.keep(Cand { q: q.to_vec(), error: e, rot: r, collision: false });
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
            if let Some(c) = self.polish_with(target, &mut p, &rest) {
                cands.keep(c);
                if cands.len() >= k {
                    return;
                }
            }
        }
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
        let h = (WALK_STEP * self.cfg.distinct).max(WALK_MIN_STEP);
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

    /// One walker step (see [`Self::walk`]); whether the walker goes on.
    fn step(&self, target: &Frame, q: &mut Vec<f64>, dir: &mut [f64], h: f64, cands: &mut Distinct) -> bool {
        if !project_null_space(self.robot, q, dir) {
            return false;
        }
        let big = dir.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut next: Vec<f64> = q
            .iter()
            .zip(dir.iter())
            .zip(self.robot.limits())
            .map(|((v, d), l)| into_limits(v + h * d / big, *l))
            .collect();
        let p = PosePolish { iters: self.polish.iters.min(WALK_ITERS), ..self.polish };
        let added = self.polish_with(target, &mut next, &p).is_some_and(|c| cands.push_new(c));
        if added {
            *q = next;
        }
        added
    }
}
