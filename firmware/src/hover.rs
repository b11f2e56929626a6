//! Hover-thrust estimation in the manner of PX4's: a one-state Kalman filter that learns how
//! much modelled thrust the machine needs per unit of specific force, i.e. its effective mass
//! `m = T_model / f_z`. Because the same thrust model turns thrust into motor commands, the
//! estimate absorbs errors in the configured payload, the thrust gain and the battery, so the
//! controller's feedforward and the thrust-to-weight behind the ceiling are measured, not assumed.
//!
//! The state is `theta = 1 / m` and the measurement is linear in it: `f_z = T_model theta`.
//! Samples are used only in steady, slow flight (drag and inflow would bias them), and innovations
//! beyond the gate are refused; a long run of refusals (a dropped payload) re-opens the filter.
//!
//! That filter ([`HoverTuning::default`]) follows the mass quickly, as the controller's
//! feedforward wants. For the ceiling it is too quick: gusts make the measurement's error
//! coloured, not white, since a vertical gust changes the rotors' inflow and the body's drag for
//! as long as it lasts (ten seconds in a hover 10 m up: MIL-F-8785C's vertical scale length is
//! the height, crossed at about 1 m/s), which the thrust model cannot see. Taken as white noise
//! of the accelerometer's size, a few hundred correlated samples moved the estimate by 20 % and
//! the ceiling behind it by 2 km. The ceiling's filter ([`HoverTuning::coloured`]) therefore
//! measures its own innovations: their power sets the gate, and the power of their one-second
//! mean, the noise at the low frequencies that do not average out, sets the measurement noise as
//! the white noise of the same spectral density at zero frequency (`r = 2 tau var(mean) / dt`,
//! the accelerometer's `r` again when the noise is white), with a prior until the air has been
//! watched for a correlation time. Its estimate is then a mean over the time learnt, and its
//! uncertainty that of such a mean: honest, not small (`docs/model.md`, "The in-flight
//! estimate").

use crate::math::Bounds;
use crate::math::{clamp, sqrt};

/// Time constant of the innovation's mean whose power measures the low-frequency noise, s.
const MEAN_TAU_S: f32 = 1.0;
/// Time constant of the innovation powers, s.
const POWER_TAU_S: f32 = 10.0;
/// The low-frequency power of the model's errors assumed before the air has been watched for a
/// correlation time, (m/s^2)^2: a twentieth of gravity, light turbulence. A gust holds for ten
/// seconds near the ground, and in the first of them a steady updraft looks like a lighter
/// machine (after 0.3 s of hover in moderate gusts the estimate was 24 % light, the air calm
/// by every measure the filter had).
const GUST_PRIOR_POWER: f32 = 0.25;

/// Tuning of the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoverTuning {
    /// Measurement noise of the vertical specific force, m/s^2.
    pub accel_noise_m_s2: f32,
    /// Relative random walk of `theta` per root second (lets a changing mass be followed).
    pub walk_per_sqrt_s: f32,
    /// Initial relative uncertainty of `theta` (0.5: the payload may be 50 % off).
    pub initial_uncertainty: f32,
    /// Gate on the innovation, in standard deviations.
    pub gate_sigma: f32,
    /// Refused time after which the filter re-opens to its initial uncertainty, s.
    pub reopen_after_s: f32,
    /// Whether the measurement noise is measured, gusts' colour included (the ceiling's
    /// filter), or the accelerometer's white noise (the controller's).
    pub coloured: bool,
}

impl Default for HoverTuning {
    fn default() -> Self {
        Self {
            accel_noise_m_s2: 0.3,
            walk_per_sqrt_s: 0.002,
            initial_uncertainty: 0.6,
            gate_sigma: 4.0,
            reopen_after_s: 0.3,
            coloured: false,
        }
    }
}

impl HoverTuning {
    /// The ceiling's filter: the noise measured, and a slower walk (the thrust model follows
    /// the battery; the mass itself changes only when a payload drops, which re-opens it).
    pub fn coloured() -> Self {
        Self {
            walk_per_sqrt_s: 0.0005,
            coloured: true,
            ..Self::default()
        }
    }
}

/// The estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoverThrustEstimator {
    theta: f32,
    p: f32,
    tuning: HoverTuning,
    refused_s: f32,
    used_s: f32,
    /// The innovation's mean over [`MEAN_TAU_S`], m/s^2.
    innovation_mean: f32,
    /// The power of that mean, (m/s^2)^2.
    mean_power: f32,
    /// The power of the innovation, (m/s^2)^2.
    power: f32,
    /// Time the innovation's statistics have been kept, s.
    watched_s: f32,
}

impl HoverThrustEstimator {
    /// Starts from the configured mass.
    pub fn new(configured_mass_kg: f32, tuning: HoverTuning) -> Self {
        let mut e = Self {
            theta: 1.0,
            p: 0.0,
            tuning,
            refused_s: 0.0,
            used_s: 0.0,
            innovation_mean: 0.0,
            mean_power: 0.0,
            power: 0.0,
            watched_s: 0.0,
        };
        e.reset(configured_mass_kg);
        e
    }

    /// Forgets what was learnt and starts again from a mass.
    pub fn reset(&mut self, configured_mass_kg: f32) {
        let m = if configured_mass_kg > 1e-3 {
            configured_mass_kg
        } else {
            1.0
        };
        self.theta = 1.0 / m;
        let s = self.tuning.initial_uncertainty * self.theta;
        self.p = s * s;
        self.refused_s = 0.0;
        self.used_s = 0.0;
        self.innovation_mean = 0.0;
        self.mean_power = 0.0;
        self.power = 0.0;
        self.watched_s = 0.0;
    }

    /// One sample: `thrust_model_n` is the collective the motors are making by the thrust model
    /// (after the motors' lag), `specific_force_z` the accelerometer's body-z reading, and
    /// `correlation_s` the time over which the model's errors that are not the accelerometer's
    /// noise hold (the gusts', near the ground `height / airspeed`: MIL-F-8785C's vertical scale
    /// length is the height; see [`HoverThrustEstimator`]).
    pub fn update(
        &mut self,
        thrust_model_n: f32,
        specific_force_z: f32,
        dt_s: f32,
        correlation_s: f32,
    ) {
        if dt_s <= 0.0
            || thrust_model_n.is_nan()
            || thrust_model_n <= 0.0
            || !specific_force_z.is_finite()
        {
            return;
        }
        let walk = self.tuning.walk_per_sqrt_s * self.theta;
        self.p += walk * walk * dt_s;
        let t = thrust_model_n;
        if !self.tuning.coloured {
            self.update_white(t, specific_force_z, dt_s);
            return;
        }
        let white = self.tuning.accel_noise_m_s2 * self.tuning.accel_noise_m_s2;
        let y = specific_force_z - t * self.theta;
        // The innovation's statistics, refused samples included (left out, a gust's tail would
        // narrow the gate it failed).
        // Until they have been kept for their time constants, the averages are plain means
        // of what they have seen (started at zero, the powers said the first gusts were calm).
        self.watched_s += dt_s;
        let a_mean = clamp(dt_s / MEAN_TAU_S.at_most(self.watched_s), 0.0, 1.0);
        let a_power = clamp(dt_s / POWER_TAU_S.at_most(self.watched_s), 0.0, 1.0);
        self.innovation_mean += (y - self.innovation_mean) * a_mean;
        let m2 = self.innovation_mean * self.innovation_mean;
        self.mean_power += (m2 - self.mean_power) * a_power;
        self.power += (y * y - self.power) * a_power;
        let raw = self.power.at_least(white);
        // The coloured part: the mean's power less what white noise leaves in it, as white
        // noise of the same density at zero frequency over its correlation time.
        let floor = white * dt_s / (2.0 * MEAN_TAU_S);
        let measured = (self.mean_power - floor).at_least(0.0);
        let prior_s = correlation_s.at_least(MEAN_TAU_S);
        // Seen about the mean of a record only `w` long, a process that holds for `tau` shows
        // `1 - f(w / tau)` of its variance, `f(x) = 2 (x - 1 + exp(-x)) / x^2` (the variance of
        // that mean); `x / (x + 3)` is below it everywhere. Until the air has been watched for
        // a correlation time, the prior weighs as much as what was seen.
        let w = self.watched_s;
        let seen = measured * (w + 3.0 * prior_s) / (w + prior_s);
        let coloured = seen + (GUST_PRIOR_POWER - seen).at_least(0.0) * prior_s / (w + prior_s);
        let r = white + 2.0 * prior_s * coloured / dt_s;
        let s = t * t * self.p + r;
        let gate = t * t * self.p + raw;
        if !(s.is_finite() && gate.is_finite()) {
            return;
        }
        let g2 = self.tuning.gate_sigma * self.tuning.gate_sigma;
        // A changed mass (a dropped payload) shifts the innovation's mean for good: beyond the
        // gate of the noise the mean can have, the sample is refused, and a run of them
        // re-opens the filter. (Judged by each sample's own gate, the innovation's power,
        // which the shift itself raises, let the shifted samples in again within 0.2 s, and a
        // machine 25 % lighter was learnt at the rate of gusts: it hovered 0.9 m up in its
        // landing.) The noise is what was seen, not the prior, nor the estimate's uncertainty
        // that the prior widens: with them a 25 % lighter machine was within the gate in still
        // air. A gust's peak, its power seen, shifts the mean only for a while.
        if m2 > g2 * (seen + floor) {
            self.refused_s += dt_s;
            if self.refused_s > self.tuning.reopen_after_s {
                self.reopen();
                // The shift was the old estimate's.
                self.innovation_mean = 0.0;
            }
            return;
        }
        if y * y > g2 * gate {
            return;
        }
        // No surer than a mean over the time learnt with the noise now measured: the first
        // samples, taken before the gusts' power was known, would otherwise keep the weight
        // they were given then.
        self.p = self.p.at_least(r * dt_s / (t * t * (self.used_s + dt_s)));
        let s = t * t * self.p + r;
        self.accept(t, y, s, dt_s);
    }

    /// The controller's filter's step: the accelerometer's white noise, each sample gated.
    fn update_white(&mut self, t: f32, specific_force_z: f32, dt_s: f32) {
        let r = self.tuning.accel_noise_m_s2 * self.tuning.accel_noise_m_s2;
        let y = specific_force_z - t * self.theta;
        let s = t * t * self.p + r;
        if y * y > self.tuning.gate_sigma * self.tuning.gate_sigma * s {
            self.refused_s += dt_s;
            if self.refused_s > self.tuning.reopen_after_s {
                self.reopen();
                // Wide enough for the sample that is refused: a 5-inch that dropped 3 kg of its
                // 3.5 kg weighs a seventh of what it did, beyond four of the initial 60 %, and
                // re-opened at 60 % it refused every sample again and climbed away (an outside
                // tester).
                let jump = y / t;
                self.p = self.p.at_least(jump * jump);
            }
            return;
        }
        self.accept(t, y, s, dt_s);
    }

    /// Back to the initial uncertainty about the present estimate: a run of refusals says the
    /// mass changed.
    fn reopen(&mut self) {
        let sd = self.tuning.initial_uncertainty * self.theta;
        self.p = sd * sd;
        self.refused_s = 0.0;
        self.used_s = 0.0;
    }

    /// Takes an accepted sample of innovation `y` and innovation variance `s`.
    fn accept(&mut self, t: f32, y: f32, s: f32, dt_s: f32) {
        self.refused_s = 0.0;
        self.used_s += dt_s;
        let k = self.p * t / s;
        self.theta += k * y;
        self.p -= k * t * self.p;
        if self.theta < 1e-3 {
            self.theta = 1e-3;
        }
    }

    /// Effective mass, kg: thrust by the model per unit specific force.
    pub fn mass_kg(&self) -> f32 {
        1.0 / self.theta
    }

    /// Relative standard deviation of the estimate.
    pub fn relative_uncertainty(&self) -> f32 {
        sqrt(self.p) / self.theta
    }

    /// Time of accepted samples since the last (re)start, s.
    pub fn learnt_s(&self) -> f32 {
        self.used_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_a_mass_fifty_percent_off_within_a_second() {
        let true_mass = 1.5f32;
        let mut e = HoverThrustEstimator::new(1.0, HoverTuning::default());
        let mut x = 1u32;
        for _ in 0..1000 {
            x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = (x >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
            let thrust = true_mass * 9.81;
            e.update(thrust, thrust / true_mass + 0.2 * noise, 0.001, 1.0);
        }
        assert!(
            (e.mass_kg() - true_mass).abs() / true_mass < 0.01,
            "{}",
            e.mass_kg()
        );
        assert!(e.relative_uncertainty() < 0.01);
    }

    #[test]
    fn follows_a_dropped_payload() {
        let mut e = HoverThrustEstimator::new(2.0, HoverTuning::default());
        for _ in 0..2000 {
            e.update(2.0 * 9.81, 9.81, 0.001, 1.0);
        }
        assert!((e.mass_kg() - 2.0).abs() < 0.01);
        // Half the mass gone: the same thrust now gives twice the specific force, at first.
        for _ in 0..2000 {
            e.update(1.0 * 9.81, 9.81, 0.001, 1.0);
        }
        assert!((e.mass_kg() - 1.0).abs() < 0.02, "{}", e.mass_kg());
    }

    #[test]
    fn ignores_nonsense() {
        let mut e = HoverThrustEstimator::new(1.0, HoverTuning::default());
        e.update(f32::NAN, 9.81, 0.001, 1.0);
        e.update(10.0, f32::INFINITY, 0.001, 1.0);
        e.update(-1.0, 9.81, 0.001, 1.0);
        assert_eq!(e.mass_kg(), 1.0);
    }
    /// A uniform draw in [-0.5, 0.5) and a standard normal one (Box-Muller) from an LCG.
    struct Draws(u32);
    impl Draws {
        fn uniform(&mut self) -> f32 {
            self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (self.0 >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        }
        fn normal(&mut self) -> f32 {
            let u1 = (self.uniform() + 0.5).at_least(1e-7);
            let u2 = self.uniform() + 0.5;
            libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(2.0 * core::f32::consts::PI * u2)
        }
    }

    /// A hover in gusts: the rotors make `1 + e(t)` of the modelled thrust, `e` a Gauss-Markov
    /// process (`sigma`, `tau`), and the loop holds the height, so the specific force is g and
    /// the modelled thrust `m g / (1 + e)`. Returns the relative error of the mass learnt after
    /// `seconds` at 250 Hz and the relative uncertainty the filter claims.
    fn gusty_hover(
        tuning: HoverTuning,
        seed: u32,
        sigma: f32,
        tau: f32,
        seconds: f32,
    ) -> (f32, f32) {
        let (mass, g, dt) = (1.2f32, 9.81f32, 0.004f32);
        let mut e = HoverThrustEstimator::new(mass, tuning);
        let mut d = Draws(seed);
        let a = libm::expf(-dt / tau);
        let mut gust = sigma * d.normal();
        for _ in 0..(seconds / dt) as usize {
            gust = a * gust + sigma * libm::sqrtf(1.0 - a * a) * d.normal();
            let thrust_model = mass * g / (1.0 + gust);
            e.update(thrust_model, g + 0.3 * d.normal(), dt, tau);
        }
        ((e.mass_kg() - mass) / mass, e.relative_uncertainty())
    }

    /// The ceiling's filter in gusts holding 10 s (a hover 10 m up) with a 10 % thrust error:
    /// over 200 seeded flights the truth is within two of its standard deviations in at least
    /// 95 % after 30 s, where the controller's filter, taking the error for white noise,
    /// claims a tenth of a percent and is wrong by several.
    #[test]
    fn the_ceiling_filter_is_honest_in_gusts() {
        let (mut inside, mut inside_white, mut worst) = (0, 0, 0.0f32);
        for seed in 0..200 {
            let (err, sd) = gusty_hover(HoverTuning::coloured(), seed, 0.10, 10.0, 30.0);
            inside += usize::from(err.abs() <= 2.0 * sd);
            worst = worst.at_least(err.abs());
            let (err_w, sd_w) = gusty_hover(HoverTuning::default(), seed, 0.10, 10.0, 30.0);
            inside_white += usize::from(err_w.abs() <= 2.0 * sd_w);
        }
        assert!(inside >= 190, "{inside} of 200 within 2 sigma");
        assert!(
            inside_white < 100,
            "the white filter: {inside_white} of 200"
        );
        assert!(worst < 0.2, "worst {worst}");
    }

    /// In still air the ceiling's filter learns as the controller's does, and its claimed
    /// uncertainty falls as its prior on the gusts gives way to the calm it sees.
    #[test]
    fn the_ceiling_filter_learns_in_still_air() {
        let true_mass = 1.5f32;
        let mut e = HoverThrustEstimator::new(1.0, HoverTuning::coloured());
        let mut d = Draws(7);
        let mut claimed = [0.0f32; 2];
        for i in 0..(120.0 / 0.004) as usize {
            let thrust = true_mass * 9.81;
            e.update(thrust, 9.81 + 0.3 * d.normal(), 0.004, 10.0);
            if i == 500 {
                assert!(
                    (e.mass_kg() - true_mass).abs() / true_mass < 0.01,
                    "{}",
                    e.mass_kg()
                );
            }
            if i == 7_500 {
                claimed[0] = e.relative_uncertainty();
            }
        }
        claimed[1] = e.relative_uncertainty();
        assert!((e.mass_kg() - true_mass).abs() / true_mass < 0.002);
        assert!(
            claimed[1] < 0.5 * claimed[0] && claimed[1] < 0.02,
            "{claimed:?}"
        );
    }

    /// Six sevenths of the mass dropped: beyond four of the initial uncertainty, a re-opened
    /// filter that went back only to it refused every sample again. It re-opens wide enough
    /// for the sample it refuses and has the new mass within a second.
    #[test]
    fn the_controllers_filter_follows_a_payload_of_six_sevenths_dropped() {
        let mut e = HoverThrustEstimator::new(3.5, HoverTuning::default());
        let mut d = Draws(5);
        for _ in 0..5_000 {
            e.update(3.5 * 9.81, 9.81 + 0.3 * d.normal(), 0.004, 10.0);
        }
        assert!((e.mass_kg() - 3.5).abs() < 0.05);
        for _ in 0..250 {
            e.update(0.5 * 9.81, 9.81 + 0.3 * d.normal(), 0.004, 10.0);
        }
        assert!((e.mass_kg() - 0.5).abs() / 0.5 < 0.05, "{}", e.mass_kg());
    }

    /// A quarter of the mass dropped after a minute of still hover: the ceiling's filter sees
    /// the innovation's mean shift for good, re-opens, and has the new mass within 2 s.
    #[test]
    fn the_ceiling_filter_follows_a_dropped_payload() {
        let mut e = HoverThrustEstimator::new(1.4, HoverTuning::coloured());
        let mut d = Draws(3);
        for _ in 0..15_000 {
            e.update(1.4 * 9.81, 9.81 + 0.3 * d.normal(), 0.004, 10.0);
        }
        assert!((e.mass_kg() - 1.4).abs() < 0.01);
        for _ in 0..500 {
            e.update(1.05 * 9.81, 9.81 + 0.3 * d.normal(), 0.004, 10.0);
        }
        assert!((e.mass_kg() - 1.05).abs() / 1.05 < 0.02, "{}", e.mass_kg());
    }
}
