//! The one thrust model of the controller: eq. (5) with the rotor speed proportional to the
//! motor voltage (`T = rho k (u bf)^2` per rotor for a command `u` and a battery at `bf` times the
//! rated voltage), the motor driver clipping the voltage at the rated one, and the motors' lag.
//! The altitude loop, the mixer, the hover-thrust estimator and the ceiling estimator all speak
//! through it, so a thrust and the command that gives it agree everywhere.

use crate::math::{clamp, sqrt};

/// Highest battery voltage the controller arms on, as a share of `battery_nominal_v` (a full
/// LiPo cell is 4.2 V against 3.7 V nominal, 1.135): above it the pack is not the airframe's
/// (more cells) or the reading is wrong, and the thrust would be beyond the model.
pub const BATTERY_MAX_SHARE: f32 = 1.2;
/// Lowest battery share the thrust model uses (below it the battery failsafe has long acted).
const BATTERY_MIN_SHARE: f32 = 0.2;

/// The thrust model at one moment: the thrust gain and the battery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustModel {
    /// Thrust of one rotor at full command and the rated voltage per unit density, N per kg/m^3.
    pub gain: f32,
    /// Battery voltage over the rated, limited to what the model can use.
    pub battery_factor: f32,
}

impl ThrustModel {
    /// The model for a thrust gain and a battery reading (`None`: the rated voltage).
    pub fn new(gain: f32, battery_v: Option<f32>, nominal_v: f32) -> Self {
        let battery_factor = match battery_v {
            Some(v) => clamp(v / nominal_v, BATTERY_MIN_SHARE, BATTERY_MAX_SHARE),
            None => 1.0,
        };
        Self {
            gain,
            battery_factor,
        }
    }

    /// The battery factor as far as it adds thrust: the driver clips the voltage at the rated
    /// one, so a fuller pack reaches full thrust at a lower command but gives no more.
    pub fn thrust_factor(&self) -> f32 {
        self.battery_factor.min(1.0)
    }

    /// Gain for commands: a command `u` gives `rho * command_gain * u^2` per rotor (below the
    /// clip), N per kg/m^3.
    pub fn command_gain(&self) -> f32 {
        self.gain * self.battery_factor * self.battery_factor
    }

    /// Thrust of one rotor at full command now, N.
    pub fn rotor_max_n(&self, density_kg_m3: f32) -> f32 {
        let tf = self.thrust_factor();
        density_kg_m3 * self.gain * tf * tf
    }

    /// What a rotor's thrust demand may reach in command space (full command, which gives a
    /// weak motor more even where a healthy one has stopped gaining), N.
    pub fn command_max_n(&self, density_kg_m3: f32) -> f32 {
        (density_kg_m3 * self.command_gain()).max(self.rotor_max_n(density_kg_m3))
    }

    /// The command (0 to 1) that gives a thrust now.
    pub fn command_for(&self, thrust_n: f32, density_kg_m3: f32) -> f32 {
        let denom = density_kg_m3 * self.command_gain();
        if denom.is_nan() || denom <= 0.0 {
            return 0.0;
        }
        clamp(sqrt(thrust_n / denom), 0.0, 1.0)
    }

    /// The thrust a (lagged) command gives now, N.
    pub fn thrust_of(&self, command: f32, density_kg_m3: f32) -> f32 {
        (density_kg_m3 * self.command_gain() * command * command)
            .min(self.rotor_max_n(density_kg_m3))
    }
}

/// The motors' speed as the thrust model follows it: each command lagged by the motor time
/// constant.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MotorLag {
    /// The lagged commands.
    pub command: [f32; 4],
}

impl MotorLag {
    /// One step towards the commands sent.
    pub fn step(&mut self, commands: &[f32; 4], time_constant_s: f32, dt_s: f32) {
        let alpha = clamp(dt_s / time_constant_s, 0.0, 1.0);
        for (w, u) in self.command.iter_mut().zip(commands) {
            *w += (*u - *w) * alpha;
        }
    }

    /// The collective thrust of the lagged commands by the model, N.
    pub fn thrust_n(&self, model: &ThrustModel, density_kg_m3: f32) -> f32 {
        self.command
            .iter()
            .map(|u| model.thrust_of(*u, density_kg_m3))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A command and its thrust invert each other below the clip, and a fuller pack gives no
    /// more than the rated thrust.
    #[test]
    fn commands_and_thrusts_agree_and_the_clip_holds() {
        for v in [8.0f32, 11.1, 12.6] {
            let m = ThrustModel::new(12.0, Some(v), 11.1);
            let rho = 1.0;
            let top = m.rotor_max_n(rho);
            assert!(top <= 12.0 + 1e-4, "{v} V: {top} N");
            for share in [0.1f32, 0.5, 0.9, 1.0] {
                let t = share * top;
                let u = m.command_for(t, rho);
                assert!(
                    (m.thrust_of(u, rho) - t).abs() < 1e-3 * top,
                    "{v} V {share}"
                );
            }
            assert!((m.thrust_of(1.0, rho) - top).abs() < 1e-4);
        }
        let over = ThrustModel::new(12.0, Some(100.0), 11.1);
        assert_eq!(over.battery_factor, BATTERY_MAX_SHARE);
        assert_eq!(
            ThrustModel::new(12.0, Some(f32::NAN), 11.1).battery_factor,
            0.2
        );
    }
}
