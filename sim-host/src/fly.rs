//! A flight: upload the vehicle to the controller, arm, take off to a target, hold, land, in
//! lockstep over any link, and the figures that judge it.

use std::io::Write;
use std::time::Instant;

use aloft_firmware::params::Params;
use aloft_shared::dynamics::StepReport;
use aloft_shared::protocol::{
    ActuatorFrame, Command, CommandFrame, FirmwareMessage, FlightMode, HostMessage, Outcome,
    ParamId, SensorFrame, Status,
};

use crate::commands::TimedCommand;
use crate::error::{Error, Result};
use crate::link::Link;
use crate::plot::{Chart, Series};
use crate::sim::Sim;

/// What to fly.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightPlan {
    /// Target altitude above the field, m.
    pub target_alt_agl_m: f64,
    /// Time from the take-off command to the land command, s.
    pub hold_s: f64,
    /// Time on the ground before arming, for the estimator to settle, s.
    pub warmup_s: f64,
    /// Longest time allowed for the landing, s.
    pub landing_timeout_s: f64,
    /// Half-width of the band that counts as settled, m.
    pub settle_band_m: f64,
    /// The payload the firmware is told, kg, when it is not the one on board (a wrong
    /// configuration the hover-thrust estimator must find out); `None`: the true payload.
    pub told_payload_kg: Option<f64>,
    /// Parameters set after the vehicle's (gains, limits, margins), in order.
    pub params: Vec<(ParamId, f32)>,
    /// Commands sent at given times besides the plan's own (sorted by time on use).
    pub commands: Vec<TimedCommand>,
    /// The firmware's loop: 0 in lockstep, otherwise on the board's own clock at this rate, Hz
    /// (`Command::Clock`, sent first). In-process the board's loop ticks once a host step, so
    /// the loop rate is the frame rate, and in a link silence the firmware acts.
    pub loop_hz: u16,
}

impl FlightPlan {
    /// Take off to `target_alt_agl_m`, hold for `hold_s`, land.
    pub fn new(target_alt_agl_m: f64, hold_s: f64) -> Self {
        Self {
            target_alt_agl_m,
            hold_s,
            warmup_s: 1.0,
            landing_timeout_s: 120.0,
            settle_band_m: 0.1,
            told_payload_kg: None,
            params: Vec::new(),
            commands: Vec::new(),
            loop_hz: 0,
        }
    }

    /// When the take-off is commanded, s from the start of the run (half a second after the
    /// arming, which ends the warm-up).
    pub fn takeoff_at_s(&self) -> f64 {
        self.warmup_s + 0.5
    }
}

/// The figures of a flight (the JSON keys of `sim-host fly --format json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FlightReport {
    /// Highest true altitude above mean sea level, m.
    pub max_altitude_m: f64,
    /// True altitude at the end, m above mean sea level.
    pub final_altitude_m: f64,
    /// Highest altitude above the target, m (0 if it never went above).
    pub overshoot_m: f64,
    /// From the take-off command until it stays within the settle band of the target, s.
    pub settling_time_s: Option<f64>,
    /// RMS of the altitude error from settling to the land command, m.
    pub rms_hold_error_m: Option<f64>,
    /// On the ground and disarmed at the end.
    pub landed: bool,
    /// Vertical speed of the hardest touchdown after take-off, m/s (a gust can bounce it).
    pub touchdown_speed_m_s: Option<f64>,
    /// The controller's last ceiling estimate, m above mean sea level.
    pub ceiling_estimate_msl_m: Option<f64>,
    /// Frames sent to the firmware.
    pub frames_sent: u64,
    /// Frames received from it.
    pub frames_received: u64,
    /// Frames that failed to decode plus commands the firmware refused.
    pub frames_rejected: u64,
    /// Simulation steps.
    pub sim_steps: u64,
    /// Wall-clock time of the flight, s.
    pub wall_time_s: f64,
    /// The actuator frames' bit-exact digest (equal digests mean identical frames).
    pub frame_digest: String,
    /// The failsafes the firmware reported during the flight (`link_lost`, `baro_fault`,
    /// `battery_critical`).
    pub failsafes: Vec<&'static str>,
    /// The firmware's mode at the end.
    pub final_mode: &'static str,
    /// Sensor frames sent again for want of an answer (a lossy serial line); in real time
    /// (`--realtime`), sensor frames the board never stepped on.
    pub frames_lost: u64,
    /// Answers discarded because they came after their frame had been sent again.
    pub frames_late: u64,
    /// The ceiling guard held the setpoint below the altitude asked for at some time.
    pub setpoint_clamped: bool,
    /// When it was first disarmed on the ground after take-off, s from the start.
    pub landed_at_s: Option<f64>,
    /// Every status flag the firmware raised during the flight (OR of all frames).
    pub status_seen: u16,
    /// Least margin of the firmware's ceiling estimate over the true altitude, m (negative: the
    /// machine was above its own estimate).
    pub min_ceiling_margin_m: Option<f64>,
    /// In real time: host steps that began more than a step after their time on the wall
    /// clock (the host fell behind).
    pub steps_late: u64,
    /// Actuator frames the firmware sent without a sensor frame (its own clock stepping
    /// through a link silence, status bit 12).
    pub sensorless_frames: u64,
    /// In real time: the board's loop jitter (how late a step began after its tick, from
    /// `board_time_us`), worst and mean, us.
    pub board_jitter_max_us: Option<u64>,
    /// See [`FlightReport::board_jitter_max_us`].
    pub board_jitter_mean_us: Option<f64>,
    /// Why the board last reset, from its `Ready` frame (`power_on`, `independent_watchdog`,
    /// ...; `unknown` under QEMU, whose reset flags read 0; none in-process).
    pub board_reset_cause: Option<&'static str>,
    /// What became of each of the plan's timed commands (`--command`, a scenario's `commands`),
    /// in order: the command, then `Accepted` or `Rejected(REASON)`.
    pub commands: Vec<String>,
    /// The standard deviation of the last ceiling estimate, m (added after the columns above;
    /// empty without an estimate): the truth lies within two of it in at least 95 % of gusty
    /// flights (`docs/model.md`, "The in-flight estimate").
    pub ceiling_sigma_m: Option<f64>,
}

/// Called after every step with the world and the firmware's answer (`None` while the link is
/// down): what tests use to watch a flight.
pub type Observer<'a> = &'a mut dyn FnMut(&Sim, Option<&ActuatorFrame>);

/// Everything a flight shows a watcher (the safety monitor): each command with its outcome,
/// each step with the frame sent and the answer, each resend with its answer.
pub trait Watch {
    /// A command was answered (the world as it was when it was sent).
    fn command(&mut self, _sim: &Sim, _command: &Command, _outcome: Outcome) {}
    /// A step was flown: the sensor frame sent, the answer (`None` while the link is down) and
    /// what the plant reported.
    fn step(
        &mut self,
        _sim: &Sim,
        _sent: &SensorFrame,
        _answer: Option<&ActuatorFrame>,
        _report: &StepReport,
    ) {
    }
    /// A sensor frame was sent again; `first` answered it the first time.
    fn resend(&mut self, _sim: &Sim, _first: &ActuatorFrame, _again: &ActuatorFrame) {}
}

struct StepObserver<'a, 'b>(Observer<'a>, std::marker::PhantomData<&'b ()>);

impl Watch for StepObserver<'_, '_> {
    fn step(&mut self, sim: &Sim, _: &SensorFrame, answer: Option<&ActuatorFrame>, _: &StepReport) {
        (self.0)(sim, answer);
    }
}

/// Sends commands with their sequence numbers and shows each outcome to the watcher.
struct Commander {
    seq: u16,
}

impl Commander {
    fn send(
        &mut self,
        link: &mut dyn Link,
        watch: &mut dyn Watch,
        sim: &Sim,
        c: Command,
    ) -> Result<Outcome> {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        match link.exchange(&HostMessage::Command(CommandFrame { seq, command: c }))? {
            FirmwareMessage::Reply(r) if r.seq == seq => {
                watch.command(sim, &c, r.outcome);
                Ok(r.outcome)
            }
            other => Err(Error::Link(format!(
                "expected the reply to command {seq}, got {other:?}"
            ))),
        }
    }
}

/// The airframe fields a parameter of the vehicle upload is made from.
fn airframe_fields(id: ParamId) -> &'static str {
    match id {
        ParamId::MassKg => "mass_kg",
        ParamId::PayloadKg => "the payload",
        ParamId::ThrustGain => {
            "rotor.thrust_coefficient, rotor.radius_m, motor.speed_per_volt, motor.max_voltage_v"
        }
        ParamId::ArmLengthM => "arm_length_m",
        ParamId::InertiaXx | ParamId::InertiaYy | ParamId::InertiaZz => "inertia_kg_m2",
        ParamId::YawArmM => {
            "rotor.torque_coefficient over rotor.thrust_coefficient, times rotor.radius_m"
        }
        ParamId::MotorTimeConstantS => "motor.time_constant_s",
        ParamId::BatteryNominalV | ParamId::BatteryCriticalV => "motor.max_voltage_v",
        ParamId::DiskAreaM2 => "rotor.radius_m",
        ParamId::MotorLoad => {
            "motor.kv_rpm_per_v, motor.resistance_ohm, motor.no_load_current_a, rotor.torque_coefficient, rotor.radius_m, motor.max_voltage_v"
        }
        ParamId::NoLoadShare => {
            "motor.no_load_current_a, motor.resistance_ohm, motor.max_voltage_v"
        }
        _ => "the airframe",
    }
}

/// The error of a vehicle parameter the firmware refused: what it is made from and its range.
pub fn upload_refused(id: ParamId, value: f32) -> Error {
    let (lo, hi) = aloft_firmware::params::Params::range(id);
    Error::Airframe {
        origin: "airframe".into(),
        reason: format!(
            "its {} give the firmware's {} = {value}, outside {lo} to {hi} (docs/wire-format.md)",
            airframe_fields(id),
            id.name()
        ),
    }
}

/// One row of `--log` (its CSV columns are these fields, in order): the true state (altitude,
/// climb rate, attitude, total rotor thrust), the sensors (barometer, vertical specific force,
/// battery), the firmware's estimates and commands, its mode and status flags. While the link
/// is down the firmware's fields are empty and the motors are the command they hold.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct LogRow {
    /// Time since the start, s.
    pub time_s: f64,
    /// True altitude, m above mean sea level.
    pub altitude_msl_m: f64,
    /// True height above the field, m.
    pub altitude_agl_m: f64,
    /// True climb rate, m/s.
    pub climb_rate_m_s: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Total rotor thrust, N.
    pub thrust_n: f64,
    /// Barometer reading sent, Pa.
    pub baro_pressure_pa: f32,
    /// Barometer temperature sent, K.
    pub baro_temperature_k: f32,
    /// Body-z specific force sent, m/s^2.
    pub accel_z_m_s2: f32,
    /// Battery voltage sent, V.
    pub battery_v: f32,
    /// The firmware's altitude, m above mean sea level.
    pub est_altitude_msl_m: Option<f32>,
    /// The firmware's climb rate, m/s.
    pub est_climb_rate_m_s: Option<f32>,
    /// The firmware's ceiling estimate, m above mean sea level.
    pub ceiling_estimate_msl_m: Option<f32>,
    /// Its standard deviation, m.
    pub ceiling_sigma_m: Option<u16>,
    /// Motor commands (held while the link is down).
    pub motor1: f32,
    /// Motor 2.
    pub motor2: f32,
    /// Motor 3.
    pub motor3: f32,
    /// Motor 4.
    pub motor4: f32,
    /// The firmware's mode.
    pub mode: Option<&'static str>,
    /// Its status flags.
    pub status: Option<u16>,
}

/// A flight's history for its plot: true and estimated altitude and climb rate, and thrust,
/// at most [`FlightTrace::MAX_POINTS`] samples (evenly decimated).
#[derive(Clone, Debug, Default)]
pub struct FlightTrace {
    /// `(time_s, true altitude msl, estimated altitude msl, true climb, estimated climb,
    /// thrust N, weight N)`.
    samples: Vec<[f64; 7]>,
    every: u64,
    seen: u64,
}

impl FlightTrace {
    /// Samples kept at most.
    pub const MAX_POINTS: usize = 4_000;

    /// An empty trace.
    pub fn new() -> Self {
        Self {
            every: 1,
            ..Self::default()
        }
    }

    /// Records the step just flown (steps with the link down are skipped).
    pub fn record(&mut self, sim: &Sim, act: Option<&ActuatorFrame>) {
        let Some(a) = act else { return };
        self.seen += 1;
        if !self.seen.is_multiple_of(self.every) {
            return;
        }
        if self.samples.len() >= Self::MAX_POINTS {
            // Keep every other sample and sample half as often from now on.
            let mut i = 0;
            self.samples.retain(|_| {
                i += 1;
                i % 2 == 0
            });
            self.every *= 2;
        }
        let thrust: f64 = sim.plant.rotor_thrusts_n(&sim.state).iter().sum();
        let weight = sim.mass_kg() * aloft_shared::gravity_m_s2(sim.altitude_msl_m());
        self.samples.push([
            sim.time_s(),
            sim.altitude_msl_m(),
            f64::from(a.altitude_msl_m),
            sim.state.velocity_m_s[2],
            f64::from(a.climb_rate_m_s),
            thrust,
            weight,
        ]);
    }

    /// Samples kept.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Altitude, climb rate and thrust against time, true and estimated.
    pub fn charts(&self, title: &str) -> [Chart; 3] {
        let col =
            |k: usize| -> Vec<(f64, f64)> { self.samples.iter().map(|s| (s[0], s[k])).collect() };
        let estimate = |name: &str, k: usize| Series {
            dashed: true,
            ..Series::line(name, col(k))
        };
        [
            Chart {
                title: format!("{title}: altitude"),
                x_label: "time, s".into(),
                y_label: "altitude, m above mean sea level".into(),
                series: vec![Series::line("true", col(1)), estimate("estimated", 2)],
            },
            Chart {
                title: "climb rate".into(),
                x_label: "time, s".into(),
                y_label: "climb rate, m/s".into(),
                series: vec![Series::line("true", col(3)), estimate("estimated", 4)],
            },
            Chart {
                title: "thrust".into(),
                x_label: "time, s".into(),
                y_label: "total rotor thrust, N".into(),
                series: vec![Series::line("thrust", col(5)), estimate("weight", 6)],
            },
        ]
    }
}

/// Runs the flight and returns its figures; writes one CSV row per step to `log` if given.
pub fn fly(
    sim: &mut Sim,
    link: &mut dyn Link,
    plan: &FlightPlan,
    log: Option<&mut dyn Write>,
) -> Result<FlightReport> {
    fly_observed(sim, link, plan, log, &mut |_, _| {})
}

/// [`fly`] with an observer called after every step.
pub fn fly_observed(
    sim: &mut Sim,
    link: &mut dyn Link,
    plan: &FlightPlan,
    log: Option<&mut dyn Write>,
    observer: Observer<'_>,
) -> Result<FlightReport> {
    fly_watched(
        sim,
        link,
        plan,
        log,
        &mut StepObserver(observer, std::marker::PhantomData),
    )
}

/// An angle brought within [-pi, pi], rad.
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (-PI..=PI).contains(&a) {
        a
    } else {
        a - TAU * (a / TAU).round()
    }
}

/// [`fly`] with a watcher shown every command, step and resend.
pub fn fly_watched(
    sim: &mut Sim,
    link: &mut dyn Link,
    plan: &FlightPlan,
    log: Option<&mut dyn Write>,
    watch: &mut dyn Watch,
) -> Result<FlightReport> {
    let start = Instant::now();
    let mut rejected = 0u64;
    let mut commander = Commander { seq: 0 };
    let mut command = |link: &mut dyn Link, watch: &mut dyn Watch, sim: &Sim, c: Command| {
        commander.send(link, watch, sim, c)
    };
    let mut extra = plan.commands.clone();
    extra.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut next_extra = 0usize;
    let mut outcomes = Vec::new();
    let field = sim.config().field_elevation_m;
    let vehicle = sim.config().airframe;
    let told = plan.told_payload_kg.unwrap_or(sim.config().payload_kg);
    if plan.loop_hz != 0 {
        let loop_hz = plan.loop_hz;
        if let Outcome::Rejected(reason) = command(link, watch, sim, Command::Clock { loop_hz })? {
            return Err(Error::Link(format!(
                "the firmware refused to run on its own clock at {loop_hz} Hz: {reason:?}"
            )));
        }
    }
    for (id, value) in Params::upload_list(&vehicle, told as f32) {
        if command(link, watch, sim, Command::SetParam { param: id, value })? != Outcome::Accepted {
            return Err(upload_refused(id, value));
        }
    }
    for &(id, value) in &plan.params {
        if let Outcome::Rejected(reason) =
            command(link, watch, sim, Command::SetParam { param: id, value })?
        {
            return Err(Error::Option {
                option: "param",
                reason: format!(
                    "the firmware refused {} = {value}: {reason:?} (allowed {:?})",
                    id.name(),
                    Params::range(id)
                ),
            });
        }
    }
    let qnh = sim.config().conditions.qnh_pa as f32;
    if command(
        link,
        watch,
        sim,
        Command::SetParam {
            param: ParamId::QnhPa,
            value: qnh,
        },
    )? != Outcome::Accepted
    {
        return Err(Error::Link(format!("the firmware refused QNH {qnh} Pa")));
    }
    // The log through `csv`: the header from `LogRow`'s fields, quoting and numbers its own.
    let mut log = log.map(csv::Writer::from_writer);
    let log_err = |e: csv::Error| Error::Option {
        option: "log",
        reason: format!("the per-step log could not be written: {e}"),
    };

    let arm_at = plan.warmup_s;
    let takeoff_at = plan.takeoff_at_s();
    let land_at = takeoff_at + plan.hold_s;
    let end_by = land_at + plan.landing_timeout_s;
    // The target the figures are judged against: the take-off's, then each accepted
    // `set-altitude` (the settling and the hold's RMS start again at a new target).
    let mut target_msl = field + plan.target_alt_agl_m;
    let mut overshoot = 0.0f64;
    // A new target lower than the machine is not an overshoot until it has been reached.
    let mut reached = false;

    let (mut armed, mut took_off, mut landing) = (false, false, false);
    let mut max_alt = f64::MIN;
    let mut last_outside: Option<f64> = None;
    let mut hold_errors: Vec<(f64, f64)> = Vec::new();
    let mut touchdown = None;
    let mut last: Option<ActuatorFrame> = None;
    let mut status_seen = 0u16;
    let mut sensorless = 0u64;
    let mut digest = Fnv::new();
    let mut landed_since: Option<f64> = None;
    let mut landed_at: Option<f64> = None;
    let mut min_margin: Option<f64> = None;

    // Whether the link was up at the last step: on the board's clock the firmware steps without
    // sensors through a silence, and a command sent as the link comes back, ahead of the first
    // sensor frame, found it so (a take-off due inside a link loss was refused as
    // `SensorsNotReady` and `fly` stopped: an outside tester). Commands wait for that frame.
    let mut link_was_up = true;
    loop {
        let t = sim.time_s();
        let link_up = !sim.link_lost();
        let commands_go = link_up && (plan.loop_hz == 0 || link_was_up);
        link_was_up = link_up;
        let ended_early = last.is_some_and(|a| a.mode == FlightMode::Disarmed) && took_off;
        if commands_go {
            if !armed && t >= arm_at {
                let armed_already = last.is_some_and(|a| a.mode != FlightMode::Disarmed);
                if let Outcome::Rejected(reason) = command(link, watch, sim, Command::Arm)? {
                    // A timed `arm` command before the plan's own armed it already: the plan
                    // flies on (its refusal is the firmware keeping its word, not a fault).
                    if reason == aloft_shared::protocol::RejectReason::NotDisarmed && armed_already
                    {
                        armed = true;
                        continue;
                    }
                    let detail = (reason == aloft_shared::protocol::RejectReason::OutOfRange)
                        .then(|| out_of_range_detail(&vehicle, told, plan))
                        .flatten();
                    return Err(Error::Refused {
                        command: "arm",
                        reason,
                        detail,
                    });
                }
                armed = true;
            }
            if armed && !took_off && t >= takeoff_at {
                let o = command(
                    link,
                    watch,
                    sim,
                    Command::TakeOff {
                        altitude_agl_m: plan.target_alt_agl_m as f32,
                    },
                )?;
                match o {
                    // The extra commands came first (a take-off, a disarm): the plan flies on.
                    Outcome::Rejected(_) if !plan.commands.is_empty() => {}
                    Outcome::Rejected(reason) => {
                        return Err(Error::Refused {
                            command: "take off",
                            reason,
                            detail: None,
                        })
                    }
                    Outcome::Accepted => {}
                }
                took_off = true;
            }
            if took_off && !landing && t >= land_at {
                // A failsafe may have landed it already: then there is nothing to command.
                if !ended_early && command(link, watch, sim, Command::Land)? != Outcome::Accepted {
                    rejected += 1;
                }
                landing = true;
            }
            while let Some(c) = extra.get(next_extra).filter(|c| c.at_s <= t) {
                let outcome = command(link, watch, sim, c.command)?;
                if let (Command::SetAltitude { altitude_agl_m }, Outcome::Accepted, false) =
                    (c.command, outcome, landing)
                {
                    target_msl = field + f64::from(altitude_agl_m);
                    last_outside = Some(t);
                    hold_errors.clear();
                    reached = false;
                }
                outcomes.push(format!("{c}: {outcome:?}"));
                next_extra += 1;
            }
        }

        let sensors = sim.sensor_frame();
        // In lockstep each frame is answered and a silence gets nothing; on the board's clock
        // (one tick a step, at the true time) a frame may go unanswered and a silence may not.
        let board_us = (sim.time_s() * 1e6).round() as u64;
        let act = link.sensor_step(link_up.then_some(&sensors), board_us)?;
        if let Some(a) = act.as_ref() {
            digest.frame(a);
            status_seen |= a.status.0;
            sensorless += u64::from(a.status.has(Status::SENSORLESS));
            if a.status.has(Status::CEILING_VALID) {
                let m = f64::from(a.ceiling_msl_m) - sim.altitude_msl_m();
                min_margin = Some(min_margin.map_or(m, |x: f64| x.min(m)));
            }
        } else if link_up && plan.loop_hz == 0 {
            return Err(Error::Link("the firmware did not answer the frame".into()));
        }
        if let Some(first) = act.as_ref().filter(|_| link_up && plan.loop_hz == 0) {
            for _ in 0..sim.timeline().resends(t, sim.config().dt_s) {
                match link.exchange(&HostMessage::Sensor(sensors))? {
                    FirmwareMessage::Actuator(again) => watch.resend(sim, first, &again),
                    other => {
                        return Err(Error::Link(format!(
                            "expected an actuator frame for a resend, got {other:?}"
                        )))
                    }
                }
            }
        }
        // With the link down the motors hold their last command.
        let motor = act.or(last).map(|a| a.motor).unwrap_or([0.0; 4]);
        let report = sim.advance(motor);
        let z = sim.altitude_msl_m();
        if took_off {
            max_alt = max_alt.max(z);
            if !landing {
                if (z - target_msl).abs() > plan.settle_band_m {
                    last_outside = Some(sim.time_s());
                }
                hold_errors.push((sim.time_s(), z - target_msl));
                reached |= z - target_msl <= plan.settle_band_m;
                if reached {
                    overshoot = overshoot.max(z - target_msl);
                }
            }
            if let Some(v) = report.touchdown_speed_m_s {
                // The hardest of the touchdowns (a gust can bounce it).
                touchdown = Some(touchdown.map_or(v, |t: f64| t.max(v)));
            }
        }
        watch.step(sim, &sensors, act.as_ref(), &report);
        if let Some(w) = log.as_mut() {
            let s = &sim.state;
            let [motor1, motor2, motor3, motor4] = motor;
            w.serialize(LogRow {
                time_s: sim.time_s(),
                altitude_msl_m: z,
                altitude_agl_m: z - field,
                climb_rate_m_s: s.velocity_m_s[2],
                // The plant integrates its Euler angles unbounded (a tumble through pitch
                // -pi/2 wound roll and yaw to tens of radians): logged within [-pi, pi].
                roll_rad: wrap_pi(s.attitude_rad[0]),
                pitch_rad: wrap_pi(s.attitude_rad[1]),
                yaw_rad: wrap_pi(s.attitude_rad[2]),
                thrust_n: sim.plant.rotor_thrusts_n(s).iter().sum(),
                baro_pressure_pa: sensors.baro_pressure_pa,
                baro_temperature_k: sensors.baro_temperature_k,
                accel_z_m_s2: sensors.accel_m_s2[2],
                battery_v: sensors.battery_v,
                est_altitude_msl_m: act.map(|a| a.altitude_msl_m),
                est_climb_rate_m_s: act.map(|a| a.climb_rate_m_s),
                ceiling_estimate_msl_m: act.map(|a| a.ceiling_msl_m),
                ceiling_sigma_m: act.map(|a| a.ceiling_sigma_m),
                motor1,
                motor2,
                motor3,
                motor4,
                mode: act.map(|a| a.mode.name()),
                status: act.map(|a| a.status.0),
            })
            .map_err(log_err)?;
        }
        if act.is_some() {
            last = act;
        }
        let disarmed = last.is_some_and(|a| a.mode == FlightMode::Disarmed);
        let done = took_off && disarmed && sim.plant.on_ground(&sim.state);
        if done {
            landed_at.get_or_insert(sim.time_s());
            let since = *landed_since.get_or_insert(sim.time_s());
            if sim.time_s() - since >= 0.5 {
                break;
            }
        } else {
            landed_since = None;
        }
        if sim.time_s() >= end_by {
            break;
        }
    }

    // Settled: from some sample on, every sample of the hold inside the band (and at least one
    // such sample; a hold cut short outside it, or a take-off that never came near, is not).
    let settle_time = match (hold_errors.last(), last_outside) {
        (None, _) => None,
        (Some((_, e)), _) if e.abs() > plan.settle_band_m => None,
        (Some(_), None) => hold_errors.first().map(|(t, _)| t - takeoff_at),
        (Some(_), Some(t)) => Some(t - takeoff_at),
    };
    let rms = settle_time.and_then(|ts| {
        let from = takeoff_at + ts;
        let errs: Vec<f64> = hold_errors
            .iter()
            .filter(|(t, _)| *t >= from)
            .map(|(_, e)| *e)
            .collect();
        if errs.is_empty() {
            None
        } else {
            Some((errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt())
        }
    });
    // A board left on its own clock streams frames for ever: back to lockstep (refused, and
    // harmless, if it is still armed).
    if plan.loop_hz != 0 {
        command(link, watch, sim, Command::Clock { loop_hz: 0 })?;
    }
    let stats = link.stats();
    let last =
        last.ok_or_else(|| Error::Link("the firmware never answered a sensor frame".into()))?;
    let failsafes = [
        (Status::LINK_LOST, "link_lost"),
        (Status::BARO_FAULT, "baro_fault"),
        (Status::BATTERY_CRITICAL, "battery_critical"),
        (Status::ATTITUDE_LOST, "attitude_lost"),
        (Status::IMU_LOST, "imu_lost"),
    ]
    .iter()
    .filter(|(bit, _)| status_seen & bit != 0)
    .map(|(_, name)| *name)
    .collect();
    if let Some(w) = log.as_mut() {
        w.flush().map_err(|e| Error::Option {
            option: "log",
            reason: format!("the per-step log could not be written: {e}"),
        })?;
    }
    Ok(FlightReport {
        max_altitude_m: max_alt.max(field),
        final_altitude_m: sim.altitude_msl_m(),
        overshoot_m: overshoot,
        settling_time_s: settle_time,
        rms_hold_error_m: rms,
        landed: last.mode == FlightMode::Disarmed && sim.plant.on_ground(&sim.state),
        touchdown_speed_m_s: touchdown,
        ceiling_estimate_msl_m: last
            .status
            .has(Status::CEILING_VALID)
            .then_some(f64::from(last.ceiling_msl_m)),
        frames_sent: stats.frames_sent,
        frames_received: stats.frames_received,
        frames_rejected: stats.frames_rejected + rejected,
        frames_lost: stats.frames_lost,
        frames_late: stats.frames_late,
        sim_steps: sim.steps(),
        wall_time_s: start.elapsed().as_secs_f64(),
        frame_digest: format!("{:016x}", digest.0),
        failsafes,
        final_mode: last.mode.name(),
        landed_at_s: landed_at,
        status_seen,
        setpoint_clamped: status_seen & aloft_shared::protocol::Status::SETPOINT_CLAMPED != 0,
        min_ceiling_margin_m: min_margin,
        steps_late: stats.steps_late,
        sensorless_frames: stats.sensorless_frames.max(sensorless),
        board_jitter_max_us: (stats.jitter_frames > 0).then_some(stats.jitter_max_us),
        board_jitter_mean_us: stats.jitter_mean_us(),
        board_reset_cause: stats.reset_cause.map(|c| c.name()),
        commands: outcomes,
        ceiling_sigma_m: last
            .status
            .has(Status::CEILING_VALID)
            .then_some(f64::from(last.ceiling_sigma_m)),
    })
}

/// FNV-1a over the bits of every actuator frame: a cheap fingerprint of a flight.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for x in b {
            self.0 ^= u64::from(*x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn frame(&mut self, a: &ActuatorFrame) {
        self.bytes(&a.time_us.to_le_bytes());
        for m in a.motor {
            self.bytes(&m.to_bits().to_le_bytes());
        }
        self.bytes(&[a.mode as u8]);
        for x in [a.altitude_msl_m, a.climb_rate_m_s, a.ceiling_msl_m] {
            self.bytes(&x.to_bits().to_le_bytes());
        }
        self.bytes(&a.status.0.to_le_bytes());
    }
}

/// Which check an `OutOfRange` arming refusal made, from the parameters the host sent (the
/// airframe's, the told payload, `--param`s, then the timed `param` commands sent before the
/// arming, each as the firmware takes it: one out of its range changes nothing): a vehicle
/// check the firmware names (`aloft_firmware::preflight::vehicle_out_of_range`), else, with
/// no timed command before the arming, the altimeter's. `None` when it cannot tell.
fn out_of_range_detail(
    vehicle: &aloft_shared::airframe::Airframe,
    told_kg: f64,
    plan: &FlightPlan,
) -> Option<&'static str> {
    let mut p = Params::for_airframe(vehicle);
    for (id, value) in
        Params::upload_list(vehicle, told_kg as f32).chain(plan.params.iter().copied())
    {
        p.set(id, value).ok()?;
    }
    let before_arming = plan.commands.iter().filter(|c| c.at_s < plan.warmup_s);
    for c in before_arming.clone() {
        if let Command::SetParam { param, value } = c.command {
            // Refused by the firmware (out of range), it changed nothing there either.
            let _ = p.set(param, value);
        }
    }
    aloft_firmware::preflight::vehicle_out_of_range(&p).or_else(|| {
        (before_arming.count() == 0).then_some(
            "the barometer, read with this QNH, puts the field within 100 m of the altimeter \
             table's ends (-1,000 m or the top)",
        )
    })
}

/// What `fly` says of the hardest touchdown `touchdown_m_s` beside the monitor's I3: a
/// warning past the budget (1 m/s for a flight whose barometer failed, `blind`, as I3 has a
/// blind descent; 0.5 otherwise), a note for a blind one between the two, and nothing where
/// the monitor found it too hard (`judged_hard`): the monitor judges each landing on the limit
/// of that landing (0.5 m/s once the barometer is back, though it failed earlier in the
/// flight), its I3 warning names that limit, and a message naming the flight's contradicted
/// it (outside testers, the twenty-sixth and twenty-seventh sessions).
pub fn touchdown_message(
    touchdown_m_s: Option<f64>,
    blind: bool,
    judged_hard: bool,
) -> Option<String> {
    let v = touchdown_m_s.filter(|v| !judged_hard && v.is_finite())?;
    let (budget, what) = if blind {
        (1.0, "a blind landing, without a barometer,")
    } else {
        (0.5, "a landing")
    };
    if v > budget {
        Some(format!(
            "warning: a hard touchdown at {v:.2} m/s ({what} is budgeted {budget} m/s)"
        ))
    } else if blind && v > 0.5 {
        Some(format!(
            "note: a blind touchdown at {v:.2} m/s: within the 1 m/s a landing without a barometer is budgeted, harder than the 0.5 m/s of one with it"
        ))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One limit in `fly`'s messages: none where the monitor judged the touchdown too hard
    /// (its I3 names the limit), the blind budget only for a flight whose barometer failed.
    #[test]
    fn a_touchdown_message_never_contradicts_the_monitor() {
        for v in [0.3, 0.7, 1.4, 5.0] {
            for blind in [false, true] {
                assert_eq!(touchdown_message(Some(v), blind, true), None);
            }
        }
        let said = |v, blind| touchdown_message(Some(v), blind, false).unwrap_or_default();
        assert!(said(1.4, true).contains("budgeted 1 m/s"));
        assert!(said(0.7, true).starts_with("note:"));
        assert!(said(0.7, false).contains("budgeted 0.5 m/s"));
        assert_eq!(said(0.3, true), "");
        assert_eq!(said(0.3, false), "");
        assert_eq!(touchdown_message(None, true, false), None);
        assert_eq!(touchdown_message(Some(f64::NAN), false, false), None);
    }
    use crate::link::InProcess;
    use crate::sim::SimConfig;

    #[test]
    fn angles_are_logged_within_pi() {
        use std::f64::consts::PI;
        for a in [-56.0, 1494.0, 3.0, -3.0, PI, -PI, 7.0, 1e6] {
            let w = wrap_pi(a);
            assert!((-PI..=PI).contains(&w), "{a} -> {w}");
            let turns = (a - w) / (2.0 * PI);
            assert!((turns - turns.round()).abs() < 1e-9, "{a} -> {w}");
        }
        assert_eq!(wrap_pi(0.25), 0.25);
    }
    use aloft_shared::airframe::F450_3S;

    #[test]
    fn flies_to_ten_metres_holds_and_lands() {
        let mut sim = Sim::new(SimConfig::new(F450_3S)).unwrap();
        let mut link = InProcess::new();
        let r = fly(&mut sim, &mut link, &FlightPlan::new(10.0, 10.0), None).unwrap();
        assert!(r.landed, "{r:?}");
        assert!((r.max_altitude_m - 10.0).abs() < 1.0, "{r:?}");
        assert!(r.final_altitude_m.abs() < 1e-9, "{r:?}");
        assert_eq!(r.frames_rejected, 0);
        assert_eq!(r.frames_sent, r.frames_received);
        assert!(r.touchdown_speed_m_s.unwrap() < 1.0, "{r:?}");
    }
}
