//! One representative per distinct solution, with a constant-time neighbour query: the
//! candidates are hashed on a grid over their first (up to) three wrapped joint values whose
//! cells are at least `distinct` wide, so two solutions closer than `distinct` (largest
//! wrapped joint difference, [`joint_distance`]) lie in the same or neighbouring cells, and
//! a query costs the same whether a target has eight solutions or a thousand. The kept set
//! is pairwise distinct.

use super::Cand;
use crate::kinematics::wrap_angle;
use crate::metrics::joint_distance;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};

/// What is near a configuration.
enum Near {
    None,
    One(usize),
    Several,
}

/// Joints used for the grid key.
const AXES: usize = 3;

pub(crate) struct Distinct {
    cands: Vec<Cand>,
    distinct: f64,
    /// Cells per axis (each 2π / cells ≥ `distinct` wide).
    cells: u32,
    grid: HashMap<[u32; AXES], Vec<usize>>,
}

impl Distinct {
    pub(crate) fn new(distinct: f64) -> Self {
        let cells = if distinct > 0.0 { (TAU / distinct).floor().clamp(1.0, 1e6) as u32 } else { 1 };
        Distinct { cands: Vec::new(), distinct, cells, grid: HashMap::new() }
    }

    pub(crate) fn len(&self) -> usize {
        self.cands.len()
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.cands.is_empty()
    }

    pub(crate) fn get(&self, i: usize) -> &Cand {
        &self.cands[i]
    }

    pub(crate) fn into_vec(self) -> Vec<Cand> {
        self.cands
    }

    fn cell(&self, v: f64) -> u32 {
        let c = ((wrap_angle(v) + PI) / TAU * self.cells as f64).floor();
        (c.max(0.0) as u32).min(self.cells - 1)
    }

    fn key(&self, q: &[f64]) -> [u32; AXES] {
        let mut k = [0; AXES];
        for (kj, &v) in k.iter_mut().zip(q) {
            *kj = self.cell(v);
        }
        k
    }

    /// The cells within one step of cell `c` on one axis, without repeats.
    fn around(&self, c: u32) -> ([u32; 3], usize) {
        let m = self.cells;
        match m {
            1 => ([c, 0, 0], 1),
            2 => ([c, 1 - c, 0], 2),
            _ => ([c, (c + m - 1) % m, (c + 1) % m], 3),
        }
    }

    /// The candidates closer than `distinct` to `q`: none, the one (its index), or several.
    fn find(&self, q: &[f64]) -> Near {
        if self.distinct <= 0.0 {
            return Near::None;
        }
        let k = self.key(q);
        let axes = q.len().min(AXES);
        // No allocation per query: this runs once per candidate of a thousand-solution walk.
        let mut near = [([0; 3], 1); AXES];
        for (a, slot) in near.iter_mut().enumerate().take(axes) {
            *slot = self.around(k[a]);
        }
        let near = &near[..axes];
        let combos: usize = near.iter().map(|n| n.1).product();
        let mut found = Near::None;
        let mut key = [0; AXES];
        for mut a in 0..combos {
            for (ax, (cells, len)) in near.iter().enumerate() {
                key[ax] = cells[a % len];
                a /= len;
            }
            for &j in self.grid.get(&key).into_iter().flatten() {
                if joint_distance(&self.cands[j].q, q) < self.distinct {
                    found = match found {
                        Near::None => Near::One(j),
                        _ => return Near::Several,
                    };
                }
            }
        }
        found
    }

    fn insert(&mut self, c: Cand) {
        let k = self.key(&c.q);
        self.grid.entry(k).or_default().push(self.cands.len());
        self.cands.push(c);
    }

    /// Adds `c` unless a known candidate is within `distinct`; if exactly one is, `c` replaces
    /// it when more exact (near several, `c` is dropped: replacing one would leave `c` next to
    /// the others).
    pub(crate) fn keep(&mut self, c: Cand) {
        match self.find(&c.q) {
            Near::One(j) if c.error < self.cands[j].error => {
                let (old, new) = (self.key(&self.cands[j].q), self.key(&c.q));
                if old != new {
                    if let Some(v) = self.grid.get_mut(&old) {
                        v.retain(|&x| x != j);
                    }
                    self.grid.entry(new).or_default().push(j);
                }
                self.cands[j] = c;
            }
            Near::One(_) | Near::Several => {}
            Near::None => self.insert(c),
        }
    }

    /// Adds `c` if no known candidate is within `distinct`; whether it was added.
    pub(crate) fn push_new(&mut self, c: Cand) -> bool {
        if !matches!(self.find(&c.q), Near::None) {
            return false;
        }
        self.insert(c);
        true
    }
}
