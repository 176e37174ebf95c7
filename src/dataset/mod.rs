//! IK datasets ("real data" of the paper): seeded uniform samples of the joint box, forward
//! kinematics to full end-effector poses (positions and rotations), colliding samples
//! rejected on request; `.npz` storage.

mod npz;

pub use npz::{read_npz, write_npz, NpyArray};

use crate::kinematics::Frame;
use crate::rng::{stream, tag, uniform};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Candidates drawn per block; block b uses the random stream (seed, b). Blocks are kept in
/// order, so the dataset does not depend on the number of threads.
const BLOCK: usize = 1024;

/// Version of the dataset file layout. 1: arrays `q`, `x`, `meta`; 2: also `rot` (N, 3, 3).
/// Format-1 files still load (their rotations recomputed from `q` when the robot is known).
pub const DATASET_FORMAT: u32 = 2;

/// Largest entry-wise difference accepted between a stored rotation and the FK of its `q`
/// (and the orthonormality tolerance of stored rotations when the robot is unknown).
pub const POSE_TOL: f64 = 1e-9;

/// Joint configurations and their end-effector poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Robot name the samples belong to.
    pub robot: String,
    pub dof: usize,
    /// N×dof joint values (rad), row-major.
    pub q: Vec<f64>,
    /// N×3 positions (m), row-major: [`crate::kinematics::Chain::position`] of each `q`.
    pub x: Vec<f64>,
    /// N×9 end-effector rotations, each a row-major 3×3 matrix: the rotation of
    /// [`crate::kinematics::Chain::fk`] of each `q`. With `x` as translation they are the
    /// full pose ([`Dataset::pose`]); `x` itself stays `position`'s (bit-identical to
    /// format-1 datasets of the same seed). Empty when unknown: a file without rotations
    /// read without its robot (see [`Dataset::load`]), or a pickle from before them.
    #[serde(default)]
    pub rot: Vec<f64>,
    pub seed: u64,
    pub collision_free: bool,
    /// [`crate::robot::RobotSpec::description_hash`] of the robot (empty for files that predate it).
    #[serde(default)]
    pub robot_hash: String,
}

/// Mean and standard deviation per column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct Meta {
    format: u32,
    robot: String,
    dof: usize,
    seed: u64,
    collision_free: bool,
    #[serde(default)]
    robot_hash: String,
}

fn column_stats(data: &[f64], w: usize) -> Stats {
    let n = (data.len() / w).max(1) as f64;
    let mut mean = vec![0.0; w];
    for row in data.chunks_exact(w) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v / n;
        }
    }
    let mut std = vec![0.0; w];
    for row in data.chunks_exact(w) {
        for ((s, v), m) in std.iter_mut().zip(row).zip(&mean) {
            *s += (v - m) * (v - m) / n;
        }
    }
    Stats { mean, std: std.into_iter().map(f64::sqrt).collect() }
}

impl Dataset {
    /// Exactly `n` samples of `robot`: uniform in the joint limits; with `collision_free`,
    /// configurations in collision are rejected (and redrawn). Same seed → same dataset on
    /// any number of threads.
    pub fn generate(robot: &Robot, n: usize, seed: u64, collision_free: bool) -> Result<Self> {
        if n == 0 {
            return Err(Error::invalid("n", "a dataset needs at least 1 sample"));
        }
        let d = robot.dof();
        crate::limits::check_count("dataset n", n, crate::limits::MAX_DATASET)?;
        crate::limits::check_bytes("dataset", crate::limits::bytes_of(&[n, d + 12], 8))?;
        let lim = robot.limits();
        let block = |b: usize| -> (Vec<f64>, Vec<f64>, Vec<f64>) {
            if crate::cancel::requested() {
                return (Vec::new(), Vec::new(), Vec::new()); // the wave is discarded below
            }
            let mut r = stream(seed, b as u64, tag::DATASET);
            let mut q = Vec::with_capacity(BLOCK * d);
            let mut x = Vec::with_capacity(BLOCK * 3);
            let mut rot = Vec::with_capacity(BLOCK * 9);
            let mut qi = vec![0.0; d];
            for _ in 0..BLOCK {
                for (v, l) in qi.iter_mut().zip(lim) {
                    *v = uniform(&mut r, l[0], l[1]);
                }
                if collision_free && robot.in_collision(&qi) {
                    continue;
                }
                q.extend_from_slice(&qi);
                x.extend_from_slice(robot.position(&qi).as_slice());
                rot.extend_from_slice(&rotation_row(&robot.fk(&qi)));
            }
            (q, x, rot)
        };
        let mut q = Vec::with_capacity(n * d);
        let mut x = Vec::with_capacity(n * 3);
        let mut rot = Vec::with_capacity(n * 9);
        let mut next_block = 0usize;
        let mut accepted_rate = 1.0f64;
        while x.len() < n * 3 {
            let missing = n - x.len() / 3;
            let wave = ((missing as f64 / accepted_rate.max(0.01) / BLOCK as f64).ceil() as usize + 1)
                .clamp(1, 4096);
            let parts: Vec<_> = (next_block..next_block + wave).into_par_iter().map(block).collect();
            crate::cancel::check("dataset generation")?;
            let got: usize = parts.iter().map(|p| p.1.len() / 3).sum();
            next_block += wave;
            accepted_rate = got as f64 / (wave * BLOCK) as f64;
            if got == 0 && next_block >= 64 {
                return Err(Error::invalid(
                    "dataset",
                    format!(
                        "no collision-free configuration of {:?} in {} samples",
                        robot.name(),
                        next_block * BLOCK
                    ),
                ));
            }
            for (pq, px, pr) in parts {
                q.extend_from_slice(&pq);
                x.extend_from_slice(&px);
                rot.extend_from_slice(&pr);
            }
        }
        q.truncate(n * d);
        x.truncate(n * 3);
        rot.truncate(n * 9);
        let robot_hash = robot.spec().description_hash();
        Ok(Dataset { robot: robot.name().to_string(), dof: d, q, x, rot, seed, collision_free, robot_hash })
    }

    /// Builds a dataset from arrays (checks shapes and finiteness); the rotations are the FK
    /// of `q` (`x` is taken as given, so the pose's translation is `x`).
    pub fn from_arrays(robot: &Robot, q: Vec<f64>, x: Vec<f64>) -> Result<Self> {
        let d = robot.dof();
        let n = crate::kinematics::check_batch("q", &q, d)?;
        let nx = crate::kinematics::check_batch("x", &x, 3)?;
        if n != nx {
            return Err(Error::shape("x", format!("({n}, 3) to match q"), format!("({nx}, 3)")));
        }
        let robot_hash = robot.spec().description_hash();
        let rot = fk_rotations(robot, &q);
        Ok(Dataset {
            robot: robot.name().to_string(),
            dof: d,
            q,
            x,
            rot,
            seed: 0,
            collision_free: false,
            robot_hash,
        })
    }

    /// Checks the arrays of a dataset built elsewhere (e.g. deserialised): `q` N×dof and `x`
    /// N×3, finite; `rot` empty or N proper rotations (within [`POSE_TOL`]).
    pub fn validated(self) -> Result<Self> {
        let n = crate::kinematics::check_batch("q", &self.q, self.dof.max(1))?;
        let nx = crate::kinematics::check_batch("x", &self.x, 3)?;
        if n != nx || self.dof == 0 {
            return Err(Error::shape("x", format!("({n}, 3) to match q"), format!("({nx}, 3)")));
        }
        if !self.rot.is_empty() {
            let nr = crate::kinematics::check_batch("rot", &self.rot, 9)?;
            if nr != n {
                return Err(Error::shape("rot", format!("({n}, 3, 3) to match q"), format!("({nr}, 3, 3)")));
            }
            check_rotations(&self.rot)?;
        }
        Ok(self)
    }

    /// Whether the rotations are known (see [`Dataset::rot`]).
    pub fn has_poses(&self) -> bool {
        !self.rot.is_empty()
    }

    /// The end-effector pose of sample `i`: rotation `rot[i]`, translation `x[i]`; `None`
    /// when the rotations are unknown or `i` is out of range.
    pub fn pose(&self, i: usize) -> Option<Frame> {
        let r = self.rot.get(9 * i..9 * i + 9)?;
        let x = self.x.get(3 * i..3 * i + 3)?;
        Some(Frame {
            rot: nalgebra::Matrix3::from_row_slice(r),
            pos: nalgebra::Vector3::new(x[0], x[1], x[2]),
        })
    }

    pub fn len(&self) -> usize {
        self.x.len() / 3
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Rows `[start, end)` as a new dataset.
    pub fn slice(&self, start: usize, end: usize) -> Dataset {
        let d = self.dof;
        Dataset {
            q: self.q[start * d..end * d].to_vec(),
            x: self.x[start * 3..end * 3].to_vec(),
            rot: if self.has_poses() { self.rot[start * 9..end * 9].to_vec() } else { Vec::new() },
            robot: self.robot.clone(),
            robot_hash: self.robot_hash.clone(),
            ..*self
        }
    }

    /// Splits into (train, validation, test) by fractions; samples are i.i.d., so the split
    /// is contiguous. Errors unless `0 < train`, `val, test ≥ 0` and `train + val ≤ 1`.
    pub fn split(&self, train: f64, val: f64) -> Result<(Dataset, Dataset, Dataset)> {
        if !(train > 0.0 && val >= 0.0 && train + val <= 1.0 + 1e-12) {
            return Err(Error::invalid(
                "split",
                format!("need 0 < train, 0 <= val, train + val <= 1; got train {train}, val {val}"),
            ));
        }
        let n = self.len();
        let a = ((n as f64 * train).round() as usize).clamp(1, n);
        let b = (a + (n as f64 * val).round() as usize).min(n);
        Ok((self.slice(0, a), self.slice(a, b), self.slice(b, n)))
    }

    /// Column statistics of `x` (3 columns).
    pub fn x_stats(&self) -> Stats {
        column_stats(&self.x, 3)
    }

    /// Column statistics of `q` (dof columns).
    pub fn q_stats(&self) -> Stats {
        column_stats(&self.q, self.dof)
    }

    /// Checks that this dataset belongs to `robot`.
    pub fn check_robot(&self, robot: &Robot) -> Result<()> {
        let hash = if self.robot_hash.is_empty() { String::new() } else { robot.spec().description_hash() };
        if !self.robot_hash.is_empty() && self.robot_hash != hash {
            return Err(Error::invalid(
                "dataset",
                format!(
                    "dataset is for robot {:?} (description hash {}), not {:?} (hash {hash}): another chain or collision geometry",
                    self.robot,
                    self.robot_hash,
                    robot.name()
                ),
            ));
        }
        if self.robot != robot.name() || self.dof != robot.dof() {
            return Err(Error::invalid(
                "dataset",
                format!(
                    "dataset is for robot {:?} ({} joints), not {:?} ({} joints)",
                    self.robot,
                    self.dof,
                    robot.name(),
                    robot.dof()
                ),
            ));
        }
        Ok(())
    }

    /// Saves as `.npz` with arrays `q` (N, dof), `x` (N, 3), `rot` (N, 3, 3) and `meta`
    /// (JSON as uint8). A dataset whose rotations are unknown is written as format 1 (no
    /// `rot`).
    pub fn save(&self, path: &Path) -> Result<()> {
        let meta = Meta {
            format: if self.has_poses() { DATASET_FORMAT } else { 1 },
            robot: self.robot.clone(),
            dof: self.dof,
            seed: self.seed,
            collision_free: self.collision_free,
            robot_hash: self.robot_hash.clone(),
        };
        let meta = serde_json::to_vec(&meta).expect("meta serialises");
        let n = self.len();
        let mut arrays = vec![
            ("q", NpyArray::F64 { shape: vec![n, self.dof], data: self.q.clone() }),
            ("x", NpyArray::F64 { shape: vec![n, 3], data: self.x.clone() }),
        ];
        if self.has_poses() {
            arrays.push(("rot", NpyArray::F64 { shape: vec![n, 3, 3], data: self.rot.clone() }));
        }
        arrays.push(("meta", NpyArray::U8 { shape: vec![meta.len()], data: meta }));
        write_npz(path, &arrays)
    }

    /// Loads a file written by [`Dataset::save`] (or any `.npz` with float64 `q` (N, dof) and
    /// `x` (N, 3); without `meta` the robot name is empty and must be set by the caller).
    ///
    /// The rotations need the robot: `robot`, checked against the file's, or else the preset
    /// the file names (when its description hash matches). With a robot, stored rotations
    /// must equal the FK of `q` within [`POSE_TOL`], and a file without them (format 1, or
    /// numpy's own) gets them computed. Without one, stored rotations are only checked to
    /// be rotations, and a file without them loads with [`Dataset::has_poses`] false. Every
    /// problem with the file is an [`Error::File`] naming it.
    pub fn load(path: &Path, robot: Option<&Robot>) -> Result<Dataset> {
        let mut arrays = read_npz(path)?;
        let rot = arrays.remove("rot");
        let (meta, mut ds) = read_arrays(path, &arrays)?;
        let stored = match rot {
            Some(NpyArray::F64 { shape, data }) => {
                if shape[..] != [ds.len(), 3, 3] {
                    return Err(Error::file(
                        path,
                        format!("array \"rot\" has shape {shape:?}, not [{}, 3, 3]", ds.len()),
                    ));
                }
                if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                    return Err(Error::file(
                        path,
                        format!("array \"rot\": non-finite value at flat index {i}"),
                    ));
                }
                Some(data)
            }
            Some(_) => return Err(Error::file(path, "array \"rot\" must be float64")),
            None if meta.as_ref().is_some_and(|m| m.format >= 2) => {
                return Err(Error::file(path, "missing array \"rot\" (required from dataset format 2)"))
            }
            None => None,
        };
        let preset;
        let fk_robot = match robot {
            Some(r) => {
                if meta.is_some() {
                    ds.check_robot(r).map_err(|e| Error::file(path, e.to_string()))?;
                } else if r.dof() != ds.dof {
                    return Err(Error::file(
                        path,
                        format!("q has {} joints, robot {:?} has {}", ds.dof, r.name(), r.dof()),
                    ));
                }
                Some(r)
            }
            None => {
                preset = crate::robot::preset(&ds.robot).ok().filter(|p| ds.check_robot(p).is_ok());
                preset.as_ref()
            }
        };
        let file_err = |e: Error| Error::file(path, format!("array \"rot\": {e}"));
        ds.rot = match (stored, fk_robot) {
            (Some(rot), Some(r)) => check_fk(r, &ds.q, &rot).map_err(file_err).map(|()| rot)?,
            (Some(rot), None) => check_rotations(&rot).map_err(file_err).map(|()| rot)?,
            (None, Some(r)) => fk_rotations(r, &ds.q),
            (None, None) => Vec::new(),
        };
        Ok(ds)
    }
}

/// `q`, `x` and `meta` of a dataset file, checked; the dataset without rotations.
fn read_arrays(path: &Path, arrays: &BTreeMap<String, NpyArray>) -> Result<(Option<Meta>, Dataset)> {
    let get = |name: &str| -> Result<(Vec<usize>, Vec<f64>)> {
        match arrays.get(name) {
            Some(NpyArray::F64 { shape, data }) => Ok((shape.clone(), data.clone())),
            Some(_) => Err(Error::file(path, format!("array {name:?} must be float64"))),
            None => Err(Error::file(path, format!("missing array {name:?} (not a ganpso_rs dataset?)"))),
        }
    };
    let (qs, q) = get("q")?;
    let (xs, x) = get("x")?;
    if qs.len() != 2 || xs.len() != 2 || xs[1] != 3 || qs[0] != xs[0] || qs[1] == 0 || qs[0] == 0 {
        return Err(Error::file(
            path,
            format!("shapes q {qs:?} and x {xs:?} do not form (N, dof) and (N, 3) with N >= 1"),
        ));
    }
    crate::limits::check_count("dataset n", qs[0], crate::limits::MAX_DATASET)
        .map_err(|e| Error::file(path, e.to_string()))?;
    if let Some(i) = q.iter().chain(&x).position(|v| !v.is_finite()) {
        return Err(Error::file(path, format!("non-finite value at flat index {i}")));
    }
    let meta = match arrays.get("meta") {
        Some(NpyArray::U8 { data, .. }) => Some(
            serde_json::from_slice::<Meta>(data)
                .map_err(|e| Error::file(path, format!("corrupt meta: {e}")))?,
        ),
        Some(_) => return Err(Error::file(path, "array \"meta\" must be uint8 JSON")),
        None => None,
    };
    if let Some(m) = &meta {
        if m.format > DATASET_FORMAT {
            return Err(Error::file(
                path,
                format!("dataset format {} is newer than supported {DATASET_FORMAT}", m.format),
            ));
        }
        if m.dof != qs[1] {
            return Err(Error::file(path, format!("meta says {} joints, q has {}", m.dof, qs[1])));
        }
    }
    let ds = Dataset {
        robot: meta.as_ref().map(|m| m.robot.clone()).unwrap_or_default(),
        dof: qs[1],
        q,
        x,
        rot: Vec::new(),
        seed: meta.as_ref().map(|m| m.seed).unwrap_or(0),
        collision_free: meta.as_ref().is_some_and(|m| m.collision_free),
        robot_hash: meta.as_ref().map(|m| m.robot_hash.clone()).unwrap_or_default(),
    };
    Ok((meta, ds))
}

/// The rotation of `f`, row-major.
fn rotation_row(f: &Frame) -> [f64; 9] {
    let r = &f.rot;
    [r[(0, 0)], r[(0, 1)], r[(0, 2)], r[(1, 0)], r[(1, 1)], r[(1, 2)], r[(2, 0)], r[(2, 1)], r[(2, 2)]]
}

/// The FK rotations of the rows of `q` (N×9).
fn fk_rotations(robot: &Robot, q: &[f64]) -> Vec<f64> {
    let rows: Vec<[f64; 9]> = q.par_chunks(robot.dof()).map(|qi| rotation_row(&robot.fk(qi))).collect();
    rows.concat()
}

/// Every row of `rot` (N×9, finite) a proper rotation within [`POSE_TOL`]; the error names
/// the first sample that is not.
fn check_rotations(rot: &[f64]) -> Result<()> {
    let bad = rot.par_chunks(9).position_first(|r| {
        Frame::check_rotation("rot", &nalgebra::Matrix3::from_row_slice(r), POSE_TOL).is_err()
    });
    match bad {
        None => Ok(()),
        Some(i) => Err(Frame::check_rotation(
            &format!("sample {i}"),
            &nalgebra::Matrix3::from_row_slice(&rot[9 * i..9 * i + 9]),
            POSE_TOL,
        )
        .unwrap_err()),
    }
}

/// Every row of `rot` equal to the FK rotation of the same row of `q` within [`POSE_TOL`];
/// the error names the first sample that is not.
fn check_fk(robot: &Robot, q: &[f64], rot: &[f64]) -> Result<()> {
    let d = robot.dof();
    let dev = |i: usize| -> f64 {
        let want = rotation_row(&robot.fk(&q[i * d..(i + 1) * d]));
        want.iter().zip(&rot[9 * i..9 * i + 9]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    };
    match (0..q.len() / d).into_par_iter().position_first(|i| dev(i) > POSE_TOL) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            format!("sample {i}"),
            format!(
                "rotation differs from the forward kinematics of its q by {:.2e} (> {POSE_TOL:.0e})",
                dev(i)
            ),
        )),
    }
}

#[cfg(test)]
mod tests;
