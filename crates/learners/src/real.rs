//! The floating-point element type of networks and optimiser state.

use crate::rng::Rng;
use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// An element type the MLP core computes in: `f32` for training, `f64` for gradient tests.
pub trait Real:
    Copy
    + Default
    + Debug
    + PartialOrd
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// Nearest value of this type.
    fn from_f64(x: f64) -> Self;
    /// Nearest value of this type.
    fn from_f32(x: f32) -> Self;
    /// Widened (exact) value.
    fn to_f64(self) -> f64;
    /// Rounded value.
    fn to_f32(self) -> f32;
    /// e^self.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Hyperbolic tangent.
    fn tanh(self) -> Self;
    /// `v ← −ln v` element-wise (positive normal inputs; vectorised for `f32`).
    fn neg_ln_in_place(v: &mut [Self]);
    /// `v ← eᵛ` element-wise (non-positive inputs; vectorised for `f32`).
    fn exp_in_place(v: &mut [Self]);
    /// Uniform in the open interval (0, 1): `(k + ½)·2⁻ᵇ` with `k` the top `b` random bits,
    /// `b` = 23 for `f32` and 52 for `f64`, so that the value is exact and neither 0 nor 1.
    fn uniform_open(rng: &mut Rng) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// The larger of two values.
    fn max(self, other: Self) -> Self;
    /// The smaller of two values.
    fn min(self, other: Self) -> Self;
}

macro_rules! impl_real {
    ($t:ty, $bits:expr, $ln:path, $exp:path) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn from_f32(x: f32) -> Self {
                x as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline(always)]
            fn neg_ln_in_place(v: &mut [Self]) {
                for x in v {
                    *x = -$ln(*x);
                }
            }
            #[inline(always)]
            fn exp_in_place(v: &mut [Self]) {
                for x in v {
                    *x = $exp(*x);
                }
            }
            #[inline(always)]
            fn uniform_open(rng: &mut Rng) -> Self {
                ((rng.next_u64() >> (64 - $bits)) as $t + 0.5) * (1.0 / (1u64 << $bits) as $t)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
        }
    };
}

impl_real!(
    f32,
    23,
    crate::kernels::fastmath::ln_f32,
    crate::kernels::fastmath::exp_f32
);
impl_real!(f64, 52, f64::ln, f64::exp);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_uniforms_never_reach_the_ends() {
        // The extreme bit patterns map strictly inside (0, 1) in both types.
        assert!(((u64::MAX >> 41) as f32 + 0.5) * (1.0 / (1u64 << 23) as f32) < 1.0);
        assert!((0.5f32 * (1.0 / (1u64 << 23) as f32)) > 0.0);
        assert!(((u64::MAX >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64) < 1.0);
        let mut rng = Rng::new(3);
        for _ in 0..10_000 {
            let u = f32::uniform_open(&mut rng);
            assert!(u > 0.0 && u < 1.0);
        }
    }
}
