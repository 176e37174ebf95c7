//! Built-in robots: the kinematic presets of [`crate::kinematics::preset_chain`] with their
//! collision geometry.

use super::Robot;
use crate::collision::CollisionModel;
use crate::kinematics::preset_chain;
use crate::Result;

/// A built-in robot by name: `paper-arm`, `puma560`, `ur5`, `panda`.
pub fn preset(name: &str) -> Result<Robot> {
    let chain = preset_chain(name)?;
    let collision = match name {
        // The design's capsules of the paper's arm.
        "paper-arm" => CollisionModel::paper_arm(),
        // Uniform capsules along the DH segments, radii per link (m).
        "puma560" => CollisionModel::uniform(&chain, &[0.06, 0.05, 0.04, 0.035, 0.03, 0.03]),
        "ur5" => CollisionModel::uniform(&chain, &[0.06, 0.05, 0.04, 0.04, 0.04, 0.035]),
        "panda" => CollisionModel::uniform(&chain, &[0.06, 0.06, 0.06, 0.05, 0.05, 0.04, 0.04]),
        _ => CollisionModel::default_for(&chain),
    };
    Robot::with_collision(chain, collision)
}
