//! The ceiling guard: the altitude setpoint for a request, never above the service ceiling less
//! a margin.

use super::*;
use crate::math::Bounds;

/// Fastest the ceiling guard's limit rises while it clamps, m/s (0.2 before the full-thrust
/// check, which now stops the climb the slow rise guarded against: a machine told 0.5 kg heavy
/// at 6,400 m crept up 134 m in 300 s of a 3,696 m service ceiling) ...
pub(super) const GUARD_RISE_M_S: f32 = 1.0;

/// ... and falls, m/s (the battery's sag at full thrust dips the estimate for a second or two).
pub(super) const GUARD_FALL_M_S: f32 = 1.0;

/// Lowest height above the take-off point the ceiling guard holds a machine at, m: an estimate
/// refined in flight at a 10,000 m field swung the service ceiling down to 5 m above it, and
/// the guard took the hold to the ground at 2 m/s.
pub(super) const GUARD_FLOOR_AGL_M: f32 = 3.0;

/// Time a climb at full thrust must read a thrust-to-weight below the service margin (the
/// low-passed specific force over gravity) before the ceiling guard holds the machine where it
/// is, s: full thrust measures the mass the model only estimates (an F450 with 0.5 kg told 0 kg,
/// from a 6,400 m field, climbed its whole 200 m request at full thrust, 100 m past its service
/// ceiling, as the hover estimator learns nothing while the thrust saturates).
pub(super) const FULL_THRUST_S: f32 = 1.0;

/// Dead band of the ceiling guard's limit about the estimate, m.
pub(super) const GUARD_DEADBAND_M: f32 = 2.0;

/// What the ceiling guard needs to know of the machine and its estimate, m above mean sea level.
#[derive(Clone, Copy, Debug)]
pub(super) struct GuardInput {
    /// The altitude asked for.
    pub(super) wanted_msl_m: f32,
    /// Whether the ceiling estimator has an estimate at all.
    pub(super) estimated: bool,
    /// The service ceiling the guard keeps below ([`CeilingEstimator::guard_service_msl_m`]);
    /// `None` with an estimate: the margin is met nowhere above the field.
    pub(super) service_msl_m: Option<f32>,
    /// The altitude estimate and the take-off point.
    pub(super) altitude_msl_m: f32,
    pub(super) home_msl_m: f32,
}

/// The ceiling guard's state: where it holds a machine whose estimate found no margin, its
/// limit while it clamps, and the full-thrust check's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct CeilingGuard {
    /// Where the guard holds the machine since the estimate found the service margin met
    /// nowhere above the field, m above mean sea level (`None`: it is met).
    no_margin_msl_m: Option<f32>,
    /// The limit while it clamps the setpoint, m above mean sea level: it only falls until the
    /// request is below it again.
    limit_msl_m: Option<f32>,
    /// How long a climb at full thrust has read a thrust-to-weight below the service margin,
    /// s, and where the guard then holds the machine, m above mean sea level.
    short_s: f32,
    full_thrust_msl_m: Option<f32>,
}

impl CeilingGuard {
    /// The altitude setpoint for a request above the take-off point, with the ceiling guard:
    /// never above the service ceiling less a margin (the lower of the refined estimate's and
    /// the configured mass's, [`CeilingEstimator::guard_service_msl_m`]). Should the estimate, refined in flight,
    /// find the margin met nowhere above the field (or no lift at all), the machine climbs no
    /// higher than where it was then: the margin is largest low down. (It used to fall back to
    /// the absolute ceiling: an F450 with 0.5 kg from a 6,400 m field, 99 m below its service
    /// ceiling, learnt a few grams more at the clamp and climbed on at full throttle, 100 m past
    /// it, found by an outside tester.) While the guard clamps, its limit rises no faster than
    /// [`GUARD_RISE_M_S`]: the estimate refined at the clamp learns its mass while braking and
    /// climbing at full thrust, and a limit that followed it up walked the same machine 90 m
    /// past its service ceiling in a minute. It falls no faster than [`GUARD_FALL_M_S`]: held
    /// at its lowest instead, a limit pulled down by a battery sagging at full thrust took a
    /// machine back to the ground in hold.
    /// Returns the setpoint and whether it is clamped below the request.
    pub(super) fn setpoint(&mut self, x: &GuardInput) -> (f32, bool) {
        let wanted = x.wanted_msl_m;
        let estimated = match (x.estimated, x.service_msl_m) {
            (_, Some(service)) => {
                self.no_margin_msl_m = None;
                service - CEILING_GUARD_M
            }
            (false, _) => f32::MAX,
            _ => {
                let here = x.altitude_msl_m.at_least(x.home_msl_m);
                *self.no_margin_msl_m.get_or_insert(here)
            }
        };
        let estimated = self
            .full_thrust_msl_m
            .map_or(estimated, |h| estimated.at_most(h));
        // A clamp that begins starts where the machine is (or is asked to be, if lower) and
        // falls from there at the guard's rate: started at the estimate, it dropped the
        // setpoint 7 m in one step each time an estimate that swung let go and caught on again.
        let held = self
            .limit_msl_m
            .unwrap_or_else(|| estimated.at_least(wanted.at_most(x.altitude_msl_m)));
        // Within its dead band the limit stays put: an estimate at a 10,000 m field swinging
        // 10 m about the hold dragged the setpoint up and down and the thrust between 65 %
        // and full.
        let limit = if (estimated - held).abs() <= GUARD_DEADBAND_M {
            held
        } else {
            clamp(
                estimated,
                held - GUARD_FALL_M_S * REFINE_EVERY_S,
                held + GUARD_RISE_M_S * REFINE_EVERY_S,
            )
        };
        let clamped = wanted > limit;
        self.limit_msl_m = clamped.then_some(limit);
        // Never into the ground: the margin is largest low down, but a hold is no landing.
        let setpoint = if clamped {
            limit
                .at_least(x.home_msl_m + GUARD_FLOOR_AGL_M)
                .at_most(wanted)
        } else {
            wanted
        };
        // Clamped as the status says only when the setpoint is below the request (a request
        // under the floor was flagged clamped and warned "held below the 2 m asked").
        (setpoint, clamped && setpoint < wanted)
    }

    /// The full-thrust check, each control step: `short`, whether this step climbs at full
    /// thrust on a thrust-to-weight below the service margin; `here_m`, the altitude. Held
    /// for [`FULL_THRUST_S`], the guard holds the machine no higher than where it is; returns
    /// whether that limit fell (the setpoint is to be guarded again).
    pub(super) fn full_thrust(&mut self, short: bool, here_m: f32, dt: f32) -> bool {
        self.short_s = if short { self.short_s + dt } else { 0.0 };
        if self.short_s >= FULL_THRUST_S && self.full_thrust_msl_m.is_none_or(|h| here_m < h) {
            self.full_thrust_msl_m = Some(here_m);
            true
        } else {
            false
        }
    }
}

impl FlightController {
    /// The altitude setpoint for a request above the take-off point, with the ceiling guard
    /// ([`CeilingGuard::setpoint`]); the status tells whether it clamps.
    pub(super) fn guarded_setpoint(&mut self, altitude_agl_m: f32) -> f32 {
        let (setpoint, clamped) = self.guard.setpoint(&GuardInput {
            wanted_msl_m: self.home_msl_m + altitude_agl_m,
            estimated: self.ceiling.estimate.is_some(),
            service_msl_m: self.ceiling.guard_service_msl_m(),
            altitude_msl_m: self.altitude.altitude_m(),
            home_msl_m: self.home_msl_m,
        });
        self.status.set(Status::SETPOINT_CLAMPED, clamped);
        setpoint
    }
}
