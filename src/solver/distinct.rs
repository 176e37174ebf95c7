//! One representative per distinct solution, with a constant-time neighbour query: the
//! candidates are hashed on a grid over their first (up to) three wrapped joint values whose
//! cells are at least 2·`distinct` wide, so two solutions closer than `distinct` (largest
//! wrapped joint difference, [`joint_distance`]) lie in the same cell or across the one
//! boundary each axis value is near: a query looks at 1–8 cells (27 with cells one
//! `distinct` wide), and costs the same whether a target has eight solutions or a thousand.
//! The kept set is pairwise distinct.

use super::Cand;
use crate::kinematics::wrap_angle;
use crate::metrics::joint_distance;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::hash::{BuildHasherDefault, Hasher};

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
    /// Cells per axis (each 2π / cells ≥ 2·`distinct` wide).
    cells: u32,
    /// `distinct` in cell widths, rounded up (a candidate on a boundary is not missed).
    reach: f64,
    grid: HashMap<[u32; AXES], Vec<usize>, BuildHasherDefault<CellHasher>>,
}

/// A multiply–rotate hasher (the Fx scheme) for the grid's cell keys: SipHash's resistance to
/// chosen keys buys nothing here, and it was most of a query's cost (27 cells per query).
/// Nothing iterates over the grid, so the hasher cannot change a result.
#[derive(Default, Clone, Copy)]
struct CellHasher(u64);

impl CellHasher {
    #[inline]
    fn add(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl Hasher for CellHasher {
    #[inline]
    fn finish(&self) -> u64 {
        // The product's high bits are the well-mixed ones; the table indexes by the low.
        self.0.rotate_left(26)
    }
    /// (A `[u32; 3]` key arrives here as its 12 bytes: 8 and 4 a round.)
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        let mut words = bytes.chunks_exact(8);
        for w in words.by_ref() {
            self.add(u64::from_le_bytes(w.try_into().expect("8 bytes")));
        }
        let mut rest = words.remainder().chunks_exact(4);
        for w in rest.by_ref() {
            self.add(u64::from(u32::from_le_bytes(w.try_into().expect("4 bytes"))));
        }
        for &b in rest.remainder() {
            self.add(u64::from(b));
        }
    }
    #[inline]
    fn write_u32(&mut self, v: u32) {
        self.add(u64::from(v));
    }
    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.add(v as u64);
    }
}

impl Distinct {
    pub(crate) fn new(distinct: f64) -> Self {
        let cells = if distinct > 0.0 { (TAU / (2.0 * distinct)).floor().clamp(1.0, 1e6) as u32 } else { 1 };
        let reach = distinct / (TAU / f64::from(cells)) * (1.0 + 1e-9) + 1e-12;
        Distinct { cands: Vec::new(), distinct, cells, reach, grid: HashMap::default() }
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

    /// The wrapped value `v` in cell widths from −π: its cell is the integer part.
    fn position(&self, v: f64) -> f64 {
        (wrap_angle(v) + PI) / TAU * self.cells as f64
    }

    fn cell_at(&self, x: f64) -> u32 {
        (x.floor().max(0.0) as u32).min(self.cells - 1)
    }

    fn cell(&self, v: f64) -> u32 {
        self.cell_at(self.position(v))
    }

    fn key(&self, q: &[f64]) -> [u32; AXES] {
        let mut k = [0; AXES];
        for (kj, &v) in k.iter_mut().zip(q) {
            *kj = self.cell(v);
        }
        k
    }

    /// The cells on one axis that can hold a configuration within `distinct` of value `v`,
    /// without repeats: its own, and a neighbour across each boundary that `v` is within
    /// `distinct` of (`reach`). Cells are at
    /// least 2·`distinct` wide, so that is at most one neighbour but at a cell's exact middle.
    fn around(&self, v: f64) -> ([u32; 3], usize) {
        let m = self.cells;
        let x = self.position(v);
        let c = self.cell_at(x);
        if m == 1 {
            return ([c, 0, 0], 1);
        }
        let t = x - f64::from(c);
        let mut out = ([c, 0, 0], 1);
        for (near, n) in [(t < self.reach, (c + m - 1) % m), (1.0 - t < self.reach, (c + 1) % m)] {
            if near && !out.0[..out.1].contains(&n) {
                out.0[out.1] = n;
                out.1 += 1;
            }
        }
        out
    }

    /// The candidates closer than `distinct` to `q`: none, the one (its index), or several.
    fn find(&self, q: &[f64]) -> Near {
        // (An empty set: the first solution of every target, which would otherwise hash the
        // neighbouring cells of an empty grid.)
        if self.distinct <= 0.0 || self.cands.is_empty() {
            return Near::None;
        }
        let axes = q.len().min(AXES);
        // No allocation per query: this runs once per candidate of a thousand-solution walk.
        let mut near = [([0; 3], 1); AXES];
        for (a, slot) in near.iter_mut().enumerate().take(axes) {
            *slot = self.around(q[a]);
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
