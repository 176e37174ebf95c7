//! Segment primitives shared by the model (touching pairs at build time) and the queries:
//! frame points to world space, and parry's segment–segment distance.

use crate::kinematics::Frame;
use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Vector as PVec};
use parry3d_f64::query;
use parry3d_f64::shape::Segment;
use serde::{Deserialize, Serialize};

/// A point fixed in DH frame `frame` (0 = base, i = after link i), at `offset` in that frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramePoint {
    pub frame: usize,
    pub offset: [f64; 3],
}

impl FramePoint {
    /// The point in world space at `frames` (from [`crate::kinematics::Chain::frames`]).
    #[inline]
    pub fn at(&self, frames: &[Frame]) -> Vector3<f64> {
        world(frames, self)
    }
}

#[inline(always)]
pub(crate) fn to_p(v: &Vector3<f64>) -> PVec {
    PVec::new(v[0], v[1], v[2])
}

#[inline(always)]
pub(crate) fn world(frames: &[Frame], p: &FramePoint) -> Vector3<f64> {
    let f = &frames[p.frame];
    if p.offset == [0.0; 3] {
        f.pos
    } else {
        f.apply(&Vector3::from(p.offset))
    }
}

/// Distance between segments `a0–a1` and `b0–b1` (metres), computed by parry.
#[inline]
pub fn segment_distance(a0: &Vector3<f64>, a1: &Vector3<f64>, b0: &Vector3<f64>, b1: &Vector3<f64>) -> f64 {
    let s1 = Segment::new(to_p(a0), to_p(a1));
    let s2 = Segment::new(to_p(b0), to_p(b1));
    query::details::distance_segment_segment(&Pose::IDENTITY, &s1, &s2)
}

pub(crate) type Seg = (usize, FramePoint, FramePoint, f64);

#[inline]
pub(crate) fn seg_pair_clearance(a: &Seg, b: &Seg, frames: &[Frame]) -> f64 {
    let d = segment_distance(
        &world(frames, &a.1),
        &world(frames, &a.2),
        &world(frames, &b.1),
        &world(frames, &b.2),
    );
    d - a.3 - b.3
}
