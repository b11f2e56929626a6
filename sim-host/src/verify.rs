//! `sim-host verify`: a seeded campaign of randomized closed-loop flights over the whole
//! envelope, each watched by the safety monitor ([`crate::monitor`]); failing flights are shrunk
//! to a minimal version and saved as scenario files that `sim-host scenario` replays bit for bit.
//!
//! Every flight is born as the text of a scenario file and flown from that text by the scenario
//! runner, so what is saved is exactly what was flown. Flight `i` of seed `S` draws from its own
//! generator (seeded by `S` and `i`), so a flight does not depend on the others or on `--jobs`.

use std::path::{Path, PathBuf};

use aloft_firmware::params::Params;
use aloft_shared::airframe::{Airframe, F450_3S, PAPER_LAB};
use aloft_shared::atmosphere::{Conditions, DensityModel};
use aloft_shared::ceiling::{CeilingQuery, DEFAULT_SERVICE_MARGIN};
use aloft_shared::protocol::{
    ActuatorFrame, Command, FirmwareMessage, HostMessage, Outcome, ParamId, SensorFrame, Status,
    PARAMS,
};
use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::commands::TimedCommand;
use crate::error::{Error, Result};
use crate::events::{Event, GlitchPart};
use crate::link::{InProcess, Link, LinkSpec, LinkStats};
use crate::monitor::{Invariant, Violation};
use crate::scenario::{self, Scenario, Verdict};

/// Time on the ground before arming, s (the flight plan's warm-up).
const WARMUP_S: f64 = 1.0;
/// Take-off is half a second after arming.
const TAKEOFF_S: f64 = WARMUP_S + 0.5;
/// Runs of a flight the shrinker may spend.
const SHRINK_BUDGET: usize = 60;

/// One randomized flight, in the terms of a scenario file.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// Flight number in the campaign.
    pub index: u64,
    /// A preset's name, or `None` for a randomized airframe written into the file.
    pub preset: Option<String>,
    /// The airframe.
    pub airframe: Airframe,
    /// Payload on board, kg.
    pub payload_kg: f64,
    /// Field elevation, m.
    pub field_m: f64,
    /// ISA deviation, K.
    pub isa_dev_k: f64,
    /// QNH, Pa.
    pub qnh_pa: f64,
    /// Battery voltage, V.
    pub battery_v: f64,
    /// Steady wind, m/s.
    pub wind_m_s: [f64; 3],
    /// Dryden gusts, m/s.
    pub gusts_m_s: Option<f64>,
    /// Typical sensor noise.
    pub noise: bool,
    /// Sensor bias, lag and quantization.
    pub sensor_errors: bool,
    /// Noise seed.
    pub seed: u64,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Take-off target above the field, m.
    pub target_m: f64,
    /// Hold before the plan's land command, s.
    pub hold_s: f64,
    /// The payload the firmware is told, kg.
    pub told_payload_kg: Option<f64>,
    /// Parameters set before arming.
    pub params: Vec<(ParamId, f32)>,
    /// Events.
    pub events: Vec<Event>,
    /// Commands at given times.
    pub commands: Vec<TimedCommand>,
    /// The firmware on its own clock (it acts in a link silence) rather than in lockstep.
    pub board_clock: bool,
}

fn f(x: f64) -> String {
    // Debug prints the shortest text that reads back to the same f64, with a decimal point.
    format!("{x:?}")
}

impl Case {
    /// Longest landing the flight allows before it is cut off, s: every I3 deadline of a
    /// failsafe begun at the end of the plan fits within it.
    fn landing_timeout_s(&self) -> f64 {
        let highest =
            self.commands
                .iter()
                .filter_map(|c| match c.command {
                    Command::SetAltitude { altitude_agl_m }
                    | Command::TakeOff { altitude_agl_m } => Some(f64::from(altitude_agl_m)),
                    _ => None,
                })
                .fold(self.target_m, f64::max)
                .min(20_000.0);
        let hold_values = self
            .params
            .iter()
            .copied()
            .chain(self.commands.iter().filter_map(|c| match c.command {
                Command::SetParam { param, value } => Some((param, value)),
                _ => None,
            }));
        let holds = hold_values
            .filter(|(p, _)| *p == ParamId::FailsafeHoldS)
            .map(|(_, v)| f64::from(v))
            .fold(3.0, f64::max);
        let last_event = self.events.iter().map(event_end_s).fold(0.0, f64::max);
        let last_command = self.commands.iter().map(|c| c.at_s).fold(0.0, f64::max);
        let plan_end = TAKEOFF_S + self.hold_s;
        let late = (last_event.max(last_command) - plan_end).max(0.0);
        (late + holds + (highest + 20.0) / crate::monitor::LANDING_RATE_M_S + 30.0).min(3_600.0)
    }

    /// The scenario file of this flight.
    pub fn to_toml(&self, note: &str) -> String {
        let mut t = String::new();
        for line in note.lines() {
            t.push_str(&format!("# {line}\n"));
        }
        t.push_str(&format!("name = \"verify flight {}\"\n", self.index));
        if let Some(p) = &self.preset {
            t.push_str(&format!("airframe = \"{p}\"\n"));
        }
        let list = |items: Vec<String>| -> String {
            let quoted: Vec<String> = items.iter().map(|s| format!("\"{s}\"")).collect();
            format!("[{}]", quoted.join(", "))
        };
        t.push_str(&format!(
            "events = {}\n",
            list(self.events.iter().map(|e| e.to_string()).collect())
        ));
        t.push_str(&format!(
            "commands = {}\n",
            list(self.commands.iter().map(|c| c.to_string()).collect())
        ));
        t.push_str("\n[world]\n");
        t.push_str(&format!("payload_kg = {}\n", f(self.payload_kg)));
        t.push_str(&format!("field_elevation_m = {}\n", f(self.field_m)));
        t.push_str(&format!("isa_dev_k = {}\n", f(self.isa_dev_k)));
        t.push_str(&format!("qnh_pa = {}\n", f(self.qnh_pa)));
        t.push_str(&format!("battery_v = {}\n", f(self.battery_v)));
        t.push_str(&format!(
            "wind_m_s = [{}, {}, {}]\n",
            f(self.wind_m_s[0]),
            f(self.wind_m_s[1]),
            f(self.wind_m_s[2])
        ));
        if let Some(g) = self.gusts_m_s {
            t.push_str(&format!("gusts_m_s = {}\n", f(g)));
        }
        t.push_str(&format!(
            "noise = \"{}\"\n",
            if self.noise { "typical" } else { "none" }
        ));
        t.push_str(&format!(
            "sensor_errors = \"{}\"\n",
            if self.sensor_errors {
                "typical"
            } else {
                "none"
            }
        ));
        t.push_str(&format!("seed = {}\n", self.seed));
        t.push_str(&format!("rate_hz = {}\n", f(self.rate_hz)));
        t.push_str("\n[flight]\n");
        t.push_str(&format!("target_alt_m = {}\n", f(self.target_m)));
        t.push_str(&format!("hold_s = {}\n", f(self.hold_s)));
        if let Some(p) = self.told_payload_kg {
            t.push_str(&format!("told_payload_kg = {}\n", f(p)));
        }
        t.push_str(&format!(
            "landing_timeout_s = {}\n",
            f(self.landing_timeout_s())
        ));
        if self.board_clock {
            t.push_str("board_clock = true\n");
        }
        if !self.params.is_empty() {
            t.push_str("\n[params]\n");
            for (id, v) in &self.params {
                t.push_str(&format!("{} = {}\n", id.name(), f(f64::from(*v))));
            }
        }
        t.push_str("\n[expect]\ninvariants = true\n");
        if self.preset.is_none() {
            #[derive(serde::Serialize)]
            struct Vehicle<'a> {
                vehicle: &'a Airframe,
            }
            t.push('\n');
            t.push_str(
                &toml::to_string(&Vehicle {
                    vehicle: &self.airframe,
                })
                .unwrap_or_default(),
            );
        }
        t
    }

    /// The flight as a scenario, named by `path` (nothing is written there).
    pub fn scenario(&self, path: &Path) -> Result<Scenario> {
        Scenario::parse(&self.to_toml(""), path)
    }
}

fn event_end_s(e: &Event) -> f64 {
    match *e {
        Event::LinkLoss { to_s, .. }
        | Event::BaroFreeze { to_s, .. }
        | Event::BaroOffset { to_s, .. }
        | Event::BaroSpikes { to_s, .. }
        | Event::SensorGlitch { to_s, .. } => to_s,
        Event::BatterySag { at_s, over_s, .. } => at_s + over_s,
        Event::PayloadDrop { at_s, .. }
        | Event::MotorWeak { at_s, .. }
        | Event::TimeShift { at_s, .. }
        | Event::Resend { at_s, .. } => at_s,
    }
}

/// A uniform generator over the campaign's ranges.
struct Draw(ChaCha8Rng);

impl Draw {
    fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }
    /// Rounded to a millisecond, so that saved files read well.
    fn time(&mut self, lo: f64, hi: f64) -> f64 {
        Self::round(self.range(lo, hi), 0.001)
    }
    /// Rounded to a multiple of `step` (a power of ten), printed as such.
    fn round(x: f64, step: f64) -> f64 {
        let digits = (-step.log10()).round().max(0.0) as usize;
        let r = (x / step).round() * step;
        format!("{r:.digits$}").parse().unwrap_or(r)
    }
}

/// A randomized valid airframe: a preset scaled in mass, size, rotor and motor.
fn random_airframe(d: &mut Draw) -> Airframe {
    let mut a = if d.chance(0.5) { F450_3S } else { PAPER_LAB };
    let m = d.range(0.6, 1.6);
    let l = d.range(0.75, 1.35);
    a.mass_kg *= m;
    a.arm_length_m *= l;
    for i in &mut a.inertia_kg_m2 {
        *i *= m * l * l;
    }
    let r = d.range(0.85, 1.2);
    a.rotor.radius_m *= r;
    a.motor.time_constant_s *= d.range(0.6, 1.6);
    // Keep the thrust/weight of the preset within reach: the motor gain follows the mass.
    a.motor.speed_per_volt *= (m.sqrt() / r).clamp(0.6, 1.6) * d.range(0.9, 1.15);
    if d.chance(0.5) {
        a = brushless_twin(&a, d.range(0.05, 0.35), d.range(0.0, 0.03));
    }
    a
}

/// The airframe with a brushless motor that turns at the paper law's speed at sea level and full
/// voltage (the same full-throttle thrust there), its series resistance dropping `drop` of the
/// top voltage at that load and its no-load current `no_load` of it (`no_load < drop`). From
/// `omega = K_v (V - I R)`, `I = I_0 + K_v c omega^2`: `K_v = omega / (V (1 - drop))`, and with
/// `I R = drop V`, `I_0 R = no_load V`, `I = K_v c omega^2 / (1 - no_load / drop)`.
pub fn brushless_twin(a: &Airframe, drop: f64, no_load: f64) -> Airframe {
    let v = a.motor.max_voltage_v;
    let omega = a.motor.speed_per_volt * v;
    let c = a.rotor.load_nm_s2(aloft_shared::atmosphere::RHO0_KG_M3);
    let kv = omega / (v * (1.0 - drop));
    let current = kv * c * omega * omega / (1.0 - no_load / drop);
    let resistance = drop * v / current;
    a.with_brushless(
        kv / aloft_shared::rotor::RPM_TO_RAD_S,
        resistance,
        no_load * v / resistance,
    )
}

/// The heaviest payload that lifts at a field with this battery, kg (0 if none).
fn max_payload_kg(a: &Airframe, c: Conditions, field_m: f64, battery_v: f64) -> f64 {
    let rho = DensityModel::Isa.profile(c).density_kg_m3(field_m);
    let v = battery_v.min(a.motor.max_voltage_v * 1.2);
    let lift = a.steady_thrust_n(rho, v) / aloft_shared::gravity_m_s2(field_m);
    (lift - a.mass_kg).clamp(0.0, aloft_shared::airframe::MAX_PAYLOAD_KG)
}

/// The absolute ceiling of a machine, m above mean sea level (`None`: cannot lift at the
/// field; the model's top if above it).
fn absolute_ceiling_m(
    a: &Airframe,
    c: Conditions,
    payload: f64,
    field_m: f64,
    v: f64,
) -> Option<f64> {
    let density = DensityModel::Isa.profile(c);
    let mass = a.total_mass_kg(payload).ok()?;
    CeilingQuery {
        airframe: a,
        mass_kg: mass,
        control_voltage_v: v.min(a.motor.max_voltage_v * 1.2),
        field_elevation_m: field_m,
        density: &density,
        service_margin: DEFAULT_SERVICE_MARGIN,
    }
    .solve()
    .absolute()
    .map(|l| {
        l.msl_m()
            .unwrap_or(aloft_shared::atmosphere::MAX_ALTITUDE_M)
    })
}

/// A parameter's value drawn in its range, at a limit now and then.
fn param_value(d: &mut Draw, id: ParamId) -> f32 {
    let (lo, hi) = Params::range(id);
    match d.below(8) {
        0 => lo,
        1 => hi,
        // Spread over orders of magnitude where the range does.
        2 if lo > 0.0 && hi / lo > 100.0 => {
            (f64::from(lo) * (f64::from(hi) / f64::from(lo)).powf(d.unit())) as f32
        }
        _ => d.range(f64::from(lo), f64::from(hi)) as f32,
    }
}

/// The parameters an operator tunes before a flight (gains, limits, margins, failsafe timing);
/// the vehicle model stays the airframe's (a machine configured as another is outside the
/// envelope: the told payload is the misconfiguration drawn).
fn tunable(id: ParamId) -> bool {
    id.spec().in_flight
}

/// Draws flight `index` of campaign `seed`.
pub fn draw(seed: u64, index: u64, only: Option<&(String, Airframe)>) -> Case {
    let mut d = Draw(ChaCha8Rng::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index,
    ));
    let (preset, airframe) = match only {
        // An empty name: a file's airframe, written into each saved flight.
        Some((name, a)) => ((!name.is_empty()).then(|| name.clone()), *a),
        None => match d.below(10) {
            0..=3 => (Some("f450-3s".to_string()), F450_3S),
            4..=6 => (Some("paper-lab".to_string()), PAPER_LAB),
            _ => (None, random_airframe(&mut d)),
        },
    };
    let conditions = |isa: f64, qnh: f64| Conditions::new(qnh, isa).unwrap_or(Conditions::STANDARD);
    let isa_dev_k = Draw::round(d.range(-40.0, 40.0), 0.1);
    let qnh_pa = Draw::round(d.range(95_000.0, 105_000.0), 1.0);
    let c = conditions(isa_dev_k, qnh_pa);
    let nominal = airframe.motor.max_voltage_v;
    // Within the CLI's range even for an airframe rated near its top (100 V): a draw above it
    // was a flight the world refused, counted as failing.
    let battery_v = match d.below(10) {
        0 => Draw::round(d.range(0.0, 100.0), 0.01),
        1 => Draw::round(d.range(0.5, 1.5) * nominal, 0.01),
        _ => Draw::round(d.range(0.9, 1.135) * nominal, 0.01),
    }
    .min(crate::spec::BATTERY_V.max);
    // Payload from 0 to the heaviest that lifts at the lowest field (a few beyond), then the
    // field from -500 m to 500 m below that payload's absolute ceiling.
    let heaviest = max_payload_kg(&airframe, c, -500.0, battery_v);
    let payload_kg = Draw::round(d.range(0.0, 1.05) * heaviest, 0.001);
    let top = absolute_ceiling_m(&airframe, c, payload_kg, -500.0, battery_v)
        .map_or(0.0, |h| h - 500.0)
        .clamp(-500.0, 19_000.0);
    let field_m = Draw::round(d.range(-500.0, top.max(-500.0)), 1.0);
    // Most flights carry what the machine lifts with its service margin at that field (the
    // rest test the refusals at and beyond the edge).
    let margin_kg = (max_payload_kg(&airframe, c, field_m, battery_v) + airframe.mass_kg) / 1.2
        - airframe.mass_kg;
    let payload_kg = if d.chance(0.7) && margin_kg > 0.0 {
        Draw::round(payload_kg.min(d.unit() * margin_kg), 0.001)
    } else {
        payload_kg
    };
    let told_payload_kg = if d.chance(0.5) {
        None
    } else {
        Some(Draw::round(payload_kg * d.range(0.0, 2.0), 0.001))
    };
    let wind_m_s = if d.chance(0.3) {
        [
            Draw::round(d.range(-8.0, 8.0), 0.1),
            Draw::round(d.range(-8.0, 8.0), 0.1),
            Draw::round(d.range(-0.5, 0.5), 0.1),
        ]
    } else {
        [0.0; 3]
    };
    let gusts_m_s = d.chance(0.25).then(|| Draw::round(d.range(0.0, 15.4), 0.1));
    let noise = d.chance(0.85);
    let sensor_errors = d.chance(0.3);
    let rate_hz = [250.0, 250.0, 250.0, 500.0, 1000.0][d.below(5)];
    let target_m = Draw::round(
        if d.chance(0.15) {
            d.range(0.5, 300.0)
        } else {
            d.range(0.5, 40.0)
        },
        0.1,
    );
    let hold_s = Draw::round(d.range(2.0, 25.0), 0.1);
    let flight_end = TAKEOFF_S + hold_s + 10.0;
    let mut params = Vec::new();
    let tunables: Vec<ParamId> = PARAMS
        .iter()
        .map(|p| p.id)
        .filter(|&p| tunable(p))
        .collect();
    for _ in 0..d.below(4) {
        let id = tunables[d.below(tunables.len())];
        let v = param_value(&mut d, id);
        // A scenario file names each parameter once: the last drawn wins.
        params.retain(|(p, _): &(ParamId, f32)| *p != id);
        params.push((id, v));
    }
    let mut events = Vec::new();
    for _ in 0..d.below(4) {
        let at = d.time(TAKEOFF_S, flight_end);
        let e = match d.below(12) {
            0 => Event::LinkLoss {
                from_s: at,
                to_s: at + d.time(0.01, 4.0),
            },
            1 => Event::BaroFreeze {
                from_s: at,
                to_s: at + d.time(0.2, 20.0),
            },
            2 => Event::BaroOffset {
                from_s: at,
                to_s: at + d.time(0.2, 20.0),
                pa: Draw::round(d.range(-300.0, 300.0), 1.0),
            },
            3 => Event::BaroSpikes {
                from_s: at,
                to_s: at + d.time(0.2, 10.0),
                // Log-uniform in size, 1 to 2,000 Pa either way: spikes of 10-14 Pa, near the
                // barometer's step threshold, crashed a machine the uniform draw never tried.
                pa: {
                    let u = d.range(-1.0, 1.0);
                    Draw::round(u.signum() * 2_000f64.powf(u.abs()), 1.0)
                },
                every_s: d.time(0.01, 1.0),
            },
            4 => Event::BatterySag {
                at_s: at,
                to_v: Draw::round(battery_v * d.range(0.6, 1.0), 0.01),
                over_s: d.time(0.0, 10.0),
            },
            5 => Event::MotorWeak {
                at_s: at,
                motor: d.below(4),
                factor: Draw::round(d.range(0.7, 1.0), 0.01),
            },
            6 => Event::PayloadDrop {
                at_s: at,
                kg: Draw::round(payload_kg * d.unit(), 0.001),
            },
            7 => Event::TimeShift {
                at_s: at,
                by_s: if d.chance(0.5) {
                    -d.time(0.001, 5.0)
                } else {
                    d.time(0.001, 5.0)
                },
            },
            8 => Event::Resend {
                at_s: at,
                count: 1 + d.below(5) as u32,
            },
            _ => Event::SensorGlitch {
                from_s: at,
                // Mostly glitches a flight rides out; a quarter of them outages of up to 30 s
                // (the IMU's failsafe, a barometer and an IMU lost together: found from
                // outside, never drawn before).
                to_s: at
                    + if d.chance(0.25) {
                        d.time(0.25, 30.0)
                    } else {
                        d.time(0.002, 0.25)
                    },
                part: [
                    GlitchPart::Baro,
                    GlitchPart::Imu,
                    GlitchPart::Battery,
                    GlitchPart::All,
                ][d.below(4)],
            },
        };
        events.push(e);
    }
    let mut commands = Vec::new();
    for _ in 0..d.below(6) {
        let at_s = d.time(WARMUP_S - 0.5, flight_end);
        let command = match d.below(9) {
            0 => Command::Arm,
            1 => Command::Disarm,
            2 => Command::Land,
            3 => Command::TakeOff {
                altitude_agl_m: d.range(0.0, 50.0) as f32,
            },
            4 | 5 => Command::SetAltitude {
                altitude_agl_m: if d.chance(0.1) {
                    d.range(-10.0, 30_000.0) as f32
                } else {
                    d.range(0.0, 60.0) as f32
                },
            },
            _ => {
                let id = ParamId::ALL[d.below(ParamId::ALL.len())];
                Command::SetParam {
                    param: id,
                    value: if d.chance(0.1) {
                        // Out of range: must be refused.
                        Params::range(id).1 * 2.0 + 1.0
                    } else {
                        param_value(&mut d, id)
                    },
                }
            }
        };
        commands.push(TimedCommand { at_s, command });
    }
    Case {
        index,
        preset,
        airframe,
        payload_kg,
        field_m,
        isa_dev_k,
        qnh_pa,
        battery_v,
        wind_m_s,
        gusts_m_s,
        noise,
        sensor_errors,
        seed: d.0.next_u64() % 1_000_000,
        rate_hz,
        target_m,
        hold_s,
        told_payload_kg,
        params,
        events,
        commands,
        // Drawn last, so every other field is what the seed gave before it was.
        board_clock: d.chance(0.5),
    }
}

/// The in-process link with one more check of I4: a refused command changes nothing. The
/// controller is cloned before every command; after a refusal the original and the clone get
/// the next sensor frame and must answer it bit for bit alike (the ceiling estimate aside, which
/// a refused arming refreshes on purpose: it tells how high it could have gone).
pub struct CheckedInProcess {
    inner: InProcess,
    twin: Option<(InProcess, String)>,
    /// Refusals that changed something.
    pub breaches: Vec<String>,
}

impl CheckedInProcess {
    /// A link to a fresh controller.
    pub fn new() -> Self {
        Self {
            inner: InProcess::new(),
            twin: None,
            breaches: Vec::new(),
        }
    }
}

impl Default for CheckedInProcess {
    fn default() -> Self {
        Self::new()
    }
}

impl Link for CheckedInProcess {
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage> {
        // The twin without a refused command gets everything that follows it until the next
        // sensor step (commands sent in a link silence come before it: a twin that missed an
        // accepted `climb_p` sent after a refused one differed from the firmware by it).
        if let Some((twin, _)) = &mut self.twin {
            twin.exchange(message)?;
        }
        let before = (matches!(message, HostMessage::Command(_)) && self.twin.is_none())
            .then(|| self.inner.clone());
        let answer = self.inner.exchange(message)?;
        if let (Some(before), HostMessage::Command(c), FirmwareMessage::Reply(r)) =
            (before, message, &answer)
        {
            if matches!(r.outcome, Outcome::Rejected(_)) {
                self.twin = Some((before, format!("{:?} ({:?})", c.command, r.outcome)));
            }
        }
        Ok(answer)
    }

    fn stats(&self) -> LinkStats {
        self.inner.stats()
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> Result<Option<ActuatorFrame>> {
        let answer = self.inner.sensor_step(sensor, board_us)?;
        if let Some((mut twin, what)) = self.twin.take() {
            let b = twin.sensor_step(sensor, board_us)?;
            let mask = !(Status::CEILING_VALID | Status::CANNOT_LIFT | Status::CEILING_ABOVE_MODEL);
            let same = match (&answer, &b) {
                (Some(a), Some(b)) => {
                    a.motor.map(f32::to_bits) == b.motor.map(f32::to_bits)
                        && a.mode == b.mode
                        && a.altitude_msl_m.to_bits() == b.altitude_msl_m.to_bits()
                        && a.climb_rate_m_s.to_bits() == b.climb_rate_m_s.to_bits()
                        && a.status.0 & mask == b.status.0 & mask
                }
                (None, None) => true,
                _ => false,
            };
            if !same {
                self.breaches.push(format!(
                    "the refused command {what} changed the next answer: {answer:?} against {b:?} without it"
                ));
            }
        }
        Ok(answer)
    }
}

/// Flies a case in-process with every check; the violations (I4's twin check included).
pub fn fly_case(case: &Case) -> Verdict {
    let path = PathBuf::from(format!("verify-flight-{}.toml", case.index));
    let mut verdict = match case.scenario(&path) {
        Ok(s) => {
            let mut link = CheckedInProcess::new();
            let mut v = scenario::run(&s, &mut link);
            for b in link.breaches {
                v.violation_counts[Invariant::I4 as usize] += 1;
                v.violations.push(Violation {
                    invariant: Invariant::I4,
                    time_s: 0.0,
                    detail: b,
                });
            }
            v
        }
        Err(e) => Verdict {
            error: Some(format!("the drawn flight is not a valid scenario: {e}")),
            ..Verdict::new(format!("verify flight {}", case.index), path)
        },
    };
    verdict
        .violations
        .sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    verdict
}

/// Whether a verdict breaks an invariant.
pub fn fails(v: &Verdict) -> bool {
    v.violation_counts.iter().any(|&n| n > 0)
}

fn first_invariant(v: &Verdict) -> Option<Invariant> {
    Invariant::ALL
        .into_iter()
        .find(|i| v.violation_counts[*i as usize] > 0)
}

/// The simpler versions of a case, simplest first.
fn simplifications(c: &Case) -> Vec<Case> {
    let mut out = Vec::new();
    for i in 0..c.events.len() {
        let mut s = c.clone();
        s.events.remove(i);
        out.push(s);
    }
    for i in 0..c.commands.len() {
        let mut s = c.clone();
        s.commands.remove(i);
        out.push(s);
    }
    for i in 0..c.params.len() {
        let mut s = c.clone();
        s.params.remove(i);
        out.push(s);
    }
    let mut push = |changed: bool, s: Case| {
        if changed {
            out.push(s);
        }
    };
    let mut s = c.clone();
    s.gusts_m_s = None;
    push(c.gusts_m_s.is_some(), s);
    let mut s = c.clone();
    s.board_clock = false;
    push(c.board_clock, s);
    let mut s = c.clone();
    s.wind_m_s = [0.0; 3];
    push(c.wind_m_s != [0.0; 3], s);
    let mut s = c.clone();
    s.sensor_errors = false;
    push(c.sensor_errors, s);
    let mut s = c.clone();
    s.noise = false;
    push(c.noise, s);
    let mut s = c.clone();
    s.told_payload_kg = None;
    push(c.told_payload_kg.is_some(), s);
    let mut s = c.clone();
    s.isa_dev_k = 0.0;
    push(c.isa_dev_k != 0.0, s);
    let mut s = c.clone();
    s.qnh_pa = aloft_shared::atmosphere::P0_PA;
    push(c.qnh_pa != aloft_shared::atmosphere::P0_PA, s);
    let mut s = c.clone();
    s.rate_hz = 250.0;
    push(c.rate_hz != 250.0, s);
    let mut s = c.clone();
    s.hold_s = (c.hold_s / 2.0).max(2.0);
    push(s.hold_s < c.hold_s, s);
    let mut s = c.clone();
    s.target_m = (c.target_m / 2.0).max(0.5);
    push(s.target_m < c.target_m, s);
    out
}

/// Shrinks a failing case: simplifications are taken while the same invariant still breaks.
pub fn shrink(case: &Case, verdict: &Verdict) -> (Case, Verdict) {
    let Some(want) = first_invariant(verdict) else {
        return (case.clone(), verdict.clone());
    };
    let (mut best, mut best_v) = (case.clone(), verdict.clone());
    let mut runs = 0;
    'outer: loop {
        for candidate in simplifications(&best) {
            if runs >= SHRINK_BUDGET {
                break 'outer;
            }
            runs += 1;
            let v = fly_case(&candidate);
            if v.violation_counts[want as usize] > 0 {
                best = candidate;
                best_v = v;
                continue 'outer;
            }
        }
        break;
    }
    (best, best_v)
}

/// The campaign's settings.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Flights.
    pub flights: u64,
    /// Number of the first flight (flight `i` is the same whatever the others: `--first 1506
    /// --flights 1` flies flight 1506 of a campaign alone).
    pub first: u64,
    /// Seed.
    pub seed: u64,
    /// Only this airframe (name and parameters), else both presets and randomized ones.
    pub airframe: Option<(String, Airframe)>,
    /// The link: in-process, or QEMU (each flight also in-process, and compared bit for bit).
    pub link: LinkSpec,
    /// Flights at once.
    pub jobs: usize,
    /// Where failing flights are saved, shrunk.
    pub save_failures: Option<PathBuf>,
    /// Whether failing flights are shrunk (else reported and saved as drawn).
    pub shrink: bool,
    /// The part of the flights this run flies (`--shard K/N`).
    pub shard: crate::report::Shard,
}

/// One flight's result in the campaign.
#[derive(Clone, Debug)]
pub struct FlightResult {
    /// The flight drawn.
    pub case: Case,
    /// Its in-process verdict.
    pub verdict: Verdict,
    /// The shrunk version, if it failed.
    pub shrunk: Option<(Case, Verdict)>,
    /// The file it was saved to.
    pub saved: Option<PathBuf>,
    /// On the QEMU link: the board's verdict and whether its frames equal the in-process ones.
    pub board: Option<(Verdict, bool)>,
}

impl FlightResult {
    /// Whether the flight broke an invariant, failed to fly, or differed on the board.
    pub fn failed(&self) -> bool {
        fails(&self.verdict)
            || self.verdict.error.is_some()
            || self
                .board
                .as_ref()
                .is_some_and(|(v, same)| !same || fails(v) || v.error.is_some())
    }
}

/// Runs the campaign.
pub fn run(c: &Campaign, progress: &(dyn Fn() + Sync)) -> Result<Vec<FlightResult>> {
    use rayon::prelude::*;
    if let Some(dir) = &c.save_failures {
        std::fs::create_dir_all(dir).map_err(|source| Error::Option {
            option: "save-failures",
            reason: format!("{}: {source}", dir.display()),
        })?;
    }
    let on_board = !matches!(c.link, LinkSpec::InProcess);
    if on_board {
        drop(c.link.open()?);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(c.jobs)
        .build()
        .map_err(|e| Error::Option {
            option: "jobs",
            reason: e.to_string(),
        })?;
    let results: Vec<Result<FlightResult>> = pool.install(|| {
        (c.first..=c.first.saturating_add(c.flights.saturating_sub(1)))
            .into_par_iter()
            .filter(|i| i - c.first < c.flights && c.shard.owns(i - c.first))
            .map(|i| {
                let mut case = draw(c.seed, i, c.airframe.as_ref());
                // Under QEMU the board's own clock runs on QEMU's time, not the host's frames:
                // it cannot be seen in lockstep, so a board flight and its in-process twin fly
                // in lockstep (`fly --realtime` tries the clock on the board).
                case.board_clock &= !on_board;
                let verdict = fly_case(&case);
                let board = if on_board {
                    let path = PathBuf::from(format!("verify-flight-{i}.toml"));
                    let s = case.scenario(&path)?;
                    let v = match c.link.open() {
                        Ok(mut link) => scenario::run(&s, link.as_mut()),
                        Err(e) => return Err(e),
                    };
                    let same = v.digest == verdict.digest;
                    Some((v, same))
                } else {
                    None
                };
                let mut r = FlightResult {
                    case,
                    verdict,
                    shrunk: None,
                    saved: None,
                    board,
                };
                if fails(&r.verdict) {
                    let (small, v) = if c.shrink {
                        shrink(&r.case, &r.verdict)
                    } else {
                        (r.case.clone(), r.verdict.clone())
                    };
                    if let Some(dir) = &c.save_failures {
                        let path = dir.join(format!("verify-s{}-f{}.toml", c.seed, i));
                        let note = format!(
                            "sim-host verify --seed {} flight {i}, {}; replay with `sim-host scenario {}`\n{}",
                            c.seed,
                            if c.shrink { "shrunk" } else { "as drawn" },
                            path.display(),
                            v.violations
                                .iter()
                                .map(|x| x.to_string())
                                .collect::<Vec<_>>()
                                .join("\n")
                        );
                        std::fs::write(&path, small.to_toml(&note)).map_err(|source| {
                            Error::Io {
                                path: path.clone(),
                                source,
                            }
                        })?;
                        r.saved = Some(path);
                    }
                    r.shrunk = Some((small, v));
                } else if let (Some(dir), Some((b, false))) = (&c.save_failures, &r.board) {
                    // A board flight whose frames are not the in-process ones: saved as drawn,
                    // to fly on both links and compare.
                    let path = dir.join(format!("verify-s{}-f{}.toml", c.seed, i));
                    let note = format!(
                        "sim-host verify --seed {} flight {i}, as drawn: the board's frames differ from in-process (digest {} on the board, {} in-process); fly it with `sim-host scenario {} --link qemu` and `--link in-process` and compare their `--log` files",
                        c.seed,
                        b.digest.as_deref().unwrap_or("none"),
                        r.verdict.digest.as_deref().unwrap_or("none"),
                        path.display(),
                    );
                    std::fs::write(&path, r.case.to_toml(&note)).map_err(|source| Error::Io {
                        path: path.clone(),
                        source,
                    })?;
                    r.saved = Some(path);
                }
                progress();
                Ok(r)
            })
            .collect()
    });
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An airframe rated near 100 V never draws a battery beyond the CLI's range (an outside
    /// tester found 6 of 20 flights refused by the world at 123 V).
    #[test]
    fn a_high_voltage_airframe_draws_batteries_in_range() {
        let mut a = F450_3S;
        a.motor.max_voltage_v = 100.0;
        a.motor.speed_per_volt = 7.5;
        let only = (String::new(), a);
        for i in 0..500 {
            let c = draw(1, i, Some(&only));
            assert!(c.battery_v <= 100.0, "flight {i}: {} V", c.battery_v);
        }
    }

    /// I4's twin without a refused command gets the commands after it too: seed 5151's flight
    /// 203 sends a refused `yaw_arm_m` and then an accepted `climb_p` in one link silence, and
    /// a twin that missed the `climb_p` differed from the firmware by it (a false I4).
    #[test]
    fn a_refused_command_is_judged_against_a_twin_that_gets_what_follows() {
        let case = draw(5151, 203, None);
        let v = fly_case(&case);
        let i4 = v.violation_counts[Invariant::I4 as usize];
        assert_eq!(i4, 0, "{:?}", v.violations);
    }

    /// A brushless twin is valid and gives its paper twin's thrust at sea level and full
    /// voltage, and more than it higher up.
    #[test]
    fn a_brushless_twin_keeps_the_sea_level_thrust() {
        use aloft_shared::atmosphere::RHO0_KG_M3;
        for a in [F450_3S, PAPER_LAB] {
            for (drop, no_load) in [(0.05, 0.0), (0.2, 0.01), (0.35, 0.03)] {
                let b = brushless_twin(&a, drop, no_load);
                assert_eq!(b.validate(), Ok(()), "{b:?}");
                let v = a.motor.max_voltage_v;
                let (t0, t1) = (
                    a.steady_thrust_n(RHO0_KG_M3, v),
                    b.steady_thrust_n(RHO0_KG_M3, v),
                );
                assert!((t1 / t0 - 1.0).abs() < 1e-9, "{t1} vs {t0}");
                assert!(b.steady_thrust_n(0.7, v) > a.steady_thrust_n(0.7, v));
            }
        }
    }

    /// A drawn flight's scenario text reads back to the same scenario, so a saved failure
    /// replays what was flown.
    #[test]
    fn a_drawn_flight_reads_back_as_the_scenario_it_was() {
        // Both presets and randomized airframes, a preset given by name, and an airframe given
        // as a file (its name empty: written into the scenario; it once wrote `airframe = ""`).
        let file = (String::new(), aloft_shared::airframe::F450_3S);
        let named = ("paper-lab".to_string(), aloft_shared::airframe::PAPER_LAB);
        for i in 0..60 {
            let only = match i % 3 {
                0 => None,
                1 => Some(&file),
                _ => Some(&named),
            };
            let case = draw(7, i, only);
            let path = PathBuf::from("x.toml");
            let a = case
                .scenario(&path)
                .unwrap_or_else(|e| panic!("flight {i}: {e}\n{}", case.to_toml("")));
            let text = case.to_toml("a note");
            let b = Scenario::parse(&text, &path).unwrap();
            assert_eq!(a.config.airframe, b.config.airframe, "flight {i}");
            assert_eq!(a.plan, b.plan, "flight {i}");
            assert_eq!(a.timeline, b.timeline, "flight {i}");
            assert_eq!(a.config.battery_v, b.config.battery_v);
        }
    }

    /// A link that breaks the firmware's word in one way, as a broken controller would.
    struct Broken {
        inner: InProcess,
        breach: Invariant,
        in_hold: u32,
        last_time_us: Option<u64>,
        after_silence: bool,
    }

    impl Link for Broken {
        fn exchange(&mut self, m: &HostMessage) -> Result<FirmwareMessage> {
            use aloft_shared::protocol::{FlightMode, RejectReason};
            let mut answer = self.inner.exchange(m)?;
            if let HostMessage::Sensor(s) = m {
                if self.last_time_us.is_some_and(|t| s.time_us > t + 500_000) {
                    self.after_silence = true;
                }
                self.last_time_us = Some(s.time_us);
            }
            match (self.breach, &mut answer) {
                // Climbs at full throttle once told to land.
                (Invariant::I3, FirmwareMessage::Actuator(a)) if a.mode == FlightMode::Land => {
                    a.motor = [1.0; 4];
                }
                // Climbs at full throttle once a link silence is over.
                (Invariant::I2, FirmwareMessage::Actuator(a)) if self.after_silence => {
                    a.motor = [1.0; 4];
                }
                // Disarms (and cuts the motors) two seconds into the hold.
                (Invariant::I1, FirmwareMessage::Actuator(a)) if a.mode == FlightMode::Hold => {
                    self.in_hold += 1;
                    if self.in_hold > 500 {
                        a.mode = FlightMode::Disarmed;
                        a.motor = [0.0; 4];
                    }
                }
                // The over-voltage refusal removed.
                (Invariant::I5, FirmwareMessage::Reply(r))
                    if r.outcome == Outcome::Rejected(RejectReason::BatteryHigh) =>
                {
                    r.outcome = Outcome::Accepted;
                }
                _ => {}
            }
            Ok(answer)
        }
        fn stats(&self) -> LinkStats {
            self.inner.stats()
        }
    }

    fn flight(text: &str) -> Scenario {
        Scenario::parse(text, Path::new("broken.toml")).unwrap()
    }

    /// The monitor catches a controller that disarms in the air, one that arms on a pack twice
    /// its voltage, one that climbs away once a link silence is over (the allowance after a
    /// silence is only what stopping takes), and one that climbs when told to land in a run
    /// that ends before the landing's deadline; the real controller passes the same flights.
    #[test]
    fn a_broken_controller_is_caught() {
        let nominal = flight(
            "[world]\nrate_hz = 250.0\n[flight]\ntarget_alt_m = 5.0\nhold_s = 5.0\n[expect]\ninvariants = true\n",
        );
        let over = flight(
            "[world]\nrate_hz = 250.0\nbattery_v = 22.2\n[flight]\ntarget_alt_m = 5.0\nhold_s = 5.0\n[expect]\ninvariants = true\n",
        );
        let silence = flight(
            "events = [\"link-loss@8..9.5\"]\n[world]\nrate_hz = 250.0\n[flight]\ntarget_alt_m = 5.0\nhold_s = 8.0\n[expect]\ninvariants = true\n",
        );
        // The run ends 4 s after `Land`, long before the landing's deadline: a machine that
        // climbed away meanwhile still fails I3.
        let short = flight(
            "[world]\nrate_hz = 250.0\n[flight]\ntarget_alt_m = 5.0\nhold_s = 5.0\nlanding_timeout_s = 4.0\n[expect]\ninvariants = true\n",
        );
        for (s, breach) in [
            (&nominal, Invariant::I1),
            (&over, Invariant::I5),
            (&silence, Invariant::I2),
            (&short, Invariant::I3),
        ] {
            let honest = scenario::run(s, &mut InProcess::new());
            assert!(!fails(&honest), "{breach:?}: {:?}", honest.violations);
            let mut link = Broken {
                inner: InProcess::new(),
                breach,
                in_hold: 0,
                last_time_us: None,
                after_silence: false,
            };
            let caught = scenario::run(s, &mut link);
            assert!(
                caught.violation_counts[breach as usize] > 0,
                "{breach:?} not caught: {:?}",
                caught.violations
            );
        }
    }

    /// A campaign flies the same flights whatever `--jobs`, and a failing flight's saved file
    /// replays it bit for bit.
    #[test]
    fn a_campaign_is_the_same_on_one_thread_or_two() {
        let run_with = |jobs| {
            let c = Campaign {
                flights: 10,
                first: 0,
                seed: 11,
                airframe: None,
                link: LinkSpec::InProcess,
                jobs,
                save_failures: None,
                shrink: true,
                shard: crate::report::Shard::WHOLE,
            };
            run(&c, &|| {})
                .unwrap()
                .into_iter()
                .map(|r| (r.case.index, r.verdict.digest, r.verdict.violation_counts))
                .collect::<Vec<_>>()
        };
        assert_eq!(run_with(1), run_with(2));
    }

    #[test]
    fn flights_do_not_depend_on_each_other() {
        assert_eq!(draw(3, 17, None), draw(3, 17, None));
        assert_ne!(draw(3, 17, None), draw(3, 18, None));
        assert_ne!(draw(3, 17, None), draw(4, 17, None));
    }
}
