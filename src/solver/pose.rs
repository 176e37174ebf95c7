//! Full-pose solving: seeds (generator samples conditioned on the pose, or — the ablation —
//! uniform draws / the zero pose) → Levenberg–Marquardt on the 6-D residual within the joint
//! limits → collision filter → distinct solutions (wrapped joint distance), then exploration
//! around the solutions found (the self-motion of a redundant arm, neighbouring branches).
//! Parallel over targets; every random draw comes from a stream keyed by (seed, target,
//! sample), so results do not depend on the thread count.

use super::{collect, keep_distinct, Cand, Sampler, Seeds, Solutions, SolveConfig};
use crate::gan::{pose_cond, IkModel, Target};
use crate::kinematics::{dls_pose, Frame, PosePolish};
use crate::metrics::joint_distance;
use crate::rng::{normal, stream, tag, uniform};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;

/// Uniform restarts tried (after the seeds) when no seed polished to a valid solution.
const FALLBACK_TRIES: usize = 64;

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
        polish: PosePolish {
            iters: cfg.pose_iters,
            tol_pos: cfg.tol,
            tol_rot: cfg.tol_rot,
            length: cfg.length_scale,
        },
        samples: cfg.samples(),
    };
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
        let (error, rot) = dls_pose(self.robot, target, q, &self.polish);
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
        let k = self.cfg.n_solutions;
        let cond = pose_cond(target);
        let mut cands: Vec<Cand> = Vec::new();
        let mut q = vec![0.0; self.robot.dof()];
        for s in 0..self.samples {
            self.seed(sampler, &cond, i, s, &mut q);
            if let Some(c) = self.polish(target, &mut q) {
                keep_distinct(&mut cands, c, self.cfg.distinct);
                if cands.len() >= k {
                    break;
                }
            }
        }
        if cands.is_empty() {
            for s in 0..FALLBACK_TRIES {
                uniform_seed(self.robot, self.cfg.seed, i, self.samples + s, &mut q);
                if let Some(c) = self.polish(target, &mut q) {
                    cands.push(c);
                    break;
                }
            }
        }
        if self.cfg.explore > 0 && cands.len() < k {
            self.explore(target, i, &mut cands);
        }
        cands.sort_by(|a, b| a.error.total_cmp(&b.error));
        cands.truncate(k);
        (cands, 0)
    }

    /// Polished seeds around the solutions found before exploring.
    fn explore(&self, target: &Frame, i: usize, cands: &mut Vec<Cand>) {
        let cfg = self.cfg;
        for fi in 0..cands.len() {
            for e in 0..cfg.explore {
                let mut r = stream(cfg.seed ^ tag::SOLVE_EXPLORE, i as u64, (fi * cfg.explore + e) as u64);
                let mut q: Vec<f64> = cands[fi]
                    .q
                    .iter()
                    .zip(self.robot.limits())
                    .map(|(v, l)| (v + cfg.explore_spread * normal(&mut r)).clamp(l[0], l[1]))
                    .collect();
                if let Some(c) = self.polish(target, &mut q) {
                    if cands.iter().all(|o| joint_distance(&o.q, &c.q) >= cfg.distinct) {
                        cands.push(c);
                        if cands.len() >= cfg.n_solutions {
                            return;
                        }
                    }
                }
            }
        }
    }
}
