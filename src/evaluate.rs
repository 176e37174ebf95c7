//! One evaluation of a model on held-out targets: the raw generator and the refined solver,
//! with the metrics of the design (errors in mm in the report).

use crate::gan::IkModel;
use crate::kinematics::{dls_pose, pose_error, Frame};
use crate::metrics::mmd2;
use crate::metrics::{
    branch_coverage, centroid_gap, collision_rate, error_stats, position_errors, ErrorStats,
};
use crate::rng::{stream, tag, uniform};
use crate::solver::{solve, solve_poses, Refine, Seeds, SolveConfig};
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

/// Raw-generator metrics of a pose model (the IKFlow/PAIK protocol), over
/// `samples_per_pose` samples of every pose: one per mode code (sample s has code s), so
/// every code — every expert network — counts alike.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseRaw {
    /// Raw samples per pose: the model's codes (1 without codes).
    pub samples_per_pose: usize,
    pub median_mm: f64,
    pub mean_mm: f64,
    pub median_deg: f64,
    pub mean_deg: f64,
    /// Share of raw samples still outside the joint limits after decoding's whole turn and
    /// Euler flip: decoding clamps them onto the nearer limit (the errors above are of the
    /// clamped samples, what `predict` returns).
    pub outside_limits: f64,
    /// Share of raw samples in collision (self, ground or obstacles).
    pub colliding: f64,
    /// Medians of code 0's samples alone (sample 0 of each pose: what `predict(pose, 1)`
    /// returns and the solver tries first; with `order_codes` the most accurate code).
    #[serde(default)]
    pub code0_median_mm: f64,
    #[serde(default)]
    pub code0_median_deg: f64,
    /// Whether the model has the correction pass (`TrainConfig::correct_hidden`): then the
    /// figures above are of the corrected samples (what `predict` returns, one FK and one
    /// small network more per sample than the generator's first pass) and these of the first
    /// pass alone (equal to the above without the pass). `outside_limits` is the first pass's.
    #[serde(default)]
    pub correction_pass: bool,
    #[serde(default)]
    pub first_pass_median_mm: f64,
    #[serde(default)]
    pub first_pass_mean_mm: f64,
    #[serde(default)]
    pub first_pass_median_deg: f64,
    #[serde(default)]
    pub first_pass_mean_deg: f64,
    #[serde(default)]
    pub first_pass_colliding: f64,
}

/// One seeding of the pose solver: success, diversity, time to the first solution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseSolve {
    /// Share of targets with at least one valid (≤ tol m, ≤ tol_rot rad, in limits,
    /// collision-free) solution.
    pub success: f64,
    /// Valid distinct solutions per target (of `n_solutions` asked).
    pub mean_solutions: f64,
    /// Time to the first solution of one target (µs): median and 99th percentile.
    pub first_median_us: f64,
    pub first_p99_us: f64,
    /// Batch throughput, one solution per target, all threads (targets/s).
    pub batch_per_s: f64,
    /// Returned rows that collide, are outside the limits or miss the tolerance (must be 0).
    pub unflagged_invalid: usize,
}

/// A pose model's evaluation: raw generator, the solver seeded by it, and the ablation
/// seeded uniformly in the joint box (same polish, same budget).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseEvaluation {
    pub targets: usize,
    pub n_solutions: usize,
    pub raw: PoseRaw,
    pub generator: PoseSolve,
    pub uniform: PoseSolve,
    pub diversity: PoseDiversity,
    /// UR-structured robots: share of the collision-free closed-form branches (mod 2π) that the
    /// generator-seeded solver's `n_solutions` solutions cover (mean over the targets).
    pub branch_coverage: Option<f64>,
    /// The same with branches closer than the solver's `distinct` to each other counted as one
    /// (the solver returns one solution for them, by design).
    pub branch_coverage_at_distinct: Option<f64>,
    /// The share the generator's seeds alone reach: the same solve without exploration
    /// (`explore = 0`: every solution comes from polishing one of the generator's samples), so
    /// it measures how many IK branches the generator proposes.
    pub branch_coverage_generator: Option<f64>,
}

/// Diversity against a reference set of IK solutions (PAIK's protocol): on each of the first
/// `targets` poses, [`DIVERSITY_SAMPLES`] raw generator samples against as many reference
/// solutions (uniform seeds in the joint box, each
/// polished by the same Levenberg–Marquardt; kept if exact, in limits and collision-free) —
/// squared MMD with a Gaussian kernel of σ = [`MMD_SIGMA`] rad on wrapped joint differences,
/// mean over the targets; `mmd2_floor` is a second independent reference set against the
/// first (the estimator's noise level: what a perfect sampler of the reference would score).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseDiversity {
    pub targets: usize,
    pub samples: usize,
    pub kernel_sigma: f64,
    pub mmd2_raw: f64,
    pub mmd2_floor: f64,
}

/// Samples per target of the diversity measure.
pub const DIVERSITY_SAMPLES: usize = 64;
/// Kernel width (rad) of the MMD.
pub const MMD_SIGMA: f64 = 0.5;
/// Targets of the diversity measure (the first ones of the evaluation set).
const DIVERSITY_TARGETS: usize = 50;

fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn pose_raw(model: &IkModel, poses: &[Frame], seed: u64) -> Result<PoseRaw> {
    let d = model.dof();
    let k = model.config.codes.max(1);
    // One generator pass: the unclamped rows, put into the limits here as `predict` does.
    let unclamped = model.predict_poses_unclamped(poses, k, seed)?;
    let lim = model.robot.limits();
    let rows = unclamped.len() / d;
    let mut first = Vec::with_capacity(unclamped.len());
    let mut outside = 0usize;
    let mut qi = vec![0.0; d];
    for ui in unclamped.chunks_exact(d) {
        for ((q, &u), l) in qi.iter_mut().zip(ui).zip(lim) {
            *q = crate::gan::angle_into(u, *l);
        }
        outside += usize::from(qi[..] != ui[..]);
        first.extend_from_slice(&qi);
    }
    // With the correction pass: its samples (what `predict` returns), the first pass beside.
    let corrected = match model.corrector {
        Some(_) => Some(model.predict_poses(poses, k, seed)?),
        None => None,
    };
    let errors = |q: &[f64]| {
        let targets = poses.iter().flat_map(|t| std::iter::repeat_n(t, k));
        let (mut ep, mut er, mut colliding) = (Vec::with_capacity(rows), Vec::with_capacity(rows), 0usize);
        // Errors in mm and degrees; statistics by the project's one definition (`error_stats`).
        for (qi, t) in q.chunks_exact(d).zip(targets) {
            let (p, r) = pose_error(t, &model.robot.fk(qi));
            ep.push(p * 1e3);
            er.push(r.to_degrees());
            colliding += usize::from(model.robot.in_collision(qi));
        }
        (ep, er, colliding)
    };
    let first_errors = errors(&first);
    let pass_errors = corrected.as_deref().map(errors);
    let (fp, fr, fc) = &first_errors;
    let (ep, er, colliding) = pass_errors.as_ref().unwrap_or(&first_errors);
    let n = ep.len() as f64;
    let (sp, sr) = (error_stats(ep), error_stats(er));
    let (fsp, fsr) = (error_stats(fp), error_stats(fr));
    let code0 = |v: &[f64]| error_stats(&v.iter().step_by(k).copied().collect::<Vec<f64>>()).median;
    Ok(PoseRaw {
        samples_per_pose: k,
        mean_mm: sp.mean,
        mean_deg: sr.mean,
        median_mm: sp.median,
        median_deg: sr.median,
        outside_limits: outside as f64 / n,
        colliding: *colliding as f64 / n,
        code0_median_mm: code0(ep),
        code0_median_deg: code0(er),
        correction_pass: corrected.is_some(),
        first_pass_median_mm: fsp.median,
        first_pass_mean_mm: fsp.mean,
        first_pass_median_deg: fsr.median,
        first_pass_mean_deg: fsr.mean,
        first_pass_colliding: *fc as f64 / n,
    })
}

/// The solver's figures with `sc`, and its solutions (of `n_solutions` per pose).
fn pose_solve(
    model: &IkModel,
    poses: &[Frame],
    sc: &SolveConfig,
    timed: usize,
) -> Result<(PoseSolve, crate::solver::Solutions)> {
    let sol = solve_poses(model, poses, sc)?;
    let d = model.dof();
    let unflagged = (0..sol.q.len() / d)
        .filter(|&r| {
            let q = &sol.q[r * d..(r + 1) * d];
            if q[0].is_nan() || !sol.valid[r] {
                return false;
            }
            let (p, o) = pose_error(&poses[r / sol.k], &model.robot.fk(q));
            model.robot.in_collision(q)
                || model.robot.check_limits(q).is_err()
                || p > sc.tol
                || o > sc.tol_rot
        })
        .count();
    let one = SolveConfig { n_solutions: 1, explore: 0, ..sc.clone() };
    let mut first: Vec<f64> = Vec::with_capacity(timed.min(poses.len()));
    for t in poses.iter().take(timed) {
        let start = Instant::now();
        solve_poses(model, std::slice::from_ref(t), &one)?;
        first.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let start = Instant::now();
    solve_poses(model, poses, &one)?;
    let batch = poses.len() as f64 / start.elapsed().as_secs_f64();
    let n = poses.len() as f64;
    let figures = PoseSolve {
        success: sol.reachable.iter().filter(|r| **r).count() as f64 / n,
        mean_solutions: sol.valid.iter().filter(|v| **v).count() as f64 / n,
        first_median_us: quantile(&mut first.clone(), 0.5),
        first_p99_us: quantile(&mut first, 0.99),
        batch_per_s: batch,
        unflagged_invalid: unflagged,
    };
    Ok((figures, sol))
}

/// Pose targets that [`evaluate_dataset`] and `gp.evaluate(x=...)` also solve one by one, for
/// the latency figures (all of them when there are fewer).
pub const TIMED_POSES: usize = 200;

/// Evaluates a pose model on `poses` with `sc` (its `seeds` is overridden: generator, then
/// uniform); the first `timed` targets (at most all) are also solved one by one for the
/// latency figures.
pub fn evaluate_poses(
    model: &IkModel,
    poses: &[Frame],
    sc: &SolveConfig,
    timed: usize,
) -> Result<PoseEvaluation> {
    if poses.is_empty() {
        return Err(crate::Error::invalid("poses", "no targets to evaluate"));
    }
    let raw = pose_raw(model, poses, sc.seed)?;
    let (generator, sol) =
        pose_solve(model, poses, &SolveConfig { seeds: Seeds::Generator, ..sc.clone() }, timed)?;
    let (uniform, _) = pose_solve(model, poses, &SolveConfig { seeds: Seeds::Uniform, ..sc.clone() }, timed)?;
    let diversity = pose_diversity(model, &poses[..poses.len().min(DIVERSITY_TARGETS)], sc)?;
    let (branch_coverage, branch_coverage_at_distinct, branch_coverage_generator) =
        if crate::kinematics::is_ur_structure(&model.robot) {
            let cover =
                |q: &[f64], merge| crate::metrics::ur_branch_coverage(&model.robot, poses, q, 1e-3, merge);
            let seeds_only = solve_poses(
                model,
                poses,
                &SolveConfig { seeds: Seeds::Generator, explore: 0, ..sc.clone() },
            )?;
            (
                Some(cover(&sol.q, 0.0)?),
                Some(cover(&sol.q, sc.distinct_for(model.dof(), true))?),
                Some(cover(&seeds_only.q, 0.0)?),
            )
        } else {
            (None, None, None)
        };
    Ok(PoseEvaluation {
        targets: poses.len(),
        n_solutions: sc.n_solutions,
        raw,
        generator,
        uniform,
        diversity,
        branch_coverage,
        branch_coverage_at_distinct,
        branch_coverage_generator,
    })
}

/// `want` reference solutions of `target`: uniform seeds (stream `(seed, pose, draw)`)
/// polished, the exact, in-limit, collision-free ones kept; at most 8·`want` draws.
fn reference_solutions(
    model: &IkModel,
    target: &Frame,
    seed: u64,
    want: usize,
    sc: &SolveConfig,
) -> Vec<f64> {
    let robot = &model.robot;
    let p = sc.pose_polish();
    let mut out = Vec::with_capacity(want * robot.dof());
    for s in 0..8 * want {
        if out.len() >= want * robot.dof() {
            break;
        }
        let mut r = stream(seed, s as u64, 0);
        let mut q: Vec<f64> = robot.limits().iter().map(|l| uniform(&mut r, l[0], l[1])).collect();
        let (e, o) = dls_pose(robot, target, &mut q, &p);
        if e <= sc.tol && o <= sc.tol_rot && !robot.in_collision(&q) {
            out.extend_from_slice(&q);
        }
    }
    out
}

fn pose_diversity(model: &IkModel, poses: &[Frame], sc: &SolveConfig) -> Result<PoseDiversity> {
    let (d, k) = (model.dof(), DIVERSITY_SAMPLES);
    let raw = model.predict_poses(poses, k, sc.seed ^ 0xD1)?;
    let (mut m_raw, mut m_floor, mut used) = (0.0, 0.0, 0usize);
    for (i, t) in poses.iter().enumerate() {
        let seed = sc.seed ^ tag::EVAL_REFERENCE;
        let reference = reference_solutions(model, t, seed ^ (2 * i as u64), k, sc);
        let second = reference_solutions(model, t, seed ^ (2 * i as u64 + 1), k, sc);
        if reference.len() < 2 * d || second.len() < 2 * d {
            continue;
        }
        m_raw += mmd2(&raw[i * k * d..(i + 1) * k * d], &reference, d, MMD_SIGMA)?;
        m_floor += mmd2(&second, &reference, d, MMD_SIGMA)?;
        used += 1;
    }
    let u = used.max(1) as f64;
    Ok(PoseDiversity {
        targets: used,
        samples: k,
        kernel_sigma: MMD_SIGMA,
        mmd2_raw: m_raw / u,
        mmd2_floor: m_floor / u,
    })
}

/// The evaluation of a position or a pose model (serialised as the inner one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AnyEvaluation {
    Position(Evaluation),
    Pose(PoseEvaluation),
}

/// Evaluates `model` on `n` held-out, collision-free, reachable targets drawn with `seed`
/// (FK of random in-limit configurations: positions, or poses for a pose model) — what
/// `ganpso eval` and `gp.evaluate` report. Pose models also time the first [`TIMED_POSES`] targets one
/// by one.
pub fn evaluate_held_out(model: &IkModel, n: usize, seed: u64, sc: &SolveConfig) -> Result<AnyEvaluation> {
    evaluate_dataset(model, &crate::dataset::Dataset::generate(&model.robot, n, seed, true)?, sc)
}

/// The evaluation of [`evaluate_held_out`] on the samples of `data` (which must belong to
/// the model's robot): their positions, or for a pose model their poses (FK of q where the
/// dataset does not carry the rotations).
pub fn evaluate_dataset(
    model: &IkModel,
    data: &crate::dataset::Dataset,
    sc: &SolveConfig,
) -> Result<AnyEvaluation> {
    data.check_robot(&model.robot)?;
    match model.target() {
        crate::gan::Target::Position => Ok(AnyEvaluation::Position(evaluate_with(model, &data.x, sc)?)),
        crate::gan::Target::Pose => {
            let poses: Vec<Frame> = (0..data.len())
                .map(|i| {
                    data.pose(i).unwrap_or_else(|| model.robot.fk(&data.q[i * data.dof..(i + 1) * data.dof]))
                })
                .collect();
            Ok(AnyEvaluation::Pose(evaluate_poses(model, &poses, sc, TIMED_POSES)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gan::{IkModel, Target, TrainConfig};
    use crate::robot::preset;

    #[test]
    fn raw_samples_outside_the_limits_are_the_ones_decoding_clamped() {
        // An untrained Panda pose generator: its angles fall anywhere round the circle, and
        // joint 4 (−3.07..−0.07 rad) covers less than half of it.
        let panda = preset("panda").unwrap();
        let cfg =
            TrainConfig { target: Target::Pose, hidden: vec![32, 32], codes: 4, ..TrainConfig::default() };
        let model = IkModel::new(&panda, &cfg).unwrap();
        let data = crate::dataset::Dataset::generate(&panda, 400, 3, true).unwrap();
        let poses: Vec<Frame> = data.q.chunks_exact(7).map(|q| panda.fk(q)).collect();
        let raw = pose_raw(&model, &poses, 5).unwrap();
        // One sample per code of every pose.
        assert_eq!(raw.samples_per_pose, cfg.codes);
        let clamped = model.predict_poses(&poses, cfg.codes, 5).unwrap();
        let unclamped = model.predict_poses_unclamped(&poses, cfg.codes, 5).unwrap();
        let mut outside = 0;
        for (c, u) in clamped.chunks_exact(7).zip(unclamped.chunks_exact(7)) {
            // Every clamped row is inside the limits; the rows that differ are the ones the
            // network put outside them, and only those.
            assert!(panda.check_limits(c).is_ok(), "{c:?}");
            assert_eq!(c != u, panda.check_limits(u).is_err(), "{c:?} vs {u:?}");
            outside += usize::from(c != u);
        }
        assert_eq!(raw.outside_limits, outside as f64 / (poses.len() * cfg.codes) as f64);
        assert!(raw.outside_limits > 0.3, "{}", raw.outside_limits);
        // Code 0's medians are those of one sample per pose (sample 0 has code 0).
        let one = model.predict_poses(&poses, 1, 5).unwrap();
        let errs: Vec<(f64, f64)> =
            one.chunks_exact(7).zip(&poses).map(|(q, t)| pose_error(t, &panda.fk(q))).collect();
        let mm: Vec<f64> = errs.iter().map(|e| e.0 * 1e3).collect();
        let deg: Vec<f64> = errs.iter().map(|e| e.1.to_degrees()).collect();
        assert_eq!(raw.code0_median_mm, error_stats(&mm).median);
        assert_eq!(raw.code0_median_deg, error_stats(&deg).median);
        // The UR5's joints cover ±2π: nothing to clamp.
        let ur5 = preset("ur5").unwrap();
        let m5 = IkModel::new(&ur5, &cfg).unwrap();
        let d5 = crate::dataset::Dataset::generate(&ur5, 100, 3, true).unwrap();
        let p5: Vec<Frame> = d5.q.chunks_exact(6).map(|q| ur5.fk(q)).collect();
        assert_eq!(pose_raw(&m5, &p5, 5).unwrap().outside_limits, 0.0);
    }
}
