//! Airframe parameters, their validation, and the built-in presets.
//!
//! The quadcopter is in the "+" arrangement of the paper's Fig. 1 and eq. (2): rotor 1 on +x,
//! 2 on +y, 3 on -x, 4 on -y (body axes x forward, y left, z up); rotors 1 and 3 turn clockwise
//! seen from above, 2 and 4 counter-clockwise.

use serde::{Deserialize, Serialize};

use crate::rotor::{Motor, Rotor};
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
            Self::DragArea => "drag_area_m2",
            Self::Payload => "payload_kg",
        }
    }
}

/// An airframe parameter outside its allowed range.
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
}

impl core::fmt::Display for AirframeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} = {} is outside the allowed range {} to {}",
            self.field.name(),
            self.value,
            self.min,
            self.max
        )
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
        })
    }
}

/// Largest payload any airframe is asked to carry, kg.
pub const MAX_PAYLOAD_KG: f64 = 100.0;

/// The yaw arm (`rotor.radius_m * torque_coefficient / thrust_coefficient`) as a share of the
/// arm length that the controller flies (about 0.07 on the presets): outside it the yaw loop's
/// torques map to rotor thrusts wrong by more than a factor of ten.
pub const YAW_ARM_SHARE: (f64, f64) = (0.005, 0.5);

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
        check_range(F::SpeedPerVolt, self.motor.speed_per_volt, 0.1, 10_000.0)?;
        check_range(F::MotorTimeConstant, self.motor.time_constant_s, 1e-3, 2.0)?;
        check_range(F::MaxVoltage, self.motor.max_voltage_v, 0.1, MAX_VOLTAGE_V)?;
        for d in self.drag_area_m2 {
            check_range(F::DragArea, d, 0.0, 50.0)?;
        }
        Ok(())
    }

    /// Total mass with a payload, kg (the payload is checked against `0..=MAX_PAYLOAD_KG`).
    pub fn total_mass_kg(&self, payload_kg: f64) -> Result<f64, AirframeError> {
        check_range(AirframeField::Payload, payload_kg, 0.0, MAX_PAYLOAD_KG)?;
        Ok(self.mass_kg + payload_kg)
    }

    /// Steady thrust of all four rotors at a control voltage and density, N (eq. 5 with the
    /// motor's steady speed).
    pub fn steady_thrust_n(&self, density_kg_m3: f64, voltage_v: f64) -> f64 {
        4.0 * self
            .rotor
            .thrust_n(density_kg_m3, self.motor.steady_speed_rad_s(voltage_v))
    }

    /// Thrust of one rotor per unit density at full voltage, N per kg/m^3: the one number the
    /// flight controller needs to turn a thrust into a throttle (`T = rho k throttle^2`).
    pub fn thrust_gain_n_per_kg_m3(&self) -> f64 {
        self.rotor
            .thrust_n(1.0, self.motor.steady_speed_rad_s(self.motor.max_voltage_v))
    }

    /// Thrust-to-weight ratio at full voltage with a payload at a density (standard gravity).
    pub fn thrust_to_weight(&self, density_kg_m3: f64, payload_kg: f64) -> f64 {
        self.steady_thrust_n(density_kg_m3, self.motor.max_voltage_v)
            / ((self.mass_kg + payload_kg) * G0_M_S2)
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
    rotor: Rotor {
        radius_m: 0.127,
        thrust_coefficient: 0.5,
        torque_coefficient: 0.0655,
    },
    motor: Motor {
        speed_per_volt: 26.3,
        time_constant_s: 0.05,
        max_voltage_v: 5.0,
    },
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
    rotor: Rotor {
        radius_m: 0.127,
        thrust_coefficient: 0.0142,
        torque_coefficient: 0.00186,
    },
    motor: Motor {
        speed_per_volt: 67.6,
        time_constant_s: 0.04,
        max_voltage_v: 11.1,
    },
    drag_area_m2: [0.04, 0.04, 0.08],
};

/// The built-in presets by name.
pub const PRESETS: [(&str, &Airframe); 2] = [("paper-lab", &PAPER_LAB), ("f450-3s", &F450_3S)];

/// The preset of that name.
pub fn preset(name: &str) -> Option<&'static Airframe> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, a)| *a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::RHO0_KG_M3;

    #[test]
    fn presets_are_valid() {
        for (name, a) in PRESETS {
            assert_eq!(a.validate(), Ok(()), "{name}");
            assert_eq!(preset(name), Some(a));
        }
        assert_eq!(preset("nope"), None);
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

    #[test]
    fn thrust_gain_matches_steady_thrust() {
        let k = F450_3S.thrust_gain_n_per_kg_m3();
        let t = F450_3S.steady_thrust_n(1.1, 11.1);
        assert!((4.0 * 1.1 * k - t).abs() < 1e-9);
    }
}
