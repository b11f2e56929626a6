//! The flight controller driven by arbitrary messages: commands of every kind with any values,
//! sensor frames with any floats (NaN and infinities included) and any timestamps, in any
//! order, plus raw bytes through the firmware's byte-level link. Never a panic; motor commands
//! always in [0, 1]; estimates finite; a refused command leaves the mode as it was; every reply
//! echoes its sequence number.
#![no_main]

use aloft_firmware::link::Link;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{
    decode, Command, CommandFrame, FirmwareMessage, HostMessage, Outcome, ParamId, SensorFrame,
    StreamDecoder,
};
use libfuzzer_sys::fuzz_target;

struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> Option<u8> {
        let (b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(*b)
    }
    fn u32(&mut self) -> Option<u32> {
        let mut w = [0u8; 4];
        for x in &mut w {
            *x = self.u8()?;
        }
        Some(u32::from_le_bytes(w))
    }
    /// A float: mostly plausible values around a centre, sometimes any bit pattern.
    fn f32(&mut self, centre: f32, spread: f32) -> Option<f32> {
        let w = self.u32()?;
        Some(if w & 0xF == 0 {
            f32::from_bits(w)
        } else {
            centre + spread * ((w >> 8) as f32 / (1u32 << 24) as f32 - 0.5)
        })
    }
}

fn check(
    fc: &FlightController,
    answer: &FirmwareMessage,
    sent: &HostMessage,
    mode_before: aloft_shared::protocol::FlightMode,
) {
    match (answer, sent) {
        (FirmwareMessage::Actuator(a), HostMessage::Sensor(s)) => {
            assert_eq!(a.time_us, s.time_us);
            assert!(a.motor.iter().all(|m| (0.0..=1.0).contains(m)), "{a:?}");
            assert!(
                a.altitude_msl_m.is_finite() && a.climb_rate_m_s.is_finite(),
                "{a:?}"
            );
            assert!(a.ceiling_msl_m.is_finite(), "{a:?}");
        }
        (FirmwareMessage::Reply(r), HostMessage::Command(c)) => {
            assert_eq!(r.seq, c.seq);
            if let Outcome::Rejected(_) = r.outcome {
                assert_eq!(fc.mode(), mode_before, "a refused command changed the mode");
            }
        }
        other => panic!("wrong answer kind: {other:?}"),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut fc = FlightController::default();
    let mut bytes = Bytes(data);
    let mut time_us = 0u64;
    let mut seq = 0u16;
    while let Some(op) = bytes.u8() {
        let message = match op % 8 {
            0 | 1 | 2 | 3 => {
                // Mostly steady time; sometimes a jump, a repeat or a step back.
                let Some(step) = bytes.u8() else { break };
                time_us = match step {
                    0 => time_us,
                    1 => time_us.saturating_sub(5_000),
                    2 => time_us + 2_000_000,
                    s => time_us + u64::from(s) * 40,
                };
                let (Some(p), Some(t), Some(az), Some(v)) = (
                    bytes.f32(101_325.0, 4_000.0),
                    bytes.f32(288.0, 40.0),
                    bytes.f32(9.8, 4.0),
                    bytes.f32(11.1, 4.0),
                ) else {
                    break;
                };
                HostMessage::Sensor(SensorFrame {
                    time_us,
                    baro_pressure_pa: p,
                    baro_temperature_k: t,
                    accel_m_s2: [0.0, 0.0, az],
                    gyro_rad_s: [0.0; 3],
                    battery_v: v,
                })
            }
            4 | 5 | 6 => {
                let Some(kind) = bytes.u8() else { break };
                let Some(x) = bytes.f32(10.0, 40.0) else {
                    break;
                };
                let command = match kind % 6 {
                    0 => Command::Arm,
                    1 => Command::TakeOff { altitude_agl_m: x },
                    2 => Command::SetAltitude { altitude_agl_m: x },
                    3 => Command::Land,
                    4 => Command::Disarm,
                    _ => Command::SetParam {
                        param: ParamId::ALL[usize::from(kind) % ParamId::ALL.len()],
                        value: x,
                    },
                };
                seq = seq.wrapping_add(1);
                HostMessage::Command(CommandFrame { seq, command })
            }
            _ => {
                // Raw bytes through the byte-level link: whatever comes back must decode.
                let Some(n) = bytes.u8() else { break };
                let mut link = Link::new();
                let mut answers = StreamDecoder::new();
                for _ in 0..n {
                    let Some(b) = bytes.u8() else { break };
                    if let Some(out) = link.push(&mut fc, b) {
                        let mut got = None;
                        for &o in out {
                            if let Some(r) = answers.push::<FirmwareMessage>(o) {
                                got = Some(r);
                            }
                        }
                        assert!(matches!(got, Some(Ok(_))), "an answer that does not decode");
                    }
                }
                continue;
            }
        };
        let before = fc.mode();
        let answer = fc.handle(&message);
        check(&fc, &answer, &message, before);
    }
    // The decoder is total on the leftover bytes as well.
    let _ = decode::<HostMessage>(bytes.0);
});
