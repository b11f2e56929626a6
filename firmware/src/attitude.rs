//! Attitude stabilisation: PID on roll and pitch toward level (or a commanded tilt) and PI on the
//! yaw rate, as body torques scaled by the inertia. The integrals take up steady torques the
//! model does not know (a weak motor, an off-centre payload), so the attitude holds without a
//! standing error; they are bounded and frozen while the mixer saturates.

use crate::math::clamp;

/// Gains of the attitude loop, as the natural frequency and damping of the closed loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeGains {
    /// Closed-loop natural frequency of roll and pitch, rad/s.
    pub natural_frequency_rad_s: f32,
    /// Damping ratio of roll and pitch.
    pub damping: f32,
    /// Integral gain of roll and pitch relative to the proportional one, 1/s.
    pub integral_per_s: f32,
    /// Yaw-rate damping, 1/s.
    pub yaw_rate_gain: f32,
    /// Yaw-rate integral gain, 1/s^2.
    pub yaw_integral: f32,
    /// Bound of each integral term, rad/s^2 (angular acceleration it may command). A motor at
    /// 75 % of its voltage on an F450 needs about 37 rad/s^2 of steady pitch torque; at 25 the
    /// rest came from a standing tilt of 0.2 rad, and the machine flew off and fell.
    pub max_integral_rad_s2: f32,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        Self {
            natural_frequency_rad_s: 12.0,
            damping: 0.9,
            integral_per_s: 4.0,
            yaw_rate_gain: 4.0,
            yaw_integral: 4.0,
            max_integral_rad_s2: 80.0,
        }
    }
}

/// Without the IMU the loop holds its trim open loop: the integrals, on each axis where their
/// low-pass over this time, s, ...
const TRIM_TAU_S: f32 = 1.0;
/// ... is farther than this from zero, rad/s^2; none on the others. Within it the trim is the
/// noise the integrals follow (about 1e-3 rad/s^2 in an F450's hover, up to 0.03 in
/// moderate gusts, 0.07 after a take-off from the attitude estimate's error in its
/// accelerations), not a torque the machine needs (a motor 1 % weak on an F450 needs about
/// 1.2 rad/s^2, and its low-pass passes this bound within 0.15 s): held open loop, 1e-3
/// rad/s^2 of it tilted an F450 by 0.4 rad in 30 s of a blind descent, and the tilted thrust
/// dropped it from 30 m at 5.2 m/s; 0.042 tilted one by 0.37 rad in the 4 s of a landing
/// from 4.7 m, touching down at 0.67 m/s.
const TRIM_DEADBAND_RAD_S2: f32 = 0.15;

/// The attitude controller's state: its integrals.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AttitudeController {
    /// Gains.
    pub gains: AttitudeGains,
    integral_rad_s2: [f32; 3],
    /// The integrals low-passed over [`TRIM_TAU_S`], rad/s^2.
    trim_lp_rad_s2: [f32; 3],
    /// The collective thrust the integrals were learnt at, low-passed over [`TRIM_TAU_S`], N
    /// (0 before any).
    trim_collective_n: f32,
    /// The angular acceleration the last step's torques asked beyond the integrals' (which
    /// carry the torques the model does not know, so cancel them), rad/s^2: what a held
    /// command turns the machine at (none after a step on the trim alone).
    steering_rad_s2: [f32; 3],
}

impl AttitudeController {
    /// Clears the integrals (on arming).
    pub fn reset(&mut self) {
        self.integral_rad_s2 = [0.0; 3];
        self.trim_lp_rad_s2 = [0.0; 3];
        self.trim_collective_n = 0.0;
        self.steering_rad_s2 = [0.0; 3];
    }

    /// The angular acceleration the last step's torques steered at beyond the trim, rad/s^2
    /// (zero after a step on the trim alone, [`AttitudeController::hold_trim`]).
    pub fn steering_rad_s2(&self) -> [f32; 3] {
        self.steering_rad_s2
    }

    /// A step flown on the trim alone ([`AttitudeController::trim_torques`]): it steers at
    /// nothing the trim does not cancel.
    pub fn hold_trim(&mut self) {
        self.steering_rad_s2 = [0.0; 3];
    }

    /// The collective thrust flown this step while the integrals learn, N (finite, positive).
    pub fn learn_collective(&mut self, collective_n: f32, dt_s: f32) {
        if !(collective_n.is_finite() && collective_n > 0.0) {
            return;
        }
        if self.trim_collective_n > 0.0 {
            self.trim_collective_n +=
                (collective_n - self.trim_collective_n) * clamp(dt_s / TRIM_TAU_S, 0.0, 1.0);
        } else {
            self.trim_collective_n = collective_n;
        }
    }

    /// The torques of the trim held without the IMU at a collective of `collective_n` (N), N m:
    /// the integrals, none on an axis whose trim is within the loop's noise
    /// ([`TRIM_DEADBAND_RAD_S2`]), scaled by the collective over the one they were learnt at
    /// (within a quarter and twice): the torque a weak motor takes away grows with its thrust (a
    /// motor at 95 % trimmed at 9 N held open loop through a landing's flare to 12 N rolled an
    /// F450 to 0.96 rad 0.3 m up).
    pub fn trim_torques(&self, inertia_kg_m2: [f32; 3], collective_n: f32) -> [f32; 3] {
        let scale = if self.trim_collective_n > 0.0 && collective_n.is_finite() {
            clamp(collective_n / self.trim_collective_n, 0.25, 2.0)
        } else {
            1.0
        };
        let mut t = [0.0; 3];
        for (k, t) in t.iter_mut().enumerate() {
            if self.trim_lp_rad_s2[k].abs() > TRIM_DEADBAND_RAD_S2 {
                *t = inertia_kg_m2[k] * self.integral_rad_s2[k] * scale;
            }
        }
        t
    }

    /// The integral terms, rad/s^2.
    pub fn integrals(&self) -> [f32; 3] {
        self.integral_rad_s2
    }

    /// Body torques that bring roll and pitch to the setpoint and stop the yaw rotation, N m.
    /// `integrate` is false on the ground and while the mixer saturates.
    pub fn torques(
        &mut self,
        attitude_rad: [f32; 3],
        attitude_setpoint_rad: [f32; 2],
        body_rate_rad_s: [f32; 3],
        inertia_kg_m2: [f32; 3],
        dt_s: f32,
        integrate: bool,
    ) -> [f32; 3] {
        let g = self.gains;
        let wn = g.natural_frequency_rad_s;
        let kp = wn * wn;
        let kd = 2.0 * g.damping * wn;
        let err = [
            attitude_setpoint_rad[0] - attitude_rad[0],
            attitude_setpoint_rad[1] - attitude_rad[1],
        ];
        if integrate && dt_s > 0.0 {
            let lim = g.max_integral_rad_s2;
            for (i, e) in err.iter().enumerate() {
                self.integral_rad_s2[i] = clamp(
                    self.integral_rad_s2[i] + kp * g.integral_per_s * e * dt_s,
                    -lim,
                    lim,
                );
            }
            self.integral_rad_s2[2] = clamp(
                self.integral_rad_s2[2] - g.yaw_integral * body_rate_rad_s[2] * dt_s,
                -lim,
                lim,
            );
            let a = clamp(dt_s / TRIM_TAU_S, 0.0, 1.0);
            for (lp, i) in self.trim_lp_rad_s2.iter_mut().zip(self.integral_rad_s2) {
                *lp += (i - *lp) * a;
            }
        }
        let i = self.integral_rad_s2;
        let steer = [
            kp * err[0] - kd * body_rate_rad_s[0],
            kp * err[1] - kd * body_rate_rad_s[1],
            -g.yaw_rate_gain * body_rate_rad_s[2],
        ];
        self.steering_rad_s2 = steer.map(|a| if a.is_finite() { a } else { 0.0 });
        [
            inertia_kg_m2[0] * (steer[0] + i[0]),
            inertia_kg_m2[1] * (steer[1] + i[1]),
            inertia_kg_m2[2] * (steer[2] + i[2]),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torques_oppose_the_error_and_the_rate() {
        let mut c = AttitudeController::default();
        let t = c.torques(
            [0.1, -0.1, 0.0],
            [0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.01; 3],
            0.001,
            false,
        );
        assert!(t[0] < 0.0 && t[1] > 0.0 && t[2] < 0.0);
        assert_eq!(
            c.torques([0.0; 3], [0.0; 2], [0.0; 3], [0.01; 3], 0.001, true),
            [0.0; 3]
        );
    }

    #[test]
    fn the_integral_takes_up_a_steady_torque_and_stays_bounded() {
        // A rigid body with a constant disturbance torque: the integral must cancel it, so the
        // roll error goes to zero.
        let (inertia, disturbance, dt) = (0.01f32, 0.05f32, 0.001f32);
        let mut c = AttitudeController::default();
        let (mut roll, mut rate) = (0.0f32, 0.0f32);
        for _ in 0..20_000 {
            let t = c.torques(
                [roll, 0.0, 0.0],
                [0.0; 2],
                [rate, 0.0, 0.0],
                [inertia; 3],
                dt,
                true,
            );
            rate += (t[0] + disturbance) / inertia * dt;
            roll += rate * dt;
        }
        assert!(roll.abs() < 1e-3, "roll {roll}");
        assert!((c.integrals()[0] * inertia + disturbance).abs() < 1e-3);
        // Frozen: a huge error does not wind it up; let loose, it stays bounded.
        let push = |c: &mut AttitudeController, integrate: bool| {
            c.torques(
                [1.0, 1.0, 0.0],
                [0.0; 2],
                [0.0, 0.0, 5.0],
                [inertia; 3],
                dt,
                integrate,
            )
        };
        let before = c.integrals();
        push(&mut c, false);
        assert_eq!(c.integrals(), before);
        for _ in 0..100_000 {
            push(&mut c, true);
        }
        let bound = AttitudeGains::default().max_integral_rad_s2;
        assert!(c.integrals().iter().all(|i| i.abs() <= bound));
    }

    /// The trim held without the IMU: none while the integrals only follow noise; the integral
    /// itself once its low-pass stands beyond the noise (a weak motor), within 0.15 s of it.
    #[test]
    fn the_trim_held_without_the_imu_is_none_within_the_noise() {
        let (inertia, dt) = (0.01f32, 0.001f32);
        let mut c = AttitudeController::default();
        let mut noise = 0.37f32;
        for _ in 0..10_000 {
            noise = (noise * 997.0 + 0.123).fract();
            let e = 2e-4 * (noise - 0.5);
            c.torques([e, -e, 0.0], [0.0; 2], [0.0; 3], [inertia; 3], dt, true);
        }
        assert!(c.integrals()[0] != 0.0);
        assert_eq!(c.trim_torques([inertia; 3], 8.0), [0.0; 3]);
        for _ in 0..150 {
            c.torques([0.2, 0.0, 0.0], [0.0; 2], [0.0; 3], [inertia; 3], dt, true);
        }
        let t = c.trim_torques([inertia; 3], 8.0);
        assert_eq!(t[0], inertia * c.integrals()[0]);
        assert!(t[0] < 0.0 && t[1] == 0.0 && t[2] == 0.0, "{t:?}");
        // Learnt at 8 N, held at 10 N: a fifth more torque; never more than twice.
        c.learn_collective(8.0, dt);
        let more = c.trim_torques([inertia; 3], 10.0);
        assert!((more[0] / t[0] - 1.25).abs() < 1e-6, "{more:?}");
        assert_eq!(c.trim_torques([inertia; 3], 1e9)[0], 2.0 * t[0]);
        assert_eq!(c.trim_torques([inertia; 3], f32::NAN)[0], t[0]);
        c.reset();
        assert_eq!(c.trim_torques([inertia; 3], 8.0), [0.0; 3]);
    }
}
