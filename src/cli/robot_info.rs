//! `ganpso robot info ROBOT`: what the library made of a robot description.

use super::commands::{RobotArgs, UrdfFlags};
use super::{print_json, Output, RunConfig};
use crate::robot::Robot;
use crate::Result;
use clap::{Args, Subcommand};

#[derive(Subcommand)]
pub(crate) enum RobotCmd {
    /// Joints (type, limits), links, collision capsules and allowed pairs of a robot.
    Info(InfoArgs),
}

#[derive(Args)]
pub(crate) struct InfoArgs {
    /// A preset name or a .urdf file.
    robot: String,
    #[command(flatten)]
    urdf: UrdfFlags,
}

pub(crate) fn run(out: Output, c: &RobotCmd) -> Result<()> {
    let RobotCmd::Info(a) = c;
    let flags = RobotArgs { robot: Some(a.robot.clone()), urdf: a.urdf.clone() };
    let robot = flags.robot(&mut RunConfig::default())?;
    let info = describe(&robot);
    if out.json {
        print_json(&info);
    } else {
        print_text(&info);
    }
    Ok(())
}

fn describe(r: &Robot) -> serde_json::Value {
    let m = r.collision();
    let name = |i: usize| m.bodies()[i].name.clone();
    let pairs = |v: &[(usize, usize)]| v.iter().map(|&(i, j)| [name(i), name(j)]).collect::<Vec<_>>();
    let joints: Vec<_> = (0..r.dof())
        .map(|j| {
            serde_json::json!({"name": r.joint_names()[j], "type": format!("{:?}", r.joint_types()[j]).to_lowercase(),
                "limits": r.limits()[j], "child_link": r.link_names()[j + 1]})
        })
        .collect();
    let bodies: Vec<_> = m
        .bodies()
        .iter()
        .map(|b| {
            let radii: Vec<f64> = (0..b.segments.len()).map(|k| b.radii.get(k).copied().unwrap_or(b.radius)).collect();
            serde_json::json!({"name": b.name, "frame": b.segments.first().map(|s| s[0].frame), "capsules": b.segments.len(),
                "radii_m": radii, "ground_exempt": b.ground_exempt})
        })
        .collect();
    serde_json::json!({
        "name": r.name(), "dof": r.dof(), "reach_m": r.reach(), "description_hash": r.spec().description_hash(),
        "links": r.link_names(), "joints": joints, "bodies": bodies,
        "allowed_pairs": pairs(m.allowed_pairs()), "checked_pairs": pairs(&m.checked_pairs()), "ground_z": m.ground(),
    })
}

fn print_text(v: &serde_json::Value) {
    println!(
        "robot {} ({} joints, reach {:.3} m, hash {})",
        v["name"],
        v["dof"],
        v["reach_m"].as_f64().unwrap_or(f64::NAN),
        v["description_hash"]
    );
    println!("joints:");
    for j in v["joints"].as_array().into_iter().flatten() {
        println!(
            "  {:<24} {:<10} limits {} -> {}",
            j["name"].as_str().unwrap_or(""),
            j["type"].as_str().unwrap_or(""),
            j["limits"],
            j["child_link"]
        );
    }
    println!("collision bodies (capsules in the link frames):");
    for b in v["bodies"].as_array().into_iter().flatten() {
        println!(
            "  {:<24} frame {} · {} capsule(s), radii {}",
            b["name"].as_str().unwrap_or(""),
            b["frame"],
            b["capsules"],
            b["radii_m"]
        );
    }
    let n = |k: &str| v[k].as_array().map_or(0, Vec::len);
    println!(
        "allowed pairs: {} (adjacent, touching at home, never colliding in the random pass, user)",
        n("allowed_pairs")
    );
    println!("checked pairs: {}; ground z = {}", n("checked_pairs"), v["ground_z"]);
}
