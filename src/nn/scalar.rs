//! The element type of a network: `f32` (speed) or `f64` (gradient checks).

use std::fmt::{Debug, Display};
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A floating-point element type; implemented for `f32` and `f64` only (sealed).
pub trait Scalar:
    sealed::Sealed
    + Copy
    + Send
    + Sync
    + Default
    + Debug
    + Display
    + PartialOrd
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    const ZERO: Self;
    const ONE: Self;
    /// True for `f32`; selects kernel block widths.
    const IS_F32: bool;

    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    /// `self * a + b` with one rounding.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Hyperbolic tangent: `std` for f64; for f32 a branch-free, vectorisable version
    /// ([`tanh_f32`], within 3 ulp), built from +, ×, ÷ only, so it gives the same bits on every
    /// code path and CPU.
    fn tanh(self) -> Self;
    fn sqrt(self) -> Self;
    fn is_finite(self) -> bool;

    /// `C ← alpha·A·B + beta·C` through `matrixmultiply` (`sgemm` / `dgemm`).
    /// A is m×k, B is k×n, C is m×n, each with (row, column) element strides.
    ///
    /// # Safety
    /// Every addressed element must lie inside its allocation, and C's strides must not alias;
    /// the same contract as `matrixmultiply::sgemm`.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        alpha: Self,
        a: *const Self,
        rsa: isize,
        csa: isize,
        b: *const Self,
        rsb: isize,
        csb: isize,
        beta: Self,
        c: *mut Self,
        rsc: isize,
        csc: isize,
    );
}

macro_rules! impl_scalar {
    ($t:ty, $is32:expr, $gemm:path, $tanh:path) => {
        impl Scalar for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const IS_F32: bool = $is32;

            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                $tanh(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline]
            unsafe fn gemm_raw(
                m: usize,
                k: usize,
                n: usize,
                alpha: Self,
                a: *const Self,
                rsa: isize,
                csa: isize,
                b: *const Self,
                rsb: isize,
                csb: isize,
                beta: Self,
                c: *mut Self,
                rsc: isize,
                csc: isize,
            ) {
                // SAFETY: forwarded contract.
                unsafe { $gemm(m, k, n, alpha, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc) }
            }
        }
    };
}

impl_scalar!(f32, true, matrixmultiply::sgemm, tanh_f32);
impl_scalar!(f64, false, matrixmultiply::dgemm, f64::tanh);

/// tanh in f32 without libm, branch-free so loops over it vectorise (libm `tanhf` is a
/// scalar call, ~10 ns: it dominated the generator's Tanh output layer).
///
/// On a = |x|, the sign copied back at the end. a < 0.4: odd Taylor series to a¹³ (truncation
/// < 1e-8 relative). Otherwise `1 - 2/(e^{2a} + 1)`, `e^y = 2^n·e^r`, `r = y - n·ln2`
/// (two-part ln2), `e^r` by a degree-7 Taylor polynomial (|r| ≤ 0.35: < 6e-9 relative).
/// a is clamped to 10 (tanh(10) rounds to 1 in f32); NaN propagates.
/// ln 2 = LN2_HI + LN2_LO; LN2_HI = 0.693359375 has 9 significant bits, so n·LN2_HI is exact.
const LN2_HI: f32 = f32::from_bits(0x3f31_8000);
const LN2_LO: f32 = -2.121_944_4e-4;

#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let a = f32::from_bits(x.to_bits() & 0x7fff_ffff);
    // Small: a + a³·P(a²).
    let x2 = a * a;
    let p = -1.0 / 3.0
        + x2 * (2.0 / 15.0
            + x2 * (-17.0 / 315.0
                + x2 * (62.0 / 2835.0 + x2 * (-1382.0 / 155925.0 + x2 * (21844.0 / 6081075.0)))));
    let small = a + a * x2 * p;
    // Large: 1 - 2/(e^{2a} + 1).
    let a = if a > 10.0 { 10.0 } else { a };
    let y = 2.0 * a;
    // n = round(y·log2 e) via the 1.5·2²³ trick (exact for |t| < 2²²).
    let t = y * std::f32::consts::LOG2_E + 12_582_912.0;
    let n = t - 12_582_912.0;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    let er = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    // n ∈ [0, 29] sits in the low mantissa bits of t; 2^n built from its exponent field.
    let scale = f32::from_bits(t.to_bits().wrapping_sub(0x4b40_0000 - 127) << 23);
    let e = er * scale;
    let big = 1.0 - 2.0 / (e + 1.0);
    let v = if a < 0.4 { small } else { big };
    f32::from_bits(v.to_bits() | (x.to_bits() & 0x8000_0000))
}
