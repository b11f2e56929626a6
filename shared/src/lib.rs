//! Types and physics shared by the aloft firmware and the host simulator.
//!
//! Everything here is `no_std` and allocation-free, so the same code runs in the flight controller
//! (Cortex-M4F) and in the host plant. It is free of `unsafe` but for one instruction: the
//! Cortex-M4F's square root (`real::vsqrt`), which gives `libm`'s bits at a fiftieth of the cost. Heights are geometric metres above mean sea
//! level unless a name says otherwise (`_agl`, `_gp` for geopotential).
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod airframe;
pub mod atmosphere;
pub mod ceiling;
pub mod dynamics;
pub mod protocol;
pub mod real;
pub mod rotor;
pub mod stuffing;

use real::Real;

/// Standard gravity, m/s^2 (ICAO / ISO 80000).
pub const G0_M_S2: f64 = 9.806_65;

/// Radius of the Earth used for geopotential heights in the ISA, m (ICAO Doc 7488).
pub const EARTH_RADIUS_M: f64 = 6_356_766.0;

/// Gravity at a geometric altitude above mean sea level (inverse-square law), m/s^2, in either
/// precision (the firmware's and the plant's one law).
#[inline]
pub fn gravity<R: Real>(altitude_msl_m: R) -> R {
    let r = R::of(EARTH_RADIUS_M);
    let k = r / (r + altitude_msl_m);
    R::of(G0_M_S2) * k * k
}

/// [`gravity`] in `f64`, m/s^2.
pub fn gravity_m_s2(altitude_msl_m: f64) -> f64 {
    gravity(altitude_msl_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_falls_with_inverse_square() {
        assert_eq!(gravity_m_s2(0.0), G0_M_S2);
        // 10 km up: (6356.766 / 6366.766)^2 = 0.996862
        let g = gravity_m_s2(10_000.0);
        assert!((g / G0_M_S2 - 0.996_862).abs() < 1e-6, "{g}");
    }
}
