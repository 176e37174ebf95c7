//! Closed-form IK of `paper-arm`, damped least-squares numeric IK, and differential
//! kinematics (paper eq. 24, made valid at singularities by damping).

use super::chain::{wrap_angle, MAX_DOF};
use super::Chain;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector, Vector3};

/// Number of analytic branches of `paper-arm`: shoulder (q1, q1+π) × elbow (+, −).
pub const PAPER_ARM_BRANCHES: usize = 4;

/// Closed-form IK of a `paper-arm`-structured robot (standard DH: d1, α1 = 90°, a2, a3).
///
/// Writes up to 4 branches, ordered [front/elbow+, front/elbow−, back/elbow+, back/elbow−],
/// into `out` (4×3); absent branches (unreachable, outside the limits, or duplicates at
/// the workspace boundary) are NaN. Returns how many branches are present.
/// On the z axis q1 is free; the convention is q1 = 0 for the front pair (π for the back).
pub fn paper_arm_ik(robot: &Chain, x: &Vector3<f64>, out: &mut [f64; 12]) -> usize {
    use std::f64::consts::PI;
    let dh = robot.dh();
    let (d1, a2, a3) = (dh[0].d, dh[1].a, dh[2].a);
    out.fill(f64::NAN);
    let rho = x[0].hypot(x[1]);
    let h = x[2] - d1;
    // Both shoulders see the same planar distance, so the elbow angle is shared.
    let c3 = (rho * rho + h * h - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
    // Tolerate rounding at the boundary; beyond that the target is unreachable.
    if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&c3) {
        return 0;
    }
    let c3 = c3.clamp(-1.0, 1.0);
    let s3 = (1.0 - c3 * c3).sqrt();
    let q3p = s3.atan2(c3);
    // Elbow offset angle β = atan2(a3 s3, a2 + a3 c3) for q3 = +q3p (−β for −q3p).
    let beta = (a3 * s3).atan2(a2 + a3 * c3);
    let base = if rho < 1e-15 { 0.0 } else { x[1].atan2(x[0]) };
    let phi_front = h.atan2(rho);
    // atan2(h, −ρ) = π − atan2(h, ρ) (sign-adjusted); computed directly to keep ±π exact.
    let phi_back = h.atan2(-rho);
    let lim = robot.limits();
    let inside = |j: usize, v: f64| v >= lim[j][0] && v <= lim[j][1];
    let both_elbows = q3p != 0.0 && q3p != PI;
    let mut count = 0;
    for (s, (q1, phi)) in [(base, phi_front), (wrap_angle(base + PI), phi_back)].into_iter().enumerate() {
        for (e, (q3, b)) in [(q3p, beta), (-q3p, -beta)].into_iter().enumerate() {
            if e == 1 && !both_elbows {
                continue; // elbow ± coincide at the boundary
            }
            let q = [q1, wrap_angle(phi - b), q3];
            if (0..3).all(|j| inside(j, q[j])) {
                out[(2 * s + e) * 3..(2 * s + e) * 3 + 3].copy_from_slice(&q);
                count += 1;
            }
        }
    }
    count
}

/// Whether a joint's range `l` spans a full turn (its values wrap: q ± 2π is the same pose).
#[inline]
pub(crate) fn full_turn(l: [f64; 2]) -> bool {
    l[1] - l[0] >= std::f64::consts::TAU - 1e-9
}

/// Puts a joint value into its limits: a joint whose range spans a full turn is wrapped
/// (q ± 2π is the same pose, and it is inside the limits), others are clamped.
#[inline]
pub fn into_limits(v: f64, l: [f64; 2]) -> f64 {
    const TAU: f64 = std::f64::consts::TAU;
    if full_turn(l) && (v < l[0] || v > l[1]) {
        (l[0] + (v - l[0]).rem_euclid(TAU)).clamp(l[0], l[1])
    } else {
        v.clamp(l[0], l[1])
    }
}

/// Damped least-squares position IK from `q` (updated in place): Levenberg–Marquardt
/// steps `Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e`, kept in the joint limits by [`into_limits`]. Returns the final position
/// error (m). Stops when the error is below `tol` or after `iters` steps.
pub fn dls_position(robot: &Chain, target: &Vector3<f64>, q: &mut [f64], iters: usize, tol: f64) -> f64 {
    let n = robot.dof();
    let mut jbuf = [0.0; 3 * MAX_DOF];
    let j = &mut jbuf[..3 * n];
    let mut lambda2 = 1e-6 * robot.reach() * robot.reach();
    let mut p = robot.position_jacobian(q, j);
    let mut err = (target - p).norm();
    for _ in 0..iters {
        if err < tol {
            break;
        }
        let e = target - p;
        // A = J Jᵀ + λ² I (3×3), solve A y = e, Δq = Jᵀ y.
        let mut a = nalgebra::Matrix3::<f64>::zeros();
        for r in 0..3 {
            for c in 0..3 {
                a[(r, c)] = (0..n).map(|k| j[r * n + k] * j[c * n + k]).sum::<f64>();
            }
            a[(r, r)] += lambda2;
        }
        let Some(y) = a.cholesky().map(|ch| ch.solve(&e)) else {
            lambda2 *= 10.0;
            continue;
        };
        let mut trial = [0.0; MAX_DOF];
        for k in 0..n {
            let dq = (0..3).map(|r| j[r * n + k] * y[r]).sum::<f64>();
            trial[k] = into_limits(q[k] + dq, robot.limits()[k]);
        }
        let pt = robot.position(&trial[..n]);
        let et = (target - pt).norm();
        if et < err {
            q.copy_from_slice(&trial[..n]);
            lambda2 = (lambda2 * 0.1).max(1e-18);
            p = robot.position_jacobian(q, j);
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

/// Joint velocities for an end-effector velocity (paper eq. 24, `q̇ = J⁻¹ ξ̇`), by a damped
/// pseudo-inverse that stays bounded near singularities.
///
/// `xdot` has 3 entries (linear velocity only, m/s) or 6 (linear then angular, rad/s).
/// Damping: λ² = (1 − (σ_min/ε)²)·λ_max² when the smallest singular value σ_min < ε, else 0,
/// with ε = 1e-2·reach and λ_max = 1e-2·reach (Nakamura & Hanafusa's scheme).
pub fn joint_velocities(robot: &Chain, q: &[f64], xdot: &[f64]) -> Result<Vec<f64>> {
    robot.check_q(q)?;
    crate::error::ensure_finite("xdot", xdot)?;
    let m = xdot.len();
    if m != 3 && m != 6 {
        return Err(Error::shape("xdot", "(3,) or (6,)", format!("({m},)")));
    }
    let mut out = vec![0.0; robot.dof()];
    joint_velocities_into(robot, q, xdot, &mut out);
    Ok(out)
}

/// [`joint_velocities`] of checked inputs (`q` of length dof, finite `xdot` of 3 or 6),
/// written into `out` (dof).
pub(crate) fn joint_velocities_into(robot: &Chain, q: &[f64], xdot: &[f64], out: &mut [f64]) {
    let n = robot.dof();
    let m = xdot.len();
    let mut jfull = vec![0.0; 6 * n];
    robot.jacobian(q, &mut jfull);
    let jm = DMatrix::from_row_slice(m, n, &jfull[..m * n]);
    let svd = jm.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let s = &svd.singular_values;
    let eps = 1e-2 * robot.reach();
    let lmax = 1e-2 * robot.reach();
    let smin = s.iter().cloned().fold(f64::INFINITY, f64::min);
    let rank_full = s.len() == m.min(n) && m <= n;
    let lambda2 = if smin < eps || !rank_full {
        let r = (smin / eps).min(1.0);
        (1.0 - r * r) * lmax * lmax
    } else {
        0.0
    };
    let xd = DVector::from_column_slice(xdot);
    let mut qd = DVector::zeros(n);
    for i in 0..s.len() {
        let si = s[i];
        let w = si / (si * si + lambda2);
        if !w.is_finite() || si == 0.0 && lambda2 == 0.0 {
            continue;
        }
        let coeff = u.column(i).dot(&xd) * w;
        qd += vt.row(i).transpose() * coeff;
    }
    out.copy_from_slice(qd.as_slice());
}
