//! Cooperative cancellation: one process-wide flag that the long loops (dataset blocks,
//! solver targets, swarm iterations, training batches, trajectories) read at bounded
//! intervals; when it is set they stop with [`Error::Cancelled`] and return nothing
//! half-made. The Python bindings set it when Ctrl-C arrives (`py.check_signals`), the CLI from
//! its signal handler. A relaxed atomic load: cheap enough for every iteration.

use crate::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};

static CANCELLED: AtomicBool = AtomicBool::new(false);

/// Asks every running loop to stop.
pub fn request() {
    CANCELLED.store(true, Ordering::Relaxed);
}

/// Clears the flag (before new work starts).
pub fn reset() {
    CANCELLED.store(false, Ordering::Relaxed);
}

/// Whether cancellation was requested.
#[inline]
pub fn requested() -> bool {
    CANCELLED.load(Ordering::Relaxed)
}

/// `Err(Cancelled)` naming `what` once cancellation was requested.
#[inline]
pub fn check(what: &str) -> Result<()> {
    if requested() {
        Err(Error::Cancelled { what: what.to_string() })
    } else {
        Ok(())
    }
}
