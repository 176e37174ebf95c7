//! Dense matmul kernels: `C[m×n] = start + A[m×k]·B[k×n]`, then an activation on store.
//!
//! A is strided (`rsa`, `csa`), so `dW = Xᵀ·dZ` reads X in place; B and C are row-major with
//! leading dimensions `ldb`, `ldc`. Every C element is summed in one fixed order that depends
//! only on its column (columns below `n` rounded down to 8: one multiply-add chain over
//! p = 0..k; the last `n mod 8` columns: eight interleaved partial sums, so a narrow output
//! layer is not latency-bound), never on the row blocking. So a row's result depends neither
//! on the batch size nor on its position in it: forward_one, forward and predict_batch agree
//! bit for bit. On x86-64 with AVX2+FMA (detected at run time) every multiply-add is fused;
//! elsewhere it is a separate multiply and add (results then differ in the last bits). Where
//! the CPU also has AVX-512 the same arithmetic runs on zmm registers, in 4 × 64 (f32) blocks:
//! the same bits as the AVX2 kernel, 1.6-1.9x faster on the Panda recipe's generator
//! products (Skylake-SP; 8 × 32, 6 × 64 and 2 × 128 blocks were slower than AVX2 there).

use super::scalar::Scalar;

/// Smallest product (multiply-adds) that [`MatMul::run_with`] splits over threads: ~11 µs
/// on one core here (~42 µs per million), well above a `rayon::join` (~1 µs).
pub(crate) const SPLIT_MIN_MACS: usize = 1 << 18;
/// Smallest product (multiply-adds, after any split) that runs on the AVX-512 kernel: the
/// training's 512-row products (their halves: 256 × 128 × 128) are ~1.7x faster there, but
/// the solver's small products are not, and the clock drop that 512-bit work brings on
/// (Skylake-SP) made a one-pose solve 45 % slower with every product on it.
pub(crate) const AVX512_MIN_MACS: usize = 1 << 21;
/// Fewest rows of C in one thread's part of a split product.
const SPLIT_MIN_ROWS: usize = 16;
/// Fewest columns of C in one thread's part of a column split (a multiple of 8).
const SPLIT_MIN_COLS: usize = 32;

/// Initial value of C before the products are added.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Start<'a, T> {
    Zero,
    /// Row vector (length n) broadcast to every row.
    Bias(&'a [T]),
    /// C's current contents (`C += A·B`).
    Accumulate,
}

/// Element-wise activation applied when C is stored.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Act<T> {
    Identity,
    Leaky(T),
    Tanh,
}

impl<T: Scalar> Act<T> {
    /// Applies the activation in place.
    #[inline(always)]
    pub(crate) fn apply_slice(self, v: &mut [T]) {
        match self {
            Act::Identity => {}
            Act::Leaky(s) => {
                // A select, not a branch: signs are random, a branch mispredicts.
                for x in v.iter_mut() {
                    *x = if *x < T::ZERO { *x * s } else { *x };
                }
            }
            Act::Tanh => {
                for x in v.iter_mut() {
                    *x = x.tanh();
                }
            }
        }
    }
}

/// One product `C = act(start + A·B)`; C is passed separately.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MatMul<'a, T> {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: &'a [T],
    pub rsa: usize,
    pub csa: usize,
    pub b: &'a [T],
    pub ldb: usize,
    pub start: Start<'a, T>,
    pub act: Act<T>,
}

/// Which implementation runs a product.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Path {
    /// Hand kernel: AVX-512 for products of [`AVX512_MIN_MACS`] or more when the CPU has
    /// it, else AVX2+FMA, else portable.
    Auto,
    /// Hand kernel on AVX-512 at every size where the CPU has it (training's products,
    /// and tests: the same bits as AVX2), else as [`Path::Auto`].
    Avx512,
    /// Hand kernel on AVX2+FMA even where AVX-512 is there (tests and benches: the two
    /// give the same bits).
    #[cfg_attr(not(test), allow(dead_code))]
    Avx2,
    /// Hand kernel without SIMD target features (unfused multiply-add); tests only here.
    #[cfg_attr(not(test), allow(dead_code))]
    Portable,
    /// `matrixmultiply::{s,d}gemm`, then a bias/activation pass.
    Gemm,
}

impl<T: Scalar> MatMul<'_, T> {
    fn check(&self, c: &[T], ldc: usize) {
        let (m, k, n) = (self.m, self.k, self.n);
        if m == 0 || n == 0 {
            return;
        }
        assert!(ldc >= n && (m - 1) * ldc + n <= c.len(), "matmul: C too small");
        if k > 0 {
            let last_a = (m - 1) * self.rsa + (k - 1) * self.csa;
            assert!(last_a < self.a.len(), "matmul: A too small");
            assert!(self.ldb >= n && (k - 1) * self.ldb + n <= self.b.len(), "matmul: B too small");
        }
        if let Start::Bias(b) = self.start {
            assert!(b.len() >= n, "matmul: bias too short");
        }
    }

    /// Runs the product into `c` (row-major, leading dimension `ldc`). A large product is
    /// split in halves with `rayon::join` down to about one part per thread of the current
    /// pool: by rows of C when it has enough of them, else by columns at multiples of 8 (the
    /// narrow tail stays with the last part). Each element's sum depends only on whether
    /// its column lies below `n` rounded down to 8, never on the blocking, so the result is
    /// the same bit for bit on any number of threads. Inside a pool thread a split costs a
    /// push to its own deque when no other thread is free to take the half (batch
    /// prediction, already parallel over its rows); called from outside the pool the whole
    /// product is sent to the pool, so a training step runs inside it (see `gan::train`).
    pub(crate) fn run_with(&self, path: Path, c: &mut [T], ldc: usize) {
        self.run_parts(path, c, ldc, rayon::current_num_threads());
    }

    /// [`MatMul::run_with`] cut into at most `parts` parts (1: not split).
    pub(crate) fn run_parts(&self, path: Path, c: &mut [T], ldc: usize, parts: usize) {
        self.check(c, ldc);
        if self.m == 0 || self.n == 0 {
            return;
        }
        if path == Path::Gemm {
            return self.run_gemm(c, ldc);
        }
        let raw = Raw {
            m: self.m,
            k: self.k,
            n: self.n,
            a: self.a.as_ptr(),
            rsa: self.rsa,
            csa: self.csa,
            b: self.b.as_ptr(),
            ldb: self.ldb,
            bias: match self.start {
                Start::Bias(b) => b.as_ptr(),
                _ => std::ptr::null(),
            },
            accumulate: matches!(self.start, Start::Accumulate),
            c: c.as_mut_ptr(),
            ldc,
            act: self.act,
        };
        // SAFETY: `check` proved every index the kernels touch is in bounds; the parts of
        // a split write disjoint elements of C.
        unsafe { run_split(path, raw, parts) }
    }

    fn run_gemm(&self, c: &mut [T], ldc: usize) {
        let (m, k, n) = (self.m, self.k, self.n);
        let beta = match self.start {
            Start::Zero => T::ZERO,
            Start::Accumulate => T::ONE,
            Start::Bias(b) => {
                for i in 0..m {
                    c[i * ldc..i * ldc + n].copy_from_slice(&b[..n]);
                }
                T::ONE
            }
        };
        if k == 0 {
            if beta == T::ZERO {
                for i in 0..m {
                    c[i * ldc..i * ldc + n].fill(T::ZERO);
                }
            }
        } else {
            // SAFETY: bounds checked in `check`; C rows do not alias (ldc ≥ n).
            unsafe {
                T::gemm_raw(
                    m,
                    k,
                    n,
                    T::ONE,
                    self.a.as_ptr(),
                    self.rsa as isize,
                    self.csa as isize,
                    self.b.as_ptr(),
                    self.ldb as isize,
                    1,
                    beta,
                    c.as_mut_ptr(),
                    ldc as isize,
                    1,
                );
            }
        }
        for i in 0..m {
            self.act.apply_slice(&mut c[i * ldc..i * ldc + n]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[inline]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Environment variable that keeps [`Path::Auto`] on the AVX2 kernel where AVX-512 is
/// available (set to anything but `0`): for a CPU that clocks down on 512-bit work, and for
/// A/B timing. The results are the same bits either way.
pub const NO_AVX512_ENV: &str = "GANPSO_NO_AVX512";

#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn has_avx512() -> bool {
    static USE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *USE.get_or_init(|| {
        let off = std::env::var_os(NO_AVX512_ENV).is_some_and(|v| v != "0");
        !off && has_avx2_fma() && std::arch::is_x86_feature_detected!("avx512f")
    })
}

/// Whether [`Path::Auto`] runs the AVX-512 kernel here (the CPU has it and
/// [`NO_AVX512_ENV`] is not set).
pub fn uses_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    return has_avx512();
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Runs a bounds-checked product, split into up to `parts` parts over the current pool.
///
/// # Safety
/// Every index the product touches must be in bounds of its buffers, and no other thread
/// may touch its part of C meanwhile.
unsafe fn run_split<T: Scalar>(path: Path, r: Raw<T>, parts: usize) {
    if parts > 1 && r.k > 0 && r.m * r.k * r.n >= SPLIT_MIN_MACS {
        let first = parts / 2;
        let halves = if r.m >= 2 * SPLIT_MIN_ROWS {
            Some(r.split_rows((r.m * first / parts).clamp(SPLIT_MIN_ROWS, r.m - SPLIT_MIN_ROWS)))
        } else {
            let n8 = r.n / 8 * 8;
            (n8 >= 2 * SPLIT_MIN_COLS).then(|| {
                let j = (n8 * first / parts).next_multiple_of(8).clamp(SPLIT_MIN_COLS, n8 - SPLIT_MIN_COLS);
                r.split_cols(j)
            })
        };
        if let Some((lo, hi)) = halves {
            let (lo, hi) = (Part(lo), Part(hi));
            // SAFETY: the halves are in bounds and write disjoint parts of C.
            rayon::join(
                move || unsafe { run_split(path, lo.into_inner(), first) },
                move || unsafe { run_split(path, hi.into_inner(), parts - first) },
            );
            return;
        }
    }
    unsafe {
        #[cfg(target_arch = "x86_64")]
        {
            let wide = match path {
                Path::Auto => r.m * r.k * r.n >= AVX512_MIN_MACS,
                p => p == Path::Avx512,
            };
            if wide && has_avx512() {
                return run_avx512(&r);
            }
            if path != Path::Portable && has_avx2_fma() {
                return run_avx2(&r);
            }
        }
        run_portable(&r)
    }
}

/// One half of a split product, sent to the thread that runs it.
struct Part<T>(Raw<T>);

impl<T> Part<T> {
    /// A method, not `.0`: a closure naming `part.0` would capture the bare (non-`Send`)
    /// field instead of the wrapper.
    fn into_inner(self) -> Raw<T> {
        self.0
    }
}

// SAFETY: a part's C elements are written by the one thread that runs it; A, B and the
// bias are only read.
unsafe impl<T: Send + Sync> Send for Part<T> {}

/// Bounds-checked product as raw pointers.
#[derive(Clone, Copy)]
struct Raw<T> {
    m: usize,
    k: usize,
    n: usize,
    a: *const T,
    rsa: usize,
    csa: usize,
    b: *const T,
    ldb: usize,
    bias: *const T,
    accumulate: bool,
    c: *mut T,
    ldc: usize,
    act: Act<T>,
}

impl<T: Copy> Raw<T> {
    /// Rows `[0, i)` and `[i, m)`.
    fn split_rows(self, i: usize) -> (Raw<T>, Raw<T>) {
        let hi = Raw {
            m: self.m - i,
            a: self.a.wrapping_add(i * self.rsa),
            c: self.c.wrapping_add(i * self.ldc),
            ..self
        };
        (Raw { m: i, ..self }, hi)
    }

    /// Columns `[0, j)` and `[j, n)` (`j` a multiple of 8, so every column keeps its
    /// summation scheme).
    fn split_cols(self, j: usize) -> (Raw<T>, Raw<T>) {
        let hi = Raw {
            n: self.n - j,
            b: self.b.wrapping_add(j),
            bias: if self.bias.is_null() { self.bias } else { self.bias.wrapping_add(j) },
            c: self.c.wrapping_add(j),
            ..self
        };
        (Raw { n: j, ..self }, hi)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<T: Scalar>(r: &Raw<T>) {
    // 8 ymm accumulators either way: 4 rows × 2 ymm, or 1 row × 8 ymm. (6 rows × 2 ymm
    // measured 15% slower at 64×64×64: register pressure.)
    unsafe {
        if T::IS_F32 {
            run::<T, true, 4, 16, 64>(r)
        } else {
            run::<T, true, 4, 8, 32>(r)
        }
    }
}

/// The AVX2 kernel's arithmetic (the same fused multiply-add chain per element, the same
/// narrow-column partial sums) on 32 zmm registers: 4 rows × 4 zmm = 16 accumulators.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn run_avx512<T: Scalar>(r: &Raw<T>) {
    unsafe {
        if T::IS_F32 {
            run::<T, true, AVX512_ROWS, AVX512_COLS_F32, 128>(r)
        } else {
            run::<T, true, AVX512_ROWS, AVX512_COLS_F64, 64>(r)
        }
    }
}

const AVX512_ROWS: usize = 4;
const AVX512_COLS_F32: usize = 64;
const AVX512_COLS_F64: usize = 32;

unsafe fn run_portable<T: Scalar>(r: &Raw<T>) {
    // Sized for 16 SSE registers.
    unsafe {
        if T::IS_F32 {
            run::<T, false, 4, 8, 32>(r)
        } else {
            run::<T, false, 4, 4, 16>(r)
        }
    }
}

/// Rows in blocks of RB (CB columns wide), leftover rows one at a time (C1 wide).
#[inline(always)]
unsafe fn run<T: Scalar, const FMA: bool, const RB: usize, const CB: usize, const C1: usize>(r: &Raw<T>) {
    let mut i = 0;
    unsafe {
        while i + RB <= r.m {
            row_block::<T, RB, CB, FMA>(r, i);
            i += RB;
        }
        while i < r.m {
            row_block::<T, 1, C1, FMA>(r, i);
            i += 1;
        }
    }
}

/// Columns `[0, n8)` (`n8 = n` rounded down to a multiple of 8) in wide blocks (CW, then one
/// each of 64, 32, 16, 8), all R rows together; the last `n - n8` columns row by row in narrow
/// split-k blocks of 4, 2, 1. Whatever R and CW are, a column is summed by the wide scheme iff
/// it lies below n8, so results do not depend on the row blocking.
#[inline(always)]
unsafe fn row_block<T: Scalar, const R: usize, const CW: usize, const FMA: bool>(r: &Raw<T>, i0: usize) {
    let n8 = r.n / 8 * 8;
    let mut j = 0;
    unsafe {
        while j + CW <= n8 {
            block::<T, R, CW, FMA>(r, i0, j);
            j += CW;
        }
        if CW > 64 && j + 64 <= n8 {
            block::<T, R, 64, FMA>(r, i0, j);
            j += 64;
        }
        if CW > 32 && j + 32 <= n8 {
            block::<T, R, 32, FMA>(r, i0, j);
            j += 32;
        }
        if CW > 16 && j + 16 <= n8 {
            block::<T, R, 16, FMA>(r, i0, j);
            j += 16;
        }
        if CW > 8 && j + 8 <= n8 {
            block::<T, R, 8, FMA>(r, i0, j);
        }
        if n8 < r.n {
            for i in i0..i0 + R {
                let mut j = n8;
                if j + 4 <= r.n {
                    narrow::<T, 4, FMA>(r, i, j);
                    j += 4;
                }
                if j + 2 <= r.n {
                    narrow::<T, 2, FMA>(r, i, j);
                    j += 2;
                }
                if j < r.n {
                    narrow::<T, 1, FMA>(r, i, j);
                }
            }
        }
    }
}

#[inline(always)]
fn madd<T: Scalar, const FMA: bool>(a: T, b: T, c: T) -> T {
    if FMA {
        a.mul_add(b, c)
    } else {
        c + a * b
    }
}

/// Start value of the C block at (i0, j0), R×C.
#[inline(always)]
unsafe fn start_block<T: Scalar, const R: usize, const C: usize>(
    r: &Raw<T>,
    i0: usize,
    j0: usize,
) -> [[T; C]; R] {
    let mut acc = [[T::ZERO; C]; R];
    unsafe {
        if !r.bias.is_null() {
            let bv: [T; C] = std::ptr::read_unaligned(r.bias.add(j0) as *const [T; C]);
            acc = [bv; R];
        } else if r.accumulate {
            for (i, row) in acc.iter_mut().enumerate() {
                *row = std::ptr::read_unaligned(r.c.add((i0 + i) * r.ldc + j0) as *const [T; C]);
            }
        }
    }
    acc
}

/// Applies the activation to an R×C block in registers and stores it at (i0, j0).
#[inline(always)]
unsafe fn store_block<T: Scalar, const R: usize, const C: usize>(
    r: &Raw<T>,
    i0: usize,
    j0: usize,
    mut acc: [[T; C]; R],
) {
    for (i, row) in acc.iter_mut().enumerate() {
        r.act.apply_slice(row);
        unsafe {
            std::ptr::write_unaligned(r.c.add((i0 + i) * r.ldc + j0) as *mut [T; C], *row);
        }
    }
}

/// An R×C block of C held in registers for the whole k loop: one multiply-add chain per
/// element, in p order.
#[inline(always)]
unsafe fn block<T: Scalar, const R: usize, const C: usize, const FMA: bool>(
    r: &Raw<T>,
    i0: usize,
    j0: usize,
) {
    unsafe {
        let mut acc = start_block::<T, R, C>(r, i0, j0);
        let a0 = r.a.add(i0 * r.rsa);
        let b0 = r.b.add(j0);
        for p in 0..r.k {
            let bv: [T; C] = std::ptr::read_unaligned(b0.add(p * r.ldb) as *const [T; C]);
            let ap = a0.add(p * r.csa);
            #[allow(clippy::needless_range_loop)]
            for i in 0..R {
                let av = *ap.add(i * r.rsa);
                for j in 0..C {
                    acc[i][j] = madd::<T, FMA>(av, bv[j], acc[i][j]);
                }
            }
        }
        store_block(r, i0, j0, acc);
    }
}

/// Partial sums of a narrow block: 8 chains (p mod 8) so one row is not latency-bound.
const SPLIT: usize = 8;

/// One row × C (< 8) columns: element = start + Σ_s (Σ_{p ≡ s mod 8} a·b), the eight partial
/// sums added as a fixed balanced tree.
#[inline(always)]
unsafe fn narrow<T: Scalar, const C: usize, const FMA: bool>(r: &Raw<T>, i: usize, j0: usize) {
    unsafe {
        let mut acc = [[T::ZERO; C]; SPLIT];
        acc[0] = start_block::<T, 1, C>(r, i, j0)[0];
        let ar = r.a.add(i * r.rsa);
        let b0 = r.b.add(j0);
        let mut p = 0;
        while p + SPLIT <= r.k {
            #[allow(clippy::needless_range_loop)]
            for s in 0..SPLIT {
                let av = *ar.add((p + s) * r.csa);
                let bv: [T; C] = std::ptr::read_unaligned(b0.add((p + s) * r.ldb) as *const [T; C]);
                for j in 0..C {
                    acc[s][j] = madd::<T, FMA>(av, bv[j], acc[s][j]);
                }
            }
            p += SPLIT;
        }
        #[allow(clippy::needless_range_loop)]
        for s in 0..r.k - p {
            let av = *ar.add((p + s) * r.csa);
            let bv: [T; C] = std::ptr::read_unaligned(b0.add((p + s) * r.ldb) as *const [T; C]);
            for j in 0..C {
                acc[s][j] = madd::<T, FMA>(av, bv[j], acc[s][j]);
            }
        }
        let mut out = [T::ZERO; C];
        for j in 0..C {
            let a = (acc[0][j] + acc[1][j]) + (acc[2][j] + acc[3][j]);
            let b = (acc[4][j] + acc[5][j]) + (acc[6][j] + acc[7][j]);
            out[j] = a + b;
        }
        store_block::<T, 1, C>(r, i, j0, [out]);
    }
}
