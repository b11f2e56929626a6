//! `sim-host calibrate`: fits a model's unknowns (motor gain, mass, normalization altitude,
//! field elevations) to measured ceilings by nonlinear least squares (Levenberg-Marquardt on
//! the shared ceiling solver, the simulator's own physics), with standard errors,
//! identifiability, outlier rejection and per-point residuals.

use std::path::Path;

use aloft_shared::airframe::Airframe;
use aloft_shared::atmosphere::{Conditions, DensityModel, MAX_ALTITUDE_M, MIN_ALTITUDE_M};
use aloft_shared::ceiling::{Ceiling, CeilingQuery, Limit, DEFAULT_SERVICE_MARGIN};
use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::output::{Cell, Table};

/// What the measured column is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// `altitude_pct`: altitude above the field as a percentage of an unknown normalization
    /// altitude (the paper's Tables 2 and 3).
    Pct,
    /// `ceiling_agl_m`: altitude above the field, m.
    AglM,
    /// `ceiling_msl_m`: altitude above mean sea level, m.
    MslM,
}

impl Target {
    /// The CSV column.
    pub fn column(self) -> &'static str {
        match self {
            Self::Pct => "altitude_pct",
            Self::AglM => "ceiling_agl_m",
            Self::MslM => "ceiling_msl_m",
        }
    }
}

/// One measured point.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Line in the file (1-based, the header is line 1).
    pub line: usize,
    /// Free label (`table` column), e.g. the paper's table number.
    pub table: String,
    /// Location label (`location` column, default `1`): points of one location share a field.
    pub location: String,
    /// Control voltage, V.
    pub voltage: f64,
    /// Payload, kg.
    pub payload_kg: f64,
    /// Field elevation if the file gives it (`field_elevation_m`), m.
    pub field_m: Option<f64>,
    /// ISA deviation of the day, K.
    pub isa_dev_k: f64,
    /// The measured value; `None`: the machine could not lift there (an empty cell).
    pub measured: Option<f64>,
}

/// The points of one file.
#[derive(Clone, Debug, PartialEq)]
pub struct PointSet {
    /// What is measured.
    pub target: Target,
    /// The points in file order.
    pub points: Vec<Point>,
    /// The locations in order of first appearance.
    pub locations: Vec<String>,
}

/// Most points a fit takes (each costs a ceiling solve per iteration: 5,000 take seconds).
pub const MAX_POINTS: usize = 5_000;

/// Reads a points file.
pub fn read_points(path: &Path) -> Result<PointSet> {
    let text = crate::error::read_text(path, 16 * 1024 * 1024, "a points file")?;
    parse_points(&text, &path.display().to_string())
}

/// A CSV reader of `text` (fields trimmed, `#` lines comments) past its header, and the
/// header, each column one of `known` and none twice; `origin` names the file in errors.
pub fn csv_with_header<'a>(
    text: &'a str,
    origin: &str,
    known: &[&str],
) -> Result<(csv::Reader<&'a [u8]>, Vec<String>)> {
    let bad = |reason: String| Error::Scenario {
        file: origin.to_string(),
        line: 1,
        field: "header".into(),
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    for (i, h) in header.iter().enumerate() {
        if !known.contains(&h.as_str()) {
            return Err(bad(format!(
                "column {} '{h}' is not one of {}",
                i + 1,
                known.join(", ")
            )));
        }
        if header[..i].contains(h) {
            return Err(bad(format!("column '{h}' is given twice")));
        }
    }
    Ok((reader, header))
}

/// Parses points from CSV text; `origin` names the file in errors.
pub fn parse_points(text: &str, origin: &str) -> Result<PointSet> {
    let bad = |line: usize, field: &str, reason: String| Error::Scenario {
        file: origin.to_string(),
        line,
        field: field.to_string(),
        reason,
    };
    // A misspelt optional column would be dropped and its values taken as 0.
    const KNOWN: [&str; 9] = [
        "voltage",
        "payload_kg",
        "altitude_pct",
        "ceiling_agl_m",
        "ceiling_msl_m",
        "location",
        "table",
        "field_elevation_m",
        "isa_dev_k",
    ];
    let (mut reader, header) = csv_with_header(text, origin, &KNOWN)?;
    let col = |name: &str| header.iter().position(|h| h == name);
    let targets: Vec<Target> = [Target::Pct, Target::AglM, Target::MslM]
        .into_iter()
        .filter(|t| col(t.column()).is_some())
        .collect();
    let target = match targets.as_slice() {
        [t] => *t,
        [] => {
            return Err(bad(
                1,
                "header",
                "needs one measured column: altitude_pct, ceiling_agl_m or ceiling_msl_m".into(),
            ))
        }
        _ => {
            return Err(bad(
                1,
                "header",
                "has more than one measured column; keep one".into(),
            ))
        }
    };
    for required in ["voltage", "payload_kg"] {
        if col(required).is_none() {
            return Err(bad(1, required, "missing column".into()));
        }
    }
    let mut points = Vec::new();
    let mut locations: Vec<String> = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            bad(line, "row", e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let text_of = |name: &str| col(name).and_then(|i| record.get(i)).unwrap_or("");
        let number = |name: &str, range: (f64, f64)| -> Result<Option<f64>> {
            let s = text_of(name);
            if s.is_empty() || s.chars().all(|c| c == '-') {
                return Ok(None);
            }
            let v: f64 = s
                .parse()
                .map_err(|_| bad(line, name, format!("'{s}' is not a number")))?;
            if !(range.0..=range.1).contains(&v) {
                return Err(bad(
                    line,
                    name,
                    format!(
                        "{} is outside the allowed range {} to {}",
                        crate::spec::show(v),
                        range.0,
                        range.1
                    ),
                ));
            }
            Ok(Some(v))
        };
        let required = |name: &str, range| {
            number(name, range)?.ok_or_else(|| bad(line, name, "missing value".into()))
        };
        // A ceiling above the field is no lower than the field (a machine that cannot lift
        // there is an empty cell, not a negative height: an outside tester's -900 m was fitted
        // as if measured); above sea level it may lie below it, down to the model's floor.
        let measured_range = match target {
            Target::Pct => (0.0, 1_000.0),
            Target::AglM => (0.0, MAX_ALTITUDE_M),
            Target::MslM => (MIN_ALTITUDE_M, MAX_ALTITUDE_M),
        };
        let location = match text_of("location") {
            "" => "1".to_string(),
            s => s.to_string(),
        };
        if !locations.contains(&location) {
            locations.push(location.clone());
        }
        if points.len() >= MAX_POINTS {
            return Err(bad(
                line,
                "row",
                format!("more than {MAX_POINTS} points; a fit takes at most that many"),
            ));
        }
        points.push(Point {
            line,
            table: text_of("table").to_string(),
            location,
            voltage: required("voltage", (0.0, 1_000.0))?,
            payload_kg: required("payload_kg", (0.0, aloft_shared::airframe::MAX_PAYLOAD_KG))?,
            field_m: number("field_elevation_m", (MIN_ALTITUDE_M, MAX_ALTITUDE_M))?,
            isa_dev_k: number("isa_dev_k", aloft_shared::atmosphere::ISA_DEV_RANGE_K)?
                .unwrap_or(0.0),
            measured: number(target.column(), measured_range)?,
        });
    }
    if points.iter().filter(|p| p.measured.is_some()).count() == 0 {
        return Err(bad(0, target.column(), "no measured values".into()));
    }
    Ok(PointSet {
        target,
        points,
        locations,
    })
}

/// A model unknown.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Param {
    /// `speed_per_volt`: the motor gain, rad/s per V (the paper's missing voltage-to-thrust gain).
    SpeedPerVolt,
    /// `mass_kg`: the machine's mass without payload, kg.
    MassKg,
    /// `norm_m`: the altitude that is 100 % (targets in percent only), m.
    NormM,
    /// `field:LOC`: the field elevation of a location, m.
    Field(String),
}

impl Param {
    /// Parses `speed_per_volt`, `mass_kg`, `norm_m` or `field:LOC`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.trim() {
            "speed_per_volt" => Ok(Self::SpeedPerVolt),
            "mass_kg" => Ok(Self::MassKg),
            "norm_m" => Ok(Self::NormM),
            other => match other.strip_prefix("field:") {
                Some(loc) if !loc.is_empty() => Ok(Self::Field(loc.to_string())),
                _ => Err(Error::Option {
                    option: "fit",
                    reason: format!(
                        "'{other}' is not a parameter (speed_per_volt, mass_kg, norm_m, field:LOCATION)"
                    ),
                }),
            },
        }
    }

    /// The name as the command line writes it.
    pub fn name(&self) -> String {
        match self {
            Self::SpeedPerVolt => "speed_per_volt".into(),
            Self::MassKg => "mass_kg".into(),
            Self::NormM => "norm_m".into(),
            Self::Field(l) => format!("field:{l}"),
        }
    }
}

/// How to fit.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The machine (its gain and mass are the starting values).
    pub airframe: Airframe,
    /// The density model.
    pub density: DensityModel,
    /// Sea-level pressure, Pa.
    pub qnh_pa: f64,
    /// Parameters to fit; `None`: the default set (see [`default_free`]).
    pub free: Option<Vec<Param>>,
    /// Parameters held at a value.
    pub fixed: Vec<(Param, f64)>,
    /// Reject the worst point while it lies beyond this many robust standard deviations
    /// (1.4826 x the median absolute residual); 0 keeps every point.
    pub reject_sigma: f64,
}

/// The default parameters to fit: the motor gain, the normalization (for percentages) and the
/// field of every location after the first that the file does not give (the first location is
/// the datum at 0 m unless fixed otherwise).
pub fn default_free(set: &PointSet) -> Vec<Param> {
    let mut free = vec![Param::SpeedPerVolt];
    if set.target == Target::Pct {
        free.push(Param::NormM);
    }
    for loc in set.locations.iter().skip(1) {
        if set
            .points
            .iter()
            .any(|p| &p.location == loc && p.field_m.is_none())
        {
            free.push(Param::Field(loc.clone()));
        }
    }
    free
}

/// One parameter's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct FitParam {
    /// Which.
    pub param: Param,
    /// Best value.
    pub value: f64,
    /// One standard error (free parameters that are identifiable).
    pub std_error: Option<f64>,
    /// Fitted (true) or held (false).
    pub free: bool,
}

/// What became of a point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointStatus {
    /// In the fit.
    Fitted,
    /// Left out as an outlier: it contradicts the rest.
    Rejected,
    /// An empty cell (cannot lift) and the model agrees.
    CannotLiftAgrees,
    /// An empty cell, but the model lifts there.
    CannotLiftContradicts,
}

impl PointStatus {
    /// The name in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fitted => "fitted",
            Self::Rejected => "rejected",
            Self::CannotLiftAgrees => "cannot-lift-agrees",
            Self::CannotLiftContradicts => "cannot-lift-contradicts",
        }
    }
}

/// One point's residual.
#[derive(Clone, Debug, PartialEq)]
pub struct Residual {
    /// Index into the point set.
    pub point: usize,
    /// The model's value (as the measured column), `None` where it cannot lift.
    pub model: Option<f64>,
    /// Measured minus model.
    pub residual: Option<f64>,
    /// Its part in the fit.
    pub status: PointStatus,
}

/// A finished fit.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The density model.
    pub density: DensityModel,
    /// Every parameter, free and held.
    pub params: Vec<FitParam>,
    /// One per point.
    pub residuals: Vec<Residual>,
    /// RMS of the fitted points' residuals.
    pub rms: f64,
    /// Largest absolute residual of the fitted points.
    pub max_abs: f64,
    /// Levenberg-Marquardt iterations (over all refits).
    pub iterations: usize,
    /// Whether the last refit met its convergence test.
    pub converged: bool,
    /// Free parameters the points cannot tell apart (a near-null direction of the Jacobian).
    pub unidentifiable: Vec<String>,
}

impl Fit {
    /// A parameter's value.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.params
            .iter()
            .find(|p| p.param.name() == name)
            .map(|p| p.value)
    }
}

/// All parameters with their values, free ones first in the order asked.
struct Model<'a> {
    set: &'a PointSet,
    setup: &'a Setup,
    names: Vec<Param>,
    n_free: usize,
}

impl Model<'_> {
    fn get(&self, theta: &[f64], p: &Param) -> Option<f64> {
        self.names.iter().position(|n| n == p).map(|i| theta[i])
    }

    /// The equilibrium altitude above mean sea level (thrust = weight), searched from the lowest
    /// altitude of the model so that it is continuous through "cannot lift at the field";
    /// clamped to the model's range.
    fn equilibrium_msl_m(&self, theta: &[f64], point: &Point) -> Result<f64> {
        let mut airframe = self.setup.airframe;
        if let Some(k) = self.get(theta, &Param::SpeedPerVolt) {
            airframe.motor.speed_per_volt = k;
        }
        if let Some(m) = self.get(theta, &Param::MassKg) {
            airframe.mass_kg = m;
        }
        let conditions =
            Conditions::new(self.setup.qnh_pa, point.isa_dev_k).map_err(|e| Error::Option {
                option: "qnh",
                reason: e.to_string(),
            })?;
        let profile = self.setup.density.profile(conditions);
        let q = CeilingQuery {
            airframe: &airframe,
            mass_kg: airframe.mass_kg + point.payload_kg,
            control_voltage_v: point.voltage,
            field_elevation_m: MIN_ALTITUDE_M,
            density: &profile,
            service_margin: DEFAULT_SERVICE_MARGIN,
        };
        Ok(match q.solve() {
            Ceiling::CannotLift { .. } => MIN_ALTITUDE_M,
            Ceiling::Reached { absolute, .. } => match absolute {
                Limit::Msl(h) => h,
                Limit::AboveModelTop => MAX_ALTITUDE_M,
            },
        })
    }

    fn field_m(&self, theta: &[f64], point: &Point) -> f64 {
        point.field_m.unwrap_or_else(|| {
            self.get(theta, &Param::Field(point.location.clone()))
                .unwrap_or(0.0)
        })
    }

    /// The model's value for a point, in the measured column's terms, and whether the machine
    /// lifts at the field.
    fn predict(&self, theta: &[f64], point: &Point) -> Result<(f64, bool)> {
        let h = self.equilibrium_msl_m(theta, point)?;
        let field = self.field_m(theta, point);
        let value = match self.set.target {
            Target::MslM => h,
            Target::AglM => h - field,
            Target::Pct => 100.0 * (h - field) / self.get(theta, &Param::NormM).unwrap_or(1.0),
        };
        Ok((value, h > field))
    }

    fn residuals(&self, theta: &[f64], fitted: &[usize]) -> Result<DVector<f64>> {
        let mut r = DVector::zeros(fitted.len());
        for (k, &i) in fitted.iter().enumerate() {
            let p = &self.set.points[i];
            r[k] = p.measured.unwrap_or(0.0) - self.predict(theta, p)?.0;
        }
        Ok(r)
    }

    /// Jacobian of the *model* (minus the residuals') by central differences.
    fn jacobian(&self, theta: &[f64], fitted: &[usize]) -> Result<DMatrix<f64>> {
        let mut j = DMatrix::zeros(fitted.len(), self.n_free);
        for c in 0..self.n_free {
            let h = match self.names[c] {
                Param::Field(_) => 1e-2,
                _ => 1e-6 * theta[c].abs().max(1e-6),
            };
            let mut up = theta.to_vec();
            let mut down = theta.to_vec();
            up[c] += h;
            down[c] -= h;
            let (ru, rd) = (self.residuals(&up, fitted)?, self.residuals(&down, fitted)?);
            for k in 0..fitted.len() {
                j[(k, c)] = (rd[k] - ru[k]) / (2.0 * h);
            }
        }
        Ok(j)
    }

    /// Levenberg-Marquardt from `theta`; returns iterations and convergence.
    fn levenberg_marquardt(&self, theta: &mut [f64], fitted: &[usize]) -> Result<(usize, bool)> {
        let mut lambda = 1e-3;
        let mut r = self.residuals(theta, fitted)?;
        let mut cost = r.norm_squared();
        for iteration in 1..=200 {
            let j = self.jacobian(theta, fitted)?;
            let a = j.transpose() * &j;
            let g = j.transpose() * &r;
            loop {
                let mut damped = a.clone();
                for d in 0..self.n_free {
                    damped[(d, d)] += lambda * a[(d, d)].max(1e-12);
                }
                let Some(step) = damped.lu().solve(&g) else {
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        return Ok((iteration, false));
                    }
                    continue;
                };
                let mut trial = theta.to_vec();
                for (t, s) in trial.iter_mut().zip(step.iter()) {
                    *t += s;
                }
                if !self.plausible(&trial) {
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        return Ok((iteration, false));
                    }
                    continue;
                }
                let r_trial = self.residuals(&trial, fitted)?;
                let c_trial = r_trial.norm_squared();
                if c_trial <= cost {
                    let small = step
                        .iter()
                        .zip(theta.iter())
                        .all(|(s, t)| s.abs() <= 1e-10 * t.abs().max(1.0));
                    let flat = cost - c_trial <= 1e-14 * cost.max(1e-300);
                    theta.copy_from_slice(&trial);
                    r = r_trial;
                    cost = c_trial;
                    lambda = (lambda / 3.0).max(1e-12);
                    if small || flat {
                        return Ok((iteration, true));
                    }
                    break;
                }
                lambda *= 4.0;
                if lambda > 1e12 {
                    // No step lowers the cost: a minimum to the solver's resolution.
                    return Ok((iteration, true));
                }
            }
        }
        Ok((200, false))
    }

    /// Gains, masses and normalizations stay positive.
    fn plausible(&self, theta: &[f64]) -> bool {
        self.names[..self.n_free]
            .iter()
            .zip(theta)
            .all(|(n, v)| v.is_finite() && (matches!(n, Param::Field(_)) || *v > 0.0))
    }

    /// A coarse scan of the motor gain (with the normalization solved in closed form) so that
    /// the iteration starts where the machine lifts at most points.
    fn start(&self, theta: &mut [f64], fitted: &[usize]) -> Result<()> {
        let gain = self.names.iter().position(|n| *n == Param::SpeedPerVolt);
        let norm = self.names.iter().position(|n| *n == Param::NormM);
        let base = gain.map(|i| theta[i]);
        let mut best: Option<(f64, Vec<f64>)> = None;
        for k in -40..=40 {
            let mut t = theta.to_vec();
            if let (Some(i), Some(b)) = (gain, base) {
                t[i] = b * 1.2f64.powi(k);
            } else if k != 0 {
                continue;
            }
            if let Some(i) = norm {
                // value = 100 agl / norm: least squares in 1 / norm.
                t[i] = 1.0;
                let (mut num, mut den) = (0.0, 0.0);
                for &p in fitted {
                    let point = &self.set.points[p];
                    let agl_pct = self.predict(&t, point)?.0;
                    num += agl_pct * point.measured.unwrap_or(0.0);
                    den += agl_pct * agl_pct;
                }
                if num <= 0.0 {
                    continue;
                }
                t[i] = den / num;
            }
            let c = self.residuals(&t, fitted)?.norm_squared();
            if best.as_ref().is_none_or(|(b, _)| c < *b) {
                best = Some((c, t));
            }
        }
        if let Some((_, t)) = best {
            theta.copy_from_slice(&t);
        }
        Ok(())
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => 0.0,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Fits one density model to the points.
pub fn fit(set: &PointSet, setup: &Setup) -> Result<Fit> {
    // The default fit leaves out what is held (`--set norm_m=...` fixes the normalization).
    let free = setup.free.clone().unwrap_or_else(|| {
        default_free(set)
            .into_iter()
            .filter(|p| !setup.fixed.iter().any(|(f, _)| f == p))
            .collect()
    });
    let bad = |reason: String| Error::Option {
        option: "fit",
        reason,
    };
    for (i, p) in free.iter().enumerate() {
        if free[..i].contains(p) {
            return Err(bad(format!("{} is named twice", p.name())));
        }
        if *p == Param::SpeedPerVolt
            && setup.airframe.propulsion != aloft_shared::rotor::Propulsion::Paper
        {
            return Err(bad(
                "speed_per_volt is the paper's law, and this airframe has propulsion = \
                 \"brushless\": fit its motor with --thrust-stand, or name the parameters to \
                 fit here with --fit (mass_kg, norm_m, field:LOCATION)"
                    .into(),
            ));
        }
        if setup.fixed.iter().any(|(f, _)| f == p) {
            return Err(bad(format!("{} is both fitted and set", p.name())));
        }
        if *p == Param::NormM && set.target != Target::Pct {
            return Err(bad(format!(
                "norm_m needs altitude_pct, the file measures {}",
                set.target.column()
            )));
        }
        if let Param::Field(loc) = p {
            if !set.locations.contains(loc) {
                return Err(bad(format!(
                    "field:{loc}: no such location (the file has {})",
                    set.locations.join(", ")
                )));
            }
        }
    }
    let mut names = free.clone();
    let mut theta: Vec<f64> = free
        .iter()
        .map(|p| match p {
            Param::SpeedPerVolt => setup.airframe.motor.speed_per_volt,
            Param::MassKg => setup.airframe.mass_kg,
            Param::NormM => 1.0,
            Param::Field(_) => 0.0,
        })
        .collect();
    for (p, v) in &setup.fixed {
        names.push(p.clone());
        theta.push(*v);
    }
    if set.target == Target::Pct && !names.contains(&Param::NormM) {
        return Err(bad(
            "altitude_pct needs norm_m, fitted or set (--set norm_m=VALUE)".into(),
        ));
    }
    let model = Model {
        set,
        setup,
        names,
        n_free: free.len(),
    };
    let mut fitted: Vec<usize> = (0..set.points.len())
        .filter(|&i| set.points[i].measured.is_some())
        .collect();
    if fitted.len() <= model.n_free {
        return Err(bad(format!(
            "{} measured points cannot fit {} parameters",
            fitted.len(),
            model.n_free
        )));
    }
    model.start(&mut theta, &fitted)?;
    let mut rejected = Vec::new();
    let mut iterations = 0;
    let converged = loop {
        let (it, ok) = model.levenberg_marquardt(&mut theta, &fitted)?;
        iterations += it;
        if setup.reject_sigma <= 0.0 || fitted.len() <= model.n_free + 2 {
            break ok;
        }
        let r = model.residuals(&theta, &fitted)?;
        let sigma = 1.4826 * median(r.iter().map(|x| x.abs()).collect());
        let (worst, size) = r
            .iter()
            .enumerate()
            .map(|(k, x)| (k, x.abs()))
            .fold((0, 0.0), |b, c| if c.1 > b.1 { c } else { b });
        if sigma > 0.0 && size > setup.reject_sigma * sigma {
            rejected.push(fitted.remove(worst));
        } else {
            break ok;
        }
    };

    let r = model.residuals(&theta, &fitted)?;
    let j = model.jacobian(&theta, &fitted)?;
    let dof = fitted.len().saturating_sub(model.n_free).max(1);
    let s2 = r.norm_squared() / dof as f64;
    // Identifiability: the SVD of the column-scaled Jacobian.
    let scale: Vec<f64> = (0..model.n_free)
        .map(|c| j.column(c).norm().max(1e-300))
        .collect();
    let mut js = j.clone();
    for (c, s) in scale.iter().enumerate() {
        js.column_mut(c).scale_mut(1.0 / s);
    }
    let svd = js.clone().svd(false, true);
    let mut unidentifiable = Vec::new();
    if let Some(vt) = &svd.v_t {
        let top = svd.singular_values.max();
        for (k, sv) in svd.singular_values.iter().enumerate() {
            if *sv <= 1e-4 * top {
                for c in 0..model.n_free {
                    let name = model.names[c].name();
                    if vt[(k, c)].abs() > 0.1 && !unidentifiable.contains(&name) {
                        unidentifiable.push(name);
                    }
                }
            }
        }
    }
    let cov = if unidentifiable.is_empty() {
        (j.transpose() * &j).try_inverse().map(|inv| inv * s2)
    } else {
        None
    };
    let params = model
        .names
        .iter()
        .enumerate()
        .map(|(i, p)| FitParam {
            param: p.clone(),
            value: theta[i],
            std_error: (i < model.n_free)
                .then(|| cov.as_ref().map(|c| c[(i, i)].max(0.0).sqrt()))
                .flatten(),
            free: i < model.n_free,
        })
        .collect();
    let mut residuals = Vec::with_capacity(set.points.len());
    for (i, p) in set.points.iter().enumerate() {
        let (value, lifts) = model.predict(&theta, p)?;
        let model_value = lifts.then_some(value);
        let status = match p.measured {
            None if lifts => PointStatus::CannotLiftContradicts,
            None => PointStatus::CannotLiftAgrees,
            Some(_) if rejected.contains(&i) => PointStatus::Rejected,
            Some(_) => PointStatus::Fitted,
        };
        residuals.push(Residual {
            point: i,
            model: model_value,
            residual: p.measured.map(|m| m - value),
            status,
        });
    }
    let fitted_r: Vec<f64> = r.iter().copied().collect();
    Ok(Fit {
        density: setup.density,
        params,
        residuals,
        rms: (fitted_r.iter().map(|x| x * x).sum::<f64>() / fitted_r.len() as f64).sqrt(),
        max_abs: fitted_r.iter().fold(0.0, |m, x| m.max(x.abs())),
        iterations,
        converged,
        unidentifiable,
    })
}

/// The fits' summary: one row per density model.
pub fn summary_table(set: &PointSet, fits: &[Fit]) -> Table {
    let mut t = Table::new(&[
        "density",
        "points",
        "fitted",
        "rejected",
        "rms_residual",
        "max_abs_residual",
        "converged",
        "unidentifiable",
    ]);
    for f in fits {
        let count = |s: PointStatus| f.residuals.iter().filter(|r| r.status == s).count() as i64;
        t.push(vec![
            Cell::Text(f.density.name().into()),
            Cell::Int(set.points.len() as i64),
            Cell::Int(count(PointStatus::Fitted)),
            Cell::Int(count(PointStatus::Rejected)),
            Cell::Num(f.rms, 4),
            Cell::Num(f.max_abs, 4),
            Cell::Bool(f.converged),
            Cell::Text(f.unidentifiable.join(" ")),
        ]);
    }
    t
}

/// The parameters of every fit.
pub fn params_table(fits: &[Fit]) -> Table {
    let mut t = Table::new(&["density", "parameter", "value", "std_error", "free"]);
    for f in fits {
        for p in &f.params {
            t.push(vec![
                Cell::Text(f.density.name().into()),
                Cell::Text(p.param.name()),
                Cell::Num(p.value, 6),
                Cell::opt(p.std_error, 6),
                Cell::Bool(p.free),
            ]);
        }
    }
    t
}

/// Every point's residual under every fit.
pub fn residuals_table(set: &PointSet, fits: &[Fit]) -> Table {
    let mut t = Table::new(&[
        "density",
        "line",
        "table",
        "location",
        "voltage",
        "payload_kg",
        "measured",
        "model",
        "residual",
        "status",
    ]);
    for f in fits {
        for r in &f.residuals {
            let p = &set.points[r.point];
            t.push(vec![
                Cell::Text(f.density.name().into()),
                Cell::Int(p.line as i64),
                Cell::Text(p.table.clone()),
                Cell::Text(p.location.clone()),
                Cell::Num(p.voltage, 3),
                Cell::Num(p.payload_kg, 3),
                Cell::opt(p.measured, 4),
                Cell::opt(r.model, 4),
                Cell::opt(r.residual, 4),
                Cell::Text(r.status.name().into()),
            ]);
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::F450_3S;

    /// Points made by the model itself with known parameters: the fit finds them again.
    #[test]
    fn recovers_known_parameters_from_synthetic_points() {
        let mut truth = F450_3S;
        truth.motor.speed_per_volt *= 1.07;
        let (field2, norm) = (1_234.0, 9_000.0);
        let mut csv = String::from("location,voltage,payload_kg,altitude_pct\n");
        let mut set = PointSet {
            target: Target::Pct,
            points: Vec::new(),
            locations: vec!["a".into(), "b".into()],
        };
        for (loc, field) in [("a", 0.0), ("b", field2)] {
            for v in [9.0, 10.0, 11.0] {
                for m in [0.2, 0.5] {
                    set.points.push(Point {
                        line: 0,
                        table: String::new(),
                        location: loc.into(),
                        voltage: v,
                        payload_kg: m,
                        field_m: Some(field),
                        isa_dev_k: 0.0,
                        measured: None,
                    });
                }
            }
        }
        let truth_setup = Setup {
            airframe: truth,
            density: DensityModel::Isa,
            qnh_pa: 101_325.0,
            free: Some(vec![]),
            fixed: vec![(Param::NormM, norm)],
            reject_sigma: 0.0,
        };
        let model = Model {
            set: &set,
            setup: &truth_setup,
            names: vec![Param::NormM],
            n_free: 0,
        };
        for p in &set.points {
            let (v, _) = model.predict(&[norm], p).unwrap();
            csv.push_str(&format!(
                "{},{},{},{v:.6}\n",
                p.location, p.voltage, p.payload_kg
            ));
        }
        // One bad point, which the fit must reject.
        csv.push_str("a,10.5,0.3,95\n");
        let parsed = parse_points(&csv, "synthetic.csv").unwrap();
        let setup = Setup {
            airframe: F450_3S,
            density: DensityModel::Isa,
            qnh_pa: 101_325.0,
            free: None,
            fixed: vec![(Param::Field("a".into()), 0.0)],
            reject_sigma: 4.0,
        };
        let f = fit(&parsed, &setup).unwrap();
        assert!(f.converged && f.unidentifiable.is_empty());
        let k = f.value("speed_per_volt").unwrap();
        assert!((k / truth.motor.speed_per_volt - 1.0).abs() < 1e-6, "{k}");
        assert!((f.value("norm_m").unwrap() - norm).abs() < 1e-2);
        assert!((f.value("field:b").unwrap() - field2).abs() < 1e-2);
        assert!(f.rms < 1e-5, "{}", f.rms);
        assert_eq!(f.residuals.last().unwrap().status, PointStatus::Rejected);
        assert!(f
            .params
            .iter()
            .filter(|p| p.free)
            .all(|p| p.std_error.is_some()));
    }

    #[test]
    fn trading_parameters_are_named_unidentifiable() {
        // With only percentages at one location whose field is free, the field offset and the
        // normalization trade against the gain: three unknowns, two independent effects.
        let csv = "voltage,payload_kg,altitude_pct\n9,0.2,30\n10,0.2,50\n11,0.2,62\n9,0.5,20\n10,0.5,38\n11,0.5,52\n";
        let set = parse_points(csv, "x.csv").unwrap();
        let setup = Setup {
            airframe: F450_3S,
            density: DensityModel::Linear,
            qnh_pa: 101_325.0,
            free: Some(vec![
                Param::SpeedPerVolt,
                Param::NormM,
                Param::Field("1".into()),
            ]),
            fixed: vec![],
            reject_sigma: 0.0,
        };
        let f = fit(&set, &setup).unwrap();
        assert!(!f.unidentifiable.is_empty(), "{f:?}");
        assert!(f.params.iter().all(|p| p.std_error.is_none()));
    }

    #[test]
    fn bad_files_name_the_line_and_the_column() {
        let e = parse_points("voltage,payload_kg\n1,2\n", "p.csv").unwrap_err();
        assert!(e.to_string().contains("p.csv:1: header"), "{e}");
        let e = parse_points("voltage,payload_kg,altitude_pct\n1,x,3\n", "p.csv").unwrap_err();
        assert!(e.to_string().contains("p.csv:2: payload_kg: 'x'"), "{e}");
        let e = parse_points("voltage,payload_kg,altitude_pct\n1,500,3\n", "p.csv").unwrap_err();
        assert!(
            e.to_string().contains("outside the allowed range 0 to 100"),
            "{e}"
        );
        let e = parse_points("voltage,payload_kg,altitude_pct\n1,1,\n", "p.csv").unwrap_err();
        assert!(e.to_string().contains("no measured values"), "{e}");
        let e = Param::parse("gain").unwrap_err();
        assert!(e.to_string().contains("speed_per_volt"), "{e}");
    }
}
