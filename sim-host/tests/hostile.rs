//! The command line under hostile input: every subcommand, every option family and every file
//! type, each bad value answered with exit status 2 and a message that names what was wrong,
//! nothing panicking, nothing running on (each case has a deadline), nothing printed as NaN.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longest a case may take: a refusal is immediate, the few accepted cases fly seconds.
const DEADLINE: Duration = Duration::from_secs(30);

struct Case {
    args: Vec<String>,
    status: i32,
    /// Every one of these must be in stderr (refusals) or stdout (accepted cases).
    says: Vec<&'static str>,
}

fn case(args: &str, status: i32, says: &[&'static str]) -> Case {
    Case {
        args: args.split_whitespace().map(str::to_string).collect(),
        status,
        says: says.to_vec(),
    }
}

/// A scratch folder with the hostile files.
fn files() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("aloft-hostile-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("a-folder")).unwrap();
    let scenario =
        "name = \"x\"\n\n[world]\npayload_kg = 0.1\n\n[flight]\ntarget_alt_m = 5.0\nhold_s = 2.0\n\n[expect]\nlanded = true\n";
    for (name, text) in [
        ("misspelt.toml", "mass_gk = 0.9\n".to_string()),
        (
            "volts.toml",
            std::fs::read_to_string(airframe_file())
                .unwrap()
                .replace("max_voltage_v = 11.1", "max_voltage_v = 1000.0"),
        ),
        ("ok.toml", scenario.to_string()),
        (
            "payload_line9.toml",
            scenario.replace("payload_kg = 0.1", "\n\n\n\n\npayload_kg = 999"),
        ),
        (
            "unknown_key.toml",
            scenario.replace("hold_s = 2.0", "hold_s = 2.0\nhold_secs = 3"),
        ),
        (
            "duplicate_key.toml",
            scenario.replace("hold_s = 2.0", "hold_s = 2.0\nhold_s = 3.0"),
        ),
        (
            "bad_event.toml",
            scenario.replace(
                "name = \"x\"",
                "name = \"x\"\nevents = [\n  \"link-loss@3..4\",\n  \"baro-freeze@x\",\n]",
            ),
        ),
        (
            "wind_nan.toml",
            scenario.replace("payload_kg = 0.1", "wind_m_s = [0.0, nan, 0.0]"),
        ),
        (
            "bad_param.toml",
            format!("{scenario}\n[params]\nclimb_p = 1e9\n"),
        ),
        (
            "charge_alone.toml",
            scenario.replace("payload_kg = 0.1", "battery_charge = 0.5"),
        ),
        (
            "long.toml",
            scenario
                .replace("hold_s = 2.0", "hold_s = 3600.0")
                .replace("payload_kg = 0.1", "rate_hz = 10000.0"),
        ),
        (
            "points.csv",
            "voltage,payload_kg,altitude_pct\n1.0,0.5,10\n2.0,zero,20\n".into(),
        ),
        (
            "negative_agl.csv",
            "voltage,payload_kg,ceiling_agl_m\n3,0.5,-900\n4,0.5,2000\n5,0.5,3000\n".to_string(),
        ),
        (
            "misspelt_column.csv",
            "voltage,payload_kg,altitude_pct,field_elevaton_m\n1.0,0.5,10,100\n".into(),
        ),
        (
            "refused_and_flown.toml",
            scenario.replace(
                "landed = true",
                "arm_refused = \"BatteryLow\"\nlanded = true",
            ),
        ),
        (
            "torque.toml",
            std::fs::read_to_string(airframe_file())
                .unwrap()
                .replace("torque_coefficient = ", "torque_coefficient = 0.5 #"),
        ),
        (
            "good_points.csv",
            "voltage,payload_kg,altitude_pct\n1.0,0.5,10\n2.0,0.5,20\n3.0,0.5,30\n".into(),
        ),
        (
            "no_expect.toml",
            scenario.replace("\n[expect]\nlanded = true\n", ""),
        ),
        (
            "bad_expect.toml",
            scenario.replace("landed = true", "landed = true\nmax_touchdown_m_s = -1"),
        ),
        (
            "bad_refusal.toml",
            scenario.replace("landed = true", "arm_refused = \"Nope\""),
        ),
        ("binary.toml", "\u{0}\u{1}\u{2}\u{ff}garbage".into()),
    ] {
        std::fs::write(dir.join(name), text).unwrap();
    }
    // A fifo nobody writes to: a reader that opens it blocks for ever.
    let fifo = dir.join("fifo");
    let _ = std::fs::remove_file(&fifo);
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success()));
    let big = "# padding\n".repeat(200_000);
    std::fs::write(dir.join("big.toml"), format!("{big}{scenario}")).unwrap();
    let many = (0..6_000)
        .map(|i| format!("{}.0,0.5,{}\n", 1 + i % 4, i % 90))
        .collect::<String>();
    std::fs::write(
        dir.join("many_points.csv"),
        format!("voltage,payload_kg,altitude_pct\n{many}"),
    )
    .unwrap();
    dir
}

fn airframe_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../airframes/f450-3s.toml")
}

fn cases(dir: &Path) -> Vec<Case> {
    let f = |name: &str| dir.join(name).display().to_string();
    let mut c = vec![
        // ara: lists, ranges, grids, the day, the models, the plot.
        case("ara --voltages 0:5:0.0001 --payloads 0:99:0.001", 2, &["--voltages", "cells"]),
        case(
            "ara --voltages 0:5:0.0001 --payloads 0:99:0.001 --field-elevations -500:20000:0.25 --isa-dev -40:40:0.001",
            2,
            &["cells", "at most"],
        ),
        case("ara --method dynamic --voltages 1:5:0.001", 2, &["dynamic", "at most 500"]),
        case("ara --voltages 1:5:inf", 2, &["--voltages", "finite step"]),
        case("ara --voltages 1:5:0", 2, &["--voltages", "positive"]),
        case("ara --voltages 1:5:-1", 2, &["--voltages"]),
        case("ara --voltages 5:1:1", 2, &["--voltages", "start <= stop"]),
        case("ara --voltages 1,,2", 2, &["--voltages", "empty element"]),
        case("ara --voltages 1e308", 2, &["--voltages", "1e308"]),
        // Tiny and huge values in exponent form, whole numbers with their range (an outside
        // tester, twenty-fourth session: 301 digits, and clap's "invalid digit").
        case("fly --param climb_i=1e300", 2, &["--param climb_i=1e300:", "0 to 30"]),
        case("fly --param link_timeout_s=1e-300", 2, &["link_timeout_s=1e-300:"]),
        case("fly --payload 1e300", 2, &["--payload", "1e300 kg"]),
        case("atmosphere --from 1e-300 --to 1e-299 --step 1e-300", 2, &["--step", "1e-6"]),
        case("verify --seed -1", 2, &["--seed", "whole number from 0 to 18446744073709551615"]),
        case("verify --flights 1.5", 2, &["--flights", "whole number"]),
        case("ara --voltages nan", 2, &["--voltages", "NaN"]),
        case("ara --voltages 1:2:3:4", 2, &["--voltages"]),
        case("ara --throttles 1.5", 2, &["--throttles", "0 to 1"]),
        case("ara --payloads -1", 2, &["--payloads", "-1"]),
        case("ara --field-elevations 30000", 2, &["--field-elevations", "30000"]),
        case("ara --isa-dev 99", 2, &["--isa-dev", "99"]),
        case("ara --qnh 0", 2, &["--qnh", "85000 to 110000"]),
        case("ara --qnh nan", 2, &["--qnh"]),
        case("ara --density bogus", 2, &["--density", "bogus"]),
        case("ara --method bogus", 2, &["--method", "bogus"]),
        case("ara --service-margin 1", 2, &["--service-margin"]),
        case("ara --service-margin -2", 2, &["--service-margin"]),
        case("ara --plot plot.txt", 2, &["--plot", ".svg or .png"]),
        case("ara --plot /nonexistent-aloft/x.svg", 2, &["/nonexistent-aloft"]),
        case("ara --airframe no-such-frame", 2, &["no-such-frame", "presets"]),
        case("ara --format xml", 2, &["--format", "xml"]),
        // fly: the world.
        case("fly --payload -1", 2, &["--payload", "-1 kg", "0 to 100"]),
        // The board's own clock and real time.
        case("fly --realtime", 2, &["--realtime", "needs a board", "--board-clock"]),
        case("fly --link qemu --realtime 20", 2, &["--realtime", "20", "50 to 1000"]),
        case("fly --link qemu --realtime nan", 2, &["--realtime", "NaN"]),
        case("fly --realtime 250 --rate-hz 500", 2, &["--realtime", "--rate-hz"]),
        case("fly --board-clock --realtime", 2, &["--board-clock", "--realtime"]),
        case("fly --board-clock --rate-hz 5000", 2, &["--board-clock", "50 to 2000", "5000 Hz"]),
        case("fly --command clock@1:fast", 2, &["--command", "not a loop rate"]),
        case("fly --firmware-log", 2, &["--firmware-log", "needs --link qemu", "in-process"]),
        case("fly --board-clock --link qemu", 2, &["--board-clock", "--realtime"]),
        case("fly --link qemu --realtime=-5", 2, &["--realtime", "-5", "50 to 1000"]),
        case("fly --command clock@0.5:5 --duration 1", 0, &["Rejected(OutOfRange)"]),
        case("fly --payload nan", 2, &["--payload", "NaN"]),
        case("fly --payload 1e308", 2, &["--payload"]),
        case("fly --field-elevation 30000", 2, &["--field-elevation", "30000"]),
        case("fly --field-elevation -inf", 2, &["--field-elevation"]),
        case("fly --isa-dev 41", 2, &["--isa-dev", "41 K"]),
        case("fly --qnh 50000", 2, &["--qnh", "50000 Pa"]),
        case("fly --battery-voltage 200", 2, &["--battery-voltage", "200 V"]),
        case("fly --battery-voltage -1", 2, &["--battery-voltage"]),
        case("fly --wind 1,2", 2, &["--wind", "three"]),
        case("fly --wind 0,0,99", 2, &["--wind", "99"]),
        case("fly --gusts -1", 2, &["--gusts", "-1"]),
        case("fly --gusts inf", 2, &["--gusts"]),
        case("fly --rate-hz 0", 2, &["--rate-hz", "50 to 10000"]),
        case("fly --sensor-errors bad", 2, &["--sensor-errors", "bad"]),
        case("fly --seed -1", 2, &["--seed"]),
        case("fly --battery-charge 0.5", 2, &["--battery-charge", "--battery-capacity-ah"]),
        case("fly --battery-resistance-ohm 1", 2, &["--battery-resistance-ohm"]),
        case("fly --battery-capacity-ah 0", 2, &["--battery-capacity-ah", "0.01"]),
        case(
            "fly --battery-capacity-ah 2 --battery-charge 2",
            2,
            &["--battery-charge", "0 to 1"],
        ),
        // fly: the flight.
        case("fly --target-alt 0", 2, &["--target-alt", "0.5 to 20000"]),
        case("fly --target-alt inf", 2, &["--target-alt"]),
        case("fly --duration -1", 2, &["--duration", "-1 s"]),
        case("fly --duration 3600 --rate-hz 10000", 2, &["--duration", "million steps"]),
        case("fly --landing-timeout 0", 2, &["--landing-timeout"]),
        case("fly --told-payload -1", 2, &["--told-payload"]),
        case("fly --param climb_p=99", 2, &["--param climb_p=99", "1 to 30"]),
        case("fly --param nope=1", 2, &["--param nope=1", "not a parameter"]),
        case("fly --param climb_p", 2, &["--param", "NAME=VALUE"]),
        case("fly --param qnh_pa=90000", 2, &["--param qnh_pa=90000", "--qnh"]),
        case(
            "fly --told-payload 0.5 --param payload_kg=0",
            2,
            &["--param payload_kg=0", "--told-payload"],
        ),
        case("fly --param climb_p=3 --param climb_p=1", 2, &["--param climb_p=1", "twice"]),
        case(
            "fly --battery-capacity-ah 1 --battery-voltage 12",
            2,
            &["--battery-voltage", "--battery-charge"],
        ),
        case("fly --command set-altitude@8:1e308", 2, &["--command", "1e308"]),
        case("fly --link serial:/dev/null@99999999999", 2, &["--link", "1200 to 12000000"]),
        case("fly --param climb_p=fast", 2, &["--param", "fast"]),
        case("fly --event bogus", 2, &["--event", "bogus"]),
        case("fly --event link-loss@5..2", 2, &["--event", "link-loss@5..2"]),
        case("fly --event link-loss@-1..2", 2, &["--event"]),
        case("fly --command fly@3", 2, &["--command", "fly@3"]),
        case("fly --link bogus", 2, &["--link", "bogus"]),
        case("fly --link serial:/nonexistent-aloft-port", 2, &["/nonexistent-aloft-port"]),
        case("fly --format xml", 2, &["--format"]),
        case("fly --log /nonexistent-aloft/x.csv", 2, &["/nonexistent-aloft"]),
        case("fly --plot /nonexistent-aloft/x.png", 2, &["/nonexistent-aloft"]),
        case("fly --plot x.gif", 2, &["--plot"]),
        case("fly --firmware /nonexistent-aloft.elf", 2, &["--firmware", "qemu"]),
        // estimate.
        case("estimate --payload 200", 2, &["--payload", "200 kg"]),
        case("estimate --battery-voltage -1", 2, &["--battery-voltage"]),
        case("estimate --airframe /dev/zero", 2, &["/dev/zero", "not a regular file"]),
        // atmosphere.
        case("atmosphere --step inf", 2, &["--step"]),
        case("atmosphere --step 0", 2, &["--step"]),
        case("atmosphere --step 1e-9", 2, &["--step", "finer"]),
        case("atmosphere --step 1e-5", 2, &["--step", "rows"]),
        case("atmosphere --step 0.001", 2, &["--step", "rows"]),
        case("atmosphere --from 100 --to 0", 2, &["--to", "below --from"]),
        case("atmosphere --from -1000", 2, &["--from", "-1000"]),
        case("atmosphere --to 1e9", 2, &["--to"]),
        case("atmosphere --qnh 1", 2, &["--qnh"]),
        // scenario.
        case("scenario /nonexistent-aloft.toml", 2, &["/nonexistent-aloft.toml"]),
        case("scenario /dev/zero", 2, &["/dev/zero", "not a regular file"]),
        case("scenario --jobs 100000 x.toml", 2, &["--jobs", "1 to 256"]),
        // The report's file is tried before the flights, and its flag named.
        case("scenario --junit /tmp x.toml", 2, &["--junit", "/tmp"]),
        case("scenario --jobs 0 x.toml", 2, &["--jobs"]),
        // calibrate.
        case("calibrate --points /dev/zero", 2, &["/dev/zero"]),
        case("calibrate --points /nonexistent-aloft.csv", 2, &["/nonexistent-aloft.csv"]),
        // verify.
        case("verify --flights 0", 2, &["--flights"]),
        // The last flight number is a flight; one past it is not.
        case("verify --first 18446744073709551615 --flights 2", 2, &["--first"]),
        case("fly --link qemu --firmware /etc/hostname", 2, &["--firmware", "not an ELF"]),
        // A log that cannot be written names the option and the file.
        case("fly --log /dev/full --duration 2", 2, &["--log", "/dev/full", "could not be written"]),
        // A board put on its own clock by a timed command, in a lockstep flight.
        case("fly --link qemu --command clock@0.5:250", 2, &["--command", "own clock", "--realtime"]),
        // An ELF of the host's machine, not the board's.
        case("fly --link qemu --firmware /bin/sh", 2, &["--firmware", "not a 32-bit little-endian ARM"]),
        case("verify --flights -5", 2, &["--flights"]),
        case("verify --flights 10 --jobs 1000", 2, &["--jobs", "1 to 256"]),
        case("verify --flights 10 --airframe no-such-frame", 2, &["no-such-frame"]),
        case("verify --flights 10 --link bogus", 2, &["--link"]),
        // paper and no subcommand.
        case("paper --density bogus", 2, &["--density", "bogus"]),
        case("paper --method bogus", 2, &["--method", "bogus"]),
        case("paper --density fixed", 2, &["--density", "climbs for ever"]),
        case("fly --event motor-weak@8:1.5:0.5", 2, &["motor 1.5 is not a whole number"]),
        // A take-off due inside a link loss on the board's clock goes when a sensor frame has
        // (sent ahead of it, the firmware still stepping without sensors refused it and `fly`
        // stopped with exit 2).
        case(
            "fly --board-clock --rate-hz 250 --event link-loss@1.496..1.8 --duration 8 --target-alt 2",
            0,
            &["true", "disarmed"],
        ),
        case("frobnicate", 2, &["frobnicate"]),
        // Accepted, and answered right.
        case("fly --command arm@0.1 --duration 1 --target-alt 1", 0, &["disarmed"]),
        case("verify --flights 3 --format csv", 0, &["flights,seed,link", "invariant,what"]),
        case("ara --voltages 4.001,4.004 --format csv", 0, &["4.001,", "4.004,"]),
        case("", 2, &["Usage"]),
    ];
    // Files: misspelt keys, impossible values, duplicates, junk, devices, folders.
    let file_cases = [
        (
            format!("estimate --airframe {}", f("misspelt.toml")),
            vec!["misspelt.toml:1", "mass_gk"],
        ),
        (
            format!("estimate --airframe {}", f("volts.toml")),
            vec!["volts.toml", "motor.max_voltage_v", "1000"],
        ),
        (
            format!("estimate --airframe {}", f("a-folder")),
            vec!["a-folder"],
        ),
        (
            format!("estimate --airframe {}", f("binary.toml")),
            vec!["binary.toml"],
        ),
        (
            format!("scenario {}", f("payload_line9.toml")),
            vec!["payload_line9.toml:9", "world.payload_kg", "999"],
        ),
        (
            format!("scenario {}", f("unknown_key.toml")),
            vec!["unknown_key.toml:9", "hold_secs"],
        ),
        (
            format!("scenario {}", f("duplicate_key.toml")),
            vec!["duplicate_key.toml:9", "duplicate"],
        ),
        (
            format!("scenario {}", f("bad_event.toml")),
            vec!["bad_event.toml:4", "events[1]"],
        ),
        (
            format!("scenario {}", f("wind_nan.toml")),
            vec!["wind_nan.toml:4", "world.wind_m_s[1]"],
        ),
        (
            format!("scenario {}", f("bad_param.toml")),
            vec!["bad_param.toml:14", "params.climb_p"],
        ),
        (
            format!("scenario {}", f("charge_alone.toml")),
            vec!["charge_alone.toml:4", "world.battery_capacity_ah"],
        ),
        (
            format!("scenario {}", f("long.toml")),
            vec!["long.toml", "million steps"],
        ),
        (
            format!("scenario {}", f("binary.toml")),
            vec!["binary.toml"],
        ),
        (format!("scenario {}", f("a-folder")), vec!["a-folder"]),
        (
            format!("calibrate --points {}", f("misspelt_column.csv")),
            vec!["misspelt_column.csv:1", "field_elevaton_m"],
        ),
        // A ceiling above the field below the field (an outside tester's -900 m was fitted).
        (
            format!("calibrate --points {}", f("negative_agl.csv")),
            vec!["negative_agl.csv:2", "ceiling_agl_m", "0 to 20000"],
        ),
        (
            format!("scenario {}", f("refused_and_flown.toml")),
            vec!["refused_and_flown.toml:12", "expect.landed", "arm_refused"],
        ),
        (
            format!("ara --airframe {}", f("torque.toml")),
            vec!["torque.toml", "rotor.torque_coefficient"],
        ),
        (
            format!(
                "scenario --log {} {} {}",
                f("x.csv"),
                f("ok.toml"),
                f("ok.toml")
            ),
            vec!["--log", "one"],
        ),
        (
            format!("scenario --param climb_p=0 {}", f("ok.toml")),
            vec!["--param climb_p=0"],
        ),
        (
            format!("scenario {}", f("fifo")),
            vec!["fifo", "not a regular file"],
        ),
        (
            format!("scenario {}", f("no_expect.toml")),
            vec!["no_expect.toml", "no criterion"],
        ),
        (
            format!("scenario {}", f("bad_expect.toml")),
            vec!["bad_expect.toml:12", "expect.max_touchdown_m_s"],
        ),
        (
            format!("scenario {}", f("bad_refusal.toml")),
            vec!["bad_refusal.toml:11", "Nope", "CannotLift"],
        ),
        (
            format!("estimate --airframe {}", f("fifo")),
            vec!["fifo", "not a regular file"],
        ),
        (
            format!("calibrate --points {}", f("fifo")),
            vec!["fifo", "not a regular file"],
        ),
        (
            format!("scenario {}", f("big.toml")),
            vec!["big.toml", "longer than"],
        ),
        (
            format!("calibrate --points {}", f("many_points.csv")),
            vec!["many_points.csv:5002", "5000"],
        ),
        (
            format!("calibrate --points {}", f("points.csv")),
            vec!["points.csv:3", "zero"],
        ),
        (
            format!("calibrate --points {} --set bogus=1", f("good_points.csv")),
            vec!["--set", "bogus"],
        ),
        (
            format!(
                "calibrate --points {} --set mass_kg=-5",
                f("good_points.csv")
            ),
            vec!["--set", "mass_kg", "-5"],
        ),
        (
            format!(
                "calibrate --points {} --set field:x=1e6",
                f("good_points.csv")
            ),
            vec!["--set", "field:x", "-500 to 20000"],
        ),
        (
            format!(
                "calibrate --points {} --set norm_m=nan",
                f("good_points.csv")
            ),
            vec!["--set", "norm_m"],
        ),
    ];
    for (args, says) in file_cases {
        c.push(Case {
            args: args.split_whitespace().map(str::to_string).collect(),
            status: 2,
            says,
        });
    }
    c
}

fn run(args: &[String], dir: &Path) -> (Option<i32>, String, String, Duration) {
    let out = dir.join("out.txt");
    let err = dir.join("err.txt");
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_sim-host"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap())
        .spawn()
        .unwrap();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let read = |p: &Path| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned();
    (status, read(&out), read(&err), start.elapsed())
}

#[test]
fn hostile_inputs_are_refused_clearly_and_nothing_panics_or_hangs() {
    let dir = files();
    let cases = cases(&dir);
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let mut failures = Vec::new();
    for c in &cases {
        let (status, out, err, took) = run(&c.args, &dir);
        let shown = format!("sim-host {}", c.args.join(" "));
        let text = if c.status == 0 { &out } else { &err };
        let mut why = Vec::new();
        if status.is_none() {
            why.push(format!("ran past {DEADLINE:?} (or died on a signal)"));
        } else if status != Some(c.status) {
            why.push(format!("exit status {status:?}, wanted {}", c.status));
        }
        if err.contains("panicked") || err.contains("RUST_BACKTRACE") {
            why.push("panicked".into());
        }
        if err.contains("Os {") || err.contains("Error(") {
            why.push("a debug dump in the message".into());
        }
        for s in &c.says {
            if !text.contains(s) {
                why.push(format!("does not say '{s}'"));
            }
        }
        if c.status == 0 && (out.contains("NaN") || out.contains("inf")) {
            why.push("NaN or inf in the output".into());
        }
        if !why.is_empty() {
            failures.push(format!(
                "{shown}\n    {}\n    ({took:?}) stderr: {}",
                why.join("; "),
                err.trim()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        failures.is_empty(),
        "{} of {} hostile inputs misbehaved:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// A touchdown the monitor judges at the 0.5 m/s of a landing with a barometer (the barometer
/// failed earlier in the flight, and was back) is not also called "within the 1 m/s" of a
/// blind one: the two messages contradicted each other (an outside tester).
#[test]
fn a_touchdown_is_judged_by_one_limit_in_fly_s_messages() {
    let dir = std::env::temp_dir();
    let args: Vec<String> =
        "fly --format json --event link-loss@1.8..2.60 --event sensor-glitch@2.60..4.60:all"
            .split_whitespace()
            .map(str::to_string)
            .collect();
    let (status, _, err, _) = run(&args, &dir);
    assert_eq!(status, Some(0), "{err}");
    let judged_at_half = err.contains("I3") && err.contains("at most 0.5 m/s");
    assert!(
        !(judged_at_half && err.contains("within the 1 m/s")),
        "{err}"
    );
}

/// Random argument vectors from the command line's own words (subcommands, options, values
/// hostile and plausible): whatever the mix, `sim-host` answers with exit status 0, 1 or 2
/// within the deadline, never a panic or a signal. Shrinks to the shortest failing vector.
mod random_argv {
    use super::*;
    use proptest::prelude::*;

    const SUBCOMMANDS: &[&str] = &["ara", "fly", "estimate", "atmosphere", "paper", "calibrate"];
    const OPTIONS: &[&str] = &[
        "--payload",
        "--field-elevation",
        "--isa-dev",
        "--qnh",
        "--battery-voltage",
        "--target-alt",
        "--duration",
        "--gusts",
        "--wind",
        "--rate-hz",
        "--seed",
        "--event",
        "--command",
        "--param",
        "--told-payload",
        "--battery-capacity-ah",
        "--battery-charge",
        "--voltages",
        "--payloads",
        "--field-elevations",
        "--throttles",
        "--density",
        "--method",
        "--service-margin",
        "--from",
        "--to",
        "--step",
        "--format",
        "--airframe",
        "--points",
        "--set",
        "--reject",
        "--no-noise",
        "--exact",
        "--link",
        "--sensor-errors",
        "--landing-timeout",
    ];
    const VALUES: &[&str] = &[
        "0",
        "-1",
        "1",
        "2.5",
        "10",
        "1e308",
        "-1e308",
        "nan",
        "inf",
        "-inf",
        "",
        ",",
        "1,,2",
        "0:5:1",
        "5:0:1",
        "0:1:0",
        "0:1:inf",
        "1:2:1e-9",
        "link-loss@2..3",
        "bogus@1",
        "climb_p=3",
        "climb_p=",
        "=1",
        "json",
        "csv",
        "xml",
        "isa",
        "fixed",
        "static",
        "dynamic",
        "f450-3s",
        "paper-lab",
        "/dev/null",
        "/nonexistent",
        "in-process",
        "serial:/dev/null",
        "typical",
        "-",
        "--",
        "0,0,0",
        "1,2,3,4",
        "mass_kg=-1",
    ];

    fn argv() -> impl Strategy<Value = Vec<String>> {
        (
            proptest::sample::select(SUBCOMMANDS),
            proptest::collection::vec(
                (
                    proptest::sample::select(OPTIONS),
                    proptest::option::of(proptest::sample::select(VALUES)),
                ),
                0..5,
            ),
        )
            .prop_map(|(sub, opts)| {
                let mut v = vec![sub.to_string()];
                for (o, val) in opts {
                    v.push(o.to_string());
                    if let Some(x) = val {
                        v.push(x.to_string());
                    }
                }
                // A flight or a grid that is valid flies: keep them short.
                if sub == "fly" {
                    v.extend([
                        "--duration".into(),
                        "1".into(),
                        "--target-alt".into(),
                        "1".into(),
                    ]);
                }
                v
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(150))]

        #[test]
        fn any_argument_vector_gets_an_answer(args in argv()) {
            let dir = std::env::temp_dir().join(format!("aloft-argv-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let (status, _out, err, took) = run(&args, &dir);
            prop_assert!(
                matches!(status, Some(0..=2)),
                "sim-host {}: status {status:?} after {took:?}: {err}",
                args.join(" ")
            );
            prop_assert!(!err.contains("panicked"), "sim-host {}: {err}", args.join(" "));
        }
    }
}
