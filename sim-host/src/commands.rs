//! Commands sent at given times during a flight, besides the flight plan's own arm, take-off and
//! land: what an operator or a ground station might send at any moment. Scenario files list them
//! as `commands = ["set-altitude@12:25", "param@14:climb_p=3.5", "land@20"]`.

use aloft_shared::protocol::{Command, ParamId};

use crate::error::{Error, Result};

/// The forms a timed command takes.
pub const FORMS: &str = "arm@T, disarm@T, land@T, takeoff@T:ALT_AGL_M, set-altitude@T:ALT_AGL_M, \
param@T:NAME=VALUE, clock@T:LOOP_HZ (0: lockstep again; 50 to 2,000 Hz: the board's own clock)";

/// A command and when it is sent (s from the start of the run; sent with the first sensor frame
/// at or after that time while the link is up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedCommand {
    /// When, s.
    pub at_s: f64,
    /// What.
    pub command: Command,
}

impl TimedCommand {
    /// Parses one of [`FORMS`]. Values are `f32` as the wire carries them; any finite value is
    /// taken (the firmware judges ranges: an out-of-range value must be refused, not filtered
    /// here).
    pub fn parse(spec: &str) -> Result<Self> {
        let bad = |reason: String| Error::Option {
            option: "command",
            reason: format!("'{spec}': {reason}; the forms are {FORMS}"),
        };
        let (kind, rest) = spec
            .split_once('@')
            .ok_or_else(|| bad("no '@' after the command's kind".into()))?;
        let (when, arg) = match rest.split_once(':') {
            Some((w, a)) => (w, Some(a)),
            None => (rest, None),
        };
        let at_s: f64 = when
            .trim()
            .parse()
            .map_err(|_| bad(format!("time '{when}' is not a number")))?;
        if !(0.0..=1e6).contains(&at_s) {
            return Err(bad(format!(
                "time {} is outside 0 to 1e6 s",
                crate::spec::show(at_s)
            )));
        }
        let value = |s: &str| -> Result<f32> {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| bad(format!("'{s}' is not a number")))?;
            // The wire carries an f32: a value it cannot hold is refused here, in the user's
            // words (out-of-range values that fit are the firmware's to refuse).
            if !(v.is_finite() && v.abs() <= f64::from(f32::MAX)) {
                return Err(bad(format!(
                    "{s} is not a finite number a command can carry (at most {:e} in magnitude)",
                    f32::MAX
                )));
            }
            Ok(v as f32)
        };
        let need = |want: bool| -> Result<()> {
            match (want, arg) {
                (true, None) => Err(bad(format!("'{kind}' needs a value after the time"))),
                (false, Some(_)) => Err(bad(format!("'{kind}' takes no value"))),
                _ => Ok(()),
            }
        };
        let arg_str = arg.unwrap_or("");
        let command = match kind {
            "arm" => need(false).map(|_| Command::Arm)?,
            "disarm" => need(false).map(|_| Command::Disarm)?,
            "land" => need(false).map(|_| Command::Land)?,
            "takeoff" => {
                need(true)?;
                Command::TakeOff {
                    altitude_agl_m: value(arg_str)?,
                }
            }
            "set-altitude" => {
                need(true)?;
                Command::SetAltitude {
                    altitude_agl_m: value(arg_str)?,
                }
            }
            "param" => {
                need(true)?;
                let (name, v) = arg_str
                    .split_once('=')
                    .ok_or_else(|| bad("a parameter is NAME=VALUE".into()))?;
                let param = ParamId::from_name(name.trim()).ok_or_else(|| {
                    bad(format!(
                        "'{name}' is not a parameter; the parameters are {}",
                        ParamId::ALL.map(|p| p.name()).join(", ")
                    ))
                })?;
                Command::SetParam {
                    param,
                    value: value(v)?,
                }
            }
            "clock" => {
                need(true)?;
                // Any u16 is carried; the firmware judges the range (0, or 50 to 2,000 Hz).
                let loop_hz = arg_str.trim().parse::<u16>().map_err(|_| {
                    bad(format!(
                        "'{arg_str}' is not a loop rate in Hz (a whole number, 0 to 65535)"
                    ))
                })?;
                Command::Clock { loop_hz }
            }
            other => return Err(bad(format!("'{other}' is not a command"))),
        };
        Ok(Self { at_s, command })
    }
}

impl std::fmt::Display for TimedCommand {
    /// The command in the grammar of [`TimedCommand::parse`], which reads it back exactly (an
    /// `f32` prints as the shortest text that parses back to it).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Tiny and huge values in exponent form (1e30, not 31 digits), which parses back too.
        let t = crate::spec::show(self.at_s);
        let v = crate::spec::show_f32;
        match self.command {
            Command::Arm => write!(f, "arm@{t}"),
            Command::Disarm => write!(f, "disarm@{t}"),
            Command::Land => write!(f, "land@{t}"),
            Command::TakeOff { altitude_agl_m } => write!(f, "takeoff@{t}:{}", v(altitude_agl_m)),
            Command::SetAltitude { altitude_agl_m } => {
                write!(f, "set-altitude@{t}:{}", v(altitude_agl_m))
            }
            Command::SetParam { param, value } => {
                write!(f, "param@{t}:{}={}", param.name(), v(value))
            }
            Command::Clock { loop_hz } => write!(f, "clock@{t}:{loop_hz}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_reads_back_exactly_and_bad_ones_say_why() {
        for spec in [
            "arm@1",
            "disarm@2.5",
            "land@30",
            "takeoff@3:12.5",
            "set-altitude@4:0.1",
            "param@5:climb_p=3.3",
            "param@6:qnh_pa=101325",
            "clock@0:1000",
            // Tiny and huge values in exponent form (a refusal printed 1e30 as 31 digits).
            "takeoff@5:1e30",
            "land@1e-5",
        ] {
            let c = TimedCommand::parse(spec).unwrap();
            assert_eq!(c.to_string(), spec);
            assert_eq!(TimedCommand::parse(&c.to_string()).unwrap(), c);
        }
        for (spec, says) in [
            ("land", "no '@'"),
            ("jump@3", "not a command"),
            ("land@3:1", "takes no value"),
            ("takeoff@3", "needs a value"),
            ("param@3:climb_p", "NAME=VALUE"),
            ("param@3:nope=1", "not a parameter"),
            ("takeoff@3:inf", "not a finite number"),
            (
                "takeoff@3:1e308",
                "1e308 is not a finite number a command can carry",
            ),
            ("land@-1", "outside 0"),
            ("clock@1:fast", "not a loop rate"),
            ("clock@1:70000", "not a loop rate"),
        ] {
            let e = TimedCommand::parse(spec).unwrap_err().to_string();
            assert!(e.contains(says) && e.contains("--command"), "{spec}: {e}");
        }
    }
}
