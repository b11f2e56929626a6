//! The aloft host simulator: the plant and sensors, links to the firmware, flights, the
//! Altitude-Range-Analysis and the atmosphere tables, behind the `sim-host` command line.

pub mod airframes;
pub mod ara;
pub mod battery;
pub mod calibrate;
pub mod commands;
pub mod error;
pub mod estimate;
pub mod events;
pub mod fly;
pub mod link;
pub mod monitor;
pub mod output;
pub mod paper;
pub mod plot;
pub mod progress;
pub mod report;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod spec;
pub mod stand;
pub mod turbulence;
pub mod verify;
