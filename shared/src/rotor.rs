//! Rotor thrust and torque with air density (eq. 5) and the motor's first-order speed response.

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

/// A fixed-pitch rotor in the blade-element/momentum form of eq. (5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rotor {
    /// Blade radius `R`, m.
    pub radius_m: f64,
    /// Thrust coefficient `C_T` of `T = rho C_T A (omega R)^2`.
    pub thrust_coefficient: f64,
    /// Torque coefficient `C_Q` of `Q = rho C_Q A (omega R)^2 R`.
    pub torque_coefficient: f64,
}

impl Rotor {
    /// Disk area `A = pi R^2`, m^2.
    pub fn disk_area_m2(&self) -> f64 {
        PI * self.radius_m * self.radius_m
    }

    /// Thrust at a rotor speed, N: `T = rho C_T A (omega R)^2`, eq. (5).
    pub fn thrust_n(&self, density_kg_m3: f64, speed_rad_s: f64) -> f64 {
        let tip = speed_rad_s * self.radius_m;
        density_kg_m3 * self.thrust_coefficient * self.disk_area_m2() * tip * tip
    }

    /// Reaction torque on the body at a rotor speed, N m: `Q = rho C_Q A (omega R)^2 R`.
    pub fn torque_nm(&self, density_kg_m3: f64, speed_rad_s: f64) -> f64 {
        let tip = speed_rad_s * self.radius_m;
        density_kg_m3 * self.torque_coefficient * self.disk_area_m2() * tip * tip * self.radius_m
    }

    /// Torque per unit thrust, m: `Q / T = R C_Q / C_T` (the yaw arm of the mixer).
    pub fn torque_per_thrust_m(&self) -> f64 {
        self.radius_m * self.torque_coefficient / self.thrust_coefficient
    }

    /// The rotor speed that gives a thrust (inverse of eq. (5)), rad/s; zero for no thrust.
    pub fn speed_for_thrust(&self, density_kg_m3: f64, thrust_n: f64) -> f64 {
        let k = density_kg_m3 * self.thrust_coefficient * self.disk_area_m2();
        if thrust_n <= 0.0 || k <= 0.0 {
            return 0.0;
        }
        libm::sqrt(thrust_n / k) / self.radius_m
    }
}

/// Thrust lost to the induced inflow in axial climb (momentum theory), as a factor on the
/// static thrust of eq. (5).
///
/// A rotor whose induced power `T v_i` is held while the air comes through it at `v_c` (climb,
/// positive) keeps `T (v_c / 2 + sqrt((v_c / 2)^2 + v_h^2)) = T_0 v_h`, with the hover induced
/// velocity `v_h = sqrt(T_0 / (2 rho A))`. The factor is therefore
/// `v_h / (v_c / 2 + sqrt((v_c / 2)^2 + v_h^2))`: 1 at rest, falling as the climb rate grows.
/// Descent is limited to the factor at `v_c = -v_h` (about 1.6): momentum theory does not hold
/// in the vortex-ring state beyond. Eq. (5) of the paper is the `v_c = 0` case.
pub fn climb_thrust_factor(
    static_thrust_n: f64,
    density_kg_m3: f64,
    disk_area_m2: f64,
    climb_m_s: f64,
) -> f64 {
    if static_thrust_n <= 0.0 || density_kg_m3 <= 0.0 || disk_area_m2 <= 0.0 {
        return 1.0;
    }
    let v_h = libm::sqrt(static_thrust_n / (2.0 * density_kg_m3 * disk_area_m2));
    let half = 0.5 * climb_m_s.max(-v_h);
    v_h / (half + libm::sqrt(half * half + v_h * v_h))
}

/// A motor and its driver: the steady speed is proportional to the applied control voltage and
/// the speed follows it with a first-order lag.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// Steady rotor speed per volt of control voltage, rad/s/V.
    pub speed_per_volt: f64,
    /// Time constant of the speed response, s.
    pub time_constant_s: f64,
    /// Highest control voltage the driver accepts, V (commands above are clipped).
    pub max_voltage_v: f64,
}

impl Motor {
    /// Steady speed for a control voltage (clipped to `0..=max_voltage_v`), rad/s.
    pub fn steady_speed_rad_s(&self, voltage_v: f64) -> f64 {
        self.speed_per_volt * voltage_v.max(0.0).min(self.max_voltage_v)
    }

    /// Rate of change of the speed under a control voltage, rad/s^2 (the first-order lag).
    pub fn acceleration_rad_s2(&self, speed_rad_s: f64, voltage_v: f64) -> f64 {
        (self.steady_speed_rad_s(voltage_v) - speed_rad_s) / self.time_constant_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn climb_costs_thrust_by_momentum_theory() {
        let (t0, rho, area) = (5.0, 1.225, 0.05);
        assert_eq!(climb_thrust_factor(t0, rho, area, 0.0), 1.0);
        let v_h = (t0 / (2.0 * rho * area)).sqrt();
        // At v_c = 2 v_h the factor is v_h / (v_h + sqrt(2) v_h) = 1 / (1 + sqrt 2).
        let f = climb_thrust_factor(t0, rho, area, 2.0 * v_h);
        assert!((f - 1.0 / (1.0 + 2f64.sqrt())).abs() < 1e-12);
        // Held induced power: T (v_c/2 + sqrt((v_c/2)^2 + v_i^2 ...)) with T = f T0.
        for vc in [0.5, 3.0, 10.0] {
            let f = climb_thrust_factor(t0, rho, area, vc);
            assert!(f < 1.0 && f > 0.0);
            let t = f * t0;
            let half = vc / 2.0;
            assert!((t * (half + (half * half + v_h * v_h).sqrt()) - t0 * v_h).abs() < 1e-9);
        }
        assert!(climb_thrust_factor(t0, rho, area, -1.0) > 1.0);
        let floor = climb_thrust_factor(t0, rho, area, -v_h);
        assert_eq!(climb_thrust_factor(t0, rho, area, -100.0), floor);
        assert_eq!(climb_thrust_factor(0.0, rho, area, 3.0), 1.0);
    }

    const ROTOR: Rotor = Rotor {
        radius_m: 0.127,
        thrust_coefficient: 0.0142,
        torque_coefficient: 0.00186,
    };

    #[test]
    fn thrust_is_eq5() {
        // By hand: 1.225 * 0.0142 * pi * 0.127^2 * (700 * 0.127)^2
        let a = PI * 0.127 * 0.127;
        let expected = 1.225 * 0.0142 * a * (700.0f64 * 0.127).powi(2);
        assert!((ROTOR.thrust_n(1.225, 700.0) - expected).abs() < 1e-12);
        // Linear in density, quadratic in speed.
        let t = ROTOR.thrust_n(1.0, 500.0);
        assert!((ROTOR.thrust_n(0.5, 500.0) - 0.5 * t).abs() < 1e-12);
        assert!((ROTOR.thrust_n(1.0, 1000.0) - 4.0 * t).abs() < 1e-9);
    }

    #[test]
    fn speed_for_thrust_inverts_thrust() {
        let w = ROTOR.speed_for_thrust(1.1, 7.5);
        assert!((ROTOR.thrust_n(1.1, w) - 7.5).abs() < 1e-9);
        assert_eq!(ROTOR.speed_for_thrust(1.1, -1.0), 0.0);
        assert_eq!(ROTOR.speed_for_thrust(0.0, 1.0), 0.0);
    }

    #[test]
    fn torque_over_thrust_is_the_yaw_arm() {
        let ratio = ROTOR.torque_nm(1.2, 600.0) / ROTOR.thrust_n(1.2, 600.0);
        assert!((ratio - ROTOR.torque_per_thrust_m()).abs() < 1e-15);
    }

    #[test]
    fn motor_lag_settles_to_steady_speed() {
        let m = Motor {
            speed_per_volt: 70.0,
            time_constant_s: 0.05,
            max_voltage_v: 11.1,
        };
        assert_eq!(m.steady_speed_rad_s(20.0), 70.0 * 11.1);
        assert_eq!(m.steady_speed_rad_s(-3.0), 0.0);
        // Explicit Euler over 10 time constants reaches the steady speed.
        let (mut w, dt) = (0.0, 1e-4);
        for _ in 0..5000 {
            w += dt * m.acceleration_rad_s2(w, 10.0);
        }
        assert!((w - 700.0).abs() < 0.1, "{w}");
    }
}
