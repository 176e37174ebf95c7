//! The kinematic chain of a serial arm: a validated DH table with limits, base and tool, and
//! its forward kinematics and geometric Jacobian. Geometry for collisions lives a layer up
//! (`crate::collision`), and [`crate::Robot`] joins the two.

use super::dh::{DhCached, DhConvention, DhRow};
use super::Frame;
use crate::error::ensure_finite;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Most joints a robot may have; fixes stack buffers in the hot paths.
pub const MAX_DOF: usize = 16;

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointType {
    /// Rotation (rad) within limits.
    Revolute,
    /// Rotation (rad) without limits: values wrap; the search box is [-π, π].
    Continuous,
    /// Translation (m) within limits.
    Prismatic,
}

impl JointType {
    /// Whether the joint value is an angle (revolute or continuous).
    pub fn is_angle(self) -> bool {
        self != JointType::Prismatic
    }
}

/// One movable joint of a general chain: a fixed origin transform (from the previous joint's
/// frame; URDF `xyz` + `rpy` with fixed joints folded in), then a motion about or along the
/// unit `axis` of the joint frame. The joint's child frame is the frame after the motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDef {
    pub name: String,
    /// Name of the joint's child frame (URDF: the child link; empty = `link<i>`).
    #[serde(default)]
    pub link: String,
    pub kind: JointType,
    /// Row-major 4×4 origin transform.
    pub origin: Vec<f64>,
    pub axis: [f64; 3],
    /// `[min, max]` (rad or m); ignored for continuous joints (the box is [-π, π]).
    pub limits: [f64; 2],
}

/// The joint transform of the hot loop: DH rows in their closed form (exact, as published),
/// axis joints as origin ∘ motion.
#[derive(Clone, Copy, Debug)]
enum Link {
    Dh(DhConvention, DhCached),
    Revolute { origin: Frame, axis: Vector3<f64> },
    Prismatic { origin: Frame, axis: Vector3<f64> },
}

impl Link {
    #[inline(always)]
    fn transform(&self, q: f64) -> Frame {
        match self {
            Link::Dh(conv, row) => row.transform(*conv, q),
            Link::Revolute { origin, axis } => {
                Frame { rot: origin.rot * axis_rotation(axis, q), pos: origin.pos }
            }
            Link::Prismatic { origin, axis } => {
                Frame { rot: origin.rot, pos: origin.rot * (axis * q) + origin.pos }
            }
        }
    }

    /// The joint axis in world coordinates and a point on it, from the frames before
    /// (`prev`) and after (`next`) this joint.
    #[inline(always)]
    fn world_axis(&self, prev: &Frame, next: &Frame) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            // Standard DH: the joint turns about z of the frame before it.
            Link::Dh(DhConvention::Standard, _) => (prev.rot.column(2).into_owned(), prev.pos),
            // Modified DH: about z of its own frame.
            Link::Dh(DhConvention::Modified, _) => (next.rot.column(2).into_owned(), next.pos),
            Link::Revolute { axis, .. } | Link::Prismatic { axis, .. } => (next.rot * axis, next.pos),
        }
    }
}

/// Rotation by `q` about the unit `axis` (Rodrigues).
#[inline(always)]
fn axis_rotation(axis: &Vector3<f64>, q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    let t = 1.0 - c;
    let (x, y, z) = (axis[0], axis[1], axis[2]);
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

/// How a chain was described (kept so it can be written back exactly).
#[derive(Clone, Debug, PartialEq)]
enum Description {
    Dh(DhConvention, Vec<DhRow>),
    Joints(Vec<JointDef>),
}

/// A serial chain of joints: a DH table (standard or modified) or general joints (origin +
/// axis, e.g. from a URDF), with limits, base and tool transforms.
#[derive(Clone, Debug)]
pub struct Chain {
    name: String,
    description: Description,
    links: Vec<Link>,
    joint_names: Vec<String>,
    link_names: Vec<String>,
    joint_types: Vec<JointType>,
    limits: Vec<[f64; 2]>,
    base: Frame,
    tool: Frame,
    reach: f64,
    /// Σ link offsets + tool offset (+ prismatic travel): no configuration puts the tool
    /// further than this from the base origin (unlike `reach`, never overridden).
    bound: f64,
}

fn check_limits_table(limits: &[[f64; 2]], n: usize) -> Result<()> {
    if limits.len() != n {
        return Err(Error::shape("joint_limits", format!("({n}, 2)"), format!("({}, 2)", limits.len())));
    }
    for (i, l) in limits.iter().enumerate() {
        crate::limits::check_coords(&format!("joint_limits row {i}"), l)?;
        if l[0] > l[1] {
            return Err(Error::invalid(
                format!("joint_limits row {i}"),
                format!("min {} > max {}", l[0], l[1]),
            ));
        }
    }
    Ok(())
}

/// Base and tool offsets within the accepted range, and a positive finite reach.
/// Smallest reach (m): targets are divided by it, and a subnormal reach (fuzz find: 5e-324 in
/// a model file's robot metadata) overflowed the generator's input to NaN predictions.
pub const MIN_REACH: f64 = 1e-6;

fn check_extent(base: &Frame, tool: &Frame, reach: f64) -> Result<()> {
    crate::limits::check_coords("base translation", base.pos.as_slice())?;
    crate::limits::check_coords("tool translation", tool.pos.as_slice())?;
    if !(reach.is_finite() && reach >= MIN_REACH) {
        return Err(Error::invalid(
            "reach",
            format!(
                "the chain's reach must be finite and >= {MIN_REACH:e} m, got {reach} (all links of zero length?)"
            ),
        ));
    }
    Ok(())
}

fn check_dof(n: usize, what: &str) -> Result<()> {
    if n == 0 {
        return Err(Error::shape(what, "n >= 1 joints", "0 joints"));
    }
    if n > MAX_DOF {
        return Err(Error::shape(what, format!("n <= {MAX_DOF} joints"), format!("{n} joints")));
    }
    Ok(())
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
            crate::limits::check_coords(
                &format!("dh row {i} [theta_offset, d, a, alpha]"),
                &[r.theta_offset, r.d, r.a, r.alpha],
            )?;
        }
        let limits = limits.unwrap_or_else(|| vec![[-PI, PI]; n]);
        check_limits_table(&limits, n)?;
        let base = base.unwrap_or_default();
        let tool = tool.unwrap_or_default();
        let reach = dh.iter().map(|r| r.a.hypot(r.d)).sum::<f64>() + tool.pos.norm();
        check_extent(&base, &tool, reach)?;
        let links = dh.iter().map(|r| Link::Dh(convention, DhCached::new(r))).collect();
        Ok(Chain {
            name: name.into(),
            description: Description::Dh(convention, dh),
            links,
            joint_names: (1..=n).map(|i| format!("joint{i}")).collect(),
            link_names: (0..=n)
                .map(|i| if i == 0 { "base".to_string() } else { format!("link{i}") })
                .collect(),
            joint_types: vec![JointType::Revolute; n],
            limits,
            base,
            tool,
            reach,
            bound: reach,
        })
    }

    /// Builds a general chain from joints (origin transform + motion axis each), e.g. a URDF
    /// path with its fixed joints folded into the next origin (or the tool). Errors: no or too
    /// many joints, a non-rigid origin, a zero or non-finite axis, bad limits.
    pub fn from_joints(
        name: impl Into<String>,
        base_link: impl Into<String>,
        joints: Vec<JointDef>,
        base: Option<Frame>,
        tool: Option<Frame>,
    ) -> Result<Self> {
        check_dof(joints.len(), "joints")?;
        let mut links = Vec::with_capacity(joints.len());
        let mut limits = Vec::with_capacity(joints.len());
        let tool = tool.unwrap_or_default();
        let mut reach = tool.pos.norm();
        for j in &joints {
            let what = format!("joint {:?}", j.name);
            let origin = Frame::from_row_major(&format!("{what} origin"), &j.origin)?;
            crate::limits::check_coords(&format!("{what} origin"), origin.pos.as_slice())?;
            ensure_finite(&format!("{what} axis"), &j.axis)?;
            let axis = Vector3::from(j.axis);
            let norm = axis.norm();
            if norm.is_nan() || norm <= 1e-12 {
                return Err(Error::invalid(format!("{what} axis"), "must not be zero"));
            }
            let axis = axis / norm;
            reach += origin.pos.norm();
            let l = if j.kind == JointType::Continuous { [-PI, PI] } else { j.limits };
            if j.kind == JointType::Prismatic {
                reach += l[0].abs().max(l[1].abs());
            }
            limits.push(l);
            links.push(match j.kind {
                JointType::Prismatic => Link::Prismatic { origin, axis },
                _ => Link::Revolute { origin, axis },
            });
        }
        check_limits_table(&limits, joints.len())?;
        let base = base.unwrap_or_default();
        check_extent(&base, &tool, reach)?;
        Ok(Chain {
            name: name.into(),
            joint_names: joints.iter().map(|j| j.name.clone()).collect(),
            link_names: std::iter::once(base_link.into())
                .chain(joints.iter().enumerate().map(|(i, j)| {
                    if j.link.is_empty() {
                        format!("link{}", i + 1)
                    } else {
                        j.link.clone()
                    }
                }))
                .collect(),
            joint_types: joints.iter().map(|j| j.kind).collect(),
            description: Description::Joints(joints),
            links,
            limits,
            base,
            tool,
            reach,
            bound: reach,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn dof(&self) -> usize {
        self.links.len()
    }
    /// The DH convention of a chain built from a DH table (`None` for general joints).
    pub fn convention(&self) -> Option<DhConvention> {
        match &self.description {
            Description::Dh(c, _) => Some(*c),
            Description::Joints(_) => None,
        }
    }
    /// The DH table (empty for a chain of general joints).
    pub fn dh(&self) -> &[DhRow] {
        match &self.description {
            Description::Dh(_, rows) => rows,
            Description::Joints(_) => &[],
        }
    }
    /// The general joints (empty for a DH chain).
    pub fn joints(&self) -> &[JointDef] {
        match &self.description {
            Description::Dh(..) => &[],
            Description::Joints(j) => j,
        }
    }
    /// Joint names (`joint1`… for DH tables, the file's names for URDF chains).
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }
    /// Names of the frames `frames()` returns: the base link, then each joint's child link
    /// (`base`, `link1`… for DH tables).
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }
    /// Joint types (all revolute for DH tables).
    pub fn joint_types(&self) -> &[JointType] {
        &self.joint_types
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
    /// An upper bound on the tool's distance from the base origin over all configurations.
    pub fn reach_bound(&self) -> f64 {
        self.bound
    }

    /// Whether `x` (world frame) is certainly out of reach: further from the base origin than
    /// [`Self::reach_bound`] (with a margin for rounding).
    pub fn beyond_reach(&self, x: &Vector3<f64>) -> bool {
        (x - self.base.pos).norm() > self.bound * (1.0 + 1e-9) + 1e-12
    }

    /// Overrides the reach (must be finite and ≥ [`MIN_REACH`]).
    pub fn with_reach(mut self, reach: f64) -> Result<Self> {
        if !(reach.is_finite() && reach >= MIN_REACH) {
            return Err(Error::invalid(
                "reach",
                format!("must be finite and >= {MIN_REACH:e} m, got {reach}"),
            ));
        }
        self.reach = reach;
        Ok(self)
    }

    /// Checks a configuration against the joint limits; names the first joint outside.
    pub fn check_limits(&self, q: &[f64]) -> Result<()> {
        self.check_q(q)?;
        for (j, (&v, l)) in q.iter().zip(&self.limits).enumerate() {
            if self.joint_types[j] != JointType::Continuous && (v < l[0] || v > l[1]) {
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
        for (i, (link, &qi)) in self.links.iter().zip(q).enumerate() {
            out[i + 1] = out[i].mul(&link.transform(qi));
        }
    }

    /// End-effector pose (base ∘ links ∘ tool). `q.len()` must equal `dof`.
    #[inline]
    pub fn fk(&self, q: &[f64]) -> Frame {
        debug_assert_eq!(q.len(), self.dof());
        let mut f = self.base;
        for (link, &qi) in self.links.iter().zip(q) {
            f = f.mul(&link.transform(qi));
        }
        f.mul(&self.tool)
    }

    /// End-effector position only (the fast path used by datasets and the solver).
    #[inline]
    pub fn position(&self, q: &[f64]) -> Vector3<f64> {
        debug_assert_eq!(q.len(), self.dof());
        let n = self.dof();
        let mut f = self.base;
        for (link, &qi) in self.links[..n - 1].iter().zip(q) {
            f = f.mul(&link.transform(qi));
        }
        // Last link: only its rotation is needed for the tool offset.
        let last = self.links[n - 1].transform(q[n - 1]);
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
            let (z, p) = self.links[j].world_axis(&frames[j], &frames[j + 1]);
            // Revolute: v = z × (ee − p), ω = z; prismatic: v = z, ω = 0.
            let (lin, ang) = if self.joint_types[j] == JointType::Prismatic {
                (z, Vector3::zeros())
            } else {
                (z.cross(&(ee.pos - p)), z)
            };
            for r in 0..3 {
                out[r * n + j] = lin[r];
                out[(r + 3) * n + j] = ang[r];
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
            let (z, o) = self.links[j].world_axis(&frames[j], &frames[j + 1]);
            let lin = if self.joint_types[j] == JointType::Prismatic { z } else { z.cross(&(p - o)) };
            for r in 0..3 {
                out[r * n + j] = lin[r];
            }
        }
        p
    }

    /// World axis (unit) and a point on it of joint `j` at `frames` (from [`Chain::frames`]),
    /// and whether the joint is prismatic: joint `j` moves frames `j + 1 ..`.
    pub fn joint_axis(&self, j: usize, frames: &[Frame]) -> (Vector3<f64>, Vector3<f64>, bool) {
        let (z, o) = self.links[j].world_axis(&frames[j], &frames[j + 1]);
        (z, o, self.joint_types[j] == JointType::Prismatic)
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
        let d = self.dh();
        self.convention() == Some(DhConvention::Standard)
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
