//! The two ARA methods agree: the static solver (thrust = weight) and the full plant climbing
//! from rest on the field with the command held until it stops (RK4, motor lag, drag, induced
//! inflow, gravity falling with height).

use aloft_shared::airframe::{Airframe, F450_3S, PAPER_LAB};
use aloft_shared::atmosphere::DensityModel;
use aloft_shared::ceiling::Limit;
use sim_host::ara::{AraGrid, Method};

/// Worst relative difference of absolute and service ceilings; every cell must agree on
/// whether the machine lifts.
fn worst_difference(airframe: &Airframe, grid: &AraGrid, at_least: usize) -> f64 {
    let a = grid.solve(airframe, Method::Static).unwrap();
    let b = grid.solve(airframe, Method::Dynamic).unwrap();
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    let mut compared = 0;
    for (s, d) in a.iter().zip(&b) {
        assert_eq!(s.ceiling.can_lift(), d.ceiling.can_lift(), "{s:?} / {d:?}");
        for (x, y) in [
            (s.ceiling.absolute(), d.ceiling.absolute()),
            (s.ceiling.service(), d.ceiling.service()),
        ] {
            match (x, y) {
                (Some(Limit::Msl(x)), Some(Limit::Msl(y))) => {
                    // Relative to the climb above the field: the part either method computes.
                    let rel = (x - y).abs() / (x - s.field_elevation_m).max(1.0);
                    assert!(rel <= 0.005, "{s:?}: static {x} m, dynamic {y} m");
                    worst = worst.max(rel);
                    compared += 1;
                }
                (None, None) | (Some(Limit::AboveModelTop), Some(Limit::AboveModelTop)) => {}
                other => panic!("{s:?}: the methods disagree: {other:?}"),
            }
        }
    }
    assert!(
        compared >= at_least,
        "too few ceilings compared: {compared}"
    );
    worst
}

#[test]
fn static_and_dynamic_agree_on_the_papers_grid() {
    let grid = AraGrid {
        voltages: vec![1.0, 2.0, 3.0, 4.0, 5.0],
        payloads_kg: vec![0.5, 0.75, 1.0],
        field_elevations_m: vec![0.0],
        isa_devs_k: vec![0.0],
        qnh_pa: 101_325.0,
        density: DensityModel::Isa,
        service_margin: 1.15,
        battery: None,
    };
    // 1 V and 2 V cannot lift the preset; 3 V lifts 0.5 kg without the service margin.
    let worst = worst_difference(&PAPER_LAB, &grid, 11);
    eprintln!(
        "paper grid: worst static-vs-dynamic difference {:.6} %",
        100.0 * worst
    );
}

#[test]
fn static_and_dynamic_agree_over_fields_and_days() {
    let v = F450_3S.motor.max_voltage_v;
    let grid = AraGrid {
        voltages: vec![0.9 * v, v],
        payloads_kg: vec![0.0, 0.5],
        field_elevations_m: vec![0.0, 2_000.0, 4_000.0],
        isa_devs_k: vec![-20.0, 0.0, 20.0],
        qnh_pa: 101_325.0,
        density: DensityModel::Isa,
        service_margin: 1.15,
        battery: None,
    };
    let worst = worst_difference(&F450_3S, &grid, 72);
    eprintln!(
        "fields and days: worst static-vs-dynamic difference {:.6} %",
        100.0 * worst
    );
}
