//! Airframe parameters, their validation, and the built-in presets.
//!
//! The quadcopter is in the "+" arrangement of the paper's Fig. 1 and eq. (2): rotor 1 on +x,
//! 2 on +y, 3 on -x, 4 on -y (body axes x forward, y left, z up); rotors 1 and 3 turn clockwise
//! seen from above, 2 and 4 counter-clockwise.

use serde::{Deserialize, Serialize};

use crate::rotor::{Motor, Propulsion, Rotor};
use crate::G0_M_S2;

/// One airframe: everything the plant and the controller need to know about the machine.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Airframe {
    /// Mass ready to fly without payload (frame, motors, battery, electronics), kg.
    pub mass_kg: f64,
    /// Distance from the centre of mass to each rotor axis, `L` in eq. (2), m.
    pub arm_length_m: f64,
    /// Principal moments of inertia about body x, y, z, kg m^2.
    pub inertia_kg_m2: [f64; 3],
    /// The motor law (`"paper"`, the default, or `"brushless"`).
    #[serde(default)]
    pub propulsion: Propulsion,
    /// The four identical rotors.
    pub rotor: Rotor,
    /// The four identical motors and drivers.
    pub motor: Motor,
    /// Drag area `C_d A` for air flowing along body x, y, z, m^2 (drag `1/2 rho C_d A |v| v`).
    pub drag_area_m2: [f64; 3],
}

/// The parameter a validation error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum AirframeField {
    /// `mass_kg`
    Mass,
    /// `arm_length_m`
    ArmLength,
    /// `inertia_kg_m2`
    Inertia,
    /// `rotor.radius_m`
    RotorRadius,
    /// `rotor.thrust_coefficient`
    ThrustCoefficient,
    /// `rotor.torque_coefficient`
    TorqueCoefficient,
    /// `motor.speed_per_volt`
    SpeedPerVolt,
    /// `motor.time_constant_s`
    MotorTimeConstant,
    /// `motor.max_voltage_v`
    MaxVoltage,
    /// `motor.kv_rpm_per_v`
    Kv,
    /// `motor.resistance_ohm`
    Resistance,
    /// `motor.no_load_current_a`
    NoLoadCurrent,
    /// `drag_area_m2`
    DragArea,
    /// The payload carried, kg.
    Payload,
}

impl AirframeField {
    /// The field's name as it appears in airframe files.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mass => "mass_kg",
            Self::ArmLength => "arm_length_m",
            Self::Inertia => "inertia_kg_m2",
            Self::RotorRadius => "rotor.radius_m",
            Self::ThrustCoefficient => "rotor.thrust_coefficient",
            Self::TorqueCoefficient => "rotor.torque_coefficient",
            Self::SpeedPerVolt => "motor.speed_per_volt",
            Self::MotorTimeConstant => "motor.time_constant_s",
            Self::MaxVoltage => "motor.max_voltage_v",
            Self::Kv => "motor.kv_rpm_per_v",
            Self::Resistance => "motor.resistance_ohm",
            Self::NoLoadCurrent => "motor.no_load_current_a",
            Self::DragArea => "drag_area_m2",
            Self::Payload => "payload_kg",
        }
    }
}

/// What is wrong with an airframe parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AirframeProblem {
    /// Outside `min..=max` (or not a number).
    Range,
    /// Needed by the airframe's propulsion and not given.
    Missing,
    /// Given, and not read by the airframe's propulsion.
    NotRead,
    /// The no-load current's drop `I_0 R` (`value` A times the resistance) is more than
    /// [`MAX_NO_LOAD_SHARE`] of the top voltage: `min` is the drop, V, `max` the top voltage.
    NoLoadDrop,
    /// The motor's load at sea level and full voltage (`value`) is beyond the flight
    /// controller's range `min..=max`: its series resistance would drop most of the voltage.
    MotorLoad,
}

/// An airframe parameter that is wrong, and how.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AirframeError {
    /// Which parameter.
    pub field: AirframeField,
    /// The value given.
    pub value: f64,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// What is wrong.
    pub problem: AirframeProblem,
}

/// What each propulsion reads from `[motor]`, for the errors that name a field of the other.
const PROPULSION_FIELDS: &str = "propulsion = \"paper\" reads motor.speed_per_volt; \
     propulsion = \"brushless\" reads motor.kv_rpm_per_v, motor.resistance_ohm and \
     motor.no_load_current_a";

impl AirframeError {
    /// A field given that the airframe's propulsion does not read.
    fn not_read(field: AirframeField, value: f64) -> Self {
        Self {
            field,
            value,
            min: f64::NAN,
            max: f64::NAN,
            problem: AirframeProblem::NotRead,
        }
    }

    /// A field the airframe's propulsion needs and that is missing.
    fn missing(field: AirframeField, min: f64, max: f64) -> Self {
        Self {
            field,
            value: f64::NAN,
            min,
            max,
            problem: AirframeProblem::Missing,
        }
    }
}

/// A value as an error shows it: in exponent form when very large or very small (a mass of
/// `1e300` was printed with all of its 301 digits).
struct Shown(f64);

impl core::fmt::Display for Shown {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) {
            write!(f, "{:e}", self.0)
        } else if let Some(p) = f.precision() {
            write!(f, "{:.*}", p, self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl core::fmt::Display for AirframeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let name = self.field.name();
        let (value, min, max) = (Shown(self.value), self.min, self.max);
        match self.problem {
            AirframeProblem::NotRead => write!(
                f,
                "{name} = {value} is not read with this propulsion ({PROPULSION_FIELDS})"
            ),
            AirframeProblem::Missing => write!(
                f,
                "{name} is missing: give a value from {min} to {max} ({PROPULSION_FIELDS})"
            ),
            AirframeProblem::NoLoadDrop => write!(
                f,
                "{name} = {value} A drops {min:.3} V across motor.resistance_ohm, more than \
                 {} % of motor.max_voltage_v = {max} V (the motor would hardly turn)",
                MAX_NO_LOAD_SHARE * 100.0
            ),
            AirframeProblem::MotorLoad => write!(
                f,
                "{name}: the motor's load at sea level and full voltage, 4 K_v^3 R c (V - I_0 R) \
                 with c = rho0 C_Q A R_b^3, is {value:.1}, beyond the flight controller's {min} \
                 to {max} (at {max} the resistance drops three quarters of the voltage: lower \
                 motor.resistance_ohm or motor.kv_rpm_per_v, or use a smaller propeller)"
            ),
            AirframeProblem::Range => write!(
                f,
                "{name} = {value} is outside the allowed range {min} to {max}"
            ),
        }
    }
}

/// Checks `value` against `min..=max` (NaN fails).
pub fn check_range(
    field: AirframeField,
    value: f64,
    min: f64,
    max: f64,
) -> Result<(), AirframeError> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(AirframeError {
            field,
            value,
            min,
            max,
            problem: AirframeProblem::Range,
        })
    }
}

/// Most a brushless motor's no-load drop `I_0 R` may be of its top voltage (the flight
/// controller's `no_load_share` range; typical motors are at 1 to 3 %).
pub const MAX_NO_LOAD_SHARE: f64 = 0.1;
/// Most a brushless motor's load `x0` ([`Airframe::motor_load`]) may be: the flight
/// controller's `motor_load` range. At `x0` the loaded motor turns at `2 / (1 + sqrt(1 + x0))`
/// of its no-load speed: 50 is a quarter of it (the example's 2.3 is 70 %).
pub const MAX_MOTOR_LOAD: f64 = 50.0;

/// Largest payload any airframe is asked to carry, kg.
pub const MAX_PAYLOAD_KG: f64 = 100.0;

/// The yaw arm (`rotor.radius_m * torque_coefficient / thrust_coefficient`) as a share of the
/// arm length that the controller flies (about 0.07 on the presets): outside it the yaw loop's
/// torques map to rotor thrusts wrong by more than a factor of ten.
pub const YAW_ARM_SHARE: (f64, f64) = (0.005, 0.5);

/// Range of a brushless motor's `K_v`, rpm per volt (heavy-lift 50 KV to micro 10,000 KV).
pub const KV_RPM_PER_V: (f64, f64) = (10.0, 20_000.0);
/// Range of a brushless motor's series resistance, ohm.
pub const RESISTANCE_OHM: (f64, f64) = (1e-4, 20.0);
/// Range of a brushless motor's no-load current, A.
pub const NO_LOAD_CURRENT_A: (f64, f64) = (0.0, 100.0);

/// Highest motor (and battery) voltage of an airframe and of a flight, V.
pub const MAX_VOLTAGE_V: f64 = 100.0;

impl Airframe {
    /// Checks every parameter against physically sensible bounds (multirotors from 50 g to 200 kg).
    pub fn validate(&self) -> Result<(), AirframeError> {
        use AirframeField as F;
        check_range(F::Mass, self.mass_kg, 0.05, 200.0)?;
        check_range(F::ArmLength, self.arm_length_m, 0.02, 5.0)?;
        for i in self.inertia_kg_m2 {
            check_range(F::Inertia, i, 1e-6, 100.0)?;
        }
        // A rotor no longer than its arm (the firmware's arming check, disk area <= pi L^2).
        check_range(
            F::RotorRadius,
            self.rotor.radius_m,
            0.01,
            self.arm_length_m.clamp(0.01, 2.0),
        )?;
        check_range(
            F::ThrustCoefficient,
            self.rotor.thrust_coefficient,
            1e-4,
            1.0,
        )?;
        check_range(
            F::TorqueCoefficient,
            self.rotor.torque_coefficient,
            1e-6,
            1.0,
        )?;
        // The torque coefficient as the yaw arm it gives (`YAW_ARM_SHARE` of the arm).
        let per_share = self.arm_length_m * self.rotor.thrust_coefficient / self.rotor.radius_m;
        check_range(
            F::TorqueCoefficient,
            self.rotor.torque_coefficient,
            YAW_ARM_SHARE.0 * per_share,
            YAW_ARM_SHARE.1 * per_share,
        )?;
        self.validate_motor_law()?;
        check_range(F::MotorTimeConstant, self.motor.time_constant_s, 1e-3, 2.0)?;
        check_range(F::MaxVoltage, self.motor.max_voltage_v, 0.1, MAX_VOLTAGE_V)?;
        for d in self.drag_area_m2 {
            check_range(F::DragArea, d, 0.0, 50.0)?;
        }
        Ok(())
    }

    /// The fields of `[motor]` that the propulsion reads are given and in range, the others
    /// absent.
    fn validate_motor_law(&self) -> Result<(), AirframeError> {
        use AirframeField as F;
        let m = &self.motor;
        let brushless = [
            (F::Kv, m.kv_rpm_per_v, KV_RPM_PER_V),
            (F::Resistance, m.resistance_ohm, RESISTANCE_OHM),
            (F::NoLoadCurrent, m.no_load_current_a, NO_LOAD_CURRENT_A),
        ];
        match self.propulsion {
            Propulsion::Paper => {
                if let Some((field, Some(v), _)) = brushless.iter().find(|b| b.1.is_some()) {
                    return Err(AirframeError::not_read(*field, *v));
                }
                check_range(F::SpeedPerVolt, m.speed_per_volt, 0.1, 10_000.0)
            }
            Propulsion::Brushless => {
                if m.speed_per_volt != 0.0 {
                    return Err(AirframeError::not_read(F::SpeedPerVolt, m.speed_per_volt));
                }
                for (field, value, (lo, hi)) in brushless {
                    match value {
                        None => return Err(AirframeError::missing(field, lo, hi)),
                        Some(v) => check_range(field, v, lo, hi)?,
                    }
                }
                // The motor must turn well below its top voltage, and its load stay within
                // the flight controller's model.
                let i0 = m.no_load_current_a.unwrap_or(0.0);
                let drop = i0 * m.resistance_ohm.unwrap_or(0.0);
                if drop.is_nan() || drop > MAX_NO_LOAD_SHARE * m.max_voltage_v {
                    return Err(AirframeError {
                        field: F::NoLoadCurrent,
                        value: i0,
                        min: drop,
                        max: m.max_voltage_v,
                        problem: AirframeProblem::NoLoadDrop,
                    });
                }
                let load = self.motor_load();
                if load.is_nan() || load > MAX_MOTOR_LOAD {
                    return Err(AirframeError {
                        field: F::Resistance,
                        value: load,
                        min: 0.0,
                        max: MAX_MOTOR_LOAD,
                        problem: AirframeProblem::MotorLoad,
                    });
                }
                Ok(())
            }
        }
    }

    /// The same airframe with a brushless motor of these constants (`K_v` in rpm per volt,
    /// series resistance in ohm, no-load current in A) in place of its motor law.
    pub const fn with_brushless(
        self,
        kv_rpm_per_v: f64,
        resistance_ohm: f64,
        no_load_current_a: f64,
    ) -> Self {
        let mut a = self;
        a.propulsion = Propulsion::Brushless;
        a.motor = Motor::brushless(
            kv_rpm_per_v,
            resistance_ohm,
            no_load_current_a,
            self.motor.time_constant_s,
            self.motor.max_voltage_v,
        );
        a
    }

    /// The steady rotor speed at a density and control voltage, rad/s (the motor's law under
    /// the rotor's load).
    pub fn steady_speed_rad_s(&self, density_kg_m3: f64, voltage_v: f64) -> f64 {
        self.motor.steady_speed_loaded_rad_s(
            self.propulsion,
            voltage_v,
            self.rotor.load_nm_s2(density_kg_m3),
        )
    }

    /// The steady hover at a density carrying `weight_n` (N) on a pack at `bus_v` (V): `None`
    /// when the motors cannot carry it below their top voltage (or the pack's).
    ///
    /// Each rotor carries a quarter of the weight (eq. 5 inverted for its speed); the motor's
    /// voltage and current follow from its law ([`Propulsion`]); the pack gives their power at
    /// `bus_v` (the ESC's duty is the throttle; its loss is in the series resistance).
    pub fn hover(&self, density_kg_m3: f64, weight_n: f64, bus_v: f64) -> Option<HoverPoint> {
        let speed = self.rotor.speed_for_thrust(density_kg_m3, 0.25 * weight_n);
        if !(speed > 0.0 && bus_v > 0.0) {
            return None;
        }
        let load = self.rotor.load_nm_s2(density_kg_m3);
        let (motor_v, motor_a, power_w) = match (self.propulsion, self.motor.winding()) {
            (Propulsion::Brushless, Some(w)) => {
                let v = w.voltage_for_speed_v(speed, load);
                let i = w.current_a(speed, load);
                (v, i, 4.0 * v * i)
            }
            _ => {
                let v = speed / self.motor.speed_per_volt;
                let p = 4.0 * load * speed * speed * speed / crate::rotor::PAPER_DRIVE_EFFICIENCY;
                (v, p / (4.0 * v), p)
            }
        };
        if !(motor_v <= self.motor.max_voltage_v && motor_v <= bus_v) {
            return None;
        }
        Some(HoverPoint {
            throttle: motor_v / bus_v,
            speed_rad_s: speed,
            motor_voltage_v: motor_v,
            motor_current_a: motor_a,
            power_w,
            battery_current_a: power_w / bus_v,
        })
    }

    /// Total mass with a payload, kg (the payload is checked against `0..=MAX_PAYLOAD_KG`).
    pub fn total_mass_kg(&self, payload_kg: f64) -> Result<f64, AirframeError> {
        check_range(AirframeField::Payload, payload_kg, 0.0, MAX_PAYLOAD_KG)?;
        Ok(self.mass_kg + payload_kg)
    }

    /// Steady thrust of all four rotors at a control voltage and density, N (eq. 5 with the
    /// motor's steady speed).
    pub fn steady_thrust_n(&self, density_kg_m3: f64, voltage_v: f64) -> f64 {
        4.0 * self.rotor.thrust_n(
            density_kg_m3,
            self.steady_speed_rad_s(density_kg_m3, voltage_v),
        )
    }

    /// Thrust of one rotor per unit density at full voltage, N per kg/m^3: the one number the
    /// flight controller needs to turn a thrust into a throttle (`T = rho k throttle^2`). With
    /// a brushless motor it is taken at sea-level density, where the law holds exactly; higher
    /// up the motor spins faster than the law says, so the controller's estimate is low there.
    pub fn thrust_gain_n_per_kg_m3(&self) -> f64 {
        let rho = match self.propulsion {
            Propulsion::Paper => 1.0,
            Propulsion::Brushless => crate::atmosphere::RHO0_KG_M3,
        };
        self.rotor
            .thrust_n(rho, self.steady_speed_rad_s(rho, self.motor.max_voltage_v))
            / rho
    }

    /// A brushless motor's load at sea-level density and full voltage, `x0 = 4 a b` of
    /// [`crate::rotor::Winding::steady_speed_rad_s`] (0 by the paper's law): the one number
    /// that, with [`Airframe::no_load_share`] and the thrust gain, gives the flight controller
    /// the motor's thrust at any density and command in closed form.
    pub fn motor_load(&self) -> f64 {
        match (self.propulsion, self.motor.winding()) {
            (Propulsion::Brushless, Some(w)) => {
                let kv = w.kv_rad_s_per_v;
                let a = kv
                    * kv
                    * w.resistance_ohm
                    * self.rotor.load_nm_s2(crate::atmosphere::RHO0_KG_M3);
                let b = kv * (self.motor.max_voltage_v - w.no_load_current_a * w.resistance_ohm);
                4.0 * a * b
            }
            _ => 0.0,
        }
    }

    /// A brushless motor's no-load drop `I_0 R` over its top voltage (0 by the paper's law).
    pub fn no_load_share(&self) -> f64 {
        match (self.propulsion, self.motor.winding()) {
            (Propulsion::Brushless, Some(w)) => {
                w.no_load_current_a * w.resistance_ohm / self.motor.max_voltage_v
            }
            _ => 0.0,
        }
    }

    /// Thrust-to-weight ratio at full voltage with a payload at a density (standard gravity).
    pub fn thrust_to_weight(&self, density_kg_m3: f64, payload_kg: f64) -> f64 {
        self.steady_thrust_n(density_kg_m3, self.motor.max_voltage_v)
            / ((self.mass_kg + payload_kg) * G0_M_S2)
    }
}

/// A steady hover ([`Airframe::hover`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoverPoint {
    /// Control voltage over the pack's voltage (the ESC's duty), 0 to 1.
    pub throttle: f64,
    /// Rotor speed, rad/s.
    pub speed_rad_s: f64,
    /// Voltage each ESC applies to its motor, V.
    pub motor_voltage_v: f64,
    /// Current through each motor, A.
    pub motor_current_a: f64,
    /// Electrical power of the four drives, W.
    pub power_w: f64,
    /// Current from the pack, A.
    pub battery_current_a: f64,
}

impl HoverPoint {
    /// Minutes of hover on `capacity_ah` of which the share `usable` may be drawn (at this
    /// current throughout: the pack's sag is not counted).
    pub fn endurance_min(&self, capacity_ah: f64, usable: f64) -> f64 {
        60.0 * capacity_ah * usable / self.battery_current_a
    }
}

/// The machine of the paper's Table 1 (its "laboratory" quadcopter).
///
/// From Table 1: total mass 1.2 kg, motor-to-hub distance 0.2475 m, `C_T = 0.5`; the inertia is
/// computed from Table 1's geometry (hub box of 0.105 x 0.105 x 0.039 m carrying all but the
/// motors' mass, four 0.04 kg motors as cylinders at the arm ends).
/// Assumptions, because the paper does not give them: blade radius 0.127 m (a 10-inch
/// propeller), `C_Q = 0.0655` (the `C_Q / C_T` ratio of a typical fixed-pitch propeller),
/// motor gain 26.3 rad/s per volt (chosen so that 5 V, the top of the paper's voltage range,
/// gives thrust/weight 1.6 with 1 kg of payload at sea level), motor time constant 0.05 s,
/// and drag areas of a 1 kg-class quadcopter. See `docs/model.md`.
pub const PAPER_LAB: Airframe = Airframe {
    mass_kg: 1.2,
    arm_length_m: 0.2475,
    inertia_kg_m2: [0.0060, 0.0060, 0.0117],
    propulsion: Propulsion::Paper,
    rotor: Rotor {
        radius_m: 0.127,
        thrust_coefficient: 0.5,
        torque_coefficient: 0.0655,
    },
    motor: Motor::paper(26.3, 0.05, 5.0),
    drag_area_m2: [0.05, 0.05, 0.10],
};

/// A 450 mm-class quadcopter: DJI F450 frame, 2212 920 KV motors, 10x4.5 propellers, 3S battery.
///
/// Sources: DJI Flame Wheel F450 specifications (450 mm wheelbase, so 0.225 m arms; 282 g
/// frame; 800-1600 g take-off weight); the UIUC Propeller Data Site's static tests of 10-inch
/// APC slow-flyer propellers (`C_T ~ 0.11`, `C_P ~ 0.045` in the `n^2 D^4` convention, which is
/// `C_T = 0.0142`, `C_Q = 0.00186` in eq. (5)'s convention). Mass 0.95 kg from component masses
/// (frame 282 g, motors 4 x 56 g, drivers 4 x 27 g, propellers 4 x 13 g, 3S 2200 mAh battery
/// 185 g, electronics 100 g). Inertia from the same masses (corners as point masses at the arm
/// ends, hub as a box). Motor gain 67.6 rad/s per volt: about 70 % of the 96.3 rad/s/V no-load
/// constant of a 920 KV motor, which gives 0.82 kg-force per rotor at 11.1 V, the full-throttle
/// static thrust vendors list for this motor and propeller. The F450 flies in "x"; here its
/// body axes are taken along the arms, which the symmetric inertia allows.
pub const F450_3S: Airframe = Airframe {
    mass_kg: 0.95,
    arm_length_m: 0.225,
    inertia_kg_m2: [0.0110, 0.0110, 0.0220],
    propulsion: Propulsion::Paper,
    rotor: Rotor {
        radius_m: 0.127,
        thrust_coefficient: 0.0142,
        torque_coefficient: 0.00186,
    },
    motor: Motor::paper(67.6, 0.04, 11.1),
    drag_area_m2: [0.04, 0.04, 0.08],
};

/// [`F450_3S`] with a 920 KV brushless motor, `airframes/f450-3s-brushless.toml` (not a
/// preset: its constants are typical of the motor class, not one datasheet's; the resistance
/// makes it turn at the paper-law preset's 750 rad/s at sea level and 11.1 V, `docs/model.md`).
pub const F450_3S_BRUSHLESS: Airframe = F450_3S.with_brushless(920.0, 0.248, 0.5);

/// A 5-inch FPV quadcopter on 6S: T-Motor VELOX V2 2207 1750 KV motors, T-Motor T5147
/// propellers (5.1 x 4.7 in, three blades).
///
/// Sources, each figure: T-Motor's VELOX V2 2207 test report and specifications
/// (<https://www.tmotorhobby.com/goods-984.html>), as transcribed in the `fpvdb/fpv-db-data`
/// dataset (`motors.csv`): K_v 1750 rpm/V, winding 59 mOhm, idle current 1.1 A at 10 V,
/// 35.1 g with cable; with the T5147 on 6S, 100 % throttle: 22.26 V, 36.64 A, 29,021 rpm,
/// 1,681 g; 50 %: 23.74 V, 6.76 A, 18,107 rpm, 620 g ([`PUBLISHED`]). The series resistance
/// 0.148 ohm (winding, ESC, wiring) and the rotor's `C_T`, `C_Q` are fitted to those two rows
/// by least squares on rpm, thrust and supply current (`docs/model.md`, "Presets from
/// published data"), at sea-level density, the test's not being stated. Not from a source, and
/// said so: the take-off mass 0.52 kg (the four motors above, a 110 g frame, a 6S 1,100 mAh
/// pack of about 185 g, 80 g of electronics and camera, props), the arms (a 220 mm wheelbase),
/// the inertia (those masses as points and a box), the drag areas and the motor time constant
/// (20 ms, typical of the class). Full command is a full pack's 25.2 V (4.2 V a cell).
pub const FPV5_6S: Airframe = Airframe {
    mass_kg: 0.52,
    arm_length_m: 0.11,
    inertia_kg_m2: [0.0011, 0.0011, 0.0027],
    propulsion: Propulsion::Brushless,
    rotor: Rotor {
        radius_m: 0.064_77,
        thrust_coefficient: 0.026_48,
        torque_coefficient: 0.004_691,
    },
    motor: Motor::brushless(1750.0, 0.148, 1.1, 0.02, 25.2),
    drag_area_m2: [0.012, 0.012, 0.025],
};

/// A 7-inch long-range quadcopter on 6S: T-Motor F90 2806.5 1300 KV motors, HQProp 7040
/// (7 x 4 in, three blades) propellers.
///
/// Sources: T-Motor's F90 page
/// (<https://www.t-hobby.com/products/brushless-motor-x8-fpv-drones-f90-2806-5>), as
/// transcribed in `fpvdb/fpv-db-data` (`motors.csv`): K_v 1300 rpm/V, 76 mOhm, 0.95 A idle,
/// 46.6 g; with the HQProp 7040.3 on 6S, 100 %: 23.48 V, 45.11 A, 19,617 rpm, 2,361 g; 50 %:
/// 24.10 V, 8.83 A, 12,801 rpm, 948 g ([`PUBLISHED`]). Series resistance 0.176 ohm and the
/// rotor's coefficients fitted as for [`FPV5_6S`]. Not from a source: the mass 0.80 kg (the
/// motors, a 180 g frame, a 6S 3,000 mAh Li-ion pack of about 300 g, 90 g of electronics, GPS
/// and camera, props), a 295 mm wheelbase, inertia, drag areas and a 30 ms motor time constant.
pub const LR7_6S: Airframe = Airframe {
    mass_kg: 0.80,
    arm_length_m: 0.1475,
    inertia_kg_m2: [0.0025, 0.0025, 0.0067],
    propulsion: Propulsion::Brushless,
    rotor: Rotor {
        radius_m: 0.0889,
        thrust_coefficient: 0.023_62,
        torque_coefficient: 0.003_633,
    },
    motor: Motor::brushless(1300.0, 0.176, 0.95, 0.03, 25.2),
    drag_area_m2: [0.018, 0.018, 0.04],
};

/// A row of a manufacturer's thrust table: the preset, the supply voltage (V) and throttle
/// (0 to 1), and what was measured: supply current (A), rotor speed (rpm), thrust (g).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PublishedPoint {
    /// The preset's name.
    pub preset: &'static str,
    /// Supply voltage, V.
    pub supply_v: f64,
    /// Throttle, 0 to 1.
    pub throttle: f64,
    /// Supply current, A.
    pub current_a: f64,
    /// Rotor speed, rpm.
    pub rpm: f64,
    /// Thrust of one rotor, g.
    pub thrust_g: f64,
}

/// The published figures the real presets cite (their doc comments give the sources).
pub const PUBLISHED: [PublishedPoint; 4] = [
    PublishedPoint {
        preset: "fpv5-6s",
        supply_v: 22.26,
        throttle: 1.0,
        current_a: 36.64,
        rpm: 29_021.0,
        thrust_g: 1_681.04,
    },
    PublishedPoint {
        preset: "fpv5-6s",
        supply_v: 23.74,
        throttle: 0.5,
        current_a: 6.76,
        rpm: 18_107.0,
        thrust_g: 620.19,
    },
    PublishedPoint {
        preset: "lr7-6s",
        supply_v: 23.48,
        throttle: 1.0,
        current_a: 45.11,
        rpm: 19_617.0,
        thrust_g: 2_360.61,
    },
    PublishedPoint {
        preset: "lr7-6s",
        supply_v: 24.10,
        throttle: 0.5,
        current_a: 8.83,
        rpm: 12_801.0,
        thrust_g: 947.57,
    },
];

/// The built-in presets by name.
pub const PRESETS: [(&str, &Airframe); 4] = [
    ("paper-lab", &PAPER_LAB),
    ("f450-3s", &F450_3S),
    ("fpv5-6s", &FPV5_6S),
    ("lr7-6s", &LR7_6S),
];

/// The preset of that name.
pub fn preset(name: &str) -> Option<&'static Airframe> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, a)| *a)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::atmosphere::RHO0_KG_M3;
    use std::string::ToString;

    #[test]
    fn presets_are_valid() {
        for (name, a) in PRESETS {
            assert_eq!(a.validate(), Ok(()), "{name}");
            assert_eq!(preset(name), Some(a));
        }
        assert_eq!(preset("nope"), None);
    }

    /// Each real preset against the manufacturer's rows it cites, at sea-level density: the
    /// rotor speed, the thrust and the supply current (the ESC's duty turns the motor's current
    /// into the pack's: `I_supply = V_motor I_motor / V_supply`) within 10 %.
    #[test]
    fn real_presets_match_the_published_figures_they_cite() {
        for p in PUBLISHED {
            let a = preset(p.preset).unwrap();
            let w = a.motor.winding().unwrap();
            let load = a.rotor.load_nm_s2(RHO0_KG_M3);
            let v = p.throttle * p.supply_v;
            let speed = a.steady_speed_rad_s(RHO0_KG_M3, v);
            let thrust_g = a.rotor.thrust_n(RHO0_KG_M3, speed) / G0_M_S2 * 1_000.0;
            let supply_a = v * w.current_a(speed, load) / p.supply_v;
            let rpm = speed / crate::rotor::RPM_TO_RAD_S;
            for (what, model, published) in [
                ("rpm", rpm, p.rpm),
                ("thrust g", thrust_g, p.thrust_g),
                ("supply A", supply_a, p.current_a),
            ] {
                let off = (model - published) / published;
                assert!(
                    off.abs() < 0.10,
                    "{} at {} % of {} V: {what} {model:.1} against {published} ({:+.1} %)",
                    p.preset,
                    p.throttle * 100.0,
                    p.supply_v,
                    off * 100.0
                );
            }
        }
    }

    #[test]
    fn paper_lab_gain_gives_the_documented_thrust_to_weight() {
        let tw = PAPER_LAB.thrust_to_weight(RHO0_KG_M3, 1.0);
        assert!((tw - 1.6).abs() < 0.01, "{tw}");
    }

    #[test]
    fn f450_full_throttle_thrust_per_rotor_is_about_820_gram_force() {
        let per_rotor_kgf = F450_3S.steady_thrust_n(RHO0_KG_M3, 11.1) / 4.0 / G0_M_S2;
        assert!((per_rotor_kgf - 0.82).abs() < 0.02, "{per_rotor_kgf}");
    }

    #[test]
    fn validation_names_the_field_and_the_range() {
        let mut a = PAPER_LAB;
        a.rotor.radius_m = -1.0;
        let e = a.validate().unwrap_err();
        assert_eq!(e.field, AirframeField::RotorRadius);
        assert_eq!((e.min, e.max), (0.01, PAPER_LAB.arm_length_m));
        // A rotor longer than its arm overlaps its neighbours' disks.
        let mut a = PAPER_LAB;
        a.rotor.radius_m = 1.5 * a.arm_length_m;
        assert_eq!(a.validate().unwrap_err().field, AirframeField::RotorRadius);
        let mut a = PAPER_LAB;
        a.inertia_kg_m2[2] = f64::NAN;
        assert_eq!(a.validate().unwrap_err().field, AirframeField::Inertia);
        assert_eq!(
            PAPER_LAB.total_mass_kg(-0.1).unwrap_err().field,
            AirframeField::Payload
        );
        assert_eq!(PAPER_LAB.total_mass_kg(0.5), Ok(1.7));
    }

    const F450_BRUSHLESS: Airframe = F450_3S_BRUSHLESS;

    #[test]
    fn each_propulsion_reads_its_own_motor_fields() {
        assert_eq!(F450_BRUSHLESS.validate(), Ok(()));
        let mut a = F450_3S;
        a.motor.kv_rpm_per_v = Some(920.0);
        let e = a.validate().unwrap_err();
        assert_eq!(e.field, AirframeField::Kv);
        let text = e.to_string();
        assert!(
            text.contains("motor.kv_rpm_per_v = 920 is not read")
                && text.contains("propulsion = \"brushless\" reads"),
            "{text}"
        );
        let mut a = F450_BRUSHLESS;
        a.motor.resistance_ohm = None;
        let text = a.validate().unwrap_err().to_string();
        assert!(
            text.contains("motor.resistance_ohm is missing: give a value from 0.0001 to 20"),
            "{text}"
        );
        let mut a = F450_BRUSHLESS;
        a.motor.speed_per_volt = 67.6;
        assert_eq!(a.validate().unwrap_err().field, AirframeField::SpeedPerVolt);
        let mut a = F450_BRUSHLESS;
        a.motor.kv_rpm_per_v = Some(f64::NAN);
        assert_eq!(a.validate().unwrap_err().field, AirframeField::Kv);
        // A no-load drop I_0 R over a tenth of the top voltage: the motor would hardly turn.
        let mut a = F450_BRUSHLESS;
        a.motor.no_load_current_a = Some(30.0);
        let e = a.validate().unwrap_err();
        assert_eq!(e.field, AirframeField::NoLoadCurrent);
        let text = e.to_string();
        assert!(
            text.contains("= 30 A drops 7.440 V")
                && text.contains("10 % of motor.max_voltage_v = 11.1 V"),
            "{text}"
        );
        // A motor whose resistance drops most of the voltage: beyond the controller's model.
        let mut a = F450_BRUSHLESS;
        a.motor.kv_rpm_per_v = Some(6_000.0);
        a.motor.resistance_ohm = Some(0.1);
        let e = a.validate().unwrap_err();
        assert_eq!(e.problem, AirframeProblem::MotorLoad);
        assert!(
            e.to_string()
                .contains("beyond the flight controller's 0 to 50"),
            "{e}"
        );
        // A NaN is out of range, not missing.
        let mut a = F450_BRUSHLESS;
        a.mass_kg = f64::NAN;
        let text = a.validate().unwrap_err().to_string();
        assert!(text.contains("mass_kg = NaN is outside"), "{text}");
        let mut a = F450_BRUSHLESS;
        a.motor.kv_rpm_per_v = Some(f64::NAN);
        let text = a.validate().unwrap_err().to_string();
        assert!(
            text.contains("motor.kv_rpm_per_v = NaN is outside"),
            "{text}"
        );
        // A huge value is shown in exponent form, not with its 301 digits.
        let mut a = F450_BRUSHLESS;
        a.mass_kg = 1e300;
        let text = a.validate().unwrap_err().to_string();
        assert!(text.contains("mass_kg = 1e300 is outside"), "{text}");
        assert!(text.len() < 120, "{text}");
    }

    /// The brushless f450 turns at the paper preset's speed at sea level and full voltage (its
    /// resistance is chosen so), and loses less thrust with height than density alone: at
    /// 4,000 m (ISA density ratio 0.669) it keeps the share the motor equation gives (0.789), found
    /// here by bisection on `V - omega / K_v - R (I_0 + K_v c omega^2)`.
    #[test]
    fn brushless_thrust_falls_slower_than_density() {
        let isa = crate::atmosphere::Isa::standard();
        let rho4 = isa.density_kg_m3(4_000.0);
        let sigma = rho4 / RHO0_KG_M3;
        assert!((sigma - 0.669).abs() < 1e-3, "{sigma}");
        let w0 = F450_BRUSHLESS.steady_speed_rad_s(RHO0_KG_M3, 11.1);
        assert!((w0 / (67.6 * 11.1) - 1.0).abs() < 1e-3, "{w0}");
        let t0 = F450_BRUSHLESS.steady_thrust_n(RHO0_KG_M3, 11.1);
        let t4 = F450_BRUSHLESS.steady_thrust_n(rho4, 11.1);
        // By bisection on the motor equation.
        let w = F450_BRUSHLESS.motor.winding().unwrap();
        let c = F450_BRUSHLESS.rotor.load_nm_s2(rho4);
        let f = |om: f64| {
            11.1 - om / w.kv_rad_s_per_v
                - w.resistance_ohm * (w.no_load_current_a + w.kv_rad_s_per_v * c * om * om)
        };
        let (mut lo, mut hi) = (0.0, w.kv_rad_s_per_v * 11.1);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let expected = 4.0 * F450_BRUSHLESS.rotor.thrust_n(rho4, lo) / t0;
        assert!(
            (t4 / t0 - expected).abs() < 1e-9,
            "{} vs {expected}",
            t4 / t0
        );
        // The paper's law keeps exactly the density ratio; the motor keeps 0.789.
        let paper = F450_3S.steady_thrust_n(rho4, 11.1) / F450_3S.steady_thrust_n(RHO0_KG_M3, 11.1);
        assert!((paper - sigma).abs() < 1e-12);
        assert!((t4 / t0 - 0.789).abs() < 1e-3, "{} vs {sigma}", t4 / t0);
    }

    #[test]
    fn hover_balances_the_weight_by_each_law() {
        let weight = 1.45 * G0_M_S2;
        // The paper's law: the shaft power over the drive efficiency, the throttle the voltage
        // that turns the rotor at the speed that carries a quarter of the weight.
        let h = F450_3S.hover(RHO0_KG_M3, weight, 11.1).unwrap();
        let w = F450_3S.rotor.speed_for_thrust(RHO0_KG_M3, weight / 4.0);
        assert!((F450_3S.rotor.thrust_n(RHO0_KG_M3, h.speed_rad_s) - weight / 4.0).abs() < 1e-9);
        assert!((h.throttle - w / 67.6 / 11.1).abs() < 1e-12);
        let shaft = 4.0 * F450_3S.rotor.torque_nm(RHO0_KG_M3, w) * w;
        assert!((h.power_w - shaft / crate::rotor::PAPER_DRIVE_EFFICIENCY).abs() < 1e-9);
        assert!((h.battery_current_a * 11.1 - h.power_w).abs() < 1e-9);
        // Brushless: the motor's own V and I, and its voltage turns it at that speed.
        let b = F450_BRUSHLESS.hover(RHO0_KG_M3, weight, 11.1).unwrap();
        assert_eq!(b.speed_rad_s, h.speed_rad_s);
        assert!((b.power_w - 4.0 * b.motor_voltage_v * b.motor_current_a).abs() < 1e-9);
        let again = F450_BRUSHLESS.steady_speed_rad_s(RHO0_KG_M3, b.motor_voltage_v);
        assert!((again - b.speed_rad_s).abs() < 1e-9);
        // The electrical power exceeds the shaft power by the copper and no-load losses.
        let copper = 4.0 * b.motor_current_a * b.motor_current_a * 0.248;
        let iron = 4.0 * 0.5 * (b.motor_voltage_v - b.motor_current_a * 0.248);
        assert!((b.power_w - shaft - copper - iron).abs() < 1e-6, "{b:?}");
        // Higher up it needs more throttle and more power (induced power grows as 1/sqrt(rho)).
        let up = F450_BRUSHLESS.hover(0.8, weight, 11.1).unwrap();
        assert!(up.throttle > b.throttle && up.power_w > b.power_w);
        // Too heavy for the top voltage, or no pack: no hover.
        assert_eq!(F450_BRUSHLESS.hover(RHO0_KG_M3, 10.0 * weight, 11.1), None);
        assert_eq!(F450_3S.hover(RHO0_KG_M3, weight, 0.0), None);
        assert_eq!(F450_3S.hover(RHO0_KG_M3, f64::NAN, 11.1), None);
        assert!((b.endurance_min(2.2, 0.8) - 60.0 * 1.76 / b.battery_current_a).abs() < 1e-9);
    }

    #[test]
    fn thrust_gain_matches_steady_thrust() {
        let k = F450_3S.thrust_gain_n_per_kg_m3();
        let t = F450_3S.steady_thrust_n(1.1, 11.1);
        assert!((4.0 * 1.1 * k - t).abs() < 1e-9);
    }
}
