//! `sim-host calibrate --thrust-stand`: fits a brushless motor's `K_v`, series resistance and
//! no-load current and the propeller's thrust and torque coefficients to a thrust-stand table
//! (throttle, pack voltage, pack current, rpm, thrust: what common stands export), by linear
//! least squares on the model's own equations (`docs/model.md`, "Propulsion"):
//!
//! - thrust `T = C_T rho A R^2 omega^2` (eq. 5): `C_T` through the origin;
//! - the motor's current `I = I_pack / throttle` (the ESC passes the power: `V_pack I_pack = V I`
//!   with `V = throttle V_pack`), `I = I_0 + K_v C_Q rho A R^3 omega^2`: intercept `I_0`, slope
//!   `K_v C_Q`;
//! - the motor's voltage `throttle V_pack = omega / K_v + R I`: `1 / K_v` and `R`.
//!
//! Each fit gives standard errors from its residuals (`s^2 (X^T X)^-1`); `K_v` and `C_Q` carry
//! theirs by first-order propagation.

use std::path::Path;

use aloft_shared::airframe::Airframe;
use aloft_shared::rotor::RPM_TO_RAD_S;
use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::output::{Cell, Table};

/// One row of the stand's table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StandPoint {
    /// Line in the file (the header is line 1).
    pub line: usize,
    /// ESC command, 0 (exclusive) to 1.
    pub throttle: f64,
    /// Pack voltage at the ESC, V.
    pub voltage_v: f64,
    /// Pack current into the ESC, A.
    pub current_a: f64,
    /// Rotor speed, rpm.
    pub rpm: f64,
    /// Thrust, N.
    pub thrust_n: f64,
    /// Air density, kg/m^3.
    pub density_kg_m3: f64,
}

/// Most rows a stand table takes.
pub const MAX_ROWS: usize = 100_000;

/// The columns a stand table may have.
const COLUMNS: [&str; 7] = [
    "throttle",
    "voltage_v",
    "current_a",
    "rpm",
    "thrust_n",
    "thrust_g",
    "density_kg_m3",
];

/// Reads a stand table; rows without `density_kg_m3` take `density_kg_m3`.
pub fn read_stand(path: &Path, density_kg_m3: f64) -> Result<Vec<StandPoint>> {
    let text = crate::error::read_text(path, 16 * 1024 * 1024, "a thrust-stand table")?;
    parse_stand(&text, &path.display().to_string(), density_kg_m3)
}

/// Parses a stand table from CSV text; `origin` names the file in errors.
pub fn parse_stand(text: &str, origin: &str, density_kg_m3: f64) -> Result<Vec<StandPoint>> {
    let bad = |line: usize, field: &str, reason: String| Error::Scenario {
        file: origin.to_string(),
        line,
        field: field.to_string(),
        reason,
    };
    let (mut reader, header) = crate::calibrate::csv_with_header(text, origin, &COLUMNS)?;
    let col = |name: &str| header.iter().position(|h| h == name);
    for required in ["throttle", "voltage_v", "current_a", "rpm"] {
        if col(required).is_none() {
            return Err(bad(1, required, "missing column".into()));
        }
    }
    let thrust_col = match (col("thrust_n"), col("thrust_g")) {
        (Some(i), None) => (i, 1.0),
        (None, Some(i)) => (i, aloft_shared::G0_M_S2 / 1_000.0),
        (None, None) => {
            return Err(bad(
                1,
                "header",
                "needs a thrust column: thrust_n or thrust_g".into(),
            ))
        }
        (Some(_), Some(_)) => {
            return Err(bad(
                1,
                "header",
                "has both thrust_n and thrust_g; keep one".into(),
            ))
        }
    };
    let mut points = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            bad(line, "row", e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let number = |i: Option<usize>, name: &str, lo: f64, hi: f64| -> Result<Option<f64>> {
            let s = i.and_then(|i| record.get(i)).unwrap_or("");
            if s.is_empty() {
                return Ok(None);
            }
            let v: f64 = s
                .parse()
                .map_err(|_| bad(line, name, format!("'{s}' is not a number")))?;
            if !(lo..=hi).contains(&v) {
                return Err(bad(
                    line,
                    name,
                    format!(
                        "{} is outside the allowed range {lo} to {hi}",
                        crate::spec::show(v)
                    ),
                ));
            }
            Ok(Some(v))
        };
        let required = |name: &str, lo: f64, hi: f64| {
            number(col(name), name, lo, hi)?.ok_or_else(|| bad(line, name, "missing value".into()))
        };
        let throttle = required("throttle", 0.0, 1.0)?;
        if throttle <= 0.0 {
            return Err(bad(
                line,
                "throttle",
                "0: the motor's current is the pack's over the throttle; leave the idle rows out"
                    .into(),
            ));
        }
        let thrust_name = if thrust_col.1 == 1.0 {
            "thrust_n"
        } else {
            "thrust_g"
        };
        let thrust = number(Some(thrust_col.0), thrust_name, 0.0, 1e6)?
            .ok_or_else(|| bad(line, thrust_name, "missing value".into()))?
            * thrust_col.1;
        if points.len() >= MAX_ROWS {
            return Err(bad(line, "row", format!("more than {MAX_ROWS} rows")));
        }
        points.push(StandPoint {
            line,
            throttle,
            voltage_v: required("voltage_v", 0.1, aloft_shared::airframe::MAX_VOLTAGE_V)?,
            current_a: required("current_a", 0.0, 1_000.0)?,
            rpm: required("rpm", 1.0, 1e6)?,
            thrust_n: thrust,
            density_kg_m3: number(col("density_kg_m3"), "density_kg_m3", 0.01, 2.0)?
                .unwrap_or(density_kg_m3),
        });
    }
    if points.len() < 4 {
        return Err(bad(
            0,
            "rows",
            format!(
                "{} rows; the fits need at least 4, at different throttles",
                points.len()
            ),
        ));
    }
    Ok(points)
}

/// One fitted parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fitted {
    /// Its name as in airframe files.
    pub name: &'static str,
    /// The value.
    pub value: f64,
    /// Its standard error.
    pub standard_error: f64,
    /// Its unit.
    pub unit: &'static str,
}

/// The fit of a stand table.
#[derive(Clone, Debug, PartialEq)]
pub struct StandFit {
    /// `rotor.thrust_coefficient`, `rotor.torque_coefficient`, `motor.kv_rpm_per_v`,
    /// `motor.resistance_ohm`, `motor.no_load_current_a`.
    pub parameters: [Fitted; 5],
    /// Per row: its line and the residuals (measured less model) of thrust (N), motor current
    /// (A) and motor voltage (V).
    pub residuals: Vec<(usize, [f64; 3])>,
}

/// Linear least squares `y ~ X b`: the coefficients, their standard errors and the residuals;
/// `None` when `X` is rank-deficient (the rows do not tell the coefficients apart).
fn least_squares(x: &DMatrix<f64>, y: &DVector<f64>) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let xtx = x.transpose() * x;
    let svd = xtx.clone().svd(false, false);
    let (hi, lo) = (svd.singular_values.max(), svd.singular_values.min());
    if lo.is_nan() || lo <= 1e-12 * hi {
        return None;
    }
    let inv = xtx.try_inverse()?;
    let b = &inv * x.transpose() * y;
    let r = y - x * &b;
    let dof = (x.nrows() - x.ncols()).max(1) as f64;
    let s2 = r.norm_squared() / dof;
    let se = (0..b.len()).map(|i| (s2 * inv[(i, i)]).sqrt()).collect();
    Some((b.iter().copied().collect(), se, r.iter().copied().collect()))
}

/// Fits the model to the rows, with `radius_m` the propeller's radius.
pub fn fit(points: &[StandPoint], radius_m: f64, origin: &str) -> Result<StandFit> {
    let bad = |reason: String| Error::Scenario {
        file: origin.to_string(),
        line: 0,
        field: "rows".into(),
        reason,
    };
    let n = points.len();
    let area = core::f64::consts::PI * radius_m * radius_m;
    let omega: Vec<f64> = points.iter().map(|p| p.rpm * RPM_TO_RAD_S).collect();
    let current: Vec<f64> = points.iter().map(|p| p.current_a / p.throttle).collect();
    // Thrust through the origin.
    let xt = DMatrix::from_fn(n, 1, |i, _| {
        points[i].density_kg_m3 * area * radius_m * radius_m * omega[i] * omega[i]
    });
    let yt = DVector::from_fn(n, |i, _| points[i].thrust_n);
    // Current: intercept and the torque's slope.
    let xi = DMatrix::from_fn(n, 2, |i, j| {
        if j == 0 {
            1.0
        } else {
            points[i].density_kg_m3 * area * radius_m.powi(3) * omega[i] * omega[i]
        }
    });
    let yi = DVector::from_vec(current.clone());
    // Voltage: back-EMF and resistive drop.
    let xv = DMatrix::from_fn(n, 2, |i, j| if j == 0 { omega[i] } else { current[i] });
    let yv = DVector::from_fn(n, |i, _| points[i].throttle * points[i].voltage_v);
    let undetermined =
        || bad("the rows do not tell the coefficients apart: measure at several throttles".into());
    let (ct, ct_se, rt) = least_squares(&xt, &yt).ok_or_else(undetermined)?;
    let (ci, ci_se, ri) = least_squares(&xi, &yi).ok_or_else(undetermined)?;
    let (cv, cv_se, rv) = least_squares(&xv, &yv).ok_or_else(undetermined)?;
    let (inv_kv, resistance) = (cv[0], cv[1]);
    if [inv_kv, ct[0], ci[1]]
        .iter()
        .any(|v| v.is_nan() || *v <= 0.0)
    {
        return Err(bad(format!(
            "the fit is not a motor and propeller: 1/K_v = {inv_kv:.3e} V s, C_T = {:.3e}, \
             K_v C_Q = {:.3e} (each must be positive): check the columns' units",
            ct[0], ci[1]
        )));
    }
    // A no-load current fitted below zero by more than its noise is not a motor (a current
    // column that is not the pack's, or the throttle not the ESC's duty); within its noise it
    // is none, and printed and written as 0 alike.
    let (i0, i0_se) = (ci[0], ci_se[0]);
    if i0 < -2.0 * i0_se {
        return Err(bad(format!(
            "the no-load current fits {i0:.3} +- {i0_se:.3} A, below zero: current_a must be \
             the pack's current into the ESC and throttle its duty (0 to 1)"
        )));
    }
    let kv = 1.0 / inv_kv;
    let kv_se = cv_se[0] / (inv_kv * inv_kv);
    let cq = ci[1] / kv;
    let cq_se = cq * ((ci_se[1] / ci[1]).powi(2) + (kv_se / kv).powi(2)).sqrt();
    let residuals = points
        .iter()
        .enumerate()
        .map(|(i, p)| (p.line, [rt[i], ri[i], rv[i]]))
        .collect();
    Ok(StandFit {
        parameters: [
            Fitted {
                name: "rotor.thrust_coefficient",
                value: ct[0],
                standard_error: ct_se[0],
                unit: "",
            },
            Fitted {
                name: "rotor.torque_coefficient",
                value: cq,
                standard_error: cq_se,
                unit: "",
            },
            Fitted {
                name: "motor.kv_rpm_per_v",
                value: kv / RPM_TO_RAD_S,
                standard_error: kv_se / RPM_TO_RAD_S,
                unit: "rpm/V",
            },
            Fitted {
                name: "motor.resistance_ohm",
                value: resistance,
                standard_error: cv_se[1],
                unit: "ohm",
            },
            Fitted {
                name: "motor.no_load_current_a",
                value: i0.max(0.0),
                standard_error: i0_se,
                unit: "A",
            },
        ],
        residuals,
    })
}

impl StandFit {
    /// The airframe with the fitted propeller and a brushless motor (the rest of `base`).
    pub fn airframe(&self, base: &Airframe) -> Airframe {
        let p = |i: usize| self.parameters[i].value;
        let mut a = base.with_brushless(p(2), p(3), p(4));
        a.rotor.thrust_coefficient = p(0);
        a.rotor.torque_coefficient = p(1);
        a
    }

    /// The parameters and the residuals as two tables.
    pub fn tables(&self) -> (Table, Table) {
        let mut params = Table::new(&["parameter", "value", "standard_error", "unit"]);
        for f in &self.parameters {
            params.push(vec![
                Cell::Text(f.name.into()),
                Cell::Num(f.value, 6),
                Cell::Num(f.standard_error, 6),
                Cell::Text(f.unit.into()),
            ]);
        }
        let mut res = Table::new(&["line", "thrust_n", "motor_current_a", "motor_voltage_v"]);
        for (line, r) in &self.residuals {
            res.push(vec![
                Cell::Num(*line as f64, 0),
                Cell::Num(r[0], 4),
                Cell::Num(r[1], 4),
                Cell::Num(r[2], 4),
            ]);
        }
        (params, res)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::F450_3S;
    use aloft_shared::atmosphere::RHO0_KG_M3;

    /// The brushless f450 (`airframes/f450-3s-brushless.toml`).
    fn truth() -> Airframe {
        aloft_shared::airframe::F450_3S_BRUSHLESS
    }

    /// The stand's rows of the model at these throttles on a pack at `volts`, each reading
    /// perturbed by `noise(i, k)` (relative).
    fn table(volts: f64, noise: impl Fn(usize, usize) -> f64) -> String {
        let a = truth();
        let w = a.motor.winding().unwrap();
        let mut out = String::from("throttle,voltage_v,current_a,rpm,thrust_g\n");
        for (i, u) in [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0].iter().enumerate() {
            let omega = a.steady_speed_rad_s(RHO0_KG_M3, u * volts);
            let motor_a = w.current_a(omega, a.rotor.load_nm_s2(RHO0_KG_M3));
            let thrust = a.rotor.thrust_n(RHO0_KG_M3, omega);
            out.push_str(&format!(
                "{u},{volts},{},{},{}\n",
                u * motor_a * (1.0 + noise(i, 0)),
                omega / RPM_TO_RAD_S * (1.0 + noise(i, 1)),
                thrust / aloft_shared::G0_M_S2 * 1_000.0 * (1.0 + noise(i, 2)),
            ));
        }
        out
    }

    #[test]
    fn exact_readings_give_the_motor_and_propeller_back() {
        let rows = parse_stand(&table(11.1, |_, _| 0.0), "t", RHO0_KG_M3).unwrap();
        let f = fit(&rows, 0.127, "t").unwrap();
        let want = [0.0142, 0.00186, 920.0, 0.248, 0.5];
        for (p, w) in f.parameters.iter().zip(want) {
            assert!(
                (p.value / w - 1.0).abs() < 1e-6,
                "{}: {} vs {w}",
                p.name,
                p.value
            );
            assert!(p.standard_error < 1e-6 * w.abs() + 1e-9, "{p:?}");
        }
        let a = f.airframe(&F450_3S);
        assert_eq!(a.validate(), Ok(()));
        let t = truth();
        for rho in [1.225, 0.8] {
            let (got, want) = (a.steady_thrust_n(rho, 11.1), t.steady_thrust_n(rho, 11.1));
            assert!((got / want - 1.0).abs() < 1e-6);
        }
    }

    /// With 1 % noise on every reading the fit lands within a few standard errors, and the
    /// standard errors are of the noise's size.
    #[test]
    fn noisy_readings_give_it_within_their_standard_errors() {
        // A fixed pseudo-random pattern of +-1 %.
        let noise = |i: usize, k: usize| 0.01 * (((i * 7 + k * 13) % 11) as f64 / 5.0 - 1.0);
        let rows = parse_stand(&table(11.1, noise), "t", RHO0_KG_M3).unwrap();
        let f = fit(&rows, 0.127, "t").unwrap();
        let want = [0.0142, 0.00186, 920.0, 0.248, 0.5];
        for (p, w) in f.parameters.iter().zip(want) {
            let z = (p.value - w).abs() / p.standard_error;
            assert!(
                z < 4.0,
                "{}: {} vs {w} (se {})",
                p.name,
                p.value,
                p.standard_error
            );
        }
        let ct = &f.parameters[0];
        assert!(ct.standard_error / ct.value < 0.02, "{ct:?}");
    }

    #[test]
    fn bad_tables_name_the_line_and_the_field() {
        let err = |text: &str| parse_stand(text, "s.csv", 1.2).unwrap_err().to_string();
        let e = err("throttle,voltage_v,current_a,rpm\n0.5,11,5,6000\n");
        assert!(e.contains("thrust_n or thrust_g"), "{e}");
        let e = err("throttle,voltage_v,current_a,rpm,thrust_n,volts\n");
        assert!(e.contains("'volts' is not one of"), "{e}");
        let e = err("throttle,voltage_v,current_a,rpm,thrust_n\n0.5,11,x,6000,3\n");
        assert!(e.contains("s.csv:2: current_a") && e.contains("'x'"), "{e}");
        let e = err("throttle,voltage_v,current_a,rpm,thrust_n\n0,11,1,6000,3\n");
        assert!(e.contains("idle rows"), "{e}");
        let e = err("throttle,voltage_v,current_a,rpm,thrust_n\n1.5,11,1,6000,3\n");
        assert!(e.contains("outside the allowed range 0 to 1"), "{e}");
        let e = err("throttle,voltage_v,current_a,rpm,thrust_n\n0.5,11,1,6000,3\n");
        assert!(e.contains("at least 4"), "{e}");
        // A negative no-load current beyond its noise is refused, not written as 0.
        let neg: String = table(11.1, |_, _| 0.0)
            .lines()
            .enumerate()
            .map(|(i, l)| {
                if i == 0 {
                    return format!("{l}\n");
                }
                let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                // 1 A less in the motor at every throttle: I_0 = -0.5 A.
                format!("{},{},{},{},{}\n", f[0], f[1], f[2] - f[0], f[3], f[4])
            })
            .collect();
        let rows = parse_stand(&neg, "s.csv", RHO0_KG_M3).unwrap();
        let e = fit(&rows, 0.127, "s.csv").unwrap_err().to_string();
        assert!(e.contains("below zero"), "{e}");
        // Rows at one throttle cannot tell K_v from R.
        let one = "throttle,voltage_v,current_a,rpm,thrust_n\n".to_string()
            + &"0.5,11,5,6000,3\n".repeat(5);
        let rows = parse_stand(&one, "s.csv", 1.2).unwrap();
        let e = fit(&rows, 0.127, "s.csv").unwrap_err().to_string();
        assert!(e.contains("several throttles"), "{e}");
    }
}
