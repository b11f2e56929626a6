//! Rotor thrust and torque with air density (eq. 5) and the motor's first-order speed response.

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::real::{clamp, Real};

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

    /// The torque law as `Q = c omega^2`: `c = rho C_Q A R^3`, N m s^2 (the motor's load).
    pub fn load_nm_s2(&self, density_kg_m3: f64) -> f64 {
        let r = self.radius_m;
        density_kg_m3 * self.torque_coefficient * self.disk_area_m2() * r * r * r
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
///
/// One law for both sides, in either precision: the plant's thrust in `f64`, the controller's
/// inflow compensation in `f32`. It is total: a thrust, density or area that is not positive
/// (or NaN) gives 1 (no inflow model), the climb rate is held within `-v_h..=100` m/s and the
/// factor within `0.05..=2` (neither bound is reached by a finite flight: at `-v_h` the factor
/// is 1.62, and 0.05 takes a climb of 20 `v_h`).
pub fn climb_thrust_factor<R: Real>(
    static_thrust_n: R,
    density_kg_m3: R,
    disk_area_m2: R,
    climb_m_s: R,
) -> R {
    let denom = R::TWO * density_kg_m3 * disk_area_m2;
    if denom.is_nan() || denom <= R::ZERO || static_thrust_n.is_nan() || static_thrust_n <= R::ZERO
    {
        return R::ONE;
    }
    let v_h = (static_thrust_n / denom).sqrt();
    let half = R::HALF * clamp(climb_m_s, -v_h, R::of(100.0));
    let f = v_h / (half + (half * half + v_h * v_h).sqrt());
    if f.is_finite() {
        clamp(f, R::of(0.05), R::TWO)
    } else {
        R::ONE
    }
}

/// How a motor's steady speed follows the voltage its driver applies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Propulsion {
    /// The paper's law: the steady speed is `speed_per_volt` times the voltage, whatever the
    /// load (so thrust at a voltage is proportional to density; Tables 2-3 are computed so).
    #[default]
    Paper,
    /// A brushless DC motor behind its ESC: `V = omega / K_v + I R` and `I = I_0 + K_v Q`,
    /// with `Q` the propeller's torque (eq. 5's `C_Q` law). Thinner air lowers the torque, the
    /// current and the resistive drop, so the motor spins faster at the same voltage.
    Brushless,
}

impl Propulsion {
    /// The name used in airframe files.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Brushless => "brushless",
        }
    }
}

/// By the paper's law the motor has no electrical model: its electrical power is taken as the
/// rotors' shaft power over this efficiency (ESC and motor together).
pub const PAPER_DRIVE_EFFICIENCY: f64 = 0.75;

/// Revolutions per minute per volt to radians per second per volt.
pub const RPM_TO_RAD_S: f64 = PI / 30.0;

/// A motor and its driver. With [`Propulsion::Paper`] the steady speed is proportional to the
/// control voltage; with [`Propulsion::Brushless`] it solves the motor's equations under the
/// propeller's load. Either way the speed follows its steady value with a first-order lag.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    /// Steady rotor speed per volt of control voltage, rad/s/V (the paper's law only; absent,
    /// 0, with a brushless motor).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub speed_per_volt: f64,
    /// Time constant of the speed response, s.
    pub time_constant_s: f64,
    /// Highest control voltage the driver accepts, V (commands above are clipped).
    pub max_voltage_v: f64,
    /// Brushless: speed constant `K_v`, rpm per volt of back-EMF (the motor's name, e.g. 920).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kv_rpm_per_v: Option<f64>,
    /// Brushless: resistance in series with the windings, ohm (winding `R_m` plus the ESC's
    /// and the wiring's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resistance_ohm: Option<f64>,
    /// Brushless: no-load current `I_0`, A (iron and friction losses, taken as constant).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_load_current_a: Option<f64>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The electrical constants of a brushless motor, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Winding {
    /// Speed constant, rad/s per volt (`K_t = 1 / K_v` N m per A).
    pub kv_rad_s_per_v: f64,
    /// Series resistance, ohm.
    pub resistance_ohm: f64,
    /// No-load current, A.
    pub no_load_current_a: f64,
}

impl Winding {
    /// Steady speed at a voltage under a load torque `c omega^2` (`c` in N m s^2), rad/s.
    ///
    /// From `V = omega / K_v + R (I_0 + K_v c omega^2)`: `a omega^2 + omega - b = 0` with
    /// `a = K_v^2 R c`, `b = K_v (V - I_0 R)`; the positive root, written
    /// `2 b / (1 + sqrt(1 + 4 a b))` so that it holds as `R` goes to zero (`omega = K_v V`).
    /// Below `I_0 R` the motor does not turn.
    pub fn steady_speed_rad_s(&self, voltage_v: f64, load_nm_s2: f64) -> f64 {
        let kv = self.kv_rad_s_per_v;
        let r = self.resistance_ohm;
        let b = kv * (voltage_v - self.no_load_current_a * r);
        if b.is_nan() || b <= 0.0 {
            return 0.0;
        }
        let a = kv * kv * r * load_nm_s2.max(0.0);
        2.0 * b / (1.0 + libm::sqrt(1.0 + 4.0 * a * b))
    }

    /// Current through the motor turning at `speed_rad_s` under the load `c omega^2`, A:
    /// `I_0 + K_v Q` (the torque balance; 0 at rest).
    pub fn current_a(&self, speed_rad_s: f64, load_nm_s2: f64) -> f64 {
        if speed_rad_s <= 0.0 {
            return 0.0;
        }
        self.no_load_current_a + self.kv_rad_s_per_v * load_nm_s2 * speed_rad_s * speed_rad_s
    }

    /// Voltage that turns the motor at `speed_rad_s` under the load, V (the inverse of
    /// [`Winding::steady_speed_rad_s`]).
    pub fn voltage_for_speed_v(&self, speed_rad_s: f64, load_nm_s2: f64) -> f64 {
        speed_rad_s / self.kv_rad_s_per_v
            + self.resistance_ohm * self.current_a(speed_rad_s.max(1e-12), load_nm_s2)
    }
}

impl Motor {
    /// A motor by the paper's law (no brushless constants).
    pub const fn paper(speed_per_volt: f64, time_constant_s: f64, max_voltage_v: f64) -> Self {
        Self {
            speed_per_volt,
            time_constant_s,
            max_voltage_v,
            kv_rpm_per_v: None,
            resistance_ohm: None,
            no_load_current_a: None,
        }
    }

    /// A brushless motor: `K_v` (rpm per volt), series resistance (ohm), no-load current (A),
    /// speed time constant (s) and top control voltage (V).
    pub const fn brushless(
        kv_rpm_per_v: f64,
        resistance_ohm: f64,
        no_load_current_a: f64,
        time_constant_s: f64,
        max_voltage_v: f64,
    ) -> Self {
        Self {
            speed_per_volt: 0.0,
            time_constant_s,
            max_voltage_v,
            kv_rpm_per_v: Some(kv_rpm_per_v),
            resistance_ohm: Some(resistance_ohm),
            no_load_current_a: Some(no_load_current_a),
        }
    }

    /// The brushless constants, when all three are given.
    pub fn winding(&self) -> Option<Winding> {
        Some(Winding {
            kv_rad_s_per_v: self.kv_rpm_per_v? * RPM_TO_RAD_S,
            resistance_ohm: self.resistance_ohm?,
            no_load_current_a: self.no_load_current_a?,
        })
    }

    /// Steady speed for a control voltage (clipped to `0..=max_voltage_v`) by the paper's law,
    /// rad/s.
    pub fn steady_speed_rad_s(&self, voltage_v: f64) -> f64 {
        self.speed_per_volt * voltage_v.max(0.0).min(self.max_voltage_v)
    }

    /// Steady speed for a control voltage (clipped to `0..=max_voltage_v`) under a load torque
    /// `c omega^2` (N m s^2; see [`Rotor::load_nm_s2`]), by the law `propulsion` names, rad/s.
    pub fn steady_speed_loaded_rad_s(
        &self,
        propulsion: Propulsion,
        voltage_v: f64,
        load_nm_s2: f64,
    ) -> f64 {
        match (propulsion, self.winding()) {
            (Propulsion::Brushless, Some(w)) => {
                w.steady_speed_rad_s(voltage_v.max(0.0).min(self.max_voltage_v), load_nm_s2)
            }
            _ => self.steady_speed_rad_s(voltage_v),
        }
    }

    /// Rate of change of the speed under a control voltage, rad/s^2 (the first-order lag), by
    /// the paper's law.
    pub fn acceleration_rad_s2(&self, speed_rad_s: f64, voltage_v: f64) -> f64 {
        (self.steady_speed_rad_s(voltage_v) - speed_rad_s) / self.time_constant_s
    }

    /// Rate of change of the speed under a control voltage and a load (see
    /// [`Motor::steady_speed_loaded_rad_s`]), rad/s^2.
    pub fn acceleration_loaded_rad_s2(
        &self,
        propulsion: Propulsion,
        speed_rad_s: f64,
        voltage_v: f64,
        load_nm_s2: f64,
    ) -> f64 {
        (self.steady_speed_loaded_rad_s(propulsion, voltage_v, load_nm_s2) - speed_rad_s)
            / self.time_constant_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The inflow law is total in both precisions (the controller flies on it): any
        /// thrust, density, area and climb rate, NaN and infinities included, give a finite
        /// factor within its bounds; over a flight's range it is 1 at rest and `f32` follows
        /// `f64`.
        #[test]
        fn the_inflow_law_is_total_in_both_precisions(
            t in prop::num::f64::ANY,
            rho in prop::num::f64::ANY,
            area in prop::num::f64::ANY,
            v in prop::num::f64::ANY,
        ) {
            let f = climb_thrust_factor(t, rho, area, v);
            prop_assert!((0.05..=2.0).contains(&f), "{f}");
            let g = climb_thrust_factor(t as f32, rho as f32, area as f32, v as f32);
            prop_assert!((0.05..=2.0).contains(&g), "{g}");
        }

        #[test]
        fn f32_follows_f64(
            t in 0.1f64..50.0, rho in 0.05f64..1.5, area in 0.005f64..0.5, v in -30.0f64..30.0,
        ) {
            let f = climb_thrust_factor(t, rho, area, v);
            let g = climb_thrust_factor(t as f32, rho as f32, area as f32, v as f32);
            prop_assert!((f64::from(g) - f).abs() < 1e-5 * f.max(1.0), "{g} vs {f}");
            prop_assert_eq!(climb_thrust_factor(t, rho, area, 0.0), 1.0);
            prop_assert_eq!(climb_thrust_factor(t as f32, rho as f32, area as f32, 0.0), 1.0);
        }
    }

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

    const WINDING: Winding = Winding {
        kv_rad_s_per_v: 96.0,
        resistance_ohm: 0.25,
        no_load_current_a: 0.5,
    };

    #[test]
    fn brushless_speed_solves_the_motor_equation() {
        let c = ROTOR.load_nm_s2(1.225);
        for v in [0.5, 3.0, 11.1, 25.0] {
            let w = WINDING.steady_speed_rad_s(v, c);
            let i = WINDING.current_a(w, c);
            // V = omega / K_v + I R, I = I_0 + K_v c omega^2.
            let residual = v - w / WINDING.kv_rad_s_per_v - WINDING.resistance_ohm * i;
            assert!(residual.abs() < 1e-12 * v, "{v} V: {residual}");
            assert!((WINDING.voltage_for_speed_v(w, c) - v).abs() < 1e-12 * v);
        }
        // Below the no-load current's drop it does not turn; without resistance it is K_v V.
        assert_eq!(WINDING.steady_speed_rad_s(0.1, c), 0.0);
        assert_eq!(WINDING.steady_speed_rad_s(f64::NAN, c), 0.0);
        let ideal = Winding {
            resistance_ohm: 0.0,
            ..WINDING
        };
        assert_eq!(ideal.steady_speed_rad_s(10.0, c), 960.0);
        // The load is eq. (5)'s torque law: Q = c omega^2.
        assert!((c * 700.0 * 700.0 - ROTOR.torque_nm(1.225, 700.0)).abs() < 1e-15);
    }

    /// The closed form for `I_0 = 0`: with `x = 4 a b` the speed is `2 b / (1 + sqrt(1 + x))`
    /// and `x` is proportional to density. A loaded motor with `x = 3` at sea level turns at
    /// `2b/3`; at a quarter of the density `x = 3/4` and it turns at `2b / (1 + sqrt(7)/2)`, so
    /// its thrust falls to `(1/4) (3 / (1 + sqrt(7)/2))^2 = 0.417` of sea level's, not to the
    /// density ratio 0.25.
    #[test]
    fn thinner_air_unloads_the_motor_by_the_closed_form() {
        let kv = 100.0;
        let v = 10.0;
        let b = kv * v;
        // a = K_v^2 R c with c = rho k: pick R so that 4 a b = 3 at rho = 1.
        let k = ROTOR.load_nm_s2(1.0);
        let r = 3.0 / (4.0 * kv * kv * k * b);
        let w = Winding {
            kv_rad_s_per_v: kv,
            resistance_ohm: r,
            no_load_current_a: 0.0,
        };
        let w1 = w.steady_speed_rad_s(v, ROTOR.load_nm_s2(1.0));
        let w4 = w.steady_speed_rad_s(v, ROTOR.load_nm_s2(0.25));
        assert!((w1 - 2.0 * b / 3.0).abs() < 1e-9, "{w1}");
        assert!(
            (w4 - 2.0 * b / (1.0 + 7f64.sqrt() / 2.0)).abs() < 1e-9,
            "{w4}"
        );
        let ratio = ROTOR.thrust_n(0.25, w4) / ROTOR.thrust_n(1.0, w1);
        let expected = 0.25 * (3.0 / (1.0 + 7f64.sqrt() / 2.0)).powi(2);
        assert!((ratio - expected).abs() < 1e-12, "{ratio} vs {expected}");
        assert!((expected - 0.417).abs() < 1e-3);
    }

    #[test]
    fn the_paper_law_ignores_the_load_and_brushless_needs_its_constants() {
        let paper = Motor::paper(70.0, 0.05, 11.1);
        for load in [0.0, 1e-7, 1.0] {
            assert_eq!(
                paper.steady_speed_loaded_rad_s(Propulsion::Paper, 10.0, load),
                700.0
            );
        }
        // Brushless without its constants falls back to the paper's law (validation refuses
        // such an airframe before it flies).
        assert_eq!(
            paper.steady_speed_loaded_rad_s(Propulsion::Brushless, 10.0, 1e-7),
            700.0
        );
        let bl = Motor {
            speed_per_volt: 0.0,
            kv_rpm_per_v: Some(920.0),
            resistance_ohm: Some(0.0),
            no_load_current_a: Some(0.0),
            ..paper
        };
        let w = bl.steady_speed_loaded_rad_s(Propulsion::Brushless, 20.0, 1e-7);
        assert!(
            (w - 920.0 * RPM_TO_RAD_S * 11.1).abs() < 1e-9,
            "clipped to 11.1 V: {w}"
        );
    }

    #[test]
    fn motor_lag_settles_to_steady_speed() {
        let m = Motor::paper(70.0, 0.05, 11.1);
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
