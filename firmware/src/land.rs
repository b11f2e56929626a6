//! The land detector: when a descent has reached the ground, for the normal landing (on the
//! barometer's altitude and climb rate) and for the blind descent of a barometer failsafe (on
//! the accelerometer alone).
//!
//! It never disarms on one sign alone. Either kind of landing first suspects the ground (still
//! and low; or, blind, a touchdown jolt or a long stillness), then probes it: the thrust ramps to
//! idle, and the motors stay at idle for [`CONFIRM_S`]. In the air at idle the machine falls at
//! nearly `g`, which the accelerometer reads as a large downward acceleration within a few
//! milliseconds; on the ground the ground carries it and the accelerometer reads 1 g. Any fall
//! during the probe or the confirmation means it was not the ground: the descent resumes and the
//! detector starts again. So disarming needs the machine to have been carried by something other
//! than its rotors, at idle, for `CONFIRM_S` (PX4's land detector also needs its "maybe landed"
//! and "ground contact" stages to hold for a time before "landed").

use crate::math::clamp;

/// Still (|climb rate| below this, m/s) and low makes a normal landing suspect the ground.
const STILL_RATE_M_S: f32 = 0.1;
/// Height above the take-off point under which a still machine may be on the ground, m.
const STILL_BELOW_AGL_M: f32 = 1.5;
/// Time still and low before the probe starts, s.
const STILL_S: f32 = 0.3;
/// Stillness without the accelerometer (the IMU failsafe: the climb rate is the barometer's
/// own, [`BaroRate`]), m/s, and the time it must last low before the probe starts, s: a third
/// of the final rate of a landing, held for a second.
const STILL_RATE_NO_IMU_M_S: f32 = 0.05;
/// See [`STILL_RATE_NO_IMU_M_S`].
const STILL_NO_IMU_S: f32 = 1.0;
/// How far the barometer's level ([`BaroRate::level_m`]) may move while a landing without the
/// accelerometer reads still, m. The barometer's rate lags a change of motion by about twice
/// [`BARO_RATE_TAU_S`], and across one it can read still while the machine moves: a paper-lab
/// whose IMU failed 0.1 s into its take-off climbed 0.43 m and sank back at 0.32 m/s while the
/// rate, its climb and its sink cancelling, read still for a second 0.2 m up; the probe cut the
/// thrust and it struck at 0.52 m/s (verify seed 4, flight 1120). The level, one low-pass of a
/// second, moved 0.08 m in the first 0.4 s of that stillness; on the legs its noise is a
/// centimetre even at a 10,000 m field.
const STILL_LEVEL_BAND_M: f32 = 0.08;
/// Time still at any height before the probe starts, s: a landing that does not move stands
/// on something, whatever its height reads (a barometer offset of -7 Pa, 1.7 m at a 10,000 m
/// field, came within the filter's gate and left a landed machine reading 1.74 m up, armed on
/// its legs for 190 s with the attitude loop's motor commands drifting apart). In the air the
/// probe finds the fall within a fifth of a second, and the descent goes on.
const STILL_ANY_HEIGHT_S: f32 = 3.0;
/// Time after a probe that found a fall before an overdue blind descent probes again, s.
const REPROBE_S: f32 = 3.0;
/// Time at idle without a fall that makes the ground suspected, s.
const IDLE_STILL_S: f32 = 0.5;
/// Time the ground must have carried part of the weight, at a low height and not descending,
/// before the ground is suspected, s (a machine whose attitude estimate a link silence had
/// left 0.18 rad off read a climb of 0.4 m/s on its legs, never still, and hopped there).
const CARRIED_S: f32 = 0.3;
/// The height and climb rate (either way) within which that suspicion counts, m and m/s.
const CARRIED_BELOW_AGL_M: f32 = 1.5;
/// See [`CARRIED_BELOW_AGL_M`].
const CARRIED_RATE_M_S: f32 = 0.6;
/// Time the thrust takes to ramp to idle in a normal landing's probe, s.
const PROBE_RAMP_S: f32 = 0.5;
/// Time the thrust takes to ramp to idle once a blind descent suspects the ground, s.
const BLIND_RAMP_S: f32 = 1.0;
/// Time the thrust takes to ramp to idle at the end of a blind descent with neither sensor,
/// s: no fall can be read then, and a machine still in the air comes down faster and faster
/// as the thrust falls rather than dropping at once.
const UNSENSED_RAMP_S: f32 = 4.0;
/// Time at idle without a fall that confirms the ground, s.
pub const CONFIRM_S: f32 = 0.3;
/// A sinking faster than this during the probe means it was not the ground, m/s.
const PROBE_SINK_M_S: f32 = 0.3;
/// A downward acceleration larger than this during the probe means it was not the ground (at
/// 85 % of the hover thrust the machine accelerates down at 0.15 g), m/s^2.
pub const FALL_M_S2: f32 = 1.5;
/// Upward jolt of the vertical acceleration that marks a touchdown in a blind descent, m/s^2.
pub const BLIND_JOLT_M_S2: f32 = 3.0;
/// Time into a blind descent before a jolt counts (the thrust change at its start is none), s.
const BLIND_JOLT_AFTER_S: f32 = 1.0;
/// Stillness of the inertial climb rate (m/s) that, held for [`BLIND_STILL_S`] after
/// [`BLIND_STILL_AFTER_S`] of descent, also makes a blind descent suspect the ground.
const BLIND_STILL_RATE_M_S: f32 = 0.1;
const BLIND_STILL_S: f32 = 1.0;
const BLIND_STILL_AFTER_S: f32 = 2.0;

/// The barometer's own climb rate, for a landing without the IMU: the altitude filter's climb
/// rate then rests on the thrust model, whose error (it knows no ground) the filter's bias
/// cannot learn, and an F450 stood on its legs reading a descent of 0.12 m/s, which its
/// landing's loop held, for ever. Two low-passes of the barometric altitude over
/// [`BARO_RATE_TAU_S`]: their difference over it follows a steady climb with a lag of twice it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaroRate {
    /// The first low-pass less `origin_m` and the difference of the two low-passes, m: kept
    /// small, as the low-passes' steps are (in `f32` a step of 0.1 mm vanished into an altitude
    /// of 4,000 m, and the rate froze at the touchdown's).
    lp: Option<[f32; 2]>,
    origin_m: f32,
}

/// See [`BaroRate`], s.
pub const BARO_RATE_TAU_S: f32 = 1.0;

impl BaroRate {
    /// One barometric altitude, m (a non-finite one is skipped), `dt_s` after the last.
    pub fn push(&mut self, altitude_m: f32, dt_s: f32) {
        if !altitude_m.is_finite() {
            return;
        }
        let a = clamp(dt_s / BARO_RATE_TAU_S, 0.0, 1.0);
        let Some([lp1, diff]) = self.lp.as_mut() else {
            self.origin_m = altitude_m;
            self.lp = Some([0.0, 0.0]);
            return;
        };
        // lp1' = lp1 + (h - lp1) a and lp2' = lp2 + (lp1' - lp2) a give
        // lp1' - lp2' = (lp1 - lp2 + (h - lp1) a) (1 - a).
        let step = (altitude_m - self.origin_m - *lp1) * a;
        *lp1 += step;
        *diff = (*diff + step) * (1.0 - a);
        if lp1.abs() > 10.0 {
            self.origin_m += *lp1;
            *lp1 = 0.0;
        }
    }

    /// The barometric altitude low-passed over [`BARO_RATE_TAU_S`], m (NaN before the first
    /// reading).
    pub fn level_m(&self) -> f32 {
        self.lp.map_or(f32::NAN, |[lp1, _]| self.origin_m + lp1)
    }

    /// The climb rate, m/s (0 before the first reading).
    pub fn rate_m_s(&self) -> f32 {
        self.lp.map_or(0.0, |[_, diff]| diff / BARO_RATE_TAU_S)
    }
}

/// What the detector reads each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandInput {
    /// Estimated climb rate, m/s (inertial only in a blind descent).
    pub climb_rate_m_s: f32,
    /// Estimated height above the take-off point, m.
    pub agl_m: f32,
    /// Vertical acceleration, gravity removed, m/s^2.
    pub accel_up_m_s2: f32,
    /// The accelerometer read this step (`accel_up_m_s2` is measured; without it the thrust
    /// model's, which knows no ground): without it no fall, jolt or inertial stillness is read,
    /// and a blind descent suspects the ground only once it is overdue.
    pub accel_known: bool,
    /// A descent without the barometer.
    pub blind: bool,
    /// Every motor at (or below) the idle command: in the air the machine would fall at
    /// nearly 1 g, so at idle without a fall it stands on something.
    pub at_idle: bool,
    /// The ground carries part of the weight (the thrust model's thrust is well below what the
    /// specific force needs): the machine stands on its legs.
    pub ground_carries: bool,
    /// A blind descent that has taken longer than its height allows at its slowest plausible
    /// rate: it may be on the ground without a sign the detector could read, so it probes.
    pub overdue: bool,
    /// The barometer's level ([`BaroRate::level_m`]), m; NaN if unknown.
    pub baro_level_m: f32,
    /// Step, s.
    pub dt_s: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Descending; the time the ground has been suspected so far (still and low, s).
    Descending { still_s: f32 },
    /// The thrust ramps to idle; the share left.
    Probing { share: f32 },
    /// At idle; the time without a fall so far, s.
    Confirming { idle_s: f32 },
}

/// The land detector's state. [`LandDetector::reset`] starts it afresh, at the start of every
/// descent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandDetector {
    phase: Phase,
    /// Time since the descent began, s (the blind detector's jolt and stillness wait for it).
    descending_s: f32,
    /// Time the inertial climb rate has been still in a blind descent, s.
    blind_still_s: f32,
    /// Time the motors have been at idle without a fall, s.
    idle_still_s: f32,
    /// Time the ground has carried part of the weight, low and not descending, s.
    carried_s: f32,
    /// Time since the last probe found a fall, s (an overdue descent probes again after
    /// [`REPROBE_S`]).
    since_resume_s: f32,
    /// The barometer's level when the stillness without the accelerometer began, m.
    still_from_m: f32,
    /// Whether the probe under way began with the accelerometer read (it then reads the fall
    /// it would cause, and goes on only while it still can).
    probe_saw_accel: bool,
}

impl Default for LandDetector {
    fn default() -> Self {
        Self {
            phase: Phase::Descending { still_s: 0.0 },
            descending_s: 0.0,
            blind_still_s: 0.0,
            idle_still_s: 0.0,
            carried_s: 0.0,
            since_resume_s: REPROBE_S,
            still_from_m: f32::NAN,
            probe_saw_accel: false,
        }
    }
}

impl LandDetector {
    /// Forgets everything: a new descent.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The share of the descent thrust to apply now: 1 while descending, ramping to 0 while
    /// probing, 0 (idle) while confirming.
    pub fn thrust_share(&self) -> f32 {
        match self.phase {
            Phase::Descending { .. } => 1.0,
            Phase::Probing { share } => share,
            Phase::Confirming { .. } => 0.0,
        }
    }

    /// Whether the detector is probing or confirming the ground.
    pub fn suspects_ground(&self) -> bool {
        !matches!(self.phase, Phase::Descending { .. })
    }

    fn falling(i: &LandInput) -> bool {
        (i.accel_known && i.accel_up_m_s2 < -FALL_M_S2)
            || (!i.blind && i.climb_rate_m_s < -PROBE_SINK_M_S)
    }

    /// One step; true once the ground is confirmed (disarm now).
    pub fn update(&mut self, i: &LandInput) -> bool {
        let dt = clamp(i.dt_s, 0.0, 1.0);
        self.descending_s += dt;
        match self.phase {
            Phase::Descending { still_s } => {
                // Whatever the estimates say (a thrust model told a thousand times too much
                // commanded idle on the ground, and the blind detector's drifting climb rate
                // never read still): at idle and not falling is on the ground.
                self.idle_still_s = if i.at_idle && !Self::falling(i) {
                    self.idle_still_s + dt
                } else {
                    0.0
                };
                // Without the accelerometer, and with the barometer, "not falling" is the
                // barometer's rate, a second late: at the top of a coast under idle thrust it
                // read still while the machine already fell at 5 m/s, and the probe disarmed it
                // 24 m up. Then idle is the ground only low down, as stillness is.
                let on_idle = self.idle_still_s >= IDLE_STILL_S
                    && (i.accel_known || i.blind || i.agl_m < STILL_BELOW_AGL_M);
                self.carried_s = if i.ground_carries
                    && i.agl_m < CARRIED_BELOW_AGL_M
                    && i.climb_rate_m_s.abs() < CARRIED_RATE_M_S
                    && !Self::falling(i)
                {
                    self.carried_s + dt
                } else {
                    0.0
                };
                let suspect = on_idle
                    || self.carried_s >= CARRIED_S
                    || if i.blind {
                        self.blind_suspects(i, dt)
                    } else {
                        // Without the accelerometer the probe cannot read a fall in time (the
                        // barometer's rate lags it by a second), so stillness must be plain: an
                        // lr7-6s still sinking at 0.09 m/s 0.25 m up was probed and dropped at
                        // 1.6 m/s.
                        let (rate, low_s) = if i.accel_known {
                            (STILL_RATE_M_S, STILL_S)
                        } else {
                            (STILL_RATE_NO_IMU_M_S, STILL_NO_IMU_S)
                        };
                        let mut still = i.climb_rate_m_s.abs() < rate;
                        if !i.accel_known {
                            if still_s <= 0.0 || !self.still_from_m.is_finite() {
                                self.still_from_m = i.baro_level_m;
                            } else if (i.baro_level_m - self.still_from_m).abs()
                                > STILL_LEVEL_BAND_M
                            {
                                // Moved: a stillness begins again from here.
                                still = false;
                                self.still_from_m = i.baro_level_m;
                            }
                        }
                        let still_s = if still { still_s + dt } else { 0.0 };
                        self.phase = Phase::Descending { still_s };
                        (still_s >= low_s && i.agl_m < STILL_BELOW_AGL_M)
                            || still_s >= STILL_ANY_HEIGHT_S
                    };
                if suspect {
                    self.phase = Phase::Probing { share: 1.0 };
                    self.probe_saw_accel = i.accel_known;
                }
            }
            Phase::Probing { share } => {
                // A probe begun with the accelerometer that no longer has it (an IMU glitch)
                // gives the thrust back: going on, blind to the fall it made, a probe 0.23 m up
                // ramped from 0.87 to 0.5 of its thrust through a loss of every sensor of
                // 0.24 s, and the machine struck at 1.19 m/s (verify seed 7, flight 1328; held
                // where it was, at 0.56 m/s). The descent goes on, and probes again once it
                // sees.
                if Self::falling(i) || (self.probe_saw_accel && !i.accel_known) {
                    self.resume();
                } else {
                    let ramp = match (i.blind, i.accel_known) {
                        (true, false) => UNSENSED_RAMP_S,
                        (true, true) => BLIND_RAMP_S,
                        _ => PROBE_RAMP_S,
                    };
                    let share = share - dt / ramp;
                    self.phase = if share <= 0.0 {
                        Phase::Confirming { idle_s: 0.0 }
                    } else {
                        Phase::Probing { share }
                    };
                }
            }
            Phase::Confirming { idle_s } => {
                // At idle and blind to a fall it would make, the confirmation gives the thrust
                // back (the descent goes on, and probes again once it sees).
                if Self::falling(i) || (self.probe_saw_accel && !i.accel_known) {
                    self.resume();
                } else {
                    let idle_s = idle_s + dt;
                    self.phase = Phase::Confirming { idle_s };
                    if idle_s >= CONFIRM_S {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Not the ground after all: the descent goes on.
    fn resume(&mut self) {
        self.phase = Phase::Descending { still_s: 0.0 };
        self.blind_still_s = 0.0;
        self.since_resume_s = 0.0;
    }

    /// A blind descent suspects the ground on a touchdown jolt, on a long stillness of the
    /// inertial climb rate, or when it is overdue.
    fn blind_suspects(&mut self, i: &LandInput, dt: f32) -> bool {
        self.since_resume_s += dt;
        if i.accel_known
            && self.descending_s > BLIND_JOLT_AFTER_S
            && i.accel_up_m_s2 > BLIND_JOLT_M_S2
        {
            return true;
        }
        // Overdue: a machine that touched down before the descent began (its jolt unseen) and
        // whose inertial climb rate kept the drift it had (0.3 m/s after a freeze found at the
        // touchdown) would stand there for ever; the probe is cheap in the air (it finds the
        // fall within a fifth of a second).
        if i.overdue && self.since_resume_s >= REPROBE_S {
            return true;
        }
        if i.accel_known
            && i.climb_rate_m_s.abs() < BLIND_STILL_RATE_M_S
            && self.descending_s > BLIND_STILL_AFTER_S
        {
            self.blind_still_s += dt;
        } else {
            self.blind_still_s = 0.0;
        }
        self.blind_still_s > BLIND_STILL_S
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The barometer's rate follows a steady climb and reads a standstill as none.
    #[test]
    fn the_barometers_rate_follows_a_steady_climb() {
        let mut r = BaroRate::default();
        assert_eq!(r.rate_m_s(), 0.0);
        // High up, at 1 kHz: the low-passes' steps are far below the altitude's resolution.
        for k in 0..20_000 {
            r.push(4_000.0 - 0.5 * k as f32 * 0.001, 0.001);
        }
        assert!((r.rate_m_s() + 0.5).abs() < 0.01, "{}", r.rate_m_s());
        for _ in 0..10_000 {
            r.push(3_990.0, 0.001);
            r.push(f32::NAN, 0.001);
        }
        assert!(r.rate_m_s().abs() < 0.01, "{}", r.rate_m_s());
    }

    /// Without the accelerometer a still barometer rate is stillness only while the
    /// barometer's level stays put: sinking at 0.3 m/s 0.2 m up with the lagging rate reading
    /// still, the detector does not probe; standing, it probes after `STILL_NO_IMU_S`.
    #[test]
    fn without_the_imu_a_still_rate_over_a_moving_level_is_no_stillness() {
        for (sink, probes) in [(0.3f32, false), (0.0, true)] {
            let mut d = LandDetector::default();
            let mut level = 0.2f32;
            let mut t = 0.0;
            while t < 1.5 {
                let mut i = input(0.01, level, 0.0, false);
                i.accel_known = false;
                i.baro_level_m = level;
                d.update(&i);
                level -= sink * i.dt_s;
                t += i.dt_s;
            }
            assert_eq!(d.suspects_ground(), probes, "sinking at {sink} m/s");
        }
    }

    fn input(climb: f32, agl: f32, accel: f32, blind: bool) -> LandInput {
        LandInput {
            climb_rate_m_s: climb,
            agl_m: agl,
            accel_up_m_s2: accel,
            accel_known: true,
            blind,
            at_idle: false,
            ground_carries: false,
            overdue: false,
            baro_level_m: f32::NAN,
            dt_s: 0.004,
        }
    }

    /// Without the accelerometer (the IMU failsafe) nothing reads a fall, a jolt or an
    /// inertial stillness: a blind descent lands only once overdue, whatever its thrust
    /// model's acceleration and climb rate say (a fall of nearly 1 g at idle on the legs, a
    /// stillness of a made-up climb rate); a landing on the barometer needs its rate still
    /// within 0.05 m/s for a second, low.
    #[test]
    fn without_the_accelerometer_only_plain_signs_land() {
        for (climb, accel) in [(0.0, 0.0), (-0.05, -9.0), (0.3, 4.0)] {
            let mut d = LandDetector::default();
            let mut i = input(climb, 0.2, accel, true);
            i.accel_known = false;
            for _ in 0..2_500 {
                assert!(!d.update(&i), "climb {climb}, accel {accel}");
            }
            i.overdue = true;
            let steps = (0..2_000).position(|_| d.update(&i));
            let s = steps.expect("never landed") as f32 * 0.004;
            // Its slow ramp, which no fall interrupts.
            assert!(
                s > UNSENSED_RAMP_S && s < UNSENSED_RAMP_S + CONFIRM_S + 0.05,
                "{s} s"
            );
        }
        for (climb, lands) in [(-0.04, true), (-0.09, false)] {
            let mut d = LandDetector::default();
            let mut i = input(climb, 0.3, -9.0, false);
            i.accel_known = false;
            let steps = (0..2_000).position(|_| d.update(&i));
            assert_eq!(steps.is_some(), lands, "climb {climb}");
            if let Some(n) = steps {
                let s = n as f32 * 0.004;
                assert!(s > STILL_NO_IMU_S + PROBE_RAMP_S, "{s} s");
            }
        }
    }

    /// At idle without the accelerometer, on the barometer: the ground only low down (at the
    /// top of a coast under idle thrust the barometer's late rate read still 24 m up).
    #[test]
    fn idle_without_the_accelerometer_is_the_ground_only_low_down() {
        for (agl, lands) in [(24.0, false), (0.3, true)] {
            let mut d = LandDetector::default();
            let mut i = input(0.2, agl, 0.0, false);
            i.accel_known = false;
            i.at_idle = true;
            let steps = (0..2_000).position(|_| d.update(&i));
            assert_eq!(steps.is_some(), lands, "{agl} m up");
        }
    }

    /// A landing whose thrust the ground carries in part suspects the ground even while its
    /// climb rate reads a climb (an attitude estimate left off by a link silence read 0.25 m/s
    /// on the legs, never still): low and for `CARRIED_S`, it probes and, not falling,
    /// lands. High up, or descending fast, the same reading is no ground.
    #[test]
    fn a_landing_the_ground_carries_probes_whatever_its_climb_rate_reads() {
        let mut d = LandDetector::default();
        let mut legs = input(0.25, 0.15, 0.0, false);
        legs.ground_carries = true;
        let steps = (0..2000).position(|_| d.update(&legs));
        let s = steps.expect("never landed") as f32 * 0.004;
        assert!(s < CARRIED_S + PROBE_RAMP_S + CONFIRM_S + 0.05, "{s} s");
        for (climb, agl) in [(0.25, 3.0), (-0.8, 0.3)] {
            let mut d = LandDetector::default();
            let mut i = input(climb, agl, 0.0, false);
            i.ground_carries = true;
            for _ in 0..500 {
                assert!(!d.update(&i), "climb {climb}, height {agl}");
            }
            assert!(!d.suspects_ground(), "climb {climb}, height {agl}");
        }
    }

    /// An overdue blind descent probes: on the ground (a climb rate that kept a drift of
    /// 0.3 m/s, no jolt) it lands; in the air the probe's fall resumes the descent, and it
    /// probes again only after a pause.
    #[test]
    fn an_overdue_blind_descent_probes_for_the_ground() {
        let mut d = LandDetector::default();
        let mut stuck = input(-0.3, 0.0, 0.0, true);
        stuck.overdue = true;
        assert!((0..2000).any(|_| d.update(&stuck)), "never landed");
        let mut d = LandDetector::default();
        let mut probes = 0;
        for _ in 0..5000 {
            // In the air: while probing, the thrust's share below hover shows as a fall.
            let share = d.thrust_share();
            let mut air = input(-0.6, 5.0, -9.8 * (1.0 - share), true);
            air.overdue = true;
            let before = d.suspects_ground();
            assert!(!d.update(&air), "disarmed in the air");
            if !before && d.suspects_ground() {
                probes += 1;
            }
        }
        // 20 s at 4 ms: a probe at most every REPROBE_S.
        assert!((1..=8).contains(&probes), "{probes} probes");
    }

    /// At idle and not falling is the ground, whatever the climb rate reads (a blind
    /// descent's drifts); at idle and falling never is.
    #[test]
    fn idle_without_a_fall_is_the_ground_whatever_the_estimates() {
        for blind in [false, true] {
            let mut d = LandDetector::default();
            let mut on_ground = input(0.4, 8.0, 0.0, blind);
            on_ground.at_idle = true;
            let mut landed = false;
            for _ in 0..1000 {
                if d.update(&on_ground) {
                    landed = true;
                    break;
                }
            }
            assert!(landed, "blind {blind}: never landed at idle on the ground");
            let mut d = LandDetector::default();
            let mut falling = input(-0.5, 8.0, -0.9 * 9.8, blind);
            falling.at_idle = true;
            for _ in 0..10_000 {
                assert!(!d.update(&falling), "blind {blind}: disarmed while falling");
            }
        }
    }

    /// On the ground (still, accelerometer at 1 g) either kind of descent disarms, after the
    /// probe and the confirmation and not before.
    #[test]
    fn on_the_ground_it_lands_after_probe_and_confirmation() {
        for blind in [false, true] {
            let mut d = LandDetector::default();
            let mut t = 0.0;
            let landed_at = loop {
                t += 0.004;
                if d.update(&input(0.0, 0.0, 0.0, blind)) {
                    break t;
                }
                assert!(t < 10.0, "blind {blind}: never landed");
            };
            let least = if blind {
                3.0 + 1.0 + CONFIRM_S
            } else {
                0.3 + 0.5 + CONFIRM_S
            };
            assert!(landed_at >= least - 0.05, "blind {blind}: {landed_at} s");
        }
    }

    /// A probe or confirmation begun with the accelerometer gives the thrust back the moment
    /// the accelerometer stops reading (an IMU glitch: the fall it would cause goes unseen),
    /// and lands once it reads again; one begun without it (the IMU failsafe's landing) goes
    /// on as before.
    #[test]
    fn a_probe_that_loses_the_accelerometer_gives_the_thrust_back() {
        let mut glitched = input(0.0, 0.1, 0.0, false);
        glitched.accel_known = false;
        for probing_for in [0.1f32, 0.7] {
            let mut d = LandDetector::default();
            let mut k = 0;
            while !d.suspects_ground() || k < (probing_for / 0.004) as usize {
                if d.suspects_ground() {
                    k += 1;
                }
                assert!(!d.update(&input(0.0, 0.1, 0.0, false)));
            }
            assert!(d.thrust_share() < 1.0);
            d.update(&glitched);
            assert_eq!(d.thrust_share(), 1.0, "after {probing_for} s of probing");
            assert!(!d.suspects_ground());
            let mut t = 0.0;
            while !d.update(&input(0.0, 0.1, 0.0, false)) {
                t += 0.004;
                assert!(t < 10.0, "never landed after the glitch");
            }
        }
        // Without the accelerometer from the start it probes and lands on the barometer's
        // stillness alone.
        let mut d = LandDetector::default();
        let mut t = 0.0;
        while !d.update(&glitched) {
            t += 0.004;
            assert!(t < 20.0, "never landed without the accelerometer");
        }
    }

    /// Still on the ground with a height that reads 1.7 m (a barometer offset the filter
    /// took): the probe starts after `STILL_ANY_HEIGHT_S` and the landing disarms; held still
    /// in the air at that height, the probe finds the fall and it never disarms.
    #[test]
    fn a_landing_still_at_any_height_probes() {
        let mut d = LandDetector::default();
        let mut t = 0.0;
        let landed_at = loop {
            t += 0.004;
            if d.update(&input(0.0, 1.7, 0.0, false)) {
                break t;
            }
            assert!(t < 10.0, "never landed");
        };
        assert!(
            landed_at >= STILL_ANY_HEIGHT_S + 0.5 + CONFIRM_S - 0.05,
            "{landed_at} s"
        );
        let mut d = LandDetector::default();
        for k in 0..20_000 {
            let accel = -9.8 * (1.0 - d.thrust_share());
            assert!(
                !d.update(&input(0.0, 1.7, accel, false)),
                "disarmed in the air at step {k}"
            );
        }
    }

    /// Held still in the air (an updraft, a wrong height, a climb mistaken for a jolt): once the
    /// thrust drops the machine accelerates down, and the detector never disarms.
    #[test]
    fn in_the_air_the_probe_finds_the_fall_and_never_disarms() {
        for blind in [false, true] {
            let mut d = LandDetector::default();
            for k in 0..20_000 {
                // The air carries the machine in proportion to the thrust it is given.
                let accel = -9.8 * (1.0 - d.thrust_share());
                let jolt = if k % 500 == 300 { 4.0 } else { 0.0 };
                assert!(
                    !d.update(&input(0.0, 0.5, accel + jolt, blind)),
                    "blind {blind}: disarmed in the air at step {k}"
                );
            }
        }
    }
}
