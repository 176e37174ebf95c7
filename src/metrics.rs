//! Evaluation metrics, defined once and used by tests, benches, the CLI and Python.

use crate::kinematics::{paper_arm_ik, wrap_angle};

use crate::robot::Robot;
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Position-error statistics in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    pub count: usize,
    pub mean: f64,
    pub median: f64,
    pub p95: f64,
    pub max: f64,
    /// Root mean square error.
    pub rmse: f64,
}

/// Statistics of a list of errors (NaN entries are skipped).
pub fn error_stats(errors: &[f64]) -> ErrorStats {
    let mut v: Vec<f64> = errors.iter().copied().filter(|e| !e.is_nan()).collect();
    if v.is_empty() {
        return ErrorStats {
            count: 0,
            mean: f64::NAN,
            median: f64::NAN,
            p95: f64::NAN,
            max: f64::NAN,
            rmse: f64::NAN,
        };
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    let q = |p: f64| {
        let pos = p * (n - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    ErrorStats {
        count: n,
        mean: v.iter().sum::<f64>() / n as f64,
        median: q(0.5),
        p95: q(0.95),
        max: v[n - 1],
        rmse: (v.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt(),
    }
}

/// GRMSE % = 100 · RMSE(e) / reach (the paper's GMSE/GRMSE figure).
pub fn grmse_percent(errors: &[f64], reach: f64) -> f64 {
    100.0 * error_stats(errors).rmse / reach
}

/// Position errors (m) of configurations `q` (N·k×dof) against targets `x` (N×3), k per target.
pub fn position_errors(robot: &Robot, x: &[f64], q: &[f64]) -> Result<Vec<f64>> {
    let d = robot.dof();
    let (n, nq) = (x.len() / 3, q.len() / d);
    if n == 0 || nq % n != 0 {
        return Err(Error::shape("q", format!("a multiple of {n} rows"), format!("{nq} rows")));
    }
    let k = nq / n;
    Ok(q.chunks_exact(d)
        .enumerate()
        .map(|(i, qi)| {
            if qi[0].is_nan() {
                return f64::NAN;
            }
            let t = &x[3 * (i / k)..3 * (i / k) + 3];
            (robot.position(qi) - Vector3::new(t[0], t[1], t[2])).norm()
        })
        .collect())
}

/// Fraction of (non-NaN) configurations that collide.
pub fn collision_rate(robot: &Robot, q: &[f64]) -> f64 {
    let d = robot.dof();
    let (mut hit, mut n) = (0usize, 0usize);
    for qi in q.chunks_exact(d).filter(|r| !r[0].is_nan()) {
        n += 1;
        hit += robot.in_collision(qi) as usize;
    }
    if n == 0 {
        f64::NAN
    } else {
        hit as f64 / n as f64
    }
}

/// Checks errors handed to the metric helpers from outside (Python): finite and >= 0; a NaN
/// (an absent solution row) is an error unless `skip_nan`. The first offender is named.
pub fn check_errors(errors: &[f64], skip_nan: bool) -> Result<()> {
    let bad = errors.iter().position(|e| if e.is_nan() { !skip_nan } else { !(e.is_finite() && *e >= 0.0) });
    match bad {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            "errors",
            format!(
                "entry {i} is {}: errors are finite distances >= 0 (NaN only with skip_nan=True)",
                errors[i]
            ),
        )),
    }
}

/// Checks a reach handed to [`grmse_percent`]: finite and > 0.
pub fn check_reach(reach: f64) -> Result<()> {
    if reach.is_finite() && reach > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid("reach", format!("must be finite and > 0, got {reach}")))
    }
}

/// [`centroid_gap`] of outside input: `x` N×3 finite, `q` N·k×dof rows for the same N (k ≥ 1)
/// with at least one non-NaN row; otherwise a typed error.
pub fn checked_centroid_gap(robot: &Robot, x: &[f64], q: &[f64]) -> Result<f64> {
    crate::error::ensure_finite("x", x)?;
    let d = robot.dof();
    let (n, nq) = (x.len() / 3, q.len() / d);
    if n == 0 || nq == 0 || nq % n != 0 {
        return Err(Error::shape(
            "q",
            format!("k >= 1 rows per target of x ({n} targets)"),
            format!("{nq} rows"),
        ));
    }
    if q.chunks_exact(d).all(|r| r[0].is_nan()) {
        return Err(Error::invalid("q", "no configuration (every row is NaN)"));
    }
    Ok(centroid_gap(robot, x, q))
}

/// Paper Fig. 7: distance (m) between the centroid of FK(q) and the centroid of the targets.
pub fn centroid_gap(robot: &Robot, x: &[f64], q: &[f64]) -> f64 {
    let d = robot.dof();
    let mut cq = Vector3::zeros();
    let mut nq = 0.0;
    for qi in q.chunks_exact(d).filter(|r| !r[0].is_nan()) {
        cq += robot.position(qi);
        nq += 1.0;
    }
    let mut cx = Vector3::zeros();
    for t in x.chunks_exact(3) {
        cx += Vector3::new(t[0], t[1], t[2]);
    }
    (cq / nq - cx / (x.len() / 3) as f64).norm()
}

/// Joint distance used to decide that two configurations are the same solution: the
/// largest wrapped per-joint difference (rad).
pub fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| wrap_angle(x - y).abs()).fold(0.0, f64::max)
}

/// Squared maximum mean discrepancy (unbiased estimate) between two sets of joint vectors
/// (rows of `d`), Gaussian kernel `exp(−|wrap(a − b)|² / 2σ²)` on wrapped joint differences.
/// 0 in expectation when both sets come from one distribution. Needs ≥ 2 rows in each.
pub fn mmd2(a: &[f64], b: &[f64], d: usize, sigma: f64) -> Result<f64> {
    let (m, n) = (a.len() / d.max(1), b.len() / d.max(1));
    if d == 0 || m < 2 || n < 2 || !a.len().is_multiple_of(d) || !b.len().is_multiple_of(d) {
        return Err(Error::shape(
            "mmd2",
            format!("two sets of >= 2 rows of {d} joints"),
            format!("{m} and {n} rows"),
        ));
    }
    if !(sigma.is_finite() && sigma > 0.0) {
        return Err(Error::invalid("sigma", format!("must be finite and > 0, got {sigma}")));
    }
    crate::error::ensure_finite("a", a)?;
    crate::error::ensure_finite("b", b)?;
    let k = |x: &[f64], y: &[f64]| {
        let s: f64 = x.iter().zip(y).map(|(u, v)| wrap_angle(u - v).powi(2)).sum();
        (-s / (2.0 * sigma * sigma)).exp()
    };
    let within = |x: &[f64], r: usize| -> f64 {
        let mut s = 0.0;
        for i in 0..r {
            for j in i + 1..r {
                s += k(&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]);
            }
        }
        2.0 * s / (r * (r - 1)) as f64
    };
    let mut cross = 0.0;
    for i in 0..m {
        for j in 0..n {
            cross += k(&a[i * d..(i + 1) * d], &b[j * d..(j + 1) * d]);
        }
    }
    Ok(within(a, m) + within(b, n) - 2.0 * cross / (m * n) as f64)
}

/// Branch coverage of a UR-structured robot ([`crate::kinematics::is_ur_structure`]) on pose
/// targets: for each pose, the share of its collision-free closed-form branches (compared
/// modulo 2π) that one of the k returned solutions lands on (joint distance < `tol_q` rad);
/// mean over the poses with at least one collision-free branch. With `merge` > 0, branches
/// closer than `merge` to an earlier one count as that one (the solver's `distinct`: at that
/// resolution they are one solution), and a branch is covered by a solution within
/// max(`tol_q`, `merge`). `q` is N·k×6 (NaN rows = no solution).
pub fn ur_branch_coverage(
    robot: &Robot,
    poses: &[crate::kinematics::Frame],
    q: &[f64],
    tol_q: f64,
    merge: f64,
) -> Result<f64> {
    use crate::kinematics::{is_ur_structure, ur_ik};
    if !is_ur_structure(robot) {
        return Err(Error::invalid("ur_branch_coverage", "defined only for UR-structured robots"));
    }
    let n = poses.len();
    if n == 0 || !q.len().is_multiple_of(6 * n) || q.is_empty() {
        return Err(Error::shape("q", format!("N·k rows of 6 for {n} poses"), format!("{} values", q.len())));
    }
    let k = q.len() / (6 * n);
    let mut branches = [[0.0; 6]; 8];
    let (mut sum, mut counted) = (0.0, 0usize);
    for (i, t) in poses.iter().enumerate() {
        let nb = ur_ik(robot, t, &mut branches);
        let mut free: Vec<&[f64; 6]> = Vec::new();
        for b in branches[..nb].iter().filter(|b| !robot.in_collision(&b[..])) {
            if free.iter().all(|o| joint_distance(&o[..], &b[..]) >= merge) {
                free.push(b);
            }
        }
        if free.is_empty() {
            continue;
        }
        let rows = &q[i * k * 6..(i + 1) * k * 6];
        let tol = tol_q.max(merge);
        let hit = free
            .iter()
            .filter(|b| rows.chunks_exact(6).any(|r| !r[0].is_nan() && joint_distance(r, &b[..]) < tol))
            .count();
        sum += hit as f64 / free.len() as f64;
        counted += 1;
    }
    Ok(if counted == 0 { f64::NAN } else { sum / counted as f64 })
}

/// Branch coverage of a `paper-arm`-structured robot: for each target, the share of its
/// collision-free analytic branches that at least one of the k returned solutions lands on
/// (joint distance < `tol_q` rad and position error < `tol_x` m); mean over the targets that
/// have at least one collision-free branch. `q` is N·k×dof (NaN rows = no solution).
pub fn branch_coverage(robot: &Robot, x: &[f64], q: &[f64], tol_q: f64, tol_x: f64) -> Result<f64> {
    if !robot.is_paper_arm_structure() {
        return Err(Error::invalid("branch_coverage", "defined only for paper-arm-structured robots"));
    }
    let d = 3;
    let n = x.len() / 3;
    let k = q.len() / d / n.max(1);
    let (mut sum, mut counted) = (0.0, 0usize);
    let mut br = [0.0; 12];
    for i in 0..n {
        let t = Vector3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
        paper_arm_ik(robot, &t, &mut br);
        let free: Vec<&[f64]> =
            br.chunks_exact(3).filter(|b| !b[0].is_nan() && !robot.in_collision(b)).collect();
        if free.is_empty() {
            continue;
        }
        let sols = &q[i * k * d..(i + 1) * k * d];
        let hit = free
            .iter()
            .filter(|b| {
                sols.chunks_exact(d).any(|s| {
                    !s[0].is_nan() && joint_distance(s, b) < tol_q && (robot.position(s) - t).norm() < tol_x
                })
            })
            .count();
        sum += hit as f64 / free.len() as f64;
        counted += 1;
    }
    Ok(if counted == 0 { f64::NAN } else { sum / counted as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::preset;

    #[test]
    fn stats_and_grmse() {
        let s = error_stats(&[1.0, 2.0, 3.0, 4.0, f64::NAN]);
        assert_eq!(s.count, 4);
        assert!((s.mean - 2.5).abs() < 1e-12 && (s.median - 2.5).abs() < 1e-12 && s.max == 4.0);
        assert!((s.rmse - (7.5f64).sqrt()).abs() < 1e-12);
        assert!((grmse_percent(&[0.0015, 0.0015], 0.15) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn coverage_of_analytic_solutions_is_one_and_of_one_branch_is_less() {
        let robot = preset("paper-arm").unwrap();
        let ds = crate::dataset::Dataset::generate(&robot, 300, 1, true).unwrap();
        let mut all = Vec::new();
        let mut one = Vec::new();
        let mut br = [0.0; 12];
        for t in ds.x.chunks_exact(3) {
            paper_arm_ik(&robot, &Vector3::new(t[0], t[1], t[2]), &mut br);
            all.extend_from_slice(&br);
            let first = br.chunks_exact(3).find(|b| !b[0].is_nan() && !robot.in_collision(b)).unwrap();
            for _ in 0..4 {
                one.extend_from_slice(first);
            }
        }
        let c_all = branch_coverage(&robot, &ds.x, &all, 0.1, 1e-3).unwrap();
        let c_one = branch_coverage(&robot, &ds.x, &one, 0.1, 1e-3).unwrap();
        assert!((c_all - 1.0).abs() < 1e-12, "{c_all}");
        assert!((0.25..0.8).contains(&c_one), "{c_one}");
        assert_eq!(collision_rate(&robot, &ds.q), 0.0);
        assert!(centroid_gap(&robot, &ds.x, &ds.q) < 1e-12);
        let e = position_errors(&robot, &ds.x, &ds.q).unwrap();
        assert!(e.iter().all(|v| *v < 1e-12));
    }

    #[test]
    fn ur_coverage_is_one_for_the_closed_form_itself_and_less_without_half_of_it() {
        let ur5 = crate::robot::preset("ur5").unwrap();
        let qs = crate::dataset::Dataset::generate(&ur5, 30, 8, true).unwrap().q;
        let poses: Vec<_> = qs.chunks_exact(6).map(|q| ur5.fk(q)).collect();
        let (mut all, mut half) = (vec![f64::NAN; 30 * 8 * 6], vec![f64::NAN; 30 * 8 * 6]);
        let mut b = [[0.0; 6]; 8];
        for (i, t) in poses.iter().enumerate() {
            let n = crate::kinematics::ur_ik(&ur5, t, &mut b);
            for (s, br) in b[..n].iter().enumerate() {
                // Shifted by 2π: coverage compares modulo 2π.
                let shifted: Vec<f64> = br.iter().map(|v| v + std::f64::consts::TAU).collect();
                all[(i * 8 + s) * 6..(i * 8 + s + 1) * 6].copy_from_slice(&shifted);
                if s % 2 == 0 {
                    half[(i * 8 + s) * 6..(i * 8 + s + 1) * 6].copy_from_slice(br);
                }
            }
        }
        assert_eq!(ur_branch_coverage(&ur5, &poses, &all, 1e-6, 0.0).unwrap(), 1.0);
        let h = ur_branch_coverage(&ur5, &poses, &half, 1e-6, 0.0).unwrap();
        assert!(h < 0.9 && h > 0.3, "{h}");
        assert!(ur_branch_coverage(&ur5, &poses, &half, 1e-6, 0.1).unwrap() >= h);
        assert!(ur_branch_coverage(&crate::robot::preset("panda").unwrap(), &poses, &all, 1e-6, 0.0).is_err());
    }

    #[test]
    fn mmd_is_near_zero_for_one_distribution_and_large_for_two() {
        use crate::rng::{normal, stream};
        let mut r = stream(5, 0, 0);
        let mut draw =
            |mean: f64| -> Vec<f64> { (0..200 * 3).map(|_| mean + 0.3 * normal(&mut r)).collect() };
        let (a, b, c) = (draw(0.0), draw(0.0), draw(1.0));
        let same = mmd2(&a, &b, 3, 0.5).unwrap();
        let apart = mmd2(&a, &c, 3, 0.5).unwrap();
        assert!(same.abs() < 0.02 && apart > 0.3, "same {same}, apart {apart}");
        assert!(mmd2(&a[..3], &b, 3, 0.5).is_err() && mmd2(&a, &b, 3, f64::NAN).is_err());
    }
}
