//! The host's errors: each names what was wrong (file, field, value, allowed range).

use std::path::PathBuf;

/// Everything that can go wrong on the host.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A command-line value is invalid.
    #[error("--{option}: {reason}")]
    Option {
        /// The option's name without dashes.
        option: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// An environment variable's value is invalid.
    #[error("environment variable {variable}: {reason}")]
    Environment {
        /// The variable.
        variable: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An airframe file or preset is invalid.
    #[error("{origin}: {reason}")]
    Airframe {
        /// The file or preset name.
        origin: String,
        /// What is wrong (field, value, range, or the parse error with its line).
        reason: String,
    },
    /// The link to the firmware failed.
    #[error("link: {0}")]
    Link(String),
    /// The firmware refused a command the flight needs.
    #[error("the firmware refused to {command}: {reason:?} ({}){}", explain(*reason), detail.map(|d| format!(": here {d}")).unwrap_or_default())]
    Refused {
        /// What was asked (`arm`, `take off`).
        command: &'static str,
        /// The firmware's reason code.
        reason: aloft_shared::protocol::RejectReason,
        /// Which check, when the host can tell it from what it sent.
        detail: Option<&'static str>,
    },
    /// A field of the world or the flight is wrong (named by its scenario-file path; the
    /// command line names its option instead, a scenario file its line).
    #[error("{0}")]
    Invalid(#[from] crate::spec::Invalid),
    /// A plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
    /// A campaign report given to `merge` is invalid, or the reports are not all the shards
    /// of one campaign.
    #[error("{file}: {reason}")]
    Report {
        /// The report's file (or `merge` for the reports together).
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A scenario file is invalid.
    #[error("{file}{}: {field}: {reason}", if *line > 0 { format!(":{line}") } else { String::new() })]
    Scenario {
        /// The file.
        file: String,
        /// The line (1-based; 0 when the field is missing).
        line: usize,
        /// The field (dotted path).
        field: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
}

/// Result with the host's error.
pub type Result<T> = std::result::Result<T, Error>;

/// Reads a text file of at most `max_bytes` (a device or a file that never ends, such as
/// `/dev/zero`, is refused once it passes the limit instead of filling the memory).
pub fn read_text(path: &std::path::Path, max_bytes: u64, what: &str) -> Result<String> {
    use std::io::Read;
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    // A fifo or a device would block or never end: only a regular file is read.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::other(format!(
            "not a regular file ({}): {what} is read from a file",
            if meta.is_dir() {
                "a folder"
            } else {
                "a device or a pipe"
            }
        ))));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(io(std::io::Error::other(format!(
            "longer than {max_bytes} bytes, the most {what} may be"
        ))));
    }
    String::from_utf8(bytes).map_err(|e| {
        io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        ))
    })
}

/// What a refusal means, in words (`docs/wire-format.md`, `docs/safety.md`).
fn explain(r: aloft_shared::protocol::RejectReason) -> &'static str {
    use aloft_shared::protocol::RejectReason as R;
    match r {
        R::NotArmed => "the machine is not armed",
        R::NotDisarmed => "the machine is armed already",
        R::NotFlying => "the machine is not flying",
        R::NotOnGround => "only on the ground, disarmed",
        R::CannotLift => "full thrust does not lift the machine with the service margin here",
        R::OutOfRange => {
            "a value is outside what the firmware accepts: the vehicle's parameters (inertia, \
             rotor disks, yaw arm against the arm length, a motor time constant above 0.12 s) \
             or a field its altimeter cannot read with this QNH; see docs/safety.md, arming"
        }
        R::SensorsNotReady => "no whole, plausible sensor frame just now: none yet, the last one refused, the barometer refused by the altitude filter, or, on the board's clock, none for 50 ms",
        R::FailsafeActive => "a failsafe is flying the machine",
        R::BatteryLow => {
            "the battery is below battery_critical_v (--battery-voltage, or the pack's charge)"
        }
        R::BatteryHigh => {
            "the battery reads above 1.2 times the airframe's nominal voltage: not this \
             airframe's pack (--battery-voltage)"
        }
        R::Unsupported => "a command this firmware does not know",
        _ => "a reason of a newer protocol",
    }
}
