//! The solver: generator samples → swarm refinement W(G(z)) + polish → collision filter →
//! distinct solutions sorted by error. Parallel over targets; deterministic per seed.

use crate::gan::{decode_turned, GenWorkspace, IkModel};

use crate::kinematics::check_batch;
use crate::nn::Float;
use crate::refine::{RefineConfig, Refiner};
use crate::rng::{normal, stream, tag};
use crate::{Error, Result};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

crate::error::named_enum! {
    /// How generator samples are turned into solutions.
    pub enum Refine("refine") {
        /// Raw generator samples, flagged (no refinement).
        #[serde(alias = "None")]
        None = "none",
        /// Swarm refinement plus damped least-squares polish; only valid solutions are returned.
        #[serde(alias = "Pso")]
        Pso = "pso",
    }
}

/// Options of [`solve`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolveConfig {
    pub n_solutions: usize,
    pub refine: Refine,
    /// Generator samples tried per target (0 = 4 · n_solutions, at least 4).
    pub candidates: usize,
    pub seed: u64,
    /// Largest position error (m) of a valid solution.
    pub tol: f64,
    /// Two solutions closer than this (largest wrapped joint difference, rad) are one; `None`
    /// (the default) is [`SolveConfig::distinct_for`]'s choice for the arm and target kind.
    pub distinct: Option<f64>,
    /// Refinement settings (None = the model's training refinement).
    pub refine_config: Option<RefineConfig>,
    /// Local exploration (refine = pso): seeds drawn around every solution found, polished;
    /// finds neighbouring branches the samples missed (e.g. elbow up/down near the workspace
    /// boundary, where the two are close). 0 = off.
    pub explore: usize,
    /// Standard deviation (rad) of the exploration seeds.
    pub explore_spread: f64,
    /// Pose targets: largest orientation error (rad) of a valid solution.
    pub tol_rot: f64,
    /// Pose targets: metres per radian weighting the orientation residual of the polish.
    pub length_scale: f64,
    /// Pose targets: Levenberg–Marquardt iterations per seed.
    pub pose_iters: usize,
    /// Pose targets: where the polish starts — generator samples (the product), or, for the
    /// ablation without the generator, uniform draws in the joint box or the zero pose.
    pub seeds: Seeds,
}

crate::error::named_enum! {
    /// Seeds of the pose polish.
    pub enum Seeds("seeds") {
        /// Generator samples (one per code, cycling).
        Generator = "generator",
        /// Uniform in the joint box (the ablation without the generator).
        Uniform = "uniform",
        /// The zero pose (clamped into the limits), then uniform draws.
        Zero = "zero",
    }
}

impl Default for SolveConfig {
    fn default() -> Self {
        SolveConfig {
            n_solutions: 8,
            refine: Refine::Pso,
            candidates: 0,
            seed: 0,
            tol: 1e-6,
            distinct: None,
            refine_config: None,
            explore: 8,
            explore_spread: 0.5,
            tol_rot: 1e-6,
            length_scale: 0.2,
            pose_iters: 60,
            seeds: Seeds::Generator,
        }
    }
}

/// Solutions of a batch of N targets, k per target (row-major N×k(×dof)).
#[derive(Clone, Debug, PartialEq)]
pub struct Solutions {
    pub n: usize,
    pub k: usize,
    pub dof: usize,
    /// N×k×dof; NaN rows where fewer than k distinct solutions exist.
    pub q: Vec<f64>,
    /// N×k position errors (m), NaN for absent rows.
    pub error: Vec<f64>,
    /// N×k orientation errors (rad) for pose targets; NaN for position targets and absent rows.
    pub rot_error: Vec<f64>,
    /// N×k: whether the row collides (false for absent rows).
    pub collision: Vec<bool>,
    /// N×k: error ≤ tol and collision-free.
    pub valid: Vec<bool>,
    /// N: at least one valid solution was found.
    pub reachable: Vec<bool>,
    /// Swarm evaluations spent (all targets).
    pub evaluations: usize,
}

/// The default `distinct` where exact solutions form a continuum (see [`SolveConfig::distinct_for`]).
pub const DISTINCT_CONTINUUM: f64 = 0.1;
/// The default `distinct` between the isolated roots of a non-redundant arm's pose IK.
pub const DISTINCT_ISOLATED: f64 = 1e-3;

/// Wide-swarm restarts tried when no generator sample refined to a valid solution.
const FALLBACK_TRIES: usize = 4;

pub(crate) struct Cand {
    q: Vec<f64>,
    error: f64,
    /// Orientation error (rad), NaN for position targets.
    rot: f64,
    collision: bool,
}

impl SolveConfig {
    /// Checks every option; [`solve`] calls it once where the options enter.
    pub fn validate(&self) -> Result<()> {
        if self.n_solutions == 0 {
            return Err(Error::invalid("n_solutions", "must be >= 1"));
        }
        crate::limits::check_count("n_solutions", self.n_solutions, crate::limits::MAX_SOLUTIONS)?;
        crate::limits::check_count("candidates", self.candidates, crate::limits::MAX_SAMPLES)?;
        crate::limits::check_count("explore", self.explore, crate::limits::MAX_EXPLORE)?;
        if !(self.explore_spread.is_finite() && self.explore_spread >= 0.0) {
            return Err(Error::invalid(
                "explore_spread",
                format!("must be finite and >= 0, got {}", self.explore_spread),
            ));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(Error::invalid("tol", format!("must be finite and > 0 (m), got {}", self.tol)));
        }
        if let Some(d) = self.distinct.filter(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(Error::invalid(
                "distinct",
                format!("must be finite and >= 0 (rad) or None, got {d}"),
            ));
        }
        Ok(())
    }

    /// The pose options: tolerances and length scale finite and > 0, iterations >= 1.
    fn validate_pose(&self) -> Result<()> {
        if !(self.tol_rot.is_finite() && self.tol_rot > 0.0) {
            return Err(Error::invalid(
                "tol_rot",
                format!("must be finite and > 0 (rad), got {}", self.tol_rot),
            ));
        }
        if !(self.length_scale.is_finite() && self.length_scale > 0.0) || self.pose_iters == 0 {
            return Err(Error::invalid(
                "solve",
                format!(
                    "length_scale {} must be finite and > 0, pose_iters {} >= 1",
                    self.length_scale, self.pose_iters
                ),
            ));
        }
        Ok(())
    }

    /// The `distinct` threshold (rad) a solve of a `dof`-joint arm uses: the one set, or
    /// - [`DISTINCT_CONTINUUM`] (0.1) for position targets, for raw samples (`refine = none`)
    ///   and for a pose target of a redundant arm (more than 6 joints): there the exact
    ///   solutions form a continuum, and the threshold sets how far apart those returned are;
    /// - [`DISTINCT_ISOLATED`] (1e-3) for a pose target of an arm of 6 joints or fewer: its
    ///   exact solutions are isolated roots (up to 8 on a 6R arm), seeds polished onto one
    ///   root agree to far less, and two roots of a pose near a singularity can be 0.01 rad
    ///   apart — 0.1 would return one of them as both.
    pub fn distinct_for(&self, dof: usize, pose: bool) -> f64 {
        self.distinct.unwrap_or(if pose && dof <= 6 && self.refine == Refine::Pso {
            DISTINCT_ISOLATED
        } else {
            DISTINCT_CONTINUUM
        })
    }

    /// The pose polish these options ask for (`pose_iters`, `tol`, `tol_rot`, `length_scale`).
    pub fn pose_polish(&self) -> crate::kinematics::PosePolish {
        crate::kinematics::PosePolish {
            iters: self.pose_iters,
            tol_pos: self.tol,
            tol_rot: self.tol_rot,
            length: self.length_scale,
        }
    }

    pub(crate) fn samples(&self) -> usize {
        if self.candidates == 0 {
            (4 * self.n_solutions).max(4)
        } else {
            self.candidates
        }
    }
}

/// Solves IK for targets `x` (N×3). An unreachable target yields NaN rows and
/// `reachable = false`; a NaN target is an error.
pub fn solve(model: &IkModel, x: &[f64], cfg: &SolveConfig) -> Result<Solutions> {
    let n = check_batch("x", x, 3)?;
    cfg.validate()?;
    model.expect_target(crate::gan::Target::Position)?;
    if n == 0 {
        // No targets, no work: an empty result, as `predict` and `fk` give for an empty batch.
        return Ok(collect(Vec::new(), model.dof(), cfg));
    }
    check_solve_bytes(model, n, cfg, cfg.samples())?;
    let search = Search::new(model, cfg)?;
    if n == 1 {
        // One target: on this thread (a pool hand-off costs more than a fast solve).
        crate::cancel::check("solve")?;
        let one = search.target(&x[..3], 0, &mut Sampler::new(model, cfg.seed));
        return Ok(collect(vec![one], model.dof(), cfg));
    }
    let per_target: Vec<(Vec<Cand>, usize)> = (0..n)
        .into_par_iter()
        .map_init(
            || Sampler::new(model, cfg.seed),
            |sampler, i| {
                crate::cancel::check("solve").map(|()| search.target(&x[3 * i..3 * i + 3], i, sampler))
            },
        )
        .collect::<Result<_>>()?;
    Ok(collect(per_target, model.dof(), cfg))
}

/// Refuses a solve of `n` targets whose results (and seeds) would not fit the memory budget:
/// per target, k rows of q, the two errors and the flags, and `samples` seeds' joint vectors.
pub(crate) fn check_solve_bytes(model: &IkModel, n: usize, cfg: &SolveConfig, samples: usize) -> Result<()> {
    let d = model.dof();
    let per_target = cfg
        .n_solutions
        .checked_mul(8 * d + 8 + 8 + 2)
        .and_then(|a| samples.checked_mul(8 * d).and_then(|b| a.checked_add(b)));
    crate::limits::check_bytes("solve", per_target.and_then(|p| crate::limits::bytes_of(&[n], p)))
}

/// The per-target candidates into the N×k arrays of [`Solutions`].
pub(crate) fn collect(per_target: Vec<(Vec<Cand>, usize)>, d: usize, cfg: &SolveConfig) -> Solutions {
    let (n, k) = (per_target.len(), cfg.n_solutions);
    let mut out = Solutions {
        n,
        k,
        dof: d,
        q: vec![f64::NAN; n * k * d],
        error: vec![f64::NAN; n * k],
        rot_error: vec![f64::NAN; n * k],
        collision: vec![false; n * k],
        valid: vec![false; n * k],
        reachable: vec![false; n],
        evaluations: 0,
    };
    for (i, (cands, evals)) in per_target.into_iter().enumerate() {
        out.evaluations += evals;
        for (s, c) in cands.into_iter().enumerate() {
            let r = i * k + s;
            out.q[r * d..(r + 1) * d].copy_from_slice(&c.q);
            out.error[r] = c.error;
            out.rot_error[r] = c.rot;
            out.collision[r] = c.collision;
            out.valid[r] = c.error <= cfg.tol && (c.rot.is_nan() || c.rot <= cfg.tol_rot) && !c.collision;
            out.reachable[i] |= out.valid[r];
        }
    }
    out
}

/// Generator samples of one thread: sample `s` of target `i` uses code `s % codes` and the
/// noise stream `(seed ^ SOLVE_SAMPLE, i, s)`; the target is a position or a pose's
/// conditioning vector.
pub(crate) struct Sampler<'a> {
    model: &'a IkModel,
    seed: u64,
    ws: GenWorkspace,
    input: Vec<Float>,
}

impl<'a> Sampler<'a> {
    pub(crate) fn new(model: &'a IkModel, seed: u64) -> Self {
        let input = vec![0.0 as Float; model.generator.input_dim()];
        Sampler { model, seed, ws: model.generator.workspace1(), input }
    }

    #[inline]
    pub(crate) fn sample(&mut self, x: &[f64], i: usize, s: usize, q: &mut [f64]) {
        let mut r = stream(self.seed ^ tag::SOLVE_SAMPLE, i as u64, s as u64);
        let turn = self.model.fill_input(x, s, &mut r, &mut self.input);
        decode_turned(
            self.model.generator.forward_one(&self.input, s, &mut self.ws),
            turn,
            self.model.robot.limits(),
            self.model.canon.flips(),
            q,
        );
    }
}

/// One solve call's settings, validated, shared by every target.
struct Search<'a> {
    model: &'a IkModel,
    cfg: &'a SolveConfig,
    /// Refinement of the generator samples.
    refiner: Refiner<'a>,
    /// The wide swarm tried when no sample refines.
    fallback: Refiner<'a>,
    samples: usize,
}

/// `rc` as a global search: every particle uniform over the joint box (spread π, no polish
/// first), accepting at most `accept`, at least `iterations` iterations, velocity clamp ≥ 0.1.
pub(crate) fn global_swarm(rc: &RefineConfig, accept: f64, iterations: usize) -> RefineConfig {
    let mut wide = rc.clone();
    wide.spread = std::f64::consts::PI;
    wide.polish_first = false;
    wide.accept = wide.accept.min(accept);
    wide.pso.velocity_clamp = wide.pso.velocity_clamp.max(0.1);
    wide.pso.iterations = wide.pso.iterations.max(iterations);
    wide
}

impl<'a> Search<'a> {
    fn new(model: &'a IkModel, cfg: &'a SolveConfig) -> Result<Self> {
        let rc = cfg.refine_config.as_ref().unwrap_or(&model.config.refine);
        let refiner = Refiner::new(&model.robot, rc, cfg.seed ^ tag::SOLVE_REFINE)?;
        let fallback =
            Refiner::new(&model.robot, &global_swarm(rc, 1e-4, 100), cfg.seed ^ tag::SOLVE_FALLBACK)?;
        Ok(Search { model, cfg, refiner, fallback, samples: cfg.samples() })
    }

    fn valid(&self, c: &Cand) -> bool {
        c.error <= self.cfg.tol && !c.collision
    }

    /// Every candidate of target `i`, best first, at most `n_solutions`; and the swarm
    /// evaluations spent.
    fn target(&self, x: &[f64], i: usize, sampler: &mut Sampler) -> (Vec<Cand>, usize) {
        let target = Vector3::new(x[0], x[1], x[2]);
        if self.model.robot.beyond_reach(&target) {
            return (Vec::new(), 0); // unreachable, answered without search
        }
        let xa = [x[0], x[1], x[2]];
        let (mut cands, mut evals) = self.refine_samples(&target, &xa, i, sampler);
        if self.cfg.refine == Refine::Pso && cands.is_empty() {
            evals += self.wide_search(&target, &xa, i, sampler, &mut cands);
        }
        if self.cfg.refine == Refine::Pso && self.cfg.explore > 0 && cands.len() < self.cfg.n_solutions {
            self.explore(&target, i, &mut cands);
        }
        // Valid first, then by error; ties by order of discovery (stable sort).
        let mut cands = cands.into_vec();
        cands.sort_by(|a, b| self.valid(b).cmp(&self.valid(a)).then(a.error.total_cmp(&b.error)));
        cands.truncate(self.cfg.n_solutions);
        (cands, evals)
    }

    /// Generator samples, refined (or raw when `refine = none`), one representative per
    /// distinct solution.
    fn refine_samples(
        &self,
        target: &Vector3<f64>,
        xa: &[f64; 3],
        i: usize,
        sampler: &mut Sampler,
    ) -> (Distinct, usize) {
        let (cfg, robot) = (self.cfg, &self.model.robot);
        let mut cands = Distinct::new(cfg.distinct_for(self.model.dof(), false));
        let mut evals = 0;
        let mut q = vec![0.0; self.model.dof()];
        for s in 0..self.samples {
            sampler.sample(xa, i, s, &mut q);
            let c = match cfg.refine {
                Refine::None => Cand {
                    error: (robot.position(&q) - target).norm(),
                    rot: f64::NAN,
                    collision: robot.in_collision(&q),
                    q: q.clone(),
                },
                Refine::Pso => {
                    let rf = self.refiner.refine(target, &q, (i * self.samples + s) as u64);
                    evals += rf.evaluations;
                    Cand { q: rf.q, error: rf.error, rot: f64::NAN, collision: rf.clearance < 0.0 }
                }
            };
            if cfg.refine == Refine::Pso && !self.valid(&c) {
                continue;
            }
            cands.keep(c);
            if cfg.refine == Refine::Pso && cands.len() >= cfg.n_solutions {
                break;
            }
        }
        (cands, evals)
    }

    /// Fallback when no sample refined to a valid solution: global swarms (one particle at a
    /// generator sample, the rest uniform over the joint box) — slower, but a reachable target
    /// should not be reported unsolved. Returns the evaluations spent.
    fn wide_search(
        &self,
        target: &Vector3<f64>,
        xa: &[f64; 3],
        i: usize,
        sampler: &mut Sampler,
        cands: &mut Distinct,
    ) -> usize {
        let mut evals = 0;
        let mut q = vec![0.0; self.model.dof()];
        for s in 0..FALLBACK_TRIES {
            sampler.sample(xa, i, s, &mut q);
            let rf = self.fallback.refine(target, &q, (i * FALLBACK_TRIES + s) as u64);
            evals += rf.evaluations;
            if rf.error <= self.cfg.tol && rf.clearance >= 0.0 {
                cands.push_new(Cand { q: rf.q, error: rf.error, rot: f64::NAN, collision: false });
                break;
            }
        }
        evals
    }

    /// Seeds drawn around the solutions found before exploring (those added here are not
    /// explored), polished; keeps the new distinct, exact, collision-free ones.
    fn explore(&self, target: &Vector3<f64>, i: usize, cands: &mut Distinct) {
        let (cfg, robot) = (self.cfg, &self.model.robot);
        for fi in 0..cands.len() {
            for e in 0..cfg.explore {
                let mut r = stream(cfg.seed ^ tag::SOLVE_EXPLORE, i as u64, (fi * cfg.explore + e) as u64);
                let mut seed: Vec<f64> =
                    cands.get(fi).q.iter().map(|v| v + cfg.explore_spread * normal(&mut r)).collect();
                self.refiner.bounds().clamp(&mut seed);
                let error = self.refiner.polish(target, &mut seed);
                if error > cfg.tol || robot.in_collision(&seed) {
                    continue;
                }
                if cands.push_new(Cand { q: seed, error, rot: f64::NAN, collision: false })
                    && cands.len() >= cfg.n_solutions
                {
                    return;
                }
            }
        }
    }
}

mod distinct;
mod pose;
use distinct::Distinct;
pub use pose::solve_poses;

#[cfg(test)]
mod tests;
