//! `dataset`, `train`, `eval`, `solve`: parse, call the library, print.

use super::{bar, checkpoint_path, print_json, Hooks, Output, RunConfig};
use crate::dataset::Dataset;
use crate::evaluate::evaluate_with;
use crate::gan::{self, Checkpointing};
use crate::robot::Robot;
use crate::solver::{solve as solve_targets, Refine, SolveConfig};
use crate::{Error, Result};
use clap::Args;
use std::path::{Path, PathBuf};

/// Which robot: a preset name or a `.urdf` file (overrides the config's `robot`).
#[derive(Args, Clone, Default)]
pub(crate) struct RobotArgs {
    /// A preset (paper-arm, puma560, ur5, panda) or a .urdf file.
    #[arg(long)]
    pub robot: Option<String>,
    #[command(flatten)]
    pub urdf: UrdfFlags,
}

/// The URDF options a command line can set.
#[derive(Args, Clone, Default)]
pub(crate) struct UrdfFlags {
    /// URDF: the last link of the chain (needed when the tree has several leaves).
    #[arg(long)]
    pub tip_link: Option<String>,
    /// URDF: the first link of the chain (default: the root).
    #[arg(long)]
    pub base_link: Option<String>,
    /// URDF: a folder holding `package://NAME/...` packages (repeatable).
    #[arg(long = "package-dir")]
    pub package_dirs: Vec<PathBuf>,
}

impl RobotArgs {
    /// The config with these flags applied, and its robot loaded.
    pub fn robot(&self, cfg: &mut RunConfig) -> Result<Robot> {
        if let Some(r) = &self.robot {
            cfg.robot = r.clone();
        }
        cfg.tip_link = self.urdf.tip_link.clone().or(cfg.tip_link.take());
        cfg.base_link = self.urdf.base_link.clone().or(cfg.base_link.take());
        cfg.package_dirs.extend(self.urdf.package_dirs.iter().cloned());
        cfg.robot_source().load()
    }
}

#[derive(Args)]
pub(crate) struct DatasetArgs {
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArgs,
    #[arg(long)]
    n: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// Keep colliding samples.
    #[arg(long)]
    allow_collisions: bool,
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
pub(crate) struct TrainArgs {
    #[arg(long)]
    config: Option<PathBuf>,
    /// Dataset file; default: generate from the config's [dataset] section.
    #[arg(long)]
    data: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    robot: RobotArgs,
    #[arg(long)]
    epochs: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// Write a checkpoint every N epochs (0 = only at the end / on Ctrl-C).
    #[arg(long, default_value_t = 100)]
    checkpoint_every: usize,
    /// Continue from OUT.ckpt (required when it exists; an error when it does not).
    #[arg(long)]
    resume: bool,
}

#[derive(Args)]
pub(crate) struct EvalArgs {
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
}

#[derive(Args)]
pub(crate) struct SolveArgs {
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
}

pub(crate) fn dataset(out: Output, a: &DatasetArgs) -> Result<()> {
    let mut cfg = RunConfig::load_or_default(a.config.as_deref())?;
    let robot = a.robot.robot(&mut cfg)?;
    let name = robot.name().to_string();
    let n = a.n.unwrap_or(cfg.dataset.n);
    let seed = a.seed.unwrap_or(cfg.dataset.seed);
    let t = std::time::Instant::now();
    let ds = Dataset::generate(&robot, n, seed, cfg.dataset.collision_free && !a.allow_collisions)?;
    ds.save(&a.out)?;
    let secs = t.elapsed().as_secs_f64();
    if out.json {
        print_json(
            &serde_json::json!({"robot": name, "n": ds.len(), "seed": seed, "collision_free": ds.collision_free, "out": a.out, "seconds": secs}),
        );
    } else {
        eprintln!("wrote {} samples of {name} to {} in {secs:.3} s", ds.len(), a.out.display());
    }
    Ok(())
}

/// The dataset file `path` (checked against `robot` by the core), else the config's
/// `[dataset]` generated.
pub(crate) fn training_data(path: Option<&Path>, robot: &Robot, cfg: &RunConfig) -> Result<Dataset> {
    match path {
        Some(p) => {
            let d = Dataset::load(p, Some(robot))?;
            // `load` checked the robot of a file with meta; this refuses one without (no name).
            d.check_robot(robot).map_err(|e| Error::file(p, e.to_string()))?;
            Ok(d)
        }
        None => Dataset::generate(robot, cfg.dataset.n, cfg.dataset.seed, cfg.dataset.collision_free),
    }
}

/// Trains; `Ok(false)` when stopped (the checkpoint is saved, no model is written).
pub(crate) fn train(out: Output, a: &TrainArgs, hooks: &Hooks) -> Result<bool> {
    let mut cfg = RunConfig::load_or_default(a.config.as_deref())?;
    cfg.train.epochs = a.epochs.unwrap_or(cfg.train.epochs);
    cfg.train.seed = a.seed.unwrap_or(cfg.train.seed);
    cfg.train.validate()?;
    let robot = a.robot.robot(&mut cfg)?;
    let ds = training_data(a.data.as_deref(), &robot, &cfg)?;
    let ckpt = checkpoint_path(&a.out);
    let total = cfg.train.epochs;
    let bar = bar(out, Some(total as u64), "[{bar:30}] epoch {pos}/{len} {msg} {elapsed_precise} ETA {eta}");
    let plan = Checkpointing { path: &ckpt, every: a.checkpoint_every, resume: a.resume };
    let (model, state) = gan::train_resumable(&robot, &ds, &cfg.train, &plan, &mut |r| {
        bar.set_position(r.epoch as u64);
        bar.set_message(format!("D {:.3} G {:.3} val {:.2} mm", r.d_loss, r.g_loss, r.val_error * 1e3));
        if r.epoch == total && cfg.train.correct_epochs > 0 {
            // What a finished run does next takes minutes, with no epochs to count.
            bar.set_message(format!("fitting the correction pass ({} epochs)", cfg.train.correct_epochs));
        }
        !(hooks.stop)()
    })?;
    bar.finish_and_clear();
    let interrupted = state.epoch < total;
    if !interrupted {
        gan::save(&model, None, &a.out)?;
    }
    let h = &model.history;
    let secs = h.time.last().copied().unwrap_or(0.0);
    if out.json {
        print_json(&serde_json::json!({
            "robot": robot.name(), "mode": cfg.train.mode.name(), "epochs": state.epoch, "target_epochs": total,
            "interrupted": interrupted, "checkpoint": ckpt, "model": if interrupted { None } else { Some(&a.out) },
            "train_seconds": secs, "val_error_mm": h.val_error.last().map(|v| v * 1e3),
            "d_loss": h.d_loss.last(), "g_loss": h.g_loss.last(),
        }));
    } else if interrupted {
        eprintln!(
            "interrupted at epoch {}; checkpoint saved to {} (continue with --resume)",
            state.epoch,
            ckpt.display()
        );
    } else {
        let val = h.val_error.last().copied().unwrap_or(f64::NAN) * 1e3;
        eprintln!(
            "trained {} epochs in {secs:.1} s; validation error {val:.3} mm; model saved to {}",
            state.epoch,
            a.out.display()
        );
    }
    Ok(!interrupted)
}

pub(crate) fn eval(out: Output, a: &EvalArgs) -> Result<()> {
    let cfg = RunConfig::load_or_default(a.config.as_deref())?;
    let (m, _) = gan::load(&a.model)?;
    let sc = SolveConfig {
        n_solutions: a.n_solutions.unwrap_or(cfg.eval.n_solutions),
        explore: a.explore,
        ..Default::default()
    };
    if m.target() == gan::Target::Pose {
        let ev = match &a.data {
            Some(p) => crate::evaluate::evaluate_dataset(&m, &Dataset::load(p, Some(&m.robot))?, &sc)?,
            None => crate::evaluate::evaluate_held_out(
                &m,
                a.n.unwrap_or(cfg.eval.n),
                a.seed.unwrap_or(cfg.eval.seed),
                &sc,
            )?,
        };
        print_json(&ev);
        return Ok(());
    }
    let x = match &a.data {
        Some(p) => Dataset::load(p, None)?.x,
        None => {
            Dataset::generate(&m.robot, a.n.unwrap_or(cfg.eval.n), a.seed.unwrap_or(cfg.eval.seed), true)?.x
        }
    };
    let spin = bar(out, None, "{spinner} evaluating {msg} {elapsed_precise}");
    spin.set_message(format!("{} targets", x.len() / 3));
    let ev = evaluate_with(&m, &x, &sc)?;
    spin.finish_and_clear();
    if out.json {
        print_json(&ev);
        return Ok(());
    }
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
    Ok(())
}

/// `"x,y,z"` (metres) → a target; `what` names the flag in errors.
pub(crate) fn parse_target(s: &str, what: &str) -> Result<[f64; 3]> {
    let bad = || Error::invalid(what, format!("{s:?} is not \"x,y,z\""));
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_>>()?;
    match v[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(bad()),
    }
}

pub(crate) fn solve(out: Output, a: &SolveArgs) -> Result<()> {
    let (m, _) = gan::load(&a.model)?;
    let x: Vec<f64> = a.targets.iter().map(|s| parse_target(s, "--x")).collect::<Result<Vec<_>>>()?.concat();
    let refine: Refine = a.refine.parse()?;
    let k = a.n_solutions;
    let sol =
        solve_targets(&m, &x, &SolveConfig { n_solutions: k, refine, seed: a.seed, ..Default::default() })?;
    let d = m.dof();
    let mut rows_out = Vec::new();
    for i in 0..sol.n {
        let rows: Vec<_> = (0..k)
            .filter(|&s| !sol.q[(i * k + s) * d].is_nan())
            .map(|s| {
                let r = i * k + s;
                serde_json::json!({"q": &sol.q[r * d..(r + 1) * d], "error_m": sol.error[r], "collision": sol.collision[r], "valid": sol.valid[r]})
            })
            .collect();
        rows_out.push(
            serde_json::json!({"x": &x[3 * i..3 * i + 3], "reachable": sol.reachable[i], "solutions": rows}),
        );
    }
    if out.json {
        print_json(&rows_out);
        return Ok(());
    }
    for t in &rows_out {
        println!("target {} reachable={}", t["x"], t["reachable"]);
        for s in t["solutions"].as_array().into_iter().flatten() {
            let err = s["error_m"].as_f64().unwrap_or(f64::NAN);
            println!("  q = {}  error = {err:.3e} m  collision = {}", s["q"], s["collision"]);
        }
    }
    Ok(())
}
