//! Links to the flight controller. Every link carries encoded frames, so the in-process link
//! exercises the same bytes, framing and decoder as QEMU and a real board.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use aloft_firmware::link::Link as FirmwareLink;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{encode, FirmwareMessage, HostMessage, StreamDecoder, MAX_FRAME_LEN};

use crate::error::{Error, Result};

/// Frame counts of a link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames sent to the firmware.
    pub frames_sent: u64,
    /// Valid frames received.
    pub frames_received: u64,
    /// Received frames that failed to decode (CRC, COBS, version, body).
    pub frames_rejected: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes received.
    pub bytes_received: u64,
}

/// A lockstep link: one message out, one answer back.
pub trait Link {
    /// Sends a message and waits for the firmware's answer.
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage>;
    /// Counts so far.
    fn stats(&self) -> LinkStats;
}

fn encode_frame(message: &HostMessage) -> Result<([u8; MAX_FRAME_LEN], usize)> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode(message, &mut buf).map_err(|e| Error::Link(format!("encode: {e}")))?;
    Ok((buf, n))
}

/// The firmware library called directly, through its byte-level link.
#[derive(Debug, Default)]
pub struct InProcess {
    /// The controller.
    pub fc: FlightController,
    firmware_link: FirmwareLink,
    decoder: StreamDecoder,
    stats: LinkStats,
}

impl InProcess {
    /// A link to a fresh controller.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Link for InProcess {
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage> {
        let (buf, n) = encode_frame(message)?;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += n as u64;
        let mut answer = None;
        for &b in &buf[..n] {
            if let Some(bytes) = self.firmware_link.push(&mut self.fc, b) {
                self.stats.bytes_received += bytes.len() as u64;
                for &c in bytes {
                    match self.decoder.push::<FirmwareMessage>(c) {
                        Some(Ok(m)) => {
                            self.stats.frames_received += 1;
                            answer = Some(m);
                        }
                        Some(Err(_)) => self.stats.frames_rejected += 1,
                        None => {}
                    }
                }
            }
        }
        answer.ok_or_else(|| Error::Link("the firmware did not answer the frame".into()))
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }
}

/// Where the release board binary is built.
pub fn default_firmware_elf() -> PathBuf {
    const REL: &str = "thumbv7em-none-eabihf/release/aloft-board";
    if let Some(dir) = std::env::var_os("CARGO_TARGET_DIR") {
        return PathBuf::from(dir).join(REL);
    }
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1) {
            let candidate = dir.join(REL);
            if candidate.exists() {
                return candidate;
            }
        }
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target")
        .join(REL)
}

/// The command that builds the board binary.
pub const BUILD_FIRMWARE: &str =
    "cargo build --release -p aloft-firmware --features board --target thumbv7em-none-eabihf";

/// The real cross-compiled firmware on an emulated STM32F405 (QEMU `netduinoplus2`), USART1 on
/// the emulator's standard input and output.
pub struct Qemu {
    child: Child,
    stdin: ChildStdin,
    frames: Receiver<std::result::Result<FirmwareMessage, ()>>,
    stats: LinkStats,
    stats_rx: Receiver<u64>,
    timeout: Duration,
}

impl Qemu {
    /// Starts QEMU on `elf`. Fails with instructions when QEMU or the ELF is missing.
    pub fn spawn(elf: &Path) -> Result<Self> {
        if !elf.exists() {
            return Err(Error::Link(format!(
                "firmware ELF {} not found; build it with `{BUILD_FIRMWARE}` (needs `rustup target add thumbv7em-none-eabihf`), or pass --firmware ELF",
                elf.display()
            )));
        }
        let mut child = Command::new("qemu-system-arm")
            .args(["-M", "netduinoplus2", "-display", "none", "-monitor", "none"])
            .args(["-chardev", "stdio,id=uart,signal=off", "-serial", "chardev:uart"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .args(
                std::env::var("ALOFT_QEMU_ARGS")
                    .unwrap_or_default()
                    .split_whitespace(),
            )
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    Error::Link(
                        "qemu-system-arm not found on PATH; install it (Debian/Ubuntu: `apt-get install -y qemu-system-arm`)"
                            .into(),
                    )
                } else {
                    Error::Link(format!("cannot start qemu-system-arm: {e}"))
                }
            })?;
        let stdin = child
            .stdin
            .take()
            .ok_or_else(|| Error::Link("no stdin".into()))?;
        let mut stdout = child
            .stdout
            .take()
            .ok_or_else(|| Error::Link("no stdout".into()))?;
        let (tx, frames) = mpsc::channel();
        let (stats_tx, stats_rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut decoder = StreamDecoder::new();
            let mut buf = [0u8; 4096];
            loop {
                let n = match stdout.read(&mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => n,
                };
                let _ = stats_tx.send(n as u64);
                for &b in &buf[..n] {
                    if let Some(r) = decoder.push::<FirmwareMessage>(b) {
                        if tx.send(r.map_err(|_| ())).is_err() {
                            return;
                        }
                    }
                }
            }
        });
        let mut link = Self {
            child,
            stdin,
            frames,
            stats: LinkStats::default(),
            stats_rx,
            timeout: Duration::from_secs(5),
        };
        // The board announces itself once its UART is up; bytes sent earlier could be lost.
        match link.frames.recv_timeout(Duration::from_secs(20)) {
            Ok(Ok(FirmwareMessage::Ready)) => Ok(link),
            Ok(Ok(other)) => Err(Error::Link(format!(
                "expected the board's Ready frame, got {other:?}"
            ))),
            Ok(Err(())) => Err(link.died("sent a corrupt first frame")),
            Err(_) => Err(link.died("did not boot (no Ready frame within 20 s)")),
        }
    }

    fn died(&mut self, what: &str) -> Error {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => format!("exited with {s}"),
            _ => "still running".to_string(),
        };
        let _ = self.child.kill();
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        Error::Link(format!(
            "QEMU {what} ({status}){}{}",
            if err.is_empty() { "" } else { ": " },
            err.trim()
        ))
    }
}

impl Link for Qemu {
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage> {
        let (buf, n) = encode_frame(message)?;
        if self
            .stdin
            .write_all(&buf[..n])
            .and_then(|_| self.stdin.flush())
            .is_err()
        {
            return Err(self.died("stopped reading"));
        }
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += n as u64;
        loop {
            match self.frames.recv_timeout(self.timeout) {
                Ok(Ok(m)) => {
                    self.stats.frames_received += 1;
                    self.stats.bytes_received += self.stats_rx.try_iter().sum::<u64>();
                    return Ok(m);
                }
                Ok(Err(())) => self.stats.frames_rejected += 1,
                Err(RecvTimeoutError::Timeout) => {
                    return Err(self.died("did not answer within 5 s"))
                }
                Err(RecvTimeoutError::Disconnected) => return Err(self.died("closed its output")),
            }
        }
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::protocol::{Command as Cmd, CommandFrame, Outcome, RejectReason};

    #[test]
    fn in_process_answers_every_frame() {
        let mut link = InProcess::new();
        let answer = link
            .exchange(&HostMessage::Command(CommandFrame {
                seq: 9,
                command: Cmd::Arm,
            }))
            .unwrap();
        match answer {
            FirmwareMessage::Reply(r) => {
                assert_eq!(r.seq, 9);
                assert_eq!(r.outcome, Outcome::Rejected(RejectReason::SensorsNotReady));
            }
            other => panic!("{other:?}"),
        }
        let s = link.stats();
        assert_eq!(
            (s.frames_sent, s.frames_received, s.frames_rejected),
            (1, 1, 0)
        );
    }

    #[test]
    fn a_firmware_that_exits_at_once_is_a_clear_error() {
        // Any ELF that is not the board binary: QEMU runs it, it never says Ready.
        let bogus = std::env::temp_dir().join(format!("aloft-not-an-elf-{}", std::process::id()));
        std::fs::write(&bogus, b"not an ELF at all").unwrap();
        match Qemu::spawn(&bogus) {
            Ok(_) => panic!("a bogus kernel booted"),
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("QEMU") || e.contains("qemu-system-arm"), "{e}");
            }
        }
        std::fs::remove_file(&bogus).ok();
    }

    #[test]
    fn missing_elf_says_how_to_build_it() {
        let e = Qemu::spawn(Path::new("/nonexistent/aloft-board"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cargo build --release -p aloft-firmware"), "{e}");
    }
}
