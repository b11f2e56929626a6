//! The failsafe monitor: attitude lost, barometer, battery and IMU faults, each entering its
//! failsafe; and the in-flight ceiling refinement.

use super::*;
use crate::math::Bounds;

/// Tilt cosine below which the attitude counts as lost (60 degrees): the target is always
/// level, and no gust or manoeuvre of this controller comes near it.
pub(super) const TERMINATE_TILT_COS: f32 = 0.5;

/// The specific force's cosine to the body's thrust axis below which, the force at least
/// `LYING_FORCE_SHARE` of 1 g (not a fall), the machine lies on something, tipped (45
/// degrees) ...
pub(super) const LYING_TILT_COS: f32 = 0.707;

/// ... (share of 1 g), while the climb rate reads slower than this, m/s: the drag of a fall
/// tips the specific force off the thrust axis too (a machine a link silence had left tipped
/// 65 degrees, falling at 14 m/s by its estimate, was disarmed 3.4 m up).
pub(super) const LYING_FORCE_SHARE: f32 = 0.5;

/// See [`LYING_FORCE_SHARE`], m/s.
pub(super) const LYING_MAX_CLIMB_M_S: f32 = 3.0;

/// A machine that lands tipped over, its estimate left wrong by a silence, fights the ground
/// with its rotors: one at full command, another at idle. In a landing or a failsafe's
/// descent below this height by the barometer's filter, m, ...
pub(super) const THRASH_AGL_M: f32 = 0.5;

/// ... that fight for this long in all (the time without it counting back at a quarter of the
/// rate) terminates the flight, s: the F450 after `link-loss@8..13` lay at 50 to 78 degrees,
/// its estimate level and reading a climb of 0.5 to 2.6 m/s, its motors at 1.0 and 0.08, for
/// the rest of a 200 s run.
pub(super) const THRASH_AFTER_S: f32 = 1.5;

/// Time tipped past it (less a quarter of the time level since) before the flight is
/// terminated, s.
pub(super) const TERMINATE_AFTER_S: f32 = 1.0;

/// Flight termination's timers: the time tipped past [`TERMINATE_TILT_COS`] and the time the
/// mixer has fought at its whole spread at the ground, s, each counting back at a quarter of
/// the rate while it is not so.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct TerminationWatch {
    tipped_s: f32,
    thrashing_s: f32,
}

impl TerminationWatch {
    /// One step in flight: whether the flight is to be terminated now.
    pub(super) fn step(&mut self, tipped: bool, thrashing: bool, dt: f32) -> bool {
        let count = |t: f32, on: bool| {
            if on {
                t + dt
            } else {
                (t - 0.25 * dt).at_least(0.0)
            }
        };
        self.tipped_s = count(self.tipped_s, tipped);
        self.thrashing_s = count(self.thrashing_s, thrashing);
        self.tipped_s >= TERMINATE_AFTER_S || self.thrashing_s >= THRASH_AFTER_S
    }
}

impl FlightController {
    /// The fault detectors and the in-flight ceiling refinement.
    pub(super) fn supervise(&mut self, dt: f32) {
        if !self.airborne() {
            self.baro.grounded();
            self.termination = TerminationWatch::default();
            return;
        }
        // Flight termination on a lost attitude: tipped past `TERMINATE_TILT_COS` for
        // `TERMINATE_AFTER_S` in all, the time level again counting back at a quarter of the
        // rate (PX4's failure detector: 60 degrees for 0.3 s). A tumbling machine passes level
        // on every turn, so a timer that restarted there would never end; a machine the
        // controller is bringing back from 80 degrees (a motor weakened to 71 % at take-off) is
        // past 60 for about half a second, once.
        // A machine lying tilted on something is tipped too, whatever its estimate says: in the
        // air the specific force lies along the thrust axis (but for drag, 20 degrees off in a
        // gale), so not falling and more than 45 degrees off it, something else carries the
        // machine (a link silence had left the estimate level on a wreck lying at 60 degrees,
        // which hopped on its rotors for minutes with its motors at full command).
        // (The climb rate only while the barometer holds it: in a blind descent the inertial
        // climb rate of a wreck struck at 12.9 m/s, the impact clipped, drifted from -4.5 to
        // +20 m/s while it lay rolled 53 to 87 degrees with two motors at full command, armed
        // for minutes: an outside tester, twenty-third session.)
        let lying = !self.imu_missing
            && (self.baro.failed() || self.altitude.climb_rate_m_s().abs() < LYING_MAX_CLIMB_M_S)
            && self.last_sensor.is_some_and(|s| {
                let [ax, ay, az] = s.accel_m_s2;
                let norm = sqrt(ax * ax + ay * ay + az * az);
                norm > LYING_FORCE_SHARE * G0 && az < LYING_TILT_COS * norm
            });
        let tipped = self.attitude.tilt_cosine() < TERMINATE_TILT_COS || lying;
        let (lo, hi) = self
            .motor
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &m| {
                (lo.at_most(m), hi.at_least(m))
            });
        let thrashing = matches!(self.mode, FlightMode::Land | FlightMode::Failsafe)
            && self.failsafe_hold_s <= 0.0
            && !self.baro.failed()
            && self.altitude.altitude_m() - self.home_msl_m < THRASH_AGL_M
            && hi >= 0.98
            && lo <= IDLE_COMMAND + 0.02;
        if self.termination.step(tipped, thrashing, dt)
            && self.apply(ModeEvent::AttitudeLost).is_ok()
        {
            log_warn!("attitude lost: tipped past 60 degrees, flight terminated");
            self.status.set(Status::ATTITUDE_LOST, true);
            return;
        }
        if let Some(frozen) = self.baro.judge() {
            if let Some([h, v, bias]) = frozen {
                // The filter followed the frozen reading; the inertial solution did not.
                self.altitude.set_state(h, v, bias);
                if self.baro.start_unknown() {
                    // Nor did it know the climb rate it started from.
                    self.climb_unknown = true;
                }
            }
            self.enter_failsafe(FailsafeCause::Baro);
        }
        if self.baro.failed() && !self.altitude.is_initialised() {
            // A restart waiting for a barometer that has failed since: nothing will start it,
            // so the inertial solution goes on from before it.
            self.altitude.resume();
            self.climb_unknown = true;
        } else if !self.baro.failed() {
            self.climb_unknown = false;
        }
        if self.battery.critical() {
            self.enter_failsafe(FailsafeCause::Battery);
        }
        if self.imu_missing_s >= crate::failsafe::IMU_LOST_S && !self.imu_lost {
            self.imu_lost = true;
            self.enter_failsafe(FailsafeCause::Imu);
        }
        if self.mode == FlightMode::Failsafe {
            self.failsafe_hold_s -= dt;
        }
        self.refine_s += dt;
        if self.refine_s >= REFINE_EVERY_S {
            self.refine_s = 0.0;
            let tf = self.thrust().thrust_factor();
            let mass = self.clamped_mass_kg(self.hover_ceiling.mass_kg());
            let sigma = self.hover_ceiling.relative_uncertainty();
            self.ceiling.refine(&self.params, mass, sigma, tf);
            if matches!(self.mode, FlightMode::Takeoff | FlightMode::Hold) {
                self.setpoint_msl_m = self.guarded_setpoint(self.requested_agl_m);
            }
        }
    }

    /// Enters (or escalates) a failsafe: hold where it is for `failsafe_hold_s`, then land; a
    /// battery failsafe, or one that finds a landing under way, lands at once. A running hold is
    /// not restarted; the newest cause is the one reported.
    pub(super) fn enter_failsafe(&mut self, cause: FailsafeCause) {
        if self.failsafe == Some(FailsafeCause::Battery) {
            // The battery's landing goes on, but the status still tells the new fault (a
            // barometer failed in it was not reported, and its blind descent read as a
            // landing on the barometer).
            self.set_failsafe_status();
            return;
        }
        let entering = self.mode != FlightMode::Failsafe;
        if self.failsafe != Some(cause) {
            log_warn!("failsafe: {} in mode {}", cause, self.mode);
        }
        if let Ok(actions) = self.apply(ModeEvent::Failsafe) {
            if entering {
                self.setpoint_msl_m = self.altitude.altitude_m();
                if actions.hold == Some(false) {
                    self.failsafe_hold_s = 0.0;
                }
            }
        }
        if matches!(cause, FailsafeCause::Battery | FailsafeCause::Imu) {
            // No hold: the battery has no time to give, and without rates the attitude is held
            // open loop (it drifts).
            self.failsafe_hold_s = 0.0;
        }
        self.failsafe = Some(cause);
        self.set_failsafe_status();
    }

    pub(super) fn set_failsafe_status(&mut self) {
        self.status.set(
            Status::LINK_LOST,
            self.failsafe == Some(FailsafeCause::LinkLoss),
        );
        self.status.set(Status::BARO_FAULT, self.baro.failed());
        self.status.set(
            Status::BATTERY_CRITICAL,
            self.failsafe == Some(FailsafeCause::Battery),
        );
        self.status.set(Status::IMU_LOST, self.imu_lost);
    }
}
