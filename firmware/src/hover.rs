//! Hover-thrust estimation in the manner of PX4's: a one-state Kalman filter that learns how
//! much modelled thrust the machine needs per unit of specific force, i.e. its effective mass
//! `m = T_model / f_z`. Because the same thrust model turns thrust into motor commands, the
//! estimate absorbs errors in the configured payload, the thrust gain and the battery, so the
//! controller's feedforward and the thrust-to-weight behind the ceiling are measured, not assumed.
//!
//! The state is `theta = 1 / m` and the measurement is linear in it: `f_z = T_model theta`.
//! Samples are used only in steady, slow flight (drag and inflow would bias them), and innovations
//! beyond the gate are refused; a long run of refusals (a dropped payload) re-opens the filter.

use crate::math::sqrt;

/// Tuning of the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoverTuning {
    /// Measurement noise of the vertical specific force, m/s^2.
    pub accel_noise_m_s2: f32,
    /// Relative random walk of `theta` per root second (lets a changing mass be followed).
    pub walk_per_sqrt_s: f32,
    /// Initial relative uncertainty of `theta` (0.5: the payload may be 50 % off).
    pub initial_uncertainty: f32,
    /// Gate on the innovation, in standard deviations.
    pub gate_sigma: f32,
    /// Refused time after which the filter re-opens to its initial uncertainty, s.
    pub reopen_after_s: f32,
}

impl Default for HoverTuning {
    fn default() -> Self {
        Self {
            accel_noise_m_s2: 0.3,
            walk_per_sqrt_s: 0.002,
            initial_uncertainty: 0.6,
            gate_sigma: 4.0,
            reopen_after_s: 0.3,
        }
    }
}

/// The estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoverThrustEstimator {
    theta: f32,
    p: f32,
    tuning: HoverTuning,
    refused_s: f32,
    used_s: f32,
}

impl HoverThrustEstimator {
    /// Starts from the configured mass.
    pub fn new(configured_mass_kg: f32, tuning: HoverTuning) -> Self {
        let mut e = Self {
            theta: 1.0,
            p: 0.0,
            tuning,
            refused_s: 0.0,
            used_s: 0.0,
        };
        e.reset(configured_mass_kg);
        e
    }

    /// Forgets what was learnt and starts again from a mass.
    pub fn reset(&mut self, configured_mass_kg: f32) {
        let m = if configured_mass_kg > 1e-3 {
            configured_mass_kg
        } else {
            1.0
        };
        self.theta = 1.0 / m;
        let s = self.tuning.initial_uncertainty * self.theta;
        self.p = s * s;
        self.refused_s = 0.0;
        self.used_s = 0.0;
    }

    /// One sample: `thrust_model_n` is the collective the motors are making by the thrust model
    /// (after the motors' lag), `specific_force_z` the accelerometer's body-z reading.
    pub fn update(&mut self, thrust_model_n: f32, specific_force_z: f32, dt_s: f32) {
        if dt_s <= 0.0
            || thrust_model_n.is_nan()
            || thrust_model_n <= 0.0
            || !specific_force_z.is_finite()
        {
            return;
        }
        let walk = self.tuning.walk_per_sqrt_s * self.theta;
        self.p += walk * walk * dt_s;
        let t = thrust_model_n;
        let r = self.tuning.accel_noise_m_s2 * self.tuning.accel_noise_m_s2;
        let y = specific_force_z - t * self.theta;
        let s = t * t * self.p + r;
        if y * y > self.tuning.gate_sigma * self.tuning.gate_sigma * s {
            self.refused_s += dt_s;
            if self.refused_s > self.tuning.reopen_after_s {
                let sd = self.tuning.initial_uncertainty * self.theta;
                self.p = sd * sd;
                self.refused_s = 0.0;
                self.used_s = 0.0;
            }
            return;
        }
        self.refused_s = 0.0;
        self.used_s += dt_s;
        let k = self.p * t / s;
        self.theta += k * y;
        self.p -= k * t * self.p;
        if self.theta < 1e-3 {
            self.theta = 1e-3;
        }
    }

    /// Effective mass, kg: thrust by the model per unit specific force.
    pub fn mass_kg(&self) -> f32 {
        1.0 / self.theta
    }

    /// Relative standard deviation of the estimate.
    pub fn relative_uncertainty(&self) -> f32 {
        sqrt(self.p) / self.theta
    }

    /// Time of accepted samples since the last (re)start, s.
    pub fn learnt_s(&self) -> f32 {
        self.used_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_a_mass_fifty_percent_off_within_a_second() {
        let true_mass = 1.5f32;
        let mut e = HoverThrustEstimator::new(1.0, HoverTuning::default());
        let mut x = 1u32;
        for _ in 0..1000 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (x >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
            let thrust = true_mass * 9.81;
            e.update(thrust, thrust / true_mass + 0.2 * noise, 0.001);
        }
        assert!(
            (e.mass_kg() - true_mass).abs() / true_mass < 0.01,
            "{}",
            e.mass_kg()
        );
        assert!(e.relative_uncertainty() < 0.01);
    }

    #[test]
    fn follows_a_dropped_payload() {
        let mut e = HoverThrustEstimator::new(2.0, HoverTuning::default());
        for _ in 0..2000 {
            e.update(2.0 * 9.81, 9.81, 0.001);
        }
        assert!((e.mass_kg() - 2.0).abs() < 0.01);
        // Half the mass gone: the same thrust now gives twice the specific force, at first.
        for _ in 0..2000 {
            e.update(1.0 * 9.81, 9.81, 0.001);
        }
        assert!((e.mass_kg() - 1.0).abs() < 0.02, "{}", e.mass_kg());
    }

    #[test]
    fn ignores_nonsense() {
        let mut e = HoverThrustEstimator::new(1.0, HoverTuning::default());
        e.update(f32::NAN, 9.81, 0.001);
        e.update(10.0, f32::INFINITY, 0.001);
        e.update(-1.0, 9.81, 0.001);
        assert_eq!(e.mass_kg(), 1.0);
    }
}
