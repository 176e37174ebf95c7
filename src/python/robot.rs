//! `Robot`: kinematics and collision queries of one arm (mirrors `kinematics/` and
//! `collision/`). Convert → call core (GIL released for batches) → convert.

use super::conv::{out_shape, to_array, Array, Positions, Vec3};
use super::pickle::{self, Pickle};
use crate::collision::{CollisionModel, Obstacle, ObstacleShape};
use crate::kinematics::{self as k, DhRow, Frame};
use crate::robot::{capsules_batch, clearance_batch, in_collision_batch, RobotSpec};
use crate::Error;
use nalgebra::{Matrix3, Vector3};
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict};

/// A serial robot arm: DH table, joint limits, base/tool, link capsules and environment.
#[pyclass(name = "Robot", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyRobot {
    pub inner: crate::robot::Robot,
}

fn frame_to<'py>(py: Python<'py>, f: &Frame) -> PyResult<Bound<'py, PyAny>> {
    let mut m = vec![0.0; 16];
    f.write_row_major(&mut m);
    to_array(py, m, &[4, 4])
}

impl Pickle for PyRobot {
    const WHAT: &'static str = "Robot";
    type State = RobotSpec;
    fn state(&self) -> RobotSpec {
        self.inner.spec()
    }
    fn restore(spec: RobotSpec) -> crate::Result<Self> {
        Ok(PyRobot { inner: crate::robot::Robot::from_spec(&spec)? })
    }
}

impl PyRobot {
    fn body(&self, b: &Bound<'_, PyAny>) -> PyResult<usize> {
        if let Ok(i) = b.extract::<usize>() {
            return Ok(i);
        }
        let name: String =
            b.extract().map_err(|_| Error::invalid("body", "must be a body name (str) or index (int)"))?;
        Ok(self.inner.collision().body_index(&name)?)
    }

    fn add_obstacle(
        &mut self,
        name: Option<String>,
        shape: ObstacleShape,
        rot: Matrix3<f64>,
        t: Vector3<f64>,
    ) -> PyResult<usize> {
        let name = name.unwrap_or_else(|| format!("obstacle{}", self.inner.collision().obstacles().len()));
        let o = Obstacle::new(name, shape, rot, t)?;
        Ok(self.inner.collision_mut().add_obstacle(o))
    }

    /// `q` as a batch of this robot's joint vectors.
    fn joints(&self, q: Array) -> crate::Result<super::conv::Batch> {
        q.batch("q", self.inner.dof())
    }
}

/// Joint limits `(n, 2)` of a DH table of `n` rows.
/// `package_dirs` as a list of folders or a dict NAME → folder.
fn package_dirs_of(obj: Option<&Bound<'_, PyAny>>) -> PyResult<crate::urdf::PackageDirs> {
    use crate::urdf::PackageDirs;
    let Some(obj) = obj else { return Ok(PackageDirs::None) };
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut map = Vec::new();
        for (k, v) in d.iter() {
            map.push((k.extract::<String>()?, v.extract::<std::path::PathBuf>()?));
        }
        return Ok(PackageDirs::Map(map));
    }
    if let Ok(p) = obj.extract::<std::path::PathBuf>() {
        return Ok(PackageDirs::List(vec![p]));
    }
    let list: Vec<std::path::PathBuf> = obj.extract().map_err(|_| {
        Error::invalid("package_dirs", "must be a folder, a list of folders or a dict NAME -> folder")
    })?;
    Ok(PackageDirs::List(list))
}

fn limits_of(l: Array, n: usize) -> crate::Result<Vec<[f64; 2]>> {
    let (v, m) = l.rows("joint_limits", 2)?;
    if m != n {
        return Err(Error::shape("joint_limits", format!("({n}, 2)"), format!("({m}, 2)")));
    }
    Ok(v.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
}

#[pymethods]
impl PyRobot {
    /// A built-in robot: "paper-arm", "puma560", "ur5" or "panda".
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        Ok(PyRobot { inner: crate::robot::preset(name)? })
    }

    /// Names of the built-in robots.
    #[staticmethod]
    fn presets() -> Vec<&'static str> {
        k::PRESETS.to_vec()
    }

    /// A robot from a URDF file path or URDF XML text: the chain from `base_link` (default the
    /// root) to `tip_link` (default the single leaf; an error lists the leaves otherwise),
    /// joint names/types/limits from the file, collision capsules fitted to each link's
    /// `<collision>` primitives and meshes (STL, OBJ). `package_dirs`: folders (list) or
    /// NAME → folder (dict) for `package://NAME/...` URIs; the URDF's own folders are tried
    /// too. `allowed_pairs`: link pairs never checked; `acm_samples`/`acm_seed`: the
    /// never-in-collision pass over random configurations (0 = off).
    #[staticmethod]
    #[pyo3(signature = (path_or_xml, *, base_link=None, tip_link=None, package_dirs=None, allowed_pairs=None, max_capsules=3, acm_samples=10_000, acm_seed=0, ground=Some(0.0)))]
    #[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
    fn from_urdf(
        py: Python<'_>,
        path_or_xml: std::path::PathBuf,
        base_link: Option<String>,
        tip_link: Option<String>,
        package_dirs: Option<&Bound<'_, PyAny>>,
        allowed_pairs: Option<Vec<(String, String)>>,
        max_capsules: usize,
        acm_samples: usize,
        acm_seed: u64,
        ground: Option<f64>,
    ) -> PyResult<Self> {
        let package_dirs = package_dirs_of(package_dirs)?;
        let opts = crate::urdf::UrdfOptions {
            base_link,
            tip_link,
            package_dirs,
            max_capsules,
            acm_samples,
            acm_seed,
            allowed_pairs: allowed_pairs.unwrap_or_default(),
            ground,
        };
        let src = path_or_xml.to_string_lossy().into_owned();
        Ok(PyRobot { inner: py.detach(|| crate::robot::Robot::from_urdf(&src, &opts))? })
    }

    /// Joint names (the URDF's, or `joint1`… for DH tables).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names().to_vec()
    }
    /// Names of the frames `frames(q)` returns: the base link, then each joint's child link.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner.link_names().to_vec()
    }
    /// Joint types: "revolute", "continuous" or "prismatic".
    #[getter]
    fn joint_types(&self) -> Vec<String> {
        self.inner.joint_types().iter().map(|t| format!("{t:?}").to_lowercase()).collect()
    }
    /// Hash of the kinematic + collision description (models and datasets are matched by it).
    #[getter]
    fn description_hash(&self) -> String {
        self.inner.spec().description_hash()
    }

    /// A robot from a DH table `dh` (n, 4) with columns [theta_offset, d, a, alpha].
    #[staticmethod]
    #[pyo3(signature = (dh, convention="standard", joint_limits=None, base=None, tool=None, name="custom", reach=None, link_radii=None))]
    #[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
    fn from_dh(
        dh: Array,
        convention: &str,
        joint_limits: Option<Array>,
        base: Option<Array>,
        tool: Option<Array>,
        name: &str,
        reach: Option<f64>,
        link_radii: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let (data, n) = dh.rows("dh", 4)?;
        let table = data
            .chunks_exact(4)
            .map(|r| DhRow { theta_offset: r[0], d: r[1], a: r[2], alpha: r[3] })
            .collect();
        let limits = joint_limits.map(|l| limits_of(l, n)).transpose()?;
        let base = base.map(|b| b.frame("base")).transpose()?;
        let tool = tool.map(|t| t.frame("tool")).transpose()?;
        let mut r = crate::robot::Robot::new(name, convention.parse()?, table, limits, base, tool)?;
        if let Some(reach) = reach {
            r = r.with_reach(reach)?;
        }
        if let Some(radii) = link_radii {
            if radii.len() != r.dof() {
                return Err(Error::shape(
                    "link_radii",
                    format!("({},)", r.dof()),
                    format!("({},)", radii.len()),
                )
                .into());
            }
            let m = CollisionModel::uniform(&r, &radii).validated(r.dof())?;
            r.set_collision(m)?;
        }
        Ok(PyRobot { inner: r })
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    #[getter]
    fn convention(&self) -> &'static str {
        self.inner.convention().map_or("joints", |c| c.name())
    }
    /// Whether the robot has paper-arm's structure (3 joints, standard DH, d1 with
    /// alpha1 = 90 deg, two planar links, no base/tool): analytic IK and branch coverage apply.
    #[getter]
    fn is_paper_arm(&self) -> bool {
        self.inner.is_paper_arm_structure()
    }
    /// Characteristic reach (m), used for normalisation and GRMSE %.
    #[getter]
    fn reach(&self) -> f64 {
        self.inner.reach()
    }
    /// DH table (n, 4): [theta_offset, d, a, alpha].
    #[getter]
    fn dh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self.inner.dh().iter().flat_map(|r| [r.theta_offset, r.d, r.a, r.alpha]).collect();
        to_array(py, v, &[self.inner.dh().len(), 4])
    }
    /// Joint limits (n, 2): [min, max] in radians.
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = self.inner.limits().iter().flat_map(|l| [l[0], l[1]]).collect();
        to_array(py, v, &[self.inner.dof(), 2])
    }
    #[getter]
    fn base<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        frame_to(py, self.inner.base())
    }
    #[getter]
    fn tool<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        frame_to(py, self.inner.tool())
    }

    /// End-effector poses: q (N, dof) → (N, 4, 4); q (dof,) → (4, 4).
    fn fk<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| k::fk_batch(r, &b.data))?;
        to_array(py, out, &out_shape(&b, &[4, 4]))
    }

    /// End-effector positions: (N, dof) → (N, 3).
    fn position<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| k::position_batch(r, &b.data))?;
        to_array(py, out, &out_shape(&b, &[3]))
    }

    /// Geometric Jacobians in the base frame: (N, dof) → (N, 6, dof), linear rows first.
    fn jacobian<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.dof();
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| k::jacobian_batch(r, &b.data))?;
        to_array(py, out, &out_shape(&b, &[6, d]))
    }

    /// Closed-form IK (paper-arm structure only): x (N, 3) → (N, 4, 3); NaN rows mark
    /// absent branches (unreachable, outside limits, or coinciding at the boundary).
    fn analytic_ik<'py>(&self, py: Python<'py>, x: Positions) -> PyResult<Bound<'py, PyAny>> {
        let b = x.0;
        let r = &self.inner;
        let out = py.detach(|| k::analytic_ik_batch(r, &b.data))?;
        to_array(py, out, &out_shape(&b, &[4, 3]))
    }

    /// Closed-form IK of the UR structure (e.g. the `ur5` preset): one pose (4, 4) or (7,)
    /// → (n, 6), its n ≤ 8 branches (angles in (−π, π], limits and collisions not applied);
    /// (0, 6) when the pose is out of reach. InvalidValueError for other robots.
    fn ur_ik<'py>(&self, py: Python<'py>, pose: super::conv::Targets) -> PyResult<Bound<'py, PyAny>> {
        if !k::is_ur_structure(&self.inner) {
            return Err(crate::Error::invalid("ur_ik", "defined only for UR-structured robots").into());
        }
        let super::conv::Targets::Poses { poses, single: true } = pose else {
            return Err(crate::Error::shape("pose", "(4, 4) or (7,)", "positions or a batch").into());
        };
        let mut out = [[0.0; 6]; 8];
        let n = k::ur_ik(&self.inner, &poses[0], &mut out);
        to_array(py, out[..n].iter().flatten().copied().collect(), &[n, 6])
    }

    /// Joint velocities from end-effector velocities (paper eq. 24) by a damped
    /// pseudo-inverse: q (N, dof), xdot (N, 3) linear or (N, 6) linear+angular → (N, dof).
    fn joint_velocities<'py>(&self, py: Python<'py>, q: Array, xdot: Array) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.dof();
        let bq = self.joints(q)?;
        let w = if xdot.shape.last() == Some(&6) { 6 } else { 3 };
        let got = format!("{:?}", xdot.shape);
        let bx = xdot.batch("xdot", w)?;
        if bx.n != bq.n || bx.single != bq.single {
            // Batched q needs batched xdot of as many rows; a single q a single xdot.
            let want = if bq.single { format!("({w},) like q") } else { format!("({}, {w}) like q", bq.n) };
            return Err(Error::shape("xdot", want, got).into());
        }
        let r = &self.inner;
        let out = py.detach(|| k::joint_velocities_batch(r, &bq.data, &bx.data))?;
        to_array(py, out, &out_shape(&bq, &[d]))
    }

    /// Every joint frame: q (N, dof) → (N, dof + 1, 4, 4); the base first, then the frame after
    /// each link (the tool is not applied: `frames[..., -1, :, :] @ tool == fk`).
    fn frames<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.dof();
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| k::frames_batch(r, &b.data))?;
        to_array(py, out, &out_shape(&b, &[d + 1, 4, 4]))
    }

    /// The collision capsules in world space, for plots: dict with `a` and `b` (N, S, 3)
    /// segment ends (m), `radius` (S,) and `body` (S names); (S, 3) ends for one q (dof,).
    fn capsules<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyDict>> {
        let b = self.joints(q)?;
        let r = &self.inner;
        let c = py.detach(|| capsules_batch(r, &b.data))?;
        let s = c.radius.len();
        let out = PyDict::new(py);
        out.set_item("a", to_array(py, c.a, &out_shape(&b, &[s, 3]))?)?;
        out.set_item("b", to_array(py, c.b, &out_shape(&b, &[s, 3]))?)?;
        out.set_item("radius", to_array(py, c.radius, &[s])?)?;
        out.set_item("body", c.body)?;
        Ok(out)
    }

    /// Whether configurations collide (self, ground, obstacles): (N, dof) → (N,) bool.
    fn in_collision<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| in_collision_batch(r, &b.data))?;
        if b.single {
            return Ok(pyo3::types::PyBool::new(py, out[0]).to_owned().into_any());
        }
        to_array(py, out, &[b.n])
    }

    /// Signed clearance (m, negative = penetration depth): (N, dof) → (N,).
    fn clearance<'py>(&self, py: Python<'py>, q: Array) -> PyResult<Bound<'py, PyAny>> {
        let b = self.joints(q)?;
        let r = &self.inner;
        let out = py.detach(|| clearance_batch(r, &b.data))?;
        if b.single {
            return Ok(pyo3::types::PyFloat::new(py, out[0]).into_any());
        }
        to_array(py, out, &[b.n])
    }

    /// The closest checked pair of one configuration: (clearance, name_a, name_b).
    fn closest_pair(&self, q: Array) -> PyResult<(f64, String, String)> {
        let b = self.joints(q)?;
        if !b.single {
            return Err(PyErr::from(Error::shape(
                "q",
                format!("({},)", self.inner.dof()),
                format!("({}, {})", b.n, self.inner.dof()),
            )));
        }
        let c = self.inner.contact(&b.data);
        let (a, bname) = self.inner.pair_names(c.pair);
        Ok((c.clearance, a, bname))
    }

    /// Raises JointLimitError naming the first joint outside its limits (first row first).
    fn check_limits(&self, py: Python<'_>, q: Array) -> PyResult<()> {
        let b = self.joints(q)?;
        let r = &self.inner;
        Ok(py.detach(|| k::check_limits_batch(r, &b.data))?)
    }

    /// Names of the collision bodies, in index order.
    #[getter]
    fn bodies(&self) -> Vec<String> {
        self.inner.collision().bodies().iter().map(|b| b.name.clone()).collect()
    }
    /// Capsule radius of each body (m).
    #[getter]
    fn body_radii(&self) -> Vec<f64> {
        self.inner.collision().bodies().iter().map(|b| b.radius).collect()
    }
    /// Body pairs that are checked against each other.
    fn checked_pairs(&self) -> Vec<(String, String)> {
        let b = self.inner.collision().bodies();
        self.inner
            .collision()
            .checked_pairs()
            .into_iter()
            .map(|(i, j)| (b[i].name.clone(), b[j].name.clone()))
            .collect()
    }
    /// Sets a body's capsule radius (m).
    fn set_radius(&mut self, body: &Bound<'_, PyAny>, radius: f64) -> PyResult<()> {
        let i = self.body(body)?;
        Ok(self.inner.collision_mut().set_radius(i, radius)?)
    }
    /// Lets two bodies touch (the pair is no longer checked).
    fn allow_collision(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (i, j) = (self.body(a)?, self.body(b)?);
        Ok(self.inner.collision_mut().allow(i, j)?)
    }
    /// Makes a body pair checked.
    fn forbid_collision(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (i, j) = (self.body(a)?, self.body(b)?);
        Ok(self.inner.collision_mut().forbid(i, j)?)
    }
    /// Ground plane height z (m), or None to remove the ground.
    #[pyo3(signature = (z=Some(0.0)))]
    fn set_ground(&mut self, z: Option<f64>) -> PyResult<()> {
        Ok(self.inner.collision_mut().set_ground(z)?)
    }
    #[getter]
    fn ground(&self) -> Option<f64> {
        self.inner.collision().ground()
    }
    /// Adds a sphere obstacle; returns its index.
    #[pyo3(signature = (center, radius, name=None))]
    fn add_sphere(&mut self, center: Vec3, radius: f64, name: Option<String>) -> PyResult<usize> {
        let c = center.0;
        self.add_obstacle(name, ObstacleShape::Sphere { radius }, Matrix3::identity(), c)
    }
    /// Adds an oriented box: `center` (3,), `half_extents` (3,), optional `rotation` (3, 3).
    #[pyo3(signature = (center, half_extents, rotation=None, name=None))]
    fn add_box(
        &mut self,
        center: Vec3,
        half_extents: Vec3,
        rotation: Option<Array>,
        name: Option<String>,
    ) -> PyResult<usize> {
        let c = center.0;
        let h = half_extents.0;
        let rot = match rotation {
            Some(r) => Matrix3::from_row_slice(&r.exact("rotation", &[3, 3])?),
            None => Matrix3::identity(),
        };
        self.add_obstacle(name, ObstacleShape::Box { half_extents: [h[0], h[1], h[2]] }, rot, c)
    }
    /// Adds a capsule obstacle from `a` to `b` (base frame) with `radius`.
    #[pyo3(signature = (a, b, radius, name=None))]
    fn add_capsule(&mut self, a: Vec3, b: Vec3, radius: f64, name: Option<String>) -> PyResult<usize> {
        let (a, b) = (a.0, b.0);
        self.add_obstacle(
            name,
            ObstacleShape::Capsule { a: [a[0], a[1], a[2]], b: [b[0], b[1], b[2]], radius },
            Matrix3::identity(),
            Vector3::zeros(),
        )
    }
    /// Removes every obstacle.
    fn clear_obstacles(&mut self) {
        self.inner.collision_mut().clear_obstacles()
    }
    /// Names of the obstacles.
    #[getter]
    fn obstacles(&self) -> Vec<String> {
        self.inner.collision().obstacles().iter().map(|o| o.name.clone()).collect()
    }

    /// Pickle support: the full description (DH, limits, base/tool, collision model,
    /// obstacles), so robots travel to Ray workers unchanged.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        pickle::reduce(slf)
    }
    #[staticmethod]
    fn _from_state(json: &str) -> PyResult<Self> {
        pickle::from_state(json)
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}, dof={}, convention={:?})",
            self.inner.name(),
            self.inner.dof(),
            self.convention()
        )
    }
}
