//! Ctrl-C during long calls: the work runs on a worker thread with the GIL released while
//! the calling (main) thread polls `py.check_signals()` every [`POLL`]. A pending
//! KeyboardInterrupt sets [`crate::cancel`]'s flag, the worker's loops stop at their next
//! check, the flag is cleared once the worker has returned, and the KeyboardInterrupt (or
//! whatever the signal handler raised) is re-raised. Python signal handlers only run on the
//! main thread, so polling from the caller — not from inside the work — is what makes this
//! work; from another thread `check_signals` is a no-op and the call simply runs.

use pyo3::prelude::*;
use std::sync::mpsc;
use std::time::Duration;

/// How often the caller looks for a pending signal.
const POLL: Duration = Duration::from_millis(25);

/// Runs `work` with the GIL released and Ctrl-C honoured (see the module doc). With
/// `inline` (tiny inputs, where a thread would cost more than the work) it runs on this
/// thread without polling. The worker may attach to Python itself (callbacks).
pub fn interruptible<T, F>(py: Python<'_>, inline: bool, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> T + Send,
{
    if inline {
        return Ok(py.detach(work));
    }
    let (out, signal) = py.detach(|| {
        std::thread::scope(|s| {
            let (done_tx, done_rx) = mpsc::channel::<()>();
            let worker = s.spawn(move || {
                let out = work();
                let _ = done_tx.send(());
                out
            });
            let mut signal: Option<PyErr> = None;
            // A panic in the worker drops the sender: Disconnected ends the wait as well.
            while let Err(mpsc::RecvTimeoutError::Timeout) = done_rx.recv_timeout(POLL) {
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        crate::cancel::request();
                        signal = Some(e);
                    }
                }
            }
            let out = worker.join();
            if signal.is_some() {
                crate::cancel::reset();
            }
            (out, signal)
        })
    });
    let out = out.unwrap_or_else(|p| std::panic::resume_unwind(p));
    match signal {
        Some(e) => Err(e),
        None => Ok(out),
    }
}
