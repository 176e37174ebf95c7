//! A serialisable description of a robot (for model files and configs).

use super::Robot;
use crate::collision::CollisionModel;
use crate::kinematics::{DhConvention, DhRow, Frame};
use crate::Result;
use serde::{Deserialize, Serialize};

/// Everything needed to rebuild a [`Robot`] exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    pub name: String,
    pub convention: DhConvention,
    pub dh: Vec<DhRow>,
    pub limits: Vec<[f64; 2]>,
    /// Row-major 4×4.
    pub base: Vec<f64>,
    /// Row-major 4×4.
    pub tool: Vec<f64>,
    pub reach: f64,
    pub collision: CollisionModel,
}

impl Robot {
    /// The serialisable description of this robot.
    pub fn spec(&self) -> RobotSpec {
        let mut base = vec![0.0; 16];
        let mut tool = vec![0.0; 16];
        self.base().write_row_major(&mut base);
        self.tool().write_row_major(&mut tool);
        RobotSpec {
            name: self.name().to_string(),
            convention: self.convention(),
            dh: self.dh().to_vec(),
            limits: self.limits().to_vec(),
            base,
            tool,
            reach: self.reach(),
            collision: self.collision().clone(),
        }
    }

    /// Rebuilds (and re-validates) a robot from its description.
    pub fn from_spec(s: &RobotSpec) -> Result<Robot> {
        let base = Frame::from_row_major("base", &s.base)?;
        let tool = Frame::from_row_major("tool", &s.tool)?;
        let mut r = Robot::new(
            s.name.clone(),
            s.convention,
            s.dh.clone(),
            Some(s.limits.clone()),
            Some(base),
            Some(tool),
        )?
        .with_reach(s.reach)?;
        r.set_collision(s.collision.clone().validated(r.dof())?)?;
        Ok(r)
    }
}
