//! What the machine weighs, as its sensors measure it: the thrust model's thrust over the specific
//! force, low-passed from a lift-off they show, the hover-thrust estimator's samples, and the
//! altitude loop's integral seated on that weight when a landing or a silence begins.

use super::*;
use crate::math::Bounds;

/// Largest vertical acceleration (specific force off 1 g, m/s^2) at which a landing's start may
/// take the measured model error into the integral (the thrust model's thrust over the
/// specific force measures the mass whatever the acceleration, but a gust's unmodelled inflow
/// would be taken for weight). At 1 m/s^2, a take-off told 83 % light and landed at once, still
/// gaining 1.4 m/s a second, began its descent on the mass it was told and touched down at
/// 0.94 m/s (`a_take_off_told_light_that_lands_at_once.toml`); at 2 m/s^2, an F450 told 28 %
/// light, landed 0.3 s after lift-off while still gaining 3.2 m/s a second, touched down at
/// 0.55 m/s (verify seed 7, flight 1629).
pub(super) const RESEAT_MAX_ACCEL_M_S2: f32 = 3.5;

/// A climb rate, m/s (low-passed over [`RESEAT_TAU_S`]), that shows the machine off its legs
/// below the 5 cm a seat on the weight otherwise needs: a take-off told 0.78 kg light, rising
/// at 0.13 m/s, was landed 4 cm up; its integral, still catching up, held 13 N of its 22, and it
/// touched down at 0.52 m/s (verify seed 3, flight 1145).
pub(super) const SEAT_LIFTED_CLIMB_M_S: f32 = 0.05;

/// A climb rate, m/s (low-passed), or a height, m, at which the machine has left the ground
/// for a silence's sake, as it has once its thrust carries its weight
/// (`FlightController::control_sensorless`; idle 4 cm up and climbing at 0.47 m/s, a machine
/// coasted up and fell back at 1.06 m/s).
pub(super) const LEFT_GROUND_CLIMB_M_S: f32 = 0.1;
pub(super) const LEFT_GROUND_AGL_M: f32 = 0.3;

/// A climb rate, m/s (low-passed over [`RESEAT_TAU_S`]), that shows the machine in the air
/// whatever its thrust and mass read (`WeightMeter::step`).
pub(super) const CLEARLY_FLYING_CLIMB_M_S: f32 = 1.0;

/// How long the sensors must have watched a take-off on its legs, s, before a loss of both
/// takes it for still there (`WeightMeter::stood_on_legs`): a lift-off shows within a few
/// tenths of a second of happening.
pub(super) const LEGS_SEEN_S: f32 = 1.0;

/// Upward acceleration, m/s^2 (the specific force over 1 g), that shows a machine off its
/// legs: there the ground can only push, so a specific force above 1 g is the thrust's alone.
pub(super) const OFF_LEGS_ACCEL_M_S2: f32 = 0.3;

/// Largest acceleration (the specific force off 1 g, m/s^2) of a sample of slow flight
/// ([`WeightMeter::slow_weight_n`]): the thrust model errs most in a transient (the motors'
/// lag), and a landing's start, its thrust cut to half to begin the descent, is slow flight
/// for a moment.
pub(super) const SLOW_MAX_ACCEL_M_S2: f32 = 3.0;
/// The ground carries part of the weight when the thrust model's thrust over the specific
/// force (the mass it measures) is below this share of the flying mass: in the air the two
/// agree whatever the manoeuvre (the specific force along the thrust axis is thrust over mass),
/// on the legs the ground holds what the rotors do not and the accelerometer still reads 1 g.
pub(super) const GROUND_CARRIES_SHARE: f32 = 0.85;

/// The airspeed a hover is taken to see gusts at, m/s (it drifts with the wind).
pub(super) const GUST_AIRSPEED_M_S: f32 = 1.0;

/// Longest correlation time taken for the hover estimator's gusts, s.
pub(super) const GUST_CORRELATION_MAX_S: f32 = 300.0;

/// How long the altitude filter must have run since its last start before its samples feed
/// the hover-thrust estimator, s: a start takes the climb rate as rest or a guess, known to
/// 2 m/s (a lockstep gap shorter than the link timeout held a landing's braking thrust while
/// the machine fell; restarted, the filter read a sink of 0.06 m/s at 7, the samples of that
/// free fall taught the estimator a third of the mass, and the machine, braking on it at two
/// thirds of its weight, struck the ground at 6.9 m/s: an outside tester, eighteenth session).
pub(super) const HOVER_SETTLE_S: f32 = 1.0;

/// Height above the take-off point below which hover samples are not used (ground effect), m.
pub(super) const HOVER_MIN_AGL_M: f32 = 1.0;

/// Climb rate above which hover samples are not used, m/s: the thrust model carries the rotors'
/// inflow; the body's drag at 2 m/s is about 1 % of the hover thrust (a machine told light that
/// climbed through its whole take-off faster than 0.5 m/s never learnt its mass).
pub(super) const HOVER_MAX_RATE_M_S: f32 = 2.0;

/// ... and while the specific force is within this share of gravity: a machine braking hard
/// passes through a slow climb rate too, on a thrust far from the hover's, where any error of
/// the motor-lag model is most of the thrust (braking from a 4 m/s climb at idle, the estimator
/// took 1.89 kg for 0.82 kg, and the machine fell to the ground at 9.6 m/s).
pub(super) const HOVER_MAX_ACCEL_SHARE: f32 = 0.3;

/// A climb this much faster than the loop asks, m/s, held for [`RUNAWAY_AFTER_S`], is a mass
/// the hover estimator has not learnt, and its samples are taken at any climb rate: a 5-inch
/// that dropped 3 kg of its 3.5 kg in a hover climbed at 2.6 m/s on the loop's lowest thrust,
/// above the sample gate's 2 m/s, learnt nothing and never landed (an outside tester: 183 m up
/// in `land`). Its samples are taken with the mixer saturated too (the loop's lowest thrust
/// saturates it there). The body's drag at such a rate is a few percent of the thrust; the
/// mass was wrong by a factor of seven.
pub(super) const RUNAWAY_MARGIN_M_S: f32 = 1.0;

/// See [`RUNAWAY_MARGIN_M_S`], s.
pub(super) const RUNAWAY_AFTER_S: f32 = 1.0;

/// Fastest climb a runaway's samples are taken at, m/s (past it the rotors' inflow leaves
/// them little thrust to measure by). At 10 m/s, a 5-inch that dropped 6 kg of its 6.5 kg in
/// its take-off climbed at 10.7 m/s on the loop's lowest thrust for the mass it no longer had,
/// learnt nothing, and flew away to 1,475 m in `land` (an outside tester, twenty-fifth
/// session). The body's drag at such a rate makes the mass learnt heavier, not lighter: the
/// loop's lowest thrust then still falls most of the way, and the rest is learnt slower.
pub(super) const RUNAWAY_MAX_RATE_M_S: f32 = 30.0;

/// The loop's integral carries a weight the machine no longer has (a payload dropped) when it is
/// above the integral the weight meter measures by this share of gravity ...
pub(super) const DROP_EXCESS_SHARE: f32 = 0.15;
/// ... while the machine climbs faster than the loop asks, and than a standstill, by this
/// much, m/s (a landing's start asks a descent the machine has not yet begun: with the meter
/// measuring through it, the seat cut a plain landing's thrust, and it touched down at
/// 0.56 m/s) ...
pub(super) const DROP_CLIMB_MARGIN_M_S: f32 = 0.3;
/// ... for this long, s: the integral is then seated on the weight measured. (Unwound by the
/// loop's integral gain alone, a heavy machine told 1.2 kg light that dropped 1.2 kg as it
/// touched down bounced to 1 m, and came down again at 0.14 m/s, the integral still carrying
/// 0.2 g of the weight gone 3 s later; not down by I3's limit, verify seed 8137130, flight
/// 3622. The hover estimator, which re-seats on a mass re-learnt by a fifth, learns only in
/// slow, steady flight, after the climb the drop began.) In steady flight the loop's integral
/// and the meter's share the thrust model's errors and agree; they part only when the mass
/// changes or in a transient, which the climb condition and the meter's own acceleration limit
/// leave out.
pub(super) const DROP_AFTER_S: f32 = 0.2;
/// The fastest climb at which that seat is made, m/s: the body's drag then counts as weight,
/// so the weight measured errs heavy, and the seat cuts less thrust than the drop took off.
/// (Held to a landing's seat's 1.5 m/s, a 5-inch that dropped 3 kg of its 4 kg in a loss of
/// every sensor braked from 7 m/s on the loop's lowest thrust for the mass it no longer had, a
/// quarter of its weight: 7 m more before it stopped, past I2's limit; an outside tester.)
pub(super) const DROP_SEAT_MAX_RATE_M_S: f32 = 20.0;
/// ... and the largest acceleration (the specific force off 1 g), m/s^2: braking on a thrust
/// below the weight, the drag in the climb is most of the specific force's fall, and it too
/// makes the weight measured heavier (with the landing's 3.5, that 5-inch, braking at 4 m/s^2
/// of specific force, was never seated). A machine told twelve times its mass takes off at
/// 1.7 g of specific force on the loop's lowest thrust: at 8, the low-pass, still holding
/// the lift-off's surge, waited 0.5 s for it, and an fpv5-6s told 6 kg and asked for 0.5 m
/// climbed to 4.3 m (an outside tester); at 12, 2.5 m.
pub(super) const DROP_SEAT_MAX_ACCEL_M_S2: f32 = 12.0;

/// One step's sample for the [`WeightMeter`].
#[derive(Clone, Copy, Debug)]
pub(super) struct WeightSample {
    /// The thrust model's thrust of the lagged commands, with the rotors' inflow, N.
    pub(super) thrust_n: f32,
    /// The body-z specific force, m/s^2.
    pub(super) force_m_s2: f32,
    /// The altitude filter's climb rate, m/s, and height above the take-off point, m.
    pub(super) climb_m_s: f32,
    pub(super) agl_m: f32,
    /// Armed and in a flying mode.
    pub(super) airborne: bool,
    /// The thrust carries the weight on the mass flown ([`GROUND_CARRIES_SHARE`]).
    pub(super) carried: bool,
}

/// What the machine weighs, as its sensors measure it: the thrust model's thrust and the
/// body-z specific force, low-passed over [`RESEAT_TAU_S`] from a lift-off the sensors show,
/// their ratio being the mass whatever the manoeuvre (but for drag and gusts' inflow). What a
/// landing's start or a silence seats the altitude loop's integral on, what a blind descent
/// without the IMU holds, and whether the ground carries part of the weight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct WeightMeter {
    /// Thrust, N, and specific force, m/s^2, low-passed since lift-off.
    air: [f32; 2],
    /// How long the thrust has carried the weight by itself (the ground carrying none of it),
    /// s; `air` starts again when this does.
    air_s: f32,
    /// As `air`, but on the samples of slow flight alone (climb and descent within
    /// [`RESEAT_MAX_RATE_M_S`]), and how long it has had them, s: the weight a blind descent
    /// with neither sensor holds. The body's drag, which the thrust model does not know, counts
    /// as weight in a fast climb (an F450's at 4 m/s is 6 % of it, a 5-inch's 4 %): held on
    /// the weight measured as a take-off braked from 4 m/s, a 5-inch that lost both sensors
    /// sank at 0.11 m/s, not 0.6.
    slow: [f32; 2],
    slow_s: f32,
    /// The filter's climb rate low-passed as `air` is, m/s: the flight that weight was
    /// measured in.
    climb_lp_m_s: f32,
    /// Whether the sensors have seen the machine leave the ground since it armed (its thrust
    /// carrying its weight, climbing at [`LEFT_GROUND_CLIMB_M_S`], or [`LEFT_GROUND_AGL_M`] up).
    left_ground: bool,
    /// How long the sensors have watched it in a flying mode without seeing that, s.
    legs_s: f32,
}

impl WeightMeter {
    /// Armed: the machine has not left the ground yet.
    pub(super) fn arm(&mut self) {
        self.left_ground = false;
        self.legs_s = 0.0;
    }

    /// One step's sample.
    pub(super) fn step(&mut self, x: &WeightSample, dt: f32) {
        let alpha = clamp(dt / RESEAT_TAU_S, 0.0, 1.0);
        let (thrust, force) = (x.thrust_n, x.force_m_s2);
        // Carried by its thrust on the mass it flies on, and off its legs by what the sensors
        // show: accelerating upward, a climb, or a height. On the mass alone, a payload told
        // light counted the legs' samples as the air's (the specific force is 1 g there, the
        // thrust below the weight), the weight measured read light, and a silence 0.1 s
        // after lift-off flew on it: an F450 told 0.5 kg light struck at 1.76 m/s (an outside
        // tester, seventeenth session).
        let off_legs = force > G0 + OFF_LEGS_ACCEL_M_S2
            || self.climb_lp_m_s > SEAT_LIFTED_CLIMB_M_S
            || x.agl_m > 0.05;
        // Once in the air, the ground is judged against the weight measured there too: the
        // mass flown may be one the machine no longer has. (Judged on the mass flown alone, a
        // machine that had dropped a fifth of its mass was taken for one on its legs and never
        // weighed again: an F450 flown with `climb_i = 0` that dropped half its payload 0.27 m
        // up hovered 5 cm up for 17 s, an outside tester; one whose barometer came back after
        // a drop in a blind descent hovered 0.7 m up until I3's limit, verify seed 7, flight
        // 1726.)
        let own = self.air_s > 0.0
            && self.air[1] > 0.0
            && thrust >= GROUND_CARRIES_SHARE * force * self.air[0] / self.air[1];
        // And whatever the mass, a climb no machine on its legs reads: after a drop the mass
        // flown and the air's low-pass are the heavy machine's, the thrust the light one's
        // braking takes is below either, and judged on them alone the meter took a 5-inch
        // that had dropped 3 kg of its 4 kg, climbing at 7 m/s 12 m up, for one on its legs,
        // and never weighed it again (an outside tester).
        let climbing = self.climb_lp_m_s > CLEARLY_FLYING_CLIMB_M_S;
        let lifted =
            x.airborne && (((x.carried || own) && (self.air_s > 0.0 || off_legs)) || climbing);
        if lifted && self.air_s <= 0.0 {
            // Lift-off: the low-pass starts again on the air's samples alone.
            self.air = [thrust, force];
            self.slow = [thrust, force];
            self.slow_s = 0.0;
            self.climb_lp_m_s = x.climb_m_s;
        }
        if x.climb_m_s.is_finite() {
            self.climb_lp_m_s += (x.climb_m_s - self.climb_lp_m_s) * alpha;
        }
        self.air_s = if lifted { self.air_s + dt } else { 0.0 };
        if self.air_s > 0.0
            || self.climb_lp_m_s > LEFT_GROUND_CLIMB_M_S
            || x.agl_m > LEFT_GROUND_AGL_M
        {
            self.left_ground = x.airborne;
        }
        self.legs_s = if x.airborne && !self.left_ground {
            self.legs_s + dt
        } else {
            0.0
        };
        if !lifted {
            self.slow_s = 0.0;
        } else if x.climb_m_s.abs() < RESEAT_MAX_RATE_M_S
            && thrust.is_finite()
            && force.is_finite()
            && (force - G0).abs() < SLOW_MAX_ACCEL_M_S2
        {
            self.slow[0] += (thrust - self.slow[0]) * alpha;
            self.slow[1] += (force - self.slow[1]) * alpha;
            self.slow_s += dt;
        }
        for (lp, x) in self.air.iter_mut().zip([thrust, force]) {
            if x.is_finite() {
                *lp += (x - *lp) * alpha;
            }
        }
    }

    /// Whether the sensors have watched the machine on its legs in a flying mode for
    /// [`LEGS_SEEN_S`] without seeing it leave the ground (a take-off that has not lifted).
    pub(super) fn stood_on_legs(&self) -> bool {
        !self.left_ground && self.legs_s >= LEGS_SEEN_S
    }

    /// The thrust, N, and specific force, m/s^2, low-passed since lift-off.
    pub(super) fn air(&self) -> [f32; 2] {
        self.air
    }

    /// How long `air` has had the air's samples alone, s.
    pub(super) fn air_s(&self) -> f32 {
        self.air_s
    }

    /// The climb rate low-passed with them, m/s.
    pub(super) fn climb_lp_m_s(&self) -> f32 {
        self.climb_lp_m_s
    }

    /// Whether the sensors have seen the machine leave the ground since it armed.
    pub(super) fn left_ground(&self) -> bool {
        self.left_ground
    }

    /// The weight measured in the air, N, at gravity `g`: once the low-pass has had `min_s` of
    /// the air's samples, in flight within [`SILENCE_SEAT_LIMITS`] of 1 g.
    pub(super) fn weight_n(&self, g: f32, min_s: f32) -> Option<f32> {
        Self::weight_of(self.air, self.air_s, g, min_s)
    }

    /// As [`WeightMeter::weight_n`] on the samples of slow flight alone.
    pub(super) fn slow_weight_n(&self, g: f32, min_s: f32) -> Option<f32> {
        Self::weight_of(self.slow, self.slow_s, g, min_s)
    }

    fn weight_of([thrust, force]: [f32; 2], lp_s: f32, g: f32, min_s: f32) -> Option<f32> {
        (lp_s >= min_s && (force - G0).abs() < SILENCE_SEAT_LIMITS.0 && thrust > 0.0)
            .then(|| g * thrust / force)
    }

    /// The mass the low-passed thrust and specific force measure, kg (`NaN` while the specific
    /// force is under a tenth of a g: falling, nothing to measure).
    pub(super) fn mass_kg(&self) -> f32 {
        let [thrust, force] = self.air;
        if force > 0.1 * G0 {
            thrust / force
        } else {
            f32::NAN
        }
    }

    /// Whether the ground carries part of the weight of a machine flown on `mass_kg`: the
    /// specific force near 1 g or more (not falling), the thrust below
    /// [`GROUND_CARRIES_SHARE`] of what that force takes.
    pub(super) fn ground_carries(&self, mass_kg: f32) -> bool {
        let [thrust, force] = self.air;
        force > 0.8 * G0 && thrust < GROUND_CARRIES_SHARE * force * mass_kg
    }

    /// Whether the low-passed specific force is within `share` of 1 g.
    pub(super) fn steady(&self, share: f32) -> bool {
        (self.air[1] - G0).abs() < share * G0
    }

    /// The low-passed specific force, m/s^2 (at least 1).
    pub(super) fn force_m_s2(&self) -> f32 {
        self.air[1].at_least(1.0)
    }
}

impl FlightController {
    /// Whether, in a landing, the ground carries part of the weight ([`GROUND_CARRIES_SHARE`]):
    /// the machine stands on its legs, whatever its estimates read, and not falling (the
    /// specific force near 1 g or more).
    pub(super) fn ground_carries(&self) -> bool {
        matches!(self.mode, FlightMode::Land | FlightMode::Failsafe)
            && self.failsafe_hold_s <= 0.0
            && !self.imu_missing
            && self.weight.ground_carries(self.flying_mass_kg())
    }

    /// Feeds the weight meter, and the hover-thrust estimator in steady, slow flight.
    pub(super) fn learn_hover(&mut self, specific_force_z: f32, dt: f32) {
        self.motor_lag
            .step(&self.motor, self.params.motor_time_constant_s, dt);
        // Each rotor's inflow on its own induced velocity, as the plant's rotors have it: on
        // the hover's (the weight's), the model read 1.4 % less thrust than an F450's rotors
        // gave descending at 2 m/s.
        let thrust_model = self.motor_lag.thrust_in_climb_n(
            &self.thrust(),
            self.density_kg_m3,
            self.params.disk_area_m2,
            self.altitude.climb_rate_m_s() * self.attitude.tilt_cosine(),
        );
        // Carried by the thrust on the mass flown, or lifting off (a specific force above 1 g
        // is the thrust's alone: the ground only pushes).
        let carried = thrust_model
            >= GROUND_CARRIES_SHARE * specific_force_z * self.flying_mass_kg()
            || specific_force_z > G0 + OFF_LEGS_ACCEL_M_S2;
        self.weight.step(
            &WeightSample {
                thrust_n: thrust_model,
                force_m_s2: specific_force_z,
                climb_m_s: self.altitude.climb_rate_m_s(),
                agl_m: self.altitude.altitude_m() - self.home_msl_m,
                airborne: self.airborne(),
                carried,
            },
            dt,
        );
        let climb = self.altitude.climb_rate_m_s();
        // A runaway climbs: a fast descent slower than it asks (the rotors' inflow and the
        // body's drag brake it) is none. Taken for one, an F450 asked to come down 21 m at
        // 10 m/s that sank at 8 learnt a mass of 0.58 kg for its 0.89 and could not brake: it
        // struck the ground at 2 m/s in `hold` (verify seed 4, flight 1217).
        self.runaway_s = if climb > self.last_climb_setpoint_m_s.at_least(0.0) + RUNAWAY_MARGIN_M_S
        {
            self.runaway_s + dt
        } else {
            0.0
        };
        let runaway = self.runaway_s >= RUNAWAY_AFTER_S && climb < RUNAWAY_MAX_RATE_M_S;
        self.watch_for_a_drop(dt);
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
            && self.altitude.age_s() >= HOVER_SETTLE_S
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
    pub(super) fn reseat_integral(&mut self, mass_kg: f32) {
        self.seat_integral_on_weight_with(mass_kg, (RESEAT_MAX_ACCEL_M_S2, RESEAT_MAX_RATE_M_S));
    }

    /// [`FlightController::reseat_integral`] on the flying mass, within `(accel, rate)` limits.
    pub(super) fn seat_integral_on_weight(&mut self, limits: (f32, f32)) {
        let mass = self.flying_mass_kg();
        self.seat_integral_on_weight_with(mass, limits);
    }

    /// Seats the loop's integral on the weight measured once it has carried, for
    /// [`DROP_AFTER_S`], a weight the machine no longer has ([`DROP_EXCESS_SHARE`]) while the
    /// machine rises faster than asked ([`DROP_CLIMB_MARGIN_M_S`]): a payload dropped. Only
    /// with the IMU and a climb rate the filter knows, in a mode the loop flies on them; with
    /// the barometer failed too, where the inertial climb rate flies a blind descent's first
    /// phase (held to a sound barometer, a 5-inch that dropped 3.4 kg of its 4 kg just after
    /// its barometer froze climbed at 2.2 m/s on the loop's lowest thrust for the mass it no
    /// longer had, 41 m over what was asked: an outside tester). The weight is looked at only
    /// while the machine rises so (most steps, it does not).
    fn watch_for_a_drop(&mut self, dt: f32) {
        let rising = matches!(
            self.mode,
            FlightMode::Takeoff | FlightMode::Hold | FlightMode::Land | FlightMode::Failsafe
        ) && !self.imu_missing
            && !self.climb_unknown
            && self.airborne()
            && self.altitude.climb_rate_m_s()
                > self.last_climb_setpoint_m_s.at_least(0.0) + DROP_CLIMB_MARGIN_M_S;
        let mass = self.flying_mass_kg();
        let dropped = rising && {
            let g = local_gravity(self.altitude.altitude_m());
            self.measured_integral_m_s2(mass)
                .is_some_and(|m| self.altitude_ctl.integral_m_s2() - m > DROP_EXCESS_SHARE * g)
        };
        self.drop_s = if dropped { self.drop_s + dt } else { 0.0 };
        if self.drop_s >= DROP_AFTER_S {
            self.drop_s = 0.0;
            self.seat_integral_on_weight_with(
                mass,
                (DROP_SEAT_MAX_ACCEL_M_S2, DROP_SEAT_MAX_RATE_M_S),
            );
        }
    }

    /// The loop's integral that the weight measured gives on a mass, m/s^2 (`None` before the
    /// meter has the air's samples).
    fn measured_integral_m_s2(&self, mass_kg: f32) -> Option<f32> {
        let [thrust, force] = self.weight.air();
        if self.weight.air_s() < AIR_LP_MIN_S || mass_kg <= 0.0 || force <= 0.0 {
            return None;
        }
        let g = local_gravity(self.altitude.altitude_m());
        let measured = g * thrust / (force * mass_kg) - g;
        measured.is_finite().then_some(measured)
    }

    pub(super) fn seat_integral_on_weight_with(&mut self, mass_kg: f32, (accel, rate): (f32, f32)) {
        let [_, force] = self.weight.air();
        // Not on a low-pass that still holds the ground carrying part of the weight (it starts
        // again at lift-off): 0.26 s after lift-off, an F450's take-off measured its weight 25 %
        // light, and the silence that began there was dead-reckoned on it (a climb of 0.4 m/s
        // read while it fell at 0.6; it struck at 1.18 m/s).
        let steady = self.airborne()
            && self.weight.air_s() >= AIR_LP_MIN_S
            && (!self.baro.failed() || !self.imu_missing)
            && self.attitude.tilt_cosine() > 0.95
            && (force - G0).abs() < accel
            && self.altitude.climb_rate_m_s().abs() < rate
            && (self.altitude.altitude_m() - self.home_msl_m > 0.05
                || self.weight.climb_lp_m_s() > SEAT_LIFTED_CLIMB_M_S
                // A silence's seat: the low-pass began off the legs (`learn_hover`), and
                // without it the silence flies on the mass told (an F450 told 0.5 kg light
                // whose link went 0.15 s after lift-off, 7 mm up, struck at 2.0 m/s).
                || accel >= SILENCE_SEAT_LIMITS.0);
        if !steady {
            return;
        }
        if let Some(measured) = self.measured_integral_m_s2(mass_kg) {
            self.altitude_ctl.seat_integral(measured);
        }
    }
}
