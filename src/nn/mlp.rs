//! The multilayer perceptron, its forward/backward passes and its buffers.

use rayon::prelude::*;

use super::aligned::Aligned;
use super::kernel::{Act, MatMul, Path, Start, SPLIT_MIN_MACS};
use super::scalar::Scalar;
use super::transpose::transpose;
use super::{Activation, Float, Init};
use crate::error::{Error, Result};
use crate::rng::{normal, uniform, Rng};

/// Rows per task in [`Mlp::predict_batch`]. Fixed, so results never depend on thread count
/// (the kernel's per-row results do not depend on it either). 128..512 measured equal within
/// noise, 64 ~5% slower.
pub const PREDICT_CHUNK: usize = 256;
/// Fewest rows for which [`Mlp::predict_batch`] goes parallel: 4 chunks, ~250 µs of work on
/// one core, well above rayon's wake-up cost (2 048 rows measured 1.9× faster on 2 cores).
pub const PAR_MIN_ROWS: usize = 1024;

/// A named checkpoint tensor: `(name, shape, row-major data)`.
pub type Tensor<T> = (String, Vec<usize>, Vec<T>);

/// Which implementation inference's products use (see `kernel.rs`).
pub(crate) const PATH: Path = Path::Auto;
/// Which implementation training's products use ([`Mlp::forward`], [`Mlp::backward`]):
/// AVX-512 at every size where the CPU has it. A training step is all products, so the
/// clock drop that keeps the solver's small products off it does not apply; the experts'
/// 64-row products (1 M multiply-adds, below [`Path::Auto`]'s cut) ran on AVX2 before.
pub(crate) const TRAIN_PATH: Path = Path::Avx512;

/// A fully connected network. Parameters live in one flat vector, per layer `l`:
/// `Wᵀ` as `[in_l][out_l]` row-major, then the bias `[out_l]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp<T: Scalar = Float> {
    sizes: Vec<usize>,
    hidden: Activation,
    output: Activation,
    /// Line-aligned (see `aligned.rs`): the kernels' 32-byte loads of a layer's weights
    /// then never straddle two cache lines when its widths are multiples of 16.
    params: Aligned<T>,
    /// `offsets[l]`: start of layer l's weights; `offsets[L]` = number of parameters.
    offsets: Vec<usize>,
}

/// Reusable buffers for [`Mlp::forward_one`].
#[derive(Clone, Debug)]
pub struct Workspace1<T = Float> {
    a: Aligned<T>,
    b: Aligned<T>,
}

/// Activations of a batched forward pass, kept for [`Mlp::backward`]. Buffers only grow.
#[derive(Clone, Debug, Default)]
pub struct Cache<T = Float> {
    n: usize,
    sizes: Vec<usize>,
    /// `acts[0]` = input copy (n×in), `acts[l+1]` = output of layer l (n×out_l).
    acts: Vec<Aligned<T>>,
}

impl<T: Scalar> Cache<T> {
    pub fn new() -> Self {
        Cache { n: 0, sizes: Vec::new(), acts: Vec::new() }
    }

    /// Rows of the last forward pass.
    pub fn rows(&self) -> usize {
        self.n
    }

    /// Output of layer `l - 1` (`l = 0`: the input copy), n×sizes\[l\].
    #[cfg(test)]
    pub(crate) fn acts_for_test(&self, l: usize) -> &[T] {
        &self.acts[l][..self.n * self.sizes[l]]
    }

    /// Network output of the last forward pass (n×out row-major); empty before any.
    pub fn output(&self) -> &[T] {
        match (self.acts.last(), self.sizes.last()) {
            (Some(a), Some(&w)) => &a[..self.n * w],
            _ => &[],
        }
    }
}

/// Parameter gradients in the same flat layout as the parameters, plus backward scratch.
#[derive(Clone, Debug)]
pub struct Grads<T = Float> {
    params: Aligned<T>,
    buf_a: Aligned<T>,
    buf_b: Aligned<T>,
    /// One layer's W (not Wᵀ), `[out][in]`, for dX = dZ·W.
    w: Aligned<T>,
}

impl<T: Scalar> Grads<T> {
    /// Sets every gradient to zero (scratch is kept).
    pub fn zero(&mut self) {
        self.params.fill(T::ZERO);
    }

    /// Gradients, indexed like [`Mlp::params`].
    pub fn as_slice(&self) -> &[T] {
        &self.params
    }

    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.params
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Multiplies every gradient by `s`.
    pub fn scale(&mut self, s: f64) {
        let s = T::from_f64(s);
        self.params.iter_mut().for_each(|g| *g *= s);
    }

    /// Adds another gradient of the same network.
    pub fn add(&mut self, other: &Grads<T>) {
        assert_eq!(self.params.len(), other.params.len(), "Grads::add: size mismatch");
        for (g, o) in self.params.iter_mut().zip(other.params.iter()) {
            *g += *o;
        }
    }

    /// Euclidean norm (accumulated in f64).
    pub fn norm(&self) -> f64 {
        self.params
            .iter()
            .map(|g| {
                let g = g.to_f64();
                g * g
            })
            .sum::<f64>()
            .sqrt()
    }

    /// Rescales so the norm is at most `max_norm`; returns the norm before clipping.
    pub fn clip_norm(&mut self, max_norm: f64) -> f64 {
        let norm = self.norm();
        if norm > max_norm && norm > 0.0 {
            self.scale(max_norm / norm);
        }
        norm
    }
}

/// `d *= act'(y)` with `y` the activation's output.
fn act_backward<T: Scalar>(act: Act<T>, y: &[T], d: &mut [T]) {
    match act {
        Act::Identity => {}
        Act::Leaky(s) => {
            for (d, &y) in d.iter_mut().zip(y) {
                *d = if y > T::ZERO { *d } else { *d * s };
            }
        }
        Act::Tanh => {
            for (d, &y) in d.iter_mut().zip(y) {
                *d *= T::ONE - y * y;
            }
        }
    }
}

impl<T: Scalar> Mlp<T> {
    /// A randomly initialised network; `sizes = [in, hidden.., out]`.
    pub fn new(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        init: Init,
        rng: &mut Rng,
    ) -> Result<Self> {
        let mut mlp = Self::zeros(sizes, hidden, output)?;
        for l in 0..mlp.num_layers() {
            let (din, dout) = (sizes[l], sizes[l + 1]);
            let off = mlp.offsets[l];
            // Drawn in [out][in] order so the stream matches the checkpoint layout.
            for o in 0..dout {
                for i in 0..din {
                    let w = match init {
                        Init::He => normal(rng) * (2.0 / din as f64).sqrt(),
                        Init::Xavier => {
                            let a = (6.0 / (din + dout) as f64).sqrt();
                            uniform(rng, -a, a)
                        }
                    };
                    mlp.params[off + i * dout + o] = T::from_f64(w);
                }
            }
        }
        Ok(mlp)
    }

    /// All-zero parameters after validating the architecture.
    fn zeros(sizes: &[usize], hidden: Activation, output: Activation) -> Result<Self> {
        if sizes.len() < 2 {
            return Err(Error::invalid(
                "mlp sizes",
                format!("need at least 2 sizes (input and output), got {sizes:?}"),
            ));
        }
        if let Some(i) = sizes.iter().position(|&s| s == 0) {
            return Err(Error::invalid("mlp sizes", format!("size {i} is 0 in {sizes:?}")));
        }
        hidden.validate("mlp hidden activation")?;
        output.validate("mlp output activation")?;
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut total = 0usize;
        for w in sizes.windows(2) {
            offsets.push(total);
            total = w[0]
                .checked_mul(w[1])
                .and_then(|x| x.checked_add(w[1]))
                .and_then(|x| x.checked_add(total))
                .ok_or_else(|| Error::invalid("mlp sizes", format!("{sizes:?} overflow")))?;
        }
        offsets.push(total);
        Ok(Mlp { sizes: sizes.to_vec(), hidden, output, params: Aligned::zeros(total), offsets })
    }

    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("validated")
    }

    /// `[in, hidden.., out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Number of linear layers (`sizes().len() - 1`).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }

    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    pub fn hidden_activation(&self) -> Activation {
        self.hidden
    }

    pub fn output_activation(&self) -> Activation {
        self.output
    }

    /// Flat parameters (layout in the type docs).
    pub fn params(&self) -> &[T] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [T] {
        &mut self.params
    }

    /// Copy of the flat parameters.
    pub fn params_flat(&self) -> Vec<T> {
        self.params.to_vec()
    }

    /// Replaces the flat parameters; errors on a length mismatch.
    pub fn set_params_flat(&mut self, p: &[T]) -> Result<()> {
        if p.len() != self.params.len() {
            return Err(Error::shape(
                "mlp flat parameters",
                self.params.len().to_string(),
                p.len().to_string(),
            ));
        }
        self.params.copy_from_slice(p);
        Ok(())
    }

    /// Permutes a block of the first layer's inputs: afterwards input `start + j` has the
    /// weights input `start + perm[j]` had (`perm` a permutation of `0..perm.len()`), so the
    /// network maps an input with that block permuted as before (the same sums; the same bits
    /// when the first hidden width is a multiple of 8, else the kernel's partial sums may
    /// group them differently: equal to rounding). Used to renumber the mode codes (a one-hot
    /// block) of a trained generator.
    ///
    /// # Panics
    /// If the block does not fit the input or `perm` is not a permutation (callers build it).
    pub fn permute_inputs(&mut self, start: usize, perm: &[usize]) {
        let dout = self.sizes[1];
        assert!(start + perm.len() <= self.sizes[0], "input block out of range");
        let mut seen = vec![false; perm.len()];
        assert!(
            perm.iter().all(|&p| p < perm.len() && !std::mem::replace(&mut seen[p], true)),
            "not a permutation"
        );
        let off = self.offsets[0];
        let old: Vec<T> = self.params[off + start * dout..off + (start + perm.len()) * dout].to_vec();
        for (j, &p) in perm.iter().enumerate() {
            let dst = off + (start + j) * dout;
            self.params[dst..dst + dout].copy_from_slice(&old[p * dout..(p + 1) * dout]);
        }
    }

    /// The same network in another element type (values rounded through f64).
    pub fn cast<U: Scalar>(&self) -> Mlp<U> {
        let mut params = Aligned::zeros(self.params.len());
        for (d, s) in params.iter_mut().zip(self.params.iter()) {
            *d = U::from_f64(s.to_f64());
        }
        Mlp {
            sizes: self.sizes.clone(),
            hidden: self.hidden,
            output: self.output,
            params,
            offsets: self.offsets.clone(),
        }
    }

    /// Zeroed gradients for this network.
    pub fn zero_grads(&self) -> Grads<T> {
        Grads {
            params: Aligned::zeros(self.params.len()),
            buf_a: Aligned::default(),
            buf_b: Aligned::default(),
            w: Aligned::default(),
        }
    }

    /// Buffers for [`Mlp::forward_one`].
    pub fn workspace1(&self) -> Workspace1<T> {
        let w = self.max_width();
        Workspace1 { a: Aligned::zeros(w), b: Aligned::zeros(w) }
    }

    /// Widest layer output.
    fn max_width(&self) -> usize {
        self.sizes[1..].iter().copied().max().expect("validated")
    }

    /// `(Wᵀ [in][out], b [out])` of layer l.
    fn layer(&self, l: usize) -> (&[T], &[T]) {
        let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
        let off = self.offsets[l];
        let (w, b) = self.params[off..off + din * dout + dout].split_at(din * dout);
        (w, b)
    }

    fn act(&self, l: usize) -> Act<T> {
        if l + 1 == self.num_layers() {
            self.output.to_act()
        } else {
            self.hidden.to_act()
        }
    }

    /// `act(X·Wᵀ + b)` for layer l on `rows` rows of `x`.
    fn layer_product<'a>(&'a self, l: usize, x: &'a [T], rows: usize) -> MatMul<'a, T> {
        let (w, b) = self.layer(l);
        let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
        MatMul {
            m: rows,
            k: din,
            n: dout,
            a: x,
            rsa: din,
            csa: 1,
            b: w,
            ldb: dout,
            start: Start::Bias(b),
            act: self.act(l),
        }
    }

    /// Runs every layer on `rows` rows, ping-ponging between `b0` and `b1`.
    fn run_layers<'b>(&self, x: &[T], rows: usize, b0: &'b mut [T], b1: &'b mut [T]) -> &'b [T] {
        let (mut cur, mut nxt) = (b0, b1);
        self.layer_product(0, x, rows).run_with(PATH, cur, self.sizes[1]);
        for l in 1..self.num_layers() {
            let din = self.sizes[l];
            self.layer_product(l, &cur[..rows * din], rows).run_with(PATH, nxt, self.sizes[l + 1]);
            std::mem::swap(&mut cur, &mut nxt);
        }
        let cur: &'b [T] = cur;
        &cur[..rows * self.output_dim()]
    }

    /// One input (length `in`) to one output (length `out`), no allocation.
    ///
    /// # Panics
    /// If `x.len() != input_dim()` or `ws` was made for a narrower network.
    pub fn forward_one<'w>(&self, x: &[T], ws: &'w mut Workspace1<T>) -> &'w [T] {
        assert_eq!(x.len(), self.input_dim(), "forward_one: input length");
        let w = self.max_width();
        assert!(ws.a.len() >= w && ws.b.len() >= w, "forward_one: workspace made for another network");
        self.run_layers(x, 1, &mut ws.a, &mut ws.b)
    }

    /// Batched forward of `n` rows (`x`: n×in row-major) keeping activations in `cache`.
    /// Returns the n×out output.
    ///
    /// # Panics
    /// If `x.len() != n * input_dim()`.
    pub fn forward<'c>(&self, x: &[T], n: usize, cache: &'c mut Cache<T>) -> &'c [T] {
        assert_eq!(x.len(), n * self.input_dim(), "forward: input length");
        let nl = self.num_layers();
        if cache.sizes != self.sizes {
            cache.sizes.clone_from(&self.sizes);
        }
        cache.acts.resize_with(nl + 1, Aligned::default);
        cache.n = n;
        for (buf, &w) in cache.acts.iter_mut().zip(&self.sizes) {
            buf.grow(n * w);
        }
        cache.acts[0][..x.len()].copy_from_slice(x);
        for l in 0..nl {
            let (lo, hi) = cache.acts.split_at_mut(l + 1);
            self.layer_product(l, &lo[l][..n * self.sizes[l]], n).run_with(
                TRAIN_PATH,
                &mut hi[0],
                self.sizes[l + 1],
            );
        }
        &cache.acts[nl][..n * self.output_dim()]
    }

    /// Forward-only inference of `n` rows into `out` (n×out). Splits into fixed chunks of
    /// [`PREDICT_CHUNK`] rows, run on rayon when `n >= PAR_MIN_ROWS`; the result is
    /// bit-identical for any thread count. Allocates two chunk buffers per task.
    ///
    /// # Panics
    /// If `x.len() != n * input_dim()` or `out.len() != n * output_dim()`.
    pub fn predict_batch(&self, x: &[T], n: usize, out: &mut [T]) {
        let (din, dout) = (self.input_dim(), self.output_dim());
        assert_eq!(x.len(), n * din, "predict_batch: input length");
        assert_eq!(out.len(), n * dout, "predict_batch: output length");
        let w = self.max_width();
        let bufs = |rows: usize| (Aligned::zeros(rows * w), Aligned::zeros(rows * w));
        let work = |b: &mut (Aligned<T>, Aligned<T>), xc: &[T], oc: &mut [T]| {
            let y = self.run_layers(xc, xc.len() / din, &mut b.0, &mut b.1);
            oc.copy_from_slice(y);
        };
        let (xs, os) = (PREDICT_CHUNK * din, PREDICT_CHUNK * dout);
        if n >= PAR_MIN_ROWS && rayon::current_num_threads() > 1 {
            x.par_chunks(xs)
                .zip(out.par_chunks_mut(os))
                .for_each_init(|| bufs(PREDICT_CHUNK), |b, (xc, oc)| work(b, xc, oc));
        } else if n > 0 {
            let mut b = bufs(n.min(PREDICT_CHUNK));
            for (xc, oc) in x.chunks(xs).zip(out.chunks_mut(os)) {
                work(&mut b, xc, oc);
            }
        }
    }

    /// Backward pass through the last [`Mlp::forward`] held in `cache`.
    ///
    /// `grad_out` (n×out) is dL/d(output). Parameter gradients are ACCUMULATED into `grads`
    /// (call [`Grads::zero`] first for a fresh gradient); `grad_input` (n×in), if given, is
    /// OVERWRITTEN with dL/d(input).
    ///
    /// # Panics
    /// If the cache came from a different architecture or a length does not match.
    pub fn backward(
        &self,
        cache: &Cache<T>,
        grad_out: &[T],
        grads: &mut Grads<T>,
        grad_input: Option<&mut [T]>,
    ) {
        self.backward_impl(cache, grad_out, grads, true, grad_input);
    }

    /// Only dL/d(input) (overwritten into `grad_input`), skipping the parameter gradients;
    /// `scratch` lends its buffers and its gradient values are left untouched. Used to train
    /// the generator through the discriminator.
    pub fn backward_input(
        &self,
        cache: &Cache<T>,
        grad_out: &[T],
        scratch: &mut Grads<T>,
        grad_input: &mut [T],
    ) {
        self.backward_impl(cache, grad_out, scratch, false, Some(grad_input));
    }

    fn backward_impl(
        &self,
        cache: &Cache<T>,
        grad_out: &[T],
        grads: &mut Grads<T>,
        want_params: bool,
        mut grad_input: Option<&mut [T]>,
    ) {
        let n = cache.n;
        let nl = self.num_layers();
        let (din0, dout) = (self.input_dim(), self.output_dim());
        assert!(
            cache.sizes == self.sizes && cache.acts.len() == nl + 1,
            "backward: cache from another network (or no forward yet)"
        );
        assert_eq!(grad_out.len(), n * dout, "backward: grad_out length");
        assert_eq!(grads.params.len(), self.params.len(), "backward: grads of another network");
        if let Some(gi) = grad_input.as_deref() {
            assert_eq!(gi.len(), n * din0, "backward: grad_input length");
        }
        if n == 0 {
            return;
        }
        let w = self.max_width();
        let mut dz = std::mem::take(&mut grads.buf_a);
        let mut da = std::mem::take(&mut grads.buf_b);
        dz.grow(n * w);
        da.grow(n * w);
        let wmax = (0..nl).map(|l| self.sizes[l] * self.sizes[l + 1]).max().unwrap_or(0);
        grads.w.grow(wmax);

        // dZ of the top layer.
        dz[..n * dout].copy_from_slice(grad_out);
        act_backward(self.act(nl - 1), &cache.acts[nl][..n * dout], &mut dz[..n * dout]);

        for l in (0..nl).rev() {
            let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
            let a_prev = &cache.acts[l][..n * din];
            let dzl = &dz[..n * dout];
            let target: Option<&mut [T]> =
                if l > 0 { Some(&mut da[..n * din]) } else { grad_input.as_deref_mut() };
            let has_dx = target.is_some();
            let params = want_params.then(|| {
                let off = self.offsets[l];
                grads.params[off..off + din * dout + dout].split_at_mut(din * dout)
            });
            let wl = &mut grads.w[..din * dout];
            // dW, db and dX of a layer are independent: on a pool with a free thread, the
            // two run side by side (each element is summed as on one thread either way).
            let param_grads = move || {
                if let Some((gw, gb)) = params {
                    // dWᵀ[in×out] += Xᵀ·dZ: A = Xᵀ read in place (row stride 1, col stride din).
                    MatMul {
                        m: din,
                        k: n,
                        n: dout,
                        a: a_prev,
                        rsa: 1,
                        csa: din,
                        b: dzl,
                        ldb: dout,
                        start: Start::Accumulate,
                        act: Act::Identity,
                    }
                    .run_with(TRAIN_PATH, gw, dout);
                    for row in dzl.chunks_exact(dout) {
                        for (g, &d) in gb.iter_mut().zip(row) {
                            *g += d;
                        }
                    }
                }
            };
            let input_grads = move || {
                let Some(target) = target else { return };
                // dX[n×in] = dZ·W with W = (Wᵀ)ᵀ laid out [out][in].
                transpose(self.layer(l).0, din, dout, wl);
                MatMul {
                    m: n,
                    k: dout,
                    n: din,
                    a: dzl,
                    rsa: dout,
                    csa: 1,
                    b: wl,
                    ldb: din,
                    start: Start::Zero,
                    act: Act::Identity,
                }
                .run_with(TRAIN_PATH, target, din);
                if l > 0 {
                    act_backward(self.act(l - 1), a_prev, target);
                }
            };
            if want_params && has_dx && rayon::current_num_threads() > 1 && n * din * dout >= SPLIT_MIN_MACS {
                rayon::join(param_grads, input_grads);
            } else {
                param_grads();
                input_grads();
            }
            if l > 0 {
                std::mem::swap(&mut dz, &mut da);
            }
        }
        grads.buf_a = dz;
        grads.buf_b = da;
    }

    /// Checkpoint tensors: `layers.{l}.weight` `[out, in]` and `layers.{l}.bias` `[out]`.
    pub fn tensors(&self) -> Vec<Tensor<T>> {
        let mut out = Vec::with_capacity(2 * self.num_layers());
        for l in 0..self.num_layers() {
            let (din, dout) = (self.sizes[l], self.sizes[l + 1]);
            let (wt, b) = self.layer(l);
            let mut w = vec![T::ZERO; din * dout];
            transpose(wt, din, dout, &mut w);
            out.push((format!("layers.{l}.weight"), vec![dout, din], w));
            out.push((format!("layers.{l}.bias"), vec![dout], b.to_vec()));
        }
        out
    }

    /// Rebuilds a network from [`Mlp::tensors`] output. Every expected tensor must appear
    /// exactly once with its shape and finite values; the error names the offending tensor.
    pub fn from_tensors(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        tensors: &[Tensor<T>],
    ) -> Result<Self> {
        let mut mlp = Self::zeros(sizes, hidden, output)?;
        let nl = mlp.num_layers();
        let mut seen = vec![false; 2 * nl];
        for (name, shape, data) in tensors {
            let slot = parse_name(name)
                .filter(|&(l, _)| l < nl)
                .map(|(l, is_bias)| 2 * l + is_bias as usize)
                .ok_or_else(|| {
                    Error::invalid(
                        format!("tensor {name:?}"),
                        format!("not a parameter of an mlp with sizes {sizes:?}"),
                    )
                })?;
            if std::mem::replace(&mut seen[slot], true) {
                return Err(Error::invalid(format!("tensor {name:?}"), "appears twice"));
            }
            let l = slot / 2;
            let (din, dout) = (sizes[l], sizes[l + 1]);
            let expected = if slot % 2 == 1 { vec![dout] } else { vec![dout, din] };
            if *shape != expected {
                return Err(Error::shape(
                    format!("tensor {name:?}"),
                    format!("{expected:?}"),
                    format!("{shape:?}"),
                ));
            }
            let len: usize = expected.iter().product();
            if data.len() != len {
                return Err(Error::shape(
                    format!("tensor {name:?} data"),
                    format!("{len} values"),
                    format!("{} values", data.len()),
                ));
            }
            if let Some(index) = data.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: format!("tensor {name:?}"),
                    index,
                    value: data[index].to_f64(),
                });
            }
            let off = mlp.offsets[l];
            if slot % 2 == 1 {
                mlp.params[off + din * dout..off + din * dout + dout].copy_from_slice(data);
            } else {
                for o in 0..dout {
                    for i in 0..din {
                        mlp.params[off + i * dout + o] = data[o * din + i];
                    }
                }
            }
        }
        if let Some(slot) = seen.iter().position(|s| !s) {
            let kind = if slot % 2 == 1 { "bias" } else { "weight" };
            return Err(Error::invalid(format!("tensor \"layers.{}.{kind}\"", slot / 2), "missing"));
        }
        Ok(mlp)
    }
}

/// `"layers.{l}.weight"` → `(l, false)`, `"layers.{l}.bias"` → `(l, true)`.
fn parse_name(name: &str) -> Option<(usize, bool)> {
    let rest = name.strip_prefix("layers.")?;
    let (l, kind) = rest.split_once('.')?;
    if l.is_empty() || !l.bytes().all(|c| c.is_ascii_digit()) || (l.len() > 1 && l.starts_with('0')) {
        return None;
    }
    let l = l.parse().ok()?;
    match kind {
        "weight" => Some((l, false)),
        "bias" => Some((l, true)),
        _ => None,
    }
}
