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
    #[error("the firmware refused to {command}: {reason:?}")]
    Refused {
        /// What was asked (`arm`, `take off`).
        command: &'static str,
        /// The firmware's reason code.
        reason: aloft_shared::protocol::RejectReason,
    },
    /// A plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
    /// A scenario file is invalid.
    #[error("{file}:{line}: {field}: {reason}")]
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
