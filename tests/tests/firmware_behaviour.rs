//! The flight controller judged in closed loop against the simulated machine: the step response,
//! every failsafe, the hover-thrust estimator's ceiling refinement with a wrong payload, and the
//! onboard estimate against the dynamic truth. The in-process link runs them all; the QEMU link
//! flies a fault flight and must give the same frames bit for bit.

use aloft_shared::airframe::F450_3S;
use aloft_shared::atmosphere::{Conditions, DensityModel};
use aloft_shared::ceiling::CeilingQuery;
use aloft_shared::protocol::FlightMode;
use sim_host::ara::{AraGrid, Method};
use sim_host::estimate::{estimate, EstimateQuery};
use sim_host::events::{Event, Timeline};
use sim_host::fly::{fly, fly_observed, FlightPlan, FlightReport};
use sim_host::link::{InProcess, Link, Qemu};
use sim_host::sim::{Sim, SimConfig};

/// Take-off is commanded at this time of every flight, s (warm-up 1 s, arming 0.5 s).
const TAKEOFF_AT_S: f64 = 1.5;

fn world(payload: f64, events: &[&str]) -> Sim {
    let mut cfg = SimConfig::new(F450_3S);
    cfg.payload_kg = payload;
    let mut sim = Sim::new(cfg).expect("valid configuration");
    let events = events
        .iter()
        .map(|e| Event::parse(e).expect("valid event"))
        .collect();
    sim.set_timeline(Timeline::new(events));
    sim
}

fn fault_flight(payload: f64, events: &[&str]) -> FlightReport {
    let mut sim = world(payload, events);
    fly(
        &mut sim,
        &mut InProcess::new(),
        &FlightPlan::new(10.0, 15.0),
        None,
    )
    .expect("flight completes")
}

/// Landed, disarmed, softly, with nothing lost on the link.
fn assert_safe(r: &FlightReport, max_touchdown_m_s: f64) {
    assert!(r.landed, "not landed: {r:?}");
    assert_eq!(r.final_mode, "disarmed", "{r:?}");
    assert_eq!(r.frames_rejected, 0, "{r:?}");
    assert_eq!(r.frames_sent, r.frames_received, "{r:?}");
    let v = r.touchdown_speed_m_s.expect("a touchdown");
    assert!(v <= max_touchdown_m_s, "touchdown {v} m/s: {r:?}");
    assert!(r.max_altitude_m < 11.5, "climbed away: {r:?}");
}

#[test]
fn step_to_ten_metres_meets_the_targets_with_sensor_noise() {
    let r = fault_flight(0.0, &[]);
    assert_safe(&r, 0.5);
    assert!(r.overshoot_m <= 0.05 * 10.0, "overshoot {r:?}");
    let settle = r.settling_time_s.expect("settles");
    assert!(settle <= 4.0, "within 0.1 m only after {settle} s: {r:?}");
    let rms = r.rms_hold_error_m.expect("holds");
    assert!(rms <= 0.10, "hold RMS {rms} m: {r:?}");
    assert!(r.failsafes.is_empty(), "{r:?}");
}

#[test]
fn the_same_step_holds_at_four_thousand_metres_on_a_hot_day_with_payload() {
    let mut cfg = SimConfig::new(F450_3S);
    cfg.payload_kg = 0.4;
    cfg.field_elevation_m = 4_000.0;
    cfg.conditions = Conditions::new(101_325.0, 20.0).unwrap();
    let mut sim = Sim::new(cfg).unwrap();
    let r = fly(
        &mut sim,
        &mut InProcess::new(),
        &FlightPlan::new(10.0, 12.0),
        None,
    )
    .unwrap();
    assert!(r.landed && r.overshoot_m <= 0.5, "{r:?}");
    assert!(r.rms_hold_error_m.is_some_and(|e| e <= 0.10), "{r:?}");
    assert!(r.touchdown_speed_m_s.is_some_and(|v| v <= 0.5), "{r:?}");
}

#[test]
fn a_dropped_payload_is_followed_without_losing_the_hold() {
    let r = fault_flight(0.4, &["payload-drop@8:0.3"]);
    assert_safe(&r, 0.5);
    assert!(r.failsafes.is_empty(), "{r:?}");
    assert!(r.max_altitude_m < 10.3, "{r:?}");
}

#[test]
fn a_lost_link_holds_then_lands() {
    let r = fault_flight(0.0, &["link-loss@8..9"]);
    assert_safe(&r, 0.5);
    assert_eq!(r.failsafes, ["link_lost"], "{r:?}");
}

#[test]
fn a_frozen_barometer_is_found_and_the_landing_flown_on_inertia() {
    let r = fault_flight(0.0, &["baro-freeze@8..60"]);
    // A blind descent is flown at its target rate (I3 allows 1 m/s without a barometer).
    assert_safe(&r, aloft_firmware::blind::TARGET_RATE_M_S as f64 + 0.1);
    assert_eq!(r.failsafes, ["baro_fault"], "{r:?}");
}

#[test]
fn a_barometer_stuck_off_by_twenty_metres_is_refused_and_landed_on_inertia() {
    let r = fault_flight(0.0, &["baro-offset@8..60:250"]);
    assert_safe(&r, aloft_firmware::blind::TARGET_RATE_M_S as f64 + 0.1);
    assert_eq!(r.failsafes, ["baro_fault"], "{r:?}");
}

#[test]
fn barometer_spikes_are_gated_out_and_the_flight_goes_on() {
    let r = fault_flight(0.0, &["baro-spikes@6..60:3000:0.05"]);
    assert_safe(&r, 0.5);
    assert!(r.failsafes.is_empty(), "{r:?}");
    assert!(r.rms_hold_error_m.is_some_and(|e| e <= 0.10), "{r:?}");
}

#[test]
fn a_sagging_battery_lands_it() {
    let r = fault_flight(0.0, &["battery-sag@8:9.0:2"]);
    assert_safe(&r, 0.5);
    assert_eq!(r.failsafes, ["battery_critical"], "{r:?}");
}

#[test]
fn a_weak_battery_refuses_to_arm() {
    let mut cfg = SimConfig::new(F450_3S);
    cfg.battery_v = 9.0;
    let mut sim = Sim::new(cfg).unwrap();
    let e = fly(
        &mut sim,
        &mut InProcess::new(),
        &FlightPlan::new(10.0, 5.0),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("refused to arm") && e.contains("BatteryLow"),
        "{e}"
    );
}

/// The true absolute ceiling of the machine with its real payload at full command.
fn true_ceiling_msl_m(payload: f64) -> f64 {
    let density = DensityModel::Isa.profile(Conditions::STANDARD);
    CeilingQuery {
        airframe: &F450_3S,
        mass_kg: F450_3S.mass_kg + payload,
        control_voltage_v: F450_3S.motor.max_voltage_v,
        field_elevation_m: 0.0,
        density: &density,
        service_margin: 1.15,
    }
    .solve()
    .absolute()
    .and_then(|l| l.msl_m())
    .expect("it can climb")
}

#[test]
fn the_ceiling_is_refined_within_two_percent_five_seconds_into_the_hover_with_a_payload_fifty_percent_off(
) {
    let payload = 0.4;
    let truth = true_ceiling_msl_m(payload);
    for told in [0.2, 0.6] {
        let mut sim = world(payload, &[]);
        let mut plan = FlightPlan::new(10.0, 12.0);
        plan.told_payload_kg = Some(told);
        let mut hover_from = None;
        let mut at_five_s = None;
        let mut preflight = None;
        fly_observed(
            &mut sim,
            &mut InProcess::new(),
            &plan,
            None,
            &mut |sim, act| {
                let Some(a) = act else { return };
                if a.mode == FlightMode::Preflight {
                    preflight = Some(f64::from(a.ceiling_msl_m));
                }
                if a.mode == FlightMode::Hold && hover_from.is_none() {
                    hover_from = Some(sim.time_s());
                }
                if let Some(t0) = hover_from {
                    if at_five_s.is_none() && sim.time_s() >= t0 + 5.0 {
                        at_five_s = Some(f64::from(a.ceiling_msl_m));
                    }
                }
            },
        )
        .unwrap();
        let before = preflight.unwrap();
        let after = at_five_s.expect("hovered for 5 s");
        assert!(
            (before - truth).abs() / truth > 0.05,
            "told {told} kg: the pre-flight estimate {before} should be off the truth {truth}"
        );
        assert!(
            (after - truth).abs() / truth <= 0.02,
            "told {told} kg: refined {after} m vs true {truth} m"
        );
        assert!(hover_from.unwrap() < TAKEOFF_AT_S + 5.0);
    }
}

#[test]
fn the_onboard_estimate_agrees_with_the_dynamic_truth_within_one_percent() {
    // By the paper's law and with a brushless motor (`airframes/f450-3s-brushless.toml`).
    for airframe in [F450_3S, aloft_shared::airframe::F450_3S_BRUSHLESS] {
        estimate_against_dynamic(&airframe);
    }
}

fn estimate_against_dynamic(airframe: &aloft_shared::airframe::Airframe) {
    let payloads = [0.0, 0.3, 0.6];
    let fields = [0.0, 2_000.0, 4_000.0];
    let devs = [-20.0, 0.0, 20.0];
    let grid = AraGrid {
        voltages: vec![F450_3S.motor.max_voltage_v],
        payloads_kg: payloads.to_vec(),
        field_elevations_m: fields.to_vec(),
        isa_devs_k: devs.to_vec(),
        qnh_pa: 101_325.0,
        density: DensityModel::Isa,
        service_margin: 1.15,
        battery: None,
    };
    let cells = grid.solve(airframe, Method::Dynamic).unwrap();
    assert_eq!(cells.len(), 27);
    let mut worst = 0.0f64;
    for c in &cells {
        let est = estimate(&EstimateQuery {
            airframe: *airframe,
            payload_kg: c.payload_kg,
            field_elevation_m: c.field_elevation_m,
            conditions: Conditions::new(101_325.0, c.isa_dev_k).unwrap(),
            battery_v: F450_3S.motor.max_voltage_v,
            battery: None,
        })
        .unwrap();
        assert_eq!(est.can_lift, c.ceiling.can_lift(), "{c:?} {est:?}");
        let pairs = [
            (
                est.ceiling_msl_m,
                c.ceiling.absolute().and_then(|l| l.msl_m()),
            ),
            (
                est.service_ceiling_msl_m,
                c.ceiling.service().and_then(|l| l.msl_m()),
            ),
        ];
        for (e, d) in pairs {
            let (e, d) = (e.expect("estimated"), d.expect("flown"));
            let rel = (e - d).abs() / d;
            worst = worst.max(rel);
            assert!(rel <= 0.01, "{c:?}: estimate {e} m, dynamic {d} m");
        }
    }
    eprintln!(
        "{:?}: worst estimate-vs-dynamic difference {:.4} %",
        airframe.propulsion,
        100.0 * worst
    );
}

#[test]
fn a_fault_flight_on_qemu_gives_the_same_frames_as_in_process() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    let events = ["payload-drop@5:0.2", "link-loss@7..7.7"];
    let plan = FlightPlan::new(6.0, 7.0);
    let run = |link: &mut dyn Link| {
        let mut sim = world(0.3, &events);
        fly(&mut sim, link, &plan, None).expect("flight completes")
    };
    let mut qemu = Qemu::spawn(&elf).expect("QEMU starts and the board says Ready");
    let on_target = run(&mut qemu);
    let host = run(&mut InProcess::new());
    assert_safe(&on_target, 0.5);
    assert_eq!(on_target.failsafes, ["link_lost"], "{on_target:?}");
    assert_eq!(
        on_target.frame_digest, host.frame_digest,
        "frames differ:\n{on_target:?}\n{host:?}"
    );
}

/// Gusts near the ground can hold the machine still in the air on part of its thrust, which a
/// land detector that only looks for stillness takes for the ground (it disarmed at 1.2 m and
/// dropped the machine at 4 m/s before the landing probe). Every seed must land softly.
#[test]
fn an_updraft_near_the_ground_is_not_taken_for_the_ground() {
    for seed in 1..=8 {
        let mut cfg = SimConfig::new(F450_3S);
        cfg.payload_kg = 0.2;
        cfg.wind_m_s = [5.0, 0.0, 0.0];
        cfg.gusts_m_s = Some(15.4);
        cfg.sensor_errors = sim_host::sensors::SensorErrors::TYPICAL;
        cfg.seed = seed;
        let mut sim = Sim::new(cfg).expect("valid configuration");
        let mut disarmed_above_m: Option<f64> = None;
        let r = fly_observed(
            &mut sim,
            &mut InProcess::new(),
            &FlightPlan::new(10.0, 8.0),
            None,
            &mut |sim, act| {
                if act.is_some_and(|a| a.mode == FlightMode::Disarmed)
                    && sim.time_s() > TAKEOFF_AT_S + 1.0
                    && disarmed_above_m.is_none()
                {
                    disarmed_above_m = Some(sim.altitude_agl_m());
                }
            },
        )
        .expect("flight completes");
        assert_safe(&r, 1.0);
        let h = disarmed_above_m.expect("disarmed at the end");
        assert!(h < 0.05, "seed {seed}: disarmed {h} m above the ground");
    }
}

/// A link lost after the barometer failed: there is no barometer to restart the altitude
/// filter on, so it goes on inertially and its climb rate keeps following the machine (it was
/// restarted, waited for a barometer sample that never came, and held its last climb rate for
/// the rest of the flight, on the ground too: a blind descent on it climbed to 67 m).
#[test]
fn a_link_lost_without_a_barometer_leaves_the_inertial_solution_running() {
    let mut sim = world(0.0, &["baro-freeze@6..60", "link-loss@14..15.5"]);
    let mut still_since: Option<f64> = None;
    let mut worst: f64 = 0.0;
    let r = fly_observed(
        &mut sim,
        &mut InProcess::new(),
        &FlightPlan::new(10.0, 30.0),
        None,
        &mut |sim, answer| {
            let t = sim.time_s();
            let still = sim.state.velocity_m_s.iter().all(|v| v.abs() < 1e-3);
            still_since = match still_since {
                Some(t0) if still => Some(t0),
                None if still && t > 16.0 => Some(t),
                _ => None,
            };
            if let Some(a) = answer {
                let grounded_s = still_since.map_or(0.0, |t0| t - t0);
                if grounded_s > 1.0 && a.mode != FlightMode::Disarmed {
                    worst = worst.max(f64::from(a.climb_rate_m_s).abs());
                }
            }
        },
    )
    .expect("flight completes");
    assert!(r.landed, "{r:?}");
    assert!(
        worst < 0.2,
        "standing after the silence, the estimate read a climb rate of {worst} m/s"
    );
}

/// A link lost in lockstep during a climb: the motors hold the climb through the silence, and
/// the failsafe's hold is set where the restarted estimate puts the machine when the link is
/// back (set on the estimate from before the gap, it went back down by what it had climbed
/// unseen, 10 m here, at the descent rate).
#[test]
fn after_a_link_lost_in_a_climb_the_failsafe_holds_where_the_machine_is() {
    let mut cfg = SimConfig::new(F450_3S);
    cfg.noise = sim_host::sim::SensorNoise::NONE;
    let mut sim = Sim::new(cfg).expect("valid configuration");
    sim.set_timeline(Timeline::new(vec![
        Event::parse("link-loss@4..6.5").expect("valid event")
    ]));
    let (mut lowest, mut highest) = (f64::INFINITY, f64::NEG_INFINITY);
    let r = fly_observed(
        &mut sim,
        &mut InProcess::new(),
        &FlightPlan::new(30.0, 20.0),
        None,
        &mut |sim, _| {
            // Braked from the climb, then holding (for 3 s from the return).
            if (7.5..9.4).contains(&sim.time_s()) {
                let h = sim.state.position_m[2];
                lowest = lowest.min(h);
                highest = highest.max(h);
            }
        },
    )
    .expect("flight completes");
    assert_eq!(r.failsafes, ["link_lost"], "{r:?}");
    assert!(
        highest - lowest < 1.0,
        "the hold went from {highest:.1} m down to {lowest:.1} m"
    );
}
