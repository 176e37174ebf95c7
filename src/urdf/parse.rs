//! URDF XML → a neutral description of one kinematic chain (base link → tip link).
//!
//! Only the elements the chain needs are parsed in full: every `<link>` and `<joint>` of the
//! file is read for its name, parent and child (so the tree can be checked: missing links, a
//! link with two parents, cycles), while origins, axes, limits and collision geometry are
//! parsed, validated and resolved for the joints and links on the chain only. Links and joints
//! off the chain (grippers, sensors, ...) may therefore be sloppy without breaking an import.

use std::collections::HashMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use roxmltree::{Document, Node};
use serde::{Deserialize, Serialize};

use super::{MAX_COORD, MAX_ELEMENTS, MAX_URDF_BYTES};
use crate::error::{Error, Result};

/// The joint types a chain may contain. `floating` and `planar` joints are refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
}

/// A URDF `<origin>`: translation and roll-pitch-yaw, `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Origin {
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
}

impl Origin {
    /// The rotation matrix (row-major) `Rz(yaw)·Ry(pitch)·Rx(roll)`.
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        let (sr, cr) = self.rpy[0].sin_cos();
        let (sp, cp) = self.rpy[1].sin_cos();
        let (sy, cy) = self.rpy[2].sin_cos();
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    }

    /// Maps a point of the child frame into the parent frame: `R·p + xyz`.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotation();
        let mut out = self.xyz;
        for (o, row) in out.iter_mut().zip(r.iter()) {
            *o += row[0] * p[0] + row[1] * p[1] + row[2] * p[2];
        }
        out
    }

    /// The same transform as a nalgebra isometry.
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z] = self.xyz;
        let rot = nalgebra::UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]);
        nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(x, y, z), rot)
    }
}

/// A `<mimic>` tag: `q = multiplier · q[joint] + offset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mimic {
    pub joint: String,
    pub multiplier: f64,
    pub offset: f64,
}

/// One joint of the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UrdfJoint {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    pub origin: Origin,
    /// Unit axis in the joint frame; (1, 0, 0) when absent and for fixed joints.
    pub axis: [f64; 3],
    /// `[lower, upper]` for revolute and prismatic joints; `None` for continuous and fixed.
    pub limits: Option<[f64; 2]>,
    pub mimic: Option<Mimic>,
}

/// A collision shape, in the frame given by its [`Collision::origin`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Geometry {
    Sphere {
        radius: f64,
    },
    Box {
        size: [f64; 3],
    },
    /// Along the local z axis, centred at the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    /// Along the local z axis, centred at the origin; `length` excludes the caps.
    Capsule {
        radius: f64,
        length: f64,
    },
    /// `path` is resolved and was an existing file at parse time.
    Mesh {
        path: PathBuf,
        scale: [f64; 3],
    },
}

/// One `<collision>` element of a link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collision {
    pub origin: Origin,
    pub geometry: Geometry,
}

/// One link of the chain with its collision geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UrdfLink {
    pub name: String,
    pub collisions: Vec<Collision>,
}

/// The path from `base_link` to `tip_link`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UrdfChain {
    pub robot_name: String,
    pub base_link: String,
    pub tip_link: String,
    /// The joints on the path, base → tip, fixed joints included.
    pub joints: Vec<UrdfJoint>,
    /// `base_link`, then the child of each joint, in the same order as `joints`.
    pub links: Vec<UrdfLink>,
}

/// Where `package://NAME/...` mesh URIs are looked up. Whatever is chosen, an ancestor folder
/// of the URDF file that is itself named `NAME` is tried last.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub enum PackageDirs {
    #[default]
    None,
    /// Each folder is searched for a `NAME/` subfolder, and a folder whose own name is `NAME`
    /// is used as the package root.
    List(Vec<PathBuf>),
    /// Explicit package name → package root folder.
    Map(Vec<(String, PathBuf)>),
}

/// Reads a URDF file (at most [`MAX_URDF_BYTES`]) and parses it with [`parse_chain`].
pub fn parse_chain_file(
    path: &Path,
    base_link: Option<&str>,
    tip_link: Option<&str>,
    package_dirs: &PackageDirs,
) -> Result<UrdfChain> {
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_URDF_BYTES as u64 {
        return Err(Error::file(
            path,
            format!("URDF is {len} bytes, more than the {MAX_URDF_BYTES} allowed"),
        ));
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let text =
        String::from_utf8(bytes).map_err(|e| Error::file(path, format!("URDF is not UTF-8 text: {e}")))?;
    parse_chain(&text, Some(path), base_link, tip_link, package_dirs)
}

/// Parses the chain `base_link → tip_link` out of URDF text.
///
/// `source` is the file the text came from: it names the file in errors and anchors relative
/// mesh paths (without it they are relative to the current folder). `base_link` defaults to the
/// single root link, `tip_link` to the single leaf below the base.
pub fn parse_chain(
    xml: &str,
    source: Option<&Path>,
    base_link: Option<&str>,
    tip_link: Option<&str>,
    package_dirs: &PackageDirs,
) -> Result<UrdfChain> {
    let file = source.map_or_else(|| PathBuf::from("<URDF string>"), Path::to_path_buf);
    if xml.len() > MAX_URDF_BYTES {
        return Err(Error::file(
            &file,
            format!("URDF is {} bytes, more than the {MAX_URDF_BYTES} allowed", xml.len()),
        ));
    }
    let doc = Document::parse(xml).map_err(|e| {
        let pos = e.pos();
        Error::file(&file, format!("malformed XML at line {}, column {}: {e}", pos.row, pos.col))
    })?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(Error::file(
            &file,
            format!("root element is <{}>, not <robot>", robot.tag_name().name()),
        ));
    }
    let dir =
        source.and_then(Path::parent).map(|d| std::fs::canonicalize(d).unwrap_or_else(|_| d.to_path_buf()));
    let ctx = Ctx { doc: &doc, file, dir };
    let tree = Tree::build(&ctx, robot)?;
    let base = tree.pick_base(&ctx, base_link)?;
    let tip = tree.pick_tip(&ctx, base, tip_link)?;
    let path = tree.path(&ctx, base, tip)?;
    let mut joints = Vec::with_capacity(path.len());
    let mut links = Vec::with_capacity(path.len() + 1);
    links.push(parse_link(&ctx, tree.links[base], package_dirs)?);
    for &j in &path {
        let raw = &tree.joints[j];
        joints.push(parse_joint(&ctx, raw, &tree)?);
        links.push(parse_link(&ctx, tree.links[raw.child], package_dirs)?);
    }
    Ok(UrdfChain {
        robot_name: robot.attribute("name").unwrap_or_default().to_string(),
        base_link: tree.link_name(base).to_string(),
        tip_link: tree.link_name(tip).to_string(),
        joints,
        links,
    })
}

/// The document and where it came from, for error messages.
struct Ctx<'a, 'i> {
    doc: &'a Document<'i>,
    file: PathBuf,
    /// The URDF's folder (canonical when possible), for relative mesh paths.
    dir: Option<PathBuf>,
}

impl Ctx<'_, '_> {
    /// `"FILE:LINE: ELEMENT"` for the `what` of an error about `node`.
    fn what(&self, node: Node, element: &str) -> String {
        let pos = self.doc.text_pos_at(node.range().start);
        format!("{}:{}: {element}", self.file.display(), pos.row)
    }

    fn file_str(&self) -> String {
        self.file.display().to_string()
    }
}

/// A joint as far as the tree needs it.
struct RawJoint<'a, 'i> {
    name: &'a str,
    parent: usize,
    child: usize,
    node: Node<'a, 'i>,
}

/// The link/joint tree of the whole file.
struct Tree<'a, 'i> {
    links: Vec<Node<'a, 'i>>,
    link_index: HashMap<&'a str, usize>,
    joints: Vec<RawJoint<'a, 'i>>,
    /// For each link, the joint whose child it is.
    parent_joint: Vec<Option<usize>>,
    /// For each link, the joints whose parent it is.
    child_joints: Vec<Vec<usize>>,
}

impl<'a, 'i> Tree<'a, 'i> {
    fn build(ctx: &Ctx, robot: Node<'a, 'i>) -> Result<Self> {
        let (links, link_index) = collect_links(ctx, robot)?;
        let joints = collect_joints(ctx, robot, &link_index)?;
        let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
        let mut child_joints: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for (j, joint) in joints.iter().enumerate() {
            if let Some(&Some(other)) = parent_joint.get(joint.child) {
                let other = joints.get(other).map_or("?", |o| o.name);
                return Err(Error::invalid(
                    ctx.what(joint.node, &format!("joint {:?}", joint.name)),
                    format!(
                        "link {:?} has two parents (joints {other:?} and {:?}); a URDF must be a tree",
                        link_name(&links, joint.child),
                        joint.name
                    ),
                ));
            }
            if let Some(slot) = parent_joint.get_mut(joint.child) {
                *slot = Some(j);
            }
            if let Some(list) = child_joints.get_mut(joint.parent) {
                list.push(j);
            }
        }
        let tree = Tree { links, link_index, joints, parent_joint, child_joints };
        tree.check_acyclic(ctx)?;
        Ok(tree)
    }

    fn link_name(&self, link: usize) -> &'a str {
        link_name(&self.links, link)
    }

    fn roots(&self) -> Vec<usize> {
        (0..self.links.len()).filter(|&l| matches!(self.parent_joint.get(l), Some(None))).collect()
    }

    /// Every link must be reachable from a root; a link that is not sits on or below a cycle.
    fn check_acyclic(&self, ctx: &Ctx) -> Result<()> {
        let mut reached = vec![false; self.links.len()];
        let mut stack = self.roots();
        while let Some(l) = stack.pop() {
            if let Some(r) = reached.get_mut(l) {
                *r = true;
            }
            for &j in self.child_joints.get(l).map_or(&[][..], Vec::as_slice) {
                if let Some(joint) = self.joints.get(j) {
                    stack.push(joint.child);
                }
            }
        }
        let Some(start) = reached.iter().position(|r| !r) else { return Ok(()) };
        // Walk up from `start` until a link repeats: that link is on the cycle.
        let mut seen = vec![false; self.links.len()];
        let mut l = start;
        while let Some(false) = seen.get(l).copied() {
            seen[l] = true;
            match self.parent_joint.get(l).copied().flatten().and_then(|j| self.joints.get(j)) {
                Some(joint) => l = joint.parent,
                None => break,
            }
        }
        let mut cycle = vec![self.link_name(l)];
        let mut k = l;
        while let Some(joint) = self.parent_joint.get(k).copied().flatten().and_then(|j| self.joints.get(j)) {
            k = joint.parent;
            if k == l || cycle.len() > self.links.len() {
                break;
            }
            cycle.push(self.link_name(k));
        }
        Err(Error::invalid(
            format!("{}: link {:?}", ctx.file_str(), self.link_name(l)),
            format!("the joints form a cycle through links {}; a URDF must be a tree", name_list(&cycle)),
        ))
    }

    fn find_link(&self, ctx: &Ctx, key: &str, name: &str) -> Result<usize> {
        self.link_index.get(name).copied().ok_or_else(|| Error::Config {
            key: key.to_string(),
            reason: format!("no link named {name:?} in {}", ctx.file_str()),
        })
    }

    fn pick_base(&self, ctx: &Ctx, base_link: Option<&str>) -> Result<usize> {
        if let Some(name) = base_link {
            return self.find_link(ctx, "base_link", name);
        }
        let roots = self.roots();
        match roots.as_slice() {
            [only] => Ok(*only),
            // Unreachable after check_acyclic, kept so no input can index out of bounds.
            [] => Err(Error::file(&ctx.file, "no root link: the joints form a cycle")),
            _ => {
                let names: Vec<&str> = roots.iter().map(|&l| self.link_name(l)).collect();
                Err(Error::Config {
                    key: "base_link".into(),
                    reason: format!(
                        "{} has several root links ({}); pass base_link to choose one",
                        ctx.file_str(),
                        name_list(&names)
                    ),
                })
            }
        }
    }

    fn pick_tip(&self, ctx: &Ctx, base: usize, tip_link: Option<&str>) -> Result<usize> {
        if let Some(name) = tip_link {
            return self.find_link(ctx, "tip_link", name);
        }
        let mut leaves = Vec::new();
        let mut stack = vec![base];
        while let Some(l) = stack.pop() {
            let kids = self.child_joints.get(l).map_or(&[][..], Vec::as_slice);
            if kids.is_empty() {
                leaves.push(l);
            }
            stack.extend(kids.iter().rev().filter_map(|&j| self.joints.get(j)).map(|j| j.child));
        }
        match leaves.as_slice() {
            [only] if *only != base => Ok(*only),
            [_] => Err(Error::Config {
                key: "tip_link".into(),
                reason: format!(
                    "base link {:?} has no child joints in {}",
                    self.link_name(base),
                    ctx.file_str()
                ),
            }),
            _ => {
                let names: Vec<&str> = leaves.iter().map(|&l| self.link_name(l)).collect();
                Err(Error::Config {
                    key: "tip_link".into(),
                    reason: format!(
                        "several leaf links below {:?} in {} ({}); pass tip_link to choose one",
                        self.link_name(base),
                        ctx.file_str(),
                        name_list(&names)
                    ),
                })
            }
        }
    }

    /// Joint indices from `base` to `tip`.
    fn path(&self, ctx: &Ctx, base: usize, tip: usize) -> Result<Vec<usize>> {
        let no_path = |why: &str| Error::Config {
            key: "tip_link".into(),
            reason: format!(
                "no path from base_link {:?} to tip_link {:?} in {}: {why}",
                self.link_name(base),
                self.link_name(tip),
                ctx.file_str()
            ),
        };
        if base == tip {
            return Err(no_path("they are the same link"));
        }
        let mut path = Vec::new();
        let mut l = tip;
        while l != base {
            let joint = self.parent_joint.get(l).copied().flatten();
            match joint.and_then(|j| self.joints.get(j).map(|jt| (j, jt))) {
                Some((j, jt)) if path.len() <= self.links.len() => {
                    path.push(j);
                    l = jt.parent;
                }
                _ => return Err(no_path("the tip is not below the base")),
            }
        }
        path.reverse();
        Ok(path)
    }
}

fn link_name<'a>(links: &[Node<'a, '_>], link: usize) -> &'a str {
    links.get(link).and_then(|n| n.attribute("name")).unwrap_or("?")
}

/// At most 20 quoted names, then how many more.
fn name_list(names: &[&str]) -> String {
    let mut s: Vec<String> = names.iter().take(20).map(|n| format!("{n:?}")).collect();
    if names.len() > 20 {
        s.push(format!("... and {} more", names.len() - 20));
    }
    s.join(", ")
}

fn count_children(robot: Node, tag: &str) -> usize {
    robot.children().filter(|n| n.has_tag_name(tag)).count()
}

type LinkTable<'a, 'i> = (Vec<Node<'a, 'i>>, HashMap<&'a str, usize>);

fn collect_links<'a, 'i>(ctx: &Ctx, robot: Node<'a, 'i>) -> Result<LinkTable<'a, 'i>> {
    let n = count_children(robot, "link");
    if n > MAX_ELEMENTS {
        return Err(Error::file(
            &ctx.file,
            format!("{n} <link> elements, more than the {MAX_ELEMENTS} allowed"),
        ));
    }
    if n == 0 {
        return Err(Error::file(&ctx.file, "no <link> elements"));
    }
    let mut links = Vec::with_capacity(n);
    let mut index = HashMap::with_capacity(n);
    for node in robot.children().filter(|n| n.has_tag_name("link")) {
        let name = node
            .attribute("name")
            .ok_or_else(|| Error::invalid(ctx.what(node, "<link>"), "missing name attribute"))?;
        if index.insert(name, links.len()).is_some() {
            return Err(Error::invalid(ctx.what(node, &format!("link {name:?}")), "duplicate link name"));
        }
        links.push(node);
    }
    Ok((links, index))
}

fn collect_joints<'a, 'i>(
    ctx: &Ctx,
    robot: Node<'a, 'i>,
    link_index: &HashMap<&str, usize>,
) -> Result<Vec<RawJoint<'a, 'i>>> {
    let n = count_children(robot, "joint");
    if n > MAX_ELEMENTS {
        return Err(Error::file(
            &ctx.file,
            format!("{n} <joint> elements, more than the {MAX_ELEMENTS} allowed"),
        ));
    }
    let mut joints = Vec::with_capacity(n);
    let mut names = std::collections::HashSet::with_capacity(n);
    for node in robot.children().filter(|n| n.has_tag_name("joint")) {
        let name = node
            .attribute("name")
            .ok_or_else(|| Error::invalid(ctx.what(node, "<joint>"), "missing name attribute"))?;
        let what = ctx.what(node, &format!("joint {name:?}"));
        if !names.insert(name) {
            return Err(Error::invalid(what, "duplicate joint name"));
        }
        let end = |tag: &str| -> Result<usize> {
            let link = child(node, tag)
                .and_then(|c| c.attribute("link"))
                .ok_or_else(|| Error::invalid(&what, format!("missing <{tag} link=\"...\"/>")))?;
            link_index
                .get(link)
                .copied()
                .ok_or_else(|| Error::invalid(&what, format!("{tag} link {link:?} does not exist")))
        };
        let (parent, child) = (end("parent")?, end("child")?);
        if parent == child {
            return Err(Error::invalid(what, "parent and child are the same link (a cycle)"));
        }
        joints.push(RawJoint { name, parent, child, node });
    }
    Ok(joints)
}

/// The first child element named `tag`.
fn child<'a, 'i>(node: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    node.children().find(|n| n.has_tag_name(tag))
}

fn parse_joint(ctx: &Ctx, raw: &RawJoint, tree: &Tree) -> Result<UrdfJoint> {
    let owner = format!("joint {:?}", raw.name);
    let what = ctx.what(raw.node, &owner);
    let kind = match raw.node.attribute("type") {
        Some("revolute") => JointKind::Revolute,
        Some("continuous") => JointKind::Continuous,
        Some("prismatic") => JointKind::Prismatic,
        Some("fixed") => JointKind::Fixed,
        Some(t @ ("floating" | "planar")) => {
            return Err(Error::invalid(
                what,
                format!(
                    "{t} joints are not supported on a chain (only revolute, continuous, prismatic, fixed)"
                ),
            ))
        }
        Some(t) => return Err(Error::invalid(what, format!("unknown joint type {t:?}"))),
        None => return Err(Error::invalid(what, "missing type attribute")),
    };
    let origin = parse_origin(ctx, raw.node, &owner)?;
    let axis = match (kind, child(raw.node, "axis")) {
        (JointKind::Fixed, _) | (_, None) => [1.0, 0.0, 0.0],
        (_, Some(a)) => {
            let v = parse_vec3(ctx, a, "xyz", &owner)?.unwrap_or([1.0, 0.0, 0.0]);
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if norm.is_nan() || norm <= 1e-12 {
                return Err(Error::invalid(ctx.what(a, &format!("{owner} <axis>")), "zero-length axis"));
            }
            [v[0] / norm, v[1] / norm, v[2] / norm]
        }
    };
    let limits = match kind {
        JointKind::Revolute | JointKind::Prismatic => Some(parse_limits(ctx, raw.node, &owner)?),
        JointKind::Continuous | JointKind::Fixed => None,
    };
    let mimic = match child(raw.node, "mimic") {
        None => None,
        Some(m) => Some(parse_mimic(ctx, m, &owner, tree)?),
    };
    Ok(UrdfJoint {
        name: raw.name.to_string(),
        kind,
        parent: tree.link_name(raw.parent).to_string(),
        child: tree.link_name(raw.child).to_string(),
        origin,
        axis,
        limits,
        mimic,
    })
}

fn parse_limits(ctx: &Ctx, joint: Node, owner: &str) -> Result<[f64; 2]> {
    let limit = child(joint, "limit").ok_or_else(|| {
        Error::invalid(
            ctx.what(joint, owner),
            "revolute and prismatic joints need a <limit lower=.. upper=..>",
        )
    })?;
    // URDF: lower and upper default to 0.
    let lower = parse_scalar(ctx, limit, "lower", owner)?.unwrap_or(0.0);
    let upper = parse_scalar(ctx, limit, "upper", owner)?.unwrap_or(0.0);
    if lower > upper {
        return Err(Error::invalid(
            ctx.what(limit, &format!("{owner} <limit>")),
            format!("lower limit {lower} is greater than upper limit {upper}"),
        ));
    }
    Ok([lower, upper])
}

fn parse_mimic(ctx: &Ctx, m: Node, owner: &str, tree: &Tree) -> Result<Mimic> {
    let what = ctx.what(m, &format!("{owner} <mimic>"));
    let joint = m.attribute("joint").ok_or_else(|| Error::invalid(&what, "missing joint attribute"))?;
    if !tree.joints.iter().any(|j| j.name == joint) {
        return Err(Error::invalid(what, format!("mimicked joint {joint:?} does not exist")));
    }
    Ok(Mimic {
        joint: joint.to_string(),
        multiplier: parse_scalar(ctx, m, "multiplier", owner)?.unwrap_or(1.0),
        offset: parse_scalar(ctx, m, "offset", owner)?.unwrap_or(0.0),
    })
}

/// The `<origin>` child of `parent` (zero when absent).
fn parse_origin(ctx: &Ctx, parent: Node, owner: &str) -> Result<Origin> {
    let Some(o) = child(parent, "origin") else { return Ok(Origin::default()) };
    Ok(Origin {
        xyz: parse_vec3(ctx, o, "xyz", owner)?.unwrap_or_default(),
        rpy: parse_vec3(ctx, o, "rpy", owner)?.unwrap_or_default(),
    })
}

/// Checks one number: finite and `|v| <= MAX_COORD`.
fn check_number(what: impl FnOnce() -> String, v: f64) -> Result<f64> {
    if !v.is_finite() {
        return Err(Error::invalid(what(), format!("non-finite value {v}")));
    }
    if v.abs() > MAX_COORD {
        return Err(Error::invalid(what(), format!("value {v} exceeds the allowed magnitude {MAX_COORD}")));
    }
    Ok(v)
}

fn attr_what(ctx: &Ctx, node: Node, attr: &str, owner: &str) -> String {
    ctx.what(node, &format!("{owner} <{} {attr}>", node.tag_name().name()))
}

/// Attribute `attr` of `node` as three numbers; `None` when absent.
fn parse_vec3(ctx: &Ctx, node: Node, attr: &str, owner: &str) -> Result<Option<[f64; 3]>> {
    let Some(text) = node.attribute(attr) else { return Ok(None) };
    let what = || attr_what(ctx, node, attr, owner);
    let mut out = [0.0; 3];
    let mut count = 0;
    for tok in text.split_whitespace() {
        let v: f64 = tok.parse().map_err(|_| Error::invalid(what(), format!("{tok:?} is not a number")))?;
        if let Some(slot) = out.get_mut(count) {
            *slot = check_number(what, v)?;
        }
        count += 1;
    }
    if count != 3 {
        return Err(Error::invalid(what(), format!("expected 3 numbers, got {count} in {text:?}")));
    }
    Ok(Some(out))
}

/// Attribute `attr` of `node` as one number; `None` when absent.
fn parse_scalar(ctx: &Ctx, node: Node, attr: &str, owner: &str) -> Result<Option<f64>> {
    let Some(text) = node.attribute(attr) else { return Ok(None) };
    let what = || attr_what(ctx, node, attr, owner);
    let v: f64 =
        text.trim().parse().map_err(|_| Error::invalid(what(), format!("{text:?} is not a number")))?;
    check_number(what, v).map(Some)
}

/// A required, non-negative number.
fn parse_length(ctx: &Ctx, node: Node, attr: &str, owner: &str) -> Result<f64> {
    let what = || attr_what(ctx, node, attr, owner);
    match parse_scalar(ctx, node, attr, owner)? {
        None => Err(Error::invalid(what(), "missing attribute")),
        Some(v) if v < 0.0 => Err(Error::invalid(what(), format!("negative value {v}"))),
        Some(v) => Ok(v),
    }
}

fn parse_link(ctx: &Ctx, node: Node, package_dirs: &PackageDirs) -> Result<UrdfLink> {
    let name = node.attribute("name").unwrap_or("?");
    let owner = format!("link {name:?}");
    let mut collisions = Vec::new();
    for col in node.children().filter(|n| n.has_tag_name("collision")) {
        let origin = parse_origin(ctx, col, &owner)?;
        let geom = child(col, "geometry").ok_or_else(|| {
            Error::invalid(ctx.what(col, &format!("{owner} <collision>")), "missing <geometry>")
        })?;
        let geometry = parse_geometry(ctx, geom, name, package_dirs)?;
        collisions.push(Collision { origin, geometry });
    }
    Ok(UrdfLink { name: name.to_string(), collisions })
}

fn parse_geometry(ctx: &Ctx, geom: Node, link: &str, package_dirs: &PackageDirs) -> Result<Geometry> {
    let owner = format!("link {link:?}");
    let shape = geom
        .children()
        .find(|n| n.is_element())
        .ok_or_else(|| Error::invalid(ctx.what(geom, &format!("{owner} <geometry>")), "empty <geometry>"))?;
    Ok(match shape.tag_name().name() {
        "sphere" => Geometry::Sphere { radius: parse_length(ctx, shape, "radius", &owner)? },
        "box" => {
            let size = parse_vec3(ctx, shape, "size", &owner)?
                .ok_or_else(|| Error::invalid(attr_what(ctx, shape, "size", &owner), "missing attribute"))?;
            if size.iter().any(|&s| s < 0.0) {
                return Err(Error::invalid(attr_what(ctx, shape, "size", &owner), "negative box size"));
            }
            Geometry::Box { size }
        }
        "cylinder" => Geometry::Cylinder {
            radius: parse_length(ctx, shape, "radius", &owner)?,
            length: parse_length(ctx, shape, "length", &owner)?,
        },
        "capsule" => Geometry::Capsule {
            radius: parse_length(ctx, shape, "radius", &owner)?,
            length: parse_length(ctx, shape, "length", &owner)?,
        },
        "mesh" => {
            let filename = shape.attribute("filename").ok_or_else(|| {
                Error::invalid(attr_what(ctx, shape, "filename", &owner), "missing attribute")
            })?;
            let scale = parse_vec3(ctx, shape, "scale", &owner)?.unwrap_or([1.0; 3]);
            Geometry::Mesh { path: resolve_mesh(ctx, filename, link, package_dirs)?, scale }
        }
        other => {
            return Err(Error::invalid(
                ctx.what(shape, &format!("{owner} <geometry>")),
                format!("unknown geometry <{other}> (expected sphere, box, cylinder, capsule or mesh)"),
            ))
        }
    })
}

/// Resolves a mesh `filename` (package://, file:// or relative) to an existing file.
fn resolve_mesh(ctx: &Ctx, filename: &str, link: &str, package_dirs: &PackageDirs) -> Result<PathBuf> {
    let relative_to_urdf = |p: &str| match &ctx.dir {
        Some(d) => d.join(p),
        None => PathBuf::from(p),
    };
    let path = if let Some(rest) = filename.strip_prefix("package://") {
        let (name, rel) = rest.split_once('/').unwrap_or((rest, ""));
        let rel = rel.trim_start_matches('/');
        if name.is_empty() || rel.is_empty() {
            return Err(Error::invalid(
                format!("{}: link {link:?}", ctx.file_str()),
                format!("malformed mesh URI {filename:?} (expected package://NAME/PATH)"),
            ));
        }
        let roots = package_roots(name, package_dirs, ctx.dir.as_deref());
        if roots.is_empty() {
            return Err(Error::Config {
                key: "package_dirs".into(),
                reason: format!(
                    "cannot find package {name:?} (mesh {filename:?} of link {link:?} in {}); \
                     pass package_dirs naming its folder",
                    ctx.file_str()
                ),
            });
        }
        let candidates: Vec<PathBuf> = roots.iter().map(|r| r.join(rel)).collect();
        match candidates.iter().find(|c| c.is_file()) {
            Some(found) => return Ok(found.clone()),
            None => candidates.into_iter().next().unwrap_or_else(|| PathBuf::from(rel)),
        }
    } else if let Some(rest) = filename.strip_prefix("file://") {
        relative_to_urdf(rest)
    } else {
        relative_to_urdf(filename)
    };
    if path.is_file() {
        Ok(path)
    } else {
        Err(Error::file(
            &path,
            format!(
                "collision mesh of link {link:?} not found (filename {filename:?} in {})",
                ctx.file_str()
            ),
        ))
    }
}

/// Existing folders that may be the root of package `name`, in search order.
fn package_roots(name: &str, package_dirs: &PackageDirs, urdf_dir: Option<&Path>) -> Vec<PathBuf> {
    let mut roots = Vec::new();
    let os_name = OsStr::new(name);
    match package_dirs {
        PackageDirs::None => {}
        PackageDirs::List(dirs) => {
            for d in dirs {
                let sub = d.join(name);
                if sub.is_dir() {
                    roots.push(sub);
                }
                if d.file_name() == Some(os_name) && d.is_dir() {
                    roots.push(d.clone());
                }
            }
        }
        PackageDirs::Map(map) => {
            roots.extend(map.iter().filter(|(n, d)| n == name && d.is_dir()).map(|(_, d)| d.clone()));
        }
    }
    if let Some(dir) = urdf_dir {
        roots.extend(dir.ancestors().filter(|a| a.file_name() == Some(os_name)).map(Path::to_path_buf));
    }
    roots
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::mesh::testutil::{box_triangles, temp_dir, write_binary_stl};

    fn robot(body: &str) -> String {
        format!("<?xml version=\"1.0\"?>\n<robot name=\"r\">\n{body}\n</robot>\n")
    }

    fn links(names: &[&str]) -> String {
        names.iter().map(|n| format!("<link name=\"{n}\"/>\n")).collect()
    }

    fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
        format!(
            "<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>{extra}</joint>\n"
        )
    }

    const LIM: &str = "<limit lower=\"-1\" upper=\"2\" effort=\"1\" velocity=\"1\"/>";

    fn parse(xml: &str) -> Result<UrdfChain> {
        parse_chain(xml, None, None, None, &PackageDirs::None)
    }

    fn parse_bt(xml: &str, base: Option<&str>, tip: Option<&str>) -> Result<UrdfChain> {
        parse_chain(xml, Some(Path::new("/tmp/robot.urdf")), base, tip, &PackageDirs::None)
    }

    /// Asserts the error's variant (by `pred`) and that its message names every `needles`.
    fn assert_err(r: Result<UrdfChain>, pred: impl Fn(&Error) -> bool, needles: &[&str]) {
        let e = r.expect_err("expected an error");
        assert!(pred(&e), "wrong variant: {e:?}");
        let msg = e.to_string();
        for n in needles {
            assert!(msg.contains(n), "message {msg:?} does not name {n:?}");
        }
    }

    fn invalid(e: &Error) -> bool {
        matches!(e, Error::InvalidValue { .. })
    }

    fn config(key: &'static str) -> impl Fn(&Error) -> bool {
        move |e| matches!(e, Error::Config { key: k, .. } if k == key)
    }

    #[test]
    fn revolute_chain_defaults() {
        let xml = robot(&format!(
            "{}{}{}",
            links(&["a", "b", "c"]),
            joint(
                "j1",
                "revolute",
                "a",
                "b",
                &format!("<origin xyz=\"0 0 0.5\" rpy=\"0 0 1.5\"/><axis xyz=\"0 0 2\"/>{LIM}")
            ),
            joint("j2", "revolute", "b", "c", LIM)
        ));
        let c = parse(&xml).expect("parse");
        assert_eq!((c.robot_name.as_str(), c.base_link.as_str(), c.tip_link.as_str()), ("r", "a", "c"));
        assert_eq!(c.joints.len(), 2);
        assert_eq!(c.joints[0].axis, [0.0, 0.0, 1.0]);
        assert_eq!(c.joints[0].origin, Origin { xyz: [0.0, 0.0, 0.5], rpy: [0.0, 0.0, 1.5] });
        assert_eq!(c.joints[1].axis, [1.0, 0.0, 0.0]);
        assert_eq!(c.joints[1].origin, Origin::default());
        assert_eq!(c.joints[1].limits, Some([-1.0, 2.0]));
        let names: Vec<&str> = c.links.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names, ["a", "b", "c"]);
    }

    #[test]
    fn prismatic_continuous_fixed_kinds() {
        let xml = robot(&format!(
            "{}{}{}{}",
            links(&["a", "b", "c", "d"]),
            joint("p", "prismatic", "a", "b", "<axis xyz=\"0 1 0\"/><limit lower=\"0\" upper=\"0.04\"/>"),
            joint("c1", "continuous", "b", "c", &format!("<axis xyz=\"0 0 -1\"/>{LIM}")),
            joint("f", "fixed", "c", "d", "<origin xyz=\"0 0 0.1\"/>")
        ));
        let c = parse(&xml).expect("parse");
        let kinds: Vec<JointKind> = c.joints.iter().map(|j| j.kind).collect();
        assert_eq!(kinds, [JointKind::Prismatic, JointKind::Continuous, JointKind::Fixed]);
        assert_eq!(c.joints[0].limits, Some([0.0, 0.04]));
        assert_eq!(c.joints[1].limits, None);
        assert_eq!(c.joints[1].axis, [0.0, 0.0, -1.0]);
        assert_eq!(c.joints[2].limits, None);
        assert_eq!(c.joints[2].origin.xyz, [0.0, 0.0, 0.1]);
    }

    #[test]
    fn fixed_only_chain() {
        let xml = robot(&format!("{}{}", links(&["a", "b"]), joint("f", "fixed", "a", "b", "")));
        let c = parse(&xml).expect("parse");
        assert_eq!(c.joints.len(), 1);
        assert_eq!(c.joints[0].kind, JointKind::Fixed);
    }

    fn tree_xml() -> String {
        robot(&format!(
            "{}{}{}{}{}",
            links(&["base", "arm", "left", "right", "cam"]),
            joint("j_arm", "revolute", "base", "arm", LIM),
            joint("j_left", "prismatic", "arm", "left", LIM),
            joint("j_right", "prismatic", "arm", "right", LIM),
            joint("j_cam", "floating", "base", "cam", "")
        ))
    }

    #[test]
    fn branching_tree_needs_tip_link() {
        let xml = tree_xml();
        assert_err(
            parse_bt(&xml, None, None),
            config("tip_link"),
            &["left", "right", "cam", "tip_link", "/tmp/robot.urdf"],
        );
        // The floating joint is off the chain: fine.
        let c = parse_bt(&xml, None, Some("right")).expect("parse");
        let names: Vec<&str> = c.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["j_arm", "j_right"]);
        let links: Vec<&str> = c.links.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(links, ["base", "arm", "right"]);
        // A sub-chain from an inner base.
        let c = parse_bt(&xml, Some("arm"), Some("left")).expect("parse");
        assert_eq!(c.joints.len(), 1);
        // Floating joint on the path is refused, naming it.
        assert_err(parse_bt(&xml, None, Some("cam")), invalid, &["j_cam", "floating", "/tmp/robot.urdf"]);
    }

    #[test]
    fn unknown_base_tip_and_no_path() {
        let xml = tree_xml();
        assert_err(parse_bt(&xml, Some("nope"), None), config("base_link"), &["nope"]);
        assert_err(parse_bt(&xml, None, Some("nope")), config("tip_link"), &["nope"]);
        assert_err(
            parse_bt(&xml, Some("left"), Some("right")),
            config("tip_link"),
            &["left", "right", "no path"],
        );
        assert_err(parse_bt(&xml, Some("arm"), Some("arm")), config("tip_link"), &["arm"]);
        assert_err(parse_bt(&xml, Some("left"), None), config("tip_link"), &["left", "no child joints"]);
    }

    #[test]
    fn several_roots_named() {
        let xml = robot(&format!("{}{}", links(&["a", "b", "lonely"]), joint("j", "fixed", "a", "b", "")));
        assert_err(parse(&xml), config("base_link"), &["\"a\"", "lonely"]);
        assert!(parse_bt(&xml, Some("a"), None).is_ok());
    }

    #[test]
    fn mimic_is_kept() {
        let xml = robot(&format!(
            "{}{}{}",
            links(&["a", "b", "c"]),
            joint("j1", "revolute", "a", "b", LIM),
            joint(
                "j2",
                "revolute",
                "b",
                "c",
                &format!("{LIM}<mimic joint=\"j1\" multiplier=\"-2\" offset=\"0.5\"/>")
            )
        ));
        let c = parse(&xml).expect("parse");
        assert_eq!(c.joints[1].mimic, Some(Mimic { joint: "j1".into(), multiplier: -2.0, offset: 0.5 }));
        let xml = xml.replace("multiplier=\"-2\" offset=\"0.5\"", "");
        assert_eq!(
            parse(&xml).expect("parse").joints[1].mimic.as_ref().map(|m| (m.multiplier, m.offset)),
            Some((1.0, 0.0))
        );
        let bad = xml.replace("mimic joint=\"j1\"", "mimic joint=\"ghost\"");
        assert_err(parse(&bad), invalid, &["j2", "ghost"]);
    }

    #[test]
    fn topology_errors_name_elements() {
        let missing = robot(&format!("{}{}", links(&["a"]), joint("j", "fixed", "a", "b", "")));
        assert_err(parse(&missing), invalid, &["\"j\"", "\"b\"", "does not exist"]);
        let two_parents = robot(&format!(
            "{}{}{}",
            links(&["a", "b", "c"]),
            joint("j1", "fixed", "a", "c", ""),
            joint("j2", "fixed", "b", "c", "")
        ));
        assert_err(parse(&two_parents), invalid, &["j1", "j2", "\"c\"", "two parents"]);
        let cycle = robot(&format!(
            "{}{}{}{}",
            links(&["root", "a", "b"]),
            joint("j0", "fixed", "root", "root2", ""),
            joint("j1", "fixed", "a", "b", ""),
            joint("j2", "fixed", "b", "a", "")
        ));
        assert_err(parse(&cycle), invalid, &["root2"]);
        let cycle = robot(&format!(
            "{}{}{}{}",
            links(&["root", "tip", "a", "b"]),
            joint("j0", "fixed", "root", "tip", ""),
            joint("j1", "fixed", "a", "b", ""),
            joint("j2", "fixed", "b", "a", "")
        ));
        // A root exists, but a and b form a detached cycle.
        assert_err(parse(&cycle), invalid, &["\"a\"", "\"b\"", "cycle"]);
        let only_cycle = robot(&format!(
            "{}{}{}",
            links(&["a", "b"]),
            joint("j1", "fixed", "a", "b", ""),
            joint("j2", "fixed", "b", "a", "")
        ));
        assert_err(parse(&only_cycle), invalid, &["cycle", "\"a\"", "\"b\""]);
        let self_loop = robot(&format!("{}{}", links(&["a"]), joint("j", "fixed", "a", "a", "")));
        assert_err(parse(&self_loop), invalid, &["\"j\"", "same link"]);
        let dup = robot(&links(&["a", "a"]));
        assert_err(parse(&dup), invalid, &["\"a\"", "duplicate"]);
    }

    fn one_joint(extra: &str, kind: &str) -> String {
        robot(&format!("{}{}", links(&["a", "b"]), joint("jx", kind, "a", "b", extra)))
    }

    #[test]
    fn numeric_errors_name_joint_and_file() {
        let file = &["jx", "/tmp/robot.urdf"];
        for extra in [
            format!("<origin xyz=\"0 nan 0\"/>{LIM}"),
            format!("<origin xyz=\"0 0 0\" rpy=\"inf 0 0\"/>{LIM}"),
            format!("<origin xyz=\"0 0 2e6\"/>{LIM}"),
            format!("<origin xyz=\"0 0\"/>{LIM}"),
            format!("<origin xyz=\"0 0 zero\"/>{LIM}"),
            format!("<axis xyz=\"0 0 0\"/>{LIM}"),
            format!("<axis xyz=\"NaN 0 1\"/>{LIM}"),
            "<limit lower=\"-inf\" upper=\"1\"/>".to_string(),
            "<limit lower=\"2\" upper=\"1\"/>".to_string(),
            "<origin xyz=\"0 0 0\"/>".to_string(),
        ] {
            assert_err(parse_bt(&one_joint(&extra, "revolute"), None, None), invalid, file);
        }
        assert_err(parse_bt(&one_joint("", "prismatic"), None, None), invalid, &["jx", "limit"]);
        assert_err(parse_bt(&one_joint("", "planar"), None, None), invalid, &["jx", "planar"]);
        assert_err(parse_bt(&one_joint("", "weird"), None, None), invalid, &["jx", "weird"]);
        let c = parse(&one_joint("", "continuous")).expect("continuous needs no limit");
        assert_eq!(c.joints[0].limits, None);
    }

    #[test]
    fn malformed_xml_reports_position() {
        let e =
            parse_bt("<robot name=\"r\">\n<link name=\"a\">\n</robot>", None, None).expect_err("malformed");
        assert!(matches!(e, Error::File { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(msg.contains("line 3") && msg.contains("/tmp/robot.urdf"), "{msg}");
        let e = parse("<model/>").expect_err("not a robot");
        assert!(e.to_string().contains("<model>"), "{e}");
        assert!(matches!(parse("<robot name=\"x\"/>"), Err(Error::File { .. })));
    }

    #[test]
    fn size_bounds() {
        let big = " ".repeat(MAX_URDF_BYTES + 1);
        assert!(matches!(parse(&big), Err(Error::File { .. })));
        let names: Vec<String> = (0..=MAX_ELEMENTS).map(|i| format!("l{i}")).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let e = parse(&robot(&links(&refs))).expect_err("too many links");
        assert!(matches!(e, Error::File { .. }) && e.to_string().contains("4096"), "{e}");
    }

    #[test]
    fn rpy_convention_is_rz_ry_rx() {
        let o = Origin { xyz: [0.1, -0.2, 0.3], rpy: [0.3, -0.7, 1.9] };
        let (rx, ry, rz) = (
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 0.3),
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), -0.7),
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 1.9),
        );
        let expected = rz * ry * rx;
        let r = o.rotation();
        for (i, row) in r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                approx::assert_abs_diff_eq!(*v, expected[(i, j)], epsilon = 1e-12);
            }
        }
        let p = [0.4, 0.5, -0.6];
        let q = o.transform_point(p);
        let q2 = o.isometry() * nalgebra::Point3::new(p[0], p[1], p[2]);
        for k in 0..3 {
            approx::assert_abs_diff_eq!(q[k], q2[k], epsilon = 1e-12);
        }
    }

    fn mesh_robot(filename: &str) -> String {
        robot(&format!(
            "<link name=\"a\"><collision><origin xyz=\"0 0 0.1\"/><geometry><mesh filename=\"{filename}\" scale=\"2 2 2\"/></geometry></collision>\
             <collision><geometry><cylinder radius=\"0.1\" length=\"0.3\"/></geometry></collision></link>\
             <link name=\"b\"><collision><geometry><box size=\"0.1 0.2 0.3\"/></geometry></collision>\
             <collision><geometry><sphere radius=\"0.05\"/></geometry></collision>\
             <collision><geometry><capsule radius=\"0.05\" length=\"0.2\"/></geometry></collision></link>\
             <link name=\"off\"><collision><geometry><mesh filename=\"package://nowhere/x.stl\"/></geometry></collision></link>\
             {}{}",
            joint("j", "revolute", "a", "b", LIM),
            joint("joff", "fixed", "a", "off", "")
        ))
    }

    #[test]
    fn mesh_resolution() {
        let root = temp_dir("pkg");
        let pkg = root.join("share").join("my_pkg");
        std::fs::create_dir_all(pkg.join("meshes")).expect("mkdir");
        std::fs::create_dir_all(pkg.join("urdf")).expect("mkdir");
        let mesh = pkg.join("meshes").join("m.stl");
        write_binary_stl(&mesh, &box_triangles([0.1; 3]));
        let urdf = pkg.join("urdf").join("r.urdf");
        let xml = mesh_robot("package://my_pkg/meshes/m.stl");
        let run = |dirs: &PackageDirs, src: Option<&Path>| parse_chain(&xml, src, Some("a"), Some("b"), dirs);
        let found = |c: UrdfChain| match &c.links[0].collisions[0].geometry {
            Geometry::Mesh { path, scale } => {
                assert_eq!(*scale, [2.0; 3]);
                std::fs::canonicalize(path).expect("exists")
            }
            g => panic!("not a mesh: {g:?}"),
        };
        let want = std::fs::canonicalize(&mesh).expect("canon");
        assert_eq!(
            found(run(&PackageDirs::List(vec![root.join("share")]), None).expect("list parent")),
            want
        );
        assert_eq!(found(run(&PackageDirs::List(vec![pkg.clone()]), None).expect("list named")), want);
        assert_eq!(
            found(run(&PackageDirs::Map(vec![("my_pkg".into(), pkg.clone())]), None).expect("map")),
            want
        );
        assert_eq!(found(run(&PackageDirs::None, Some(&urdf)).expect("ancestor")), want);
        assert_err(run(&PackageDirs::None, None), config("package_dirs"), &["my_pkg", "\"a\""]);
        // Package found, file missing.
        let gone = mesh_robot("package://my_pkg/meshes/gone.stl");
        let e =
            parse_chain(&gone, Some(&urdf), Some("a"), Some("b"), &PackageDirs::None).expect_err("missing");
        assert!(
            matches!(e, Error::File { .. })
                && e.to_string().contains("gone.stl")
                && e.to_string().contains("\"a\""),
            "{e}"
        );
        // Relative to the URDF folder, and file://.
        let rel = mesh_robot("../meshes/m.stl");
        assert_eq!(
            found(parse_chain(&rel, Some(&urdf), Some("a"), Some("b"), &PackageDirs::None).expect("rel")),
            want
        );
        let abs = mesh_robot(&format!("file://{}", mesh.display()));
        assert_eq!(
            found(parse_chain(&abs, None, Some("a"), Some("b"), &PackageDirs::None).expect("file://")),
            want
        );
        // Primitive geometry is parsed too.
        let c = run(&PackageDirs::None, Some(&urdf)).expect("parse");
        assert_eq!(c.links[0].collisions[0].origin.xyz, [0.0, 0.0, 0.1]);
        assert_eq!(c.links[0].collisions[1].geometry, Geometry::Cylinder { radius: 0.1, length: 0.3 });
        assert_eq!(c.links[1].collisions[0].geometry, Geometry::Box { size: [0.1, 0.2, 0.3] });
        assert_eq!(c.links[1].collisions[1].geometry, Geometry::Sphere { radius: 0.05 });
        assert_eq!(c.links[1].collisions[2].geometry, Geometry::Capsule { radius: 0.05, length: 0.2 });
        // Through parse_chain_file.
        std::fs::write(&urdf, &xml).expect("write urdf");
        assert!(parse_chain_file(&urdf, Some("a"), Some("b"), &PackageDirs::None).is_ok());
        let e = parse_chain_file(&root.join("none.urdf"), None, None, &PackageDirs::None).expect_err("io");
        assert!(matches!(e, Error::Io { .. }));
    }

    #[test]
    fn bad_geometry_names_link() {
        let xml = robot(&format!(
            "<link name=\"a\"/><link name=\"b\"><collision><geometry><sphere radius=\"-1\"/></geometry></collision></link>{}",
            joint("j", "fixed", "a", "b", "")
        ));
        assert_err(parse(&xml), invalid, &["\"b\"", "negative"]);
        let xml = xml.replace("<sphere radius=\"-1\"/>", "<cone/>");
        assert_err(parse(&xml), invalid, &["\"b\"", "cone"]);
        let xml = xml.replace("<cone/>", "<box size=\"1 1 inf\"/>");
        assert_err(parse(&xml), invalid, &["\"b\"", "non-finite"]);
        let xml = xml.replace("<box size=\"1 1 inf\"/>", "<mesh filename=\"package://\"/>");
        assert_err(parse(&xml), invalid, &["\"b\"", "malformed mesh URI"]);
    }
}
