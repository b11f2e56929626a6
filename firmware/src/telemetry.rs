//! Telemetry: the actuator frame the controller answers every sensor frame with, and the
//! counters tests and the host read.

use aloft_shared::protocol::{ActuatorFrame, FlightMode, Status};

use aloft_shared::ceiling::{Ceiling, Limit};

use crate::ceiling::CeilingEstimate;

/// Counters for telemetry and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sensor frames processed.
    pub sensor_frames: u32,
    /// Sensor frames refused as implausible (in part or whole).
    pub sensor_rejected: u32,
    /// Barometer samples refused by the innovation gate.
    pub baro_rejected: u32,
    /// Commands accepted.
    pub commands_accepted: u32,
    /// Commands refused.
    pub commands_rejected: u32,
    /// Link gaps longer than the timeout.
    pub link_losses: u32,
}

/// What an actuator frame reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot<'a> {
    /// Motor commands.
    pub motor: [f32; 4],
    /// Flight mode.
    pub mode: FlightMode,
    /// Estimated altitude, m above mean sea level.
    pub altitude_msl_m: f32,
    /// Estimated climb rate, m/s.
    pub climb_rate_m_s: f32,
    /// The ceiling estimate.
    pub ceiling: &'a CeilingEstimate,
    /// Its standard deviation, m.
    pub ceiling_sigma_m: f32,
    /// Status flags (the ceiling's are set here).
    pub status: Status,
}

/// The actuator frame answering the sensor frame of `time_us`.
pub fn actuator_frame(time_us: u64, s: &Snapshot<'_>) -> ActuatorFrame {
    let mut status = s.status;
    let ceiling_msl_m = match *s.ceiling {
        None => {
            status.set(Status::CEILING_VALID, false);
            0.0
        }
        Some(Ceiling::CannotLift { .. }) => {
            status.set(Status::CEILING_VALID, false);
            status.set(Status::CANNOT_LIFT, true);
            0.0
        }
        Some(Ceiling::Reached { absolute, .. }) => {
            status.set(Status::CEILING_VALID, true);
            status.set(
                Status::CEILING_ABOVE_MODEL,
                absolute == Limit::AboveModelTop,
            );
            absolute.msl_or_top_m()
        }
    };
    ActuatorFrame {
        time_us,
        motor: s.motor,
        mode: s.mode,
        altitude_msl_m: s.altitude_msl_m,
        climb_rate_m_s: s.climb_rate_m_s,
        ceiling_msl_m,
        // Whole metres, saturating (an `as` cast of a float saturates and takes NaN to 0).
        ceiling_sigma_m: if status.has(Status::CEILING_VALID) {
            libm::roundf(s.ceiling_sigma_m) as u16
        } else {
            0
        },
        status,
        board_time_us: 0,
    }
}
