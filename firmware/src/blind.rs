//! The descent without a barometer (the barometer failsafe's landing).
//!
//! Without a barometer the altitude filter runs on the accelerometer alone, and its climb rate
//! drifts by the bias error: seconds after the fault it is still good (a bias 0.01 m/s^2 off
//! drifts 0.04 m/s in 4 s), minutes after it is not (a descent flown on it all the way down
//! hovered on its drift). So the descent is flown in two phases: first, for
//! [`CALIBRATE_S`], on the inertial climb rate at [`TARGET_RATE_M_S`], while it is still good;
//! the thrust that held that rate over the last [`AVERAGE_S`] of it is then held for the rest
//! of the descent, which settles at that rate whatever the mass, the thrust model or the
//! rotors' inflow. (Flown on a share of a hover thrust known from before the fault, the rate
//! was that estimate's error times twice the rotors' induced velocity: a payload told 7 % light
//! on a flight too short to learn it touched down at 1.05 m/s, a fault in a fast descent at
//! 1.6 m/s.) Should the descent take longer than its height at [`EXPECTED_RATE_M_S`], the
//! thrust falls slowly; the land detector's probe ramps it to idle at the ground.

use crate::math::clamp;
use crate::math::Bounds;

/// Descent rate the first phase flies for on the inertial climb rate, m/s.
pub const TARGET_RATE_M_S: f32 = 0.6;
/// Least length of the first phase, s.
pub const CALIBRATE_S: f32 = 4.0;
/// The thrust held is averaged over the end of the first phase, s, while the inertial climb
/// rate has stayed within [`SETTLED_M_S`] of the target all that time ...
pub const AVERAGE_S: f32 = 1.5;
/// ... (m/s): the first phase goes on until it has (a fault in a fast descent, with a slow
/// loop, still swung between 0.5 and 1.1 m/s at 4 s; the thrust held then carried it down at
/// 1.3 m/s) ...
pub const SETTLED_M_S: f32 = 0.15;
/// ... or until this time, s, when the thrust held is the loop's low-passed over
/// [`AVERAGE_S`] (the inertial climb rate drifts by its bias error times this: 0.12 m/s for
/// 0.01 m/s^2).
pub const MAX_CALIBRATE_S: f32 = 12.0;
/// The descent rate a blind descent's height is budgeted at, m/s.
pub const EXPECTED_RATE_M_S: f32 = 0.5;
/// The slowest rate a blind descent is taken to fly, m/s, and the time added to its height at
/// that rate before it is overdue, s (within I3's limit of its height at 0.5 m/s and 15 s).
pub const SLOWEST_RATE_M_S: f32 = 0.45;
/// See [`SLOWEST_RATE_M_S`].
pub const OVERDUE_SLACK_S: f32 = 2.0;
/// In the second phase, fast changes of the inertial climb rate (its drift is slow) are
/// resisted: the climb rate less its low-pass of this time constant, s, ...
const GUST_TAU_S: f32 = 4.0;
/// ... times this gain, 1/s, is the acceleration the thrust adds (a downdraft near the ground
/// otherwise carried a held-thrust descent from 0.4 to 1.2 m/s) ...
const GUST_GAIN_PER_S: f32 = 2.0;
/// ... within this share of the thrust held.
const GUST_MAX_SHARE: f32 = 0.15;
/// A blind descent never climbs away: while the low-passed inertial climb rate reads a climb
/// faster than this, m/s (beyond its drift), ...
const CLIMB_DEADBAND_M_S: f32 = 0.2;
/// ... the thrust held is trimmed down by this share a second per m/s of it, ...
const CLIMB_TRIM_PER_M: f32 = 0.03;
/// ... by at most this share (a payload dropped in the descent may leave a third of the
/// weight); the trim gives thrust back while the descent reads faster than
/// [`TRIM_RETURN_M_S`]. (In gusts of 12.6 m/s the rotors' mean thrust grows, the
/// inflow gain being convex, and a descent climbed from 5 m to 85 m; with the trim capped at
/// 12 %, a payload of 1 kg dropped in a blind descent climbed to 630 m.)
const CLIMB_TRIM_MAX: f32 = 0.7;
/// See [`CLIMB_TRIM_MAX`], m/s (a descent).
const TRIM_RETURN_M_S: f32 = -0.9;
/// ... and while it reads so fast a descent, the trim goes on past zero and adds up to this
/// share to the thrust held, ...
const CLIMB_BOOST_MAX: f32 = 0.15;
/// ... this many times faster than it trims (in gusts of 3 to 10 m/s a held-thrust descent
/// sped up from 0.6 to 1.3 m/s as the rotors' mean inflow changed, the inertial climb rate
/// reading it, and touched down at up to 1.6 m/s; with the boost at most 1.1 m/s).
const BOOST_GAIN: f32 = 3.0;
/// Near the ground by the inertial height (below this, m), while the filter still knows the
/// climb rate to [`FLARE_MAX_SD_M_S`] (its covariance grows with the bias's uncertainty as the
/// inertial solution runs without the barometer), the descent is flown closer to its rate:
/// ...
const FLARE_AGL_M: f32 = 6.0;
/// See [`FLARE_AGL_M`], m/s (1-sigma): a loop held on a climb rate drifted further would
/// hover on its drift.
const FLARE_MAX_SD_M_S: f32 = 0.25;
/// A descent read faster than the flare's rate by this many standard deviations of the
/// climb rate (the filter's) is flown as near the ground, wherever it is: a blind descent from
/// 35 m in gusts of 14 m/s, whose held thrust could not follow them, sped up to 2.5 m/s with
/// the inertial climb rate reading it within 0.05 m/s, and struck at 2.3 m/s.
const FLARE_SIGMAS: f32 = 1.5;
/// ... thrust is given back from this descent rate, m/s, ...
const FLARE_RETURN_M_S: f32 = -0.65;
/// ... up to this share ...
const FLARE_BOOST_MAX: f32 = 0.5;
/// ... this many times faster than the climb trim, ...
const FLARE_BOOST_GAIN: f32 = 12.0;
/// ... and in proportion to the excess, at this gain, 1/s.
const FLARE_P_PER_S: f32 = 3.0;
/// Once late (its height at [`EXPECTED_RATE_M_S`]; without sensors, at [`TARGET_RATE_M_S`]),
/// the thrust falls by this share a second ...
const FALL_PER_S: f32 = 0.004;
/// ... to no less than this share of the thrust held.
const MIN_SHARE: f32 = 0.92;
/// A descent with neither sensor (no IMU: the IMU failsafe or a silence, and the barometer
/// failed) has no probe that can read a fall: ramped to idle in the air it drops, and the
/// thrust held is the weight measured through the thrust model, off by a few percent (an
/// lr7-6s that lost both as its take-off braked sank at 0.2 m/s, not 0.6, and its probe at
/// the overdue time dropped it from 4.6 m at 7.9 m/s). So once late its thrust falls faster,
/// by this share a second, ...
const UNSENSED_FALL_PER_S: f32 = 0.01;
/// ... to no less than this share (the rotors' inflow gives back a rotor's thrust in a
/// descent: about 11 m/s of descent per unit of the weight missing on these machines, so at
/// this share a held thrust that hovered sinks at about 0.65 m/s, one that sank at 0.2 m/s at
/// 0.9), ...
const UNSENSED_MIN_SHARE: f32 = 0.94;
/// ... and it is overdue only this long after its height at [`EXPECTED_RATE_M_S`], s (within
/// I3's limit of that and 15 s, with the probe's slow ramp to idle and its confirmation, 4.3 s,
/// and room for a start reckoned higher than it was): by then a descent that sank at a third
/// of the expected rate until late is down. (At 13 s, machines long on their legs were not
/// disarmed by I3's limit; at 5, a 5-inch that sank at 0.11 m/s was still 1 m up.)
const UNSENSED_END_S: f32 = 7.0;
/// The thrust held stays within these shares of the reference (the hover thrust known before
/// the fault times the share that carries the weight at the target rate by the inflow model):
/// an inertial solution gone wrong cannot make it hover or drop.
const REFERENCE_BAND: (f32, f32) = (0.75, 1.1);
/// The band when the first phase settled (the inertial climb rate held at the target for
/// [`AVERAGE_S`]): the thrust that held it is then off by the accelerometer's bias error over
/// gravity (1 % for 0.1 m/s^2), while the reference carries the loop's integral at the fault,
/// which in a fast descent on a slow loop was 18 % low (the band's top then carried the
/// descent down at 1.3 m/s).
const SETTLED_BAND: (f32, f32) = (0.7, 1.3);

/// The thrust held is scaled by the measured mass once that has fallen below this share of the
/// mass measured when it was first held: a payload dropped. Never up, and not for less (the mass is measured through the thrust model, whose inflow follows the inertial
/// climb rate: scaled for any change, a drifting inertial solution held descents aloft, and
/// they were not down in time) ...
const MASS_DEADBAND: f32 = 0.85;
/// A failed barometer still tells a climb by how its reading changes (a reading found frozen
/// that moves again, or one wrongly found frozen: a quantized reading without noise at a
/// 10,000 m field was, and the descent flown on an inertial solution whose bias had wandered
/// by 0.13 m/s^2 climbed 50 m). Its changes are summed over the descent, each no larger than
/// this, m (a larger one is an offset's or a spike's step and is left out) ...
const BARO_STEP_M: f32 = 1.5;
/// ... low-passed twice over this time, s (the difference of the two low-passes over it is the
/// barometer's climb rate). While the reading moves (it changed within [`BARO_LIVE_S`]), the
/// climb trim follows that rate rather than the inertial climb rate's: a trim given back on an
/// inertial solution that read a descent of 5 m/s while the machine climbed held such a
/// descent 2 m above its start for minutes. ...
const RISE_TAU_S: f32 = 1.0;
/// See [`RISE_TAU_S`], s.
const BARO_LIVE_S: f32 = 2.0;
/// ... Once the sum has risen this far above where the descent began, m, the descent is taken
/// to climb, at this rate per metre beyond it, 1/s, whatever the climb rate reads; and past
/// half of it, sudden sinks give no thrust back.
const RISE_ALARM_M: f32 = 2.0;
/// See [`RISE_ALARM_M`].
const RISE_GAIN_PER_S: f32 = 1.0;
/// The barometer's own rate (its changes, low-passed) that reads a sink beyond doubt, m/s: its
/// rise above the descent's start then no longer holds the trim (the rise is the same changes,
/// late by their low-pass).
const BARO_SINK_M_S: f32 = -0.8;

/// From then on the thrust held follows the measured mass (a gust's dip does not ratchet it
/// down), between this share and the whole ...
const MASS_FLOOR: f32 = 0.4;
/// ... or, for a machine whose payload outweighs it, this share of its own mass told over the
/// mass measured before the drop (the thrust model's error left room for): an fpv5-6s of
/// 0.52 kg that dropped 0.87 kg held 0.4 of its thrust for the 0.375 it needed, hovered 44 m
/// up in its blind descent, and was not down in time. Never below [`LEAST_MASS_FLOOR`].
const EMPTY_MARGIN: f32 = 0.85;
/// See [`EMPTY_MARGIN`].
const LEAST_MASS_FLOOR: f32 = 0.1;

/// A blind descent under way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlindDescent {
    elapsed_s: f32,
    /// Time the descent went on without steps, s ([`BlindDescent::carry`]).
    silent_s: f32,
    from_agl_m: f32,
    sum_n_s: f32,
    sum_s: f32,
    /// The loop's thrust low-passed over [`AVERAGE_S`], N (none before the first step).
    loop_lp_n: Option<f32>,
    held_n: Option<f32>,
    /// Low-pass of the inertial climb rate in the second phase, m/s.
    climb_lp_m_s: f32,
    /// Share taken off the thrust held because the descent climbed.
    climb_trim: f32,
    /// The mass the accelerometer measured when the thrust was first held, kg (none when it
    /// could not: then the thrust held is not scaled).
    mass0_kg: Option<f32>,
    /// Whether the measured mass has fallen below the deadband.
    mass_dropped: bool,
    /// The mass known when the descent began ([`BlindDescent::with_mass`]) or else the one
    /// the accelerometer measured at its first step, kg.
    mass_start_kg: Option<f32>,
    /// The last barometric altitude, m, the sum of its changes since the descent began and
    /// the sum low-passed, m ([`BARO_STEP_M`]).
    baro_prev_m: Option<f32>,
    /// The one before it, m.
    baro_prev2_m: Option<f32>,
    rise_m: f32,
    rise_lp_m: f32,
    rise_lp2_m: f32,
    /// Time since the reading last changed, s.
    baro_still_s: f32,
    /// Whether the descent has flown a step with neither sensor ([`UNSENSED_FALL_PER_S`]).
    unsensed: bool,
    /// The weight the accelerometer measures times the share that carries it at the target
    /// rate, N ([`BlindDescent::measured_reference`]).
    measured_ref_n: Option<f32>,
    /// The height above home the inertial solution holds, m, and the climb rate's standard
    /// deviation by the filter, m/s (NaN: unknown).
    agl_m: f32,
    climb_sd_m_s: f32,
    /// The share of the hover thrust that carries the weight at the target rate, at the mass
    /// measured this step, at the mass known when the descent began, and at the mass measured
    /// when the thrust was first held ([`BlindDescent::inflow_share`]).
    share_now: f32,
    share_start: Option<f32>,
    share_held: Option<f32>,
    /// The machine's own mass told, without its payload, kg ([`BlindDescent::with_empty`]).
    empty_kg: Option<f32>,
}

impl BlindDescent {
    /// A descent that begins `from_agl_m` above the take-off point (estimated).
    pub fn new(from_agl_m: f32) -> Self {
        Self {
            elapsed_s: 0.0,
            silent_s: 0.0,
            from_agl_m: from_agl_m.at_least(0.0),
            sum_n_s: 0.0,
            sum_s: 0.0,
            loop_lp_n: None,
            held_n: None,
            climb_lp_m_s: 0.0,
            climb_trim: 0.0,
            mass0_kg: None,
            mass_dropped: false,
            mass_start_kg: None,
            baro_prev_m: None,
            baro_prev2_m: None,
            rise_m: 0.0,
            rise_lp_m: 0.0,
            rise_lp2_m: 0.0,
            baro_still_s: f32::INFINITY,
            unsensed: false,
            measured_ref_n: None,
            agl_m: f32::NAN,
            climb_sd_m_s: f32::NAN,
            share_now: 1.0,
            share_start: None,
            share_held: None,
            empty_kg: None,
        }
    }

    /// The share of the hover thrust that carries the weight at [`TARGET_RATE_M_S`] by the
    /// rotors' inflow, at the mass the accelerometer measures this step (`measured`) and at the
    /// mass known ([`BlindDescent::with_mass`]; `known`, taken at the first call): a lighter
    /// machine's rotors, less loaded, gain more from the same descent rate, so the thrust held
    /// for a payload dropped falls by that share's change as well as by the mass's. (Scaled by
    /// the mass alone, an fpv5-6s that dropped 0.87 kg of 1.6 in a blind descent from 46 m
    /// held 4 % too much and climbed at 0.3 m/s for a minute: 56 m up at I3's limit.)
    pub fn inflow_share(&mut self, measured: f32, known: f32) {
        if measured.is_finite() && measured > 0.0 {
            self.share_now = measured;
        }
        if self.share_start.is_none() && known.is_finite() && known > 0.0 {
            self.share_start = Some(known);
        }
    }

    /// The machine's own mass told, kg: the lightest it can be once a payload is dropped
    /// ([`EMPTY_MARGIN`]).
    pub fn with_empty(mut self, empty_kg: f32) -> Self {
        if empty_kg.is_finite() && empty_kg > 0.0 {
            self.empty_kg = Some(empty_kg);
        }
        self
    }

    /// The least share of the thrust held a payload dropped leaves, against the mass
    /// `reference_kg` measured before it.
    fn mass_floor(&self, reference_kg: f32) -> f32 {
        match self.empty_kg {
            Some(e) => clamp(
                EMPTY_MARGIN * e / reference_kg,
                LEAST_MASS_FLOOR,
                MASS_FLOOR,
            ),
            None => MASS_FLOOR,
        }
    }

    /// The change of that share from `reference` (none: no change), for a payload dropped.
    fn share_change(&self, reference: Option<f32>) -> f32 {
        match reference {
            Some(r) => clamp(self.share_now / r, 0.8, 1.0),
            None => 1.0,
        }
    }

    /// The height above home the inertial solution holds this step, m, and the standard
    /// deviation of its climb rate by the filter's covariance, m/s (NaN: unknown).
    pub fn height(&mut self, agl_m: f32, climb_sd_m_s: f32) {
        self.agl_m = agl_m;
        self.climb_sd_m_s = climb_sd_m_s;
    }

    /// The weight the accelerometer measures (the thrust model's thrust over the specific
    /// force, so in the thrust model's units whatever its error) times the share that carries
    /// it at the target rate, N: the band the thrust held keeps to reaches this one's too. The
    /// hover thrust known before the fault carries the mass told, and a payload told 59 % light
    /// that never hovered long enough to learn it had a band whose top held 6 % less than the
    /// loop had settled on: the descent sped up from 0.62 m/s to 1.33 m/s at the ground
    /// (verify seed 5, flight 53).
    pub fn measured_reference(&mut self, reference_n: f32) {
        self.measured_ref_n = (reference_n.is_finite() && reference_n > 0.0).then_some(reference_n);
    }

    /// This step is flown with neither sensor (no IMU, the barometer failed), its height
    /// reckoned `agl_m` (m) by the thrust model: from then on the descent falls as one without
    /// sensors ([`UNSENSED_FALL_PER_S`]), and its height is at least the highest reckoned
    /// (a take-off braking as both sensors were lost coasts up 1.4 m past where it began).
    pub fn unsensed(&mut self, agl_m: f32) {
        self.unsensed = true;
        if agl_m.is_finite() && agl_m > self.from_agl_m {
            self.from_agl_m = agl_m;
        }
    }

    /// A barometric altitude, m (`NaN` for a reading that is not plausible), from the failed
    /// barometer: its changes, not its value, tell a climb ([`RISE_ALARM_M`]).
    pub fn baro(&mut self, altitude_m: f32, dt_s: f32) {
        // The change of the mean of the last two readings: half the change over two samples.
        // A reading that alternates on every sample (a spike each, which no median removes)
        // then sums to nothing; summed change by change, its edges near the step limit fell
        // either side of it, and the sum walked into a climb (spikes of 10 Pa on every sample
        // at sea level cut the thrust from 8.6 N to 2 N: 8.2 m/s at the ground).
        if let Some(prev) = self.baro_prev2_m {
            let step = 0.5 * (altitude_m - prev);
            if step.abs() <= 0.5 * BARO_STEP_M {
                self.rise_m += step;
                if step != 0.0 {
                    self.baro_still_s = 0.0;
                }
            }
        }
        self.baro_still_s += dt_s;
        self.baro_prev2_m = self.baro_prev_m;
        self.baro_prev_m = altitude_m.is_finite().then_some(altitude_m);
        if self.baro_prev_m.is_none() {
            self.baro_prev2_m = None;
        }
        let a = clamp(dt_s / RISE_TAU_S, 0.0, 1.0);
        self.rise_lp_m += (self.rise_m - self.rise_lp_m) * a;
        self.rise_lp2_m += (self.rise_lp_m - self.rise_lp2_m) * a;
    }

    /// The mass known when the descent begins, kg (the hover estimator's): a payload dropped
    /// shows against it as the measured mass's fall, even one dropped just before the descent's
    /// first step (measured against its own first sample, a payload of 1.2 kg of 2.65 dropped
    /// as a barometer glitch began was not seen, the reference stayed the heavy machine's, and
    /// the band's floor, 0.7 of it, climbed the light machine 22 m).
    pub fn with_mass(mut self, mass_kg: f32) -> Self {
        if mass_kg.is_finite() && mass_kg > 0.0 {
            self.mass_start_kg = Some(mass_kg);
        }
        self
    }

    /// A descent flown with no sensors at all (a link silence on the board's own clock, when the
    /// sensor frames come over the link): no first phase, `held_n` held from the start (never
    /// `NaN`: then the descent holds nothing and the land detector's idle is left), falling
    /// slowly once late like any blind descent. Its climb rate is unknown (`NaN` to
    /// [`BlindDescent::step`]), so the gust and climb trims stay at zero.
    pub fn sensorless(from_agl_m: f32, held_n: f32) -> Self {
        let mut d = Self::new(from_agl_m);
        d.held_n = Some(if held_n.is_finite() {
            held_n.at_least(0.0)
        } else {
            0.0
        });
        d
    }

    /// Ends the first phase now, if it is still under way, on `reference_n` (N): the inertial
    /// climb rate it flies on is gone with the IMU (the IMU failsafe), and the loop's thrust
    /// averaged so far followed a climb rate the thrust model made up. Then the descent goes on
    /// as a sensorless one.
    ///
    ///
    /// `carries_kg` is the mass that reference carries (the weight measured before, or the
    /// mass known): a payload dropped shows against it once the IMU is back (measured against
    /// nothing, the thrust held for an fpv5-6s with 3.5 kg, which dropped 3 kg while every
    /// sensor was lost for a second, was never scaled, and the machine climbed to 670 m on it:
    /// an outside tester). Not the mass known when the reference is the weight measured: a
    /// payload told heavy then reads as a drop it never made (verify seed 2412263, flight
    /// 9020, touched down at 2.0 m/s so).
    /// `carries_share` is the share of the hover thrust that carries it at the target rate
    /// ([`BlindDescent::inflow_share`]).
    pub fn hold_now(&mut self, reference_n: f32, carries_kg: f32, carries_share: f32) {
        if self.held_n.is_none() {
            self.held_n = Some(if reference_n.is_finite() {
                reference_n.at_least(0.0)
            } else {
                self.loop_lp_n.unwrap_or(0.0)
            });
            if self.mass0_kg.is_none() && carries_kg.is_finite() && carries_kg > 0.0 {
                self.mass0_kg = Some(carries_kg);
                self.share_held =
                    (carries_share.is_finite() && carries_share > 0.0).then_some(carries_share);
            }
        }
    }

    /// Whether the first phase is under way (the altitude loop flies [`TARGET_RATE_M_S`] on
    /// the inertial climb rate).
    pub fn calibrating(&self) -> bool {
        self.held_n.is_none()
    }

    /// Whether the descent has taken longer than its height at [`SLOWEST_RATE_M_S`] and
    /// [`OVERDUE_SLACK_S`] more: the land detector then probes for the ground.
    ///
    /// Without sensors ([`BlindDescent::unsensed`]), only [`UNSENSED_END_S`] after its height at
    /// [`EXPECTED_RATE_M_S`]: the probe then ends the flight whatever it meets.
    pub fn overdue(&self) -> bool {
        let t = self.elapsed_s + self.silent_s;
        if self.unsensed {
            t > self.from_agl_m / EXPECTED_RATE_M_S + UNSENSED_END_S
        } else {
            t > self.from_agl_m / SLOWEST_RATE_M_S + OVERDUE_SLACK_S
        }
    }

    /// The descent's time so far, s, towards its deadline (silences included).
    pub fn time_s(&self) -> f32 {
        self.elapsed_s + self.silent_s
    }

    /// Time the descent went on without steps, s: a lockstep silence the firmware could not
    /// act in (the motors held their command), or a descent flown before this one through a
    /// silence on the board's clock, which this one continues. It counts towards the deadline
    /// (`overdue`, the late fall of the thrust), not towards the first phase. Left out, a
    /// machine that lost both sensors as it touched down, and then the link for 3.6 s, stood
    /// armed on its legs past I3's limit, in lockstep and on the board's clock (verify seed 6,
    /// flight 39).
    pub fn carry(&mut self, gap_s: f32) {
        if gap_s.is_finite() && gap_s > 0.0 {
            self.silent_s += gap_s;
        }
    }

    /// The thrust held after the first phase, N, once it is known.
    pub fn held_n(&self) -> Option<f32> {
        self.held_n
    }

    /// One step: `loop_n` is the altitude loop's thrust this step (on the inertial climb rate),
    /// `reference_n` the thrust the model expects at the target rate, `climb_m_s` the inertial
    /// climb rate, `mass_kg` the mass the accelerometer measures (the thrust model's thrust over
    /// the specific force, low-passed; `NaN` without sensors); returns the thrust to fly.
    ///
    /// Once held, the thrust follows a fall of the measured mass ([`MASS_DEADBAND`]): a payload
    /// dropped in the descent shows at once as a larger specific force for the same thrust
    /// (half the mass dropped climbed 10 to 20 m over what was asked, the climb trim being
    /// slow).
    pub fn step(
        &mut self,
        loop_n: f32,
        reference_n: f32,
        climb_m_s: f32,
        mass_kg: f32,
        dt_s: f32,
    ) -> f32 {
        let dt = clamp(dt_s, 0.0, 1.0);
        self.elapsed_s += dt;
        if self.mass_start_kg.is_none() && mass_kg.is_finite() && mass_kg > 0.0 {
            self.mass_start_kg = Some(mass_kg);
        }
        if self.held_n.is_none() && loop_n.is_finite() {
            let lp = self.loop_lp_n.get_or_insert(loop_n);
            *lp += (loop_n - *lp) * clamp(dt / AVERAGE_S, 0.0, 1.0);
        }
        let settled = (climb_m_s + TARGET_RATE_M_S).abs() < SETTLED_M_S;
        let held = match self.held_n {
            Some(h) => h,
            None if self.elapsed_s < MAX_CALIBRATE_S
                && !(self.elapsed_s >= CALIBRATE_S && self.sum_s >= AVERAGE_S) =>
            {
                if !settled {
                    self.sum_n_s = 0.0;
                    self.sum_s = 0.0;
                } else if self.elapsed_s > CALIBRATE_S - AVERAGE_S && loop_n.is_finite() {
                    self.sum_n_s += loop_n * dt;
                    self.sum_s += dt;
                }
                return loop_n;
            }
            None => {
                let ((lo, hi), mean) = if self.sum_s >= AVERAGE_S {
                    (SETTLED_BAND, self.sum_n_s / self.sum_s)
                } else {
                    (REFERENCE_BAND, self.loop_lp_n.unwrap_or(reference_n))
                };
                // The reference is the hover thrust known before the fault: a payload dropped
                // in the first phase (the measured mass fell past the deadband) lowers it too
                // (its band's floor held a thrust the loop no longer needed, and the descent
                // climbed from 5 m to 15 m).
                let dropped = match self.mass_start_kg {
                    Some(m) if mass_kg.is_finite() && mass_kg < MASS_DEADBAND * m => {
                        clamp(mass_kg / m, self.mass_floor(m), 1.0)
                            * self.share_change(self.share_start)
                    }
                    _ => 1.0,
                };
                let reference_n = reference_n * dropped;
                let h = if reference_n.is_finite() && reference_n > 0.0 {
                    let (lo_n, hi_n) = match self.measured_ref_n {
                        Some(m) => (
                            (lo * reference_n).at_most(lo * m),
                            (hi * reference_n).at_least(hi * m),
                        ),
                        None => (lo * reference_n, hi * reference_n),
                    };
                    clamp(mean, lo_n, hi_n)
                } else {
                    mean
                };
                self.held_n = Some(h);
                self.mass0_kg = (mass_kg.is_finite() && mass_kg > 0.0).then_some(mass_kg);
                self.share_held = self.mass0_kg.map(|_| self.share_now);
                self.climb_lp_m_s = if climb_m_s.is_finite() {
                    climb_m_s
                } else {
                    0.0
                };
                h
            }
        };
        let climb = if climb_m_s.is_finite() {
            climb_m_s
        } else {
            self.climb_lp_m_s
        };
        self.climb_lp_m_s += clamp(dt / GUST_TAU_S, 0.0, 1.0) * (climb - self.climb_lp_m_s);
        // The barometer's rate, once it reads slower than half the target rate (a descent
        // that hovered on a held thrust too high for it at 19 m for minutes), trims too.
        let baro_live = self.baro_still_s < BARO_LIVE_S;
        let (rate, deadband) = if baro_live {
            (
                (self.rise_lp_m - self.rise_lp2_m) / RISE_TAU_S,
                -SLOWEST_RATE_M_S,
            )
        } else {
            (self.climb_lp_m_s, CLIMB_DEADBAND_M_S)
        };
        // Risen above the descent's start by the barometer's changes, the descent gives no
        // thrust back, and a climb beyond the alarm is trimmed whatever the inertial reads;
        // unless those same changes now read a sink ([`BARO_SINK_M_S`]): a machine that had
        // climbed 16 m on a payload dropped was trimmed to 30 % of its held thrust, and fell
        // back through the height it rose from at 7 m/s, the alarm still holding the trim while
        // its low-pass came down (verify seed 8137130, flight 5001).
        let baro_sinks = baro_live && rate < BARO_SINK_M_S;
        let risen = self.rise_lp_m > 0.5 * RISE_ALARM_M && !baro_sinks;
        let gust = clamp(
            -GUST_GAIN_PER_S * (climb - self.climb_lp_m_s) / crate::estimator::G0,
            -GUST_MAX_SHARE,
            if risen { 0.0 } else { GUST_MAX_SHARE },
        );
        let sd = self.climb_sd_m_s;
        let near = self.agl_m.is_finite() && self.agl_m < FLARE_AGL_M && sd <= FLARE_MAX_SD_M_S;
        // Anywhere, a descent read faster than the flare's rate by more than its drift could
        // explain ([`FLARE_SIGMAS`] of it) is surely too fast, and is flown so as well.
        let sure = -(-FLARE_RETURN_M_S + FLARE_SIGMAS * sd);
        let (ret, strong) = if near {
            (FLARE_RETURN_M_S, true)
        } else if baro_sinks {
            // The barometer's changes know no drift: a sink they read is flown as one.
            (FLARE_RETURN_M_S, true)
        } else if sd.is_finite() && rate < sure {
            (sure, true)
        } else {
            (TRIM_RETURN_M_S, false)
        };
        let (boost_max, boost_gain) = if strong {
            (FLARE_BOOST_MAX, FLARE_BOOST_GAIN)
        } else {
            (CLIMB_BOOST_MAX, BOOST_GAIN)
        };
        let giving_back = if risen {
            0.0
        } else {
            (rate - ret).at_most(0.0)
        };
        // Near the ground a descent faster than the flare's rate also gets thrust in proportion.
        let flare = if strong && !risen {
            clamp(
                -FLARE_P_PER_S * (rate - ret).at_most(0.0) / crate::estimator::G0,
                0.0,
                FLARE_BOOST_MAX,
            )
        } else {
            0.0
        };
        let alarm = if baro_sinks {
            0.0
        } else {
            (self.rise_lp_m - RISE_ALARM_M) * RISE_GAIN_PER_S
        };
        let climbing = (rate - deadband).at_least(alarm).at_least(0.0) + giving_back;
        self.climb_trim = clamp(
            self.climb_trim
                + CLIMB_TRIM_PER_M
                    * climbing
                    * dt
                    * if self.climb_trim < 0.0 {
                        boost_gain
                    } else {
                        1.0
                    },
            -boost_max,
            CLIMB_TRIM_MAX,
        );
        let late = (self.elapsed_s + self.silent_s
            - self.from_agl_m
                / if self.unsensed {
                    TARGET_RATE_M_S
                } else {
                    EXPECTED_RATE_M_S
                })
        .at_least(0.0);
        let mass_share = match self.mass0_kg {
            Some(m0) if mass_kg.is_finite() => {
                if mass_kg < MASS_DEADBAND * m0 {
                    self.mass_dropped = true;
                }
                if self.mass_dropped {
                    // A payload dropped: the thrust held follows the mass, never above it.
                    clamp(mass_kg / m0, self.mass_floor(m0), 1.0)
                        * self.share_change(self.share_held)
                } else {
                    1.0
                }
            }
            _ => 1.0,
        };
        held * mass_share
            * if self.unsensed {
                (1.0 - UNSENSED_FALL_PER_S * late).at_least(UNSENSED_MIN_SHARE)
            } else {
                (1.0 - FALL_PER_S * late).at_least(MIN_SHARE)
            }
            * (1.0 + gust - self.climb_trim + flare)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reading that alternates on every sample by about the step limit (its edges either
    /// side of it) sums to no climb,
    /// whatever side of it each edge falls; a steady climb under it sums in full, and an
    /// offset's step beyond it not at all.
    #[test]
    fn the_barometer_sum_ignores_an_alternation_and_an_offset() {
        let mut d = BlindDescent::new(10.0);
        let mut noise = 0.37f32;
        for k in 0..20_000 {
            noise = (noise * 997.0 + 0.123).fract();
            let side = if k % 2 == 0 { 0.75 } else { -0.75 };
            d.baro(10.0 + side + 0.1 * (noise - 0.5), 0.001);
            assert!(d.rise_m.abs() < 0.2, "{} m at sample {k}", d.rise_m);
        }
        let mut d = BlindDescent::new(10.0);
        for k in 0..2_000 {
            let offset = if k >= 1_000 { 5.0 } else { 0.0 };
            d.baro(10.0 + 0.001 * k as f32 + offset, 0.001);
        }
        assert!((d.rise_m - 1.999).abs() < 0.01, "{}", d.rise_m);
    }

    #[test]
    fn flies_the_loop_then_holds_its_average_within_the_band() {
        let mut d = BlindDescent::new(20.0);
        let dt = 0.01;
        let mut t = 0.0;
        while d.calibrating() {
            // The loop's thrust settles from 14 N to 10 N.
            let loop_n = if t < 2.0 { 14.0 } else { 10.0 };
            let flown = d.step(loop_n, 10.5, -0.6, f32::NAN, dt);
            if d.calibrating() {
                assert_eq!(flown, loop_n);
            }
            t += dt;
            assert!(t < CALIBRATE_S + 0.1);
        }
        assert!(t >= CALIBRATE_S - dt);
        // From then on the loop's thrust no longer matters.
        assert_eq!(d.step(99.0, 10.5, -0.6, f32::NAN, dt), d.held_n().unwrap());
        let held = d.held_n().expect("held");
        assert!((held - 10.0).abs() < 0.05, "{held}");
        // A settled loop's thrust far from the reference is bounded by the settled band ...
        let mut wild = BlindDescent::new(20.0);
        for _ in 0..500 {
            wild.step(30.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert_eq!(wild.held_n(), Some(SETTLED_BAND.1 * 10.0));
        // The band reaches the measured weight's too: a reference from a mass told light does
        // not cut a settled loop's thrust, while a measured weight that agrees still bounds it.
        let mut told_light = BlindDescent::new(20.0);
        while told_light.calibrating() {
            told_light.measured_reference(25.0);
            told_light.step(30.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert!((told_light.held_n().unwrap() - 30.0).abs() < 1e-3);
        let mut agreeing = BlindDescent::new(20.0);
        while agreeing.calibrating() {
            agreeing.measured_reference(10.0);
            agreeing.step(30.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert_eq!(agreeing.held_n(), Some(SETTLED_BAND.1 * 10.0));
        // ... and one that never settled flies the loop to the longest first phase, then holds
        // the loop's low-passed thrust within the reference's narrower band.
        let mut swinging = BlindDescent::new(20.0);
        let mut t = 0.0;
        while swinging.calibrating() {
            let v = if (t as u32).is_multiple_of(2) {
                -0.2
            } else {
                -1.0
            };
            swinging.step(10.5, 10.0, v, f32::NAN, dt);
            t += dt;
            assert!(t < MAX_CALIBRATE_S + 0.1);
        }
        assert!(t >= MAX_CALIBRATE_S - dt, "{t}");
        assert!((swinging.held_n().unwrap() - 10.5).abs() < 1e-3);
        let mut wild = BlindDescent::new(20.0);
        while wild.calibrating() {
            wild.step(30.0, 10.0, -2.0, f32::NAN, dt);
        }
        assert_eq!(wild.held_n(), Some(REFERENCE_BAND.1 * 10.0));
        // Late, the thrust falls slowly, never below its floor.
        let mut late = BlindDescent::new(1.0);
        let mut last = f32::INFINITY;
        for _ in 0..100_000 {
            let f = late.step(10.0, 10.0, -0.6, f32::NAN, dt);
            assert!(f <= last + 1e-6 && f >= MIN_SHARE * 10.0 - 1e-4);
            last = f;
        }
        assert!((last - MIN_SHARE * 10.0).abs() < 1e-3);
    }

    /// Held, the thrust resists a sudden sink (a downdraft) and hardly a slow drift.
    #[test]
    fn a_gust_is_resisted_and_a_drift_hardly() {
        let dt = 0.01;
        let held = |d: &mut BlindDescent| {
            while d.calibrating() {
                d.step(10.0, 10.0, -0.6, f32::NAN, dt);
            }
        };
        let mut gusty = BlindDescent::new(100.0);
        held(&mut gusty);
        let mut most: f32 = 0.0;
        for _ in 0..100 {
            most = most.at_least(gusty.step(10.0, 10.0, -1.1, f32::NAN, dt));
        }
        assert!(most > 10.5, "a 0.5 m/s sink met with {most} N");
        let mut drifting = BlindDescent::new(100.0);
        held(&mut drifting);
        let mut v = -0.6;
        let mut last = 0.0;
        for _ in 0..2000 {
            v -= 0.01 * dt;
            last = drifting.step(10.0, 10.0, v, f32::NAN, dt);
        }
        assert!(
            (last - 10.0).abs() < 0.1,
            "a drift of 0.01 m/s^2 met with {last} N"
        );
    }

    /// Without sensors the thrust is held from the start, and falls once late.
    #[test]
    fn a_sensorless_descent_holds_then_falls_late() {
        let dt = 0.01;
        let mut d = BlindDescent::sensorless(5.0, 10.0);
        assert!(!d.calibrating());
        // Until its height at the expected rate (10 s) the thrust is held.
        for _ in 0..990 {
            assert_eq!(d.step(99.0, 10.0, f32::NAN, f32::NAN, dt), 10.0);
        }
        let mut last = 10.0;
        for _ in 0..10_000 {
            let f = d.step(99.0, 10.0, f32::NAN, f32::NAN, dt);
            assert!(f <= last && f >= MIN_SHARE * 10.0 - 1e-4, "{f}");
            last = f;
        }
        assert!(last < 9.5);
        assert_eq!(
            BlindDescent::sensorless(5.0, f32::NAN).step(1.0, 1.0, f32::NAN, f32::NAN, dt),
            0.0
        );
    }

    /// A descent that reads a steady climb trims its thrust down until it descends.
    #[test]
    fn a_climbing_descent_trims_its_thrust() {
        let dt = 0.01;
        let mut d = BlindDescent::new(100.0);
        while d.calibrating() {
            d.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        let mut last = 0.0;
        for _ in 0..2000 {
            last = d.step(10.0, 10.0, 1.0, f32::NAN, dt);
        }
        assert!(last < 9.0, "climbing at 1 m/s for 20 s still held {last} N");
        assert!(last >= 10.0 * (1.0 - CLIMB_TRIM_MAX - GUST_MAX_SHARE) - 1e-3);
        // A payload dropped: climbing at 3 m/s, the thrust falls to a half within 10 s ...
        let mut d = BlindDescent::new(100.0);
        while d.calibrating() {
            d.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        for _ in 0..1000 {
            last = d.step(10.0, 10.0, 3.0, f32::NAN, dt);
        }
        assert!(last < 6.0, "climbing at 3 m/s for 10 s still held {last} N");
        // ... and gives it back once it descends fast, and more, within the boost.
        for _ in 0..5000 {
            last = d.step(10.0, 10.0, -2.0, f32::NAN, dt);
            assert!(last <= 10.0 * (1.0 + GUST_MAX_SHARE + CLIMB_BOOST_MAX) + 1e-3);
        }
        assert!(
            (last - 10.0 * (1.0 + CLIMB_BOOST_MAX)).abs() < 1e-3,
            "descending at 2 m/s held {last} N"
        );
    }

    /// A payload dropped shows as a fall of the measured mass: the thrust held follows it
    /// down; a mass that wanders within the deadband, or grows, changes nothing.
    #[test]
    fn a_dropped_payload_scales_the_thrust_held_and_nothing_else_does() {
        let dt = 0.01;
        let mut d = BlindDescent::new(100.0);
        while d.calibrating() {
            d.step(10.0, 10.0, -0.6, 2.0, dt);
        }
        let mut last = 0.0;
        for k in 0..1000 {
            let wander = 2.0 * (1.0 + 0.1 * ((k % 7) as f32 / 7.0 - 0.5));
            last = d.step(10.0, 10.0, -0.6, wander, dt);
        }
        assert!((last - 10.0).abs() < 1e-3, "{last}");
        for _ in 0..200 {
            last = d.step(10.0, 10.0, -0.6, 3.0, dt);
        }
        assert!(
            (last - 10.0).abs() < 1e-3,
            "a heavier reading raised it to {last}"
        );
        // Half the mass dropped, measured through a low-pass.
        let mut m = 2.0f32;
        for _ in 0..300 {
            m += (1.0 - m) * dt / 0.25;
            last = d.step(10.0, 10.0, -0.6, m, dt);
        }
        assert!((last - 5.0).abs() < 0.1, "after the drop it held {last} N");
        // A gust's dip of the measured mass after it does not ratchet the thrust down.
        for _ in 0..50 {
            d.step(10.0, 10.0, -0.6, 0.8, dt);
        }
        for _ in 0..50 {
            last = d.step(10.0, 10.0, -0.6, 1.0, dt);
        }
        assert!((last - 5.0).abs() < 0.1, "after a dip it held {last} N");
    }

    /// A payload dropped lowers the thrust held by the change of the share that carries the
    /// weight at the target rate as well as by the mass (a lighter machine's rotors gain more
    /// from the descent's inflow); without a drop that share's wander changes nothing.
    #[test]
    fn a_dropped_payload_takes_the_lighter_rotors_inflow_gain_off_too() {
        let dt = 0.01;
        let mut d = BlindDescent::new(100.0);
        while d.calibrating() {
            d.inflow_share(0.94, 0.94);
            d.step(10.0, 10.0, -0.6, 2.0, dt);
        }
        let mut last = 0.0;
        for k in 0..500 {
            // The share wanders with the measured mass, within the deadband: nothing changes.
            d.inflow_share(0.94 - 0.01 * (k % 3) as f32, 0.94);
            last = d.step(10.0, 10.0, -0.6, 2.0 - 0.1 * (k % 3) as f32, dt);
        }
        assert!((last - 10.0).abs() < 1e-3, "{last}");
        for _ in 0..500 {
            d.inflow_share(0.91, 0.94);
            last = d.step(10.0, 10.0, -0.6, 1.0, dt);
        }
        let want = 5.0 * 0.91 / 0.94;
        assert!((last - want).abs() < 1e-3, "held {last} N, not {want}");
        // The change is bounded: a share gone wild takes off at most a fifth.
        for _ in 0..10 {
            d.inflow_share(0.1, 0.94);
            last = d.step(10.0, 10.0, -0.6, 1.0, dt);
        }
        assert!((last - 4.0).abs() < 1e-3, "{last}");
    }

    /// A thrust held at once as the IMU went (`hold_now`, no measured mass then) follows a
    /// payload dropped in the outage once the IMU is back and measures the lighter machine,
    /// against the mass that thrust carried; a mass measured as carried changes nothing.
    #[test]
    fn a_thrust_held_as_the_imu_went_follows_a_drop_seen_on_its_return() {
        let dt = 0.01;
        let fly = |carries_kg: f32, measured_kg: f32| {
            let mut d = BlindDescent::new(10.0).with_mass(4.0).with_empty(0.5);
            d.hold_now(39.0, carries_kg, 0.95);
            assert_eq!(d.step(39.0, 39.0, f32::NAN, f32::NAN, dt), 39.0);
            let mut last = 0.0;
            for _ in 0..100 {
                d.inflow_share(0.95, 0.95);
                last = d.step(39.0, 39.0, 0.0, measured_kg, dt);
            }
            last
        };
        let dropped = fly(4.0, 1.0);
        assert!((dropped - 39.0 * 0.25).abs() < 0.1, "held {dropped} N");
        // The thrust held was the weight measured, 3 kg (a payload told 1 kg heavy): 3 kg
        // measured again is no drop.
        let told_heavy = fly(3.0, 3.0);
        assert!((told_heavy - 39.0).abs() < 0.1, "held {told_heavy} N");
    }

    /// A failed barometer whose reading moves tells a climb the inertial solution misses, and
    /// the thrust is trimmed; a reading frozen from the start, a descent it reads, an offset's
    /// step and spikes trim nothing.
    #[test]
    fn a_moving_barometer_trims_a_climb_the_inertial_solution_misses() {
        let dt = 0.01;
        let fly = |baro: &dyn Fn(u32) -> f32| {
            let mut d = BlindDescent::new(100.0);
            let mut last = 0.0;
            for k in 0..3000 {
                d.baro(baro(k), dt);
                // The inertial solution reads the target descent all the while.
                last = d.step(10.0, 10.0, -0.6, f32::NAN, dt);
            }
            last
        };
        let t = |k: u32| k as f32 * dt;
        let climbing = fly(&|k| 1000.0 + 0.5 * t(k));
        assert!(
            climbing < 5.0,
            "climbing at 0.5 m/s by the barometer held {climbing} N"
        );
        let slow = fly(&|k| 1000.0 - 0.1 * t(k));
        assert!(
            slow < 9.0,
            "descending at 0.1 m/s by the barometer held {slow} N"
        );
        // Slower than the slowest rate budgeted (0.45 m/s) is trimmed too: with a deadband at
        // half the target rate, 0.3 m/s, a descent from 58 m was not down in time.
        let budget = fly(&|k| 1000.0 - 0.4 * t(k));
        assert!(
            budget < 9.8,
            "descending at 0.4 m/s by the barometer held {budget} N"
        );
        let descent = |k: u32| 1000.0 - 0.6 * t(k);
        for (what, got) in [
            ("frozen", fly(&|_| 1000.0)),
            ("descending", fly(&descent)),
            (
                "an offset's step",
                fly(&|k| descent(k) + if k > 1000 { 30.0 } else { 0.0 }),
            ),
            (
                "spikes",
                fly(&|k| descent(k) + if k % 50 == 0 { 5.0 } else { 0.0 }),
            ),
        ] {
            assert!((got - 10.0).abs() < 1e-3, "{what}: {got} N");
        }
    }

    /// Time carried from a silence or an earlier descent counts towards the deadline and the
    /// late fall of the thrust, not towards the first phase.
    #[test]
    fn carried_time_counts_towards_the_deadline_only() {
        let dt = 0.01;
        let mut fresh = BlindDescent::sensorless(1.0, 10.0);
        fresh.unsensed(1.0);
        let mut carried = fresh;
        carried.carry(10.0);
        assert!(!fresh.overdue() && carried.overdue());
        assert_eq!(carried.time_s(), 10.0);
        let (a, b) = (
            fresh.step(10.0, 10.0, f32::NAN, f32::NAN, dt),
            carried.step(10.0, 10.0, f32::NAN, f32::NAN, dt),
        );
        assert!(b < a, "late by 10 s the thrust held {b} N against {a} N");
        // A silence in the first phase leaves it as long as it was.
        let mut first = BlindDescent::new(50.0);
        first.carry(30.0);
        for _ in 0..100 {
            first.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert!(first.calibrating());
        for n in [f32::NAN, f32::INFINITY, -1.0] {
            let mut d = BlindDescent::new(1.0);
            d.carry(n);
            assert_eq!(d.time_s(), 0.0, "{n}");
        }
    }

    /// A climb the barometer's changes show is trimmed; once those same changes read a fast
    /// sink, the thrust comes back though the sum still stands above the descent's start (the
    /// alarm held the trim there: a machine that climbed 16 m on a payload dropped fell back at
    /// 7 m/s, verify seed 8137130, flight 5001). A descent they read at the slowest rate
    /// budgeted is left alone; one slower is trimmed.
    #[test]
    fn a_sink_the_barometer_reads_lifts_the_rise_alarm() {
        let dt = 0.01;
        let mut d = BlindDescent::new(100.0);
        let mut alt = 1000.0f32;
        let mut thrust = 0.0;
        // Calibrated on the inertial rate first.
        while d.calibrating() {
            d.baro(alt, dt);
            d.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        // Up 16 m at 2 m/s by the barometer, the inertial solution reading the target descent.
        for _ in 0..800 {
            alt += 2.0 * dt;
            d.baro(alt, dt);
            thrust = d.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert!(thrust < 5.0, "climbing by the barometer held {thrust} N");
        // Down at 4 m/s: within 3 s (the barometer's rate is low-passed twice over 1 s) the
        // thrust is brought back towards the held one as near the ground (the flare's term),
        // the machine still above where it rose from.
        for _ in 0..300 {
            alt -= 4.0 * dt;
            d.baro(alt, dt);
            thrust = d.step(10.0, 10.0, -0.6, f32::NAN, dt);
        }
        assert!(alt > 1000.0 + RISE_ALARM_M, "{alt}");
        assert!(
            thrust > 7.5,
            "falling at 4 m/s by the barometer held {thrust} N"
        );
    }

    /// A payload dropped just before the descent began is seen against the mass known then:
    /// the reference, and so the band the thrust held is kept in, follows the lighter machine.
    #[test]
    fn a_payload_dropped_before_the_first_step_lowers_the_reference() {
        let dt = 0.01;
        let fly = |d: &mut BlindDescent| {
            while d.calibrating() {
                // The loop holds the target rate on the light machine's thrust.
                d.step(5.0, 10.0, -0.6, 1.0, dt);
            }
            d.held_n().unwrap()
        };
        let told = fly(&mut BlindDescent::new(100.0).with_mass(2.0));
        assert!((told - 5.0).abs() < 1e-3, "held {told} N");
        // Measured against its own first sample, the drop is not seen: the band's floor holds.
        let unseen = fly(&mut BlindDescent::new(100.0));
        assert!(
            (unseen - SETTLED_BAND.0 * 10.0).abs() < 1e-3,
            "held {unseen} N"
        );
    }

    #[test]
    fn any_input_gives_a_finite_thrust_once_held() {
        let mut d = BlindDescent::new(f32::NAN);
        for k in 0..1000 {
            let x = if k % 3 == 0 { f32::NAN } else { 5.0 };
            let f = d.step(x, 8.0, x, x, 0.01);
            if !d.calibrating() {
                assert!(f.is_finite(), "{f}");
            }
        }
    }

    /// A descent without sensors: its height is the highest reckoned; its thrust starts to fall
    /// once its height at the target rate has passed, faster than a sensed one's and to a
    /// higher floor; it is overdue only 7 s after its height at the expected rate.
    /// Near the ground by a well-known inertial height, a descent read faster than the flare's
    /// rate gets more thrust within a second; high up, or with the height unknown,
    /// the same descent gets only the slow boost; a descent at the target rate gets nothing.
    #[test]
    fn the_flare_near_the_ground_resists_a_fast_descent() {
        let dt = 0.01;
        let fly = |agl: f32, climb: f32| {
            let mut d = BlindDescent::new(10.0);
            while d.calibrating() {
                d.step(10.0, 10.0, -0.6, f32::NAN, dt);
            }
            let first = {
                d.height(agl, 0.1);
                d.step(10.0, 10.0, climb, f32::NAN, dt)
            };
            let mut last = first;
            for _ in 0..100 {
                d.height(agl, 0.1);
                last = d.step(10.0, 10.0, climb, f32::NAN, dt);
            }
            (first, last)
        };
        let (near_first, near_last) = fly(2.0, -1.5);
        let (high_first, high_last) = fly(20.0, -1.5);
        let (unknown_first, unknown_last) = fly(f32::NAN, -1.5);
        // (The first step's response is the gust term's, the same for both.)
        assert_eq!(near_first, high_first);
        assert!(near_last > high_last + 0.5, "{near_last} {high_last}");
        assert_eq!((high_first, high_last), (unknown_first, unknown_last));
        let (steady_first, steady_last) = fly(2.0, -0.6);
        assert_eq!((steady_first, steady_last), fly(20.0, -0.6));
    }

    #[test]
    fn a_descent_without_sensors_falls_sooner_to_a_higher_floor_and_ends_later() {
        let dt = 0.01;
        let mut d = BlindDescent::sensorless(6.0, 10.0);
        d.unsensed(4.0);
        d.unsensed(f32::NAN);
        d.unsensed(9.0);
        let mut t = 0.0f32;
        let mut last = 10.0;
        let mut first_overdue = None;
        while t < 60.0 {
            d.unsensed(5.0);
            let f = d.step(f32::NAN, 10.0, f32::NAN, f32::NAN, dt);
            t += dt;
            if t < 9.0 / TARGET_RATE_M_S - dt {
                assert_eq!(f, 10.0, "at {t} s");
            }
            assert!(
                f <= last + 1e-6 && f >= UNSENSED_MIN_SHARE * 10.0 - 1e-4,
                "{f} at {t} s"
            );
            last = f;
            if d.overdue() && first_overdue.is_none() {
                first_overdue = Some(t);
            }
        }
        assert!((last - UNSENSED_MIN_SHARE * 10.0).abs() < 1e-3, "{last}");
        let end = 9.0 / EXPECTED_RATE_M_S + UNSENSED_END_S;
        assert!(
            (first_overdue.expect("overdue") - end).abs() < 0.02,
            "{first_overdue:?}"
        );
        // A sensed descent of the same height is overdue far sooner.
        let mut sensed = BlindDescent::sensorless(9.0, 10.0);
        let mut t = 0.0;
        while !sensed.overdue() {
            sensed.step(f32::NAN, 10.0, f32::NAN, f32::NAN, dt);
            t += dt;
        }
        assert!(
            (t - (9.0 / SLOWEST_RATE_M_S + OVERDUE_SLACK_S)).abs() < 0.02,
            "{t}"
        );
    }
}
