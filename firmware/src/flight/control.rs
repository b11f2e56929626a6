//! The control step: the vertical target each mode flies, the altitude cascade, a blind
//! descent's thrust, the attitude loop, the mixer, and a silence flown on the board's clock.

use super::*;
use crate::math::Bounds;

/// The braking a landing's climb-rate loop may ask for, m/s^2.
pub(super) const LANDING_MAX_ACCEL_UP_M_S2: f32 = G0;

/// Altitude error under which take-off becomes hold, m.
pub(super) const TAKEOFF_DONE_M: f32 = 0.2;

/// The least descent rate of a landing on a barometer taken back with nothing to check it
/// against, m/s (`UNSURE_MARGIN_M`, `crate::flight::estimate`).
pub(super) const UNSURE_DESCENT_M_S: f32 = 0.4;

/// Final descent rate of a landing, m/s.
pub(super) const TOUCHDOWN_RATE_M_S: f32 = 0.15;

/// How much further a landing without the IMU looks ahead on its sink, s.
pub(super) const NO_IMU_AHEAD_S: f32 = 0.5;

/// The band of that share (the inflow model's, otherwise).
pub(super) const BLIND_SHARE_BAND: (f32, f32) = (0.88, 0.985);

/// Most angular acceleration the attitude integrals may ever command, rad/s^2.
pub(super) const MAX_INTEGRAL_RAD_S2: f32 = 1_000.0;

/// Time in the air after which a frame without the IMU is predicted on the weight the
/// accelerometer measured rather than on the mass told (`modelled_accel_m_s2`), s: four of the
/// average's time constants.
pub(super) const MEASURED_WEIGHT_AFTER_S: f32 = 4.0 * RESEAT_TAU_S;

/// The shares of the measured weight the model's (mass and loop integral) is held within for
/// that prediction.
pub(super) const MEASURED_WEIGHT_BAND: (f32, f32) = (0.9, 1.1);

/// Interval of the altitude integral's history a blind descent's reference is taken from, s.
pub(super) const INTEGRAL_SAMPLE_S: f32 = 0.5;

/// ... of a steady climb, the specific force within this share of gravity (a gust's updraft
/// carried a take-off faster than its thrust could, the inflow taken at that rate made the
/// rotors look weak, and a machine told right was held at 7.5 m of its 89 m).
pub(super) const FULL_THRUST_STEADY: f32 = 0.01;

/// The attitude loop's natural frequency times the motors' time constant (rad): 12 rad/s at
/// 40 ms, the F450's.
pub(super) const ATTITUDE_LAG_WN: f32 = 0.48;

/// Fastest natural frequency of the attitude loop, rad/s.
pub(super) const ATTITUDE_WN_MAX_RAD_S: f32 = 30.0;

impl FlightController {
    /// The inflow factor the climb-rate loop flies on: at the climb rate flown or the one
    /// asked for, whichever is nearer rest (none when they differ in sign). The rotors' inflow
    /// goes with the air through them, the estimate with the ground: in a downdraft the machine
    /// sinks faster than asked with the air, the model at the measured rate took the rotors for
    /// stronger the faster it sank, and the loop gave less thrust as it fell (a landing in
    /// gusts of 15 m/s touched down at 4 m/s); in an updraft, alike, it climbed on.
    pub(super) fn control_inflow_factor(&self, mass_kg: f32) -> f32 {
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
    pub(super) fn blind_share(&self, mass_kg: f32) -> f32 {
        let gain = self.inflow_at(mass_kg, -crate::blind::TARGET_RATE_M_S);
        if gain > 1.001 {
            clamp(1.0 / gain, BLIND_SHARE_BAND.0, BLIND_SHARE_BAND.1)
        } else {
            BLIND_DESCENT_SHARE
        }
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
    pub(super) fn control_sensorless(&mut self, dt: f32) {
        if self.motors_on_ground() {
            return;
        }
        let target = match self.mode {
            _ if !self.weight.left_ground() => {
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
            FlightMode::Disarmed | FlightMode::Preflight => return,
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
        self.attitude_ctl.hold_trim();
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

    /// The descent rate of a landing: half the height a second, never faster than the machine
    /// can brake to the final rate with half its thrust margin (a heavy machine near its ceiling
    /// cannot stop a fast descent), nor than `max_descent_rate`, nor slower than the final rate.
    ///
    /// The law is applied at the height the machine will have reached when the climb-rate loop
    /// has followed (its time constant, `1 / climb_p`, ahead): at the lowest climb gain allowed
    /// (1/s) the loop lagged the law by a second, and the machine touched down at 0.55 m/s.
    /// (Feeding the law's rate of change forward as an acceleration, tried as well, made gusty
    /// landings worse: 90 failing flights of 2,000 against 75 without it.)
    pub(super) fn descent_rate(&self) -> f32 {
        let (_, climb_p, _) = if self.imu_missing {
            stable_gains(&self.params)
        } else {
            landing_gains(&self.params)
        };
        // Without the IMU the climb rate is the barometer's, a fraction of a second late:
        // looked further ahead by that.
        let ahead_s =
            1.0 / climb_p.at_least(0.1) + if self.imu_lost { NO_IMU_AHEAD_S } else { 0.0 };
        let sink = self.altitude.climb_rate_m_s().at_most(0.0);
        // A height that nothing could check is flown as the lowest it may be (an offset of 40 Pa
        // that began as both sensors went, taken back 3.4 m high, came down at the rate for
        // that height and struck at 2.0 m/s).
        let agl = (self.altitude.altitude_m() - self.home_msl_m + sink * ahead_s
            - self.height_unsure_m)
            .at_least(0.0);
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
            .at_most(braking)
            .at_most(self.params.max_descent_rate_m_s);
        let floor = if self.height_unsure_m > 0.0 {
            UNSURE_DESCENT_M_S
        } else {
            TOUCHDOWN_RATE_M_S
        };
        rate.at_least(floor)
    }

    /// The motors of a machine not flying: off disarmed, idle armed on the ground. Whether it
    /// is so (nothing else to control).
    fn motors_on_ground(&mut self) -> bool {
        self.motor = match self.mode {
            FlightMode::Disarmed => [0.0; 4],
            FlightMode::Preflight => [IDLE_COMMAND; 4],
            _ => return false,
        };
        true
    }

    pub(super) fn control(&mut self, dt: f32) {
        if self.motors_on_ground() {
            return;
        }
        let target = match self.mode {
            FlightMode::Disarmed | FlightMode::Preflight => return,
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
        // A landing on the IMU flies at least the landing's climb gain; without it the climb
        // rate is the barometer's, late, and a higher gain struck an IMU failsafe's landing at
        // a 9,000 m field at 1.6 m/s (`an_imu_glitch_at_take_off_is_no_lack_of_thrust.toml`).
        let (altitude_p, climb_p, climb_i) = if matches!(target, VerticalTarget::Altitude(_)) {
            stable_gains(p)
        } else if self.imu_missing {
            landing_gains_without_imu(p)
        } else {
            landing_gains(p)
        };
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
            // With the IMU lost too, the weight of slow flight (`slow_weight_n`, which leaves
            // out the transients: a landing's start, its thrust cut to half, had left none of
            // the hover's), wherever the machine is going: in a climb the body's drag counts
            // as weight, and a thrust held too high sinks too slowly for a descent that no
            // sensor can end; in a fast descent it counts against it (an F450 that lost both
            // sensors landing at 2 m/s held the weight measured there, 3.6 % light, and touched
            // down at 1.03 m/s; verify seed 5, flight 840). Without slow flight, in a fast
            // descent the weight measured in it, which errs toward a faster descent that ends
            // on the ground, or else the reference.
            let descending = self.weight.climb_lp_m_s() < -RESEAT_MAX_RATE_M_S;
            let weight = if self.imu_missing {
                self.weight.slow_weight_n(g, AIR_LP_MIN_S).or_else(|| {
                    descending
                        .then(|| self.weight.weight_n(g, AIR_LP_MIN_S))
                        .flatten()
                })
            } else {
                self.weight.weight_n(g, AIR_LP_MIN_S)
            };
            let lost_imu_n = weight.map_or(reference_n, |w| w * self.blind_share(mass));
            // The mass that thrust carries, in the thrust model's units (the weight meter's).
            let lost_imu_kg = weight.map_or(mass, |w| w / g);
            let lost_imu_share = self.blind_share(lost_imu_kg);
            let measured_ref_n = if self.imu_missing || self.climb_unknown {
                f32::NAN
            } else {
                weight.map_or(f32::NAN, |w| w * self.blind_share(mass))
            };
            let carried = if self.blind.is_none() {
                core::mem::take(&mut self.blind_carried_s)
            } else {
                0.0
            };
            // The share that carries the weight at the target rate, at the mass weighed.
            let weighed_kg = self.weight.mass_kg();
            let weighed_share = if !self.imu_missing && weighed_kg.is_finite() && weighed_kg > 0.0 {
                self.blind_share(weighed_kg)
            } else {
                f32::NAN
            };
            let known_share = self.blind_share(mass);
            let descent = self.blind.get_or_insert_with(|| {
                let mut d = BlindDescent::new(agl)
                    .with_mass(mass)
                    .with_empty(self.params.mass_kg);
                d.carry(carried);
                d
            });
            // Held at once only while the loop has nothing to fly on: not once the IMU is back
            // after its failsafe, the climb rate known (held so, a descent handed a sink of
            // 2.4 m/s 4.6 m up braked on the gust term alone and struck at 1.33 m/s; an
            // outside tester).
            if ((self.imu_lost && self.imu_missing) || self.climb_unknown) && descent.calibrating()
            {
                descent.hold_now(lost_imu_n, lost_imu_kg, lost_imu_share);
            }
            if self.imu_missing {
                descent.unsensed(agl);
            }
            descent.measured_reference(measured_ref_n);
            descent.inflow_share(weighed_share, known_share);
            // The inertial height and how well the filter knows the climb rate (the flare).
            if self.imu_missing || self.climb_unknown {
                descent.height(f32::NAN, f32::NAN);
            } else {
                descent.height(agl, self.altitude.climb_sd_m_s());
            }
            // Without this frame's IMU the filter's climb rate and the specific force are the
            // thrust model's own: no measurement to trim on.
            let climb = if self.imu_missing || self.climb_unknown {
                f32::NAN
            } else {
                self.altitude.climb_rate_m_s()
            };
            let measured_kg = if self.imu_missing {
                f32::NAN
            } else {
                self.weight.mass_kg()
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
        let measured_weight_n = self.weight.weight_n(
            local_gravity(self.altitude.altitude_m()),
            MEASURED_WEIGHT_AFTER_S,
        );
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
        self.held_lift_n = weight_n
            .filter(|w| w.is_finite() && *w > 0.0 && !(landing && self.land.suspects_ground()))
            .map(|w| (out.thrust_n * tilt, w));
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
        let authority = self.params.arm_length_m * rotor_max / ixx.at_least(iyy).at_least(1e-6);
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
            ATTITUDE_LAG_WN / self.params.motor_time_constant_s.at_least(1e-3),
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
            self.attitude_ctl.hold_trim();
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
        // While the land detector probes the ground, the attitude gives way with the thrust
        // (ArduPilot lowers its attitude's priority in the mix once a landing may be complete):
        // on its legs the machine cannot turn, and the mixer, which keeps the attitude's
        // authority over the collective, raised one side to full command against an attitude
        // a link silence had left wrong, tipped the machine over its legs and back, and the
        // fall of each rock ended the probe (a 3 s lockstep silence at 10 m hopped on the
        // ground for 100 s, never disarmed). In the air the probe reads the fall and ends
        // within a fifth of a second, and the torques come back with the thrust.
        let torques = if landing && share < 1.0 {
            torques.map(|t| t * share)
        } else {
            torques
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
            && self.weight.steady(FULL_THRUST_STEADY)
            && {
                let force = self.weight.force_m_s2();
                let mut measured_kg = mass;
                for _ in 0..3 {
                    measured_kg = full_n * self.inflow_at(measured_kg, climb) / force;
                }
                full_n < self.params.service_margin * measured_kg * local_gravity(here)
            };
        if self.guard.full_thrust(short, here, dt) {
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
                    baro_level_m: self.baro_rate.level_m(),
                    dt_s: dt,
                };
                if self.land.update(&input) {
                    self.disarm_landed();
                }
            }
            _ => {}
        }
    }
}
