//! The generator's networks: one MLP shared by every mode code, or after the split of the
//! expert phase (`TrainConfig::expert_epochs`) one MLP per code (an "expert"), each begun as a
//! copy of the shared one. A sample runs through one network either way, so the experts cost
//! no time per sample; they give each code the whole width of the network instead of a share
//! of it (measured on the Panda: the shared network's codes pull its weights in different
//! directions, and one code trained alone gets far more accurate, far faster).
//!
//! Every row's code is given by the caller; the training layout (rows `r·g + c`) has code
//! `row % g`. A row's result depends only on its input and its network, never on which other
//! rows share a product, so experts keep the crate's bit-identity across paths and threads.

use rayon::prelude::*;

use crate::nn::{Cache, Float, Grads, Mlp, Tensor, Workspace1};

/// One network for all codes, or one per code.
#[derive(Clone, Debug, PartialEq)]
pub struct Generator {
    nets: Vec<Mlp<Float>>,
}

/// Activations of a batched forward pass ([`Generator::forward`]), kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct GenCache {
    per: Vec<Cache<Float>>,
    /// Experts: the rows' outputs in the batch's order.
    out: Vec<Float>,
}

/// Parameter gradients, one set per network.
#[derive(Clone, Debug)]
pub struct GenGrads {
    pub(crate) per: Vec<Grads<Float>>,
}

impl GenGrads {
    pub fn zero(&mut self) {
        self.per.iter_mut().for_each(Grads::zero);
    }

    /// Scales the gradients so that their global norm (over every network) is at most
    /// `max_norm`; returns the norm before. With one network, [`Grads::clip_norm`] itself;
    /// with experts each network's sum of squares runs on 8 lanes (a fixed order: the same
    /// bits on any thread count) and the networks side by side.
    pub fn clip_norm(&mut self, max_norm: f64) -> f64 {
        if let [one] = self.per.as_mut_slice() {
            return one.clip_norm(max_norm);
        }
        let sums: Vec<f64> = self.per.par_iter().map(|g| sum_of_squares(g.as_slice())).collect();
        let norm = sums.iter().sum::<f64>().sqrt();
        if norm > max_norm && norm > 0.0 {
            let s = max_norm / norm;
            self.per.par_iter_mut().for_each(|g| g.scale(s));
        }
        norm
    }
}

/// Rows `c, c + g, c + 2g, ..` of `src` (rows of `width` values): code `c`'s rows of the
/// training layout, contiguous.
fn code_rows(src: &[Float], width: usize, g: usize, c: usize) -> Vec<Float> {
    src.chunks_exact(width).skip(c).step_by(g).flatten().copied().collect()
}

/// Σ v² in f64 on 8 independent accumulators (lane k takes the elements k mod 8), summed in
/// lane order: a fixed order, and 8 chains instead of one latency-bound chain.
fn sum_of_squares(v: &[Float]) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &x) in acc.iter_mut().zip(c) {
            let x = f64::from(x);
            *a += x * x;
        }
    }
    for (a, &x) in acc.iter_mut().zip(rest) {
        let x = f64::from(x);
        *a += x * x;
    }
    acc.iter().sum()
}

impl Generator {
    /// One network shared by every code.
    pub fn shared(net: Mlp<Float>) -> Self {
        Generator { nets: vec![net] }
    }

    /// One network per code (`nets.len()` codes, at least 2).
    pub(crate) fn from_experts(nets: Vec<Mlp<Float>>) -> Self {
        debug_assert!(nets.len() >= 2);
        Generator { nets }
    }

    /// Splits a shared generator into `codes` experts, each a copy of it (their outputs are
    /// the shared network's, bit for bit); returns whether it split. An expert generator is
    /// left unchanged.
    pub fn split(&mut self, codes: usize) -> bool {
        if self.nets.len() != 1 || codes < 2 {
            return false;
        }
        let net = self.nets[0].clone();
        self.nets = vec![net; codes];
        true
    }

    /// Renumbers the mode codes: afterwards code `k` gives what code `order[k]` gave (for the
    /// same input otherwise; bit for bit when the first hidden width is a multiple of 8 — the
    /// products' lanes then add the one-hot term in the same place —, else to rounding). The
    /// one-hot block starts at input `code_start`; with experts the networks are reordered as
    /// well.
    pub(crate) fn reorder_codes(&mut self, order: &[usize], code_start: usize) {
        if self.nets.len() > 1 {
            debug_assert_eq!(self.nets.len(), order.len());
            self.nets = order.iter().map(|&c| self.nets[c].clone()).collect();
        }
        for net in &mut self.nets {
            net.permute_inputs(code_start, order);
        }
    }

    /// Number of expert networks (0 = one shared network).
    pub fn experts(&self) -> usize {
        if self.nets.len() > 1 {
            self.nets.len()
        } else {
            0
        }
    }

    /// The networks: one, or one per code.
    pub fn nets(&self) -> &[Mlp<Float>] {
        &self.nets
    }

    pub(crate) fn nets_mut(&mut self) -> &mut [Mlp<Float>] {
        &mut self.nets
    }

    /// The network that code `code` runs through (taken modulo the number of networks, as the
    /// input's one-hot takes a sample's index modulo the codes: a sample index will do).
    pub fn net(&self, code: usize) -> &Mlp<Float> {
        &self.nets[code % self.nets.len()]
    }

    pub fn input_dim(&self) -> usize {
        self.nets[0].input_dim()
    }

    pub fn output_dim(&self) -> usize {
        self.nets[0].output_dim()
    }

    /// `[in, hidden.., out]` of each network.
    pub fn sizes(&self) -> &[usize] {
        self.nets[0].sizes()
    }

    /// Parameters of the network one sample runs through.
    pub fn params_per_sample(&self) -> usize {
        self.nets[0].num_params()
    }

    /// All parameters, the networks' flat vectors one after another.
    pub fn params(&self) -> Vec<Float> {
        self.nets.iter().flat_map(|n| n.params().iter().copied()).collect()
    }

    /// Checkpoint tensors: the shared network's `layers.{l}.{weight,bias}`, or each expert's
    /// under `expert{c}.`.
    pub fn tensors(&self) -> Vec<Tensor<Float>> {
        if self.nets.len() == 1 {
            return self.nets[0].tensors();
        }
        let mut out = Vec::new();
        for (c, n) in self.nets.iter().enumerate() {
            out.extend(n.tensors().into_iter().map(|(name, s, d)| (format!("expert{c}.{name}"), s, d)));
        }
        out
    }

    pub fn zero_grads(&self) -> GenGrads {
        GenGrads { per: self.nets.iter().map(Mlp::zero_grads).collect() }
    }

    /// Buffers for [`Generator::forward_one`].
    pub fn workspace1(&self) -> Workspace1<Float> {
        self.nets[0].workspace1()
    }

    /// One input row of code `code` to its output, no allocation.
    pub fn forward_one<'w>(&self, x: &[Float], code: usize, ws: &'w mut Workspace1<Float>) -> &'w [Float] {
        self.net(code).forward_one(x, ws)
    }

    /// Forward-only inference of `n` rows, row `k` of code `code_of(k)` (ignored with one
    /// network), into `out` (n×out).
    pub fn predict_rows(&self, x: &[Float], n: usize, code_of: impl Fn(usize) -> usize, out: &mut [Float]) {
        if self.nets.len() == 1 {
            return self.nets[0].predict_batch(x, n, out);
        }
        let (din, dout) = (self.input_dim(), self.output_dim());
        let k = self.nets.len();
        let mut groups: Vec<Vec<usize>> = vec![Vec::new(); k];
        for r in 0..n {
            groups[code_of(r) % k].push(r);
        }
        let results: Vec<Vec<Float>> = self
            .nets
            .par_iter()
            .zip(&groups)
            .map(|(net, rows)| {
                let xs: Vec<Float> =
                    rows.iter().flat_map(|&r| x[r * din..(r + 1) * din].iter().copied()).collect();
                let mut o = vec![0.0 as Float; rows.len() * dout];
                net.predict_batch(&xs, rows.len(), &mut o);
                o
            })
            .collect();
        for (rows, o) in groups.iter().zip(&results) {
            for (&r, src) in rows.iter().zip(o.chunks_exact(dout)) {
                out[r * dout..(r + 1) * dout].copy_from_slice(src);
            }
        }
    }

    /// Batched forward of `n` rows in the training layout (row `r` has code `r % g`, `n` a
    /// multiple of `g`), keeping activations in `cache`. Returns the n×out output.
    pub fn forward<'c>(&self, x: &[Float], n: usize, g: usize, cache: &'c mut GenCache) -> &'c [Float] {
        cache.per.resize_with(self.nets.len(), Cache::new);
        if self.nets.len() == 1 {
            return self.nets[0].forward(x, n, &mut cache.per[0]);
        }
        assert!(g == self.nets.len() && n.is_multiple_of(g), "forward: rows are not in the training layout");
        let (din, dout, m) = (self.input_dim(), self.output_dim(), n / g);
        self.nets.par_iter().zip(cache.per.par_iter_mut()).enumerate().for_each(|(c, (net, cc))| {
            net.forward(&code_rows(x, din, g, c), m, cc);
        });
        cache.out.resize(n * dout, 0.0);
        for (c, cc) in cache.per.iter().enumerate() {
            for (r, src) in cc.output().chunks_exact(dout).enumerate() {
                let row = r * g + c;
                cache.out[row * dout..(row + 1) * dout].copy_from_slice(src);
            }
        }
        &cache.out[..n * dout]
    }

    /// Backward pass through the last [`Generator::forward`]: parameter gradients of
    /// `grad_out` (n×out, the training layout) ACCUMULATED into `grads`.
    pub fn backward(&self, cache: &GenCache, grad_out: &[Float], grads: &mut GenGrads) {
        assert_eq!(grads.per.len(), self.nets.len(), "backward: grads of another generator");
        if self.nets.len() == 1 {
            return self.nets[0].backward(&cache.per[0], grad_out, &mut grads.per[0], None);
        }
        let (g, dout) = (self.nets.len(), self.output_dim());
        self.nets
            .par_iter()
            .zip(cache.per.par_iter())
            .zip(grads.per.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((net, cc), gr))| net.backward(cc, &code_rows(grad_out, dout, g, c), gr, None));
    }
}
