//! `Robot`: kinematics and collision queries of one arm (mirrors `kinematics/` and
//! `collision/`). Convert → call core (GIL released for batches) → convert.

use super::conv::{as_f64, batch, exact, out_shape, rows, to_array};
use super::errors::{to_pyerr, IntoPy};
use crate::collision::{Obstacle, ObstacleShape};
use crate::kinematics::{self as k, DhConvention, DhRow, Frame};
use crate::robot::{clearance_batch, in_collision_batch};
use crate::Error;
use nalgebra::{Matrix3, Vector3};
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyAny;

/// A serial robot arm: DH table, joint limits, base/tool, link capsules and environment.
#[pyclass(name = "Robot", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyRobot {
    pub inner: crate::robot::Robot,
}

fn frame_from(obj: Option<&Bound<'_, PyAny>>, what: &str) -> PyResult<Option<Frame>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => {
            let m = exact(o, what, &[4, 4])?;
            Ok(Some(Frame::from_row_major(what, &m).py()?))
        }
    }
}

fn frame_to<'py>(py: Python<'py>, f: &Frame) -> PyResult<Bound<'py, PyAny>> {
    let mut m = vec![0.0; 16];
    f.write_row_major(&mut m);
    to_array(py, m, &[4, 4])
}

impl PyRobot {
    fn body(&self, b: &Bound<'_, PyAny>) -> PyResult<usize> {
        if let Ok(i) = b.extract::<usize>() {
            return Ok(i);
        }
        let name: String = b
            .extract()
            .map_err(|_| to_pyerr(Error::invalid("body", "must be a body name (str) or index (int)")))?;
        self.inner.collision().body_index(&name).py()
    }

    fn add_obstacle(
        &mut self,
        name: Option<String>,
        shape: ObstacleShape,
        rot: Matrix3<f64>,
        t: Vector3<f64>,
    ) -> PyResult<usize> {
        let name = name.unwrap_or_else(|| format!("obstacle{}", self.inner.collision().obstacles().len()));
        let o = Obstacle::new(name, shape, rot, t).py()?;
        Ok(self.inner.collision_mut().add_obstacle(o))
    }
}

fn vec3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let v = exact(obj, what, &[3])?;
    Ok(Vector3::new(v[0], v[1], v[2]))
}

#[pymethods]
impl PyRobot {
    /// A built-in robot: "paper-arm", "puma560", "ur5" or "panda".
    #[staticmethod]
    fn preset(name: &str) -> PyResult<Self> {
        Ok(PyRobot { inner: crate::robot::preset(name).py()? })
    }

    /// Names of the built-in robots.
    #[staticmethod]
    fn presets() -> Vec<&'static str> {
        k::PRESETS.to_vec()
    }

    /// A robot from a DH table `dh` (n, 4) with columns [theta_offset, d, a, alpha].
    #[staticmethod]
    #[pyo3(signature = (dh, convention="standard", joint_limits=None, base=None, tool=None, name="custom", reach=None, link_radii=None))]
    fn from_dh(
        dh: &Bound<'_, PyAny>,
        convention: &str,
        joint_limits: Option<&Bound<'_, PyAny>>,
        base: Option<&Bound<'_, PyAny>>,
        tool: Option<&Bound<'_, PyAny>>,
        name: &str,
        reach: Option<f64>,
        link_radii: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let conv: DhConvention = convention.parse().py()?;
        let arr = as_f64(dh, "dh")?;
        let shape = arr.shape().to_vec();
        if shape.len() != 2 || shape[1] != 4 {
            return Err(to_pyerr(Error::shape(
                "dh",
                "(n, 4) [theta_offset, d, a, alpha]",
                format!("{shape:?}"),
            )));
        }
        let (data, n) = rows(dh, "dh", 4)?;
        let table: Vec<DhRow> = data
            .chunks_exact(4)
            .map(|r| DhRow { theta_offset: r[0], d: r[1], a: r[2], alpha: r[3] })
            .collect();
        let limits = match joint_limits {
            Some(l) if !l.is_none() => {
                let (v, m) = rows(l, "joint_limits", 2)?;
                if m != n {
                    return Err(to_pyerr(Error::shape(
                        "joint_limits",
                        format!("({n}, 2)"),
                        format!("({m}, 2)"),
                    )));
                }
                Some(v.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
            }
            _ => None,
        };
        let mut r = crate::robot::Robot::new(
            name,
            conv,
            table,
            limits,
            frame_from(base, "base")?,
            frame_from(tool, "tool")?,
        )
        .py()?;
        if let Some(reach) = reach {
            r = r.with_reach(reach).py()?;
        }
        if let Some(radii) = link_radii {
            if radii.len() != r.dof() {
                return Err(to_pyerr(Error::shape(
                    "link_radii",
                    format!("({},)", r.dof()),
                    format!("({},)", radii.len()),
                )));
            }
            for (i, rad) in radii.iter().enumerate() {
                r.collision_mut().set_radius(i, *rad).py()?;
            }
            let m = crate::collision::CollisionModel::uniform(&r, &radii);
            r.set_collision(m).py()?;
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
        match self.inner.convention() {
            Some(DhConvention::Standard) => "standard",
            Some(DhConvention::Modified) => "modified",
            None => "joints",
        }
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
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(q, "q", self.inner.dof())?;
        let r = &self.inner;
        let out = py.detach(|| k::fk_batch(r, &b.data)).py()?;
        to_array(py, out, &out_shape(&b, &[4, 4]))
    }

    /// End-effector positions: (N, dof) → (N, 3).
    fn position<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(q, "q", self.inner.dof())?;
        let r = &self.inner;
        let out = py.detach(|| k::position_batch(r, &b.data)).py()?;
        to_array(py, out, &out_shape(&b, &[3]))
    }

    /// Geometric Jacobians in the base frame: (N, dof) → (N, 6, dof), linear rows first.
    fn jacobian<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.dof();
        let b = batch(q, "q", d)?;
        let r = &self.inner;
        let out = py.detach(|| k::jacobian_batch(r, &b.data)).py()?;
        to_array(py, out, &out_shape(&b, &[6, d]))
    }

    /// Closed-form IK (paper-arm structure only): x (N, 3) → (N, 4, 3); NaN rows mark
    /// absent branches (unreachable, outside limits, or coinciding at the boundary).
    fn analytic_ik<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(x, "x", 3)?;
        let r = &self.inner;
        let out = py.detach(|| k::analytic_ik_batch(r, &b.data)).py()?;
        to_array(py, out, &out_shape(&b, &[4, 3]))
    }

    /// Joint velocities from end-effector velocities (paper eq. 24) by a damped
    /// pseudo-inverse: q (N, dof), xdot (N, 3) linear or (N, 6) linear+angular → (N, dof).
    fn joint_velocities<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = self.inner.dof();
        let bq = batch(q, "q", d)?;
        let arr = as_f64(xdot, "xdot")?;
        let w = *arr.shape().last().unwrap_or(&0);
        if w != 3 && w != 6 {
            return Err(to_pyerr(Error::shape("xdot", "(N, 3) or (N, 6)", format!("{:?}", arr.shape()))));
        }
        let bx = batch(xdot, "xdot", w)?;
        if bx.n != bq.n || bx.single != bq.single {
            return Err(to_pyerr(Error::shape(
                "xdot",
                format!("{} rows to match q", bq.n),
                format!("{} rows", bx.n),
            )));
        }
        let r = &self.inner;
        let out = py
            .detach(|| -> crate::Result<Vec<f64>> {
                let mut out = Vec::with_capacity(bq.n * d);
                for (qi, xi) in bq.data.chunks_exact(d).zip(bx.data.chunks_exact(w)) {
                    out.extend(k::joint_velocities(r, qi, xi)?);
                }
                Ok(out)
            })
            .py()?;
        to_array(py, out, &out_shape(&bq, &[d]))
    }

    /// Whether configurations collide (self, ground, obstacles): (N, dof) → (N,) bool.
    fn in_collision<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(q, "q", self.inner.dof())?;
        let r = &self.inner;
        let out = py.detach(|| in_collision_batch(r, &b.data)).py()?;
        if b.single {
            return Ok(pyo3::types::PyBool::new(py, out[0]).to_owned().into_any());
        }
        to_array(py, out, &[b.n])
    }

    /// Signed clearance (m, negative = penetration depth): (N, dof) → (N,).
    fn clearance<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(q, "q", self.inner.dof())?;
        let r = &self.inner;
        let out = py.detach(|| clearance_batch(r, &b.data)).py()?;
        if b.single {
            return Ok(pyo3::types::PyFloat::new(py, out[0]).into_any());
        }
        to_array(py, out, &[b.n])
    }

    /// The closest checked pair of one configuration: (clearance, name_a, name_b).
    fn closest_pair(&self, q: &Bound<'_, PyAny>) -> PyResult<(f64, String, String)> {
        let b = batch(q, "q", self.inner.dof())?;
        if !b.single {
            return Err(to_pyerr(Error::shape(
                "q",
                format!("({},)", self.inner.dof()),
                format!("({}, {})", b.n, self.inner.dof()),
            )));
        }
        let c = self.inner.contact(&b.data);
        let (a, bname) = self.inner.pair_names(c.pair);
        Ok((c.clearance, a, bname))
    }

    /// Raises JointLimitError naming the first joint outside its limits.
    fn check_limits(&self, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let d = self.inner.dof();
        let b = batch(q, "q", d)?;
        for row in b.data.chunks_exact(d) {
            self.inner.check_limits(row).py()?;
        }
        Ok(())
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
        self.inner.collision_mut().set_radius(i, radius).py()
    }
    /// Lets two bodies touch (the pair is no longer checked).
    fn allow_collision(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (i, j) = (self.body(a)?, self.body(b)?);
        self.inner.collision_mut().allow(i, j).py()
    }
    /// Makes a body pair checked.
    fn forbid_collision(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (i, j) = (self.body(a)?, self.body(b)?);
        self.inner.collision_mut().forbid(i, j).py()
    }
    /// Ground plane height z (m), or None to remove the ground.
    #[pyo3(signature = (z=Some(0.0)))]
    fn set_ground(&mut self, z: Option<f64>) -> PyResult<()> {
        self.inner.collision_mut().set_ground(z).py()
    }
    #[getter]
    fn ground(&self) -> Option<f64> {
        self.inner.collision().ground()
    }
    /// Adds a sphere obstacle; returns its index.
    #[pyo3(signature = (center, radius, name=None))]
    fn add_sphere(
        &mut self,
        center: &Bound<'_, PyAny>,
        radius: f64,
        name: Option<String>,
    ) -> PyResult<usize> {
        let c = vec3(center, "center")?;
        self.add_obstacle(name, ObstacleShape::Sphere { radius }, Matrix3::identity(), c)
    }
    /// Adds an oriented box: `center` (3,), `half_extents` (3,), optional `rotation` (3, 3).
    #[pyo3(signature = (center, half_extents, rotation=None, name=None))]
    fn add_box(
        &mut self,
        center: &Bound<'_, PyAny>,
        half_extents: &Bound<'_, PyAny>,
        rotation: Option<&Bound<'_, PyAny>>,
        name: Option<String>,
    ) -> PyResult<usize> {
        let c = vec3(center, "center")?;
        let h = vec3(half_extents, "half_extents")?;
        let rot = match rotation {
            Some(r) if !r.is_none() => Matrix3::from_row_slice(&exact(r, "rotation", &[3, 3])?),
            _ => Matrix3::identity(),
        };
        self.add_obstacle(name, ObstacleShape::Box { half_extents: [h[0], h[1], h[2]] }, rot, c)
    }
    /// Adds a capsule obstacle from `a` to `b` (base frame) with `radius`.
    #[pyo3(signature = (a, b, radius, name=None))]
    fn add_capsule(
        &mut self,
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        radius: f64,
        name: Option<String>,
    ) -> PyResult<usize> {
        let (a, b) = (vec3(a, "a")?, vec3(b, "b")?);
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

    /// Rebuilds a robot from its JSON description (used by pickle).
    #[staticmethod]
    fn _from_json(s: &str) -> PyResult<Self> {
        let spec: crate::robot::RobotSpec = super::config::parse_json(s, "Robot JSON")?;
        Ok(PyRobot { inner: crate::robot::Robot::from_spec(&spec).py()? })
    }
    /// Pickle support: the full description (DH, limits, base/tool, collision model,
    /// obstacles) as JSON, so robots travel to Ray workers unchanged.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = py.get_type::<Self>().getattr("_from_json")?;
        Ok((f, (serde_json::to_string(&self.inner.spec()).unwrap_or_default(),)))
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
