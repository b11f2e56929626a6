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
/// vehicle model whose inertia is not that of its mass and size, or whose rotor disks do not fit
/// its arms; a field the altimeter cannot read (the barometer with this QNH beyond the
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
    if !inertia_plausible(params)
        || !disk_plausible(params)
        || !yaw_arm_plausible(params)
        || !altimeter_covers_field
    {
        return Err(RejectReason::OutOfRange);
    }
    let Some((lowest, highest)) = battery_v else {
        return Err(RejectReason::SensorsNotReady);
    };
    if lowest < params.battery_critical_v {
        return Err(RejectReason::BatteryLow);
    }
    if highest > BATTERY_MAX_SHARE * params.battery_nominal_v {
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
        let thin = Some(Ceiling::Reached {
            absolute: Limit::Msl(3_000.0),
            service: None,
            thrust_to_weight: 1.1,
        });
        assert_eq!(
            check(&p, Some((11.1, 11.1)), &thin, true),
            Err(RejectReason::CannotLift)
        );
        let mut odd = p;
        odd.inertia_kg_m2[1] = 1.28;
        assert_eq!(
            check(&odd, Some((11.1, 11.1)), &FLIES, true),
            Err(RejectReason::OutOfRange)
        );
    }
}
