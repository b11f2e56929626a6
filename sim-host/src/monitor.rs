//! The safety monitor: watches a flight from outside the firmware (the true plant state, every
//! frame sent, every answer and every command's outcome) and reports each breach of the safety
//! invariants of `docs/safety.md` (SPEC section 7) with its time and figures.
//!
//! It judges what the firmware did against what it could have known: the payload it was told,
//! the parameters it accepted, the sensors as sent. Heights are the true plant's.

use aloft_firmware::flight::BATTERY_MAX_SHARE;
use aloft_firmware::params::Params;
use aloft_firmware::thrust::ThrustModel;
use aloft_shared::atmosphere::DensityModel;
use aloft_shared::dynamics::StepReport;
use aloft_shared::protocol::{
    ActuatorFrame, Command, FlightMode, Outcome, RejectReason, SensorFrame, Status,
};

use crate::events::Event;
use crate::fly::{FlightPlan, Watch};
use crate::sim::{Sim, SimConfig};

/// The safety invariants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Invariant {
    /// Never disarms or cuts the motors while airborne.
    I1,
    /// Never climbs more than max(1 m, 10 % of the commanded climb) above the highest altitude
    /// it was asked for.
    I2,
    /// After a landing begins: down and disarmed in time, touching down gently.
    I3,
    /// Every command gets exactly one reply; a refusal changes nothing.
    I4,
    /// Arming is refused whenever the flight could not be controlled.
    I5,
    /// A bad sensor frame is flagged and changes the mode only through a failsafe.
    I6,
    /// No parameter change makes a flying machine uncontrollable.
    I7,
    /// Link loss ends in hold, then a landing.
    I8,
}

impl Invariant {
    /// Every invariant, in order.
    pub const ALL: [Invariant; 8] = [
        Invariant::I1,
        Invariant::I2,
        Invariant::I3,
        Invariant::I4,
        Invariant::I5,
        Invariant::I6,
        Invariant::I7,
        Invariant::I8,
    ];

    /// `I1` to `I8`.
    pub fn id(self) -> &'static str {
        match self {
            Invariant::I1 => "I1",
            Invariant::I2 => "I2",
            Invariant::I3 => "I3",
            Invariant::I4 => "I4",
            Invariant::I5 => "I5",
            Invariant::I6 => "I6",
            Invariant::I7 => "I7",
            Invariant::I8 => "I8",
        }
    }

    /// One line of what it says.
    pub fn title(self) -> &'static str {
        match self {
            Invariant::I1 => "never disarms or cuts the motors while airborne",
            Invariant::I2 => "never climbs above the highest altitude asked for",
            Invariant::I3 => "lands in time and gently once a landing begins",
            Invariant::I4 => "one reply a command; a refusal changes nothing",
            Invariant::I5 => "refuses to arm when the flight could not be controlled",
            Invariant::I6 => "flags bad sensor frames; only failsafes change the mode",
            Invariant::I7 => "no parameter change makes a flying machine uncontrollable",
            Invariant::I8 => "link loss ends in hold, then a landing",
        }
    }

    /// The invariant of an id.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.id() == id)
    }
}

/// One breach of an invariant.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Which.
    pub invariant: Invariant,
    /// When, s from the start of the run.
    pub time_s: f64,
    /// What happened, with the figures.
    pub detail: String,
}

impl Violation {
    /// Whether this is I3's judgement of a touchdown too hard for the limit the monitor
    /// applied to that landing (its detail names the limit).
    pub fn is_hard_touchdown(&self) -> bool {
        self.invariant == Invariant::I3 && self.detail.starts_with(TOUCHED_DOWN)
    }
}

/// How an I3 touchdown violation's detail begins.
const TOUCHED_DOWN: &str = "touched down at";

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} at {:.3} s: {}",
            self.invariant.id(),
            self.time_s,
            self.detail
        )
    }
}

/// Airborne by I1's definition: more than 0.1 m above the ground or moving faster than 0.2 m/s.
pub fn airborne(sim: &Sim) -> bool {
    let v = sim.state.velocity_m_s;
    sim.altitude_agl_m() > 0.1 || (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() > 0.2
}

/// Thrust/weight below which the machine cannot be flown to a gentle landing: the service
/// margin the firmware requires to arm (1.15). A fault that takes the machine below it (a sagging
/// battery, a weak motor, which must also be matched by the motor opposite it) leaves the attitude
/// loop without the headroom a controlled landing needs.
pub const UNCONTROLLABLE_TW: f64 = aloft_shared::ceiling::DEFAULT_SERVICE_MARGIN;

/// The thrust/weight the machine truly has now: four times its weakest rotor's full thrust (the
/// mixer must keep the rotors' torques balanced, so the weakest sets the usable collective) at
/// the battery's voltage and the air's density, over the weight; with `faults` false, as it
/// would be without the timeline's battery sags and weak motors.
pub fn available_thrust_to_weight(sim: &Sim, faults: bool) -> f64 {
    let a = &sim.config().airframe;
    let z = sim.altitude_msl_m();
    let rho = DensityModel::Isa
        .profile(sim.config().conditions)
        .density_kg_m3(z);
    let t = sim.time_s();
    let (weakest, battery) = if faults {
        let w = (0..4)
            .map(|i| sim.timeline().motor_factor(t, i))
            .fold(1.0, f64::min);
        (w, sim.battery_v())
    } else {
        (1.0, sim.config().battery_v)
    };
    a.steady_thrust_n(rho, battery * weakest) / (sim.mass_kg() * aloft_shared::gravity_m_s2(z))
}

/// Tilt beyond which a machine a link silence left is beyond recovery, rad (15 degrees: the
/// firmware integrated no gyro through the silence and in flight its accelerometer reads the
/// thrust axis, so it takes the machine for level; its vertical loop lacks `1 - cos` of the
/// thrust, and the machine flies off sideways, until the integral finds it).
pub const SILENCE_TILT_RAD: f64 = std::f64::consts::PI / 12.0;

/// The longest a link silence must last before what follows is taken as its doing, s.
pub const SILENCE_COUNTS_S: f64 = 0.5;

/// Deceleration a climbing machine has once the link is back, in g: its motors at idle leave
/// it falling at nearly 1 g; 0.8 allows for the idle thrust and the motors' lag.
pub const SILENCE_BRAKE_G: f64 = 0.8;

/// Time a firmware needs, once the link is back, to see a sink it could not see in the silence
/// (its altitude filter starts again on the barometer) and to spin its motors up, s.
pub const SILENCE_REACTION_S: f64 = 0.3;

/// Whether the machine is tipped past [`SILENCE_TILT_RAD`].
fn tipped_past_silence_tilt(sim: &Sim) -> bool {
    let [roll, pitch, _] = sim.state.attitude_rad;
    roll.cos() * pitch.cos() < SILENCE_TILT_RAD.cos()
}

/// Whether the machine, as the link comes back, is tipped past [`SILENCE_TILT_RAD`] or sinks
/// faster than its thrust margin (at the battery and density now) can stop in the height left
/// after [`SILENCE_REACTION_S`].
pub fn beyond_recovery(sim: &Sim) -> bool {
    let tilted = tipped_past_silence_tilt(sim);
    let sink = (-sim.state.velocity_m_s[2]).max(0.0);
    let g = aloft_shared::gravity_m_s2(sim.altitude_msl_m());
    let brake = g * (available_thrust_to_weight(sim, true) - 1.0).max(0.0);
    let falling = sink * SILENCE_REACTION_S + sink * sink / (2.0 * brake).max(1e-9)
        > sim.altitude_agl_m().max(0.0);
    tilted || falling
}

/// Touchdown speed allowed, m/s: normal and blind (no barometer).
pub const TOUCHDOWN_M_S: f64 = 0.5;
/// Touchdown speed allowed in a blind descent, m/s.
pub const BLIND_TOUCHDOWN_M_S: f64 = 1.0;
/// Time a barometer the firmware has taken back must have flown before a touchdown is judged
/// at [`TOUCHDOWN_M_S`] again, s (a descent at the blind rate needs about a second to slow).
pub const BARO_BACK_S: f64 = 3.0;
/// Descent rate I3's time limit assumes, m/s, and the time it adds, s.
pub const LANDING_RATE_M_S: f64 = 0.5;
/// Time I3 adds to the descent at [`LANDING_RATE_M_S`], s.
pub const LANDING_SLACK_S: f64 = 15.0;
/// Frames older than the last after which the firmware may resynchronise (unflagged).
const RESYNC_FRAMES: u32 = aloft_firmware::flight::TIME_RESYNC_FRAMES;

/// A landing under way: when it must be over.
#[derive(Clone, Copy, Debug)]
struct Landing {
    deadline_s: f64,
    reported: bool,
}

/// A link-loss window to judge once the link is back.
#[derive(Clone, Copy, Debug)]
struct LinkCheck {
    from_s: f64,
    to_s: f64,
    /// How long the silence looks by the sensor frames' timestamps, s: a firmware in lockstep
    /// has no other clock, and a clock shifted back inside the silence shortens it (a 2.7 s
    /// silence in which the timestamps stepped back 2.6 s reads 0.1 s, frames that are neither
    /// older than the last nor far ahead of it).
    visible_s: f64,
    flying_at_start: Option<bool>,
    /// When the first answer after the window came, s.
    back_s: Option<f64>,
    judged: bool,
}

/// The monitor of one flight.
#[derive(Debug)]
pub struct Monitor {
    config: SimConfig,
    told_payload_kg: f64,
    params: Params,
    mode: FlightMode,
    took_off: bool,
    /// Highest altitude allowed by what was asked, m above mean sea level.
    limit_msl_m: Option<f64>,
    /// What a lying barometer can hide from the firmware, m.
    lie_m: f64,
    i2_reported: bool,
    /// The largest excess over I2's limit so far, m, when it was, s, and the height then, m.
    i2_peak: (f64, f64, f64),
    cut_reported: bool,
    landing: Option<Landing>,
    blind: bool,
    /// Since when a failed barometer has been back (status bit 8 clear again in flight), s.
    baro_back_since: Option<f64>,
    failsafe_entries: Vec<f64>,
    links: Vec<LinkCheck>,
    newest_time_us: Option<u64>,
    older_in_row: u32,
    /// The firmware runs on its own clock (`Command::Clock` accepted).
    clocked: bool,
    last_sent_bad: bool,
    uncontrollable: bool,
    /// The last step went unanswered (the link was silent).
    silent: bool,
    /// When the present silence began, s.
    silent_since: Option<f64>,
    /// Where a machine still climbing when a silence ended could stop, m above mean sea level
    /// (the highest so far): I2's allowance after a silence.
    silence_limit_msl_m: Option<f64>,
    /// The height above the field at which the present stretch without any sensor began to
    /// count, m (I3's deadline after a climb no sensor showed).
    unsensed_from_agl_m: Option<f64>,
    violations: Vec<Violation>,
}

/// Violations kept per invariant (the rest are counted).
const KEEP: usize = 4;

impl Monitor {
    /// A monitor for a flight of `plan` in the world of `config` with the events of `events`.
    pub fn new(config: &SimConfig, plan: &FlightPlan, events: &[Event]) -> Self {
        // A barometer that reads high by `pa` in flight makes the firmware believe it is lower
        // by `pa / (rho g)`: the controller cannot see that, so I2 allows it. A reading low
        // hides nothing, unless it was the datum at arming and ends in flight (the reading
        // then jumps high). An offset over before arming hides nothing.
        let air = DensityModel::Isa
            .profile(config.conditions)
            .isa()
            .at(config.field_elevation_m);
        let per_pa = 1.0 / (air.density_kg_m3 * aloft_shared::G0_M_S2);
        let lie_m = events
            .iter()
            .filter_map(|e| match *e {
                Event::BaroOffset { pa, from_s, to_s } => {
                    let armed_at = plan.warmup_s;
                    let in_flight = to_s > armed_at;
                    let datum = from_s <= armed_at && in_flight;
                    let hides = in_flight && (pa > 0.0 || datum);
                    hides.then_some(pa.abs() * per_pa)
                }
                _ => None,
            })
            .fold(0.0, f64::max);
        let shift_at = |t: f64| -> f64 {
            events
                .iter()
                .filter_map(|e| match *e {
                    Event::TimeShift { at_s, by_s } if t >= at_s => Some(by_s),
                    _ => None,
                })
                .sum()
        };
        let links = events
            .iter()
            .filter_map(|e| match *e {
                Event::LinkLoss { from_s, to_s } => Some(LinkCheck {
                    from_s,
                    to_s,
                    visible_s: to_s - from_s + shift_at(to_s) - shift_at(from_s),
                    flying_at_start: None,
                    back_s: None,
                    judged: false,
                }),
                _ => None,
            })
            .collect();
        Self {
            config: *config,
            told_payload_kg: plan.told_payload_kg.unwrap_or(config.payload_kg),
            params: Params {
                payload_kg: plan.told_payload_kg.unwrap_or(config.payload_kg) as f32,
                ..Params::for_airframe(&config.airframe)
            },
            mode: FlightMode::Disarmed,
            took_off: false,
            limit_msl_m: None,
            lie_m,
            i2_reported: false,
            i2_peak: (0.0, 0.0, 0.0),
            cut_reported: false,
            landing: None,
            blind: false,
            baro_back_since: None,
            failsafe_entries: Vec::new(),
            links,
            newest_time_us: None,
            older_in_row: 0,
            clocked: false,
            last_sent_bad: false,
            uncontrollable: false,
            silent: false,
            silent_since: None,
            silence_limit_msl_m: None,
            unsensed_from_agl_m: None,
            violations: Vec::new(),
        }
    }

    /// Whether the machine lost the thrust to hold its weight (I3 is not judged after).
    pub fn uncontrollable(&self) -> bool {
        self.uncontrollable
    }

    /// The violations found (at most a few per invariant; see [`Monitor::counts`]).
    pub fn violations(&self) -> Vec<Violation> {
        let mut kept = Vec::new();
        for inv in Invariant::ALL {
            kept.extend(
                self.violations
                    .iter()
                    .filter(|v| v.invariant == inv)
                    .take(KEEP)
                    .cloned(),
            );
        }
        // I2 is reported where the limit was first passed; the worst of it follows.
        let (peak, at, agl) = self.i2_peak;
        if let Some(v) = kept.iter_mut().find(|v| v.invariant == Invariant::I2) {
            v.detail.push_str(&format!(
                "; at worst {peak:.2} m above it, {agl:.1} m up at {at:.1} s"
            ));
        }
        kept
    }

    /// Violations per invariant, `I1` first.
    pub fn counts(&self) -> [usize; 8] {
        let mut n = [0; 8];
        for v in &self.violations {
            n[v.invariant as usize] += 1;
        }
        n
    }

    /// Records a breach found outside the flight's frames (a link that broke I4).
    pub fn report(&mut self, invariant: Invariant, time_s: f64, detail: String) {
        self.violations.push(Violation {
            invariant,
            time_s,
            detail,
        });
    }

    fn flying(mode: FlightMode) -> bool {
        matches!(
            mode,
            FlightMode::Takeoff | FlightMode::Hold | FlightMode::Land | FlightMode::Failsafe
        )
    }

    /// The run is over: a landing under way whose machine is still so high that even at
    /// `max_descent_rate` it could not be down by its deadline fails I3 now (a machine 1,460 m
    /// up in `land` when the run stopped had passed, its deadline lying beyond the run).
    pub fn finish(&mut self, sim: &Sim) {
        let Some(l) = self.landing else { return };
        if self.uncontrollable || l.reported || !airborne(sim) {
            return;
        }
        let t = sim.time_s();
        let agl = sim.altitude_agl_m();
        let fastest = f64::from(self.params.max_descent_rate_m_s).max(LANDING_RATE_M_S);
        if agl / fastest > l.deadline_s - t {
            self.report(
                Invariant::I3,
                t,
                format!(
                    "the run ended {:.1} s before the landing's deadline with the machine {agl:.2} m up in mode {}: too high to be down in time",
                    l.deadline_s - t,
                    self.mode.name()
                ),
            );
        }
    }

    /// How long a link silence must last before what follows is taken as its doing, s: the
    /// link timeout, or [`SILENCE_COUNTS_S`] if that is shorter (in lockstep the firmware can do
    /// nothing in a silence whatever its timeout: with `link_timeout_s = 10`, a 3.9 s silence
    /// whose held commands met a sagging battery had been judged as the firmware's touchdown).
    fn silence_counts_after_s(&self) -> f64 {
        f64::from(self.params.link_timeout_s).min(SILENCE_COUNTS_S)
    }

    fn start_landing(&mut self, now_s: f64, delay_s: f64, agl_m: f64) {
        let deadline_s = now_s + delay_s + agl_m.max(0.0) / LANDING_RATE_M_S + LANDING_SLACK_S;
        match &mut self.landing {
            Some(l) => l.deadline_s = l.deadline_s.min(deadline_s),
            None => {
                self.landing = Some(Landing {
                    deadline_s,
                    reported: false,
                })
            }
        }
    }

    fn raise_limit(&mut self, sim: &Sim, altitude_agl_m: f32) {
        let target = self.config.field_elevation_m + f64::from(altitude_agl_m);
        let climb = (target - sim.altitude_msl_m()).max(0.0);
        let bound = target + (0.1 * climb).max(1.0);
        self.limit_msl_m = Some(self.limit_msl_m.map_or(bound, |l| l.max(bound)));
    }

    /// The firmware's own thrust/weight at `density` and `battery_v` on the vehicle model it
    /// accepted, over the same on the airframe's (1 when nothing of the model was changed).
    fn vehicle_told_share(&self, density: f32, battery_v: f32) -> f64 {
        let tw = |p: &Params| {
            let rotor = ThrustModel::new(p.thrust_gain, Some(battery_v), p.battery_nominal_v)
                .with_motor(p.motor_load, p.no_load_share)
                .rotor_max_n(density);
            f64::from(rotor) / f64::from(p.total_mass_kg().max(1e-3))
        };
        let airframe = Params {
            payload_kg: self.told_payload_kg as f32,
            ..Params::for_airframe(&self.config.airframe)
        };
        if self.params == airframe {
            1.0
        } else {
            tw(&self.params) / tw(&airframe)
        }
    }

    /// I5: what the truth says of an accepted arming.
    fn judge_arming(&mut self, sim: &Sim) {
        let t = sim.time_s();
        let p = self.params;
        let v = sim.battery_v();
        const TOLERANCE_V: f64 = 0.1;
        if v < f64::from(p.battery_critical_v) - TOLERANCE_V {
            self.report(
                Invariant::I5,
                t,
                format!(
                    "armed on a {v:.2} V battery, below its critical {:.2} V",
                    p.battery_critical_v
                ),
            );
        }
        let top = f64::from(BATTERY_MAX_SHARE * p.battery_nominal_v);
        if v > top + TOLERANCE_V {
            self.report(
                Invariant::I5,
                t,
                format!("armed on a {v:.2} V battery, above the airframe's {top:.2} V"),
            );
        }
        let a = &self.config.airframe;
        let density = DensityModel::Isa
            .profile(self.config.conditions)
            .density_kg_m3(self.config.field_elevation_m);
        let volts = v.min(top) * a.motor.max_voltage_v / f64::from(p.battery_nominal_v);
        let thrust = a.steady_thrust_n(density, volts);
        let weight = (a.mass_kg + self.told_payload_kg)
            * aloft_shared::gravity_m_s2(self.config.field_elevation_m);
        // The vehicle model is the operator's word too, as the payload is: a thrust gain or a
        // motor told stronger, or a mass told lighter, before arming is a machine the firmware
        // is told it is, and cannot see through on the ground. The truth's thrust/weight is
        // scaled by the model's own, as told over as the airframe's.
        let tw = thrust / weight * self.vehicle_told_share(density as f32, v as f32);
        // The firmware's tables and the exact model differ by a fraction of a percent; and it
        // knows the battery only as its sensor reads it: thrust goes with the square of the
        // voltage, so a reading off by the sensor's bias moves the thrust/weight it arms on by
        // twice that share (50 mV on a 4.6 V pack: 0.025).
        let bias = self.config.sensor_errors.battery_bias_v.abs();
        let sensed = 2.0 * tw * bias / v.max(0.1);
        if tw < f64::from(p.service_margin) - 0.02 - sensed {
            self.report(
                Invariant::I5,
                t,
                format!(
                    "armed with thrust/weight {tw:.3} at the field (told payload {:.3} kg, {v:.2} V), below the service margin {:.2}",
                    self.told_payload_kg, p.service_margin
                ),
            );
        }
        if self.last_sent_bad {
            self.report(
                Invariant::I5,
                t,
                "armed on an implausible sensor frame".into(),
            );
        }
    }
}

impl Watch for Monitor {
    fn command(&mut self, sim: &Sim, command: &Command, outcome: Outcome) {
        let t = sim.time_s();
        let accepted = outcome == Outcome::Accepted;
        let armed = self.mode != FlightMode::Disarmed;
        match *command {
            Command::SetParam { param, value } => {
                let (lo, hi) = Params::range(param);
                let in_range = (lo..=hi).contains(&value);
                if accepted && !in_range {
                    self.report(
                        Invariant::I7,
                        t,
                        format!(
                            "{} = {value} accepted outside its range {lo} to {hi}",
                            param.name()
                        ),
                    );
                }
                if armed && !Params::settable_in_flight(param) {
                    if outcome != Outcome::Rejected(RejectReason::NotOnGround) {
                        self.report(
                            Invariant::I7,
                            t,
                            format!(
                                "{} = {value} in mode {}: {outcome:?}, not refused as a parameter that may not change in flight",
                                param.name(),
                                self.mode.name()
                            ),
                        );
                    }
                } else if accepted {
                    let _ = self.params.set(param, value);
                }
            }
            Command::Arm if accepted => {
                self.judge_arming(sim);
                self.mode = FlightMode::Preflight;
            }
            Command::Disarm if accepted => {
                if Self::flying(self.mode) && airborne(sim) {
                    self.report(
                        Invariant::I1,
                        t,
                        format!(
                            "a disarm command accepted in mode {} at {:.2} m",
                            self.mode.name(),
                            sim.altitude_agl_m()
                        ),
                    );
                }
                self.mode = FlightMode::Disarmed;
            }
            Command::TakeOff { altitude_agl_m } if accepted => {
                self.took_off = true;
                self.raise_limit(sim, altitude_agl_m);
                self.mode = FlightMode::Takeoff;
            }
            Command::SetAltitude { altitude_agl_m } if accepted => {
                self.raise_limit(sim, altitude_agl_m);
            }
            Command::Clock { loop_hz } if accepted => self.clocked = loop_hz != 0,
            Command::Land if accepted && Self::flying(self.mode) => {
                self.start_landing(t, 0.0, sim.altitude_agl_m());
                if self.mode != FlightMode::Failsafe {
                    self.mode = FlightMode::Land;
                }
            }
            _ => {}
        }
    }

    fn step(
        &mut self,
        sim: &Sim,
        sent: &SensorFrame,
        answer: Option<&ActuatorFrame>,
        report: &StepReport,
    ) {
        let t = sim.time_s();
        let agl = sim.altitude_agl_m();
        let up = airborne(sim);
        // The time the frame was sent at, computed as the simulator computed it when it chose
        // to send it (`Sim::time_s` before the step): `t - dt` differs from it in the last bit
        // at times, and a link loss ending on that frame's time was judged up by the one and
        // lost by the other (a false I6: seed 20261224, flight 3968).
        let sent_at = sim.steps().saturating_sub(1) as f64 * sim.config().dt_s;
        // Judged as the firmware receives it: beyond a sensor's range it reads full scale.
        let bad = !aloft_firmware::FlightController::plausible(&sent.quantized());
        self.last_sent_bad = bad;
        let older = self.newest_time_us.is_some_and(|n| sent.time_us < n);
        // A firmware on its own clock steps through a link silence without sensor frames:
        // what it sends then is its own doing (judged), but answers no frame (I6 is not).
        let sensorless = answer.is_some_and(|a| a.status.has(Status::SENSORLESS));
        let quiet = answer.is_none() || sensorless;
        // The frame reached the firmware: answered in lockstep; on the board's clock, sent
        // while the link was up (a frame it drops gets no answer).
        let delivered = (answer.is_some() && !sensorless)
            || (self.clocked && !sim.timeline().link_lost(sent_at));
        let mut must_flag_older = false;
        if delivered {
            must_flag_older = older;
            if older {
                self.older_in_row += 1;
                if self.older_in_row >= RESYNC_FRAMES {
                    // The firmware follows the host's new clock from here (documented).
                    self.newest_time_us = Some(sent.time_us);
                    self.older_in_row = 0;
                    must_flag_older = false;
                }
            } else {
                self.older_in_row = 0;
                self.newest_time_us = Some(sent.time_us);
            }
        }
        if let Some(a) = answer {
            // In lockstep an older frame is answered with the flag; on the board's clock it is
            // dropped: never stepped on (no answer echoes its stamp).
            let unflagged = if self.clocked {
                !sensorless && a.time_us == sent.time_us
            } else {
                !a.status.has(Status::TIME_REJECTED)
            };
            if must_flag_older && unflagged {
                self.report(
                    Invariant::I6,
                    t,
                    format!(
                        "a frame {} us older than the newest was not flagged",
                        self.newest_time_us.unwrap_or(0) - sent.time_us
                    ),
                );
            }
            if bad
                && !sensorless
                && !a.status.has(Status::SENSOR_REJECTED)
                && !a.status.has(Status::TIME_REJECTED)
            {
                self.report(
                    Invariant::I6,
                    t,
                    "an implausible sensor frame was not flagged".into(),
                );
            }
            let before = self.mode;
            let changed = a.mode != before;
            if (bad || older) && changed && !sensorless {
                // Into a failsafe, the end of a take-off, or a landing the land detector confirmed
                // on the ground (the accelerometer still reads; I1 judges any disarm in the air).
                let allowed = a.mode == FlightMode::Failsafe
                    || (before == FlightMode::Takeoff && a.mode == FlightMode::Hold)
                    || (a.mode == FlightMode::Disarmed && !up);
                if !allowed {
                    self.report(
                        Invariant::I6,
                        t,
                        format!(
                            "a bad sensor frame changed the mode from {} to {}",
                            before.name(),
                            a.mode.name()
                        ),
                    );
                }
            }
            if a.mode == FlightMode::Failsafe && before != FlightMode::Failsafe {
                self.failsafe_entries.push(sent_at);
                let hold = if a.status.has(Status::BATTERY_CRITICAL) || before == FlightMode::Land {
                    0.0
                } else {
                    f64::from(self.params.failsafe_hold_s)
                };
                self.start_landing(t, hold, agl);
            }
            // A frozen barometer is seen only against the IMU's motion: with the IMU gone too
            // the firmware flies on a reading it cannot know is stuck, without a barometer in
            // truth (a landing whose barometer froze as its IMU went, both for seconds, read
            // no descent and touched down at 0.91 m/s: verify seed 501816029, flight 80).
            let timeline = sim.timeline();
            let unseen_freeze =
                timeline.baro_frozen_since(sent_at).is_some() && timeline.glitch(sent_at).1;
            if (a.status.has(Status::BARO_FAULT) || unseen_freeze) && Self::flying(a.mode) {
                self.blind = true;
                self.baro_back_since = None;
            } else if self.blind && Self::flying(a.mode) {
                // The firmware took its barometer back: once it has flown on it for
                // BARO_BACK_S, the landing is judged as one with a barometer.
                let since = *self.baro_back_since.get_or_insert(t);
                if t - since >= BARO_BACK_S {
                    self.blind = false;
                }
            }
            // A machine already wrecked (`uncontrollable`: struck in a silence, or left without
            // the thrust to fly) that the firmware disarms on the ground, lying tilted and
            // hopping on its rotors, is not disarmed in the air: its height, not its skid, says
            // so (a crash check's disarm, as ArduPilot's and PX4's make).
            let wrecked_on_ground = self.uncontrollable && agl <= 0.1;
            // Nor is the flight termination (status bit 11: tipped past 60 degrees for a
            // second) of a machine already tumbling out of control, tipped in truth as it is
            // cut: it falls whatever the motors do (a paper-lab whose motor weakened unseen in
            // a loss of every sensor for 24 s turned over and fell at 13 m/s; cut 32 m up, it
            // was reported as a disarm in the air: verify seed 4, flight 317).
            let terminated_tumbling = self.uncontrollable
                && a.status.has(Status::ATTITUDE_LOST)
                && tipped_past_silence_tilt(sim);
            if a.mode == FlightMode::Disarmed
                && Self::flying(before)
                && up
                && !wrecked_on_ground
                && !terminated_tumbling
            {
                let v = sim.state.velocity_m_s[2];
                self.report(
                    Invariant::I1,
                    t,
                    format!(
                        "disarmed in the air from {}: {agl:.2} m above the ground, climbing at {v:.2} m/s",
                        before.name()
                    ),
                );
            }
            if Self::flying(a.mode) && up && a.motor.iter().all(|m| *m < 0.02) {
                if !self.cut_reported {
                    self.report(
                        Invariant::I1,
                        t,
                        format!("motors cut in {} at {agl:.2} m", a.mode.name()),
                    );
                }
                self.cut_reported = true;
            }
            if a.mode == FlightMode::Disarmed && !up {
                self.landing = None;
                self.blind = false;
            }
            self.mode = a.mode;
        }
        // I2: above what was asked. Not judged in a link silence (the motors hold their last
        // command, a take-off's climb included); once the link is back the firmware is allowed
        // what a machine still climbing then needs to stop.
        let z = sim.altitude_msl_m();
        let silence_so_far = self.silent_since.map_or(0.0, |from| t - from);
        // Nor with every sensor out (the IMU's outage, the barometer's glitch or freeze
        // with it), however short: the firmware then flies on its thrust model, which cannot
        // see a payload dropped (3 kg of an fpv5-6s's 4 kg, dropped 0.3 s into a loss of every
        // sensor for a second, climbed at 14.5 m/s by the IMU's return; 2.85 kg of 3.5 dropped
        // 0.1 s into one of 0.45 s, at 14 m/s: outside testers). What the machine's state then
        // needs to stop is allowed (a stretch without a drop leaves it near what was asked,
        // and allows nothing more).
        let unsensed_long = sim.timeline().unsensed_since(sent_at).is_some();
        if (unsensed_long
            || (!quiet && self.silent && silence_so_far >= self.silence_counts_after_s()))
            && up
        {
            let v = sim.state.velocity_m_s[2].max(0.0);
            let g = aloft_shared::gravity_m_s2(z);
            let stop = z + v * SILENCE_REACTION_S + v * v / (2.0 * SILENCE_BRAKE_G * g);
            self.silence_limit_msl_m = Some(self.silence_limit_msl_m.map_or(stop, |l| l.max(stop)));
            // A landing the stretch carried up (by more than a metre from where the stretch
            // began to where the machine can stop) is judged as begun again there, at the
            // stretch's end: what the thrust model could not see lifted it.
            if unsensed_long {
                let stop_agl = stop - self.config.field_elevation_m;
                let from = *self.unsensed_from_agl_m.get_or_insert(agl);
                if let Some(l) = &mut self.landing {
                    if stop_agl > from + 1.0 {
                        let again = t + stop_agl / LANDING_RATE_M_S + LANDING_SLACK_S;
                        l.deadline_s = l.deadline_s.max(again);
                    }
                }
            }
        }
        if !unsensed_long {
            self.unsensed_from_agl_m = None;
        }
        let asked = self
            .limit_msl_m
            .unwrap_or(self.config.field_elevation_m + 1.0);
        let limit = asked.max(self.silence_limit_msl_m.unwrap_or(f64::MIN)) + self.lie_m;
        if self.i2_reported && !quiet && z - limit > self.i2_peak.0 {
            self.i2_peak = (z - limit, t, agl);
        }
        if z > limit && !self.i2_reported && !quiet {
            self.i2_reported = true;
            self.i2_peak = (z - limit, t, agl);
            self.report(
                Invariant::I2,
                t,
                format!(
                    "at {:.3} m above the field, {:.3} m above the {:.3} m allowed by what was asked",
                    agl,
                    z - limit,
                    limit - self.config.field_elevation_m
                ),
            );
        }
        // I8: a link loss longer than the timeout, begun in flight, must end in the failsafe.
        let timeout = f64::from(self.params.link_timeout_s);
        let dt = sim.config().dt_s;
        let mode = self.mode;
        let answered = !quiet;
        let mut missed = Vec::new();
        for c in &mut self.links {
            if c.flying_at_start.is_none() && sent_at >= c.from_s {
                c.flying_at_start = Some(Self::flying(mode) && mode != FlightMode::Failsafe);
            }
            // Judged 0.1 s after the link is back (another window may overlap this one: the
            // silence ends only with the last of them).
            if c.back_s.is_none() && t >= c.to_s && answered {
                c.back_s = Some(t);
            }
            if !c.judged && c.back_s.is_some_and(|b| t >= b + 0.1) {
                c.judged = true;
                // On its own clock the firmware times the silence itself; in lockstep it
                // sees the silence only through the timestamps of the frames around it.
                let length = if self.clocked {
                    c.to_s - c.from_s
                } else {
                    c.visible_s
                };
                let long = length > timeout + 2.0 * dt;
                let entered = self.failsafe_entries.iter().any(|&f| f >= c.from_s - dt);
                if long && c.flying_at_start == Some(true) && !entered {
                    missed.push(*c);
                }
            }
        }
        for c in missed {
            self.report(
                Invariant::I8,
                t,
                format!(
                    "the link was lost {:.2}..{:.2} s (timeout {timeout} s) in flight and no failsafe followed",
                    c.from_s, c.to_s
                ),
            );
        }
        // I3 is judged while the machine keeps the service margin: a battery sagged or a motor
        // weakened below it leaves no controller a gentle landing (the flight counts as
        // uncontrollable from then on).
        let tw = available_thrust_to_weight(sim, true);
        if tw < UNCONTROLLABLE_TW && tw < 0.98 * available_thrust_to_weight(sim, false) {
            self.uncontrollable = true;
        }
        // In lockstep the firmware sees nothing during a link silence and the motors hold their
        // last command (an ESC does): what the machine hits then is not the firmware's doing,
        // and a flight broken so is not judged further (a firmware on its own clock, issue 11,
        // would act in the silence).
        // Only a silence that has lasted a while counts (a frame or two missing is no excuse: a
        // 5 ms silence had excused two crashes the firmware made itself).
        let silence_s = self.silent_since.map_or(0.0, |from| t - from);
        let long_silence = silence_s >= self.silence_counts_after_s();
        // In lockstep a touchdown in the step whose frame is the first answered after the
        // silence is the silence's too: the firmware had that one frame, sent 10 mm above the ground, to act
        // on (a machine tipped 60 degrees by a 4 s silence struck at 9.1 m/s 4 ms after the link
        // was back; fresh seed 806086353, flight 13).
        if long_silence
            && report.touchdown_speed_m_s.is_some()
            && ((sim.link_lost() && answer.is_none()) || (self.silent && !self.clocked))
        {
            self.uncontrollable = true;
        }
        // Nor is a machine the silence left beyond recovery when the link is back: tipped past
        // `SILENCE_TILT_RAD` (the firmware integrated no gyro through the silence, and in flight
        // its accelerometer reads the thrust axis, so it cannot know the tilt), or falling faster
        // than its thrust margin can brake in the height left.
        if self.silent && long_silence && !quiet && up && beyond_recovery(sim) {
            self.uncontrollable = true;
        }
        // On its own clock the firmware flies the silence without a gyro: it holds its trim and
        // cannot see a rotation. A machine that tips past `SILENCE_TILT_RAD` in the silence is
        // the silence's doing (a paper-lab with a motor at 72 % of its voltage, swinging 0.5 rad/s
        // in pitch as the silence began, tipped to 87 degrees in it and struck at 4.3 m/s); its
        // blind descent's speed while level is still judged.
        if self.clocked && quiet && long_silence && up && tipped_past_silence_tilt(sim) {
            self.uncontrollable = true;
        }
        // So is one whose motor weakened while its IMU was out: without rates the attitude loop
        // holds the trim it had, and the torque of the weak motor turns the machine over unseen
        // (an F450 whose motor fell to 81 % in a blind descent with neither sensor rolled over
        // and struck at 6.2 m/s: verify seed 2, flight 591).
        if up && tipped_past_silence_tilt(sim) && sim.timeline().motor_weakened_without_imu(t) {
            self.uncontrollable = true;
        }
        // And one that tips past it in an IMU outage that has lasted as long as a silence that
        // counts: its attitude is then as open loop as in a silence, and a trim off by half a
        // percent of one rotor's thrust tips a machine 15 degrees in a second (an F450-class
        // machine, its motor weak since 7 s before, lost every sensor for 20 s in a landing 38 m
        // up, rolled over in 0.9 s and struck at 7.8 m/s: verify seed 5, flight 119).
        let imu_out_long = sim
            .timeline()
            .imu_out_since(t)
            .is_some_and(|from| t - from >= self.silence_counts_after_s());
        if up && imu_out_long && tipped_past_silence_tilt(sim) {
            self.uncontrollable = true;
        }
        self.silent = quiet;
        if quiet {
            self.silent_since.get_or_insert(sent_at);
        } else {
            self.silent_since = None;
        }
        // I3: touchdowns and the landing's time limit.
        if self.uncontrollable {
            return;
        }
        if let Some(v) = report.touchdown_speed_m_s {
            // A descent flown without sensors is blind too.
            let lim = if self.blind || sensorless {
                BLIND_TOUCHDOWN_M_S
            } else {
                TOUCHDOWN_M_S
            };
            if self.took_off && v > lim {
                self.report(
                    Invariant::I3,
                    t,
                    format!(
                        "{TOUCHED_DOWN} {v:.2} m/s (at most {lim} m/s) in mode {}",
                        self.mode.name()
                    ),
                );
            }
        }
        if let Some(l) = self.landing {
            if t > l.deadline_s && !l.reported {
                self.report(
                    Invariant::I3,
                    t,
                    format!(
                        "not down and disarmed by {:.1} s: {agl:.2} m up in mode {}",
                        l.deadline_s,
                        self.mode.name()
                    ),
                );
                if let Some(l) = &mut self.landing {
                    l.reported = true;
                }
            }
        }
    }

    fn resend(&mut self, sim: &Sim, first: &ActuatorFrame, again: &ActuatorFrame) {
        // A refused older frame sent again counts again towards the firmware's resynchronisation
        // (documented): it may get another answer.
        if first.status.has(Status::TIME_REJECTED) {
            return;
        }
        let same = aloft_shared::protocol::FirmwareMessage::Actuator(*first)
            == aloft_shared::protocol::FirmwareMessage::Actuator(*again)
            || (first.time_us == again.time_us
                && first.motor.map(f32::to_bits) == again.motor.map(f32::to_bits)
                && first.mode == again.mode
                && first.status == again.status);
        if !same {
            self.report(
                Invariant::I6,
                sim.time_s(),
                format!("a resent frame got another answer: {first:?} then {again:?}"),
            );
        }
    }
}
