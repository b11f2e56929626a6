//! The mixer: the inverse of eq. (2) from collective thrust and body torques to four rotor
//! thrusts (the plant's rotor layout, `aloft_shared::dynamics::rotor_shares`), then to motor
//! commands through eq. (5) (`T = rho k u^2`), with saturation that keeps attitude authority by
//! giving up collective thrust first.

use aloft_shared::dynamics::rotor_shares;

use crate::math::{clamp, sqrt};

/// The rotors' geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mixer {
    /// Arm length, m.
    pub arm_length_m: f32,
    /// Rotor torque per unit thrust, m.
    pub yaw_arm_m: f32,
}

/// The mixer's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixOutput {
    /// Rotor thrusts after saturation, N.
    pub thrust_n: [f32; 4],
    /// Whether the collective was changed to fit the limits.
    pub saturated: bool,
}

impl Mixer {
    /// Rotor thrusts for a collective and torques, each within `min_n..=max_n`. When the
    /// differential part does not fit the rotors' range, yaw gives way first (scaled down until
    /// roll and pitch fit: a multirotor that loses yaw keeps flying, one that loses roll or pitch
    /// does not, as PX4's and ArduPilot's mixers also decide); then the collective is moved
    /// (attitude authority wins over thrust); when even that is not enough, each rotor is
    /// clipped.
    pub fn mix(&self, collective_n: f32, torque_nm: [f32; 3], min_n: f32, max_n: f32) -> MixOutput {
        let (attitude, yaw) = rotor_shares(torque_nm, self.arm_length_m, self.yaw_arm_m);
        let spread = |k: f32| -> (f32, f32) {
            let mut hi = f32::MIN;
            let mut lo = f32::MAX;
            for (a, y) in attitude.iter().zip(yaw) {
                let d = a + k * y;
                hi = if d > hi { d } else { hi };
                lo = if d < lo { d } else { lo };
            }
            (hi, lo)
        };
        let room = max_n - min_n;
        let mut share = 1.0f32;
        let (hi, lo) = spread(1.0);
        let mut saturated = false;
        if hi - lo > room {
            // The spread is convex in the yaw share: bisect for the largest share that fits.
            let (mut ok, mut bad) = (0.0f32, 1.0f32);
            for _ in 0..12 {
                let mid = 0.5 * (ok + bad);
                let (h, l) = spread(mid);
                if h - l <= room {
                    ok = mid;
                } else {
                    bad = mid;
                }
            }
            share = ok;
            saturated = true;
        }
        let (hi, lo) = spread(share);
        let diff = [0, 1, 2, 3].map(|i| match (attitude.get(i), yaw.get(i)) {
            (Some(a), Some(y)) => a + share * y,
            _ => 0.0,
        });
        let mut base = collective_n / 4.0;
        if base + hi > max_n {
            base = max_n - hi;
            saturated = true;
        }
        if base + lo < min_n {
            base = min_n - lo;
            saturated = true;
        }
        MixOutput {
            thrust_n: diff.map(|d| clamp(base + d, min_n, max_n)),
            saturated,
        }
    }
}

/// Motor command (0 to 1) that gives `thrust_n` at density `rho` with thrust gain `k`
/// (`T = rho k u^2`, eq. 5 with speed proportional to command).
pub fn command_for_thrust(thrust_n: f32, density_kg_m3: f32, gain: f32) -> f32 {
    let denom = density_kg_m3 * gain;
    if denom.is_nan() || denom <= 0.0 {
        return 0.0;
    }
    clamp(sqrt(thrust_n / denom), 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::dynamics::mix as forward;

    const M: Mixer = Mixer {
        arm_length_m: 0.25,
        yaw_arm_m: 0.02,
    };

    #[test]
    fn inverse_of_eq2_within_limits() {
        let out = M.mix(20.0, [0.2, -0.1, 0.01], 0.0, 10.0);
        assert!(!out.saturated);
        let w = forward(out.thrust_n.map(f64::from), 0.25, 0.02);
        assert!((w.thrust_n - 20.0).abs() < 1e-4);
        assert!((w.torque_nm[0] - 0.2).abs() < 1e-5);
        assert!((w.torque_nm[1] + 0.1).abs() < 1e-5);
        assert!((w.torque_nm[2] - 0.01).abs() < 1e-5);
    }

    #[test]
    fn saturation_keeps_the_torques() {
        // Full collective with a roll demand: collective gives way, roll torque stays.
        let out = M.mix(40.0, [0.5, 0.0, 0.0], 0.0, 10.0);
        assert!(out.saturated);
        let w = forward(out.thrust_n.map(f64::from), 0.25, 0.02);
        assert!((w.torque_nm[0] - 0.5).abs() < 1e-5);
        assert!(w.thrust_n < 40.0);
        assert!(out.thrust_n.iter().all(|t| (0.0..=10.0).contains(t)));
    }

    /// Roll and pitch that fit the rotors' range are kept whole when yaw does not fit with
    /// them: yaw gives way.
    #[test]
    fn yaw_gives_way_to_roll_and_pitch() {
        // A pitch demand that uses most of the range, and a large yaw demand.
        let out = M.mix(20.0, [0.0, 2.0, 0.5], 0.0, 10.0);
        assert!(out.saturated);
        let w = forward(out.thrust_n.map(f64::from), 0.25, 0.02);
        assert!((w.torque_nm[1] - 2.0).abs() < 1e-3, "{w:?}");
        assert!(w.torque_nm[2] > 0.0 && w.torque_nm[2] < 0.5, "{w:?}");
        assert!(out.thrust_n.iter().all(|t| (0.0..=10.0).contains(t)));
    }

    #[test]
    fn command_inverts_eq5() {
        let u = command_for_thrust(5.0, 1.2, 10.0);
        assert!((1.2 * 10.0 * u * u - 5.0).abs() < 1e-5);
        assert_eq!(command_for_thrust(1e9, 1.2, 10.0), 1.0);
        assert_eq!(command_for_thrust(1.0, 0.0, 10.0), 0.0);
        assert_eq!(command_for_thrust(f32::NAN, 1.2, 10.0), 0.0);
    }
}
