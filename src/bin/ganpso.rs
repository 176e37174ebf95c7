//! `ganpso`: the standalone command line (feature "cli"), for batch work without Python.
//! Everything but Ctrl-C handling lives in `ganpso_rs::cli`, shared with `pip install .`'s
//! `ganpso` console script.

use ganpso_rs::cancel;
use ganpso_rs::cli::{run, Hooks, Outcome};
use std::process::ExitCode;

fn main() -> ExitCode {
    // Ctrl-C sets the cancel flag every long loop reads (a training saves its checkpoint
    // first; the command exits 130); a second Ctrl-C exits at once.
    let _ = ctrlc::set_handler(|| {
        if cancel::requested() {
            std::process::exit(130);
        }
        cancel::request();
    });
    let hooks = Hooks { stop: Box::new(cancel::requested) };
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
