//! The collision geometry of a robot: bodies, the allowed-collision matrix, the environment.

pub use super::distance::FramePoint;
use crate::error::ensure_finite;
use crate::kinematics::{Chain, DhConvention, Frame, MAX_DOF};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid body of the arm: capsules along segments between frame points, of one radius or
/// (fitted geometry) one radius per segment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body {
    pub name: String,
    pub segments: Vec<[FramePoint; 2]>,
    pub radius: f64,
    /// Per-segment radii (fitted capsules); empty = every segment has `radius`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub radii: Vec<f64>,
    /// Bodies resting on the ground (the base column, the first link) are not checked
    /// against it.
    pub ground_exempt: bool,
}

/// Shape of an environment obstacle (metres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ObstacleShape {
    Sphere {
        radius: f64,
    },
    /// An oriented box with half extents along its own axes.
    Box {
        half_extents: [f64; 3],
    },
    /// A capsule from `a` to `b` in the obstacle frame.
    Capsule {
        a: [f64; 3],
        b: [f64; 3],
        radius: f64,
    },
}

/// An obstacle placed by a pose (rotation row-major + translation) in the base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub name: String,
    pub shape: ObstacleShape,
    pub rotation: [f64; 9],
    pub translation: [f64; 3],
}

impl Obstacle {
    /// Validates the shape: positive finite sizes, a proper rotation, a non-degenerate capsule.
    pub fn new(
        name: impl Into<String>,
        shape: ObstacleShape,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> Result<Self> {
        let name = name.into();
        let what = format!("obstacle {name:?}");
        ensure_finite(&what, rotation.as_slice())?;
        crate::limits::check_coords(&format!("{what} center"), translation.as_slice())?;
        let bad = |r: String| Err(Error::invalid(what.clone(), r));
        let size = |name: &str, v: f64| crate::limits::check_size(&format!("{what} {name}"), v, false);
        match &shape {
            ObstacleShape::Sphere { radius } => size("sphere radius", *radius)?,
            ObstacleShape::Box { half_extents } => {
                for h in half_extents {
                    size("box half extents", *h)?;
                }
            }
            ObstacleShape::Capsule { a, b, radius } => {
                crate::limits::check_coords(&format!("{what} end a"), a)?;
                crate::limits::check_coords(&format!("{what} end b"), b)?;
                size("capsule radius", *radius)?;
            }
        }
        let orth = (rotation.transpose() * rotation - Matrix3::identity()).abs().max();
        if orth > 1e-9 || rotation.determinant() < 0.0 {
            return bad("rotation is not a proper rotation matrix".into());
        }
        let mut rot = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                rot[3 * r + c] = rotation[(r, c)];
            }
        }
        Ok(Obstacle {
            name,
            shape,
            rotation: rot,
            translation: [translation[0], translation[1], translation[2]],
        })
    }
}

/// What the collision checker knows about one robot. Derived pair lists are rebuilt by
/// every mutating method, so queries never see stale state.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CollisionModel {
    pub(crate) dof: usize,
    pub(crate) bodies: Vec<Body>,
    /// Allowed body pairs (i < j): never checked.
    pub(crate) allowed: Vec<(usize, usize)>,
    /// Ground plane height (z, base frame), `None` = no ground.
    pub(crate) ground: Option<f64>,
    pub(crate) obstacles: Vec<Obstacle>,
    #[serde(skip)]
    pub(crate) derived: Derived,
}

/// Flat lists used by the hot path.
#[derive(Clone, Debug, Default)]
pub(crate) struct Derived {
    /// (body, segment end a, end b, radius)
    pub segs: Vec<(usize, FramePoint, FramePoint, f64)>,
    /// segment index pairs to check against each other
    pub seg_pairs: Vec<(usize, usize)>,
    /// segment indices checked against the ground
    pub ground_segs: Vec<usize>,
}

/// The segments of every link: along the DH segments (an L-shaped pair where a link has both
/// d and a), or straight from one joint frame's origin to the next for general joints.
fn link_segments(robot: &Chain) -> Vec<Vec<[FramePoint; 2]>> {
    let Some(conv) = robot.convention() else {
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        let n = robot.dof();
        let home: Vec<f64> = robot.limits().iter().map(|l| 0.0f64.clamp(l[0], l[1])).collect();
        robot.frames(&home, &mut frames[..n + 1]);
        return (0..n)
            .map(|i| {
                let gap = (frames[i + 1].pos - frames[i].pos).norm();
                if gap > 1e-12 {
                    vec![[fp(i, 0.0, 0.0, 0.0), fp(i + 1, 0.0, 0.0, 0.0)]]
                } else {
                    Vec::new()
                }
            })
            .collect();
    };
    robot
        .dh()
        .iter()
        .enumerate()
        .map(|(i, row)| {
            // Link i+1 runs from origin of frame i to origin of frame i+1 through a corner.
            let (corner, l1, l2) = match conv {
                DhConvention::Standard => (fp(i, 0.0, 0.0, row.d), row.d.abs(), row.a.abs()),
                DhConvention::Modified => (fp(i, row.a, 0.0, 0.0), row.a.abs(), row.d.abs()),
            };
            let (start, end) = (fp(i, 0.0, 0.0, 0.0), fp(i + 1, 0.0, 0.0, 0.0));
            let mut segments = Vec::new();
            if l1 > 1e-12 {
                segments.push([start, corner]);
            }
            if l2 > 1e-12 {
                segments.push([corner, end]);
            }
            segments
        })
        .collect()
}

fn fp(frame: usize, x: f64, y: f64, z: f64) -> FramePoint {
    FramePoint { frame, offset: [x, y, z] }
}

impl CollisionModel {
    /// No bodies, no ground: nothing ever collides.
    pub fn empty(dof: usize) -> Self {
        CollisionModel {
            dof,
            bodies: Vec::new(),
            allowed: Vec::new(),
            ground: None,
            obstacles: Vec::new(),
            derived: Derived::default(),
        }
    }

    /// The design's geometry for `paper-arm`: base column (0,0,0)→(0,0,0.030) r 0.012,
    /// upper arm O1→O2 r 0.008, forearm O2→O3 r 0.006; ground z = 0; adjacent pairs allowed.
    pub fn paper_arm() -> Self {
        let bodies = vec![
            Body {
                name: "base".into(),
                segments: vec![[fp(0, 0.0, 0.0, 0.0), fp(1, 0.0, 0.0, 0.0)]],
                radius: 0.012,
                radii: Vec::new(),
                ground_exempt: true,
            },
            Body {
                name: "upper_arm".into(),
                segments: vec![[fp(1, 0.0, 0.0, 0.0), fp(2, 0.0, 0.0, 0.0)]],
                radius: 0.008,
                radii: Vec::new(),
                ground_exempt: false,
            },
            Body {
                name: "forearm".into(),
                segments: vec![[fp(2, 0.0, 0.0, 0.0), fp(3, 0.0, 0.0, 0.0)]],
                radius: 0.006,
                radii: Vec::new(),
                ground_exempt: false,
            },
        ];
        let mut m = CollisionModel {
            dof: 3,
            bodies,
            allowed: vec![(0, 1), (1, 2)],
            ground: Some(0.0),
            obstacles: Vec::new(),
            derived: Derived::default(),
        };
        m.rebuild();
        m
    }

    /// Capsules along every DH link with the given per-link radii (a link with both d and a
    /// gets its L-shaped pair of capsules). The first link is exempt from the ground; allowed
    /// pairs are the adjacent ones (links joined through geometry-less links count as
    /// adjacent) plus, like MoveIt's "Default" rule, pairs already touching at the home pose
    /// (zero clamped into the limits) — those are modelling artefacts of capsule geometry.
    pub fn uniform(robot: &Chain, radii: &[f64]) -> Self {
        let n = robot.dof();
        let bodies = link_segments(robot)
            .into_iter()
            .enumerate()
            .map(|(i, segments)| Body {
                name: format!("link{}", i + 1),
                segments,
                radius: radii.get(i).copied().unwrap_or(0.0),
                radii: Vec::new(),
                ground_exempt: i == 0,
            })
            .collect();
        let links: Vec<usize> = (0..n).collect();
        Self::assemble(robot, bodies, &links, Some(0.0))
    }

    /// A model of `bodies` (body i belongs to link `links[i]`, links numbered along the
    /// chain) with the default allowed pairs: bodies of one link, adjacent links (links joined
    /// through geometry-less links count as adjacent) and — MoveIt's "Default" rule — pairs
    /// already touching at the home pose (zero clamped into the limits).
    pub fn assemble(robot: &Chain, bodies: Vec<Body>, links: &[usize], ground: Option<f64>) -> Self {
        let n = robot.dof();
        let mut m = CollisionModel {
            dof: n,
            bodies,
            allowed: Vec::new(),
            ground,
            obstacles: Vec::new(),
            derived: Derived::default(),
        };
        let has_geometry: Vec<bool> = m.bodies.iter().map(|b| !b.segments.is_empty()).collect();
        for i in 0..m.bodies.len() {
            for j in i + 1..m.bodies.len() {
                let (lo, hi) = (links[i].min(links[j]), links[i].max(links[j]));
                let between = (0..m.bodies.len()).any(|k| has_geometry[k] && links[k] > lo && links[k] < hi);
                if !between {
                    m.allowed.push((i, j));
                }
            }
        }
        m.rebuild();
        let home: Vec<f64> = robot.limits().iter().map(|l| 0.0f64.clamp(l[0], l[1])).collect();
        let touching = m.colliding_pairs(robot, &home);
        m.allow_all(touching);
        m
    }

    /// Body pairs (i < j) among the checked ones whose capsules penetrate at `q`.
    pub fn colliding_pairs(&self, robot: &Chain, q: &[f64]) -> Vec<(usize, usize)> {
        let n = robot.dof();
        let mut frames = [Frame::identity(); MAX_DOF + 1];
        robot.frames(q, &mut frames[..n + 1]);
        let d = &self.derived;
        let mut out = Vec::new();
        for &(a, b) in &d.seg_pairs {
            let (ba, bb) = (d.segs[a].0, d.segs[b].0);
            if super::distance::seg_pair_clearance(&d.segs[a], &d.segs[b], &frames) < 0.0 {
                out.push((ba.min(bb), ba.max(bb)));
            }
        }
        out
    }

    /// Adds allowed pairs (i < j) and rebuilds the pair lists.
    fn allow_all(&mut self, pairs: Vec<(usize, usize)>) {
        self.allowed.extend(pairs);
        self.allowed.sort_unstable();
        self.allowed.dedup();
        self.rebuild();
    }

    /// MoveIt Setup Assistant's "never in collision" pass: checked body pairs that collide in
    /// none of `samples` random configurations (uniform in the limits, stream `seed`) become
    /// allowed. Returns how many pairs it allowed.
    pub fn allow_never_colliding(&mut self, robot: &Chain, samples: usize, seed: u64) -> usize {
        let mut ever = std::collections::BTreeSet::new();
        for s in 0..samples {
            let mut r = crate::rng::stream(seed ^ crate::rng::tag::NEVER_COLLIDING, s as u64, 0);
            let q: Vec<f64> =
                robot.limits().iter().map(|l| crate::rng::uniform(&mut r, l[0], l[1])).collect();
            ever.extend(self.colliding_pairs(robot, &q));
        }
        let never: Vec<(usize, usize)> =
            self.checked_pairs().into_iter().filter(|p| !ever.contains(p)).collect();
        let k = never.len();
        self.allow_all(never);
        k
    }

    /// The default model for a robot built from a DH table: zero-radius link segments,
    /// ground on (see [`CollisionModel::uniform`]).
    pub fn default_for(robot: &Chain) -> Self {
        Self::uniform(robot, &vec![0.0; robot.dof()])
    }

    pub(crate) fn check_dof(&self, dof: usize) -> Result<()> {
        if self.dof != dof {
            return Err(Error::shape(
                "collision model",
                format!("a model for {dof} joints"),
                format!("a model for {} joints", self.dof),
            ));
        }
        Ok(())
    }

    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    pub fn ground(&self) -> Option<f64> {
        self.ground
    }
    /// Allowed (never checked) body pairs, `i < j`.
    pub fn allowed_pairs(&self) -> &[(usize, usize)] {
        &self.allowed
    }
    /// Checked body pairs, `i < j`.
    pub fn checked_pairs(&self) -> Vec<(usize, usize)> {
        let n = self.bodies.len();
        let mut v = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if !self.allowed.contains(&(i, j))
                    && !self.bodies[i].segments.is_empty()
                    && !self.bodies[j].segments.is_empty()
                {
                    v.push((i, j));
                }
            }
        }
        v
    }

    /// Index of a body by name.
    pub fn body_index(&self, name: &str) -> Result<usize> {
        self.bodies.iter().position(|b| b.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.bodies.iter().map(|b| b.name.as_str()).collect();
            Error::invalid("body", format!("unknown body {name:?}; bodies: {}", names.join(", ")))
        })
    }

    /// Sets the capsule radius of a body (finite, ≥ 0).
    pub fn set_radius(&mut self, body: usize, radius: f64) -> Result<()> {
        self.check_body(body)?;
        crate::limits::check_size(&format!("radius of body {:?}", self.bodies[body].name), radius, true)?;
        self.bodies[body].radius = radius;
        self.bodies[body].radii.clear(); // one radius for every capsule of the body now
        self.rebuild();
        Ok(())
    }

    fn check_body(&self, i: usize) -> Result<()> {
        if i >= self.bodies.len() {
            return Err(Error::invalid(
                "body",
                format!("index {i} out of range (the model has {} bodies)", self.bodies.len()),
            ));
        }
        Ok(())
    }

    /// Lets bodies `a` and `b` touch (the pair is no longer checked).
    pub fn allow(&mut self, a: usize, b: usize) -> Result<()> {
        self.check_body(a)?;
        self.check_body(b)?;
        if a == b {
            return Err(Error::invalid("allow", "a body is never checked against itself"));
        }
        let p = (a.min(b), a.max(b));
        if !self.allowed.contains(&p) {
            self.allowed.push(p);
            self.allowed.sort_unstable();
        }
        self.rebuild();
        Ok(())
    }

    /// Makes the pair `a`–`b` checked again.
    pub fn forbid(&mut self, a: usize, b: usize) -> Result<()> {
        self.check_body(a)?;
        self.check_body(b)?;
        let p = (a.min(b), a.max(b));
        self.allowed.retain(|&x| x != p);
        self.rebuild();
        Ok(())
    }

    /// Turns the ground plane on at height `z` (base frame), or off with `None`.
    pub fn set_ground(&mut self, z: Option<f64>) -> Result<()> {
        if let Some(z) = z {
            crate::limits::check_coords("ground height", &[z])?;
        }
        self.ground = z;
        self.rebuild();
        Ok(())
    }

    /// Adds an obstacle; returns its index.
    pub fn add_obstacle(&mut self, o: Obstacle) -> usize {
        self.obstacles.push(o);
        self.obstacles.len() - 1
    }

    /// Removes every obstacle.
    pub fn clear_obstacles(&mut self) {
        self.obstacles.clear();
    }

    /// Recomputes the flat pair lists from bodies, allowed pairs and ground.
    pub(crate) fn rebuild(&mut self) {
        let mut d = Derived::default();
        for (bi, b) in self.bodies.iter().enumerate() {
            for (k, s) in b.segments.iter().enumerate() {
                d.segs.push((bi, s[0], s[1], b.radii.get(k).copied().unwrap_or(b.radius)));
            }
        }
        for a in 0..d.segs.len() {
            for b in a + 1..d.segs.len() {
                let (ba, bb) = (d.segs[a].0, d.segs[b].0);
                if ba != bb && !self.allowed.contains(&(ba.min(bb), ba.max(bb))) {
                    d.seg_pairs.push((a, b));
                }
            }
            if self.ground.is_some() && !self.bodies[d.segs[a].0].ground_exempt {
                d.ground_segs.push(a);
            }
        }
        self.derived = d;
    }

    /// Allowed pairs, ground and obstacles of a deserialised model, as the mutators check them.
    fn validate_environment(&mut self) -> Result<()> {
        let n = self.bodies.len();
        if let Some(&(i, j)) = self.allowed.iter().find(|&&(i, j)| !(i < j && j < n)) {
            return Err(Error::invalid(
                "allowed pair",
                format!("({i}, {j}) needs i < j < {n} (the number of bodies)"),
            ));
        }
        if let Some(z) = self.ground {
            crate::limits::check_coords("ground height", &[z])?;
        }
        let obstacles = std::mem::take(&mut self.obstacles);
        for o in obstacles {
            let r = Matrix3::from_row_slice(&o.rotation);
            self.obstacles.push(Obstacle::new(o.name, o.shape, r, Vector3::from(o.translation))?);
        }
        Ok(())
    }

    /// Restores derived state after deserialisation and checks everything the public
    /// mutators check: bodies' frames, radii and offsets, allowed pairs, the ground and every
    /// obstacle (rebuilt through [`Obstacle::new`]).
    pub fn validated(mut self, dof: usize) -> Result<Self> {
        self.check_dof(dof)?;
        self.validate_environment()?;
        for b in &self.bodies {
            for r in std::iter::once(b.radius).chain(b.radii.iter().copied()) {
                crate::limits::check_size(&format!("radius of body {:?}", b.name), r, true)?;
            }
            if !b.radii.is_empty() && b.radii.len() != b.segments.len() {
                return Err(Error::invalid(
                    format!("body {:?}", b.name),
                    format!("{} radii for {} segments", b.radii.len(), b.segments.len()),
                ));
            }
            for s in &b.segments {
                for p in s {
                    if p.frame > dof {
                        return Err(Error::invalid(
                            format!("body {:?}", b.name),
                            format!("frame {} > dof {dof}", p.frame),
                        ));
                    }
                    crate::limits::check_coords(&format!("body {:?}", b.name), &p.offset)?;
                }
            }
        }
        self.rebuild();
        Ok(self)
    }
}
