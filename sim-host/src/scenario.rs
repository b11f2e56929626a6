//! Host-in-the-loop scenarios: a TOML file describes the machine, the day, a flight, what
//! happens during it and what the flight must achieve; [`run`] flies it over any link and judges
//! every criterion with the figure it measured.
//!
//! ```toml
//! name = "link lost for a second in the hover"
//! airframe = "f450-3s"          # preset or file (relative to the scenario file)
//! events = ["link-loss@8..9"]   # the grammar of `fly --event`
//! commands = ["set-altitude@12:20", "param@14:climb_p=3.5"]  # sent at those times
//!
//! [world]                       # all optional
//! payload_kg = 0.2
//! field_elevation_m = 1500.0
//! isa_dev_k = 10.0
//! qnh_pa = 101325.0
//! battery_v = 11.1
//! wind_m_s = [3.0, 0.0, 0.0]
//! gusts_m_s = 15.4              # Dryden gusts: wind at 20 ft, m/s (default: none)
//! noise = "typical"             # or "none"
//! sensor_errors = "typical"     # bias, lag, quantization; or "none" (default)
//! seed = 1
//! rate_hz = 1000.0              # control rate: one sensor frame per step
//! battery_capacity_ah = 2.2     # optional: a LiPo the motors drain (then no battery_v)
//! battery_charge = 0.8          # its charge at the start (default 1)
//! battery_resistance_ohm = 0.02 # its internal resistance (default 0.02)
//!
//! [flight]
//! target_alt_m = 10.0
//! hold_s = 10.0
//! told_payload_kg = 0.1         # optional: what the firmware is told
//! landing_timeout_s = 120.0     # optional: the longest landing
//! board_clock = true            # optional: the firmware on its own clock (acts in a silence)
//!
//! # Every field is checked by `crate::spec` (the ranges of `sim-host fly --help`); a wrong one
//! # is named `file:line: path: value: reason`.
//!
//! [params]                      # optional: firmware parameters by name
//! climb_p = 4.0
//!
//! [expect]                      # every criterion optional
//! landed = true
//! max_touchdown_m_s = 0.5
//! failsafes = ["link_lost"]
//! bands = [{ from_s = 5.5, to_s = 8.0, min_agl_m = 9.8, max_agl_m = 10.2 }]
//! invariants = true             # the safety monitor's invariants I1-I8 (docs/safety.md)
//! ```
//!
//! Instead of `airframe`, a `[vehicle]` table may give the airframe itself, with the fields of
//! an airframe file (`sim-host verify` saves its randomized airframes so).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aloft_shared::atmosphere::DensityModel;
use aloft_shared::ceiling::CeilingQuery;
use aloft_shared::protocol::Status;
use serde::Deserialize;

use crate::airframes;
use crate::error::{Error, Result};
use crate::events::Timeline;
use crate::fly::{fly_observed, fly_watched, FlightPlan, FlightReport, Watch};
use crate::link::Link;
use crate::monitor::{Invariant, Monitor};
use crate::sim::{Sim, SimConfig};
use crate::spec::{self, FlightSpec, WorldSpec};
use aloft_shared::dynamics::StepReport;
use aloft_shared::protocol::{ActuatorFrame, Command, Outcome, SensorFrame};

/// The flight of a scenario (its `[flight]` table).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flight {
    /// Target above the field, m.
    pub target_alt_m: f64,
    /// From the take-off command to the land command, s.
    pub hold_s: f64,
    /// Payload the firmware is told, kg (default: the true one).
    pub told_payload_kg: Option<f64>,
    /// Longest landing, s.
    #[serde(default = "landing_timeout")]
    pub landing_timeout_s: f64,
    /// The firmware on its own clock at `rate_hz` rather than in lockstep.
    #[serde(default)]
    pub board_clock: bool,
}

fn landing_timeout() -> f64 {
    120.0
}

/// An altitude band the machine must stay in for a time.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Band {
    /// Start, s from the start of the run.
    pub from_s: f64,
    /// End, s.
    pub to_s: f64,
    /// Lowest allowed true altitude above the field, m.
    pub min_agl_m: f64,
    /// Highest allowed, m.
    pub max_agl_m: f64,
}

/// Pass criteria; each one given is judged.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// Largest overshoot over the target, m.
    pub max_overshoot_m: Option<f64>,
    /// Longest time from take-off to staying within 0.1 m of the target, s.
    pub max_settling_s: Option<f64>,
    /// Largest RMS altitude error while holding, m.
    pub max_rms_hold_m: Option<f64>,
    /// Fastest touchdown, m/s.
    pub max_touchdown_m_s: Option<f64>,
    /// Whether it must end on the ground, disarmed.
    pub landed: Option<bool>,
    /// Latest landing, s from the start.
    pub landed_by_s: Option<f64>,
    /// Most frames lost or refused on the link.
    pub max_frames_rejected: Option<u64>,
    /// The true altitude never above the firmware's own ceiling estimate.
    pub never_above_ceiling: Option<bool>,
    /// Exactly these failsafes (`link_lost`, `baro_fault`, `battery_critical`).
    pub failsafes: Option<Vec<String>>,
    /// Altitude bands by time.
    #[serde(default)]
    pub bands: Vec<Band>,
    /// Highest true altitude above the field, m.
    pub max_altitude_agl_m: Option<f64>,
    /// The firmware must refuse to arm with this reason (`CannotLift`, `BatteryLow`, ...).
    pub arm_refused: Option<String>,
    /// The ceiling guard must (or must not) clamp the setpoint.
    pub setpoint_clamped: Option<bool>,
    /// The firmware's final ceiling estimate within this many percent of the true ceiling.
    pub ceiling_within_pct: Option<f64>,
    /// Every safety invariant of `docs/safety.md` holds (the monitor of `sim-host verify`).
    pub invariants: Option<bool>,
}

/// A scenario file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name (default: the file's stem).
    pub name: Option<String>,
    /// What it is about.
    pub description: Option<String>,
    /// Airframe preset or file.
    #[serde(default = "default_airframe")]
    pub airframe: String,
    /// The airframe itself (instead of `airframe`).
    pub vehicle: Option<aloft_shared::airframe::Airframe>,
    /// The world.
    #[serde(default)]
    pub world: WorldSpec,
    /// The flight.
    pub flight: Flight,
    /// Events, in the grammar of `fly --event`.
    #[serde(default)]
    pub events: Vec<String>,
    /// Commands sent at given times (`crate::commands::FORMS`).
    #[serde(default)]
    pub commands: Vec<String>,
    /// Firmware parameters by name.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// Pass criteria.
    #[serde(default)]
    pub expect: Expect,
}

fn default_airframe() -> String {
    "f450-3s".into()
}

/// A scenario ready to fly.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Its name.
    pub name: String,
    /// Its file.
    pub path: PathBuf,
    /// The world's configuration.
    pub config: SimConfig,
    /// The timeline.
    pub timeline: Timeline,
    /// The flight plan.
    pub plan: FlightPlan,
    /// Pass criteria.
    pub expect: Expect,
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::error::read_text(path, 1024 * 1024, "a scenario file")?;
        Self::parse(&text, path)
    }

    /// Parses and checks a scenario text; `path` names it in errors and anchors relative
    /// airframe files.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let file = path.display().to_string();
        let file_ = file.clone();
        let fail = move |path: &str, reason: String| Error::Scenario {
            file: file_.clone(),
            line: spec::line_of_path(text, path),
            field: path.to_string(),
            reason,
        };
        let raw: ScenarioFile = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |s| {
                text[..s.start.min(text.len())].matches('\n').count() + 1
            });
            Error::Scenario {
                file: file.clone(),
                line,
                field: "(syntax)".into(),
                reason: e.message().to_string(),
            }
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let frame_spec = if airframes::is_preset(&raw.airframe) {
            raw.airframe.clone()
        } else {
            base.join(&raw.airframe).display().to_string()
        };
        let a =
            match raw.vehicle {
                Some(_) if spec::line_of_path(text, "airframe") > 0 => return Err(fail(
                    "airframe",
                    "give either `airframe` (a preset or file) or a `[vehicle]` table, not both"
                        .into(),
                )),
                Some(v) => {
                    v.validate()
                        .map_err(|e| fail(&format!("vehicle.{}", e.field.name()), e.to_string()))?;
                    v
                }
                None if frame_spec.trim().is_empty() => {
                    return Err(fail(
                        "airframe",
                        "is empty: name a preset or an airframe file".into(),
                    ))
                }
                None => {
                    airframes::resolve(&frame_spec)
                        .map_err(|e| match e {
                            // The reason alone: the file's field is named, not `--airframe`.
                            Error::Option { reason, .. } => fail("airframe", reason),
                            other => fail("airframe", other.to_string()),
                        })?
                        .airframe
                }
            };
        // Every field checked once, by the spec; a wrong one is named by its line.
        let at = |e: spec::Invalid| Error::Scenario {
            file: file.clone(),
            line: spec::line_of_path(text, &e.path),
            field: e.path.clone(),
            reason: format!("{}: {}", e.value, e.reason),
        };
        let config = raw.world.sim_config(a).map_err(at)?;
        Sim::new(config).map_err(|e| match e {
            Error::Invalid(i) => at(i),
            other => fail("world", other.to_string()),
        })?;
        let f = &raw.flight;
        let flight = FlightSpec {
            target_alt_m: f.target_alt_m,
            hold_s: f.hold_s,
            told_payload_kg: f.told_payload_kg,
            landing_timeout_s: f.landing_timeout_s,
            params: raw.params.iter().map(|(k, v)| (k.clone(), *v)).collect(),
            events: raw.events.clone(),
            commands: raw.commands.clone(),
            board_clock: f.board_clock,
        };
        let (plan, events) = flight.plan(raw.world.rate_hz).map_err(at)?;
        crate::events::check_drops(&events, raw.world.payload_kg)
            .map_err(|reason| fail("events", format!("{reason} (world.payload_kg)")))?;
        if let Some(list) = &raw.expect.failsafes {
            for (i, f) in list.iter().enumerate() {
                if !FAILSAFES.contains(&f.as_str()) {
                    return Err(fail(
                        &format!("expect.failsafes[{i}]"),
                        format!("'{f}' is not a failsafe ({})", FAILSAFES.join(", ")),
                    ));
                }
            }
        }
        for (i, b) in raw.expect.bands.iter().enumerate() {
            if !(b.to_s > b.from_s && b.max_agl_m >= b.min_agl_m) {
                return Err(fail(
                    &format!("expect.bands[{i}]"),
                    format!(
                        "from_s = {}, to_s = {}, min_agl_m = {}, max_agl_m = {}: needs from_s < to_s and min_agl_m <= max_agl_m",
                        b.from_s, b.to_s, b.min_agl_m, b.max_agl_m
                    ),
                ));
            }
        }
        check_expect(&raw.expect).map_err(|(path, reason)| fail(&path, reason))?;
        let name = raw.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| file.clone())
        });
        Ok(Self {
            name,
            path: path.to_path_buf(),
            config,
            timeline: Timeline::new(events),
            plan,
            expect: raw.expect,
        })
    }

    /// The true absolute ceiling of the machine at full command, m above mean sea level.
    fn true_ceiling_msl_m(&self) -> Option<f64> {
        let c = &self.config;
        let density = DensityModel::Isa.profile(c.conditions);
        let mass = c.airframe.total_mass_kg(c.payload_kg).ok()?;
        CeilingQuery {
            airframe: &c.airframe,
            mass_kg: mass,
            control_voltage_v: c.battery_v.min(c.airframe.motor.max_voltage_v),
            field_elevation_m: c.field_elevation_m,
            density: &density,
            service_margin: aloft_shared::ceiling::DEFAULT_SERVICE_MARGIN,
        }
        .solve()
        .absolute()
        .and_then(|l| l.msl_m())
    }
}

/// The reasons `expect.arm_refused` may name.
pub const ARM_REFUSALS: [&str; 5] = [
    "CannotLift",
    "OutOfRange",
    "SensorsNotReady",
    "BatteryLow",
    "BatteryHigh",
];

/// Criteria that no flight could meet are refused when the file is read, not judged FAIL after
/// the flight: a negative limit, an unknown refusal, no criterion at all.
fn check_expect(e: &Expect) -> std::result::Result<(), (String, String)> {
    let limits = [
        ("expect.max_overshoot_m", e.max_overshoot_m),
        ("expect.max_settling_s", e.max_settling_s),
        ("expect.max_rms_hold_m", e.max_rms_hold_m),
        ("expect.max_touchdown_m_s", e.max_touchdown_m_s),
        ("expect.landed_by_s", e.landed_by_s),
        ("expect.max_altitude_agl_m", e.max_altitude_agl_m),
        ("expect.ceiling_within_pct", e.ceiling_within_pct),
    ];
    for (path, v) in limits {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err((
                path.into(),
                format!("{v}: a limit no flight can meet; give a finite number >= 0"),
            ));
        }
    }
    if e.arm_refused.is_some() {
        // A flight refused at arming never flies: its flight criteria would be dropped.
        let flight = [
            ("expect.landed", e.landed.is_some()),
            ("expect.max_touchdown_m_s", e.max_touchdown_m_s.is_some()),
            ("expect.max_overshoot_m", e.max_overshoot_m.is_some()),
            ("expect.max_settling_s", e.max_settling_s.is_some()),
            ("expect.max_rms_hold_m", e.max_rms_hold_m.is_some()),
            ("expect.landed_by_s", e.landed_by_s.is_some()),
            ("expect.bands", !e.bands.is_empty()),
            ("expect.max_altitude_agl_m", e.max_altitude_agl_m.is_some()),
            ("expect.failsafes", e.failsafes.is_some()),
        ];
        if let Some((path, _)) = flight.iter().find(|(_, given)| *given) {
            return Err((
                (*path).into(),
                "judges a flight, but expect.arm_refused says there is none".into(),
            ));
        }
    }
    if let Some(r) = e
        .arm_refused
        .as_deref()
        .filter(|r| !ARM_REFUSALS.contains(r))
    {
        return Err((
            "expect.arm_refused".into(),
            format!(
                "'{r}' is not a reason arming is refused for ({})",
                ARM_REFUSALS.join(", ")
            ),
        ));
    }
    let any = limits.iter().any(|(_, v)| v.is_some())
        || e.landed.is_some()
        || e.max_frames_rejected.is_some()
        || e.never_above_ceiling.is_some()
        || e.failsafes.is_some()
        || !e.bands.is_empty()
        || e.arm_refused.is_some()
        || e.setpoint_clamped.is_some()
        || e.invariants.is_some();
    if !any {
        return Err((
            "expect".into(),
            "no criterion: a scenario that judges nothing always passes; give at least one \
             (e.g. `invariants = true`)"
                .into(),
        ));
    }
    Ok(())
}

/// The failsafe names of [`FlightReport::failsafes`].
pub const FAILSAFES: [&str; 5] = [
    "link_lost",
    "baro_fault",
    "battery_critical",
    "attitude_lost",
    "imu_lost",
];

/// One judged criterion.
#[derive(Clone, Debug, PartialEq)]
pub struct Criterion {
    /// What is judged.
    pub name: String,
    /// The requirement, as text.
    pub limit: String,
    /// What was measured, as text.
    pub measured: String,
    /// Whether it passed.
    pub pass: bool,
}

/// A scenario's verdict.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// The scenario's name.
    pub name: String,
    /// Its file.
    pub path: PathBuf,
    /// Each criterion.
    pub criteria: Vec<Criterion>,
    /// An error that stopped the flight (a link failure, a refused parameter).
    pub error: Option<String>,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
    /// The safety monitor's findings (with `expect.invariants`): the first few of each.
    pub violations: Vec<crate::monitor::Violation>,
    /// Violations per invariant, `I1` first.
    pub violation_counts: [usize; 8],
    /// The flight's frame digest, when it flew.
    pub digest: Option<String>,
    /// The monitor stopped judging I3 part-way: a fault took the machine below its service
    /// margin, or it touched down during a link silence it could not see.
    pub uncontrollable: bool,
}

impl Verdict {
    /// A verdict of a flight not (yet) flown: no criteria, no error.
    pub fn new(name: impl Into<String>, path: impl Into<PathBuf>) -> Self {
        Self {
            name: name.into(),
            path: path.into(),
            criteria: Vec::new(),
            error: None,
            wall_time_s: 0.0,
            violations: Vec::new(),
            violation_counts: [0; 8],
            digest: None,
            uncontrollable: false,
        }
    }

    /// Whether every criterion passed and nothing went wrong.
    pub fn pass(&self) -> bool {
        self.error.is_none() && self.criteria.iter().all(|c| c.pass)
    }
}

fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    x.map_or("none".into(), |v| format!("{v:.3} {unit}"))
}

fn at_most(name: &str, limit: f64, got: Option<f64>, unit: &str) -> Criterion {
    Criterion {
        name: name.into(),
        limit: format!("<= {limit} {unit}"),
        measured: fmt_opt(got, unit),
        pass: got.is_some_and(|g| g <= limit),
    }
}

/// Flies a scenario over a link and judges it.
pub fn run(scenario: &Scenario, link: &mut dyn Link) -> Verdict {
    run_logged(scenario, link, None)
}

/// [`run`], writing the flight's per-step CSV log (the columns of `fly --log`) to `log`.
pub fn run_logged(
    scenario: &Scenario,
    link: &mut dyn Link,
    mut log: Option<&mut dyn std::io::Write>,
) -> Verdict {
    let start = std::time::Instant::now();
    let mut verdict = Verdict::new(scenario.name.clone(), scenario.path.clone());
    let mut sim = match Sim::new(scenario.config) {
        Ok(s) => s,
        Err(e) => {
            verdict.error = Some(e.to_string());
            return verdict;
        }
    };
    sim.set_timeline(scenario.timeline.clone());
    let field = scenario.config.field_elevation_m;
    let bands = &scenario.expect.bands;
    let mut band_worst: Vec<Option<(f64, f64)>> = vec![None; bands.len()];
    let mut last_ceiling = None;
    let mut monitor = Monitor::new(&scenario.config, &scenario.plan, scenario.timeline.events());
    let mut observe = |sim: &Sim, act: Option<&ActuatorFrame>| {
        let t = sim.time_s();
        let agl = sim.altitude_agl_m();
        for (b, worst) in bands.iter().zip(band_worst.iter_mut()) {
            if t >= b.from_s && t < b.to_s {
                let (lo, hi) = worst.get_or_insert((agl, agl));
                *lo = lo.min(agl);
                *hi = hi.max(agl);
            }
        }
        if let Some(a) = act {
            if a.status.has(Status::CEILING_VALID) {
                last_ceiling = Some(f64::from(a.ceiling_msl_m));
            }
        }
    };
    let e = &scenario.expect;
    let watch_invariants = e.invariants == Some(true);
    let outcome = if watch_invariants {
        let mut watch = Both(&mut monitor, &mut observe);
        fly_watched(&mut sim, link, &scenario.plan, log.take(), &mut watch)
    } else {
        fly_observed(&mut sim, link, &scenario.plan, log.take(), &mut observe)
    };
    if watch_invariants {
        if let Err(Error::Link(m)) = &outcome {
            if m.contains("expected the reply") {
                monitor.report(Invariant::I4, sim.time_s(), m.clone());
            }
        }
        monitor.finish(&sim);
        judge_invariants(&monitor, &mut verdict.criteria);
        verdict.violations = monitor.violations();
        verdict.violation_counts = monitor.counts();
        verdict.uncontrollable = monitor.uncontrollable();
    }
    if let Ok(r) = &outcome {
        verdict.digest = Some(r.frame_digest.clone());
    }
    let report: FlightReport = match outcome {
        Ok(r) => r,
        Err(Error::Refused {
            command: "arm",
            reason,
            ..
        }) if e.arm_refused.is_none() && watch_invariants => {
            // Refusing to arm is always safe: the invariants judged what came before.
            verdict.criteria.push(Criterion {
                name: "arm".into(),
                limit: "accepted, or refused with a reason".into(),
                measured: format!("refused: {reason:?}"),
                pass: true,
            });
            verdict.wall_time_s = start.elapsed().as_secs_f64();
            return verdict;
        }
        Err(Error::Refused {
            command: "arm",
            reason,
            ..
        }) => {
            let got = format!("{reason:?}");
            verdict.criteria.push(Criterion {
                name: "arm_refused".into(),
                limit: e
                    .arm_refused
                    .clone()
                    .unwrap_or_else(|| "arming accepted".into()),
                measured: got.clone(),
                pass: e.arm_refused.as_deref() == Some(got.as_str()),
            });
            verdict.wall_time_s = start.elapsed().as_secs_f64();
            return verdict;
        }
        Err(err) => {
            verdict.error = Some(err.to_string());
            verdict.wall_time_s = start.elapsed().as_secs_f64();
            return verdict;
        }
    };
    let c = &mut verdict.criteria;
    if let Some(want) = &e.arm_refused {
        c.push(Criterion {
            name: "arm_refused".into(),
            limit: want.clone(),
            measured: "arming accepted".into(),
            pass: false,
        });
    }
    if let Some(l) = e.max_overshoot_m {
        c.push(at_most("overshoot", l, Some(report.overshoot_m), "m"));
    }
    if let Some(l) = e.max_settling_s {
        c.push(at_most("settling", l, report.settling_time_s, "s"));
    }
    if let Some(l) = e.max_rms_hold_m {
        c.push(at_most("rms_hold", l, report.rms_hold_error_m, "m"));
    }
    if let Some(l) = e.max_touchdown_m_s {
        c.push(at_most("touchdown", l, report.touchdown_speed_m_s, "m/s"));
    }
    if let Some(want) = e.landed {
        c.push(Criterion {
            name: "landed".into(),
            limit: want.to_string(),
            measured: format!("{} ({})", report.landed, report.final_mode),
            pass: report.landed == want,
        });
    }
    if let Some(l) = e.landed_by_s {
        c.push(at_most("landed_by", l, report.landed_at_s, "s"));
    }
    if !report.commands.is_empty() {
        // What the timed commands came to: shown, not judged (a refusal is often the point).
        c.push(Criterion {
            name: "commands".into(),
            limit: "each answered".into(),
            measured: report.commands.join("; "),
            pass: true,
        });
    }
    let max_rejected = e.max_frames_rejected.unwrap_or(0);
    c.push(Criterion {
        name: "frames_rejected".into(),
        limit: format!("<= {max_rejected}"),
        measured: format!(
            "{} of {} sent, {} received, {} resent, {} late",
            report.frames_rejected,
            report.frames_sent,
            report.frames_received,
            report.frames_lost,
            report.frames_late
        ),
        pass: report.frames_rejected <= max_rejected,
    });
    if e.never_above_ceiling == Some(true) {
        c.push(Criterion {
            name: "never_above_ceiling".into(),
            limit: "ceiling estimate - altitude >= 0 m".into(),
            measured: fmt_opt(report.min_ceiling_margin_m, "m"),
            pass: report.min_ceiling_margin_m.is_some_and(|m| m >= 0.0),
        });
    }
    if let Some(want) = &e.failsafes {
        let mut want = want.clone();
        want.sort();
        let mut got: Vec<String> = report.failsafes.iter().map(|s| s.to_string()).collect();
        got.sort();
        c.push(Criterion {
            name: "failsafes".into(),
            limit: format!("[{}]", want.join(", ")),
            measured: format!("[{}]", got.join(", ")),
            pass: got == want,
        });
    }
    for (i, (b, worst)) in bands.iter().zip(&band_worst).enumerate() {
        c.push(Criterion {
            name: format!("band[{i}] {}..{} s", b.from_s, b.to_s),
            limit: format!("{} to {} m AGL", b.min_agl_m, b.max_agl_m),
            measured: worst.map_or("not flown".into(), |(lo, hi)| {
                format!("{lo:.3} to {hi:.3} m")
            }),
            pass: worst.is_some_and(|(lo, hi)| lo >= b.min_agl_m && hi <= b.max_agl_m),
        });
    }
    if let Some(l) = e.max_altitude_agl_m {
        c.push(at_most(
            "max_altitude_agl",
            l,
            Some(report.max_altitude_m - field),
            "m",
        ));
    }
    if let Some(want) = e.setpoint_clamped {
        let got = report.status_seen & Status::SETPOINT_CLAMPED != 0;
        c.push(Criterion {
            name: "setpoint_clamped".into(),
            limit: want.to_string(),
            measured: got.to_string(),
            pass: got == want,
        });
    }
    if let Some(pct) = e.ceiling_within_pct {
        let truth = scenario.true_ceiling_msl_m();
        let err = match (last_ceiling, truth) {
            (Some(est), Some(t)) => Some(100.0 * (est - t).abs() / t),
            _ => None,
        };
        c.push(Criterion {
            name: "ceiling_estimate".into(),
            limit: format!("within {pct} % of {}", fmt_opt(truth, "m")),
            measured: match (last_ceiling, err) {
                (Some(est), Some(err)) => format!("{est:.1} m ({err:.2} %)"),
                _ => "none".into(),
            },
            pass: err.is_some_and(|e| e <= pct),
        });
    }
    verdict.wall_time_s = start.elapsed().as_secs_f64();
    verdict
}

/// One criterion per invariant: no violation, or the first ones with their figures.
fn judge_invariants(monitor: &Monitor, criteria: &mut Vec<Criterion>) {
    let found = monitor.violations();
    let counts = monitor.counts();
    for inv in Invariant::ALL {
        let mine: Vec<String> = found
            .iter()
            .filter(|v| v.invariant == inv)
            .map(|v| v.to_string())
            .collect();
        let n = counts[inv as usize];
        criteria.push(Criterion {
            name: format!("{} {}", inv.id(), inv.title()),
            limit: "no violation".into(),
            measured: if n == 0 {
                "none".into()
            } else {
                format!("{n}: {}", mine.join("; "))
            },
            pass: n == 0,
        });
    }
}

/// Two watchers in one.
/// The monitor and an observer, both shown every step.
pub struct Both<'a, F: FnMut(&Sim, Option<&ActuatorFrame>)>(pub &'a mut Monitor, pub &'a mut F);

impl<F: FnMut(&Sim, Option<&ActuatorFrame>)> Watch for Both<'_, F> {
    fn command(&mut self, sim: &Sim, command: &Command, outcome: Outcome) {
        self.0.command(sim, command, outcome);
    }
    fn step(
        &mut self,
        sim: &Sim,
        sent: &SensorFrame,
        answer: Option<&ActuatorFrame>,
        report: &StepReport,
    ) {
        self.0.step(sim, sent, answer, report);
        (self.1)(sim, answer);
    }
    fn resend(&mut self, sim: &Sim, first: &ActuatorFrame, again: &ActuatorFrame) {
        self.0.resend(sim, first, again);
    }
}

fn xml(s: &str) -> String {
    // XML 1.0 has no place for control characters but tab and line ends, even escaped.
    let clean: String = s
        .chars()
        .map(|c| {
            if c.is_control() && !matches!(c, '\t' | '\n' | '\r') {
                '\u{fffd}'
            } else {
                c
            }
        })
        .collect();
    quick_xml::escape::escape(&clean).into_owned()
}

/// The verdicts as a JUnit XML report (one test case per scenario, a failure naming each
/// failed criterion with its limit and measured figure).
pub fn junit(suite: &str, verdicts: &[Verdict]) -> String {
    let failures = verdicts.iter().filter(|v| !v.pass()).count();
    let time: f64 = verdicts.iter().map(|v| v.wall_time_s).sum();
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str(&format!(
        "<testsuites name=\"{}\" tests=\"{}\" failures=\"{failures}\" time=\"{time:.3}\">\n",
        xml(suite),
        verdicts.len()
    ));
    out.push_str(&format!(
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"0\" time=\"{time:.3}\">\n",
        xml(suite),
        verdicts.len()
    ));
    for v in verdicts {
        out.push_str(&format!(
            "    <testcase classname=\"{}\" name=\"{}\" file=\"{}\" time=\"{:.3}\"",
            xml(suite),
            xml(&v.name),
            xml(&v.path.display().to_string()),
            v.wall_time_s
        ));
        if v.pass() {
            out.push_str("/>\n");
            continue;
        }
        out.push_str(">\n");
        let mut text = String::new();
        if let Some(e) = &v.error {
            text.push_str(&format!("error: {e}\n"));
        }
        for c in v.criteria.iter().filter(|c| !c.pass) {
            text.push_str(&format!(
                "{}: wanted {}, measured {}\n",
                c.name, c.limit, c.measured
            ));
        }
        let first = text.lines().next().unwrap_or("failed").to_string();
        out.push_str(&format!(
            "      <failure message=\"{}\" type=\"scenario\">{}</failure>\n",
            xml(&first),
            xml(&text)
        ));
        out.push_str("    </testcase>\n");
    }
    out.push_str("  </testsuite>\n</testsuites>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::InProcess;

    const GOOD: &str = r#"
name = "short hop"
events = ["link-loss@4..4.8"]

[world]
payload_kg = 0.1

[flight]
target_alt_m = 3.0
hold_s = 4.0

[expect]
landed = true
max_touchdown_m_s = 0.6
failsafes = ["link_lost"]
bands = [{ from_s = 3.5, to_s = 4.0, min_agl_m = 2.7, max_agl_m = 3.3 }]
never_above_ceiling = true
"#;

    #[test]
    fn a_scenario_flies_and_every_criterion_is_judged() {
        let s = Scenario::parse(GOOD, Path::new("good.toml")).unwrap();
        let v = run(&s, &mut InProcess::new());
        assert!(v.pass(), "{v:#?}");
        let names: Vec<&str> = v.criteria.iter().map(|c| c.name.as_str()).collect();
        assert!(
            names.contains(&"failsafes") && names.contains(&"touchdown"),
            "{names:?}"
        );
        assert!(names.iter().any(|n| n.starts_with("band[0]")));
        let report = junit("aloft", &[v]);
        assert!(report.contains("tests=\"1\" failures=\"0\""), "{report}");
    }

    #[test]
    fn a_failed_criterion_says_what_was_wanted_and_measured() {
        let text = GOOD.replace("failsafes = [\"link_lost\"]", "failsafes = []");
        let s = Scenario::parse(&text, Path::new("bad.toml")).unwrap();
        let v = run(&s, &mut InProcess::new());
        assert!(!v.pass());
        let report = junit("aloft", &[v]);
        assert!(
            report.contains("failsafes: wanted [], measured [link_lost]"),
            "{report}"
        );
    }

    /// A link that goes silent after some frames, as a board that hangs does.
    struct Silent {
        inner: InProcess,
        left: u32,
    }

    impl Link for Silent {
        fn exchange(
            &mut self,
            m: &aloft_shared::protocol::HostMessage,
        ) -> Result<aloft_shared::protocol::FirmwareMessage> {
            if self.left == 0 {
                return Err(Error::Link("the board did not answer within 5 s".into()));
            }
            self.left -= 1;
            self.inner.exchange(m)
        }
        fn stats(&self) -> crate::link::LinkStats {
            self.inner.stats()
        }
    }

    #[test]
    fn a_link_that_goes_silent_fails_the_scenario_with_the_reason() {
        let s = Scenario::parse(GOOD, Path::new("good.toml")).unwrap();
        let mut link = Silent {
            inner: InProcess::new(),
            left: 3_000,
        };
        let v = run(&s, &mut link);
        assert!(!v.pass());
        assert!(
            v.error
                .as_deref()
                .is_some_and(|e| e.contains("did not answer")),
            "{v:?}"
        );
        assert!(junit("aloft", &[v]).contains("error: link: the board did not answer"));
    }

    #[test]
    fn bad_files_name_the_file_line_and_field() {
        let cases = [
            (
                GOOD.replace("payload_kg = 0.1", "payload_kg = -3"),
                6,
                "world.payload_kg",
                "outside",
            ),
            (
                GOOD.replace("hold_s = 4.0", "hold_s = \"long\""),
                0,
                "(syntax)",
                "invalid type",
            ),
            (
                GOOD.replace("[expect]", "[expect]\nwobble = 1"),
                0,
                "(syntax)",
                "unknown field",
            ),
            (
                GOOD.replace("link-loss@4..4.8", "link-loss@5..4"),
                3,
                "events",
                "ends before",
            ),
            (
                format!("{GOOD}\n[params]\nwarp = 9\n"),
                0,
                "params.warp",
                "not a parameter",
            ),
            (
                format!("{GOOD}\n[params]\nclimb_p = 900\n"),
                0,
                "params.climb_p",
                "outside 1 to 30",
            ),
            (
                GOOD.replace("[\"link_lost\"]", "[\"gremlins\"]"),
                0,
                "expect.failsafes",
                "not a failsafe",
            ),
        ];
        for (text, line, field, says) in cases {
            let e = Scenario::parse(&text, Path::new("s.toml")).unwrap_err();
            let msg = e.to_string();
            assert!(msg.starts_with("s.toml:"), "{msg}");
            assert!(msg.contains(field) && msg.contains(says), "{msg}");
            if line > 0 {
                assert!(msg.starts_with(&format!("s.toml:{line}:")), "{msg}");
            } else {
                assert!(
                    !msg.starts_with("s.toml:0:") || field.starts_with("params"),
                    "{msg}"
                );
            }
        }
    }
}
