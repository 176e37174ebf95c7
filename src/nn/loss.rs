//! Losses: each returns the mean loss over all elements (accumulated in f64) and overwrites
//! `grad` with d(mean loss)/d(input), i.e. already divided by the element count.

use super::scalar::Scalar;

/// `(loss, dloss/dz)` of binary cross-entropy on one logit, stable for any |z|:
/// `max(z, 0) - z·t + ln(1 + e^{-|z|})`, gradient `sigmoid(z) - t`.
#[inline]
fn bce_one(z: f64, t: f64) -> (f64, f64) {
    let e = (-z.abs()).exp(); // in (0, 1]: never overflows
    let loss = z.max(0.0) - z * t + e.ln_1p();
    let sig = if z >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) };
    (loss, sig - t)
}

/// Mean binary cross-entropy of `sigmoid(logits)` against `targets` (in \[0, 1\]).
///
/// # Panics
/// If the three slices differ in length.
pub fn bce_with_logits<T: Scalar>(logits: &[T], targets: &[T], grad: &mut [T]) -> f64 {
    assert_eq!(logits.len(), targets.len(), "bce_with_logits: targets length");
    assert_eq!(logits.len(), grad.len(), "bce_with_logits: grad length");
    if logits.is_empty() {
        return 0.0;
    }
    let inv = 1.0 / logits.len() as f64;
    let mut sum = 0.0;
    for ((&z, &t), g) in logits.iter().zip(targets).zip(grad.iter_mut()) {
        let (l, d) = bce_one(z.to_f64(), t.to_f64());
        sum += l;
        *g = T::from_f64(d * inv);
    }
    sum * inv
}

/// [`bce_with_logits`] with every target equal to `label` (e.g. 1 for "real", 0.9 smoothed).
///
/// # Panics
/// If `grad.len() != logits.len()`.
pub fn bce_with_logits_label<T: Scalar>(logits: &[T], label: f64, grad: &mut [T]) -> f64 {
    assert_eq!(logits.len(), grad.len(), "bce_with_logits_label: grad length");
    if logits.is_empty() {
        return 0.0;
    }
    let inv = 1.0 / logits.len() as f64;
    let mut sum = 0.0;
    for (&z, g) in logits.iter().zip(grad.iter_mut()) {
        let (l, d) = bce_one(z.to_f64(), label);
        sum += l;
        *g = T::from_f64(d * inv);
    }
    sum * inv
}

/// Mean squared error over all elements; gradient `2(p - t)/N`.
///
/// # Panics
/// If the three slices differ in length.
pub fn mse<T: Scalar>(pred: &[T], target: &[T], grad: &mut [T]) -> f64 {
    assert_eq!(pred.len(), target.len(), "mse: target length");
    assert_eq!(pred.len(), grad.len(), "mse: grad length");
    if pred.is_empty() {
        return 0.0;
    }
    let inv = 1.0 / pred.len() as f64;
    let mut sum = 0.0;
    for ((&p, &t), g) in pred.iter().zip(target).zip(grad.iter_mut()) {
        let d = p.to_f64() - t.to_f64();
        sum += d * d;
        *g = T::from_f64(2.0 * d * inv);
    }
    sum * inv
}
