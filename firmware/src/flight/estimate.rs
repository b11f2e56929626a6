//! The estimate's step on a sensor frame: attitude, the altitude filter and the barometer's path
//! into it (spikes, steps, jumps after a gap, a barometer taken back after a fault).

use super::*;
use crate::math::Bounds;

/// A barometric altitude that moves by more than this between two samples, m, jumped (an
/// offset, a spike): no machine moves so fast.
pub(super) const BARO_MAX_STEP_M: f32 = 1.5;

/// Least change of the barometer between two samples, beyond the motion the filter expects,
/// that is a step of the sensor rather than of the altitude, Pa (an MS5611's noise is about
/// 1.2 Pa at its finest resolution: 8 Pa is nearly five of the difference's standard
/// deviations). In flight a step starts a hold ([`BaroResync::step_m`]).
pub(super) const BARO_STEP_PA: f32 = 8.0;

/// The step threshold is at least this many times the RMS of the barometer's sample-to-sample
/// changes beyond the expected motion (a noisier sensor, or prop wash, raises it).
pub(super) const BARO_STEP_RMS: f32 = 5.0;

/// Time constant of that RMS, s.
pub(super) const BARO_DIFF_TAU_S: f32 = 2.0;

/// The filter refusing a barometer that has not jumped for this long, s (shorter than the
/// barometer fault's `BARO_FAULT_S`), is restarted on it.
pub(super) const BARO_RESYNC_S: f32 = 0.15;

/// The altitude filter's run of refused barometer samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct BaroResync {
    /// The last plausible sample's altitude, m.
    pub(super) prev_alt_m: Option<f32>,
    /// How long the filter has refused the barometer, s.
    pub(super) refused_s: f32,
    /// The barometric altitude when the refusals began, m.
    pub(super) from_alt_m: f32,
    /// Whether the barometer jumped since the refusals began.
    pub(super) jumped: bool,
    /// Restarted on the ground: the next accepted sample sets the ground too (armed).
    pub(super) rehome: bool,
    /// A step of the barometer in flight: the innovation before it and its size, m. Until a
    /// sample's innovation is back within half the step of the one before it, samples are
    /// refused (and, after `BARO_FAULT_S`, the barometer is failed); a step within a step (a
    /// spike on an offset) does not replace the first. Within the innovation gate the filter
    /// had taken a step for motion: an offset of 21 Pa (1.75 m) 0.26 m above the ground made it
    /// read a climb, and the landing touched down at 0.98 m/s (campaign seed 1, flight 1474).
    pub(super) step_m: Option<(f32, f32)>,
    /// Mean square of the detector's changes beyond the expected motion, m^2.
    pub(super) diff_ms_m2: f32,
    /// The last two means of two samples the step detector watched, newer first, m.
    pub(super) mean_m: [Option<f32>; 2],
    /// Time left, s, that the filter takes that mean rather than the raw sample (a spike
    /// or an alternation seen).
    pub(super) spiky_s: f32,
    /// What a barometer taken back read above the inertial altitude, m, removed from its
    /// readings for the rest of the flight (`FlightController::readmit_baro`).
    pub(super) offset_m: f32,
    /// The last plausible sample's altitude, m, and its time stamp, us: kept across a glitch
    /// or a gap (`prev_alt_m` is not), so that the first sample after one is judged for a
    /// jump too ([`BARO_GAP_RATE_M_S`]).
    pub(super) last_alt_m: Option<(f32, u64)>,
}

/// The offset a barometer taken back with nothing to check it against may carry
/// (`FlightController::height_unsure_m`), m, and the least descent rate of the landing on it,
/// m/s (under the touchdown limit, wherever the ground comes). A larger margin, 5 m and a
/// quarter of the height, came down from 25 m too slowly to be down in time (the last 12 m at
/// 0.4 m/s: verify seed 1, flight 744).
pub(super) const UNSURE_MARGIN_M: f32 = 4.0;

/// Height above the take-off point over which the barometer's freeze is judged on the thrust
/// model's motion without the IMU ([`VerticalAccel::Modelled`]), m: lower, the ground may carry
/// the machine, which the model does not know.
pub(super) const FROZEN_MODEL_ABOVE_AGL_M: f32 = 3.0;

/// How well the thrust model's acceleration is known in an IMU outage (1-sigma, m/s^2), for the
/// altitude filter's prediction ([`crate::failsafe::IMU_LOST_S`]).
pub(super) const MODEL_ACCEL_SD_M_S2: f32 = 2.0;
/// In an IMU outage the altitude filter's bias state holds the thrust model's error (a mass
/// told wrong, a payload dropped, the inflow): known at its start to this, m/s^2 (1-sigma) ...
pub(super) const MODEL_ERROR_SD_M_S2: f32 = 0.2;
/// A reading unchanged this long (s), and longer than its habit explains (the odds of so
/// long a run of repeats below [`MODEL_ERROR_STILL_ODDS`]), teaches it nothing
/// (`estimate_without_imu`).
pub(super) const MODEL_ERROR_STILL_S: f32 = 0.1;
/// See [`MODEL_ERROR_STILL_S`].
pub(super) const MODEL_ERROR_STILL_ODDS: f32 = 1e-3;
/// ... and walking at this, m/s^2 per root second.
pub(super) const MODEL_ERROR_WALK: f32 = 0.05;

/// After a stretch without either sensor, how far above the height it had as the IMU went (as
/// its climb then carried it) a machine may be, m and as a share of that height: a barometer
/// reading higher is an offset that persists, not taken back (`reckoned_up_to_m`).
pub(super) const RECKONED_MARGIN_M: f32 = 5.0;

/// The shortest stretch without either sensor after which a barometer is taken back on its own
/// (`FlightController::readmit_baro_afresh`), s: the reckoning's climb rate is off by a metre a
/// second within a few tenths of a second on a mass told a third wrong.
pub(super) const UNSENSED_VOID_S: f32 = 0.2;

/// See [`RECKONED_MARGIN_M`]: the margin's share of the height.
pub(super) const RECKONED_MARGIN_SHARE: f32 = 0.1;

/// ... and how far below home, m.
pub(super) const RECKONED_BELOW_M: f32 = 5.0;

/// ... and how far from the reckoned height, m, growing as a constant error of this many m/s^2
/// in the reckoning's acceleration over the stretch (half a metre a second squared: 5 % of the
/// weight).
pub(super) const RECKONED_NEAR_M: f32 = 2.0;
pub(super) const RECKONED_ACCEL_ERROR_M_S2: f32 = 0.5;
/// ... and as this share of the climb rate when the IMU went, over the stretch: the body's
/// drag, which the reckoning does not know, takes most of a fast climb within seconds (both
/// sensors lost in a take-off at 7.9 m/s: the reckoning still climbed at 1.6 m/s 10 s later
/// while the machine sank at 0.4, 37 m below it; the barometer was never taken back, and the
/// blind descent from 52 m at 0.44 m/s was not down by its deadline: verify seed 3, flight 118).
pub(super) const RECKONED_SPEED_SHARE: f32 = 0.5;
/// A barometer departing from the reckoning along a line ([`ReckonFit`]) is one whose residuals
/// about it are within this, m (or twice its own noise) ...
/// The largest climb-rate error of a reckoning the freeze detector starts from when the
/// barometer is taken back after a stretch with neither sensor, m/s
/// (`FlightController::take_back_afresh`): beyond it, from the filter at rest.
pub(super) const RECKONED_FROM_MAX_ERROR_M_S: f32 = 1.5;
/// The least slope of a line the reckoning does not explain that the filter takes as the
/// climb rate it missed, m/s: a smaller error the blind descent rides out, and the slope of
/// a window of 0.2 s on a noisy barometer is known to a few tenths of a metre a second only
/// (at 3 of its standard errors, a window's 0.58 m/s of noise put a right descent of 0.6 m/s
/// to rest 0.4 m up, and it struck at 1.19 m/s: verify seed 517204117, flight 1101).
pub(super) const RECKON_SLOPE_MIN_M_S: f32 = 1.0;
pub(super) const RECKON_FIT_RMS_M: f32 = 0.5;
/// ... and the line's slope is taken less this many of its standard errors.
pub(super) const RECKON_FIT_SIGMAS: f32 = 3.0;

/// Time constant of the attitude estimate's accelerometer correction on the ground, s.
pub(super) const ATTITUDE_TAU_GROUND_S: f32 = 2.0;

/// ... and in flight, s (see [`FlightController::on_sensor`]'s estimator step).
pub(super) const ATTITUDE_TAU_FLYING_S: f32 = 20.0;

impl BaroResync {
    /// Watches the barometer for a step of the sensor in flight ([`BaroResync::step_m`]):
    /// whether this sample, whose mean with the one before is at `mean` m (`NaN` for none),
    /// is to be refused as part of one. `filter`: the altitude filter's altitude, m, and the
    /// motion it expects over the step, m, in flight with the filter running (`None`
    /// otherwise); `threshold`: a step's least size, m.
    pub(super) fn step(
        &mut self,
        mean: f32,
        filter: Option<(f32, f32)>,
        threshold: f32,
        dt: f32,
    ) -> bool {
        let Some((filter_alt, moved)) = filter else {
            self.step_m = None;
            self.mean_m = [None; 2];
            return false;
        };
        // The detector watches the mean of the last two samples (`NaN` until two are known),
        // and its change over two samples: a reading that alternates on every sample is no
        // step there (watched sample by sample, its every other edge started a hold, the
        // filter took only the samples of one side, and the estimate read 2.3 m high at a
        // 10,000 m field: a landing at 1.9 m/s on spikes of 8 Pa), and a step shows whole one
        // sample after it began.
        let older = self.mean_m[1].unwrap_or(f32::NAN) + 2.0 * moved;
        let change = mean - older;
        if change.abs() > threshold {
            if self.step_m.is_none() {
                self.step_m = Some((older - filter_alt, change.abs()));
            }
        } else if change.is_finite() {
            let alpha = clamp(dt / BARO_DIFF_TAU_S, 0.0, 1.0);
            self.diff_ms_m2 += (change * change - self.diff_ms_m2) * alpha;
        }
        self.mean_m = [mean.is_finite().then_some(mean), self.mean_m[0]];
        match self.step_m {
            Some((before, step)) if (mean - filter_alt - before).abs() > 0.5 * step => true,
            Some(_) => {
                self.step_m = None;
                false
            }
            None => false,
        }
    }
}

impl FlightController {
    pub(super) fn estimate(&mut self, s: &SensorFrame, baro_ok: bool, dt: f32) {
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
        if let Some((bias, sd)) = self.accel_bias_kept.take() {
            self.altitude.reseat_bias(bias, sd);
        }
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
    pub(super) fn estimate_without_imu(&mut self, s: &SensorFrame, baro_ok: bool, dt: f32) {
        let modelled = self.modelled_accel_m_s2;
        let accel_up = if self.weight.stood_on_legs() && (!baro_ok || self.baro.failed()) {
            // A take-off the sensors watched on its legs and never saw leave the ground, with
            // neither sensor now, stands there still, as in a silence (`control_sensorless`):
            // the thrust model, which knows no ground, would move it (told a thrust gain 20
            // times its own, a machine idling on its legs for 2 s of its take-off reckoned a
            // climb of 124 m/s through a loss of every sensor, and with the barometer failed
            // against that it never disarmed: verify seed 6, flight 189). Not one whose sensors
            // went with the take-off (they could not see it lift: held still, and its motors
            // idled or disarmed on the legs, such a machine was disarmed 0.12 m up at 1 m/s, an
            // outside tester), nor with the barometer, which shows the climb.
            let h = self.altitude.altitude_m();
            self.altitude.set_state(h, 0.0, self.altitude.bias_m_s2());
            0.0
        } else if modelled.is_finite() {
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
        if self.imu_lost {
            // Through an outage the filter's bias state learns the model's error from the
            // barometer (kept as the accelerometer's, the error stayed in the climb rate: a
            // machine sinking at 0.7 m/s on a thrust model 3 % strong read 0.3, and touched
            // down at 0.56 m/s; verify seed 1224001, flight 124). The accelerometer's bias is
            // kept for its return.
            if self.accel_bias_kept.is_none() {
                self.accel_bias_kept =
                    Some((self.altitude.bias_m_s2(), self.altitude.bias_sd_m_s2()));
                self.altitude.reseat_bias(0.0, MODEL_ERROR_SD_M_S2);
            }
            self.altitude
                .predict_with(accel_up, MODEL_ACCEL_SD_M_S2, MODEL_ERROR_WALK, dt);
        } else {
            self.altitude
                .predict(accel_up + self.altitude.bias_m_s2(), dt);
        }
        // A reading that stands still teaches the model's error nothing it can trust (frozen
        // as the IMU went, it taught the filter that a machine sinking at 1.5 m/s stood
        // still): the error is held through it. Not a quantized reading's stillness in slow
        // flight, which is its habit and a measurement: held through every run of repeats
        // of a 1.2 Pa quantum, the error a heavy F450 had learnt was half its own, the
        // estimate read a sink of 0.14 m/s as it hovered 0.37 m up, its landing stood there
        // for 5 s, the probe cut the thrust and it struck at 2.2 m/s (verify seed 43500194,
        // flight 3332).
        let held = (self.imu_lost
            && self.baro.unchanged_s() > MODEL_ERROR_STILL_S
            && self.baro.repeats_beyond_habit(MODEL_ERROR_STILL_ODDS))
        .then(|| (self.altitude.bias_m_s2(), self.altitude.bias_sd_m_s2()));
        self.estimate_vertical(s, baro_ok, accel_up, dt);
        if let Some((error, sd)) = held {
            self.altitude.reseat_bias(error, sd);
        }
    }

    /// The barometer's part of the estimate, after the prediction: its fault tracking, the
    /// blind descent's reading, the filter's correction and the air density.
    pub(super) fn estimate_vertical(
        &mut self,
        s: &SensorFrame,
        baro_ok: bool,
        accel_up: f32,
        dt: f32,
    ) {
        let filter = FilterNow {
            altitude_m: self.altitude.altitude_m(),
            climb_rate_m_s: self.altitude.climb_rate_m_s(),
            climb_sd_m_s: self.altitude.climb_sd_m_s(),
            bias_m_s2: self.altitude.bias_m_s2(),
        };
        let airborne = self.airborne();
        // Without this frame's IMU a frozen reading is found by its stillness (an IMU
        // failsafe's landing on a barometer that froze 1.5 s into it read the frozen height and
        // a sink of 1.5 m/s while the machine fell at 5 m/s, and struck at 5.3: verify seed 5,
        // flight 466) and, away from the ground, by the thrust model's motion
        // (`VerticalAccel::Modelled`), as the filter moves on it: less the model's error it has
        // learnt through an outage, which is then its bias.
        let vertical = if !self.imu_missing {
            VerticalAccel::Measured(accel_up)
        } else if self.altitude.altitude_m() - self.home_msl_m > FROZEN_MODEL_ABOVE_AGL_M
            && !self.weight.stood_on_legs()
        {
            VerticalAccel::Modelled(if self.imu_lost {
                accel_up - self.altitude.bias_m_s2()
            } else {
                accel_up
            })
        } else {
            VerticalAccel::Unknown
        };
        self.baro.track(
            s.baro_pressure_pa.to_bits(),
            baro_ok,
            airborne,
            filter,
            vertical,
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
        if let Some(([h, v, bias], tolerance)) = self.baro.take_thawed() {
            // A short freeze that ended where the inertial solution says the machine is: the
            // filter, which followed the frozen reading, takes that solution, and the reading's
            // return is no step (its neighbours are the frozen samples).
            if (raw_alt_m - self.baro_resync.offset_m - h).abs() <= tolerance {
                self.altitude.set_state(h, v, bias);
                self.baro_median = Median3::default();
                self.baro_resync.prev_alt_m = None;
                self.baro_resync.last_alt_m = None;
                self.baro_resync.mean_m = [None; 2];
                log_info!("barometer moved again: a short freeze ended");
            }
        }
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
            let filter = (self.airborne() && self.altitude.is_initialised()).then(|| {
                (
                    self.altitude.altitude_m(),
                    self.altitude.climb_rate_m_s() * dt,
                )
            });
            let held = self.baro_resync.step(mean, filter, threshold, dt);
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
    pub(super) fn baro_step_threshold_m(&self) -> f32 {
        let rho_g = self.density_kg_m3 * G0;
        (BARO_STEP_PA / rho_g).at_least(BARO_STEP_RMS * sqrt(self.baro_resync.diff_ms_m2))
    }

    /// Follows the stretches flown with neither sensor (`unsensed_s`): `missing_s` is how long
    /// the IMU had been missing before this frame.
    pub(super) fn watch_unsensed(&mut self, imu_ok: bool, missing_s: f32, dt: f32) {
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
        if self.unsensed_s > 0.0 && self.baro.failed() {
            // The IMU is back from a stretch without either sensor: the filter's height and
            // climb rate are the thrust model's reckoning (a payload told half its weight read
            // a climb of 5.1 m/s that the machine, sinking, never flew; on its legs with the IMU
            // back the filter kept it, and the barometer, judged against it, was never taken
            // back: armed on the ground for 44 s). The climb rate is unknown, and the machine
            // is no higher than it was as the IMU went plus what its climb then could add.
            let [agl, climb] = self.imu_gone_at;
            let up = if agl.is_finite() { agl } else { 0.0 };
            let rate = if climb.is_finite() {
                climb.at_least(0.0)
            } else {
                0.0
            };
            self.reckoned_up_to_m =
                Some(up + rate * missing_s + RECKONED_MARGIN_M + RECKONED_MARGIN_SHARE * up);
            // The reckoning, on the weight the descent holds, drifts as its error in that
            // weight does (a few percent of a g), from a state the sensors knew.
            self.reckoned_near_m = RECKONED_NEAR_M
                + (0.5 * RECKONED_ACCEL_ERROR_M_S2 * missing_s
                    + RECKONED_SPEED_SHARE * if climb.is_finite() { climb.abs() } else { 0.0 })
                    * missing_s;
            // A stretch shorter than `UNSENSED_VOID_S` leaves the reckoning's climb rate near
            // enough to fly on, and the distance to judge a reading by: only the line
            // (`ReckonFit`) may take the barometer back then, not the first near reading (a
            // drop inside a loss of every sensor of 0.45 s, too short for the IMU failsafe and
            // never looked at so, climbed at 11 m/s to 108 m: an outside tester).
            self.reckoned_long = self.unsensed_s >= UNSENSED_VOID_S;
            if self.reckoned_long {
                self.climb_unknown = true;
            }
            self.reckon_fit = ReckonFit::default();
            self.late_return = BaroReturn::default();
            self.reckoned_stretch_s = missing_s;
            self.reckoned_from_agl_m = self.altitude.altitude_m() - self.home_msl_m;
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
    /// climbed (an offset that persists beyond that keeps it failed). A reading further off is
    /// taken back once its departure from the filter, the IMU back, shows a climb-rate error
    /// that explains the distance ([`ReckonFit`], `reckoning_explained`).
    pub(super) fn readmit_baro_afresh(&mut self, pressure_pa: f32, dt: f32) {
        let Some(up_to_m) = self.reckoned_up_to_m else {
            return;
        };
        if !self.baro.failed() {
            return;
        }
        let alt = self.baro_table.altitude_for_pressure(pressure_pa) - self.baro_resync.offset_m;
        let agl = alt - self.home_msl_m;
        // Nor a reading the very one it was before (a freeze that failed the barometer, then
        // an IMU glitch of 0.21 s: taken back frozen, the landing on it touched down at
        // 1.21 m/s).
        let unchanged = self.baro_last_bits == Some(pressure_pa.to_bits());
        // Nor one far from the reckoned height after a short stretch (an offset of -100 Pa
        // that began inside 2 s without either sensor was taken back 8.3 m high, within the
        // height the machine could reach, and the landing on it struck at 2.0 m/s).
        let departure = alt - self.altitude.altitude_m();
        let far = departure.abs() > self.reckoned_near_m;
        let line = self.reckon_fit.push(departure, !unchanged, dt);
        // Only soon after the return, as the line: later, the filter's own drift (the
        // reckoning's climb-rate error, carried on) can meet an offset the first readings
        // showed far (one of -150 Pa begun in 0.9 s without either sensor in a climb, 12.5 m
        // high, was met 22 s later by a filter drifting at 0.38 m/s, taken back, and the landing
        // on it struck at 2.0 m/s: an outside tester, twenty-seventh session).
        let soon = self.reckon_fit.since_s() <= crate::failsafe::RECKON_FIT_WITHIN_S;
        if self.reckoned_long
            && soon
            && !unchanged
            && !far
            && (-RECKONED_BELOW_M..=up_to_m).contains(&agl)
        {
            // Its climb rate unknown (the reckoned one is no guess; the barometer with the
            // accelerometer finds the true one within a second), started now on this reading:
            // the freeze detector takes its reference from the filter (waiting for the sample,
            // its reckoned climb of 5.1 m/s on the legs failed the barometer again in 0.4 s).
            self.take_back_afresh(alt, None, pressure_pa.to_bits());
            self.late_return = BaroReturn::default();
            // A reading above the reckoning is either the reckoning low or an offset as large
            // (one of -60 Pa begun in 3 s without either sensor, 4.9 m high, was landed on as
            // sure past the 4 m margin and struck at 0.61 m/s: an outside tester): the height
            // is unsure by all of it.
            self.height_unsure_m = self.height_unsure_m.at_least(departure);
            return;
        }
        if self.reckoned_long && !soon {
            // Later, a reading near the reckoning (a fault that ended after the stretch) is
            // taken back once it has moved as the filter does for `BARO_RETURN_S`, as a
            // barometer that returns, its level allowed as far off as the first reading's.
            let step_m = self.baro_step_threshold_m();
            let back = self.late_return.step_within(
                alt,
                self.altitude.altitude_m(),
                step_m,
                self.reckoned_near_m,
                dt,
            );
            if back.is_some() && (-RECKONED_BELOW_M..=up_to_m).contains(&agl) {
                let climb = self.altitude.climb_rate_m_s();
                self.take_back_afresh(alt, Some(climb), pressure_pa.to_bits());
                self.late_return = BaroReturn::default();
                self.height_unsure_m = self.height_unsure_m.at_least(departure);
                return;
            }
        }
        let Some(line) = line else {
            return;
        };
        if let Some(climb) = self.reckoning_explained(line, up_to_m) {
            self.take_back_afresh(alt, Some(climb), pressure_pa.to_bits());
        } else if line.rms_m <= self.reckon_fit_noise_m()
            && line.rate_m_s.abs()
                > RECKON_SLOPE_MIN_M_S.at_least(RECKON_FIT_SIGMAS * line.rate_sd_m_s)
        {
            // A line the reckoning cannot explain (an offset that began in the stretch, or a
            // height out of reach) keeps the barometer failed, but its slope is still the climb
            // rate the reckoning missed, as an offset moves no reading's changes: the filter
            // takes it, and the climb rate is known again. (Left unknown, a payload dropped
            // with an offset of -1,155 Pa in one loss of every sensor left the filter reading a
            // sink of 1 m/s as the machine climbed at 2.4; the blind descent climbed 3 m over
            // what was asked and struck at 6.4 m/s: an outside tester.)
            let h = self.altitude.altitude_m();
            let v = self.altitude.climb_rate_m_s() + line.rate_m_s;
            self.altitude.set_state(h, v, self.altitude.bias_m_s2());
            self.climb_unknown = false;
        }
    }

    /// The residuals about a [`ReckonLine`] that are a sensor's, m: `RECKON_FIT_RMS_M`, or the
    /// barometer's own noise if larger.
    fn reckon_fit_noise_m(&self) -> f32 {
        RECKON_FIT_RMS_M.at_least(2.0 * sqrt(0.5 * self.baro_resync.diff_ms_m2))
    }

    /// The climb rate to start again at, m/s, if the line the barometer's departure drew since
    /// the IMU's return is one the reckoning's own error explains: the departure then within
    /// the distance that error's climb rate (the line's slope, less three of its standard
    /// errors) could have opened over the stretch (`reckoned_stretch_s`) plus
    /// `RECKONED_NEAR_M` (not `reckoned_near_m`, the first reading's allowance, which grows with
    /// the stretch for an error the slope now shows), the height then one the machine could be
    /// at (`up_to_m`, raised by that climb over the stretch), and the barometer's residuals
    /// about the line those of a sensor (`RECKON_FIT_RMS_M`, and its own noise).
    fn reckoning_explained(&self, line: ReckonLine, up_to_m: f32) -> Option<f32> {
        let sure = (line.rate_m_s.abs() - RECKON_FIT_SIGMAS * line.rate_sd_m_s).at_least(0.0);
        let opened = sure * self.reckoned_stretch_s.at_least(0.0);
        let (lo, hi) = if line.rate_m_s >= 0.0 {
            (-RECKONED_NEAR_M, opened + RECKONED_NEAR_M)
        } else {
            (-opened - RECKONED_NEAR_M, RECKONED_NEAR_M)
        };
        let agl_then = self.reckoned_from_agl_m + line.at_return_m;
        let up_to = up_to_m + if line.rate_m_s > 0.0 { opened } else { 0.0 };
        let fits = line.rms_m <= self.reckon_fit_noise_m()
            && (lo..=hi).contains(&line.at_return_m)
            && (-RECKONED_BELOW_M..=up_to).contains(&agl_then);
        fits.then(|| self.altitude.climb_rate_m_s() + line.rate_m_s)
    }

    /// The barometer taken back after a stretch without either sensor, on the reading `alt`
    /// (m, its offset removed), at `climb` (m/s; `None`: unknown).
    fn take_back_afresh(&mut self, alt: f32, climb: Option<f32>, bits: u32) {
        self.reckoned_up_to_m = None;
        self.baro_median = Median3::default();
        let reckoned = self.altitude.climb_rate_m_s();
        let bias = self.altitude.bias_m_s2();
        self.readmit_baro(0.0, climb);
        self.altitude.update_baro(alt);
        self.height_unsure_m = UNSURE_MARGIN_M;
        // Until the reading moves, a freeze is judged from the reckoning (a frozen reading
        // would teach the restarted filter that the machine stands still), if it knows the
        // climb rate well enough to be worth more than rest: after 24 s with neither sensor,
        // its allowance of 12 m/s let a reading frozen through the stretch stand for 3 s, and
        // the landing on it struck at 7 m/s (verify seed 2412263, flight 1914).
        let error = RECKONED_ACCEL_ERROR_M_S2 * self.reckoned_stretch_s.at_least(0.0)
            + RECKONED_SPEED_SHARE * reckoned.abs();
        if climb.is_none() && reckoned.is_finite() && error <= RECKONED_FROM_MAX_ERROR_M_S {
            self.baro.reckoned_from(bits, alt, reckoned, error, bias);
        } else if climb.is_none() {
            self.baro.unknown_from_here();
        }
    }

    /// A failed barometer back ([`BaroReturn`]): the altitude filter starts again on it, at
    /// `climb_m_s` (the climb rate the inertial solution holds; `None`, unknown); a blind descent becomes the
    /// failsafe's landing on the barometer (the mode stays `Failsafe`), and the land detector
    /// no longer flies blind.
    pub(super) fn readmit_baro(&mut self, offset_m: f32, climb_m_s: Option<f32>) {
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
}
