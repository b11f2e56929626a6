//! The flight modes as one pure transition function: `(mode, event) -> (mode, actions)` or a
//! refusal with its reason, in the manner of PX4's commander state machine. Every mode change of
//! the controller goes through [`transition`]; the rules the safety invariants rely on are read
//! here: a disarm is refused in every flying mode (I1; only the land detector's `Landed` disarms
//! in the air-capable modes, and only once it has confirmed the ground), a failsafe can only lead
//! towards the ground (I3, I8), and a refusal names its reason and changes nothing (I4).

use aloft_shared::protocol::{FlightMode, RejectReason};

/// What can change the mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeEvent {
    /// The `Arm` command (its preflight checks passed).
    Arm,
    /// The `TakeOff` command (its target in range).
    TakeOff,
    /// The `SetAltitude` command (its target in range).
    SetAltitude,
    /// The `Land` command.
    Land,
    /// The `Disarm` command.
    Disarm,
    /// The take-off reached its target.
    TakeoffReached,
    /// A failsafe (link, barometer, battery) began or escalated.
    Failsafe,
    /// The land detector confirmed the ground.
    Landed,
    /// The attitude was lost: tipped far past anything a level target allows, for long
    /// enough that the machine is tumbling or lying on its side (PX4's failure detector).
    AttitudeLost,
}

/// What the controller does with a transition besides taking the new mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Actions {
    /// Start the land detector afresh (a new descent, or a new flight).
    pub reset_landing: bool,
    /// The machine leaves the ground (clear the on-ground status).
    pub leave_ground: bool,
    /// Motors off, on the ground.
    pub motors_off: bool,
    /// A failsafe's hold before its landing: hold now (`Some(true)`), or skip (`Some(false)`).
    pub hold: Option<bool>,
    /// Take the commanded altitude (the setpoint changes).
    pub new_setpoint: bool,
}

/// A mode change and what it brings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    /// The mode after the event.
    pub mode: FlightMode,
    /// What to do.
    pub actions: Actions,
}

/// Whether a mode is one where the machine may be in the air.
pub fn flying(mode: FlightMode) -> bool {
    matches!(
        mode,
        FlightMode::Takeoff | FlightMode::Hold | FlightMode::Land | FlightMode::Failsafe
    )
}

/// The transition an event makes from a mode, or why it is refused.
pub fn transition(mode: FlightMode, event: ModeEvent) -> Result<Transition, RejectReason> {
    use FlightMode as M;
    use ModeEvent as E;
    let to = |mode: FlightMode, actions: Actions| Ok(Transition { mode, actions });
    let stay = Ok(Transition {
        mode,
        actions: Actions::default(),
    });
    match (mode, event) {
        (M::Disarmed, E::Arm) => to(M::Preflight, Actions::default()),
        (_, E::Arm) => Err(RejectReason::NotDisarmed),

        (M::Preflight, E::TakeOff) => to(
            M::Takeoff,
            Actions {
                reset_landing: true,
                leave_ground: true,
                new_setpoint: true,
                ..Actions::default()
            },
        ),
        (M::Disarmed, E::TakeOff) => Err(RejectReason::NotArmed),
        (_, E::TakeOff) => Err(RejectReason::NotOnGround),

        (M::Takeoff | M::Hold, E::SetAltitude) => to(
            mode,
            Actions {
                new_setpoint: true,
                ..Actions::default()
            },
        ),
        (M::Failsafe, E::SetAltitude) => Err(RejectReason::FailsafeActive),
        (_, E::SetAltitude) => Err(RejectReason::NotFlying),

        (M::Takeoff | M::Hold, E::Land) => to(
            M::Land,
            Actions {
                reset_landing: true,
                ..Actions::default()
            },
        ),
        (M::Land, E::Land) => stay,
        // Landing is where every failsafe ends: skip the rest of the hold.
        (M::Failsafe, E::Land) => to(
            M::Failsafe,
            Actions {
                hold: Some(false),
                ..Actions::default()
            },
        ),
        (_, E::Land) => Err(RejectReason::NotFlying),

        // Never in a flying mode: only the land detector disarms there (I1).
        (M::Disarmed | M::Preflight, E::Disarm) => to(
            M::Disarmed,
            Actions {
                motors_off: true,
                ..Actions::default()
            },
        ),
        (_, E::Disarm) => Err(RejectReason::NotOnGround),

        (M::Takeoff, E::TakeoffReached) => to(M::Hold, Actions::default()),
        (_, E::TakeoffReached) => stay,

        // A failsafe holds first (the link may return, the pilot may land), unless a landing is
        // under way; a running failsafe is escalated, not restarted.
        (M::Takeoff | M::Hold, E::Failsafe) => to(
            M::Failsafe,
            Actions {
                reset_landing: true,
                hold: Some(true),
                ..Actions::default()
            },
        ),
        (M::Land, E::Failsafe) => to(
            M::Failsafe,
            Actions {
                reset_landing: true,
                hold: Some(false),
                ..Actions::default()
            },
        ),
        (_, E::Failsafe) => stay,

        (M::Land | M::Failsafe, E::Landed) => to(
            M::Disarmed,
            Actions {
                motors_off: true,
                ..Actions::default()
            },
        ),
        (_, E::Landed) => stay,

        // Flight termination: a machine tumbling or on its side is not flown back, and its
        // motors would carry it away (one found climbing to 200 m on three rotors).
        (M::Takeoff | M::Hold | M::Land | M::Failsafe, E::AttitudeLost) => to(
            M::Disarmed,
            Actions {
                motors_off: true,
                ..Actions::default()
            },
        ),
        (_, E::AttitudeLost) => stay,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EVENTS: [ModeEvent; 9] = [
        ModeEvent::Arm,
        ModeEvent::TakeOff,
        ModeEvent::SetAltitude,
        ModeEvent::Land,
        ModeEvent::Disarm,
        ModeEvent::TakeoffReached,
        ModeEvent::Failsafe,
        ModeEvent::Landed,
        ModeEvent::AttitudeLost,
    ];

    /// The rules the invariants rest on, over every mode and event.
    #[test]
    fn the_table_keeps_the_safety_rules() {
        for mode in FlightMode::ALL {
            for event in EVENTS {
                let t = transition(mode, event);
                // I1: nothing but the land detector's confirmation (or a lost attitude, which
                // no controller flies back) takes a flying mode to disarmed.
                let ends = matches!(event, ModeEvent::Landed | ModeEvent::AttitudeLost);
                if let Ok(t) = t {
                    if flying(mode) && t.mode == FlightMode::Disarmed {
                        assert!(ends, "{mode:?} {event:?}");
                    }
                    // A failsafe leads only towards the ground.
                    if mode == FlightMode::Failsafe {
                        assert!(
                            matches!(t.mode, FlightMode::Failsafe | FlightMode::Disarmed),
                            "{mode:?} {event:?} -> {:?}",
                            t.mode
                        );
                    }
                    // The motors stop only on the ground or once it is confirmed.
                    if t.actions.motors_off {
                        assert!(!flying(mode) || ends);
                    }
                }
                // Commands from the ground that need flight are refused, with a reason.
                if !flying(mode) && matches!(event, ModeEvent::Land | ModeEvent::SetAltitude) {
                    assert_eq!(t, Err(RejectReason::NotFlying), "{mode:?} {event:?}");
                }
                if flying(mode) && event == ModeEvent::Disarm {
                    assert_eq!(t, Err(RejectReason::NotOnGround));
                }
            }
        }
    }

    fn mode_name(m: FlightMode) -> &'static str {
        match m {
            FlightMode::Disarmed => "disarmed",
            FlightMode::Preflight => "preflight",
            FlightMode::Takeoff => "takeoff",
            FlightMode::Hold => "hold",
            FlightMode::Land => "land",
            FlightMode::Failsafe => "failsafe",
        }
    }

    /// The rows of `docs/wire-format.md`'s command table, from [`transition`].
    fn command_rows() -> std::string::String {
        use std::fmt::Write as _;
        let mut out = std::string::String::new();
        for mode in FlightMode::ALL {
            let cells: std::vec::Vec<std::string::String> = [
                ModeEvent::Arm,
                ModeEvent::TakeOff,
                ModeEvent::SetAltitude,
                ModeEvent::Land,
                ModeEvent::Disarm,
            ]
            .iter()
            .map(|e| match transition(mode, *e) {
                Ok(t) if t.mode == mode && t.actions.hold == Some(false) => {
                    "stays, lands now".into()
                }
                Ok(t) if t.mode == mode && t.actions.new_setpoint => "stays, new setpoint".into(),
                Ok(t) if t.mode == mode => "stays".into(),
                Ok(t) => std::format!("to {}", mode_name(t.mode)),
                Err(r) => std::format!("`{r:?}`"),
            })
            .collect();
            let _ = writeln!(out, "| {} | {} |", mode_name(mode), cells.join(" | "));
        }
        out
    }

    extern crate std;

    #[test]
    fn the_wire_format_document_lists_what_each_mode_takes() {
        let doc = include_str!("../../docs/wire-format.md");
        let start = doc
            .find("<!-- modes:begin -->")
            .expect("modes:begin marker");
        let end = doc.find("<!-- modes:end -->").expect("modes:end marker");
        let rows = doc[start..end]
            .split_once("| --- | --- | --- | --- | --- | --- |\n")
            .map_or("", |(_, r)| r);
        assert_eq!(
            rows,
            command_rows(),
            "docs/wire-format.md's command table differs from `transition`; it should read:\n{}",
            command_rows()
        );
    }

    #[test]
    fn a_flight_goes_through_its_modes() {
        let mut m = FlightMode::Disarmed;
        for (e, want) in [
            (ModeEvent::Arm, FlightMode::Preflight),
            (ModeEvent::TakeOff, FlightMode::Takeoff),
            (ModeEvent::TakeoffReached, FlightMode::Hold),
            (ModeEvent::Failsafe, FlightMode::Failsafe),
            (ModeEvent::Land, FlightMode::Failsafe),
            (ModeEvent::Landed, FlightMode::Disarmed),
        ] {
            m = transition(m, e).map(|t| t.mode).unwrap_or(m);
            assert_eq!(m, want, "{e:?}");
        }
    }
}
