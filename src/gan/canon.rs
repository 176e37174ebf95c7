//! The generator's canonical frames: two exact symmetries of IK that a network need not learn.
//!
//! - **Yaw** (`canonical_yaw`): joint 1 turns the whole arm about the base z axis, so
//!   q solves T ⇔ q + φ·e₁ solves Rz(φ)·T. The target is turned by −φ (its azimuth) into the
//!   half-plane y = 0, and joint 1's output pair is turned back by φ.
//! - **Roll** (`canonical_roll`, pose targets): the last joint turns the hand about a fixed
//!   axis of the hand's frame, so q solves T ⇔ q + β·eₙ solves T·S(β), S(β) the turn by β
//!   about that axis. The target's rotation is turned by −β about it onto a reference that
//!   depends only on where the axis points (a = R·u), and joint n's output pair is turned back
//!   by β. The reference is the smallest rotation taking the straight-down direction −z to a
//!   (after a fixed R₀ taking u to −z): one direction (a = +z, the axis pointing straight up)
//!   is singular — a tangent field on the sphere must vanish somewhere — and there the
//!   canonical target jumps; each canonical target is still exact.
//!
//! Both turns compose (the yaw acts on the left of T, the roll on the right): the roll's
//! reference is taken after the yaw turn, and with the roll the azimuth is that of a point on
//! the last joint's axis (which the roll leaves in place), so that the canonical target is the
//! same for every target the two turns relate. Everything outside the generator — losses, limits,
//! the discriminator, the solver — sees the robot's own frame.

use super::config::{TrainConfig, LEAD_FEATURES, WRIST_FEATURES};
use crate::kinematics::Frame;
use crate::nn::Float;
use crate::robot::Robot;
use crate::{Error, Result};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// Unit (cos, sin) pairs of joint angles, the generator's output and the discriminator's input.
#[inline]
pub fn encode_q(q: &[f64], out: &mut [Float]) {
    for (j, &v) in q.iter().enumerate() {
        let (s, c) = v.sin_cos();
        out[2 * j] = c as Float;
        out[2 * j + 1] = s as Float;
    }
}

/// The angles a generator row is turned by: joint 1 by `yaw`, the last joint by `roll`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Turn {
    pub yaw: f64,
    pub roll: f64,
}

impl Turn {
    /// The turn by `sign` times these angles (−1: a gradient going back).
    pub fn scaled(self, sign: f64) -> Turn {
        Turn { yaw: sign * self.yaw, roll: sign * self.roll }
    }
}

/// The last joint's axis in the hand's frame: FK(q + β·eₙ) = FK(q)·S(β), S(β) the rotation
/// by β about the line through `p` along `u`.
#[derive(Clone, Debug)]
pub(crate) struct RollAxis {
    u: Vector3<f64>,
    p: Vector3<f64>,
    /// A fixed rotation with r0·u = −z: the reference of a hand whose axis points down.
    r0: Matrix3<f64>,
    /// A unit vector normal to `u` (the roll angle is measured on it).
    v: Vector3<f64>,
}

/// The two points of `wrist_input`: `shoulder` in the base's (world) frame, `local` (the
/// wrist) in the hand's frame.
#[derive(Clone, Debug)]
struct Wrist {
    shoulder: Vector3<f64>,
    local: Vector3<f64>,
}

/// The point the lead stage of a two-stage generator (`TrainConfig::lead_hidden`) places:
/// the point of the second-to-last joint's axis nearest the axis of the joint before it (the
/// Panda's O6, where joints 5 and 6 meet). It is fixed in the last joint's parent link, so in
/// the hand's frame it turns with the last joint alone: once the lead network has given the
/// last joint's angle, where the point lies follows from the target exactly, and the main
/// network solves the other joints for it.
#[derive(Clone, Debug, PartialEq)]
pub struct LeadPoint {
    /// 1 / reach: the generator's position scale.
    scale: f64,
    /// The shoulder (as `wrist_input`'s) in the base's frame.
    shoulder: Vector3<f64>,
    /// The point in the hand's frame at last joint angle 0.
    x0: Vector3<f64>,
    /// The last joint's axis in the hand's frame (through `p` along `u`).
    u: Vector3<f64>,
    p: Vector3<f64>,
}

impl LeadPoint {
    /// The point of `robot`, or `None` when its first two or last three joints are not
    /// revolute, its last joint does not turn the hand about a fixed axis ([`RollAxis`]) or
    /// the point moves in the parent link (checked at the probe configurations, to 1e-9).
    pub(crate) fn of(robot: &Robot) -> Option<LeadPoint> {
        let n = robot.dof();
        let types = robot.joint_types();
        if n < 4 || ![0, 1, n - 3, n - 2, n - 1].iter().all(|&j| types[j].is_angle()) {
            return None;
        }
        let roll = RollAxis::of(robot)?;
        let (u, p) = (roll.u, roll.p);
        let points = |q: &[f64]| {
            let (shoulder, x) = shoulder_and_point(robot, q, n - 2, n - 3);
            // Back to last joint angle 0: x(θ) = R(u, −θ)(x(0) − p) + p.
            let r = Rotation3::from_axis_angle(&Unit::new_unchecked(u), q[n - 1]);
            (shoulder, r * (x - p) + p)
        };
        let qs = probe_configs(robot);
        let (shoulder, x0) = points(&qs[0]);
        let same = qs[1..].iter().all(|q| {
            let (s, x) = points(q);
            (s - shoulder).norm() < 1e-9 && (x - x0).norm() < 1e-9
        });
        same.then_some(LeadPoint { scale: 1.0 / robot.reach(), shoulder, x0, u, p })
    }

    /// Writes the [`LEAD_FEATURES`] inputs into `out`: `row` is a generator input row (its
    /// first 9 entries the scaled position and the first two rotation columns of the target,
    /// in the canonical frame) and `pair` the lead network's (cos, sin) of the last joint
    /// (in the same frame).
    pub(crate) fn features(&self, row: &[Float], pair: &[Float], out: &mut [Float]) {
        let (co, si) = (f64::from(pair[0]), f64::from(pair[1]));
        let mut c = [0.0f64; 9];
        for (v, x) in c.iter_mut().zip(row) {
            *v = f64::from(*x);
        }
        for v in &mut c[..3] {
            *v /= self.scale;
        }
        let f = cond_frame(&c);
        let norm = co.hypot(si).max(1e-9);
        let (co, si) = (co / norm, si / norm);
        // R(u, −θ) applied to v: Rodrigues with sin −θ.
        let turn =
            |v: Vector3<f64>, s: f64| v * co + self.u.cross(&v) * s + self.u * (self.u.dot(&v) * (1.0 - co));
        let local = turn(self.x0 - self.p, -si) + self.p;
        let d = f.pos + f.rot * local - self.shoulder;
        let len = d.norm();
        // The direction in the parent link's frame: the hand's turned back by R(u, θ).
        let h = turn(f.rot.transpose() * d / len.max(1e-9), si);
        // The parent link's frame: the hand's rotation times R(u, −θ).
        let [c0, c1] = [Vector3::x(), Vector3::y()].map(|e| f.rot * turn(e, -si));
        let k = self.scale;
        let vals: [f64; LEAD_FEATURES] =
            [co, si, d.x * k, d.y * k, d.z * k, len * k, h.x, h.y, h.z, c0.x, c0.y, c0.z, c1.x, c1.y, c1.z];
        for (o, v) in out[..LEAD_FEATURES].iter_mut().zip(vals) {
            *o = v as Float;
        }
    }
}

/// What a model's generator input is turned by, derived from its config and robot.
#[derive(Clone, Debug, Default)]
pub(crate) struct Canon {
    yaw: bool,
    azimuth_input: bool,
    roll: Option<RollAxis>,
    roll_input: bool,
    wrist: Option<Wrist>,
    /// First joints `k` of the triples whose Euler flip leaves the FK unchanged ([`euler_flips`]).
    flips: Vec<usize>,
}

/// The point of line (`o`, `z`) nearest line (`o2`, `z2`) (unit directions); `o` itself when
/// the lines are parallel.
fn nearest_on(o: &Vector3<f64>, z: &Vector3<f64>, o2: &Vector3<f64>, z2: &Vector3<f64>) -> Vector3<f64> {
    let b = z.dot(z2);
    let den = 1.0 - b * b;
    if den < 1e-12 {
        return *o;
    }
    let w = o - o2;
    let (d, e) = (z.dot(&w), z2.dot(&w));
    o + z * ((b * e - d) / den)
}

impl Wrist {
    /// The shoulder and wrist points of `robot` (at the first probe configuration; they do not
    /// depend on it — checked at the others, to 1e-9), or `None` when one of the first two or
    /// last two joints is not revolute or the points move.
    fn of(robot: &Robot) -> Option<Wrist> {
        let n = robot.dof();
        let types = robot.joint_types();
        if n < 3 || ![0, 1, n - 2, n - 1].iter().all(|&j| types[j].is_angle()) {
            return None;
        }
        let points = |q: &[f64]| shoulder_and_point(robot, q, n - 1, n - 2);
        let qs = probe_configs(robot);
        let (shoulder, local) = points(&qs[0]);
        let same = qs[1..].iter().all(|q| {
            let (s, l) = points(q);
            (s - shoulder).norm() < 1e-9 && (l - local).norm() < 1e-9
        });
        same.then_some(Wrist { shoulder, local })
    }
}

/// At configuration `q` of `robot`: the shoulder (the point of joint 1's axis nearest joint
/// 2's, in the base's frame) and the point of joint `j`'s axis nearest joint `k`'s, in the
/// hand's frame (0-based joints).
fn shoulder_and_point(robot: &Robot, q: &[f64], j: usize, k: usize) -> (Vector3<f64>, Vector3<f64>) {
    let mut frames = vec![Frame::identity(); robot.dof() + 1];
    robot.chain().frames(q, &mut frames);
    let axis = |j: usize| {
        let (z, o, _) = robot.chain().joint_axis(j, &frames);
        (o, z)
    };
    let ((o0, z0), (o1, z1)) = (axis(0), axis(1));
    let ((oj, zj), (ok, zk)) = (axis(j), axis(k));
    let hand = robot.fk(q);
    (nearest_on(&o0, &z0, &o1, &z1), hand.rot.transpose() * (nearest_on(&oj, &zj, &ok, &zk) - hand.pos))
}

/// The smallest rotation taking unit `a` to unit `b`; for opposite vectors the half-turn
/// about a fixed normal of `a`.
fn swing(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    let (w, c) = (a.cross(b), a.dot(b));
    if 1.0 + c < 1e-12 {
        let k = normal_of(a);
        return 2.0 * k * k.transpose() - Matrix3::identity();
    }
    let k = w.cross_matrix();
    Matrix3::identity() + k + k * k / (1.0 + c)
}

/// The pose a pose conditioning vector encodes: position, then the rotation's first two
/// columns (the third is their cross product, whether or not the vector carries it).
pub(crate) fn cond_frame(c: &[f64]) -> Frame {
    let (c1, c2) = (Vector3::new(c[3], c[4], c[5]), Vector3::new(c[6], c[7], c[8]));
    Frame { rot: Matrix3::from_columns(&[c1, c2, c1.cross(&c2)]), pos: Vector3::new(c[0], c[1], c[2]) }
}

/// A fixed unit vector normal to unit `u`.
fn normal_of(u: &Vector3<f64>) -> Vector3<f64> {
    let t = u.cross(&Vector3::x());
    if t.norm() > 0.5 {
        t.normalize()
    } else {
        u.cross(&Vector3::y()).normalize()
    }
}

impl RollAxis {
    /// The last joint's axis of `robot`, or `None` when the last joint is not revolute or does
    /// not turn the hand about one fixed axis of the hand's frame (checked on the FK at a few
    /// configurations, to 1e-9).
    fn of(robot: &Robot) -> Option<RollAxis> {
        let n = robot.dof();
        if n < 2 || !robot.joint_types().last().is_some_and(|t| t.is_angle()) {
            return None;
        }
        let qs = probe_configs(robot);
        let turned = |q: &[f64], b: f64| {
            let mut q2 = q.to_vec();
            q2[n - 1] += b;
            robot.fk(&q2)
        };
        let (a, b) = (robot.fk(&qs[0]), turned(&qs[0], std::f64::consts::FRAC_PI_2));
        let rs = a.rot.transpose() * b.rot;
        let ts = a.rot.transpose() * (b.pos - a.pos);
        let skew = (rs - rs.transpose()) * 0.5;
        let u = Vector3::new(skew[(2, 1)], skew[(0, 2)], skew[(1, 0)]);
        if (u.norm() - 1.0).abs() > 1e-6 || ts.dot(&u).abs() > 1e-9 {
            return None;
        }
        let u = u.normalize();
        // (I − Rot(u, π/2)) p = ts for p ⊥ u: p = (ts + u × ts) / 2.
        let p = (ts + u.cross(&ts)) * 0.5;
        // An axis through the hand's origin (rounding aside): no translation in S.
        let p = if p.norm() < 1e-12 { Vector3::zeros() } else { p };
        let axis = RollAxis { u, p, r0: swing(&u, &-Vector3::z()), v: normal_of(&u) };
        let ok = qs.iter().all(|q| {
            let (f, g, beta) = (robot.fk(q), turned(q, 0.7), 0.7);
            let (rot, t) = axis.s(beta);
            (f.rot * rot - g.rot).norm() < 1e-9 && (f.pos + f.rot * t - g.pos).norm() < 1e-9
        });
        ok.then_some(axis)
    }

    /// S(β): its rotation and translation in the hand's frame.
    fn s(&self, beta: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let r = *Rotation3::from_axis_angle(&Unit::new_unchecked(self.u), beta).matrix();
        (r, self.p - r * self.p)
    }

    /// The roll β of a hand rotation `rot`: `rot` = reference(rot·u)·Rot(u, β).
    fn roll_of(&self, rot: &Matrix3<f64>) -> f64 {
        let a = rot * self.u;
        let reference = swing(&-Vector3::z(), &a.normalize()) * self.r0;
        let w = reference.transpose() * rot * self.v;
        self.u.dot(&self.v.cross(&w)).atan2(self.v.dot(&w))
    }
}

/// The first joints `k` of the revolute triples (k, k + 1, k + 2) of `robot` whose Euler
/// flip (q_k + π, −q_{k+1}, q_{k+2} + π) leaves the hand's pose unchanged: three axes that meet
/// in a point, the middle one normal to the others (the Panda's shoulder, joints 1–3, where
/// joint 1 and 2 meet on joint 3's axis; a spherical wrist). Checked on the FK at the probe
/// configurations, to 1e-9 m / rad: a URDF whose angles are rounded (an rpy of 1.5708 for
/// π/2) gets none. The hand's pose is the same; the links between the flipped joints turn
/// (the Panda's links 1–2), so a flipped sample's collisions are its own, checked as any.
pub(crate) fn euler_flips(robot: &Robot) -> Vec<usize> {
    let (n, types) = (robot.dof(), robot.joint_types());
    let qs = probe_configs(robot);
    (0..n.saturating_sub(2))
        .filter(|&k| types[k..k + 3].iter().all(|t| t.is_angle()))
        .filter(|&k| {
            qs.iter().all(|q| {
                let mut f = q.clone();
                flip(&mut f[k..k + 3]);
                let (a, b) = (robot.fk(q), robot.fk(&f));
                (a.pos - b.pos).norm() < 1e-9 && (a.rot - b.rot).norm() < 1e-9
            })
        })
        .collect()
}

/// The Euler flip of a triple of angles, in place: (a + π, −b, c + π), a + π and c + π
/// wrapped into (−π, π].
#[inline]
pub(crate) fn flip(t: &mut [f64]) {
    use std::f64::consts::PI;
    t[0] = crate::kinematics::wrap_angle(t[0] + PI);
    t[1] = -t[1];
    t[2] = crate::kinematics::wrap_angle(t[2] + PI);
}

/// Three spread configurations inside the limits (the symmetry checks' probes).
fn probe_configs(robot: &Robot) -> Vec<Vec<f64>> {
    [0.2, 0.5, 0.8]
        .iter()
        .map(|&u| {
            robot
                .limits()
                .iter()
                .enumerate()
                .map(|(j, l)| {
                    let (lo, hi) = (l[0].max(-3.0), l[1].min(3.0));
                    lo + (hi - lo) * ((u + 0.13 * j as f64) % 1.0)
                })
                .collect()
        })
        .collect()
}

/// Whether joint 1 turns the whole arm about the base z axis: FK(q + α·e₁) = Rz(α)·FK(q) at
/// a few configurations (to 1e-9 m / rad).
fn yaw_symmetric(robot: &Robot) -> bool {
    robot.joint_types().first().is_some_and(|t| t.is_angle())
        && probe_configs(robot).iter().all(|q| {
            let (a, alpha) = (robot.fk(q), 0.7);
            let mut q2 = q.clone();
            q2[0] += alpha;
            let b = robot.fk(&q2);
            let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), alpha);
            (rz * a.pos - b.pos).norm() < 1e-9 && (rz.matrix() * a.rot - b.rot).norm() < 1e-9
        })
}

impl Canon {
    /// The turns `cfg` asks for on `robot`; a `ConfigError` naming `canonical_yaw` or
    /// `canonical_roll` when the robot lacks that symmetry.
    pub fn new(robot: &Robot, cfg: &TrainConfig) -> Result<Canon> {
        if cfg.canonical_yaw && !yaw_symmetric(robot) {
            return Err(Error::Config {
                key: "canonical_yaw".into(),
                reason: format!(
                    "needs joint 1 of robot {:?} to be revolute about the base z axis through the \
                     origin (FK(q + a*e1) = Rz(a)*FK(q)); it is not",
                    robot.name()
                ),
            });
        }
        let roll = if cfg.canonical_roll {
            Some(RollAxis::of(robot).ok_or_else(|| Error::Config {
                key: "canonical_roll".into(),
                reason: format!(
                    "needs the last joint of robot {:?} to be revolute about one fixed axis of the \
                     hand's frame (FK(q + b*en) = FK(q)*S(b)); it is not",
                    robot.name()
                ),
            })?)
        } else {
            None
        };
        let wrist = if cfg.wrist_input {
            Some(Wrist::of(robot).ok_or_else(|| Error::Config {
                key: "wrist_input".into(),
                reason: format!(
                    "needs the first two and the last two joints of robot {:?} to be revolute, \
                     with a shoulder and a wrist point that do not move; they are not",
                    robot.name()
                ),
            })?)
        } else {
            None
        };
        Ok(Canon {
            yaw: cfg.canonical_yaw,
            azimuth_input: cfg.azimuth_input,
            roll,
            roll_input: cfg.roll_input,
            wrist,
            flips: euler_flips(robot),
        })
    }

    /// The Euler-flip triples of the robot ([`euler_flips`]) that decoding may take.
    pub fn flips(&self) -> &[usize] {
        &self.flips
    }

    /// Whether the input is turned or extended at all.
    pub fn active(&self) -> bool {
        self.yaw || self.roll.is_some() || self.wrist.is_some()
    }

    /// Writes the canonical conditioning vector of `x` (position, then rotation columns) into
    /// `t[..x.len()]` and returns the turn that takes the generator's output back.
    pub fn canonical(&self, x: &[f64], t: &mut [f64; 12]) -> Turn {
        let c = x.len();
        t[..c].copy_from_slice(x);
        let mut turn = Turn::default();
        // The azimuth of a point the roll leaves in place: the target's position, or with the
        // roll a point of the last joint's axis (the same when the axis passes through it), so
        // that turning the hand about that axis leaves φ and the canonical target alone.
        let (ax, ay) = match &self.roll {
            Some(r) if self.yaw && r.p != Vector3::zeros() => {
                let f = cond_frame(x);
                let a = f.pos + f.rot * r.p;
                (a[0], a[1])
            }
            _ => (x[0], x[1]),
        };
        if self.yaw && (ax != 0.0 || ay != 0.0) {
            turn.yaw = ay.atan2(ax);
            let (s, co) = turn.yaw.sin_cos();
            for k in (0..c).step_by(3) {
                t[k] = co * x[k] + s * x[k + 1];
                t[k + 1] = co * x[k + 1] - s * x[k];
            }
        }
        if let Some(ax) = &self.roll {
            let rot = cond_frame(&t[..c]).rot;
            turn.roll = ax.roll_of(&rot);
            let (sr, tr) = ax.s(-turn.roll);
            let (rc, pc) = (rot * sr, Vector3::new(t[0], t[1], t[2]) + rot * tr);
            t[..3].copy_from_slice(pc.as_slice());
            for k in 3..c {
                t[k] = rc[((k - 3) % 3, (k - 3) / 3)];
            }
        }
        turn
    }

    /// The turn of `x` alone ([`Canon::canonical`] without the vector).
    #[cfg(test)]
    pub fn turn(&self, x: &[f64]) -> Turn {
        if !self.active() {
            return Turn::default();
        }
        self.canonical(x, &mut [0.0; 12])
    }

    /// Writes the (cos, sin) inputs of `turn` that the config asks for into `row`, then with
    /// `wrist_input` the shoulder-to-wrist vector of the canonical conditioning vector `t`
    /// (scaled by `scale`, as the position), its length (scaled) and its direction in the
    /// hand's frame; returns how many.
    pub fn write_extra(&self, turn: Turn, t: &[f64], scale: f64, row: &mut [Float]) -> usize {
        let mut k = 0;
        for (on, a) in
            [(self.yaw && self.azimuth_input, turn.yaw), (self.roll.is_some() && self.roll_input, turn.roll)]
        {
            if on {
                let (s, c) = a.sin_cos();
                row[k] = c as Float;
                row[k + 1] = s as Float;
                k += 2;
            }
        }
        if let Some(w) = &self.wrist {
            let f = cond_frame(t);
            let d = f.pos + f.rot * w.local - w.shoulder;
            for (v, x) in row[k..k + 3].iter_mut().zip(d.iter()) {
                *v = (x * scale) as Float;
            }
            let len = d.norm();
            row[k + 3] = (len * scale) as Float;
            let h = f.rot.transpose() * d / len.max(1e-9);
            for (v, x) in row[k + 4..k + 7].iter_mut().zip(h.iter()) {
                *v = *x as Float;
            }
            k += WRIST_FEATURES;
        }
        k
    }
}

/// Turns a generator output row from the canonical frame to the robot's: joint 1's
/// (cos, sin) pair by `turn.yaw`, the last joint's by `turn.roll`.
#[inline]
pub(crate) fn turn_output(row: &mut [Float], turn: Turn) {
    let n = row.len();
    (row[0], row[1]) = turned_pair(row[0], row[1], turn.yaw);
    (row[n - 2], row[n - 1]) = turned_pair(row[n - 2], row[n - 1], turn.roll);
}

/// The (cos, sin) pair (c, s) turned by `a` (itself when `a` is 0).
#[inline]
pub(crate) fn turned_pair(c: Float, s: Float, a: f64) -> (Float, Float) {
    if a == 0.0 {
        return (c, s);
    }
    let (sa, ca) = a.sin_cos();
    let (x, y) = (c as f64, s as f64);
    ((ca * x - sa * y) as Float, (sa * x + ca * y) as Float)
}
