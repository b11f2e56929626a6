//! The failsafe monitors: the barometer's health (out of range, refused by the filter's gate,
//! or frozen while the inertial solution departs from it) and the battery (filtered voltage below
//! the critical one for a time). Each reports its cause; the controller turns a cause into the
//! `Failsafe` mode through the mode table (`crate::modes`). The link's loss is a matter of time
//! and is judged where the frames arrive (`FlightController::on_sensor`).

use crate::math::clamp;
use crate::math::sqrt;
use crate::math::Bounds;

/// Time in flight without a usable barometer sample that makes the barometer failed, s.
pub const BARO_FAULT_S: f32 = 0.3;
/// A barometer reading unchanged this long while the inertial solution departs from it by
/// `BARO_FROZEN_DEPARTURE_M` is taken as frozen, s.
pub const BARO_FROZEN_S: f32 = 0.5;
/// A barometer refused for more than this share of its samples over about
/// [`BARO_REFUSED_TAU_S`] has failed too, each refusal shorter than `BARO_FAULT_S` (an offset
/// of -10 Pa for 0.28 s every 0.5 s at 5,000 m, its onsets seen or not, left the filter on
/// the offset's level: 1.3 m high in the landing, a touchdown at 1.1 m/s).
pub const BARO_REFUSED_SHARE: f32 = 0.4;
/// See [`BARO_REFUSED_SHARE`], s.
const BARO_REFUSED_TAU_S: f32 = 1.0;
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
    let t = unchanged_s.at_least(0.0);
    BARO_FROZEN_DEPARTURE_M
        + BARO_FROZEN_RATE_ERROR_M_S * t
        + 0.5 * BARO_FROZEN_BIAS_ERROR_M_S2 * t * t
}
/// How long a failed barometer must read as a sound one before it is taken back, s.
pub const BARO_RETURN_S: f32 = 2.0;
/// Time constant of the low-pass the return is judged on, s (white noise of 0.3 m, a
/// barometer's at 10,000 m, is 0.03 m through it at 250 Hz).
const BARO_RETURN_TAU_S: f32 = 0.2;
/// Least distance between the reading and the inertial solution that forbids the return, m,
/// growing by the inertial solution's drift since the fault, m/s ... (tight: a reading
/// taken back 1.3 m off, an offset of 6 Pa at 8,900 m below the step threshold, flew the
/// landing's law on it and touched down at 0.59 m/s; with the freeze detector's allowance,
/// 3 m after 20 s, it had been taken back; campaign seed 1, flight 55)
const BARO_RETURN_LEVEL_M: f32 = 0.5;
const BARO_RETURN_LEVEL_M_S: f32 = 0.02;
/// ... and between their changes over the window, m, growing by this per second of it, m/s.
const BARO_RETURN_AGREE_M: f32 = 0.3;
const BARO_RETURN_AGREE_M_S: f32 = 0.1;
/// A reading unchanged this long is not yet back (a freeze that has not ended), s.
const BARO_RETURN_STILL_S: f32 = 1.0;

/// Watches a failed barometer for its return: a freeze that ended, an offset gone. It is
/// taken back once, for [`BARO_RETURN_S`], its reading has moved (never unchanged for
/// [`BARO_RETURN_STILL_S`]), without a step, within [`BARO_RETURN_LEVEL_M`] plus the inertial
/// solution's own error since the fault of the altitude that solution holds, and by what it
/// moved. The inertial solution is the reference: it carried the altitude from the last sound
/// sample, so an offset still there, or a reading stuck, keeps the barometer failed. (Latched
/// for the rest of the flight, a freeze that ended after 10 s left a machine 38 m up to a blind
/// descent of 50 s on a sound barometer, touching down at 1.09 m/s: campaign seed 1, flight 812;
/// of the blind touchdowns over 1 m/s on seeds 1 and 2, 12 of 19 came after the fault had
/// ended.)
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaroReturn {
    /// Time since the barometer failed, s.
    failed_s: f32,
    /// The reading and the inertial altitude low-passed alike, and the inertial altitude, m, at
    /// the last sample.
    last: Option<(f32, f32, f32)>,
    /// The raw reading at the last sample, m, and how long it has not changed, s.
    raw: f32,
    still_s: f32,
    /// The two low-passed altitudes at the window's start, m, and its length, s.
    from: Option<(f32, f32)>,
    window_s: f32,
}

impl BaroReturn {
    /// One step while the barometer is failed: its reading `baro_m` (NaN when implausible),
    /// the inertial altitude `inertial_m`, the step threshold of the barometer's changes,
    /// m. `Some` once it is back: how far it reads above the inertial altitude, m (low-passed;
    /// within the level allowance: the controller removes it, so that an offset smaller than a
    /// step that stayed is not flown).
    pub fn step(&mut self, baro_m: f32, inertial_m: f32, step_m: f32, dt_s: f32) -> Option<f32> {
        self.step_within(baro_m, inertial_m, step_m, 0.0, dt_s)
    }

    /// As [`BaroReturn::step`], the level allowed wider by `extra_level_m`, m: for a reading
    /// after a stretch with neither sensor, which may lie as far from the reckoning as the
    /// reckoning from the truth.
    pub fn step_within(
        &mut self,
        baro_m: f32,
        inertial_m: f32,
        step_m: f32,
        extra_level_m: f32,
        dt_s: f32,
    ) -> Option<f32> {
        let dt = clamp(dt_s, 0.0, 1.0);
        self.failed_s += dt;
        if !baro_m.is_finite() || !inertial_m.is_finite() {
            self.last = None;
            self.from = None;
            return None;
        }
        let Some((lp, lp_inertial, inertial_before)) = self.last else {
            self.last = Some((baro_m, inertial_m, inertial_m));
            self.raw = baro_m;
            self.still_s = 0.0;
            self.from = None;
            return None;
        };
        let stepped = (baro_m - self.raw - (inertial_m - inertial_before)).abs() > step_m;
        self.still_s = if baro_m == self.raw {
            self.still_s + dt
        } else {
            0.0
        };
        self.raw = baro_m;
        // The same low-pass for both, so that its lag in a descent is no difference.
        let alpha = clamp(dt / BARO_RETURN_TAU_S, 0.0, 1.0);
        let (lp, lp_inertial) = if stepped {
            (baro_m, inertial_m)
        } else {
            (
                lp + (baro_m - lp) * alpha,
                lp_inertial + (inertial_m - lp_inertial) * alpha,
            )
        };
        self.last = Some((lp, lp_inertial, inertial_m));
        let level = BARO_RETURN_LEVEL_M
            + BARO_RETURN_LEVEL_M_S * self.failed_s
            + extra_level_m.at_least(0.0);
        let level_ok = (lp - lp_inertial).abs() <= level;
        if stepped || self.still_s > BARO_RETURN_STILL_S || !level_ok {
            self.from = None;
            return None;
        }
        let Some((lp0, inertial0)) = self.from else {
            self.from = Some((lp, lp_inertial));
            self.window_s = 0.0;
            return None;
        };
        self.window_s += dt;
        let agree = BARO_RETURN_AGREE_M + BARO_RETURN_AGREE_M_S * self.window_s;
        if ((lp - lp0) - (lp_inertial - inertial0)).abs() > agree {
            self.from = Some((lp, lp_inertial));
            self.window_s = 0.0;
            return None;
        }
        (self.window_s >= BARO_RETURN_S).then_some(lp - lp_inertial)
    }
}

/// The barometer's departure from the inertial solution is fitted as a line over windows of
/// this length, s, once the IMU is back from a stretch without either sensor ([`ReckonFit`]).
pub const RECKON_FIT_S: f32 = 0.2;
/// A reading that does not change for this long within a window starts the window again, s
/// ...
const RECKON_FIT_STILL_S: f32 = 0.3;
/// ... and a window gives a line only if the reading changed this many times in it: a frozen
/// reading fits the line the inertial solution's motion draws (with a still run of 0.3 s
/// alone, longer than the window, a barometer frozen through an IMU glitch of 0.21 s was
/// taken back, and the landing on it struck at 1.3 m/s: verify seed 3, flight 1071), and a
/// quantized one in slow flight repeats itself for tenths of a second (a stillness of 0.05 s
/// that started the window again never let one of 1.2 Pa steps give a line: seed 4, flight
/// 1959).
const RECKON_FIT_CHANGES: u16 = 4;

/// Windows that end later than this after the IMU's return give no line, s: by then the
/// inertial solution's own drift (its bias error) bends the departure, and extrapolated back
/// to the return the line's intercept walks (a barometer offset of -100 Pa begun in a loss of
/// every sensor for 3 s, 9.2 m off at the return, was 7.9 m off by a window 9 s later and
/// taken back: an outside tester, touchdown at 1.97 m/s).
pub const RECKON_FIT_WITHIN_S: f32 = 1.0;

/// The line a [`ReckonFit`] window gives: the barometer's departure from the inertial
/// solution when the IMU came back, m, how fast it grows, m/s (the error of the climb rate
/// the reckoning left), that rate's standard error, m/s, and the residuals' RMS, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReckonLine {
    /// Departure at the IMU's return, m.
    pub at_return_m: f32,
    /// Its growth, m/s.
    pub rate_m_s: f32,
    /// The growth's standard error, m/s.
    pub rate_sd_m_s: f32,
    /// RMS of the residuals about the line, m.
    pub rms_m: f32,
}

/// After a stretch flown with neither sensor, the thrust model's reckoning has left the
/// altitude filter off in height and in climb rate, and the IMU, back, carries both errors on:
/// a sound barometer then departs from the filter along a line, its slope the climb-rate error,
/// where an offset that began in the stretch departs by a constant and a frozen reading does
/// not move. The fit is that line, by least squares over windows of [`RECKON_FIT_S`], its time
/// counted from the IMU's return (so that a later window still gives the departure then).
/// (Judged on its distance alone, a barometer that read 9 m above the reckoning after a payload
/// of 3 kg dropped in a loss of every sensor for a second was never taken back, and the blind
/// descent on the filter's climb rate, 14 m/s off, climbed to 670 m: an outside tester.)
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReckonFit {
    /// Time since the IMU came back, s (`None`: no sample yet).
    since_s: Option<f32>,
    /// The first departure, m: the sums are of departures less it (their precision in `f32`).
    origin_m: f32,
    /// The window's sums: count, time, time squared, departure, time by departure, departure
    /// squared; and its length, s.
    n: f32,
    st: f32,
    stt: f32,
    sr: f32,
    s_tr: f32,
    srr: f32,
    window_s: f32,
    /// How long the reading has not changed, s, and how many times it changed in the window.
    still_s: f32,
    changes: u16,
}

impl ReckonFit {
    /// One sample after the IMU's return: the barometer's departure from the inertial altitude,
    /// m, whether its reading changed since the last one, and the time since that one, s.
    /// `Some` at the end of each window.
    pub fn push(&mut self, departure_m: f32, changed: bool, dt_s: f32) -> Option<ReckonLine> {
        if !departure_m.is_finite() {
            self.restart_window();
            return None;
        }
        let t = match self.since_s {
            Some(t) => t + clamp(dt_s, 0.0, 1.0),
            None => {
                self.origin_m = departure_m;
                0.0
            }
        };
        self.since_s = Some(t);
        self.still_s = if changed {
            self.changes = self.changes.saturating_add(1);
            0.0
        } else {
            self.still_s + clamp(dt_s, 0.0, 1.0)
        };
        if self.still_s > RECKON_FIT_STILL_S {
            self.restart_window();
            return None;
        }
        if self.n > 0.0 {
            self.window_s += clamp(dt_s, 0.0, 1.0);
        }
        let r = departure_m - self.origin_m;
        self.n += 1.0;
        self.st += t;
        self.stt += t * t;
        self.sr += r;
        self.s_tr += t * r;
        self.srr += r * r;
        if self.window_s < RECKON_FIT_S || self.n < 3.0 {
            return None;
        }
        if t > RECKON_FIT_WITHIN_S {
            self.restart_window();
            return None;
        }
        let line = self.line().filter(|_| self.changes >= RECKON_FIT_CHANGES);
        self.restart_window();
        line
    }

    /// Time since the first sample after the IMU's return, s (0 before it).
    pub fn since_s(&self) -> f32 {
        self.since_s.unwrap_or(0.0)
    }

    fn restart_window(&mut self) {
        *self = Self {
            since_s: self.since_s,
            origin_m: self.origin_m,
            ..Self::default()
        };
    }

    fn line(&self) -> Option<ReckonLine> {
        let n = self.n;
        let mt = self.st / n;
        let mr = self.sr / n;
        let stt = self.stt - n * mt * mt;
        let s_tr = self.s_tr - n * mt * mr;
        let srr = self.srr - n * mr * mr;
        if stt.is_nan() || stt <= 0.0 {
            return None;
        }
        let rate = s_tr / stt;
        let rms = sqrt((srr - rate * s_tr).at_least(0.0) / (n - 2.0));
        let line = ReckonLine {
            at_return_m: self.origin_m + mr - rate * mt,
            rate_m_s: rate,
            rate_sd_m_s: rms / sqrt(stt),
            rms_m: rms,
        };
        (line.at_return_m.is_finite()
            && line.rate_m_s.is_finite()
            && rms.is_finite()
            && line.rate_sd_m_s.is_finite())
        .then_some(line)
    }
}

/// Time below the critical voltage that makes the battery critical, s.
pub const BATTERY_LOW_S: f32 = 1.0;
/// Time constant of the battery-voltage filter the critical-voltage failsafe judges, s.
const BATTERY_FILTER_S: f32 = 0.5;
/// Time constant of the battery voltage the thrust model compensates, s: a pack's sag under
/// load is at once, and the motors lose thrust with it. Compensated on the failsafe's filter,
/// a sag from 11.1 V to 8.0 V 0.19 m up in a landing took 0.2 s to be half made up, thrust fell
/// from 9.2 N to 6.6 N, and the machine struck at 0.84 m/s (an outside tester).
const BATTERY_THRUST_FILTER_S: f32 = 0.02;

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
    /// The IMU's frames were implausible for [`IMU_LOST_S`] in flight: no rates, no attitude.
    Imu,
}

/// Time in flight with every sensor frame's IMU reading implausible that begins the IMU
/// failsafe, s. Without rates the attitude loop can only hold its trim, and an open-loop
/// attitude drifts: held in `hold`, an F450 whose IMU failed 10 m up tipped to 40 degrees in
/// 50 s and fell at 3.2 m/s. The campaign's glitches of up to 0.25 s are ridden out.
pub const IMU_LOST_S: f32 = 0.5;

/// The state the altitude filter should take when the barometer is found frozen: the inertial
/// solution since the reading last changed (altitude m, climb rate m/s, accelerometer bias m/s^2).
pub type InertialState = [f32; 3];

/// The vertical acceleration the freeze detector's inertial solution moves on
/// ([`BaroHealth::track`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VerticalAccel {
    /// The IMU's, m/s^2, gravity removed (the filter's bias is taken from it).
    Measured(f32),
    /// The thrust model's, m/s^2, as the filter moves on it (its error already taken out):
    /// known only to [`MODEL_FROZEN_ACCEL_ERROR_M_S2`], so the departure that judges a freeze
    /// grows by that. Only away from the ground, which the model does not know.
    Modelled(f32),
    /// Neither: the departure starts again from the filter, and only a reading that repeats
    /// itself longer than its noise allows is found frozen.
    Unknown,
}

/// How well the thrust model's acceleration is known to the freeze detector, m/s^2, and the
/// climb-rate error it starts with, m/s. Without the IMU a noise-free reading is never found
/// stuck, and a frozen one is found only by what the thrust model says the machine did: an
/// IMU failsafe's landing on a reading frozen 25 m up held a thrust of half the hover's for
/// 3 s, falling, while the unchanged reading read it still; the land detector's probe at any
/// height cut the motors 11.4 m up (an outside tester, twenty-sixth session). A tenth of `g`
/// is more than a measured weight's error; half `g` below the hover's thrust departs by it in
/// half a second.
pub const MODEL_FROZEN_ACCEL_ERROR_M_S2: f32 = 1.0;
/// See [`MODEL_FROZEN_ACCEL_ERROR_M_S2`].
pub const MODEL_FROZEN_RATE_ERROR_M_S: f32 = 0.3;

/// The barometer's health.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaroHealth {
    /// Time since the last usable sample, s.
    unusable_s: f32,
    /// The share of samples refused, low-passed over [`BARO_REFUSED_TAU_S`].
    refused_share: f32,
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
    /// The share of plausible samples that changed the reading, low-passed over
    /// [`CHANGE_TAU_S`], now and when the reading last changed; the share of changes that
    /// reversed the one before ([`REVERSAL_GAIN`]); the direction of the last change; and the
    /// odds of so long a run of repeats at that share ([`BARO_STUCK_ODDS`]).
    changed_share: f32,
    changed_share_at_change: f32,
    reversal_share: f32,
    rising: bool,
    /// The size of the reading's changes, Pa, averaged alike.
    change_pa: f32,
    repeat_odds: f32,
    /// The departure's allowance beyond the inertial solution's own errors, m, and its growth,
    /// m/s: the thrust model's error over the steps it moved on the model
    /// ([`VerticalAccel::Modelled`]), or the climb-rate error of a reckoning it started from
    /// ([`BaroHealth::reckoned_from`]).
    slack_m: f32,
    slack_rate_m_s: f32,
    /// Whether the departure has moved on the thrust model since it started.
    modelled: bool,
    /// Whether the inertial solution starts from a filter that has not found the climb rate
    /// since a take-back with nothing to start it on ([`BaroHealth::unknown_from_here`]).
    unknown_start: bool,
    /// A take-back after a stretch with neither sensor whose filter has not yet found the
    /// climb rate: an inertial solution started from it knows none; and the time since, s.
    after_take_back: bool,
    take_back_s: f32,
    /// Latched failure.
    failed: bool,
    /// A reading that moved again after standing still while the inertial solution left it
    /// (a freeze shorter than [`BARO_FROZEN_S`]): that solution, and how far from it the new
    /// reading may be ([`BaroHealth::take_thawed`]).
    thawed: Option<(InertialState, f32)>,
}

/// The filter's climb-rate standard deviation under which it has found the climb rate after a
/// take-back with nothing to start it on ([`BaroHealth::unknown_from_here`]), m/s.
const UNKNOWN_START_SD_M_S: f32 = 0.5;
/// ... and the time after it past which it is judged as any other, s.
const UNKNOWN_START_MAX_S: f32 = 1.0;

/// A reading unchanged at least this long, s, that moves again where the inertial solution
/// left it, ended a freeze ([`BaroHealth::take_thawed`]).
const BARO_THAW_MIN_S: f32 = 0.05;

/// Time constant of the share of samples that change the reading, s.
const CHANGE_TAU_S: f32 = 2.0;
/// A reading unchanged for `BARO_FROZEN_S` and for so many samples that a sensor this noisy,
/// which changed its reading on this share of its samples, would repeat itself so long with
/// odds below these, is frozen whatever the inertial solution says: slow flight moves a
/// frozen reading's departure by too little (a take-off at 0.2 m/s at a 7,178 m field flew
/// 2.3 s on a frozen reading, the landing's estimate held up by it read a sink of 0.25 m/s
/// while the machine sank at 0.52, and it touched down at 0.54 m/s: verify seed 2, flight
/// 1880). A sensor that repeats itself often (one read faster than it converts, or quantized
/// coarser than its noise) needs a longer run; one without noise is never judged so.
const BARO_STUCK_ODDS: f32 = 1e-9;
/// That judgement needs a reading that jitters: at least this share of its changes reverse
/// the one before (noise reverses about half of them; a noise-free reading, quantized or not,
/// follows the motion and hardly ever reverses, and repeats itself when the machine stops).
const BARO_JITTER_SHARE: f32 = 0.25;
/// ... and changes of at least this size on average, Pa: a sensor's noise (an MS5611's is
/// about 1.2 Pa, as is its resolution). A noise-free reading of a machine settling into a
/// still hover jitters too, by thousandths of a pascal, and then repeats itself: taken for
/// stuck, a sound barometer was failed 19 s into a 30 m hover at 4,000 m (an outside tester,
/// seventeenth session).
const BARO_JITTER_PA: f32 = 0.3;
/// Weight of each change in the share of reversals.
const REVERSAL_GAIN: f32 = 0.05;

/// What the filter holds now, for the freeze detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterNow {
    /// Altitude, m.
    pub altitude_m: f32,
    /// Climb rate, m/s.
    pub climb_rate_m_s: f32,
    /// How well the filter knows that climb rate (1-sigma), m/s.
    pub climb_sd_m_s: f32,
    /// Accelerometer bias, m/s^2.
    pub bias_m_s2: f32,
}

impl BaroHealth {
    /// Whether the barometer has been judged failed (until the next arming, or its return:
    /// [`BaroReturn`]).
    pub fn failed(&self) -> bool {
        self.failed
    }

    /// Takes a failed barometer back ([`BaroReturn`]): judged afresh from now.
    pub fn readmit(&mut self) {
        *self = Self::default();
    }

    /// How long the reading has not changed, s.
    pub fn unchanged_s(&self) -> f32 {
        self.same_s
    }

    /// Follows an inertial-only solution from the moment the reading last changed, so that a
    /// frozen barometer shows as a growing departure. `pressure_bits` is the reading's bits;
    /// `accel`, the vertical acceleration it moves on: the IMU's, the thrust model's away
    /// from the ground, or none (the thrust model's acceleration knows no ground: a landing on
    /// a noise-free barometer stood on its legs, the model reading a sink of 0.2 m/s, and the
    /// unchanged reading was found frozen 1.5 s after the touchdown); with none the departure
    /// starts again from the filter, and only a reading that repeats itself longer than its
    /// noise allows ([`BARO_STUCK_ODDS`]) is found frozen.
    pub fn track(
        &mut self,
        pressure_bits: u32,
        plausible: bool,
        airborne: bool,
        filter: FilterNow,
        accel: VerticalAccel,
        dt_s: f32,
    ) {
        let changed = pressure_bits != self.last_bits;
        if self.after_take_back {
            self.take_back_s += dt_s.at_least(0.0);
            // Within a second the barometer with the accelerometer has found the climb rate,
            // or is refused and judged as any other (its filter's climb rate then knows only
            // the accelerometer: an offset refused for 7 s after a take-back kept a later
            // freeze's climb rate, which was right, unknown, and the descent holding a thrust
            // struck at 1.36 m/s: verify seed 2412263, flight 1705).
            if self.take_back_s > UNKNOWN_START_MAX_S {
                self.after_take_back = false;
            }
        }
        if plausible {
            let alpha = clamp(dt_s / CHANGE_TAU_S, 0.0, 1.0);
            let c = if changed { 1.0 } else { 0.0 };
            self.changed_share += (c - self.changed_share) * alpha;
            let (new, old) = (
                f32::from_bits(pressure_bits),
                f32::from_bits(self.last_bits),
            );
            if changed && new.is_finite() && old.is_finite() {
                let rising = new > old;
                let r = if rising != self.rising { 1.0 } else { 0.0 };
                self.reversal_share += (r - self.reversal_share) * REVERSAL_GAIN;
                self.change_pa += ((new - old).abs() - self.change_pa) * REVERSAL_GAIN;
                self.rising = rising;
            }
        }
        // An implausible sample tells nothing of whether the reading moved: the run of repeats
        // and the inertial solution go on through it, so that a reading frozen on both sides of
        // a glitch is judged from where it froze. (Started again after the glitch, from a filter
        // that had followed the frozen reading for half a second, the inertial solution the
        // filter took at the judgement read a descent 0.4 m/s slow, and the blind descent on it
        // touched down at 1.2 m/s: verify seed 4, flight 908.)
        let glitch = !plausible && airborne;
        self.thawed = None;
        if plausible && changed && airborne && !self.failed && self.same_s >= BARO_THAW_MIN_S {
            let tolerance = self.tolerance_m();
            if self.departure_m.abs() > tolerance {
                self.thawed = Some((
                    [
                        self.frozen_at_m + self.departure_m,
                        self.inertial_rate_m_s,
                        self.bias_at_change_m_s2,
                    ],
                    tolerance,
                ));
            }
        }
        if (plausible && changed) || !airborne {
            self.last_bits = pressure_bits;
            self.changed_share_at_change = self.changed_share;
            self.repeat_odds = 1.0;
            self.same_s = 0.0;
            if self.after_take_back
                && !self.unknown_start
                && filter.climb_sd_m_s > UNKNOWN_START_SD_M_S
                && plausible
                && changed
                && airborne
            {
                // A reading that moves once after a take-back started on the reckoning, the
                // filter not yet knowing the climb rate: the inertial solution goes on at the
                // reckoning's rate (and allowance) from the new reading's height (started from
                // the filter, restarted at rest 0.09 s before, a reading then frozen would hand
                // on its rest).
                self.frozen_at_m = filter.altitude_m;
                self.departure_m = 0.0;
                self.slack_m = 0.0;
                return;
            }
            self.restart_departure(filter);
            return;
        }
        // (Its time does not count as the reading's: a glitch alone is never a freeze.)
        if !glitch {
            self.same_s += dt_s;
            self.repeat_odds *= 1.0 - self.changed_share_at_change;
        }
        let a = match accel {
            VerticalAccel::Measured(a) => a - self.bias_at_change_m_s2,
            VerticalAccel::Modelled(a) => {
                if !self.modelled {
                    self.modelled = true;
                    self.slack_rate_m_s += MODEL_FROZEN_RATE_ERROR_M_S;
                }
                self.slack_rate_m_s += MODEL_FROZEN_ACCEL_ERROR_M_S2 * dt_s;
                a
            }
            VerticalAccel::Unknown => {
                self.restart_departure(filter);
                return;
            }
        };
        self.slack_m += self.slack_rate_m_s * dt_s;
        self.departure_m += self.inertial_rate_m_s * dt_s + 0.5 * a * dt_s * dt_s;
        self.inertial_rate_m_s += a * dt_s;
    }

    /// The barometer just taken back on a reading (`pressure_bits`, its altitude `altitude_m`)
    /// after a stretch with neither sensor, its climb rate unknown: until the reading changes,
    /// the inertial solution that judges a freeze starts from it at the reckoning's climb
    /// rate, known to `climb_error_m_s`, with the filter's bias. A reading that never moves
    /// after the stretch teaches the filter nothing (it reads the machine still), and the
    /// reckoning is then all there is: a reading frozen through a stretch in a landing at
    /// 1.2 m/s, judged on the filter started at rest, handed the blind descent a climb rate
    /// 1.2 m/s slow, and it struck at 1.78 m/s (an outside tester, twenty-sixth session).
    pub fn reckoned_from(
        &mut self,
        pressure_bits: u32,
        altitude_m: f32,
        reckoned_climb_m_s: f32,
        climb_error_m_s: f32,
        bias_m_s2: f32,
    ) {
        self.last_bits = pressure_bits;
        self.same_s = 0.0;
        self.repeat_odds = 1.0;
        self.frozen_at_m = altitude_m;
        self.bias_at_change_m_s2 = bias_m_s2;
        self.departure_m = 0.0;
        self.inertial_rate_m_s = reckoned_climb_m_s;
        self.unknown_start = false;
        self.after_take_back = true;
        self.take_back_s = 0.0;
        self.slack_m = 0.0;
        self.slack_rate_m_s = climb_error_m_s.at_least(0.0);
        self.modelled = false;
    }

    /// The inertial solution starts again from the filter.
    fn restart_departure(&mut self, filter: FilterNow) {
        self.frozen_at_m = filter.altitude_m;
        self.bias_at_change_m_s2 = filter.bias_m_s2;
        self.departure_m = 0.0;
        self.inertial_rate_m_s = filter.climb_rate_m_s;
        self.slack_m = 0.0;
        self.slack_rate_m_s = 0.0;
        self.modelled = false;
        if filter.climb_sd_m_s <= UNKNOWN_START_SD_M_S {
            self.after_take_back = false;
        }
        self.unknown_start = self.after_take_back;
    }

    /// The barometer just taken back after a stretch with neither sensor, with nothing to
    /// start its climb rate on (the filter restarted at rest, known to 2 m/s): until the
    /// filter has found the climb rate, a freeze judged hands on none it knows
    /// ([`BaroHealth::start_unknown`]).
    pub fn unknown_from_here(&mut self) {
        self.unknown_start = true;
        self.after_take_back = true;
        self.take_back_s = 0.0;
    }

    /// Whether the inertial solution of the freeze judged started from a filter that had not
    /// found the climb rate since a take-back with nothing to start it on: its climb rate is
    /// then no better than that filter's. (Handed on, an fpv5-6s climbing at 1.2 m/s as its
    /// IMU came back, the reading taken back and frozen a sample later, was given a sink of
    /// 2.1 m/s, and the blind descent on that climbed for ever: an outside tester,
    /// twenty-seventh session.)
    pub fn start_unknown(&self) -> bool {
        self.unknown_start
    }

    /// The departure that makes the reading, unchanged so long, frozen: the inertial
    /// solution's own errors ([`frozen_departure_m`]) and the thrust model's, m.
    fn tolerance_m(&self) -> f32 {
        frozen_departure_m(self.same_s) + self.slack_m
    }

    /// A freeze too short to be judged ([`BARO_FROZEN_S`]) that has just ended: the reading
    /// moved again after standing still while the inertial solution departed from it by more
    /// than its own errors explain. Returns that solution (the filter followed the frozen
    /// reading, its bias too) and how far from its altitude, m, the new reading may be for the
    /// freeze to have ended there. Once: the next call gives `None`. (Not taken, a freeze of
    /// 0.39 s in a climb at 4 m/s left the filter 0.5 m/s slow, the reading's return a 1.8 m
    /// step refused until the barometer failed, and the inertial solution it had to be taken
    /// back against drifted from it at 0.09 m/s^2: a blind descent of a minute, down 3.4 m
    /// late at 1.1 m/s; verify seed 1224001, flight 2044.)
    pub fn take_thawed(&mut self) -> Option<(InertialState, f32)> {
        self.thawed.take()
    }

    /// Whether the reading has stood still for longer than its habit explains: a run of
    /// repeats whose odds, at the share of samples that changed it before the run, are below
    /// `odds`. A quantized reading in slow flight repeats itself for most of a second, and its
    /// stillness is a measurement (within a quantum); one that changed on every sample and
    /// stops is not.
    pub fn repeats_beyond_habit(&self, odds: f32) -> bool {
        self.same_s > 0.0 && self.repeat_odds < odds
    }

    /// Whether the reading has repeated itself for longer than its noise allows
    /// ([`BARO_STUCK_ODDS`]).
    fn stuck(&self) -> bool {
        self.reversal_share >= BARO_JITTER_SHARE
            && self.change_pa >= BARO_JITTER_PA
            && self.repeat_odds < BARO_STUCK_ODDS
    }

    /// Records whether this step's sample was usable (plausible and fused).
    pub fn sample(&mut self, usable: bool, dt_s: f32) {
        let alpha = crate::math::clamp(dt_s / BARO_REFUSED_TAU_S, 0.0, 1.0);
        if usable {
            self.unusable_s = 0.0;
            self.refused_share -= self.refused_share * alpha;
        } else {
            self.unusable_s += dt_s;
            self.refused_share += (1.0 - self.refused_share) * alpha;
        }
    }

    /// On the ground nothing is judged.
    pub fn grounded(&mut self) {
        self.unusable_s = 0.0;
        self.refused_share = 0.0;
    }

    /// Judges the barometer in flight: `Some` the step it is found failed, holding the
    /// inertial state to adopt when it was a freeze (the filter followed the frozen reading).
    pub fn judge(&mut self) -> Option<Option<InertialState>> {
        if self.failed {
            return None;
        }
        let frozen = self.same_s > BARO_FROZEN_S
            && (self.departure_m.abs() > self.tolerance_m() || self.stuck());
        if self.unusable_s > BARO_FAULT_S || self.refused_share > BARO_REFUSED_SHARE || frozen {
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
    /// On `BATTERY_THRUST_FILTER_S`.
    thrust_v: Option<f32>,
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
        self.thrust_v = Some(match self.thrust_v {
            Some(f) => f + (v - f) * clamp(dt_s / BATTERY_THRUST_FILTER_S, 0.0, 1.0),
            None => v,
        });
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

    /// The voltage the thrust model compensates, V: filtered over 20 ms, as the motors lose
    /// thrust at once when the pack sags.
    pub fn thrust_voltage(&self) -> Option<f32> {
        self.thrust_v
    }

    /// The lowest and highest of the filtered voltage and the latest reading, V: what the
    /// preflight checks judge (the filter lags a pack changed a moment ago; the latest reading
    /// alone would pass a spike).
    pub fn range(&self) -> Option<(f32, f32)> {
        let f = self.filtered_v?;
        let v = self.last_v.unwrap_or(f);
        Some((f.at_most(v), f.at_least(v)))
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
    extern crate std;
    use super::*;

    /// A sag is compensated at once, judged slowly: 0.1 s after a step from 11.1 V to 8.0 V
    /// the thrust's voltage is within 1 % of the new one, the failsafe's still above 10 V.
    #[test]
    fn a_sag_reaches_the_thrust_model_at_once_and_the_failsafe_slowly() {
        let mut b = BatteryMonitor::default();
        for _ in 0..1_000 {
            b.update(11.1, 9.0, 0.001);
        }
        for _ in 0..100 {
            b.update(8.0, 9.0, 0.001);
        }
        let thrust = b.thrust_voltage().unwrap();
        let judged = b.voltage().unwrap();
        assert!((thrust - 8.0).abs() < 0.08, "{thrust}");
        assert!(judged > 10.0, "{judged}");
        assert!(!b.critical());
    }

    /// Flies `secs` of a descent at 0.6 m/s from 20 m: the inertial solution true, the
    /// reading `reading(t, true altitude)`; the time the barometer came back, if it did.
    fn returns(secs: f32, reading: impl Fn(f32, f32) -> f32) -> Option<f32> {
        let mut r = BaroReturn::default();
        let dt = 0.004;
        let mut t = 0.0;
        while t < secs {
            let h = 20.0 - 0.6 * t;
            if let Some(off) = r.step(reading(t, h), h, 0.7, dt) {
                assert!(off.abs() <= 1.0, "{off}");
                return Some(t);
            }
            t += dt;
        }
        None
    }

    #[test]
    fn a_sound_reading_comes_back_after_the_window_and_a_bad_one_never() {
        let back = returns(10.0, |_, h| h).expect("a sound reading comes back");
        assert!(
            (BARO_RETURN_S..BARO_RETURN_S + 0.1).contains(&back),
            "{back}"
        );
        // Frozen, offset, or offset by less than a step but more than the level allows.
        assert_eq!(returns(60.0, |_, _| 20.0), None);
        assert_eq!(returns(60.0, |_, h| h + 22.0), None);
        assert_eq!(returns(3.0, |_, h| h - 1.5), None);
        // A freeze that ends at 4 s, an offset that ends at 6 s: back 2 s after.
        let back = returns(20.0, |t, h| if t < 4.0 { 20.0 } else { h }).unwrap();
        assert!(
            (4.0 + BARO_RETURN_S..4.2 + BARO_RETURN_S).contains(&back),
            "{back}"
        );
        let back = returns(20.0, |t, h| if t < 6.0 { h + 22.0 } else { h }).unwrap();
        assert!(
            (6.0 + BARO_RETURN_S..6.2 + BARO_RETURN_S).contains(&back),
            "{back}"
        );
        // Implausible samples (NaN) in the window start it again.
        let back = returns(20.0, |t, h| {
            if (1.0..1.01).contains(&t) {
                f32::NAN
            } else {
                h
            }
        });
        assert!(back.is_some_and(|b| b >= 1.0 + BARO_RETURN_S), "{back:?}");
    }

    #[test]
    fn a_reading_that_moves_otherwise_than_the_machine_is_not_back() {
        // Climbing at 0.5 m/s while the machine descends: it parts from the inertial solution.
        assert_eq!(returns(30.0, |t, _| 20.0 + 0.5 * t), None);
        // Any input gives an answer and no panic.
        let mut r = BaroReturn::default();
        let mut x = 12345u32;
        for _ in 0..100_000 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let pick = |k: u32| match (x >> k) % 7 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                2 => -1e30,
                _ => ((x >> 8) % 40_000) as f32 - 1_000.0,
            };
            let _ = r.step(pick(1), pick(4), pick(7).abs(), pick(10));
        }
    }

    /// One plausible reading `p`, Pa, in flight, the filter still at 10 m.
    fn track_still(b: &mut BaroHealth, p: f32, accel: VerticalAccel, dt: f32) {
        b.track(p.to_bits(), true, true, still(10.0), accel, dt);
    }

    fn still(h: f32) -> FilterNow {
        FilterNow {
            altitude_m: h,
            climb_rate_m_s: 0.0,
            climb_sd_m_s: 0.1,
            bias_m_s2: 0.0,
        }
    }

    #[test]
    fn a_frozen_reading_fails_only_once_the_inertial_solution_departs() {
        let mut b = BaroHealth::default();
        // Frozen while still: the departure stays zero, nothing is judged.
        for _ in 0..1000 {
            b.track(
                42,
                true,
                true,
                still(10.0),
                VerticalAccel::Measured(0.0),
                0.004,
            );
            b.sample(true, 0.004);
            assert_eq!(b.judge(), None);
        }
        // Frozen while the machine climbs at 1 m/s^2: judged failed, with the inertial state.
        let mut got = None;
        for _ in 0..1000 {
            b.track(
                42,
                true,
                true,
                still(10.0),
                VerticalAccel::Measured(1.0),
                0.004,
            );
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

    /// On the thrust model's motion a reading frozen while the model says the machine falls at
    /// half `g` is judged failed within a second, and one unchanged while the model drifts by
    /// its allowed error (a tenth of `g` off, for 5 s) is not.
    #[test]
    fn on_the_thrust_model_a_freeze_is_judged_only_beyond_its_error() {
        let dt = 0.004;
        let run = |a: f32, steps: usize| {
            let mut b = BaroHealth::default();
            b.track(
                41,
                true,
                true,
                still(25.0),
                VerticalAccel::Measured(0.0),
                dt,
            );
            (0..steps).find(|_| {
                b.track(41, true, true, still(25.0), VerticalAccel::Modelled(a), dt);
                b.judge().is_some()
            })
        };
        let judged = (run(-0.5 * crate::estimator::G0, 1_000).expect("judged") + 1) as f32 * dt;
        assert!(
            (BARO_FROZEN_S..1.0).contains(&judged),
            "judged at {judged} s"
        );
        for a in [0.98f32, -0.98] {
            assert_eq!(run(a, 1_250), None, "judged on a model {a} m/s^2 off");
        }
    }

    /// Started from a reckoning ([`BaroHealth::reckoned_from`]), an unchanged reading is judged
    /// on the reckoned climb rate and hands it on (not the filter's, which the frozen reading
    /// held at rest); within the reckoning's error it is not judged.
    #[test]
    fn a_reading_unchanged_after_a_reckoning_is_judged_on_it() {
        let dt = 0.004;
        let run = |accel: f32, steps: usize| {
            let mut b = BaroHealth::default();
            b.reckoned_from(41, 5.6, -1.2, 1.05, 0.0);
            (0..steps).find_map(|k| {
                b.track(
                    41,
                    true,
                    true,
                    still(5.6),
                    VerticalAccel::Measured(accel),
                    dt,
                );
                b.judge().map(|state| (k, state))
            })
        };
        let (k, state) = run(-1.5, 500).expect("judged");
        let [h, v, _] = state.expect("as a freeze");
        let t = (k + 1) as f32 * dt;
        assert!((BARO_FROZEN_S..1.0).contains(&t), "judged at {t} s");
        assert!((v - (-1.2 - 1.5 * t)).abs() < 0.01, "handed {v} m/s");
        assert!(
            (h - (5.6 - 1.2 * t - 0.75 * t * t)).abs() < 0.01,
            "handed {h} m"
        );
        assert_eq!(run(0.0, 500), None, "a reckoned sink within its error");
    }

    /// After a take-back with nothing to start on, a freeze judged from a filter that had not
    /// found the climb rate (its standard deviation over half a metre a second) knows none;
    /// from one that had, it does. After a take-back started on the reckoning, a reading that
    /// moves once before the filter knows keeps the reckoning's climb rate.
    #[test]
    fn a_freeze_judged_from_an_unconverged_filter_after_a_take_back_knows_no_climb_rate() {
        let dt = 0.004;
        let unsure = FilterNow {
            climb_sd_m_s: 2.0,
            ..still(30.0)
        };
        for (filter, unknown) in [(unsure, true), (still(30.0), false)] {
            let mut b = BaroHealth::default();
            b.unknown_from_here();
            b.track(41, true, true, filter, VerticalAccel::Measured(0.0), dt);
            b.track(42, true, true, filter, VerticalAccel::Measured(0.0), dt);
            let judged = (0..1000).find_map(|_| {
                b.track(42, true, true, filter, VerticalAccel::Measured(-3.0), dt);
                b.judge()
            });
            assert!(judged.is_some(), "judged");
            assert_eq!(b.start_unknown(), unknown, "{filter:?}");
        }
        let mut b = BaroHealth::default();
        b.reckoned_from(41, 30.0, -1.0, 0.5, 0.0);
        b.track(42, true, true, unsure, VerticalAccel::Measured(0.0), dt);
        let [_, v, _] = (0..1000)
            .find_map(|_| {
                b.track(42, true, true, unsure, VerticalAccel::Measured(0.0), dt);
                b.judge()
            })
            .flatten()
            .expect("judged as a freeze");
        assert!(
            (v + 1.0).abs() < 1e-3 && !b.start_unknown(),
            "handed {v} m/s"
        );
    }

    /// A freeze too short to be judged, in a climb at 4 m/s, that ends: the reading's change
    /// hands over the inertial solution from where it froze (once), and a reading that stood
    /// still while the machine did not move hands over nothing.
    #[test]
    fn a_short_freeze_that_ends_hands_over_the_inertial_solution() {
        let dt = 0.002;
        let climbing = FilterNow {
            climb_rate_m_s: 4.0,
            ..still(20.0)
        };
        let mut b = BaroHealth::default();
        b.track(7, true, true, climbing, VerticalAccel::Measured(0.0), dt);
        b.track(8, true, true, climbing, VerticalAccel::Measured(0.0), dt);
        for _ in 0..195 {
            // 0.39 s unchanged; the filter follows the frozen reading (it slows).
            b.track(8, true, true, still(20.1), VerticalAccel::Measured(0.0), dt);
            assert_eq!(b.take_thawed(), None);
            assert_eq!(b.judge(), None, "too short to be judged");
        }
        b.track(9, true, true, still(20.1), VerticalAccel::Measured(0.0), dt);
        let ([h, v, bias], tolerance) = b.take_thawed().expect("the freeze ended");
        assert!((h - (20.0 + 4.0 * 196.0 * dt)).abs() < 0.01, "{h}");
        assert!((v - 4.0).abs() < 1e-4 && bias == 0.0, "{v} {bias}");
        assert!((tolerance - frozen_departure_m(195.0 * dt)).abs() < 1e-3);
        assert_eq!(b.take_thawed(), None, "once");
        // Unchanged while still (a quantized reading in a hover), then a change: nothing.
        let mut b = BaroHealth::default();
        b.track(7, true, true, still(20.0), VerticalAccel::Measured(0.0), dt);
        for _ in 0..1000 {
            b.track(7, true, true, still(20.0), VerticalAccel::Measured(0.0), dt);
        }
        b.track(8, true, true, still(20.0), VerticalAccel::Measured(0.0), dt);
        assert_eq!(b.take_thawed(), None);
    }

    /// A reading that froze while the machine sank at 0.5 m/s, with a glitch (implausible
    /// samples) inside the freeze, is judged on the inertial solution from where it froze: the
    /// climb rate handed to the filter is the one at the freeze, not the filter's after the
    /// glitch (which had followed the frozen reading). A glitch alone is never a freeze.
    #[test]
    fn a_glitch_inside_a_freeze_does_not_restart_its_inertial_solution() {
        let dt = 0.004;
        let mut b = BaroHealth::default();
        let sinking = FilterNow {
            climb_rate_m_s: -0.5,
            ..still(10.0)
        };
        b.track(7, true, true, still(11.0), VerticalAccel::Measured(0.0), dt);
        b.track(8, true, true, sinking, VerticalAccel::Measured(0.0), dt);
        // The filter follows the frozen reading: its climb rate creeps to rest.
        let mut judged = None;
        for k in 0..2000 {
            let followed = FilterNow {
                climb_rate_m_s: (-0.5 + 0.005 * k as f32).at_most(0.0),
                ..still(10.0)
            };
            let plausible = !(50..100).contains(&k);
            b.track(
                if plausible { 8 } else { 999 },
                plausible,
                true,
                followed,
                VerticalAccel::Measured(0.0),
                dt,
            );
            if let Some(x) = b.judge() {
                judged = x;
                break;
            }
        }
        let state = judged.expect("judged frozen");
        assert!((state[1] + 0.5).abs() < 1e-3, "{state:?}");
        // Implausible samples alone, for longer than any freeze takes, while the inertial
        // solution moves: no judgement as a freeze.
        let mut b = BaroHealth::default();
        b.track(7, true, true, sinking, VerticalAccel::Measured(0.0), dt);
        for _ in 0..2000 {
            b.track(999, false, true, sinking, VerticalAccel::Measured(0.0), dt);
            assert!(b.judge().is_none());
        }
    }

    /// A still hover whose quantized reading does not change for a minute, with an inertial
    /// solution that wanders as a real one does (a climb-rate error of 2 cm/s and a bias error
    /// of 2 mm/s^2), is not a freeze; a landing descent at 0.5 m/s on a frozen reading is found
    /// within a second.
    #[test]
    fn a_steady_reading_is_not_a_freeze_but_a_descent_on_one_is() {
        let mut b = BaroHealth::default();
        let dt = 0.004;
        b.track(7, true, true, still(10.0), VerticalAccel::Measured(0.0), dt);
        let mut wander = FilterNow {
            climb_rate_m_s: 0.02,
            ..still(10.0)
        };
        wander.bias_m_s2 = -0.002;
        b.track(8, true, true, wander, VerticalAccel::Measured(0.0), dt);
        for _ in 0..15_000 {
            b.track(8, true, true, wander, VerticalAccel::Measured(0.0), dt);
            b.sample(true, dt);
            assert_eq!(b.judge(), None, "judged frozen after {} s", b.unchanged_s());
        }
        let mut b = BaroHealth::default();
        let sinking = FilterNow {
            climb_rate_m_s: -0.5,
            ..still(10.0)
        };
        b.track(7, true, true, sinking, VerticalAccel::Measured(0.0), dt);
        let mut found = None;
        for k in 0..1000 {
            b.track(7, true, true, sinking, VerticalAccel::Measured(0.0), dt);
            if b.judge().is_some() {
                found = Some(k as f32 * dt);
                break;
            }
        }
        let t = found.expect("a descent on a frozen reading is found");
        assert!(t < 1.0, "found after {t} s");
    }

    /// A noisy reading (its changes reversing as noise does) that changed on every sample and
    /// then repeats itself in a still hover is frozen within `BARO_FROZEN_S` and a little; one
    /// as jittery that repeated itself on nine samples in ten needs a run two hundred samples
    /// long. A noise-free reading that followed a climb on every sample and stops with the
    /// machine, or one that never changed, is never judged so.
    #[test]
    fn a_jittery_reading_that_stops_changing_is_frozen() {
        let dt = 0.004;
        // `every`: the reading changes on one sample in so many; `jitter`: its changes
        // alternate in sign (noise) rather than all fall (a climb).
        let run_sized = |every: u32, jitter: bool, step_pa: f32| {
            let mut b = BaroHealth::default();
            let mut p = 60_000.0_f32;
            for k in 0..2_000u32 {
                if k % every == 0 {
                    p += if jitter && (k / every).is_multiple_of(2) {
                        step_pa
                    } else {
                        -step_pa
                    };
                }
                track_still(&mut b, p, VerticalAccel::Measured(0.0), dt);
                assert_eq!(b.judge(), None, "judged a live reading");
            }
            (1..5_000u32).find(|_| {
                track_still(&mut b, p, VerticalAccel::Measured(0.0), dt);
                b.judge().is_some()
            })
        };
        let run = |every: u32, jitter: bool| run_sized(every, jitter, 1.2);
        let frozen_at = run(1, true).expect("found frozen");
        let samples = (BARO_FROZEN_S / dt) as u32;
        assert!(
            (samples..samples + 5).contains(&frozen_at),
            "{frozen_at} samples"
        );
        // Nine in ten repeated: ln(1e-9) / ln(0.9) is 197 samples.
        let frozen_at = run(10, true).expect("found frozen");
        assert!((190..260).contains(&frozen_at), "{frozen_at} samples");
        assert_eq!(run(1, false), None, "a noise-free climb that stops");
        assert_eq!(
            run_sized(1, true, 0.004),
            None,
            "a noise-free settling hover"
        );
        assert_eq!(run(100_000, true), None, "a reading that never changed");
    }

    /// A reading that changed on every sample stands still beyond its habit within a few
    /// samples; a quantized one that changed on one sample in a hundred (slow flight) is
    /// within its habit for the first hundred samples of a run, and beyond it by the
    /// thousandth; a reading that changes again starts a new run.
    #[test]
    fn a_stillness_beyond_the_reading_s_habit() {
        let dt = 0.004;
        let run = |every: u32| {
            let mut b = BaroHealth::default();
            let mut p = 60_000.0_f32;
            for k in 0..3_000u32 {
                if k % every == 0 {
                    p -= 1.2;
                }
                track_still(&mut b, p, VerticalAccel::Unknown, dt);
            }
            p -= 1.2;
            track_still(&mut b, p, VerticalAccel::Unknown, dt);
            assert!(!b.repeats_beyond_habit(1e-3), "a reading that just changed");
            (1..20_000u32)
                .find(|_| {
                    track_still(&mut b, p, VerticalAccel::Unknown, dt);
                    b.repeats_beyond_habit(1e-3)
                })
                .expect("a run long enough is beyond any habit")
        };
        assert!(run(1) < 5, "{} samples", run(1));
        let slow = run(100);
        assert!((100..1_000).contains(&slow), "{slow} samples");
    }

    /// Without the IMU's reading a frozen barometer is found by its stillness alone: a jittery
    /// reading that stops changing is frozen as soon as with the IMU, and a noise-free one
    /// never is, however fast the filter's (thrust-model) solution moves away from it.
    #[test]
    fn without_the_imu_only_a_stillness_out_of_habit_is_frozen() {
        let dt = 0.004;
        let mut b = BaroHealth::default();
        let mut p = 60_000.0_f32;
        for k in 0..2_000u32 {
            p += if k % 2 == 0 { 1.2 } else { -1.2 };
            track_still(&mut b, p, VerticalAccel::Unknown, dt);
            assert_eq!(b.judge(), None, "judged a live reading");
        }
        let frozen_at = (1..5_000u32).find(|_| {
            track_still(&mut b, p, VerticalAccel::Unknown, dt);
            b.judge().is_some()
        });
        let samples = (BARO_FROZEN_S / dt) as u32;
        assert!(
            frozen_at.is_some_and(|n| (samples..samples + 5).contains(&n)),
            "{frozen_at:?} samples"
        );
        let mut b = BaroHealth::default();
        let falling = FilterNow {
            climb_rate_m_s: -5.0,
            ..still(10.0)
        };
        b.track(7, true, true, falling, VerticalAccel::Unknown, dt);
        for _ in 0..5_000 {
            b.track(7, true, true, falling, VerticalAccel::Unknown, dt);
            assert_eq!(b.judge(), None, "a noise-free reading judged by the model");
        }
    }

    /// Refusals each shorter than `BARO_FAULT_S` fail the barometer once they are more than
    /// `BARO_REFUSED_SHARE` of its samples (0.28 s of every 0.5 s), and never while they
    /// are fewer (one sample in four, for minutes); on the ground nothing is judged.
    #[test]
    fn refusals_too_many_to_be_outliers_fail_the_barometer() {
        let dt = 0.004;
        let mut b = BaroHealth::default();
        for k in 0..60_000 {
            b.sample(k % 4 != 0, dt);
            assert_eq!(b.judge(), None, "failed at {} s", k as f32 * dt);
        }
        let mut b = BaroHealth::default();
        let failed_at = (0..2_500).find(|k| {
            b.sample((k % 125) >= 70, dt);
            b.judge().is_some()
        });
        let t = failed_at.expect("pulsed refusals fail it") as f32 * dt;
        assert!((0.3..3.0).contains(&t), "failed at {t} s");
        let mut b = BaroHealth::default();
        for _ in 0..50 {
            b.sample(false, dt);
        }
        b.grounded();
        b.sample(true, dt);
        assert_eq!(b.judge(), None, "judged on the ground");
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

    /// Feeds a fit `departure(t)` for `secs` at 250 Hz (changed on every sample unless
    /// `frozen`), returns the lines it gave.
    fn fit_lines(
        secs: f32,
        frozen: bool,
        departure: impl Fn(f32) -> f32,
    ) -> std::vec::Vec<ReckonLine> {
        let dt = 0.004;
        let mut fit = ReckonFit::default();
        let mut lines = std::vec::Vec::new();
        for k in 0..(secs / dt) as usize {
            if let Some(l) = fit.push(departure(k as f32 * dt), !frozen, dt) {
                lines.push(l);
            }
        }
        lines
    }

    /// A sound barometer after a stretch without sensors departs from the inertial solution
    /// along a line: the fit gives its departure at the IMU's return and its slope (the climb
    /// rate the reckoning missed), in every window, the later ones too.
    #[test]
    fn the_reckoning_fit_finds_the_departure_and_the_climb_rate_missed() {
        let lines = fit_lines(1.0, false, |t| 5.4 + 14.2 * t);
        assert!(lines.len() >= 4, "{lines:?}");
        for l in &lines {
            assert!((l.at_return_m - 5.4).abs() < 1e-2, "{l:?}");
            assert!((l.rate_m_s - 14.2).abs() < 1e-2, "{l:?}");
            assert!(l.rms_m < 1e-2 && l.rate_sd_m_s < 1e-2, "{l:?}");
        }
        // A reading that alternates by 0.3 m about the line: residuals of 0.3 m, the slope
        // still known to a few tenths.
        let lines = fit_lines(0.6, false, |t| {
            let noise = if ((t / 0.004) as usize).is_multiple_of(2) {
                0.3
            } else {
                -0.3
            };
            -2.0 - 3.0 * t + noise
        });
        let l = lines[0];
        assert!(
            (l.rms_m - 0.3).abs() < 0.05 && (l.rate_m_s + 3.0).abs() < 0.5,
            "{l:?}"
        );
    }

    /// A frozen reading (one that never changes) gives no line, however well it fits; nor
    /// does a run of non-finite departures, and the fit starts again after one.
    #[test]
    fn a_frozen_reading_gives_no_line() {
        assert!(fit_lines(2.0, true, |t| 3.0 - 0.6 * t).is_empty());
        let mut fit = ReckonFit::default();
        for _ in 0..100 {
            assert_eq!(fit.push(f32::NAN, true, 0.004), None);
        }
    }

    proptest::proptest! {
        /// Totality: whatever the departures, flags and steps, the fit never panics and every
        /// line it gives is finite, with a residual and a standard error at least zero.
        #[test]
        fn the_reckoning_fit_is_total(
            samples in proptest::collection::vec(
                (proptest::num::f32::ANY, proptest::bool::ANY, proptest::num::f32::ANY),
                0..400,
            )
        ) {
            let mut fit = ReckonFit::default();
            for (d, changed, dt) in samples {
                if let Some(l) = fit.push(d, changed, dt) {
                    proptest::prop_assert!(l.at_return_m.is_finite() && l.rate_m_s.is_finite());
                    proptest::prop_assert!(l.rms_m >= 0.0 && l.rate_sd_m_s >= 0.0);
                }
            }
        }

        /// On any line over the envelope's range (departures of +-500 m, slopes of +-100 m/s),
        /// sampled at 50 to 1,000 Hz, every window recovers it.
        #[test]
        fn the_reckoning_fit_recovers_any_line(
            a in -500.0f32..500.0,
            b in -100.0f32..100.0,
            hz in 50.0f32..1000.0,
        ) {
            let dt = 1.0 / hz;
            let mut fit = ReckonFit::default();
            let mut n = 0;
            for k in 0..(1.0 / dt) as usize {
                let t = k as f32 * dt;
                if let Some(l) = fit.push(a + b * t, true, dt) {
                    n += 1;
                    let tol = 1e-3 * (1.0 + a.abs() + b.abs());
                    proptest::prop_assert!((l.at_return_m - a).abs() < 20.0 * tol, "{l:?}");
                    proptest::prop_assert!((l.rate_m_s - b).abs() < 100.0 * tol, "{l:?}");
                }
            }
            proptest::prop_assert!(n >= 3);
        }
    }
}
