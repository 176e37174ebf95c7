//! Batched kinematics over row-major arrays, parallel with rayon in fixed-size chunks (so
//! results never depend on the number of threads).

use super::ik::{joint_velocities_into, paper_arm_ik};
use super::Chain;
use super::Frame;
use crate::error::ensure_finite;
use crate::{Error, Result};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Rows per parallel task. Below this a batch runs on the calling thread.
pub const PAR_CHUNK: usize = 2048;

/// Checks a row-major batch of `width` columns: length multiple of width, finite values.
/// Returns the number of rows.
pub fn check_batch(what: &str, data: &[f64], width: usize) -> Result<usize> {
    if width == 0 || !data.len().is_multiple_of(width) {
        return Err(Error::shape(what, format!("(N, {width})"), format!("{} values", data.len())));
    }
    ensure_finite(what, data)?;
    Ok(data.len() / width)
}

/// Runs `f(row_in, row_out)` over every row, in parallel chunks for large batches.
pub(crate) fn map_rows<F>(input: &[f64], in_w: usize, out: &mut [f64], out_w: usize, f: F)
where
    F: Fn(&[f64], &mut [f64]) + Sync,
{
    let n = input.len() / in_w;
    debug_assert_eq!(out.len(), n * out_w);
    if n <= PAR_CHUNK {
        for (i, o) in input.chunks_exact(in_w).zip(out.chunks_exact_mut(out_w)) {
            f(i, o);
        }
    } else {
        input.par_chunks(PAR_CHUNK * in_w).zip(out.par_chunks_mut(PAR_CHUNK * out_w)).for_each(|(ic, oc)| {
            for (i, o) in ic.chunks_exact(in_w).zip(oc.chunks_exact_mut(out_w)) {
                f(i, o);
            }
        });
    }
}

/// End-effector poses of `q` (N×dof) as row-major 4×4 matrices (N×16).
pub fn fk_batch(robot: &Chain, q: &[f64]) -> Result<Vec<f64>> {
    let n = check_batch("q", q, robot.dof())?;
    let mut out = vec![0.0; n * 16];
    map_rows(q, robot.dof(), &mut out, 16, |qi, o| robot.fk(qi).write_row_major(o));
    Ok(out)
}

/// End-effector positions of `q` (N×dof) → N×3.
pub fn position_batch(robot: &Chain, q: &[f64]) -> Result<Vec<f64>> {
    let n = check_batch("q", q, robot.dof())?;
    let mut out = vec![0.0; n * 3];
    map_rows(q, robot.dof(), &mut out, 3, |qi, o| o.copy_from_slice(robot.position(qi).as_slice()));
    Ok(out)
}

/// Geometric Jacobians of `q` (N×dof) → N×6×dof (linear rows first).
pub fn jacobian_batch(robot: &Chain, q: &[f64]) -> Result<Vec<f64>> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let mut out = vec![0.0; n * 6 * d];
    map_rows(q, d, &mut out, 6 * d, |qi, o| {
        robot.jacobian(qi, o);
    });
    Ok(out)
}

/// Analytic IK of a `paper-arm`-structured robot for targets `x` (N×3) → N×4×3, NaN rows
/// for absent branches. Errors if the robot does not have that structure.
pub fn analytic_ik_batch(robot: &Chain, x: &[f64]) -> Result<Vec<f64>> {
    if !robot.is_paper_arm_structure() {
        return Err(Error::invalid(
            "analytic_ik",
            format!(
                "closed-form IK exists only for paper-arm-structured robots (3 joints, standard DH, \
                 d1 with alpha1 = 90 deg, then two planar links, no base/tool); robot {:?} is not",
                robot.name()
            ),
        ));
    }
    let n = check_batch("x", x, 3)?;
    let mut out = vec![0.0; n * 12];
    map_rows(x, 3, &mut out, 12, |xi, o| {
        let mut buf = [0.0; 12];
        paper_arm_ik(robot, &Vector3::new(xi[0], xi[1], xi[2]), &mut buf);
        o.copy_from_slice(&buf);
    });
    Ok(out)
}

/// Frames of every joint of `q` (N×dof) as row-major 4×4 matrices, N×(dof+1)×16: the base
/// first, then the frame after each link ([`Chain::frames`]; the tool is not applied).
pub fn frames_batch(robot: &Chain, q: &[f64]) -> Result<Vec<f64>> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let mut out = vec![0.0; n * (d + 1) * 16];
    map_rows(q, d, &mut out, (d + 1) * 16, |qi, o| {
        let mut frames = [Frame::identity(); super::MAX_DOF + 1];
        robot.frames(qi, &mut frames[..d + 1]);
        for (f, m) in frames[..d + 1].iter().zip(o.chunks_exact_mut(16)) {
            f.write_row_major(m);
        }
    });
    Ok(out)
}

/// Joint velocities (paper eq. 24, see [`super::joint_velocities`]) of a batch: `q` (N×dof)
/// and `xdot` (N×3 linear, or N×6 linear then angular) → N×dof.
pub fn joint_velocities_batch(robot: &Chain, q: &[f64], xdot: &[f64]) -> Result<Vec<f64>> {
    let d = robot.dof();
    let n = check_batch("q", q, d)?;
    let w = xdot.len().checked_div(n).unwrap_or(3);
    if (w != 3 && w != 6) || xdot.len() != n * w {
        return Err(Error::shape(
            "xdot",
            format!("({n}, 3) or ({n}, 6) to match q"),
            format!("{} values", xdot.len()),
        ));
    }
    check_batch("xdot", xdot, w)?;
    let mut out = vec![0.0; n * d];
    let rows = PAR_CHUNK.min(n.max(1));
    q.par_chunks(rows * d).zip(xdot.par_chunks(rows * w)).zip(out.par_chunks_mut(rows * d)).for_each(
        |((qc, xc), oc)| {
            for ((qi, xi), o) in qc.chunks_exact(d).zip(xc.chunks_exact(w)).zip(oc.chunks_exact_mut(d)) {
                joint_velocities_into(robot, qi, xi, o);
            }
        },
    );
    Ok(out)
}

/// Checks every row of `q` (N×dof) against the joint limits; the error names the first
/// row's first joint outside (as [`Chain::check_limits`]).
pub fn check_limits_batch(robot: &Chain, q: &[f64]) -> Result<()> {
    let d = robot.dof();
    check_batch("q", q, d)?;
    let outside = |r: &[f64]| r.iter().zip(robot.limits()).any(|(&v, l)| v < l[0] || v > l[1]);
    match q.par_chunks_exact(d).position_first(outside) {
        Some(i) => robot.check_limits(&q[i * d..(i + 1) * d]),
        None => Ok(()),
    }
}
