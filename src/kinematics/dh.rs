//! Denavit–Hartenberg tables in both conventions.

use super::Frame;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

crate::error::named_enum! {
    /// Which DH convention a table uses.
    pub enum DhConvention("convention") {
        /// Classic (distal) DH: `Rz(θ)·Tz(d)·Tx(a)·Rx(α)`; joint i turns about z of frame i−1.
        Standard = "standard",
        /// Modified (proximal, Craig) DH: `Tx(a)·Rx(α)·Rz(θ)·Tz(d)`; joint i turns about z of frame i.
        Modified = "modified",
    }
}

/// One row of a DH table (revolute joint): `θ = q + theta_offset`; metres and radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    pub theta_offset: f64,
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
}

/// A DH row with cos/sin of α cached, for the FK hot loop.
#[derive(Clone, Copy, Debug)]
pub(crate) struct DhCached {
    pub theta_offset: f64,
    pub d: f64,
    pub a: f64,
    pub ca: f64,
    pub sa: f64,
}

impl DhCached {
    pub fn new(r: &DhRow) -> Self {
        let (sa, ca) = r.alpha.sin_cos();
        // Snap exact multiples of π/2 so that α = 90° gives cos α = 0, not 6e-17.
        let snap = |v: f64| if v.abs() < 1e-15 { 0.0 } else { v };
        DhCached { theta_offset: r.theta_offset, d: r.d, a: r.a, ca: snap(ca), sa: snap(sa) }
    }

    /// The link transform for joint value `q`.
    #[inline(always)]
    pub fn transform(&self, conv: DhConvention, q: f64) -> Frame {
        let (st, ct) = (q + self.theta_offset).sin_cos();
        let (ca, sa) = (self.ca, self.sa);
        match conv {
            DhConvention::Standard => Frame {
                rot: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
                pos: Vector3::new(self.a * ct, self.a * st, self.d),
            },
            DhConvention::Modified => Frame {
                rot: Matrix3::new(ct, -st, 0.0, st * ca, ct * ca, -sa, st * sa, ct * sa, ca),
                pos: Vector3::new(self.a, -sa * self.d, ca * self.d),
            },
        }
    }
}
