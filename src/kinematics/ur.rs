//! Closed-form IK of the Universal Robots structure (standard DH, α = (π/2, 0, 0, π/2, −π/2, 0),
//! a₁ = d₂ = d₃ = a₄ = a₅ = a₆ = 0: a shoulder offset, two parallel-axis links and a wrist
//! whose axes do not intersect), after Hawkins (2013), "Analytic inverse kinematics for the
//! Universal Robots UR-5/UR-10 arms", derived here for this crate's frames: up to 8 branches
//! (shoulder left/right × wrist up/down × elbow up/down) per pose, each angle in (−π, π]. The
//! reference the learned solver's branch coverage is measured against.

use super::chain::{wrap_angle, Chain};
use super::dh::{DhCached, DhConvention};
use super::Frame;
use nalgebra::Vector3;
use std::f64::consts::{FRAC_PI_2, PI};

/// Whether `robot` has the UR structure [`ur_ik`] solves (base and tool frames included
/// in the target are not supported: both must be the identity).
pub fn is_ur_structure(robot: &Chain) -> bool {
    let d = robot.dh();
    let alpha = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
    robot.convention() == Some(DhConvention::Standard)
        && d.len() == 6
        && d.iter().zip(alpha).all(|(r, a)| (r.alpha - a).abs() < 1e-12 && r.theta_offset == 0.0)
        && d[0].a == 0.0
        && d[1].d == 0.0
        && d[2].d == 0.0
        && d[3].a == 0.0
        && d[4].a == 0.0
        && d[5].a == 0.0
        && d[5].d != 0.0
        && d[1].a != 0.0
        && d[2].a != 0.0
        && *robot.base() == Frame::identity()
        && *robot.tool() == Frame::identity()
}

fn inverse(f: &Frame) -> Frame {
    let rt = f.rot.transpose();
    Frame { rot: rt, pos: -(rt * f.pos) }
}

/// All closed-form solutions of pose `t` (at most 8, written to `out`); their number. The
/// robot must satisfy [`is_ur_structure`] (else 0). Joint limits are not applied.
pub fn ur_ik(robot: &Chain, t: &Frame, out: &mut [[f64; 6]; 8]) -> usize {
    if !is_ur_structure(robot) {
        return 0;
    }
    let rows: Vec<DhCached> = robot.dh().iter().map(DhCached::new).collect();
    let dh = |j: usize, q: f64| rows[j].transform(DhConvention::Standard, q);
    let (d4, d6) = (rows[3].d, rows[5].d);
    let (a2, a3) = (rows[1].a, rows[2].a);
    let (x, y, z) = (t.rot.column(0), t.rot.column(1), t.rot.column(2));
    // The wrist centre p05 is d4 from the plane of links 2–3 along z1 = (s1, −c1, 0).
    let p05 = t.pos - d6 * z.into_owned();
    let rho = p05[0].hypot(p05[1]);
    if rho < d4.abs() || rho == 0.0 {
        return 0;
    }
    let psi = p05[1].atan2(p05[0]);
    let asn = (d4 / rho).asin();
    let mut count = 0;
    for th1 in [psi + asn, psi + PI - asn] {
        let (s1, c1) = th1.sin_cos();
        // z1 seen from the hand: (s5·c6, −s5·s6, c5).
        let v = Vector3::new(x[0] * s1 - x[1] * c1, y[0] * s1 - y[1] * c1, z[0] * s1 - z[1] * c1);
        let c5 = v[2].clamp(-1.0, 1.0);
        for th5 in [c5.acos(), -c5.acos()] {
            let s5 = th5.sin();
            // At s5 = 0 (joints 2–4 parallel to 6) θ6 is free: take 0.
            let th6 = if s5.abs() < 1e-12 { 0.0 } else { (-v[1] / s5).atan2(v[0] / s5) };
            // Frame 1 → 4: the planar 2-link arm plus the rotation θ2 + θ3 + θ4 about z1.
            let t14 = inverse(&dh(0, th1)).mul(t).mul(&inverse(&dh(5, th6))).mul(&inverse(&dh(4, th5)));
            let (px, py) = (t14.pos[0], t14.pos[1]);
            let c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
            if c3.abs() > 1.0 + 1e-9 {
                continue;
            }
            let c3 = c3.clamp(-1.0, 1.0);
            for th3 in [c3.acos(), -c3.acos()] {
                let s3 = th3.sin();
                let th2 = py.atan2(px) - (a3 * s3).atan2(a2 + a3 * c3);
                let th234 = t14.rot[(1, 0)].atan2(t14.rot[(0, 0)]);
                let th4 = th234 - th2 - th3;
                out[count] = [th1, th2, th3, th4, th5, th6].map(wrap_angle);
                count += 1;
            }
        }
    }
    count
}
