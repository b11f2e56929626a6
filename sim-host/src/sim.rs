//! The simulated world: the 6-DOF plant of `aloft_shared::dynamics` in an atmosphere above a
//! field, and the sensors the flight controller reads, with seeded noise so runs repeat.

use aloft_shared::airframe::Airframe;
use aloft_shared::atmosphere::{Conditions, DensityModel, DensityProfile};
use aloft_shared::dynamics::{Air, Plant, State, StepReport};
use aloft_shared::protocol::SensorFrame;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::battery::{Battery, BatterySpec};
use crate::error::{Error, Result};
use crate::events::Timeline;
use crate::sensors::{quantize, Lag, SensorErrors};
use crate::spec;
use crate::turbulence::Dryden;

/// Standard deviations of the sensor noise (zero switches a sensor's noise off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorNoise {
    /// Barometric pressure, Pa (1.2 Pa is about 0.1 m, an MS5611 at its highest resolution).
    pub baro_pa: f64,
    /// Barometer temperature, K.
    pub baro_temperature_k: f64,
    /// Accelerometer, per axis, m/s^2.
    pub accel_m_s2: f64,
    /// Gyro, per axis, rad/s.
    pub gyro_rad_s: f64,
    /// Battery voltage, V.
    pub battery_v: f64,
}

impl SensorNoise {
    /// No noise at all.
    pub const NONE: Self = Self {
        baro_pa: 0.0,
        baro_temperature_k: 0.0,
        accel_m_s2: 0.0,
        gyro_rad_s: 0.0,
        battery_v: 0.0,
    };

    /// Typical noise of flight-controller-grade MEMS sensors.
    pub const TYPICAL: Self = Self {
        baro_pa: 1.2,
        baro_temperature_k: 0.05,
        accel_m_s2: 0.05,
        gyro_rad_s: 0.003,
        battery_v: 0.01,
    };
}

/// Everything that defines a simulated world.
#[derive(Clone, Copy, Debug)]
pub struct SimConfig {
    /// The machine.
    pub airframe: Airframe,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Field elevation above mean sea level, m.
    pub field_elevation_m: f64,
    /// The day's atmosphere.
    pub conditions: Conditions,
    /// Density model for the thrust (pressure and temperature always follow the ISA).
    pub density_model: DensityModel,
    /// Sensor noise.
    pub noise: SensorNoise,
    /// Seed of the noise.
    pub seed: u64,
    /// Simulation (and control) step, s.
    pub dt_s: f64,
    /// Battery voltage, V: the motors get their command times this, and the controller reads it.
    pub battery_v: f64,
    /// Induced-inflow thrust loss in climb (off: eq. (5) at any speed).
    pub inflow: bool,
    /// Steady wind, m/s (east, north, up).
    pub wind_m_s: [f64; 3],
    /// A battery that the motors drain, with its sag under load; `None`: the constant
    /// `battery_v` (closed-form tests use that).
    pub battery: Option<BatterySpec>,
    /// Dryden gusts of this intensity (wind speed at 20 ft, m/s) on top of the steady wind;
    /// `None`: steady wind only.
    pub gusts_m_s: Option<f64>,
    /// Sensor bias, lag and quantization (noise is `noise`).
    pub sensor_errors: SensorErrors,
}

impl SimConfig {
    /// A calm standard day at sea level with typical sensors, 1 kHz.
    pub fn new(airframe: Airframe) -> Self {
        Self {
            airframe,
            payload_kg: 0.0,
            field_elevation_m: 0.0,
            conditions: Conditions::STANDARD,
            density_model: DensityModel::Isa,
            noise: SensorNoise::TYPICAL,
            seed: 1,
            dt_s: 1e-3,
            battery_v: airframe.motor.max_voltage_v,
            inflow: true,
            wind_m_s: [0.0; 3],
            battery: None,
            gusts_m_s: None,
            sensor_errors: SensorErrors::NONE,
        }
    }
}

/// The world in motion.
#[derive(Clone, Debug)]
pub struct Sim {
    /// The plant.
    pub plant: Plant,
    /// Its state.
    pub state: State,
    config: SimConfig,
    density: DensityProfile,
    step: u64,
    rng: ChaCha8Rng,
    voltages: [f64; 4],
    timeline: Timeline,
    frozen_pa: Option<f64>,
    /// The altitude of the last sensor frame, m, and the plant's density there, kg/m^3.
    density_here: Option<(f64, f64)>,
    /// Landing-gear contact after a touchdown: samples left and the deceleration they read,
    /// m/s^2 (the plant stops the machine within one step; the legs take `CONTACT_S`).
    contact: Option<(u32, f64)>,
    battery: Option<Battery>,
    gusts: Option<Dryden>,
    baro_lag: Lag,
    battery_lag: Lag,
    accel_lag: [Lag; 3],
    gyro_lag: [Lag; 3],
}

/// How long the landing gear takes to stop a touchdown, s: the accelerometer feels the stop
/// spread over this time, as it does on real legs.
pub const CONTACT_S: f64 = 0.02;

impl Sim {
    /// A world with the machine at rest on the field.
    pub fn new(config: SimConfig) -> Result<Self> {
        config.airframe.validate().map_err(|e| Error::Airframe {
            origin: "airframe".into(),
            reason: e.to_string(),
        })?;
        // The ranges of `crate::spec`, for a configuration built without it.
        let mass_kg = config
            .airframe
            .total_mass_kg(spec::PAYLOAD.check(config.payload_kg)?)
            .map_err(|e| spec::Invalid {
                path: spec::PAYLOAD.path.into(),
                value: format!("{} kg", crate::spec::show(config.payload_kg)),
                reason: e.to_string(),
            })?;
        spec::FIELD_ELEVATION.check(config.field_elevation_m)?;
        spec::RATE.check(1.0 / config.dt_s)?;
        if let Some(b) = &config.battery {
            b.validate()?;
        }
        if let Some(g) = config.gusts_m_s {
            spec::GUSTS.check(g)?;
        }
        for (i, w) in config.wind_m_s.iter().enumerate() {
            spec::WIND.check_at(&format!("{}[{i}]", spec::WIND.path), *w)?;
        }
        spec::BATTERY_V.check(config.battery_v)?;
        let density = config.density_model.profile(config.conditions);
        Ok(Self {
            plant: Plant {
                airframe: config.airframe,
                mass_kg,
                density,
                ground_msl_m: config.field_elevation_m,
                air: Air {
                    wind_m_s: config.wind_m_s,
                },
                inflow: config.inflow,
            },
            state: State::at_rest(config.field_elevation_m),
            config,
            density,
            step: 0,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            voltages: [0.0; 4],
            timeline: Timeline::default(),
            frozen_pa: None,
            density_here: None,
            contact: None,
            battery: config.battery.map(Battery::new),
            gusts: config.gusts_m_s.map(|w| Dryden::new(w, config.seed)),
            baro_lag: Lag::default(),
            battery_lag: Lag::default(),
            accel_lag: [Lag::default(); 3],
            gyro_lag: [Lag::default(); 3],
        })
    }

    /// Schedules what will happen to this flight.
    pub fn set_timeline(&mut self, timeline: Timeline) {
        self.timeline = timeline;
    }

    /// The flight's timeline.
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    /// Whether the link is down now.
    pub fn link_lost(&self) -> bool {
        self.timeline.link_lost(self.time_s())
    }

    /// The battery voltage now, V.
    pub fn battery_v(&self) -> f64 {
        let base = self
            .battery
            .as_ref()
            .map_or(self.config.battery_v, Battery::terminal_v);
        self.timeline.battery_v(self.time_s(), base)
    }

    /// The battery model, if the world has one.
    pub fn battery(&self) -> Option<&Battery> {
        self.battery.as_ref()
    }

    /// Mass now (payload drops included), kg.
    pub fn mass_kg(&self) -> f64 {
        self.plant.mass_kg
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.config.dt_s
    }

    /// Simulated time, microseconds.
    pub fn time_us(&self) -> u64 {
        (self.time_s() * 1e6).round() as u64
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// True altitude above mean sea level, m.
    pub fn altitude_msl_m(&self) -> f64 {
        self.state.position_m[2]
    }

    /// True altitude above the field, m.
    pub fn altitude_agl_m(&self) -> f64 {
        self.state.position_m[2] - self.config.field_elevation_m
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        sigma * z
    }

    /// What the sensors read now.
    pub fn sensor_frame(&mut self) -> SensorFrame {
        let n = self.config.noise;
        let z = self.state.position_m[2];
        let air = self.density.isa().at(z);
        // The plant's density here: the ISA's is the air's own, computed once (a `pow` a call,
        // the same bits), and the next step starts from it.
        let rho = if self.plant.density == self.density && self.density.model() == DensityModel::Isa
        {
            air.density_kg_m3
        } else {
            self.plant.density.density_kg_m3(z)
        };
        self.density_here = Some((z, rho));
        let mut f = self
            .plant
            .specific_force_body_at(&self.state, &self.voltages, rho);
        if let Some((_, decel)) = self.contact {
            f[2] += decel;
        }
        let w = self.state.body_rate_rad_s;
        let t = self.time_s();
        let e = self.config.sensor_errors;
        let dt = self.config.dt_s;
        let lagged = self.baro_lag.step(air.pressure_pa, e.baro_lag_s, dt);
        let mut pressure = lagged + e.baro_bias_pa + self.gauss(n.baro_pa);
        pressure += self.timeline.baro_error_pa(t, self.step, self.config.dt_s);
        pressure = quantize(pressure, e.baro_lsb_pa);
        if self.timeline.baro_frozen_since(t).is_some() {
            pressure = *self.frozen_pa.get_or_insert(pressure);
        } else {
            self.frozen_pa = None;
        }
        let battery = self.battery_lag.step(self.battery_v(), e.battery_lag_s, dt);
        // The noise is drawn in the same order whatever the errors, so runs stay comparable.
        let temperature = air.temperature_k + self.gauss(n.baro_temperature_k);
        let mut accel = [0.0f32; 3];
        for (i, a) in accel.iter_mut().enumerate() {
            let lagged = self.accel_lag[i].step(f[i], e.imu_lag_s, dt);
            let x = lagged + e.accel_bias_m_s2[i] + self.gauss(n.accel_m_s2);
            *a = quantize(x, e.accel_lsb_m_s2) as f32;
        }
        let mut gyro = [0.0f32; 3];
        for (i, g) in gyro.iter_mut().enumerate() {
            let lagged = self.gyro_lag[i].step(w[i], e.imu_lag_s, dt);
            let x = lagged + e.gyro_bias_rad_s[i] + self.gauss(n.gyro_rad_s);
            *g = quantize(x, e.gyro_lsb_rad_s) as f32;
        }
        let shifted_s = t + self.timeline.time_shift_s(t);
        let mut frame = SensorFrame {
            time_us: (shifted_s.max(0.0) * 1e6).round() as u64,
            baro_pressure_pa: pressure as f32,
            baro_temperature_k: temperature as f32,
            accel_m_s2: accel,
            gyro_rad_s: gyro,
            battery_v: quantize(
                battery + e.battery_bias_v + self.gauss(n.battery_v),
                e.battery_lsb_v,
            ) as f32,
        };
        // A glitch spoils readings the way the wire can carry: NaN is a reading the driver
        // marked invalid (a saturated one arrives at full scale, which is plausible).
        let (baro, imu, battery) = self.timeline.glitch(t);
        if baro {
            frame.baro_pressure_pa = f32::NAN;
            frame.baro_temperature_k = f32::NAN;
        }
        if imu {
            frame.accel_m_s2 = [f32::NAN; 3];
            frame.gyro_rad_s = [f32::NAN; 3];
        }
        if battery {
            frame.battery_v = f32::NAN;
        }
        frame
    }

    /// Applies motor commands (0 to 1 of the battery voltage) for one step.
    pub fn advance(&mut self, motor: [f32; 4]) -> StepReport {
        let t = self.time_s();
        let battery = self.battery_v();
        let timeline = &self.timeline;
        let mut i = 0;
        self.voltages = motor.map(|m| {
            let m = f64::from(m);
            let share = timeline.motor_factor(t, i);
            i += 1;
            if m.is_finite() {
                m.clamp(0.0, 1.0) * battery * share
            } else {
                0.0
            }
        });
        let floor = self.config.airframe.mass_kg;
        let configured = self.config.airframe.mass_kg + self.config.payload_kg;
        self.plant.mass_kg = (configured - timeline.dropped_kg(t)).max(floor);
        if let Some(g) = self.gusts.as_mut() {
            let mean = self.config.wind_m_s;
            let v = self.state.velocity_m_s;
            let airspeed =
                ((v[0] - mean[0]).powi(2) + (v[1] - mean[1]).powi(2) + (v[2] - mean[2]).powi(2))
                    .sqrt();
            let height = self.state.position_m[2] - self.config.field_elevation_m;
            let gust = g.step(self.config.dt_s, height, airspeed, mean);
            self.plant.air.wind_m_s = [mean[0] + gust[0], mean[1] + gust[1], mean[2] + gust[2]];
        }
        let z0 = self.state.position_m[2];
        let rho0 = match self.density_here.take() {
            Some((z, rho)) if z.to_bits() == z0.to_bits() => rho,
            _ => self.plant.density.density_kg_m3(z0),
        };
        let report = self
            .plant
            .step_from(&mut self.state, &self.voltages, self.config.dt_s, rho0);
        self.step += 1;
        if let Some(b) = self.battery.as_mut() {
            let rho = self.density.density_kg_m3(self.state.position_m[2]);
            let power_w = crate::battery::electrical_power_w(
                &self.config.airframe,
                rho,
                &self.state.rotor_speed_rad_s,
                &self.voltages,
            );
            b.draw(power_w, self.config.dt_s);
        }
        // The stop, spread over whole samples so that they add up to the touchdown speed.
        self.contact = match (report.touchdown_speed_m_s, self.contact) {
            (Some(v), _) => {
                let n = (CONTACT_S / self.config.dt_s).round().max(1.0);
                Some((n as u32, v / (n * self.config.dt_s)))
            }
            (None, Some((left, decel))) if left > 1 => Some((left - 1, decel)),
            _ => None,
        };
        report
    }

    /// Control voltages applied in the last step, V.
    pub fn voltages(&self) -> [f64; 4] {
        self.voltages
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::F450_3S;

    #[test]
    fn sensors_read_the_field_at_rest() {
        let mut cfg = SimConfig::new(F450_3S);
        cfg.noise = SensorNoise::NONE;
        cfg.field_elevation_m = 1_000.0;
        let mut sim = Sim::new(cfg).unwrap();
        let s = sim.sensor_frame();
        assert!((f64::from(s.baro_pressure_pa) - 89_876.0).abs() < 20.0);
        assert!((f64::from(s.accel_m_s2[2]) - aloft_shared::gravity_m_s2(1_000.0)).abs() < 1e-5);
        sim.advance([0.0; 4]);
        assert_eq!(sim.altitude_agl_m(), 0.0);
        assert_eq!(sim.time_us(), 1000);
    }

    #[test]
    fn noise_is_seeded() {
        let cfg = SimConfig::new(F450_3S);
        let a = Sim::new(cfg).unwrap().sensor_frame();
        let b = Sim::new(cfg).unwrap().sensor_frame();
        assert_eq!(a, b);
        let mut other = cfg;
        other.seed = 2;
        assert_ne!(a, Sim::new(other).unwrap().sensor_frame());
    }

    #[test]
    fn bad_configuration_is_refused_with_the_field_named() {
        let mut cfg = SimConfig::new(F450_3S);
        cfg.field_elevation_m = 30_000.0;
        assert!(Sim::new(cfg)
            .unwrap_err()
            .to_string()
            .contains("world.field_elevation_m"));
        let mut cfg = SimConfig::new(F450_3S);
        cfg.payload_kg = -1.0;
        assert!(Sim::new(cfg).unwrap_err().to_string().contains("payload"));
    }
}
