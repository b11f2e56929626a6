//! The flight controller: flight modes as an explicit state machine around the estimators, the
//! altitude cascade, attitude stabilisation, the mixer, the hover-thrust estimator and the
//! ceiling estimator. It consumes wire messages and produces wire messages; it never panics,
//! never allocates, and clamps rather than fails.
//!
//! Failsafes, each latched until the machine is on the ground and disarmed:
//! - link loss: a gap between sensor frames longer than `link_timeout_s` (in lockstep the
//!   controller can only see the silence when frames resume; the motors held their last command
//!   meanwhile, as an ESC does): hold the altitude for `failsafe_hold_s`, then land;
//! - barometer failure: no usable barometer sample for `BARO_FAULT_S` in flight (out of range,
//!   refused by the innovation gate), or a reading frozen while the inertial solution moves
//!   away from it: fly on the accelerometer alone, hold for `failsafe_hold_s`, then land;
//! - battery critical: the filtered voltage below `battery_critical_v` for `BATTERY_LOW_S`: land.

use aloft_shared::atmosphere::{AtmosphereTable, Conditions, R_AIR_J_KG_K};
use aloft_shared::protocol::{
    ActuatorFrame, Command, CommandFrame, CommandReply, FirmwareMessage, FlightMode, HostMessage,
    Outcome, ParamId, RejectReason, SensorFrame, Status,
};

use crate::altitude::{inflow_factor, AltitudeController, ThrustLimits, VerticalTarget};
use crate::attitude::{AttitudeController, AttitudeGains};
use crate::blind::BlindDescent;
use crate::ceiling::{CeilingEstimate, CeilingEstimator};
pub use crate::clock::TIME_RESYNC_FRAMES;
use crate::clock::{FrameClock, Stamp};
use crate::estimator::{
    AltitudeEstimator, AltitudeFilterTuning, AttitudeEstimator, BaroUpdate, G0,
};
use crate::failsafe::{BaroHealth, BaroReturn, BatteryMonitor, FilterNow};
pub use crate::failsafe::{FailsafeCause, BARO_FAULT_S, BATTERY_LOW_S};
use crate::hover::{HoverThrustEstimator, HoverTuning};
use crate::land::{LandDetector, LandInput};
use crate::math::{clamp, sqrt, Median3};
use crate::mixer::Mixer;
use crate::modes::{flying, transition, Actions, ModeEvent};
use crate::params::{stable_gains, Params};
use crate::preflight;
pub use crate::telemetry::Counters;
use crate::telemetry::{self, Snapshot};
pub use crate::thrust::BATTERY_MAX_SHARE;
use crate::thrust::{MotorLag, ThrustModel};

/// Motor command while armed on the ground.
pub const IDLE_COMMAND: f32 = 0.08;
/// Longest step the controller integrates over, s (a longer gap is taken as this).
pub const MAX_STEP_S: f32 = 0.02;
/// A barometric altitude that moves by more than this between two samples, m, jumped (an
/// offset, a spike): no machine moves so fast.
const BARO_MAX_STEP_M: f32 = 1.5;
/// Least change of the barometer between two samples, beyond the motion the filter expects,
/// that is a step of the sensor rather than of the altitude, Pa (an MS5611's noise is about
/// 1.2 Pa at its finest resolution: 8 Pa is nearly five of the difference's standard
/// deviations). In flight a step starts a hold ([`BaroResync::step_m`]).
const BARO_STEP_PA: f32 = 8.0;
/// The step threshold is at least this many times the RMS of the barometer's sample-to-sample
/// changes beyond the expected motion (a noisier sensor, or prop wash, raises it).
const BARO_STEP_RMS: f32 = 5.0;
/// Time constant of that RMS, s.
const BARO_DIFF_TAU_S: f32 = 2.0;
/// The filter refusing a barometer that has not jumped for this long, s (shorter than the
/// barometer fault's `BARO_FAULT_S`), is restarted on it.
const BARO_RESYNC_S: f32 = 0.15;

/// The altitude filter's run of refused barometer samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct BaroResync {
    /// The last plausible sample's altitude, m.
    prev_alt_m: Option<f32>,
    /// How long the filter has refused the barometer, s.
    refused_s: f32,
    /// The barometric altitude when the refusals began, m.
    from_alt_m: f32,
    /// Whether the barometer jumped since the refusals began.
    jumped: bool,
    /// Restarted on the ground: the next accepted sample sets the ground too (armed).
    rehome: bool,
    /// A step of the barometer in flight: the innovation before it and its size, m. Until a
    /// sample's innovation is back within half the step of the one before it, samples are
    /// refused (and, after `BARO_FAULT_S`, the barometer is failed); a step within a step (a
    /// spike on an offset) does not replace the first. Within the innovation gate the filter
    /// had taken a step for motion: an offset of 21 Pa (1.75 m) 0.26 m above the ground made it
    /// read a climb, and the landing touched down at 0.98 m/s (campaign seed 1, flight 1474).
    step_m: Option<(f32, f32)>,
    /// Mean square of the detector's changes beyond the expected motion, m^2.
    diff_ms_m2: f32,
    /// The last two means of two samples the step detector watched, newer first, m.
    mean_m: [Option<f32>; 2],
    /// Time left, s, that the filter takes that mean rather than the raw sample (a spike
    /// or an alternation seen).
    spiky_s: f32,
    /// What a barometer taken back read above the inertial altitude, m, removed from its
    /// readings for the rest of the flight (`FlightController::readmit_baro`).
    offset_m: f32,
    /// The last plausible sample's altitude, m, and its time stamp, us: kept across a glitch
    /// or a gap (`prev_alt_m` is not), so that the first sample after one is judged for a
    /// jump too ([`BARO_GAP_RATE_M_S`]).
    last_alt_m: Option<(f32, u64)>,
}

/// How fast a machine may have moved through a glitch or a gap in the barometer's samples,
/// m/s: the first sample after one that lies further from the last before it than this and
/// [`BARO_MAX_STEP_M`] allow has jumped. (Judged only against its neighbour, an offset of
/// -235 Pa that began inside a 0.1 s glitch of both sensors was refused by the filter's gate
/// as smooth motion, the filter was restarted on it 20 m high, and the hold flew the machine
/// into the ground at 2.0 m/s: verify seed 4, flight 1267.)
const BARO_GAP_RATE_M_S: f32 = 20.0;

/// The braking a landing's climb-rate loop may ask for, m/s^2.
const LANDING_MAX_ACCEL_UP_M_S2: f32 = G0;
/// A gap between sensor frames longer than this, s, restarts the altitude filter on the
/// barometer (one longer than `link_timeout_s` is a link loss).
const PREDICTION_GAP_S: f32 = 5.0 * MAX_STEP_S;
/// Altitude error under which take-off becomes hold, m.
const TAKEOFF_DONE_M: f32 = 0.2;
/// The offset a barometer taken back with nothing to check it against may carry
/// (`FlightController::height_unsure_m`), m, and the least descent rate of the landing on it,
/// m/s (under the touchdown limit, wherever the ground comes). A larger margin, 5 m and a
/// quarter of the height, came down from 25 m too slowly to be down in time (the last 12 m at
/// 0.4 m/s: verify seed 1, flight 744).
const UNSURE_MARGIN_M: f32 = 4.0;
const UNSURE_DESCENT_M_S: f32 = 0.4;
/// Final descent rate of a landing, m/s.
const TOUCHDOWN_RATE_M_S: f32 = 0.15;
/// How much further a landing without the IMU looks ahead on its sink, s.
const NO_IMU_AHEAD_S: f32 = 0.5;
/// How well the thrust model's acceleration is known in an IMU outage (1-sigma, m/s^2), for the
/// altitude filter's prediction ([`crate::failsafe::IMU_LOST_S`]).
const MODEL_ACCEL_SD_M_S2: f32 = 2.0;
/// Margin kept below the service ceiling by the ceiling guard, m.
pub const CEILING_GUARD_M: f32 = 10.0;
/// Highest altitude a take-off or setpoint may ask for, m above the take-off point.
pub const MAX_SETPOINT_AGL_M: f32 = 20_000.0;
/// The share of the hover thrust that carries the weight in a descent at the blind descent's
/// rate, when the inflow model is off (no disk area): the reference of a blind descent's thrust.
pub const BLIND_DESCENT_SHARE: f32 = 0.95;
/// The band of that share (the inflow model's, otherwise).
const BLIND_SHARE_BAND: (f32, f32) = (0.88, 0.985);
/// Most angular acceleration the attitude integrals may ever command, rad/s^2.
const MAX_INTEGRAL_RAD_S2: f32 = 1_000.0;
/// Share of the pressure the field must lie inside the altimeter's table by at arming (about
/// 100 m at its bottom).
const ALTIMETER_MARGIN: f32 = 0.012;
/// Tilt cosine below which the attitude counts as lost (60 degrees): the target is always
/// level, and no gust or manoeuvre of this controller comes near it.
const TERMINATE_TILT_COS: f32 = 0.5;
/// The specific force's cosine to the body's thrust axis below which, the force at least
/// `LYING_FORCE_SHARE` of 1 g (not a fall), the machine lies on something, tipped (45
/// degrees) ...
const LYING_TILT_COS: f32 = 0.707;
/// ... (share of 1 g), while the climb rate reads slower than this, m/s: the drag of a fall
/// tips the specific force off the thrust axis too (a machine a link silence had left tipped
/// 65 degrees, falling at 14 m/s by its estimate, was disarmed 3.4 m up).
const LYING_FORCE_SHARE: f32 = 0.5;
/// See [`LYING_FORCE_SHARE`], m/s.
const LYING_MAX_CLIMB_M_S: f32 = 3.0;
/// A machine that lands tipped over, its estimate left wrong by a silence, fights the ground
/// with its rotors: one at full command, another at idle. In a landing or a failsafe's
/// descent below this height by the barometer's filter, m, ...
const THRASH_AGL_M: f32 = 0.5;
/// ... that fight for this long in all (the time without it counting back at a quarter of the
/// rate) terminates the flight, s: the F450 after `link-loss@8..13` lay at 50 to 78 degrees,
/// its estimate level and reading a climb of 0.5 to 2.6 m/s, its motors at 1.0 and 0.08, for
/// the rest of a 200 s run.
const THRASH_AFTER_S: f32 = 1.5;
/// Time tipped past it (less a quarter of the time level since) before the flight is
/// terminated, s.
const TERMINATE_AFTER_S: f32 = 1.0;
/// Time constant of the thrust and specific-force averages a landing's start is judged on, s.
const RESEAT_TAU_S: f32 = 0.25;
/// Largest vertical acceleration (specific force off 1 g, m/s^2) at which a landing's start may
/// take the measured model error into the integral (the thrust model's thrust over the
/// specific force measures the mass whatever the acceleration, but a gust's unmodelled inflow
/// would be taken for weight). At 1 m/s^2, a take-off told 83 % light and landed at once, still
/// gaining 1.4 m/s a second, began its descent on the mass it was told and touched down at
/// 0.94 m/s (`a_take_off_told_light_that_lands_at_once.toml`).
const RESEAT_MAX_ACCEL_M_S2: f32 = 2.0;
/// After a stretch without either sensor, how far above the height it had as the IMU went (as
/// its climb then carried it) a machine may be, m and as a share of that height: a barometer
/// reading higher is an offset that persists, not taken back (`reckoned_up_to_m`).
const RECKONED_MARGIN_M: f32 = 5.0;
/// The shortest stretch without either sensor after which a barometer is taken back on its own
/// (`FlightController::readmit_baro_afresh`), s: the reckoning's climb rate is off by a metre a
/// second within a few tenths of a second on a mass told a third wrong.
const UNSENSED_VOID_S: f32 = 0.2;
const RECKONED_MARGIN_SHARE: f32 = 0.1;
/// ... and how far below home, m.
const RECKONED_BELOW_M: f32 = 5.0;
/// ... and how far from the reckoned height, m, growing as a constant error of this many m/s^2
/// in the reckoning's acceleration over the stretch (half a metre a second squared: 5 % of the
/// weight).
const RECKONED_NEAR_M: f32 = 2.0;
const RECKONED_ACCEL_ERROR_M_S2: f32 = 0.5;
/// Fastest climb or descent at which a landing's start may seat the integral, m/s (faster, the
/// inflow model's error would count as weight; that take-off climbed at 1.07 m/s).
const RESEAT_MAX_RATE_M_S: f32 = 1.5;
/// The limits of vertical acceleration (m/s^2) and climb rate (m/s) within which a silence
/// flown on the board's clock seats the integral on the weight first: wider than a landing's,
/// since without it the loop has nothing better.
const SILENCE_SEAT_LIMITS: (f32, f32) = (3.0, 4.0);
/// A climb rate, m/s (low-passed over [`RESEAT_TAU_S`]), that shows the machine off its legs
/// below the 5 cm a seat on the weight otherwise needs: a take-off told 0.78 kg light, rising
/// at 0.13 m/s, was landed 4 cm up; its integral, still catching up, held 13 N of its 22, and it
/// touched down at 0.52 m/s (verify seed 3, flight 1145).
const SEAT_LIFTED_CLIMB_M_S: f32 = 0.05;
/// A climb rate, m/s (low-passed), or a height, m, at which the machine has left the ground
/// for a silence's sake, as it has once its thrust carries its weight
/// (`FlightController::control_sensorless`; idle 4 cm up and climbing at 0.47 m/s, a machine
/// coasted up and fell back at 1.06 m/s).
const LEFT_GROUND_CLIMB_M_S: f32 = 0.1;
const LEFT_GROUND_AGL_M: f32 = 0.3;
/// Upward acceleration, m/s^2 (the specific force over 1 g), that shows a machine off its
/// legs: there the ground can only push, so a specific force above 1 g is the thrust's alone.
const OFF_LEGS_ACCEL_M_S2: f32 = 0.3;
/// Least time in the air, the ground carrying none of the weight, before the weight measured
/// over [`RESEAT_TAU_S`] may seat the integral, s.
const AIR_LP_MIN_S: f32 = 0.1;
/// Time in the air after which a frame without the IMU is predicted on the weight the
/// accelerometer measured rather than on the mass told (`modelled_accel_m_s2`), s: four of the
/// average's time constants.
const MEASURED_WEIGHT_AFTER_S: f32 = 4.0 * RESEAT_TAU_S;
/// The shares of the measured weight the model's (mass and loop integral) is held within for
/// that prediction.
const MEASURED_WEIGHT_BAND: (f32, f32) = (0.9, 1.1);
/// Interval of the altitude integral's history a blind descent's reference is taken from, s.
const INTEGRAL_SAMPLE_S: f32 = 0.5;
/// The ground carries part of the weight when the thrust model's thrust over the specific
/// force (the mass it measures) is below this share of the flying mass: in the air the two
/// agree whatever the manoeuvre (the specific force along the thrust axis is thrust over mass),
/// on the legs the ground holds what the rotors do not and the accelerometer still reads 1 g.
const GROUND_CARRIES_SHARE: f32 = 0.85;
/// Time constant of the attitude estimate's accelerometer correction on the ground, s.
const ATTITUDE_TAU_GROUND_S: f32 = 2.0;
/// ... and in flight, s (see [`FlightController::on_sensor`]'s estimator step).
const ATTITUDE_TAU_FLYING_S: f32 = 20.0;
/// Time a climb at full thrust must read a thrust-to-weight below the service margin (the
/// low-passed specific force over gravity) before the ceiling guard holds the machine where it
/// is, s: full thrust measures the mass the model only estimates (an F450 with 0.5 kg told 0 kg,
/// from a 6,400 m field, climbed its whole 200 m request at full thrust, 100 m past its service
/// ceiling, as the hover estimator learns nothing while the thrust saturates).
const FULL_THRUST_S: f32 = 1.0;
/// ... of a steady climb, the specific force within this share of gravity (a gust's updraft
/// carried a take-off faster than its thrust could, the inflow taken at that rate made the
/// rotors look weak, and a machine told right was held at 7.5 m of its 89 m).
const FULL_THRUST_STEADY: f32 = 0.01;
/// Fastest the ceiling guard's limit rises while it clamps, m/s (0.2 before the full-thrust
/// check, which now stops the climb the slow rise guarded against: a machine told 0.5 kg heavy
/// at 6,400 m crept up 134 m in 300 s of a 3,696 m service ceiling) ...
const GUARD_RISE_M_S: f32 = 1.0;
/// ... and falls, m/s (the battery's sag at full thrust dips the estimate for a second or two).
const GUARD_FALL_M_S: f32 = 1.0;
/// Lowest height above the take-off point the ceiling guard holds a machine at, m: an estimate
/// refined in flight at a 10,000 m field swung the service ceiling down to 5 m above it, and
/// the guard took the hold to the ground at 2 m/s.
const GUARD_FLOOR_AGL_M: f32 = 3.0;
/// The airspeed a hover is taken to see gusts at, m/s (it drifts with the wind).
const GUST_AIRSPEED_M_S: f32 = 1.0;
/// Longest correlation time taken for the hover estimator's gusts, s.
const GUST_CORRELATION_MAX_S: f32 = 300.0;
/// The attitude loop's natural frequency times the motors' time constant (rad): 12 rad/s at
/// 40 ms, the F450's.
const ATTITUDE_LAG_WN: f32 = 0.48;
/// Fastest natural frequency of the attitude loop, rad/s.
const ATTITUDE_WN_MAX_RAD_S: f32 = 30.0;
/// Dead band of the ceiling guard's limit about the estimate, m.
const GUARD_DEADBAND_M: f32 = 2.0;
/// Interval of the in-flight ceiling refinement, s.
const REFINE_EVERY_S: f32 = 0.1;
/// Height above the take-off point below which hover samples are not used (ground effect), m.
const HOVER_MIN_AGL_M: f32 = 1.0;
/// Climb rate above which hover samples are not used, m/s: the thrust model carries the rotors'
/// inflow; the body's drag at 2 m/s is about 1 % of the hover thrust (a machine told light that
/// climbed through its whole take-off faster than 0.5 m/s never learnt its mass).
const HOVER_MAX_RATE_M_S: f32 = 2.0;
/// ... and while the specific force is within this share of gravity: a machine braking hard
/// passes through a slow climb rate too, on a thrust far from the hover's, where any error of
/// the motor-lag model is most of the thrust (braking from a 4 m/s climb at idle, the estimator
/// took 1.89 kg for 0.82 kg, and the machine fell to the ground at 9.6 m/s).
const HOVER_MAX_ACCEL_SHARE: f32 = 0.3;
/// A climb this much faster than the loop asks, m/s, held for [`RUNAWAY_AFTER_S`], is a mass
/// the hover estimator has not learnt, and its samples are taken at any climb rate: a 5-inch
/// that dropped 3 kg of its 3.5 kg in a hover climbed at 2.6 m/s on the loop's lowest thrust,
/// above the sample gate's 2 m/s, learnt nothing and never landed (an outside tester: 183 m up
/// in `land`). Its samples are taken with the mixer saturated too (the loop's lowest thrust
/// saturates it there). The body's drag at such a rate is a few percent of the thrust; the
/// mass was wrong by a factor of seven.
const RUNAWAY_MARGIN_M_S: f32 = 1.0;
/// See [`RUNAWAY_MARGIN_M_S`], s.
const RUNAWAY_AFTER_S: f32 = 1.0;
/// Fastest climb a runaway's samples are taken at, m/s.
const RUNAWAY_MAX_RATE_M_S: f32 = 10.0;

/// Gravity at an altitude, m/s^2: the shared inverse-square law ([`aloft_shared::gravity`], the
/// plant's too) in `f32`, held within the altitudes the firmware knows (-1,000 to 25,000 m).
pub fn local_gravity(altitude_m: f32) -> f32 {
    aloft_shared::gravity(clamp(altitude_m, -1_000.0, 25_000.0))
}

/// The whole flight controller.
#[derive(Clone, Debug)]
pub struct FlightController {
    /// Parameters (vehicle model, limits, gains).
    pub params: Params,
    mode: FlightMode,
    failsafe: Option<FailsafeCause>,
    failsafe_hold_s: f32,
    attitude: AttitudeEstimator,
    altitude: AltitudeEstimator,
    altitude_ctl: AltitudeController,
    attitude_ctl: AttitudeController,
    hover: HoverThrustEstimator,
    /// The same samples for the ceiling: slower, gusts' colour measured, with its uncertainty.
    hover_ceiling: HoverThrustEstimator,
    ceiling: CeilingEstimator,
    /// Atmosphere for the barometric altitude: the standard day with the QNH until arming, then
    /// the day the ceiling estimator inferred.
    baro_table: AtmosphereTable,
    baro: BaroHealth,
    land: LandDetector,
    /// A blind descent under way.
    blind: Option<BlindDescent>,
    /// A failed barometer watched for its return.
    baro_return: BaroReturn,
    clock: FrameClock,
    home_msl_m: f32,
    requested_agl_m: f32,
    setpoint_msl_m: f32,
    density_kg_m3: f32,
    last_sensor: Option<SensorFrame>,
    battery: BatteryMonitor,
    refine_s: f32,
    /// Time the attitude has been tipped past `TERMINATE_TILT_COS` in flight, s.
    tipped_s: f32,
    /// Time the mixer has fought at its whole spread at the ground, s.
    thrashing_s: f32,
    /// How long the machine has climbed faster than asked by [`RUNAWAY_MARGIN_M_S`], s.
    runaway_s: f32,
    /// Whether the sensors have seen the machine leave the ground since it armed (its thrust
    /// carrying its weight, climbing at [`LEFT_GROUND_CLIMB_M_S`], or [`LEFT_GROUND_AGL_M`] up).
    left_ground: bool,
    /// Where the ceiling guard holds the machine since the estimate found the service margin
    /// met nowhere above the field, m above mean sea level (`None`: it is met).
    no_margin_msl_m: Option<f32>,
    /// The ceiling guard's limit while it clamps the setpoint, m above mean sea level: it only
    /// falls until the request is below it again.
    guard_msl_m: Option<f32>,
    /// How long a climb at full thrust has read a thrust-to-weight below the service margin,
    /// s, and where the guard then holds the machine, m above mean sea level.
    full_thrust: (f32, Option<f32>),
    /// The modelled thrust of the lagged commands and the body-z specific force, low-passed
    /// over [`RESEAT_TAU_S`]: what the machine's weight measures as when a landing begins.
    thrust_force_lp: [f32; 2],
    /// How long the thrust model has carried the weight by itself (the ground carrying none of
    /// it), s; `thrust_force_lp` starts again when this does.
    air_lp_s: f32,
    /// As `thrust_force_lp`, but on the samples of slow flight alone (climb and descent within
    /// [`RESEAT_MAX_RATE_M_S`]), and how long it has had them, s: the weight a blind descent
    /// with neither sensor holds. The body's drag, which the thrust model does not know, counts
    /// as weight in a fast climb (an F450's at 4 m/s is 6 % of it, a 5-inch's 4 %): held on
    /// the weight measured as a take-off braked from 4 m/s, a 5-inch that lost both sensors
    /// sank at 0.11 m/s, not 0.6.
    slow_lp: ([f32; 2], f32),
    /// The filter's climb rate low-passed as `thrust_force_lp` is, m/s: the flight that
    /// weight was measured in.
    climb_lp_m_s: f32,
    /// The filter's refusals of the barometer (see `estimate`).
    baro_resync: BaroResync,
    /// The last barometric altitudes, for their median ([`Median3`]).
    baro_median: Median3,
    /// The climb-rate setpoint of the last control step, m/s.
    last_climb_setpoint_m_s: f32,
    /// The vertical acceleration the last control step's thrust gives, m/s^2.
    modelled_accel_m_s2: f32,
    /// This frame's IMU reading was not plausible: the attitude loop holds its trim.
    imu_missing: bool,
    /// Time in flight every frame's IMU reading has been implausible, s
    /// ([`crate::failsafe::IMU_LOST_S`]).
    imu_missing_s: f32,
    /// The IMU failsafe began in this flight (status bit 13): the IMU stayed away for
    /// [`crate::failsafe::IMU_LOST_S`].
    imu_lost: bool,
    /// The barometer's own climb rate (the land detector's without the IMU).
    baro_rate: crate::land::BaroRate,
    /// The altitude filter was taken back after a restart the failed barometer never gave a
    /// sample to: its climb rate is the one from before the gap, a guess.
    climb_unknown: bool,
    /// Time in flight with neither the IMU nor a sound barometer, s, and the height above home
    /// and climb rate the estimate held as the IMU went, m and m/s: the last the sensors told.
    unsensed_s: f32,
    imu_gone_at: [f32; 2],
    /// The highest above home the machine can be, m, once the IMU is back from a stretch of
    /// [`crate::failsafe::IMU_LOST_S`] or more without either sensor: the estimate then is the
    /// thrust model's reckoning, no reference to judge a barometer's return on
    /// (`FlightController::readmit_baro_afresh`).
    reckoned_up_to_m: Option<f32>,
    /// ... and how far from the filter's (reckoned) altitude the reading may be, m.
    reckoned_near_m: f32,
    /// The bits of the last plausible pressure reading before this frame's.
    baro_last_bits: Option<u32>,
    /// A barometer was taken back so: its height may carry an offset nothing could see, of up
    /// to this, m; the landing comes down as from that much lower, and at
    /// [`UNSURE_DESCENT_M_S`] at least (`descent_rate`).
    height_unsure_m: f32,

    /// The last step's vertical target was a climb rate (a landing).
    was_landing: bool,
    /// The altitude loop's integral sampled every [`INTEGRAL_SAMPLE_S`] while the barometer is
    /// sound, older first, and the time since the last sample, s: a blind descent's thrust
    /// takes the older, from before the fault (after a freeze, the integral of the half second
    /// before it is found followed the frozen reading and wound down by 8 % of the weight).
    integral_history: ([f32; 2], f32),
    status: Status,
    motor: [f32; 4],
    /// The motors' commands lagged by their time constant, for the hover-thrust estimator.
    motor_lag: MotorLag,
    /// Vertical acceleration (specific force up, gravity removed), m/s^2.
    accel_up_m_s2: f32,
    /// What runs the control loop: 0, the frames (lockstep); otherwise the board's own clock at
    /// this rate, Hz (`Command::Clock`; the board's loop, `crate::link::Link::tick`, reads it).
    loop_hz: u16,
    /// The last step ran without a sensor frame (a silence on the board's clock).
    sensorless: bool,
    /// Counters.
    pub counters: Counters,
}

/// The loop rates `Command::Clock` takes besides 0 (lockstep), Hz.
pub const LOOP_HZ_RANGE: (u16, u16) = (50, 2_000);

impl Default for FlightController {
    fn default() -> Self {
        Self::new(Params::default())
    }
}

impl FlightController {
    /// A disarmed controller with parameters.
    pub fn new(params: Params) -> Self {
        Self {
            params,
            mode: FlightMode::Disarmed,
            failsafe: None,
            failsafe_hold_s: 0.0,
            attitude: AttitudeEstimator::default(),
            altitude: AltitudeEstimator::new(AltitudeFilterTuning::default()),
            altitude_ctl: AltitudeController::default(),
            attitude_ctl: AttitudeController::default(),
            hover: HoverThrustEstimator::new(params.total_mass_kg(), HoverTuning::default()),
            hover_ceiling: HoverThrustEstimator::new(
                params.total_mass_kg(),
                HoverTuning::coloured(),
            ),
            ceiling: CeilingEstimator::default(),
            baro_table: AtmosphereTable::new(Conditions {
                qnh_pa: f64::from(params.qnh_pa),
                isa_dev_k: 0.0,
            }),
            baro: BaroHealth::default(),
            land: LandDetector::default(),
            blind: None,
            baro_return: BaroReturn::default(),
            clock: FrameClock::default(),
            home_msl_m: 0.0,
            requested_agl_m: 0.0,
            setpoint_msl_m: 0.0,
            density_kg_m3: aloft_shared::atmosphere::RHO0_KG_M3 as f32,
            last_sensor: None,
            battery: BatteryMonitor::default(),
            refine_s: 0.0,
            tipped_s: 0.0,
            thrashing_s: 0.0,
            runaway_s: 0.0,
            left_ground: false,
            no_margin_msl_m: None,
            guard_msl_m: None,
            full_thrust: (0.0, None),
            thrust_force_lp: [0.0; 2],
            air_lp_s: 0.0,
            slow_lp: ([0.0; 2], 0.0),
            climb_lp_m_s: 0.0,
            last_climb_setpoint_m_s: 0.0,
            modelled_accel_m_s2: 0.0,
            imu_missing: false,
            imu_missing_s: 0.0,
            imu_lost: false,
            baro_rate: crate::land::BaroRate::default(),
            climb_unknown: false,
            unsensed_s: 0.0,
            imu_gone_at: [0.0; 2],
            reckoned_up_to_m: None,
            reckoned_near_m: 0.0,
            baro_last_bits: None,
            height_unsure_m: 0.0,
            baro_resync: BaroResync::default(),
            baro_median: Median3::default(),

            was_landing: false,
            integral_history: ([0.0; 2], 0.0),
            status: Status(Status::ON_GROUND),
            motor: [0.0; 4],
            motor_lag: MotorLag::default(),
            accel_up_m_s2: 0.0,
            loop_hz: 0,
            sensorless: false,
            counters: Counters::default(),
        }
    }

    /// The current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Why the controller is in failsafe, if it is.
    pub fn failsafe(&self) -> Option<FailsafeCause> {
        self.failsafe
    }

    /// The latest ceiling estimate.
    pub fn ceiling(&self) -> &CeilingEstimator {
        &self.ceiling
    }

    /// The hover-thrust estimator.
    pub fn hover(&self) -> &HoverThrustEstimator {
        &self.hover
    }

    /// Estimated altitude above mean sea level, m.
    pub fn altitude_msl_m(&self) -> f32 {
        self.altitude.altitude_m()
    }

    /// The altitude setpoint, m above mean sea level.
    pub fn setpoint_msl_m(&self) -> f32 {
        self.setpoint_msl_m
    }

    /// Estimated roll, pitch and yaw, rad.
    pub fn attitude_rad(&self) -> [f32; 3] {
        self.attitude.attitude_rad
    }

    /// The filtered battery voltage, V, once one was read.
    pub fn battery_v(&self) -> Option<f32> {
        self.battery.voltage()
    }

    /// What runs the control loop: 0 for the frames (lockstep), otherwise the board's clock
    /// at this rate, Hz.
    pub fn loop_hz(&self) -> u16 {
        self.loop_hz
    }

    /// Handles one message from the host and returns the answer: the lockstep contract.
    pub fn handle(&mut self, message: &HostMessage) -> FirmwareMessage {
        match message {
            HostMessage::Sensor(s) => FirmwareMessage::Actuator(self.on_sensor(s)),
            HostMessage::Command(c) => FirmwareMessage::Reply(self.on_command(c)),
        }
    }

    /// Whether the inertial part of a sensor frame is usable (finite and in range).
    pub fn imu_plausible(s: &SensorFrame) -> bool {
        let within = |v: &[f32; 3], lim: f32| v.iter().all(|x| x.abs() <= lim);
        within(&s.accel_m_s2, 160.0) && within(&s.gyro_rad_s, 35.0)
    }

    /// Whether the barometer part of a sensor frame is usable.
    pub fn baro_plausible(s: &SensorFrame) -> bool {
        aloft_shared::atmosphere::barometer_plausible(s.baro_pressure_pa, s.baro_temperature_k)
    }

    /// Whether a whole sensor frame is physically plausible.
    pub fn plausible(s: &SensorFrame) -> bool {
        Self::imu_plausible(s) && Self::baro_plausible(s) && (0.0..=100.0).contains(&s.battery_v)
    }

    fn airborne(&self) -> bool {
        flying(self.mode)
    }

    /// The thrust model now (the thrust gain and the battery).
    fn thrust(&self) -> ThrustModel {
        ThrustModel::new(
            self.params.thrust_gain,
            self.battery.voltage(),
            self.params.battery_nominal_v,
        )
        .with_motor(self.params.motor_load, self.params.no_load_share)
    }

    /// Thrust of one rotor at full command now, N: density and battery compensated.
    fn rotor_max_n(&self) -> f32 {
        self.thrust().rotor_max_n(self.density_kg_m3)
    }

    /// The mass the controller flies with: measured once the hover estimator has learnt it.
    fn flying_mass_kg(&self) -> f32 {
        self.clamped_mass_kg(self.hover.mass_kg())
    }

    /// Whether, in a landing, the ground carries part of the weight ([`GROUND_CARRIES_SHARE`]):
    /// the machine stands on its legs, whatever its estimates read, and not falling (the
    /// specific force near 1 g or more).
    fn ground_carries(&self) -> bool {
        let [thrust, force] = self.thrust_force_lp;
        matches!(self.mode, FlightMode::Land | FlightMode::Failsafe)
            && self.failsafe_hold_s <= 0.0
            && !self.imu_missing
            && force > 0.8 * G0
            && thrust < GROUND_CARRIES_SHARE * force * self.flying_mass_kg()
    }

    /// A mass learnt in flight, within 0.3 to 3 times the configured one, and down to 0.8 of
    /// the empty machine's when its payload is most of it (a 5-inch that dropped 3 kg of its
    /// 3.5 kg was held at 1.06 kg, twice its mass, and climbed away on the loop's lowest
    /// thrust: an outside tester).
    fn clamped_mass_kg(&self, mass_kg: f32) -> f32 {
        let total = self.params.total_mass_kg();
        clamp(
            mass_kg,
            (0.3 * total).min(0.8 * self.params.mass_kg),
            3.0 * total,
        )
    }

    /// Share of the static thrust the rotors keep at the estimated climb rate (induced inflow),
    /// with the hover induced velocity of this mass here.
    fn inflow_factor(&self, mass_kg: f32) -> f32 {
        self.inflow_at(
            mass_kg,
            self.altitude.climb_rate_m_s() * self.attitude.tilt_cosine(),
        )
    }

    /// Share of the static thrust the rotors keep at a climb rate through their disks, m/s.
    #[cfg_attr(target_os = "none", inline(never))]
    fn inflow_at(&self, mass_kg: f32, climb_m_s: f32) -> f32 {
        inflow_factor(
            0.25 * mass_kg * G0,
            self.density_kg_m3,
            self.params.disk_area_m2,
            climb_m_s,
        )
    }

    /// The inflow factor the climb-rate loop flies on: at the climb rate flown or the one
    /// asked for, whichever is nearer rest (none when they differ in sign). The rotors' inflow
    /// goes with the air through them, the estimate with the ground: in a downdraft the machine
    /// sinks faster than asked with the air, the model at the measured rate took the rotors for
    /// stronger the faster it sank, and the loop gave less thrust as it fell (a landing in
    /// gusts of 15 m/s touched down at 4 m/s); in an updraft, alike, it climbed on.
    fn control_inflow_factor(&self, mass_kg: f32) -> f32 {
        let tilt = self.attitude.tilt_cosine();
        let flown = self.altitude.climb_rate_m_s() * tilt;
        let asked = self.last_climb_setpoint_m_s * tilt;
        let climb = if flown * asked <= 0.0 {
            0.0
        } else if flown.abs() < asked.abs() {
            flown
        } else {
            asked
        };
        self.inflow_at(mass_kg, climb)
    }

    /// The share of the hover thrust that carries the weight in a descent at the blind
    /// descent's rate: the inverse of the rotors' inflow gain at that rate.
    fn blind_share(&self, mass_kg: f32) -> f32 {
        let gain = self.inflow_at(mass_kg, -crate::blind::TARGET_RATE_M_S);
        if gain > 1.001 {
            clamp(1.0 / gain, BLIND_SHARE_BAND.0, BLIND_SHARE_BAND.1)
        } else {
            BLIND_DESCENT_SHARE
        }
    }

    /// One control step on a sensor frame.
    ///
    /// A frame with the same `time_us` as the last one is a resend (the host got no answer on a
    /// lossy line): it is answered with the same actuator frame and changes nothing, so a resend
    /// is invisible to the flight.
    pub fn on_sensor(&mut self, s: &SensorFrame) -> ActuatorFrame {
        let mut stuck = false;
        let gap_s = match self.clock.judge(s.time_us) {
            Stamp::Resend => return self.actuator_frame(s.time_us),
            Stamp::Stale => {
                let mut answer = self.actuator_frame(s.time_us);
                answer.status.set(Status::TIME_REJECTED, true);
                return answer;
            }
            Stamp::Fresh { gap_s } => gap_s,
            Stamp::Stuck { gap_s } => {
                stuck = true;
                if self.airborne() {
                    self.enter_failsafe(FailsafeCause::LinkLoss);
                }
                gap_s
            }
        };
        self.counters.sensor_frames = self.counters.sensor_frames.wrapping_add(1);
        let dead_reckoned = self.sensorless;
        if self.sensorless {
            // Sensors again after a silence flown on the board's clock: the landing goes on
            // on them (a barometer fault later starts its own blind descent).
            self.sensorless = false;
            self.blind = None;
        }
        let dt = clamp(gap_s, 0.0, MAX_STEP_S);
        // Without a barometer there is nothing to restart the altitude filter on: it goes on
        // inertially (restarted, it waited for a barometer sample that never came, its climb
        // rate stood at the last value, and a blind descent climbed to 67 m on it).
        // Nor on a barometer whose step is being refused: it would start the filter on the
        // offset (a landing 0.23 m up whose barometer stepped 4.4 m high, then a host clock
        // stepped back, restarted on it, flew the descent for 4.4 m and struck at 1.44 m/s:
        // verify seed 2, flight 1478). The filter goes on inertially through the gap, and the
        // step is judged on as before.
        let stepped = self.airborne() && self.baro_resync.step_m.is_some();
        let restartable = !self.baro.failed() && !stepped;
        let restarted = restartable && gap_s > PREDICTION_GAP_S;
        if gap_s > PREDICTION_GAP_S {
            // Samples from before a gap are no neighbours of the next (their median restarted
            // the filter at the height from before a link loss: 30 m above what was asked).
            self.baro_median = Median3::default();
            self.baro_resync.prev_alt_m = None;
            self.baro_resync.mean_m = [None; 2];
        }
        if gap_s > self.params.link_timeout_s {
            self.counters.link_losses = self.counters.link_losses.wrapping_add(1);
            // The prediction did not run through the gap: start again from the barometer
            // (after a silence the board's clock dead-reckoned, from the climb rate it flew: from
            // rest, the loop cut the thrust in a descent, and repeated short returns crashed;
            // keeping the dead-reckoned height, a payload dropped in the silence climbed away).
            if restartable && (dead_reckoned || gap_s.is_infinite()) {
                // (An infinite gap is a host clock taken as restarted after a run of older
                // stamps: frames kept coming, only their stamps broke, and the machine still
                // flies the climb rate it had; from rest, a descent at 2 m/s was taken for a
                // standstill, the filter's bias took up the difference, and a barometer that
                // froze then left a blind descent on it climbing.)
                self.altitude
                    .restart_with_climb(self.altitude.climb_rate_m_s());
            } else if restartable {
                self.altitude.restart();
            } else if self.airborne() {
                // No barometer to start again on: the inertial solution goes on from before
                // the gap, its climb rate missing what the motors held through it (1.5 s of a
                // held 0.4 of the hover thrust dropped an F450 at 3.9 m/s while its filter,
                // taken up where it stopped, read -0.7 and then a standstill; the descent
                // flown on that struck at 3.2 m/s). The climb rate is unknown, as when a
                // restart waiting for the barometer is taken back.
                self.climb_unknown = true;
            }
            if self.airborne() {
                self.enter_failsafe(FailsafeCause::LinkLoss);
            }
        } else if restarted {
            // A gap shorter than the timeout but longer than the prediction's step: the
            // filter did not move through it, so the barometer would jump by what the machine
            // flew (12 m after 2.8 s of a climb in lockstep, refused by the innovation gate and
            // taken for a barometer fault). Start again from the barometer, with the climb rate
            // the motors were holding.
            self.altitude
                .restart_with_climb(self.altitude.climb_rate_m_s());
        }
        let imu_ok = Self::imu_plausible(s);
        self.imu_missing = !imu_ok;
        let missing_s = self.imu_missing_s;
        self.imu_missing_s = if imu_ok || !self.airborne() {
            0.0
        } else {
            self.imu_missing_s + dt
        };
        self.watch_unsensed(imu_ok, missing_s, dt);
        let baro_ok = Self::baro_plausible(s);
        if imu_ok && baro_ok {
            self.readmit_baro_afresh(s.baro_pressure_pa);
        }
        if baro_ok {
            self.baro_last_bits = Some(s.baro_pressure_pa.to_bits());
        }
        let battery_ok = (0.0..=100.0).contains(&s.battery_v);
        let all_ok = imu_ok && baro_ok && battery_ok;
        self.status.set(Status::SENSOR_REJECTED, !all_ok);
        if !all_ok {
            self.counters.sensor_rejected = self.counters.sensor_rejected.wrapping_add(1);
        }
        if battery_ok {
            self.battery
                .update(s.battery_v, self.params.battery_critical_v, dt);
        }
        if imu_ok {
            self.estimate(s, baro_ok, dt);
            self.last_sensor = Some(*s);
        } else if self.airborne() && self.altitude.was_initialised() {
            // (Also while a restart waits for its barometer sample: it starts on one without
            // the IMU as with it. A link loss on the legs restarted the filter as the IMU
            // glitched; never started again, it stood, the landing's detector read no
            // stillness, and the machine stood armed on its legs for 17 s.)
            self.estimate_without_imu(s, baro_ok, dt);
        }
        if restarted && self.mode == FlightMode::Failsafe && self.altitude.is_initialised() {
            // The failsafe's hold began on the estimate from before the gap, which the restart
            // has just replaced with the barometer's: hold where the machine is (held at the old
            // estimate, a machine that climbed 12.6 m through a 3.2 s silence dived back).
            self.setpoint_msl_m = self.altitude.altitude_m();
        }
        self.supervise(dt);
        self.control(dt);
        let mut answer = self.actuator_frame(s.time_us);
        answer.status.set(Status::TIME_REJECTED, stuck);
        answer
    }

    /// One control step without a sensor frame, on the board's own clock: the link has been
    /// silent for `silent_s` (the board's loop calls this after
    /// [`crate::link::SENSORLESS_AFTER_S`]), the last step was `dt_s` ago. The mode is flown on
    /// the dead-reckoned estimate (`control_sensorless`), level (no gyro: equal torques); once
    /// the silence reaches `link_timeout_s`, in flight, the link-loss failsafe begins (as when
    /// frames resume after such a gap in lockstep): its hold on the dead-reckoned estimate, its
    /// landing as a blind descent on the share of the thrust that held the machine that
    /// descends at the blind rate (`crate::blind`). When frames resume, the mode goes on on
    /// them. No detector runs: there is nothing to judge.
    pub fn on_silence(&mut self, silent_s: f32, dt_s: f32) -> ActuatorFrame {
        let dt = clamp(dt_s, 0.0, MAX_STEP_S);
        if self.airborne() && silent_s >= self.params.link_timeout_s {
            self.enter_failsafe(FailsafeCause::LinkLoss);
        }
        if self.mode == FlightMode::Failsafe {
            self.failsafe_hold_s -= dt;
        }
        if !self.sensorless && self.airborne() {
            // The last thing the sensors tell: what the weight measures as (the loop's
            // proportional term may be carrying part of it, as in a take-off whose integral is
            // still catching up; without sensors there is no error for it to act on).
            self.seat_integral_on_weight(SILENCE_SEAT_LIMITS);
        }
        self.sensorless = true;
        self.control_sensorless(dt);
        let stamp = self.last_sensor.map_or(0, |s| s.time_us);
        let mut answer = self.actuator_frame(stamp);
        answer.status.set(Status::SENSORLESS, true);
        answer
    }

    /// The control step of [`FlightController::on_silence`]. The altitude and climb rate are
    /// dead-reckoned: each step's thrust, through the thrust model less the error the loop's
    /// integral has learnt, gives the acceleration that moves them. On them the loop flies its
    /// altitude target (a take-off's climb is braked to its setpoint, a hold held) and a landing
    /// its rate law; a failsafe's landing is flown as a blind descent on the thrust reference
    /// (a dead-reckoned height is no ground to land on; no detector disarms without sensors).
    ///
    /// A take-off the sensors never saw leave the ground (`left_ground`) is not flown blind:
    /// the motors stay at idle on the legs until the sensors come back. Flown on the thrust
    /// model, a paper-lab told 0.35 kg light whose link went 15 ms after its take-off command
    /// reckoned a climb of 2.7 m/s for its 1.6, the hold braked that at idle, and it fell from
    /// 0.5 m at 1.8 m/s (verify seed 3, flight 627).
    fn control_sensorless(&mut self, dt: f32) {
        let target = match self.mode {
            FlightMode::Disarmed => {
                self.motor = [0.0; 4];
                return;
            }
            FlightMode::Preflight => {
                self.motor = [IDLE_COMMAND; 4];
                return;
            }
            _ if !self.left_ground => {
                self.motor = [IDLE_COMMAND; 4];
                let h = self.altitude.altitude_m();
                self.altitude.set_state(h, 0.0, self.altitude.bias_m_s2());
                return;
            }
            FlightMode::Takeoff | FlightMode::Hold => {
                Some(VerticalTarget::Altitude(self.setpoint_msl_m))
            }
            FlightMode::Failsafe if self.failsafe_hold_s > 0.0 => {
                Some(VerticalTarget::Altitude(self.setpoint_msl_m))
            }
            FlightMode::Land => Some(VerticalTarget::ClimbRate(-self.descent_rate())),
            FlightMode::Failsafe => None,
        };
        let mass = self.flying_mass_kg();
        let h = self.altitude.altitude_m();
        let v = self.altitude.climb_rate_m_s();
        let g = local_gravity(h);
        let rotor_max = self.rotor_max_n();
        let rotor_min = rotor_max * IDLE_COMMAND * IDLE_COMMAND;
        let inflow = self.inflow_factor(mass);
        let integral = self.altitude_ctl.integral_m_s2();
        let thrust_n = match target {
            Some(target) => {
                // A copy of the loop: its integral stays what the sensors taught it.
                let mut ctl = self.altitude_ctl;
                ctl.update(
                    target,
                    h,
                    v,
                    self.params.max_climb_rate_m_s,
                    self.params.max_descent_rate_m_s,
                    mass,
                    1.0,
                    ThrustLimits {
                        min_n: 4.0 * rotor_min,
                        max_n: 4.0 * rotor_max,
                        inflow_factor: inflow,
                    },
                    dt,
                )
                .thrust_n
            }
            None => {
                // The weight the loop carried before the silence: the mass estimate and the
                // integral, seated on the weight as the silence began (the older sample a
                // blind descent takes was from before a payload told light had been learnt:
                // 0.82 m up, a sensorless landing touched down at 1.34 m/s).
                let hover_n = mass * (g + integral);
                let agl = h - self.home_msl_m;
                let reference_n = hover_n * self.blind_share(mass);
                let descent = self
                    .blind
                    .get_or_insert(BlindDescent::sensorless(agl, reference_n));
                descent.step(reference_n, reference_n, f32::NAN, f32::NAN, dt)
            }
        };
        let rotor_n = clamp(0.25 * thrust_n, rotor_min, rotor_max);
        let thrust = self.thrust();
        let rho = self.density_kg_m3;
        // The trim the attitude loop had learnt (its integrals: a weak motor's, an offset
        // centre of mass) is held; without a gyro there is no error to act on. Equal commands
        // had dropped it: a motor at 90 % rolled the machine to 72 degrees in a 0.6 s silence
        // and it hit the ground at 10 m/s (now 0.10 m/s). Open loop, any balance drifts: a
        // motor weakened a second before a 5 s silence, whose trim the integrals had not yet
        // learnt, still rolls the machine over (so does lockstep's held command). Holding the
        // last step's whole torque (its proportional and rate terms too) was tried and was
        // worse (seed 1: 44 failing against 41).
        let trim = self
            .attitude_ctl
            .trim_torques(self.params.inertia_kg_m2, 4.0 * rotor_n);
        let mixer = Mixer {
            arm_length_m: self.params.arm_length_m,
            yaw_arm_m: self.params.yaw_arm_m,
        };
        let mixed = mixer.mix(4.0 * rotor_n, trim, rotor_min, thrust.command_max_n(rho));
        self.motor = mixed.thrust_n.map(|t| thrust.command_for(t, rho));
        self.status.set(
            Status::THRUST_SATURATED,
            mixed.saturated || rotor_n >= rotor_max,
        );
        if mass > 0.0 {
            let accel = 4.0 * rotor_n * inflow / mass - g - integral;
            if accel.is_finite() {
                let v_next = v + clamp(accel, -2.0 * G0, 2.0 * G0) * dt;
                self.altitude.set_state(
                    h + 0.5 * (v + v_next) * dt,
                    v_next,
                    self.altitude.bias_m_s2(),
                );
            }
        }
    }

    fn estimate(&mut self, s: &SensorFrame, baro_ok: bool, dt: f32) {
        // In flight a multirotor's accelerometer reads its thrust axis whatever its tilt (the
        // specific force is thrust over mass, along body z, but for drag): it cannot tell a
        // tilted hover from a level one, so there the gyro leads and the accelerometer corrects
        // only slowly. With the ground's time constant, a tilt held by a steady torque (a weak
        // motor) was taken as level within seconds, and the machine flew off tilted and fell.
        // On the legs in a landing the accelerometer reads gravity again: there the ground's
        // time constant (a tilt the estimate kept from a link silence, 0.18 rad, stayed through
        // the touchdown at the flying one; the loop levelled what it took for level, and the
        // machine hopped on its legs for minutes).
        let on_legs = self.land.suspects_ground() || self.ground_carries();
        self.attitude.tau_s = if self.airborne() && !on_legs {
            ATTITUDE_TAU_FLYING_S
        } else {
            ATTITUDE_TAU_GROUND_S
        };
        if !self.airborne() {
            self.attitude.learn_gyro_bias(s.gyro_rad_s, dt);
        }
        self.attitude.update(s.gyro_rad_s, s.accel_m_s2, dt);
        // Gravity where the machine is: with the standard value a still machine at a 4,700 m
        // field read a descent of 0.014 m/s^2 (the filter's bias learns it, but only over
        // seconds of barometer; a blind descent's inertial climb rate drifted on it).
        let here_m = if self.altitude.is_initialised() {
            self.altitude.altitude_m()
        } else {
            self.home_msl_m
        };
        let accel_up = self.attitude.vertical(s.accel_m_s2) - local_gravity(here_m);
        self.accel_up_m_s2 = accel_up;
        self.altitude.predict(accel_up, dt);
        if !self.airborne() {
            self.altitude.learn_bias_standing(accel_up, dt);
        }
        self.estimate_vertical(s, baro_ok, accel_up, dt);
        self.learn_hover(s.accel_m_s2[2], dt);
    }

    /// The altitude filter's step on a frame whose IMU reading the driver marked invalid, in
    /// flight: the prediction runs on the acceleration the last step's thrust gives by the
    /// thrust model (less the model error the loop's integral has learnt, as the board's clock
    /// dead-reckons a silence), and the barometer corrects it as usual. Skipped, the filter lost the glitch's
    /// time: 0.2 s of a take-off's 2.3 m/s climb left it reading a climb of 0.7 m/s in a
    /// still hover, the barometer was refused and failed, and the blind descent touched down
    /// at 1.16 m/s (campaign seed 1, flight 727).
    fn estimate_without_imu(&mut self, s: &SensorFrame, baro_ok: bool, dt: f32) {
        let modelled = self.modelled_accel_m_s2;
        let accel_up = if modelled.is_finite() {
            clamp(modelled, -2.0 * G0, 2.0 * G0)
        } else {
            0.0
        };
        self.accel_up_m_s2 = accel_up;
        // The filter removes its bias from what it is given: the model has none. Through a
        // glitch the model weighs as the accelerometer does; through an outage (the IMU's
        // failsafe) its error would stay in the climb rate, so it weighs less and the barometer
        // carries the climb rate (a 5.4 kg machine near its thrust limit, landing on the
        // model's acceleration, read a descent of 0.25 m/s while it sank at 0.6).
        let accel = accel_up + self.altitude.bias_m_s2();
        if self.imu_lost {
            self.altitude.predict_with(accel, MODEL_ACCEL_SD_M_S2, dt);
        } else {
            self.altitude.predict(accel, dt);
        }
        self.estimate_vertical(s, baro_ok, accel_up, dt);
    }

    /// The barometer's part of the estimate, after the prediction: its fault tracking, the
    /// blind descent's reading, the filter's correction and the air density.
    fn estimate_vertical(&mut self, s: &SensorFrame, baro_ok: bool, accel_up: f32, dt: f32) {
        let filter = FilterNow {
            altitude_m: self.altitude.altitude_m(),
            climb_rate_m_s: self.altitude.climb_rate_m_s(),
            bias_m_s2: self.altitude.bias_m_s2(),
        };
        let airborne = self.airborne();
        // Without this frame's IMU the departure a frozen reading shows against is the thrust
        // model's, which knows no ground: a landing without the IMU on a noise-free barometer
        // stood on its legs, the model reading a sink of 0.2 m/s, and the unchanged reading was
        // found frozen and failed 1.5 s after the touchdown. So no freeze is judged then (a
        // frozen reading is not told from a machine standing still).
        self.baro.track(
            s.baro_pressure_pa.to_bits(),
            baro_ok,
            airborne && !self.imu_missing,
            filter,
            accel_up,
            dt,
        );
        if !baro_ok {
            // Samples before a gap are no neighbours of those after it (the step detector's
            // means across a glitch of 0.23 s took the climb in it for a step, and the
            // barometer was failed: a blind touchdown at 1.29 m/s).
            self.baro_resync.prev_alt_m = None;
            self.baro_resync.mean_m = [None; 2];
        }
        // A sample alone off its neighbours is a spike of the sensor: what follows sees the
        // median of the last three (spikes of 12 Pa every 10 ms at a 5,000 m field fell
        // either side of the step threshold, the step hold took the spike's level for the one
        // before a step and refused the barometer until it failed, and the blind descent,
        // summing the spikes' edges for a climb, cut the thrust to a fifth: 9.1 m/s at the
        // ground).
        let raw_alt_m = if baro_ok {
            self.baro_table.altitude_for_pressure(s.baro_pressure_pa)
        } else {
            f32::NAN
        };
        let baro_alt_m = self.baro_median.push(raw_alt_m);
        self.baro_rate.push(baro_alt_m, dt);
        if let Some(d) = self.blind.as_mut() {
            d.baro(baro_alt_m, dt);
        }
        if !self.airborne() {
            self.baro_resync.offset_m = 0.0;
        }
        let usable = baro_ok && !self.baro.failed() && {
            let baro_alt = baro_alt_m - self.baro_resync.offset_m;
            let jumped = match (self.baro_resync.prev_alt_m, self.baro_resync.last_alt_m) {
                (Some(prev), _) => (baro_alt - prev).abs() > BARO_MAX_STEP_M,
                (None, Some((last, at_us))) if self.airborne() => {
                    let gap_s = s.time_us.saturating_sub(at_us) as f32 * 1e-6;
                    (baro_alt - last).abs() > BARO_MAX_STEP_M + BARO_GAP_RATE_M_S * gap_s
                }
                _ => false,
            };
            self.baro_resync.last_alt_m = Some((baro_alt, s.time_us));
            // What the step detector takes: the mean of the last two medians (a reading that
            // alternates on every sample cancels in it, a spike every other sample is gone
            // from the median). The filter takes the raw sample, but for a second after one
            // off its median or its last by a step's size, that mean too (the median alone
            // when it is the first): its delay, a sample and a half, touched down at 0.5 m/s
            // landings begun just after lift-off.
            let threshold = self.baro_step_threshold_m();
            if (raw_alt_m - baro_alt_m).abs() > threshold
                || self.baro_median.last_change().abs() > threshold
            {
                self.baro_resync.spiky_s = 1.0;
            }
            let mean = 0.5 * (baro_alt + self.baro_resync.prev_alt_m.unwrap_or(f32::NAN));
            let held = self.baro_step(mean, dt);
            let mean_alt_m = if self.baro_resync.spiky_s <= 0.0 {
                raw_alt_m - self.baro_resync.offset_m
            } else if mean.is_finite() {
                mean
            } else {
                baro_alt
            };
            self.baro_resync.spiky_s -= dt;
            self.baro_resync.prev_alt_m = Some(baro_alt);
            let update = if held {
                BaroUpdate::Rejected
            } else {
                self.altitude.update_baro(mean_alt_m)
            };
            match update {
                BaroUpdate::Accepted => {
                    self.baro_resync.refused_s = 0.0;
                    self.baro_resync.jumped = false;
                    if core::mem::take(&mut self.baro_resync.rehome)
                        && self.mode == FlightMode::Preflight
                    {
                        self.home_msl_m = self.altitude.altitude_m();
                    }
                    true
                }
                BaroUpdate::Reset => !self.airborne(),
                BaroUpdate::Rejected => {
                    self.counters.baro_rejected = self.counters.baro_rejected.wrapping_add(1);
                    let airborne = self.airborne();
                    let r = &mut self.baro_resync;
                    if r.refused_s == 0.0 {
                        r.from_alt_m = baro_alt;
                    }
                    r.refused_s += dt;
                    r.jumped |= jumped || held;
                    if !airborne && r.refused_s >= BARO_RESYNC_S {
                        // On its legs the machine does not move: a barometer the filter keeps
                        // refusing has stepped (an offset), and it is the datum there. Start
                        // again from it and, armed on the ground, take the ground from it
                        // (refused until the filter's own reset half a second later, the step
                        // came after the arming's ground: a machine told 10 m flew to 5 m and
                        // landed at 2 m/s on a ground it took for 5 m lower).
                        r.refused_s = 0.0;
                        r.rehome = true;
                        self.altitude.restart_with_climb(0.0);
                    } else if airborne && !r.jumped && r.refused_s >= BARO_RESYNC_S {
                        // The barometer moved smoothly all the while the filter refused it:
                        // the filter is what went wrong (an impact the accelerometer clipped
                        // left it descending at 13 m/s on the ground; the barometer was
                        // declared failed and a blind descent on that climbed to 172 m).
                        // Start again from the barometer, at the rate it read.
                        let climb = (baro_alt - r.from_alt_m) / r.refused_s;
                        r.refused_s = 0.0;
                        self.altitude.restart_with_climb(climb);
                        log_warn!("altitude filter restarted on the barometer");
                    }
                    false
                }
            }
        };
        self.baro.sample(usable, dt);
        if self.baro.failed() && self.airborne() {
            let alt = baro_alt_m - self.baro_resync.offset_m;
            let step_m = self.baro_step_threshold_m();
            if let Some(offset) = self
                .baro_return
                .step(alt, self.altitude.altitude_m(), step_m, dt)
            {
                self.readmit_baro(offset, Some(self.altitude.climb_rate_m_s()));
            }
        } else {
            self.baro_return = BaroReturn::default();
        }
        if usable {
            self.density_kg_m3 = clamp(
                s.baro_pressure_pa / (R_AIR_J_KG_K as f32 * s.baro_temperature_k),
                0.05,
                1.6,
            );
        }
    }

    /// The least change of the barometer between two samples, beyond the expected motion, that
    /// is a step of the sensor, m.
    #[inline(never)]
    fn baro_step_threshold_m(&self) -> f32 {
        let rho_g = self.density_kg_m3 * G0;
        (BARO_STEP_PA / rho_g).max(BARO_STEP_RMS * sqrt(self.baro_resync.diff_ms_m2))
    }

    /// Follows the stretches flown with neither sensor (`unsensed_s`): `missing_s` is how long
    /// the IMU had been missing before this frame.
    fn watch_unsensed(&mut self, imu_ok: bool, missing_s: f32, dt: f32) {
        if !self.airborne() {
            self.unsensed_s = 0.0;
            self.reckoned_up_to_m = None;
            return;
        }
        if !imu_ok {
            if missing_s <= 0.0 {
                self.imu_gone_at = [
                    self.altitude.altitude_m() - self.home_msl_m,
                    self.altitude.climb_rate_m_s(),
                ];
            }
            if self.baro.failed() {
                self.unsensed_s += dt;
            }
            return;
        }
        if self.unsensed_s >= UNSENSED_VOID_S && self.baro.failed() {
            // The IMU is back from a stretch without either sensor: the filter's height and
            // climb rate are the thrust model's reckoning (a payload told half its weight read
            // a climb of 5.1 m/s that the machine, sinking, never flew; on its legs with the IMU
            // back the filter kept it, and the barometer, judged against it, was never taken
            // back: armed on the ground for 44 s). The climb rate is unknown, and the machine
            // is no higher than it was as the IMU went plus what its climb then could add.
            let [agl, climb] = self.imu_gone_at;
            let up = if agl.is_finite() { agl } else { 0.0 };
            let rate = if climb.is_finite() {
                climb.max(0.0)
            } else {
                0.0
            };
            self.reckoned_up_to_m =
                Some(up + rate * missing_s + RECKONED_MARGIN_M + RECKONED_MARGIN_SHARE * up);
            // The reckoning, on the weight the descent holds, drifts as its error in that
            // weight does (a few percent of a g), from a state the sensors knew.
            self.reckoned_near_m =
                RECKONED_NEAR_M + 0.5 * RECKONED_ACCEL_ERROR_M_S2 * missing_s * missing_s;
            self.climb_unknown = true;
        }
        self.unsensed_s = 0.0;
        if !self.baro.failed() {
            self.reckoned_up_to_m = None;
        }
    }

    /// Takes a failed barometer back on its first plausible reading after a stretch flown
    /// with neither sensor (`reckoned_up_to_m`): nothing it could be judged against is left, the
    /// filter's state being the thrust model's guess. Only a height the machine could be at
    /// is taken: no more than `RECKONED_BELOW_M` under home, no higher than it could have
    /// climbed (an offset that persists beyond that keeps it failed).
    fn readmit_baro_afresh(&mut self, pressure_pa: f32) {
        let Some(up_to_m) = self.reckoned_up_to_m else {
            return;
        };
        let alt = self.baro_table.altitude_for_pressure(pressure_pa) - self.baro_resync.offset_m;
        let agl = alt - self.home_msl_m;
        // Nor a reading the very one it was before (a freeze that failed the barometer, then
        // an IMU glitch of 0.21 s: taken back frozen, the landing on it touched down at
        // 1.21 m/s).
        let unchanged = self.baro_last_bits == Some(pressure_pa.to_bits());
        // Nor one far from the reckoned height after a short stretch (an offset of -100 Pa
        // that began inside 2 s without either sensor was taken back 8.3 m high, within the
        // height the machine could reach, and the landing on it struck at 2.0 m/s).
        let far = (alt - self.altitude.altitude_m()).abs() > self.reckoned_near_m;
        if !self.baro.failed() || unchanged || far || !(-RECKONED_BELOW_M..=up_to_m).contains(&agl)
        {
            return;
        }
        self.reckoned_up_to_m = None;
        self.baro_median = Median3::default();
        // Its climb rate unknown (the reckoned one is no guess; the barometer with the
        // accelerometer finds the true one within a second), started now on this reading: the
        // freeze detector takes its reference from the filter (waiting for the sample, its
        // reckoned climb of 5.1 m/s on the legs failed the barometer again in 0.4 s).
        self.readmit_baro(0.0, None);
        self.altitude.update_baro(alt);
        self.height_unsure_m = UNSURE_MARGIN_M;
    }

    /// A failed barometer back ([`BaroReturn`]): the altitude filter starts again on it, at
    /// `climb_m_s` (the climb rate the inertial solution holds; `None`, unknown); a blind descent becomes the
    /// failsafe's landing on the barometer (the mode stays `Failsafe`), and the land detector
    /// no longer flies blind.
    fn readmit_baro(&mut self, offset_m: f32, climb_m_s: Option<f32>) {
        self.baro.readmit();
        match climb_m_s {
            Some(climb) => self.altitude.restart_with_climb(climb),
            None => self.altitude.restart(),
        }
        self.blind = None;
        self.baro_resync = BaroResync {
            diff_ms_m2: self.baro_resync.diff_ms_m2,
            offset_m: self.baro_resync.offset_m + offset_m,
            ..BaroResync::default()
        };
        self.baro_return = BaroReturn::default();
        // The blind descent flew its own thrust, and the loop's integral wound against a
        // target it did not fly (taken back 0.3 m up, a machine fell at 0.96 m/s): seat it on
        // what holds the weight, and let the land detector judge afresh, no longer blind.
        self.reseat_integral(self.flying_mass_kg());
        self.land.reset();
        self.set_failsafe_status();
        log_warn!("barometer back: readmitted");
    }

    /// Watches the barometer for a step of the sensor in flight ([`BaroResync::step_m`]):
    /// whether this sample, whose mean with the one before is at `mean` m (`NaN` for none),
    /// is to be refused as part of one.
    fn baro_step(&mut self, mean: f32, dt: f32) -> bool {
        let airborne = self.airborne();
        let filter_alt = self.altitude.altitude_m();
        let moved = self.altitude.climb_rate_m_s() * dt;
        let threshold = self.baro_step_threshold_m();
        let r = &mut self.baro_resync;
        if !airborne || !self.altitude.is_initialised() {
            r.step_m = None;
            r.mean_m = [None; 2];
            return false;
        }
        // The detector watches the mean of the last two samples (`NaN` until two are known),
        // and its change over two samples: a reading that alternates on every sample is no
        // step there (watched sample by sample, its every other edge started a hold, the
        // filter took only the samples of one side, and the estimate read 2.3 m high at a
        // 10,000 m field: a landing at 1.9 m/s on spikes of 8 Pa), and a step shows whole one
        // sample after it began.
        let older = r.mean_m[1].unwrap_or(f32::NAN) + 2.0 * moved;
        let change = mean - older;
        if change.abs() > threshold {
            if r.step_m.is_none() {
                r.step_m = Some((older - filter_alt, change.abs()));
            }
        } else if change.is_finite() {
            let alpha = clamp(dt / BARO_DIFF_TAU_S, 0.0, 1.0);
            r.diff_ms_m2 += (change * change - r.diff_ms_m2) * alpha;
        }
        r.mean_m = [mean.is_finite().then_some(mean), r.mean_m[0]];
        match r.step_m {
            Some((before, step)) if (mean - filter_alt - before).abs() > 0.5 * step => true,
            Some(_) => {
                r.step_m = None;
                false
            }
            None => false,
        }
    }

    /// Feeds the hover-thrust estimator in steady, slow flight.
    fn learn_hover(&mut self, specific_force_z: f32, dt: f32) {
        self.motor_lag
            .step(&self.motor, self.params.motor_time_constant_s, dt);
        let thrust_model = self.motor_lag.thrust_n(&self.thrust(), self.density_kg_m3)
            * self.inflow_factor(self.flying_mass_kg());
        let alpha = clamp(dt / RESEAT_TAU_S, 0.0, 1.0);
        let carried =
            thrust_model >= GROUND_CARRIES_SHARE * specific_force_z * self.flying_mass_kg();
        // Carried by its thrust on the mass it flies on, and off its legs by what the sensors
        // show: accelerating upward, a climb, or a height. On the mass alone, a payload told
        // light counted the legs' samples as the air's (the specific force is 1 g there, the
        // thrust below the weight), the weight measured read light, and a silence 0.1 s
        // after lift-off flew on it: an F450 told 0.5 kg light struck at 1.76 m/s (an outside
        // tester, seventeenth session).
        let off_legs = specific_force_z > G0 + OFF_LEGS_ACCEL_M_S2
            || self.climb_lp_m_s > SEAT_LIFTED_CLIMB_M_S
            || self.altitude.altitude_m() - self.home_msl_m > 0.05;
        let lifted = self.airborne() && carried && (self.air_lp_s > 0.0 || off_legs);
        if lifted && self.air_lp_s <= 0.0 {
            // Lift-off: the low-pass starts again on the air's samples alone.
            self.thrust_force_lp = [thrust_model, specific_force_z];
            self.slow_lp = ([thrust_model, specific_force_z], 0.0);
            self.climb_lp_m_s = self.altitude.climb_rate_m_s();
        }
        let climb = self.altitude.climb_rate_m_s();
        if climb.is_finite() {
            self.climb_lp_m_s += (climb - self.climb_lp_m_s) * alpha;
        }
        self.air_lp_s = if lifted { self.air_lp_s + dt } else { 0.0 };
        if self.air_lp_s > 0.0
            || self.climb_lp_m_s > LEFT_GROUND_CLIMB_M_S
            || self.altitude.altitude_m() - self.home_msl_m > LEFT_GROUND_AGL_M
        {
            self.left_ground = self.airborne();
        }
        if !lifted {
            self.slow_lp.1 = 0.0;
        } else if self.altitude.climb_rate_m_s().abs() < RESEAT_MAX_RATE_M_S
            && thrust_model.is_finite()
            && specific_force_z.is_finite()
        {
            let (lp, s) = &mut self.slow_lp;
            lp[0] += (thrust_model - lp[0]) * alpha;
            lp[1] += (specific_force_z - lp[1]) * alpha;
            *s += dt;
        }
        for (lp, x) in self
            .thrust_force_lp
            .iter_mut()
            .zip([thrust_model, specific_force_z])
        {
            if x.is_finite() {
                *lp += (x - *lp) * alpha;
            }
        }
        let climb = self.altitude.climb_rate_m_s();
        // A runaway climbs: a fast descent slower than it asks (the rotors' inflow and the
        // body's drag brake it) is none. Taken for one, an F450 asked to come down 21 m at
        // 10 m/s that sank at 8 learnt a mass of 0.58 kg for its 0.89 and could not brake: it
        // struck the ground at 2 m/s in `hold` (verify seed 4, flight 1217).
        self.runaway_s = if climb > self.last_climb_setpoint_m_s.max(0.0) + RUNAWAY_MARGIN_M_S {
            self.runaway_s + dt
        } else {
            0.0
        };
        let runaway = self.runaway_s >= RUNAWAY_AFTER_S && climb < RUNAWAY_MAX_RATE_M_S;
        // A runaway in a failsafe's landing on the barometer is learnt from too: the landing's
        // lowest thrust is the mass's, and a mass told far too heavy (an fpv5-6s told 5 kg that
        // carried none, its IMU lost for 1 s in the take-off) held 1.9 times the weight in the
        // IMU failsafe's landing and climbed to 1,159 m, never learning it.
        let flown = (matches!(
            self.mode,
            FlightMode::Takeoff | FlightMode::Hold | FlightMode::Land
        ) && self.failsafe.is_none())
            || (runaway && self.mode == FlightMode::Failsafe && !self.baro.failed());
        let steady = flown
            && self.baro.unchanged_s() < crate::failsafe::BARO_FROZEN_S
            && self.altitude.altitude_m() - self.home_msl_m > HOVER_MIN_AGL_M
            && (climb.abs() < HOVER_MAX_RATE_M_S || runaway)
            && (specific_force_z - G0).abs() < HOVER_MAX_ACCEL_SHARE * G0
            && self.attitude.tilt_cosine() > 0.95
            // A runaway climbs on the loop's lowest thrust, which saturates the mixer there.
            && (runaway || !self.status.has(Status::THRUST_SATURATED));
        if steady {
            // Gusts hold for the vertical scale length (the height, MIL-F-8785C) over the
            // airspeed: a hover drifts with the wind, so about 1 m/s.
            let agl = self.altitude.altitude_m() - self.home_msl_m;
            let correlation = clamp(agl / GUST_AIRSPEED_M_S, 1.0, GUST_CORRELATION_MAX_S);
            let before = self.hover.mass_kg();
            self.hover
                .update(thrust_model, specific_force_z, dt, correlation);
            // A mass re-learnt by more than a fifth at once (a payload dropped, the filter
            // re-opened) leaves the loop's integral holding the old error: a 5-inch that
            // dropped 5 kg of 6.4 in its landing, with its mass learnt again, still carried
            // -8 m/s^2 of it and came down from 5.9 m at 2.9 m/s, touching down at 1.7.
            let after = self.hover.mass_kg();
            if (after - before).abs() > 0.2 * before {
                self.altitude_ctl.seat_integral(0.0);
            }
            self.hover_ceiling
                .update(thrust_model, specific_force_z, dt, correlation);
        }
    }

    /// The fault detectors and the in-flight ceiling refinement.
    fn supervise(&mut self, dt: f32) {
        if !self.airborne() {
            self.baro.grounded();
            self.tipped_s = 0.0;
            self.thrashing_s = 0.0;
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
        let lying = !self.imu_missing
            && self.altitude.climb_rate_m_s().abs() < LYING_MAX_CLIMB_M_S
            && self.last_sensor.is_some_and(|s| {
                let [ax, ay, az] = s.accel_m_s2;
                let norm = sqrt(ax * ax + ay * ay + az * az);
                norm > LYING_FORCE_SHARE * G0 && az < LYING_TILT_COS * norm
            });
        self.tipped_s = if self.attitude.tilt_cosine() < TERMINATE_TILT_COS || lying {
            self.tipped_s + dt
        } else {
            (self.tipped_s - 0.25 * dt).max(0.0)
        };
        let (lo, hi) = self
            .motor
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &m| (lo.min(m), hi.max(m)));
        let thrashing = matches!(self.mode, FlightMode::Land | FlightMode::Failsafe)
            && self.failsafe_hold_s <= 0.0
            && !self.baro.failed()
            && self.altitude.altitude_m() - self.home_msl_m < THRASH_AGL_M
            && hi >= 0.98
            && lo <= IDLE_COMMAND + 0.02;
        self.thrashing_s = if thrashing {
            self.thrashing_s + dt
        } else {
            (self.thrashing_s - 0.25 * dt).max(0.0)
        };
        if (self.tipped_s >= TERMINATE_AFTER_S || self.thrashing_s >= THRASH_AFTER_S)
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
    fn enter_failsafe(&mut self, cause: FailsafeCause) {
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

    fn set_failsafe_status(&mut self) {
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

    /// The descent rate of a landing: half the height a second, never faster than the machine
    /// can brake to the final rate with half its thrust margin (a heavy machine near its ceiling
    /// cannot stop a fast descent), nor than `max_descent_rate`, nor slower than the final rate.
    ///
    /// The law is applied at the height the machine will have reached when the climb-rate loop
    /// has followed (its time constant, `1 / climb_p`, ahead): at the lowest climb gain allowed
    /// (1/s) the loop lagged the law by a second, and the machine touched down at 0.55 m/s.
    /// (Feeding the law's rate of change forward as an acceleration, tried as well, made gusty
    /// landings worse: 90 failing flights of 2,000 against 75 without it.)
    fn descent_rate(&self) -> f32 {
        let (_, climb_p, _) = stable_gains(&self.params);
        // Without the IMU the climb rate is the barometer's, a fraction of a second late:
        // looked further ahead by that.
        let ahead_s = 1.0 / climb_p.max(0.1) + if self.imu_lost { NO_IMU_AHEAD_S } else { 0.0 };
        let sink = self.altitude.climb_rate_m_s().min(0.0);
        // A height that nothing could check is flown as the lowest it may be (an offset of 40 Pa
        // that began as both sensors went, taken back 3.4 m high, came down at the rate for
        // that height and struck at 2.0 m/s).
        let agl = (self.altitude.altitude_m() - self.home_msl_m + sink * ahead_s
            - self.height_unsure_m)
            .max(0.0);
        let mass = self.flying_mass_kg();
        let margin = 4.0 * self.rotor_max_n() / (mass * G0) - 1.0;
        let brake = clamp(0.5 * G0 * margin, 0.3, 5.0);
        let braking = sqrt(TOUCHDOWN_RATE_M_S * TOUCHDOWN_RATE_M_S + 2.0 * brake * agl);
        // Without the IMU (its failsafe) the attitude drifts open loop, and the longer the
        // landing the further: the whole height a second, braking as a landing does. (At half,
        // an F450 with 0.7 kg tipped 0.3 rad in its descent and touched down at 0.86 m/s, now
        // 0.71; at a quarter, 1.2. The campaign with outages drawn, seeds 1 and 2, fails 24
        // and 26 flights so, 22 and 28 at half: no better there, and the presets touch down at
        // 0.11 to 0.14 m/s against 0.13 to 0.21.)
        let share = if self.imu_lost { 1.0 } else { 0.5 };
        let rate = (share * agl)
            .min(braking)
            .min(self.params.max_descent_rate_m_s);
        let floor = if self.height_unsure_m > 0.0 {
            UNSURE_DESCENT_M_S
        } else {
            TOUCHDOWN_RATE_M_S
        };
        rate.max(floor)
    }

    fn control(&mut self, dt: f32) {
        let target = match self.mode {
            FlightMode::Disarmed => {
                self.motor = [0.0; 4];
                return;
            }
            FlightMode::Preflight => {
                self.motor = [IDLE_COMMAND; 4];
                return;
            }
            FlightMode::Takeoff | FlightMode::Hold => VerticalTarget::Altitude(self.setpoint_msl_m),
            FlightMode::Failsafe if self.failsafe_hold_s > 0.0 => {
                VerticalTarget::Altitude(self.setpoint_msl_m)
            }
            FlightMode::Failsafe if self.baro.failed() => {
                VerticalTarget::ClimbRate(-crate::blind::TARGET_RATE_M_S)
            }
            FlightMode::Land | FlightMode::Failsafe => {
                VerticalTarget::ClimbRate(-self.descent_rate())
            }
        };
        let rotor_max = self.rotor_max_n();
        let rotor_min = rotor_max * IDLE_COMMAND * IDLE_COMMAND;
        let p = &self.params;
        let gains = &mut self.altitude_ctl.gains;
        let (altitude_p, climb_p, climb_i) = stable_gains(p);
        gains.altitude_p = altitude_p;
        gains.climb_p = climb_p;
        gains.climb_i = climb_i;
        let mass = self.flying_mass_kg();
        let inflow = self.control_inflow_factor(mass);
        let blind = self.mode == FlightMode::Failsafe
            && self.baro.failed()
            && !matches!(target, VerticalTarget::Altitude(_));
        let tilt = clamp(self.attitude.tilt_cosine(), 0.5, 1.0);
        let landing = !matches!(target, VerticalTarget::Altitude(_));
        // A landing that sinks faster than it asks brakes with up to a g: near the ground there
        // is no room for the manoeuvre limit of a climb (in a downdraft a landing held at 0.6 g
        // of braking touched down at 1.1 m/s with three times its weight in thrust to spare).
        self.altitude_ctl.gains.max_accel_up_m_s2 = if landing {
            LANDING_MAX_ACCEL_UP_M_S2
        } else {
            crate::altitude::AltitudeGains::default().max_accel_up_m_s2
        };
        if landing && !self.was_landing {
            self.reseat_integral(mass);
        }
        self.was_landing = landing;
        // With neither the IMU nor the barometer there is no error to learn: the integral
        // stays what the sensors taught it, as in a silence (`control_sensorless`). Learning on
        // the thrust model's own climb rate, which its integral moves, it wound down while the
        // estimate climbed at 10 m/s, and when the IMU came back the blind descent, trimming that
        // climb, dropped the machine from 3.7 m at 2.1 m/s.
        let frozen =
            (self.imu_missing && self.baro.failed()).then(|| self.altitude_ctl.integral_m_s2());
        let mut out = self.altitude_ctl.update(
            target,
            self.altitude.altitude_m(),
            self.altitude.climb_rate_m_s(),
            self.params.max_climb_rate_m_s,
            self.params.max_descent_rate_m_s,
            mass,
            self.attitude.tilt_cosine(),
            ThrustLimits {
                min_n: 4.0 * rotor_min,
                max_n: 4.0 * rotor_max,
                inflow_factor: inflow,
            },
            dt,
        );
        if let Some(i) = frozen {
            self.altitude_ctl.seat_integral(i);
            out.integral_m_s2 = i;
        }
        if !self.baro.failed() {
            let (samples, since) = &mut self.integral_history;
            *since += dt;
            if *since >= INTEGRAL_SAMPLE_S {
                *since = 0.0;
                *samples = [samples[1], out.integral_m_s2];
            }
        }
        let share = if landing {
            self.land.thrust_share()
        } else {
            1.0
        };
        if blind {
            // No barometer: flown first on the inertial climb rate, then on the thrust that
            // held it (`crate::blind`). The reference bounds that thrust: the hover thrust known
            // from before the fault (the mass estimate's feedforward plus the loop's integral
            // of half a second to a second before, which carries what the estimate has not
            // learnt yet) times the share that carries the weight at the target rate.
            let agl = self.altitude.altitude_m() - self.home_msl_m;
            let g = local_gravity(self.altitude.altitude_m());
            let hover_n = mass * (g + self.integral_history.0[0]);
            let reference_n = hover_n * self.blind_share(mass);
            // The weight the accelerometer last measured, as a silence on the board's clock
            // seats on it (`SILENCE_SEAT_LIMITS`), is what an IMU failsafe's blind descent holds
            // on: the loop's integral sampled before, in a landing at 2 m/s, carried a
            // paper-lab's weight 3 % light, and the held thrust sank at 1.1 m/s, not 0.6.
            // With the IMU lost too, the weight of slow flight (`slow_lp`), or else the
            // reference: in a climb the body's drag counts as weight, and a thrust held too
            // high sinks too slowly for a descent that no sensor can end. But in a fast descent
            // the weight measured in it, against the drag, errs toward a faster descent, which
            // ends on the ground (the weight of slow flight, from the hold before a landing at
            // 2 m/s, sank a paper-lab at 1.1 m/s).
            let weight_n = |[thrust_lp, force_lp]: [f32; 2], lp_s: f32| {
                (lp_s >= AIR_LP_MIN_S && (force_lp - G0).abs() < SILENCE_SEAT_LIMITS.0)
                    .then(|| g * thrust_lp / force_lp)
            };
            let descending = self.climb_lp_m_s < -RESEAT_MAX_RATE_M_S;
            let weight = if self.imu_missing && !descending {
                weight_n(self.slow_lp.0, self.slow_lp.1)
            } else {
                weight_n(self.thrust_force_lp, self.air_lp_s)
            };
            let lost_imu_n = weight.map_or(reference_n, |w| w * self.blind_share(mass));
            let descent = self
                .blind
                .get_or_insert(BlindDescent::new(agl).with_mass(mass));
            if (self.imu_lost || self.climb_unknown) && descent.calibrating() {
                descent.hold_now(lost_imu_n);
            }
            if self.imu_missing {
                descent.unsensed(agl);
            }
            // Without this frame's IMU the filter's climb rate and the specific force are the
            // thrust model's own: no measurement to trim on.
            let climb = if self.imu_missing || self.climb_unknown {
                f32::NAN
            } else {
                self.altitude.climb_rate_m_s()
            };
            let [thrust_lp, force_lp] = self.thrust_force_lp;
            let measured_kg = if force_lp > 0.1 * G0 && !self.imu_missing {
                thrust_lp / force_lp
            } else {
                f32::NAN
            };
            out.thrust_n =
                descent.step(out.thrust_n * tilt, reference_n, climb, measured_kg, dt) / tilt;
        }
        self.last_climb_setpoint_m_s = out.climb_setpoint_m_s;
        if share < 1.0 || blind {
            out.thrust_n = clamp(out.thrust_n * share, 4.0 * rotor_min, 4.0 * rotor_max);
        }
        // What this thrust does to the climb, by the thrust model less the error the integral
        // has learnt: the prediction of a frame without an IMU reading.
        // (Not once the land detector suspects the ground: the model knows no ground, and on
        // its legs at idle it read a fall of nearly 1 g that the barometer's stillness could
        // not outweigh.)
        // With neither sensor the descent holds a thrust on the weight it measured, which may
        // not be the model's mass and integral: the reckoning goes on that weight, as the hold
        // does (on the model's, a payload told half its weight reckoned a climb of 5.1 m/s that
        // the machine, sinking, never flew, and a machine on its legs at the held thrust
        // reckoned a climb of 3 m/s: its descent's height rose with it, its thrust never fell,
        // and it stood armed on the ground until its sensors came back 20 s later).
        let held_weight_n = self
            .blind
            .as_ref()
            .filter(|_| blind && self.imu_missing)
            .and_then(BlindDescent::held_n)
            .map(|h| h / self.blind_share(mass))
            .filter(|w| w.is_finite() && *w > 0.0);
        // Otherwise, once the accelerometer has measured it in the air for a second, the
        // weight measured (the thrust model's thrust over the specific force), which needs no
        // mass told right: a machine told 34 % light lost its IMU 1.7 s after lift-off, before
        // the loop's integral had learnt the error; the model's mass reckoned a climb of
        // 1.9 m/s while it climbed at 1.1, the landing cut the thrust for it, and the machine
        // struck at 2.1 m/s (verify seed 777001, flight 70).
        let measured_weight_n = {
            let [thrust_lp, force_lp] = self.thrust_force_lp;
            (self.air_lp_s >= MEASURED_WEIGHT_AFTER_S
                && (force_lp - G0).abs() < SILENCE_SEAT_LIMITS.0
                && thrust_lp > 0.0)
                .then(|| local_gravity(self.altitude.altitude_m()) * thrust_lp / force_lp)
        };
        // The measured weight is noisy in gusts (their inflow counts as weight): it only bounds
        // the model's, to within `MEASURED_WEIGHT_BAND` (used whole, landings in gusts of 8 to
        // 10 m/s without the IMU touched down at 1.4 to 1.5 m/s). The model's weight is its
        // mass with the loop's integral, and the acceleration is the thrust over that weight:
        // the integral takes up the error of the mass and of the thrust model alike, so their
        // ratio is right for both, where the thrust over the mass told is not (a machine told
        // 0.5 kg heavy, its integral having learnt the weight, lost its IMU climbing at 4 m/s:
        // at idle the mass told reckoned a deceleration of 7 m/s^2 for its 9, the estimate read
        // a descent of 2.9 m/s as it fell at 7.4, and it was disarmed 24 m up).
        let g_here = local_gravity(self.altitude.altitude_m());
        let model_weight_n = mass * (g_here + out.integral_m_s2);
        let weight_n = held_weight_n.or_else(|| match measured_weight_n {
            Some(w) => {
                let (lo, hi) = MEASURED_WEIGHT_BAND;
                Some(clamp(model_weight_n, lo * w, hi * w))
            }
            None => (model_weight_n > 0.0).then_some(model_weight_n),
        });
        self.modelled_accel_m_s2 = if landing && self.land.suspects_ground() {
            0.0
        } else if let Some(w) = weight_n.filter(|w| w.is_finite() && *w > 0.0) {
            g_here * (out.thrust_n * tilt * inflow / w - 1.0)
        } else {
            0.0
        };
        let rates = self
            .last_sensor
            .map(|s| self.attitude.rates(s.gyro_rad_s))
            .unwrap_or([0.0; 3]);
        // The attitude integrals run from the take-off command on, at any height (on the ground
        // the legs hold the machine level, so they have no error to wind up on) and while the
        // mixer saturates (they are bounded): a weak motor needs them most as the machine leaves
        // the ground and when its rotor is at full command; held at zero below 0.3 m, or frozen
        // at saturation, they let it tip over.
        let integrate = self.airborne() && !self.imu_missing;
        // The integrals may command what half a rotor's full thrust on each side of the
        // machine gives it (at least the default bound): a bound in angular acceleration alone
        // was too small for a light, small machine, whose weak motor at 80 % needed 91 rad/s^2.
        let [ixx, iyy, _] = self.params.inertia_kg_m2;
        let authority = self.params.arm_length_m * rotor_max / ixx.max(iyy).max(1e-6);
        self.attitude_ctl.gains.max_integral_rad_s2 = clamp(
            authority,
            AttitudeGains::default().max_integral_rad_s2,
            MAX_INTEGRAL_RAD_S2,
        );
        // As fast as the motors allow: `ATTITUDE_LAG_WN / tau` (the F450's 12 rad/s at its 40 ms),
        // never slower than 12. At 12 rad/s a 5-inch quad (20 ms motors, a tenth of an F450's
        // inertia per unit of thrust) whose motor dropped to 74 % 1 m up rolled 1.3 rad in
        // 0.1 s and touched down at 4.2 m/s.
        self.attitude_ctl.gains.natural_frequency_rad_s = clamp(
            ATTITUDE_LAG_WN / self.params.motor_time_constant_s.max(1e-3),
            AttitudeGains::default().natural_frequency_rad_s,
            ATTITUDE_WN_MAX_RAD_S,
        );
        // Without this frame's gyro the loop holds its trim, as in a silence: on the last
        // frame's rates and a held attitude it flew a constant torque, and a 5-inch with
        // a gyro's bias tilted to 47 degrees in a 1 s glitch of its take-off, touching down
        // at 3.5 m/s.
        // The trim is the integrals low-passed, and none within their noise
        // (`AttitudeController::trim_torques`).
        if integrate {
            self.attitude_ctl.learn_collective(out.thrust_n, dt);
        }
        let torques = if self.imu_missing {
            self.attitude_ctl
                .trim_torques(self.params.inertia_kg_m2, out.thrust_n)
        } else {
            self.attitude_ctl.torques(
                self.attitude.attitude_rad,
                [0.0, 0.0],
                rates,
                self.params.inertia_kg_m2,
                dt,
                integrate,
            )
        };
        let mixer = Mixer {
            arm_length_m: self.params.arm_length_m,
            yaw_arm_m: self.params.yaw_arm_m,
        };
        // Each rotor may be driven to full command even above the voltage at which a healthy
        // motor stops gaining thrust (the collective is limited to that): a weak motor still
        // gains, and the attitude needs it.
        let thrust = self.thrust();
        let command_max = thrust.command_max_n(self.density_kg_m3);
        let mixed = mixer.mix(out.thrust_n, torques, rotor_min, command_max);
        let saturated = mixed.saturated || out.thrust_n >= 4.0 * rotor_max;
        self.status.set(Status::THRUST_SATURATED, saturated);
        // At full thrust the climb measures the mass: the full thrust, less the inflow's loss
        // at the climb rate, is the mass times the specific force (the inflow depends on the
        // mass through the induced velocity: a few fixed-point steps from the estimate).
        let here = self.altitude.altitude_m();
        let climb = self.altitude.climb_rate_m_s();
        let full_n = 4.0 * rotor_max;
        // The collective at full thrust, not the mixer's saturation: a rotor at full command
        // for the attitude in gusts, the others below, held an F450 at 54 m of the 89 m the
        // estimate allowed it.
        // (Not without this frame's IMU: the specific force is then the last one measured, at
        // a take-off's start the legs' 1 g, and a 2 s glitch there held an F450 at 9,000 m
        // to 2.8 m, clamped down to the ground at 4.2 m/s.)
        let short = out.thrust_n >= full_n
            && !self.imu_missing
            && matches!(self.mode, FlightMode::Takeoff | FlightMode::Hold)
            && tilt > 0.95
            && climb > 0.0
            && (self.thrust_force_lp[1] - G0).abs() < FULL_THRUST_STEADY * G0
            && {
                let force = self.thrust_force_lp[1].max(1.0);
                let mut measured_kg = mass;
                for _ in 0..3 {
                    measured_kg = full_n * self.inflow_at(measured_kg, climb) / force;
                }
                full_n < self.params.service_margin * measured_kg * local_gravity(here)
            };
        let (short_s, held) = &mut self.full_thrust;
        *short_s = if short { *short_s + dt } else { 0.0 };
        if *short_s >= FULL_THRUST_S && held.is_none_or(|h| here < h) {
            *held = Some(here);
            self.setpoint_msl_m = self.guarded_setpoint(self.requested_agl_m);
        }
        // Density and battery compensation: the command that gives this thrust now.
        let rho = self.density_kg_m3;
        self.motor = mixed.thrust_n.map(|t| thrust.command_for(t, rho));

        match self.mode {
            FlightMode::Takeoff
                if (self.setpoint_msl_m - self.altitude.altitude_m()).abs() < TAKEOFF_DONE_M =>
            {
                let _ = self.apply(ModeEvent::TakeoffReached);
            }
            FlightMode::Land | FlightMode::Failsafe if landing => {
                let input = LandInput {
                    // Without this frame's IMU the filter's climb rate is the thrust model's;
                    // the barometer's own is the measurement.
                    climb_rate_m_s: if self.imu_missing && !blind {
                        self.baro_rate.rate_m_s()
                    } else if blind && self.climb_unknown {
                        f32::NAN
                    } else {
                        self.altitude.climb_rate_m_s()
                    },
                    agl_m: self.altitude.altitude_m() - self.home_msl_m,
                    accel_up_m_s2: self.accel_up_m_s2,
                    accel_known: !self.imu_missing,
                    blind,
                    at_idle: self.motor.iter().all(|m| *m <= IDLE_COMMAND * 1.01),
                    ground_carries: self.ground_carries(),
                    overdue: blind && self.blind.is_some_and(|d| d.overdue()),
                    dt_s: dt,
                };
                if self.land.update(&input) {
                    self.disarm_landed();
                }
            }
            _ => {}
        }
    }

    /// A landing begins: the altitude loop's integral takes the model error the machine's
    /// weight measures now (thrust by the model over the specific force it gives, against the
    /// mass the loop flies on), when the machine is in steady, slow (drag would count as
    /// weight), level flight (at full thrust too: the thrust the model gives is what the
    /// motors make, pinned or not; a take-off at full thrust with a payload told 27 % light
    /// had landed from 0.23 m at 0.63 m/s).
    /// Until now the proportional term may have carried part of the weight (a take-off whose
    /// integral was still catching up with a payload told 100 % light), and the landing's
    /// climb-rate target takes that term away at once: the machine, 0.17 m up, sank at
    /// 0.59 m/s. (The same as the hover-thrust estimator's measurement, PX4's; here it seats
    /// the integral once, where the estimator learns only above 1 m and slowly.)
    fn reseat_integral(&mut self, mass_kg: f32) {
        self.seat_integral_on_weight_with(mass_kg, (RESEAT_MAX_ACCEL_M_S2, RESEAT_MAX_RATE_M_S));
    }

    /// [`FlightController::reseat_integral`] on the flying mass, within `(accel, rate)` limits.
    fn seat_integral_on_weight(&mut self, limits: (f32, f32)) {
        let mass = self.flying_mass_kg();
        self.seat_integral_on_weight_with(mass, limits);
    }

    fn seat_integral_on_weight_with(&mut self, mass_kg: f32, (accel, rate): (f32, f32)) {
        let [thrust, force] = self.thrust_force_lp;
        // Not on a low-pass that still holds the ground carrying part of the weight (it starts
        // again at lift-off): 0.26 s after lift-off, an F450's take-off measured its weight 25 %
        // light, and the silence that began there was dead-reckoned on it (a climb of 0.4 m/s
        // read while it fell at 0.6; it struck at 1.18 m/s).
        let steady = self.airborne()
            && self.air_lp_s >= AIR_LP_MIN_S
            && (!self.baro.failed() || !self.imu_missing)
            && self.attitude.tilt_cosine() > 0.95
            && (force - G0).abs() < accel
            && self.altitude.climb_rate_m_s().abs() < rate
            && (self.altitude.altitude_m() - self.home_msl_m > 0.05
                || self.climb_lp_m_s > SEAT_LIFTED_CLIMB_M_S
                // A silence's seat: the low-pass began off the legs (`learn_hover`), and
                // without it the silence flies on the mass told (an F450 told 0.5 kg light
                // whose link went 0.15 s after lift-off, 7 mm up, struck at 2.0 m/s).
                || accel >= SILENCE_SEAT_LIMITS.0);
        if !steady || mass_kg <= 0.0 || force <= 0.0 {
            return;
        }
        let g = local_gravity(self.altitude.altitude_m());
        let measured = g * thrust / (force * mass_kg) - g;
        if measured.is_finite() {
            self.altitude_ctl.seat_integral(measured);
        }
    }

    /// A landing is over: motors off, on the ground.
    fn disarm_landed(&mut self) {
        if self.apply(ModeEvent::Landed).is_ok() {
            self.status.set(Status::ON_GROUND, true);
        }
    }

    /// Takes a mode event through the mode table and carries out its actions; a refusal
    /// changes nothing.
    fn apply(&mut self, event: ModeEvent) -> Result<Actions, RejectReason> {
        let t = transition(self.mode, event)?;
        if t.mode != self.mode {
            log_info!("mode {} -> {}", self.mode, t.mode);
        }
        self.mode = t.mode;
        let a = t.actions;
        if a.reset_landing {
            self.land.reset();
        }
        if a.leave_ground {
            self.status.set(Status::ON_GROUND, false);
        }
        if a.motors_off {
            self.motor = [0.0; 4];
        }
        match a.hold {
            Some(true) => self.failsafe_hold_s = self.params.failsafe_hold_s,
            Some(false) => self.failsafe_hold_s = 0.0,
            None => {}
        }
        Ok(a)
    }

    fn actuator_frame(&self, time_us: u64) -> ActuatorFrame {
        telemetry::actuator_frame(
            time_us,
            &Snapshot {
                motor: self.motor,
                mode: self.mode,
                altitude_msl_m: self.altitude.altitude_m(),
                climb_rate_m_s: self.altitude.climb_rate_m_s(),
                ceiling: &self.ceiling.estimate,
                ceiling_sigma_m: self.ceiling.sigma_m,
                status: self.status,
            },
        )
    }

    /// Re-estimates the ceiling from the latest field reading, the battery and the configured
    /// mass.
    fn refresh_ceiling(&mut self) -> CeilingEstimate {
        // On the lower of the filtered and the latest battery reading: a pack sagging now has
        // less thrust than the filter, half a second behind, says.
        let lowest = self.battery.range().map(|(lo, _)| lo);
        let tf = ThrustModel::new(
            self.params.thrust_gain,
            lowest,
            self.params.battery_nominal_v,
        )
        .thrust_factor();
        match self.last_sensor {
            Some(s) if Self::baro_plausible(&s) => {
                let sigma = self.hover_ceiling.relative_uncertainty();
                self.ceiling.preflight(
                    &self.params,
                    s.baro_pressure_pa,
                    s.baro_temperature_k,
                    tf,
                    sigma,
                )
            }
            _ => None,
        }
    }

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
    fn guarded_setpoint(&mut self, altitude_agl_m: f32) -> f32 {
        let wanted = self.home_msl_m + altitude_agl_m;
        let estimated = match (self.ceiling.estimate, self.ceiling.guard_service_msl_m()) {
            (_, Some(service)) => {
                self.no_margin_msl_m = None;
                service - CEILING_GUARD_M
            }
            (None, _) => f32::MAX,
            _ => {
                let here = self.altitude.altitude_m().max(self.home_msl_m);
                *self.no_margin_msl_m.get_or_insert(here)
            }
        };
        let estimated = self.full_thrust.1.map_or(estimated, |h| estimated.min(h));
        // A clamp that begins starts where the machine is (or is asked to be, if lower) and
        // falls from there at the guard's rate: started at the estimate, it dropped the
        // setpoint 7 m in one step each time an estimate that swung let go and caught on again.
        let held = self
            .guard_msl_m
            .unwrap_or_else(|| estimated.max(wanted.min(self.altitude.altitude_m())));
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
        self.guard_msl_m = clamped.then_some(limit);
        // Never into the ground: the margin is largest low down, but a hold is no landing.
        let setpoint = if clamped {
            limit.max(self.home_msl_m + GUARD_FLOOR_AGL_M).min(wanted)
        } else {
            wanted
        };
        // Clamped as the status says only when the setpoint is below the request (a request
        // under the floor was flagged clamped and warned "held below the 2 m asked").
        self.status
            .set(Status::SETPOINT_CLAMPED, clamped && setpoint < wanted);
        setpoint
    }

    /// The reply to a command frame this firmware could not parse: refused as unsupported,
    /// nothing changed.
    pub fn refuse_unsupported(&mut self, seq: u16) -> CommandReply {
        self.counters.commands_rejected = self.counters.commands_rejected.wrapping_add(1);
        CommandReply {
            seq,
            outcome: Outcome::Rejected(RejectReason::Unsupported),
        }
    }

    /// Handles a command; a refused command leaves the state unchanged.
    pub fn on_command(&mut self, c: &CommandFrame) -> CommandReply {
        let outcome = match self.command(&c.command) {
            Ok(()) => {
                self.counters.commands_accepted = self.counters.commands_accepted.wrapping_add(1);
                Outcome::Accepted
            }
            Err(r) => {
                self.counters.commands_rejected = self.counters.commands_rejected.wrapping_add(1);
                log_info!("refused {} (seq {}): {}", c.command, c.seq, r);
                Outcome::Rejected(r)
            }
        };
        CommandReply {
            seq: c.seq,
            outcome,
        }
    }

    fn arm(&mut self) -> Result<(), RejectReason> {
        if self.last_sensor.is_none() || !self.altitude.is_initialised() {
            return Err(RejectReason::SensorsNotReady);
        }
        // The estimate comes first: a refused arming still tells how high it could go.
        let estimate = self.refresh_ceiling();
        // The latest frame must be whole: an arming on a frame whose IMU or battery reading was
        // refused would rest on the one before.
        if self.status.has(Status::SENSOR_REJECTED) {
            return Err(RejectReason::SensorsNotReady);
        }
        // Nor while the altitude filter refuses the barometer (a step it has not yet been
        // restarted on): the ground would be taken from the estimate before the step.
        if self.baro_resync.refused_s > 0.0 {
            return Err(RejectReason::SensorsNotReady);
        }
        let p = self.last_sensor.map_or(f32::NAN, |s| s.baro_pressure_pa);
        let table = self.ceiling.day_table().unwrap_or(&self.baro_table);
        let covers = table.covers(p, ALTIMETER_MARGIN);
        preflight::check(&self.params, self.battery.range(), &estimate, covers)?;
        self.apply(ModeEvent::Arm)?;
        // Fly on true altitude: the barometer read through the day's atmosphere (a
        // standard-day altimeter is 7 % short of the true height on a +20 K day).
        if let (Some(table), Some(s)) = (self.ceiling.day_table(), self.last_sensor) {
            let p = s.baro_pressure_pa;
            let dh = table.altitude_for_pressure(p) - self.baro_table.altitude_for_pressure(p);
            self.baro_table = table.clone();
            self.altitude.shift(dh);
            self.baro_median = Median3::default();
        }
        self.home_msl_m = self.altitude.altitude_m();
        self.altitude_ctl.reset();
        self.integral_history = ([0.0; 2], 0.0);
        self.attitude_ctl.reset();
        self.hover.reset(self.params.total_mass_kg());
        self.hover_ceiling.reset(self.params.total_mass_kg());
        self.failsafe = None;
        self.imu_lost = false;
        self.imu_missing_s = 0.0;
        self.climb_unknown = false;
        self.left_ground = false;
        self.unsensed_s = 0.0;
        self.reckoned_up_to_m = None;
        self.height_unsure_m = 0.0;
        self.baro = BaroHealth::default();
        self.blind = None;
        self.land.reset();
        self.tipped_s = 0.0;
        self.no_margin_msl_m = None;
        self.guard_msl_m = None;
        self.full_thrust = (0.0, None);
        self.status.set(Status::ATTITUDE_LOST, false);
        self.was_landing = false;
        self.battery.restart_timer();
        self.set_failsafe_status();
        Ok(())
    }

    fn command(&mut self, command: &Command) -> Result<(), RejectReason> {
        use FlightMode as M;
        match (*command, self.mode) {
            (Command::SetParam { param, .. }, mode)
                if mode != M::Disarmed && !Params::settable_in_flight(param) =>
            {
                // The vehicle model and the altimeter datum are set before arming: in the air
                // they would change the thrust or the altitude the loop sees in one step.
                Err(RejectReason::NotOnGround)
            }
            (Command::SetParam { param, value }, _) => {
                self.params.set(param, value)?;
                match param {
                    ParamId::QnhPa => {
                        let table = AtmosphereTable::new(Conditions {
                            qnh_pa: f64::from(self.params.qnh_pa),
                            isa_dev_k: 0.0,
                        });
                        // The filter follows the new datum at once (on the old one it refused
                        // the barometer as an outlier, and a take-off soon after was a
                        // barometer failsafe at 4 cm).
                        if let Some(s) = self.last_sensor.filter(Self::baro_plausible) {
                            let p = s.baro_pressure_pa;
                            let dh = table.altitude_for_pressure(p)
                                - self.baro_table.altitude_for_pressure(p);
                            self.altitude.shift(dh);
                        }
                        self.baro_table = table;
                        // Its samples were read on the old datum.
                        self.baro_median = Median3::default();
                    }
                    // A new mass is news the hover estimator must start from.
                    ParamId::MassKg | ParamId::PayloadKg => {
                        self.hover.reset(self.params.total_mass_kg());
                        self.hover_ceiling.reset(self.params.total_mass_kg());
                    }
                    _ => {}
                }
                if matches!(self.mode, M::Disarmed | M::Preflight) {
                    self.refresh_ceiling();
                }
                Ok(())
            }
            (Command::Arm | Command::TakeOff { .. }, _) if self.sensorless => {
                // On the board's clock in a link silence: no sensor frame to fly on.
                Err(RejectReason::SensorsNotReady)
            }
            (Command::Arm, _) => {
                // The mode table says whether arming is possible now; the preflight checks
                // then say whether it is safe.
                transition(self.mode, ModeEvent::Arm)?;
                self.arm()
            }
            (Command::TakeOff { altitude_agl_m }, _) => {
                transition(self.mode, ModeEvent::TakeOff)?;
                if !(0.5..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
                    return Err(RejectReason::OutOfRange);
                }
                // As arming: not on a frame whose readings were refused (armed, then its IMU
                // glitching on the legs, a take-off was accepted and flown open loop).
                if self.status.has(Status::SENSOR_REJECTED) || self.imu_missing {
                    return Err(RejectReason::SensorsNotReady);
                }
                self.apply(ModeEvent::TakeOff)?;
                self.requested_agl_m = altitude_agl_m;
                self.setpoint_msl_m = self.guarded_setpoint(altitude_agl_m);
                self.refine_s = 0.0;
                Ok(())
            }
            (Command::SetAltitude { altitude_agl_m }, _) => {
                transition(self.mode, ModeEvent::SetAltitude)?;
                if !(0.0..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
                    return Err(RejectReason::OutOfRange);
                }
                self.apply(ModeEvent::SetAltitude)?;
                self.requested_agl_m = altitude_agl_m;
                self.setpoint_msl_m = self.guarded_setpoint(altitude_agl_m);
                Ok(())
            }
            (Command::Land, _) => self.apply(ModeEvent::Land).map(|_| ()),
            (Command::Disarm, _) => self.apply(ModeEvent::Disarm).map(|_| ()),
            (Command::Clock { .. }, mode) if mode != M::Disarmed => Err(RejectReason::NotDisarmed),
            (Command::Clock { loop_hz }, _) => {
                let (lo, hi) = LOOP_HZ_RANGE;
                if loop_hz != 0 && !(lo..=hi).contains(&loop_hz) {
                    return Err(RejectReason::OutOfRange);
                }
                if loop_hz != self.loop_hz {
                    // The other trigger stamps the frames on another clock (the board's or
                    // the host's): start judging them afresh.
                    self.clock = FrameClock::default();
                    self.loop_hz = loop_hz;
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at_rest(t_us: u64) -> HostMessage {
        HostMessage::Sensor(SensorFrame {
            time_us: t_us,
            baro_pressure_pa: 101_325.0,
            baro_temperature_k: 288.15,
            accel_m_s2: [0.0, 0.0, G0],
            gyro_rad_s: [0.0; 3],
            battery_v: 5.0,
        })
    }

    fn cmd(fc: &mut FlightController, c: Command) -> Outcome {
        fc.on_command(&CommandFrame { seq: 1, command: c }).outcome
    }

    #[test]
    fn arming_needs_sensors_and_modes_refuse_nonsense() {
        let mut fc = FlightController::default();
        assert_eq!(
            cmd(&mut fc, Command::Arm),
            Outcome::Rejected(RejectReason::SensorsNotReady)
        );
        assert_eq!(
            cmd(&mut fc, Command::Land),
            Outcome::Rejected(RejectReason::NotFlying)
        );
        assert_eq!(
            cmd(
                &mut fc,
                Command::TakeOff {
                    altitude_agl_m: 5.0
                }
            ),
            Outcome::Rejected(RejectReason::NotArmed)
        );
        fc.handle(&at_rest(0));
        fc.handle(&at_rest(1000));
        assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
        assert_eq!(fc.mode(), FlightMode::Preflight);
        assert_eq!(
            cmd(&mut fc, Command::Arm),
            Outcome::Rejected(RejectReason::NotDisarmed)
        );
        assert_eq!(
            cmd(
                &mut fc,
                Command::TakeOff {
                    altitude_agl_m: f32::NAN
                }
            ),
            Outcome::Rejected(RejectReason::OutOfRange)
        );
        assert_eq!(fc.mode(), FlightMode::Preflight);
        assert_eq!(
            cmd(
                &mut fc,
                Command::TakeOff {
                    altitude_agl_m: 5.0
                }
            ),
            Outcome::Accepted
        );
        assert_eq!(
            cmd(&mut fc, Command::Disarm),
            Outcome::Rejected(RejectReason::NotOnGround)
        );
        assert_eq!(fc.mode(), FlightMode::Takeoff);
    }

    #[test]
    fn a_resent_sensor_frame_gets_the_same_answer_and_changes_nothing() {
        let mut once = FlightController::default();
        let mut twice = FlightController::default();
        let frame = |k: u64| {
            let mut m = at_rest(k * 4_000);
            if let HostMessage::Sensor(s) = &mut m {
                // A climb and some vibration, so that every step changes the state.
                s.baro_pressure_pa -= 0.5 * k.saturating_sub(300) as f32;
                s.accel_m_s2[2] += 0.2 * ((k % 7) as f32 - 3.0);
            }
            m
        };
        for k in 0..800u64 {
            if k == 250 {
                for fc in [&mut once, &mut twice] {
                    assert_eq!(cmd(fc, Command::Arm), Outcome::Accepted);
                    let takeoff = Command::TakeOff {
                        altitude_agl_m: 5.0,
                    };
                    assert_eq!(cmd(fc, takeoff), Outcome::Accepted);
                }
            }
            let a = once.handle(&frame(k));
            let b = twice.handle(&frame(k));
            let again = twice.handle(&frame(k));
            assert_eq!(a, b, "step {k}");
            assert_eq!(b, again, "step {k}: the resend's answer");
        }
        // Still flying (the synthetic climb has no acceleration behind it: with the bias known
        // from the ground the filter may refuse it as a barometer fault, which is a failsafe).
        assert!(matches!(
            once.mode(),
            FlightMode::Takeoff | FlightMode::Hold | FlightMode::Failsafe
        ));
    }

    /// Arming rests on the latest frame: one whose IMU or battery reading was refused, or a
    /// battery that jumped out of range a moment ago (the filter still lagging), refuses it.
    /// Before, both armed (found by a client written from the wire document).
    #[test]
    fn arming_is_refused_on_a_bad_last_frame_or_a_battery_that_just_jumped() {
        let settle = |fc: &mut FlightController| {
            for k in 0..500 {
                fc.handle(&at_rest(k * 4_000));
            }
        };
        let mut fc = FlightController::default();
        settle(&mut fc);
        let mut bad = match at_rest(2_000_000) {
            HostMessage::Sensor(s) => s,
            _ => unreachable!(),
        };
        bad.accel_m_s2 = [f32::NAN; 3];
        fc.handle(&HostMessage::Sensor(bad));
        assert_eq!(
            cmd(&mut fc, Command::Arm),
            Outcome::Rejected(RejectReason::SensorsNotReady)
        );
        let mut fc = FlightController::default();
        settle(&mut fc);
        let mut high = bad;
        high.accel_m_s2 = [0.0, 0.0, G0];
        high.battery_v = 6.5; // paper-lab's nominal is 5 V: 1.3 times
        fc.handle(&HostMessage::Sensor(high));
        assert!(fc.battery_v().is_some_and(|v| v < 6.0), "the filter lags");
        assert_eq!(
            cmd(&mut fc, Command::Arm),
            Outcome::Rejected(RejectReason::BatteryHigh)
        );
    }

    /// Armed, then a frame whose IMU is refused: the take-off is refused too, and accepted
    /// once the frames are whole again.
    #[test]
    fn a_take_off_is_refused_on_a_bad_last_frame() {
        let mut fc = FlightController::default();
        for k in 0..500 {
            fc.handle(&at_rest(k * 4_000));
        }
        assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
        let mut bad = match at_rest(2_000_000) {
            HostMessage::Sensor(s) => s,
            _ => unreachable!(),
        };
        bad.gyro_rad_s = [f32::INFINITY; 3];
        fc.handle(&HostMessage::Sensor(bad));
        let takeoff = Command::TakeOff {
            altitude_agl_m: 5.0,
        };
        assert_eq!(
            cmd(&mut fc, takeoff),
            Outcome::Rejected(RejectReason::SensorsNotReady)
        );
        assert_eq!(fc.mode(), FlightMode::Preflight);
        fc.handle(&at_rest(2_004_000));
        assert_eq!(cmd(&mut fc, takeoff), Outcome::Accepted);
    }

    #[test]
    fn arming_is_refused_when_it_cannot_lift() {
        let mut fc = FlightController::default();
        fc.handle(&at_rest(0));
        assert_eq!(
            cmd(
                &mut fc,
                Command::SetParam {
                    param: ParamId::PayloadKg,
                    value: 50.0
                }
            ),
            Outcome::Accepted
        );
        assert_eq!(
            cmd(&mut fc, Command::Arm),
            Outcome::Rejected(RejectReason::CannotLift)
        );
        assert_eq!(fc.mode(), FlightMode::Disarmed);
        match fc.handle(&at_rest(1000)) {
            FirmwareMessage::Actuator(a) => {
                assert!(a.status.has(Status::CANNOT_LIFT));
                assert_eq!(a.motor, [0.0; 4]);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn implausible_sensor_frames_are_flagged_and_outputs_stay_bounded() {
        let mut fc = FlightController::default();
        fc.handle(&at_rest(0));
        let bad = HostMessage::Sensor(SensorFrame {
            time_us: 1000,
            baro_pressure_pa: f32::NAN,
            baro_temperature_k: f32::INFINITY,
            accel_m_s2: [f32::NAN; 3],
            gyro_rad_s: [f32::NEG_INFINITY; 3],
            battery_v: -1.0,
        });
        match fc.handle(&bad) {
            FirmwareMessage::Actuator(a) => {
                assert!(a.status.has(Status::SENSOR_REJECTED));
                assert!(a.motor.iter().all(|m| (0.0..=1.0).contains(m)));
                assert!(a.altitude_msl_m.is_finite());
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(fc.counters.sensor_rejected, 1);
    }

    #[test]
    fn ceiling_guard_clamps_the_setpoint() {
        let mut fc =
            FlightController::new(Params::for_airframe(&aloft_shared::airframe::PAPER_LAB));
        fc.params.payload_kg = 1.0;
        fc.handle(&at_rest(0));
        assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
        assert_eq!(
            cmd(
                &mut fc,
                Command::TakeOff {
                    altitude_agl_m: 15_000.0
                }
            ),
            Outcome::Accepted
        );
        match fc.handle(&at_rest(1000)) {
            FirmwareMessage::Actuator(a) => {
                assert!(a.status.has(Status::SETPOINT_CLAMPED));
                assert!(a.status.has(Status::CEILING_VALID));
                assert!(fc.setpoint_msl_m < a.ceiling_msl_m);
            }
            other => panic!("{other:?}"),
        }
    }

    /// The board's gravity agrees with the shared `f64` law over the altitudes it knows, and
    /// stays finite on any input.
    #[test]
    fn local_gravity_is_the_shared_law_in_f32() {
        for h in (-1_000..=25_000).step_by(250) {
            let want = aloft_shared::gravity_m_s2(f64::from(h)) as f32;
            let got = super::local_gravity(h as f32);
            assert!((got - want).abs() < 2e-6 * want, "{h} m: {got} for {want}");
        }
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1e30, 1e30] {
            assert!(super::local_gravity(x).is_finite());
        }
    }
}

#[cfg(test)]
mod size {
    #[test]
    fn controller_state_fits_the_ram_budget() {
        let n = core::mem::size_of::<super::FlightController>();
        extern crate std;
        std::eprintln!("FlightController: {n} bytes");
        assert!(n < 16 * 1024, "{n} bytes");
    }
}
