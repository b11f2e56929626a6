//! The serial link against the real firmware: QEMU's USART1 on a pseudo-terminal, opened with
//! the `serialport` crate as a board on a USB adapter would be, in lockstep.

use aloft_shared::airframe::F450_3S;
use sim_host::fly::{fly, FlightPlan};
use sim_host::link::{InProcess, LinkSpec, Serial};
use sim_host::sim::{Sim, SimConfig};

#[test]
fn a_flight_over_a_pty_to_the_qemu_firmware_gives_the_in_process_frames() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    let qemu = aloft_tests::QemuOnPty::spawn(&elf);
    let mut serial = Serial::open(&qemu.path, 921_600).expect("the firmware answers the ping");
    let run = |link: &mut dyn sim_host::link::Link| {
        let mut cfg = SimConfig::new(F450_3S);
        cfg.dt_s = 0.004;
        let mut sim = Sim::new(cfg).unwrap();
        fly(&mut sim, link, &FlightPlan::new(3.0, 3.0), None).expect("flight completes")
    };
    let on_board = run(&mut serial);
    assert!(on_board.landed, "{on_board:?}");
    assert_eq!(on_board.frames_rejected, 0, "{on_board:?}");
    assert_eq!(on_board.frames_sent, on_board.frames_received);
    let host = run(&mut InProcess::new());
    assert_eq!(
        on_board.frame_digest, host.frame_digest,
        "{on_board:?}\n{host:?}"
    );
}

#[test]
fn serial_link_specs_and_a_missing_port_are_clear_errors() {
    assert_eq!(
        LinkSpec::parse("serial:/dev/ttyACM0@115200", None).unwrap(),
        LinkSpec::Serial("/dev/ttyACM0".into(), 115_200)
    );
    assert_eq!(
        LinkSpec::parse("serial:/dev/ttyUSB1", None).unwrap(),
        LinkSpec::Serial("/dev/ttyUSB1".into(), 921_600)
    );
    for (spec, says) in [
        ("serial:/dev/x@fast", "not a number"),
        ("serial:/dev/x@5", "outside 1200"),
        ("serial:", "needs a port"),
        ("carrier-pigeon", "not a link"),
    ] {
        let e = LinkSpec::parse(spec, None).unwrap_err().to_string();
        assert!(e.contains("--link") && e.contains(says), "{spec}: {e}");
    }
    let e = Serial::open("/dev/aloft-no-such-port", 921_600)
        .err()
        .expect("no such port")
        .to_string();
    assert!(e.contains("/dev/aloft-no-such-port"), "{e}");
}
