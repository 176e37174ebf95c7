//! A serialisable description of a robot (for model files and configs).

use super::Robot;
use crate::collision::CollisionModel;
use crate::kinematics::{Chain, DhConvention, DhRow, Frame, JointDef};
use crate::Error;
use crate::Result;
use serde::{Deserialize, Serialize};

/// Everything needed to rebuild a [`Robot`] exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    pub name: String,
    /// DH chains: the convention and table. General chains (URDF) leave both out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convention: Option<DhConvention>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dh: Vec<DhRow>,
    /// General chains: the joints (origin + axis each).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joints: Vec<JointDef>,
    /// General chains: the name of the base frame.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub base_link: String,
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
            joints: self.joints().to_vec(),
            base_link: if self.joints().is_empty() { String::new() } else { self.link_names()[0].clone() },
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
        let chain = match (s.convention, s.joints.is_empty()) {
            (Some(conv), true) => Chain::new(
                s.name.clone(),
                conv,
                s.dh.clone(),
                Some(s.limits.clone()),
                Some(base),
                Some(tool),
            )?,
            (None, false) if s.dh.is_empty() => Chain::from_joints(
                s.name.clone(),
                s.base_link.clone(),
                s.joints.clone(),
                Some(base),
                Some(tool),
            )?,
            _ => {
                return Err(Error::invalid(
                    "robot description",
                    "needs either a DH convention + table or a list of joints, not both",
                ))
            }
        };
        let mut r = Robot::from_chain(chain).with_reach(s.reach)?;
        r.set_collision(s.collision.clone().validated(r.dof())?)?;
        Ok(r)
    }
}

impl RobotSpec {
    /// A 64-bit FNV-1a hash of the kinematic and self-collision description (everything but
    /// the name and the environment), hex: robots with one hash compute the same FK and
    /// self-collisions.
    pub fn description_hash(&self) -> String {
        let mut unnamed = self.clone();
        unnamed.name.clear();
        // The environment (ground, obstacles) is not part of the robot.
        unnamed.collision.obstacles.clear();
        unnamed.collision.ground = None;
        let text = serde_json::to_string(&unnamed).unwrap_or_default();
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}
