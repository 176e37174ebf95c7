#![doc = include_str!("../README.md")]
#![deny(clippy::too_many_lines, clippy::too_many_arguments)]
// The layers, lowest first. A module may use only modules of earlier layers; `|` separates
// peers of one layer, which do not use each other. `tests/layers.rs` reads this line and
// fails on any import against it (ARCHITECTURE.md explains each layer).
// LAYERS: error -> limits | cancel -> rng -> io -> nn | kinematics -> collision -> robot -> urdf -> dataset -> metrics -> pso -> refine -> gan -> solver -> evaluate | trajectory | tune -> cli -> python

// Layer 0: foundations.
pub mod cancel;
pub mod error;
pub mod io;
pub mod limits;
pub mod rng;
// Layer 1: independent cores.
pub mod kinematics;
pub mod nn;
// Layer 2-3: geometry, then the robot (chain + geometry).
pub mod collision;
pub mod robot;
pub mod urdf;
// Layer 4: data and metrics.
pub mod dataset;
pub mod metrics;
// Layer 5-6: the generic swarm, then IK refinement on top of it.
pub mod pso;
pub mod refine;
// Layer 7-8: the learned model, then the solver.
pub mod gan;
pub mod solver;
// Layer 9: what uses the solver.
pub mod evaluate;
pub mod trajectory;
pub mod tune;
// Layer 10: the command line (the binary and the Python console script share it).
#[cfg(feature = "cli-core")]
pub mod cli;

pub use error::{Error, Result};
pub use robot::{preset, Robot};

/// The Python extension allocates with mimalloc (the Rust side only; Python's own objects
/// keep CPython's allocator). A one-pose solve makes a dozen small allocations (the sampler's
/// buffers, candidates, the result's vectors, the targets' copy), and glibc's malloc/free were
/// ~20 % of an answered-at-once call from Python in a profile. A library used from Rust leaves
/// the choice to its binary, so only the `python` build sets it.
#[cfg(feature = "python")]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[cfg(feature = "python")]
mod python;
