//! `sim-host estimate`: the firmware's own onboard ceiling estimate for given conditions. The
//! machine stands on the field in the simulated atmosphere; the firmware (in-process, through
//! encoded frames) is given the vehicle, reads its sensors for a moment and is asked to arm,
//! which is when it computes the pre-flight estimate. Nothing here recomputes the answer.

use aloft_firmware::params::Params;
use aloft_shared::airframe::{Airframe, HoverPoint};
use aloft_shared::atmosphere::{Conditions, DensityModel};
use aloft_shared::ceiling::{Ceiling, Limit};
use aloft_shared::protocol::{
    Command, CommandFrame, FirmwareMessage, HostMessage, Outcome, ParamId, RejectReason,
};

use crate::ara::EnduranceBattery;
use crate::error::{Error, Result};
use crate::link::{InProcess, Link};
use crate::output::{Cell, Table};
use crate::sim::{SensorNoise, Sim, SimConfig};

/// The JSON keys and CSV columns of `sim-host estimate` (SPEC section 5, then extras).
pub const COLUMNS: [&str; 16] = [
    "can_lift",
    "ceiling_msl_m",
    "ceiling_agl_m",
    "service_ceiling_msl_m",
    "service_ceiling_agl_m",
    "hover_throttle",
    "thrust_to_weight",
    "field_elevation_est_m",
    "isa_dev_est_k",
    "arm_refused",
    "hover_current_a",
    "hover_power_w",
    "hover_endurance_min",
    "service_hover_current_a",
    "service_endurance_min",
    "ceiling_sigma_m",
];

/// What to estimate for.
#[derive(Clone, Copy, Debug)]
pub struct EstimateQuery {
    /// The machine.
    pub airframe: Airframe,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Field elevation, m above mean sea level.
    pub field_elevation_m: f64,
    /// The day.
    pub conditions: Conditions,
    /// Battery voltage, V.
    pub battery_v: f64,
    /// The battery of the endurance columns (`None`: they stay empty).
    pub battery: Option<EnduranceBattery>,
}

/// The firmware's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateReport {
    /// Whether full thrust exceeds the weight at the field.
    pub can_lift: bool,
    /// Absolute ceiling, m above mean sea level (the model's top if `above_model`).
    pub ceiling_msl_m: Option<f64>,
    /// Its standard deviation before take-off, m: the hover estimator's prior on the mass
    /// (the mass told may be 60 % off), as the actuator frame reports it.
    pub ceiling_sigma_m: Option<f64>,
    /// Service ceiling, m above mean sea level.
    pub service_ceiling_msl_m: Option<f64>,
    /// The absolute ceiling is above the atmosphere model's top.
    pub above_model: bool,
    /// Command that hovers at the field, 0 to 1 (`None` where it cannot lift).
    pub hover_throttle: Option<f64>,
    /// Thrust/weight at the field at full command.
    pub thrust_to_weight: f64,
    /// Field elevation as the firmware inferred it from pressure and QNH, m.
    pub field_elevation_est_m: Option<f64>,
    /// ISA deviation as the firmware inferred it from the field temperature, K.
    pub isa_dev_est_k: Option<f64>,
    /// The true field elevation, m (for the AGL columns).
    pub field_elevation_m: f64,
    /// Why the firmware would refuse to arm on this machine, field and battery (`None`: it
    /// would arm): the estimate stands, but `fly` would not take off.
    pub arm_refused: Option<RejectReason>,
    /// The steady hover at the field on this battery by the host's propulsion model (the
    /// firmware does not estimate currents): `None` where it cannot hover.
    pub hover: Option<HoverPoint>,
    /// The same at the firmware's service ceiling.
    pub service_hover: Option<HoverPoint>,
    /// The battery of the endurance columns.
    pub battery: Option<EnduranceBattery>,
}

fn ask(link: &mut InProcess, seq: u16, command: Command) -> Result<Outcome> {
    match link.exchange(&HostMessage::Command(CommandFrame { seq, command }))? {
        FirmwareMessage::Reply(r) if r.seq == seq => Ok(r.outcome),
        other => Err(Error::Link(format!(
            "expected the reply to command {seq}, got {other:?}"
        ))),
    }
}

/// Runs the firmware's estimator for the query.
pub fn estimate(q: &EstimateQuery) -> Result<EstimateReport> {
    let mut cfg = SimConfig::new(q.airframe);
    cfg.payload_kg = q.payload_kg;
    cfg.field_elevation_m = q.field_elevation_m;
    cfg.conditions = q.conditions;
    cfg.density_model = DensityModel::Isa;
    cfg.noise = SensorNoise::NONE;
    cfg.battery_v = q.battery_v;
    let mut sim = Sim::new(cfg)?;
    let mut link = InProcess::new();
    let mut seq = 0u16;
    let mut upload: Vec<(ParamId, f32)> =
        Params::upload_list(&q.airframe, q.payload_kg as f32).collect();
    upload.push((ParamId::QnhPa, q.conditions.qnh_pa as f32));
    for (param, value) in upload {
        seq += 1;
        if ask(&mut link, seq, Command::SetParam { param, value })? != Outcome::Accepted {
            return Err(crate::fly::upload_refused(param, value));
        }
    }
    for _ in 0..200 {
        let s = sim.sensor_frame();
        link.exchange(&HostMessage::Sensor(s))?;
        sim.advance([0.0; 4]);
    }
    seq += 1;
    let arm_refused = match ask(&mut link, seq, Command::Arm)? {
        Outcome::Accepted => None,
        Outcome::Rejected(
            r @ (RejectReason::CannotLift | RejectReason::BatteryLow | RejectReason::BatteryHigh),
        ) => {
            // Still an estimate: the firmware computes it before it looks at the battery (a
            // pack above the rated voltage gives no more thrust than the rated).
            Some(r)
        }
        // A field within the altimeter's margin of the model's top (above about 19,900 m) is
        // refused for arming, but the estimate stands (an outside tester: `--field-elevation
        // 19999` exited 2 with "no estimate").
        Outcome::Rejected(r @ RejectReason::OutOfRange) if link.fc.ceiling().estimate.is_some() => {
            Some(r)
        }
        Outcome::Rejected(r) => {
            return Err(Error::Link(format!(
                "the firmware gave no estimate: arming refused with {r:?}"
            )))
        }
    };
    let fc = &link.fc;
    let field = fc.ceiling().field;
    let (can_lift, absolute, service, above, tw) = match fc.ceiling().estimate {
        Some(Ceiling::Reached {
            absolute,
            service,
            thrust_to_weight,
        }) => (
            true,
            Some(f64::from(absolute.msl_or_top_m())),
            service.map(|s| f64::from(s.msl_or_top_m())),
            absolute == Limit::AboveModelTop,
            thrust_to_weight,
        ),
        Some(Ceiling::CannotLift { thrust_to_weight }) => {
            (false, None, None, false, thrust_to_weight)
        }
        None => {
            return Err(Error::Link("the firmware has no estimate".into()));
        }
    };
    let profile = DensityModel::Isa.profile(q.conditions);
    let mass = q.airframe.mass_kg + q.payload_kg;
    let hover_at = |h: f64| {
        q.airframe.hover(
            profile.density_kg_m3(h),
            mass * aloft_shared::gravity_m_s2(h),
            q.battery_v,
        )
    };
    Ok(EstimateReport {
        hover: hover_at(q.field_elevation_m),
        // None where the service ceiling is only "above the model's top", as `ara` leaves it.
        service_hover: service
            .filter(|h| can_lift && *h < aloft_shared::atmosphere::MAX_ALTITUDE_M - 0.5)
            .and_then(hover_at),
        battery: q.battery,
        can_lift,
        ceiling_msl_m: absolute,
        ceiling_sigma_m: absolute.map(|_| f64::from(fc.ceiling().sigma_m)),
        service_ceiling_msl_m: service,
        above_model: above,
        // No hover where it cannot lift (the command that would be needed is above full).
        hover_throttle: field
            .map(|f| f64::from(f.hover_command))
            .filter(|_| can_lift),
        thrust_to_weight: f64::from(tw),
        field_elevation_est_m: field.map(|f| f64::from(f.elevation_m)),
        isa_dev_est_k: field.map(|f| f64::from(f.isa_dev_k)),
        field_elevation_m: q.field_elevation_m,
        arm_refused,
    })
}

/// The report as a one-row table.
pub fn table(r: &EstimateReport) -> Table {
    let mut t = Table::new(&COLUMNS);
    // A ceiling at the model's top is above it (the firmware gives the top): `>20000` as `ara`
    // prints it.
    let top = aloft_shared::atmosphere::MAX_ALTITUDE_M;
    let limit = |msl: Option<f64>, minus: f64| match msl {
        Some(h) if h >= top - 0.5 => Cell::Text(format!(">{}", top - minus)),
        h => Cell::opt(h.map(|h| h - minus), 1),
    };
    let field = r.field_elevation_m;
    t.push(vec![
        Cell::Bool(r.can_lift),
        limit(r.ceiling_msl_m, 0.0),
        limit(r.ceiling_msl_m, field),
        limit(r.service_ceiling_msl_m, 0.0),
        limit(r.service_ceiling_msl_m, field),
        Cell::opt(r.hover_throttle, 4),
        Cell::Num(r.thrust_to_weight, 4),
        Cell::opt(r.field_elevation_est_m, 1),
        Cell::opt(r.isa_dev_est_k, 2),
        r.arm_refused
            .map_or(Cell::Empty, |reason| Cell::Text(format!("{reason:?}"))),
        Cell::opt(r.hover.map(|h| h.battery_current_a), 2),
        Cell::opt(r.hover.map(|h| h.power_w), 1),
        endurance(r.hover, r.battery),
        Cell::opt(r.service_hover.map(|h| h.battery_current_a), 2),
        endurance(r.service_hover, r.battery),
        Cell::opt(r.ceiling_sigma_m, 1),
    ]);
    t
}

/// Minutes of hover on the battery, a cell (empty without a battery or a hover).
pub fn endurance(hover: Option<HoverPoint>, battery: Option<EnduranceBattery>) -> Cell {
    Cell::opt(
        hover
            .zip(battery)
            .map(|(h, b)| h.endurance_min(b.capacity_ah, b.usable)),
        2,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::F450_3S;

    fn query(payload: f64, field: f64, dev: f64) -> EstimateQuery {
        EstimateQuery {
            airframe: F450_3S,
            payload_kg: payload,
            field_elevation_m: field,
            conditions: Conditions::new(101_325.0, dev).unwrap(),
            battery_v: F450_3S.motor.max_voltage_v,
            battery: None,
        }
    }

    #[test]
    fn the_firmware_infers_the_day_and_answers() {
        let r = estimate(&query(0.3, 1_500.0, 15.0)).unwrap();
        assert!(r.can_lift);
        assert!(
            (r.field_elevation_est_m.unwrap() - 1_500.0).abs() < 1.0,
            "{r:?}"
        );
        assert!((r.isa_dev_est_k.unwrap() - 15.0).abs() < 0.05, "{r:?}");
        let h = r.hover_throttle.unwrap();
        assert!(h > 0.3 && h < 1.0, "{r:?}");
        assert!(r.service_ceiling_msl_m.unwrap() < r.ceiling_msl_m.unwrap());
    }

    /// A service ceiling above the model's top has no hover there (`ara` leaves it empty too);
    /// the estimate's standard deviation is reported with the estimate.
    #[test]
    fn no_service_hover_above_the_model_top() {
        let mut q = query(0.0, 0.0, 0.0);
        q.airframe = aloft_shared::airframe::FPV5_6S;
        q.battery_v = q.airframe.motor.max_voltage_v;
        let r = estimate(&q).unwrap();
        assert!(r.service_ceiling_msl_m.unwrap() >= 19_999.0, "{r:?}");
        assert!(r.service_hover.is_none() && r.hover.is_some(), "{r:?}");
        let r = estimate(&query(0.3, 0.0, 0.0)).unwrap();
        assert!(r.service_hover.is_some());
        assert!(
            r.ceiling_sigma_m.unwrap() > 100.0,
            "the prior's spread: {r:?}"
        );
    }

    /// Near the model's top the firmware will not arm, but it still answers with its estimate.
    #[test]
    fn a_field_at_the_models_top_still_gets_its_estimate() {
        let r = estimate(&query(0.0, 19_999.0, 0.0)).unwrap();
        assert!(!r.can_lift, "{r:?}");
        assert!(r.arm_refused.is_some(), "{r:?}");
        assert!(
            (r.field_elevation_est_m.unwrap() - 19_999.0).abs() < 1.0,
            "{r:?}"
        );
    }

    #[test]
    fn too_heavy_is_cannot_lift_and_a_weak_battery_lowers_the_ceiling() {
        let r = estimate(&query(5.0, 0.0, 0.0)).unwrap();
        assert!(!r.can_lift && r.ceiling_msl_m.is_none() && r.thrust_to_weight < 1.0);
        let full = estimate(&query(0.3, 0.0, 0.0)).unwrap();
        let mut weak = query(0.3, 0.0, 0.0);
        weak.battery_v = 10.0;
        let weak = estimate(&weak).unwrap();
        assert!(weak.ceiling_msl_m.unwrap() < full.ceiling_msl_m.unwrap() - 500.0);
        assert!(weak.hover_throttle.unwrap() > full.hover_throttle.unwrap());
    }
}
