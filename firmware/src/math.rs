//! The few `f32` functions the controller needs, from `libm` (bit-identical on the host and on
//! the Cortex-M4F, so both links give the same frames).

/// Sine, rad.
pub fn sin(x: f32) -> f32 {
    libm::sinf(x)
}

/// Cosine, rad.
pub fn cos(x: f32) -> f32 {
    libm::cosf(x)
}

/// Square root; 0 for negative input (never NaN in the control path).
pub fn sqrt(x: f32) -> f32 {
    if x > 0.0 {
        libm::sqrtf(x)
    } else {
        0.0
    }
}

/// `x` limited to `[lo, hi]`; NaN becomes `lo`.
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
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
