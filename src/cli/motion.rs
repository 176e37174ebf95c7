//! `trajectory` and `tune`: parse, call the library, print.

use super::commands::training_data;
use super::{bar, print_json, Output, RunConfig};
use crate::gan::{self, IkModel, Target};
use crate::kinematics::{interpolate_pose, pose_from_quaternion, Frame};
use crate::pso::PsoConfig;
use crate::trajectory::{trajectory as follow, trajectory_poses, TrajectoryConfig};
use crate::tune::{tune as tune_swarm, TuneConfig};
use crate::{Error, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub(crate) struct TrajectoryArgs {
    #[arg(long)]
    model: PathBuf,
    /// Start of a straight line: "x,y,z" (metres), or for a pose model
    /// "x,y,z,qx,qy,qz,qw" (position + unit quaternion, scalar last); with --to.
    #[arg(long, allow_hyphen_values = true, requires = "to", conflicts_with = "waypoints")]
    from: Option<String>,
    /// End of the straight line, as --from (positions interpolate linearly, orientations by
    /// slerp).
    #[arg(long, allow_hyphen_values = true, requires = "from")]
    to: Option<String>,
    /// Waypoints of the straight line (both ends included).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// A waypoints file: one "x,y,z" (or "x y z") per line, or for a pose model 7 numbers
    /// "x,y,z,qx,qy,qz,qw"; '#' starts a comment.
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

/// A path's waypoints: positions (T×3 flat, m) or poses.
enum Waypoints {
    Positions(Vec<f64>),
    Poses(Vec<Frame>),
}

/// One point: "x,y,z", or "x,y,z,qx,qy,qz,qw" (a non-unit quaternion is normalised, as the
/// Python API does).
enum Point {
    Position([f64; 3]),
    Pose(Frame),
}

impl Point {
    fn width(&self) -> usize {
        match self {
            Point::Position(_) => 3,
            Point::Pose(_) => 7,
        }
    }
}

fn parse_point(s: &str, what: &str) -> Result<Point> {
    let bad = || Error::invalid(what, format!("{s:?} is not \"x,y,z\" or \"x,y,z,qx,qy,qz,qw\""));
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_>>()?;
    match v.len() {
        3 => Ok(Point::Position([v[0], v[1], v[2]])),
        7 => Ok(Point::Pose(pose_from_quaternion(what, &v)?)),
        _ => Err(bad()),
    }
}

/// The path of --from/--to/--steps or of --waypoints.
fn waypoints(a: &TrajectoryArgs) -> Result<Waypoints> {
    if let (Some(from), Some(to)) = (&a.from, &a.to) {
        let (p, q) = (parse_point(from, "--from")?, parse_point(to, "--to")?);
        if a.steps < 2 {
            return Err(Error::invalid("--steps", format!("must be >= 2, got {}", a.steps)));
        }
        let t = |i: usize| i as f64 / (a.steps - 1) as f64;
        return match (p, q) {
            (Point::Position(p), Point::Position(q)) => Ok(Waypoints::Positions(
                (0..a.steps).flat_map(|i| (0..3).map(move |j| p[j] + (q[j] - p[j]) * t(i))).collect(),
            )),
            (Point::Pose(p), Point::Pose(q)) => {
                Ok(Waypoints::Poses((0..a.steps).map(|i| interpolate_pose(&p, &q, t(i))).collect()))
            }
            (p, q) => Err(Error::invalid(
                "--to",
                format!(
                    "--from has {} numbers and --to {}: both ends are positions (x,y,z) or both poses (x,y,z,qx,qy,qz,qw)",
                    p.width(),
                    q.width()
                ),
            )),
        };
    }
    let path = a.waypoints.as_deref().ok_or_else(|| Error::invalid("--waypoints", "missing"))?;
    read_waypoints(path)
}

fn read_waypoints(path: &Path) -> Result<Waypoints> {
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let (mut positions, mut poses) = (Vec::new(), Vec::new());
    let mut first: Option<(usize, usize)> = None; // (line, width) of the first point
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let point = if line.contains(',') {
            line.to_string()
        } else {
            line.split_whitespace().collect::<Vec<_>>().join(",")
        };
        let p =
            parse_point(&point, "waypoint").map_err(|e| Error::file(path, format!("line {}: {e}", i + 1)))?;
        let (line0, width0) = *first.get_or_insert((i + 1, p.width()));
        if p.width() != width0 {
            return Err(Error::file(
                path,
                format!(
                    "line {}: {} numbers, but line {line0} has {width0}: a path is all positions (x y z) or all poses (x y z qx qy qz qw)",
                    i + 1,
                    p.width()
                ),
            ));
        }
        match p {
            Point::Position(x) => positions.extend(x),
            Point::Pose(f) => poses.push(f),
        }
    }
    Ok(if poses.is_empty() { Waypoints::Positions(positions) } else { Waypoints::Poses(poses) })
}

/// A pose path needs a pose model and a position path a position model.
fn check_kind(m: &IkModel, path: &Waypoints) -> Result<()> {
    match (m.target(), path) {
        (Target::Position, Waypoints::Poses(_)) => Err(Error::invalid(
            "path",
            "7 numbers per point make a pose path, but this model was trained on positions: give x,y,z points",
        )),
        (Target::Pose, Waypoints::Positions(_)) => Err(Error::invalid(
            "path",
            "this model was trained on full poses: give 7 numbers per point, x,y,z,qx,qy,qz,qw (position + unit quaternion, scalar last)",
        )),
        _ => Ok(()),
    }
}

/// The orientation of `f` as a unit quaternion `(qx, qy, qz, qw)` (scalar last, `qw >= 0`).
fn quaternion_xyzw(f: &crate::kinematics::Frame) -> [f64; 4] {
    let u = crate::kinematics::frame_quaternion(f);
    let s = if u.w < 0.0 { -1.0 } else { 1.0 };
    [s * u.i, s * u.j, s * u.k, s * u.w]
}

pub(crate) fn trajectory(out: Output, a: &TrajectoryArgs) -> Result<()> {
    let (m, _) = gan::load(&a.model)?;
    let path = waypoints(a)?;
    check_kind(&m, &path)?;
    let cfg = TrajectoryConfig { dt: a.dt, max_step: a.max_step, seed: a.seed, ..Default::default() };
    let (tr, x) = match &path {
        Waypoints::Positions(p) => (follow(&m, p, &cfg)?, p.clone()),
        Waypoints::Poses(p) => {
            (trajectory_poses(&m, p, &cfg)?, p.iter().flat_map(|f| f.pos.iter().copied()).collect())
        }
    };
    let d = m.dof();
    let rows = |v: &[f64]| v.chunks(d).map(<[f64]>::to_vec).collect::<Vec<_>>();
    let unsolved = tr.q.chunks(d).filter(|r| r[0].is_nan()).count();
    if out.json {
        // NaN (unsolved waypoints; every orientation error of a position path) is null.
        let mut v = serde_json::json!({
            "x": rows_of3(&x), "q": rows(&tr.q), "qdot": rows(&tr.qdot), "error_m": tr.error,
            "orientation_error_rad": tr.rot_error, "collision": tr.collision, "switches": tr.switches,
            "max_step": tr.max_step, "unsolved": unsolved,
        });
        if let Waypoints::Poses(p) = &path {
            // Each waypoint's orientation as a unit quaternion (qx, qy, qz, qw), scalar last.
            v["quat"] = p.iter().map(|f| quaternion_xyzw(f).to_vec()).collect::<Vec<_>>().into();
        }
        print_json(&v);
        return Ok(());
    }
    let largest = |v: &[f64]| v.iter().copied().filter(|e| e.is_finite()).fold(0.0, f64::max);
    let rot = match path {
        Waypoints::Poses(_) => format!(", largest orientation error {:.2e} rad", largest(&tr.rot_error)),
        Waypoints::Positions(_) => String::new(),
    };
    println!(
        "{} waypoints, {unsolved} unsolved, {} branch switches {:?}, largest step {:.4} rad, largest position error {:.2e} m{rot}",
        x.len() / 3,
        tr.switches.len(),
        tr.switches,
        tr.max_step,
        largest(&tr.error),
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
