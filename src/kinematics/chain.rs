//! The kinematic chain of a serial arm: a validated DH table with limits, base and tool, and
//! its forward kinematics and geometric Jacobian. Geometry for collisions lives a layer up
//! (`crate::collision`), and [`crate::Robot`] joins the two.

use super::dh::{DhCached, DhConvention, DhRow};
use super::Frame;
use crate::error::ensure_finite;
use crate::{Error, Result};
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Most joints a robot may have; fixes stack buffers in the hot paths.
pub const MAX_DOF: usize = 16;

/// A serial chain of revolute joints described by a DH table.
#[derive(Clone, Debug)]
pub struct Chain {
    name: String,
    convention: DhConvention,
    dh: Vec<DhRow>,
    cached: Vec<DhCached>,
    limits: Vec<[f64; 2]>,
    base: Frame,
    tool: Frame,
    reach: f64,
}

impl Chain {
    /// Builds a chain from a DH table.
    ///
    /// `limits` are `[min, max]` per joint in radians (default `[-π, π]`); `base` and `tool`
    /// default to the identity. Errors: empty table, more than [`MAX_DOF`] joints,
    /// non-finite entries, wrong limit count, `min > max`.
    pub fn new(
        name: impl Into<String>,
        convention: DhConvention,
        dh: Vec<DhRow>,
        limits: Option<Vec<[f64; 2]>>,
        base: Option<Frame>,
        tool: Option<Frame>,
    ) -> Result<Self> {
        let n = dh.len();
        if n == 0 {
            return Err(Error::shape("dh", "(n, 4) with n >= 1", "(0, 4)"));
        }
        if n > MAX_DOF {
            return Err(Error::shape("dh", format!("(n, 4) with n <= {MAX_DOF}"), format!("({n}, 4)")));
        }
        for (i, r) in dh.iter().enumerate() {
            ensure_finite(
                &format!("dh row {i} [theta_offset, d, a, alpha]"),
                &[r.theta_offset, r.d, r.a, r.alpha],
            )?;
        }
        let limits = limits.unwrap_or_else(|| vec![[-PI, PI]; n]);
        if limits.len() != n {
            return Err(Error::shape("joint_limits", format!("({n}, 2)"), format!("({}, 2)", limits.len())));
        }
        for (i, l) in limits.iter().enumerate() {
            ensure_finite(&format!("joint_limits row {i}"), l)?;
            if l[0] > l[1] {
                return Err(Error::invalid(
                    format!("joint_limits row {i}"),
                    format!("min {} > max {}", l[0], l[1]),
                ));
            }
        }
        let base = base.unwrap_or_default();
        let tool = tool.unwrap_or_default();
        let reach = dh.iter().map(|r| r.a.hypot(r.d)).sum::<f64>() + tool.pos.norm();
        let cached = dh.iter().map(DhCached::new).collect();
        Ok(Chain { name: name.into(), convention, dh, cached, limits, base, tool, reach })
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn dof(&self) -> usize {
        self.dh.len()
    }
    pub fn convention(&self) -> DhConvention {
        self.convention
    }
    pub fn dh(&self) -> &[DhRow] {
        &self.dh
    }
    pub fn limits(&self) -> &[[f64; 2]] {
        &self.limits
    }
    pub fn base(&self) -> &Frame {
        &self.base
    }
    pub fn tool(&self) -> &Frame {
        &self.tool
    }
    /// Characteristic reach (m) used to normalise targets and for GRMSE %.
    pub fn reach(&self) -> f64 {
        self.reach
    }
    /// Overrides the reach (must be finite and > 0).
    pub fn with_reach(mut self, reach: f64) -> Result<Self> {
        if !(reach.is_finite() && reach > 0.0) {
            return Err(Error::invalid("reach", format!("must be finite and > 0, got {reach}")));
        }
        self.reach = reach;
        Ok(self)
    }

    /// Checks a configuration against the joint limits; names the first joint outside.
    pub fn check_limits(&self, q: &[f64]) -> Result<()> {
        self.check_q(q)?;
        for (j, (&v, l)) in q.iter().zip(&self.limits).enumerate() {
            if v < l[0] || v > l[1] {
                return Err(Error::JointLimit { joint: j, value: v, min: l[0], max: l[1] });
            }
        }
        Ok(())
    }

    /// Checks length and finiteness of one configuration.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::shape("q", format!("({},)", self.dof()), format!("({},)", q.len())));
        }
        ensure_finite("q", q)
    }

    /// Frames of every joint: `out[0]` is the base, `out[i]` the frame after link i
    /// (`out.len() == dof + 1`). The tool is not applied. `q.len()` must equal `dof`.
    #[inline]
    pub fn frames(&self, q: &[f64], out: &mut [Frame]) {
        debug_assert_eq!(q.len(), self.dof());
        debug_assert_eq!(out.len(), self.dof() + 1);
        out[0] = self.base;
        for (i, (row, &qi)) in self.cached.iter().zip(q).enumerate() {
            out[i + 1] = out[i].mul(&row.transform(self.convention, qi));
        }
    }

    /// End-effector pose (base ∘ links ∘ tool). `q.len()` must equal `dof`.
    #[inline]
    pub fn fk(&self, q: &[f64]) -> Frame {
        debug_assert_eq!(q.len(), self.dof());
        let mut f = self.base;
        for (row, &qi) in self.cached.iter().zip(q) {
            f = f.mul(&row.transform(self.convention, qi));
        }
        f.mul(&self.tool)
    }

    /// End-effector position only (the fast path used by datasets and the solver).
    #[inline]
    pub fn position(&self, q: &[f64]) -> Vector3<f64> {
        debug_assert_eq!(q.len(), self.dof());
        let n = self.dof();
        let mut f = self.base;
        for (row, &qi) in self.cached[..n - 1].iter().zip(q) {
            f = f.mul(&row.transform(self.convention, qi));
        }
        // Last link: only its rotation is needed for the tool offset.
        let last = self.cached[n - 1].transform(self.convention, q[n - 1]);
        let tip = last.apply(&self.tool.pos);
        f.apply(&tip)
    }

    /// Geometric Jacobian in the base frame, 6×dof row-major into `out` (linear rows
    /// first), and the end-effector pose. `out.len() == 6 * dof`.
    pub fn jacobian(&self, q: &[f64], out: &mut [f64]) -> Frame {
        let n = self.dof();
        debug_assert_eq!(out.len(), 6 * n);
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        self.frames(q, &mut frames[..n + 1]);
        let ee = frames[n].mul(&self.tool);
        for j in 0..n {
            // Standard DH: joint j+1 turns about z of frame j; modified: about z of frame j+1.
            let f = match self.convention {
                DhConvention::Standard => &frames[j],
                DhConvention::Modified => &frames[j + 1],
            };
            let z = f.rot.column(2).into_owned();
            let lin = z.cross(&(ee.pos - f.pos));
            for r in 0..3 {
                out[r * n + j] = lin[r];
                out[(r + 3) * n + j] = z[r];
            }
        }
        ee
    }

    /// The linear 3×dof Jacobian and the end-effector position (cheaper than the full one).
    pub fn position_jacobian(&self, q: &[f64], out: &mut [f64]) -> Vector3<f64> {
        let n = self.dof();
        debug_assert_eq!(out.len(), 3 * n);
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        self.frames(q, &mut frames[..n + 1]);
        let p = frames[n].apply(&self.tool.pos);
        for j in 0..n {
            let f = match self.convention {
                DhConvention::Standard => &frames[j],
                DhConvention::Modified => &frames[j + 1],
            };
            let z = f.rot.column(2).into_owned();
            let lin = z.cross(&(p - f.pos));
            for r in 0..3 {
                out[r * n + j] = lin[r];
            }
        }
        p
    }

    /// Joint origins (points the link capsules run between): base origin, then each frame.
    pub fn joint_origins(&self, q: &[f64], out: &mut [Vector3<f64>]) {
        let n = self.dof();
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        self.frames(q, &mut frames[..n + 1]);
        for (o, f) in out.iter_mut().zip(&frames[..n + 1]) {
            *o = f.pos;
        }
    }

    /// Whether this robot has the kinematic structure of `paper-arm` (for analytic IK).
    pub fn is_paper_arm_structure(&self) -> bool {
        let d = &self.dh;
        self.convention == DhConvention::Standard
            && d.len() == 3
            && d[0].a == 0.0
            && (d[0].alpha - PI / 2.0).abs() < 1e-12
            && d[1].d == 0.0
            && d[1].alpha == 0.0
            && d[2].d == 0.0
            && d[2].alpha == 0.0
            && d[1].a > 0.0
            && d[2].a > 0.0
            && d.iter().all(|r| r.theta_offset == 0.0)
            && self.base == Frame::identity()
            && self.tool == Frame::identity()
    }
}

/// Wraps an angle into `[-π, π]`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI && a > 0.0 {
        PI
    } else {
        w
    }
}
