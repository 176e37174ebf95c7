//! Clearance and collision queries. The hot path works on flat pair lists built by
//! [`CollisionModel::rebuild`](super::CollisionModel) and stack-allocated frames.

use super::distance::{seg_pair_clearance, segment_distance, to_p, world, FramePoint};
use super::model::ObstacleShape;
use super::CollisionModel;
use crate::kinematics::Frame;
use nalgebra::Vector3;
use parry3d_f64::math::{Matrix as PMat3, Pose, Rot3, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid};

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

/// A point on a capsule's axis and the unit direction in which moving it shrinks a distance.
type AxisWitness = (Vector3<f64>, Vector3<f64>);

/// Signed distance of capsule `a`–`b` (radius `r`) to obstacle `k`, and with `witness`
/// where it is measured: the closest point on the capsule's axis and the unit direction in
/// which moving that point shrinks the distance fastest (None where parry gives no witness,
/// and always without `witness`: the clearance walk does not pay for it).
fn obstacle_contact(
    model: &CollisionModel,
    k: usize,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    r: f64,
    witness: bool,
) -> (f64, Option<AxisWitness>) {
    let o = &model.obstacles[k];
    let m = o.rotation;
    let rot = Rot3::from_mat3(&PMat3::from_cols(
        PVec::new(m[0], m[3], m[6]),
        PVec::new(m[1], m[4], m[7]),
        PVec::new(m[2], m[5], m[8]),
    ));
    let pose = Pose::from_parts(PVec::new(o.translation[0], o.translation[1], o.translation[2]), rot);
    let cap = Capsule::new(to_p(a), to_p(b), r);
    let from_p = |v: PVec| Vector3::new(v.x, v.y, v.z);
    // A large prediction distance makes parry always report the signed distance.
    let (c, back) = match &o.shape {
        ObstacleShape::Sphere { radius } => {
            (query::contact(&Pose::IDENTITY, &cap, &pose, &Ball::new(*radius), 1e9), None)
        }
        ObstacleShape::Box { half_extents } => {
            let cuboid = Cuboid::new(PVec::new(half_extents[0], half_extents[1], half_extents[2]));
            if m == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] {
                (query::contact(&Pose::IDENTITY, &cap, &pose, &cuboid, 1e9), None)
            } else {
                // A rotated box is queried in its own frame (the capsule moved there): with the
                // rotation in parry's pose, GJK/EPA failed for elongated boxes (half extents
                // 3e4 x 0.15 x 0.14 m, found by tests/fuzz.rs) and reported touching (0) for a
                // capsule 2 cm away.
                let rm = nalgebra::Matrix3::from_row_slice(&m);
                let t = Vector3::from(o.translation);
                let rt = rm.transpose();
                let local = Capsule::new(to_p(&(rt * (a - t))), to_p(&(rt * (b - t))), r);
                (query::contact(&Pose::IDENTITY, &local, &Pose::IDENTITY, &cuboid, 1e9), Some((rm, t)))
            }
        }
        ObstacleShape::Capsule { a: oa, b: ob, radius } => {
            let oa = from_p(pose * PVec::new(oa[0], oa[1], oa[2]));
            let ob = from_p(pose * PVec::new(ob[0], ob[1], ob[2]));
            let d = segment_distance(a, b, &oa, &ob) - r - radius;
            if !witness {
                return (d, None);
            }
            let (s, t) = closest_params(a, b, &oa, &ob);
            let (pa, pb) = (a.lerp(b, s), oa.lerp(&ob, t));
            let gap = pa - pb;
            let n = gap.norm();
            return (d, (n > 1e-12).then(|| (pa, gap / n)));
        }
    };
    match c {
        Ok(Some(c)) if !witness => (c.dist, None),
        Ok(Some(c)) => {
            let (mut p, mut n) = (from_p(c.point1), from_p(c.normal1));
            if let Some((rm, t)) = back {
                (p, n) = (rm * p + t, rm * n);
            }
            // point1 is on the capsule's surface; its axis point is r behind it.
            (c.dist, Some((p - n * r, -n)))
        }
        // parry supports every pair used here; treat the impossible case as touching.
        _ => (0.0, None),
    }
}

/// Parameters (s, t) in [0, 1] of the closest points `a0 + s(a1 − a0)`, `b0 + t(b1 − b0)`
/// of two segments (degenerate segments and parallel ones included).
pub(crate) fn closest_params(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
) -> (f64, f64) {
    const EPS: f64 = 1e-18;
    let (d1, d2, r) = (a1 - a0, b1 - b0, a0 - b0);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    if a <= EPS && e <= EPS {
        return (0.0, 0.0);
    }
    if a <= EPS {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= EPS {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let s = if denom > EPS * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let t = (b * s + f) / e;
    if t < 0.0 {
        ((-c / a).clamp(0.0, 1.0), 0.0)
    } else if t > 1.0 {
        (((b - c) / a).clamp(0.0, 1.0), 1.0)
    } else {
        (s, t)
    }
}

/// The checked pair a clearance is measured on, by segment index.
#[derive(Clone, Copy)]
enum Site {
    Segments(usize, usize),
    Ground(usize),
    /// (segment, obstacle)
    Obstacle(usize, usize),
}

/// A point on a capsule's axis: `a + t(b − a)` with the segment's ends fixed in joint frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPoint {
    pub a: FramePoint,
    pub b: FramePoint,
    pub t: f64,
}

/// The closest pair's clearance and its first-order motion: moving the witness points by
/// `dp0`, `dp1` changes the clearance by `normal · (dp0 − dp1)` (`points[1]` is None for
/// the ground and obstacles, which do not move). `normal` is zero where it is undefined
/// (axes that cross).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Witness {
    pub clearance: f64,
    pub normal: Vector3<f64>,
    pub points: [Option<AxisPoint>; 2],
}

/// Segments a walk holds in world space on the stack; a model with more is walked without
/// the distance bound (every pair's distance computed, as before).
const WALK_SEGS: usize = 32;

/// Slack (m) of the bound test: a pair is skipped only when its lower bound beats the
/// threshold by more than this, far above the rounding of the bound and of parry's distance.
const BOUND_SLACK: f64 = 1e-9;

/// One capsule segment in world space: its ends, midpoint and half length.
#[derive(Clone, Copy)]
struct WorldSeg {
    a: Vector3<f64>,
    b: Vector3<f64>,
    mid: Vector3<f64>,
    half: f64,
}

impl WorldSeg {
    const ZERO: WorldSeg = WorldSeg {
        a: Vector3::new(0.0, 0.0, 0.0),
        b: Vector3::new(0.0, 0.0, 0.0),
        mid: Vector3::new(0.0, 0.0, 0.0),
        half: 0.0,
    };
}

impl CollisionModel {
    /// Walks the checked pairs at `frames`. `visit` gets (clearance, pair) and returns the
    /// threshold that matters from then on (`NEG_INFINITY` stops the walk): a segment pair
    /// whose clearance provably is at least the threshold — the distance of the midpoints
    /// less both half lengths and radii, a lower bound by the triangle inequality — is
    /// skipped without computing its distance. `start` is the threshold before the first
    /// visit. Every pair that could come below the threshold is visited, in the same order
    /// and with the same clearance as without the bound, so a minimum or a first
    /// penetration found this way is the one found by visiting them all.
    fn walk(&self, frames: &[Frame], start: f64, mut visit: impl FnMut(f64, Site) -> f64) {
        let d = &self.derived;
        let mut cut = start;
        if d.segs.len() <= WALK_SEGS {
            let mut ws = [WorldSeg::ZERO; WALK_SEGS];
            for (w, seg) in ws.iter_mut().zip(&d.segs) {
                let (a, b) = (world(frames, &seg.1), world(frames, &seg.2));
                *w = WorldSeg { a, b, mid: (a + b) * 0.5, half: (b - a).norm() * 0.5 };
            }
            for &(i, j) in &d.seg_pairs {
                let (p, q) = (&ws[i], &ws[j]);
                let (rp, rq) = (d.segs[i].3, d.segs[j].3);
                if (p.mid - q.mid).norm() - p.half - q.half - rp - rq - BOUND_SLACK >= cut {
                    continue;
                }
                cut = visit(segment_distance(&p.a, &p.b, &q.a, &q.b) - rp - rq, Site::Segments(i, j));
                if cut == f64::NEG_INFINITY {
                    return;
                }
            }
        } else {
            for &(a, b) in &d.seg_pairs {
                cut = visit(seg_pair_clearance(&d.segs[a], &d.segs[b], frames), Site::Segments(a, b));
                if cut == f64::NEG_INFINITY {
                    return;
                }
            }
        }
        if let Some(z0) = self.ground {
            for &s in &d.ground_segs {
                let seg = &d.segs[s];
                let za = world(frames, &seg.1)[2];
                let zb = world(frames, &seg.2)[2];
                if visit(za.min(zb) - seg.3 - z0, Site::Ground(s)) == f64::NEG_INFINITY {
                    return;
                }
            }
        }
        for k in 0..self.obstacles.len() {
            for (s, seg) in d.segs.iter().enumerate() {
                let c =
                    obstacle_contact(self, k, &world(frames, &seg.1), &world(frames, &seg.2), seg.3, false).0;
                if visit(c, Site::Obstacle(s, k)) == f64::NEG_INFINITY {
                    return;
                }
            }
        }
    }

    /// Smallest signed clearance at the given frames and which pair it is on.
    pub fn contact_at(&self, frames: &[Frame]) -> Contact {
        let (clearance, site) = self.closest_site(frames, f64::INFINITY);
        let segs = &self.derived.segs;
        let pair = match site {
            None => ClosestPair::None,
            Some(Site::Segments(a, b)) => ClosestPair::Bodies(segs[a].0, segs[b].0),
            Some(Site::Ground(s)) => ClosestPair::Ground(segs[s].0),
            Some(Site::Obstacle(s, k)) => ClosestPair::Obstacle(segs[s].0, k),
        };
        Contact { clearance, pair }
    }

    /// The smallest clearance below `below` and its pair, or `(below, None)` when no pair
    /// comes below it (`below = +inf`: the smallest of all).
    fn closest_site(&self, frames: &[Frame], below: f64) -> (f64, Option<Site>) {
        let mut best = (below, None);
        self.walk(frames, below, |c, site| {
            if c < best.0 {
                best = (c, Some(site));
            }
            best.0
        });
        best
    }

    /// The closest pair at `frames` with the witness points and normal its clearance
    /// changes along (see [`Witness`]): what a clearance gradient needs.
    pub fn witness_at(&self, frames: &[Frame]) -> Witness {
        self.witness_below(frames, f64::INFINITY)
    }

    /// [`CollisionModel::witness_at`] for a pair whose clearance is below `below`: when none
    /// is, the clearance `below` with no points and a zero normal — at the cost of the
    /// distance bounds only, as most pairs are far (a collision term with a margin needs no
    /// more).
    pub fn witness_below(&self, frames: &[Frame], below: f64) -> Witness {
        let (clearance, site) = self.closest_site(frames, below);
        let segs = &self.derived.segs;
        let ends = |s: usize| (world(frames, &segs[s].1), world(frames, &segs[s].2));
        let point = |s: usize, t: f64| Some(AxisPoint { a: segs[s].1, b: segs[s].2, t });
        let (normal, points) = match site {
            None => (Vector3::zeros(), [None, None]),
            Some(Site::Segments(i, j)) => {
                let ((a0, a1), (b0, b1)) = (ends(i), ends(j));
                let (s, t) = closest_params(&a0, &a1, &b0, &b1);
                let gap = a0.lerp(&a1, s) - b0.lerp(&b1, t);
                let n = gap.norm();
                let normal = if n > 1e-12 { gap / n } else { Vector3::zeros() };
                (normal, [point(i, s), point(j, t)])
            }
            Some(Site::Ground(s)) => {
                let (a, b) = ends(s);
                (Vector3::z(), [point(s, if a[2] <= b[2] { 0.0 } else { 1.0 }), None])
            }
            Some(Site::Obstacle(s, k)) => {
                let (a, b) = ends(s);
                match obstacle_contact(self, k, &a, &b, segs[s].3, true).1 {
                    Some((p, n)) => {
                        let ab = b - a;
                        let l2 = ab.norm_squared();
                        let t = if l2 > 0.0 { ((p - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
                        (n, [point(s, t), None])
                    }
                    None => (Vector3::zeros(), [None, None]),
                }
            }
        };
        Witness { clearance, normal, points }
    }

    /// Whether any checked pair penetrates (clearance < 0), stopping at the first.
    pub fn collides_at(&self, frames: &[Frame]) -> bool {
        let mut hit = false;
        self.walk(frames, 0.0, |c, _| {
            hit = c < 0.0;
            if hit {
                f64::NEG_INFINITY
            } else {
                0.0
            }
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
