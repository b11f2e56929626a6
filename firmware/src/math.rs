//! The few `f32` functions the controller needs: the shared [`Real`] arithmetic in `f32`, which
//! calls `libm` by name (bit-identical on the host and on the Cortex-M4F, so both links give the
//! same frames).

use aloft_shared::real::Real;
pub use aloft_shared::real::{clamp, sqrt_or_zero as sqrt};

/// Sine, rad.
pub fn sin(x: f32) -> f32 {
    Real::sin(x)
}

/// Cosine, rad.
pub fn cos(x: f32) -> f32 {
    Real::cos(x)
}
