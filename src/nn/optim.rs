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
        let p = mlp.params_mut();
        let g = grads.as_slice();
        assert_eq!(p.len(), g.len(), "Adam: grads of another network");
        if self.m.len() != p.len() {
            assert!(
                self.t == 0 && self.m.is_empty(),
                "Adam: state belongs to a network with {} parameters, not {}",
                self.m.len(),
                p.len()
            );
            self.m = vec![T::ZERO; p.len()];
            self.v = vec![T::ZERO; p.len()];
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
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(&mut self.m).zip(&mut self.v) {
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
