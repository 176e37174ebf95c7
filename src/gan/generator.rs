//! The generator's networks: one MLP shared by every mode code, or after the split of the
//! expert phase (`TrainConfig::expert_epochs`) one MLP per code (an "expert"), each begun as a
//! copy of the shared one. A sample runs through one network either way, so the experts cost
//! no time per sample; they give each code the whole width of the network instead of a share
//! of it (measured on the Panda: the shared network's codes pull its weights in different
//! directions, and one code trained alone gets far more accurate, far faster).
//!
//! With a lead stage (`TrainConfig::lead_hidden`) each code has two networks: the lead one
//! gives the last joint's (cos, sin) from the input row, and the main one the other joints
//! from the row and [`LeadPoint::features`] of that angle (where it puts the last joint's
//! parent link). The features are a fixed function of the lead output, not a path for
//! gradients: each network learns from the loss terms on its own joints' outputs.
//!
//! Every row's code is given by the caller; the training layout (rows `r·g + c`) has code
//! `row % g`. A row's result depends only on its input and its network, never on which other
//! rows share a product, so experts keep the crate's bit-identity across paths and threads.

use rayon::prelude::*;

use super::canon::LeadPoint;
use super::config::LEAD_FEATURES;
use crate::nn::{Cache, Float, Grads, Mlp, Tensor, Workspace1};

/// One network for all codes, or one per code; with a lead stage, as many lead networks
/// again.
#[derive(Clone, Debug, PartialEq)]
pub struct Generator {
    /// The main networks, then (with `lead`) the lead networks, as many.
    nets: Vec<Mlp<Float>>,
    lead: Option<LeadPoint>,
}

/// Activations of a batched forward pass ([`Generator::forward`]), kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct GenCache {
    per: Vec<Cache<Float>>,
    /// The rows' outputs in the batch's order (experts or a lead stage).
    out: Vec<Float>,
    /// Lead stage: the lead networks' outputs, the main networks' inputs and outputs.
    lead_out: Vec<Float>,
    main_in: Vec<Float>,
    main_out: Vec<Float>,
}

/// Buffers for [`Generator::forward_one`].
#[derive(Clone, Debug)]
pub struct GenWorkspace {
    ws: Workspace1<Float>,
    main_in: Vec<Float>,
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
///
/// A loop of slice copies into a buffer sized up front: the iterator chain it replaces
/// (`skip`, `step_by`, `flatten`, `collect`) copied one value at a time and took ~5 % of a
/// Panda fine-tuning step in a profile.
fn code_rows(src: &[Float], width: usize, g: usize, c: usize) -> Vec<Float> {
    let picked = (c..src.len() / width).step_by(g);
    let mut out = Vec::with_capacity(picked.len() * width);
    for r in picked {
        out.extend_from_slice(&src[r * width..(r + 1) * width]);
    }
    out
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

/// Forward-only inference of `n` rows through one group of networks (one shared, or one per
/// code: row `k` through `nets[code_of(k) % len]`), into `out` (n × out).
fn group_predict(
    nets: &[Mlp<Float>],
    x: &[Float],
    n: usize,
    code_of: impl Fn(usize) -> usize,
    out: &mut [Float],
) {
    if let [one] = nets {
        return one.predict_batch(x, n, out);
    }
    let (din, dout) = (nets[0].input_dim(), nets[0].output_dim());
    let k = nets.len();
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); k];
    for r in 0..n {
        groups[code_of(r) % k].push(r);
    }
    let results: Vec<Vec<Float>> = nets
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

/// Batched forward of one group of networks in the training layout (row `r` of code
/// `r % g`), activations into `caches`; the output (n × out) into `out`.
fn group_forward(
    nets: &[Mlp<Float>],
    x: &[Float],
    n: usize,
    g: usize,
    caches: &mut [Cache<Float>],
    out: &mut Vec<Float>,
) {
    let dout = nets[0].output_dim();
    out.resize(n * dout, 0.0);
    if let [one] = nets {
        out.copy_from_slice(one.forward(x, n, &mut caches[0]));
        return;
    }
    assert!(g == nets.len() && n.is_multiple_of(g), "forward: rows are not in the training layout");
    let (din, m) = (nets[0].input_dim(), n / g);
    nets.par_iter().zip(caches.par_iter_mut()).enumerate().for_each(|(c, (net, cc))| {
        net.forward(&code_rows(x, din, g, c), m, cc);
    });
    for (c, cc) in caches.iter().enumerate() {
        for (r, src) in cc.output().chunks_exact(dout).enumerate() {
            let row = r * g + c;
            out[row * dout..(row + 1) * dout].copy_from_slice(src);
        }
    }
}

/// Backward pass of one group through its last [`group_forward`]: gradients of `grad_out`
/// (n × out, the training layout) ACCUMULATED into `grads`.
fn group_backward(
    nets: &[Mlp<Float>],
    caches: &[Cache<Float>],
    grad_out: &[Float],
    grads: &mut [Grads<Float>],
) {
    if let [one] = nets {
        return one.backward(&caches[0], grad_out, &mut grads[0], None);
    }
    let (g, dout) = (nets.len(), nets[0].output_dim());
    nets.par_iter()
        .zip(caches.par_iter())
        .zip(grads.par_iter_mut())
        .enumerate()
        .for_each(|(c, ((net, cc), gr))| net.backward(cc, &code_rows(grad_out, dout, g, c), gr, None));
}

/// Output rows of `n` samples from the lead networks' pairs (n × 2) and the main networks'
/// rows (n × (dout − 2)): the main joints, then the last joint.
fn assemble(main: &[Float], lead: &[Float], dout: usize, out: &mut [Float]) {
    for ((o, m), l) in out.chunks_exact_mut(dout).zip(main.chunks_exact(dout - 2)).zip(lead.chunks_exact(2)) {
        o[..dout - 2].copy_from_slice(m);
        o[dout - 2..].copy_from_slice(l);
    }
}

impl Generator {
    /// One network shared by every code.
    pub fn shared(net: Mlp<Float>) -> Self {
        Generator { nets: vec![net], lead: None }
    }

    /// One network per code (`nets.len()` codes, at least 2).
    pub(crate) fn from_experts(nets: Vec<Mlp<Float>>) -> Self {
        debug_assert!(nets.len() >= 2);
        Generator { nets, lead: None }
    }

    /// A two-stage generator: `main` networks (one shared, or one per code) and as many `lead`
    /// networks, the main ones' inputs extended by `point`'s [`LEAD_FEATURES`].
    pub(crate) fn with_lead(main: Vec<Mlp<Float>>, lead: Vec<Mlp<Float>>, point: LeadPoint) -> Self {
        debug_assert!(!main.is_empty() && main.len() == lead.len());
        debug_assert_eq!(main[0].input_dim(), lead[0].input_dim() + LEAD_FEATURES);
        let mut nets = main;
        nets.extend(lead);
        Generator { nets, lead: Some(point) }
    }

    /// Number of main networks (as many lead ones with a lead stage).
    fn k(&self) -> usize {
        if self.lead.is_some() {
            self.nets.len() / 2
        } else {
            self.nets.len()
        }
    }

    /// The main networks.
    pub fn nets(&self) -> &[Mlp<Float>] {
        &self.nets[..self.k()]
    }

    /// The lead networks (empty without a lead stage).
    pub fn lead_nets(&self) -> &[Mlp<Float>] {
        &self.nets[self.k()..]
    }

    /// Every network, the main ones then the lead ones (the optimiser's and the weight
    /// checks' view).
    pub(crate) fn all_nets(&self) -> &[Mlp<Float>] {
        &self.nets
    }

    pub(crate) fn all_nets_mut(&mut self) -> &mut [Mlp<Float>] {
        &mut self.nets
    }

    /// Splits a shared generator into `codes` experts, each a copy of it (their outputs are
    /// the shared network's, bit for bit; with a lead stage the lead network is copied the
    /// same way); returns whether it split. An expert generator is left unchanged.
    pub fn split(&mut self, codes: usize) -> bool {
        if self.k() != 1 || codes < 2 {
            return false;
        }
        let mut nets = vec![self.nets[0].clone(); codes];
        if self.lead.is_some() {
            nets.extend(vec![self.nets[1].clone(); codes]);
        }
        self.nets = nets;
        true
    }

    /// Renumbers the mode codes: afterwards code `k` gives what code `order[k]` gave (for the
    /// same input otherwise; bit for bit when the first hidden width is a multiple of 8 — the
    /// products' lanes then add the one-hot term in the same place —, else to rounding). The
    /// one-hot block starts at input `code_start` (of the lead networks too: the main ones'
    /// lead features follow the noise); with experts the networks are reordered as well.
    pub(crate) fn reorder_codes(&mut self, order: &[usize], code_start: usize) {
        let k = self.k();
        if k > 1 {
            debug_assert_eq!(k, order.len());
            let groups = if self.lead.is_some() { 2 } else { 1 };
            self.nets = (0..groups)
                .flat_map(|gi| order.iter().map(move |&c| gi * k + c))
                .map(|i| self.nets[i].clone())
                .collect();
        }
        for net in &mut self.nets {
            net.permute_inputs(code_start, order);
        }
    }

    /// Number of expert networks (0 = one shared network).
    pub fn experts(&self) -> usize {
        match self.k() {
            1 => 0,
            k => k,
        }
    }

    /// The lead point of a two-stage generator.
    pub fn lead(&self) -> Option<&LeadPoint> {
        self.lead.as_ref()
    }

    /// The main network that code `code` runs through (taken modulo the number of networks,
    /// as the input's one-hot takes a sample's index modulo the codes: a sample index will
    /// do).
    pub fn net(&self, code: usize) -> &Mlp<Float> {
        &self.nets[code % self.k()]
    }

    /// The input row's length (the main networks' without the lead features).
    pub fn input_dim(&self) -> usize {
        self.nets.last().map_or(0, Mlp::input_dim)
    }

    /// The output row's length: a (cos, sin) pair per joint.
    pub fn output_dim(&self) -> usize {
        self.nets[0].output_dim() + if self.lead.is_some() { 2 } else { 0 }
    }

    /// `[in, hidden.., out]` of each main network.
    pub fn sizes(&self) -> &[usize] {
        self.nets[0].sizes()
    }

    /// Parameters of the networks one sample runs through.
    pub fn params_per_sample(&self) -> usize {
        self.nets[0].num_params() + self.lead_nets().first().map_or(0, Mlp::num_params)
    }

    /// All parameters, the networks' flat vectors one after another.
    pub fn params(&self) -> Vec<Float> {
        self.nets.iter().flat_map(|n| n.params().iter().copied()).collect()
    }

    /// Checkpoint tensors: the shared network's `layers.{l}.{weight,bias}`, or each expert's
    /// under `expert{c}.`; a lead stage's under `lead.` or `lead{c}.`.
    pub fn tensors(&self) -> Vec<Tensor<Float>> {
        let k = self.k();
        let mut out = Vec::new();
        for (i, n) in self.nets.iter().enumerate() {
            let (group, c) = if i < k { ("expert", i) } else { ("lead", i - k) };
            let prefix = match (group, k) {
                ("expert", 1) => String::new(),
                ("lead", 1) => "lead.".to_string(),
                _ => format!("{group}{c}."),
            };
            out.extend(n.tensors().into_iter().map(|(name, s, d)| (format!("{prefix}{name}"), s, d)));
        }
        out
    }

    pub fn zero_grads(&self) -> GenGrads {
        GenGrads { per: self.nets.iter().map(Mlp::zero_grads).collect() }
    }

    /// Buffers for [`Generator::forward_one`].
    pub fn workspace1(&self) -> GenWorkspace {
        // The widest layer output (what `Mlp::workspace1` sizes for), not the widest input:
        // the main networks' inputs are wider, a lead network's hidden layers may be too.
        let widest =
            self.nets.iter().max_by_key(|n| n.sizes()[1..].iter().max().copied()).unwrap_or(&self.nets[0]);
        GenWorkspace {
            ws: widest.workspace1(),
            main_in: vec![0.0; self.nets[0].input_dim()],
            out: vec![0.0; self.output_dim()],
        }
    }

    /// The lead features of input row `x` and lead pair `pair` into `main_in`, after a copy
    /// of the row.
    fn main_input(&self, point: &LeadPoint, x: &[Float], pair: &[Float], main_in: &mut [Float]) {
        let din = x.len();
        main_in[..din].copy_from_slice(x);
        point.features(x, pair, &mut main_in[din..]);
    }

    /// One input row of code `code` to its output, no allocation.
    pub fn forward_one<'w>(&self, x: &[Float], code: usize, ws: &'w mut GenWorkspace) -> &'w [Float] {
        let Some(point) = &self.lead else {
            return self.net(code).forward_one(x, &mut ws.ws);
        };
        let k = self.k();
        let lead = self.nets[k + code % k].forward_one(x, &mut ws.ws);
        let pair = [lead[0], lead[1]];
        self.main_input(point, x, &pair, &mut ws.main_in);
        let main = self.net(code).forward_one(&ws.main_in, &mut ws.ws);
        let m = main.len();
        ws.out[..m].copy_from_slice(main);
        ws.out[m..].copy_from_slice(&pair);
        &ws.out
    }

    /// The main networks' inputs of `n` rows `x` with lead pairs `lead` (n × 2).
    fn main_inputs(
        &self,
        point: &LeadPoint,
        x: &[Float],
        lead: &[Float],
        n: usize,
        main_in: &mut Vec<Float>,
    ) {
        let din = self.input_dim();
        let w = din + LEAD_FEATURES;
        main_in.resize(n * w, 0.0);
        main_in.par_chunks_mut(256 * w).zip(x.par_chunks(256 * din)).zip(lead.par_chunks(256 * 2)).for_each(
            |((mi, xs), ls)| {
                for ((m, r), l) in mi.chunks_exact_mut(w).zip(xs.chunks_exact(din)).zip(ls.chunks_exact(2)) {
                    self.main_input(point, r, l, m);
                }
            },
        );
    }

    /// Forward-only inference of `n` rows, row `k` of code `code_of(k)` (ignored with one
    /// network), into `out` (n×out).
    pub fn predict_rows(
        &self,
        x: &[Float],
        n: usize,
        code_of: impl Fn(usize) -> usize + Copy,
        out: &mut [Float],
    ) {
        let k = self.k();
        let Some(point) = &self.lead else {
            return group_predict(&self.nets, x, n, code_of, out);
        };
        let mut lead = vec![0.0 as Float; n * 2];
        group_predict(&self.nets[k..], x, n, code_of, &mut lead);
        let mut main_in = Vec::new();
        self.main_inputs(point, x, &lead, n, &mut main_in);
        let dm = self.nets[0].output_dim();
        let mut main = vec![0.0 as Float; n * dm];
        group_predict(&self.nets[..k], &main_in, n, code_of, &mut main);
        assemble(&main, &lead, dm + 2, out);
    }

    /// Batched forward of `n` rows in the training layout (row `r` has code `r % g`, `n` a
    /// multiple of `g`), keeping activations in `cache`. Returns the n×out output.
    pub fn forward<'c>(&self, x: &[Float], n: usize, g: usize, cache: &'c mut GenCache) -> &'c [Float] {
        cache.per.resize_with(self.nets.len(), Cache::new);
        let k = self.k();
        let Some(point) = &self.lead else {
            group_forward(&self.nets, x, n, g, &mut cache.per, &mut cache.out);
            return &cache.out[..n * self.output_dim()];
        };
        let (main_c, lead_c) = cache.per.split_at_mut(k);
        group_forward(&self.nets[k..], x, n, g, lead_c, &mut cache.lead_out);
        self.main_inputs(point, x, &cache.lead_out, n, &mut cache.main_in);
        group_forward(&self.nets[..k], &cache.main_in, n, g, main_c, &mut cache.main_out);
        let dout = self.output_dim();
        cache.out.resize(n * dout, 0.0);
        assemble(&cache.main_out, &cache.lead_out, dout, &mut cache.out);
        &cache.out[..n * dout]
    }

    /// Backward pass through the last [`Generator::forward`]: parameter gradients of
    /// `grad_out` (n×out, the training layout) ACCUMULATED into `grads`. With a lead stage
    /// the main networks take the gradients of their joints, the lead networks those of the
    /// last joint (the lead features pass none back).
    pub fn backward(&self, cache: &GenCache, grad_out: &[Float], grads: &mut GenGrads) {
        assert_eq!(grads.per.len(), self.nets.len(), "backward: grads of another generator");
        let k = self.k();
        if self.lead.is_none() {
            return group_backward(&self.nets, &cache.per, grad_out, &mut grads.per);
        }
        let dout = self.output_dim();
        let mut gm = Vec::with_capacity(grad_out.len() / dout * (dout - 2));
        let mut gl = Vec::with_capacity(grad_out.len() / dout * 2);
        for row in grad_out.chunks_exact(dout) {
            gm.extend_from_slice(&row[..dout - 2]);
            gl.extend_from_slice(&row[dout - 2..]);
        }
        let (main_g, lead_g) = grads.per.split_at_mut(k);
        group_backward(&self.nets[..k], &cache.per[..k], &gm, main_g);
        group_backward(&self.nets[k..], &cache.per[k..], &gl, lead_g);
    }
}

#[cfg(test)]
mod code_rows_tests {
    use super::*;

    #[test]
    fn code_rows_takes_every_gth_row_from_c() {
        let width = 3;
        for rows in [0usize, 1, 7, 8, 9, 17] {
            let src: Vec<Float> = (0..rows * width).map(|v| v as Float).collect();
            for g in 1..=5 {
                for c in 0..g + 2 {
                    let want: Vec<Float> = (0..rows)
                        .filter(|r| *r >= c && (r - c) % g == 0)
                        .flat_map(|r| src[r * width..(r + 1) * width].to_vec())
                        .collect();
                    assert_eq!(code_rows(&src, width, g, c), want, "rows {rows} g {g} c {c}");
                }
            }
        }
    }
}
