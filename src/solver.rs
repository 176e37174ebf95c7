//! The solver: generator samples → swarm refinement W(G(z)) + polish → collision filter →
//! distinct solutions sorted by error. Parallel over targets; deterministic per seed.

use crate::gan::{decode_q, joint_distance, IkModel};
use crate::kinematics::check_batch;
use crate::kinematics::dls_position;
use crate::nn::{Float, Workspace1};
use crate::pso::{joint_box, refine_one, RefineConfig};
use crate::rng::{normal, stream};
use crate::{Error, Result};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How generator samples are turned into solutions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Refine {
    /// Raw generator samples, flagged (no refinement).
    None,
    /// Swarm refinement plus damped least-squares polish; only valid solutions are returned.
    Pso,
}

impl std::str::FromStr for Refine {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "none" => Ok(Refine::None),
            "pso" => Ok(Refine::Pso),
            _ => Err(Error::invalid("refine", format!("unknown refine {s:?}; valid: \"pso\", \"none\""))),
        }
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
    /// Two solutions closer than this (largest wrapped joint difference, rad) are one.
    pub distinct: f64,
    /// Refinement settings (None = the model's training refinement).
    pub refine_config: Option<RefineConfig>,
    /// Local exploration (refine = pso): seeds drawn around every solution found, polished;
    /// finds neighbouring branches the samples missed (e.g. elbow up/down near the workspace
    /// boundary, where the two are close). 0 = off.
    pub explore: usize,
    /// Standard deviation (rad) of the exploration seeds.
    pub explore_spread: f64,
}

impl Default for SolveConfig {
    fn default() -> Self {
        SolveConfig {
            n_solutions: 8,
            refine: Refine::Pso,
            candidates: 0,
            seed: 0,
            tol: 1e-6,
            distinct: 0.1,
            refine_config: None,
            explore: 8,
            explore_spread: 0.5,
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
    /// N×k: whether the row collides (false for absent rows).
    pub collision: Vec<bool>,
    /// N×k: error ≤ tol and collision-free.
    pub valid: Vec<bool>,
    /// N: at least one valid solution was found.
    pub reachable: Vec<bool>,
    /// Swarm evaluations spent (all targets).
    pub evaluations: usize,
}

/// Wide-swarm restarts tried when no generator sample refined to a valid solution.
const FALLBACK_TRIES: usize = 4;

struct Cand {
    q: Vec<f64>,
    error: f64,
    collision: bool,
}

/// Solves IK for targets `x` (N×3). An unreachable target yields NaN rows and
/// `reachable = false`; a NaN target is an error.
pub fn solve(model: &IkModel, x: &[f64], cfg: &SolveConfig) -> Result<Solutions> {
    let n = check_batch("x", x, 3)?;
    if n == 0 {
        return Err(Error::shape("x", "(N, 3) with N >= 1", "(0, 3)"));
    }
    if cfg.n_solutions == 0 {
        return Err(Error::invalid("n_solutions", "must be >= 1"));
    }
    if !(cfg.explore_spread.is_finite() && cfg.explore_spread >= 0.0) {
        return Err(Error::invalid(
            "explore_spread",
            format!("must be finite and >= 0, got {}", cfg.explore_spread),
        ));
    }
    if !(cfg.tol.is_finite() && cfg.tol > 0.0 && cfg.distinct.is_finite() && cfg.distinct >= 0.0) {
        return Err(Error::invalid(
            "solve",
            format!("tol {} must be > 0 and distinct {} >= 0", cfg.tol, cfg.distinct),
        ));
    }
    let rc = cfg.refine_config.clone().unwrap_or_else(|| model.config.refine.clone());
    rc.validate()?;
    let (k, d) = (cfg.n_solutions, model.dof());
    let m = if cfg.candidates == 0 { (4 * k).max(4) } else { cfg.candidates };
    let bounds = joint_box(&model.robot);
    let per_target: Vec<(Vec<Cand>, usize)> = (0..n)
        .into_par_iter()
        .map_init(
            || (model.generator.workspace1(), vec![0.0 as Float; model.generator.input_dim()]),
            |(ws, input), i| solve_one(model, &bounds, &rc, cfg, &x[3 * i..3 * i + 3], i, m, ws, input),
        )
        .collect();
    let mut out = Solutions {
        n,
        k,
        dof: d,
        q: vec![f64::NAN; n * k * d],
        error: vec![f64::NAN; n * k],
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
            out.collision[r] = c.collision;
            out.valid[r] = c.error <= cfg.tol && !c.collision;
            out.reachable[i] |= out.valid[r];
        }
    }
    Ok(out)
}

/// Generator sample `s` of target `i` (code `s % codes`, noise stream (seed, i, s)) into `q`.
#[inline]
fn generator_sample(
    model: &IkModel,
    seed: u64,
    x: &[f64; 3],
    i: usize,
    s: usize,
    ws: &mut Workspace1<Float>,
    input: &mut [Float],
    q: &mut [f64],
) {
    let mut r = stream(seed ^ 0x501E, i as u64, s as u64);
    model.fill_input(x, s, &mut r, input);
    decode_q(model.generator.forward_one(input, ws), model.robot.limits(), q);
}

fn solve_one(
    model: &IkModel,
    bounds: &crate::pso::Bounds,
    rc: &RefineConfig,
    cfg: &SolveConfig,
    x: &[f64],
    i: usize,
    m: usize,
    ws: &mut Workspace1<Float>,
    input: &mut [Float],
) -> (Vec<Cand>, usize) {
    let (k, d) = (cfg.n_solutions, model.dof());
    let target = Vector3::new(x[0], x[1], x[2]);
    let xa = [x[0], x[1], x[2]];
    let mut cands: Vec<Cand> = Vec::with_capacity(m);
    let mut evals = 0;
    let mut q = vec![0.0; d];
    for s in 0..m {
        generator_sample(model, cfg.seed, &xa, i, s, ws, input, &mut q);
        let c = match cfg.refine {
            Refine::None => Cand {
                error: (model.robot.position(&q) - target).norm(),
                collision: model.robot.in_collision(&q),
                q: q.clone(),
            },
            Refine::Pso => {
                let mut rcs = rc.clone();
                rcs.pso.seed = cfg.seed ^ 0x5E1F;
                let rf = refine_one(&model.robot, bounds, &target, &q, &rcs, (i * m + s) as u64);
                evals += rf.evaluations;
                Cand { q: rf.q, error: rf.error, collision: rf.clearance < 0.0 }
            }
        };
        let good = c.error <= cfg.tol && !c.collision;
        if cfg.refine == Refine::Pso && !good {
            continue;
        }
        // Keep one representative per solution: the better of two close candidates.
        if let Some(j) = cands.iter().position(|o| joint_distance(&o.q, &c.q) < cfg.distinct) {
            if c.error < cands[j].error {
                cands[j] = c;
            }
        } else {
            cands.push(c);
        }
        if cfg.refine == Refine::Pso && cands.len() >= k {
            break;
        }
    }
    // Fallback when no sample refined to a valid solution: global swarms (one particle at a
    // generator sample, the rest uniform over the joint box) — slower, but a reachable target
    // should not be reported unsolved.
    if cfg.refine == Refine::Pso && cands.is_empty() {
        let mut wide = rc.clone();
        wide.spread = std::f64::consts::PI;
        wide.polish_first = false;
        wide.accept = wide.accept.min(1e-4);
        wide.pso.velocity_clamp = wide.pso.velocity_clamp.max(0.1);
        wide.pso.iterations = wide.pso.iterations.max(100);
        wide.pso.seed = cfg.seed ^ 0xFA11;
        for s in 0..FALLBACK_TRIES {
            generator_sample(model, cfg.seed, &xa, i, s, ws, input, &mut q);
            let rf = refine_one(&model.robot, bounds, &target, &q, &wide, (i * FALLBACK_TRIES + s) as u64);
            evals += rf.evaluations;
            if rf.error <= cfg.tol && rf.clearance >= 0.0 {
                cands.push(Cand { q: rf.q, error: rf.error, collision: false });
                break;
            }
        }
    }
    if cfg.refine == Refine::Pso && cfg.explore > 0 && cands.len() < k {
        // Around the solutions found before exploring (those added here are not explored).
        'outer: for fi in 0..cands.len() {
            for e in 0..cfg.explore {
                let mut r = stream(cfg.seed ^ 0xE4_9103, i as u64, (fi * cfg.explore + e) as u64);
                let mut seed: Vec<f64> =
                    cands[fi].q.iter().map(|v| v + cfg.explore_spread * normal(&mut r)).collect();
                bounds.clamp(&mut seed);
                let error =
                    dls_position(&model.robot, &target, &mut seed, rc.polish_iters.max(1), rc.polish_tol);
                if error > cfg.tol || model.robot.in_collision(&seed) {
                    continue;
                }
                if cands.iter().all(|o| joint_distance(&o.q, &seed) >= cfg.distinct) {
                    cands.push(Cand { q: seed, error, collision: false });
                    if cands.len() >= k {
                        break 'outer;
                    }
                }
            }
        }
    }
    // Valid first, then by error; ties by order of discovery (stable sort).
    cands.sort_by(|a, b| {
        let va = a.error <= cfg.tol && !a.collision;
        let vb = b.error <= cfg.tol && !b.collision;
        vb.cmp(&va).then(a.error.total_cmp(&b.error))
    });
    cands.truncate(k);
    (cands, evals)
}
