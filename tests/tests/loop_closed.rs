//! The loop closed end to end: the same flight in-process and on the real cross-compiled
//! firmware under QEMU, with identical frames.

use aloft_shared::airframe::F450_3S;
use sim_host::fly::{fly, FlightPlan, FlightReport};
use sim_host::link::{InProcess, Link, Qemu, QemuTransport};
use sim_host::sim::{Sim, SimConfig};

fn flight(link: &mut dyn Link) -> FlightReport {
    let mut sim = Sim::new(SimConfig::new(F450_3S)).expect("valid configuration");
    fly(&mut sim, link, &FlightPlan::new(10.0, 6.0), None).expect("flight completes")
}

fn check_flight(r: &FlightReport) {
    assert!(r.landed, "{r:?}");
    assert!((r.max_altitude_m - 10.0).abs() < 0.5, "{r:?}");
    assert!(r.final_altitude_m.abs() < 1e-9, "{r:?}");
    assert_eq!(r.frames_rejected, 0, "{r:?}");
    assert_eq!(r.frames_sent, r.frames_received);
    assert!(r.touchdown_speed_m_s.is_some_and(|v| v < 0.6), "{r:?}");
    assert!(
        r.ceiling_estimate_msl_m.is_some_and(|h| h > 5_000.0),
        "{r:?}"
    );
}

#[test]
fn in_process_flight_takes_off_holds_and_lands() {
    let r = flight(&mut InProcess::new());
    check_flight(&r);
}

#[test]
fn qemu_flight_gives_the_same_frames_as_in_process() {
    let Some(elf) = aloft_tests::board_elf() else {
        return;
    };
    let host = flight(&mut InProcess::new());
    // The lockstep on the semihosting FIFOs (the default) and on the USART alone: the same
    // bytes either way.
    for transport in [QemuTransport::Semihosting, QemuTransport::Usart] {
        let mut qemu =
            Qemu::spawn_on(&elf, transport).expect("QEMU starts and the board says Ready");
        assert_eq!(
            qemu.transport(),
            transport,
            "the board took the other transport"
        );
        let on_target = flight(&mut qemu);
        check_flight(&on_target);
        assert_eq!(
            on_target.frame_digest, host.frame_digest,
            "{transport:?}: frames differ:\n{on_target:?}\n{host:?}"
        );
        assert_eq!(on_target.max_altitude_m, host.max_altitude_m);
        assert_eq!(on_target.final_altitude_m, host.final_altitude_m);
    }
}
