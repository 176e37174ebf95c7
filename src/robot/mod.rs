//! A robot: a kinematic [`Chain`] and the [`CollisionModel`] posed by its frames — the
//! layer where kinematics and collision geometry meet. Everything above (datasets, the
//! swarm refinement, the generator, the solver) takes a `&Robot`.
//!
//! `Robot` dereferences to its chain, so `robot.fk(q)`, `robot.dof()` and friends are the
//! chain's methods; the collision queries are defined here.

mod fitted;
mod presets;
mod spec;

#[cfg(test)]
mod collision_tests;

pub use presets::{preset, PRESET_ACM_SAMPLES, PRESET_ACM_SEED};
pub use spec::RobotSpec;

use crate::collision::{ClosestPair, CollisionModel, Contact};
use crate::kinematics::{check_batch, Chain, DhConvention, DhRow, Frame, MAX_DOF, PAR_CHUNK};
use crate::Result;
use nalgebra::Vector3;
use rayon::prelude::*;

/// A serial arm: its kinematic chain and its collision model.
#[derive(Clone, Debug)]
pub struct Robot {
    chain: Chain,
    collision: CollisionModel,
}

impl std::ops::Deref for Robot {
    type Target = Chain;
    #[inline(always)]
    fn deref(&self) -> &Chain {
        &self.chain
    }
}

impl Robot {
    /// Builds a robot from a DH table (see [`Chain::new`]) with the default collision model
    /// (zero-radius link segments, adjacent pairs allowed, no ground).
    pub fn new(
        name: impl Into<String>,
        convention: DhConvention,
        dh: Vec<DhRow>,
        limits: Option<Vec<[f64; 2]>>,
        base: Option<Frame>,
        tool: Option<Frame>,
    ) -> Result<Self> {
        Ok(Robot::from_chain(Chain::new(name, convention, dh, limits, base, tool)?))
    }

    /// A robot of `chain` with the default collision model.
    pub fn from_chain(chain: Chain) -> Self {
        let collision = CollisionModel::default_for(&chain);
        Robot { chain, collision }
    }

    /// A robot of `chain` and `collision` (validated against the chain's dof).
    pub fn with_collision(chain: Chain, collision: CollisionModel) -> Result<Self> {
        collision.check_dof(chain.dof())?;
        Ok(Robot { chain, collision })
    }

    /// The kinematic chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Overrides the reach (must be finite and > 0).
    pub fn with_reach(self, reach: f64) -> Result<Self> {
        Ok(Robot { chain: self.chain.with_reach(reach)?, collision: self.collision })
    }

    /// The collision model (link capsules, allowed pairs, environment).
    pub fn collision(&self) -> &CollisionModel {
        &self.collision
    }
    /// Mutable access to the collision model, to add obstacles or change pairs.
    pub fn collision_mut(&mut self) -> &mut CollisionModel {
        &mut self.collision
    }
    /// Replaces the collision model (validated against this robot's dof).
    pub fn set_collision(&mut self, model: CollisionModel) -> Result<()> {
        model.check_dof(self.dof())?;
        self.collision = model;
        Ok(())
    }
}

impl Robot {
    #[inline]
    fn with_frames<T>(&self, q: &[f64], f: impl FnOnce(&[Frame]) -> T) -> T {
        let n = self.dof();
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        self.frames(q, &mut frames[..n + 1]);
        f(&frames[..n + 1])
    }

    /// Signed clearance of configuration `q` (m): minimum over checked pairs, `+inf` if
    /// nothing is checked. `q.len()` must equal `dof` (use [`Robot::check_q`] first).
    #[inline]
    pub fn clearance(&self, q: &[f64]) -> f64 {
        self.with_frames(q, |f| self.collision.contact_at(f).clearance)
    }

    /// End-effector position and signed clearance from one forward pass.
    #[inline]
    pub fn position_and_clearance(&self, q: &[f64]) -> (Vector3<f64>, f64) {
        self.with_frames(q, |f| {
            (f[f.len() - 1].apply(&self.tool().pos), self.collision.contact_at(f).clearance)
        })
    }

    /// End-effector pose and signed clearance from one forward pass.
    #[inline]
    pub fn pose_and_clearance(&self, q: &[f64]) -> (Frame, f64) {
        self.with_frames(q, |f| (f[f.len() - 1].mul(self.tool()), self.collision.contact_at(f).clearance))
    }

    /// Signed clearance of `q` and its gradient over the joints into `grad` (`dof` values):
    /// the closest pair's witness points moved by each joint (the envelope theorem: the
    /// closest points stay put to first order). Where the closest pair switches, or two
    /// capsule axes cross, this is one of the one-sided gradients (zero for crossing axes);
    /// `+inf` with a zero gradient when nothing is checked.
    pub fn clearance_gradient(&self, q: &[f64], grad: &mut [f64]) -> f64 {
        self.clearance_gradient_below(q, f64::INFINITY, grad)
    }

    /// [`Robot::clearance_gradient`] where only a clearance below `below` matters: the
    /// same clearance and gradient when it is below, else `below` with a zero gradient.
    /// Most configurations are far from contact, so this skips nearly every distance.
    pub fn clearance_gradient_below(&self, q: &[f64], below: f64, grad: &mut [f64]) -> f64 {
        debug_assert_eq!(grad.len(), self.dof());
        self.with_frames(q, |f| {
            let w = self.collision.witness_below(f, below);
            grad.fill(0.0);
            // The witness points' segment ends, in world space once: (frame, point, weight
            // (1 − t or t) × side sign), the second side's motion counting negatively.
            let mut ends = [(0usize, Vector3::zeros(), 0.0); 4];
            let mut n_ends = 0;
            for (side, sign) in w.points.iter().zip([1.0, -1.0]) {
                let Some(p) = side else { continue };
                for (fp, wt) in [(p.a, 1.0 - p.t), (p.b, p.t)] {
                    if wt != 0.0 {
                        ends[n_ends] = (fp.frame, fp.at(f), sign * wt);
                        n_ends += 1;
                    }
                }
            }
            let chain = self.chain();
            for (j, g) in grad.iter_mut().enumerate() {
                let (z, o, prismatic) = chain.joint_axis(j, f);
                // Joint j moves the points fixed in frames j + 1 and later.
                for (_, x, wt) in ends[..n_ends].iter().filter(|e| e.0 > j) {
                    let v = if prismatic { z } else { z.cross(&(x - o)) };
                    *g += wt * w.normal.dot(&v);
                }
            }
            w.clearance
        })
    }

    /// Smallest clearance and the pair it is on.
    pub fn contact(&self, q: &[f64]) -> Contact {
        self.with_frames(q, |f| self.collision.contact_at(f))
    }

    /// Whether `q` collides (self, ground or obstacle).
    #[inline]
    pub fn in_collision(&self, q: &[f64]) -> bool {
        self.with_frames(q, |f| self.collision.collides_at(f))
    }

    /// Human-readable names of a pair.
    pub fn pair_names(&self, p: ClosestPair) -> (String, String) {
        let b = |i: usize| self.collision.bodies[i].name.clone();
        match p {
            ClosestPair::None => (String::new(), String::new()),
            ClosestPair::Bodies(i, j) => (b(i), b(j)),
            ClosestPair::Ground(i) => (b(i), "ground".into()),
            ClosestPair::Obstacle(i, k) => (b(i), self.collision.obstacles[k].name.clone()),
        }
    }
}

/// Collision flags of a batch `q` (N×dof), in parallel chunks.
pub fn in_collision_batch(robot: &Robot, q: &[f64]) -> Result<Vec<bool>> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let mut out = vec![false; n];
    let chunk = PAR_CHUNK;
    q.par_chunks(chunk * d).zip(out.par_chunks_mut(chunk)).for_each(|(qc, oc)| {
        for (qi, o) in qc.chunks_exact(d).zip(oc.iter_mut()) {
            *o = robot.in_collision(qi);
        }
    });
    Ok(out)
}

/// Signed clearances of a batch `q` (N×dof), in parallel chunks.
pub fn clearance_batch(robot: &Robot, q: &[f64]) -> Result<Vec<f64>> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let mut out = vec![0.0; n];
    let chunk = PAR_CHUNK;
    q.par_chunks(chunk * d).zip(out.par_chunks_mut(chunk)).for_each(|(qc, oc)| {
        for (qi, o) in qc.chunks_exact(d).zip(oc.iter_mut()) {
            *o = robot.clearance(qi);
        }
    });
    Ok(out)
}

/// The capsules of a batch of configurations in world space, for drawing: segment `s` of
/// configuration `i` runs from `a[i][s]` to `b[i][s]` with `radius[s]`, part of body `body[s]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Capsules {
    /// Segment starts, N×S×3 (m).
    pub a: Vec<f64>,
    /// Segment ends, N×S×3 (m).
    pub b: Vec<f64>,
    /// Radius of each segment, S (m).
    pub radius: Vec<f64>,
    /// Body name of each segment, S.
    pub body: Vec<String>,
}

/// World-space collision capsules of a batch `q` (N×dof), in parallel chunks.
pub fn capsules_batch(robot: &Robot, q: &[f64]) -> Result<Capsules> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let model = robot.collision();
    let s = model.segment_count();
    let (mut a, mut b) = (vec![0.0; n * s * 3], vec![0.0; n * s * 3]);
    if s > 0 {
        q.par_chunks(PAR_CHUNK * d)
            .zip(a.par_chunks_mut(PAR_CHUNK * s * 3).zip(b.par_chunks_mut(PAR_CHUNK * s * 3)))
            .for_each(|(qc, (ac, bc))| {
                for ((qi, ai), bi) in
                    qc.chunks_exact(d).zip(ac.chunks_exact_mut(s * 3)).zip(bc.chunks_exact_mut(s * 3))
                {
                    robot.with_frames(qi, |f| model.segments_at(f, ai, bi));
                }
            });
    }
    let (radius, body) = model.segments().map(|(i, r)| (r, model.bodies()[i].name.clone())).unzip();
    Ok(Capsules { a, b, radius, body })
}
