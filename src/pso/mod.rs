//! Generic particle-swarm minimiser (paper eqs. 35–36, with inertia).
//!
//! Per particle and dimension, with `r_p, r_g ~ U[0, 1)` drawn fresh each time (the two
//! 32-bit halves of one 64-bit draw):
//!
//! ```text
//! v ← w·v + c_p·r_p·(p_best − x) + c_g·r_g·(g_best − x),   v clamped to ±velocity_clamp·(upper − lower)
//! x ← x + v,                                                x clamped to the box
//! ```
//!
//! Design choices:
//! - **Synchronous global best**: every particle of an iteration moves towards the same
//!   `g_best` (the one known before the move), so the whole swarm is scored in one
//!   [`BatchObjective::evaluate`] call.
//! - **Bounds are absorbing walls**: a coordinate leaving the box is clamped onto the wall and
//!   that velocity component is set to zero, so the particle does not keep pushing outwards.
//!   Every evaluated position therefore lies inside the box.
//! - **NaN costs count as +inf** and never become a personal or global best.
//! - **Determinism**: particle `i` of swarm `s` draws all its numbers from its own generator
//!   `crate::rng::stream(seed, s, i)`, kept for the whole run, and ties for the global best go
//!   to the lowest particle index; results do not depend on the number of threads.
//! - **Iteration count**: `history[0]` is the best of the initial swarm, `history[t]` the best
//!   after update `t`; a run of `n` updates costs `(n + 1)·particles` evaluations.

mod config;
mod objectives;
mod swarm;

#[cfg(test)]
mod tests;

pub use config::{Bounds, PsoConfig, PsoResult};
pub use objectives::{builtin_bounds, BatchFn, BatchObjective, Builtin, PerParticle};
pub use swarm::{minimize, minimize_many, minimize_many_with, minimize_seq, Problem, Swarm};
