//! Full-pose targets: orientation error, pose validation and a damped least-squares
//! (Levenberg–Marquardt) polish on the 6-D residual that keeps the joints in their limits.
//!
//! The orientation residual is the rotation vector ω of `R_target · Rᵀ` (world frame), so
//! its angle is the orientation error and its derivative is the angular Jacobian; it is
//! weighted by a length scale `L` (metres per radian) so position and orientation share one
//! least-squares cost `|Δp|² + L²|ω|²`.

use super::chain::{wrap_angle, Chain, MAX_DOF};
use super::ik::{full_turn, into_limits};
use super::Frame;
use crate::{Error, Result};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Largest deviation from orthonormality (and of |quaternion| from 1 after normalising is
/// irrelevant) accepted for a target rotation.
pub const ROTATION_TOL: f64 = 1e-6;

/// Angle (rad) of a rotation matrix, robust near 0 and π.
#[inline]
pub fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    let v = vee(r);
    let c = 0.5 * (r.trace() - 1.0);
    (2.0 * v.norm()).atan2(2.0 * c)
}

/// (R − Rᵀ)/2 as a vector: sin(θ)·axis.
#[inline]
fn vee(r: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)])
}

/// The rotation vector (axis · angle) of `r` (the matrix logarithm), exact also near π.
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let theta = rotation_angle(r);
    let v = vee(r);
    if theta < 1e-7 {
        return v; // sin θ ≈ θ
    }
    if std::f64::consts::PI - theta > 1e-6 {
        return v * (theta / theta.sin());
    }
    // Near π: the axis from the symmetric part, R + I = 2·a·aᵀ (up to rounding), sign from v.
    let b = (r + Matrix3::identity()) * 0.5;
    let k = (0..3).max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)])).unwrap_or(0);
    let mut a: Vector3<f64> = b.column(k).into_owned() / b[(k, k)].max(1e-300).sqrt();
    if a.dot(&v) < 0.0 {
        a = -a;
    }
    a.normalize() * theta
}

/// Position error (m) and orientation error (rad: angle of `R_targetᵀ·R`) of `pose`.
#[inline]
pub fn pose_error(target: &Frame, pose: &Frame) -> (f64, f64) {
    ((target.pos - pose.pos).norm(), rotation_angle(&(target.rot.transpose() * pose.rot)))
}

/// The squared pose error `e` (position m, orientation rad, as [`pose_error`] gives it) with
/// the orientation weighted by the length scale `length` (m per rad): e.p² + (length·e.θ)².
#[inline]
pub fn weighted_sq((ep, er): (f64, f64), length: f64) -> f64 {
    ep * ep + length * length * er * er
}

/// A target pose from a row-major 4×4 matrix (`what` names it in errors): finite, bottom row
/// (0, 0, 0, 1) and rotation orthonormal within [`ROTATION_TOL`], determinant +1.
pub fn pose_from_matrix(what: &str, m: &[f64]) -> Result<Frame> {
    Frame::from_row_major_within(what, m, ROTATION_TOL)
}

/// A target pose from position + quaternion `(x, y, z, qx, qy, qz, qw)` (scalar last, as
/// scipy and ROS); a non-unit quaternion is normalised, a zero one is an error.
pub fn pose_from_quaternion(what: &str, v: &[f64]) -> Result<Frame> {
    crate::error::ensure_finite(what, v)?;
    if v.len() != 7 {
        return Err(Error::shape(what, "(7,) = x, y, z, qx, qy, qz, qw", format!("{} values", v.len())));
    }
    // Scaled by the largest component first, so that no finite non-zero quaternion is too
    // large (its squared norm overflowing) or too small to normalise.
    let m = v[3..7].iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if m == 0.0 {
        return Err(Error::invalid(what, "quaternion has zero norm"));
    }
    let q = nalgebra::Quaternion::new(v[6] / m, v[3] / m, v[4] / m, v[5] / m);
    let q = nalgebra::UnitQuaternion::from_quaternion(q);
    Ok(Frame { rot: q.to_rotation_matrix().into_inner(), pos: Vector3::new(v[0], v[1], v[2]) })
}

/// The orientation of `f` as a unit quaternion (the inverse of [`pose_from_quaternion`]'s).
pub fn frame_quaternion(f: &Frame) -> nalgebra::UnitQuaternion<f64> {
    nalgebra::UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(f.rot))
}

/// The pose a fraction `t` ∈ [0, 1] of the way from `a` to `b`: position interpolated
/// linearly, orientation by slerp along the shorter arc. `t = 0` and `t = 1` return `a` and
/// `b` exactly.
pub fn interpolate_pose(a: &Frame, b: &Frame, t: f64) -> Frame {
    if t <= 0.0 {
        return *a;
    }
    if t >= 1.0 {
        return *b;
    }
    let (qa, qb) = (frame_quaternion(a), frame_quaternion(b));
    // Only (nearly) antipodal quaternions have no slerp, and the shorter arc never is one;
    // the fallback is for rounding at the (nearly) identical end.
    let q = qa.try_slerp(&qb, t, 1e-12).unwrap_or(if t < 0.5 { qa } else { qb });
    Frame { rot: q.to_rotation_matrix().into_inner(), pos: a.pos + (b.pos - a.pos) * t }
}

/// Settings of [`dls_pose`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosePolish {
    pub iters: usize,
    /// Stop when the position error is below this (m)…
    pub tol_pos: f64,
    /// …and the orientation error below this (rad).
    pub tol_rot: f64,
    /// Metres per radian weighting the orientation residual.
    pub length: f64,
}

/// Levenberg–Marquardt on the weighted 6-D pose residual from `q` (updated in place, kept in
/// the limits by [`into_limits`]): `Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e`, λ adapted per step. A joint that
/// sits at a limit and whose step points out of its range is held there for that step (its
/// Jacobian column dropped, the step re-solved for the other joints) — the active set of the
/// bounds, so the other joints take up the motion instead of the step being clipped away.
/// Returns the final (position error m, orientation error rad).
pub fn dls_pose(robot: &Chain, target: &Frame, q: &mut [f64], p: &PosePolish) -> (f64, f64) {
    let n = robot.dof();
    // The Jacobian at q and at the trial step: an accepted step keeps the trial's (most
    // steps are accepted, so the FK is not computed twice).
    let (mut jbuf, mut jtrial) = ([0.0; 6 * MAX_DOF], [0.0; 6 * MAX_DOF]);
    let mut lambda2 = 1e-6 * robot.reach() * robot.reach();
    let mut pose = robot.jacobian(q, &mut jbuf[..6 * n]);
    let mut err = pose_error(target, &pose);
    let cost = |e: (f64, f64)| weighted_sq(e, p.length);
    for _ in 0..p.iters {
        if err.0 < p.tol_pos && err.1 < p.tol_rot {
            break;
        }
        let w = rotation_vector(&(target.rot * pose.rot.transpose()));
        let dp = target.pos - pose.pos;
        let e = Vector6::new(dp[0], dp[1], dp[2], p.length * w[0], p.length * w[1], p.length * w[2]);
        let Some(trial) = bounded_step(robot, &jbuf[..6 * n], &e, q, p.length, lambda2) else {
            lambda2 *= 10.0;
            continue;
        };
        let pt = robot.jacobian(&trial[..n], &mut jtrial[..6 * n]);
        let et = pose_error(target, &pt);
        let (before, after) = (cost(err), cost(et));
        if after < before {
            // λ² shrinks by the gain ratio ρ = actual / predicted decrease (Nielsen's factor
            // max(1/3, 1 − (2ρ − 1)³): ÷3 where the linear model held, kept where it held
            // half-way). A fixed ÷10 made λ² alternate between a rejected and an accepted
            // value near the Panda's stretched-elbow singularity, where the accepted steps
            // crept (1e-4 m left after 60 iterations). Rejections still multiply it by 10.
            let rho = (before - after)
                / predicted_decrease(robot.limits(), &jbuf[..6 * n], &e, q, &trial[..n], p.length);
            let f = (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
            lambda2 = (lambda2 * f).max(1e-18);
            q.copy_from_slice(&trial[..n]);
            std::mem::swap(&mut jbuf, &mut jtrial);
            pose = pt;
            err = et;
        } else {
            lambda2 *= 10.0;
            if lambda2 > 1e6 {
                break;
            }
        }
    }
    err
}

/// The decrease of the weighted squared residual `|e|²` that the linear model predicts for
/// the step `q → trial` (J at q, row-major 6×n; the difference of a joint with a full turn
/// of range wrapped, as [`into_limits`] may have turned it): `|e|² − |e − J_w Δq|²`, floored
/// at a tiny positive value.
fn predicted_decrease(
    limits: &[[f64; 2]],
    j: &[f64],
    e: &Vector6<f64>,
    q: &[f64],
    trial: &[f64],
    length: f64,
) -> f64 {
    let n = q.len();
    let mut dq = [0.0; MAX_DOF];
    for (k, d) in dq.iter_mut().enumerate().take(n) {
        let l = limits[k];
        *d = if full_turn(l) { wrap_angle(trial[k] - q[k]) } else { trial[k] - q[k] };
    }
    let mut out = 0.0;
    for r in 0..6 {
        let w = if r < 3 { 1.0 } else { length };
        let jd: f64 = (0..n).map(|k| j[r * n + k] * dq[k]).sum::<f64>() * w;
        out += e[r] * e[r] - (e[r] - jd) * (e[r] - jd);
    }
    out.max(1e-300)
}

/// One damped least-squares step of [`dls_pose`] from `q` with the weighted residual `e`:
/// the joints put into their limits; a joint at a bound whose step leaves the range is held
/// (see there) and the step re-solved once for the rest. `None` if the system is singular.
fn bounded_step(
    robot: &Chain,
    j: &[f64],
    e: &Vector6<f64>,
    q: &[f64],
    length: f64,
    lambda2: f64,
) -> Option<[f64; MAX_DOF]> {
    let n = robot.dof();
    let limits = robot.limits();
    // The weighted Jacobian, column-major (one joint's 6 rows together); a held joint's
    // column is zero.
    let mut jw = [[0.0; 6]; MAX_DOF];
    for (k, col) in jw.iter_mut().enumerate().take(n) {
        for (r, v) in col.iter_mut().enumerate() {
            *v = if r < 3 { j[r * n + k] } else { length * j[r * n + k] };
        }
    }
    let mut trial = [0.0; MAX_DOF];
    for pass in 0..2 {
        let mut a = Matrix6::<f64>::from_diagonal_element(lambda2);
        for col in &jw[..n] {
            for r in 0..6 {
                for c in r..6 {
                    a[(r, c)] += col[r] * col[c];
                }
            }
        }
        a.fill_lower_triangle_with_upper_triangle();
        let y = a.cholesky()?.solve(e);
        let mut again = false;
        for k in 0..n {
            let l = limits[k];
            let v = q[k] + (0..6).map(|r| jw[k][r] * y[r]).sum::<f64>();
            if pass == 0 && !full_turn(l) && ((q[k] <= l[0] && v < l[0]) || (q[k] >= l[1] && v > l[1])) {
                jw[k] = [0.0; 6];
                again = true;
            }
            trial[k] = into_limits(v, l);
        }
        if !again {
            break;
        }
    }
    Some(trial)
}

/// Projects `v` onto the null space of the 6×dof geometric Jacobian at `q` — the directions in
/// which a redundant arm moves without moving its hand (its self-motion):
/// `v ← v − Jᵀ(JJᵀ)⁻¹J·v`. Returns `false` (and leaves `v` unusable) when no such motion is
/// left: the arm has at most 6 joints, or `v` lies in the row space of J.
pub fn project_null_space(robot: &Chain, q: &[f64], v: &mut [f64]) -> bool {
    let n = robot.dof();
    if n <= 6 || v.len() != n {
        return false;
    }
    let mut jbuf = [0.0; 6 * MAX_DOF];
    let j = &mut jbuf[..6 * n];
    robot.jacobian(q, j);
    let mut a = Matrix6::<f64>::zeros();
    let mut jv = Vector6::<f64>::zeros();
    for r in 0..6 {
        for c in r..6 {
            let s = (0..n).map(|k| j[r * n + k] * j[c * n + k]).sum::<f64>();
            a[(r, c)] = s;
            a[(c, r)] = s;
        }
        a[(r, r)] += 1e-12;
        jv[r] = (0..n).map(|k| j[r * n + k] * v[k]).sum::<f64>();
    }
    let before = v.iter().map(|x| x * x).sum::<f64>();
    let Some(y) = a.cholesky().map(|ch| ch.solve(&jv)) else { return false };
    for (k, vk) in v.iter_mut().enumerate() {
        *vk -= (0..6).map(|r| j[r * n + k] * y[r]).sum::<f64>();
    }
    let after = v.iter().map(|x| x * x).sum::<f64>();
    after.is_finite() && after > 1e-12 * before.max(1e-300)
}
