//! Any bytes into the stream decoder and the frame decoder, both directions: never a panic, and
//! whatever is accepted re-encodes to a frame that decodes to the same message.
#![no_main]

use aloft_shared::protocol::{
    decode, encode, FirmwareMessage, HostMessage, StreamDecoder, MAX_FRAME_LEN,
};
use libfuzzer_sys::fuzz_target;

fn round_trip<T>(m: &T)
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode(m, &mut buf).expect("an accepted message re-encodes");
    let back: T = decode(&buf[..n - 1]).expect("and decodes again");
    let mut again = [0u8; MAX_FRAME_LEN];
    let k = encode(&back, &mut again).expect("re-encodes");
    assert_eq!(buf[..n], again[..k], "the round trip changed the message");
}

fuzz_target!(|data: &[u8]| {
    let mut host = StreamDecoder::new();
    let mut firmware = StreamDecoder::new();
    for &b in data {
        if let Some(Ok(m)) = host.push::<HostMessage>(b) {
            round_trip(&m);
        }
        if let Some(Ok(m)) = firmware.push::<FirmwareMessage>(b) {
            round_trip(&m);
        }
    }
    if let Ok(m) = decode::<HostMessage>(data) {
        round_trip(&m);
    }
    if let Ok(m) = decode::<FirmwareMessage>(data) {
        round_trip(&m);
    }
});
