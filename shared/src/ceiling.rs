//! The static ceiling solver: how high the machine can climb at a control voltage.
//!
//! The absolute ceiling is where the steady thrust of the four rotors (eq. 5 with the motor's
//! steady speed) equals the weight; the service ceiling is where thrust/weight equals a margin
//! (1.15 by default). Thrust falls with density and weight falls (slightly) with gravity, so
//! both are found by bisection on `T(h) - k m g(h)` between the field and the model's top.

use serde::{Deserialize, Serialize};

use crate::airframe::Airframe;
use crate::atmosphere::{DensityProfile, MAX_ALTITUDE_M};
use crate::gravity_m_s2;
use crate::real::Real;

/// Default thrust/weight margin that defines the service ceiling.
pub const DEFAULT_SERVICE_MARGIN: f64 = 1.15;

/// A height the machine can reach, in either precision (`f64` on the host, `f32` on board).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Limit<R = f64> {
    /// At this geometric altitude above mean sea level, m.
    Msl(R),
    /// Above the top of the atmosphere model ([`MAX_ALTITUDE_M`]), or never for a density that
    /// does not fall with altitude.
    AboveModelTop,
}

impl<R: Real> Limit<R> {
    /// The altitude, if it is within the model.
    pub fn msl_m(&self) -> Option<R> {
        match self {
            Self::Msl(h) => Some(*h),
            Self::AboveModelTop => None,
        }
    }

    /// The altitude, or the model's top ([`MAX_ALTITUDE_M`]) for a limit above it, m.
    pub fn msl_or_top_m(&self) -> R {
        match self {
            Self::Msl(h) => *h,
            Self::AboveModelTop => R::of(MAX_ALTITUDE_M),
        }
    }
}

/// The answer of the solver, in either precision: the host's static solver and the onboard
/// estimator give the same type, decided by the same rule ([`Ceiling::decide`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Ceiling<R = f64> {
    /// Thrust does not exceed the weight at the field: the machine cannot take off.
    CannotLift {
        /// Thrust/weight at the field.
        thrust_to_weight: R,
    },
    /// The machine climbs until the absolute ceiling.
    Reached {
        /// Where thrust equals weight.
        absolute: Limit<R>,
        /// Where thrust/weight equals the margin; `None` when even the field is below the margin.
        service: Option<Limit<R>>,
        /// Thrust/weight at the field.
        thrust_to_weight: R,
    },
}

impl<R: Real> Ceiling<R> {
    /// The rule both solvers follow, given full thrust over weight at the field and where full
    /// thrust over weight falls to a margin (`crossing`, asked only for margins the field
    /// exceeds): no lift when thrust/weight at the field is at most 1 (or NaN: reported as 0);
    /// a service ceiling only when the field exceeds `service_margin`.
    pub fn decide(
        thrust_to_weight: R,
        service_margin: R,
        mut crossing: impl FnMut(R) -> Limit<R>,
    ) -> Self {
        if thrust_to_weight.is_nan() || thrust_to_weight <= R::ONE {
            return Self::CannotLift {
                thrust_to_weight: if thrust_to_weight.is_finite() {
                    thrust_to_weight
                } else {
                    R::ZERO
                },
            };
        }
        let service = if thrust_to_weight > service_margin {
            Some(crossing(service_margin))
        } else {
            None
        };
        Self::Reached {
            absolute: crossing(R::ONE),
            service,
            thrust_to_weight,
        }
    }

    /// Whether the machine can take off.
    pub fn can_lift(&self) -> bool {
        matches!(self, Self::Reached { .. })
    }

    /// The absolute ceiling, if it can lift.
    pub fn absolute(&self) -> Option<Limit<R>> {
        match self {
            Self::CannotLift { .. } => None,
            Self::Reached { absolute, .. } => Some(*absolute),
        }
    }

    /// The service ceiling, if there is one.
    pub fn service(&self) -> Option<Limit<R>> {
        match self {
            Self::CannotLift { .. } => None,
            Self::Reached { service, .. } => *service,
        }
    }

    /// Thrust/weight at the field.
    pub fn thrust_to_weight(&self) -> R {
        match self {
            Self::CannotLift { thrust_to_weight }
            | Self::Reached {
                thrust_to_weight, ..
            } => *thrust_to_weight,
        }
    }
}

/// Where a thrust excess over the weight (thrust less a margin times the weight, N, as a
/// function of altitude; positive at `from_m`, falling with height) crosses zero between
/// `from_m` and the model's top, by bisection; [`Limit::AboveModelTop`] when it is still
/// positive at the top. The one solver of both sides: the host's on the exact density and
/// thrust laws in `f64`, the onboard estimator's on its atmosphere table and thrust model in
/// `f32`. It halves until the bracket is two adjacent numbers of the precision (at most 64
/// times: 20.5 km reach far below a micrometre in `f64`, the last millimetre in `f32`), and is
/// total: a NaN excess counts as not positive.
pub fn crossing<R: Real>(from_m: R, mut excess: impl FnMut(R) -> R) -> Limit<R> {
    let top = R::of(MAX_ALTITUDE_M);
    if excess(top) > R::ZERO {
        return Limit::AboveModelTop;
    }
    let (mut lo, mut hi) = (from_m, top);
    for _ in 0..64 {
        let mid = R::HALF * (lo + hi);
        // Adjacent: the bisection has converged (and `lo` only ever held a positive excess,
        // `hi` a non-positive one, so another pass would change neither).
        if mid == lo || mid == hi {
            break;
        }
        if excess(mid) > R::ZERO {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Limit::Msl(R::HALF * (lo + hi))
}

/// One question to the solver.
#[derive(Clone, Copy, Debug)]
pub struct CeilingQuery<'a> {
    /// The machine.
    pub airframe: &'a Airframe,
    /// Mass including payload, kg.
    pub mass_kg: f64,
    /// Control voltage held on all four motors, V.
    pub control_voltage_v: f64,
    /// Field elevation above mean sea level, m.
    pub field_elevation_m: f64,
    /// Density against altitude.
    pub density: &'a DensityProfile,
    /// Thrust/weight that defines the service ceiling (> 1).
    pub service_margin: f64,
}

impl CeilingQuery<'_> {
    /// Thrust minus `margin` times the weight at an altitude, N.
    fn excess_n(&self, altitude_m: f64, margin: f64) -> f64 {
        let rho = self.density.density_kg_m3(altitude_m);
        self.airframe.steady_thrust_n(rho, self.control_voltage_v)
            - margin * self.mass_kg * gravity_m_s2(altitude_m)
    }

    /// Where the excess for `margin` crosses zero above the field (it is positive at the field).
    fn crossing(&self, margin: f64) -> Limit {
        crossing(self.field_elevation_m, |h| self.excess_n(h, margin))
    }

    /// Solves for the absolute and service ceilings.
    pub fn solve(&self) -> Ceiling {
        let rho = self.density.density_kg_m3(self.field_elevation_m);
        let weight = self.mass_kg * gravity_m_s2(self.field_elevation_m);
        let thrust_to_weight = self.airframe.steady_thrust_n(rho, self.control_voltage_v) / weight;
        Ceiling::decide(thrust_to_weight, self.service_margin, |m| self.crossing(m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::{F450_3S, PAPER_LAB};
    use crate::atmosphere::{Conditions, DensityModel, Isa};
    use proptest::prelude::*;

    proptest! {
        /// The rule both solvers share: no lift exactly when thrust/weight at the field is at
        /// most 1 or NaN (never reported NaN), a service ceiling exactly when it exceeds the
        /// margin, and the crossing asked only for margins the field exceeds.
        #[test]
        fn the_decision_is_total_and_exact(tw in prop::num::f32::ANY, margin in 1.0f32..3.0) {
            let mut asked = [f32::NAN; 2];
            let mut n = 0;
            let c = Ceiling::decide(tw, margin, |m| {
                asked[n.min(1)] = m;
                n += 1;
                Limit::Msl(m)
            });
            let lifts = tw > 1.0;
            prop_assert_eq!(c.can_lift(), lifts);
            prop_assert!(!c.thrust_to_weight().is_nan());
            prop_assert_eq!(c.service().is_some(), lifts && tw > margin);
            for m in &asked[..n] {
                prop_assert!(*m < tw, "asked for {} at thrust/weight {}", m, tw);
            }
        }
    }

    fn query<'a>(a: &'a Airframe, d: &'a DensityProfile, payload: f64, v: f64) -> CeilingQuery<'a> {
        CeilingQuery {
            airframe: a,
            mass_kg: a.mass_kg + payload,
            control_voltage_v: v,
            field_elevation_m: 0.0,
            density: d,
            service_margin: DEFAULT_SERVICE_MARGIN,
        }
    }

    /// Closed form for the exponential model with constant gravity would be
    /// `h = H ln(T0 / W)`; with inverse-square gravity check the balance itself.
    #[test]
    fn absolute_ceiling_balances_thrust_and_weight() {
        for model in [
            DensityModel::Isa,
            DensityModel::Exponential,
            DensityModel::Linear,
        ] {
            let d = model.profile(Conditions::STANDARD);
            let q = query(&PAPER_LAB, &d, 1.0, 5.0);
            let c = q.solve();
            let h = c
                .absolute()
                .and_then(|l| l.msl_m())
                .expect("reaches a ceiling");
            let t = PAPER_LAB.steady_thrust_n(d.density_kg_m3(h), 5.0);
            let w = q.mass_kg * gravity_m_s2(h);
            assert!((t / w - 1.0).abs() < 1e-9, "{model:?}: {h}");
            let s = c
                .service()
                .and_then(|l| l.msl_m())
                .expect("service ceiling");
            assert!(s < h);
            let t = PAPER_LAB.steady_thrust_n(d.density_kg_m3(s), 5.0);
            assert!((t / (q.mass_kg * gravity_m_s2(s)) - 1.15).abs() < 1e-9);
        }
    }

    #[test]
    fn isa_ceiling_is_the_density_altitude_of_the_required_density() {
        // With gravity held at g0 the ceiling is where rho = W / (T at unit density); the
        // inverse-square gravity moves it up by well under 1 %.
        let d = DensityModel::Isa.profile(Conditions::STANDARD);
        let q = query(&F450_3S, &d, 0.5, 11.1);
        let h = q.solve().absolute().and_then(|l| l.msl_m()).unwrap();
        let rho_req = q.mass_kg * crate::G0_M_S2 / F450_3S.steady_thrust_n(1.0, 11.1);
        let h0 = Isa::standard().altitude_for_density(rho_req);
        assert!(h > h0 && (h - h0) / h0 < 0.01, "{h} vs {h0}");
    }

    #[test]
    fn cannot_lift_is_typed_never_nan() {
        let d = DensityModel::Isa.profile(Conditions::STANDARD);
        let c = query(&PAPER_LAB, &d, 1.0, 1.0).solve();
        assert!(!c.can_lift());
        assert!(c.thrust_to_weight() < 1.0);
        assert_eq!(c.absolute(), None);
        let c = query(&PAPER_LAB, &d, 1.0, f64::NAN).solve();
        assert_eq!(
            c,
            Ceiling::CannotLift {
                thrust_to_weight: 0.0
            }
        );
        let c = query(&PAPER_LAB, &d, 1.0, 0.0).solve();
        assert!(!c.can_lift());
    }

    #[test]
    fn fixed_density_never_tops_out() {
        let d = DensityModel::Fixed.profile(Conditions::STANDARD);
        let c = query(&PAPER_LAB, &d, 0.5, 5.0).solve();
        assert_eq!(c.absolute(), Some(Limit::AboveModelTop));
    }

    #[test]
    fn service_ceiling_absent_when_margin_not_met_at_field() {
        let d = DensityModel::Isa.profile(Conditions::STANDARD);
        // Find a voltage with 1 < T/W < 1.15 at sea level.
        let q = query(&PAPER_LAB, &d, 1.0, 5.0 * (1.07f64 / 1.6).sqrt());
        let c = q.solve();
        assert!(c.can_lift() && c.thrust_to_weight() < 1.15, "{c:?}");
        assert_eq!(c.service(), None);
    }

    #[test]
    fn hot_day_lowers_the_ceiling_and_the_field_does_not_move_it() {
        // Hot day: lower density everywhere, lower ceiling.
        let std = DensityModel::Isa.profile(Conditions::STANDARD);
        let hot = DensityModel::Isa.profile(Conditions::new(101_325.0, 20.0).unwrap());
        let a = query(&F450_3S, &std, 1.0, 11.1).solve().absolute().unwrap();
        let b = query(&F450_3S, &hot, 1.0, 11.1).solve().absolute().unwrap();
        assert!(b.msl_m().unwrap() < a.msl_m().unwrap());
        // The absolute ceiling MSL does not depend on where you take off from.
        let mut q = query(&F450_3S, &std, 1.0, 11.1);
        q.field_elevation_m = 3_000.0;
        let c = q.solve().absolute().unwrap().msl_m().unwrap();
        assert!((c - a.msl_m().unwrap()).abs() < 1e-6);
    }
}
