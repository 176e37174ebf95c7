#![doc = include_str!("../README.md")]
#![allow(clippy::too_many_arguments)]

pub mod collision;
pub mod dataset;
pub mod error;
pub mod gan;
pub mod io;
pub mod kinematics;
pub mod nn;
pub mod pso;
pub mod rng;
pub mod solver;
pub mod trajectory;

pub use error::{Error, Result};
pub use kinematics::{preset, Robot};

#[cfg(feature = "python")]
mod python;
