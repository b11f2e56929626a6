//! Consistent Overhead Byte Stuffing (COBS; Cheshire and Baker, IEEE/ACM Trans. Networking 7(2),
//! 1999): the frames' byte stuffing, so that `0x00` only ever ends a frame.
//!
//! The encoding is the `cobs` crate's (a property test checks both ways against it on any
//! bytes): each run of up to 254 non-zero bytes is preceded by one more than its length, a run
//! that ends at a zero stands for that zero, a run of 254 (code `0xFF`) does not, and the last
//! run's zero is not written. Written here because the crate moves one byte at a time through a
//! state machine: on the Cortex-M4F its decoder took 23 instructions a byte and its encoder
//! 13, a sixth of the board's whole frame (`BENCHMARKS.md`); these loops take about a third.

/// The longest encoding of `len` bytes: one code byte per 254 data bytes, and one more.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encodes `raw` into the start of `out` (no delimiter); returns the encoding's length, or
/// `None` if `out` is shorter than it (then `out` holds a partial encoding).
pub fn encode(raw: &[u8], out: &mut [u8]) -> Option<usize> {
    let mut code_at = 0;
    let mut next = 1;
    let mut code: u8 = 1;
    // Whether a run is open (its code byte at `code_at` still to be written): a run of 254
    // closes itself, and the next byte, if any, opens another (input that ends on a full run
    // gets no empty run after it, as the crate writes it).
    let mut open = true;
    for &byte in raw {
        if !open {
            code_at = next;
            next += 1;
            code = 1;
            open = true;
        }
        if byte == 0 {
            *out.get_mut(code_at)? = code;
            code_at = next;
            next += 1;
            code = 1;
        } else {
            *out.get_mut(next)? = byte;
            next += 1;
            code += 1;
            if code == 0xFF {
                *out.get_mut(code_at)? = code;
                open = false;
            }
        }
    }
    if open {
        *out.get_mut(code_at)? = code;
    }
    Some(next)
}

/// Decodes a frame given without its delimiter into the start of `out`; returns the decoded
/// length, or `None` if the frame is not a COBS encoding (empty, a zero byte in it, a run
/// longer than what is left) or its decoding does not fit in `out`.
pub fn decode(frame: &[u8], out: &mut [u8]) -> Option<usize> {
    if frame.is_empty() {
        return None;
    }
    let mut at = 0;
    let mut len = 0;
    while let Some(&code) = frame.get(at) {
        let run = usize::from(code).checked_sub(1)?;
        let data = frame.get(at + 1..at + 1 + run)?;
        let dest = out.get_mut(len..len + run)?;
        for (d, &b) in dest.iter_mut().zip(data) {
            if b == 0 {
                return None;
            }
            *d = b;
        }
        len += run;
        at += 1 + run;
        if code != 0xFF && at < frame.len() {
            *out.get_mut(len)? = 0;
            len += 1;
        }
    }
    Some(len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    extern crate std;
    use std::vec;
    use std::vec::Vec;

    fn ours(raw: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; max_encoded_len(raw.len())];
        let n = encode(raw, &mut out).expect("room for the longest encoding");
        out.truncate(n);
        out
    }

    #[test]
    fn known_encodings() {
        // The examples of Cheshire and Baker's paper and of the COBS article.
        assert_eq!(ours(&[0x00]), [0x01, 0x01]);
        assert_eq!(ours(&[0x00, 0x00]), [0x01, 0x01, 0x01]);
        assert_eq!(
            ours(&[0x11, 0x22, 0x00, 0x33]),
            [0x03, 0x11, 0x22, 0x02, 0x33]
        );
        assert_eq!(
            ours(&[0x11, 0x00, 0x00, 0x00]),
            [0x02, 0x11, 0x01, 0x01, 0x01]
        );
        assert_eq!(ours(&[]), [0x01]);
        // A full run that ends the input is not followed by an empty one (a CI run's random
        // case found the crate so, where this encoder had added `0x01`) ...
        let run: Vec<u8> = (1..=254).collect();
        let mut want = vec![0xFF];
        want.extend(&run);
        assert_eq!(ours(&run), want);
        // ... but a zero after it is: its own run, and the last.
        let mut then_zero = run.clone();
        then_zero.push(0);
        want.extend([0x01, 0x01]);
        assert_eq!(ours(&then_zero), want);
        let mut back = vec![0u8; 300];
        assert_eq!(decode(&want, &mut back), Some(255));
    }

    proptest! {
        /// The encoding is the `cobs` crate's, byte for byte, and has no zero. (Of no bytes at
        /// all the crate writes nothing, which does not decode; here `[0x01]`, the paper's. A
        /// frame is never empty: it holds at least the version and the CRC.)
        #[test]
        fn encodes_as_the_cobs_crate(
            raw in prop_oneof![
                prop::collection::vec(any::<u8>(), 1..700),
                // Runs of 253 to 255 non-zero bytes, with a zero or not around them.
                (0usize..3, 253usize..256, any::<bool>()).prop_map(|(lead, n, tail)| {
                    let mut v = vec![0u8; lead];
                    v.extend((0..n).map(|i| (i % 255 + 1) as u8));
                    if tail { v.push(0); }
                    v
                }),
            ]
        ) {
            let mut theirs = vec![0u8; cobs::max_encoding_length(raw.len())];
            let n = cobs::encode(&raw, &mut theirs);
            let mine = ours(&raw);
            prop_assert_eq!(&mine[..], &theirs[..n]);
            prop_assert!(!mine.contains(&0));
            prop_assert!(mine.len() <= max_encoded_len(raw.len()));
        }

        /// Decoding gives back what was encoded.
        #[test]
        fn round_trips(raw in prop::collection::vec(1u8..=255, 0..600)
            .prop_flat_map(|v| (Just(v.clone()), prop::collection::vec(0..v.len().max(1), 0..4)))
            .prop_map(|(mut v, zeros)| { for z in zeros { if z < v.len() { v[z] = 0; } } v })) {
            let mut back = vec![0u8; raw.len()];
            prop_assert_eq!(decode(&ours(&raw), &mut back), Some(raw.len()));
            prop_assert_eq!(back, raw);
        }

        /// On any bytes, decoding agrees with the crate's: the same decoding, or both refuse.
        /// Total: never a panic, never past `out`.
        #[test]
        fn decodes_as_the_cobs_crate(
            frame in prop::collection::vec(
                prop_oneof![any::<u8>(), 1u8..4, Just(0xFFu8), Just(0u8)], 0..400),
            room in 0usize..420,
        ) {
            let mut mine = vec![0u8; room];
            let mut theirs = vec![0u8; room];
            let a = decode(&frame, &mut mine);
            let b = if frame.contains(&0) {
                None // the crate stops at a zero (a delimiter); a frame given has none
            } else {
                cobs::decode(&frame, &mut theirs).ok()
            };
            prop_assert_eq!(a, b);
            if let Some(n) = a {
                prop_assert_eq!(&mine[..n], &theirs[..n]);
            }
        }
    }
}
