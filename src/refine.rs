//! Joint-space refinement W(G(z)) of the paper (eq. 37): for a target `x`, a swarm seeded
//! around a generator sample minimises position error + a collision penalty from the signed
//! clearance (joint limits are the swarm's box); a damped least-squares polish with the
//! Jacobian then takes the best particle to machine precision. Pose targets: the same swarm
//! on the pose error (position and L-weighted orientation, [`pose_cost`]), then the
//! Levenberg–Marquardt polish on the 6-D residual ([`Refiner::refine_pose`]).

use crate::kinematics::{dls_pose, dls_position, pose_error, weighted_sq, Frame, PosePolish};
use crate::pso::{minimize_seq, Bounds, PerParticle, PsoConfig};
use crate::rng::{normal, stream, tag};
use crate::robot::Robot;
use crate::{Error, Result};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Metres per radian of the orientation residual in the training refinement of pose targets
/// (the solver's default `length_scale`).
pub(crate) const POSE_LENGTH: f64 = 0.2;

/// Settings of the refinement W.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RefineConfig {
    /// The swarm (paper: 50 or 100 particles, c_p = 0.5, c_g = 0.9).
    pub pso: PsoConfig,
    /// Standard deviation (rad) of the particles seeded around the generator sample; at π or
    /// more every particle starts uniform over the joint box (a global search that ignores
    /// the sample, so a colliding sample cannot capture the swarm).
    pub spread: f64,
    /// Weight of the collision penalty `max(0, margin − clearance)` (both over the reach).
    pub collision_weight: f64,
    /// Clearance (m) the swarm aims to keep, so the polish does not slide into contact.
    pub margin: f64,
    /// Swarm stops once its best cost (position error / reach + penalty) is below this.
    pub accept: f64,
    /// Damped least-squares iterations after the swarm (0 = no polish).
    pub polish_iters: usize,
    /// Polish stops at this position error (m).
    pub polish_tol: f64,
    /// Try the polish alone first; the swarm runs only when the polished sample is not exact
    /// (error > `exact_tol`) or collides. Cuts the cost when the generator is already close.
    pub polish_first: bool,
    /// Position error (m) below which a polished sample counts as exact.
    pub exact_tol: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            pso: PsoConfig { particles: 50, iterations: 30, velocity_clamp: 0.05, ..PsoConfig::default() },
            spread: 0.05,
            collision_weight: 100.0,
            margin: 5e-4,
            accept: 0.02,
            polish_iters: 30,
            polish_tol: 1e-13,
            polish_first: true,
            exact_tol: 1e-9,
        }
    }
}

impl RefineConfig {
    pub fn validate(&self) -> Result<()> {
        self.pso.validate_run()?;
        let nonneg = |what: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("RefineConfig.{what}"),
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        nonneg("spread", self.spread)?;
        nonneg("collision_weight", self.collision_weight)?;
        nonneg("margin", self.margin)?;
        nonneg("accept", self.accept)?;
        nonneg("polish_tol", self.polish_tol)?;
        nonneg("exact_tol", self.exact_tol)
    }
}

/// One refined configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Refined {
    pub q: Vec<f64>,
    /// Position error (m) after refinement.
    pub error: f64,
    /// Signed clearance (m); negative = the configuration collides.
    pub clearance: f64,
    /// Objective evaluations the swarm used.
    pub evaluations: usize,
}

/// The joint limits as a PSO box.
pub fn joint_box(robot: &Robot) -> Bounds {
    let (lo, hi): (Vec<f64>, Vec<f64>) = robot.limits().iter().map(|l| (l[0], l[1])).unzip();
    Bounds::new(lo, hi).expect("robot limits are validated")
}

/// Cost of `q` for target `x`: position error and collision penalty, both over the reach.
#[inline]
pub fn ik_cost(robot: &Robot, x: &Vector3<f64>, q: &[f64], cfg: &RefineConfig) -> f64 {
    if cfg.collision_weight == 0.0 {
        return (robot.position(q) - x).norm() / robot.reach();
    }
    // One pass over the frames gives both the tip and the clearance.
    let (p, cl) = robot.position_and_clearance(q);
    let mut c = (p - x).norm() / robot.reach();
    if cl < cfg.margin {
        c += cfg.collision_weight * (cfg.margin - cl) / robot.reach();
    }
    c
}

/// Cost of `q` for the pose `target`: `sqrt(|Δp|² + L²θ²)` (θ the orientation error, `L`
/// metres per radian) and the collision penalty, both over the reach.
#[inline]
pub fn pose_cost(robot: &Robot, target: &Frame, q: &[f64], length: f64, cfg: &RefineConfig) -> f64 {
    let cost = |pose: &Frame| weighted_sq(pose_error(target, pose), length).sqrt() / robot.reach();
    if cfg.collision_weight == 0.0 {
        return cost(&robot.fk(q));
    }
    // One pass over the frames gives both the hand's pose and the clearance.
    let (pose, cl) = robot.pose_and_clearance(q);
    let mut c = cost(&pose);
    if cl < cfg.margin {
        c += cfg.collision_weight * (cfg.margin - cl) / robot.reach();
    }
    c
}

/// A pose refined by [`Refiner::refine_pose`].
#[derive(Clone, Debug, PartialEq)]
pub struct RefinedPose {
    pub q: Vec<f64>,
    /// Position (m) and orientation (rad) error after the polish.
    pub error: f64,
    pub rot: f64,
    /// Signed clearance (m); negative = the configuration collides.
    pub clearance: f64,
    /// Objective evaluations the swarm used.
    pub evaluations: usize,
}

/// The refinement W for one robot, one validated config and one seed: build it once, then
/// refine any number of samples ([`Refiner::refine`]) in any order or thread — the result
/// of a sample depends only on (seed, its `swarm` index).
#[derive(Clone, Debug)]
pub struct Refiner<'a> {
    robot: &'a Robot,
    bounds: Bounds,
    cfg: RefineConfig,
}

impl<'a> Refiner<'a> {
    /// Validates `cfg` and fixes the swarm's seed to `seed` (`cfg.pso.seed` is not used).
    pub fn new(robot: &'a Robot, cfg: &RefineConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let mut cfg = cfg.clone();
        cfg.pso.seed = seed;
        cfg.pso.target_cost = Some(cfg.accept);
        Ok(Refiner { robot, bounds: joint_box(robot), cfg })
    }

    /// The joint box the swarm searches.
    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    /// The polish alone: damped least squares from `q` (in place); returns the error (m).
    pub fn polish(&self, x: &Vector3<f64>, q: &mut [f64]) -> f64 {
        dls_position(self.robot, x, q, self.cfg.polish_iters.max(1), self.cfg.polish_tol)
    }

    /// Refines one sample `q0` towards target `x`; `swarm` selects the random streams.
    pub fn refine(&self, x: &Vector3<f64>, q0: &[f64], swarm: u64) -> Refined {
        let (robot, cfg) = (self.robot, &self.cfg);
        let mut start = q0.to_vec();
        self.bounds.clamp(&mut start);
        // Seed rows: the sample, its polish, then normal draws around the sample — unless the
        // spread asks for a global search, where every particle starts uniform.
        let seeded = cfg.spread < std::f64::consts::PI;
        let mut init = Vec::with_capacity(if seeded { cfg.pso.particles * robot.dof() } else { 0 });
        if seeded {
            init.extend_from_slice(&start);
        }
        if cfg.polish_first && cfg.polish_iters > 0 {
            let mut q = start;
            let error = dls_position(robot, x, &mut q, cfg.polish_iters, cfg.polish_tol);
            let clearance = robot.clearance(&q);
            if error <= cfg.exact_tol && clearance >= 0.0 {
                return Refined { q, error, clearance, evaluations: 0 };
            }
            if seeded && cfg.pso.particles > 1 {
                init.extend_from_slice(&q); // the polished point is the second particle
            }
        }
        if seeded {
            self.fill_seeds(q0, swarm, &mut init);
        }
        let obj = PerParticle(|q: &[f64]| ik_cost(robot, x, q, cfg));
        let seeds = if init.is_empty() { None } else { Some(init.as_slice()) };
        let (mut q, evals) = match minimize_seq(&obj, &self.bounds, &cfg.pso, seeds, swarm) {
            Ok(res) => (res.best_x, res.evaluations),
            // The objective cannot fail and the config is validated: keep the sample.
            Err(_) => (q0.to_vec(), 0),
        };
        let error = if cfg.polish_iters > 0 {
            dls_position(robot, x, &mut q, cfg.polish_iters, cfg.polish_tol)
        } else {
            (robot.position(&q) - x).norm()
        };
        let clearance = robot.clearance(&q);
        Refined { q, error, clearance, evaluations: evals }
    }

    /// Refines `q0` towards the pose `target`: the swarm (seeded around `q0` as in
    /// [`Self::refine`], or uniform over the joint box when the spread is ≥ π) on
    /// [`pose_cost`] with the polish's length scale, then [`dls_pose`] from the best particle.
    pub fn refine_pose(&self, target: &Frame, q0: &[f64], swarm: u64, polish: &PosePolish) -> RefinedPose {
        let (robot, cfg) = (self.robot, &self.cfg);
        let mut init = Vec::new();
        if cfg.spread < std::f64::consts::PI {
            let mut start = q0.to_vec();
            self.bounds.clamp(&mut start);
            init.extend_from_slice(&start);
            self.fill_seeds(q0, swarm, &mut init);
        }
        let obj = PerParticle(|q: &[f64]| pose_cost(robot, target, q, polish.length, cfg));
        let seeds = if init.is_empty() { None } else { Some(init.as_slice()) };
        let (mut q, evaluations) = match minimize_seq(&obj, &self.bounds, &cfg.pso, seeds, swarm) {
            Ok(res) => (res.best_x, res.evaluations),
            Err(_) => (q0.to_vec(), 0), // validated config, infallible objective
        };
        let (error, rot) = dls_pose(robot, target, &mut q, polish);
        let clearance = robot.clearance(&q);
        RefinedPose { q, error, rot, clearance, evaluations }
    }

    /// W for pose targets (gan-pso on poses): with `polish_first`, the Levenberg–Marquardt
    /// polish alone first, kept when it is exact (position and orientation within
    /// `exact_tol`, m and rad) and collision-free; otherwise [`Self::refine_pose`] from the
    /// sample. `error` is the position error of the result.
    pub fn refine_pose_first(&self, target: &Frame, q0: &[f64], swarm: u64) -> Refined {
        let cfg = &self.cfg;
        let tol = cfg.exact_tol.max(1e-12);
        let polish = PosePolish { iters: cfg.polish_iters, tol_pos: tol, tol_rot: tol, length: POSE_LENGTH };
        if cfg.polish_first && cfg.polish_iters > 0 {
            let mut q = q0.to_vec();
            self.bounds.clamp(&mut q);
            let (error, rot) = dls_pose(self.robot, target, &mut q, &polish);
            let clearance = self.robot.clearance(&q);
            if error <= tol && rot <= tol && clearance >= 0.0 {
                return Refined { q, error, clearance, evaluations: 0 };
            }
        }
        let r = self.refine_pose(target, q0, swarm, &polish);
        Refined { q: r.q, error: r.error, clearance: r.clearance, evaluations: r.evaluations }
    }

    /// [`Self::refine_pose_first`] of every row of `q0` (N·k rows of dof) against `targets`
    /// (N poses, k rows each), in parallel; row i uses swarm stream i.
    pub fn refine_pose_many(&self, targets: &[Frame], q0: &[f64]) -> Result<Vec<Refined>> {
        self.rows(targets.len(), q0, |t, q, i| self.refine_pose_first(&targets[t], q, i))
    }

    /// Normal draws around `q0` until `init` holds one row per particle.
    fn fill_seeds(&self, q0: &[f64], swarm: u64, init: &mut Vec<f64>) {
        let mut r = stream(self.cfg.pso.seed ^ tag::REFINE_SEEDS, swarm, 1);
        while init.len() < self.cfg.pso.particles * self.robot.dof() {
            for &v in q0 {
                init.push(v + self.cfg.spread * normal(&mut r));
            }
        }
    }

    /// Refines many samples in parallel: row i of `q0` (N×dof) towards target
    /// `targets[i / per]` (`targets` M×3, `per = N / M` samples per target), row i with
    /// swarm index i.
    pub fn refine_many(&self, targets: &[f64], q0: &[f64]) -> Result<Vec<Refined>> {
        self.rows(targets.len() / 3, q0, |t, q, i| {
            self.refine(&Vector3::new(targets[3 * t], targets[3 * t + 1], targets[3 * t + 2]), q, i)
        })
    }

    /// `one(target index, row, swarm index)` for every row of `q0` (N·k rows of dof, k rows
    /// per target of `m`), in parallel, in row order.
    fn rows(
        &self,
        m: usize,
        q0: &[f64],
        one: impl Fn(usize, &[f64], u64) -> Refined + Sync,
    ) -> Result<Vec<Refined>> {
        let d = self.robot.dof();
        let n = q0.len() / d;
        if m == 0 || !n.is_multiple_of(m) {
            return Err(Error::shape(
                "refine samples",
                format!("a multiple of {m} rows"),
                format!("{n} rows"),
            ));
        }
        let per = n / m;
        Ok((0..n)
            .into_par_iter()
            .with_min_len(4)
            .map(|i| one(i / per, &q0[i * d..(i + 1) * d], i as u64))
            .collect())
    }
}
