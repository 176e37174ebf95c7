//! IK datasets ("real data" of the paper): seeded uniform samples of the joint box, forward
//! kinematics to positions, colliding samples rejected on request; `.npz` storage.

mod npz;

pub use npz::{read_npz, write_npz, NpyArray};

use crate::rng::{stream, tag, uniform};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Candidates drawn per block; block b uses the random stream (seed, b). Blocks are kept in
/// order, so the dataset does not depend on the number of threads.
const BLOCK: usize = 1024;

/// Version of the dataset file layout.
pub const DATASET_FORMAT: u32 = 1;

/// Joint configurations and their end-effector positions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Robot name the samples belong to.
    pub robot: String,
    pub dof: usize,
    /// N×dof joint values (rad), row-major.
    pub q: Vec<f64>,
    /// N×3 positions (m), row-major.
    pub x: Vec<f64>,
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
        crate::limits::check_bytes("dataset", crate::limits::bytes_of(&[n, d + 3], 8))?;
        let lim = robot.limits();
        let block = |b: usize| -> (Vec<f64>, Vec<f64>) {
            if crate::cancel::requested() {
                return (Vec::new(), Vec::new()); // the wave is discarded below
            }
            let mut r = stream(seed, b as u64, tag::DATASET);
            let mut q = Vec::with_capacity(BLOCK * d);
            let mut x = Vec::with_capacity(BLOCK * 3);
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
            }
            (q, x)
        };
        let mut q = Vec::with_capacity(n * d);
        let mut x = Vec::with_capacity(n * 3);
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
            for (pq, px) in parts {
                q.extend_from_slice(&pq);
                x.extend_from_slice(&px);
            }
        }
        q.truncate(n * d);
        x.truncate(n * 3);
        let robot_hash = robot.spec().description_hash();
        Ok(Dataset { robot: robot.name().to_string(), dof: d, q, x, seed, collision_free, robot_hash })
    }

    /// Builds a dataset from arrays (checks shapes and finiteness).
    pub fn from_arrays(robot: &Robot, q: Vec<f64>, x: Vec<f64>) -> Result<Self> {
        let d = robot.dof();
        let n = crate::kinematics::check_batch("q", &q, d)?;
        let nx = crate::kinematics::check_batch("x", &x, 3)?;
        if n != nx {
            return Err(Error::shape("x", format!("({n}, 3) to match q"), format!("({nx}, 3)")));
        }
        let robot_hash = robot.spec().description_hash();
        Ok(Dataset {
            robot: robot.name().to_string(),
            dof: d,
            q,
            x,
            seed: 0,
            collision_free: false,
            robot_hash,
        })
    }

    /// Checks the arrays of a dataset built elsewhere (e.g. deserialised): `q` N×dof and `x`
    /// N×3, finite.
    pub fn validated(self) -> Result<Self> {
        let n = crate::kinematics::check_batch("q", &self.q, self.dof.max(1))?;
        let nx = crate::kinematics::check_batch("x", &self.x, 3)?;
        if n != nx || self.dof == 0 {
            return Err(Error::shape("x", format!("({n}, 3) to match q"), format!("({nx}, 3)")));
        }
        Ok(self)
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
            ..self.clone()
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

    /// Saves as `.npz` with arrays `q` (N, dof), `x` (N, 3) and `meta` (JSON as uint8).
    pub fn save(&self, path: &Path) -> Result<()> {
        let meta = Meta {
            format: DATASET_FORMAT,
            robot: self.robot.clone(),
            dof: self.dof,
            seed: self.seed,
            collision_free: self.collision_free,
            robot_hash: self.robot_hash.clone(),
        };
        let meta = serde_json::to_vec(&meta).expect("meta serialises");
        write_npz(
            path,
            &[
                ("q", NpyArray::F64 { shape: vec![self.len(), self.dof], data: self.q.clone() }),
                ("x", NpyArray::F64 { shape: vec![self.len(), 3], data: self.x.clone() }),
                ("meta", NpyArray::U8 { shape: vec![meta.len()], data: meta }),
            ],
        )
    }

    /// Loads a file written by [`Dataset::save`] (or any `.npz` with float64 `q` (N, dof) and
    /// `x` (N, 3); without `meta` the robot name is empty and must be set by the caller).
    pub fn load(path: &Path) -> Result<Dataset> {
        let arrays = read_npz(path)?;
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
        Ok(Dataset {
            robot: meta.as_ref().map(|m| m.robot.clone()).unwrap_or_default(),
            dof: qs[1],
            q,
            x,
            seed: meta.as_ref().map(|m| m.seed).unwrap_or(0),
            collision_free: meta.as_ref().is_some_and(|m| m.collision_free),
            robot_hash: meta.map(|m| m.robot_hash).unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests;
