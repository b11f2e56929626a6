//! The board's own clock, in real time: the firmware under QEMU without `-icount` (its SysTick
//! runs on the host's clock), the plant paced to the wall clock at 250 frames a second, frames
//! sent without waiting for answers (`fly --realtime`). Link silences of 1 s and 5 s in a
//! hover, held back by the host, are flown by the board itself: while no frame reaches it, it
//! keeps sending actuator frames, without sensors (status bit 12), in the link-loss failsafe;
//! and the flight ends safely (the safety monitor judges I3 and I8, among the others).

use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

use aloft_shared::protocol::{
    ActuatorFrame, FirmwareMessage, FlightMode, HostMessage, SensorFrame, Status,
};
use sim_host::link::{Link, LinkStats, Qemu};
use sim_host::scenario::{self, Scenario};

/// A link that keeps every actuator frame with the host time it came at.
struct Recording<'a> {
    inner: Qemu,
    frames: &'a Mutex<Vec<(f64, ActuatorFrame)>>,
}

impl Link for Recording<'_> {
    fn exchange(&mut self, message: &HostMessage) -> sim_host::error::Result<FirmwareMessage> {
        self.inner.exchange(message)
    }

    fn stats(&self) -> LinkStats {
        self.inner.stats()
    }

    fn set_realtime(&mut self, step: Duration, loop_hz: u16) -> sim_host::error::Result<()> {
        self.inner.set_realtime(step, loop_hz)
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> sim_host::error::Result<Option<ActuatorFrame>> {
        let a = self.inner.sensor_step(sensor, board_us)?;
        if let Some(a) = a {
            self.frames
                .lock()
                .unwrap()
                .push((board_us as f64 * 1e-6, a));
        }
        Ok(a)
    }
}

/// `assert!` for a flight that may be flown again: the failure as an `Err`.
macro_rules! ensure {
    ($cond:expr, $($why:tt)+) => {
        let holds: bool = $cond;
        if !holds {
            return Err(format!($($why)+));
        }
    };
}

fn silence_in_the_hover(elf: &Path, from_s: f64, to_s: f64) -> Result<(), String> {
    let text = format!(
        "name = \"a silence of {} s in the hover, in real time\"\n\
         events = [\"link-loss@{from_s}..{to_s}\"]\n\
         [world]\nrate_hz = 250.0\n\
         [flight]\ntarget_alt_m = 10.0\nhold_s = 14.0\n\
         [expect]\nlanded = true\nmax_touchdown_m_s = 0.5\nfailsafes = [\"link_lost\"]\ninvariants = true\n",
        to_s - from_s
    );
    let mut s = Scenario::parse(&text, Path::new("realtime.toml")).expect("a scenario");
    s.plan.loop_hz = 1_000;
    let frames = Mutex::new(Vec::new());
    let mut link = Recording {
        inner: Qemu::spawn(elf).expect("QEMU starts"),
        frames: &frames,
    };
    link.set_realtime(Duration::from_millis(4), 1_000)
        .expect("a board flies in real time");
    let mut log = Vec::new();
    let v = scenario::run_logged(&s, &mut link, Some(&mut log));
    let frames = frames.into_inner().unwrap();
    // A real-time flight cannot be replayed: keep its per-step log (the columns of `fly --log`)
    // where a failure can be read afterwards.
    let kept = aloft_tests::workspace_root().join(format!("target/realtime-{from_s}-{to_s}.csv"));
    let _ = std::fs::write(&kept, &log);
    let silent: Vec<&ActuatorFrame> = frames
        .iter()
        .filter(|(t, _)| *t > from_s + 0.1 && *t < to_s)
        .map(|(_, a)| a)
        .collect();
    // The board spoke all through the silence, on its own clock, without sensor frames...
    ensure!(
        silent.len() as f64 > 0.8 * (to_s - from_s - 0.1) * 250.0,
        "{} frames in a {} s silence",
        silent.len(),
        to_s - from_s
    );
    ensure!(
        silent.iter().all(|a| a.status.has(Status::SENSORLESS)),
        "a frame of the silence without status bit 12"
    );
    // ... and entered the link-loss failsafe on that clock, within 0.2 s of the timeout.
    let failsafe = frames
        .iter()
        .find(|(_, a)| a.mode == FlightMode::Failsafe && a.status.has(Status::LINK_LOST));
    let entered = failsafe.map(|(t, _)| *t).ok_or("no link-loss failsafe")?;
    ensure!(
        entered > from_s + 0.4 && entered < from_s + 0.5 + 0.2,
        "entered at {entered} s, the silence began at {from_s} s"
    );
    ensure!(
        silent.iter().any(|a| a.board_time_us > 0),
        "no board time in the silence"
    );
    // Hold, then land: through the failsafe's hold (3 s from the timeout) the dead-reckoned
    // climb rate stays near zero; a silence that outlasts it descends.
    let hold_ends = from_s + 0.5 + 3.0;
    type Timed<'a> = Vec<(f64, &'a ActuatorFrame)>;
    let (held, after): (Timed, Timed) = frames
        .iter()
        .filter(|(t, _)| *t > from_s + 1.0 && *t < to_s)
        .map(|(t, a)| (*t, a))
        .partition(|(t, _)| *t < hold_ends);
    ensure!(
        held.iter()
            .all(|(_, a)| a.mode == FlightMode::Failsafe && a.climb_rate_m_s.abs() < 0.3),
        "not holding in the silence"
    );
    if to_s > hold_ends + 1.0 {
        let late: Vec<f32> = after
            .iter()
            .filter(|(t, _)| *t > hold_ends + 1.0)
            .map(|(_, a)| a.climb_rate_m_s)
            .collect();
        ensure!(
            !late.is_empty() && late.iter().all(|v| *v < -0.2),
            "no descent after the hold: {late:?}"
        );
    }
    ensure!(v.pass(), "{v:#?}\n(the flight's log: {})", kept.display());
    Ok(())
}

/// A flight in real time shares two cores with its host and the emulator: descheduled, the
/// board's clock loses ticks (the failsafe's hold ended 0.7 s late under a build's load) and
/// the host's frames bunch. A flight that fails is flown once more, its failure printed; the
/// test fails when both fail, with both.
fn flown_twice(elf: &Path, from_s: f64, to_s: f64) {
    let Err(first) = silence_in_the_hover(elf, from_s, to_s) else {
        return;
    };
    eprintln!("the {from_s}..{to_s} s silence failed once, flown again: {first}");
    if let Err(second) = silence_in_the_hover(elf, from_s, to_s) {
        panic!("failed twice:\n{first}\n\nthen:\n{second}");
    }
}

#[test]
fn silences_of_one_and_five_seconds_are_flown_on_the_boards_clock() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    // One after the other: two emulators in real time beside their two hosts did not fit two
    // cores (QEMU descheduled under the load starved the board of frames, and the 1 s silence
    // ended in a tumble on the build before this change as on this one).
    flown_twice(&elf, 8.0, 9.0);
    flown_twice(&elf, 8.0, 13.0);
}

#[test]
fn the_board_and_the_host_move_between_the_fifos_and_the_usart_together() {
    use aloft_shared::protocol::{Command, CommandFrame, Outcome, RejectReason};
    use sim_host::link::QemuTransport;
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    let mut qemu = Qemu::spawn_on(&elf, QemuTransport::Semihosting).expect("QEMU starts");
    assert_eq!(qemu.transport(), QemuTransport::Semihosting);
    // Commands in real time: the board's actuator frames on its clock are passed over while
    // each reply is waited for. A reply that came on the stream the host is not reading (the
    // two sides not agreeing on where the board is) would be a 5 s timeout, an error here.
    qemu.set_realtime(Duration::from_millis(4), 1_000).unwrap();
    let mut seq = 0u16;
    let mut send = |qemu: &mut Qemu, command: Command| {
        seq += 1;
        match qemu.exchange(&HostMessage::Command(CommandFrame { seq, command })) {
            Ok(FirmwareMessage::Reply(r)) if r.seq == seq => r.outcome,
            other => panic!("{command:?}: {other:?}"),
        }
    };
    for (command, outcome) in [
        // Refused: the board stays in lockstep, on the FIFOs.
        (
            Command::Clock { loop_hz: 49 },
            Outcome::Rejected(RejectReason::OutOfRange),
        ),
        (Command::Disarm, Outcome::Accepted),
        // On its clock: the reply on the FIFOs, then the USART.
        (Command::Clock { loop_hz: 1_000 }, Outcome::Accepted),
        (Command::Disarm, Outcome::Accepted),
        // Another rate: still the USART.
        (Command::Clock { loop_hz: 250 }, Outcome::Accepted),
        (Command::Disarm, Outcome::Accepted),
        // Back to lockstep: the reply on the USART, then the FIFOs.
        (Command::Clock { loop_hz: 0 }, Outcome::Accepted),
        (Command::Disarm, Outcome::Accepted),
        (Command::Clock { loop_hz: 0 }, Outcome::Accepted),
        (Command::Disarm, Outcome::Accepted),
    ] {
        assert_eq!(send(&mut qemu, command), outcome, "{command:?}");
    }
}
