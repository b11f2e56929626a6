//! The aloft flight controller, portable `no_std` part: altitude estimation and control,
//! flight modes, and the onboard ceiling estimator. It runs on the host (in-process link,
//! tests) and in the board binary (`src/bin/board.rs`) unchanged.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[macro_use]
mod log;

pub mod altitude;
pub mod attitude;
pub mod blind;
pub mod board;
pub mod ceiling;
pub mod clock;
pub mod estimator;
pub mod failsafe;
pub mod flight;
pub mod hover;
pub mod land;
pub mod link;
pub mod math;
pub mod mixer;
pub mod modes;
pub mod params;
pub mod preflight;
pub mod telemetry;
pub mod thrust;

pub use flight::FlightController;
