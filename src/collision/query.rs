//! Clearance and collision queries. The hot path works on flat pair lists built by
//! [`CollisionModel::rebuild`](super::CollisionModel) and stack-allocated frames.

use super::distance::{seg_pair_clearance, to_p, world};
use super::model::ObstacleShape;
use super::CollisionModel;
use crate::kinematics::Frame;
use nalgebra::Vector3;
use parry3d_f64::math::{Matrix as PMat3, Pose, Rot3, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Segment};

/// Which checked pair is the closest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClosestPair {
    /// Nothing is checked (no bodies, no ground, no obstacles).
    None,
    /// Two bodies of the arm (indices into `CollisionModel::bodies`).
    Bodies(usize, usize),
    /// A body and the ground plane.
    Ground(usize),
    /// A body and an obstacle (indices into bodies and obstacles).
    Obstacle(usize, usize),
}

/// The smallest signed clearance (m; negative = penetration depth) and the pair it is on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    pub clearance: f64,
    pub pair: ClosestPair,
}

fn obstacle_clearance(model: &CollisionModel, k: usize, a: &Vector3<f64>, b: &Vector3<f64>, r: f64) -> f64 {
    let o = &model.obstacles[k];
    let m = o.rotation;
    let rot = Rot3::from_mat3(&PMat3::from_cols(
        PVec::new(m[0], m[3], m[6]),
        PVec::new(m[1], m[4], m[7]),
        PVec::new(m[2], m[5], m[8]),
    ));
    let pose = Pose::from_parts(PVec::new(o.translation[0], o.translation[1], o.translation[2]), rot);
    let cap = Capsule::new(to_p(a), to_p(b), r);
    // A large prediction distance makes parry always report the signed distance.
    let c = match &o.shape {
        ObstacleShape::Sphere { radius } => {
            query::contact(&Pose::IDENTITY, &cap, &pose, &Ball::new(*radius), 1e9)
        }
        ObstacleShape::Box { half_extents } => {
            let cuboid = Cuboid::new(PVec::new(half_extents[0], half_extents[1], half_extents[2]));
            if m == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] {
                query::contact(&Pose::IDENTITY, &cap, &pose, &cuboid, 1e9)
            } else {
                // A rotated box is queried in its own frame (the capsule moved there): with the
                // rotation in parry's pose, GJK/EPA failed for elongated boxes (half extents
                // 3e4 x 0.15 x 0.14 m, found by tests/fuzz.rs) and reported touching (0) for a
                // capsule 2 cm away.
                let rt = nalgebra::Matrix3::from_row_slice(&m).transpose();
                let t = Vector3::from(o.translation);
                let local = Capsule::new(to_p(&(rt * (a - t))), to_p(&(rt * (b - t))), r);
                query::contact(&Pose::IDENTITY, &local, &Pose::IDENTITY, &cuboid, 1e9)
            }
        }
        ObstacleShape::Capsule { a: oa, b: ob, radius } => {
            let oa = pose * PVec::new(oa[0], oa[1], oa[2]);
            let ob = pose * PVec::new(ob[0], ob[1], ob[2]);
            let d = query::details::distance_segment_segment(
                &Pose::IDENTITY,
                &Segment::new(to_p(a), to_p(b)),
                &Segment::new(oa, ob),
            );
            return d - r - radius;
        }
    };
    match c {
        Ok(Some(c)) => c.dist,
        // parry supports every pair used here; treat the impossible case as touching.
        _ => 0.0,
    }
}

impl CollisionModel {
    /// Walks every checked pair at `frames`; `visit` gets (clearance, pair) and returns
    /// `true` to stop early.
    fn walk(&self, frames: &[Frame], mut visit: impl FnMut(f64, ClosestPair) -> bool) {
        let d = &self.derived;
        for &(a, b) in &d.seg_pairs {
            let c = seg_pair_clearance(&d.segs[a], &d.segs[b], frames);
            if visit(c, ClosestPair::Bodies(d.segs[a].0, d.segs[b].0)) {
                return;
            }
        }
        if let Some(z0) = self.ground {
            for &s in &d.ground_segs {
                let seg = &d.segs[s];
                let za = world(frames, &seg.1)[2];
                let zb = world(frames, &seg.2)[2];
                if visit(za.min(zb) - seg.3 - z0, ClosestPair::Ground(seg.0)) {
                    return;
                }
            }
        }
        for k in 0..self.obstacles.len() {
            for seg in &d.segs {
                let c = obstacle_clearance(self, k, &world(frames, &seg.1), &world(frames, &seg.2), seg.3);
                if visit(c, ClosestPair::Obstacle(seg.0, k)) {
                    return;
                }
            }
        }
    }

    /// Smallest signed clearance at the given frames and which pair it is on.
    pub fn contact_at(&self, frames: &[Frame]) -> Contact {
        let mut best = Contact { clearance: f64::INFINITY, pair: ClosestPair::None };
        self.walk(frames, |c, p| {
            if c < best.clearance {
                best = Contact { clearance: c, pair: p };
            }
            false
        });
        best
    }

    /// Whether any checked pair penetrates (clearance < 0), stopping at the first.
    pub fn collides_at(&self, frames: &[Frame]) -> bool {
        let mut hit = false;
        self.walk(frames, |c, _| {
            hit = c < 0.0;
            hit
        });
        hit
    }

    /// Number of capsule segments over all bodies (the `S` of [`CollisionModel::segments_at`]).
    pub fn segment_count(&self) -> usize {
        self.derived.segs.len()
    }

    /// Body index and radius (m) of each capsule segment, in segment order.
    pub fn segments(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.derived.segs.iter().map(|s| (s.0, s.3))
    }

    /// World-space ends of every capsule segment at `frames` (dof + 1 of them): segment `s`
    /// goes from `a[3s..3s+3]` to `b[3s..3s+3]` (metres). `a` and `b` hold
    /// [`CollisionModel::segment_count`] × 3 values.
    pub fn segments_at(&self, frames: &[Frame], a: &mut [f64], b: &mut [f64]) {
        for ((seg, pa), pb) in self.derived.segs.iter().zip(a.chunks_exact_mut(3)).zip(b.chunks_exact_mut(3))
        {
            pa.copy_from_slice(world(frames, &seg.1).as_slice());
            pb.copy_from_slice(world(frames, &seg.2).as_slice());
        }
    }
}
