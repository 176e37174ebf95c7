//! The generator's loss terms, one function each: adversarial (eq. 33), FK consistency, the
//! pull towards W(G(z)) (eqs. 37–38), winner-takes-all over the mode codes, and the unit-norm
//! term that also carries the joint-space gradients back through q = atan2(s, c).
//!
//! Every term is a mean over the m·g generator rows of the batch, adds its value to `loss`
//! and its gradient to the joint-space buffer `gq` (N×dof) or, for the adversarial and norm
//! terms, to the raw-output buffer `graw` (N×2·dof). Adding a term is adding one function
//! here and one call in `train::generator_step`.

use super::batch::{Batch, Fake, Work};
use super::config::Target;
use super::model::{angle_into, IkModel};
use crate::kinematics::{rotation_vector, wrap_angle, MAX_DOF};
use crate::nn::{bce_with_logits_label, Float};
use crate::refine::Refined;
use nalgebra::{Matrix6, Vector3, Vector6};

/// Weight of the unit-norm term: keeps |(c, s)| near 1 so atan2 stays well conditioned.
const NORM_WEIGHT: f64 = 0.1;

/// Non-saturating adversarial loss −log D(x, G(z)), back through D's input and the unit
/// normalisation of each (cos, sin) pair into `w.graw`.
pub(super) fn adversarial(model: &mut IkModel, b: &Batch, w: &mut Work, fake: &Fake, loss: &mut f64) {
    let weight = b.cfg.adv_weight;
    if weight <= 0.0 {
        return;
    }
    let (mg, nin_d, nout, d) = (b.mg(), b.nin_d, b.nout, b.d);
    for r in 0..mg {
        let row = &mut w.din_fake[r * nin_d..(r + 1) * nin_d];
        row[..b.cdim].copy_from_slice(&w.din_real[(r / b.g) * nin_d..(r / b.g) * nin_d + b.cdim]);
        row[b.cdim..].copy_from_slice(&fake.unit[r * nout..(r + 1) * nout]);
    }
    let logits = model.discriminator.forward(&w.din_fake[..mg * nin_d], mg, &mut w.dcache);
    *loss += weight * bce_with_logits_label(logits, 1.0, &mut w.dlogit_grad[..mg]);
    for gv in w.dlogit_grad[..mg].iter_mut() {
        *gv *= weight as Float;
    }
    model.discriminator.backward_input(
        &w.dcache,
        &w.dlogit_grad[..mg],
        &mut w.dscratch,
        &mut w.dinput_grad[..mg * nin_d],
    );
    // Through the unit normalisation: dL/dv = (g − u (u·g)) / |v|.
    for r in 0..mg {
        for j in 0..d {
            let o = r * nout + 2 * j;
            let (c, s) = (fake.raw[o] as f64, fake.raw[o + 1] as f64);
            let nrm = (c * c + s * s).sqrt().max(1e-6);
            let (uc, us) = (c / nrm, s / nrm);
            let gi = r * nin_d + b.cdim + 2 * j;
            let (gc, gs) = (w.dinput_grad[gi] as f64, w.dinput_grad[gi + 1] as f64);
            let dot = uc * gc + us * gs;
            w.graw[o] += ((gc - uc * dot) / nrm) as Float;
            w.graw[o + 1] += ((gs - us * dot) / nrm) as Float;
        }
    }
}

/// ‖FK(G(x, z)) − x‖² / reach²; its gradient is 2·Jᵥᵀ·(FK(q) − x) / reach². Pose targets
/// add the orientation ([`fk_pose`]).
pub(super) fn fk_consistency(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.fk_weight;
    if weight <= 0.0 {
        return;
    }
    if b.cfg.target == Target::Pose && b.cfg.rot_weight > 0.0 {
        return fk_pose(b, fake, gq, loss);
    }
    let (mg, d, scale) = (b.mg(), b.d, b.scale);
    let inv = 1.0 / mg as f64;
    let mut jac = [0.0; 3 * MAX_DOF];
    for r in 0..mg {
        let qi = &fake.q[r * d..(r + 1) * d];
        let p = b.robot.position_jacobian(qi, &mut jac[..3 * d]);
        let xi = b.x(r / b.g);
        let res = [(p[0] - xi[0]) * scale, (p[1] - xi[1]) * scale, (p[2] - xi[2]) * scale];
        *loss += weight * inv * (res[0] * res[0] + res[1] * res[1] + res[2] * res[2]);
        for j in 0..d {
            let jt: f64 = (0..3).map(|k| jac[k * d + j] * res[k]).sum();
            gq[r * d + j] += 2.0 * weight * inv * jt * scale;
        }
    }
}

/// The pose form of [`fk_consistency`]: the mean over the generator rows of [`fk_pose_row`].
fn fk_pose(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.fk_weight / b.mg() as f64;
    *loss += weight
        * per_row(b, gq, |r, g| {
            fk_pose_row(
                b.robot,
                &fake.q[r * b.d..(r + 1) * b.d],
                b.cond(r / b.g),
                b.scale,
                b.cfg.rot_weight,
                weight,
                g,
            )
        });
}

/// Runs `row(r, gradient of row r)` over the generator rows of the batch in parallel and
/// returns the sum of the values in row order, so the result does not depend on the threads.
fn per_row(b: &Batch, gq: &mut [f64], row: impl Fn(usize, &mut [f64]) -> f64 + Sync) -> f64 {
    use rayon::prelude::*;
    let mut vals = vec![0.0; b.mg()];
    gq[..b.mg() * b.d]
        .par_chunks_mut(b.d)
        .zip(vals.par_iter_mut())
        .enumerate()
        .with_min_len(32)
        .for_each(|(r, (g, v))| *v = row(r, g));
    vals.iter().sum()
}

/// `|Δp|²·scale² + rot_weight·|ω|²` of one generated `q` against the pose conditioning
/// vector `c` (position, first two rotation columns), ω the rotation vector of `R_target·Rᵀ`;
/// adds `weight ×` its gradient to `g`. To first order ω(q + dq) = ω − J_ω·dq, so the
/// gradient is `2·(J_vᵀ·Δp·scale² − rot_weight·J_ωᵀ·ω)`.
pub(super) fn fk_pose_row(
    robot: &crate::robot::Robot,
    q: &[f64],
    c: &[f64],
    scale: f64,
    rot_weight: f64,
    weight: f64,
    g: &mut [f64],
) -> f64 {
    let d = q.len();
    let mut jac = [0.0; 6 * MAX_DOF];
    let (dp, w) = pose_residual(robot, q, c, &mut jac[..6 * d]);
    let s2 = scale * scale;
    let e = [dp[0] * s2, dp[1] * s2, dp[2] * s2, -rot_weight * w[0], -rot_weight * w[1], -rot_weight * w[2]];
    for (j, gj) in g.iter_mut().enumerate() {
        let jt: f64 = (0..6).map(|k| jac[k * d + j] * e[k]).sum();
        *gj += 2.0 * weight * jt;
    }
    dp.norm_squared() * s2 + rot_weight * w.norm_squared()
}

/// Damping λ² of the Gauss–Newton step of [`newton`] (the residual is in reach units).
const NEWTON_DAMPING: f64 = 1e-4;
/// Largest joint change (rad) of that step: far from the target the linearisation means
/// little, and a near-singular Jacobian would otherwise give a huge pull.
const NEWTON_MAX_STEP: f64 = 0.5;

/// Pull of every generated row towards one damped Gauss–Newton step on its own residual:
/// the mean of [`newton_row`].
pub(super) fn newton(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.newton_weight;
    if weight <= 0.0 {
        return;
    }
    let w = weight / b.mg() as f64;
    let pose = b.cfg.target == Target::Pose;
    let rot = b.cfg.rot_weight.sqrt();
    *loss += w * per_row(b, gq, |r, g| {
        let c = if pose { b.cond(r / b.g) } else { b.x(r / b.g) };
        newton_row(b.robot, &fake.q[r * b.d..(r + 1) * b.d], c, b.scale, rot, w, g)
    });
}

/// `|Δq|²` for `Δq = Jᵀ(JJᵀ + λ²I)⁻¹e`, `e` the residual from FK(q) to the target `c` (a
/// position (3 values), or a pose conditioning vector): position rows ×`scale`, for poses the
/// rotation vector ×`rot`; the step is shortened to [`NEWTON_MAX_STEP`]. Δq is held fixed
/// (the target q + Δq is not differentiated), so `weight ×` the gradient added to `g` is `−2·Δq`.
pub(super) fn newton_row(
    robot: &crate::robot::Robot,
    q: &[f64],
    c: &[f64],
    scale: f64,
    rot: f64,
    weight: f64,
    g: &mut [f64],
) -> f64 {
    let d = q.len();
    let pose = c.len() > 3;
    let mut jac = [0.0; 6 * MAX_DOF];
    let (dp, w) = if pose {
        pose_residual(robot, q, c, &mut jac[..6 * d])
    } else {
        (robot.jacobian(q, &mut jac[..6 * d]).pos - Vector3::new(c[0], c[1], c[2]), Vector3::zeros())
    };
    let rows = if pose { 6 } else { 3 };
    let (dp, w) = (-dp * scale, w * rot);
    let e = Vector6::new(dp[0], dp[1], dp[2], w[0], w[1], w[2]);
    // The scaled Jacobian, row k: position rows × scale, rotation rows × rot.
    let s = |k: usize| if k < 3 { scale } else { rot };
    // (JJᵀ + λ²I) on the residual's rows; the unused rows of a position target are identity.
    let mut a = Matrix6::<f64>::identity();
    for r in 0..rows {
        for cc in 0..rows {
            a[(r, cc)] = (0..d).map(|j| jac[r * d + j] * jac[cc * d + j]).sum::<f64>() * s(r) * s(cc);
        }
    }
    for r in 0..6 {
        a[(r, r)] += NEWTON_DAMPING;
    }
    let Some(y) = a.cholesky().map(|ch| ch.solve(&e)) else { return 0.0 };
    let mut step = [0.0; MAX_DOF];
    for (j, sj) in step[..d].iter_mut().enumerate() {
        *sj = (0..rows).map(|k| jac[k * d + j] * s(k) * y[k]).sum::<f64>();
    }
    let big = step[..d].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !big.is_finite() {
        return 0.0;
    }
    let shrink = if big > NEWTON_MAX_STEP { NEWTON_MAX_STEP / big } else { 1.0 };
    let mut value = 0.0;
    for (gj, sj) in g.iter_mut().zip(&step[..d]) {
        let sj = sj * shrink;
        *gj -= 2.0 * weight * sj;
        value += sj * sj;
    }
    value
}

/// FK of `q` (its 6×dof Jacobian into `jac`) against the pose conditioning vector `c`:
/// (FK position − target position, rotation vector ω of `R_target·Rᵀ`).
fn pose_residual(
    robot: &crate::robot::Robot,
    q: &[f64],
    c: &[f64],
    jac: &mut [f64],
) -> (Vector3<f64>, Vector3<f64>) {
    let pose = robot.jacobian(q, jac);
    let t = super::canon::cond_frame(c);
    (pose.pos - t.pos, rotation_vector(&(t.rot * pose.rot.transpose())))
}

/// Joint limits: the mean over generated rows of [`limits_row`].
pub(super) fn joint_limits(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.limit_weight;
    if weight <= 0.0 {
        return;
    }
    let (w, d, lim) = (weight / b.mg() as f64, b.d, b.robot.limits());
    for (qr, gr) in fake.q.chunks_exact(d).zip(gq.chunks_exact_mut(d)) {
        *loss += w * limits_row(lim, qr, w, gr);
    }
}

/// `Σⱼ δⱼ²` of one generated row, δⱼ the signed angle from joint j's value put into its
/// limits ([`angle_into`]: a whole turn or the clamp) to the value itself (0 inside the
/// limits); adds `weight ×` its gradient `2·δⱼ` to `g`. It does not credit the Euler flip
/// that `predict` also takes (the README: a retrain with that credit was not kept).
pub(super) fn limits_row(lim: &[[f64; 2]], q: &[f64], weight: f64, g: &mut [f64]) -> f64 {
    let mut sum = 0.0;
    for ((&a, gj), l) in q.iter().zip(g).zip(lim) {
        let over = wrap_angle(a - angle_into(a, *l));
        sum += over * over;
        *gj += 2.0 * weight * over;
    }
    sum
}

/// Self-collision: the mean over generated rows of [`collision_row`].
pub(super) fn collision(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.collision_weight;
    if weight <= 0.0 {
        return;
    }
    let w = weight / b.mg() as f64;
    let (margin, d) = (b.cfg.collision_margin, b.d);
    *loss +=
        w * per_row(b, gq, |r, g| collision_row(b.robot, &fake.q[r * d..(r + 1) * d], margin, b.scale, w, g));
}

/// `(max(0, margin − clearance(q)) · scale)²` (signed clearance of the capsule model: self,
/// ground, obstacles); adds `weight ×` its gradient — from the closest pair's witness
/// points ([`Robot::clearance_gradient`](crate::robot::Robot::clearance_gradient)) — to `g`.
pub(super) fn collision_row(
    robot: &crate::robot::Robot,
    q: &[f64],
    margin: f64,
    scale: f64,
    weight: f64,
    g: &mut [f64],
) -> f64 {
    let d = q.len();
    let mut grad = [0.0; MAX_DOF];
    // Only a clearance below the margin counts: nothing to find above it.
    let gap = margin - robot.clearance_gradient_below(q, margin, &mut grad[..d]);
    if gap.is_nan() || gap <= 0.0 {
        return 0.0;
    }
    let s2 = scale * scale;
    for (gj, dc) in g.iter_mut().zip(&grad[..d]) {
        // d(gap²)/dq = −2·gap·d(clearance)/dq
        *gj -= 2.0 * weight * s2 * gap * dc;
    }
    gap * gap * s2
}

/// Pull of each refined row towards its W(G(z)) (wrapped joint differences squared).
pub(super) fn pull_to_refined(
    b: &Batch,
    fake: &Fake,
    refined: Option<&[Refined]>,
    gq: &mut [f64],
    loss: &mut f64,
) {
    let weight = b.cfg.pull_weight;
    let Some(rf) = refined else { return };
    if weight <= 0.0 {
        return;
    }
    let (d, inv) = (b.d, 1.0 / b.mg() as f64);
    for (r, rr) in rf.iter().enumerate() {
        for j in 0..d {
            let diff = wrap_angle(fake.q[r * d + j] - rr.q[j]);
            *loss += weight * inv * diff * diff;
            gq[r * d + j] += 2.0 * weight * inv * diff;
        }
    }
}

/// Multiple-choice learning: only the code nearest to the data's q is pulled to it, so the
/// codes spread over the branches instead of averaging them.
pub(super) fn winner_takes_all(b: &Batch, fake: &Fake, gq: &mut [f64], loss: &mut f64) {
    let weight = b.cfg.wta_weight;
    if b.cfg.codes == 0 || weight <= 0.0 {
        return;
    }
    let (d, g, inv) = (b.d, b.g, 1.0 / b.mg() as f64);
    for r in 0..b.m() {
        let qr = b.q(r);
        let dist = |c: usize| -> f64 {
            (0..d).map(|j| wrap_angle(fake.q[(r * g + c) * d + j] - qr[j]).powi(2)).sum()
        };
        let win = (0..g).map(|c| (dist(c), c)).min_by(|a, b| a.0.total_cmp(&b.0)).map_or(0, |(_, c)| c);
        let row = r * g + win;
        for j in 0..d {
            let diff = wrap_angle(fake.q[row * d + j] - qr[j]);
            *loss += weight * inv * diff * diff;
            gq[row * d + j] += 2.0 * weight * inv * diff;
        }
    }
}

/// (|(c, s)| − 1)², plus the chain rule of the joint-space gradients `gq` through
/// q = atan2(s, c), both into `graw`.
pub(super) fn unit_norm_and_chain(b: &Batch, fake: &Fake, gq: &[f64], graw: &mut [Float], loss: &mut f64) {
    let (mg, d, nout, inv) = (b.mg(), b.d, b.nout, 1.0 / b.mg() as f64);
    for r in 0..mg {
        for j in 0..d {
            let o = r * nout + 2 * j;
            let (c, s) = (fake.raw[o] as f64, fake.raw[o + 1] as f64);
            let n2 = (c * c + s * s).max(1e-12);
            let nrm = n2.sqrt();
            let gj = gq[r * d + j];
            let gn = 2.0 * NORM_WEIGHT * inv * (nrm - 1.0) / nrm;
            *loss += NORM_WEIGHT * inv * (nrm - 1.0) * (nrm - 1.0);
            graw[o] += (gj * (-s / n2) + gn * c) as Float;
            graw[o + 1] += (gj * (c / n2) + gn * s) as Float;
        }
    }
}
