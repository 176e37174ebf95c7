//! Kinematics: DH tables (standard and modified), presets, forward kinematics, the
//! geometric Jacobian, analytic IK of `paper-arm` and of the UR structure, numeric IK and differential kinematics.
//!
//! Units are metres and radians; batches are row-major `(N, dof)` slices.

mod batch;
mod chain;
mod dh;
mod frame;
mod ik;
mod pose;
mod presets;
mod ur;

pub use batch::{
    analytic_ik_batch, check_batch, check_limits_batch, fk_batch, frames_batch, jacobian_batch,
    joint_velocities_batch, position_batch, PAR_CHUNK,
};
pub use chain::{wrap_angle, Chain, JointDef, JointType, MAX_DOF};
pub use dh::{DhConvention, DhRow};
pub use frame::Frame;
pub use ik::{dls_position, into_limits, joint_velocities, paper_arm_ik, PAPER_ARM_BRANCHES};
pub use pose::{
    dls_pose, frame_quaternion, interpolate_pose, pose_error, pose_from_matrix, pose_from_quaternion,
    project_null_space, rotation_angle, rotation_vector, weighted_sq, PosePolish, ROTATION_TOL,
};
pub use presets::{preset_chain, PRESETS};
pub use ur::{is_ur_structure, ur_ik};

#[cfg(test)]
pub(crate) mod tests;
