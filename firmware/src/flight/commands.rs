//! Commands from the host: parameters, arming with its preflight checks, take-off, altitude,
//! landing, disarming and the loop's clock.

use super::*;

/// Share of the pressure the field must lie inside the altimeter's table by at arming (about
/// 100 m at its bottom).
pub(super) const ALTIMETER_MARGIN: f32 = 0.012;

impl FlightController {
    /// Re-estimates the ceiling from the latest field reading, the battery and the configured
    /// mass.
    pub(super) fn refresh_ceiling(&mut self) -> CeilingEstimate {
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

    pub(super) fn arm(&mut self) -> Result<(), RejectReason> {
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
        self.weight.arm();
        self.unsensed_s = 0.0;
        self.reckoned_up_to_m = None;
        self.height_unsure_m = 0.0;
        self.baro = BaroHealth::default();
        self.blind = None;
        self.land.reset();
        self.termination = TerminationWatch::default();
        self.guard = CeilingGuard::default();
        self.status.set(Status::ATTITUDE_LOST, false);
        self.was_landing = false;
        self.battery.restart_timer();
        self.set_failsafe_status();
        Ok(())
    }

    pub(super) fn command(&mut self, command: &Command) -> Result<(), RejectReason> {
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
                if !(MIN_SETPOINT_AGL_M..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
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
                // As a take-off's: a hold asked for the ground (0 m was in range) sat on its
                // legs armed, the motors at hover throttle, with nothing to end it (an outside
                // tester); the ground is `Land`'s.
                if !(MIN_SETPOINT_AGL_M..=MAX_SETPOINT_AGL_M).contains(&altitude_agl_m) {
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
