//! One minibatch's data, shared by the training loop and the loss terms: the batch's fixed
//! facts, the generator's output, and the reusable buffers.

use super::canon::{Canon, Turn};
use super::config::TrainConfig;
use super::generator::{GenCache, GenGrads};
use crate::dataset::Dataset;
use crate::nn::{Cache, Float, Grads};
use crate::robot::Robot;

/// The training loop's buffers.
pub(super) struct Work {
    pub gin: Vec<Float>,
    pub din_real: Vec<Float>,
    pub din_fake: Vec<Float>,
    pub gcache: GenCache,
    pub dcache: Cache<Float>,
    pub gg: GenGrads,
    pub dg: Grads<Float>,
    pub dscratch: Grads<Float>,
    pub dlogit_grad: Vec<Float>,
    pub dinput_grad: Vec<Float>,
    pub graw: Vec<Float>,
}

/// One minibatch's fixed facts: which rows, which step, the sizes derived from the config.
pub(super) struct Batch<'a> {
    pub cfg: &'a TrainConfig,
    pub robot: &'a Robot,
    /// The turns of the generator's input and output.
    pub canon: &'a Canon,
    pub train: &'a Dataset,
    /// Conditioning vectors of the training samples (N × cdim).
    pub cond: &'a [f64],
    pub cdim: usize,
    pub idx: &'a [usize],
    pub step: u64,
    /// The epoch (0-based) the batch belongs to.
    pub epoch: usize,
    /// 1 / reach: targets are normalised by the reach.
    pub scale: f64,
    pub d: usize,
    /// Generator rows per real sample (one per code).
    pub g: usize,
    pub nin_g: usize,
    pub nin_d: usize,
    pub nout: usize,
}

impl Batch<'_> {
    /// Real samples in the batch.
    pub fn m(&self) -> usize {
        self.idx.len()
    }
    /// Generator rows in the batch.
    pub fn mg(&self) -> usize {
        self.idx.len() * self.g
    }
    /// Target of real sample `r`.
    pub fn x(&self, r: usize) -> &[f64] {
        let i = self.idx[r];
        &self.train.x[3 * i..3 * i + 3]
    }
    /// Conditioning vector of real sample `r` (its position, or its pose features).
    pub fn cond(&self, r: usize) -> &[f64] {
        let i = self.idx[r];
        &self.cond[i * self.cdim..(i + 1) * self.cdim]
    }
    /// Joints of real sample `r`.
    pub fn q(&self, r: usize) -> &[f64] {
        let i = self.idx[r];
        &self.train.q[i * self.d..(i + 1) * self.d]
    }
}

/// The generator's output of one batch: raw (cos, sin) pairs, their unit normalisation and
/// the decoded joint angles.
pub(super) struct Fake {
    pub raw: Vec<Float>,
    pub unit: Vec<Float>,
    pub q: Vec<f64>,
    /// Each real sample's turn (`canonical_yaw` / `canonical_roll`; none otherwise).
    pub turns: Vec<Turn>,
}
