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
            a.min(b).max(a.max(b).min(x))
        } else {
            x
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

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
