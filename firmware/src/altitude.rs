//! The altitude cascade: altitude error to a limited climb-rate setpoint, climb-rate error to an
//! acceleration setpoint (PI with anti-windup at thrust saturation), acceleration to collective
//! thrust through the mass, divided by the tilt cosine.

use crate::estimator::G0;
use crate::math::{clamp, sqrt};

/// Share of its static thrust (eq. 5) a rotor keeps when climbing at `climb_m_s` through its
/// disk (momentum theory): the plant's own law, [`aloft_shared::rotor::climb_thrust_factor`], in
/// `f32`; 1 when the disk area is 0 (the inflow model off).
pub use aloft_shared::rotor::climb_thrust_factor as inflow_factor;

/// Gains and limits of the cascade.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AltitudeGains {
    /// Altitude error to climb rate, 1/s.
    pub altitude_p: f32,
    /// Deceleration the climb-rate setpoint is shaped for when nearing the target, m/s^2.
    pub approach_decel_m_s2: f32,
    /// Climb-rate error to acceleration, 1/s.
    pub climb_p: f32,
    /// Integral of climb-rate error to acceleration, 1/s^2.
    pub climb_i: f32,
    /// Largest upward acceleration setpoint, m/s^2.
    pub max_accel_up_m_s2: f32,
    /// Largest downward acceleration setpoint, m/s^2.
    pub max_accel_down_m_s2: f32,
    /// Bound of the integral term, m/s^2.
    pub max_integral_m_s2: f32,
}

impl Default for AltitudeGains {
    fn default() -> Self {
        Self {
            altitude_p: 2.5,
            approach_decel_m_s2: 3.0,
            climb_p: 4.0,
            climb_i: 1.5,
            max_accel_up_m_s2: 6.0,
            max_accel_down_m_s2: 8.0,
            max_integral_m_s2: 0.9 * G0,
        }
    }
}

/// The cascade's output with its terms, so telemetry and tests can see why.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AltitudeOutput {
    /// Climb-rate setpoint, m/s.
    pub climb_setpoint_m_s: f32,
    /// Acceleration setpoint, m/s^2.
    pub accel_setpoint_m_s2: f32,
    /// Integral term, m/s^2.
    pub integral_m_s2: f32,
    /// Collective thrust demanded, N.
    pub thrust_n: f32,
}

/// What the outer loop tracks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VerticalTarget {
    /// An altitude, m (same datum as the estimate).
    Altitude(f32),
    /// A climb rate, m/s (negative descends).
    ClimbRate(f32),
}

/// The altitude controller's state (the integrator).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AltitudeController {
    /// Gains and limits.
    pub gains: AltitudeGains,
    integral_m_s2: f32,
}

/// Limits of the collective thrust available now, N, and the share of it the rotors keep at
/// the present climb rate (induced inflow; 1 at rest).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustLimits {
    /// Least thrust (idle), N.
    pub min_n: f32,
    /// Most thrust, N.
    pub max_n: f32,
    /// Thrust kept per unit of static thrust at the present climb rate.
    pub inflow_factor: f32,
}

impl AltitudeController {
    /// A controller with gains.
    pub fn new(gains: AltitudeGains) -> Self {
        Self {
            gains,
            integral_m_s2: 0.0,
        }
    }

    /// Clears the integrator (on arming).
    pub fn reset(&mut self) {
        self.integral_m_s2 = 0.0;
    }

    /// The integrator: the model error the loop has learnt, m/s^2.
    pub fn integral_m_s2(&self) -> f32 {
        self.integral_m_s2
    }

    /// Sets the integrator to a measured model error, m/s^2, within its bound.
    pub fn seat_integral(&mut self, integral_m_s2: f32) {
        let b = self.gains.max_integral_m_s2;
        self.integral_m_s2 = clamp(integral_m_s2, -b, b);
    }

    /// The climb-rate setpoint for an altitude error: proportional near the target, shaped so
    /// that braking at `approach_decel` stops at it, limited to the climb and descent rates.
    pub fn climb_setpoint(&self, error_m: f32, max_climb: f32, max_descent: f32) -> f32 {
        let g = &self.gains;
        let linear = g.altitude_p * error_m.abs();
        let braking = sqrt(2.0 * g.approach_decel_m_s2 * error_m.abs());
        let v = if linear < braking { linear } else { braking };
        if error_m >= 0.0 {
            clamp(v, 0.0, max_climb)
        } else {
            -clamp(v, 0.0, max_descent)
        }
    }

    /// `d v_sp / d e` of [`Self::climb_setpoint`] at error `e` and setpoint `v_sp`: the proportional
    /// gain near the target, `a / v_sp` on the braking curve, 0 where the rate limit holds.
    fn setpoint_slope(&self, e: f32, v_sp: f32, max_climb: f32, max_descent: f32) -> f32 {
        let g = &self.gains;
        let limit = if e >= 0.0 { max_climb } else { max_descent };
        let v = v_sp.abs();
        if v >= limit || v == 0.0 || !v.is_finite() {
            return 0.0;
        }
        if g.altitude_p * e.abs() <= sqrt(2.0 * g.approach_decel_m_s2 * e.abs()) {
            g.altitude_p
        } else {
            g.approach_decel_m_s2 / v
        }
    }

    /// One step: thrust for the target given the estimate, the mass and the tilt.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        target: VerticalTarget,
        altitude_m: f32,
        climb_rate_m_s: f32,
        max_climb: f32,
        max_descent: f32,
        mass_kg: f32,
        tilt_cosine: f32,
        limits: ThrustLimits,
        dt_s: f32,
    ) -> AltitudeOutput {
        let g = self.gains;
        // Along the shaped approach the setpoint changes as the altitude does; its rate of
        // change is fed forward so that the integrator does not wind up while braking.
        let (v_sp, a_ff) = match target {
            VerticalTarget::Altitude(h) => {
                let e = h - altitude_m;
                let v_sp = self.climb_setpoint(e, max_climb, max_descent);
                let slope = self.setpoint_slope(e, v_sp, max_climb, max_descent);
                let a_ff = clamp(
                    -slope * climb_rate_m_s,
                    -g.approach_decel_m_s2,
                    g.approach_decel_m_s2,
                );
                (v_sp, a_ff)
            }
            VerticalTarget::ClimbRate(v) => (clamp(v, -max_descent, max_climb), 0.0),
        };
        let err = v_sp - climb_rate_m_s;
        let tilt = clamp(tilt_cosine, 0.5, 1.0);
        // The static thrust (eq. 5, what the limits and the mixer speak) that gives the wanted
        // thrust through the inflow.
        let inflow = clamp(limits.inflow_factor, 0.05, 2.0);
        let thrust_for = |a: f32| mass_kg * (G0 + a) / (tilt * inflow);
        // The acceleration limits shape the manoeuvre (the proportional and feedforward terms);
        // the integral is outside them: it carries the error of the mass and thrust model (a
        // payload told 100 % wrong, a dropped payload), which may need up to a g either way.
        let shaped = g.climb_p * err + a_ff;
        let pd = clamp(shaped, -g.max_accel_down_m_s2, g.max_accel_up_m_s2);
        let a_sp = pd + self.integral_m_s2;
        let raw = thrust_for(a_sp);
        let thrust = clamp(raw, limits.min_n, limits.max_n);
        // Anti-windup: integrate only when the output is not pinned in the error's direction.
        let pinned_up = (raw >= limits.max_n || shaped > g.max_accel_up_m_s2) && err > 0.0;
        let pinned_down = (raw <= limits.min_n || shaped < -g.max_accel_down_m_s2) && err < 0.0;
        if !(pinned_up || pinned_down) {
            self.integral_m_s2 = clamp(
                self.integral_m_s2 + g.climb_i * err * dt_s,
                -g.max_integral_m_s2,
                g.max_integral_m_s2,
            );
        }
        AltitudeOutput {
            climb_setpoint_m_s: v_sp,
            accel_setpoint_m_s2: a_sp,
            integral_m_s2: self.integral_m_s2,
            thrust_n: thrust,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: ThrustLimits = ThrustLimits {
        min_n: 0.5,
        max_n: 40.0,
        inflow_factor: 1.0,
    };

    #[test]
    fn hover_thrust_at_zero_error() {
        let mut c = AltitudeController::default();
        let out = c.update(
            VerticalTarget::Altitude(10.0),
            10.0,
            0.0,
            4.0,
            2.0,
            1.5,
            1.0,
            LIMITS,
            0.001,
        );
        assert!((out.thrust_n - 1.5 * G0).abs() < 1e-4);
        // Tilted, the collective grows by 1 / cos.
        let out = c.update(
            VerticalTarget::Altitude(10.0),
            10.0,
            0.0,
            4.0,
            2.0,
            1.5,
            0.9,
            LIMITS,
            0.001,
        );
        assert!((out.thrust_n - 1.5 * G0 / 0.9).abs() < 1e-3);
    }

    #[test]
    fn inflow_factor_agrees_with_the_plant() {
        for (t, rho, a, v) in [
            (2.3, 1.225, 0.05, 0.0),
            (2.3, 1.225, 0.05, 4.0),
            (5.0, 0.4, 0.1, -2.0),
            (1.0, 1.0, 0.02, -50.0),
        ] {
            let want = aloft_shared::rotor::climb_thrust_factor(t, rho, a, v);
            let got = inflow_factor(t as f32, rho as f32, a as f32, v as f32);
            assert!(
                (f64::from(got) - want).abs() < 1e-5,
                "{t} {rho} {a} {v}: {got} vs {want}"
            );
        }
        assert_eq!(inflow_factor(2.3, 1.225, 0.0, 4.0), 1.0);
        assert_eq!(inflow_factor(f32::NAN, 1.225, 0.05, 4.0), 1.0);
        assert!(inflow_factor(2.3, 1.225, 0.05, f32::NAN).is_finite());
    }

    #[test]
    fn climb_setpoint_is_limited_and_signed() {
        let c = AltitudeController::default();
        assert_eq!(c.climb_setpoint(100.0, 4.0, 2.0), 4.0);
        assert_eq!(c.climb_setpoint(-100.0, 4.0, 2.0), -2.0);
        assert_eq!(c.climb_setpoint(0.0, 4.0, 2.0), 0.0);
        assert!(c.climb_setpoint(0.01, 4.0, 2.0) > 0.0);
    }

    #[test]
    fn integrator_does_not_wind_up_at_saturation() {
        let mut c = AltitudeController::default();
        let tight = ThrustLimits {
            min_n: 0.5,
            max_n: 15.0,
            inflow_factor: 1.0,
        };
        for _ in 0..10_000 {
            let out = c.update(
                VerticalTarget::ClimbRate(4.0),
                0.0,
                0.0,
                4.0,
                2.0,
                1.5,
                1.0,
                tight,
                0.001,
            );
            assert_eq!(out.thrust_n, 15.0);
        }
        assert_eq!(c.integral_m_s2, 0.0);
    }

    #[test]
    fn nan_inputs_give_bounded_thrust() {
        let mut c = AltitudeController::default();
        let out = c.update(
            VerticalTarget::Altitude(f32::NAN),
            f32::NAN,
            f32::NAN,
            4.0,
            2.0,
            1.5,
            f32::NAN,
            LIMITS,
            0.001,
        );
        assert!(out.thrust_n >= LIMITS.min_n && out.thrust_n <= LIMITS.max_n);
    }
}
