//! Altitude-Range-Analysis: attainable altitude over a grid of control voltage, payload, field
//! elevation and ISA deviation.

use aloft_shared::airframe::{Airframe, HoverPoint};
use aloft_shared::atmosphere::{Conditions, DensityModel, DensityProfile};
use aloft_shared::ceiling::{Ceiling, CeilingQuery, Limit};
use aloft_shared::dynamics::{climb_to_ceiling, Air, DynamicCeiling, Plant};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::output::{Cell, Table};
use crate::plot::{Chart, Series};
use crate::progress::Progress;
use crate::report::Shard;

/// The ARA columns (SPEC section 5).
pub const COLUMNS: [&str; 8] = [
    "voltage",
    "payload_kg",
    "field_elevation_m",
    "isa_dev_k",
    "ceiling_msl_m",
    "ceiling_agl_m",
    "service_ceiling_msl_m",
    "can_lift",
];

/// The hover columns after the SPEC ones: the steady hover at the field (throttle of the
/// airframe's top voltage, the pack's current, the drives' power, the minutes a battery lasts)
/// and the pack's current and minutes at the service ceiling.
pub const HOVER_COLUMNS: [&str; 6] = [
    "hover_throttle",
    "hover_current_a",
    "hover_power_w",
    "hover_endurance_min",
    "service_hover_current_a",
    "service_endurance_min",
];

/// A battery for the endurance columns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnduranceBattery {
    /// Capacity, A h.
    pub capacity_ah: f64,
    /// Share of it that may be drawn, 0 to 1.
    pub usable: f64,
}

/// The grid and the model.
#[derive(Clone, Debug)]
pub struct AraGrid {
    /// Control voltages, V.
    pub voltages: Vec<f64>,
    /// Payloads, kg.
    pub payloads_kg: Vec<f64>,
    /// Field elevations, m.
    pub field_elevations_m: Vec<f64>,
    /// ISA deviations, K.
    pub isa_devs_k: Vec<f64>,
    /// QNH, Pa.
    pub qnh_pa: f64,
    /// Density model.
    pub density: DensityModel,
    /// Service-ceiling margin.
    pub service_margin: f64,
    /// The battery the endurance columns are for (`None`: they stay empty).
    pub battery: Option<EnduranceBattery>,
}

/// One cell's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AraCell {
    /// Control voltage, V.
    pub voltage: f64,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Field elevation, m.
    pub field_elevation_m: f64,
    /// ISA deviation, K.
    pub isa_dev_k: f64,
    /// The solver's answer.
    pub ceiling: Ceiling,
    /// The highest point of the climb (dynamic method only), m above mean sea level.
    pub peak_msl_m: Option<f64>,
    /// The steady hover at the field on a pack at the motors' top voltage (`None`: it cannot
    /// hover there).
    pub hover: Option<HoverPoint>,
    /// The steady hover at the service ceiling.
    pub service_hover: Option<HoverPoint>,
    /// The battery of the endurance columns.
    pub battery: Option<EnduranceBattery>,
}

/// The steady hover of `mass_kg` at an altitude, on a pack at the motors' top voltage.
pub fn hover_at(
    airframe: &Airframe,
    profile: &DensityProfile,
    mass_kg: f64,
    altitude_m: f64,
) -> Option<HoverPoint> {
    airframe.hover(
        profile.density_kg_m3(altitude_m),
        mass_kg * aloft_shared::gravity_m_s2(altitude_m),
        airframe.motor.max_voltage_v,
    )
}

/// How the attainable altitude is found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// The static solver: where thrust at the held command equals the weight (and the margin).
    Static,
    /// The full plant: from rest on the field, the command held until the climb stops (RK4,
    /// motor lag, drag, induced inflow, gravity with height). The service ceiling is the climb
    /// of the same machine with its weight multiplied by the margin (the same equilibrium:
    /// thrust = margin x weight).
    Dynamic,
}

impl Method {
    /// `static` or `dynamic`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::Dynamic => "dynamic",
        }
    }
}

/// Step of the dynamic method, s (the motors' lag is the fastest motion; RK4 is exact enough
/// at a fraction of it, and the end state is an equilibrium).
pub const DYNAMIC_DT_S: f64 = 0.02;
/// Longest simulated climb of the dynamic method, s.
pub const DYNAMIC_MAX_S: f64 = 100_000.0;

/// One cell by the dynamic method.
fn dynamic_cell(
    airframe: &Airframe,
    mass_kg: f64,
    voltage: f64,
    field_m: f64,
    profile: DensityProfile,
    service_margin: f64,
) -> Result<(Ceiling, Option<f64>)> {
    let plant = |mass: f64| Plant {
        airframe: *airframe,
        mass_kg: mass,
        density: profile,
        ground_msl_m: field_m,
        air: Air::default(),
        inflow: true,
    };
    let rho = profile.density_kg_m3(field_m);
    let thrust_to_weight =
        airframe.steady_thrust_n(rho, voltage) / (mass_kg * aloft_shared::gravity_m_s2(field_m));
    let climb = |mass: f64| -> Result<Option<(Limit, f64)>> {
        match climb_to_ceiling(&plant(mass), voltage, DYNAMIC_DT_S, DYNAMIC_MAX_S) {
            DynamicCeiling::CannotLift => Ok(None),
            DynamicCeiling::AboveModelTop => Ok(Some((
                Limit::AboveModelTop,
                aloft_shared::atmosphere::MAX_ALTITUDE_M,
            ))),
            DynamicCeiling::Reached {
                steady_msl_m,
                peak_msl_m,
                ..
            } => Ok(Some((Limit::Msl(steady_msl_m), peak_msl_m))),
            DynamicCeiling::NotSettled { last_msl_m, .. } => Err(Error::Option {
                option: "method",
                reason: format!(
                    "the dynamic climb at {voltage} V, {mass} kg from {field_m} m was still moving after {DYNAMIC_MAX_S} s (at {last_msl_m:.1} m)"
                ),
            }),
        }
    };
    let Some((absolute, peak)) = climb(mass_kg)? else {
        return Ok((Ceiling::CannotLift { thrust_to_weight }, None));
    };
    let service = climb(mass_kg * service_margin)?.map(|(l, _)| l);
    Ok((
        Ceiling::Reached {
            absolute,
            service,
            thrust_to_weight,
        },
        Some(peak),
    ))
}

/// A value of a generated list without the last bits of its arithmetic (`0.1 * 3` is
/// 0.30000000000000004), so that it prints as the value meant.
pub fn tidy(x: f64) -> f64 {
    let t = (x * 1e9).round() / 1e9;
    if t.is_finite() {
        t
    } else {
        x
    }
}

/// Parses a list option: `a,b,c` or `start:stop:step` (inclusive), each value within `range`.
pub fn parse_list(option: &'static str, spec: &str, range: (f64, f64)) -> Result<Vec<f64>> {
    let bad = |reason: String| Error::Option { option, reason };
    let num = |s: &str| -> Result<f64> {
        if s.trim().is_empty() {
            return Err(bad(format!(
                "'{spec}' has an empty element: give numbers separated by single commas"
            )));
        }
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| bad(format!("'{s}' is not a number")))?;
        if !(range.0..=range.1).contains(&v) {
            return Err(bad(format!(
                "{} is outside the allowed range {} to {}",
                crate::spec::show(v),
                range.0,
                range.1
            )));
        }
        Ok(v)
    };
    let parts: Vec<&str> = spec.split(':').collect();
    let values = match parts.as_slice() {
        [start, stop, step] => {
            let (a, b) = (num(start)?, num(stop)?);
            let h: f64 = step
                .trim()
                .parse()
                .map_err(|_| bad(format!("step '{step}' is not a number")))?;
            if !h.is_finite() || h <= 0.0 || b < a {
                return Err(bad(format!(
                    "'{spec}' needs start <= stop and a positive, finite step"
                )));
            }
            // Counted in `f64` first: a step of 1e-20 gave 4e20 values, which saturated the
            // cast, wrapped to none and was called "no values" (and overflowed in a debug build).
            let count = ((b - a) / h + 1e-9).floor() + 1.0;
            if count.is_nan() || count > 100_000.0 {
                return Err(bad(format!(
                    "'{spec}' has {} values; at most 100000",
                    crate::spec::show(count)
                )));
            }
            let n = count as usize;
            (0..n).map(|i| tidy(a + h * i as f64)).collect()
        }
        [_] => spec.split(',').map(num).collect::<Result<Vec<_>>>()?,
        _ => {
            return Err(bad(format!(
                "'{spec}' is neither a list a,b,c nor start:stop:step"
            )))
        }
    };
    if values.is_empty() {
        return Err(bad("no values".into()));
    }
    Ok(values)
}

/// Most cells of a grid the static solver takes at once (about a second of work a 100,000).
pub const MAX_STATIC_CELLS: usize = 1_000_000;
/// Most cells of a whole grid, split into shards or not (10^9).
pub const MAX_GRID_CELLS: usize = 1_000_000_000;
/// Most cells of a grid the dynamic method takes at once (a climb each, about 0.25 s of one
/// core: a minute on two).
pub const MAX_DYNAMIC_CELLS: usize = 500;

impl AraGrid {
    /// Number of cells (saturating: a grid too large to count is too large to solve).
    pub fn len(&self) -> usize {
        [
            self.payloads_kg.len(),
            self.field_elevations_m.len(),
            self.isa_devs_k.len(),
        ]
        .iter()
        .fold(self.voltages.len(), |n, k| n.saturating_mul(*k))
    }

    /// Refuses a grid whose share for `shard` is larger than the method takes at once, naming
    /// its size.
    pub fn check_size(&self, method: Method, shard: Shard) -> Result<()> {
        let limit = match method {
            Method::Static => MAX_STATIC_CELLS,
            Method::Dynamic => MAX_DYNAMIC_CELLS,
        };
        let n = self.len();
        if n > MAX_GRID_CELLS {
            return Err(Error::Option {
                option: "voltages/--payloads/--field-elevations/--isa-dev",
                reason: format!(
                    "the grid has {} cells; at most {MAX_GRID_CELLS} even split into shards",
                    if n == usize::MAX {
                        "too many".to_string()
                    } else {
                        n.to_string()
                    },
                ),
            });
        }
        if shard.count(n as u64) > limit as u64 {
            return Err(Error::Option {
                option: "voltages/--payloads/--field-elevations/--isa-dev",
                reason: format!(
                    "the grid has {} x {} x {} x {} = {} cells; the {} method takes at most {limit} at once (split it with --shard K/N)",
                    self.voltages.len(),
                    self.payloads_kg.len(),
                    self.field_elevations_m.len(),
                    self.isa_devs_k.len(),
                    if n == usize::MAX { "too many".to_string() } else { n.to_string() },
                    method.name(),
                ),
            });
        }
        Ok(())
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Solves every cell with the static solver.
    pub fn solve_static(&self, airframe: &Airframe) -> Result<Vec<AraCell>> {
        self.solve(airframe, Method::Static)
    }

    /// Solves every cell by a method, in parallel on all cores; the cells come in grid order
    /// (ISA deviation, field, payload, voltage, the last fastest).
    pub fn solve(&self, airframe: &Airframe, method: Method) -> Result<Vec<AraCell>> {
        Ok(self
            .solve_shard(airframe, method, Shard::WHOLE)?
            .into_iter()
            .map(|(_, c)| c)
            .collect())
    }

    /// Solves the cells of one shard (cell `j` of the grid order is shard `k`'s when
    /// `j mod n = k - 1`), each with its index in the grid.
    pub fn solve_shard(
        &self,
        airframe: &Airframe,
        method: Method,
        shard: Shard,
    ) -> Result<Vec<(u64, AraCell)>> {
        self.check_size(method, shard)?;
        crate::spec::QNH.check(self.qnh_pa)?;
        let mut jobs = Vec::with_capacity(shard.count(self.len() as u64) as usize);
        let mut j = 0u64;
        for &dev in &self.isa_devs_k {
            let conditions = Conditions::new(self.qnh_pa, dev)
                .map_err(crate::spec::Invalid::from_atmosphere(self.qnh_pa))?;
            let profile = self.density.profile(conditions);
            for &field in &self.field_elevations_m {
                for &payload in &self.payloads_kg {
                    let mass = airframe.total_mass_kg(payload).map_err(|e| Error::Option {
                        option: "payloads",
                        reason: e.to_string(),
                    })?;
                    for &v in &self.voltages {
                        if shard.owns(j) {
                            jobs.push((j, (dev, profile, field, payload, mass, v)));
                        }
                        j += 1;
                    }
                }
            }
        }
        let progress = Progress::new(jobs.len(), "cells");
        jobs.par_iter()
            .map(|&(j, (dev, profile, field, payload, mass, v))| {
                let (ceiling, peak_msl_m) = match method {
                    Method::Static => (
                        CeilingQuery {
                            airframe,
                            mass_kg: mass,
                            control_voltage_v: v,
                            field_elevation_m: field,
                            density: &profile,
                            service_margin: self.service_margin,
                        }
                        .solve(),
                        None,
                    ),
                    Method::Dynamic => {
                        dynamic_cell(airframe, mass, v, field, profile, self.service_margin)?
                    }
                };
                progress.tick();
                let service_hover = match ceiling.service() {
                    Some(Limit::Msl(h)) => hover_at(airframe, &profile, mass, h),
                    _ => None,
                };
                Ok((
                    j,
                    AraCell {
                        voltage: v,
                        payload_kg: payload,
                        field_elevation_m: field,
                        isa_dev_k: dev,
                        ceiling,
                        peak_msl_m,
                        hover: hover_at(airframe, &profile, mass, field),
                        service_hover,
                        battery: self.battery,
                    },
                ))
            })
            .collect()
    }
}

/// What `ara --shard K/N --format json` writes: one shard's rows of a grid, each with its index
/// in the grid order, and what the grid is, so that `sim-host merge` can check that the shards
/// are of one grid and put its table together.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AraShard {
    /// [`SHARD_KIND`].
    pub kind: String,
    /// This shard, `K/N`.
    pub shard: String,
    /// Cells of the whole grid.
    pub cells: u64,
    /// The grid: the airframe, every list, the day, the model and the method.
    pub grid: serde_json::Value,
    /// The table's columns.
    pub columns: Vec<String>,
    /// This shard's rows, each with its cell's index in the grid order.
    pub rows: Vec<(u64, Vec<Cell>)>,
}

/// Cell `j`'s voltage, payload, field and ISA deviation by a grid's description (the voltage
/// fastest), `None` when the description does not hold them.
fn grid_inputs(grid: &serde_json::Value, j: u64) -> Option<[f64; 4]> {
    let list = |key: &str| -> Option<Vec<f64>> {
        grid.get(key)?
            .as_array()?
            .iter()
            .map(|v| v.as_f64())
            .collect()
    };
    let (v, p, f, d) = (
        list("voltages")?,
        list("payloads_kg")?,
        list("field_elevations_m")?,
        list("isa_devs_k")?,
    );
    let j = usize::try_from(j).ok()?;
    let (nv, np, nf) = (v.len().max(1), p.len().max(1), f.len().max(1));
    Some([
        *v.get(j % nv)?,
        *p.get((j / nv) % np)?,
        *f.get((j / (nv * np)) % nf)?,
        *d.get(j / (nv * np * nf))?,
    ])
}

/// The `kind` of an [`AraShard`].
pub const SHARD_KIND: &str = "ara-shard";

impl AraGrid {
    /// What the grid is, for [`AraShard::grid`].
    pub fn describe(&self, airframe: &Airframe, method: Method) -> serde_json::Value {
        serde_json::json!({
            "airframe": airframe,
            "voltages": self.voltages,
            "payloads_kg": self.payloads_kg,
            "field_elevations_m": self.field_elevations_m,
            "isa_devs_k": self.isa_devs_k,
            "qnh_pa": self.qnh_pa,
            "density": format!("{:?}", self.density),
            "service_margin": self.service_margin,
            "battery": self.battery.map(|b| [b.capacity_ah, b.usable]),
            "method": method.name(),
        })
    }
}

impl AraShard {
    /// The shard of `grid`'s solved cells.
    pub fn of(
        grid: &AraGrid,
        airframe: &Airframe,
        method: Method,
        shard: Shard,
        cells: &[(u64, AraCell)],
    ) -> Self {
        let only: Vec<AraCell> = cells.iter().map(|(_, c)| *c).collect();
        let t = table(&only, method);
        Self {
            kind: SHARD_KIND.into(),
            shard: shard.to_string(),
            cells: grid.len() as u64,
            grid: grid.describe(airframe, method),
            columns: t.columns,
            rows: cells.iter().map(|(j, _)| *j).zip(t.rows).collect(),
        }
    }

    /// The table of the whole grid from all `N` shards of it (each once, all of one grid); the
    /// names (files) name the shards in errors.
    pub fn merge(shards: &[(String, AraShard)]) -> Result<Table> {
        let bad = |name: &str, reason: String| Error::Report {
            file: name.into(),
            reason,
        };
        let Some((first_name, first)) = shards.first() else {
            return Err(bad("merge", "no shards to merge".into()));
        };
        let parse = |name: &str, s: &AraShard| {
            Shard::parse(&s.shard).map_err(|_| bad(name, format!("shard '{}' is not K/N", s.shard)))
        };
        let n = parse(first_name, first)?.n;
        let mut seen = vec![false; n as usize];
        let mut rows: Vec<(u64, Vec<Cell>)> = Vec::with_capacity(first.cells as usize);
        for (name, s) in shards {
            let sh = parse(name, s)?;
            let differs = |what: &str| {
                bad(
                    name,
                    format!("is of another grid than {first_name}: its {what} differs"),
                )
            };
            if s.kind != SHARD_KIND {
                return Err(bad(name, format!("is a '{}', not an ARA shard", s.kind)));
            }
            if sh.n != n {
                return Err(differs("shard count"));
            }
            if s.grid != first.grid {
                return Err(differs("grid (airframe, lists, day, model or method)"));
            }
            if s.cells != first.cells || s.columns != first.columns {
                return Err(differs("size or columns"));
            }
            let slot = &mut seen[(sh.k - 1) as usize];
            if *slot {
                return Err(bad(name, format!("shard {} is given twice", s.shard)));
            }
            *slot = true;
            if s.rows.len() as u64 != sh.count(s.cells) {
                return Err(bad(
                    name,
                    format!(
                        "has {} rows; shard {} of {} cells has {}",
                        s.rows.len(),
                        s.shard,
                        s.cells,
                        sh.count(s.cells)
                    ),
                ));
            }
            for (j, row) in &s.rows {
                if !sh.owns(*j) || *j >= s.cells || row.len() != s.columns.len() {
                    return Err(bad(
                        name,
                        format!("row of cell {j} is not shard {}'s", s.shard),
                    ));
                }
                // The row's inputs are its cell's in the grid (the answers cannot be checked
                // without solving them again).
                if let Some(inputs) = grid_inputs(&first.grid, *j) {
                    let given: Vec<Cell> = inputs.iter().map(|x| Cell::Given(*x)).collect();
                    if row.get(..4) != Some(&given[..]) {
                        return Err(bad(
                            name,
                            format!(
                                "row of cell {j} does not give that cell's voltage, payload, \
                                 field and ISA deviation ({inputs:?})"
                            ),
                        ));
                    }
                } else {
                    return Err(bad(name, "its grid does not list its cells' inputs".into()));
                }
                rows.push((*j, row.clone()));
            }
        }
        if let Some(k) = seen.iter().position(|s| !s) {
            return Err(bad("merge", format!("shard {}/{n} is missing", k + 1)));
        }
        rows.sort_by_key(|(j, _)| *j);
        let columns: Vec<&str> = first.columns.iter().map(String::as_str).collect();
        let mut t = Table::new(&columns);
        for (_, row) in rows {
            t.push(row);
        }
        Ok(t)
    }
}

fn limit_cell(limit: Option<Limit>, minus: f64) -> Cell {
    match limit {
        Some(Limit::Msl(h)) => Cell::Num(h - minus, 1),
        Some(Limit::AboveModelTop) => Cell::Text(format!(
            ">{}",
            aloft_shared::atmosphere::MAX_ALTITUDE_M - minus
        )),
        None => Cell::Empty,
    }
}

/// The cells as a table with the SPEC columns, the hover columns, and `peak_msl_m` after them
/// for the dynamic method.
pub fn table(cells: &[AraCell], method: Method) -> Table {
    let dynamic = method == Method::Dynamic;
    let mut columns = COLUMNS.to_vec();
    columns.extend(HOVER_COLUMNS);
    if dynamic {
        columns.push("peak_msl_m");
    }
    let mut t = Table::new(&columns);
    for c in cells {
        let mut row = vec![
            Cell::Given(c.voltage),
            Cell::Given(c.payload_kg),
            Cell::Given(c.field_elevation_m),
            Cell::Given(c.isa_dev_k),
            limit_cell(c.ceiling.absolute(), 0.0),
            limit_cell(c.ceiling.absolute(), c.field_elevation_m),
            limit_cell(c.ceiling.service(), 0.0),
            Cell::Bool(c.ceiling.can_lift()),
        ];
        let endurance = |h: Option<HoverPoint>| crate::estimate::endurance(h, c.battery);
        row.extend([
            Cell::opt(c.hover.map(|h| h.throttle), 3),
            Cell::opt(c.hover.map(|h| h.battery_current_a), 2),
            Cell::opt(c.hover.map(|h| h.power_w), 1),
            endurance(c.hover),
            Cell::opt(c.service_hover.map(|h| h.battery_current_a), 2),
            endurance(c.service_hover),
        ]);
        if dynamic {
            row.push(Cell::opt(c.peak_msl_m, 1));
        }
        t.push(row);
    }
    t
}

/// The ARA chart (like the paper's Fig. 7): attainable altitude above the field (the absolute
/// ceiling less the field elevation) against the control voltage, one curve per payload, field and day; cells that cannot lift leave a gap.
/// The legend names only what varies across the grid.
pub fn chart(cells: &[AraCell], airframe_name: &str) -> Chart {
    let varies = |f: fn(&AraCell) -> f64| {
        cells
            .iter()
            .any(|c| cells.first().is_some_and(|a| f(a) != f(c)))
    };
    let (by_payload, by_field, by_dev) = (
        varies(|c| c.payload_kg),
        varies(|c| c.field_elevation_m),
        varies(|c| c.isa_dev_k),
    );
    let mut series: Vec<Series> = Vec::new();
    let mut keys: Vec<(f64, f64, f64)> = Vec::new();
    for c in cells {
        let key = (c.payload_kg, c.field_elevation_m, c.isa_dev_k);
        let i = match keys.iter().position(|k| *k == key) {
            Some(i) => i,
            None => {
                let mut name = Vec::new();
                if by_payload || !(by_field || by_dev) {
                    name.push(format!("payload {} kg", c.payload_kg));
                }
                if by_field {
                    name.push(format!("field {} m", c.field_elevation_m));
                }
                if by_dev {
                    name.push(format!("ISA{:+} K", c.isa_dev_k));
                }
                keys.push(key);
                series.push(Series {
                    markers: true,
                    ..Series::line(name.join(", "), Vec::new())
                });
                keys.len() - 1
            }
        };
        let h = match c.ceiling.absolute() {
            Some(Limit::Msl(h)) => h,
            Some(Limit::AboveModelTop) => aloft_shared::atmosphere::MAX_ALTITUDE_M,
            None => f64::NAN,
        } - c.field_elevation_m;
        series[i].points.push((c.voltage, h));
    }
    Chart {
        title: format!("Altitude-Range-Analysis: {airframe_name}"),
        x_label: "control voltage, V".into(),
        y_label: "attainable altitude above the field, m".into(),
        series,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::PAPER_LAB;

    #[test]
    fn lists_and_ranges_parse_with_errors_named() {
        assert_eq!(
            parse_list("voltages", "1,2,3", (0.0, 10.0)).unwrap(),
            vec![1.0, 2.0, 3.0]
        );
        assert_eq!(
            parse_list("voltages", "1:2:0.5", (0.0, 10.0)).unwrap(),
            vec![1.0, 1.5, 2.0]
        );
        let e = parse_list("voltages", "1,x", (0.0, 10.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--voltages") && e.contains("'x'"), "{e}");
        let e = parse_list("payloads", "-1", (0.0, 10.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside the allowed range 0 to 10"), "{e}");
        assert!(parse_list("voltages", "3:1:1", (0.0, 10.0)).is_err());
        assert!(parse_list("voltages", "1:3:0", (0.0, 10.0)).is_err());
    }

    #[test]
    fn grid_rows_follow_the_solver() {
        let grid = AraGrid {
            voltages: vec![1.0, 5.0],
            payloads_kg: vec![1.0],
            field_elevations_m: vec![0.0, 1_000.0],
            isa_devs_k: vec![0.0],
            qnh_pa: 101_325.0,
            density: DensityModel::Isa,
            service_margin: 1.15,
            battery: None,
        };
        let cells = grid.solve_static(&PAPER_LAB).unwrap();
        assert_eq!(cells.len(), 4);
        assert!(!cells[0].ceiling.can_lift());
        assert!(cells[1].ceiling.can_lift());
        let csv = table(&cells, Method::Static).render(crate::output::Format::Csv, false);
        let mut lines = csv.lines();
        let mut header = COLUMNS.to_vec();
        header.extend(HOVER_COLUMNS);
        assert_eq!(lines.next().unwrap(), header.join(","));
        assert!(lines.next().unwrap().contains(",,,,false,"));
        let chart = chart(&cells, "paper-lab");
        assert_eq!(chart.series.len(), 2, "one curve per field");
        assert_eq!(chart.series[1].name, "field 1000 m");
        assert!(chart.series[0].points[0].1.is_nan(), "cannot lift is a gap");
        assert!(chart.series[1].points[1].1 > 1_000.0);
        let agl = |c: &AraCell| match c.ceiling.absolute() {
            Some(Limit::Msl(h)) => h - c.field_elevation_m,
            _ => f64::NAN,
        };
        assert_eq!(chart.series[1].points[1].1, agl(&cells[3]));
    }
}
