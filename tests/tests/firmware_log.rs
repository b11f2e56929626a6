//! The board's own log, read from QEMU (`fly --firmware-log`): its `defmt` frames go to the
//! semihosting console's chardev, never the UART, and decode with the ELF's table. A link loss
//! in the hover must be logged as the failsafe it is, at the time it began, after the start-up
//! line and the mode changes of the take-off; the flight's frames are those of the in-process
//! firmware (the log changes nothing).

use std::path::Path;
use std::sync::{Arc, Mutex};

use sim_host::link::{InProcess, Qemu};
use sim_host::scenario::{self, Scenario};

#[test]
fn a_failsafe_is_logged_by_the_board_and_decoded() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    let text = "name = \"a logged link loss\"\nevents = [\"link-loss@5..6\"]\n\
                [world]\nrate_hz = 250.0\n[flight]\ntarget_alt_m = 3.0\nhold_s = 6.0\n\
                [expect]\nlanded = true\nfailsafes = [\"link_lost\"]\ninvariants = true\n";
    let s = Scenario::parse(text, Path::new("log.toml")).expect("a scenario");
    let lines: Arc<Mutex<Vec<(f64, String)>>> = Arc::default();
    let sink = lines.clone();
    let mut qemu = Qemu::spawn_logged(
        &elf,
        Box::new(move |t, line| sink.lock().unwrap().push((t, line))),
    )
    .expect("QEMU starts");
    let on_board = scenario::run(&s, &mut qemu);
    drop(qemu);
    let in_process = scenario::run(&s, &mut InProcess::new());
    assert!(on_board.pass(), "{on_board:#?}");
    assert_eq!(on_board.digest, in_process.digest);
    assert!(on_board.digest.is_some());
    let lines = lines.lock().unwrap().clone();
    let find = |what: &str| {
        lines
            .iter()
            .find(|(_, l)| l.contains(what))
            .unwrap_or_else(|| panic!("no line with {what:?} in {lines:#?}"))
            .clone()
    };
    let (_, up) = find("aloft board up");
    assert!(
        up.contains("INFO") && up.contains("reset cause Unknown"),
        "{up}"
    );
    find("mode Disarmed -> Preflight");
    find("mode Preflight -> Takeoff");
    let (t, failsafe) = find("failsafe: LinkLoss");
    assert!(failsafe.contains("WARN"), "{failsafe}");
    // Seen when the frames came back, at 6 s.
    assert!((6.0..6.1).contains(&t), "logged at {t} s");
    find("-> Disarmed");
}
