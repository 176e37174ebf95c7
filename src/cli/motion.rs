//! `trajectory` and `tune`: parse, call the library, print.

use super::commands::{parse_target, training_data};
use super::{bar, print_json, Output, RunConfig};
use crate::gan;
use crate::pso::PsoConfig;
use crate::trajectory::{trajectory as follow, TrajectoryConfig};
use crate::tune::{tune as tune_swarm, TuneConfig};
use crate::{Error, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub(crate) struct TrajectoryArgs {
    #[arg(long)]
    model: PathBuf,
    /// Start of a straight line "x,y,z" (metres); with --to.
    #[arg(long, allow_hyphen_values = true, requires = "to", conflicts_with = "waypoints")]
    from: Option<String>,
    /// End of the straight line "x,y,z".
    #[arg(long, allow_hyphen_values = true, requires = "from")]
    to: Option<String>,
    /// Waypoints of the straight line (both ends included).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// A waypoints file: one "x,y,z" (or "x y z") per line, '#' starts a comment.
    #[arg(long, required_unless_present = "from")]
    waypoints: Option<PathBuf>,
    /// Time between waypoints (s).
    #[arg(long, default_value_t = 0.01)]
    dt: f64,
    /// Largest joint step (rad) that is not a branch switch.
    #[arg(long, default_value_t = 0.2)]
    max_step: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Args)]
pub(crate) struct TuneArgs {
    /// Run config: robot, [dataset] and the base [train] of every trial.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Dataset file; default: generate from the config's [dataset] section.
    #[arg(long)]
    data: Option<PathBuf>,
    #[command(flatten)]
    robot: super::commands::RobotArgs,
    #[arg(long, default_value_t = 8)]
    particles: usize,
    #[arg(long, default_value_t = 4)]
    iterations: usize,
    /// Epochs of each trial training.
    #[arg(long, default_value_t = 20)]
    epochs: usize,
    #[arg(long, default_value_t = 1e-4)]
    lr_min: f64,
    #[arg(long, default_value_t = 1e-2)]
    lr_max: f64,
    #[arg(long, default_value_t = 16)]
    width_min: usize,
    #[arg(long, default_value_t = 256)]
    width_max: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// The path's waypoints, T×3 flat.
fn waypoints(a: &TrajectoryArgs) -> Result<Vec<f64>> {
    if let (Some(from), Some(to)) = (&a.from, &a.to) {
        let (p, q) = (parse_target(from, "--from")?, parse_target(to, "--to")?);
        if a.steps < 2 {
            return Err(Error::invalid("--steps", format!("must be >= 2, got {}", a.steps)));
        }
        let t = |i: usize| i as f64 / (a.steps - 1) as f64;
        return Ok((0..a.steps).flat_map(|i| (0..3).map(move |j| p[j] + (q[j] - p[j]) * t(i))).collect());
    }
    let path = a.waypoints.as_deref().ok_or_else(|| Error::invalid("--waypoints", "missing"))?;
    read_waypoints(path)
}

fn read_waypoints(path: &Path) -> Result<Vec<f64>> {
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let p = parse_target(&line.split_whitespace().collect::<Vec<_>>().join(","), "waypoint")
            .or_else(|_| parse_target(line, "waypoint"))
            .map_err(|e| Error::file(path, format!("line {}: {e}", i + 1)))?;
        out.extend(p);
    }
    Ok(out)
}

pub(crate) fn trajectory(out: Output, a: &TrajectoryArgs) -> Result<()> {
    let (m, _) = gan::load(&a.model)?;
    let path = waypoints(a)?;
    let cfg = TrajectoryConfig { dt: a.dt, max_step: a.max_step, seed: a.seed, ..Default::default() };
    let tr = follow(&m, &path, &cfg)?;
    let d = m.dof();
    let rows = |v: &[f64]| v.chunks(d).map(<[f64]>::to_vec).collect::<Vec<_>>();
    let unsolved = tr.q.chunks(d).filter(|r| r[0].is_nan()).count();
    if out.json {
        print_json(&serde_json::json!({
            "x": rows_of3(&path), "q": rows(&tr.q), "qdot": rows(&tr.qdot), "error_m": tr.error,
            "collision": tr.collision, "switches": tr.switches, "max_step": tr.max_step, "unsolved": unsolved,
        }));
        return Ok(());
    }
    println!(
        "{} waypoints, {unsolved} unsolved, {} branch switches {:?}, largest step {:.4} rad",
        path.len() / 3,
        tr.switches.len(),
        tr.switches,
        tr.max_step
    );
    for (i, q) in tr.q.chunks(d).enumerate() {
        println!("{i:>4}  q = {q:?}  qdot = {:?}", &tr.qdot[i * d..(i + 1) * d]);
    }
    Ok(())
}

fn rows_of3(v: &[f64]) -> Vec<Vec<f64>> {
    v.chunks(3).map(<[f64]>::to_vec).collect()
}

pub(crate) fn tune(out: Output, a: &TuneArgs) -> Result<()> {
    let mut cfg = RunConfig::load_or_default(a.config.as_deref())?;
    let robot = a.robot.robot(&mut cfg)?;
    let data = training_data(a.data.as_deref(), &robot, &cfg)?;
    let tc = TuneConfig {
        pso: PsoConfig {
            particles: a.particles,
            iterations: a.iterations,
            seed: a.seed,
            ..PsoConfig::default()
        },
        epochs: a.epochs,
        lr_min: a.lr_min,
        lr_max: a.lr_max,
        width_min: a.width_min,
        width_max: a.width_max,
    };
    tc.validate()?;
    let spin = bar(out, None, "{spinner} tuning {msg} {elapsed_precise}");
    spin.set_message(format!("{} × {} trainings of {} epochs", a.particles, a.iterations, a.epochs));
    let res = tune_swarm(&robot, &data, &cfg.train, &tc)?;
    spin.finish_and_clear();
    if out.json {
        print_json(&res);
    } else {
        let b = &res.best;
        println!(
            "best lr {:.6e}, width {}, validation error {:.3} mm ({} trials)",
            b.lr,
            b.width,
            b.val_error * 1e3,
            res.trials.len()
        );
    }
    Ok(())
}
