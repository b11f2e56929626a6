//! The scenario suite of `tests/scenarios/` flown in-process and against the real firmware in
//! QEMU, with JUnit reports; and the proof that the suite can fail: a broken gain must be caught.

use std::path::PathBuf;
use std::sync::Mutex;

use aloft_shared::protocol::ParamId;
use sim_host::link::{InProcess, Qemu};
use sim_host::scenario::{self, junit, Scenario, Verdict};

fn suite() -> Vec<Scenario> {
    let dir = aloft_tests::workspace_root().join("tests/scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/scenarios exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| Scenario::load(f).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

fn report(link: &str, verdicts: &[Verdict]) {
    let dir = aloft_tests::workspace_root().join("target/scenario-reports");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(
        dir.join(format!("{link}.xml")),
        junit(&format!("aloft scenarios ({link})"), verdicts),
    );
    let failed: Vec<String> = verdicts
        .iter()
        .filter(|v| !v.pass())
        .map(|v| {
            let why: Vec<String> =
                v.error
                    .iter()
                    .cloned()
                    .chain(v.criteria.iter().filter(|c| !c.pass).map(|c| {
                        format!("{}: wanted {}, measured {}", c.name, c.limit, c.measured)
                    }))
                    .collect();
            format!("{}: {}", v.name, why.join("; "))
        })
        .collect();
    assert!(
        failed.is_empty(),
        "{link}: failed scenarios:\n{}",
        failed.join("\n")
    );
}

#[test]
fn the_suite_passes_in_process() {
    let scenarios = suite();
    assert!(scenarios.len() >= 20, "only {} scenarios", scenarios.len());
    let verdicts: Vec<Verdict> = scenarios
        .iter()
        .map(|s| scenario::run(s, &mut InProcess::new()))
        .collect();
    report("in-process", &verdicts);
}

#[test]
fn the_suite_passes_against_the_firmware_in_qemu() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    // A scenario of the firmware on its own clock is flown in-process only: under QEMU the
    // board's clock runs on QEMU's time, not the host's frames, so it cannot be seen in
    // lockstep (a real-time host for the board's clock is still to come: issue 11).
    let mut scenarios: Vec<Scenario> = suite()
        .into_iter()
        .filter(|s| s.plan.loop_hz == 0)
        .collect();
    assert!(scenarios.len() >= 20);
    // The longest first (frames a flight roughly takes: the climb and the descent at 0.5 m/s
    // each, the hold), so that the two emulators finish together rather than one waiting on
    // a long flight drawn last.
    let frames = |s: &Scenario| {
        let p = &s.plan;
        (p.warmup_s + p.hold_s + 4.0 * p.target_alt_agl_m) / s.config.dt_s
    };
    scenarios.sort_by(|a, b| frames(b).total_cmp(&frames(a)));
    // One emulator per core: the scenarios are independent.
    let next = Mutex::new(0usize);
    let results = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..std::thread::available_parallelism().map_or(2, |n| n.get()) {
            scope.spawn(|| loop {
                let i = {
                    let mut n = next.lock().unwrap();
                    *n += 1;
                    *n - 1
                };
                let Some(s) = scenarios.get(i) else { break };
                let mut qemu = Qemu::spawn(&elf).expect("QEMU starts");
                let v = scenario::run(s, &mut qemu);
                results.lock().unwrap().push((i, v));
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|(i, _)| *i);
    let verdicts: Vec<Verdict> = results.into_iter().map(|(_, v)| v).collect();
    assert_eq!(verdicts.len(), scenarios.len());
    report("qemu", &verdicts);
}

#[test]
fn a_broken_gain_fails_the_suite_with_a_readable_verdict() {
    // The altitude loop's gain cut from 2.5 to 0.05 per second (its least): a climb that
    // takes minutes. The nominal scenarios must catch it.
    let mut failures = Vec::new();
    for mut s in suite()
        .into_iter()
        .filter(|s| s.name.starts_with("nominal") || s.name.starts_with("climb"))
    {
        s.plan.params.push((ParamId::AltitudeP, 0.05));
        let v = scenario::run(&s, &mut InProcess::new());
        if !v.pass() {
            failures.push(v);
        }
    }
    assert!(!failures.is_empty(), "a broken gain went unnoticed");
    let text = junit("broken", &failures);
    assert!(
        text.contains("settling: wanted &lt;= 4 s, measured") || text.contains("overshoot: wanted"),
        "{text}"
    );
}
