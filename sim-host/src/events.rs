//! Things that happen to a simulated flight at given times: a payload dropped, the link lost,
//! the barometer frozen, offset or spiking, the battery sagging, a motor weakening. Times are
//! simulated seconds from the start of the run (the ground warm-up included).

use crate::error::{Error, Result};
use crate::spec;

/// One event of a flight's timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// `kg` of payload leave the machine at `at_s`.
    PayloadDrop {
        /// When, s.
        at_s: f64,
        /// Mass dropped, kg.
        kg: f64,
    },
    /// No frames pass between host and firmware in `[from_s, to_s)`; the motors hold their last
    /// command.
    LinkLoss {
        /// Start, s.
        from_s: f64,
        /// End, s.
        to_s: f64,
    },
    /// The barometer repeats the reading it had at `from_s` until `to_s`.
    BaroFreeze {
        /// Start, s.
        from_s: f64,
        /// End, s.
        to_s: f64,
    },
    /// The barometer reads `pa` too high in the window (a blocked static port, a gust on it).
    BaroOffset {
        /// Start, s.
        from_s: f64,
        /// End, s.
        to_s: f64,
        /// Offset, Pa.
        pa: f64,
    },
    /// Every `every_s` in the window one barometer sample is off by `pa`, alternately up and down.
    BaroSpikes {
        /// Start, s.
        from_s: f64,
        /// End, s.
        to_s: f64,
        /// Spike size, Pa.
        pa: f64,
        /// Interval between spikes, s.
        every_s: f64,
    },
    /// The battery voltage falls linearly to `to_v` over `over_s` from `at_s`, and stays there.
    BatterySag {
        /// Start, s.
        at_s: f64,
        /// Final voltage, V.
        to_v: f64,
        /// Duration of the fall, s.
        over_s: f64,
    },
    /// Motor `motor` (0 to 3) gets only `factor` of its voltage from `at_s` on.
    MotorWeak {
        /// When, s.
        at_s: f64,
        /// Which motor, 0 to 3.
        motor: usize,
        /// Share of the voltage it still gets, 0 to 1.
        factor: f64,
    },
    /// From `at_s` on the sensor frames' `time_us` is off by `by_s` (negative: the host's clock
    /// went back; positive: it jumped forward).
    TimeShift {
        /// When, s.
        at_s: f64,
        /// Shift, s.
        by_s: f64,
    },
    /// At `at_s` the sensor frame is sent `count` more times (what a lossy line's resends do).
    Resend {
        /// When, s.
        at_s: f64,
        /// Extra sends, 1 to 5.
        count: u32,
    },
    /// In the window the sensor frames carry implausible readings of `part` (NaN or beyond
    /// any sensor's range: a failed driver, a corrupted sample).
    SensorGlitch {
        /// Start, s.
        from_s: f64,
        /// End, s.
        to_s: f64,
        /// Which readings.
        part: GlitchPart,
    },
}

/// The readings a [`Event::SensorGlitch`] spoils.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GlitchPart {
    /// Barometer pressure and temperature.
    Baro,
    /// Accelerometer and gyro.
    Imu,
    /// Battery voltage.
    Battery,
    /// Everything.
    All,
}

impl GlitchPart {
    /// Its name in the `--event` grammar.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baro => "baro",
            Self::Imu => "imu",
            Self::Battery => "battery",
            Self::All => "all",
        }
    }
}

/// The forms `--event` accepts.
/// Checks that no payload-drop event drops more than the payload carried, `payload_kg`: the
/// reason, naming the event and both masses, when one does. Drops that add up to more are
/// flown as the plant flies them, each taking at most what is left (the campaign draws such
/// pairs); [`drops_beyond`] tells by how much.
pub fn check_drops(events: &[Event], payload_kg: f64) -> std::result::Result<(), String> {
    for e in events {
        if let Event::PayloadDrop { kg, .. } = e {
            if *kg > payload_kg + 1e-9 {
                return Err(format!(
                    "{e} drops {} kg of a {} kg payload: a drop takes at most the payload carried",
                    spec::show(*kg),
                    spec::show(payload_kg)
                ));
            }
        }
    }
    Ok(())
}

/// The payload-drop events' sum, kg, when it is more than the payload `payload_kg` (the later
/// drops take only what is left).
pub fn drops_beyond(events: &[Event], payload_kg: f64) -> Option<f64> {
    let dropped: f64 = events
        .iter()
        .map(|e| match e {
            Event::PayloadDrop { kg, .. } => *kg,
            _ => 0.0,
        })
        .sum();
    (dropped > payload_kg + 1e-9).then_some(dropped)
}

pub const FORMS: &str = "payload-drop@T:KG, link-loss@T1..T2, baro-freeze@T1..T2, \
baro-offset@T1..T2:PA, baro-spikes@T1..T2:PA:EVERY_S, battery-sag@T:VOLTS[:OVER_S], \
motor-weak@T:MOTOR:FACTOR, time-shift@T:SECONDS, resend@T:COUNT, \
sensor-glitch@T1..T2:baro|imu|battery|all";

fn in_window(t: f64, from: f64, to: f64) -> bool {
    t >= from && t < to
}

impl Event {
    /// When it begins, s from the start.
    pub fn start_s(&self) -> f64 {
        match *self {
            Event::PayloadDrop { at_s, .. }
            | Event::BatterySag { at_s, .. }
            | Event::MotorWeak { at_s, .. }
            | Event::TimeShift { at_s, .. }
            | Event::Resend { at_s, .. } => at_s,
            Event::LinkLoss { from_s, .. }
            | Event::BaroFreeze { from_s, .. }
            | Event::BaroOffset { from_s, .. }
            | Event::BaroSpikes { from_s, .. }
            | Event::SensorGlitch { from_s, .. } => from_s,
        }
    }

    /// Parses one of [`FORMS`].
    pub fn parse(spec: &str) -> Result<Self> {
        let bad = |reason: String| Error::Option {
            option: "event",
            reason: format!("'{spec}': {reason}; the forms are {FORMS}"),
        };
        let (kind, rest) = spec
            .split_once('@')
            .ok_or_else(|| bad("no '@' after the event's kind".into()))?;
        let mut fields = rest.split(':');
        let when = fields.next().unwrap_or("");
        let args: Vec<&str> = fields.collect();
        let num = |name: &str, s: &str, lo: f64, hi: f64| -> Result<f64> {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| bad(format!("{name} '{s}' is not a number")))?;
            if !(lo..=hi).contains(&v) {
                return Err(bad(format!(
                    "{name} {} is outside {lo} to {hi}",
                    crate::spec::show(v)
                )));
            }
            Ok(v)
        };
        let time = |s: &str| num("time", s, 0.0, 1e6);
        let window = || -> Result<(f64, f64)> {
            let (a, b) = when
                .split_once("..")
                .ok_or_else(|| bad(format!("'{when}' is not a window T1..T2")))?;
            // A third dot would read as the end's decimal point (`8...9` as 8 to 0.9).
            if b.trim_start().starts_with('.') {
                return Err(bad(format!(
                    "'{when}' is not a window T1..T2: its two times are parted by two dots"
                )));
            }
            let (a, b) = (time(a)?, time(b)?);
            if b <= a {
                return Err(bad(format!(
                    "the window {a}..{b} {} (its end must come after its start)",
                    if a == b {
                        "is empty"
                    } else {
                        "ends before it starts"
                    }
                )));
            }
            Ok((a, b))
        };
        let arity = |n: usize, m: usize| -> Result<()> {
            if args.len() < n || args.len() > m {
                return Err(bad(format!(
                    "'{kind}' takes {n}{} value(s) after the time, got {}",
                    if m > n {
                        format!(" to {m}")
                    } else {
                        String::new()
                    },
                    args.len()
                )));
            }
            Ok(())
        };
        let event = match kind {
            "payload-drop" => {
                arity(1, 1)?;
                Event::PayloadDrop {
                    at_s: time(when)?,
                    kg: num("mass", args[0], 0.0, 1_000.0)?,
                }
            }
            "link-loss" => {
                arity(0, 0)?;
                let (from_s, to_s) = window()?;
                Event::LinkLoss { from_s, to_s }
            }
            "baro-freeze" => {
                arity(0, 0)?;
                let (from_s, to_s) = window()?;
                Event::BaroFreeze { from_s, to_s }
            }
            "baro-offset" => {
                arity(1, 1)?;
                let (from_s, to_s) = window()?;
                Event::BaroOffset {
                    from_s,
                    to_s,
                    pa: num("offset", args[0], -50_000.0, 50_000.0)?,
                }
            }
            "baro-spikes" => {
                arity(2, 2)?;
                let (from_s, to_s) = window()?;
                Event::BaroSpikes {
                    from_s,
                    to_s,
                    pa: num("spike", args[0], -50_000.0, 50_000.0)?,
                    every_s: num("interval", args[1], 1e-4, 1e4)?,
                }
            }
            "battery-sag" => {
                arity(1, 2)?;
                Event::BatterySag {
                    at_s: time(when)?,
                    to_v: num("voltage", args[0], 0.0, 100.0)?,
                    over_s: match args.get(1) {
                        Some(s) => num("duration", s, 0.0, 1e5)?,
                        None => 0.0,
                    },
                }
            }
            "motor-weak" => {
                arity(2, 2)?;
                // A motor is a whole number (1.5 was flown as motor 1, an outside tester).
                let motor = num("motor", args[0], 0.0, 3.0)?;
                if motor.fract() != 0.0 {
                    return Err(bad(format!("motor {motor} is not a whole number (0 to 3)")));
                }
                Event::MotorWeak {
                    at_s: time(when)?,
                    motor: motor as usize,
                    factor: num("factor", args[1], 0.0, 1.0)?,
                }
            }
            "time-shift" => {
                arity(1, 1)?;
                Event::TimeShift {
                    at_s: time(when)?,
                    by_s: num("shift", args[0], -1e4, 1e4)?,
                }
            }
            "resend" => {
                arity(1, 1)?;
                let count = num("count", args[0], 1.0, 5.0)?;
                if count.fract() != 0.0 {
                    return Err(bad(format!("count {count} is not a whole number")));
                }
                Event::Resend {
                    at_s: time(when)?,
                    count: count as u32,
                }
            }
            "sensor-glitch" => {
                arity(1, 1)?;
                let (from_s, to_s) = window()?;
                let part = match args[0].trim() {
                    "baro" => GlitchPart::Baro,
                    "imu" => GlitchPart::Imu,
                    "battery" => GlitchPart::Battery,
                    "all" => GlitchPart::All,
                    other => {
                        return Err(bad(format!(
                            "'{other}' is not a sensor (baro, imu, battery, all)"
                        )))
                    }
                };
                Event::SensorGlitch { from_s, to_s, part }
            }
            other => return Err(bad(format!("'{other}' is not an event"))),
        };
        Ok(event)
    }
}

impl std::fmt::Display for Event {
    /// The event in the `--event` grammar ([`Event::parse`] reads it back exactly).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Event::PayloadDrop { at_s, kg } => write!(f, "payload-drop@{at_s}:{kg}"),
            Event::LinkLoss { from_s, to_s } => write!(f, "link-loss@{from_s}..{to_s}"),
            Event::BaroFreeze { from_s, to_s } => write!(f, "baro-freeze@{from_s}..{to_s}"),
            Event::BaroOffset { from_s, to_s, pa } => {
                write!(f, "baro-offset@{from_s}..{to_s}:{pa}")
            }
            Event::BaroSpikes {
                from_s,
                to_s,
                pa,
                every_s,
            } => write!(f, "baro-spikes@{from_s}..{to_s}:{pa}:{every_s}"),
            Event::BatterySag { at_s, to_v, over_s } => {
                write!(f, "battery-sag@{at_s}:{to_v}:{over_s}")
            }
            Event::MotorWeak {
                at_s,
                motor,
                factor,
            } => write!(f, "motor-weak@{at_s}:{motor}:{factor}"),
            Event::TimeShift { at_s, by_s } => write!(f, "time-shift@{at_s}:{by_s}"),
            Event::Resend { at_s, count } => write!(f, "resend@{at_s}:{count}"),
            Event::SensorGlitch { from_s, to_s, part } => {
                write!(f, "sensor-glitch@{from_s}..{to_s}:{}", part.name())
            }
        }
    }
}

/// A flight's timeline and what it does to the world at a time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Timeline {
    events: Vec<Event>,
}

impl Timeline {
    /// A timeline of events.
    pub fn new(events: Vec<Event>) -> Self {
        Self { events }
    }

    /// The events.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Whether the link is down at `t`.
    pub fn link_lost(&self, t: f64) -> bool {
        self.events
            .iter()
            .any(|e| matches!(*e, Event::LinkLoss { from_s, to_s } if in_window(t, from_s, to_s)))
    }

    /// The battery voltage at `t` given its voltage before any sag, V.
    pub fn battery_v(&self, t: f64, base_v: f64) -> f64 {
        let mut v = base_v;
        for e in &self.events {
            if let Event::BatterySag { at_s, to_v, over_s } = *e {
                if t >= at_s {
                    let share = if over_s > 0.0 {
                        ((t - at_s) / over_s).min(1.0)
                    } else {
                        1.0
                    };
                    v = v.min(base_v + (to_v - base_v) * share);
                }
            }
        }
        v
    }

    /// Share of its voltage motor `i` gets at `t`.
    pub fn motor_factor(&self, t: f64, i: usize) -> f64 {
        self.events
            .iter()
            .filter_map(|e| match *e {
                Event::MotorWeak {
                    at_s,
                    motor,
                    factor,
                } if motor == i && t >= at_s => Some(factor),
                _ => None,
            })
            .fold(1.0, f64::min)
    }

    /// Payload dropped by `t`, kg.
    pub fn dropped_kg(&self, t: f64) -> f64 {
        self.events
            .iter()
            .filter_map(|e| match *e {
                Event::PayloadDrop { at_s, kg } if t >= at_s => Some(kg),
                _ => None,
            })
            .sum()
    }

    /// How far the sensor frames' clock is off at `t`, s.
    pub fn time_shift_s(&self, t: f64) -> f64 {
        self.events
            .iter()
            .filter_map(|e| match *e {
                Event::TimeShift { at_s, by_s } if t >= at_s => Some(by_s),
                _ => None,
            })
            .sum()
    }

    /// Extra sends of the sensor frame of the step that starts at `t` (step `dt`).
    pub fn resends(&self, t: f64, dt: f64) -> u32 {
        self.events
            .iter()
            .filter_map(|e| match *e {
                Event::Resend { at_s, count } if at_s >= t && at_s < t + dt => Some(count),
                _ => None,
            })
            .sum()
    }

    /// The readings spoilt at `t`: (baro, imu, battery).
    pub fn glitch(&self, t: f64) -> (bool, bool, bool) {
        let mut g = (false, false, false);
        for e in &self.events {
            if let Event::SensorGlitch { from_s, to_s, part } = *e {
                if in_window(t, from_s, to_s) {
                    let all = part == GlitchPart::All;
                    g.0 |= all || part == GlitchPart::Baro;
                    g.1 |= all || part == GlitchPart::Imu;
                    g.2 |= all || part == GlitchPart::Battery;
                }
            }
        }
        g
    }

    /// Whether a motor has weakened, by `t`, inside the IMU outage (`sensor-glitch` of the IMU)
    /// still under way at `t`: a torque no sensor the firmware reads can show.
    pub fn motor_weakened_without_imu(&self, t: f64) -> bool {
        self.events.iter().any(|e| match *e {
            Event::MotorWeak { at_s, factor, .. } if at_s <= t && factor < 1.0 => {
                self.events.iter().any(|g| {
                    matches!(*g, Event::SensorGlitch { from_s, to_s, part }
                        if matches!(part, GlitchPart::Imu | GlitchPart::All)
                            && in_window(at_s, from_s, to_s)
                            && in_window(t, from_s, to_s))
                })
            }
            _ => false,
        })
    }

    /// The earliest start of the windows under way at `t` of the events `window` picks (it
    /// gives an event's window, `None` for the others).
    fn earliest_window_under_way(
        &self,
        t: f64,
        window: impl Fn(&Event) -> Option<(f64, f64)>,
    ) -> Option<f64> {
        self.events
            .iter()
            .filter_map(|e| window(e).filter(|&(from_s, to_s)| in_window(t, from_s, to_s)))
            .map(|(from_s, _)| from_s)
            .reduce(f64::min)
    }

    /// Whether the IMU is out at `t` (a `sensor-glitch` of the IMU or of all sensors), and since
    /// when (the earliest start of the outages under way).
    pub fn imu_out_since(&self, t: f64) -> Option<f64> {
        self.earliest_window_under_way(t, |e| match *e {
            Event::SensorGlitch {
                from_s,
                to_s,
                part: GlitchPart::Imu | GlitchPart::All,
            } => Some((from_s, to_s)),
            _ => None,
        })
    }

    /// Since when the barometer tells nothing at `t` (a glitch of it, or a freeze), s.
    pub fn baro_out_since(&self, t: f64) -> Option<f64> {
        self.earliest_window_under_way(t, |e| match *e {
            Event::SensorGlitch {
                from_s,
                to_s,
                part: GlitchPart::Baro | GlitchPart::All,
            } => Some((from_s, to_s)),
            Event::BaroFreeze { from_s, to_s } => Some((from_s, to_s)),
            _ => None,
        })
    }

    /// Since when neither the IMU nor the barometer tells anything at `t`, s.
    pub fn unsensed_since(&self, t: f64) -> Option<f64> {
        Some(self.imu_out_since(t)?.max(self.baro_out_since(t)?))
    }

    /// Whether the barometer is frozen at `t`, and since when.
    pub fn baro_frozen_since(&self, t: f64) -> Option<f64> {
        self.events.iter().find_map(|e| match *e {
            Event::BaroFreeze { from_s, to_s } if in_window(t, from_s, to_s) => Some(from_s),
            _ => None,
        })
    }

    /// What the barometer's faults add to its reading at step `step` (time `t`, step `dt`), Pa.
    pub fn baro_error_pa(&self, t: f64, step: u64, dt: f64) -> f64 {
        let mut err = 0.0;
        for e in &self.events {
            match *e {
                Event::BaroOffset { from_s, to_s, pa } if in_window(t, from_s, to_s) => err += pa,
                Event::BaroSpikes {
                    from_s,
                    to_s,
                    pa,
                    every_s,
                } if in_window(t, from_s, to_s) => {
                    let period = (every_s / dt).round().max(1.0) as u64;
                    let k = step.saturating_sub((from_s / dt).round() as u64);
                    if k.is_multiple_of(period) {
                        err += if (k / period).is_multiple_of(2) {
                            pa
                        } else {
                            -pa
                        };
                    }
                }
                _ => {}
            }
        }
        err
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_parses_and_bad_ones_say_why() {
        assert_eq!(
            Event::parse("payload-drop@8:0.3").unwrap(),
            Event::PayloadDrop { at_s: 8.0, kg: 0.3 }
        );
        assert_eq!(
            Event::parse("link-loss@5..6.5").unwrap(),
            Event::LinkLoss {
                from_s: 5.0,
                to_s: 6.5
            }
        );
        assert_eq!(
            Event::parse("battery-sag@3:9.5").unwrap(),
            Event::BatterySag {
                at_s: 3.0,
                to_v: 9.5,
                over_s: 0.0
            }
        );
        assert!(matches!(
            Event::parse("baro-spikes@1..2:800:0.05").unwrap(),
            Event::BaroSpikes { every_s, .. } if every_s == 0.05
        ));
        assert!(matches!(
            Event::parse("motor-weak@4:2:0.7").unwrap(),
            Event::MotorWeak { motor: 2, .. }
        ));
        for spec in [
            "time-shift@3:-0.5",
            "resend@4.25:3",
            "sensor-glitch@2..2.5:imu",
            "link-loss@5..6.5",
            "battery-sag@3:9.5:2",
        ] {
            let e = Event::parse(spec).unwrap();
            assert_eq!(Event::parse(&e.to_string()).unwrap(), e, "{spec}");
        }
        for (spec, says) in [
            ("resend@1:2.5", "not a whole number"),
            ("sensor-glitch@1..2:gps", "not a sensor"),
            ("payload-drop", "no '@'"),
            ("gremlins@3", "'gremlins' is not an event"),
            ("link-loss@6..5", "ends before it starts"),
            ("link-loss@8...9", "parted by two dots"),
            ("link-loss@6", "not a window"),
            ("payload-drop@x:1", "time 'x' is not a number"),
            ("motor-weak@1:7:0.5", "motor 7 is outside 0 to 3"),
            (
                "motor-weak@8:1.5:0.5",
                "motor 1.5 is not a whole number (0 to 3)",
            ),
            ("baro-offset@1..2", "takes 1 value(s)"),
        ] {
            let e = Event::parse(spec).unwrap_err().to_string();
            assert!(e.contains(says) && e.contains("--event"), "{spec}: {e}");
        }
    }

    #[test]
    fn a_motor_weakened_in_an_imu_outage_is_unseen_while_it_lasts() {
        let t = Timeline::new(vec![
            Event::parse("sensor-glitch@10..20:imu").unwrap(),
            Event::parse("motor-weak@12:1:0.8").unwrap(),
            Event::parse("sensor-glitch@30..40:baro").unwrap(),
            Event::parse("motor-weak@32:2:0.8").unwrap(),
        ]);
        assert!(!t.motor_weakened_without_imu(11.0));
        assert!(t.motor_weakened_without_imu(12.0) && t.motor_weakened_without_imu(19.9));
        // The IMU back, or only the barometer out: the attitude loop sees the torque.
        assert!(!t.motor_weakened_without_imu(20.0) && !t.motor_weakened_without_imu(35.0));
        let before = Timeline::new(vec![
            Event::parse("motor-weak@5:0:0.8").unwrap(),
            Event::parse("sensor-glitch@10..20:all").unwrap(),
        ]);
        assert!(!before.motor_weakened_without_imu(15.0));
    }

    #[test]
    fn an_imu_outage_is_dated_from_its_earliest_start_under_way() {
        let t = Timeline::new(vec![
            Event::parse("sensor-glitch@10..20:imu").unwrap(),
            Event::parse("sensor-glitch@15..30:all").unwrap(),
            Event::parse("sensor-glitch@40..50:baro").unwrap(),
        ]);
        assert_eq!(t.imu_out_since(9.9), None);
        assert_eq!(t.imu_out_since(12.0), Some(10.0));
        assert_eq!(t.imu_out_since(18.0), Some(10.0));
        assert_eq!(t.imu_out_since(25.0), Some(15.0));
        // The barometer alone out: the IMU is there.
        assert_eq!(t.imu_out_since(45.0), None);
    }

    #[test]
    fn the_timeline_answers_by_time() {
        let t = Timeline::new(vec![
            Event::parse("link-loss@2..3").unwrap(),
            Event::parse("battery-sag@1:9:2").unwrap(),
            Event::parse("payload-drop@4:0.2").unwrap(),
            Event::parse("baro-spikes@5..6:100:0.01").unwrap(),
        ]);
        assert!(!t.link_lost(1.99) && t.link_lost(2.0) && !t.link_lost(3.0));
        assert_eq!(t.battery_v(0.5, 12.0), 12.0);
        assert!((t.battery_v(2.0, 12.0) - 10.5).abs() < 1e-12);
        assert_eq!(t.battery_v(10.0, 12.0), 9.0);
        assert_eq!(t.dropped_kg(3.9), 0.0);
        assert_eq!(t.dropped_kg(4.0), 0.2);
        let dt = 1e-3;
        assert_eq!(t.baro_error_pa(5.0, 5_000, dt), 100.0);
        assert_eq!(t.baro_error_pa(5.001, 5_001, dt), 0.0);
        assert_eq!(t.baro_error_pa(5.01, 5_010, dt), -100.0);
        assert_eq!(t.baro_error_pa(6.0, 6_000, dt), 0.0);
    }
}
