//! The failsafe monitors: the barometer's health (out of range, refused by the filter's gate,
//! or frozen while the inertial solution departs from it) and the battery (filtered voltage below
//! the critical one for a time). Each reports its cause; the controller turns a cause into the
//! `Failsafe` mode through the mode table (`crate::modes`). The link's loss is a matter of time
//! and is judged where the frames arrive (`FlightController::on_sensor`).

use crate::math::clamp;

/// Time in flight without a usable barometer sample that makes the barometer failed, s.
pub const BARO_FAULT_S: f32 = 0.3;
/// A barometer reading unchanged this long while the inertial solution departs from it by
/// `BARO_FROZEN_DEPARTURE_M` is taken as frozen, s.
pub const BARO_FROZEN_S: f32 = 0.5;
/// Departure of the inertial solution from a frozen barometer that makes it failed, m ...
pub const BARO_FROZEN_DEPARTURE_M: f32 = 0.3;
/// ... growing with the time the reading has not changed by what the inertial solution's own
/// errors can explain: a climb-rate error, m/s, ...
const BARO_FROZEN_RATE_ERROR_M_S: f32 = 0.05;
/// ... and an accelerometer-bias error, m/s^2. (A fixed 0.3 m took a quantized reading
/// that did not change for 11 s of a still hover, without noise, for a freeze: the inertial
/// solution had wandered 0.3 m, and the machine made a blind landing on a good barometer.
/// At 0.01, needed while the filter's bias walked at 0.02 m/s^2 per root second, a freeze in
/// a still hover without noise was found after 32 s, the loop's integral having crept the
/// machine 10 m up; with the walk at 0.003 the bias error is as small, and it is found at
/// 2.5 m.)
const BARO_FROZEN_BIAS_ERROR_M_S2: f32 = 0.003;

/// The departure that makes a reading unchanged for `unchanged_s` frozen, m.
pub fn frozen_departure_m(unchanged_s: f32) -> f32 {
    let t = unchanged_s.max(0.0);
    BARO_FROZEN_DEPARTURE_M
        + BARO_FROZEN_RATE_ERROR_M_S * t
        + 0.5 * BARO_FROZEN_BIAS_ERROR_M_S2 * t * t
}
/// Time below the critical voltage that makes the battery critical, s.
pub const BATTERY_LOW_S: f32 = 1.0;
/// Time constant of the battery-voltage filter, s.
const BATTERY_FILTER_S: f32 = 0.5;

/// Why the controller is in `Failsafe`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FailsafeCause {
    /// Sensor frames stopped for longer than the link timeout.
    LinkLoss,
    /// The barometer failed or froze.
    Baro,
    /// The battery is critically low.
    Battery,
}

/// The state the altitude filter should take when the barometer is found frozen: the inertial
/// solution since the reading last changed (altitude m, climb rate m/s, accelerometer bias m/s^2).
pub type InertialState = [f32; 3];

/// The barometer's health.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaroHealth {
    /// Time since the last usable sample, s.
    unusable_s: f32,
    /// Bits of the last pressure reading and how long it has not changed, s.
    last_bits: u32,
    same_s: f32,
    /// Inertial-only height above `frozen_at_m` and climb rate since the reading last changed,
    /// m and m/s (relative, so that its small steps are not lost at high altitude).
    departure_m: f32,
    inertial_rate_m_s: f32,
    /// Altitude estimate and accelerometer bias when the reading last changed, m and m/s^2.
    frozen_at_m: f32,
    bias_at_change_m_s2: f32,
    /// Latched failure.
    failed: bool,
}

/// What the filter holds now, for the freeze detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterNow {
    /// Altitude, m.
    pub altitude_m: f32,
    /// Climb rate, m/s.
    pub climb_rate_m_s: f32,
    /// Accelerometer bias, m/s^2.
    pub bias_m_s2: f32,
}

impl BaroHealth {
    /// Whether the barometer has been judged failed (latched until the next arming).
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// How long the reading has not changed, s.
    pub fn unchanged_s(&self) -> f32 {
        self.same_s
    }

    /// Follows an inertial-only solution from the moment the reading last changed, so that a
    /// frozen barometer shows as a growing departure. `pressure_bits` is the reading's bits.
    pub fn track(
        &mut self,
        pressure_bits: u32,
        plausible: bool,
        airborne: bool,
        filter: FilterNow,
        accel_up_m_s2: f32,
        dt_s: f32,
    ) {
        if !plausible || pressure_bits != self.last_bits || !airborne {
            self.last_bits = pressure_bits;
            self.same_s = 0.0;
            self.frozen_at_m = filter.altitude_m;
            self.bias_at_change_m_s2 = filter.bias_m_s2;
            self.departure_m = 0.0;
            self.inertial_rate_m_s = filter.climb_rate_m_s;
            return;
        }
        self.same_s += dt_s;
        let a = accel_up_m_s2 - self.bias_at_change_m_s2;
        self.departure_m += self.inertial_rate_m_s * dt_s + 0.5 * a * dt_s * dt_s;
        self.inertial_rate_m_s += a * dt_s;
    }

    /// Records whether this step's sample was usable (plausible and fused).
    pub fn sample(&mut self, usable: bool, dt_s: f32) {
        if usable {
            self.unusable_s = 0.0;
        } else {
            self.unusable_s += dt_s;
        }
    }

    /// On the ground nothing is judged.
    pub fn grounded(&mut self) {
        self.unusable_s = 0.0;
    }

    /// Judges the barometer in flight: `Some` the step it is found failed, holding the
    /// inertial state to adopt when it was a freeze (the filter followed the frozen reading).
    pub fn judge(&mut self) -> Option<Option<InertialState>> {
        if self.failed {
            return None;
        }
        let frozen =
            self.same_s > BARO_FROZEN_S && self.departure_m.abs() > frozen_departure_m(self.same_s);
        if self.unusable_s > BARO_FAULT_S || frozen {
            self.failed = true;
            return Some(frozen.then_some([
                self.frozen_at_m + self.departure_m,
                self.inertial_rate_m_s,
                self.bias_at_change_m_s2,
            ]));
        }
        None
    }
}

/// The battery: its filtered voltage and how long it has been critical.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BatteryMonitor {
    filtered_v: Option<f32>,
    last_v: Option<f32>,
    low_s: f32,
}

impl BatteryMonitor {
    /// One plausible reading.
    pub fn update(&mut self, v: f32, critical_v: f32, dt_s: f32) {
        let filtered = match self.filtered_v {
            Some(f) => f + (v - f) * clamp(dt_s / BATTERY_FILTER_S, 0.0, 1.0),
            None => v,
        };
        self.filtered_v = Some(filtered);
        self.last_v = Some(v);
        if filtered < critical_v {
            self.low_s += dt_s;
        } else {
            self.low_s = 0.0;
        }
    }

    /// The filtered voltage, V, once one was read.
    pub fn voltage(&self) -> Option<f32> {
        self.filtered_v
    }

    /// The lowest and highest of the filtered voltage and the latest reading, V: what the
    /// preflight checks judge (the filter lags a pack changed a moment ago; the latest reading
    /// alone would pass a spike).
    pub fn range(&self) -> Option<(f32, f32)> {
        let f = self.filtered_v?;
        let v = self.last_v.unwrap_or(f);
        Some((f.min(v), f.max(v)))
    }

    /// Whether the battery has been below its critical voltage for `BATTERY_LOW_S`.
    pub fn critical(&self) -> bool {
        self.low_s > BATTERY_LOW_S
    }

    /// A new flight: the timer starts again (the voltage is kept).
    pub fn restart_timer(&mut self) {
        self.low_s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(h: f32) -> FilterNow {
        FilterNow {
            altitude_m: h,
            climb_rate_m_s: 0.0,
            bias_m_s2: 0.0,
        }
    }

    #[test]
    fn a_frozen_reading_fails_only_once_the_inertial_solution_departs() {
        let mut b = BaroHealth::default();
        // Frozen while still: the departure stays zero, nothing is judged.
        for _ in 0..1000 {
            b.track(42, true, true, still(10.0), 0.0, 0.004);
            b.sample(true, 0.004);
            assert_eq!(b.judge(), None);
        }
        // Frozen while the machine climbs at 1 m/s^2: judged failed, with the inertial state.
        let mut got = None;
        for _ in 0..1000 {
            b.track(42, true, true, still(10.0), 1.0, 0.004);
            if let Some(x) = b.judge() {
                got = Some(x);
                break;
            }
        }
        let state = got.expect("judged failed").expect("as a freeze");
        assert!(
            state[0] > 10.0 + BARO_FROZEN_DEPARTURE_M && state[1] > 0.0,
            "{state:?}"
        );
        assert!(b.failed() && b.judge().is_none(), "latched, reported once");
    }

    /// A still hover whose quantized reading does not change for a minute, with an inertial
    /// solution that wanders as a real one does (a climb-rate error of 2 cm/s and a bias error
    /// of 2 mm/s^2), is not a freeze; a landing descent at 0.5 m/s on a frozen reading is found
    /// within a second.
    #[test]
    fn a_steady_reading_is_not_a_freeze_but_a_descent_on_one_is() {
        let mut b = BaroHealth::default();
        let dt = 0.004;
        b.track(7, true, true, still(10.0), 0.0, dt);
        let mut wander = FilterNow {
            climb_rate_m_s: 0.02,
            ..still(10.0)
        };
        wander.bias_m_s2 = -0.002;
        b.track(8, true, true, wander, 0.0, dt);
        for _ in 0..15_000 {
            b.track(8, true, true, wander, 0.0, dt);
            b.sample(true, dt);
            assert_eq!(b.judge(), None, "judged frozen after {} s", b.unchanged_s());
        }
        let mut b = BaroHealth::default();
        let sinking = FilterNow {
            climb_rate_m_s: -0.5,
            ..still(10.0)
        };
        b.track(7, true, true, sinking, 0.0, dt);
        let mut found = None;
        for k in 0..1000 {
            b.track(7, true, true, sinking, 0.0, dt);
            if b.judge().is_some() {
                found = Some(k as f32 * dt);
                break;
            }
        }
        let t = found.expect("a descent on a frozen reading is found");
        assert!(t < 1.0, "found after {t} s");
    }

    #[test]
    fn the_battery_is_critical_after_its_time_below_the_limit() {
        let mut m = BatteryMonitor::default();
        let mut t = 0.0;
        while !m.critical() {
            m.update(9.0, 9.4, 0.01);
            t += 0.01;
            assert!(t < 2.0);
        }
        assert!(t >= BATTERY_LOW_S);
        m.update(11.0, 9.4, 1.0);
        assert!(!m.critical());
    }
}
