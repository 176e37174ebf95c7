//! `ganpso`: batch dataset generation, training, evaluation and solving from the shell.
//! Calls the same public API as Python; no logic of its own beyond argument handling.
#![allow(clippy::too_many_arguments)]

use clap::{Parser, Subcommand};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::evaluate::evaluate_with;
use ganpso_rs::gan::{self, TrainConfig};
use ganpso_rs::robot::preset;
use ganpso_rs::solver::{solve, Refine, SolveConfig};
use ganpso_rs::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(name = "ganpso", version, about = "Learned, collision-free IK: GAN + PSO (batch CLI)")]
struct Cli {
    /// Print a machine-readable JSON summary on stdout.
    #[arg(long, global = true)]
    json: bool,
    /// No progress bar.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate a dataset (.npz).
    Dataset {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        robot: Option<String>,
        #[arg(long)]
        n: Option<usize>,
        #[arg(long)]
        seed: Option<u64>,
        /// Keep colliding samples.
        #[arg(long)]
        allow_collisions: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Train a model; checkpoints to OUT.ckpt, Ctrl-C saves one before exiting.
    Train {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Dataset file; default: generate from the config's [dataset] section.
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        epochs: Option<usize>,
        #[arg(long)]
        seed: Option<u64>,
        /// Write a checkpoint every N epochs (0 = only at the end / on Ctrl-C).
        #[arg(long, default_value_t = 100)]
        checkpoint_every: usize,
        /// Continue from OUT.ckpt.
        #[arg(long)]
        resume: bool,
    },
    /// Evaluate a model on held-out targets (raw generator and refined solver).
    Eval {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long)]
        n: Option<usize>,
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long)]
        n_solutions: Option<usize>,
        /// Exploration seeds per found solution (0 = off).
        #[arg(long, default_value_t = 8)]
        explore: usize,
    },
    /// Solve IK for targets given as X,Y,Z (metres).
    Solve {
        #[arg(long)]
        model: PathBuf,
        /// A target "x,y,z"; repeat for several.
        #[arg(long = "x", required = true, allow_hyphen_values = true)]
        targets: Vec<String>,
        #[arg(long, default_value_t = 8)]
        n_solutions: usize,
        #[arg(long, default_value = "pso")]
        refine: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// A run configuration file (TOML); every section optional, defaults reproduce the paper.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct RunConfig {
    robot: String,
    dataset: DatasetSection,
    train: TrainConfig,
    eval: EvalSection,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct DatasetSection {
    n: usize,
    seed: u64,
    collision_free: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct EvalSection {
    n: usize,
    seed: u64,
    n_solutions: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            robot: "paper-arm".into(),
            dataset: DatasetSection::default(),
            train: TrainConfig::default(),
            eval: EvalSection::default(),
        }
    }
}
impl Default for DatasetSection {
    fn default() -> Self {
        DatasetSection { n: 7200, seed: 0, collision_free: true }
    }
}
impl Default for EvalSection {
    fn default() -> Self {
        EvalSection { n: 1000, seed: 999, n_solutions: 8 }
    }
}

fn load_config(path: Option<&Path>) -> Result<RunConfig> {
    let Some(path) = path else { return Ok(RunConfig::default()) };
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let cfg: RunConfig = toml::from_str(&text).map_err(|e| Error::Config {
        key: e.message().split('`').nth(1).unwrap_or("?").to_string(),
        reason: format!("{}: {e}", path.display()),
    })?;
    cfg.train.validate().map_err(|e| match e {
        Error::Config { key, reason } => {
            Error::Config { key: format!("train.{key}"), reason: format!("{}: {reason}", path.display()) }
        }
        other => other,
    })?;
    Ok(cfg)
}

fn ckpt_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".ckpt");
    PathBuf::from(s)
}

fn print_json(v: &impl Serialize) {
    println!("{}", serde_json::to_string_pretty(v).expect("summary serialises"));
}

fn cmd_dataset(
    cli: &Cli,
    config: Option<PathBuf>,
    robot: Option<String>,
    n: Option<usize>,
    seed: Option<u64>,
    allow: bool,
    out: &Path,
) -> Result<()> {
    let cfg = load_config(config.as_deref())?;
    let name = robot.unwrap_or(cfg.robot);
    let robot = preset(&name)?;
    let n = n.unwrap_or(cfg.dataset.n);
    let seed = seed.unwrap_or(cfg.dataset.seed);
    let t = std::time::Instant::now();
    let ds = Dataset::generate(&robot, n, seed, cfg.dataset.collision_free && !allow)?;
    ds.save(out)?;
    let summary = serde_json::json!({"robot": name, "n": ds.len(), "seed": seed, "collision_free": ds.collision_free, "out": out, "seconds": t.elapsed().as_secs_f64()});
    if cli.json {
        print_json(&summary);
    } else {
        eprintln!(
            "wrote {} samples of {name} to {} in {:.3} s",
            ds.len(),
            out.display(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn cmd_train(
    cli: &Cli,
    config: Option<PathBuf>,
    data: Option<PathBuf>,
    out: &Path,
    epochs: Option<usize>,
    seed: Option<u64>,
    every: usize,
    resume: bool,
) -> Result<bool> {
    let mut cfg = load_config(config.as_deref())?;
    if let Some(e) = epochs {
        cfg.train.epochs = e;
    }
    if let Some(s) = seed {
        cfg.train.seed = s;
    }
    cfg.train.validate()?;
    let robot = preset(&cfg.robot)?;
    let ds = match &data {
        Some(p) => {
            let mut d = Dataset::load(p)?;
            if d.robot.is_empty() {
                d.robot = robot.name().to_string();
            }
            d.check_robot(&robot).map_err(|e| Error::file(p, e.to_string()))?;
            d
        }
        None => Dataset::generate(&robot, cfg.dataset.n, cfg.dataset.seed, cfg.dataset.collision_free)?,
    };
    let ckpt = ckpt_path(out);
    if !resume && ckpt.exists() {
        std::fs::remove_file(&ckpt).map_err(|source| Error::Io { path: ckpt.clone(), source })?;
    }
    if resume && !ckpt.exists() {
        return Err(Error::file(&ckpt, "no checkpoint to resume from"));
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst));
    }
    let total = cfg.train.epochs;
    let bar =
        if cli.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[{bar:30}] epoch {pos}/{len} {msg} {elapsed_precise} ETA {eta}",
        )
        .expect("template")
        .progress_chars("#>-"),
    );
    let (model, state) = gan::train_checkpointed(&robot, &ds, &cfg.train, &ckpt, every, &mut |r| {
        bar.set_position(r.epoch as u64);
        bar.set_message(format!("D {:.3} G {:.3} val {:.2} mm", r.d_loss, r.g_loss, r.val_error * 1e3));
        !stop.load(Ordering::SeqCst)
    })?;
    bar.finish_and_clear();
    let interrupted = state.epoch < total;
    if !interrupted {
        gan::save(&model, None, out)?;
    }
    let h = &model.history;
    let summary = serde_json::json!({
        "robot": robot.name(), "mode": cfg.train.mode.name(), "epochs": state.epoch, "target_epochs": total,
        "interrupted": interrupted, "checkpoint": ckpt, "model": if interrupted { None } else { Some(out) },
        "train_seconds": h.time.last().copied().unwrap_or(0.0),
        "val_error_mm": h.val_error.last().map(|v| v * 1e3),
        "d_loss": h.d_loss.last(), "g_loss": h.g_loss.last(),
    });
    if cli.json {
        print_json(&summary);
    } else if interrupted {
        eprintln!(
            "interrupted at epoch {}; checkpoint saved to {} (continue with --resume)",
            state.epoch,
            ckpt.display()
        );
    } else {
        eprintln!(
            "trained {} epochs in {:.1} s; validation error {:.3} mm; model saved to {}",
            state.epoch,
            h.time.last().copied().unwrap_or(0.0),
            h.val_error.last().copied().unwrap_or(f64::NAN) * 1e3,
            out.display()
        );
    }
    Ok(!interrupted)
}

fn cmd_eval(
    cli: &Cli,
    model: &Path,
    config: Option<PathBuf>,
    data: Option<PathBuf>,
    n: Option<usize>,
    seed: Option<u64>,
    k: Option<usize>,
    explore: usize,
) -> Result<()> {
    let cfg = load_config(config.as_deref())?;
    let (m, _) = gan::load(model)?;
    let x = match &data {
        Some(p) => Dataset::load(p)?.x,
        None => Dataset::generate(&m.robot, n.unwrap_or(cfg.eval.n), seed.unwrap_or(cfg.eval.seed), true)?.x,
    };
    let sc = SolveConfig { n_solutions: k.unwrap_or(cfg.eval.n_solutions), explore, ..Default::default() };
    let ev = evaluate_with(&m, &x, &sc)?;
    if cli.json {
        print_json(&ev);
    } else {
        println!("| {:<28} | {:>12} | {:>12} |", format!("{} targets", ev.targets), "raw G", "GAN-PSO solve");
        println!("|{:-<30}|{:-<14}|{:-<14}|", "", "", "");
        let row = |name: &str, a: f64, b: f64| println!("| {name:<28} | {a:>12.4e} | {b:>12.4e} |");
        row("mean error (mm)", ev.raw.mean_mm, ev.refined.mean_mm);
        row("max error (mm)", ev.raw.max_mm, ev.refined.max_mm);
        row("GRMSE (% of reach)", ev.raw.grmse_percent, ev.refined.grmse_percent);
        row("collision rate", ev.raw.collision_rate, ev.refined.collision_rate);
        row("branch coverage", ev.raw.coverage, ev.refined.coverage);
        row("centroid gap (mm)", ev.raw.centroid_gap_mm, ev.refined.centroid_gap_mm);
        println!(
            "reachable {:.4}, solutions/target {:.2}, unflagged collisions {}, solve {:.1} µs/target",
            ev.reachable_fraction,
            ev.mean_solutions,
            ev.unflagged_collisions,
            ev.solve_seconds / ev.targets as f64 * 1e6
        );
    }
    Ok(())
}

fn parse_target(s: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim().parse::<f64>().map_err(|_| Error::invalid("--x", format!("{s:?} is not \"x,y,z\"")))
        })
        .collect::<Result<_>>()?;
    if v.len() != 3 {
        return Err(Error::invalid("--x", format!("{s:?} is not \"x,y,z\"")));
    }
    Ok([v[0], v[1], v[2]])
}

fn cmd_solve(cli: &Cli, model: &Path, targets: &[String], k: usize, refine: &str, seed: u64) -> Result<()> {
    let (m, _) = gan::load(model)?;
    let x: Vec<f64> = targets.iter().map(|s| parse_target(s)).collect::<Result<Vec<_>>>()?.concat();
    let refine: Refine = refine.parse()?;
    let sol = solve(&m, &x, &SolveConfig { n_solutions: k, refine, seed, ..Default::default() })?;
    let d = m.dof();
    let mut out = Vec::new();
    for i in 0..sol.n {
        let rows: Vec<_> = (0..k)
            .filter(|&s| !sol.q[(i * k + s) * d].is_nan())
            .map(|s| {
                let r = i * k + s;
                serde_json::json!({"q": &sol.q[r * d..(r + 1) * d], "error_m": sol.error[r], "collision": sol.collision[r], "valid": sol.valid[r]})
            })
            .collect();
        out.push(
            serde_json::json!({"x": &x[3 * i..3 * i + 3], "reachable": sol.reachable[i], "solutions": rows}),
        );
    }
    if cli.json {
        print_json(&out);
    } else {
        for t in &out {
            println!("target {} reachable={}", t["x"], t["reachable"]);
            for s in t["solutions"].as_array().unwrap() {
                println!(
                    "  q = {}  error = {:.3e} m  collision = {}",
                    s["q"],
                    s["error_m"].as_f64().unwrap_or(f64::NAN),
                    s["collision"]
                );
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match &cli.cmd {
        Cmd::Dataset { config, robot, n, seed, allow_collisions, out } => {
            cmd_dataset(&cli, config.clone(), robot.clone(), *n, *seed, *allow_collisions, out).map(|_| true)
        }
        Cmd::Train { config, data, out, epochs, seed, checkpoint_every, resume } => {
            cmd_train(&cli, config.clone(), data.clone(), out, *epochs, *seed, *checkpoint_every, *resume)
        }
        Cmd::Eval { model, config, data, n, seed, n_solutions, explore } => {
            cmd_eval(&cli, model, config.clone(), data.clone(), *n, *seed, *n_solutions, *explore)
                .map(|_| true)
        }
        Cmd::Solve { model, targets, n_solutions, refine, seed } => {
            cmd_solve(&cli, model, targets, *n_solutions, refine, *seed).map(|_| true)
        }
    };
    match res {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(130),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
