//! `sim-host paper`: the paper's Tables 2 and 3 and Figs. 5 to 7 from the simulator's own
//! physics.
//!
//! The paper omits three numbers its tables depend on: the voltage-to-thrust gain, the second
//! location's reference altitude, and what 100 % is. `calibrate` fits them to the published
//! cells (`docs/data/paper-tables.csv`, compiled in) under a density model; every cell is then
//! computed by the ceiling solver (or the full plant with `--method dynamic`) and set against the
//! published value. See `docs/paper.md` for the evidence on the density model and normalization.

use aloft_shared::airframe::{Airframe, PAPER_LAB};
use aloft_shared::atmosphere::{Conditions, DensityModel, MAX_ALTITUDE_M};
use aloft_shared::ceiling::{Limit, DEFAULT_SERVICE_MARGIN};
use aloft_shared::dynamics::{Air, Plant, State};

use crate::ara::{AraCell, AraGrid, Method};
use crate::calibrate::{self, Fit, Param, PointSet, PointStatus, Setup};
use crate::error::Result;
use crate::output::{Cell, Table};
use crate::plot::{Chart, Series};

/// The published Tables 2 and 3.
pub const PUBLISHED_CSV: &str = include_str!("../../docs/data/paper-tables.csv");

/// The `paper` columns (SPEC section 5), then the comparison.
pub const COLUMNS: [&str; 11] = [
    "table",
    "location",
    "voltage",
    "payload_kg",
    "altitude_pct",
    "published_pct",
    "difference_pct",
    "flagged",
    "reason",
    "isa_altitude_pct",
    "ceiling_agl_m",
];

/// The paper's machine as calibrated: the unknowns fitted to the published cells.
#[derive(Clone, Debug)]
pub struct Calibrated {
    /// The published cells.
    pub published: PointSet,
    /// The fit (parameters, residuals, rejected cells).
    pub fit: Fit,
    /// Table 1's machine with the fitted motor gain.
    pub airframe: Airframe,
    /// Altitude that is 100 %, m.
    pub norm_m: f64,
    /// Reference (field) elevation of locations 1 and 2, m.
    pub fields_m: [f64; 2],
}

/// Fits the paper's unknowns under a density model (location 1 is the datum, 0 m).
pub fn calibrate(density: DensityModel) -> Result<Calibrated> {
    let published = calibrate::parse_points(PUBLISHED_CSV, "docs/data/paper-tables.csv")?;
    let fit = calibrate::fit(
        &published,
        &Setup {
            airframe: PAPER_LAB,
            density,
            qnh_pa: aloft_shared::atmosphere::Conditions::STANDARD.qnh_pa,
            free: None,
            fixed: vec![(Param::Field("1".into()), 0.0)],
            reject_sigma: 4.0,
        },
    )?;
    let mut airframe = PAPER_LAB;
    airframe.motor.speed_per_volt = fit
        .value("speed_per_volt")
        .unwrap_or(airframe.motor.speed_per_volt);
    // The motors may be driven past the preset's 5 V only if a cell asks; the paper stops at 5 V.
    let norm_m = fit.value("norm_m").unwrap_or(MAX_ALTITUDE_M);
    let fields_m = [
        fit.value("field:1").unwrap_or(0.0),
        fit.value("field:2").unwrap_or(0.0),
    ];
    Ok(Calibrated {
        published,
        fit,
        airframe,
        norm_m,
        fields_m,
    })
}

/// One cell of Table 2 or 3 as the simulator computes it.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperCell {
    /// `2` or `3`.
    pub table: String,
    /// `1` or `2`.
    pub location: usize,
    /// Control voltage, V.
    pub voltage: f64,
    /// Payload, kg.
    pub payload_kg: f64,
    /// The simulator's altitude above the location, % of the normalization; `None`: cannot lift.
    pub altitude_pct: Option<f64>,
    /// The model's top, % of the normalization, when the simulator's ceiling is above it (then
    /// `altitude_pct` is `None` and the table reads `>X`, not "cannot lift").
    pub above_top_pct: Option<f64>,
    /// The same above the field, m.
    pub ceiling_agl_m: Option<f64>,
    /// The published value; `None`: published as `-----`.
    pub published_pct: Option<f64>,
    /// Why the published cell is flagged, if it is.
    pub flag: Option<String>,
    /// The same machine under the ISA (true atmosphere), %; `Err(top)`: above the model's top.
    pub isa_altitude_pct: std::result::Result<Option<f64>, f64>,
}

impl PaperCell {
    /// Published minus simulated, percentage points.
    pub fn difference_pct(&self) -> Option<f64> {
        Some(self.published_pct? - self.altitude_pct?)
    }
}

fn pct(
    cal: &Calibrated,
    limit: Option<Limit>,
    field: f64,
) -> std::result::Result<Option<f64>, f64> {
    match limit {
        Some(Limit::Msl(h)) => Ok(Some(100.0 * (h - field) / cal.norm_m)),
        Some(Limit::AboveModelTop) => Err(100.0 * (MAX_ALTITUDE_M - field) / cal.norm_m),
        None => Ok(None),
    }
}

/// Cells the published table contradicts itself in: more payload or less voltage cannot give
/// a higher ceiling.
fn monotonic_conflicts(published: &PointSet, i: usize) -> Vec<String> {
    let p = &published.points[i];
    let Some(h) = p.measured else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for q in &published.points {
        let Some(g) = q.measured else { continue };
        if q.location != p.location {
            continue;
        }
        let same_v = q.voltage == p.voltage;
        let same_m = q.payload_kg == p.payload_kg;
        if same_v && q.payload_kg < p.payload_kg && g < h {
            out.push(format!("above the {} kg cell ({g})", q.payload_kg));
        }
        if same_v && q.payload_kg > p.payload_kg && g > h {
            out.push(format!("below the {} kg cell ({g})", q.payload_kg));
        }
        if same_m && q.voltage > p.voltage && g < h {
            out.push(format!("above the {} V cell ({g})", q.voltage));
        }
        if same_m && q.voltage < p.voltage && g > h {
            out.push(format!("below the {} V cell ({g})", q.voltage));
        }
    }
    out
}

/// Computes every cell of Tables 2 and 3.
pub fn tables(cal: &Calibrated, method: Method) -> Result<Vec<PaperCell>> {
    let grid = |density: DensityModel| AraGrid {
        voltages: vec![1.0, 2.0, 3.0, 4.0, 5.0],
        payloads_kg: vec![0.5, 0.75, 1.0],
        field_elevations_m: cal.fields_m.to_vec(),
        isa_devs_k: vec![0.0],
        qnh_pa: Conditions::STANDARD.qnh_pa,
        density,
        service_margin: DEFAULT_SERVICE_MARGIN,
        battery: None,
    };
    let sim = grid(cal.fit.density).solve(&cal.airframe, method)?;
    let isa = grid(DensityModel::Isa).solve(&cal.airframe, Method::Static)?;
    let find = |cells: &[AraCell], field: f64, v: f64, m: f64| {
        cells
            .iter()
            .find(|c| c.field_elevation_m == field && c.voltage == v && c.payload_kg == m)
            .copied()
    };
    let mut out = Vec::new();
    for (i, p) in cal.published.points.iter().enumerate() {
        let location: usize = if p.location == "2" { 2 } else { 1 };
        let field = cal.fields_m[location - 1];
        let (Some(c), Some(ci)) = (
            find(&sim, field, p.voltage, p.payload_kg),
            find(&isa, field, p.voltage, p.payload_kg),
        ) else {
            continue;
        };
        let status = cal.fit.residuals.get(i).map(|r| r.status);
        let mut reasons = Vec::new();
        if status == Some(PointStatus::Rejected) {
            let r = cal.fit.residuals[i].residual.unwrap_or(0.0);
            reasons.push(format!(
                "{r:+.2} points off, {:.0}x the RMS residual",
                (r / cal.fit.rms).abs()
            ));
            reasons.extend(monotonic_conflicts(&cal.published, i));
        }
        if status == Some(PointStatus::CannotLiftContradicts) {
            reasons.push("published as cannot lift, but the model lifts".into());
        }
        let sim_pct = pct(cal, c.ceiling.absolute(), field);
        let above_top_pct = sim_pct.err();
        let altitude_pct = sim_pct.unwrap_or(None);
        out.push(PaperCell {
            table: p.table.clone(),
            location,
            voltage: p.voltage,
            payload_kg: p.payload_kg,
            altitude_pct,
            above_top_pct,
            ceiling_agl_m: altitude_pct.map(|x| x * cal.norm_m / 100.0),
            published_pct: p.measured,
            flag: (!reasons.is_empty()).then(|| reasons.join("; ")),
            isa_altitude_pct: pct(cal, ci.ceiling.absolute(), field),
        });
    }
    Ok(out)
}

/// The cells as a table with the SPEC columns and the comparison.
pub fn table(cells: &[PaperCell]) -> Table {
    let mut t = Table::new(&COLUMNS);
    for c in cells {
        t.push(vec![
            Cell::Text(c.table.clone()),
            Cell::Int(c.location as i64),
            Cell::Num(c.voltage, 0),
            Cell::Num(c.payload_kg, 2),
            match c.above_top_pct {
                Some(top) => Cell::Text(format!(">{top:.1}")),
                None => Cell::opt(c.altitude_pct, 2),
            },
            Cell::opt(c.published_pct, 2),
            Cell::opt(c.difference_pct(), 2),
            Cell::Bool(c.flag.is_some()),
            c.flag.clone().map_or(Cell::Empty, Cell::Text),
            match c.isa_altitude_pct {
                Ok(x) => Cell::opt(x, 2),
                Err(top) => Cell::Text(format!(">{top:.1}")),
            },
            Cell::opt(c.ceiling_agl_m, 1),
        ]);
    }
    t
}

/// Largest and median absolute difference over the cells both sides give, and over the cells
/// not flagged.
pub fn differences(cells: &[PaperCell]) -> [(f64, f64); 2] {
    let stats = |keep: &dyn Fn(&PaperCell) -> bool| {
        let mut d: Vec<f64> = cells
            .iter()
            .filter(|c| keep(c))
            .filter_map(|c| c.difference_pct().map(f64::abs))
            .collect();
        d.sort_by(f64::total_cmp);
        let max = d.last().copied().unwrap_or(0.0);
        let median = if d.is_empty() { 0.0 } else { d[d.len() / 2] };
        (max, median)
    };
    [stats(&|_| true), stats(&|c| c.flag.is_none())]
}

/// Altitude against time from rest on a field at a constant voltage on all four motors.
fn climb(plant: &Plant, voltage: f64, duration_s: f64, points: usize) -> Vec<(f64, f64)> {
    let dt = 0.02;
    let steps = (duration_s / dt).round() as usize;
    let every = (steps / points.max(1)).max(1);
    let mut s = State::at_rest(plant.ground_msl_m);
    let mut out = vec![(0.0, 0.0)];
    for k in 1..=steps {
        plant.step(&mut s, &[voltage; 4], dt);
        if k % every == 0 {
            out.push((k as f64 * dt, s.position_m[2] - plant.ground_msl_m));
        }
    }
    out
}

fn plant(cal: &Calibrated, density: DensityModel, payload_kg: f64, field_m: f64) -> Plant {
    Plant {
        airframe: cal.airframe,
        mass_kg: cal.airframe.mass_kg + payload_kg,
        density: density.profile(Conditions::STANDARD),
        ground_msl_m: field_m,
        air: Air::default(),
        inflow: true,
    }
}

/// Fig. 5: fixed against variable density under equal constant thrust (1 V, 1 kg: thrust/weight
/// 1.05 at location 1), with the ISA for reference.
pub fn fig5(cal: &Calibrated) -> Chart {
    let models = [
        (DensityModel::Fixed, "case I: fixed density"),
        (cal.fit.density, "case II: variable density (calibrated)"),
        (DensityModel::Isa, "ISA"),
    ];
    Chart {
        title: "Fig. 5: fixed vs variable density, 1 V on every motor, 1 kg payload".into(),
        x_label: "time, s".into(),
        y_label: "altitude above location 1, m".into(),
        series: models
            .iter()
            .map(|&(m, name)| {
                Series::line(
                    name,
                    climb(&plant(cal, m, 1.0, cal.fields_m[0]), 1.0, 7_200.0, 600),
                )
            })
            .collect(),
    }
}

/// Fig. 6: the laboratory machine's climbs under the calibrated variable density, 0.5 kg, each
/// voltage of the tables.
pub fn fig6(cal: &Calibrated) -> Chart {
    Chart {
        title: "Fig. 6: altitude of the laboratory machine, 0.5 kg payload, location 1".into(),
        x_label: "time, s".into(),
        y_label: "altitude above location 1, m".into(),
        series: [1.0, 2.0, 3.0, 4.0, 5.0]
            .iter()
            .map(|&v| {
                Series::line(
                    format!("{v} V"),
                    climb(
                        &plant(cal, cal.fit.density, 0.5, cal.fields_m[0]),
                        v,
                        3_600.0,
                        600,
                    ),
                )
            })
            .collect(),
    }
}

/// Fig. 7: normalized attainable altitude against voltage, both locations and payloads:
/// the simulator's curves (solid) and the published cells (dashed, with markers).
pub fn fig7(cal: &Calibrated, cells: &[PaperCell]) -> Result<Chart> {
    let volts: Vec<f64> = (0..=90).map(|k| 0.5 + 0.05 * k as f64).collect();
    let mut series = Vec::new();
    let mut colour = 0;
    for (loc, &field) in cal.fields_m.iter().enumerate() {
        for m in [0.5, 0.75, 1.0] {
            let grid = AraGrid {
                voltages: volts.clone(),
                payloads_kg: vec![m],
                field_elevations_m: vec![field],
                isa_devs_k: vec![0.0],
                qnh_pa: Conditions::STANDARD.qnh_pa,
                density: cal.fit.density,
                service_margin: DEFAULT_SERVICE_MARGIN,
                battery: None,
            };
            let curve = grid
                .solve(&cal.airframe, Method::Static)?
                .iter()
                .map(|c| {
                    let y = pct(cal, c.ceiling.absolute(), field)
                        .ok()
                        .flatten()
                        .unwrap_or(f64::NAN);
                    (c.voltage, y)
                })
                .collect();
            series.push(Series {
                colour: Some(colour),
                ..Series::line(format!("location {}, {m} kg", loc + 1), curve)
            });
            let published = cells
                .iter()
                .filter(|c| c.location == loc + 1 && c.payload_kg == m)
                .map(|c| (c.voltage, c.published_pct.unwrap_or(f64::NAN)))
                .collect();
            series.push(Series {
                colour: Some(colour),
                markers: true,
                dashed: true,
                ..Series::line(
                    format!("published, location {}, {m} kg", loc + 1),
                    published,
                )
            });
            colour += 1;
        }
    }
    Ok(Chart {
        title: "Fig. 7: Altitude-Range-Analysis, locations 1 and 2".into(),
        x_label: "control voltage, V".into(),
        y_label: format!("altitude above the location, % of {:.0} m", cal.norm_m),
        series,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cell_of_both_tables_comes_out_and_the_odd_ones_are_flagged() {
        let cal = calibrate(DensityModel::Linear).unwrap();
        let cells = tables(&cal, Method::Static).unwrap();
        assert_eq!(cells.len(), 30);
        // Location 2 at 1 V cannot lift, as published.
        for c in cells.iter().filter(|c| c.location == 2 && c.voltage == 1.0) {
            assert_eq!(c.altitude_pct, None);
            assert_eq!(c.published_pct, None);
        }
        let flagged: Vec<(f64, f64)> = cells
            .iter()
            .filter(|c| c.flag.is_some())
            .map(|c| (c.voltage, c.payload_kg))
            .collect();
        // 4 V / 1 kg is above its 0.75 kg neighbour, 5 V / 1 kg below its own 4 V value.
        assert!(
            flagged.contains(&(4.0, 1.0)) && flagged.contains(&(5.0, 1.0)),
            "{flagged:?}"
        );
        let [_, (max_ok, median_ok)] = differences(&cells);
        assert!(max_ok < 0.5 && median_ok < 0.3, "{max_ok} {median_ok}");
        // The model's cells agree with the fit's own predictions (the same solver).
        for (c, r) in cells.iter().zip(&cal.fit.residuals) {
            if let (Some(a), Some(m)) = (c.altitude_pct, r.model) {
                assert!((a - m).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn fixed_density_climbs_past_the_variable_density_ceiling() {
        let cal = calibrate(DensityModel::Linear).unwrap();
        let chart = fig5(&cal);
        let end = |i: usize| chart.series[i].points.last().unwrap().1;
        let ceiling = cal.norm_m * 0.0428; // about Table 2's 1 V / 1 kg cell
        assert!(
            end(0) > 1.3 * ceiling,
            "fixed density has no ceiling: {}",
            end(0)
        );
        assert!(
            end(1) < ceiling && end(1) > 0.85 * ceiling,
            "{} vs {ceiling}",
            end(1)
        );
        assert!(
            chart.series[1].points.iter().all(|p| p.1 < ceiling),
            "no overshoot"
        );
        // Early on the two are close: the density barely changes in the first metres.
        let early = |i: usize| chart.series[i].points[5].1;
        assert!((early(0) - early(1)).abs() < 0.05 * early(0).max(1.0));
    }
}
