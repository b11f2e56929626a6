//! State estimation: attitude from gyro and accelerometer (complementary filter), and altitude,
//! climb rate and accelerometer bias from barometer and vertical acceleration (Kalman filter).

use crate::math::Bounds;
use aloft_shared::dynamics::euler_rates;

use crate::math::{clamp, cos, sin_cos, sqrt};

/// Standard gravity in `f32`, m/s^2.
pub const G0: f32 = aloft_shared::G0_M_S2 as f32;

/// Roll, pitch, yaw from integrated gyro rates, with roll and pitch pulled toward the gravity
/// direction the accelerometer sees (time constant `tau_s`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeEstimator {
    /// Roll, pitch, yaw, rad.
    pub attitude_rad: [f32; 3],
    /// Time constant of the accelerometer correction, s.
    pub tau_s: f32,
    /// Gyro bias learnt on the ground, rad/s.
    gyro_bias_rad_s: [f32; 3],
    /// The body rates of the last update, bias removed, rad/s (`None` until one, and once
    /// forgotten).
    last_rates_rad_s: Option<[f32; 3]>,
    /// Time in flight since that update without the gyro, s, bridged at the next update:
    /// in stamp gaps (a lockstep silence, or a stamp that jumped) and ...
    unseen_gap_s: f32,
    /// ... in frames without the IMU (time that passed).
    unseen_frames_s: f32,
    /// The turn the held command's steering gives through those gaps, rad (half its angular
    /// acceleration times each gap squared).
    steered_rad: [f32; 3],
}

/// Longest sub-step of a gap's rotation bridged by [`AttitudeEstimator::bridge_gap`], s.
const BRIDGE_STEP_S: f32 = 0.01;
/// Most sub-steps of such a bridge.
const BRIDGE_MAX_STEPS: f32 = 256.0;
/// The longest gap bridged, s: through a longer one the held command has tumbled the machine
/// or put it on the ground, and a torque held constant is no model of it.
const BRIDGE_MAX_GAP_S: f32 = 5.0;

/// Time constant of the gyro-bias learning on the ground, s.
const GYRO_BIAS_TAU_S: f32 = 0.5;
/// Rate above which a ground sample is taken as motion, not bias, rad/s.
const GYRO_STILL_RAD_S: f32 = 0.05;

impl Default for AttitudeEstimator {
    fn default() -> Self {
        Self {
            attitude_rad: [0.0; 3],
            tau_s: 2.0,
            gyro_bias_rad_s: [0.0; 3],
            last_rates_rad_s: None,
            unseen_gap_s: 0.0,
            unseen_frames_s: 0.0,
            steered_rad: [0.0; 3],
        }
    }
}

impl AttitudeEstimator {
    /// Learns the gyro bias while the machine stands on the ground (called only then): the
    /// gyro of a still machine reads its bias. In flight the accelerometer's slow correction
    /// leaves a tilt of the bias times its time constant (2 mrad/s over 20 s: 0.04 rad, a
    /// steady drift whose inflow made a blind descent fall 50 % faster). A sample whose rate is
    /// far from the bias is motion (the machine picked up or bumped) and is not used.
    pub fn learn_gyro_bias(&mut self, gyro_rad_s: [f32; 3], dt_s: f32) {
        let k = clamp(dt_s / GYRO_BIAS_TAU_S, 0.0, 1.0);
        for (b, g) in self.gyro_bias_rad_s.iter_mut().zip(gyro_rad_s) {
            let d = g - *b;
            if d.abs() < GYRO_STILL_RAD_S {
                *b += k * d;
            }
        }
    }

    /// Body rates with the learnt bias removed, rad/s.
    pub fn rates(&self, gyro_rad_s: [f32; 3]) -> [f32; 3] {
        let b = self.gyro_bias_rad_s;
        [
            gyro_rad_s[0] - b[0],
            gyro_rad_s[1] - b[1],
            gyro_rad_s[2] - b[2],
        ]
    }

    /// A gap between frames' stamps in flight, s, with no gyro in it (a lockstep silence, the
    /// motors holding their command; or a stamp that jumped forward, no time at all), through
    /// which the held command steered at `steering_rad_s2` (the attitude loop's angular
    /// acceleration beyond its trim): the next update first bridges it
    /// ([`AttitudeEstimator::bridge_gap`]).
    pub fn unseen_gap(&mut self, gap_s: f32, steering_rad_s2: [f32; 3]) {
        if gap_s.is_finite() && gap_s > 0.0 {
            self.unseen_gap_s += gap_s;
            for (turn, a) in self.steered_rad.iter_mut().zip(steering_rad_s2) {
                *turn += 0.5 * a * gap_s * gap_s;
            }
        }
    }

    /// A frame's step in flight without the IMU, s (the loop holds its trim open loop): as
    /// [`AttitudeEstimator::unseen_gap`], but time that passed.
    pub fn unseen_frame(&mut self, dt_s: f32) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.unseen_frames_s += dt_s;
        }
    }

    /// Nothing to bridge from (on the ground, which stops any rotation).
    pub fn forget_rates(&mut self) {
        self.last_rates_rad_s = None;
        self.unseen_gap_s = 0.0;
        self.unseen_frames_s = 0.0;
        self.steered_rad = [0.0; 3];
    }

    /// The rotation through `gap_s` of stamp gaps and `frames_s` of frames without the gyro,
    /// on each body axis the smaller of two accounts of it that agree in sign (none where they
    /// do not):
    /// - the **gyro's**: a constant angular acceleration from the rates before to the rates
    ///   `gyro_rad_s` read after, the rate flown before times the time that passed
    ///   (`frames_s`) plus half the change times the whole. The rate flown before is not
    ///   carried through a stamp gap: a stamp that jumps forward is a gap with no time in it,
    ///   and, carried, a manoeuvre's 0.4 rad/s through such a jump of 4.3 s turned the
    ///   estimate 2.8 rad from the machine, which fell from 20 m at 19 m/s (verify seed
    ///   2412263, flight 2550); under a jump the rates either side are one step apart.
    /// - the **command's**: the rate flown before through the whole, plus `steered_rad`, the
    ///   turn the held command's steering gave through the gaps (none through frames flown on
    ///   the trim, which cancels what the model does not know).
    ///
    /// Each alone was wrong somewhere: on the gyro's, a motor weakened 0.1 s before a silence
    /// or an IMU outage ended left a rate the machine had not yet turned through, the estimate
    /// was turned by half of it times the gap, and the loop drove a true pitch of 0.13 rad to
    /// 1.45 (an F450 struck at 14 m/s; a paper-lab was disarmed 3 m up falling at 8.3 m/s: an
    /// outside tester, 37 of 192 such flights); the command's cannot see a motor weakened
    /// early. Not bridged without a rate from just before, nor through no time or more than
    /// [`BRIDGE_MAX_GAP_S`].
    pub fn bridge_gap(
        &mut self,
        gyro_rad_s: [f32; 3],
        gap_s: f32,
        frames_s: f32,
        steered_rad: [f32; 3],
    ) {
        let Some(before) = self.last_rates_rad_s else {
            return;
        };
        let total_s = gap_s + frames_s;
        if !(gap_s >= 0.0 && frames_s >= 0.0 && total_s > 0.0 && total_s <= BRIDGE_MAX_GAP_S) {
            return;
        }
        let after = self.rates(gyro_rad_s);
        let mut turn = [0.0; 3];
        for k in 0..3 {
            let gyro = before[k] * frames_s + 0.5 * (after[k] - before[k]) * total_s;
            let command = before[k] * total_s + steered_rad[k];
            turn[k] = if gyro * command > 0.0 {
                if gyro > 0.0 {
                    gyro.at_most(command)
                } else {
                    gyro.at_least(command)
                }
            } else {
                0.0
            };
        }
        let n = clamp(libm::ceilf(total_s / BRIDGE_STEP_S), 1.0, BRIDGE_MAX_STEPS);
        let h = total_s / n;
        let rate = turn.map(|t| t / total_s);
        let mut i = 0.0;
        while i < n {
            let [phi, theta, psi] = self.attitude_rad;
            let ((sf, cf), (st, ct)) = (sin_cos(phi), sin_cos(theta));
            let d = euler_rates(sf, cf, st, ct, rate, 1e-3);
            self.attitude_rad = [phi + h * d[0], theta + h * d[1], psi + h * d[2]];
            i += 1.0;
        }
    }

    /// One update with body rates and specific force over `dt_s`.
    /// The gyro's learnt bias is removed first.
    pub fn update(&mut self, gyro_rad_s: [f32; 3], accel_m_s2: [f32; 3], dt_s: f32) {
        if self.unseen_gap_s > 0.0 || self.unseen_frames_s > 0.0 {
            let (gap_s, frames_s) = (self.unseen_gap_s, self.unseen_frames_s);
            let steered = self.steered_rad;
            self.unseen_gap_s = 0.0;
            self.unseen_frames_s = 0.0;
            self.steered_rad = [0.0; 3];
            self.bridge_gap(gyro_rad_s, gap_s, frames_s, steered);
        }
        let [phi, theta, psi] = self.attitude_rad;
        let [p, q, r] = self.rates(gyro_rad_s);
        self.last_rates_rad_s = Some([p, q, r]);
        let ((sf, cf), (st, ct)) = (sin_cos(phi), sin_cos(theta));
        let rates = euler_rates(sf, cf, st, ct, [p, q, r], 1e-3);
        let mut next = [
            phi + dt_s * rates[0],
            theta + dt_s * rates[1],
            psi + dt_s * rates[2],
        ];
        let [ax, ay, az] = accel_m_s2;
        let norm = sqrt(ax * ax + ay * ay + az * az);
        // Trust the accelerometer only near 1 g (not during hard manoeuvres or free fall).
        if (norm - G0).abs() < 0.2 * G0 {
            let roll_acc = libm::atan2f(ay, az);
            let pitch_acc = libm::atan2f(-ax, sqrt(ay * ay + az * az));
            let k = clamp(dt_s / self.tau_s, 0.0, 1.0);
            next[0] += k * (roll_acc - next[0]);
            next[1] += k * (pitch_acc - next[1]);
        }
        self.attitude_rad = next;
    }

    /// Vertical (up) component of a body-frame vector in the inertial frame.
    pub fn vertical(&self, v_body: [f32; 3]) -> f32 {
        let [phi, theta, _] = self.attitude_rad;
        let ((sf, cf), (st, ct)) = (sin_cos(phi), sin_cos(theta));
        -st * v_body[0] + ct * sf * v_body[1] + ct * cf * v_body[2]
    }

    /// `cos(roll) cos(pitch)`: the share of the collective thrust that points up.
    pub fn tilt_cosine(&self) -> f32 {
        cos(self.attitude_rad[0]) * cos(self.attitude_rad[1])
    }
}

/// Tuning of the altitude filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AltitudeFilterTuning {
    /// Accelerometer (process) noise, m/s^2.
    pub accel_noise_m_s2: f32,
    /// Accelerometer bias random walk, m/s^2 per root second.
    pub bias_walk: f32,
    /// Barometric altitude noise, m.
    pub baro_noise_m: f32,
    /// Innovation gate in standard deviations: larger innovations are refused as outliers.
    pub gate_sigma: f32,
    /// Consecutive refused samples after which the filter re-initialises on the barometer.
    pub max_rejections: u32,
}

impl Default for AltitudeFilterTuning {
    fn default() -> Self {
        Self {
            accel_noise_m_s2: 0.5,
            // PX4's EKF2_ACC_B_NOISE default. With 0.02 a quantized barometer without noise
            // (0.3 m a count at 10,000 m) moved the bias by 0.13 m/s^2 in 10 s of hover, the
            // inertial solution left the still reading, and it was found frozen.
            bias_walk: 0.003,
            baro_noise_m: 0.3,
            gate_sigma: 5.0,
            max_rejections: 500,
        }
    }
}

/// Time constant of the bias learning on the ground, s.
const STANDING_BIAS_TAU_S: f32 = 0.5;
/// A ground reading this far from the bias is motion, not bias, m/s^2.
const STANDING_GATE_M_S2: f32 = 0.5;
/// Uncertainty of a bias learnt standing, m/s^2.
const STANDING_BIAS_SD_M_S2: f32 = 0.01;

/// What one barometer update did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaroUpdate {
    /// Fused.
    Accepted,
    /// Refused by the innovation gate.
    Rejected,
    /// Too many refusals in a row: the filter was re-initialised on the barometer.
    Reset,
}

/// Altitude, climb rate and accelerometer bias: a three-state Kalman filter driven by the
/// vertical acceleration and corrected by the barometric altitude.
///
/// The altitude state is kept relative to a whole-metre origin near the machine, never as an
/// absolute height: an `f32` altitude above 8,192 m has a resolution of 1 mm, so at 1 kHz a
/// climb rate below 0.49 m/s moved it by less than half a step and was lost; the filter then
/// held a climb rate of up to half a metre per second while still (it never landed from a field
/// at 8,200 m). Relative to an origin within 16 m, the resolution is 2 um.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AltitudeEstimator {
    /// `[altitude above the origin m, climb rate m/s, accelerometer bias m/s^2]`.
    pub x: [f32; 3],
    /// Whole metres above mean sea level that `x[0]` is measured from.
    origin_m: f32,
    p: [[f32; 3]; 3],
    tuning: AltitudeFilterTuning,
    /// The climb rate the next initialisation starts from (`restart_with_climb`).
    seed_climb_m_s: Option<f32>,
    /// The seed is a guess (known to 2 m/s, as no seed), not the rate flown (0.5 m/s).
    seed_guessed: bool,
    initialised: bool,
    /// Whether a barometer sample has ever initialised it (a restart keeps the bias's variance).
    ever_initialised: bool,
    rejections: u32,
    /// Time predicted since the barometer last started the filter, s.
    age_s: f32,
}

impl AltitudeEstimator {
    /// An uninitialised filter; the first barometer sample sets the altitude.
    pub fn new(tuning: AltitudeFilterTuning) -> Self {
        Self {
            x: [0.0; 3],
            origin_m: 0.0,
            p: [[0.0; 3]; 3],
            tuning,
            seed_climb_m_s: None,
            seed_guessed: false,
            initialised: false,
            ever_initialised: false,
            rejections: 0,
            age_s: 0.0,
        }
    }

    /// Whether a barometer sample has initialised the filter.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Whether the filter has ever been initialised (it may be waiting for a restart sample).
    pub fn was_initialised(&self) -> bool {
        self.ever_initialised
    }

    fn init(&mut self, altitude_m: f32) {
        self.origin_m = libm::roundf(altitude_m);
        let seed = self.seed_climb_m_s.take();
        self.x = [altitude_m - self.origin_m, seed.unwrap_or(0.0), self.x[2]];
        let b = self.tuning.baro_noise_m;
        // A restart keeps what the bias was known to (the accelerometer has not changed); the
        // climb rate is known to 0.5 m/s when seeded or at the first start (at rest), to 2 m/s
        // when not (after a gap in flight: from its 0.04 the bias took up a 2 m/s descent
        // taken for rest as 0.1 m/s^2, and an inertial solution drifted on it).
        let (climb_var, bias_var) = if self.ever_initialised {
            (
                if seed.is_some() && !self.seed_guessed {
                    0.25
                } else {
                    4.0
                },
                self.p[2][2],
            )
        } else {
            (0.25, 0.04)
        };
        self.p = [
            [b * b, 0.0, 0.0],
            [0.0, climb_var, 0.0],
            [0.0, 0.0, bias_var],
        ];
        self.ever_initialised = true;
        self.initialised = true;
        self.rejections = 0;
        self.age_s = 0.0;
    }

    /// Prediction over `dt_s` with the measured vertical acceleration (gravity removed), m/s^2.
    pub fn predict(&mut self, accel_up_m_s2: f32, dt_s: f32) {
        self.predict_with(
            accel_up_m_s2,
            self.tuning.accel_noise_m_s2,
            self.tuning.bias_walk,
            dt_s,
        );
    }

    /// [`AltitudeEstimator::predict`] on an acceleration known to `accel_sd_m_s2` (1-sigma),
    /// its bias walking at `bias_walk` (m/s^2 per root second): a model's acceleration, not the
    /// accelerometer's, weighs less against the barometer, and its error (the bias state then)
    /// changes faster.
    #[allow(clippy::needless_range_loop)] // matrix products read best with indices
    pub fn predict_with(
        &mut self,
        accel_up_m_s2: f32,
        accel_sd_m_s2: f32,
        bias_walk: f32,
        dt_s: f32,
    ) {
        if !self.initialised || dt_s <= 0.0 {
            return;
        }
        self.age_s += dt_s;
        let a = accel_up_m_s2 - self.x[2];
        let dt = dt_s;
        self.x[0] += self.x[1] * dt + 0.5 * a * dt * dt;
        self.x[1] += a * dt;
        // P = F P F^T + Q with F = [[1, dt, -dt^2/2], [0, 1, -dt], [0, 0, 1]].
        let f = [[1.0, dt, -0.5 * dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]];
        let mut fp = [[0.0f32; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                fp[i][j] = (0..3).map(|k| f[i][k] * self.p[k][j]).sum();
            }
        }
        let mut p = [[0.0f32; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                p[i][j] = (0..3).map(|k| fp[i][k] * f[j][k]).sum();
            }
        }
        let q = accel_sd_m_s2 * accel_sd_m_s2;
        p[0][0] += q * dt * dt * dt * dt / 4.0;
        p[0][1] += q * dt * dt * dt / 2.0;
        p[1][0] += q * dt * dt * dt / 2.0;
        p[1][1] += q * dt * dt;
        p[2][2] += bias_walk * bias_walk * dt;
        self.p = p;
        self.recentre();
    }

    /// Time the filter has run since the barometer last started it, s: how long it has had to
    /// learn the climb rate, which a start takes as rest or a guess.
    pub fn age_s(&self) -> f32 {
        self.age_s
    }

    /// Moves whole metres from the relative altitude into the origin (both exact), keeping the
    /// relative altitude within 16 m.
    fn recentre(&mut self) {
        if self.x[0].abs() > 16.0 && self.x[0].is_finite() {
            let whole = libm::roundf(self.x[0]);
            self.origin_m += whole;
            self.x[0] -= whole;
        }
    }

    /// Correction with a barometric altitude, m.
    #[allow(clippy::needless_range_loop)]
    pub fn update_baro(&mut self, altitude_m: f32) -> BaroUpdate {
        if !self.initialised {
            self.init(altitude_m);
            return BaroUpdate::Accepted;
        }
        let r = self.tuning.baro_noise_m * self.tuning.baro_noise_m;
        let y = (altitude_m - self.origin_m) - self.x[0];
        let s = self.p[0][0] + r;
        let gate = self.tuning.gate_sigma;
        if y * y > gate * gate * s {
            self.rejections += 1;
            if self.rejections > self.tuning.max_rejections {
                self.init(altitude_m);
                return BaroUpdate::Reset;
            }
            return BaroUpdate::Rejected;
        }
        self.rejections = 0;
        let k = [self.p[0][0] / s, self.p[1][0] / s, self.p[2][0] / s];
        for (i, ki) in k.iter().enumerate() {
            self.x[i] += ki * y;
        }
        let row0 = self.p[0];
        for (i, ki) in k.iter().enumerate() {
            for j in 0..3 {
                self.p[i][j] -= ki * row0[j];
            }
        }
        BaroUpdate::Accepted
    }

    /// Forgets altitude and climb rate (keeps the bias): the next barometer sample sets them.
    /// Used after a gap in the data, when the prediction no longer holds.
    pub fn restart(&mut self) {
        self.initialised = false;
        self.rejections = 0;
        self.seed_climb_m_s = None;
    }

    /// Takes back a restart still waiting for its barometer sample: the state from before it
    /// goes on, the climb rate the restart was seeded with (if any), known to 2 m/s. For a
    /// barometer that failed before it gave that sample: uninitialised, the filter predicted
    /// nothing, its climb rate stood at the last value, and a blind descent flown on it held an
    /// F450 at full thrust for 12 s (a host clock stepped back as a barometer glitch began).
    pub fn resume(&mut self) {
        if self.initialised || !self.ever_initialised {
            return;
        }
        if let Some(v) = self.seed_climb_m_s.take() {
            self.x[1] = v;
        }
        self.p[1][1] = self.p[1][1].at_least(4.0);
        self.initialised = true;
        self.rejections = 0;
    }

    /// As [`AltitudeEstimator::restart`], but the next barometer sample starts the climb rate
    /// at `climb_m_s` rather than at rest: after a silence flown on a dead-reckoned estimate,
    /// whose height may be far off (a payload dropped in it) but whose climb rate is what the
    /// loop was flying (from rest, a descent's return cut the thrust).
    pub fn restart_with_climb(&mut self, climb_m_s: f32) {
        self.restart();
        self.seed_climb_m_s = climb_m_s.is_finite().then_some(climb_m_s);
        self.seed_guessed = false;
    }

    /// As [`AltitudeEstimator::restart_with_climb`], the climb rate a guess known only as well
    /// as rest would be (2 m/s): after a gap in lockstep, through which the motors held their
    /// command, the rate from before it is nearer the truth than rest.
    pub fn restart_with_guess(&mut self, climb_m_s: f32) {
        self.restart_with_climb(climb_m_s);
        self.seed_guessed = true;
    }

    /// Moves the altitude by `dh_m` (keeps everything else): used when the altitude datum
    /// changes, e.g. once the day's temperature is known.
    pub fn shift(&mut self, dh_m: f32) {
        if dh_m.is_finite() {
            self.x[0] += dh_m;
            self.recentre();
        }
    }

    /// The bias's standard deviation, m/s^2.
    pub fn bias_sd_m_s2(&self) -> f32 {
        crate::math::sqrt(self.p[2][2])
    }

    /// Takes `bias_m_s2` for the bias, known to `sd_m_s2` (1-sigma): the bias state's meaning
    /// changes (the accelerometer's, a model's error), and what was learnt of it with it.
    pub fn reseat_bias(&mut self, bias_m_s2: f32, sd_m_s2: f32) {
        if bias_m_s2.is_finite() && sd_m_s2.is_finite() {
            self.x[2] = bias_m_s2;
            self.p[0][2] = 0.0;
            self.p[2][0] = 0.0;
            self.p[1][2] = 0.0;
            self.p[2][1] = 0.0;
            self.p[2][2] = sd_m_s2 * sd_m_s2;
        }
    }

    /// Replaces altitude, climb rate and bias (keeps the covariance), e.g. with an inertial
    /// solution when the barometer is found to have frozen (the filter followed it, and its
    /// bias took up the motion the frozen reading hid).
    pub fn set_state(&mut self, altitude_m: f32, climb_rate_m_s: f32, bias_m_s2: f32) {
        if altitude_m.is_finite() && climb_rate_m_s.is_finite() && bias_m_s2.is_finite() {
            self.x = [altitude_m - self.origin_m, climb_rate_m_s, bias_m_s2];
            self.recentre();
        }
    }

    /// Learns the accelerometer's vertical bias while the machine stands still on the ground
    /// (called only then): there the vertical acceleration is zero, so what the accelerometer
    /// reads beyond gravity is its error. Known so, the bias starts the flight with a small
    /// uncertainty, and the barometer's lag in the take-off's acceleration no longer moves it
    /// (it had, by 0.09 m/s^2 in the first second of a climb, and a blind descent begun then
    /// drifted on it and hovered). A reading far from the bias is motion and is not used.
    pub fn learn_bias_standing(&mut self, accel_up_m_s2: f32, dt_s: f32) {
        let d = accel_up_m_s2 - self.x[2];
        if !self.initialised || !d.is_finite() || d.abs() > STANDING_GATE_M_S2 {
            return;
        }
        self.x[2] += clamp(dt_s / STANDING_BIAS_TAU_S, 0.0, 1.0) * d;
        let known = STANDING_BIAS_SD_M_S2 * STANDING_BIAS_SD_M_S2;
        if self.p[2][2] > known {
            self.p[2][2] = known;
            for i in 0..2 {
                self.p[i][2] = 0.0;
                self.p[2][i] = 0.0;
            }
        }
    }

    /// Accelerometer bias estimate (vertical), m/s^2.
    pub fn bias_m_s2(&self) -> f32 {
        self.x[2]
    }

    /// Altitude above mean sea level, m.
    pub fn altitude_m(&self) -> f32 {
        self.origin_m + self.x[0]
    }

    /// The climb rate's standard deviation by the filter's covariance, m/s: how far an
    /// inertial solution without the barometer may have drifted.
    pub fn climb_sd_m_s(&self) -> f32 {
        sqrt(self.p[1][1].at_least(0.0))
    }

    /// Climb rate, m/s.
    pub fn climb_rate_m_s(&self) -> f32 {
        self.x[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random sequence for test noise (xorshift, then a uniform on
    /// (-sqrt 3, sqrt 3): unit variance).
    struct Noise(u32);
    impl Noise {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 17;
            self.0 ^= self.0 << 5;
            (self.0 as f32 / u32::MAX as f32 - 0.5) * 2.0 * 1.732
        }
    }

    /// A restart taken back goes on from the state before it, with the seeded climb rate,
    /// and predicts again; one never initialised stays so.
    #[test]
    fn a_restart_taken_back_predicts_again() {
        let mut est = AltitudeEstimator::new(AltitudeFilterTuning::default());
        est.resume();
        assert!(!est.is_initialised());
        est.update_baro(500.0);
        est.restart_with_climb(-1.5);
        est.predict(0.0, 0.01);
        assert!(
            (est.altitude_m() - 500.0).abs() < 1e-3,
            "not initialised: no prediction"
        );
        est.resume();
        assert!(est.is_initialised());
        assert_eq!(est.climb_rate_m_s(), -1.5);
        for _ in 0..100 {
            est.predict(0.0, 0.01);
        }
        assert!(
            (est.altitude_m() - 498.5).abs() < 0.01,
            "{}",
            est.altitude_m()
        );
    }

    #[test]
    fn tracks_a_climb_and_learns_the_accelerometer_bias() {
        let mut est = AltitudeEstimator::new(AltitudeFilterTuning::default());
        let mut noise = Noise(12345);
        let dt = 0.001;
        let bias = 0.3;
        let (mut h, mut v) = (100.0f32, 0.0f32);
        for k in 0..30_000 {
            let t = k as f32 * dt;
            let a = if (5.0..7.0).contains(&t) {
                1.0
            } else if (7.0..9.0).contains(&t) {
                -1.0
            } else {
                0.0
            };
            h += v * dt + 0.5 * a * dt * dt;
            v += a * dt;
            est.predict(a + bias + 0.05 * noise.next(), dt);
            est.update_baro(h + 0.1 * noise.next());
        }
        assert!(
            (est.altitude_m() - h).abs() < 0.1,
            "{} vs {h}",
            est.altitude_m()
        );
        assert!(
            est.climb_rate_m_s().abs() < 0.05,
            "{}",
            est.climb_rate_m_s()
        );
        assert!((est.x[2] - bias).abs() < 0.05, "bias {}", est.x[2]);
    }

    /// At 8,200 m an absolute `f32` altitude could not move by less than 0.49 mm a step, so at
    /// 1 kHz a slow drift of the climb-rate estimate went unseen by the barometer correction and
    /// the filter read -0.4 m/s while still (the machine never landed). Still at any height, it
    /// must read still.
    #[test]
    fn a_still_machine_reads_still_at_any_height() {
        for h in [0.0f32, 2_000.0, 8_200.0, 15_000.0, 19_990.0] {
            let mut est = AltitudeEstimator::new(AltitudeFilterTuning::default());
            let mut noise = Noise(777);
            let mut worst = 0.0f32;
            for k in 0..60_000 {
                est.predict(0.02 + 0.05 * noise.next(), 0.001);
                est.update_baro(h + 0.3 * noise.next());
                if k > 20_000 {
                    worst = worst.at_least(est.climb_rate_m_s().abs());
                }
            }
            assert!(
                worst < 0.1,
                "{h} m: climb rate up to {worst} m/s while still"
            );
            assert!(
                (est.altitude_m() - h).abs() < 0.5,
                "{h} m: {}",
                est.altitude_m()
            );
        }
    }

    /// On the ground the gyro's bias is learnt, and a bump (a rate far from the bias) is not
    /// taken for it; the rates given to the estimate and the loop have it removed.
    #[test]
    fn the_gyro_bias_is_learnt_standing_still() {
        let mut a = AttitudeEstimator::default();
        let bias = [0.002, -0.0015, 0.001];
        let mut noise = Noise(3);
        for k in 0..2000 {
            let bump = if k == 1000 { 0.5 } else { 0.0 };
            let g = bias.map(|b| b + bump + 0.003 * noise.next());
            a.learn_gyro_bias(g, 0.001);
        }
        let left = a.rates(bias);
        assert!(left.iter().all(|r| r.abs() < 3e-4), "{left:?}");
        // Integrated level for a minute, the attitude keeps no drift beyond the residual.
        for _ in 0..60_000 {
            a.update(bias, [0.0, 0.0, G0], 0.001);
        }
        assert!(a.attitude_rad[0].abs() < 0.01 && a.attitude_rad[1].abs() < 0.01);
    }

    /// With the bias state reseated for a model's error (an IMU outage), a thrust model whose
    /// acceleration is 0.3 m/s^2 too strong is learnt from the barometer within seconds, and
    /// the climb rate is then the machine's: kept as it was, the error stayed in it.
    #[test]
    fn a_model_s_error_is_learnt_in_the_bias_state() {
        let dt = 0.004;
        let run = |learn: bool| {
            let mut f = AltitudeEstimator::new(AltitudeFilterTuning::default());
            f.update_baro(100.0);
            for _ in 0..500 {
                f.predict(0.0, dt);
                f.learn_bias_standing(0.0, dt);
                f.update_baro(100.0);
            }
            if learn {
                f.reseat_bias(0.0, 0.2);
            }
            // Sinking at 0.7 m/s, steady; the model says it brakes at 0.3 m/s^2.
            let (mut h, v) = (100.0f32, -0.7f32);
            f.set_state(h, v, f.bias_m_s2());
            for _ in 0..1000 {
                h += v * dt;
                let walk = if learn { 0.05 } else { 0.003 };
                let model = 0.3 + if learn { 0.0 } else { f.bias_m_s2() };
                f.predict_with(model, 2.0, walk, dt);
                f.update_baro(h);
            }
            f
        };
        let learnt = run(true);
        assert!(
            (learnt.climb_rate_m_s() + 0.7).abs() < 0.05,
            "{}",
            learnt.climb_rate_m_s()
        );
        assert!(
            (learnt.bias_m_s2() - 0.3).abs() < 0.1,
            "{}",
            learnt.bias_m_s2()
        );
        let kept = run(false);
        assert!(
            (kept.climb_rate_m_s() + 0.7).abs() > 0.1,
            "{}",
            kept.climb_rate_m_s()
        );
    }

    /// Standing on the ground the accelerometer's vertical error is learnt in a couple of
    /// seconds, and then known well enough that a barometer lagging a take-off's acceleration
    /// hardly moves it.
    #[test]
    fn the_accelerometer_bias_is_learnt_standing() {
        let mut f = AltitudeEstimator::new(AltitudeFilterTuning::default());
        f.update_baro(100.0);
        for _ in 0..500 {
            f.predict(0.06, 0.004);
            f.learn_bias_standing(0.06, 0.004);
            f.update_baro(100.0);
        }
        assert!((f.bias_m_s2() - 0.06).abs() < 0.005, "{}", f.bias_m_s2());
        // A take-off at 3 m/s^2 for a second, the barometer 20 ms behind.
        let (mut h, mut v) = (100.0f32, 0.0f32);
        for _ in 0..250 {
            v += 3.0 * 0.004;
            h += v * 0.004;
            f.predict(3.06, 0.004);
            f.update_baro(h - 0.02 * v);
        }
        assert!((f.bias_m_s2() - 0.06).abs() < 0.02, "{}", f.bias_m_s2());
    }

    #[test]
    fn gates_outliers_and_resets_after_a_long_run() {
        let mut est = AltitudeEstimator::new(AltitudeFilterTuning::default());
        for _ in 0..2000 {
            est.predict(0.0, 0.001);
            est.update_baro(50.0);
        }
        assert_eq!(est.update_baro(80.0), BaroUpdate::Rejected);
        assert!((est.altitude_m() - 50.0).abs() < 0.01);
        let mut last = BaroUpdate::Rejected;
        for _ in 0..600 {
            est.predict(0.0, 0.001);
            last = est.update_baro(80.0);
            if last == BaroUpdate::Reset {
                break;
            }
        }
        assert_eq!(last, BaroUpdate::Reset);
        assert_eq!(est.altitude_m(), 80.0);
    }

    #[test]
    fn attitude_converges_to_the_accelerometer_tilt() {
        let mut att = AttitudeEstimator::default();
        // Tilted 0.1 rad in roll: gravity seen along +y and +z.
        let f = [0.0, G0 * crate::math::sin(0.1), G0 * cos(0.1)];
        for _ in 0..20_000 {
            att.update([0.0; 3], f, 0.001);
        }
        assert!((att.attitude_rad[0] - 0.1).abs() < 1e-3);
        assert!((att.vertical(f) - G0).abs() < 1e-3);
    }

    /// A level machine whose roll rate a held torque took from rest to 0.4 rad/s through a
    /// 2 s gap turned 0.4 rad (half the change times the gap: the closed form of a constant
    /// angular acceleration, 0.2 rad/s^2, which its command steered at): the bridge gives
    /// that. A command that steered at nothing (the rate came from a motor weakened late in
    /// the gap) turns nothing, one that steered at more turns what the gyro shows, and equal
    /// rates either side (a stamp that jumped forward) turn nothing. No rate from before the
    /// gap, or a gap that is no time or too long, bridges nothing.
    #[test]
    fn a_gap_is_bridged_where_the_gyro_and_the_command_agree() {
        let gap_s = 2.0;
        let level = [0.0, 0.0, G0];
        let bridged = |after: [f32; 3], steering: [f32; 3]| {
            let mut att = AttitudeEstimator::default();
            att.update([0.0; 3], level, 0.001);
            att.unseen_gap(gap_s, steering);
            att.update(after, level, 0.0);
            att.attitude_rad
        };
        let agreed = bridged([0.4, 0.0, 0.0], [0.2, 0.0, 0.0]);
        assert!((agreed[0] - 0.5 * 0.4 * gap_s).abs() < 1e-4, "{agreed:?}");
        assert!(agreed[1].abs() < 1e-6);
        assert_eq!(bridged([0.4, 0.0, 0.0], [0.0; 3]), [0.0; 3]);
        assert_eq!(bridged([0.4, 0.0, 0.0], [-0.2, 0.0, 0.0]), [0.0; 3]);
        let less = bridged([0.1, 0.0, 0.0], [0.2, 0.0, 0.0]);
        assert!((less[0] - 0.5 * 0.1 * gap_s).abs() < 1e-4, "{less:?}");

        let mut jumped = AttitudeEstimator::default();
        jumped.update([0.3, -0.2, 0.1], level, 0.001);
        let before = jumped.attitude_rad;
        jumped.unseen_gap(4.3, [0.0; 3]);
        jumped.update([0.3, -0.2, 0.1], level, 0.0);
        for (now, was) in jumped.attitude_rad.iter().zip(before) {
            assert!((now - was).abs() < 1e-6);
        }

        let mut unknown = AttitudeEstimator::default();
        unknown.bridge_gap([0.4, 0.0, 0.0], gap_s, 0.0, [0.4, 0.0, 0.0]);
        unknown.update([0.0; 3], level, 0.001);
        unknown.forget_rates();
        unknown.bridge_gap([0.4, 0.0, 0.0], gap_s, 0.0, [0.4, 0.0, 0.0]);
        assert_eq!(unknown.attitude_rad, [0.0; 3]);
        let mut att = AttitudeEstimator::default();
        att.update([0.0; 3], level, 0.001);
        for gap in [0.0, -1.0, f32::NAN, f32::INFINITY, BRIDGE_MAX_GAP_S + 0.1] {
            att.bridge_gap([0.4, 0.0, 0.0], gap, 0.0, [1.0, 0.0, 0.0]);
            att.bridge_gap([0.4, 0.0, 0.0], 0.0, gap, [1.0, 0.0, 0.0]);
        }
        assert_eq!(att.attitude_rad, [0.0; 3]);

        // Frames without the IMU are time that passed: a roll rate of 0.2 rad/s held through
        // 1.5 s of them turns 0.3 rad. Through 0.5 s of gap steered at 0.8 rad/s^2 and 1.5 s
        // of frames, from 0.2 rad/s to 0.4: 0.2 * 1.5 + 0.5 * 0.2 * 2.0 by the gyro, and
        // 0.2 * 2.0 + 0.5 * 0.8 * 0.25 by the command, 0.5 rad each.
        let mut held = AttitudeEstimator::default();
        held.update([0.2, 0.0, 0.0], level, 0.0);
        held.unseen_frame(1.5);
        held.update([0.2, 0.0, 0.0], level, 0.0);
        assert!((held.attitude_rad[0] - 0.3).abs() < 1e-4);
        let mut both = AttitudeEstimator::default();
        both.update([0.2, 0.0, 0.0], level, 0.0);
        both.unseen_gap(0.5, [0.8, 0.0, 0.0]);
        both.unseen_frame(1.5);
        both.update([0.4, 0.0, 0.0], level, 0.0);
        assert!((both.attitude_rad[0] - 0.5).abs() < 1e-4, "{both:?}");
    }

    proptest::proptest! {
        /// Whatever the rates and the gap, the bridge leaves a finite attitude, and equal rates
        /// either side turn nothing.
        #[test]
        fn a_bridge_is_finite_and_bounded(
            before in proptest::array::uniform3(-35.0f32..35.0),
            after in proptest::array::uniform3(-35.0f32..35.0),
            steering in proptest::array::uniform3(-1.0e4f32..1.0e4),
            gap_s in proptest::num::f32::ANY,
            frames_s in proptest::num::f32::ANY,
        ) {
            let mut att = AttitudeEstimator::default();
            att.update(before, [0.0, 0.0, G0], 0.0);
            att.unseen_gap(gap_s, steering);
            att.unseen_frame(frames_s);
            att.update(after, [0.0, 0.0, G0], 0.0);
            for a in att.attitude_rad {
                proptest::prop_assert!(a.is_finite());
            }
            // (35 rad/s over the longest gap: 175 rad at most, and the Euler rates' 1e-3
            // floor on the pitch's cosine bounds their coupling.)
            let turned = att.attitude_rad.iter().fold(0.0f32, |m, a| m.at_least(a.abs()));
            proptest::prop_assert!(turned < 1e6);
            // Where the command steered at nothing and no time passed in frames, a stamp gap
            // with equal rates either side turns nothing.
            let mut jump = AttitudeEstimator::default();
            jump.update(before, [0.0, 0.0, G0], 0.0);
            jump.unseen_gap(gap_s, [0.0; 3]);
            jump.update(before, [0.0, 0.0, G0], 0.0);
            proptest::prop_assert_eq!(jump.attitude_rad, [0.0; 3]);
        }
    }
}
