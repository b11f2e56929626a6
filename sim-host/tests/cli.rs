//! The command line as users and scripts see it: outputs, column names, exit codes, errors.

use std::process::{Command, Output};

fn sim_host(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sim-host"))
        .args(args)
        .output()
        .expect("sim-host runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn ara_on_defaults_prints_a_table() {
    let o = sim_host(&["ara"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    for c in [
        "voltage",
        "payload_kg",
        "ceiling_msl_m",
        "service_ceiling_msl_m",
        "can_lift",
    ] {
        assert!(header.contains(c), "{header}");
    }
    // The paper's grid: 5 voltages x 3 payloads.
    assert_eq!(lines.count(), 15);
    assert!(
        text.contains("-----"),
        "cannot-lift cells are marked as in the paper:\n{text}"
    );
}

#[test]
fn ara_csv_has_the_spec_columns_and_monotonic_ceilings() {
    let o = sim_host(&[
        "ara",
        "--format",
        "csv",
        "--voltages",
        "3:5:0.5",
        "--payloads",
        "0.5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text.lines();
    // The SPEC's columns first, in its order; the hover columns after them.
    assert_eq!(
        lines.next().unwrap(),
        "voltage,payload_kg,field_elevation_m,isa_dev_k,ceiling_msl_m,ceiling_agl_m,service_ceiling_msl_m,can_lift,\
         hover_throttle,hover_current_a,hover_power_w,hover_endurance_min,service_hover_current_a,service_endurance_min"
    );
    let ceilings: Vec<f64> = lines
        .filter_map(|l| l.split(',').nth(4).and_then(|c| c.parse().ok()))
        .collect();
    assert!(ceilings.len() >= 3, "{text}");
    assert!(
        ceilings.windows(2).all(|w| w[1] > w[0]),
        "more voltage, higher ceiling: {ceilings:?}"
    );
}

#[test]
fn atmosphere_matches_published_isa() {
    let o = sim_host(&[
        "atmosphere",
        "--from",
        "0",
        "--to",
        "20000",
        "--step",
        "1000",
        "--format",
        "csv",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "altitude_m,density_kg_m3,pressure_pa,temperature_k"
    );
    // ICAO / US Standard Atmosphere 1976 (geometric altitude): density, pressure, temperature.
    let published = [
        (0.0, 1.2250, 101_325.0, 288.15),
        (1_000.0, 1.1117, 89_876.0, 281.65),
        (5_000.0, 0.736_43, 54_048.0, 255.68),
        (11_000.0, 0.364_80, 22_700.0, 216.77),
        (20_000.0, 0.088_910, 5_529.3, 216.65),
    ];
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    for (z, rho, p, t) in published {
        let row = rows.iter().find(|r| r[0] == z).expect("row present");
        for (got, want) in [(row[1], rho), (row[2], p), (row[3], t)] {
            assert!(
                ((got - want) / want).abs() < 5e-4,
                "at {z} m: {got} vs {want}"
            );
        }
    }
}

#[test]
fn fly_json_has_the_spec_keys() {
    let o = sim_host(&[
        "fly",
        "--target-alt",
        "5",
        "--duration",
        "3",
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    for k in [
        "max_altitude_m",
        "final_altitude_m",
        "overshoot_m",
        "settling_time_s",
        "rms_hold_error_m",
        "landed",
        "touchdown_speed_m_s",
        "ceiling_estimate_msl_m",
        "frames_sent",
        "frames_received",
        "frames_rejected",
        "sim_steps",
        "wall_time_s",
    ] {
        assert!(v.get(k).is_some(), "missing {k}: {v}");
    }
    assert_eq!(v["landed"], true);
    assert_eq!(v["frames_rejected"], 0);
}

#[test]
fn bad_input_exits_2_and_names_the_option() {
    for (args, needle) in [
        (vec!["ara", "--voltages", "1,abc"], "--voltages"),
        (vec!["ara", "--payloads", "-2"], "--payloads"),
        (vec!["ara", "--density", "thick"], "--density"),
        (
            vec!["ara", "--airframe", "/no/such/file.toml"],
            "/no/such/file.toml",
        ),
        (vec!["ara", "--isa-dev", "60"], "--isa-dev"),
        (vec!["fly", "--link", "carrier-pigeon"], "--link"),
        (vec!["fly", "--field-elevation", "25000"], "field-elevation"),
        (vec!["atmosphere", "--step", "0"], "--step"),
    ] {
        let o = sim_host(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(stdout(&o).is_empty());
    }
}

#[test]
fn bad_airframe_file_names_file_field_and_range() {
    let dir = std::env::temp_dir().join(format!("aloft-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("heavy.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../airframes/f450-3s.toml"
    ))
    .unwrap();
    std::fs::write(&path, text.replace("mass_kg = 0.95", "mass_kg = 500.0")).unwrap();
    let o = sim_host(&["ara", "--airframe", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("heavy.toml") && e.contains("mass_kg") && e.contains("500") && e.contains("200"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["ara", "fly", "atmosphere", "estimate", "scenario"] {
        let o = sim_host(&[sub, "--help"]);
        assert!(o.status.success());
        assert!(stdout(&o).contains("--format"), "{sub}");
    }
}

#[test]
fn estimate_json_has_the_spec_keys() {
    let o = sim_host(&[
        "estimate",
        "--payload",
        "0.3",
        "--field-elevation",
        "1000",
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for key in [
        "can_lift",
        "ceiling_msl_m",
        "ceiling_agl_m",
        "service_ceiling_msl_m",
        "service_ceiling_agl_m",
        "hover_throttle",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    let o = sim_host(&["estimate", "--battery-voltage", "400"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--battery-voltage") && stderr(&o).contains("0 to 100"));
    // A nearly empty pack: the thrust/weight follows the voltage squared, not a floor (an
    // outside tester saw 0.14 from 0 to 2 V, the firmware's thrust model stopping at 20 %).
    let tw = |v: &str| {
        let o = sim_host(&["estimate", "--battery-voltage", v, "--format", "json"]);
        assert!(o.status.success(), "{v} V: {}", stderr(&o));
        let j: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        j["thrust_to_weight"].as_f64().unwrap()
    };
    let (full, one, zero) = (tw("11.1"), tw("1"), tw("0"));
    let expected = full / 11.1f64.powi(2);
    assert!(
        (one - expected).abs() < 0.01 * expected + 1e-4,
        "{one} against {expected}"
    );
    assert!(zero < 1e-3, "{zero} at 0 V");
}

#[test]
fn scenario_exits_one_on_a_failure_and_writes_junit() {
    let dir = std::env::temp_dir().join(format!("aloft-cli-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("hop.toml");
    std::fs::write(
        &file,
        "[world]\nrate_hz = 250.0\n[flight]\ntarget_alt_m = 3.0\nhold_s = 3.0\n[expect]\nlanded = true\nmax_settling_s = 4.0\n",
    )
    .unwrap();
    let junit = dir.join("report.xml");
    let f = file.to_str().unwrap();
    let j = junit.to_str().unwrap();
    let ok = sim_host(&["scenario", f, "--junit", j]);
    assert!(ok.status.success(), "{}{}", stdout(&ok), stderr(&ok));
    assert!(stdout(&ok).contains("1 of 1 scenarios passed"));
    assert!(std::fs::read_to_string(&junit)
        .unwrap()
        .contains("failures=\"0\""));
    // A broken gain: the same scenario must fail, exit 1, and say why.
    let bad = sim_host(&["scenario", f, "--junit", j, "--param", "altitude_p=0.05"]);
    assert_eq!(bad.status.code(), Some(1), "{}", stdout(&bad));
    assert!(stdout(&bad).contains("FAIL"), "{}", stdout(&bad));
    assert!(std::fs::read_to_string(&junit)
        .unwrap()
        .contains("<failure"));
    // Bad input: exit 2 with the file, line and field.
    std::fs::write(&file, "[flight]\ntarget_alt_m = -4.0\nhold_s = 3.0\n").unwrap();
    let o = sim_host(&["scenario", f]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("hop.toml:2: flight.target_alt_m") && e.contains("outside"),
        "{e}"
    );
    let o = sim_host(&["scenario", f, "--param", "warp=9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not a parameter"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).ok();
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("aloft-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// An SVG that parses as XML with an `<svg>` root, and a PNG whose signature and IHDR chunk
/// are right, with the size asked for.
fn assert_valid_plots(svg: &std::path::Path, png: &std::path::Path, words: &[&str]) {
    let text = std::fs::read_to_string(svg).unwrap();
    let mut reader = quick_xml::Reader::from_str(&text);
    let mut root = None;
    loop {
        match reader.read_event() {
            Ok(quick_xml::events::Event::Start(e)) if root.is_none() => {
                root = Some(e.name().into_inner().to_string())
            }
            Ok(quick_xml::events::Event::Eof) => break,
            Ok(_) => {}
            Err(e) => panic!("{}: not well-formed XML: {e}", svg.display()),
        }
    }
    assert_eq!(root.as_deref(), Some("svg"));
    for w in words {
        assert!(text.contains(w), "{} lacks '{w}'", svg.display());
    }
    let bytes = std::fs::read(png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    assert_eq!(width, 960);
}

#[test]
fn ara_plot_writes_valid_svg_and_png() {
    let dir = scratch("ara-plot");
    let (svg, png) = (dir.join("ara.svg"), dir.join("ara.png"));
    for p in [&svg, &png] {
        let o = sim_host(&["ara", "--plot", p.to_str().unwrap(), "--format", "csv"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(stdout(&o).lines().count(), 16, "the table is still printed");
    }
    assert_valid_plots(&svg, &png, &["control voltage, V", "payload 0.5 kg"]);
    let o = sim_host(&["ara", "--plot", "/tmp/x.gif"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--plot") && stderr(&o).contains(".svg or .png"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fly_plot_and_log_record_the_flight() {
    let dir = scratch("fly-plot");
    let (svg, png, log) = (dir.join("f.svg"), dir.join("f.png"), dir.join("f.csv"));
    for p in [&svg, &png] {
        let o = sim_host(&[
            "fly",
            "--target-alt",
            "3",
            "--duration",
            "3",
            "--plot",
            p.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_valid_plots(
        &svg,
        &png,
        &["climb rate, m/s", "total rotor thrust, N", "estimated"],
    );
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let alt = |r: &Vec<&str>| r[col("altitude_agl_m")].parse::<f64>().unwrap();
    let peak = rows.iter().map(alt).fold(0.0, f64::max);
    assert!((peak - 3.0).abs() < 0.2, "peak {peak}");
    assert!(rows.iter().any(|r| r[col("mode")] == "hold"));
    assert_eq!(rows.last().unwrap()[col("mode")], "disarmed");
    let t: Vec<f64> = rows
        .iter()
        .map(|r| r[col("time_s")].parse().unwrap())
        .collect();
    assert!(
        t.windows(2).all(|w| w[1] > w[0]),
        "one row per step, in order"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn paper_tables() -> String {
    format!(
        "{}/../docs/data/paper-tables.csv",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn calibrate_finds_the_linear_density_law_behind_the_papers_tables() {
    let o = sim_host(&[
        "calibrate",
        "--points",
        &paper_tables(),
        "--density",
        "all",
        "--fit",
        "speed_per_volt,norm_m,field:2,mass_kg",
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let fits = v["fits"].as_array().unwrap();
    let rms = |d: &str| {
        fits.iter().find(|f| f["density"] == d).unwrap()["rms_residual"]
            .as_f64()
            .unwrap()
    };
    // The linear law fits to a quarter of a percentage point; the others are ten times worse.
    assert!(rms("linear") < 0.3, "{}", rms("linear"));
    for other in ["exponential", "isa"] {
        assert!(rms(other) > 10.0 * rms("linear"), "{other}: {}", rms(other));
    }
    let param = |name: &str| {
        v["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["density"] == "linear" && p["parameter"] == name)
            .map(|p| (p["value"].as_f64().unwrap(), p["std_error"].as_f64()))
            .unwrap()
    };
    // 100 % is where the linear density reaches zero; the mass is Table 1's 1.2 kg.
    let (norm, norm_se) = param("norm_m");
    assert!((norm - 15_676.0).abs() < 3.0 * norm_se.unwrap(), "{norm}");
    let (mass, mass_se) = param("mass_kg");
    assert!((mass - 1.2).abs() < 2.0 * mass_se.unwrap(), "{mass}");
    // The two cells that contradict the rest of Table 2 are the ones rejected.
    let rejected: Vec<(f64, f64)> = v["residuals"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["density"] == "linear" && r["status"] == "rejected")
        .map(|r| {
            (
                r["voltage"].as_f64().unwrap(),
                r["payload_kg"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(rejected, vec![(4.0, 1.0), (5.0, 1.0)]);
    // Location 2's "-----" cells: the fitted machine cannot lift there either.
    let agree = v["residuals"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["density"] == "linear" && r["status"] == "cannot-lift-agrees")
        .count();
    assert_eq!(agree, 3);
}

#[test]
fn calibrate_errors_name_the_file_line_and_option() {
    let dir = scratch("calibrate-bad");
    let bad = dir.join("bad.csv");
    std::fs::write(
        &bad,
        "voltage,payload_kg,altitude_pct\n1,0.5,20\n2,zero,40\n",
    )
    .unwrap();
    let o = sim_host(&["calibrate", "--points", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("bad.csv:3: payload_kg: 'zero' is not a number"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&["calibrate", "--points", &paper_tables(), "--fit", "thrust"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--fit: 'thrust' is not a parameter"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&[
        "calibrate",
        "--points",
        &paper_tables(),
        "--set",
        "norm_m=abc",
    ]);
    assert!(stderr(&o).contains("--set: 'norm_m=abc'"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn paper_prints_every_cell_of_tables_2_and_3_and_writes_the_figures() {
    let dir = scratch("paper");
    let o = sim_host(&["paper", "--format", "csv", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("table,location,voltage,payload_kg,altitude_pct,"),
        "{header}"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| {
            // The reason column is quoted and may hold commas; split outside quotes.
            let mut out = vec![String::new()];
            let mut quoted = false;
            for ch in l.chars() {
                match ch {
                    '"' => quoted = !quoted,
                    ',' if !quoted => out.push(String::new()),
                    c => out.last_mut().unwrap().push(c),
                }
            }
            out
        })
        .collect();
    assert_eq!(rows.len(), 30);
    assert_eq!(rows.iter().filter(|r| r[0] == "2").count(), 15);
    assert_eq!(rows.iter().filter(|r| r[0] == "3").count(), 15);
    for r in &rows {
        let cannot = r[1] == "2" && r[2] == "1";
        assert_eq!(r[4].is_empty(), cannot, "{r:?}");
        if !cannot {
            let sim: f64 = r[4].parse().unwrap();
            let published: f64 = r[5].parse().unwrap();
            let diff: f64 = r[6].parse().unwrap();
            assert!((published - sim - diff).abs() < 0.011, "{r:?}");
            if r[7] == "false" {
                assert!(diff.abs() < 0.5, "{r:?}");
            }
        }
    }
    for f in ["tables.csv", "calibration.csv"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 100, "{f}");
    }
    for fig in ["fig5", "fig6", "fig7"] {
        assert_valid_plots(
            &dir.join(format!("{fig}.svg")),
            &dir.join(format!("{fig}.png")),
            &["Fig."],
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_draining_battery_sags_and_brings_the_machine_down_on_its_failsafe() {
    let dir = scratch("battery");
    let log = dir.join("b.csv");
    let o = sim_host(&[
        "fly",
        "--battery-capacity-ah",
        "0.5",
        "--battery-charge",
        "0.15",
        "--duration",
        "120",
        "--log",
        log.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(
        v["failsafes"],
        serde_json::json!(["battery_critical"]),
        "{v}"
    );
    assert_eq!(v["landed"], true);
    assert!(v["touchdown_speed_m_s"].as_f64().unwrap() < 0.6);
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "battery_v").unwrap();
    let volts: Vec<f64> = lines
        .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
        .collect();
    // Sags from the 3S pack's 15 % charge (about 11.1 V at rest) below the 9.4 V critical level.
    assert!(volts[0] > 11.0 && volts.iter().cloned().fold(f64::MAX, f64::min) < 9.4);
    let o = sim_host(&["fly", "--battery-capacity-ah", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--battery-capacity-ah"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ara_takes_throttles_as_shares_of_the_maximum_voltage() {
    let by_throttle = sim_host(&[
        "ara",
        "--airframe",
        "f450-3s",
        "--throttles",
        "0.9,1",
        "--format",
        "csv",
    ]);
    let by_voltage = sim_host(&[
        "ara",
        "--airframe",
        "f450-3s",
        "--voltages",
        "9.99,11.1",
        "--format",
        "csv",
    ]);
    assert!(by_throttle.status.success(), "{}", stderr(&by_throttle));
    assert_eq!(stdout(&by_throttle), stdout(&by_voltage));
    let o = sim_host(&["ara", "--throttles", "1.5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--throttles: 1.5 is outside the allowed range 0 to 1"));
}

/// A campaign split into shards (`verify --shard K/N`) and merged (`sim-host merge`) gives the
/// report of one run: the same flights, counts, invariants and failing flights; only the wall
/// time, the rate and the shard differ. Shards that are not one campaign's are refused.
#[test]
fn four_shards_merged_equal_one_run() {
    let dir = std::env::temp_dir().join(format!("aloft-shards-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "verify",
            "--flights",
            "60",
            "--seed",
            "7",
            "--format",
            "json",
        ];
        args.extend_from_slice(extra);
        let o = sim_host(&args);
        assert!(o.status.code().is_some_and(|c| c <= 1), "{}", stderr(&o));
        stdout(&o)
    };
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).expect("JSON");
    let whole = parse(&run(&[]));
    let mut files = Vec::new();
    for k in 1..=4 {
        let text = run(&["--shard", &format!("{k}/4")]);
        let shard = parse(&text);
        assert_eq!(shard["flights"], 15, "{shard}");
        assert_eq!(shard["shard"], format!("{k}/4"));
        let path = dir.join(format!("s{k}.json"));
        std::fs::write(&path, text).unwrap();
        files.push(path.display().to_string());
    }
    let mut args = vec!["merge", "--format", "json"];
    args.extend(files.iter().map(String::as_str));
    let o = sim_host(&args);
    let merged = parse(&stdout(&o));
    let failing = whole["failing"].as_u64().unwrap();
    assert_eq!(
        o.status.code(),
        Some(i32::from(failing > 0)),
        "{}",
        stderr(&o)
    );
    for (key, value) in whole.as_object().unwrap() {
        if ["wall_time_s", "flights_per_s", "shard"].contains(&key.as_str()) {
            continue;
        }
        assert_eq!(&merged[key], value, "{key}");
    }
    assert_eq!(merged["shard"], "1-4/4");
    // A shard missing, a shard twice, another campaign's shard.
    let o = sim_host(&["merge", &files[0], &files[1], &files[3]]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("shards missing of 4: 3/4"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&["merge", &files[0], &files[0], &files[2], &files[3]]);
    assert!(stderr(&o).contains("shard 1/4 is also"), "{}", stderr(&o));
    let other = dir.join("other.json");
    let o = sim_host(&[
        "verify",
        "--flights",
        "60",
        "--seed",
        "8",
        "--shard",
        "2/4",
        "--format",
        "json",
    ]);
    std::fs::write(&other, stdout(&o)).unwrap();
    let o = sim_host(&[
        "merge",
        &files[0],
        &other.display().to_string(),
        &files[2],
        &files[3],
    ]);
    assert!(
        stderr(&o).contains("field 'seed' is 8, but 7"),
        "{}",
        stderr(&o)
    );
    // A report edited so that it no longer holds together: a count beyond its flights, an
    // invariants table that says more failing flights than it lists, a field no report has
    // (an outside tester: "0 failing" above an I3 failing 1 flight merged into a pass).
    let edited_path = dir.join("edited.json");
    let mut edited = parse(&std::fs::read_to_string(&files[2]).unwrap());
    edited["refused_to_arm"] = serde_json::json!(1_000_000);
    let mut contradicts = parse(&std::fs::read_to_string(&files[2]).unwrap());
    contradicts["invariants"][2]["flights_failing"] = serde_json::json!(1);
    contradicts["invariants"][2]["violations"] = serde_json::json!(1);
    let mut unknown = parse(&std::fs::read_to_string(&files[2]).unwrap());
    unknown["bogus"] = serde_json::json!(1);
    for (report, says) in [
        (
            &edited,
            "field 'refused_to_arm' is 1000000, more than its 15 flights",
        ),
        (
            &contradicts,
            "field 'invariants.I3.flights_failing' is 1, more than its",
        ),
        (&unknown, "unknown field `bogus`"),
    ] {
        std::fs::write(&edited_path, report.to_string()).unwrap();
        let o = sim_host(&[
            "merge",
            &files[0],
            &files[1],
            &edited_path.display().to_string(),
            &files[3],
        ]);
        assert_eq!(o.status.code(), Some(2), "{says}");
        assert!(stderr(&o).contains(says), "{says}: {}", stderr(&o));
    }
    for bad in ["0/4", "5/4", "2", "x/y"] {
        let o = sim_host(&["verify", "--flights", "4", "--shard", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(stderr(&o).contains("--shard"), "{bad}: {}", stderr(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A climb too slow to reach the target in the run, neither clamped nor failed, is warned
/// about; a flight that reaches it is not.
#[test]
fn a_target_never_reached_is_warned_about() {
    let o = sim_host(&[
        "fly",
        "--param",
        "service_margin=1.01",
        "--payload",
        "2.2",
        "--target-alt",
        "30",
        "--duration",
        "5",
    ]);
    assert!(
        stderr(&o).contains("of the 30 m asked (the setpoint was not clamped)"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&["fly", "--target-alt", "5", "--duration", "5"]);
    assert!(!stderr(&o).contains("m asked"), "{}", stderr(&o));
}

/// A campaign in which no flight flew (an airframe the firmware refuses to arm: motors too
/// slow to hold the attitude) tested nothing in the air: warned, exit status 1.
#[test]
fn a_campaign_in_which_nothing_flew_fails() {
    let dir = std::env::temp_dir().join(format!("aloft-nothing-flew-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("slow.toml");
    let text = std::fs::read_to_string(format!(
        "{}/../airframes/f450-3s.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let slow: String = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("time_constant_s") {
                "time_constant_s = 0.1201".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&file, slow).unwrap();
    let o = sim_host(&[
        "verify",
        "--flights",
        "4",
        "--airframe",
        &file.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no flight flew: 4 of 4 refused to arm"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The last flight number there is can be flown (`--first` u64::MAX with one flight).
#[test]
fn the_last_flight_number_is_a_flight() {
    let o = sim_host(&[
        "verify",
        "--first",
        "18446744073709551615",
        "--flights",
        "1",
        "--format",
        "json",
    ]);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("JSON");
    assert_eq!(report["flights"], 1);
}

/// The brushless example airframe: the same full-throttle thrust as f450-3s at sea level, a
/// higher ceiling (thinner air unloads the motor), and hover columns that follow the air: more
/// throttle, current and power at 4,000 m, and the endurance the capacity gives at that current.
#[test]
fn a_brushless_airframe_reaches_higher_and_hovers_shorter_up_high() {
    let file = format!(
        "{}/../airframes/f450-3s-brushless.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let rows = |airframe: &str| -> Vec<Vec<String>> {
        let o = sim_host(&[
            "ara",
            "--airframe",
            airframe,
            "--throttles",
            "1",
            "--payloads",
            "0.5",
            "--field-elevations",
            "0,4000",
            "--battery-capacity-ah",
            "2.2",
            "--format",
            "csv",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        stdout(&o)
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(String::from).collect())
            .collect()
    };
    let num = |r: &[String], i: usize| -> f64 { r[i].parse().unwrap_or(f64::NAN) };
    let brushless = rows(&file);
    let paper = rows("f450-3s");
    assert_eq!(brushless.len(), 2);
    // ceiling_msl_m is column 4; hover_throttle 8, hover_current_a 9, hover_power_w 10,
    // hover_endurance_min 11.
    assert!(
        num(&brushless[0], 4) > num(&paper[0], 4) + 1_000.0,
        "{brushless:?} vs {paper:?}"
    );
    let (low, high) = (&brushless[0], &brushless[1]);
    for col in [8, 9, 10] {
        assert!(
            num(high, col) > num(low, col),
            "column {col}: {low:?} {high:?}"
        );
    }
    for r in [low, high] {
        let minutes = 60.0 * 2.2 * 0.8 / num(r, 9);
        assert!((num(r, 11) - minutes).abs() < 0.06, "{r:?}");
    }
}

/// A thrust-stand table fitted end to end: the motor and propeller within a few standard errors
/// of the model that made the (noisy, synthetic) table, and an airframe file `ara` flies.
#[test]
fn a_thrust_stand_table_gives_a_brushless_airframe() {
    let dir = std::env::temp_dir().join(format!("aloft-stand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("fitted.toml");
    let table = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/data/stand-920kv-10x4.5.csv"
    );
    let o = sim_host(&[
        "calibrate",
        "--thrust-stand",
        table,
        "--airframe",
        "f450-3s",
        "--out",
        out.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let truth = [
        ("rotor.thrust_coefficient", 0.0142),
        ("rotor.torque_coefficient", 0.00186),
        ("motor.kv_rpm_per_v", 920.0),
        ("motor.resistance_ohm", 0.248),
        ("motor.no_load_current_a", 0.5),
    ];
    let params = v["parameters"].as_array().unwrap();
    for (name, want) in truth {
        let p = params.iter().find(|p| p["parameter"] == name).unwrap();
        let (value, se) = (
            p["value"].as_f64().unwrap(),
            p["standard_error"].as_f64().unwrap(),
        );
        assert!(
            (value - want).abs() < 4.0 * se,
            "{name}: {value} +- {se} vs {want}"
        );
    }
    let o = sim_host(&[
        "ara",
        "--airframe",
        out.to_str().unwrap(),
        "--throttles",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // --out without --thrust-stand is refused by the parser; so are the ceiling fit's options
    // with it, and an --out that is the table itself.
    let o = sim_host(&["calibrate", "--points", table, "--out", "x.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let o = sim_host(&["calibrate", "--thrust-stand", table, "--fit", "mass_kg"]);
    assert!(
        stderr(&o).contains("--fit: is for --points"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&["calibrate", "--thrust-stand", table, "--out", table]);
    assert!(
        stderr(&o).contains("the stand's table itself"),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// An ARA grid split into four shards and merged prints the table of one run, byte for byte,
/// in every format; a missing or repeated shard, or a shard of another grid, is refused.
#[test]
fn four_ara_shards_merged_equal_one_run() {
    let dir = std::env::temp_dir().join(format!("aloft-ara-shards-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let grid = [
        "ara",
        "--airframe",
        "f450-3s",
        "--throttles",
        "0.6:1:0.1",
        "--payloads",
        "0,0.5,1",
        "--field-elevations",
        "0,2000,4000",
        "--battery-capacity-ah",
        "2.2",
    ];
    let mut files = Vec::new();
    for k in 1..=4 {
        let shard = format!("{k}/4");
        let mut args = grid.to_vec();
        args.extend(["--shard", &shard, "--format", "json"]);
        let o = sim_host(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let path = dir.join(format!("ara-{k}.json"));
        std::fs::write(&path, stdout(&o)).unwrap();
        files.push(path.to_str().unwrap().to_string());
    }
    for format in ["table", "csv", "json"] {
        let mut args = grid.to_vec();
        args.extend(["--format", format]);
        let whole = sim_host(&args);
        let mut merge = vec!["merge", "--format", format];
        // In any order.
        merge.extend(files.iter().rev().map(String::as_str));
        let merged = sim_host(&merge);
        assert!(merged.status.success(), "{}", stderr(&merged));
        assert_eq!(stdout(&whole), stdout(&merged), "{format}");
    }
    let missing = sim_host(&["merge", &files[0], &files[1], &files[2]]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(
        stderr(&missing).contains("shard 4/4 is missing"),
        "{}",
        stderr(&missing)
    );
    let twice = sim_host(&["merge", &files[0], &files[0], &files[1], &files[2]]);
    assert!(stderr(&twice).contains("given twice"), "{}", stderr(&twice));
    let mut args = grid.to_vec();
    args[4] = "0.5:1:0.1";
    args.extend(["--shard", "4/4", "--format", "json"]);
    let other = dir.join("other.json");
    std::fs::write(&other, stdout(&sim_host(&args))).unwrap();
    let mixed = sim_host(&[
        "merge",
        &files[0],
        &files[1],
        &files[2],
        other.to_str().unwrap(),
    ]);
    assert!(
        stderr(&mixed).contains("another grid"),
        "{}",
        stderr(&mixed)
    );
    // Hand-edited shards (found by an outside tester): a row moved to another cell's index, and
    // a precision no formatter takes (it panicked).
    let text = std::fs::read_to_string(&files[1]).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["rows"][0][0] = serde_json::json!(5);
    let moved = dir.join("moved.json");
    std::fs::write(&moved, v.to_string()).unwrap();
    let o = sim_host(&[
        "merge",
        &files[0],
        moved.to_str().unwrap(),
        &files[2],
        &files[3],
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    assert!(
        stderr(&o).contains("does not give that cell's"),
        "{}",
        stderr(&o)
    );
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["rows"][0][1][4] = serde_json::json!({"Num": [0.53, 4_000_000_000u64]});
    let wide = dir.join("wide.json");
    std::fs::write(&wide, v.to_string()).unwrap();
    let o = sim_host(&[
        "merge",
        &files[0],
        wide.to_str().unwrap(),
        &files[2],
        &files[3],
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fly_warns_of_what_it_will_not_do() {
    // A zero duration lands at once; a drop heavier than the payload drops only the payload.
    let o = sim_host(&["fly", "--duration", "0", "--target-alt", "5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--duration 0"),
        "no warning: {}",
        stderr(&o)
    );
    let o = sim_host(&[
        "fly",
        "--duration",
        "5",
        "--target-alt",
        "2",
        "--event",
        "payload-drop@3:1000",
    ]);
    // Refused since the fifteenth session (an outside tester: a warning and exit 0 flew a
    // flight that was not the one asked for).
    assert!(!o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("drops 1000 kg of a 0 kg payload: a drop takes at most the payload carried"),
        "no error: {}",
        stderr(&o)
    );
}

#[test]
fn events_after_the_flight_are_one_warning_and_a_bad_payload_no_drop_warning() {
    let mut args = vec!["fly".to_string()];
    for k in 0..5 {
        args.push("--event".into());
        args.push(format!("baro-offset@{}..{}:-3", 100 + k, 101 + k));
    }
    let o = sim_host(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let late = stderr(&o).matches("after the flight ended").count();
    assert_eq!(late, 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("and 4 more events"), "{}", stderr(&o));
    let o = sim_host(&["fly", "--payload", "-1"]);
    assert!(!o.status.success());
    assert!(
        !stderr(&o).contains("only the payload can drop"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("--payload"), "{}", stderr(&o));
}

#[test]
fn an_out_of_range_arming_refusal_names_its_check() {
    let o = sim_host(&["fly", "--param", "motor_time_constant_s=2"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("OutOfRange") && stderr(&o).contains("motor time constant is above"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&["fly", "--param", "yaw_arm_m=0.0001"]);
    assert!(stderr(&o).contains("yaw arm is outside"), "{}", stderr(&o));
    // A timed command before the arming changed the parameter the check refused: named too
    // (the detail was taken from the parameters before it, and named the altimeter's check).
    let o = sim_host(&["fly", "--command", "param@0.5:motor_time_constant_s=2"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("motor time constant is above")
            && !stderr(&o).contains("altimeter table's ends"),
        "{}",
        stderr(&o)
    );
}

/// The ceiling guard's message names the highest altitude asked, a `set-altitude` above the
/// take-off's target included (it named the 10 m target of a flight asked to go to 20,000 m).
#[test]
fn the_ceiling_guard_names_the_highest_altitude_asked() {
    let o = sim_host(&[
        "fly",
        "--command",
        "set-altitude@3:20000",
        "--duration",
        "10",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("the 20000 m asked"), "{e}");
    assert!(!e.contains("the 10 m asked"), "{e}");
}

/// A number out of range is named as it was given, in exponent form when huge: a link loss to
/// `1e300` was reported with all of its 301 digits (an outside tester). The `--command` help
/// lists every form the parser takes, `clock@T:LOOP_HZ` included.
#[test]
fn huge_numbers_are_named_briefly_and_the_command_help_is_complete() {
    for args in [
        ["fly", "--event", "link-loss@5..1e300"],
        ["fly", "--command", "arm@1e300"],
        ["atmosphere", "--from", "1e300"],
    ] {
        let o = sim_host(&args);
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains("1e300"), "{e}");
        assert!(!e.contains("000000000000000000000"), "{e}");
    }
    let o = sim_host(&["fly", "--help"]);
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(help.contains("clock@T:LOOP_HZ (0 puts the board"), "{help}");
    // Counts and options too (an outside tester): a step of 1e-20 was "no values" (the count
    // wrapped), a margin of 1e300 and a row count of 2e304 printed every digit.
    for (args, says) in [
        (
            &["ara", "--voltages", "1:5:1e-20"][..],
            "--voltages: '1:5:1e-20' has 4e20 values",
        ),
        (
            &["ara", "--service-margin", "1e300"][..],
            "1e300 must be in",
        ),
        (
            &["atmosphere", "--step", "1e-5"][..],
            "gives 2000000000 rows",
        ),
        (
            &["atmosphere", "--step", "1e-300"][..],
            "1e-300 m is finer than the table's 1e-6 m",
        ),
        (&["fly", "--airframe", ""][..], "--airframe: is empty"),
        // Paths name their option (an outside tester), and an empty window says so.
        (
            &["fly", "--airframe", "/"][..],
            "--airframe: /: not a regular file",
        ),
        (
            &["ara", "--plot", "/no/such/folder/x.svg"][..],
            "--plot: /no/such/folder/x.svg: no folder /no/such/folder",
        ),
        (
            &["fly", "--event", "sensor-glitch@5..5:imu"][..],
            "the window 5..5 is empty",
        ),
        (&["fly", "--airframe", "nosuch"][..], "--airframe: 'nosuch'"),
        (
            &["fly", "--link", "serial:/no/such/port"][..],
            "--link: serial:/no/such/port: the serial port does not open",
        ),
        (
            &["fly", "--payload", "1", "--event", "payload-drop@5:5"][..],
            "--event: payload-drop@5:5 drops 5 kg of a 1 kg payload: a drop takes at most the payload carried",
        ),
    ] {
        let o = sim_host(args);
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(!e.contains("000000000000000000000"), "{e}");
    }
    let dir = std::env::temp_dir().join(format!("aloft-log-dir-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let o = sim_host(&["fly", "--log", dir.to_str().unwrap(), "--duration", "1"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--log: "), "{}", stderr(&o));
    let _ = std::fs::remove_dir(&dir);
}

/// A blind landing (the barometer failed) is warned against I3's budget for it, 1 m/s, not a
/// landing's 0.5 m/s (an outside tester), and once. (The freeze at 10 m in gusts of 13 m/s this flew
/// until the seventeenth session is now found sooner and lands under 0.5 m/s, and the blind
/// descent from 20 m in gusts of 14 m/s it flew until the nineteenth, 1.03 m/s then, flares
/// near the ground; a blind descent from 35 m in such gusts, begun in a fast climb, still
/// strikes at 1.38 m/s (2.29 before the nineteenth session), an open class of docs/safety.md.)
#[test]
fn a_blind_touchdown_is_warned_against_its_own_budget() {
    let o = sim_host(&[
        "fly",
        "--airframe",
        "f450-3s",
        "--seed",
        "5",
        "--event",
        "sensor-glitch@10..400:baro",
        "--gusts",
        "14",
        "--target-alt",
        "60",
        "--duration",
        "200",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("baro_fault"), "{e}");
    // Said once, by the monitor's I3 where it judged the touchdown too hard (`fly` adds no
    // message of its own there since the twenty-eighth session), else by `fly`'s warning.
    assert!(
        e.contains("touched down at") && e.contains("(at most 1 m/s)")
            || e.contains("a blind landing, without a barometer, is budgeted 1 m/s"),
        "{e}"
    );
    assert!(
        !e.contains("budgeted 0.5") && !e.contains("at most 0.5"),
        "{e}"
    );
}

/// `fly` names each safety invariant a flight broke (an outside tester: both sensors lost, then
/// a payload dropped, the machine climbed to 33 m and was disarmed 31.7 m up, and `fly` spoke
/// only of a hard touchdown). A flight that keeps them all says nothing of them.
#[test]
fn fly_names_the_invariants_a_flight_broke() {
    let o = sim_host(&[
        "fly",
        "--payload",
        "0.3",
        "--target-alt",
        "5",
        "--event",
        "sensor-glitch@10..60:all",
        "--event",
        "payload-drop@11:0.3",
        "--duration",
        "20",
    ]);
    assert!(o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("safety invariant I1 (never disarms or cuts the motors while airborne) broken"),
        "{e}"
    );
    // (Its climb in the stretch with every sensor out is the drop's, allowed by I2 as no
    // sensor shows it; the disarm in the air and the touchdown are not.)
    assert!(e.contains("safety invariant I3"), "{e}");
    assert!(!e.contains("safety invariant I2"), "{e}");
    let o = sim_host(&["fly"]);
    assert!(o.status.success());
    assert!(!stderr(&o).contains("safety invariant"), "{}", stderr(&o));
}

/// A scenario file is held to what `fly` is: no payload-drop event drops more than the payload
/// it carries (a file dropping 3 kg of 0.5 passed its invariants without a word); drops that
/// add up to more are flown with a warning, and so is a drop before the take-off.
#[test]
fn payload_drops_are_checked_against_the_payload_everywhere() {
    let file = scratch("over-drop").join("s.toml");
    std::fs::write(
        &file,
        "name = \"x\"\nairframe = \"f450-3s\"\nevents = [\"payload-drop@5:3\"]\n[world]\npayload_kg = 0.5\n[flight]\ntarget_alt_m = 5.0\nhold_s = 2.0\n[expect]\ninvariants = true\n",
    )
    .unwrap();
    let o = sim_host(&["scenario", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(":3: events: payload-drop@5:3 drops 3 kg of a 0.5 kg payload")
            && e.contains("world.payload_kg"),
        "{e}"
    );
    let _ = std::fs::remove_file(&file);
    let o = sim_host(&[
        "fly",
        "--payload",
        "0.5",
        "--event",
        "payload-drop@0.2:0.5",
        "--duration",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Drops that add up to more than the payload are flown, the later ones taking what is
    // left (the campaign draws such pairs and replays them from its files), with a warning.
    let o = sim_host(&[
        "fly",
        "--payload",
        "0.5",
        "--event",
        "payload-drop@3:0.4",
        "--event",
        "payload-drop@4:0.4",
        "--duration",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the payload-drop events add up to 0.8 kg of a 0.5 kg payload"),
        "{}",
        stderr(&o)
    );
    let o = sim_host(&[
        "fly",
        "--payload",
        "0.5",
        "--event",
        "payload-drop@0.2:0.5",
        "--duration",
        "1",
    ]);
    assert!(
        stderr(&o).contains("warning: event payload-drop@0.2:0.5 drops the payload at 0.2 s, before the take-off at 1.5 s"),
        "{}",
        stderr(&o)
    );
}

/// Every error is `sim-host: error: ...`, clap's own parse errors too (an outside tester:
/// `--format xml` printed a bare `error:`), with exit status 2; help still goes to stdout
/// with exit 0. A scenario's bad airframe names its field, not the `--airframe` option.
#[test]
fn every_error_is_prefixed_and_names_its_own_field() {
    for args in [
        &["fly", "--format", "xml"][..],
        &["verify", "--seed", "-1"][..],
        &["fly", "--nosuch"][..],
    ] {
        let o = sim_host(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            stderr(&o).starts_with("sim-host: error: "),
            "{args:?}: {}",
            stderr(&o)
        );
    }
    let o = sim_host(&["fly", "--help"]);
    assert!(o.status.success() && stdout(&o).contains("Usage"));
    // Timed commands after the run's end were dropped without a word (an outside tester).
    let o = sim_host(&[
        "fly",
        "--command",
        "land@3",
        "--command",
        "arm@30",
        "--command",
        "takeoff@31:0.5",
        "--duration",
        "40",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("timed command arm@30 was never sent")
            && stderr(&o).contains("and 1 more commands timed after its end"),
        "{}",
        stderr(&o)
    );
    let file = scratch("airframe-dir").join("s.toml");
    std::fs::write(
        &file,
        "name = \"x\"\nairframe = \"/\"\n[flight]\ntarget_alt_m = 5.0\nhold_s = 2.0\n[expect]\ninvariants = true\n",
    )
    .unwrap();
    let o = sim_host(&["scenario", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains(":2: airframe: /: not a regular file") && !e.contains("--airframe"),
        "{e}"
    );
    let _ = std::fs::remove_file(&file);
}
