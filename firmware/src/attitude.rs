//! Attitude stabilisation: PD on roll and pitch toward level (or a commanded tilt) and rate
//! damping on yaw, as body torques scaled by the inertia.

/// Gains of the attitude loop, as the natural frequency and damping of the closed loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeGains {
    /// Closed-loop natural frequency of roll and pitch, rad/s.
    pub natural_frequency_rad_s: f32,
    /// Damping ratio of roll and pitch.
    pub damping: f32,
    /// Yaw-rate damping, 1/s.
    pub yaw_rate_gain: f32,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        Self {
            natural_frequency_rad_s: 8.0,
            damping: 0.9,
            yaw_rate_gain: 4.0,
        }
    }
}

/// Body torques that bring roll and pitch to the setpoint and stop the yaw rotation, N m.
pub fn attitude_torques(
    gains: &AttitudeGains,
    attitude_rad: [f32; 3],
    attitude_setpoint_rad: [f32; 2],
    body_rate_rad_s: [f32; 3],
    inertia_kg_m2: [f32; 3],
) -> [f32; 3] {
    let wn = gains.natural_frequency_rad_s;
    let kp = wn * wn;
    let kd = 2.0 * gains.damping * wn;
    [
        inertia_kg_m2[0]
            * (kp * (attitude_setpoint_rad[0] - attitude_rad[0]) - kd * body_rate_rad_s[0]),
        inertia_kg_m2[1]
            * (kp * (attitude_setpoint_rad[1] - attitude_rad[1]) - kd * body_rate_rad_s[1]),
        -inertia_kg_m2[2] * gains.yaw_rate_gain * body_rate_rad_s[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torques_oppose_the_error_and_the_rate() {
        let g = AttitudeGains::default();
        let t = attitude_torques(&g, [0.1, -0.1, 0.0], [0.0, 0.0], [0.0, 0.0, 1.0], [0.01; 3]);
        assert!(t[0] < 0.0 && t[1] > 0.0 && t[2] < 0.0);
        assert_eq!(
            attitude_torques(&g, [0.0; 3], [0.0; 2], [0.0; 3], [0.01; 3]),
            [0.0; 3]
        );
    }
}
