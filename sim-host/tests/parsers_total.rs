//! Totality of every parser of the host: on any text, each returns a value or an error, never
//! panics, and what it accepts is within its documented ranges. Random texts are built from the
//! grammar's own pieces (so that they get past the first check) mixed with junk, and shrunk to
//! the smallest failing input on a failure.

use std::path::Path;

use proptest::prelude::*;
use sim_host::ara::parse_list;
use sim_host::commands::TimedCommand;
use sim_host::events::Event;
use sim_host::scenario::Scenario;

/// Numbers as a hostile user types them.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| x.to_string()),
        (-1e4f64..1e4).prop_map(|x| format!("{x}")),
        (0u32..100).prop_map(|x| x.to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-0".to_string()),
        Just(String::new()),
        "[0-9eE.+-]{1,8}",
    ]
}

/// A number a user might mean: mostly plausible, sometimes not.
fn plausible() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (0.0f64..50.0).prop_map(|x| format!("{x:.3}")),
        1 => number(),
    ]
}

/// An event or command of the grammar's shape with random numbers, or one of junk.
fn shaped(
    kinds: &'static [&'static str],
    pieces: &'static [&'static str],
) -> impl Strategy<Value = String> {
    prop_oneof![
        (
            proptest::sample::select(kinds),
            plausible(),
            plausible(),
            plausible(),
            0..4u8
        )
            .prop_map(|(k, a, b, c, form)| match form {
                0 => format!("{k}@{a}"),
                1 => format!("{k}@{a}:{c}"),
                2 => format!("{k}@{a}..{b}"),
                _ => format!("{k}@{a}..{b}:{c}"),
            }),
        spec_text(pieces),
    ]
}

const EVENT_KINDS: &[&str] = &[
    "payload-drop",
    "link-loss",
    "baro-freeze",
    "baro-offset",
    "battery-sag",
    "motor-weak",
    "time-shift",
    "resend",
    "sensor-glitch",
];
const COMMAND_KINDS: &[&str] = &["arm", "disarm", "land", "takeoff", "set-altitude"];

/// A text of grammar pieces, numbers and separators.
fn spec_text(pieces: &'static [&'static str]) -> impl Strategy<Value = String> {
    proptest::collection::vec(
        prop_oneof![
            proptest::sample::select(pieces).prop_map(str::to_string),
            number(),
            "[ -~]{0,4}",
        ],
        0..8,
    )
    .prop_map(|parts| parts.concat())
}

const EVENT_PIECES: &[&str] = &[
    "payload-drop@",
    "link-loss@",
    "baro-freeze@",
    "baro-offset@",
    "baro-spikes@",
    "battery-sag@",
    "motor-weak@",
    "time-shift@",
    "resend@",
    "sensor-glitch@",
    "..",
    ":",
    "@",
    "baro",
    "imu",
    "battery",
    "all",
];
const COMMAND_PIECES: &[&str] = &[
    "arm@",
    "disarm@",
    "land@",
    "takeoff@",
    "set-altitude@",
    "param@",
    "climb_p=",
    "qnh_pa=",
    ":",
    "=",
    "@",
];
const SCENARIO_KEYS: &[&str] = &[
    "payload_kg",
    "field_elevation_m",
    "isa_dev_k",
    "qnh_pa",
    "battery_v",
    "gusts_m_s",
    "rate_hz",
    "seed",
    "battery_capacity_ah",
    "battery_charge",
    "battery_resistance_ohm",
    "target_alt_m",
    "hold_s",
    "told_payload_kg",
    "landing_timeout_s",
    "climb_p",
    "noise",
    "sensor_errors",
    "wind_m_s",
    "max_touchdown_m_s",
    "landed",
    "bands",
    "failsafes",
];

/// A scenario file with random values in random fields of random tables.
fn scenario_text() -> impl Strategy<Value = String> {
    let line = (
        proptest::sample::select(SCENARIO_KEYS),
        prop_oneof![
            6 => plausible(),
            1 => number(),
            1 => Just("\"typical\"".to_string()),
            1 => Just("\"bogus\"".to_string()),
            1 => Just("true".to_string()),
            1 => plausible().prop_map(|n| format!("[{n}, {n}, {n}]")),
            1 => Just("[1.0]".to_string()),
            1 => Just("{ from_s = 5, to_s = 1, min_agl_m = 2, max_agl_m = 1 }".to_string()),
        ],
    )
        .prop_map(|(k, v)| format!("{k} = {v}\n"));
    (
        proptest::collection::vec(line.clone(), 0..3),
        proptest::collection::vec(line.clone(), 0..2),
        proptest::collection::vec(line, 0..2),
        shaped(EVENT_KINDS, EVENT_PIECES),
        any::<bool>(),
    )
        .prop_map(|(world, flight, params, event, with_flight)| {
            let mut t = format!("events = [{event:?}]\n\n[world]\n{}", world.concat());
            if with_flight {
                t.push_str("\n[flight]\ntarget_alt_m = 5.0\nhold_s = 2.0\n");
            } else {
                t.push_str("\n[flight]\n");
            }
            t.push_str(&flight.concat());
            t.push_str("\n[params]\n");
            t.push_str(&params.concat());
            t
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn lists_parse_or_refuse_and_stay_in_range(text in spec_text(&[",", ":", ",,", "::"])) {
        if let Ok(values) = parse_list("x", &text, (-10.0, 10.0)) {
            prop_assert!(!values.is_empty() && values.len() <= 100_000);
            for v in values {
                prop_assert!(v.is_finite() && (-10.0..=10.0).contains(&v), "{v} from '{text}'");
            }
        }
    }

    #[test]
    fn events_parse_or_refuse_and_hold_finite_numbers(text in shaped(EVENT_KINDS, EVENT_PIECES)) {
        if let Ok(e) = Event::parse(&text) {
            let shown = format!("{e:?}");
            prop_assert!(!shown.contains("NaN") && !shown.contains("inf"), "'{text}': {shown}");
        }
    }

    #[test]
    fn commands_parse_or_refuse_and_hold_finite_numbers(text in shaped(COMMAND_KINDS, COMMAND_PIECES)) {
        if let Ok(c) = TimedCommand::parse(&text) {
            let shown = format!("{c:?}");
            prop_assert!(!shown.contains("NaN") && !shown.contains("inf"), "'{text}': {shown}");
        }
    }

    #[test]
    fn scenario_files_parse_or_refuse_with_a_line(text in scenario_text()) {
        match Scenario::parse(&text, Path::new("random.toml")) {
            Ok(s) => {
                let c = &s.config;
                prop_assert!(c.payload_kg.is_finite() && c.dt_s > 0.0 && c.dt_s <= 0.02);
                prop_assert!(s.plan.hold_s.is_finite() && s.plan.target_alt_agl_m >= 0.5);
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.starts_with("random.toml:"), "{m}");
            }
        }
    }

    #[test]
    fn airframe_files_parse_or_refuse(
        lines in proptest::collection::vec(
            (proptest::sample::select(&["mass_kg", "arm_length_m", "[rotor]", "radius_m", "[motor]", "max_voltage_v", "speed_per_volt", "inertia_kg_m2", "drag_area_m2"][..]), number()),
            0..12,
        )
    ) {
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../airframes/f450-3s.toml"),
        )
        .unwrap();
        let mut text = base.clone();
        for (k, v) in &lines {
            if k.starts_with('[') {
                text.push_str(&format!("\n{k}\n"));
            } else {
                text = text.replacen(&format!("{k} = "), &format!("{k} = {v} #"), 1);
            }
        }
        if let Ok(a) = sim_host::airframes::parse(&text, "random.toml") {
            prop_assert!(a.airframe.validate().is_ok());
        }
    }

    #[test]
    fn points_files_parse_or_refuse(rows in proptest::collection::vec(
        proptest::collection::vec(number(), 0..5).prop_map(|c| c.join(",")), 0..6)
    ) {
        let text = format!("voltage,payload_kg,altitude_pct\n{}", rows.join("\n"));
        let _ = sim_host::calibrate::parse_points(&text, "random.csv");
    }
}
