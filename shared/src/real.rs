//! The one arithmetic both sides compute in: `f32` in the flight controller, `f64` on the host.
//!
//! The physical relations that both the firmware and the host need (gravity, the rotors' inflow,
//! the Euler-rate equations, the rotor layout, the ceiling's result and its decision) are
//! written once, generic over [`Real`], and each side instantiates them in its own precision.
//! Every transcendental function goes to `libm` by name (`sqrtf` or `sqrt`, ...), never to the
//! platform's maths: with `std` on the host a `num_traits::Float` would take the C library's
//! `sin`, and the in-process controller would stop giving the emulated board's frames bit for
//! bit.

use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point type the shared physics computes in (`f32` or `f64`).
pub trait Real:
    Copy
    + PartialEq
    + PartialOrd
    + core::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// 1/2.
    const HALF: Self;
    /// 2.
    const TWO: Self;
    /// Positive infinity.
    const INFINITY: Self;

    /// The nearest value to an `f64` (a constant of the physics, folded at compile time).
    fn of(x: f64) -> Self;
    /// The value as an `f64` (exact).
    fn to_f64(self) -> f64;
    /// Square root (`libm`); NaN below zero.
    fn sqrt(self) -> Self;
    /// Sine, rad (`libm`).
    fn sin(self) -> Self;
    /// Cosine, rad (`libm`).
    fn cos(self) -> Self;
    /// Four-quadrant arctangent of `self / x` (`libm`).
    fn atan2(self, x: Self) -> Self;
    /// `self` to the power `e` (`libm`).
    fn powf(self, e: Self) -> Self;
    /// `e^self` (`libm`).
    fn exp(self) -> Self;
    /// Natural logarithm (`libm`).
    fn ln(self) -> Self;
    /// The magnitude of `self` with the sign of `sign` (`libm`).
    fn copysign(self, sign: Self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Whether the value is NaN.
    fn is_nan(self) -> bool;
    /// Whether the value is neither NaN nor infinite.
    fn is_finite(self) -> bool;

    /// The larger of two values; NaN in `self` gives `other` (as `f64::max`).
    fn max(self, other: Self) -> Self {
        if self >= other || other.is_nan() {
            self
        } else {
            other
        }
    }

    /// The smaller of two values; NaN in `self` gives `other` (as `f64::min`).
    fn min(self, other: Self) -> Self {
        if self <= other || other.is_nan() {
            self
        } else {
            other
        }
    }
}

macro_rules! real_via_libm {
    ($t:ty, $sqrt:ident, $sin:ident, $cos:ident, $atan2:ident, $pow:ident, $exp:ident,
     $ln:ident, $copysign:ident, $fabs:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const HALF: Self = 0.5;
            const TWO: Self = 2.0;
            const INFINITY: Self = <$t>::INFINITY;

            #[inline]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn sqrt(self) -> Self {
                $sqrt(self)
            }
            #[inline]
            fn sin(self) -> Self {
                libm::$sin(self)
            }
            #[inline]
            fn cos(self) -> Self {
                libm::$cos(self)
            }
            #[inline]
            fn atan2(self, x: Self) -> Self {
                libm::$atan2(self, x)
            }
            #[inline]
            fn powf(self, e: Self) -> Self {
                libm::$pow(self, e)
            }
            #[inline]
            fn exp(self) -> Self {
                libm::$exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                libm::$ln(self)
            }
            #[inline]
            fn copysign(self, sign: Self) -> Self {
                libm::$copysign(self, sign)
            }
            #[inline]
            fn abs(self) -> Self {
                libm::$fabs(self)
            }
            #[inline]
            fn is_nan(self) -> bool {
                <$t>::is_nan(self)
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}

real_via_libm!(f32, sqrtf, sinf, cosf, atan2f, powf, expf, logf, copysignf, fabsf);
real_via_libm!(f64, sqrt, sin, cos, atan2, pow, exp, log, copysign, fabs);

use libm::sqrt;

/// `f32` square root: IEEE 754's correctly rounded one, the same bits on every machine.
/// `libm::sqrtf` computes it in integer arithmetic (about 100 instructions a call on the
/// Cortex-M4F, 8 % of the board's frame: `BENCHMARKS.md`); the Cortex-M4F's FPU has it as one
/// instruction, [`vsqrt`], which rounds the same way (the FPU's default round-to-nearest-even).
#[inline]
fn sqrtf(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        vsqrt(x)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// `VSQRT.F32` on the argument's register: the hard-float ABI passes and returns an `f32` in
/// `s0`, and the instruction touches nothing else (no memory, no stack, no other register), so
/// the function is safe to call. The one `unsafe` of the shared code (`.ci/run` lets only this
/// line through): stable Rust has no square root in `core` (`core_float_math` is unstable), and
/// inline assembly on an `f32` register needs the unstable `vfp2` target feature.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
#[unsafe(naked)]
extern "C" fn vsqrt(x: f32) -> f32 {
    core::arch::naked_asm!(".fpu fpv4-sp-d16", "vsqrt.f32 s0, s0", "bx lr")
}

/// `x` limited to `[lo, hi]`; NaN becomes `lo` (never NaN out of a control path).
#[inline]
pub fn clamp<R: Real>(x: R, lo: R, hi: R) -> R {
    if x >= lo {
        if x <= hi {
            x
        } else {
            hi
        }
    } else {
        lo
    }
}

/// Square root, 0 for negative input and NaN (never NaN out of a control path).
#[inline]
pub fn sqrt_or_zero<R: Real>(x: R) -> R {
    if x > R::ZERO {
        x.sqrt()
    } else {
        R::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// `clamp` is total: inside the bounds for any input, NaN and infinities included,
        /// and the identity inside them.
        #[test]
        fn clamp_is_total(x in prop::num::f64::ANY, a in -1e6f64..1e6, w in 0.0f64..1e6) {
            let (lo, hi) = (a, a + w);
            let c = clamp(x, lo, hi);
            prop_assert!(c >= lo && c <= hi, "{x} -> {c}");
            if (lo..=hi).contains(&x) {
                prop_assert_eq!(c, x);
            }
            let c32 = clamp(x as f32, lo as f32, hi as f32);
            prop_assert!(c32 >= lo as f32 && c32 <= hi as f32);
        }

        /// The two precisions agree to `f32`'s rounding on the functions the physics uses,
        /// and `f32` is the very `libm` function the firmware called before (bit for bit).
        #[test]
        fn f32_and_f64_agree(x in 0.01f64..100.0, y in -3.0f64..3.0) {
            let close = |a: f32, b: f64| (f64::from(a) - b).abs() <= 4e-7 * b.abs().max(1.0);
            prop_assert!(close(Real::sqrt(x as f32), Real::sqrt(x)));
            prop_assert!(close(Real::sin(y as f32), Real::sin(y)));
            prop_assert!(close(Real::cos(y as f32), Real::cos(y)));
            prop_assert!(close(Real::ln(x as f32), Real::ln(x)));
            prop_assert!(close(Real::atan2(y as f32, x as f32), Real::atan2(y, x)));
            prop_assert_eq!(Real::sin(y as f32).to_bits(), libm::sinf(y as f32).to_bits());
            prop_assert_eq!(Real::powf(x as f32, 0.19).to_bits(), libm::powf(x as f32, 0.19).to_bits());
        }

        #[test]
        fn sqrt_or_zero_is_never_nan(x in prop::num::f32::ANY) {
            let s = sqrt_or_zero(x);
            prop_assert!(!s.is_nan() && s >= 0.0);
        }
    }
}
