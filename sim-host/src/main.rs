//! `sim-host`: the aloft command line.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use aloft_shared::atmosphere::{AtmosphereTable, Conditions, DensityModel, Isa};
use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use sim_host::airframes;
use sim_host::ara::{self, AraGrid, Method};
use sim_host::error::{Error, Result};
use sim_host::estimate::{self, EstimateQuery};
use sim_host::events::Timeline;
use sim_host::fly::FlightTrace;
use sim_host::link::LinkSpec;
use sim_host::output::{Cell, Format, Table};
use sim_host::scenario::{self, Scenario, Verdict};
use sim_host::sim::Sim;
use sim_host::spec::{self, ErrorLevel, FlightSpec, NoiseLevel, WorldSpec};

#[derive(Parser)]
#[command(
    name = "sim-host",
    version,
    about = "aloft: quadcopter altitude flight controller simulator and Altitude-Range-Analysis"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Attainable altitude over a grid of control voltage, payload, field elevation and ISA deviation.
    Ara(AraArgs),
    /// Fly the firmware: take off to a target, hold, land, over a link.
    Fly(Box<FlyArgs>),
    /// The firmware's onboard ceiling estimate for a machine on a field on a day.
    Estimate(EstimateArgs),
    /// Run host-in-the-loop scenario files and judge them; exit status 1 if any fails.
    Scenario(ScenarioArgs),
    /// The atmosphere as the firmware computes it (or the exact model).
    Atmosphere(AtmosphereArgs),
    /// Fit unknown model parameters (motor gain, mass, normalization, field elevations) to
    /// measured ceilings in a CSV file; print them with standard errors and residuals.
    Calibrate(CalibrateArgs),
    /// Reproduce the paper: Tables 2 and 3 from the simulator's physics with each cell's
    /// difference from the published one, Figs. 5, 6 and 7.
    Paper(PaperArgs),
    /// A seeded campaign of randomized closed-loop flights over the whole envelope, each watched
    /// for the safety invariants I1-I8 (docs/safety.md); failing flights are shrunk and saved as
    /// scenario files; exit status 1 on any violation.
    Verify(VerifyArgs),
    /// Merge the JSON reports of the shards of one `verify` campaign (`--shard K/N`) into the
    /// campaign's report; exit status 1 on more failing flights than allowed.
    Merge(MergeArgs),
}

#[derive(Args)]
struct PaperArgs {
    /// Density model the paper's unknowns are calibrated under (linear is what the tables imply,
    /// see docs/paper.md).
    #[arg(long, value_enum, default_value_t = DensityArg::Linear)]
    density: DensityArg,
    /// How each cell is solved: static (the ceiling solver) or dynamic (the full plant).
    #[arg(long, value_enum, default_value_t = Method::Static)]
    method: Method,
    /// Write tables.csv, calibration.csv and Figs. 5-7 (SVG and PNG) into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Args)]
struct CalibrateArgs {
    /// Measured points (CSV): voltage, payload_kg, and one of altitude_pct, ceiling_agl_m,
    /// ceiling_msl_m (empty where the machine cannot lift); optional location, table,
    /// field_elevation_m, isa_dev_k. Lines starting with # are comments.
    #[arg(
        long,
        required_unless_present = "thrust_stand",
        conflicts_with = "thrust_stand"
    )]
    points: Option<PathBuf>,
    /// A thrust-stand table (CSV) instead: throttle (0 to 1), voltage_v (the pack's), current_a
    /// (the pack's), rpm, thrust_n or thrust_g, optional density_kg_m3; fits a brushless motor
    /// (K_v, resistance, no-load current) and the propeller's C_T and C_Q for the airframe's
    /// rotor radius.
    #[arg(long = "thrust-stand")]
    thrust_stand: Option<PathBuf>,
    /// Air density of the stand's rows without density_kg_m3, kg/m^3, 0.01 to 2 (default the
    /// standard sea level's, 1.225).
    #[arg(long = "stand-density", default_value_t = aloft_shared::atmosphere::RHO0_KG_M3, hide_default_value = true, allow_hyphen_values = true)]
    stand_density: f64,
    /// With --thrust-stand: write the airframe with the fitted motor and propeller (the rest
    /// from --airframe) to this TOML file.
    #[arg(long, requires = "thrust_stand")]
    out: Option<PathBuf>,
    /// Airframe preset name or TOML file (its gain and mass are the starting values).
    #[arg(long, default_value = "paper-lab")]
    airframe: String,
    /// Density models to fit, comma-separated, or `all`.
    #[arg(long, default_value = "isa")]
    density: String,
    /// Parameters to fit, comma-separated: speed_per_volt, mass_kg, norm_m, field:LOCATION
    /// (default: speed_per_volt, norm_m for percentages, and the field of every location after
    /// the first).
    #[arg(long)]
    fit: Option<String>,
    /// Hold a parameter at a value (NAME=VALUE, repeatable); the first location's field is 0
    /// unless set.
    #[arg(long = "set")]
    set: Vec<String>,
    /// Reject the worst point while it lies beyond this many robust standard deviations
    /// (0: keep all; at most 100).
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    reject: f64,
    /// Sea-level pressure (QNH), Pa.
    #[arg(long = "qnh", default_value_t = 101_325.0, allow_hyphen_values = true)]
    qnh_pa: f64,
    /// Output format (csv: the summary, parameter and residual tables, separated by a blank line).
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Args)]
struct ScenarioArgs {
    /// Scenario files (TOML).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Link to the firmware: in-process, qemu (one emulator per scenario, in parallel), or
    /// serial:PATH[@BAUD] (one board: the scenarios run one after another).
    #[arg(long, default_value = "in-process")]
    link: String,
    /// Firmware ELF for the qemu link (default: the workspace's release board binary).
    #[arg(long)]
    firmware: Option<PathBuf>,
    /// Write a JUnit XML report here.
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Set a firmware parameter in every scenario after its own (NAME=VALUE, repeatable).
    #[arg(long = "param")]
    params: Vec<String>,
    /// Scenarios flown at once (default: one per core).
    #[arg(long, allow_hyphen_values = true, value_parser = whole::<usize>)]
    jobs: Option<usize>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Write the flight's per-step CSV log here (the columns of `fly --log`; one scenario file
    /// only).
    #[arg(long)]
    log: Option<PathBuf>,
}

#[derive(Args)]
struct VerifyArgs {
    /// Flights to fly (1 to 1,000,000).
    #[arg(long, default_value_t = 1000, allow_hyphen_values = true, value_parser = whole::<u64>)]
    flights: u64,
    /// Seed of the campaign (0 to 2^64 - 1): the same seed flies the same flights.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true, value_parser = whole::<u64>)]
    seed: u64,
    /// Number of the first flight: flight N of a seed is the same flight whatever the others,
    /// so `--first N --flights 1` flies it alone.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = whole::<u64>)]
    first: u64,
    /// Fly only this airframe (preset or file); default: the f450-3s and paper-lab presets and
    /// randomized airframes.
    #[arg(long)]
    airframe: Option<String>,
    /// Link: in-process, or qemu (each flight also flown in-process; their frames must be equal
    /// bit for bit).
    #[arg(long, default_value = "in-process")]
    link: String,
    /// Firmware ELF for the qemu link (default: the workspace's release board binary).
    #[arg(long)]
    firmware: Option<PathBuf>,
    /// Flights at once (default: one per core; at most 256).
    #[arg(long, allow_hyphen_values = true, value_parser = whole::<usize>)]
    jobs: Option<usize>,
    /// Write a JUnit XML report here (one test case per invariant, one per failing flight).
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Save each failing flight here, shrunk, as a scenario file.
    #[arg(long)]
    save_failures: Option<PathBuf>,
    /// Report and save each failing flight as it was drawn, not shrunk (a flight whose shrunk
    /// version fails another way, or to study the whole flight).
    #[arg(long)]
    no_shrink: bool,
    /// Exit 0 while at most this many flights fail (a ratchet for CI while known violations
    /// remain open: more failing flights than this is a regression); default 0.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = whole::<usize>)]
    allow_failing: usize,
    /// Fly only shard K of N of the campaign (flight `first + j` when `j mod N = K - 1`), for
    /// a CI matrix or a job array; `sim-host merge` joins the shards' JSON reports.
    #[arg(long, default_value = "1/1")]
    shard: String,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Args)]
struct MergeArgs {
    /// The JSON reports of `verify --shard K/N --format json`, one per shard (1 to N); or the
    /// shards of `ara --shard K/N --format json`, merged into the grid's table.
    #[arg(required = true)]
    reports: Vec<PathBuf>,
    /// Exit 0 while at most this many flights fail (default: what the shards allowed).
    #[arg(long, allow_hyphen_values = true, value_parser = whole::<u64>)]
    allow_failing: Option<u64>,
    /// Write a JUnit XML report here (one test case per invariant, one per failing flight).
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Args)]
struct EstimateArgs {
    #[command(flatten)]
    machine: MachineArgs,
    /// Battery capacity, A h, for the endurance columns (hover_endurance_min at the field,
    /// service_endurance_min at the service ceiling; empty without it). The hover current and
    /// power are the host's propulsion model's at --battery-voltage, without the pack's sag.
    #[arg(long = "battery-capacity-ah", allow_hyphen_values = true)]
    battery_capacity_ah: Option<f64>,
    /// Share of the capacity that may be drawn, above 0 and at most 1.
    #[arg(long, default_value_t = 0.8, allow_hyphen_values = true)]
    usable: f64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

/// The machine on its field on its day: what `fly` and `estimate` share.
#[derive(Args)]
struct MachineArgs {
    /// Airframe preset name or TOML file.
    #[arg(long, default_value = "f450-3s")]
    airframe: String,
    /// Payload, kg.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    payload: f64,
    /// Field elevation, m above mean sea level.
    #[arg(
        long = "field-elevation",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    field_elevation: f64,
    #[command(flatten)]
    day: Day,
    /// Battery voltage, V (default: the airframe's nominal voltage).
    #[arg(long = "battery-voltage", allow_hyphen_values = true)]
    battery_voltage: Option<f64>,
}

#[derive(Args)]
struct Day {
    /// ISA temperature deviation, K.
    #[arg(long = "isa-dev", default_value_t = 0.0, allow_hyphen_values = true)]
    isa_dev_k: f64,
    /// Sea-level pressure (QNH), Pa.
    #[arg(long = "qnh", default_value_t = 101_325.0, allow_hyphen_values = true)]
    qnh_pa: f64,
}

impl Day {
    fn conditions(&self) -> Result<Conditions> {
        let qnh = spec::QNH.check(self.qnh_pa)?;
        let dev = spec::ISA_DEV.check(self.isa_dev_k)?;
        Ok(Conditions::new(qnh, dev).map_err(spec::Invalid::from_atmosphere(qnh))?)
    }
}

#[derive(Args)]
struct AraArgs {
    /// Airframe preset name or TOML file.
    #[arg(long, default_value = "paper-lab")]
    airframe: String,
    /// Control voltages, V: a,b,c or start:stop:step, each 0 to the motors' maximum (default:
    /// 1:5:1 for paper-lab, else 20..100 % of the maximum); at most 100,000 values.
    #[arg(long, allow_hyphen_values = true)]
    voltages: Option<String>,
    /// Throttles instead of voltages: shares 0 to 1 of the motors' maximum voltage.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "voltages")]
    throttles: Option<String>,
    /// Payloads, kg, each 0 to 100 (a,b,c or start:stop:step).
    #[arg(long, default_value = "0.5,0.75,1.0", allow_hyphen_values = true)]
    payloads: String,
    /// Field elevations, m above mean sea level, each -500 to 20000.
    #[arg(
        long = "field-elevations",
        default_value = "0",
        allow_hyphen_values = true
    )]
    field_elevations: String,
    /// ISA temperature deviations, K.
    #[arg(long = "isa-dev", default_value = "0", allow_hyphen_values = true)]
    isa_dev: String,
    /// Sea-level pressure (QNH), Pa.
    #[arg(long = "qnh", default_value_t = 101_325.0, allow_hyphen_values = true)]
    qnh_pa: f64,
    /// Density model.
    #[arg(long, value_enum, default_value_t = DensityArg::Isa)]
    density: DensityArg,
    /// Thrust/weight that defines the service ceiling, above 1 and at most 3.
    #[arg(long = "service-margin", default_value_t = aloft_shared::ceiling::DEFAULT_SERVICE_MARGIN, allow_hyphen_values = true)]
    service_margin: f64,
    /// Solution method: static (the ceiling solver) or dynamic (the full plant, from rest on the
    /// field, the command held until the climb stops).
    #[arg(long, value_enum, default_value_t = Method::Static)]
    method: Method,
    /// Also draw the ARA chart (ceiling against voltage, like the paper's Fig. 7) into this
    /// .svg or .png file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Battery capacity, A h, for the endurance columns (hover_endurance_min at the field,
    /// service_endurance_min at the service ceiling; empty without it). The hover columns
    /// take the pack at the motors' top voltage, without its sag.
    #[arg(long = "battery-capacity-ah", allow_hyphen_values = true)]
    battery_capacity_ah: Option<f64>,
    /// Share of the capacity that may be drawn, above 0 and at most 1.
    #[arg(long, default_value_t = 0.8, allow_hyphen_values = true)]
    usable: f64,
    /// Solve only shard K of N of the grid (cell j of the grid order when j mod N = K - 1);
    /// with --format json it writes the shard for `sim-host merge`, which puts the grid's
    /// table together.
    #[arg(long)]
    shard: Option<String>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

/// The board's loop rate in a real-time flight (`fly --realtime`), Hz.
const REALTIME_LOOP_HZ: u16 = 1_000;

#[derive(Args)]
struct FlyArgs {
    #[command(flatten)]
    machine: MachineArgs,
    /// Link to the firmware: in-process, qemu, or serial:PATH[@BAUD] (a real board; 921600 baud
    /// by default).
    #[arg(long, default_value = "in-process")]
    link: String,
    /// Target altitude above the field, m.
    #[arg(
        long = "target-alt",
        default_value_t = 10.0,
        allow_hyphen_values = true
    )]
    target_alt: f64,
    /// Time from take-off to the land command, s.
    #[arg(long, default_value_t = 15.0, allow_hyphen_values = true)]
    duration: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 1, allow_hyphen_values = true, value_parser = whole::<u64>)]
    seed: u64,
    /// Switch all sensor noise off.
    #[arg(long = "no-noise")]
    no_noise: bool,
    /// Sensor bias, lag and quantization: none or typical (datasheet values, sim-host/src/sensors.rs).
    #[arg(long = "sensor-errors", value_enum, default_value_t = ErrorLevel::None)]
    sensor_errors: ErrorLevel,
    /// Steady wind, m/s: EAST,NORTH,UP, each component in the range.
    #[arg(long, default_value = "0,0,0", allow_hyphen_values = true)]
    wind: String,
    /// Dryden gusts of this intensity, m/s of wind at 20 ft (7.7 light, 15.4 moderate, 23.2
    /// severe).
    #[arg(long, allow_hyphen_values = true)]
    gusts: Option<f64>,
    /// Write every step to this CSV file.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Draw altitude, climb rate and thrust against time (true and estimated) into this .svg
    /// or .png file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Firmware ELF for the qemu link (default: the workspace's release board binary).
    #[arg(long)]
    firmware: Option<PathBuf>,
    /// Something that happens in flight (repeatable; times in s from the start, take-off at
    /// 1.5 s): payload-drop@T:KG, link-loss@T1..T2, baro-freeze@T1..T2, baro-offset@T1..T2:PA,
    /// baro-spikes@T1..T2:PA:EVERY_S, battery-sag@T:VOLTS[:OVER_S], motor-weak@T:MOTOR:FACTOR,
    /// time-shift@T:SECONDS, resend@T:COUNT, sensor-glitch@T1..T2:baro|imu|battery|all.
    /// Faults do not heal: a motor weakened twice keeps the lower factor, a battery sagged
    /// twice the lower voltage.
    #[arg(long = "event", allow_hyphen_values = true)]
    events: Vec<String>,
    /// A command sent at a time besides the flight's own (repeatable): arm@T, disarm@T, land@T,
    /// takeoff@T:ALT, set-altitude@T:ALT, param@T:NAME=VALUE, clock@T:LOOP_HZ (0 puts the board
    /// back in lockstep, 50 to 2,000 Hz on its own clock; the firmware refuses any other rate,
    /// `OutOfRange`, and any clock command while armed, `NotDisarmed`; on a board link only
    /// with --realtime).
    #[arg(long = "command", allow_hyphen_values = true)]
    commands: Vec<String>,
    /// Fly on a LiPo battery of this capacity, A h, that the motors drain (open-circuit voltage
    /// against charge, sag under load); without it the battery holds --battery-voltage.
    #[arg(long = "battery-capacity-ah", allow_hyphen_values = true)]
    battery_capacity_ah: Option<f64>,
    /// Internal resistance of that battery, ohm (default 0.02; needs --battery-capacity-ah).
    #[arg(long = "battery-resistance-ohm", allow_hyphen_values = true)]
    battery_resistance_ohm: Option<f64>,
    /// Its state of charge at take-off (default 1; needs --battery-capacity-ah).
    #[arg(long = "battery-charge", allow_hyphen_values = true)]
    battery_charge: Option<f64>,
    /// Payload the firmware is told, kg, if not the true one (to test the hover-thrust estimator).
    #[arg(long = "told-payload", allow_hyphen_values = true)]
    told_payload: Option<f64>,
    /// Run the firmware on its own clock (`Clock` command; one tick a frame, at the control
    /// rate, 50 to 2000 Hz) instead of in lockstep: in a link silence it acts on its own.
    #[arg(long = "board-clock", conflicts_with = "realtime")]
    board_clock: bool,
    /// Fly a board in real time, hardware-in-the-loop: the firmware on its own clock (a
    /// 1000 Hz loop), the plant paced to the wall clock at RATE_HZ sensor frames a second
    /// (default 250; it is the control rate, in place of --rate-hz), frames sent without
    /// waiting for answers. Needs --link qemu or serial:PATH. Reports late steps, frames the
    /// board never stepped on, and the board's loop jitter.
    #[arg(
        long = "realtime",
        num_args = 0..=1,
        default_missing_value = "250",
        value_name = "RATE_HZ",
        conflicts_with = "rate_hz"
    )]
    realtime: Option<f64>,
    /// Print the board's own log lines (start-up, mode changes, failsafes, refused commands;
    /// `defmt`, decoded with the firmware ELF's table) on stderr as they come, each with the
    /// host's time of the last frame sent. Needs --link qemu.
    #[arg(long = "firmware-log")]
    firmware_log: bool,
    /// Longest landing after the land command, s.
    #[arg(
        long = "landing-timeout",
        default_value_t = 120.0,
        allow_hyphen_values = true
    )]
    landing_timeout: f64,
    /// A firmware parameter set before arming (repeatable): NAME=VALUE, by the names and
    /// ranges of docs/wire-format.md.
    #[arg(long = "param", allow_hyphen_values = true)]
    params: Vec<String>,
    /// Control (and simulation) rate, Hz: one sensor frame a step.
    #[arg(long = "rate-hz", default_value_t = 1000.0, allow_hyphen_values = true)]
    rate_hz: f64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Args)]
struct AtmosphereArgs {
    /// Lowest altitude, m (-500 to 20000).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    from: f64,
    /// Highest altitude, m (-500 to 20000, at least --from).
    #[arg(long, default_value_t = 20_000.0, allow_hyphen_values = true)]
    to: f64,
    /// Step, m.
    #[arg(long, default_value_t = 1_000.0, allow_hyphen_values = true)]
    step: f64,
    /// Use the exact f64 model instead of the firmware's table.
    #[arg(long)]
    exact: bool,
    #[command(flatten)]
    day: Day,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

/// A density model by name, for `clap`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum DensityArg {
    /// Sea-level density at every height.
    Fixed,
    /// Density falling linearly with height (what the paper's tables imply).
    Linear,
    /// An exponential atmosphere.
    Exponential,
    /// The International Standard Atmosphere of the day.
    Isa,
}

impl From<DensityArg> for DensityModel {
    fn from(d: DensityArg) -> Self {
        match d {
            DensityArg::Fixed => DensityModel::Fixed,
            DensityArg::Linear => DensityModel::Linear,
            DensityArg::Exponential => DensityModel::Exponential,
            DensityArg::Isa => DensityModel::Isa,
        }
    }
}

fn density_model(name: &str) -> Result<DensityModel> {
    DensityModel::from_name(name).ok_or_else(|| Error::Option {
        option: "density",
        reason: format!("'{name}' is not a density model (fixed, linear, exponential, isa)"),
    })
}

/// Runs the safety campaign; the report and whether no flight failed.
fn run_verify(a: VerifyArgs) -> Result<(String, bool)> {
    use sim_host::report::{Head, Report};
    use sim_host::verify::{self, Campaign};
    if !(1..=1_000_000).contains(&a.flights) {
        return Err(Error::Option {
            option: "flights",
            reason: format!("{} flights: 1 to 1,000,000", a.flights),
        });
    }
    // The last flight flown is `first + flights - 1`, which may be the last number there is.
    if a.first.checked_add(a.flights - 1).is_none() {
        return Err(Error::Option {
            option: "first",
            reason: format!(
                "flights {} to {} + {} - 1 run past the last flight number {}",
                a.first,
                a.first,
                a.flights,
                u64::MAX
            ),
        });
    }
    let jobs = match a.jobs {
        Some(j) if !(1..=256).contains(&j) => {
            return Err(Error::Option {
                option: "jobs",
                reason: format!("{j} flights at once: 1 to 256"),
            })
        }
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let link = LinkSpec::parse(&a.link, a.firmware.as_deref())?;
    if matches!(link, LinkSpec::Serial(..)) {
        return Err(Error::Option {
            option: "link",
            reason: "verify flies in-process or on QEMU (a serial board cannot be reset between flights)".into(),
        });
    }
    let airframe = match &a.airframe {
        Some(spec) => {
            let named = airframes::resolve(spec)?;
            // A file is written into each saved flight, so the saved files stand alone.
            let name = if airframes::is_preset(spec) {
                named.name.clone()
            } else {
                String::new()
            };
            Some((name, named.airframe))
        }
        None => None,
    };
    if let Some(path) = &a.junit {
        // Found out now, not after the campaign: the report's file must be writable.
        std::fs::write(path, "").map_err(|source| Error::Option {
            option: "junit",
            reason: format!("{}: {source}", path.display()),
        })?;
    }
    let shard = sim_host::report::Shard::parse(&a.shard)?;
    let campaign = Campaign {
        flights: a.flights,
        first: a.first,
        seed: a.seed,
        airframe,
        link,
        jobs,
        save_failures: a.save_failures.clone(),
        shrink: !a.no_shrink,
        shard,
    };
    let bar = sim_host::progress::Progress::new(shard.count(a.flights) as usize, "flights");
    let started = std::time::Instant::now();
    let results = verify::run(&campaign, &|| bar.tick())?;
    drop(bar);
    let report = Report::of(
        &Head {
            seed: a.seed,
            link: a.link.clone(),
            airframe: a.airframe.clone(),
            first: a.first,
            campaign_flights: a.flights,
            shard,
            allowed_failing: a.allow_failing as u64,
            wall_time_s: started.elapsed().as_secs_f64(),
        },
        &results,
    );
    if let Some(path) = &a.junit {
        write_file(path, &report.junit())?;
    }
    // A campaign in which no flight left the ground tested nothing in the air: refusals pass
    // I5, and a gate on such a campaign would pass whatever the controller does in flight (an
    // outside tester: an airframe the firmware refuses, 20 of 20 refused, exit 0).
    let flew = report
        .flights
        .saturating_sub(report.refused_to_arm)
        .saturating_sub(report.errors);
    if report.flights > 0 && flew == 0 {
        eprintln!(
            "sim-host: warning: no flight flew: {} of {} refused to arm and {} errors; the campaign tested nothing in the air",
            report.refused_to_arm, report.flights, report.errors
        );
        return Ok((report.render(a.format), false));
    }
    Ok((report.render(a.format), report.ok()))
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Merges the shards' reports of one campaign; the report and whether it is within its ratchet.
fn run_merge(a: MergeArgs) -> Result<(String, bool)> {
    use sim_host::report::Report;
    let mut reports = Vec::with_capacity(a.reports.len());
    let mut shards = Vec::new();
    for path in &a.reports {
        let text = sim_host::error::read_text(path, 1 << 30, "a campaign report or ARA shard")?;
        // An ARA shard names its kind; a campaign report does not.
        let kind = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("kind").and_then(|k| k.as_str()).map(String::from));
        if kind.as_deref() == Some(ara::SHARD_KIND) {
            let shard: ara::AraShard = serde_json::from_str(&text).map_err(|e| Error::Report {
                file: path.display().to_string(),
                reason: format!("not a shard of `ara --shard K/N --format json`: {e}"),
            })?;
            shards.push((path.display().to_string(), shard));
            continue;
        }
        let report: Report = serde_json::from_str(&text).map_err(|e| Error::Report {
            file: path.display().to_string(),
            reason: format!("neither a report of `verify --format json` nor a shard of `ara --shard K/N --format json`: {e}"),
        })?;
        reports.push((path.display().to_string(), report));
    }
    if !shards.is_empty() {
        if !reports.is_empty() {
            return Err(Error::Option {
                option: "reports",
                reason: "mix campaign reports and ARA shards; merge each kind on its own".into(),
            });
        }
        if a.junit.is_some() || a.allow_failing.is_some() {
            return Err(Error::Option {
                option: "junit",
                reason: "--junit and --allow-failing are for campaign reports, not ARA shards"
                    .into(),
            });
        }
        return Ok((ara::AraShard::merge(&shards)?.render(a.format, false), true));
    }
    let merged = Report::merge(&reports, a.allow_failing)?;
    if let Some(path) = &a.junit {
        write_file(path, &merged.junit())?;
    }
    Ok((merged.render(a.format), merged.ok()))
}

fn run_paper(a: PaperArgs) -> Result<String> {
    use sim_host::paper;
    let density = DensityModel::from(a.density);
    if density == DensityModel::Fixed {
        return Err(Error::Option {
            option: "density",
            reason:
                "fixed: at a fixed density thrust does not fall with height, so a machine that \
                     lifts climbs for ever and the tables have no ceiling to reproduce; use linear \
                     (what the tables imply), exponential or isa"
                    .into(),
        });
    }
    let method = a.method;
    let cal = paper::calibrate(density)?;
    let cells = paper::tables(&cal, method)?;
    let table = paper::table(&cells);
    if let Some(dir) = &a.out {
        let io = |path: PathBuf| move |source| Error::Io { path, source };
        if dir.exists() && !dir.is_dir() {
            return Err(Error::Option {
                option: "out",
                reason: format!("{} is a file, not a folder", dir.display()),
            });
        }
        std::fs::create_dir_all(dir).map_err(io(dir.clone()))?;
        let csv = dir.join("tables.csv");
        std::fs::write(&csv, table.render(Format::Csv, false)).map_err(io(csv.clone()))?;
        let cal_csv = dir.join("calibration.csv");
        let fits = [cal.fit.clone()];
        let text = [
            sim_host::calibrate::params_table(&fits),
            sim_host::calibrate::residuals_table(&cal.published, &fits),
        ]
        .map(|t| t.render(Format::Csv, false))
        .join("\n");
        std::fs::write(&cal_csv, text).map_err(io(cal_csv.clone()))?;
        let figures = [
            ("fig5", paper::fig5(&cal)),
            ("fig6", paper::fig6(&cal)),
            ("fig7", paper::fig7(&cal, &cells)?),
        ];
        for (name, chart) in &figures {
            for ext in ["svg", "png"] {
                let path = dir.join(format!("{name}.{ext}"));
                sim_host::plot::write("out", &path, std::slice::from_ref(chart))?;
            }
        }
    }
    let mut text = table.render(a.format, false);
    if matches!(a.format, Format::Table | Format::Markdown) {
        let [(max, median), (max_ok, median_ok)] = paper::differences(&cells);
        let p = |n: &str| cal.fit.params.iter().find(|x| x.param.name() == n);
        let show = |n: &str, unit: &str| {
            p(n).map_or(String::new(), |x| match x.std_error {
                Some(se) => format!("{n} = {:.3} +- {se:.3} {unit}", x.value),
                None => format!("{n} = {:.3} {unit}", x.value),
            })
        };
        text.push_str(&format!(
            "\ncalibrated under the {} density model: {}, {}, {} (location 1 is the datum)\n\
             published - simulated: largest {max:.2}, median {median:.2} points; without the flagged cells: largest {max_ok:.2}, median {median_ok:.2}\n\
             flagged: {}\n",
            density.name(),
            show("speed_per_volt", "rad/s per V"),
            show("norm_m", "m"),
            show("field:2", "m"),
            {
                let f: Vec<String> = cells
                    .iter()
                    .filter(|c| c.flag.is_some())
                    .map(|c| format!("Table {} {} V {} kg", c.table, c.voltage, c.payload_kg))
                    .collect();
                if f.is_empty() { "none".to_string() } else { f.join(", ") }
            }
        ));
    }
    Ok(text)
}

/// `calibrate --thrust-stand`: the motor and propeller fitted to a stand's table.
fn run_stand_fit(a: &CalibrateArgs, path: &std::path::Path) -> Result<String> {
    use sim_host::stand;
    let frame = airframes::resolve(&a.airframe)?;
    if !(0.01..=2.0).contains(&a.stand_density) {
        return Err(Error::Option {
            option: "stand-density",
            reason: format!(
                "{} kg/m^3 is outside 0.01 to 2",
                spec::show(a.stand_density)
            ),
        });
    }
    // What the ceiling fit reads means nothing here: refuse it rather than ignore it.
    let unused = [
        ("fit", a.fit.is_some()),
        ("set", !a.set.is_empty()),
        ("density", a.density != "isa"),
        ("reject", a.reject != 4.0),
        ("qnh", a.qnh_pa != 101_325.0),
    ];
    if let Some((option, _)) = unused.iter().find(|(_, given)| *given) {
        return Err(Error::Option {
            option,
            reason: "is for --points (a ceiling fit), not --thrust-stand".into(),
        });
    }
    let origin = path.display().to_string();
    if let Some(out) = &a.out {
        let same = |p: &std::path::Path| std::fs::canonicalize(p).ok();
        if out == path || (same(out).is_some() && same(out) == same(path)) {
            return Err(Error::Option {
                option: "out",
                reason: format!("{} is the stand's table itself", out.display()),
            });
        }
    }
    let rows = stand::read_stand(path, a.stand_density)?;
    let top = rows
        .iter()
        .map(|r| r.throttle * r.voltage_v)
        .fold(0.0, f64::max);
    if top > frame.airframe.motor.max_voltage_v * 1.001 {
        eprintln!(
            "sim-host: warning: the stand drove the motor at up to {top:.2} V, above the {} \
             airframe's motor.max_voltage_v = {} V, which the fitted airframe keeps (give \
             --airframe of the stand's pack)",
            a.airframe, frame.airframe.motor.max_voltage_v
        );
    }
    let fit = stand::fit(&rows, frame.airframe.rotor.radius_m, &origin)?;
    let airframe = fit.airframe(&frame.airframe);
    airframe.validate().map_err(|e| Error::Airframe {
        origin: format!("the fit of {origin}"),
        reason: e.to_string(),
    })?;
    if let Some(out) = &a.out {
        let text = toml::to_string(&airframe).map_err(|e| Error::Airframe {
            origin: out.display().to_string(),
            reason: e.to_string(),
        })?;
        let head = format!(
            "# Fitted by `sim-host calibrate --thrust-stand {origin}` ({} rows) on the {} airframe.\n",
            rows.len(),
            a.airframe
        );
        std::fs::write(out, head + &text).map_err(|e| Error::Io {
            path: out.clone(),
            source: e,
        })?;
    }
    let (params, residuals) = fit.tables();
    Ok(render_sections(
        &[
            ("Parameters", params),
            ("Residuals (measured - model)", residuals),
        ],
        a.format,
    ))
}

fn run_calibrate(a: CalibrateArgs) -> Result<String> {
    use sim_host::calibrate::{self, Param, Setup};
    let points = match (&a.points, &a.thrust_stand) {
        (_, Some(stand)) => return run_stand_fit(&a, stand),
        (Some(_), None) if a.stand_density != aloft_shared::atmosphere::RHO0_KG_M3 => {
            return Err(Error::Option {
                option: "stand-density",
                reason: "is for --thrust-stand, not --points".into(),
            })
        }
        (Some(p), None) => p.clone(),
        (None, None) => {
            return Err(Error::Option {
                option: "points",
                reason: "give --points or --thrust-stand".into(),
            })
        }
    };
    let frame = airframes::resolve(&a.airframe)?;
    let set = calibrate::read_points(&points)?;
    let densities = if a.density == "all" {
        DensityModel::ALL.to_vec()
    } else {
        a.density
            .split(',')
            .map(|d| density_model(d.trim()))
            .collect::<Result<Vec<_>>>()?
    };
    let free = a
        .fit
        .as_deref()
        .map(|s| s.split(',').map(Param::parse).collect::<Result<Vec<_>>>())
        .transpose()?;
    let mut fixed = Vec::new();
    for spec in &a.set {
        let bad = |reason: String| Error::Option {
            option: "set",
            reason: format!("'{spec}': {reason}"),
        };
        let (name, value) = split_assignment("set", spec)?;
        let value: f64 = value
            .trim()
            .parse()
            .map_err(|_| bad(format!("'{value}' is not a number")))?;
        let param = Param::parse(name).map_err(|e| match e {
            Error::Option { reason, .. } => bad(reason),
            other => other,
        })?;
        // Held values are checked as the airframe and the world check theirs.
        let mut a = frame.airframe;
        let checked = match &param {
            Param::MassKg => {
                a.mass_kg = value;
                a.validate().map_err(|e| e.to_string())
            }
            Param::SpeedPerVolt => {
                a.motor.speed_per_volt = value;
                a.validate().map_err(|e| e.to_string())
            }
            Param::NormM if value.is_finite() && value > 0.0 => Ok(()),
            Param::NormM => Err(format!("{value} m must be a positive altitude")),
            Param::Field(_) => spec::FIELD_ELEVATION
                .check(value)
                .map(|_| ())
                .map_err(|e| e.reason),
        };
        checked.map_err(bad)?;
        fixed.push((param, value));
    }
    if let Some(first) = set.locations.first() {
        let datum = Param::Field(first.clone());
        let named = |p: &Param| {
            fixed.iter().any(|(f, _)| f == p) || free.as_ref().is_some_and(|f| f.contains(p))
        };
        if !named(&datum) && set.points.iter().any(|p| p.field_m.is_none()) {
            fixed.push((datum, 0.0));
        }
    }
    if !(0.0..=100.0).contains(&a.reject) {
        return Err(Error::Option {
            option: "reject",
            reason: format!("{} is outside 0 to 100", a.reject),
        });
    }
    let fits = densities
        .iter()
        .map(|&density| {
            calibrate::fit(
                &set,
                &Setup {
                    airframe: frame.airframe,
                    density,
                    qnh_pa: a.qnh_pa,
                    free: free.clone(),
                    fixed: fixed.clone(),
                    reject_sigma: a.reject,
                },
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let tables = [
        ("Fits", calibrate::summary_table(&set, &fits)),
        ("Parameters", calibrate::params_table(&fits)),
        (
            "Residuals (measured - model)",
            calibrate::residuals_table(&set, &fits),
        ),
    ];
    Ok(render_sections(&tables, a.format))
}

/// Several tables as one output: headed sections for people, blank-line separated CSV, one
/// JSON object keyed by the section names in snake case.
fn render_sections(tables: &[(&str, Table)], format: Format) -> String {
    match format {
        Format::Json => {
            let mut map = serde_json::Map::new();
            for (name, t) in tables {
                let key = name.split(' ').next().unwrap_or(name).to_ascii_lowercase();
                let value: serde_json::Value =
                    serde_json::from_str(&t.render(Format::Json, false)).unwrap_or_default();
                map.insert(key, value);
            }
            let mut s =
                serde_json::to_string_pretty(&serde_json::Value::Object(map)).unwrap_or_default();
            s.push('\n');
            s
        }
        Format::Csv => tables
            .iter()
            .map(|(_, t)| t.render(Format::Csv, false))
            .collect::<Vec<_>>()
            .join("\n"),
        Format::Table | Format::Markdown => tables
            .iter()
            .map(|(name, t)| {
                let head = if format == Format::Markdown {
                    format!("### {name}\n\n")
                } else {
                    format!("{name}\n")
                };
                format!("{head}{}", t.render(format, false))
            })
            .collect::<Vec<_>>()
            .join("\n"),
    }
}

/// The battery of the endurance columns, its capacity and usable share checked.
fn endurance_battery(
    capacity_ah: Option<f64>,
    usable: f64,
) -> Result<Option<ara::EnduranceBattery>> {
    if !(usable > 0.0 && usable <= 1.0) {
        return Err(Error::Option {
            option: "usable",
            reason: format!("{} must be above 0 and at most 1", spec::show(usable)),
        });
    }
    if capacity_ah.is_none() && usable != 0.8 {
        eprintln!(
            "sim-host: warning: --usable has no effect without --battery-capacity-ah (the \
             endurance columns stay empty)"
        );
    }
    capacity_ah
        .map(|c| {
            Ok(ara::EnduranceBattery {
                capacity_ah: spec::BATTERY_CAPACITY.check(c)?,
                usable,
            })
        })
        .transpose()
}

fn run_ara(a: AraArgs) -> Result<String> {
    let frame = airframes::resolve(&a.airframe)?;
    let method = a.method;
    let vmax = frame.airframe.motor.max_voltage_v;
    let voltages = match (&a.voltages, &a.throttles) {
        (_, Some(t)) => ara::parse_list("throttles", t, (0.0, 1.0))?
            .into_iter()
            .map(|x| ara::tidy(x * vmax))
            .collect(),
        (Some(s), None) => ara::parse_list("voltages", s, (0.0, vmax))?,
        (None, None) if a.airframe == "paper-lab" => vec![1.0, 2.0, 3.0, 4.0, 5.0],
        (None, None) => (1..=5).map(|k| ara::tidy(vmax * 0.2 * k as f64)).collect(),
    };
    if !(1.0..=3.0).contains(&a.service_margin) || a.service_margin == 1.0 {
        return Err(Error::Option {
            option: "service-margin",
            reason: format!("{} must be in (1, 3]", spec::show(a.service_margin)),
        });
    }
    let density = DensityModel::from(a.density);
    if density == DensityModel::Fixed && (a.isa_dev.trim() != "0" || a.qnh_pa != 101_325.0) {
        eprintln!(
            "sim-host: warning: --isa-dev and --qnh have no effect with --density fixed (sea-level \
             density everywhere)"
        );
    }
    let grid = AraGrid {
        voltages,
        payloads_kg: ara::parse_list(
            "payloads",
            &a.payloads,
            (0.0, aloft_shared::airframe::MAX_PAYLOAD_KG),
        )?,
        field_elevations_m: ara::parse_list(
            "field-elevations",
            &a.field_elevations,
            (
                aloft_shared::atmosphere::MIN_ALTITUDE_M,
                aloft_shared::atmosphere::MAX_ALTITUDE_M,
            ),
        )?,
        isa_devs_k: ara::parse_list(
            "isa-dev",
            &a.isa_dev,
            aloft_shared::atmosphere::ISA_DEV_RANGE_K,
        )?,
        qnh_pa: a.qnh_pa,
        density,
        service_margin: a.service_margin,
        battery: endurance_battery(a.battery_capacity_ah, a.usable)?,
    };
    if let Some(p) = &a.plot {
        sim_host::plot::PlotKind::of("plot", p)?;
    }
    if let Some(text) = &a.shard {
        let shard = sim_host::report::Shard::parse(text)?;
        if a.plot.is_some() {
            return Err(Error::Option {
                option: "plot",
                reason: "draws the whole grid: run without --shard (or merge the shards' tables)"
                    .into(),
            });
        }
        let cells = grid.solve_shard(&frame.airframe, method, shard)?;
        if a.format == Format::Json {
            let part = ara::AraShard::of(&grid, &frame.airframe, method, shard, &cells);
            let mut text = serde_json::to_string_pretty(&part).map_err(|e| Error::Option {
                option: "shard",
                reason: format!("the shard does not write as JSON: {e}"),
            })?;
            text.push('\n');
            return Ok(text);
        }
        let only: Vec<_> = cells.into_iter().map(|(_, c)| c).collect();
        return Ok(ara::table(&only, method).render(a.format, false));
    }
    let cells = grid.solve(&frame.airframe, method)?;
    if let Some(p) = &a.plot {
        sim_host::plot::write("plot", p, &[ara::chart(&cells, &a.airframe)])?;
    }
    Ok(ara::table(&cells, method).render(a.format, false))
}

fn run_fly(a: FlyArgs) -> Result<String> {
    if let Some(rate) = a.realtime.filter(|r| !(50.0..=1_000.0).contains(r)) {
        return Err(Error::Option {
            option: "realtime",
            reason: format!(
                "{rate} frames a second is outside 50 to 1000 (the board's loop runs at {REALTIME_LOOP_HZ} Hz)"
            ),
        });
    }
    let m = &a.machine;
    let frame = airframes::resolve(&m.airframe)?;
    let wind = ara::parse_list("wind", &a.wind, (spec::WIND.min, spec::WIND.max))?;
    let world = WorldSpec {
        payload_kg: m.payload,
        field_elevation_m: m.field_elevation,
        isa_dev_k: m.day.isa_dev_k,
        qnh_pa: m.day.qnh_pa,
        battery_v: m.battery_voltage,
        wind_m_s: match wind.as_slice() {
            [e, n, u] => [*e, *n, *u],
            _ => {
                return Err(Error::Option {
                    option: "wind",
                    reason: format!("'{}': give three components EAST,NORTH,UP", a.wind),
                })
            }
        },
        gusts_m_s: a.gusts,
        noise: if a.no_noise {
            NoiseLevel::None
        } else {
            NoiseLevel::Typical
        },
        sensor_errors: a.sensor_errors,
        seed: a.seed,
        rate_hz: a.realtime.unwrap_or(a.rate_hz),
        battery_capacity_ah: a.battery_capacity_ah,
        battery_resistance_ohm: a.battery_resistance_ohm,
        battery_charge: a.battery_charge,
    };
    let flight = FlightSpec {
        target_alt_m: a.target_alt,
        hold_s: a.duration,
        told_payload_kg: a.told_payload,
        landing_timeout_s: a.landing_timeout,
        params: a
            .params
            .iter()
            .map(|p| param_assignment(p))
            .collect::<Result<Vec<_>>>()?,
        events: a.events.clone(),
        commands: a.commands.clone(),
        board_clock: a.board_clock,
    };
    let (mut plan, events) = flight.plan(world.rate_hz)?;
    let unsent_commands = plan.commands.clone();
    if a.realtime.is_some() {
        plan.loop_hz = REALTIME_LOOP_HZ;
    }
    // (A payload out of range is the world's error, reported by the flight itself.)
    if world.payload_kg >= 0.0 {
        sim_host::events::check_drops(&events, world.payload_kg).map_err(|reason| {
            Error::Option {
                option: "event",
                reason: format!("{reason} (--payload)"),
            }
        })?;
        if let Some(sum) = sim_host::events::drops_beyond(&events, world.payload_kg) {
            eprintln!(
                "sim-host: warning: the payload-drop events add up to {} kg of a {} kg payload (--payload): the drops after it is gone take only what is left",
                spec::show(sum),
                spec::show(world.payload_kg)
            );
        }
    }
    if a.duration == 0.0 {
        eprintln!(
            "sim-host: warning: --duration 0 sends the land command with the take-off: the \
             machine lands where it is and never climbs to --target-alt"
        );
    }
    let starts: Vec<(f64, String)> = a
        .events
        .iter()
        .zip(&events)
        .map(|(text, e)| (e.start_s(), text.clone()))
        .collect();
    // A drop before the take-off is a machine that flies without what it is told it carries
    // (an outside tester: accepted without a word).
    let takeoff_s = plan.takeoff_at_s();
    for (text, e) in a.events.iter().zip(&events) {
        if let sim_host::events::Event::PayloadDrop { at_s, .. } = e {
            if *at_s < takeoff_s {
                eprintln!(
                    "sim-host: warning: event {text} drops the payload at {} s, before the take-off at {takeoff_s} s: the machine takes off without it while the firmware is told it carries it (as --told-payload would)",
                    spec::show(*at_s)
                );
            }
        }
    }
    let config = world.sim_config(frame.airframe)?;
    // The safety monitor watches every flight, so that `fly` says which invariant a flight
    // broke (an outside tester: a disarm 31 m up was reported only as a hard touchdown).
    let mut monitor = sim_host::monitor::Monitor::new(&config, &plan, &events);
    let mut sim = Sim::new(config)?;
    sim.set_timeline(Timeline::new(events));
    let spec = LinkSpec::parse(&a.link, a.firmware.as_deref())?;
    if a.board_clock && !matches!(spec, LinkSpec::InProcess) {
        return Err(Error::Option {
            option: "board-clock",
            reason: format!(
                "runs the in-process firmware on its own clock, one tick a frame; a board ({}) on its own clock is flown in real time: --realtime",
                a.link
            ),
        });
    }
    // A board a timed command puts on its own clock answers each sensor frame at its next
    // tick, on its time, while the host waits for every answer in lockstep: the flight is the
    // link's (an outside tester: a 3 m flight overshot by 1 m and touched down at 0.99 m/s).
    if a.realtime.is_none() && !matches!(spec, LinkSpec::InProcess) {
        if let Some(c) = plan.commands.iter().find(|c| {
            matches!(c.command, aloft_shared::protocol::Command::Clock { loop_hz } if loop_hz != 0)
        }) {
            return Err(Error::Option {
                option: "command",
                reason: format!(
                    "{c} puts the board ({}) on its own clock, out of the lockstep this flight keeps; fly a board on its own clock in real time (--realtime), or the in-process firmware with --board-clock",
                    a.link
                ),
            });
        }
    }
    let mut link = match (&spec, a.firmware_log) {
        (LinkSpec::Qemu(elf), true) => Box::new(sim_host::link::Qemu::spawn_logged(
            elf,
            Box::new(|t, line| eprintln!("board [{t:.3} s] {line}")),
        )?),
        (_, true) => {
            return Err(Error::Option {
                option: "firmware-log",
                reason: format!(
                    "needs --link qemu (the link is {}: a real board's log would come over RTT, which is not read yet)",
                    a.link
                ),
            })
        }
        (_, false) => spec.open()?,
    };
    if let Some(rate) = a.realtime {
        link.set_realtime(
            std::time::Duration::from_secs_f64(1.0 / rate),
            REALTIME_LOOP_HZ,
        )?;
    }
    let mut log_file = create_log(a.log.as_deref())?;
    if let Some(p) = &a.plot {
        sim_host::plot::PlotKind::of("plot", p)?;
    }
    let mut trace = FlightTrace::new();
    let mut record = |sim: &Sim, act: Option<&aloft_shared::protocol::ActuatorFrame>| {
        if a.plot.is_some() {
            trace.record(sim, act);
        }
    };
    let report = sim_host::fly::fly_watched(
        &mut sim,
        link.as_mut(),
        &plan,
        log_file.as_mut().map(|w| w as &mut dyn Write),
        &mut sim_host::scenario::Both(&mut monitor, &mut record),
    )
    .map_err(|e| match (e, &a.log) {
        (
            Error::Option {
                option: "log",
                reason,
            },
            Some(p),
        ) => Error::Option {
            option: "log",
            reason: format!("{}: {reason}", p.display()),
        },
        (e, _) => e,
    })?;
    monitor.finish(&sim);
    let broken = monitor.violations();
    if let Some(p) = &a.plot {
        let title = format!("{} to {} m", m.airframe, a.target_alt);
        sim_host::plot::write("plot", p, &trace.charts(&title))?;
    }
    if let (Some(w), Some(p)) = (log_file.as_mut(), &a.log) {
        w.flush().map_err(|source| Error::Io {
            path: p.clone(),
            source,
        })?;
    }
    // What a script reading the figures might miss, said once on stderr.
    let ended_s = report.sim_steps as f64 / world.rate_hz;
    if a.realtime.is_some() && (report.steps_late > 0 || report.frames_lost > 0) {
        eprintln!(
            "sim-host: warning: in real time {} host steps ran late and the board stepped on {} fewer sensor frames than were sent",
            report.steps_late, report.frames_lost
        );
        // A link or a host that cannot keep the rate feeds the board stale frames: the flight
        // is then the link's, not the controller's (QEMU's UART takes one byte a pass of its
        // main loop: 250 frames a second keep up here, 500 lost a quarter and crashed).
        // A busy host crashed flights with under 5 % of the steps late (84 of 1,700, and 24):
        // 1 % is the bound, or any lateness in a flight that then broke an invariant.
        let sent = report.frames_sent.max(1) as f64;
        let late = report.frames_lost.max(report.steps_late) as f64;
        if late > 0.01 * sent || !broken.is_empty() {
            eprintln!(
                "sim-host: warning: the real-time link did not keep {} frames a second ({} of {} frames lost or late{}): this flight may not test the controller; lower the rate or quiet the machine",
                a.realtime.unwrap_or_default(),
                report.frames_lost.max(report.steps_late),
                report.frames_sent,
                if broken.is_empty() { "" } else { ", and the flight broke a safety invariant" }
            );
        }
    }
    let late: Vec<_> = starts.iter().filter(|(s, _)| *s > ended_s).collect();
    if let Some((start, text)) = late.first() {
        // One line for a train of them (a pulse train printed hundreds).
        let more = match late.len() {
            1 => String::new(),
            n => format!(" (and {} more events that begin after its end)", n - 1),
        };
        eprintln!(
            "sim-host: warning: event {text} begins at {start} s, after the flight ended at {ended_s:.1} s{more}"
        );
    }
    for c in report.commands.iter().filter(|c| c.contains("Rejected")) {
        eprintln!("sim-host: warning: the firmware refused a timed command: {c}");
    }
    // Timed commands the run ended before (it stops once the machine is down and disarmed): never
    // sent, and said so (an outside tester: `arm@30` after a landing at 13 s was dropped
    // without a word).
    let unsent: Vec<_> = unsent_commands
        .iter()
        .filter(|c| c.at_s > ended_s)
        .collect();
    if let Some(c) = unsent.first() {
        let more = match unsent.len() {
            1 => String::new(),
            n => format!(" (and {} more commands timed after its end)", n - 1),
        };
        eprintln!(
            "sim-host: warning: timed command {c} was never sent: the run ended at {ended_s:.1} s{more}"
        );
    }
    let field = m.field_elevation;
    let reached_m = report.max_altitude_m - field;
    let never_left = reached_m < 0.1 && a.duration > 0.0;
    if never_left {
        eprintln!("sim-host: warning: the machine never left the ground");
    } else if a.commands.is_empty()
        && report.failsafes.is_empty()
        && !report.setpoint_clamped
        && reached_m < a.target_alt - (0.1 * a.target_alt).max(1.0)
    {
        // Neither clamped nor failed, and still short of what was asked: a climb too slow for
        // the run (an outside tester: 7.3 m of 30 m at a service margin of 1.01 with 2.2 kg).
        eprintln!(
            "sim-host: warning: the machine reached {reached_m:.1} m of the {} m asked (the setpoint was not clamped): a climb too slow for the run, or a hold too short",
            a.target_alt
        );
    }
    if !never_left && !report.landed {
        eprintln!(
            "sim-host: warning: the flight ended in the air or armed (mode {}, {:.1} m above the field)",
            report.final_mode,
            report.final_altitude_m - field
        );
    }
    if !report.failsafes.is_empty() {
        eprintln!(
            "sim-host: note: the firmware flew failsafes: {}",
            report.failsafes.join(", ")
        );
    }
    let blind = report.failsafes.contains(&"baro_fault");
    let judged_hard = broken.iter().any(|b| b.is_hard_touchdown());
    if let Some(message) =
        sim_host::fly::touchdown_message(report.touchdown_speed_m_s, blind, judged_hard)
    {
        eprintln!("sim-host: {message}");
    }
    // Each invariant the flight broke, its first violation (docs/safety.md).
    let mut told = Vec::new();
    for v in &broken {
        if !told.contains(&v.invariant) {
            told.push(v.invariant);
            eprintln!(
                "sim-host: warning: safety invariant {} ({}) broken: {v}",
                v.invariant.id(),
                v.invariant.title()
            );
        }
    }
    if report.setpoint_clamped {
        let reached = report.max_altitude_m - m.field_elevation;
        // Within a hold's tolerance of the target the guard only grazed it (its estimate
        // swinging about the target): a note, not a warning that the machine was held down.
        // The highest altitude asked: the take-off's target or a later `set-altitude`.
        let asked = plan
            .commands
            .iter()
            .filter_map(|c| match c.command {
                aloft_shared::protocol::Command::SetAltitude { altitude_agl_m } => {
                    Some(f64::from(altitude_agl_m))
                }
                _ => None,
            })
            .fold(a.target_alt, f64::max);
        let (level, what) = if reached >= asked - 0.2 {
            ("note", "at times clamped the setpoint near")
        } else {
            ("warning", "held the machine below")
        };
        eprintln!(
            "sim-host: {level}: the firmware's ceiling guard {what} the {asked} m asked \
             (its service-ceiling estimate less a guard); it reached {reached:.1} m above the field",
        );
    }
    // The report's own fields are the columns (in its order); JSON as the report itself.
    if a.format == Format::Json {
        let mut s =
            serde_json::to_string_pretty(&report).map_err(|e| Error::Link(e.to_string()))?;
        s.push('\n');
        return Ok(s);
    }
    let value = serde_json::to_value(&report).map_err(|e| Error::Link(e.to_string()))?;
    let decimals = (a.format != Format::Csv).then_some(3);
    let t = Table::record(&value, decimals);
    Ok(t.render(a.format, true))
}

/// Splits `NAME=VALUE`; the error names the option and the text.
fn split_assignment<'a>(option: &'static str, spec: &'a str) -> Result<(&'a str, &'a str)> {
    spec.split_once('=').ok_or_else(|| Error::Option {
        option,
        reason: format!("'{spec}': expected NAME=VALUE"),
    })
}

/// A `--param NAME=VALUE` as a name and a number (its range is the spec's to check).
fn param_assignment(text: &str) -> Result<(String, f64)> {
    let (name, value) = split_assignment("param", text)?;
    let v: f64 = value.trim().parse().map_err(|_| Error::Option {
        option: "param",
        reason: format!("'{text}': '{value}' is not a number"),
    })?;
    Ok((name.trim().to_string(), v))
}

/// Runs the scenarios; the text to print and whether all passed.
/// Creates a `--log` file, if one was asked for.
fn create_log(path: Option<&Path>) -> Result<Option<std::io::BufWriter<std::fs::File>>> {
    path.map(|p| {
        std::fs::File::create(p)
            .map(std::io::BufWriter::new)
            .map_err(|source| Error::Option {
                option: "log",
                reason: format!("{}: {source}", p.display()),
            })
    })
    .transpose()
}

fn run_scenarios(a: ScenarioArgs) -> Result<(String, bool)> {
    use rayon::prelude::*;
    if let Some(j) = a.jobs.filter(|j| !(1..=256).contains(j)) {
        return Err(Error::Option {
            option: "jobs",
            reason: format!("{j} scenarios at once: 1 to 256"),
        });
    }
    if let Some(path) = &a.junit {
        // Found out now, not after the flights: the report's file must be writable.
        std::fs::write(path, "").map_err(|source| Error::Option {
            option: "junit",
            reason: format!("{}: {source}", path.display()),
        })?;
    }
    if a.log.is_some() && a.files.len() != 1 {
        return Err(Error::Option {
            option: "log",
            reason: format!(
                "logs one flight: give one scenario file, not {}",
                a.files.len()
            ),
        });
    }
    let extra = a
        .params
        .iter()
        .map(|p| {
            let (name, v) = param_assignment(p)?;
            Ok(spec::param(&name, v)?)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut scenarios = a
        .files
        .iter()
        .map(|f| Scenario::load(f))
        .collect::<Result<Vec<_>>>()?;
    for s in &mut scenarios {
        s.plan.params.extend(extra.iter().copied());
    }
    let spec = LinkSpec::parse(&a.link, a.firmware.as_deref())?;
    if let Some(s) = scenarios.iter().find(|s| s.plan.loop_hz != 0) {
        if !matches!(spec, LinkSpec::InProcess) {
            return Err(Error::Option {
                option: "link",
                reason: format!(
                    "{} flies the firmware on its own clock (board_clock = true), which only the in-process link can run in lockstep; a board on its own clock is flown in real time (`fly --realtime`)",
                    s.path.display()
                ),
            });
        }
    }
    // Fail early, once, with the message that says how to get QEMU or the ELF, or what is wrong
    // with the port.
    drop(spec.open()?);
    let jobs = if spec.parallel() {
        a.jobs.unwrap_or(0)
    } else {
        1
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Option {
            option: "jobs",
            reason: e.to_string(),
        })?;
    let mut log_file = create_log(a.log.as_deref())?;
    let verdicts: Vec<Verdict> = if let Some(w) = log_file.as_mut() {
        let s = &scenarios[0];
        let v = match spec.open() {
            Ok(mut link) => scenario::run_logged(s, link.as_mut(), Some(w)),
            Err(e) => Verdict {
                error: Some(e.to_string()),
                ..Verdict::new(s.name.clone(), s.path.clone())
            },
        };
        std::io::Write::flush(w).map_err(|source| Error::Io {
            path: a.log.clone().unwrap_or_default(),
            source,
        })?;
        vec![v]
    } else {
        pool.install(|| {
            scenarios
                .par_iter()
                .map(|s| match spec.open() {
                    Ok(mut link) => scenario::run(s, link.as_mut()),
                    Err(e) => Verdict {
                        error: Some(e.to_string()),
                        ..Verdict::new(s.name.clone(), s.path.clone())
                    },
                })
                .collect()
        })
    };
    if let Some(path) = &a.junit {
        std::fs::write(
            path,
            scenario::junit(&format!("aloft scenarios ({})", a.link), &verdicts),
        )
        .map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
    }
    let mut t = Table::new(&["scenario", "criterion", "limit", "measured", "verdict"]);
    for v in &verdicts {
        if let Some(e) = &v.error {
            t.push(vec![
                Cell::Text(v.name.clone()),
                Cell::Text("flight".into()),
                Cell::Text("completes".into()),
                Cell::Text(e.clone()),
                Cell::Text("FAIL".into()),
            ]);
        }
        for c in &v.criteria {
            t.push(vec![
                Cell::Text(v.name.clone()),
                Cell::Text(c.name.clone()),
                Cell::Text(c.limit.clone()),
                Cell::Text(c.measured.clone()),
                Cell::Text(if c.pass { "pass" } else { "FAIL" }.into()),
            ]);
        }
    }
    let passed = verdicts.iter().filter(|v| v.pass()).count();
    let mut text = t.render(a.format, false);
    if a.format == Format::Table {
        text.push_str(&format!(
            "\n{passed} of {} scenarios passed on the {} link\n",
            verdicts.len(),
            a.link
        ));
        for v in verdicts.iter().filter(|v| !v.pass()) {
            text.push_str(&format!("FAILED: {} ({})\n", v.name, v.path.display()));
        }
    }
    Ok((text, passed == verdicts.len()))
}

fn run_estimate(a: EstimateArgs) -> Result<String> {
    let m = &a.machine;
    let frame = airframes::resolve(&m.airframe)?;
    let q = EstimateQuery {
        airframe: frame.airframe,
        payload_kg: m.payload,
        field_elevation_m: m.field_elevation,
        conditions: m.day.conditions()?,
        battery_v: spec::BATTERY_V.check(
            m.battery_voltage
                .unwrap_or(frame.airframe.motor.max_voltage_v),
        )?,
        battery: endurance_battery(a.battery_capacity_ah, a.usable)?,
    };
    let report = estimate::estimate(&q)?;
    if let Some(r) = report.arm_refused {
        eprintln!(
            "sim-host: warning: the firmware would refuse to arm ({r:?}): `fly` would not take off"
        );
    }
    Ok(estimate::table(&report).render(a.format, true))
}

/// A whole-number option: a value that is not one says so with the range (clap's own message,
/// "invalid digit found in string", did not: an outside tester's `verify --seed -1`).
fn whole<T>(s: &str) -> std::result::Result<T, String>
where
    T: std::str::FromStr + num_bounds::Bounded + std::fmt::Display,
{
    s.trim()
        .parse::<T>()
        .map_err(|_| format!("'{s}' is not a whole number from 0 to {}", T::MAX_VALUE))
}

mod num_bounds {
    /// The largest value of an unsigned integer option.
    pub trait Bounded {
        /// The largest value.
        const MAX_VALUE: Self;
    }
    impl Bounded for u64 {
        const MAX_VALUE: Self = u64::MAX;
    }
    impl Bounded for usize {
        const MAX_VALUE: Self = usize::MAX;
    }
}

/// The finest `atmosphere --step`, m.
const ATMOSPHERE_MIN_STEP_M: f64 = 1e-6;

fn run_atmosphere(a: AtmosphereArgs) -> Result<String> {
    let lo = aloft_shared::atmosphere::MIN_ALTITUDE_M;
    let hi = aloft_shared::atmosphere::MAX_ALTITUDE_M;
    for (name, v) in [("from", a.from), ("to", a.to)] {
        if !(lo..=hi).contains(&v) {
            return Err(Error::Option {
                option: if name == "from" { "from" } else { "to" },
                reason: format!("{} m is outside {lo} to {hi} m", sim_host::spec::show(v)),
            });
        }
    }
    if a.to < a.from {
        return Err(Error::Option {
            option: "to",
            reason: format!("{} m is below --from {} m", a.to, a.from),
        });
    }
    if !a.step.is_finite() || a.step <= 0.0 {
        return Err(Error::Option {
            option: "step",
            reason: format!("{} m must be positive and finite", spec::show(a.step)),
        });
    }
    // The rows are on a grid of a nanometre (`ara::tidy`): a finer step printed every row as
    // the same altitude (an outside tester's `--step 1e-300`).
    if a.step < ATMOSPHERE_MIN_STEP_M {
        return Err(Error::Option {
            option: "step",
            reason: format!(
                "{} m is finer than the table's {} m",
                spec::show(a.step),
                spec::show(ATMOSPHERE_MIN_STEP_M)
            ),
        });
    }
    if (a.to - a.from) / a.step > 1e6 {
        return Err(Error::Option {
            option: "step",
            reason: format!(
                "{} m from {} to {} m gives {} rows; at most 1e6",
                spec::show(a.step),
                a.from,
                a.to,
                spec::show(((a.to - a.from) / a.step + 1.0).floor())
            ),
        });
    }
    let conditions = a.day.conditions()?;
    let exact = Isa::new(conditions);
    let table = AtmosphereTable::new(conditions);
    let mut t = Table::new(&[
        "altitude_m",
        "density_kg_m3",
        "pressure_pa",
        "temperature_k",
    ]);
    let n = ((a.to - a.from) / a.step + 1e-9).floor() as usize;
    for i in 0..=n {
        // The first row is the altitude asked for, every digit of it.
        let z = if i == 0 {
            a.from
        } else {
            ara::tidy(a.from + a.step * i as f64)
        };
        let (rho, p, temp) = if a.exact {
            let s = exact.at(z);
            (s.density_kg_m3, s.pressure_pa, s.temperature_k)
        } else {
            let s = table.at(z as f32);
            (
                f64::from(s.density_kg_m3),
                f64::from(s.pressure_pa),
                f64::from(s.temperature_k),
            )
        };
        t.push(vec![
            Cell::Given(z),
            Cell::Num(rho, 6),
            Cell::Num(p, 2),
            Cell::Num(temp, 3),
        ]);
    }
    Ok(t.render(a.format, false))
}

/// The command line with each bounded option's range in its help, from the one table of
/// bounds (`sim_host::spec::BOUNDS`), so that the help and the checks cannot disagree.
fn with_ranges(cmd: clap::Command) -> clap::Command {
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .collect();
    names.iter().fold(cmd, |cmd, name| {
        cmd.mut_subcommand(name, |sub| {
            let ids: Vec<(String, String)> = sub
                .get_arguments()
                .filter_map(|a| Some((a.get_id().to_string(), a.get_long()?.to_string())))
                .collect();
            ids.iter().fold(sub, |sub, (id, long)| {
                match spec::BOUNDS.iter().find(|b| b.flag == long) {
                    Some(b) => sub.mut_arg(id, |a| {
                        let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
                        let help = help.trim_end_matches('.');
                        a.help(format!("{help} [range: {}]", b.range_text()))
                    }),
                    None => sub,
                }
            })
        })
    })
}

fn main() -> ExitCode {
    // Every error on stderr as `sim-host: error: ...`, clap's own too (an outside tester:
    // `--format xml` read as another program's); help and version as clap prints them.
    let parsed = with_ranges(Cli::command())
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m));
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => {
            eprint!("sim-host: {}", e.render());
            return ExitCode::from(2);
        }
    };
    // The text to print and whether every check passed (only `scenario` checks).
    let result = match cli.command {
        Cmd::Ara(a) => run_ara(a).map(|t| (t, true)),
        Cmd::Fly(a) => run_fly(*a).map(|t| (t, true)),
        Cmd::Estimate(a) => run_estimate(a).map(|t| (t, true)),
        Cmd::Scenario(a) => run_scenarios(a),
        Cmd::Atmosphere(a) => run_atmosphere(a).map(|t| (t, true)),
        Cmd::Calibrate(a) => run_calibrate(a).map(|t| (t, true)),
        Cmd::Paper(a) => run_paper(a).map(|t| (t, true)),
        Cmd::Verify(a) => run_verify(a),
        Cmd::Merge(a) => run_merge(a),
    };
    match result {
        Ok((text, all_passed)) => {
            let mut out = std::io::stdout().lock();
            if out.write_all(text.as_bytes()).is_err() {
                return ExitCode::from(2);
            }
            if all_passed {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(Error::Invalid(e)) => {
            // A field of the world or the flight: named by its option here.
            match e.path.strip_prefix("params.") {
                Some(name) => {
                    eprintln!("sim-host: error: --param {name}={}: {}", e.value, e.reason)
                }
                None => eprintln!(
                    "sim-host: error: --{}: {}: {}",
                    spec::flag_for(&e.path),
                    e.value,
                    e.reason
                ),
            }
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("sim-host: error: {e}");
            ExitCode::from(2)
        }
    }
}
