//! Optimisers over an [`Mlp`]'s flat parameters.

use super::mlp::{Grads, Mlp};
use super::scalar::Scalar;
use super::Float;
use crate::error::{Error, Result};

/// Adam (Kingma & Ba) with bias correction, PyTorch's formulation:
/// `p -= lr·m̂ / (sqrt(v̂) + eps)`. Moments are sized on the first step.
#[derive(Clone, Debug)]
pub struct Adam<T: Scalar = Float> {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    t: u64,
    m: Vec<T>,
    v: Vec<T>,
}

impl<T: Scalar> Adam<T> {
    /// `beta1 = 0.9, beta2 = 0.999, eps = 1e-8`.
    pub fn new(lr: f64) -> Self {
        Self::with_params(lr, 0.9, 0.999, 1e-8)
    }

    pub fn with_params(lr: f64, beta1: f64, beta2: f64, eps: f64) -> Self {
        Adam { lr, beta1, beta2, eps, t: 0, m: Vec::new(), v: Vec::new() }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// Forgets the moments and the step count.
    pub fn reset(&mut self) {
        self.t = 0;
        self.m.clear();
        self.v.clear();
    }

    /// `(t, first moments, second moments)` for checkpoints.
    pub fn state(&self) -> (u64, &[T], &[T]) {
        (self.t, &self.m, &self.v)
    }

    /// Restores [`Adam::state`]; `m` and `v` must have equal length.
    pub fn set_state(&mut self, t: u64, m: &[T], v: &[T]) -> Result<()> {
        if m.len() != v.len() {
            return Err(Error::shape("adam second moments", m.len().to_string(), v.len().to_string()));
        }
        self.t = t;
        self.m = m.to_vec();
        self.v = v.to_vec();
        Ok(())
    }

    /// One update with the gradients as given.
    pub fn step(&mut self, mlp: &mut Mlp<T>, grads: &Grads<T>) {
        self.step_scaled(mlp, grads, 1.0);
    }

    /// One update with gradients multiplied by `scale` (e.g. 1/accumulated batches).
    ///
    /// # Panics
    /// If `grads` or the moments belong to a network of another size.
    pub fn step_scaled(&mut self, mlp: &mut Mlp<T>, grads: &Grads<T>, scale: f64) {
        self.step_many(std::slice::from_mut(mlp), std::slice::from_ref(grads), scale);
    }

    /// One update of several networks as one parameter vector (theirs one after another;
    /// the moments cover them all in that order), with gradients multiplied by `scale`.
    ///
    /// # Panics
    /// If `grads` do not match `nets` or the moments belong to networks of another size.
    pub fn step_many(&mut self, nets: &mut [Mlp<T>], grads: &[Grads<T>], scale: f64) {
        assert_eq!(nets.len(), grads.len(), "Adam: one gradient per network");
        let total: usize = nets.iter().map(Mlp::num_params).sum();
        for (n, g) in nets.iter().zip(grads) {
            assert_eq!(n.num_params(), g.len(), "Adam: grads of another network");
        }
        if self.m.len() != total {
            assert!(
                self.t == 0 && self.m.is_empty(),
                "Adam: state belongs to a network with {} parameters, not {}",
                self.m.len(),
                total
            );
            self.m = vec![T::ZERO; total];
            self.v = vec![T::ZERO; total];
        }
        self.t += 1;
        let t = self.t as f64;
        let bc1 = 1.0 - self.beta1.powf(t);
        let bc2 = 1.0 - self.beta2.powf(t);
        let step = T::from_f64(self.lr / bc1);
        let inv_sqrt_bc2 = T::from_f64(1.0 / bc2.sqrt());
        let eps = T::from_f64(self.eps);
        let (b1, c1) = (T::from_f64(self.beta1), T::from_f64(1.0 - self.beta1));
        let (b2, c2) = (T::from_f64(self.beta2), T::from_f64(1.0 - self.beta2));
        let scale = T::from_f64(scale);
        // Each parameter's update is its own: the networks update side by side, the same
        // arithmetic as one after another.
        let mut parts = Vec::with_capacity(nets.len());
        let (mut ms, mut vs) = (&mut self.m[..], &mut self.v[..]);
        for (net, grads) in nets.iter_mut().zip(grads) {
            let p = net.params_mut();
            let (m, mr) = std::mem::take(&mut ms).split_at_mut(p.len());
            let (v, vr) = std::mem::take(&mut vs).split_at_mut(p.len());
            (ms, vs) = (mr, vr);
            parts.push((p, grads.as_slice(), m, v));
        }
        let k = AdamStep { scale, b1, c1, b2, c2, step, inv_sqrt_bc2, eps };
        let update = |(p, g, m, v): (&mut [T], &[T], &mut [T], &mut [T])| k.apply(p, g, m, v);
        if parts.len() > 1 {
            use rayon::prelude::*;
            parts.into_par_iter().for_each(update);
        } else {
            parts.into_iter().for_each(update);
        }
    }
}

/// One Adam step's constants, applied element by element.
#[derive(Clone, Copy)]
struct AdamStep<T> {
    scale: T,
    b1: T,
    c1: T,
    b2: T,
    c2: T,
    step: T,
    inv_sqrt_bc2: T,
    eps: T,
}

impl<T: Scalar> AdamStep<T> {
    /// Updates `p`, `m` and `v` from `g`. The loop is compiled for the widest vectors the CPU
    /// has (AVX-512, AVX2, else the baseline's SSE2): its square roots and divisions bound it
    /// (f32, 350 000 parameters: 0.92, 0.42 and 0.34 ns each). Every operation is rounded on
    /// its own at any width (nothing is fused), so the bits are the same on every path.
    fn apply(&self, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: each path runs only where the CPU has its features.
            if super::kernel::has_avx512() {
                return unsafe { self.apply_avx512(p, g, m, v) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return unsafe { self.apply_avx2(p, g, m, v) };
            }
        }
        self.apply_plain(p, g, m, v)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2")]
    unsafe fn apply_avx512(&self, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        self.apply_plain(p, g, m, v)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_avx2(&self, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        self.apply_plain(p, g, m, v)
    }

    #[inline(always)]
    fn apply_plain(&self, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        let AdamStep { scale, b1, c1, b2, c2, step, inv_sqrt_bc2, eps } = *self;
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
            let g = g * scale;
            *m = b1 * *m + c1 * g;
            *v = b2 * *v + c2 * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

/// Plain gradient descent: `p -= lr·g`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sgd {
    pub lr: f64,
}

impl Sgd {
    pub fn new(lr: f64) -> Self {
        Sgd { lr }
    }

    pub fn step<T: Scalar>(&mut self, mlp: &mut Mlp<T>, grads: &Grads<T>) {
        self.step_scaled(mlp, grads, 1.0);
    }

    /// # Panics
    /// If `grads` belong to a network of another size.
    pub fn step_scaled<T: Scalar>(&mut self, mlp: &mut Mlp<T>, grads: &Grads<T>, scale: f64) {
        let p = mlp.params_mut();
        let g = grads.as_slice();
        assert_eq!(p.len(), g.len(), "Sgd: grads of another network");
        let s = T::from_f64(self.lr * scale);
        for (p, &g) in p.iter_mut().zip(g) {
            *p -= s * g;
        }
    }
}
