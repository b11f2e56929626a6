//! What a flight is flown in and how, checked in one place.
//!
//! `sim-host fly`'s options and a scenario file's `[world]` and `[flight]` tables both become a
//! [`WorldSpec`] and a [`FlightSpec`]; [`WorldSpec::sim_config`] and [`FlightSpec::plan`] check
//! every field against the one table of [`Bound`]s and return an [`Invalid`] that names the
//! field by its path in a scenario file (`world.payload_kg`). The command line turns the path
//! into its option ([`flag_for`]), a scenario file into `file:line` ([`line_of_path`]).

use aloft_firmware::params::Params;
use aloft_shared::airframe::{Airframe, MAX_PAYLOAD_KG, MAX_VOLTAGE_V};
use aloft_shared::atmosphere::{
    Conditions, ISA_DEV_RANGE_K, MAX_ALTITUDE_M, MIN_ALTITUDE_M, P0_PA, QNH_RANGE_PA,
};
use aloft_shared::protocol::ParamId;
use serde::Deserialize;

use crate::battery::BatterySpec;
use crate::commands::TimedCommand;
use crate::events::Event;
use crate::fly::FlightPlan;
use crate::sensors::SensorErrors;
use crate::sim::{SensorNoise, SimConfig};

/// A field that is wrong: where it is, what it was, what is allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{path}: {value}: {reason}")]
pub struct Invalid {
    /// The field's path in a scenario file (`world.payload_kg`, `params.climb_p`,
    /// `events[2]`).
    pub path: String,
    /// The value as given.
    pub value: String,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl Invalid {
    /// The error of a day the atmosphere refuses, as a field of the world.
    pub fn from_atmosphere(
        qnh_pa: f64,
    ) -> impl Fn(aloft_shared::atmosphere::AtmosphereError) -> Self {
        move |e| Invalid {
            path: QNH.path.into(),
            value: format!("{} Pa", show(qnh_pa)),
            reason: e.to_string(),
        }
    }
}

/// One bounded number: its path in a scenario file, its `sim-host fly` option, its unit and its
/// closed range. The table [`BOUNDS`] holds every one; nothing else writes a range down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// Path in a scenario file.
    pub path: &'static str,
    /// Option of `sim-host fly` (without dashes).
    pub flag: &'static str,
    /// Unit, as printed.
    pub unit: &'static str,
    /// Least value.
    pub min: f64,
    /// Greatest value.
    pub max: f64,
}

impl Bound {
    /// The value if it is a finite number within the range.
    pub fn check(&self, v: f64) -> Result<f64, Invalid> {
        self.check_at(self.path, v)
    }

    /// As [`Bound::check`], for an element of a list field (`world.wind_m_s[2]`).
    pub fn check_at(&self, path: &str, v: f64) -> Result<f64, Invalid> {
        if v.is_finite() && (self.min..=self.max).contains(&v) {
            Ok(v)
        } else {
            Err(Invalid {
                path: path.to_string(),
                value: format!("{}{}", show(v), unit_suffix(self.unit)),
                reason: format!("outside {}", self.range_text()),
            })
        }
    }

    /// `0 to 10 kg`.
    pub fn range_text(&self) -> String {
        format!("{} to {}{}", self.min, self.max, unit_suffix(self.unit))
    }
}

/// A number as a message shows it: every digit it has, in exponent form when it is very large
/// or very small (1e308, not 309 digits).
pub fn show(v: f64) -> String {
    shown(v, v.abs())
}

/// [`show`] for an `f32`, in its own shortest digits (which read back to it exactly).
pub fn show_f32(v: f32) -> String {
    shown(v, f64::from(v.abs()))
}

/// `v` (of magnitude `a`) in exponent form outside 1e-4 to 1e15, plainly inside.
fn shown<T: std::fmt::Display + std::fmt::LowerExp>(v: T, a: f64) -> String {
    if a != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

macro_rules! bound {
    ($name:ident, $path:literal, $flag:literal, $unit:literal, $min:expr, $max:expr) => {
        #[doc = concat!("`", $path, "` (`--", $flag, "`), ", $unit, ".")]
        pub const $name: Bound = Bound {
            path: $path,
            flag: $flag,
            unit: $unit,
            min: $min,
            max: $max,
        };
    };
}

bound!(
    PAYLOAD,
    "world.payload_kg",
    "payload",
    "kg",
    0.0,
    MAX_PAYLOAD_KG
);
bound!(
    FIELD_ELEVATION,
    "world.field_elevation_m",
    "field-elevation",
    "m",
    MIN_ALTITUDE_M,
    MAX_ALTITUDE_M
);
bound!(
    ISA_DEV,
    "world.isa_dev_k",
    "isa-dev",
    "K",
    ISA_DEV_RANGE_K.0,
    ISA_DEV_RANGE_K.1
);
bound!(
    QNH,
    "world.qnh_pa",
    "qnh",
    "Pa",
    QNH_RANGE_PA.0,
    QNH_RANGE_PA.1
);
bound!(
    BATTERY_V,
    "world.battery_v",
    "battery-voltage",
    "V",
    0.0,
    MAX_VOLTAGE_V
);
bound!(WIND, "world.wind_m_s", "wind", "m/s", -50.0, 50.0);
bound!(GUSTS, "world.gusts_m_s", "gusts", "m/s", 0.0, 40.0);
bound!(RATE, "world.rate_hz", "rate-hz", "Hz", 50.0, 10_000.0);
bound!(
    BATTERY_CAPACITY,
    "world.battery_capacity_ah",
    "battery-capacity-ah",
    "A h",
    0.01,
    1_000.0
);
bound!(
    BATTERY_RESISTANCE,
    "world.battery_resistance_ohm",
    "battery-resistance-ohm",
    "ohm",
    0.0,
    10.0
);
bound!(
    BATTERY_CHARGE,
    "world.battery_charge",
    "battery-charge",
    "",
    0.0,
    1.0
);
bound!(
    TARGET_ALT,
    "flight.target_alt_m",
    "target-alt",
    "m",
    0.5,
    20_000.0
);
bound!(HOLD, "flight.hold_s", "duration", "s", 0.0, 3_600.0);
bound!(
    LANDING_TIMEOUT,
    "flight.landing_timeout_s",
    "landing-timeout",
    "s",
    1.0,
    3_600.0
);
bound!(
    TOLD_PAYLOAD,
    "flight.told_payload_kg",
    "told-payload",
    "kg",
    0.0,
    MAX_PAYLOAD_KG
);

/// Most steps a flight may take (warm-up, hold and the longest landing at the control rate).
pub const MAX_STEPS: f64 = 20e6;

/// Every bound of the world and the flight.
pub const BOUNDS: [Bound; 15] = [
    PAYLOAD,
    FIELD_ELEVATION,
    ISA_DEV,
    QNH,
    BATTERY_V,
    WIND,
    GUSTS,
    RATE,
    BATTERY_CAPACITY,
    BATTERY_RESISTANCE,
    BATTERY_CHARGE,
    TARGET_ALT,
    HOLD,
    LANDING_TIMEOUT,
    TOLD_PAYLOAD,
];

/// The `sim-host fly` option of a field's path (`world.wind_m_s[1]` is `--wind`,
/// `params.climb_p` is `--param`, `events[0]` is `--event`), without dashes.
pub fn flag_for(path: &str) -> String {
    let base = path.split('[').next().unwrap_or(path);
    if let Some(b) = BOUNDS.iter().find(|b| b.path == base) {
        return b.flag.to_string();
    }
    match base.split('.').next().unwrap_or(base) {
        "params" => "param".into(),
        "events" => "event".into(),
        "commands" => "command".into(),
        _ => match base {
            "world.noise" => "no-noise".into(),
            "world.sensor_errors" => "sensor-errors".into(),
            "flight.board_clock" => "board-clock".into(),
            "airframe" | "vehicle" => "airframe".into(),
            other => other.replace(['.', '_'], "-"),
        },
    }
}

/// Sensor noise: `typical` or `none`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum NoiseLevel {
    /// Datasheet noise densities.
    #[default]
    Typical,
    /// No noise.
    None,
}

/// Sensor bias, lag and quantization: `none` or `typical`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ErrorLevel {
    /// Ideal sensors.
    #[default]
    None,
    /// Datasheet bias, lag and quantization (`sim-host/src/sensors.rs`).
    Typical,
}

/// The world of a flight: the machine's load, its field, the day, the air, the sensors, the
/// battery. A scenario file's `[world]` table; `sim-host fly`'s options.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WorldSpec {
    /// Payload on board, kg.
    pub payload_kg: f64,
    /// Field elevation, m above mean sea level.
    pub field_elevation_m: f64,
    /// ISA temperature deviation, K.
    pub isa_dev_k: f64,
    /// Sea-level pressure, Pa.
    pub qnh_pa: f64,
    /// Battery voltage at the start, V (default: the airframe's nominal).
    pub battery_v: Option<f64>,
    /// Steady wind, m/s: east, north, up.
    pub wind_m_s: [f64; 3],
    /// Dryden gust intensity (wind at 20 ft), m/s.
    pub gusts_m_s: Option<f64>,
    /// Sensor noise.
    pub noise: NoiseLevel,
    /// Sensor bias, lag and quantization.
    pub sensor_errors: ErrorLevel,
    /// Noise seed.
    pub seed: u64,
    /// Control (and simulation) rate, Hz: every step is one sensor frame and one answer.
    pub rate_hz: f64,
    /// A LiPo battery of this capacity that the motors drain, A h (without it the battery
    /// holds `battery_v`).
    pub battery_capacity_ah: Option<f64>,
    /// Its internal resistance, ohm (default 0.02; needs `battery_capacity_ah`).
    pub battery_resistance_ohm: Option<f64>,
    /// Its state of charge at the start, 0 to 1 (default 1; needs `battery_capacity_ah`).
    pub battery_charge: Option<f64>,
}

impl Default for WorldSpec {
    fn default() -> Self {
        Self {
            payload_kg: 0.0,
            field_elevation_m: 0.0,
            isa_dev_k: 0.0,
            qnh_pa: P0_PA,
            battery_v: None,
            wind_m_s: [0.0; 3],
            gusts_m_s: None,
            noise: NoiseLevel::Typical,
            sensor_errors: ErrorLevel::None,
            seed: 1,
            rate_hz: 1_000.0,
            battery_capacity_ah: None,
            battery_resistance_ohm: None,
            battery_charge: None,
        }
    }
}

impl WorldSpec {
    /// The simulator's configuration for this world and an airframe, every field checked.
    pub fn sim_config(&self, airframe: Airframe) -> Result<SimConfig, Invalid> {
        let mut c = SimConfig::new(airframe);
        c.payload_kg = PAYLOAD.check(self.payload_kg)?;
        airframe
            .total_mass_kg(self.payload_kg)
            .map_err(|e| Invalid {
                path: PAYLOAD.path.into(),
                value: format!("{} kg", show(self.payload_kg)),
                reason: e.to_string(),
            })?;
        c.field_elevation_m = FIELD_ELEVATION.check(self.field_elevation_m)?;
        let qnh = QNH.check(self.qnh_pa)?;
        let dev = ISA_DEV.check(self.isa_dev_k)?;
        c.conditions = Conditions::new(qnh, dev).map_err(Invalid::from_atmosphere(qnh))?;
        if let Some(v) = self.battery_v {
            c.battery_v = BATTERY_V.check(v)?;
        }
        for (i, v) in self.wind_m_s.iter().enumerate() {
            WIND.check_at(&format!("{}[{i}]", WIND.path), *v)?;
        }
        c.wind_m_s = self.wind_m_s;
        c.gusts_m_s = self.gusts_m_s.map(|g| GUSTS.check(g)).transpose()?;
        c.noise = match self.noise {
            NoiseLevel::Typical => SensorNoise::TYPICAL,
            NoiseLevel::None => SensorNoise::NONE,
        };
        c.sensor_errors = match self.sensor_errors {
            ErrorLevel::None => SensorErrors::NONE,
            ErrorLevel::Typical => SensorErrors::TYPICAL,
        };
        c.seed = self.seed;
        c.dt_s = 1.0 / RATE.check(self.rate_hz)?;
        match self.battery_capacity_ah {
            Some(_) if self.battery_v.is_some() => {
                return Err(Invalid {
                    path: BATTERY_V.path.into(),
                    value: format!("{} V", show(self.battery_v.unwrap_or_default())),
                    reason: format!(
                        "a draining battery's voltage follows its charge ({}, --{}): give one or the other",
                        BATTERY_CHARGE.path, BATTERY_CHARGE.flag
                    ),
                })
            }
            Some(capacity) => {
                let mut b = BatterySpec::for_nominal_voltage(
                    airframe.motor.max_voltage_v,
                    BATTERY_CAPACITY.check(capacity)?,
                    BATTERY_RESISTANCE.check(self.battery_resistance_ohm.unwrap_or(0.02))?,
                );
                b.initial_charge = BATTERY_CHARGE.check(self.battery_charge.unwrap_or(1.0))?;
                c.battery = Some(b);
            }
            None => {
                for (bound, v) in [
                    (BATTERY_RESISTANCE, self.battery_resistance_ohm),
                    (BATTERY_CHARGE, self.battery_charge),
                ] {
                    if let Some(v) = v {
                        return Err(Invalid {
                            path: bound.path.into(),
                            value: format!("{}{}", show(v), unit_suffix(bound.unit)),
                            reason: format!(
                                "describes a draining battery: give its capacity as well ({}, --{})",
                                BATTERY_CAPACITY.path, BATTERY_CAPACITY.flag
                            ),
                        });
                    }
                }
            }
        }
        Ok(c)
    }
}

/// The flight: take off to a target, hold, land; the payload the firmware is told; the
/// parameters, events and commands. A scenario file's `[flight]` table with its `[params]`,
/// `events` and `commands`; `sim-host fly`'s options.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightSpec {
    /// Target above the field, m.
    pub target_alt_m: f64,
    /// From the take-off command to the land command, s.
    pub hold_s: f64,
    /// Payload the firmware is told, kg (default: the true one).
    pub told_payload_kg: Option<f64>,
    /// Longest landing, s.
    pub landing_timeout_s: f64,
    /// Firmware parameters by name, in order.
    pub params: Vec<(String, f64)>,
    /// Events, in the grammar of `fly --event`.
    pub events: Vec<String>,
    /// Commands, in the grammar of `fly --command`.
    pub commands: Vec<String>,
    /// The firmware runs on its own clock (`Command::Clock`) at the control rate instead of in
    /// lockstep: in a link silence it acts.
    pub board_clock: bool,
}

impl FlightSpec {
    /// A flight to a target, held for a time, with nothing else.
    pub fn new(target_alt_m: f64, hold_s: f64) -> Self {
        Self {
            target_alt_m,
            hold_s,
            told_payload_kg: None,
            landing_timeout_s: 120.0,
            params: Vec::new(),
            events: Vec::new(),
            commands: Vec::new(),
            board_clock: false,
        }
    }

    /// The flight plan and its events at a control rate, every field checked, and the flight
    /// no longer than [`MAX_STEPS`] steps.
    pub fn plan(&self, rate_hz: f64) -> Result<(FlightPlan, Vec<Event>), Invalid> {
        let mut plan = FlightPlan::new(
            TARGET_ALT.check(self.target_alt_m)?,
            HOLD.check(self.hold_s)?,
        );
        plan.landing_timeout_s = LANDING_TIMEOUT.check(self.landing_timeout_s)?;
        let rate = RATE.check(rate_hz)?;
        let steps = (plan.warmup_s + plan.hold_s + plan.landing_timeout_s) * rate;
        if steps > MAX_STEPS {
            return Err(Invalid {
                path: HOLD.path.into(),
                value: format!("{} s", show(plan.hold_s)),
                reason: format!(
                    "with a landing of up to {} s at {rate} Hz the flight may be {:.1} million steps; \
                     at most {} million (about half a minute of work): shorten it or lower the rate",
                    plan.landing_timeout_s,
                    steps / 1e6,
                    MAX_STEPS / 1e6
                ),
            });
        }
        if self.board_clock {
            let (lo, hi) = aloft_firmware::flight::LOOP_HZ_RANGE;
            if !(f64::from(lo)..=f64::from(hi)).contains(&rate) || rate.fract() != 0.0 {
                return Err(Invalid {
                    path: "flight.board_clock".into(),
                    value: "true".into(),
                    reason: format!(
                        "the board's own clock runs the loop at a whole number of Hz from {lo} to {hi}, and here at the control rate, {rate} Hz"
                    ),
                });
            }
            plan.loop_hz = rate as u16;
        }
        plan.told_payload_kg = self
            .told_payload_kg
            .map(|p| TOLD_PAYLOAD.check(p))
            .transpose()?;
        for (i, (name, value)) in self.params.iter().enumerate() {
            let p = param(name, *value)?;
            if p.0 == ParamId::PayloadKg && self.told_payload_kg.is_some() {
                return Err(Invalid {
                    path: format!("params.{name}"),
                    value: show(*value),
                    reason: format!(
                        "the payload the firmware is told is {} (--{}): give one or the other",
                        TOLD_PAYLOAD.path, TOLD_PAYLOAD.flag
                    ),
                });
            }
            if self.params[..i]
                .iter()
                .any(|(n, _)| n.trim() == name.trim())
            {
                return Err(Invalid {
                    path: format!("params.{name}"),
                    value: show(*value),
                    reason: "given twice (the last would win silently)".into(),
                });
            }
            plan.params.push(p);
        }
        let listed = |list: &str, i: usize, text: &str, e: crate::error::Error| {
            let reason = match e {
                crate::error::Error::Option { reason, .. } => reason,
                other => other.to_string(),
            };
            let quoted = format!("'{text}'");
            Invalid {
                path: format!("{list}[{i}]"),
                reason: reason
                    .strip_prefix(&format!("{quoted}: "))
                    .map_or(reason.clone(), str::to_string),
                value: quoted,
            }
        };
        let events = self
            .events
            .iter()
            .enumerate()
            .map(|(i, e)| Event::parse(e).map_err(|err| listed("events", i, e, err)))
            .collect::<Result<Vec<_>, _>>()?;
        plan.commands = self
            .commands
            .iter()
            .enumerate()
            .map(|(i, c)| TimedCommand::parse(c).map_err(|err| listed("commands", i, c, err)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok((plan, events))
    }
}

/// A firmware parameter by name and value, checked as the firmware will see it (in `f32`:
/// 1.01 is 1.00999999 there) against its range.
pub fn param(name: &str, value: f64) -> Result<(ParamId, f32), Invalid> {
    let path = format!("params.{name}");
    let id = ParamId::from_name(name.trim()).ok_or_else(|| Invalid {
        path: path.clone(),
        value: show(value),
        reason: format!(
            "not a parameter; the parameters are {}",
            ParamId::ALL.map(|p| p.name()).join(", ")
        ),
    })?;
    if id == ParamId::QnhPa {
        // The flight sends the day's QNH after the parameters: this one would be overwritten.
        return Err(Invalid {
            path,
            value: show(value),
            reason: format!(
                "the altimeter setting is the world's {} (--{}); a timed command \
                 `param@T:qnh_pa=...` before the arming at 1 s sends another (once armed \
                 the firmware refuses it: NotOnGround)",
                QNH.path, QNH.flag
            ),
        });
    }
    let (lo, hi) = Params::range(id);
    let v = value as f32;
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok((id, v))
    } else {
        Err(Invalid {
            path,
            value: show(value),
            reason: format!("outside {lo} to {hi}"),
        })
    }
}

/// The 1-based line of a field's path (`world.payload_kg`, `events[2]`, `params.climb_p`) in a
/// TOML text: the line of its value, or of the nearest enclosing table or array that is there;
/// 0 when none is.
pub fn line_of_path(text: &str, path: &str) -> usize {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else {
        return 0;
    };
    let line = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
    let mut table = doc.get_ref();
    let mut found = 0;
    let mut segments = path.split('.').peekable();
    while let Some(segment) = segments.next() {
        let (key, index) = match segment.split_once('[') {
            Some((k, rest)) => (k, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (segment, None),
        };
        let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == key) else {
            return found;
        };
        found = line(k.span().start);
        let mut value = v;
        if let Some(i) = index {
            match value.get_ref() {
                DeValue::Array(items) => match items.get(i) {
                    Some(item) => {
                        found = line(item.span().start);
                        value = item;
                    }
                    None => return found,
                },
                _ => return found,
            }
        }
        match (value.get_ref(), segments.peek()) {
            (DeValue::Table(t), Some(_)) => table = t,
            _ => return found,
        }
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bound_names_a_distinct_path_and_flag_and_a_real_range() {
        for (i, a) in BOUNDS.iter().enumerate() {
            assert!(
                a.min.is_finite() && a.max.is_finite() && a.min < a.max,
                "{a:?}"
            );
            assert_eq!(flag_for(a.path), a.flag);
            for b in &BOUNDS[i + 1..] {
                assert_ne!(a.path, b.path);
                assert_ne!(a.flag, b.flag);
            }
        }
        assert_eq!(flag_for("world.wind_m_s[2]"), "wind");
        assert_eq!(flag_for("params.climb_p"), "param");
        assert_eq!(flag_for("events[3]"), "event");
    }

    #[test]
    fn a_bound_refuses_non_finite_values_and_names_its_range() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.1, 1e9] {
            let e = PAYLOAD.check(v).unwrap_err();
            assert_eq!(e.path, "world.payload_kg");
            assert!(e.reason.contains("0 to"), "{e}");
        }
        assert_eq!(PAYLOAD.check(0.25), Ok(0.25));
    }

    #[test]
    fn battery_options_need_a_capacity() {
        let a = crate::airframes::resolve("f450-3s").unwrap().airframe;
        let w = WorldSpec {
            battery_charge: Some(0.5),
            ..WorldSpec::default()
        };
        let e = w.sim_config(a).unwrap_err();
        assert_eq!(e.path, "world.battery_charge");
        let w = WorldSpec {
            battery_capacity_ah: Some(2.2),
            battery_charge: Some(0.5),
            ..WorldSpec::default()
        };
        assert!(w.sim_config(a).unwrap().battery.is_some());
    }

    #[test]
    fn the_line_of_a_path_is_where_its_value_is() {
        let text = "name = \"x\"\nevents = [\n  \"link-loss@1..2\",\n  \"bad\",\n]\n\n[world]\nseed = 3\npayload_kg = 9\nwind_m_s = [0, 0,\n 99]\n\n[flight]\nseed_ish = 1\n";
        assert_eq!(line_of_path(text, "world.payload_kg"), 9);
        assert_eq!(line_of_path(text, "world.seed"), 8);
        assert_eq!(line_of_path(text, "world.wind_m_s[2]"), 11);
        assert_eq!(line_of_path(text, "events[1]"), 4);
        assert_eq!(line_of_path(text, "flight.target_alt_m"), 13);
        assert_eq!(line_of_path(text, "params.climb_p"), 0);
    }
}
