//! The firmware's end of the lockstep link: bytes in, one answer frame out per message.

use aloft_shared::protocol::{encode, HostMessage, StreamDecoder, WireError, MAX_FRAME_LEN};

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
        match result? {
            Ok(message) => {
                let answer = fc.handle(&message);
                match encode(&answer, &mut self.out) {
                    Ok(n) => self.out.get(..n),
                    Err(e) => {
                        self.last_error = Some(e);
                        None
                    }
                }
            }
            Err(e) => {
                self.frames_rejected = self.frames_rejected.wrapping_add(1);
                self.last_error = Some(e);
                None
            }
        }
    }
}
