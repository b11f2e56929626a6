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

use crate::math::Bounds;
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
use crate::failsafe::{
    BaroHealth, BaroReturn, BatteryMonitor, FilterNow, ReckonFit, ReckonLine, VerticalAccel,
};
pub use crate::failsafe::{FailsafeCause, BARO_FAULT_S, BATTERY_LOW_S};
use crate::hover::{HoverThrustEstimator, HoverTuning};
use crate::land::{LandDetector, LandInput};
use crate::math::{clamp, sqrt, Median3};
use crate::mixer::Mixer;
use crate::modes::{flying, transition, Actions, ModeEvent};
use crate::params::{landing_gains, landing_gains_without_imu, stable_gains, Params};
use crate::preflight;
pub use crate::telemetry::Counters;
use crate::telemetry::{self, Snapshot};
pub use crate::thrust::BATTERY_MAX_SHARE;
use crate::thrust::{MotorLag, ThrustModel};

mod commands;
mod control;
mod estimate;
mod guard;
mod supervise;
mod weight;
use estimate::*;
use guard::CeilingGuard;
use supervise::TerminationWatch;
use weight::WeightMeter;

/// Motor command while armed on the ground.
pub const IDLE_COMMAND: f32 = 0.08;

/// Longest step the controller integrates over, s (a longer gap is taken as this).
pub const MAX_STEP_S: f32 = 0.02;

/// How fast a machine may have moved through a glitch or a gap in the barometer's samples,
/// m/s: the first sample after one that lies further from the last before it than this and
/// [`BARO_MAX_STEP_M`] allow has jumped. (Judged only against its neighbour, an offset of
/// -235 Pa that began inside a 0.1 s glitch of both sensors was refused by the filter's gate
/// as smooth motion, the filter was restarted on it 20 m high, and the hold flew the machine
/// into the ground at 2.0 m/s: verify seed 4, flight 1267.)
const BARO_GAP_RATE_M_S: f32 = 20.0;
/// The error of the thrust model's acceleration a gap in the sensor frames is judged with,
/// m/s^2 (three tenths of the weight): a barometer sample after it further above where the
/// machine can be than this and a step allow makes its height unsure
/// (`FlightController::gap_jump_m`).
const GAP_ACCEL_ERROR_M_S2: f32 = 3.0;
/// How far from the ground, m, a reckoning and the barometer back after a silence take the
/// machine to have come down in it (see `FlightController::on_sensor`).
const RETURN_GROUND_M: f32 = 1.0;

/// A gap between sensor frames longer than this, s, restarts the altitude filter on the
/// barometer (one longer than `link_timeout_s` is a link loss).
const PREDICTION_GAP_S: f32 = 5.0 * MAX_STEP_S;

/// Margin kept below the service ceiling by the ceiling guard, m.
pub const CEILING_GUARD_M: f32 = 10.0;

/// Highest altitude a take-off or setpoint may ask for, m above the take-off point.
pub const MAX_SETPOINT_AGL_M: f32 = 20_000.0;

/// Lowest altitude a take-off or setpoint may ask for, m above the take-off point: below it a
/// hold would stand on the legs (the ground is `Land`'s).
pub const MIN_SETPOINT_AGL_M: f32 = 0.5;

/// The share of the hover thrust that carries the weight in a descent at the blind descent's
/// rate, when the inflow model is off (no disk area): the reference of a blind descent's thrust.
pub const BLIND_DESCENT_SHARE: f32 = 0.95;

/// Time constant of the thrust and specific-force averages a landing's start is judged on, s.
const RESEAT_TAU_S: f32 = 0.25;

/// Fastest climb or descent at which a landing's start may seat the integral, m/s (faster, the
/// inflow model's error would count as weight; that take-off climbed at 1.07 m/s).
const RESEAT_MAX_RATE_M_S: f32 = 1.5;

/// The limits of vertical acceleration (m/s^2) and climb rate (m/s) within which a silence
/// flown on the board's clock seats the integral on the weight first: wider than a landing's,
/// since without it the loop has nothing better.
const SILENCE_SEAT_LIMITS: (f32, f32) = (3.0, 4.0);

/// Least time in the air, the ground carrying none of the weight, before the weight measured
/// over [`RESEAT_TAU_S`] may seat the integral, s.
const AIR_LP_MIN_S: f32 = 0.1;

/// Interval of the in-flight ceiling refinement, s.
const REFINE_EVERY_S: f32 = 0.1;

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
    /// The barometer's return judged after a stretch with neither sensor, once the first
    /// readings after it are past (`FlightController::readmit_baro_afresh`).
    late_return: BaroReturn,
    clock: FrameClock,
    home_msl_m: f32,
    requested_agl_m: f32,
    setpoint_msl_m: f32,
    density_kg_m3: f32,
    last_sensor: Option<SensorFrame>,
    battery: BatteryMonitor,
    refine_s: f32,
    /// Flight termination's timers ([`TerminationWatch`]).
    termination: TerminationWatch,
    /// How long the machine has climbed faster than asked by [`RUNAWAY_MARGIN_M_S`], s.
    runaway_s: f32,
    /// How long the loop's integral has carried a weight the machine no longer has while it
    /// climbs faster than asked ([`DROP_EXCESS_SHARE`]), s.
    drop_s: f32,
    /// The time of a blind descent flown through a silence on the board's clock, s: the next
    /// one, on sensor frames again, counts from its start.
    blind_carried_s: f32,
    /// The ceiling guard ([`CeilingGuard`]).
    guard: CeilingGuard,
    /// What the machine's weight measures as: its thrust by the model over the specific force.
    weight: WeightMeter,
    /// The filter's refusals of the barometer (see `estimate`).
    baro_resync: BaroResync,
    /// The last barometric altitudes, for their median ([`Median3`]).
    baro_median: Median3,
    /// The climb-rate setpoint of the last control step, m/s.
    last_climb_setpoint_m_s: f32,
    /// The vertical acceleration the last control step's thrust gives, m/s^2.
    modelled_accel_m_s2: f32,
    /// The last control step's vertical thrust before the inflow and the weight it was
    /// modelled against, N: what a lockstep gap held (`reckon_held_gap`).
    held_lift_n: Option<(f32, f32)>,
    /// This frame's IMU reading was not plausible: the attitude loop holds its trim.
    imu_missing: bool,
    /// Time in flight every frame's IMU reading has been implausible, s
    /// ([`crate::failsafe::IMU_LOST_S`]).
    imu_missing_s: f32,
    /// The IMU failsafe began in this flight (status bit 13): the IMU stayed away for
    /// [`crate::failsafe::IMU_LOST_S`].
    imu_lost: bool,
    /// The accelerometer's bias and its standard deviation (m/s^2) while the altitude filter's
    /// bias state holds the thrust model's error instead (an IMU outage, `estimate_without_imu`).
    accel_bias_kept: Option<(f32, f32)>,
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
    /// The barometer's departure from the filter since the IMU came back from that stretch,
    /// fitted as a line; the stretch's length, s; and the filter's height above home at the
    /// IMU's return, m (`FlightController::readmit_baro_afresh`).
    reckon_fit: ReckonFit,
    /// Whether that stretch lasted `UNSENSED_VOID_S` or more (the first near reading is then
    /// taken back).
    reckoned_long: bool,
    reckoned_stretch_s: f32,
    reckoned_from_agl_m: f32,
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
            late_return: BaroReturn::default(),
            clock: FrameClock::default(),
            home_msl_m: 0.0,
            requested_agl_m: 0.0,
            setpoint_msl_m: 0.0,
            density_kg_m3: aloft_shared::atmosphere::RHO0_KG_M3 as f32,
            last_sensor: None,
            battery: BatteryMonitor::default(),
            refine_s: 0.0,
            termination: TerminationWatch::default(),
            runaway_s: 0.0,
            drop_s: 0.0,
            blind_carried_s: 0.0,
            guard: CeilingGuard::default(),
            weight: WeightMeter::default(),
            last_climb_setpoint_m_s: 0.0,
            modelled_accel_m_s2: 0.0,
            held_lift_n: None,
            imu_missing: false,
            imu_missing_s: 0.0,
            imu_lost: false,
            accel_bias_kept: None,
            baro_rate: crate::land::BaroRate::default(),
            climb_unknown: false,
            unsensed_s: 0.0,
            imu_gone_at: [0.0; 2],
            reckoned_up_to_m: None,
            reckoned_near_m: 0.0,
            reckon_fit: ReckonFit::default(),
            reckoned_long: false,
            reckoned_stretch_s: 0.0,
            reckoned_from_agl_m: 0.0,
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
            self.battery.thrust_voltage(),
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

    /// A mass learnt in flight, within 0.3 to 3 times the configured one, and down to 0.8 of
    /// the empty machine's when its payload is most of it (a 5-inch that dropped 3 kg of its
    /// 3.5 kg was held at 1.06 kg, twice its mass, and climbed away on the loop's lowest
    /// thrust: an outside tester).
    fn clamped_mass_kg(&self, mass_kg: f32) -> f32 {
        let total = self.params.total_mass_kg();
        clamp(
            mass_kg,
            (0.3 * total).at_most(0.8 * self.params.mass_kg),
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

    /// Carries the altitude filter through a lockstep gap whose end brings no barometer: the
    /// motors held the last command all through it, and the thrust model says where that took
    /// the machine (the inflow's share at each climb rate, steps of at most a 64th of the gap,
    /// no lower than the ground). Carried on from before the gap, an F450 whose link went in
    /// its take-off and whose sensors went inside the gap was reckoned on the ground while
    /// the held take-off thrust had climbed it 10 m at 4 m/s, and the descent flown from
    /// there struck at 7.8 m/s (verify seed 1224001, flight 272).
    fn reckon_held_gap(&mut self, gap_s: f32) {
        if let Some((h, v)) = self.held_gap_reckoning(gap_s) {
            self.altitude.set_state(h, v, self.altitude.bias_m_s2());
        }
    }

    /// Where the motors' command held through a lockstep gap of `gap_s` took the machine by
    /// the thrust model (`reckon_held_gap`): altitude, m, and climb rate, m/s.
    fn held_gap_reckoning(&self, gap_s: f32) -> Option<(f32, f32)> {
        let (lift_n, weight_n) = self.held_lift_n?;
        // (The weight was stored finite and positive.)
        if !gap_s.is_finite() || !self.altitude.is_initialised() {
            return None;
        }
        let mass = self.flying_mass_kg();
        let n = clamp(libm::ceilf(gap_s / 0.02), 1.0, 64.0);
        let dt = gap_s / n;
        let (mut h, mut v) = (self.altitude.altitude_m(), self.altitude.climb_rate_m_s());
        for _ in 0..n as u32 {
            let g = local_gravity(h);
            let a = clamp(
                g * (lift_n * self.inflow_at(mass, v) / weight_n - 1.0),
                -2.0 * G0,
                2.0 * G0,
            );
            let v_next = v + a * dt;
            h += 0.5 * (v + v_next) * dt;
            v = v_next;
            if h <= self.home_msl_m {
                (h, v) = (self.home_msl_m, 0.0);
            }
        }
        Some((h, v))
    }

    /// How far above where the machine can be the first barometer sample after a gap in the
    /// sensor frames of `gap_s` reads, m, beyond what the gap explains
    /// ([`GAP_ACCEL_ERROR_M_S2`]): above where the motors' held command took it in lockstep,
    /// or the dead-reckoned estimate on the board's clock, and above where it was before at
    /// the climb rate it had (a host clock that jumped forward leaves a gap in which nothing
    /// moved). Zero when it does not. Such a reading may be an offset that began in the gap,
    /// or a climb the reckoning did not know (a payload dropped in it): the barometer alone
    /// cannot tell them apart.
    fn gap_jump_m(&self, s: &SensorFrame, gap_s: f32, dead_reckoned: bool) -> f32 {
        if !self.airborne() || !gap_s.is_finite() || !Self::baro_plausible(s) {
            return 0.0;
        }
        let predicted_m = if dead_reckoned {
            self.altitude
                .is_initialised()
                .then(|| self.altitude.altitude_m())
        } else {
            self.held_gap_reckoning(gap_s).map(|(h, _)| h)
        };
        let Some(predicted_m) = predicted_m else {
            return 0.0;
        };
        let reading_m =
            self.baro_table.altitude_for_pressure(s.baro_pressure_pa) - self.baro_resync.offset_m;
        let near_m = BARO_MAX_STEP_M + crate::flight::estimate::RECKONED_NEAR_M;
        let tolerance_m = near_m + 0.5 * GAP_ACCEL_ERROR_M_S2 * gap_s * gap_s;
        let before_m = self.altitude.altitude_m();
        let still_m = near_m + self.altitude.climb_rate_m_s().abs() * gap_s;
        let jump_m = reading_m - predicted_m;
        if jump_m > tolerance_m && reading_m - before_m > still_m {
            jump_m
        } else {
            0.0
        }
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
            // Its time goes on (the next blind descent, if the sensors still say nothing,
            // counts from this one's start: begun afresh, a machine that lost both sensors as
            // it touched down and then the link for 3.6 s on the board's clock stood armed on
            // its legs past I3's limit; verify seed 6, flight 39).
            self.blind_carried_s = self.blind.map_or(0.0, |d| d.time_s());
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
        // A reading after a gap higher than where the machine can be, beyond what the gap
        // explains, is flown as unsure by that much (the landing comes down as from that much
        // lower, at `UNSURE_DESCENT_M_S` at least): restarted on an offset of -274 Pa that
        // began in a 2.4 s link loss, a paper-lab 0.13 m up took itself for 37 m up, and the
        // landing's rate for that height struck at 1.2 m/s (verify seed 5, flight 1753). The
        // filter still starts again on it: refused as an offset, the same jump from a payload
        // dropped in the gap failed a right barometer, and the blind descent of the light
        // machine climbed to 82 m (an outside tester).
        let jump_m = if gap_s > PREDICTION_GAP_S && !self.baro.failed() {
            self.gap_jump_m(s, gap_s, dead_reckoned)
        } else {
            0.0
        };
        if jump_m > 0.0 {
            self.height_unsure_m = self.height_unsure_m.at_least(jump_m);
            log_warn!("barometer far above the reckoning after a gap: its height flown as unsure");
        }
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
            if let Some(descent) = self.blind.as_mut() {
                descent.carry(gap_s - dt);
            }
            if self.airborne() && !dead_reckoned && !Self::baro_plausible(s) {
                self.reckon_held_gap(gap_s);
            }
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
                // But a reckoning a metre and more below the ground, with the barometer back
                // at the ground's height, is a machine that came down in the silence and sits
                // there: the climb rate it reckoned is no longer flown (seeded with it, the
                // loop took a machine on its legs for one sinking at 1.05 m/s, raised the
                // thrust and lifted it off again: an outside tester's 37 s link loss).
                let on_ground = dead_reckoned
                    && self.altitude.altitude_m() <= self.home_msl_m - RETURN_GROUND_M
                    && Self::baro_plausible(s)
                    && (self.baro_table.altitude_for_pressure(s.baro_pressure_pa)
                        - self.baro_resync.offset_m
                        - self.home_msl_m)
                        .abs()
                        <= RETURN_GROUND_M;
                let climb = if on_ground {
                    0.0
                } else {
                    self.altitude.climb_rate_m_s()
                };
                self.altitude.restart_with_climb(climb);
            } else if restartable {
                // In lockstep the motors held their command through the gap: the climb rate
                // from before it is the better guess, known to 2 m/s as rest would be (from
                // rest, a climb at 3.9 m/s read 1.0 when the barometer froze 80 ms after the
                // gap, and the blind descent on it climbed 18 m past the highest asked: verify
                // seed 5, flight 1489).
                self.altitude
                    .restart_with_guess(self.altitude.climb_rate_m_s());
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
                .restart_with_guess(self.altitude.climb_rate_m_s());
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
            self.readmit_baro_afresh(s.baro_pressure_pa, dt);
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
        if self.airborne() {
            // Time the gyro did not see, bridged when it is back: a lockstep gap (the motors
            // held their command, and so their torque) and a frame without the IMU (the loop
            // holds its trim, open loop).
            if !dead_reckoned && gap_s > PREDICTION_GAP_S {
                self.attitude
                    .unseen_gap(gap_s - dt, self.attitude_ctl.steering_rad_s2());
            }
            if !imu_ok {
                self.attitude.unseen_frame(dt);
            }
        } else {
            self.attitude.forget_rates();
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
}

#[cfg(test)]
mod tests;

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
