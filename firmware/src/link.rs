//! The firmware's end of the lockstep link: bytes in, one answer frame out per message.

use aloft_shared::protocol::{
    encode, FirmwareMessage, HostMessage, StreamDecoder, WireError, MAX_FRAME_LEN,
};

use crate::FlightController;

/// Frame assembly and answering, independent of the UART.
#[derive(Debug)]
pub struct Link {
    decoder: StreamDecoder,
    out: [u8; MAX_FRAME_LEN],
    /// Frames refused by the decoder (bad CRC, COBS, version, body, overflow).
    pub frames_rejected: u32,
    /// The last decode error.
    pub last_error: Option<WireError>,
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
            Ok(message) => fc.handle(&message),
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
        match encode(&answer, &mut self.out) {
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
    use aloft_shared::protocol::{decode, encode_body, Outcome, RejectReason};

    /// Every command frame that passes the CRC gets its one reply, even one this firmware
    /// cannot parse: a parameter id of a newer protocol, a command variant it does not know, a
    /// body cut short or padded. Before, none of these got any answer.
    #[test]
    fn an_unparseable_command_is_refused_as_unsupported_with_its_seq() {
        let bodies: [&[u8]; 4] = [
            &[1, 0x72, 5, 21, 0, 0, 0x80, 0x3f], // SetParam of parameter 21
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
