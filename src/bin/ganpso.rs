//! `ganpso`: the standalone command line (feature "cli"), for batch work without Python.
//! Everything but Ctrl-C handling lives in `ganpso_rs::cli`, shared with `pip install .`'s
//! `ganpso` console script.

use ganpso_rs::cli::{run, Hooks, Outcome};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

fn main() -> ExitCode {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    let hooks = Hooks { stop: Box::new(move || stop.load(Ordering::SeqCst)) };
    match run(std::env::args().skip(1).collect(), &hooks) {
        Ok(Outcome::Exit(code)) => ExitCode::from(code),
        Ok(Outcome::Python { command, .. }) => {
            eprintln!(
                "error: `{command}` needs the Python package: `pip install .`, then `ganpso {command}`"
            );
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
