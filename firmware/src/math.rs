//! The few `f32` functions the controller needs, in plain `f32` arithmetic and `libm` called by
//! name (bit-identical on the host and on the Cortex-M4F, so both links give the same frames).

use aloft_shared::real::Real;
pub use aloft_shared::real::{clamp, sqrt_or_zero as sqrt};

/// The larger and the smaller of two `f32`s by comparison (`Real::max`, `Real::min`), in
/// place of `f32::max` and `f32::min`: the Cortex-M4F's FPU has no `VMAXNM` (that came with
/// ARMv8), so those are calls of `fmaxf` and `fminf`, about 400 instructions of the board's
/// control step (`BENCHMARKS.md`). The same values, NaN handled as they do (a NaN operand gives
/// the other); of a +0 and a -0 the receiver. `clippy.toml` keeps the `f32` methods out.
pub trait Bounds {
    /// The larger of `self` and `lo` (`f32::max`).
    fn at_least(self, lo: f32) -> f32;
    /// The smaller of `self` and `hi` (`f32::min`).
    fn at_most(self, hi: f32) -> f32;
}

impl Bounds for f32 {
    #[inline]
    fn at_least(self, lo: f32) -> f32 {
        Real::max(self, lo)
    }
    #[inline]
    fn at_most(self, hi: f32) -> f32 {
        Real::min(self, hi)
    }
}

/// Sine, rad: [`sin_cos`]'s.
pub fn sin(x: f32) -> f32 {
    sin_cos(x).0
}

/// Cosine, rad: [`sin_cos`]'s.
pub fn cos(x: f32) -> f32 {
    sin_cos(x).1
}

/// The Taylor series of sine and cosine on `|r| <= pi / 4`.
#[inline(always)]
fn series(r: f32) -> (f32, f32) {
    let r2 = r * r;
    let s =
        r * (1.0 + r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 / 362_880.0))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40_320.0 - r2 / 3_628_800.0))));
    (s, c)
}

/// `pi / 2` in three parts (Cody and Waite): the first two have trailing zero bits, so `n`
/// times them is exact for `|n|` up to 2^11 and the reduction keeps the argument's precision.
const PIO2: [f32; 3] = [1.570_312_5, 4.837_513e-4, 7.549_79e-8];

/// Sine and cosine of `x`, rad, to about one unit in the last place over the angles the
/// controller meets. `libm`'s `sinf` and `cosf` carry a Payne-Hanek reduction for arguments
/// beyond 2^20 (4.3 KiB of flash with their 3.3 KiB, more than the board had left); here the
/// argument is reduced by whole turns first (past 2,048 rad) and then by quarter turns in
/// three parts, and the polynomials are the Taylor series to `x^9` and `x^10`, whose error
/// on a quarter turn's half (2e-9) is below an `f32`'s rounding. NaN and infinities give NaN.
pub fn sin_cos(x: f32) -> (f32, f32) {
    // The attitude's angles are mostly tiny: below 2^-12 the series rounds to `x` and 1.
    if x.abs() < 2.441_406_3e-4 {
        return (x, 1.0);
    }
    if x.abs() <= core::f32::consts::FRAC_PI_4 {
        return series(x);
    }
    // Past a few thousand radians (an estimate integrating a spin) whole turns come off first,
    // a few at a time: each pass leaves at most the last pass's rounding, so six take even
    // `f32::MAX` below 2,048 (`fmodf` would do it exactly, but `libm`'s carries an integer
    // remainder, and with it a panic path, into the firmware).
    let mut x = x;
    let tau = 2.0 * core::f32::consts::PI;
    for _ in 0..6 {
        if x.abs() <= 2048.0 || x.is_nan() {
            break;
        }
        x -= libm::truncf(x / tau) * tau;
    }
    if x.is_nan() || x.abs() > 2048.0 {
        return (f32::NAN, f32::NAN);
    }
    let n = libm::roundf(x * core::f32::consts::FRAC_2_PI);
    let (s, c) = series(((x - n * PIO2[0]) - n * PIO2[1]) - n * PIO2[2]);
    // The quadrant: n mod 4 (an `as` cast saturates; NaN gives 0, and NaN through `s`, `c`).
    match (n as i32) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// The median of the last three finite samples: a sample alone off its neighbours (a spike)
/// never passes, a change that stays passes one sample late.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Median3 {
    older: f32,
    newer: f32,
}

impl Default for Median3 {
    fn default() -> Self {
        Self {
            older: f32::NAN,
            newer: f32::NAN,
        }
    }
}

impl Median3 {
    /// The change between the last two samples taken (`NaN` while only one is known).
    pub fn last_change(&self) -> f32 {
        self.newer - self.older
    }

    /// Takes `x` and returns the median of it and the two samples before it; while fewer
    /// than three are known, `x` itself. A sample that is not finite starts again (and is
    /// returned as it is).
    pub fn push(&mut self, x: f32) -> f32 {
        let (a, b) = (self.older, self.newer);
        self.older = b;
        self.newer = x;
        if !x.is_finite() {
            self.older = f32::NAN;
        }
        if a.is_finite() && b.is_finite() && x.is_finite() {
            a.at_most(b).at_least(a.at_least(b).at_most(x))
        } else {
            x
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Against `f64` sine and cosine: within 2.5e-7 over a turn (where the controller's
    /// angles are) and 1e-6 out to 2,048 rad; past that, whole turns are taken off in `f32`,
    /// which costs the argument's own rounding (about 1e-7 of it); NaN and infinities give NaN.
    #[test]
    fn sin_cos_agrees_with_f64_and_is_total() {
        let check = |x: f32, tol: f64| {
            let (s, c) = sin_cos(x);
            let (es, ec) = (f64::from(x).sin(), f64::from(x).cos());
            assert!(
                (f64::from(s) - es).abs() <= tol,
                "sin({x}) = {s}, want {es}"
            );
            assert!(
                (f64::from(c) - ec).abs() <= tol,
                "cos({x}) = {c}, want {ec}"
            );
        };
        for i in -20_000..=20_000 {
            check(i as f32 * 1e-4 * core::f32::consts::PI, 2.5e-7);
        }
        for x in [0.0, -0.0, 1e-30, core::f32::consts::FRAC_PI_4, 1e3, -2047.9] {
            check(x, 1e-6);
        }
        for x in [3000.0f32, -1e6, 3.3e20, f32::MAX] {
            let (s, c) = sin_cos(x);
            assert!(s.abs() <= 1.0 && c.abs() <= 1.0, "{x}: {s}, {c}");
        }
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "{x}: {s}, {c}");
        }
    }

    proptest! {
        #[test]
        fn sin_cos_is_accurate_on_any_angle_a_flight_meets(x in -2048.0f32..2048.0) {
            let (s, c) = sin_cos(x);
            prop_assert!((f64::from(s) - f64::from(x).sin()).abs() <= 1e-6);
            prop_assert!((f64::from(c) - f64::from(x).cos()).abs() <= 1e-6);
            prop_assert!((s * s + c * c - 1.0).abs() <= 1e-6);
        }

        /// The shortcut for tiny angles is the series' own rounding: `x` and 1 exactly.
        #[test]
        fn tiny_angles_take_the_series_bits(x in -2.441_406e-4f32..2.441_406e-4) {
            let (s, c) = series(x);
            prop_assert_eq!((s.to_bits(), c.to_bits()), (x.to_bits(), 1.0f32.to_bits()));
        }
    }

    #[test]
    fn a_spike_never_passes_and_a_step_passes_one_sample_late() {
        let mut m = Median3::default();
        let out: [f32; 8] =
            core::array::from_fn(|i| m.push([1.0, 1.0, 1.0, 9.0, 1.0, 1.0, 5.0, 5.0][i]));
        assert_eq!(out, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 5.0]);
        assert_eq!(m.last_change(), 0.0);
        m.push(2.0);
        assert_eq!(m.last_change(), -3.0);
        // A sample that is not finite starts again.
        assert!(m.push(f32::NAN).is_nan());
        assert_eq!(m.push(3.0), 3.0);
        assert_eq!(m.push(7.0), 7.0);
        assert_eq!(m.push(4.0), 4.0);
    }

    proptest! {
        /// The output is always one of the last three inputs, lies between their least and
        /// greatest finite value, and equals the true median once three finite ones are known.
        #[test]
        fn is_the_median_of_the_last_three(xs in prop::collection::vec(
            prop_oneof![-1e6f32..1e6, Just(f32::NAN), Just(f32::INFINITY)], 1..40)) {
            let mut m = Median3::default();
            for (i, &x) in xs.iter().enumerate() {
                let y = m.push(x);
                let window = &xs[i.saturating_sub(2)..=i];
                if window.len() == 3 && window.iter().all(|v| v.is_finite()) {
                    let mut w = [window[0], window[1], window[2]];
                    w.sort_by(f32::total_cmp);
                    prop_assert_eq!(y, w[1]);
                } else {
                    prop_assert!(y.to_bits() == x.to_bits());
                }
            }
        }
    }
}
