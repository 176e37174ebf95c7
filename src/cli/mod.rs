//! The `ganpso` command line (feature `cli`), shared by the standalone binary and by the
//! console script of the Python package (`_core.cli_main`). It parses arguments, calls the
//! library and prints; [`run`] returns what the caller should do next ([`Outcome`]).

mod commands;
mod motion;
mod robot_info;
pub mod run_config;

pub use run_config::{DatasetSection, EvalSection, RunConfig, SweepFile};

use crate::Result;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// What the front end supplies: `stop()` is polled after each epoch (both front ends:
/// `crate::cancel::requested`, which Ctrl-C sets; the long loops also read that flag and
/// stop inside their work); a stopped training saves its checkpoint and exits 130.
pub struct Hooks {
    pub stop: Box<dyn Fn() -> bool + Send + Sync>,
}

impl Hooks {
    /// Hooks that never stop.
    pub fn none() -> Self {
        Hooks { stop: Box::new(|| false) }
    }
}

/// The result of a command line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Done: exit with this status (0 ok, 2 usage error, 130 interrupted).
    Exit(u8),
    /// A command implemented in Python (`reproduce`, `sweep`): run its module's `main` with
    /// these arguments.
    Python { command: String, args: Vec<String> },
}

#[derive(Parser)]
#[command(name = "ganpso", version, about = "Learned, collision-free IK: GAN + PSO")]
struct Cli {
    #[command(flatten)]
    out: Output,
    #[command(subcommand)]
    cmd: Cmd,
}

/// Flags of every command.
#[derive(Args, Clone, Copy)]
pub(crate) struct Output {
    /// Print a machine-readable JSON summary on stdout.
    #[arg(long, global = true)]
    pub json: bool,
    /// No progress bar.
    #[arg(long, global = true)]
    pub quiet: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate a dataset (.npz).
    Dataset(commands::DatasetArgs),
    /// Train a model; checkpoints to OUT.ckpt, Ctrl-C saves one before exiting.
    Train(commands::TrainArgs),
    /// Evaluate a model on held-out targets (raw generator and refined solver).
    Eval(commands::EvalArgs),
    /// Solve IK for targets given as X,Y,Z (metres).
    Solve(commands::SolveArgs),
    /// A joint trajectory along a straight line or a waypoints file (positions or poses).
    Trajectory(motion::TrajectoryArgs),
    /// Tune learning rate and hidden width with a swarm (the paper's Algorithm 2).
    Tune(motion::TuneArgs),
    /// Describe a robot (preset or URDF): joints, limits, links, capsules, allowed pairs.
    #[command(subcommand)]
    Robot(robot_info::RobotCmd),
    /// The paper's experiments, tables and figures (Python package; see --help).
    #[command(disable_help_flag = true)]
    Reproduce(Delegated),
    /// Many trainings from a JSON/TOML list of configs (Python package; see --help).
    #[command(disable_help_flag = true)]
    Sweep(Delegated),
}

/// Arguments handed to the Python implementation unparsed.
#[derive(Args)]
struct Delegated {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<String>,
}

/// Runs the command line `argv` (without the program name).
pub fn run(argv: Vec<String>, hooks: &Hooks) -> Result<Outcome> {
    let cli = match Cli::try_parse_from(std::iter::once("ganpso".to_string()).chain(argv)) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return Ok(Outcome::Exit(if e.use_stderr() { 2 } else { 0 }));
        }
    };
    let out = cli.out;
    let done = |r: Result<()>| r.map(|()| Outcome::Exit(0));
    let outcome = match cli.cmd {
        Cmd::Dataset(a) => done(commands::dataset(out, &a)),
        Cmd::Train(a) => commands::train(out, &a, hooks).map(|ok| Outcome::Exit(if ok { 0 } else { 130 })),
        Cmd::Eval(a) => done(commands::eval(out, &a)),
        Cmd::Solve(a) => done(commands::solve(out, &a)),
        Cmd::Trajectory(a) => done(motion::trajectory(out, &a)),
        Cmd::Tune(a) => done(motion::tune(out, &a)),
        Cmd::Robot(c) => done(robot_info::run(out, &c)),
        Cmd::Reproduce(d) => Ok(delegated("reproduce", out, d)),
        Cmd::Sweep(d) => Ok(delegated("sweep", out, d)),
    };
    match outcome {
        // Ctrl-C (`crate::cancel`) in a command other than train: nothing was written.
        Err(crate::Error::Cancelled { what }) => {
            eprintln!("interrupted ({what})");
            Ok(Outcome::Exit(130))
        }
        other => other,
    }
}

fn delegated(command: &str, out: Output, d: Delegated) -> Outcome {
    let mut args = d.args;
    if out.quiet && command == "reproduce" {
        args.push("--no-progress".into());
    }
    Outcome::Python { command: command.into(), args }
}

/// `OUT.ckpt`: where `train --out OUT` checkpoints.
pub fn checkpoint_path(out: &std::path::Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".ckpt");
    PathBuf::from(s)
}

/// A progress bar on stderr (hidden with `--quiet`).
fn bar(out: Output, len: Option<u64>, template: &str) -> indicatif::ProgressBar {
    let bar = match (out.quiet, len) {
        (true, _) => return indicatif::ProgressBar::hidden(),
        (false, Some(n)) => indicatif::ProgressBar::new(n),
        (false, None) => indicatif::ProgressBar::new_spinner(),
    };
    let style = indicatif::ProgressStyle::with_template(template).expect("template").progress_chars("#>-");
    bar.set_style(style);
    if len.is_none() {
        bar.enable_steady_tick(std::time::Duration::from_millis(120));
    }
    bar
}

fn print_json(v: &impl serde::Serialize) {
    println!("{}", serde_json::to_string_pretty(v).expect("summary serialises"));
}
