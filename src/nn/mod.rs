//! Small, fast multilayer perceptrons for the GAN: batched forward/backward, allocation-free
//! batch-1 prediction, rayon-parallel inference, Adam/SGD, and the BCE/MSE losses.
//!
//! Layer `l` computes `y = act(W x + b)` with `W` of shape `[out, in]`. Inside [`Mlp`] the
//! weights are stored transposed (`[in][out]` row-major), so a batch `Y = X·Wᵀ` reads both
//! operands row-major and the batch-1 product is a sequence of contiguous axpys. Checkpoint
//! tensors ([`Mlp::tensors`]) use the PyTorch `nn.Linear` layout `[out, in]`.
//!
//! Products run on a hand register-blocked kernel (`kernel.rs`, AVX2+FMA picked at run time;
//! large products on an AVX-512 version of it where the CPU has one, with the same bits).
//! Measured against `matrixmultiply` (bias + 64×64 weights, f32, min of 200 runs, Zen 4):
//! 64 rows 4.9 µs vs sgemm 6.9 µs, 1 row 0.15 vs 1.7 µs, 64×9→64 0.8 vs 1.4 µs; so the hand
//! kernel is used everywhere (in f64, used only for gradient checks, dgemm is ~15% faster at
//! 64³ but one code path keeps the numerics uniform). Each output element is summed in one
//! fixed order, so a row's result does not depend on the batch it is in.

mod aligned;
mod kernel;
mod loss;
mod mlp;
mod optim;
mod scalar;
mod transpose;

#[cfg(test)]
mod tests;

pub use kernel::{uses_avx512, NO_AVX512_ENV};
pub use loss::{bce_with_logits, bce_with_logits_label, mse};
pub use mlp::{Cache, Grads, Mlp, Tensor, Workspace1, PAR_MIN_ROWS, PREDICT_CHUNK};
pub use optim::{Adam, Sgd};
pub use scalar::{tanh_f32, Scalar};

use serde::{Deserialize, Serialize};

/// The project's default network element type: f32 kernels run 2.6× faster than f64
/// (64×64×64: 4.9 vs 13.1 µs).
pub type Float = f32;

/// Bench hook, not API: `c[m×n] = a[m×k]·b[k×n] + bias` (all row-major) on the hand kernel
/// (`gemm = false`) or on `matrixmultiply` (`gemm = true`).
#[doc(hidden)]
pub fn bench_matmul<T: Scalar>(
    gemm: bool,
    (m, k, n): (usize, usize, usize),
    a: &[T],
    b: &[T],
    bias: &[T],
    c: &mut [T],
) {
    let path = if gemm { kernel::Path::Gemm } else { kernel::Path::Auto };
    kernel::MatMul {
        m,
        k,
        n,
        a,
        rsa: k,
        csa: 1,
        b,
        ldb: n,
        start: kernel::Start::Bias(bias),
        act: kernel::Act::Identity,
    }
    .run_with(path, c, n);
}

/// Element-wise activation of a layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Activation {
    /// `x` if `x > 0`, else `slope·x`; slope must be finite and ≥ 0 (backward reads the sign
    /// of the output).
    LeakyRelu(f64),
    Tanh,
    Identity,
}

impl Activation {
    fn validate(self, what: &str) -> crate::error::Result<()> {
        match self {
            Activation::LeakyRelu(s) if !(s.is_finite() && s >= 0.0) => Err(crate::error::Error::invalid(
                what,
                format!("LeakyRelu slope {s} must be finite and >= 0"),
            )),
            _ => Ok(()),
        }
    }

    fn to_act<T: Scalar>(self) -> kernel::Act<T> {
        match self {
            Activation::LeakyRelu(s) => kernel::Act::Leaky(T::from_f64(s)),
            Activation::Tanh => kernel::Act::Tanh,
            Activation::Identity => kernel::Act::Identity,
        }
    }
}

/// Weight initialisation (biases start at zero).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Init {
    /// Normal, std `sqrt(2 / fan_in)`.
    He,
    /// Uniform in `±sqrt(6 / (fan_in + fan_out))`.
    Xavier,
}
