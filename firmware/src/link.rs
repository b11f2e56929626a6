//! The firmware's end of the link: bytes in, answer frames out, and the board's loop with its
//! two triggers. In lockstep (`loop_hz` 0, the default) every message is answered as it
//! completes: a sensor frame by the step it triggers. On the board's own clock
//! (`Command::Clock`) commands are still answered at once, but a sensor frame is only kept;
//! [`Link::tick`], called by the board on each tick of its clock, steps the controller on the
//! newest frame kept since the last tick and, once the link has been silent for
//! `link_timeout_s`, on none ([`FlightController::on_silence`]). The same code runs on the
//! board and in `sim-host`'s in-process link.

use crate::math::Bounds;
use aloft_shared::protocol::{
    encode_firmware_message, ActuatorFrame, FirmwareMessage, HostMessage, SensorFrame,
    StreamDecoder, WireError, MAX_FRAME_LEN,
};

use crate::FlightController;

/// Silence on the board's clock after which the controller steps without sensor frames, s:
/// two and a half frame intervals at the slowest loop rate (50 Hz). Until the link timeout it
/// flies its mode on its dead-reckoned estimate; then the link-loss failsafe begins.
pub const SENSORLESS_AFTER_S: f32 = 0.05;

/// Frame assembly and answering, independent of the UART.
#[derive(Clone, Debug)]
pub struct Link {
    decoder: StreamDecoder,
    out: [u8; MAX_FRAME_LEN],
    /// Frames refused by the decoder (bad CRC, COBS, version, body, overflow).
    pub frames_rejected: u32,
    /// The last decode error.
    pub last_error: Option<WireError>,
    /// On the board's clock: the newest sensor frame received since the last tick.
    pending: Option<SensorFrame>,
    /// On the board's clock: the `time_us` of the newest sensor frame taken.
    last_stamp: Option<u64>,
    /// On the board's clock: when the controller last stepped on a frame, and last stepped at
    /// all, us of the board's clock.
    last_frame_us: Option<u64>,
    last_step_us: u64,
    /// On the board's clock: sensor frames not stepped on (not newer than the last one taken,
    /// or replaced by a newer one before a tick came).
    pub frames_dropped: u32,
    /// Consecutive sensor frames older than the last one taken.
    stale_run: u32,
    /// Consecutive sensor frames with the stamp of the last one taken.
    repeat_run: u32,
}

impl Default for Link {
    fn default() -> Self {
        Self::new()
    }
}

impl Link {
    /// An idle link.
    pub const fn new() -> Self {
        Self {
            decoder: StreamDecoder::new(),
            out: [0; MAX_FRAME_LEN],
            frames_rejected: 0,
            last_error: None,
            pending: None,
            last_stamp: None,
            last_frame_us: None,
            last_step_us: 0,
            frames_dropped: 0,
            stale_run: 0,
            repeat_run: 0,
        }
    }

    /// One tick of the board's clock at `now_us` (us since reset): on the board's own clock,
    /// the step it is due and the encoded actuator frame to send, if any (none in lockstep, and
    /// none on a tick that has no new frame while the link is not yet silent for
    /// `link_timeout_s`).
    pub fn tick(&mut self, fc: &mut FlightController, now_us: u64) -> Option<&[u8]> {
        if fc.loop_hz() == 0 {
            self.pending = None;
            return None;
        }
        let answer = self.clocked_step(fc, now_us)?;
        match encode_firmware_message(&FirmwareMessage::Actuator(answer), &mut self.out) {
            Ok(n) => self.out.get(..n),
            Err(e) => {
                self.last_error = Some(e);
                None
            }
        }
    }

    fn clocked_step(&mut self, fc: &mut FlightController, now_us: u64) -> Option<ActuatorFrame> {
        let dt_s = now_us.saturating_sub(self.last_step_us) as f32 * 1e-6;
        let mut answer = if let Some(s) = self.pending.take() {
            // The controller sees the board's time: its steps are as far apart as they are
            // here, whatever the host's clock did between frames.
            let mut on_board = s;
            on_board.time_us = now_us;
            self.last_frame_us = Some(now_us);
            let mut a = fc.on_sensor(&on_board);
            a.time_us = s.time_us;
            a
        } else {
            let silent_s = now_us.saturating_sub(self.last_frame_us?) as f32 * 1e-6;
            if silent_s < SENSORLESS_AFTER_S.at_most(fc.params.link_timeout_s) {
                return None;
            }
            let mut a = fc.on_silence(silent_s, dt_s);
            // The newest frame stepped on, in the host's time (nothing is pending).
            a.time_us = self.last_stamp.unwrap_or(0);
            a
        };
        self.last_step_us = now_us;
        answer.board_time_us = now_us;
        Some(answer)
    }

    /// Keeps a sensor frame for the next tick, unless it is not newer than the last one: a
    /// resend (the same stamp) or an older frame. A run of more than
    /// [`crate::clock::STUCK_AFTER_REPEATS`] frames on one stamp is a stuck host clock, and a
    /// run of [`crate::clock::TIME_RESYNC_FRAMES`] older ones a restarted host clock: the
    /// frames are then taken again (the board's time is its own; the stamps only order them).
    fn keep(&mut self, s: SensorFrame) {
        if self.last_stamp == Some(s.time_us) {
            self.repeat_run = self.repeat_run.saturating_add(1);
            if self.repeat_run < crate::clock::STUCK_AFTER_REPEATS {
                self.frames_dropped = self.frames_dropped.wrapping_add(1);
                return;
            }
            // A stuck host clock: its frames still carry new readings. Left in a silence, a
            // board whose host clock stuck at zero 30 ms into a take-off flew 0.5 s on its
            // dead reckoning (the payload told 46 % light read a 1.8 m/s climb for 0.6), then
            // cut its thrust for the link-loss descent and struck at 1.38 m/s.
            if self.pending.replace(s).is_some() {
                self.frames_dropped = self.frames_dropped.wrapping_add(1);
            }
            return;
        }
        self.repeat_run = 0;
        if self.last_stamp.is_some_and(|t| s.time_us < t) {
            self.frames_dropped = self.frames_dropped.wrapping_add(1);
            self.stale_run = self.stale_run.saturating_add(1);
            if self.stale_run < crate::clock::TIME_RESYNC_FRAMES {
                return;
            }
        }
        self.stale_run = 0;
        self.last_stamp = Some(s.time_us);
        if self.pending.replace(s).is_some() {
            self.frames_dropped = self.frames_dropped.wrapping_add(1);
        }
    }

    /// Feeds one received byte; when it completes a message, the controller handles it and the
    /// encoded answer (delimiter included) is returned for sending.
    pub fn push(&mut self, fc: &mut FlightController, byte: u8) -> Option<&[u8]> {
        let result = self.decoder.push::<HostMessage>(byte);
        self.answer(fc, result)
    }

    /// Feeds received bytes up to the end of the first frame among them: returns how many were
    /// taken and, when they completed a message, the answer to send ([`Link::push`] for many
    /// bytes at once).
    pub fn push_bytes(
        &mut self,
        fc: &mut FlightController,
        bytes: &[u8],
    ) -> (usize, Option<&[u8]>) {
        let (used, result) = self.decoder.push_until_frame::<HostMessage>(bytes);
        let answer = self.answer(fc, result);
        (used, answer)
    }

    /// Handles what the decoder made of a frame: the encoded answer to a message, nothing (and
    /// a count) for a refused frame.
    fn answer(
        &mut self,
        fc: &mut FlightController,
        result: Option<Result<HostMessage, WireError>>,
    ) -> Option<&[u8]> {
        let answer = match result? {
            Ok(HostMessage::Sensor(s)) if fc.loop_hz() != 0 => {
                self.keep(s);
                return None;
            }
            Ok(message) => {
                if let HostMessage::Command(c) = &message {
                    if matches!(c.command, aloft_shared::protocol::Command::Clock { .. }) {
                        // A host choosing the trigger starts a session: its clock is new.
                        self.last_stamp = None;
                        self.pending = None;
                        self.stale_run = 0;
                        self.repeat_run = 0;
                    }
                }
                fc.handle(&message)
            }
            // A command this firmware cannot parse still gets its one reply (SPEC section 4,
            // invariant I4): refused as unsupported, with its `seq`.
            Err(WireError::Unsupported { seq }) => {
                self.frames_rejected = self.frames_rejected.wrapping_add(1);
                self.last_error = Some(WireError::Unsupported { seq });
                FirmwareMessage::Reply(fc.refuse_unsupported(seq))
            }
            Err(e) => {
                self.frames_rejected = self.frames_rejected.wrapping_add(1);
                self.last_error = Some(e);
                return None;
            }
        };
        match encode_firmware_message(&answer, &mut self.out) {
            Ok(n) => self.out.get(..n),
            Err(e) => {
                self.last_error = Some(e);
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::protocol::{
        decode, encode, encode_body, Command, CommandFrame, Outcome, RejectReason, Status,
    };

    fn send(
        link: &mut Link,
        fc: &mut FlightController,
        m: &HostMessage,
    ) -> Option<FirmwareMessage> {
        let mut frame = [0u8; MAX_FRAME_LEN];
        let n = encode(m, &mut frame).unwrap();
        let (used, answer) = link.push_bytes(fc, &frame[..n]);
        assert_eq!(used, n);
        answer.map(|a| decode(&a[..a.len() - 1]).unwrap())
    }

    fn at_rest(time_us: u64) -> HostMessage {
        HostMessage::Sensor(SensorFrame {
            time_us,
            baro_pressure_pa: 101_325.0,
            baro_temperature_k: 288.15,
            accel_m_s2: [0.0, 0.0, 9.80665],
            gyro_rad_s: [0.0; 3],
            battery_v: 5.0,
        })
    }

    fn tick(link: &mut Link, fc: &mut FlightController, now_us: u64) -> Option<ActuatorFrame> {
        let bytes = link.tick(fc, now_us)?.to_vec();
        match decode(&bytes[..bytes.len() - 1]).unwrap() {
            FirmwareMessage::Actuator(a) => Some(a),
            other => panic!("{other:?}"),
        }
    }

    /// The two triggers: in lockstep a frame is answered at once and ticks do nothing; on the
    /// board's clock a frame waits for the next tick, which answers it with the board's time;
    /// older frames are dropped, and a silence is stepped through without sensors (status bit
    /// 12) from 50 ms on.
    #[test]
    fn the_board_clock_steps_on_ticks_and_through_a_silence() {
        let mut fc = FlightController::default();
        let mut link = Link::new();
        assert!(matches!(
            send(&mut link, &mut fc, &at_rest(1_000)),
            Some(FirmwareMessage::Actuator(_))
        ));
        assert!(tick(&mut link, &mut fc, 5_000).is_none());
        let clock = |loop_hz, seq| {
            HostMessage::Command(CommandFrame {
                seq,
                command: Command::Clock { loop_hz },
            })
        };
        for (hz, outcome) in [
            (49, Outcome::Rejected(RejectReason::OutOfRange)),
            (2_001, Outcome::Rejected(RejectReason::OutOfRange)),
            (1_000, Outcome::Accepted),
        ] {
            match send(&mut link, &mut fc, &clock(hz, 9)) {
                Some(FirmwareMessage::Reply(r)) => assert_eq!(r.outcome, outcome, "{hz} Hz"),
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(fc.loop_hz(), 1_000);
        // Frames are kept, not answered; the tick answers the newest with the board's time.
        assert!(send(&mut link, &mut fc, &at_rest(2_000)).is_none());
        assert!(send(&mut link, &mut fc, &at_rest(3_000)).is_none());
        let a = tick(&mut link, &mut fc, 10_000).expect("a step");
        assert_eq!((a.time_us, a.board_time_us), (3_000, 10_000));
        assert!(!a.status.has(Status::SENSORLESS));
        assert_eq!(link.frames_dropped, 1);
        // An older frame is dropped: the next tick has nothing to step on.
        assert!(send(&mut link, &mut fc, &at_rest(2_500)).is_none());
        assert!(tick(&mut link, &mut fc, 11_000).is_none());
        assert_eq!(link.frames_dropped, 2);
        // A silence: nothing until 50 ms, then a sensorless step every tick.
        assert!(tick(&mut link, &mut fc, 59_000).is_none());
        let s = tick(&mut link, &mut fc, 60_000).expect("a sensorless step");
        assert!(s.status.has(Status::SENSORLESS));
        assert_eq!((s.time_us, s.board_time_us), (3_000, 60_000));
        assert!(tick(&mut link, &mut fc, 61_000).is_some());
        // Disarmed: no failsafe, the motors stay off.
        assert_eq!(s.motor, [0.0; 4]);
        // No arming without sensors: the link is silent.
        match send(
            &mut link,
            &mut fc,
            &HostMessage::Command(CommandFrame {
                seq: 12,
                command: Command::Arm,
            }),
        ) {
            Some(FirmwareMessage::Reply(r)) => {
                assert_eq!(r.outcome, Outcome::Rejected(RejectReason::SensorsNotReady))
            }
            other => panic!("{other:?}"),
        }
        // Resends do not count towards a restarted host clock: four of them and four older
        // frames are all dropped; the fifth older one is followed.
        assert!(send(&mut link, &mut fc, &at_rest(70_000)).is_none());
        tick(&mut link, &mut fc, 61_500).expect("a step");
        let dropped = link.frames_dropped;
        for _ in 0..4 {
            assert!(send(&mut link, &mut fc, &at_rest(70_000)).is_none());
        }
        for t in [60_000, 60_001, 60_002, 60_003] {
            assert!(send(&mut link, &mut fc, &at_rest(t)).is_none());
        }
        assert_eq!(link.frames_dropped, dropped + 8);
        assert!(tick(&mut link, &mut fc, 61_600).is_none_or(|a| a.status.has(Status::SENSORLESS)));
        assert!(send(&mut link, &mut fc, &at_rest(60_004)).is_none());
        let a = tick(&mut link, &mut fc, 61_700).expect("the restarted clock followed");
        assert_eq!(a.time_us, 60_004);
        // The clock is chosen on the ground only.
        assert!(send(&mut link, &mut fc, &at_rest(80_000)).is_none());
        tick(&mut link, &mut fc, 62_000).expect("a step");
        match send(
            &mut link,
            &mut fc,
            &HostMessage::Command(CommandFrame {
                seq: 10,
                command: Command::Arm,
            }),
        ) {
            Some(FirmwareMessage::Reply(r)) => assert_eq!(r.outcome, Outcome::Accepted),
            other => panic!("{other:?}"),
        }
        match send(&mut link, &mut fc, &clock(0, 11)) {
            Some(FirmwareMessage::Reply(r)) => {
                assert_eq!(r.outcome, Outcome::Rejected(RejectReason::NotDisarmed))
            }
            other => panic!("{other:?}"),
        }
    }

    /// On the board's clock a host clock stuck on one stamp is no silence: resends are
    /// dropped, but from the eighth repeat in a row on, each frame is stepped on again (its
    /// readings are new). Before, the board flew the stuck clock as a silence, on its dead
    /// reckoning, and then as a link loss.
    #[test]
    fn the_board_clock_flies_a_stuck_host_clock_on_its_frames() {
        let mut fc = FlightController::default();
        let mut link = Link::new();
        let clock = HostMessage::Command(CommandFrame {
            seq: 1,
            command: Command::Clock { loop_hz: 250 },
        });
        assert!(matches!(
            send(&mut link, &mut fc, &clock),
            Some(FirmwareMessage::Reply(_))
        ));
        assert!(send(&mut link, &mut fc, &at_rest(4_000)).is_none());
        let mut now = 4_000;
        assert!(tick(&mut link, &mut fc, now).is_some());
        for repeat in 1..=20u32 {
            now += 4_000;
            assert!(send(&mut link, &mut fc, &at_rest(4_000)).is_none());
            let a = tick(&mut link, &mut fc, now);
            if repeat < crate::clock::STUCK_AFTER_REPEATS {
                assert!(a.is_none(), "repeat {repeat} is a resend");
            } else {
                let a = a.expect("a step on the stuck clock's frame");
                assert!(!a.status.has(Status::SENSORLESS), "repeat {repeat}");
                assert_eq!(a.time_us, 4_000);
            }
        }
        // A new stamp starts the count again.
        assert!(send(&mut link, &mut fc, &at_rest(90_000)).is_none());
        now += 4_000;
        assert!(tick(&mut link, &mut fc, now).is_some());
        assert!(send(&mut link, &mut fc, &at_rest(90_000)).is_none());
        now += 4_000;
        assert!(tick(&mut link, &mut fc, now).is_none());
    }

    /// Every command frame that passes the CRC gets its one reply, even one this firmware
    /// cannot parse: a parameter id of a newer protocol, a command variant it does not know, a
    /// body cut short or padded. Before, none of these got any answer.
    #[test]
    fn an_unparseable_command_is_refused_as_unsupported_with_its_seq() {
        let bodies: [&[u8]; 4] = [
            &[1, 0x72, 5, 23, 0, 0, 0x80, 0x3f], // SetParam of parameter 23
            &[1, 0x74, 9],                       // command variant 9
            &[1, 0xac, 0x02, 0, 0],              // Arm with a trailing byte, seq 300
            &[1, 0x05, 1, 0, 0],                 // TakeOff with its f32 cut short
        ];
        let seqs = [0x72u16, 0x74, 300, 5];
        for (body, seq) in bodies.iter().zip(seqs) {
            let mut fc = FlightController::default();
            let mut link = Link::new();
            let mut frame = [0u8; MAX_FRAME_LEN];
            let n = encode_body(body, &mut frame).unwrap();
            let (used, answer) = link.push_bytes(&mut fc, &frame[..n]);
            assert_eq!(used, n);
            let answer = answer.expect("a reply");
            let reply: FirmwareMessage = decode(&answer[..answer.len() - 1]).unwrap();
            match reply {
                FirmwareMessage::Reply(r) => {
                    assert_eq!(r.seq, seq, "{body:?}");
                    assert_eq!(r.outcome, Outcome::Rejected(RejectReason::Unsupported));
                }
                other => panic!("{other:?}"),
            }
            assert_eq!(fc.counters.commands_rejected, 1);
        }
    }
}
