//! The preflight checks of arming: whether the flight could be controlled (safety invariant I5).
//! Pure: the parameters, the battery reading and the ceiling estimate in, a refusal with its
//! reason out. The controller arms only when they pass.

use aloft_shared::protocol::RejectReason;

use aloft_shared::ceiling::Ceiling;

use crate::ceiling::CeilingEstimate;
use crate::params::{inertia_plausible, Params};
use crate::thrust::BATTERY_MAX_SHARE;

/// Why the machine may not arm now, if it may not: sensors not ready (no battery reading, no
/// field estimate), `battery_v` the lowest and highest of its filtered and latest readings; a
/// vehicle model whose inertia is not that of its mass and size, whose rotor disks do not fit
/// its arms, or whose motors are too slow for the attitude loop; a field the altimeter cannot read (the barometer with this QNH beyond the
/// atmosphere table's ends, where it reads no motion: a QNH of 85 kPa set at sea level armed,
/// read -1,000 m fixed and flew away); a battery outside the airframe's range (below
/// `battery_critical_v`, above 1.2 x `battery_nominal_v`), or a thrust at the field below the
/// service margin.
pub fn check(
    params: &Params,
    battery_v: Option<(f32, f32)>,
    estimate: &CeilingEstimate,
    altimeter_covers_field: bool,
) -> Result<(), RejectReason> {
    if vehicle_out_of_range(params).is_some() || !altimeter_covers_field {
        return Err(RejectReason::OutOfRange);
    }
    let Some((lowest, highest)) = battery_v else {
        return Err(RejectReason::SensorsNotReady);
    };
    if lowest < params.battery_critical_v {
        return Err(RejectReason::BatteryLow);
    }
    // A reading at the sensor's full scale is a pack of that voltage or more, whatever the
    // nominal voltage allows (told a nominal 57.3 V, a 3S airframe armed on an 82.8 V pack that
    // read 65.5 V, and no command could hold its motors below their full voltage: it climbed
    // 3,420 m past its 170 m; verify seed 212666, flight 50).
    if highest > BATTERY_MAX_SHARE * params.battery_nominal_v
        || highest >= aloft_shared::protocol::counts::BATTERY_FULL_SCALE_V
    {
        return Err(RejectReason::BatteryHigh);
    }
    match estimate {
        // Without the service margin at the field it could hover but not manoeuvre, nor hold
        // against a downdraft: refused as well (lower `service_margin` to fly so).
        Some(Ceiling::CannotLift { .. } | Ceiling::Reached { service: None, .. }) => {
            Err(RejectReason::CannotLift)
        }
        None => Err(RejectReason::SensorsNotReady),
        Some(Ceiling::Reached { .. }) => Ok(()),
    }
}

/// The first of the vehicle model's checks behind [`RejectReason::OutOfRange`] that `params`
/// fail, in words (the wire carries only the code; a host names the check from the parameters
/// it sent), or `None` when the vehicle is plausible (the field's altimeter check aside).
pub fn vehicle_out_of_range(params: &Params) -> Option<&'static str> {
    if !inertia_plausible(params) {
        Some(
            "the inertia is not that of a multirotor of this mass and arm length (0.02 to 1 \
             times m L^2 in roll and pitch, 0.04 to 2 in yaw)",
        )
    } else if !disk_plausible(params) {
        Some("a rotor disk is larger than a circle of the arm length's radius")
    } else if !yaw_arm_plausible(params) {
        Some("the yaw arm is outside 0.005 to 0.5 times the arm length")
    } else if !motors_fast_enough(params) {
        Some("the motor time constant is above 0.12 s, too slow for the attitude loop")
    } else {
        None
    }
}

/// Whether the rotor disks fit the arms of an X quadrotor: a rotor's radius at most the arm
/// length (adjacent rotors are `L sqrt 2` apart; some overlap is built, none of this size), or a
/// disk area of 0 (the inflow compensation off). A disk of 10 m^2 on a 0.225 m arm, accepted,
/// made the inflow compensation command full thrust in a descent and the machine climbed to
/// 1,460 m.
pub fn disk_plausible(params: &Params) -> bool {
    let a = params.disk_area_m2;
    let l = params.arm_length_m;
    a == 0.0 || (a > 0.0 && a <= core::f32::consts::PI * l * l)
}

/// Slowest motor time constant the attitude loop holds a frame with, s. Its natural frequency is
/// at least 12 rad/s (`flight/control.rs`), and a rotor lagging much past a tenth of its period cannot
/// follow it: an F450 whose motors took 0.16 s (in range, accepted) rocked, tipped past 60
/// degrees in a 5 m/s wind and hit the ground at 12 m/s; with 0.14 s a paper-lab and a 7-inch
/// touched down at 0.7 to 0.9 m/s after a weak motor in gusts. At 0.12 s all four presets flew
/// gusts of 10 m/s and a motor at 75 % and landed at 0.27 m/s or less.
pub const MAX_MOTOR_TIME_CONSTANT_S: f32 = 0.12;

/// Whether the motors are quick enough for the attitude loop ([`MAX_MOTOR_TIME_CONSTANT_S`]).
/// A time constant told far above the motors' own also misleads the loop (told 2 s, a machine
/// on 0.04 s motors cut its thrust by half for a landing begun 0.1 m up, and hit at 1.1 m/s).
pub fn motors_fast_enough(params: &Params) -> bool {
    params.motor_time_constant_s <= MAX_MOTOR_TIME_CONSTANT_S
}

/// Whether the rotors' reaction torque per unit thrust is that of a propeller on this frame:
/// `c_Q R / c_T` is about 0.07 of the arm length on the presets; outside 0.005 to 0.5 of it
/// the yaw loop's torques map to rotor thrusts wrong by more than a factor of ten (a yaw arm
/// of 1e-5 m, in range, turned every yaw correction into full differential thrust: the motors
/// alternated between idle and full and the machine climbed on in `land`).
pub fn yaw_arm_plausible(params: &Params) -> bool {
    let r = params.yaw_arm_m / params.arm_length_m;
    let (lo, hi) = aloft_shared::airframe::YAW_ARM_SHARE;
    (lo as f32..=hi as f32).contains(&r)
}

#[cfg(test)]
mod tests {
    use super::*;

    use aloft_shared::ceiling::Limit;

    const FLIES: CeilingEstimate = Some(Ceiling::Reached {
        absolute: Limit::Msl(3_000.0),
        service: Some(Limit::Msl(2_000.0)),
        thrust_to_weight: 1.6,
    });

    #[test]
    fn each_vehicle_check_is_named() {
        let p = Params::for_airframe(&aloft_shared::airframe::F450_3S);
        assert_eq!(vehicle_out_of_range(&p), None);
        let named = |f: fn(&mut Params), word: &str| {
            let mut q = p;
            f(&mut q);
            let got = vehicle_out_of_range(&q);
            assert!(got.is_some_and(|w| w.contains(word)), "{word}: {got:?}");
            assert_eq!(
                check(&q, Some((11.1, 11.1)), &FLIES, true),
                Err(RejectReason::OutOfRange)
            );
        };
        named(|q| q.inertia_kg_m2[0] = 1e-6, "inertia");
        named(|q| q.disk_area_m2 = 10.0, "disk");
        named(|q| q.yaw_arm_m = 1e-5, "yaw arm");
        named(|q| q.motor_time_constant_s = 0.2, "time constant");
    }

    #[test]
    fn each_check_refuses_with_its_reason() {
        let p = Params::for_airframe(&aloft_shared::airframe::F450_3S);
        assert_eq!(check(&p, Some((11.1, 11.1)), &FLIES, true), Ok(()));
        assert_eq!(
            check(&p, Some((11.1, 11.1)), &FLIES, false),
            Err(RejectReason::OutOfRange)
        );
        let mut big = p;
        big.disk_area_m2 = 10.0;
        assert_eq!(
            check(&big, Some((11.1, 11.1)), &FLIES, true),
            Err(RejectReason::OutOfRange)
        );
        big.disk_area_m2 = 0.0;
        assert_eq!(check(&big, Some((11.1, 11.1)), &FLIES, true), Ok(()));
        let mut yawless = p;
        yawless.yaw_arm_m = 1e-5;
        assert_eq!(
            check(&yawless, Some((11.1, 11.1)), &FLIES, true),
            Err(RejectReason::OutOfRange)
        );
        assert_eq!(
            check(&p, None, &FLIES, true),
            Err(RejectReason::SensorsNotReady)
        );
        assert_eq!(
            check(&p, Some((9.0, 11.1)), &FLIES, true),
            Err(RejectReason::BatteryLow)
        );
        assert_eq!(
            check(&p, Some((11.1, 13.5)), &FLIES, true),
            Err(RejectReason::BatteryHigh)
        );
        // A saturated reading is refused whatever the nominal voltage would allow.
        let high = Params {
            battery_nominal_v: 57.3,
            battery_critical_v: 40.0,
            ..p
        };
        let full = aloft_shared::protocol::counts::BATTERY_FULL_SCALE_V;
        assert_eq!(
            check(&high, Some((60.0, full)), &FLIES, true),
            Err(RejectReason::BatteryHigh)
        );
        assert!(check(&high, Some((60.0, full - 0.001)), &FLIES, true).is_ok());
        let thin = Some(Ceiling::Reached {
            absolute: Limit::Msl(3_000.0),
            service: None,
            thrust_to_weight: 1.1,
        });
        assert_eq!(
            check(&p, Some((11.1, 11.1)), &thin, true),
            Err(RejectReason::CannotLift)
        );
        let mut slow = p;
        slow.motor_time_constant_s = 0.16;
        assert_eq!(
            check(&slow, Some((11.1, 11.1)), &FLIES, true),
            Err(RejectReason::OutOfRange)
        );
        slow.motor_time_constant_s = MAX_MOTOR_TIME_CONSTANT_S;
        assert_eq!(check(&slow, Some((11.1, 11.1)), &FLIES, true), Ok(()));
        let mut odd = p;
        odd.inertia_kg_m2[1] = 1.28;
        assert_eq!(
            check(&odd, Some((11.1, 11.1)), &FLIES, true),
            Err(RejectReason::OutOfRange)
        );
    }
}
