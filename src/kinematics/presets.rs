//! Built-in kinematic chains. Each table cites where its numbers come from; all SI units.
//! Their collision geometry is added a layer up, in [`crate::robot::preset`].

use super::{Chain, DhConvention, DhRow, Frame};
use crate::{Error, Result};
use std::f64::consts::{FRAC_PI_2, PI};

/// Names accepted by [`preset`].
pub const PRESETS: [&str; 4] = ["paper-arm", "puma560", "ur5", "panda"];

fn row(theta_offset: f64, d: f64, a: f64, alpha: f64) -> DhRow {
    DhRow { theta_offset, d, a, alpha }
}

/// A built-in chain by name: `paper-arm`, `puma560`, `ur5`, `panda`.
pub fn preset_chain(name: &str) -> Result<Chain> {
    let deg = PI / 180.0;
    let robot = match name {
        // Iklima et al. 2021, Table 1 and text: d1 = 30 mm, α1 = 90°, r1 = 60 mm, r2 = 90 mm.
        "paper-arm" => Chain::new(
            name,
            DhConvention::Standard,
            vec![row(0.0, 0.030, 0.0, FRAC_PI_2), row(0.0, 0.0, 0.060, 0.0), row(0.0, 0.0, 0.090, 0.0)],
            Some(vec![[-PI, PI], [-PI, PI], [-160.0 * deg, 160.0 * deg]]),
            None,
            None,
        )?
        .with_reach(0.150)?,
        // Corke, Robotics Toolbox `mdl_puma560` (standard DH, after Paul & Zhang 1986);
        // limits are the toolbox's qlim.
        "puma560" => Chain::new(
            name,
            DhConvention::Standard,
            vec![
                row(0.0, 0.0, 0.0, FRAC_PI_2),
                row(0.0, 0.0, 0.4318, 0.0),
                row(0.0, 0.15005, 0.0203, -FRAC_PI_2),
                row(0.0, 0.4318, 0.0, FRAC_PI_2),
                row(0.0, 0.0, 0.0, -FRAC_PI_2),
                row(0.0, 0.0, 0.0, 0.0),
            ],
            Some(vec![
                [-160.0 * deg, 160.0 * deg],
                [-45.0 * deg, 225.0 * deg],
                [-225.0 * deg, 45.0 * deg],
                [-110.0 * deg, 170.0 * deg],
                [-100.0 * deg, 100.0 * deg],
                [-266.0 * deg, 266.0 * deg],
            ]),
            None,
            None,
        )?,
        // Universal Robots' published DH parameters for the UR5 (standard DH), ±2π limits.
        "ur5" => Chain::new(
            name,
            DhConvention::Standard,
            vec![
                row(0.0, 0.089159, 0.0, FRAC_PI_2),
                row(0.0, 0.0, -0.425, 0.0),
                row(0.0, 0.0, -0.39225, 0.0),
                row(0.0, 0.10915, 0.0, FRAC_PI_2),
                row(0.0, 0.09465, 0.0, -FRAC_PI_2),
                row(0.0, 0.0823, 0.0, 0.0),
            ],
            Some(vec![[-2.0 * PI, 2.0 * PI]; 6]),
            None,
            None,
        )?,
        // Franka Emika Panda, the manufacturer's modified-DH table and joint limits; the
        // flange (d = 0.107 m along the last z) is the tool.
        "panda" => Chain::new(
            name,
            DhConvention::Modified,
            vec![
                row(0.0, 0.333, 0.0, 0.0),
                row(0.0, 0.0, 0.0, -FRAC_PI_2),
                row(0.0, 0.316, 0.0, FRAC_PI_2),
                row(0.0, 0.0, 0.0825, FRAC_PI_2),
                row(0.0, 0.384, -0.0825, -FRAC_PI_2),
                row(0.0, 0.0, 0.0, FRAC_PI_2),
                row(0.0, 0.0, 0.088, FRAC_PI_2),
            ],
            Some(vec![
                [-2.8973, 2.8973],
                [-1.7628, 1.7628],
                [-2.8973, 2.8973],
                [-3.0718, -0.0698],
                [-2.8973, 2.8973],
                [-0.0175, 3.7525],
                [-2.8973, 2.8973],
            ]),
            None,
            Some(Frame::translation(0.0, 0.0, 0.107)),
        )?,
        other => return Err(Error::UnknownPreset { name: other.to_string(), valid: PRESETS.join(", ") }),
    };
    Ok(robot)
}
