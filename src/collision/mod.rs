//! Self-collision and environment collision of an arm modelled as link capsules, posed by
//! the frames of a [`crate::kinematics::Chain`] (the robot layer above joins the two).
//!
//! Each body (one per link, plus an optional base column) is a set of capsules whose
//! segment ends are points fixed in the DH frames. A configuration collides when the signed
//! clearance of any *checked* pair is negative: body–body pairs not allowed by the
//! allowed-collision matrix, each body against the ground plane (unless exempt), and each
//! body against every obstacle. Segment distances come from parry3d-f64; the conversion
//! to parry's math types stays inside this module.

mod distance;
mod model;
mod query;

pub use distance::segment_distance;
pub use model::{Body, CollisionModel, FramePoint, Obstacle, ObstacleShape};
pub use query::{AxisPoint, ClosestPair, Contact, Witness};
