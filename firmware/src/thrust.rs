//! The one thrust model of the controller: eq. (5) with the rotor speed proportional to the
//! motor voltage (`T = rho k (u bf)^2` per rotor for a command `u` and a battery at `bf` times the
//! rated voltage), the motor driver clipping the voltage at the rated one, and the motors' lag.
//!
//! A brushless motor (`motor_load` `x0` and `no_load_share` `eta` not zero) turns faster where
//! the air is thin: with the voltage share `e = u bf` and `w = (e - eta) / (1 - eta)`, its speed
//! over the speed at sea level and full command is `w (1 + sqrt(1 + x0)) / (1 + sqrt(1 + x0 r
//! w))` (`r` the density over sea level's), the closed form of the host's motor equation
//! (`docs/model.md`, "Propulsion"); the thrust is `rho k` times its square. Its inverse is
//! closed too: with `y = sqrt(T / (rho k)) / (1 + sqrt(1 + x0))`, `w = y (2 + x0 r y)`.
//! The altitude loop, the mixer, the hover-thrust estimator and the ceiling estimator all speak
//! through it, so a thrust and the command that gives it agree everywhere.

use crate::math::Bounds;
use crate::math::{clamp, sqrt};

/// Highest battery voltage the controller arms on, as a share of `battery_nominal_v` (a full
/// LiPo cell is 4.2 V against 3.7 V nominal, 1.135): above it the pack is not the airframe's
/// (more cells) or the reading is wrong, and the thrust would be beyond the model.
pub const BATTERY_MAX_SHARE: f32 = 1.2;
/// Lowest battery share the thrust model uses (below it the battery failsafe has long acted);
/// it only keeps the inverse finite. It was 0.2, and `estimate --battery-voltage 1` told a
/// thrust/weight of 0.14 for a pack at 9 % (an outside tester): the thrust at 1 % of the rated
/// voltage is 1e-4 of the rated, which no machine flies on.
const BATTERY_MIN_SHARE: f32 = 0.01;

/// Sea-level standard density, kg/m^3 (the density a brushless motor's load is given at).
const RHO0: f32 = aloft_shared::atmosphere::RHO0_KG_M3 as f32;

/// The thrust model at one moment: the thrust gain, the battery and the motor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustModel {
    /// Thrust of one rotor at full command and the rated voltage per unit density, N per kg/m^3
    /// (at sea-level density for a brushless motor).
    pub gain: f32,
    /// Battery voltage over the rated, limited to what the model can use.
    pub battery_factor: f32,
    /// A brushless motor's load at sea level and full command (0: the paper's law).
    pub motor_load: f32,
    /// A brushless motor's no-load drop over the rated voltage.
    pub no_load_share: f32,
}

impl ThrustModel {
    /// The model for a thrust gain and a battery reading (`None`: the rated voltage), by the
    /// paper's law.
    pub fn new(gain: f32, battery_v: Option<f32>, nominal_v: f32) -> Self {
        let battery_factor = match battery_v {
            Some(v) => clamp(v / nominal_v, BATTERY_MIN_SHARE, BATTERY_MAX_SHARE),
            None => 1.0,
        };
        Self {
            gain,
            battery_factor,
            motor_load: 0.0,
            no_load_share: 0.0,
        }
    }

    /// The same model with a brushless motor's constants (each clamped to its parameter's
    /// range; both 0 is the paper's law).
    pub fn with_motor(self, motor_load: f32, no_load_share: f32) -> Self {
        Self {
            motor_load: clamp(
                motor_load,
                0.0,
                aloft_shared::airframe::MAX_MOTOR_LOAD as f32,
            ),
            no_load_share: clamp(
                no_load_share,
                0.0,
                aloft_shared::airframe::MAX_NO_LOAD_SHARE as f32,
            ),
            ..self
        }
    }

    /// Whether the speed is proportional to the voltage (the paper's law).
    pub fn is_paper(&self) -> bool {
        !(self.motor_load > 0.0 || self.no_load_share > 0.0)
    }

    /// A brushless motor's speed at the voltage share `e` and this density, over its speed at
    /// sea level and full command (0 where it does not turn).
    #[cfg_attr(target_os = "none", inline(never))]
    fn speed_share(&self, e: f32, density_kg_m3: f32) -> f32 {
        let w = (e - self.no_load_share) / (1.0 - self.no_load_share);
        if w.is_nan() || w <= 0.0 {
            return 0.0;
        }
        let x = self.motor_load * density_kg_m3.at_least(0.0) / RHO0;
        w * (1.0 + sqrt(1.0 + self.motor_load)) / (1.0 + sqrt(1.0 + x * w))
    }

    /// A brushless motor's thrust at the voltage share `e`, N. (On the target the thrust model's
    /// functions are not inlined: inlined at each of their calls they took 4 kB more flash.)
    #[cfg_attr(target_os = "none", inline(never))]
    fn brushless_thrust(&self, e: f32, density_kg_m3: f32) -> f32 {
        let s = self.speed_share(e, density_kg_m3);
        density_kg_m3 * self.gain * s * s
    }

    /// The battery factor as far as it adds thrust: the driver clips the voltage at the rated
    /// one, so a fuller pack reaches full thrust at a lower command but gives no more.
    pub fn thrust_factor(&self) -> f32 {
        self.battery_factor.at_most(1.0)
    }

    /// Gain for commands: a command `u` gives `rho * command_gain * u^2` per rotor (below the
    /// clip), N per kg/m^3.
    pub fn command_gain(&self) -> f32 {
        self.gain * self.battery_factor * self.battery_factor
    }

    /// Thrust of one rotor at full command now, N.
    #[cfg_attr(target_os = "none", inline(never))]
    pub fn rotor_max_n(&self, density_kg_m3: f32) -> f32 {
        let tf = self.thrust_factor();
        if !self.is_paper() {
            return self.brushless_thrust(tf, density_kg_m3);
        }
        density_kg_m3 * self.gain * tf * tf
    }

    /// What a rotor's thrust demand may reach in command space (full command, which gives a
    /// weak motor more even where a healthy one has stopped gaining), N.
    #[cfg_attr(target_os = "none", inline(never))]
    pub fn command_max_n(&self, density_kg_m3: f32) -> f32 {
        let full = if self.is_paper() {
            density_kg_m3 * self.command_gain()
        } else {
            self.brushless_thrust(self.battery_factor, density_kg_m3)
        };
        full.at_least(self.rotor_max_n(density_kg_m3))
    }

    /// The command that gives a thrust now, unclamped (above 1: beyond full command).
    pub fn command_unclamped(&self, thrust_n: f32, density_kg_m3: f32) -> f32 {
        if self.is_paper() {
            let denom = density_kg_m3 * self.command_gain();
            if denom.is_nan() || denom <= 0.0 {
                return 0.0;
            }
            return sqrt(thrust_n / denom);
        }
        self.brushless_command(thrust_n, density_kg_m3)
    }

    /// A brushless motor's command for a thrust, unclamped.
    #[cfg_attr(target_os = "none", inline(never))]
    fn brushless_command(&self, thrust_n: f32, density_kg_m3: f32) -> f32 {
        let denom = density_kg_m3 * self.gain;
        if denom.is_nan() || denom <= 0.0 || thrust_n.is_nan() || thrust_n <= 0.0 {
            return 0.0;
        }
        let y = sqrt(thrust_n / denom) / (1.0 + sqrt(1.0 + self.motor_load));
        let w = y * (2.0 + self.motor_load * density_kg_m3 / RHO0 * y);
        (self.no_load_share + (1.0 - self.no_load_share) * w) / self.battery_factor
    }

    /// The command (0 to 1) that gives a thrust now.
    #[cfg_attr(target_os = "none", inline(never))]
    pub fn command_for(&self, thrust_n: f32, density_kg_m3: f32) -> f32 {
        clamp(self.command_unclamped(thrust_n, density_kg_m3), 0.0, 1.0)
    }

    /// The thrust a (lagged) command gives now, N.
    #[cfg_attr(target_os = "none", inline(never))]
    pub fn thrust_of(&self, command: f32, density_kg_m3: f32) -> f32 {
        if !self.is_paper() {
            let e = (command * self.battery_factor).at_most(self.thrust_factor());
            return self.brushless_thrust(e, density_kg_m3);
        }
        (density_kg_m3 * self.command_gain() * command * command)
            .at_most(self.rotor_max_n(density_kg_m3))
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

    /// The collective thrust of the lagged commands by the model with each rotor's inflow at
    /// an axial climb rate through the disks (m/s), N: each rotor's own static thrust sets its
    /// induced velocity, as in the plant (`aloft_shared::rotor::climb_thrust_factor`).
    pub fn thrust_in_climb_n(
        &self,
        model: &ThrustModel,
        density_kg_m3: f32,
        disk_area_m2: f32,
        climb_m_s: f32,
    ) -> f32 {
        self.command
            .iter()
            .map(|u| {
                let t = model.thrust_of(*u, density_kg_m3);
                t * crate::altitude::inflow_factor(t, density_kg_m3, disk_area_m2, climb_m_s)
            })
            .sum()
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
    use aloft_shared::airframe::{Airframe, F450_3S};

    /// The f450-3s with a 920 KV brushless motor (`airframes/f450-3s-brushless.toml`).
    fn brushless(resistance_ohm: f64, no_load_current_a: f64) -> Airframe {
        let a = F450_3S.with_brushless(920.0, resistance_ohm, no_load_current_a);
        assert_eq!(a.validate(), Ok(()));
        a
    }

    /// The lagged commands' thrust in a climb is each rotor's static thrust times the inflow
    /// factor on its own induced velocity (the plant's law), and the static thrust at rest.
    #[test]
    fn each_rotor_s_inflow_is_on_its_own_thrust() {
        let m = ThrustModel::new(12.0, Some(11.1), 11.1);
        let (rho, area) = (1.2, 0.05);
        let lag = MotorLag {
            command: [0.5, 0.6, 0.7, 0.4],
        };
        assert_eq!(
            lag.thrust_in_climb_n(&m, rho, area, 0.0),
            lag.thrust_n(&m, rho)
        );
        for v in [-3.0, -0.6, 0.5, 4.0] {
            let want: f32 = lag
                .command
                .iter()
                .map(|u| {
                    let t = m.thrust_of(*u, rho);
                    t * crate::altitude::inflow_factor(t, rho, area, v)
                })
                .sum();
            assert_eq!(lag.thrust_in_climb_n(&m, rho, area, v), want);
        }
    }

    /// The controller's closed form gives the host's motor equation's thrust at every density,
    /// command and battery, and its inverse gives the command back.
    #[test]
    fn a_brushless_motor_follows_the_hosts_motor_equation() {
        for (r, i0) in [(0.248, 0.5), (0.05, 0.0), (0.4, 1.5), (0.7, 1.5)] {
            let a = brushless(r, i0);
            let p = crate::params::Params::for_airframe(&a);
            for bf in [0.8f32, 1.0, 1.1] {
                let m = ThrustModel::new(p.thrust_gain, Some(bf * 11.1), 11.1)
                    .with_motor(p.motor_load, p.no_load_share);
                assert!(!m.is_paper());
                for rho in [1.4f32, 1.225, 0.8, 0.4, 0.1] {
                    for u in [0.3f32, 0.5, 0.8, 1.0] {
                        let volts = f64::from((u * bf).at_most(1.0)) * 11.1;
                        let host = a.steady_thrust_n(f64::from(rho), volts) / 4.0;
                        let fw = f64::from(m.thrust_of(u, rho));
                        assert!(
                            (fw / host - 1.0).abs() < 2e-5,
                            "R {r} I0 {i0} bf {bf} rho {rho} u {u}: {fw} vs {host}"
                        );
                        if u * bf < 1.0 {
                            let back = m.command_for(fw as f32, rho);
                            assert!((back - u).abs() < 1e-4, "{back} vs {u}");
                        }
                    }
                }
            }
        }
        // Zero constants are the paper's law, bit for bit.
        let paper = ThrustModel::new(12.0, Some(10.0), 11.1);
        let same = paper.with_motor(0.0, 0.0);
        assert!(same.is_paper());
        for u in [0.1f32, 0.6, 1.0] {
            assert_eq!(paper.thrust_of(u, 1.1), same.thrust_of(u, 1.1));
            assert_eq!(paper.command_for(5.0, 1.1), same.command_for(5.0, 1.1));
        }
        assert_eq!(
            ThrustModel::new(12.0, None, 11.1).with_motor(f32::NAN, f32::NAN),
            ThrustModel::new(12.0, None, 11.1).with_motor(0.0, 0.0)
        );
    }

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
            BATTERY_MIN_SHARE
        );
        // A pack at 9 % of its rated voltage gives 0.8 % of the rated thrust, not the floor's.
        let low = ThrustModel::new(12.0, Some(1.0), 11.1);
        let share = low.rotor_max_n(1.0) / 12.0;
        assert!((share - (1.0f32 / 11.1).powi(2)).abs() < 1e-6, "{share}");
        assert!(ThrustModel::new(12.0, Some(0.0), 11.1).rotor_max_n(1.0) <= 12.0 * 1e-4 + 1e-9);
    }
}
