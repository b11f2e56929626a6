//! The flight controller: flight modes as an explicit state machine around the estimators, the
//! altitude cascade, attitude stabilisation, the mixer and the ceiling estimator. It consumes
//! wire messages and produces wire messages; it never panics, never allocates, and clamps
//! rather than fails.

use aloft_shared::atmosphere::{AtmosphereTable, Conditions, R_AIR_J_KG_K};
use aloft_shared::protocol::{
    ActuatorFrame, Command, CommandFrame, CommandReply, FirmwareMessage, FlightMode, HostMessage,
    Outcome, ParamId, RejectReason, SensorFrame, Status,
};

use crate::altitude::{AltitudeController, ThrustLimits, VerticalTarget};
use crate::attitude::{attitude_torques, AttitudeGains};
use crate::ceiling::{CeilingEstimate, CeilingEstimator};
use crate::estimator::{
    AltitudeEstimator, AltitudeFilterTuning, AttitudeEstimator, BaroUpdate, G0,
};
use crate::math::clamp;
use crate::mixer::{command_for_thrust, Mixer};
use crate::params::Params;

/// Motor command while armed on the ground.
pub const IDLE_COMMAND: f32 = 0.08;
/// Longest step the controller integrates over, s (a longer gap is taken as this).
pub const MAX_STEP_S: f32 = 0.02;
/// Altitude error under which take-off becomes hold, m.
const TAKEOFF_DONE_M: f32 = 0.2;
/// Final descent rate of a landing, m/s.
const TOUCHDOWN_RATE_M_S: f32 = 0.4;
/// Time with no vertical motion at the end of a landing before disarming, s.
const LANDED_DWELL_S: f32 = 0.3;
/// Margin kept below the service ceiling by the ceiling guard, m.
pub const CEILING_GUARD_M: f32 = 10.0;
/// Highest altitude a take-off or setpoint may ask for, m above the take-off point.
pub const MAX_SETPOINT_AGL_M: f32 = 20_000.0;

/// Counters for telemetry and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sensor frames processed.
    pub sensor_frames: u32,
    /// Sensor frames refused as implausible.
    pub sensor_rejected: u32,
    /// Barometer samples refused by the innovation gate.
    pub baro_rejected: u32,
    /// Commands accepted.
    pub commands_accepted: u32,
    /// Commands refused.
    pub commands_rejected: u32,
}

/// The whole flight controller.
#[derive(Clone, Debug)]
pub struct FlightController {
    /// Parameters (vehicle model, limits).
    pub params: Params,
    mode: FlightMode,
    attitude: AttitudeEstimator,
    altitude: AltitudeEstimator,
    altitude_ctl: AltitudeController,
    attitude_gains: AttitudeGains,
    ceiling: CeilingEstimator,
    /// Standard atmosphere with the QNH, for the barometric altitude.
    baro_table: AtmosphereTable,
    last_time_us: Option<u64>,
    home_msl_m: f32,
    setpoint_msl_m: f32,
    density_kg_m3: f32,
    last_sensor: Option<SensorFrame>,
    landed_s: f32,
    status: Status,
    motor: [f32; 4],
    /// Counters.
    pub counters: Counters,
}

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
            attitude: AttitudeEstimator::default(),
            altitude: AltitudeEstimator::new(AltitudeFilterTuning::default()),
            altitude_ctl: AltitudeController::default(),
            attitude_gains: AttitudeGains::default(),
            ceiling: CeilingEstimator::default(),
            baro_table: AtmosphereTable::new(Conditions {
                qnh_pa: f64::from(params.qnh_pa),
                isa_dev_k: 0.0,
            }),
            last_time_us: None,
            home_msl_m: 0.0,
            setpoint_msl_m: 0.0,
            density_kg_m3: aloft_shared::atmosphere::RHO0_KG_M3 as f32,
            last_sensor: None,
            landed_s: 0.0,
            status: Status(Status::ON_GROUND),
            motor: [0.0; 4],
            counters: Counters::default(),
        }
    }

    /// The current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// The latest ceiling estimate.
    pub fn ceiling(&self) -> &CeilingEstimator {
        &self.ceiling
    }

    /// Estimated altitude above mean sea level, m.
    pub fn altitude_msl_m(&self) -> f32 {
        self.altitude.altitude_m()
    }

    /// Handles one message from the host and returns the answer: the lockstep contract.
    pub fn handle(&mut self, message: &HostMessage) -> FirmwareMessage {
        match message {
            HostMessage::Sensor(s) => FirmwareMessage::Actuator(self.on_sensor(s)),
            HostMessage::Command(c) => FirmwareMessage::Reply(self.on_command(c)),
        }
    }

    /// Whether a sensor frame is physically plausible (finite and in range).
    pub fn plausible(s: &SensorFrame) -> bool {
        let finite3 = |v: &[f32; 3], lim: f32| v.iter().all(|x| x.abs() <= lim);
        (1_000.0..=120_000.0).contains(&s.baro_pressure_pa)
            && (150.0..=350.0).contains(&s.baro_temperature_k)
            && finite3(&s.accel_m_s2, 160.0)
            && finite3(&s.gyro_rad_s, 35.0)
            && (0.0..=100.0).contains(&s.battery_v)
    }

    /// One control step on a sensor frame.
    pub fn on_sensor(&mut self, s: &SensorFrame) -> ActuatorFrame {
        self.counters.sensor_frames = self.counters.sensor_frames.wrapping_add(1);
        let dt = match self.last_time_us {
            Some(t) if s.time_us > t => clamp((s.time_us - t) as f32 * 1e-6, 0.0, MAX_STEP_S),
            _ => 0.0,
        };
        self.last_time_us = Some(s.time_us);
        let ok = Self::plausible(s);
        self.status.set(Status::SENSOR_REJECTED, !ok);
        if ok {
            self.estimate(s, dt);
            self.last_sensor = Some(*s);
        } else {
            self.counters.sensor_rejected = self.counters.sensor_rejected.wrapping_add(1);
        }
        self.control(dt);
        self.actuator_frame(s.time_us)
    }

    fn estimate(&mut self, s: &SensorFrame, dt: f32) {
        self.attitude.update(s.gyro_rad_s, s.accel_m_s2, dt);
        let accel_up = self.attitude.vertical(s.accel_m_s2) - G0;
        self.altitude.predict(accel_up, dt);
        let baro_alt = self.baro_table.altitude_for_pressure(s.baro_pressure_pa);
        if self.altitude.update_baro(baro_alt) != BaroUpdate::Accepted {
            self.counters.baro_rejected = self.counters.baro_rejected.wrapping_add(1);
        }
        self.density_kg_m3 = clamp(
            s.baro_pressure_pa / (R_AIR_J_KG_K as f32 * s.baro_temperature_k),
            0.05,
            1.6,
        );
    }

    fn thrust_limits(&self) -> (f32, f32) {
        let per_rotor_max = self.density_kg_m3 * self.params.thrust_gain;
        (per_rotor_max * IDLE_COMMAND * IDLE_COMMAND, per_rotor_max)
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
            FlightMode::Land | FlightMode::Failsafe => {
                let agl = self.altitude.altitude_m() - self.home_msl_m;
                let rate = clamp(
                    0.5 * agl,
                    TOUCHDOWN_RATE_M_S,
                    self.params.max_descent_rate_m_s,
                );
                VerticalTarget::ClimbRate(-rate)
            }
        };
        let (rotor_min, rotor_max) = self.thrust_limits();
        let out = self.altitude_ctl.update(
            target,
            self.altitude.altitude_m(),
            self.altitude.climb_rate_m_s(),
            self.params.max_climb_rate_m_s,
            self.params.max_descent_rate_m_s,
            self.params.total_mass_kg(),
            self.attitude.tilt_cosine(),
            ThrustLimits {
                min_n: 4.0 * rotor_min,
                max_n: 4.0 * rotor_max,
            },
            dt,
        );
        let rates = self.last_sensor.map(|s| s.gyro_rad_s).unwrap_or([0.0; 3]);
        let torques = attitude_torques(
            &self.attitude_gains,
            self.attitude.attitude_rad,
            [0.0, 0.0],
            rates,
            self.params.inertia_kg_m2,
        );
        let mixer = Mixer {
            arm_length_m: self.params.arm_length_m,
            yaw_arm_m: self.params.yaw_arm_m,
        };
        let mixed = mixer.mix(out.thrust_n, torques, rotor_min, rotor_max);
        let saturated = mixed.saturated || out.thrust_n >= 4.0 * rotor_max;
        self.status.set(Status::THRUST_SATURATED, saturated);
        let (rho, k) = (self.density_kg_m3, self.params.thrust_gain);
        self.motor = mixed.thrust_n.map(|t| command_for_thrust(t, rho, k));

        match self.mode {
            FlightMode::Takeoff
                if (self.setpoint_msl_m - self.altitude.altitude_m()).abs() < TAKEOFF_DONE_M =>
            {
                self.mode = FlightMode::Hold;
            }
            FlightMode::Land | FlightMode::Failsafe => {
                let agl = self.altitude.altitude_m() - self.home_msl_m;
                let still = self.altitude.climb_rate_m_s().abs() < 0.15;
                if still && agl < 1.5 {
                    self.landed_s += dt;
                } else {
                    self.landed_s = 0.0;
                }
                if self.landed_s >= LANDED_DWELL_S {
                    self.mode = FlightMode::Disarmed;
                    self.motor = [0.0; 4];
                    self.status.set(Status::ON_GROUND, true);
                }
            }
            _ => {}
        }
    }

    fn actuator_frame(&self, time_us: u64) -> ActuatorFrame {
        let mut status = self.status;
        let ceiling_msl_m = match self.ceiling.estimate {
            CeilingEstimate::Unknown => {
                status.set(Status::CEILING_VALID, false);
                0.0
            }
            CeilingEstimate::CannotLift { .. } => {
                status.set(Status::CEILING_VALID, false);
                status.set(Status::CANNOT_LIFT, true);
                0.0
            }
            CeilingEstimate::Reached {
                absolute_msl_m,
                above_model,
                ..
            } => {
                status.set(Status::CEILING_VALID, true);
                status.set(Status::CEILING_ABOVE_MODEL, above_model);
                absolute_msl_m
            }
        };
        ActuatorFrame {
            time_us,
            motor: self.motor,
            mode: self.mode,
            altitude_msl_m: self.altitude.altitude_m(),
            climb_rate_m_s: self.altitude.climb_rate_m_s(),
            ceiling_msl_m,
            status,
        }
    }

    /// Re-estimates the ceiling from the latest field reading.
    fn refresh_ceiling(&mut self) -> CeilingEstimate {
        match self.last_sensor {
            Some(s) => {
                self.ceiling
                    .preflight(&self.params, s.baro_pressure_pa, s.baro_temperature_k)
            }
            None => CeilingEstimate::Unknown,
        }
    }

    /// The altitude setpoint for a request above the take-off point, with the ceiling guard:
    /// never above the service ceiling less a margin.
    fn guarded_setpoint(&mut self, altitude_agl_m: f32) -> f32 {
        let wanted = self.home_msl_m + altitude_agl_m;
        let limit = match self.ceiling.estimate {
            CeilingEstimate::Reached {
                service_msl_m: Some(s),
                ..
            } => s - CEILING_GUARD_M,
            CeilingEstimate::Reached { absolute_msl_m, .. } => absolute_msl_m - CEILING_GUARD_M,
            _ => f32::MAX,
        };
        let clamped = wanted > limit;
        self.status.set(Status::SETPOINT_CLAMPED, clamped);
        if clamped {
            limit.max(self.home_msl_m)
        } else {
            wanted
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
                Outcome::Rejected(r)
            }
        };
        CommandReply {
            seq: c.seq,
            outcome,
        }
    }

    fn command(&mut self, command: &Command) -> Result<(), RejectReason> {
        use FlightMode as M;
        match (*command, self.mode) {
            (Command::SetParam { param, value }, _) => {
                self.params.set(param, value)?;
                if param == ParamId::QnhPa {
                    self.baro_table = AtmosphereTable::new(Conditions {
                        qnh_pa: f64::from(self.params.qnh_pa),
                        isa_dev_k: 0.0,
                    });
                }
                if matches!(self.mode, M::Disarmed | M::Preflight) {
                    self.refresh_ceiling();
                }
                Ok(())
            }
            (Command::Arm, M::Disarmed) => {
                if self.last_sensor.is_none() || !self.altitude.is_initialised() {
                    return Err(RejectReason::SensorsNotReady);
                }
                match self.refresh_ceiling() {
                    CeilingEstimate::CannotLift { .. } => Err(RejectReason::CannotLift),
                    CeilingEstimate::Unknown => Err(RejectReason::SensorsNotReady),
                    CeilingEstimate::Reached { .. } => {
                        self.mode = M::Preflight;
                        self.home_msl_m = self.altitude.altitude_m();
                        self.altitude_ctl.reset();
                        Ok(())
                    }
                }
            }
            (Command::Arm, _) => Err(RejectReason::NotDisarmed),
            (Command::TakeOff { altitude_agl_m }, M::Preflight) => {
                if !(0.5..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
                    return Err(RejectReason::OutOfRange);
                }
                self.setpoint_msl_m = self.guarded_setpoint(altitude_agl_m);
                self.mode = M::Takeoff;
                self.status.set(Status::ON_GROUND, false);
                self.landed_s = 0.0;
                Ok(())
            }
            (Command::TakeOff { .. }, M::Disarmed) => Err(RejectReason::NotArmed),
            (Command::TakeOff { .. }, _) => Err(RejectReason::NotOnGround),
            (Command::SetAltitude { altitude_agl_m }, M::Takeoff | M::Hold) => {
                if !(0.0..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
                    return Err(RejectReason::OutOfRange);
                }
                self.setpoint_msl_m = self.guarded_setpoint(altitude_agl_m);
                Ok(())
            }
            (Command::SetAltitude { .. }, M::Failsafe) => Err(RejectReason::FailsafeActive),
            (Command::SetAltitude { .. }, _) => Err(RejectReason::NotFlying),
            (Command::Land, M::Takeoff | M::Hold) => {
                self.mode = M::Land;
                self.landed_s = 0.0;
                Ok(())
            }
            (Command::Land, M::Land) => Ok(()),
            (Command::Land, M::Failsafe) => Err(RejectReason::FailsafeActive),
            (Command::Land, _) => Err(RejectReason::NotFlying),
            (Command::Disarm, M::Disarmed | M::Preflight) => {
                self.mode = M::Disarmed;
                self.motor = [0.0; 4];
                Ok(())
            }
            (Command::Disarm, _) => Err(RejectReason::NotOnGround),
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
            battery_v: 11.1,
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
}
