//! A [`Robot`] from a URDF: the path base → tip as a general [`Chain`] (fixed joints folded
//! into the next origin, or into the tool at the end), and its collision model from the links'
//! own `<collision>` elements, covered by capsules.

use super::fit::{chain_capsules, FitCapsule};
use super::parse::{parse_chain, parse_chain_file, JointKind, PackageDirs, UrdfChain};
use crate::collision::{Body, CollisionModel, FramePoint};
use crate::kinematics::{Chain, Frame, JointDef, JointType};
use crate::robot::Robot;
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// How to read a URDF into a robot.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfOptions {
    /// First link of the chain (default: the tree's root).
    pub base_link: Option<String>,
    /// Last link (default: the single leaf; an error lists the leaves when there are several).
    pub tip_link: Option<String>,
    /// Where `package://NAME/...` mesh URIs are found.
    pub package_dirs: PackageDirs,
    /// Capsules fitted per `<collision>` element (1–3).
    pub max_capsules: usize,
    /// Random configurations of the "never in collision" pass (0 = skip it).
    pub acm_samples: usize,
    /// Seed of that pass.
    pub acm_seed: u64,
    /// Link pairs never checked, on top of the computed ones.
    pub allowed_pairs: Vec<(String, String)>,
    /// Ground plane height (z, base frame); `None` = no ground.
    pub ground: Option<f64>,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions {
            base_link: None,
            tip_link: None,
            package_dirs: PackageDirs::None,
            max_capsules: 3,
            acm_samples: 10_000,
            acm_seed: 0,
            allowed_pairs: Vec::new(),
            ground: Some(0.0),
        }
    }
}

impl Robot {
    /// Reads a robot from a URDF file path or URDF XML text (text starting with `<`).
    pub fn from_urdf(path_or_xml: &str, opts: &UrdfOptions) -> Result<Robot> {
        let (base, tip) = (opts.base_link.as_deref(), opts.tip_link.as_deref());
        let chain = if path_or_xml.trim_start().starts_with('<') {
            parse_chain(path_or_xml, None, base, tip, &opts.package_dirs)?
        } else {
            parse_chain_file(Path::new(path_or_xml), base, tip, &opts.package_dirs)?
        };
        robot_from_chain(&chain, opts)
    }
}

/// Where each URDF link sits on the folded chain: its frame index and its pose in that frame.
struct Folded {
    joints: Vec<JointDef>,
    tool: Frame,
    /// Per link of the URDF chain: (chain frame, link pose in that frame).
    link_frames: Vec<(usize, Frame)>,
}

fn origin_frame(o: &super::parse::Origin) -> Frame {
    let r = o.rotation();
    Frame {
        rot: Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]),
        pos: Vector3::from(o.xyz),
    }
}

fn row_major(f: &Frame) -> Vec<f64> {
    let mut m = vec![0.0; 16];
    f.write_row_major(&mut m);
    m
}

/// Folds fixed joints: each movable joint's origin absorbs the fixed joints before it; the
/// fixed joints after the last movable one become the tool.
fn fold(chain: &UrdfChain, source: &str) -> Result<Folded> {
    let mut pending = Frame::identity();
    let mut frame = 0;
    let mut joints = Vec::new();
    let mut link_frames = vec![(0, Frame::identity())];
    for j in &chain.joints {
        if let Some(m) = &j.mimic {
            return Err(Error::invalid(
                format!("{source}: joint {:?}", j.name),
                format!("mimics joint {:?}; mimic joints on the chain are not supported (pick a tip_link before it)", m.joint),
            ));
        }
        let origin = pending.mul(&origin_frame(&j.origin));
        let kind = match j.kind {
            JointKind::Fixed => {
                pending = origin;
                link_frames.push((frame, pending));
                continue;
            }
            JointKind::Revolute => JointType::Revolute,
            JointKind::Continuous => JointType::Continuous,
            JointKind::Prismatic => JointType::Prismatic,
        };
        let limits = j.limits.unwrap_or([-std::f64::consts::PI, std::f64::consts::PI]);
        joints.push(JointDef {
            name: j.name.clone(),
            link: j.child.clone(),
            kind,
            origin: row_major(&origin),
            axis: j.axis,
            limits,
        });
        pending = Frame::identity();
        frame += 1;
        link_frames.push((frame, Frame::identity()));
    }
    if joints.is_empty() {
        return Err(Error::invalid(
            format!("{source}: chain {:?} -> {:?}", chain.base_link, chain.tip_link),
            "has no movable joint",
        ));
    }
    Ok(Folded { joints, tool: pending, link_frames })
}

fn frame_point(frame: usize, pose: &Frame, p: [f64; 3]) -> FramePoint {
    let w = pose.apply(&Vector3::from(p));
    FramePoint { frame, offset: [w[0], w[1], w[2]] }
}

/// One body per link with geometry: its fitted capsules in the link's chain frame.
fn bodies(chain: &UrdfChain, folded: &Folded, max_capsules: usize) -> Result<(Vec<Body>, Vec<usize>)> {
    let caps = chain_capsules(chain, max_capsules)?;
    let mut bodies = Vec::new();
    let mut links = Vec::new();
    for (lc, &(frame, pose)) in caps.iter().zip(&folded.link_frames) {
        if lc.capsules.is_empty() {
            continue;
        }
        let seg = |c: &FitCapsule| [frame_point(frame, &pose, c.a), frame_point(frame, &pose, c.b)];
        bodies.push(Body {
            name: lc.link.clone(),
            segments: lc.capsules.iter().map(seg).collect(),
            radius: lc.capsules.iter().map(|c| c.radius).fold(0.0, f64::max),
            radii: lc.capsules.iter().map(|c| c.radius).collect(),
            // The base and the first moving link stand on the ground.
            ground_exempt: frame <= 1,
        });
        links.push(frame);
    }
    Ok((bodies, links))
}

/// The robot of a parsed URDF chain.
pub fn robot_from_chain(chain: &UrdfChain, opts: &UrdfOptions) -> Result<Robot> {
    let source = format!("URDF robot {:?}", chain.robot_name);
    let folded = fold(chain, &source)?;
    let kin = Chain::from_joints(
        chain.robot_name.clone(),
        chain.base_link.clone(),
        folded.joints.clone(),
        None,
        Some(folded.tool),
    )?;
    let (bodies, links) = bodies(chain, &folded, opts.max_capsules)?;
    let mut model = CollisionModel::assemble(&kin, bodies, &links, opts.ground);
    if opts.acm_samples > 0 {
        model.allow_never_colliding(&kin, opts.acm_samples, opts.acm_seed);
    }
    for (a, b) in &opts.allowed_pairs {
        let (i, j) = (model.body_index(a)?, model.body_index(b)?);
        model.allow(i, j)?;
    }
    Robot::with_collision(kin, model)
}

/// A robot named on a command line or in a run config: a preset name, or a `.urdf` file
/// with the options of [`UrdfOptions`] that a command line can set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotSource {
    pub robot: String,
    pub base_link: Option<String>,
    pub tip_link: Option<String>,
    pub package_dirs: Vec<std::path::PathBuf>,
}

impl RobotSource {
    /// Whether `robot` names a URDF file (ends in `.urdf` or `.xml`, or is a path that exists).
    pub fn is_urdf(&self) -> bool {
        let p = Path::new(&self.robot);
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        ext.eq_ignore_ascii_case("urdf") || ext.eq_ignore_ascii_case("xml") || p.is_file()
    }

    /// The robot: the preset, or the URDF read with these options.
    pub fn load(&self) -> Result<Robot> {
        if !self.is_urdf() {
            if self.base_link.is_some() || self.tip_link.is_some() {
                return Err(Error::invalid(
                    "--tip-link/--base-link",
                    format!("apply to URDF robots, not the preset {:?}", self.robot),
                ));
            }
            return crate::robot::preset(&self.robot);
        }
        let opts = UrdfOptions {
            base_link: self.base_link.clone(),
            tip_link: self.tip_link.clone(),
            package_dirs: if self.package_dirs.is_empty() {
                PackageDirs::None
            } else {
                PackageDirs::List(self.package_dirs.clone())
            },
            ..Default::default()
        };
        Robot::from_urdf(&self.robot, &opts)
    }
}
