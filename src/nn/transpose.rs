//! `dst = srcᵀ` for the backward pass's copy of each layer's weights (`dX = dZ·W` needs `W`
//! row-major; [`super::Mlp`] stores `Wᵀ`).
//!
//! A copy, so every path gives the same bits. In 8 × 8 blocks: each block's eight source
//! lines stay in L1 while its eight destination lines are written (one element at a time down
//! the columns of a 128 × 128 layer missed L1 on every store). For `f32` on x86-64 with AVX2
//! a block is eight loads, 24 shuffles and eight stores in registers; elsewhere it goes
//! through a local array. 128 × 128 f32, alone on one core here: the register blocks ~3.5×
//! faster than scalar 16 × 16 tiles, the local-array blocks ~1.9×. The rows and columns past
//! the last full block are copied one by one.

use super::scalar::Scalar;

/// Block side.
const B: usize = 8;

/// `dst[..rows·cols] = srcᵀ`: `src` is `rows × cols` row-major, `dst` becomes `cols × rows`
/// row-major; the rest of `dst` is left as it is.
///
/// # Panics
/// If `src` or `dst` is shorter than `rows · cols`.
pub(crate) fn transpose<T: Scalar>(src: &[T], rows: usize, cols: usize, dst: &mut [T]) {
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    #[cfg(target_arch = "x86_64")]
    if T::IS_F32 && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `Scalar` is sealed to f32 and f64, and `IS_F32` holds only for f32, so
        // these are the same slices with their own type; the blocks read and write inside
        // the slices (checked in `blocks`).
        unsafe {
            let s = std::slice::from_raw_parts(src.as_ptr().cast::<f32>(), src.len());
            let d = std::slice::from_raw_parts_mut(dst.as_mut_ptr().cast::<f32>(), dst.len());
            blocks(s, rows, cols, d, |s, ls, d, ld| block_avx2(s, ls, d, ld));
        }
        return edges(src, rows, cols, dst);
    }
    transpose_portable(src, rows, cols, dst);
}

/// [`transpose`] without SIMD intrinsics (every type, every target; tests).
pub(crate) fn transpose_portable<T: Scalar>(src: &[T], rows: usize, cols: usize, dst: &mut [T]) {
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    blocks(src, rows, cols, dst, block_array);
    edges(src, rows, cols, dst);
}

/// Every full `B × B` block: `block(src, ls, dst, ld)` transposes the block whose first
/// element is `src[0]` (row stride `ls`) into `dst[0..]` (row stride `ld`).
fn blocks<T>(
    src: &[T],
    rows: usize,
    cols: usize,
    dst: &mut [T],
    mut block: impl FnMut(&[T], usize, &mut [T], usize),
) {
    let (rb, cb) = (rows / B * B, cols / B * B);
    for r0 in (0..rb).step_by(B) {
        for c0 in (0..cb).step_by(B) {
            // The block's last element is in each sub-slice: (B - 1) strides + B.
            let s = &src[r0 * cols + c0..(r0 + B - 1) * cols + c0 + B];
            let d = &mut dst[c0 * rows + r0..(c0 + B - 1) * rows + r0 + B];
            block(s, cols, d, rows);
        }
    }
}

/// The columns past the last full block in every row, and the rows past the last full block.
fn edges<T: Copy>(src: &[T], rows: usize, cols: usize, dst: &mut [T]) {
    let (rb, cb) = (rows / B * B, cols / B * B);
    for r in 0..rows {
        for c in if r < rb { cb } else { 0 }..cols {
            dst[c * rows + r] = src[r * cols + c];
        }
    }
}

fn block_array<T: Scalar>(s: &[T], ls: usize, d: &mut [T], ld: usize) {
    let mut t = [[T::ZERO; B]; B];
    for (r, line) in t.iter_mut().enumerate() {
        line.copy_from_slice(&s[r * ls..r * ls + B]);
    }
    for c in 0..B {
        for (r, line) in t.iter().enumerate() {
            d[c * ld + r] = line[c];
        }
    }
}

/// One 8 × 8 f32 block in ymm registers: pairs of rows interleaved, then quads, then the
/// 128-bit halves exchanged.
///
/// # Safety
/// The CPU has AVX2; `s` holds the block (7 strides `ls` + 8 elements), as does `d` (`ld`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_avx2(s: &[f32], ls: usize, d: &mut [f32], ld: usize) {
    use std::arch::x86_64::*;
    assert!(s.len() >= 7 * ls + B && d.len() >= 7 * ld + B, "transpose: block out of bounds");
    // SAFETY: the assertion bounds every load and store below.
    unsafe {
        let r: [__m256; B] = std::array::from_fn(|i| _mm256_loadu_ps(s.as_ptr().add(i * ls)));
        let lo = |a, b| _mm256_unpacklo_ps(a, b);
        let hi = |a, b| _mm256_unpackhi_ps(a, b);
        let (t0, t1, t2, t3) = (lo(r[0], r[1]), hi(r[0], r[1]), lo(r[2], r[3]), hi(r[2], r[3]));
        let (t4, t5, t6, t7) = (lo(r[4], r[5]), hi(r[4], r[5]), lo(r[6], r[7]), hi(r[6], r[7]));
        let q = [
            _mm256_shuffle_ps::<0x44>(t0, t2),
            _mm256_shuffle_ps::<0xEE>(t0, t2),
            _mm256_shuffle_ps::<0x44>(t1, t3),
            _mm256_shuffle_ps::<0xEE>(t1, t3),
            _mm256_shuffle_ps::<0x44>(t4, t6),
            _mm256_shuffle_ps::<0xEE>(t4, t6),
            _mm256_shuffle_ps::<0x44>(t5, t7),
            _mm256_shuffle_ps::<0xEE>(t5, t7),
        ];
        for i in 0..4 {
            _mm256_storeu_ps(d.as_mut_ptr().add(i * ld), _mm256_permute2f128_ps::<0x20>(q[i], q[i + 4]));
            _mm256_storeu_ps(
                d.as_mut_ptr().add((i + 4) * ld),
                _mm256_permute2f128_ps::<0x31>(q[i], q[i + 4]),
            );
        }
    }
}
