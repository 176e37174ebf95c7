//! Built-in robots: the kinematic presets of [`crate::kinematics::preset_chain`] with their
//! collision geometry.

use super::fitted::FITTED;
use super::Robot;
use crate::collision::{Body, CollisionModel, FramePoint};
use crate::kinematics::{preset_chain, Chain};
use crate::Result;
use std::sync::OnceLock;

/// Random configurations (and seed) of the "never in collision" pass of the fitted presets.
pub const PRESET_ACM_SAMPLES: usize = 10_000;
pub const PRESET_ACM_SEED: u64 = 0;

/// A built-in robot by name: `paper-arm`, `puma560`, `ur5`, `panda`.
pub fn preset(name: &str) -> Result<Robot> {
    let chain = preset_chain(name)?;
    let collision = match name {
        // The design's capsules of the paper's arm.
        "paper-arm" => CollisionModel::paper_arm(),
        // Uniform capsules along the DH segments, radii per link (m).
        "puma560" => CollisionModel::uniform(&chain, &[0.06, 0.05, 0.04, 0.035, 0.03, 0.03]),
        // Capsules fitted to the manufacturers' collision meshes (see `fitted.rs`).
        "panda" | "ur5" => fitted_cached(&chain, name),
        _ => CollisionModel::default_for(&chain),
    };
    Robot::with_collision(chain, collision)
}

/// [`fitted`] once per process: the never-colliding pass (10 000 configurations, ~30 ms)
/// depends only on the preset, so later calls reuse its result.
fn fitted_cached(chain: &Chain, name: &str) -> CollisionModel {
    static PANDA: OnceLock<CollisionModel> = OnceLock::new();
    static UR5: OnceLock<CollisionModel> = OnceLock::new();
    let cell = if name == "panda" { &PANDA } else { &UR5 };
    cell.get_or_init(|| fitted(chain, name)).clone()
}

/// The fitted bodies of `name` (one per link, in DH frames), the default allowed pairs and
/// the never-colliding pass.
fn fitted(chain: &Chain, name: &str) -> CollisionModel {
    let bodies = FITTED.iter().find(|(n, _)| *n == name).map_or(&[][..], |(_, b)| *b);
    let mut links = Vec::with_capacity(bodies.len());
    let bodies: Vec<Body> = bodies
        .iter()
        .map(|(body, caps)| {
            let frame = caps.first().map_or(0, |c| c.0);
            links.push(frame);
            let fp = |f: usize, p: &[f64; 3]| FramePoint { frame: f, offset: *p };
            Body {
                name: (*body).to_string(),
                segments: caps.iter().map(|c| [fp(c.0, &c.1), fp(c.0, &c.2)]).collect(),
                radius: caps.iter().map(|c| c.3).fold(0.0, f64::max),
                radii: caps.iter().map(|c| c.3).collect(),
                ground_exempt: frame <= 1,
            }
        })
        .collect();
    let mut m = CollisionModel::assemble(chain, bodies, &links, Some(0.0));
    m.allow_never_colliding(chain, PRESET_ACM_SAMPLES, PRESET_ACM_SEED);
    m
}
