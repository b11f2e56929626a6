//! Links to the flight controller. Every link carries encoded frames, so the in-process link
//! exercises the same bytes, framing and decoder as QEMU and a real board.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use aloft_firmware::link::Link as FirmwareLink;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{
    encode, ActuatorFrame, FirmwareMessage, HostMessage, SensorFrame, StreamDecoder, WireError,
    MAX_FRAME_LEN, PROTOCOL_VERSION,
};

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
    /// Sensor frames that got no answer in time and were sent again (serial link).
    pub frames_lost: u64,
    /// Answers that came after their frame had been given up and sent again, discarded.
    pub frames_late: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes received.
    pub bytes_received: u64,
    /// In real time (`fly --realtime`): host steps that began more than a step after their
    /// time (the host fell behind the wall clock).
    pub steps_late: u64,
    /// In real time: actuator frames the board sent without a sensor frame (status bit 12: its
    /// clock stepped through a silence).
    pub sensorless_frames: u64,
    /// In real time: the board's loop jitter, from `board_time_us` modulo its tick period: the
    /// worst and the sum over the frames that carry it, us.
    pub jitter_max_us: u64,
    /// See [`LinkStats::jitter_max_us`].
    pub jitter_sum_us: u64,
    /// Actuator frames the jitter was taken from.
    pub jitter_frames: u64,
    /// Why the board last reset, from its `Ready` frame (a board met after its start, on a
    /// serial port, may not send one).
    pub reset_cause: Option<aloft_shared::protocol::ResetCause>,
}

impl LinkStats {
    /// The board's mean loop jitter, us, when its frames carried it.
    pub fn jitter_mean_us(&self) -> Option<f64> {
        (self.jitter_frames > 0).then(|| self.jitter_sum_us as f64 / self.jitter_frames as f64)
    }
}

/// A lockstep link: one message out, one answer back.
pub trait Link {
    /// Sends a message and waits for the firmware's answer.
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage>;
    /// Counts so far.
    fn stats(&self) -> LinkStats;
    /// One step of the host: the sensor frame that gets through (none in a link silence) and
    /// the actuator frame that comes back. In lockstep that is the frame's answer. A firmware on
    /// its own clock (`Command::Clock`) is seen in lockstep by the in-process link, which runs
    /// the board's loop one tick a host step, at `board_us`: what the board sends on that tick,
    /// if anything (nothing for a frame it drops, or early in a silence; something all through
    /// a longer one). Another link sends the frame and waits for its answer, and in a silence
    /// nothing comes.
    /// Flies this link in real time from now on (`fly --realtime`): each step waits for its
    /// time on the wall clock (`step` apart), sends its sensor frame without waiting, and takes
    /// the newest actuator frame the board sent since; the board runs on its own clock at
    /// `loop_hz`. Only a board can: the in-process firmware has no wall clock.
    fn set_realtime(&mut self, _step: Duration, _loop_hz: u16) -> Result<()> {
        Err(Error::Option {
            option: "realtime",
            reason: "needs a board: --link qemu or serial:PATH (in-process the firmware's clock is the host's: use --board-clock)".into(),
        })
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        _board_us: u64,
    ) -> Result<Option<ActuatorFrame>> {
        match sensor
            .map(|s| self.exchange(&HostMessage::Sensor(*s)))
            .transpose()?
        {
            Some(FirmwareMessage::Actuator(a)) => Ok(Some(a)),
            Some(other) => Err(Error::Link(format!(
                "expected an actuator frame, got {other:?}"
            ))),
            None => Ok(None),
        }
    }
}

fn encode_frame(message: &HostMessage) -> Result<([u8; MAX_FRAME_LEN], usize)> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode(message, &mut buf).map_err(|e| Error::Link(format!("encode: {e}")))?;
    Ok((buf, n))
}

/// The firmware library called directly, through its byte-level link.
#[derive(Clone, Debug, Default)]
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

    /// Decodes what the firmware sent; the last whole message.
    fn receive(&mut self, mut bytes: &[u8]) -> Option<FirmwareMessage> {
        let mut answer = None;
        self.stats.bytes_received += bytes.len() as u64;
        while !bytes.is_empty() {
            let (took, frame) = self.decoder.push_until_frame::<FirmwareMessage>(bytes);
            bytes = bytes.get(took..).unwrap_or(&[]);
            match frame {
                Some(Ok(m)) => {
                    self.stats.frames_received += 1;
                    answer = Some(m);
                }
                Some(Err(_)) => self.stats.frames_rejected += 1,
                None => {}
            }
        }
        answer
    }

    /// One tick of the board's loop at `time_us`, and what it sent.
    fn tick(&mut self, time_us: u64) -> Option<FirmwareMessage> {
        let bytes = self.firmware_link.tick(&mut self.fc, time_us)?.to_vec();
        self.receive(&bytes)
    }
}

impl Link for InProcess {
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage> {
        let (buf, n) = encode_frame(message)?;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += n as u64;
        let mut answer = None;
        let mut sent = &buf[..n];
        while !sent.is_empty() {
            let (used, reply) = self.firmware_link.push_bytes(&mut self.fc, sent);
            sent = sent.get(used..).unwrap_or(&[]);
            if let Some(bytes) = reply.map(<[u8]>::to_vec) {
                answer = self.receive(&bytes).or(answer);
            }
        }
        answer.ok_or_else(|| Error::Link("the firmware did not answer the frame".into()))
    }

    fn stats(&self) -> LinkStats {
        self.stats
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> Result<Option<ActuatorFrame>> {
        if let Some(s) = sensor {
            let (buf, n) = encode_frame(&HostMessage::Sensor(*s))?;
            self.stats.frames_sent += 1;
            self.stats.bytes_sent += n as u64;
            let mut sent = &buf[..n];
            while !sent.is_empty() {
                let (used, reply) = self.firmware_link.push_bytes(&mut self.fc, sent);
                sent = sent.get(used..).unwrap_or(&[]);
                if let Some(bytes) = reply.map(<[u8]>::to_vec) {
                    // In lockstep still (the host asked for a clock the firmware refused).
                    if let Some(FirmwareMessage::Actuator(a)) = self.receive(&bytes) {
                        return Ok(Some(a));
                    }
                }
            }
        }
        Ok(match self.tick(board_us) {
            Some(FirmwareMessage::Actuator(a)) => Some(a),
            _ => None,
        })
    }
}

/// Where the release board binary is built.
pub fn default_firmware_elf() -> PathBuf {
    const REL: &str = "thumbv7em-none-eabihf/firmware/aloft-board";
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

/// A link as `--link` names it: `in-process`, `qemu`, or `serial:PATH[@BAUD]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkSpec {
    /// The firmware library in this process.
    InProcess,
    /// The board binary under QEMU.
    Qemu(PathBuf),
    /// A board on a serial port.
    Serial(String, u32),
}

impl LinkSpec {
    /// Parses `--link`; `firmware` is the ELF for `qemu` (default: the workspace's).
    pub fn parse(spec: &str, firmware: Option<&Path>) -> Result<Self> {
        if let (Some(elf), false) = (firmware, spec == "qemu") {
            return Err(Error::Option {
                option: "firmware",
                reason: format!(
                    "'{}' would be ignored: only --link qemu runs a firmware ELF (the link is {spec})",
                    elf.display()
                ),
            });
        }
        match spec {
            "in-process" => Ok(Self::InProcess),
            "qemu" => Ok(Self::Qemu(
                firmware.map_or_else(default_firmware_elf, Path::to_path_buf),
            )),
            _ => match spec.strip_prefix("serial:") {
                Some(rest) => {
                    let (path, baud) = Serial::parse_spec(rest)?;
                    Ok(Self::Serial(path, baud))
                }
                None => Err(Error::Option {
                    option: "link",
                    reason: format!(
                        "'{spec}' is not a link (in-process, qemu, serial:PATH[@BAUD])"
                    ),
                }),
            },
        }
    }

    /// Opens a fresh link.
    pub fn open(&self) -> Result<Box<dyn Link + Send>> {
        Ok(match self {
            Self::InProcess => Box::new(InProcess::new()),
            Self::Qemu(elf) => Box::new(Qemu::spawn(elf)?),
            Self::Serial(path, baud) => Box::new(Serial::open(path, *baud)?),
        })
    }

    /// How many flights can share it at once (a serial port has one board behind it).
    pub fn parallel(&self) -> bool {
        !matches!(self, Self::Serial(..))
    }
}

/// The command that builds the board binary.
pub const BUILD_FIRMWARE: &str =
    "cargo build --profile firmware -p aloft-firmware --features board --target thumbv7em-none-eabihf";

/// The real cross-compiled firmware on an emulated STM32F405 (QEMU `netduinoplus2`). In
/// lockstep the frames ride two FIFOs the board opens through semihosting, a whole frame a
/// trap (`firmware/src/bin/board.rs`, `mod fifo`); on the board's own clock, and for a
/// firmware without them, USART1 on the emulator's standard input and output, whose model moves
/// one byte a pass of QEMU's main loop. `ALOFT_QEMU_TRANSPORT=usart` keeps the USART throughout.
/// The frames are the same bytes on either.
pub struct Qemu {
    child: Child,
    /// The stream in use.
    stream: ByteStream,
    /// The other one while the FIFOs are open: the USART in lockstep, the FIFOs on the board's
    /// clock.
    standby: Option<ByteStream>,
    /// Whether `stream` is the FIFOs.
    on_fifo: bool,
    /// The FIFOs' directory, removed with the link.
    fifo_dir: Option<PathBuf>,
    /// The board's log, when it is read (`Qemu::spawn_logged`).
    log: Option<LogTail>,
}

/// What the board logs, each line with the host's time, s, of the last sensor frame sent
/// before it came.
pub type LogSink = Box<dyn FnMut(f64, String) + Send>;

/// The thread that reads the board's log: QEMU writes the semihosting console (the board's
/// `defmt` frames, `firmware/src/bin/board.rs`) to a file, which the thread follows and decodes
/// with the ELF's `defmt` table.
struct LogTail {
    path: PathBuf,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// The host's time of the last sensor frame sent, us.
    now_us: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// Bytes of the log the thread has decoded and handed on.
    consumed: std::sync::Arc<std::sync::atomic::AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LogTail {
    fn start(elf: &Path, mut sink: LogSink) -> Result<Self> {
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        use std::sync::Arc;
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let bytes = std::fs::read(elf).map_err(|source| Error::Io {
            path: elf.to_path_buf(),
            source,
        })?;
        // Checked here, so that a firmware without a log table is said at once.
        match defmt_decoder::Table::parse(&bytes) {
            Ok(Some(_)) => {}
            Ok(None) => {
                return Err(Error::Option {
                    option: "firmware-log",
                    reason: format!("{} has no defmt log table", elf.display()),
                })
            }
            Err(e) => {
                return Err(Error::Option {
                    option: "firmware-log",
                    reason: format!("{}: {e}", elf.display()),
                })
            }
        }
        let path = std::env::temp_dir().join(format!(
            "aloft-board-log-{}-{}.defmt",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::write(&path, b"").map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
        let stop = Arc::new(AtomicBool::new(false));
        let now_us = Arc::new(AtomicU64::new(0));
        let consumed = Arc::new(AtomicU64::new(0));
        let (file, done, clock, eaten) =
            (path.clone(), stop.clone(), now_us.clone(), consumed.clone());
        let thread = std::thread::spawn(move || {
            let Ok(Some(table)) = defmt_decoder::Table::parse(&bytes) else {
                return;
            };
            let mut decoder = table.new_stream_decoder();
            let Ok(mut f) = std::fs::File::open(&file) else {
                return;
            };
            let mut buf = [0u8; 4096];
            loop {
                let stopping = done.load(Ordering::Acquire);
                let n = f.read(&mut buf).unwrap_or(0);
                if n == 0 {
                    if stopping {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                    continue;
                }
                decoder.received(&buf[..n]);
                loop {
                    match decoder.decode() {
                        Ok(frame) => {
                            let t = clock.load(Ordering::Relaxed) as f64 * 1e-6;
                            sink(t, frame.display(false).to_string());
                        }
                        Err(defmt_decoder::DecodeError::UnexpectedEof) => break,
                        Err(defmt_decoder::DecodeError::Malformed) => {
                            sink(
                                clock.load(Ordering::Relaxed) as f64 * 1e-6,
                                "(a malformed log frame)".into(),
                            );
                            break;
                        }
                    }
                }
                eaten.fetch_add(n as u64, Ordering::Release);
            }
        });
        Ok(Self {
            path,
            stop,
            now_us,
            consumed,
            thread: Some(thread),
        })
    }
}

impl LogTail {
    /// Waits (at most 1 s) until the thread has decoded what the board has logged so far, so
    /// that each line goes out with the time of the frame the board logged it in. The board
    /// writes its log (a trap a byte) before it answers, so after an answer the file holds
    /// that frame's lines. Taken as they came, at 8,000 frames a second on the FIFOs, a line
    /// went out stamped 50 ms late.
    fn catch_up(&self) {
        use std::sync::atomic::Ordering;
        let Ok(len) = std::fs::metadata(&self.path).map(|m| m.len()) else {
            return;
        };
        let until = std::time::Instant::now() + Duration::from_secs(1);
        while self.consumed.load(Ordering::Acquire) < len && std::time::Instant::now() < until {
            std::thread::sleep(Duration::from_micros(100));
        }
    }
}

impl Drop for LogTail {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Why a byte stream failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StreamError {
    /// Writing failed (the other end is gone).
    Write,
    /// No answer within the timeout.
    Timeout,
    /// The other end closed its output.
    Closed,
    /// A frame of another protocol version came (a valid CRC: not noise, another firmware).
    Version(u8),
}

impl StreamError {
    /// What to tell the user of a firmware that speaks protocol version `v`.
    fn version_message(v: u8) -> String {
        format!(
            "runs a firmware of another wire protocol: it speaks version {v}, this sim-host version {PROTOCOL_VERSION}; rebuild it (`{BUILD_FIRMWARE}`) and flash it or pass it again"
        )
    }
}

/// Frames over a byte stream: a writer, and a reader thread that splits what comes back into
/// frames. Shared by the QEMU and serial links.
struct ByteStream {
    writer: Box<dyn Write + Send>,
    frames: Receiver<std::result::Result<FirmwareMessage, WireError>>,
    bytes_rx: Receiver<u64>,
    stats: LinkStats,
    timeout: Duration,
    resend: Option<Resend>,
    /// In real time: the pacing and what the board sent.
    pacer: Option<Pacer>,
}

/// A real-time flight's clock and what it has seen (see [`Link::set_realtime`]).
#[derive(Clone, Copy, Debug)]
struct Pacer {
    /// The wall-clock instant of host time 0.
    start: Option<std::time::Instant>,
    /// One host step.
    step: Duration,
    /// The board's tick, us.
    tick_us: u64,
    /// The newest actuator frame not yet taken.
    newest: Option<ActuatorFrame>,
    /// Sensor frames sent, and those the board stepped on (echoed by an actuator frame).
    sensor_sent: u64,
    echoed: u64,
    last_echo: Option<u64>,
}

/// How a lossy link recovers a sensor frame that got no answer: it sends the same frame again
/// (the firmware answers a repeated `time_us` with the answer it gave, and does nothing else) and takes only the answer
/// that echoes that `time_us`. Commands are not resent: they need not be idempotent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Resend {
    /// Wait this long for an answer before sending again.
    after: Duration,
    /// Sends at most, the first included.
    attempts: u32,
}

impl ByteStream {
    fn new(
        writer: Box<dyn Write + Send>,
        mut reader: Box<dyn Read + Send>,
        timeout: Duration,
    ) -> Self {
        let (tx, frames) = mpsc::channel();
        let (bytes_tx, bytes_rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut decoder = StreamDecoder::new();
            let mut buf = [0u8; 4096];
            loop {
                let n = match reader.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => n,
                    // A serial port's read timeout: nothing yet, keep waiting.
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(_) => break,
                };
                let _ = bytes_tx.send(n as u64);
                for &b in &buf[..n] {
                    if let Some(r) = decoder.push::<FirmwareMessage>(b) {
                        if tx.send(r).is_err() {
                            return;
                        }
                    }
                }
            }
        });
        Self {
            writer,
            frames,
            bytes_rx,
            stats: LinkStats::default(),
            timeout,
            resend: None,
            pacer: None,
        }
    }

    /// Takes what the board sent in real time: an actuator frame is counted and kept as the
    /// newest; anything else is returned.
    fn record(&mut self, m: FirmwareMessage) -> Option<FirmwareMessage> {
        let (FirmwareMessage::Actuator(a), Some(p)) = (&m, self.pacer.as_mut()) else {
            return Some(m);
        };
        if a.board_time_us != 0 && p.tick_us > 0 {
            let late = a.board_time_us % p.tick_us;
            self.stats.jitter_max_us = self.stats.jitter_max_us.max(late);
            self.stats.jitter_sum_us += late;
            self.stats.jitter_frames += 1;
        }
        if a.status.has(aloft_shared::protocol::Status::SENSORLESS) {
            self.stats.sensorless_frames += 1;
        } else if p.last_echo != Some(a.time_us) {
            p.echoed += 1;
            p.last_echo = Some(a.time_us);
        }
        p.newest = Some(*a);
        None
    }

    /// In real time, a command: sent, and its reply waited for while the board's actuator
    /// frames go on arriving.
    fn realtime_command(
        &mut self,
        message: &HostMessage,
    ) -> std::result::Result<FirmwareMessage, StreamError> {
        let (buf, n) = encode_frame(message).map_err(|_| StreamError::Write)?;
        self.send(&buf[..n])?;
        let deadline = std::time::Instant::now() + self.timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let m = self.next_frame(left)?;
            if let Some(other) = self.record(m) {
                return Ok(other);
            }
        }
    }

    /// One host step in real time (or in lockstep without a pacer).
    fn step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> std::result::Result<Option<ActuatorFrame>, StreamError> {
        let Some(p) = self.pacer.as_mut() else {
            return match sensor {
                Some(s) => match self.exchange(&HostMessage::Sensor(*s))? {
                    FirmwareMessage::Actuator(a) => Ok(Some(a)),
                    _ => Err(StreamError::Timeout),
                },
                None => Ok(None),
            };
        };
        let now = std::time::Instant::now();
        let at = Duration::from_micros(board_us);
        let start = *p.start.get_or_insert(now.checked_sub(at).unwrap_or(now));
        let due = start + at;
        let step = p.step;
        match due.checked_duration_since(now) {
            Some(wait) => std::thread::sleep(wait),
            None if now.duration_since(due) > step => self.stats.steps_late += 1,
            None => {}
        }
        if let Some(s) = sensor {
            let (buf, n) =
                encode_frame(&HostMessage::Sensor(*s)).map_err(|_| StreamError::Write)?;
            self.send(&buf[..n])?;
            if let Some(p) = self.pacer.as_mut() {
                p.sensor_sent += 1;
            }
        }
        loop {
            match self.frames.try_recv() {
                Ok(Ok(m)) => {
                    self.stats.frames_received += 1;
                    let _ = self.record(m);
                }
                Ok(Err(WireError::Version(v))) => return Err(StreamError::Version(v)),
                Ok(Err(_)) => self.stats.frames_rejected += 1,
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => return Err(StreamError::Closed),
            }
        }
        self.stats.bytes_received += self.bytes_rx.try_iter().sum::<u64>();
        Ok(self.pacer.as_mut().and_then(|p| p.newest.take()))
    }

    /// The counts, with a real-time flight's sensor frames the board never stepped on as lost.
    fn stats(&self) -> LinkStats {
        let mut s = self.stats;
        if let Some(p) = &self.pacer {
            s.frames_lost = p.sensor_sent.saturating_sub(p.echoed);
        }
        s
    }

    fn set_realtime(&mut self, step: Duration, loop_hz: u16) {
        self.pacer = Some(Pacer {
            start: None,
            step,
            tick_us: 1_000_000 / u64::from(loop_hz.max(1)),
            newest: None,
            sensor_sent: 0,
            echoed: 0,
            last_echo: None,
        });
    }

    /// The next valid frame within `timeout`; corrupt frames are counted and skipped.
    fn next_frame(
        &mut self,
        timeout: Duration,
    ) -> std::result::Result<FirmwareMessage, StreamError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.frames.recv_timeout(left) {
                Ok(Ok(m)) => {
                    self.stats.frames_received += 1;
                    self.stats.bytes_received += self.bytes_rx.try_iter().sum::<u64>();
                    return Ok(m);
                }
                Ok(Err(e)) => {
                    self.stats.frames_rejected += 1;
                    if let WireError::Version(v) = e {
                        return Err(StreamError::Version(v));
                    }
                }
                Err(RecvTimeoutError::Timeout) => return Err(StreamError::Timeout),
                Err(RecvTimeoutError::Disconnected) => return Err(StreamError::Closed),
            }
        }
    }

    fn send(&mut self, frame: &[u8]) -> std::result::Result<(), StreamError> {
        self.writer
            .write_all(frame)
            .and_then(|_| self.writer.flush())
            .map_err(|_| StreamError::Write)?;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += frame.len() as u64;
        Ok(())
    }

    fn exchange(
        &mut self,
        message: &HostMessage,
    ) -> std::result::Result<FirmwareMessage, StreamError> {
        if self.pacer.is_some() {
            return self.realtime_command(message);
        }
        let (buf, n) = encode_frame(message).map_err(|_| StreamError::Write)?;
        let (HostMessage::Sensor(sensor), Some(resend)) = (message, self.resend) else {
            self.send(&buf[..n])?;
            return self.next_frame(self.timeout);
        };
        for _ in 0..resend.attempts.max(1) {
            self.send(&buf[..n])?;
            let deadline = std::time::Instant::now() + resend.after;
            loop {
                let left = deadline.saturating_duration_since(std::time::Instant::now());
                match self.next_frame(left) {
                    Ok(FirmwareMessage::Actuator(a)) if a.time_us == sensor.time_us => {
                        return Ok(FirmwareMessage::Actuator(a));
                    }
                    // The answer to an earlier frame, given up on: not this one's.
                    Ok(_) => self.stats.frames_late += 1,
                    Err(StreamError::Timeout) => break,
                    Err(e) => return Err(e),
                }
            }
            self.stats.frames_lost += 1;
        }
        Err(StreamError::Timeout)
    }
}

/// How a QEMU link carries the lockstep's frames (see [`Qemu`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QemuTransport {
    /// Two host FIFOs the board reads and writes through semihosting, a frame a trap; the
    /// USART for the board's own clock.
    Semihosting,
    /// USART1 throughout.
    Usart,
}

impl QemuTransport {
    /// The transport `ALOFT_QEMU_TRANSPORT` names (`semihosting`, the default when it is unset
    /// or empty, or `usart`).
    pub fn from_env() -> Result<Self> {
        match std::env::var_os("ALOFT_QEMU_TRANSPORT") {
            None => Ok(Self::Semihosting),
            Some(v) => Self::parse(&v.to_string_lossy()),
        }
    }

    /// A transport by name (`semihosting`, `usart`; empty: the default).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "semihosting" | "" => Ok(Self::Semihosting),
            "usart" => Ok(Self::Usart),
            other => Err(Error::Environment {
                variable: "ALOFT_QEMU_TRANSPORT",
                reason: format!("'{other}' is not a QEMU transport (semihosting, usart)"),
            }),
        }
    }
}

impl Qemu {
    /// Starts QEMU on `elf` on the transport `ALOFT_QEMU_TRANSPORT` names. Fails with
    /// instructions when QEMU or the ELF is missing.
    pub fn spawn(elf: &Path) -> Result<Self> {
        Self::spawn_with(elf, None, QemuTransport::from_env()?)
    }

    /// Starts QEMU on `elf` on a given transport.
    pub fn spawn_on(elf: &Path, transport: QemuTransport) -> Result<Self> {
        Self::spawn_with(elf, None, transport)
    }

    /// Starts QEMU on `elf` and reads the board's log: each decoded line goes to `sink` with
    /// the host's time of the last sensor frame sent (`fly --firmware-log`).
    pub fn spawn_logged(elf: &Path, sink: LogSink) -> Result<Self> {
        Self::spawn_with(elf, Some(sink), QemuTransport::from_env()?)
    }

    /// The transport the lockstep runs on: `Semihosting` once the board has opened the FIFOs
    /// (a firmware without them keeps the USART).
    pub fn transport(&self) -> QemuTransport {
        if self.fifo_dir.is_some() && (self.on_fifo || self.standby.is_some()) {
            QemuTransport::Semihosting
        } else {
            QemuTransport::Usart
        }
    }

    fn spawn_with(elf: &Path, sink: Option<LogSink>, transport: QemuTransport) -> Result<Self> {
        if !elf.exists() {
            return Err(Error::Link(format!(
                "firmware ELF {} not found; build it with `{BUILD_FIRMWARE}` (needs `rustup target add thumbv7em-none-eabihf`), or pass --firmware ELF",
                elf.display()
            )));
        }
        // The identification and `e_machine` (bytes 18-19, little-endian for ARM): an ELF
        // for another machine made QEMU print a register dump and lock up.
        let mut head = [0u8; 20];
        let read = std::fs::File::open(elf)
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
            .is_ok();
        let is_elf = read && head[..4] == *b"\x7fELF";
        const EM_ARM: u16 = 40;
        let machine = u16::from_le_bytes([head[18], head[19]]);
        if is_elf && (head[4] != 1 || head[5] != 1 || machine != EM_ARM) {
            return Err(Error::Option {
                option: "firmware",
                reason: format!(
                    "{} is an ELF file, but not a 32-bit little-endian ARM one (e_machine {machine}); build the board binary with `{BUILD_FIRMWARE}`",
                    elf.display()
                ),
            });
        }
        if !is_elf {
            return Err(Error::Option {
                option: "firmware",
                reason: format!(
                    "{} is not an ELF file (build the board binary with `{BUILD_FIRMWARE}`)",
                    elf.display()
                ),
            });
        }
        // The board's log goes to a chardev of its own, never to the UART's stdio: a file the
        // log thread follows, or nothing.
        let log = sink.map(|s| LogTail::start(elf, s)).transpose()?;
        let console = match &log {
            Some(l) => format!("file,id=semilog,path={}", l.path.display()),
            None => "null,id=semilog".to_string(),
        };
        let fifo_dir = match transport {
            QemuTransport::Usart => None,
            QemuTransport::Semihosting => fifo_dir()?,
        };
        let semihosting = semihosting_config(fifo_dir.as_deref());
        let mut child = Command::new("qemu-system-arm")
            .args(["-M", "netduinoplus2", "-display", "none", "-monitor", "none"])
            .args(["-chardev", "stdio,id=uart,signal=off", "-serial", "chardev:uart"])
            .args(["-chardev", &console])
            .args(["-semihosting-config", &semihosting])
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
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            return Err(Error::Link(
                "QEMU started without its standard streams".into(),
            ));
        };
        let mut link = Self {
            child,
            stream: ByteStream::new(Box::new(stdin), Box::new(stdout), Duration::from_secs(5)),
            standby: None,
            on_fifo: false,
            fifo_dir,
            log,
        };
        let boot = std::time::Instant::now() + Duration::from_secs(20);
        if let Some(dir) = link.fifo_dir.clone() {
            match link.open_fifos(&dir, boot)? {
                Some(fifo) => {
                    link.standby = Some(std::mem::replace(&mut link.stream, fifo));
                    link.on_fifo = true;
                }
                // A firmware without the FIFOs announced itself on the USART.
                None => return Ok(link),
            }
        }
        // The board announces itself once its link is up; bytes sent earlier could be lost.
        let left = boot.saturating_duration_since(std::time::Instant::now());
        match link.stream.next_frame(left) {
            Ok(FirmwareMessage::Ready { reset_cause }) => {
                link.stream.stats = LinkStats {
                    reset_cause: Some(reset_cause),
                    ..LinkStats::default()
                };
                Ok(link)
            }
            Ok(other) => Err(Error::Link(format!(
                "expected the board's Ready frame, got {other:?}"
            ))),
            Err(StreamError::Version(v)) => Err(link.died(&StreamError::version_message(v))),
            Err(_) => Err(link.died("did not boot (no Ready frame within 20 s)")),
        }
    }

    /// Opens the host's ends of the FIFOs in `dir` once the board has opened its own: its
    /// output first (without a writer yet, so not to block), then its input, which opens only
    /// once the board reads it. `None` when the board announced itself on the USART instead.
    fn open_fifos(
        &mut self,
        dir: &Path,
        deadline: std::time::Instant,
    ) -> Result<Option<ByteStream>> {
        use nix::fcntl::{fcntl, FcntlArg, OFlag};
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        let io = |path: PathBuf| move |source| Error::Io { path, source };
        let from_board = dir.join("from-board");
        let to_board = dir.join("to-board");
        let reader = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(OFlag::O_NONBLOCK.bits())
            .open(&from_board)
            .map_err(io(from_board.clone()))?;
        let writer = loop {
            match std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(OFlag::O_NONBLOCK.bits())
                .open(&to_board)
            {
                Ok(w) => break w,
                // No reader yet: the board has not got there.
                Err(e) if e.raw_os_error() == Some(nix::libc::ENXIO) => {}
                Err(source) => {
                    return Err(Error::Io {
                        path: to_board,
                        source,
                    })
                }
            }
            match self.stream.next_frame(Duration::from_millis(2)) {
                Ok(FirmwareMessage::Ready { reset_cause }) => {
                    self.stream.stats = LinkStats {
                        reset_cause: Some(reset_cause),
                        ..LinkStats::default()
                    };
                    return Ok(None);
                }
                Ok(other) => {
                    return Err(Error::Link(format!(
                        "expected the board's Ready frame, got {other:?}"
                    )))
                }
                Err(StreamError::Timeout) => {}
                Err(StreamError::Version(v)) => {
                    return Err(self.died(&StreamError::version_message(v)))
                }
                Err(_) => return Err(self.died("did not boot")),
            }
            if std::time::Instant::now() > deadline {
                return Err(self.died("did not boot (it opened no FIFO within 20 s)"));
            }
        };
        for f in [reader.as_raw_fd(), writer.as_raw_fd()] {
            fcntl(f, FcntlArg::F_SETFL(OFlag::empty()))
                .map_err(|e| Error::Link(format!("FIFO in {}: {e}", dir.display())))?;
        }
        Ok(Some(ByteStream::new(
            Box::new(writer),
            Box::new(reader),
            Duration::from_secs(5),
        )))
    }

    /// Follows the board from one stream to the other when a `Clock` command it accepted
    /// changes its trigger (the board answers on the stream the command came by, then moves).
    fn follow_clock(&mut self, message: &HostMessage, reply: &FirmwareMessage) {
        let (HostMessage::Command(c), FirmwareMessage::Reply(r)) = (message, reply) else {
            return;
        };
        use aloft_shared::protocol::{Command as Cmd, Outcome};
        let (Cmd::Clock { loop_hz }, Outcome::Accepted) = (c.command, r.outcome) else {
            return;
        };
        if (loop_hz == 0) != self.on_fifo {
            if let Some(mut other) = self.standby.take() {
                other.stats = std::mem::take(&mut self.stream.stats);
                self.standby = Some(std::mem::replace(&mut self.stream, other));
                self.on_fifo = !self.on_fifo;
            }
        }
    }

    /// What a stream error says of the emulator.
    fn fail(&mut self, e: StreamError) -> Error {
        match e {
            StreamError::Write => self.died("stopped reading"),
            StreamError::Timeout => self.died("did not answer within 5 s"),
            StreamError::Version(v) => self.died(&StreamError::version_message(v)),
            StreamError::Closed => self.died("closed its output"),
        }
    }

    /// Keeps the host's time of a sensor frame for the log's lines.
    fn note_time(&self, message: &HostMessage) {
        if let (Some(l), HostMessage::Sensor(s)) = (&self.log, message) {
            l.now_us
                .store(s.time_us, std::sync::atomic::Ordering::Relaxed);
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
        self.note_time(message);
        let reply = self.stream.exchange(message).map_err(|e| self.fail(e))?;
        if let Some(l) = &self.log {
            l.catch_up();
        }
        self.follow_clock(message, &reply);
        Ok(reply)
    }

    fn stats(&self) -> LinkStats {
        self.stream.stats()
    }

    fn set_realtime(&mut self, step: Duration, loop_hz: u16) -> Result<()> {
        self.stream.set_realtime(step, loop_hz);
        if let Some(s) = self.standby.as_mut() {
            s.set_realtime(step, loop_hz);
        }
        Ok(())
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> Result<Option<ActuatorFrame>> {
        if let Some(s) = sensor {
            self.note_time(&HostMessage::Sensor(*s));
        }
        let answer = self
            .stream
            .step(sensor, board_us)
            .map_err(|e| self.fail(e))?;
        if let Some(l) = &self.log {
            l.catch_up();
        }
        Ok(answer)
    }
}

/// A real board (or anything that speaks the protocol) on a serial port, `--link
/// serial:PATH[@BAUD]`: the same frames as the other links. The board may have sent its Ready
/// frame before the port was opened, so the link pings it first (a `Disarm`, which changes
/// nothing on the ground and is refused in flight) and waits for the reply.
pub struct Serial {
    path: String,
    stream: ByteStream,
}

/// A serial line can lose or corrupt a frame: a sensor frame without an answer in 200 ms (a
/// round trip takes about 1 ms at 921,600 baud on a board; QEMU on a pty can pause for tens of
/// milliseconds) is sent again, up to 5 times in all. The firmware answers a resend with the
/// answer it gave, without another step, so resends do not change the flight.
const SERIAL_RESEND: Resend = Resend {
    after: Duration::from_millis(200),
    attempts: 5,
};

/// Default baud rate of the serial link.
pub const DEFAULT_BAUD: u32 = 921_600;

impl Serial {
    /// Parses `PATH[@BAUD]`.
    pub fn parse_spec(spec: &str) -> Result<(String, u32)> {
        let (path, baud) = match spec.rsplit_once('@') {
            Some((p, b)) => {
                let wide: u64 = b.parse().map_err(|_| Error::Option {
                    option: "link",
                    reason: format!("serial:{spec}: baud '{b}' is not a number"),
                })?;
                if !(1_200..=12_000_000).contains(&wide) {
                    return Err(Error::Option {
                        option: "link",
                        reason: format!("serial:{spec}: baud {b} is outside 1200 to 12000000"),
                    });
                }
                // Within u32 by the range just checked.
                (p, u32::try_from(wide).unwrap_or(DEFAULT_BAUD))
            }
            None => (spec, DEFAULT_BAUD),
        };
        if path.is_empty() {
            return Err(Error::Option {
                option: "link",
                reason: "serial: needs a port, e.g. serial:/dev/ttyACM0@921600".into(),
            });
        }
        Ok((path.to_string(), baud))
    }

    /// Opens the port and pings the board.
    pub fn open(path: &str, baud: u32) -> Result<Self> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(200))
            .open()
            .map_err(|e| Error::Option {
                option: "link",
                reason: format!("serial:{path}: the serial port does not open: {e}"),
            })?;
        let reader = port
            .try_clone()
            .map_err(|e| Error::Link(format!("serial port {path}: {e}")))?;
        let mut stream = ByteStream::new(Box::new(port), Box::new(reader), Duration::from_secs(5));
        stream.resend = Some(SERIAL_RESEND);
        let mut link = Self {
            path: path.to_string(),
            stream,
        };
        let ping = HostMessage::Command(aloft_shared::protocol::CommandFrame {
            seq: 0xFFFF,
            command: aloft_shared::protocol::Command::Disarm,
        });
        // A leading delimiter ends whatever half frame the board may hold.
        let _ = link.stream.writer.write_all(&[0]);
        // A board left on its own clock by an earlier run streams actuator frames: they are
        // passed over while the ping's reply is waited for.
        let (buf, n) = encode_frame(&ping)?;
        for _ in 0..3 {
            if link.stream.send(&buf[..n]).is_err() {
                break;
            }
            let deadline = std::time::Instant::now() + Duration::from_secs(5);
            loop {
                let left = deadline.saturating_duration_since(std::time::Instant::now());
                match link.stream.next_frame(left) {
                    Ok(FirmwareMessage::Reply(r)) if r.seq == 0xFFFF => {
                        link.stream.stats = LinkStats {
                            reset_cause: link.stream.stats.reset_cause,
                            ..LinkStats::default()
                        };
                        return Ok(link);
                    }
                    // A board that just started: its reset's cause, then the reply.
                    Ok(FirmwareMessage::Ready { reset_cause }) => {
                        link.stream.stats.reset_cause = Some(reset_cause);
                    }
                    Ok(_) => {}
                    Err(StreamError::Timeout) => break,
                    Err(e) => return Err(link.fail(e)),
                }
            }
        }
        Err(Error::Link(format!(
            "serial port {path}: no aloft firmware answered (3 pings of 5 s); is the board running it at {baud} baud?"
        )))
    }

    fn fail(&self, e: StreamError) -> Error {
        let why = match e {
            StreamError::Write => "write failed (unplugged?)".to_string(),
            StreamError::Timeout => "the board did not answer (5 sends of a sensor frame 200 ms apart, or 5 s for a command)".to_string(),
            StreamError::Closed => "the port closed".to_string(),
            StreamError::Version(v) => format!("the board {}", StreamError::version_message(v)),
        };
        Error::Link(format!("serial port {}: {why}", self.path))
    }
}

impl Link for Serial {
    fn exchange(&mut self, message: &HostMessage) -> Result<FirmwareMessage> {
        self.stream.exchange(message).map_err(|e| self.fail(e))
    }

    fn stats(&self) -> LinkStats {
        self.stream.stats()
    }

    fn set_realtime(&mut self, step: Duration, loop_hz: u16) -> Result<()> {
        // In real time nothing is resent: a frame late is a frame lost.
        self.stream.resend = None;
        self.stream.set_realtime(step, loop_hz);
        Ok(())
    }

    fn sensor_step(
        &mut self,
        sensor: Option<&SensorFrame>,
        board_us: u64,
    ) -> Result<Option<ActuatorFrame>> {
        self.stream.step(sensor, board_us).map_err(|e| self.fail(e))
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(dir) = &self.fifo_dir {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// QEMU's `-semihosting-config` for a link: the board's log on the `semilog` chardev and, with
/// FIFOs, their directory as the board's one argument (`aloft-fifo:DIR`, read to its end, so
/// a directory may hold spaces; QEMU's option syntax takes a comma doubled).
fn semihosting_config(fifo_dir: Option<&Path>) -> String {
    let mut c = "enable=on,target=native,chardev=semilog".to_string();
    if let Some(dir) = fifo_dir {
        c.push_str(",arg=aloft-fifo:");
        c.push_str(&dir.display().to_string().replace(',', ",,"));
    }
    c
}

/// Removes the FIFO directories of processes that are gone (killed by a signal before their
/// links were dropped): `aloft-qemu-PID-N` with only the two FIFOs in it, whose PID runs no
/// process (by `/proc`; without it, nothing is removed).
fn remove_stale_fifo_dirs(tmp: &Path) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix("aloft-qemu-"))
            .and_then(|rest| rest.split_once('-'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        let alive = Path::new(&format!("/proc/{pid}")).exists();
        // Only directories with nothing but the two FIFOs in them.
        let ours = std::fs::read_dir(e.path()).is_ok_and(|d| {
            d.flatten().all(|f| {
                let n = f.file_name();
                n == "to-board" || n == "from-board"
            })
        });
        if !alive && ours && e.file_type().is_ok_and(|t| t.is_dir()) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// A fresh directory with the two FIFOs of a QEMU link (`Qemu`), or `None` when its path
/// cannot go on QEMU's command line and fit the board's buffer (it then keeps the USART).
fn fifo_dir() -> Result<Option<PathBuf>> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let tmp = std::env::temp_dir();
    if NEXT.load(Ordering::Relaxed) == 0 {
        remove_stale_fifo_dirs(&tmp);
    }
    let dir = tmp.join(format!(
        "aloft-qemu-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    // The board's buffer holds the directory and a FIFO's name (`mod fifo`); QEMU's option
    // takes any other text, its commas doubled (`semihosting_config`).
    let plain = dir.to_str().is_some_and(|d| d.len() <= 100);
    if !plain {
        return Ok(None);
    }
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir(&dir).map_err(|source| Error::Io {
        path: dir.clone(),
        source,
    })?;
    for name in ["to-board", "from-board"] {
        let path = dir.join(name);
        nix::unistd::mkfifo(
            &path,
            nix::sys::stat::Mode::S_IRUSR | nix::sys::stat::Mode::S_IWUSR,
        )
        .map_err(|e| Error::Io {
            path,
            source: std::io::Error::from(e),
        })?;
    }
    Ok(Some(dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fifo_directory_goes_on_qemu_s_command_line_whole() {
        assert_eq!(
            semihosting_config(None),
            "enable=on,target=native,chardev=semilog"
        );
        assert_eq!(
            semihosting_config(Some(Path::new("/tmp/a b,c/aloft-qemu-1-0"))),
            "enable=on,target=native,chardev=semilog,arg=aloft-fifo:/tmp/a b,,c/aloft-qemu-1-0"
        );
    }

    #[test]
    fn the_qemu_transport_is_named_by_its_environment_variable() {
        assert_eq!(
            QemuTransport::parse("").unwrap(),
            QemuTransport::Semihosting
        );
        assert_eq!(QemuTransport::parse("usart").unwrap(), QemuTransport::Usart);
        let e = QemuTransport::parse("fifo").unwrap_err().to_string();
        assert_eq!(
            e,
            "environment variable ALOFT_QEMU_TRANSPORT: 'fifo' is not a QEMU transport (semihosting, usart)"
        );
    }

    /// A run killed by a signal leaves its FIFOs' directory; the next run removes it, and
    /// nothing else.
    #[test]
    fn fifo_directories_of_gone_processes_are_removed() {
        if !Path::new("/proc/self").exists() {
            return;
        }
        let tmp = std::env::temp_dir().join(format!("aloft-stale-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp).unwrap();
        // No process has a PID above the kernel's maximum (4,194,304).
        let gone = tmp.join("aloft-qemu-4999999-0");
        let foreign = tmp.join("aloft-qemu-4999998-0");
        let living = tmp.join("aloft-qemu-1-0");
        for d in [&gone, &foreign, &living] {
            std::fs::create_dir(d).unwrap();
            for f in ["to-board", "from-board"] {
                nix::unistd::mkfifo(&d.join(f), nix::sys::stat::Mode::S_IRUSR).unwrap();
            }
        }
        std::fs::write(foreign.join("notes.txt"), b"not a link's").unwrap();
        remove_stale_fifo_dirs(&tmp);
        assert!(!gone.exists());
        assert!(foreign.exists() && living.exists());
        std::fs::remove_dir_all(&tmp).unwrap();
    }
    use aloft_shared::protocol::{Command as Cmd, CommandFrame, Outcome, RejectReason};

    /// A board on a lossy line: answers every sensor frame with its `time_us`, but drops the
    /// answers to some and answers others late.
    fn lossy_board(drop_every: u64, late_every: u64) -> ByteStream {
        use aloft_shared::protocol::{ActuatorFrame, FlightMode, Status, StreamDecoder};
        use std::os::unix::net::UnixStream;
        let (host, mut board) = UnixStream::pair().unwrap();
        let mut board_tx = board.try_clone().unwrap();
        std::thread::spawn(move || {
            let mut decoder = StreamDecoder::new();
            let mut seen = 0u64;
            let mut byte = [0u8; 1];
            while board.read_exact(&mut byte).is_ok() {
                let Some(Ok(HostMessage::Sensor(s))) = decoder.push::<HostMessage>(byte[0]) else {
                    continue;
                };
                seen += 1;
                if seen.is_multiple_of(drop_every) {
                    continue;
                }
                if seen.is_multiple_of(late_every) {
                    std::thread::sleep(Duration::from_millis(80));
                }
                let reply = FirmwareMessage::Actuator(ActuatorFrame {
                    time_us: s.time_us,
                    motor: [0.5; 4],
                    mode: FlightMode::Hold,
                    altitude_msl_m: 0.0,
                    climb_rate_m_s: 0.0,
                    ceiling_msl_m: 0.0,
                    ceiling_sigma_m: 0,
                    status: Status::default(),
                    board_time_us: 0,
                });
                let mut buf = [0u8; MAX_FRAME_LEN];
                let n = encode(&reply, &mut buf).unwrap();
                if board_tx.write_all(&buf[..n]).is_err() {
                    return;
                }
            }
        });
        let mut stream = ByteStream::new(
            Box::new(host.try_clone().unwrap()),
            Box::new(host),
            Duration::from_secs(5),
        );
        stream.resend = Some(Resend {
            after: Duration::from_millis(30),
            attempts: 5,
        });
        stream
    }

    /// A board flashed with protocol version 1 answers everything with a version-1 frame:
    /// the link says so, instead of only "no answer".
    #[test]
    fn a_board_of_another_protocol_version_is_named_as_such() {
        use std::os::unix::net::UnixStream;
        // Reply { seq: 300, outcome: Rejected(CannotLift) } in protocol version 1.
        const V1_REPLY: &[u8] = &[11, 1, 1, 172, 2, 1, 4, 61, 220, 177, 93, 0];
        let (host, mut board) = UnixStream::pair().unwrap();
        let mut board_tx = board.try_clone().unwrap();
        std::thread::spawn(move || {
            let mut byte = [0u8; 1];
            while board.read_exact(&mut byte).is_ok() {
                if byte[0] == 0 && board_tx.write_all(V1_REPLY).is_err() {
                    return;
                }
            }
        });
        let mut stream = ByteStream::new(
            Box::new(host.try_clone().unwrap()),
            Box::new(host),
            Duration::from_secs(30),
        );
        // At the first such frame, not after the timeout (which would be `Timeout`): a valid
        // frame of another version is no accident.
        assert_eq!(
            stream.exchange(&sensor(1_000)),
            Err(StreamError::Version(1))
        );
        assert_eq!(stream.stats.frames_rejected, 1);
        let hint = StreamError::version_message(1);
        assert!(
            hint.contains("speaks version 1")
                && hint.contains(&format!(
                    "sim-host version {}",
                    aloft_shared::protocol::PROTOCOL_VERSION
                )),
            "{hint}"
        );
    }

    fn sensor(time_us: u64) -> HostMessage {
        HostMessage::Sensor(aloft_shared::protocol::SensorFrame {
            time_us,
            baro_pressure_pa: 101_325.0,
            baro_temperature_k: 288.15,
            accel_m_s2: [0.0, 0.0, 9.8],
            gyro_rad_s: [0.0; 3],
            battery_v: 11.1,
        })
    }

    #[test]
    fn a_lossy_serial_line_resends_counts_and_never_takes_a_stale_answer() {
        let mut stream = lossy_board(7, 11);
        for k in 1..=200u64 {
            match stream.exchange(&sensor(k * 1_000)).unwrap() {
                FirmwareMessage::Actuator(a) => assert_eq!(a.time_us, k * 1_000),
                other => panic!("{other:?}"),
            }
        }
        let s = stream.stats;
        // Every dropped or late answer cost one resend; the late ones arrive and are discarded.
        assert!(s.frames_lost >= 200 / 7, "{s:?}");
        assert!(s.frames_late >= 1, "{s:?}");
        assert_eq!(s.frames_sent, 200 + s.frames_lost, "{s:?}");
        assert_eq!(s.frames_received, 200 + s.frames_late, "{s:?}");
    }

    #[test]
    fn a_line_that_loses_everything_fails_after_five_sends() {
        let mut stream = lossy_board(1, u64::MAX);
        assert_eq!(
            stream.exchange(&sensor(1)).unwrap_err(),
            StreamError::Timeout
        );
        assert_eq!(stream.stats.frames_lost, 5);
        assert_eq!(stream.stats.frames_sent, 5);
    }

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
    fn a_firmware_that_is_not_an_elf_or_exits_at_once_is_a_clear_error() {
        // A file that is not an ELF is refused before QEMU starts.
        let bogus = std::env::temp_dir().join(format!("aloft-not-an-elf-{}", std::process::id()));
        std::fs::write(&bogus, b"not an ELF at all").unwrap();
        let e = Qemu::spawn(&bogus).err().unwrap().to_string();
        assert!(e.contains("--firmware") && e.contains("not an ELF"), "{e}");
        // An ELF for another machine is refused too.
        std::fs::write(&bogus, b"\x7fELF and nothing after").unwrap();
        let e = Qemu::spawn(&bogus).err().unwrap().to_string();
        assert!(e.contains("not a 32-bit little-endian ARM"), "{e}");
        // An ARM ELF that is not the board binary: QEMU runs it, it never says Ready.
        let mut head = *b"\x7fELF\x01\x01\x01\0\0\0\0\0\0\0\0\0\x02\0\x28\0 and nothing after";
        head[19] = 0;
        std::fs::write(&bogus, head).unwrap();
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
        assert!(
            e.contains("cargo build --profile firmware -p aloft-firmware"),
            "{e}"
        );
    }
}
