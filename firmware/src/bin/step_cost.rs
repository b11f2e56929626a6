//! Measures the control step's cost on the target: run under QEMU `netduinoplus2` with
//! `-icount shift=0` (one instruction per virtual nanosecond), SysTick counting the 168 MHz core
//! clock, so ticks become instructions. It feeds the controller a scripted flight's sensor
//! frames (on the ground, armed, taking off with the full estimator, controller, hover-thrust
//! estimator and ceiling refinement running), through the same frame decoder and encoder as the
//! board binary, prints the figures over semihosting and exits.
//!
//! `cargo build --release -p aloft-firmware --features board --target thumbv7em-none-eabihf`, then
//! `qemu-system-arm -M netduinoplus2 -nographic -icount shift=0 -semihosting-config
//! enable=on,target=native -kernel target/thumbv7em-none-eabihf/release/aloft-step-cost`.
#![no_std]
#![no_main]

use aloft_firmware::estimator::G0;
use aloft_firmware::link::Link;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{
    encode, Command, CommandFrame, HostMessage, SensorFrame, MAX_FRAME_LEN,
};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};

/// The controller's log lines are dropped here: this binary prints its figures over semihosting
/// as text, which `defmt` frames would corrupt.
#[defmt::global_logger]
struct Discard;

// SAFETY: nothing is shared: every call does nothing.
unsafe impl defmt::Logger for Discard {
    fn acquire() {}
    unsafe fn flush() {}
    unsafe fn release() {}
    unsafe fn write(_: &[u8]) {}
}

const RELOAD: u32 = 0x00FF_FFFF;
/// Stack region painted to find the deepest use, bytes below the stack pointer at entry.
const PAINT_BYTES: u32 = 32 * 1024;
const PAINT: u32 = 0xA5A5_5A5A;

/// Fills the free stack below the current frame with a pattern.
#[inline(never)]
fn paint_stack(sp: u32) {
    let mut a = sp - PAINT_BYTES;
    while a < sp - 256 {
        // SAFETY: the region lies in the STM32F405's SRAM below this frame's stack pointer, unused
        // until the calls below grow the stack into it; word-aligned.
        unsafe { core::ptr::write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
}

/// Bytes of stack below `sp` that the run has written (the deepest point it reached).
#[inline(never)]
fn stack_used(sp: u32) -> u32 {
    let mut a = sp - PAINT_BYTES;
    // SAFETY: as in `paint_stack`: reads of SRAM words below the stack pointer.
    while a < sp && unsafe { core::ptr::read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    sp - a
}

/// Ticks between two readings of the down-counting 24-bit SysTick.
fn elapsed(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & RELOAD
}

#[derive(Default)]
struct Stats {
    n: u32,
    sum: u64,
    min: u32,
    max: u32,
}

impl Stats {
    fn add(&mut self, ticks: u32) {
        if self.n == 0 || ticks < self.min {
            self.min = ticks;
        }
        self.max = self.max.max(ticks);
        self.sum += u64::from(ticks);
        self.n += 1;
    }
    fn mean(&self) -> u64 {
        self.sum / u64::from(self.n.max(1))
    }
}

fn sensor(k: u32) -> SensorFrame {
    // A gentle climb after take-off: the pressure falls about 12 Pa per metre.
    let t = k as f32 * 1e-3;
    let climb = if k > 1_500 { (t - 1.5) * 2.0 } else { 0.0 };
    let wobble = ((k % 7) as f32 - 3.0) * 0.2;
    SensorFrame {
        time_us: u64::from(k) * 1_000,
        baro_pressure_pa: 101_325.0 - 12.0 * climb + wobble,
        baro_temperature_k: 288.15,
        accel_m_s2: [0.01 * wobble, -0.01 * wobble, G0 + 0.05 * wobble],
        gyro_rad_s: [0.001 * wobble, 0.0, -0.001 * wobble],
        battery_v: 5.0, // the paper-lab airframe's nominal
    }
}

#[entry]
fn main() -> ! {
    let sp = cortex_m::register::msp::read();
    paint_stack(sp);
    let Some(mut p) = cortex_m::Peripherals::take() else {
        halt(debug::EXIT_FAILURE);
    };
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(RELOAD);
    p.SYST.clear_current();
    p.SYST.enable_counter();
    let now = || cortex_m::peripheral::SYST::get_current();

    // Calibration: 10,000 passes of a three-instruction loop (nop, subs, bne).
    let t0 = now();
    let mut i = 10_000u32;
    while i > 0 {
        cortex_m::asm::nop();
        i -= 1;
    }
    let calib_ticks = elapsed(t0, now());

    let mut fc = FlightController::default();
    // A twin that gets the same commands and frames through the wire path.
    let mut twin = FlightController::default();
    let mut link = Link::new();
    let (mut step, mut frame, mut flying) = (Stats::default(), Stats::default(), Stats::default());
    let mut buf = [0u8; MAX_FRAME_LEN];
    for k in 0..6_000u32 {
        if k == 1_000 || k == 1_500 {
            let command = if k == 1_000 {
                Command::Arm
            } else {
                Command::TakeOff {
                    altitude_agl_m: 10.0,
                }
            };
            fc.on_command(&CommandFrame { seq: 1, command });
            twin.on_command(&CommandFrame { seq: 1, command });
        }
        let s = sensor(k);
        let t = now();
        let _ = fc.on_sensor(&s);
        let ticks = elapsed(t, now());
        step.add(ticks);
        if k > 1_500 {
            flying.add(ticks);
        }
        // The same frame through the wire path (decode, step, encode) to the twin.
        if let Ok(n) = encode(&HostMessage::Sensor(s), &mut buf) {
            let bytes = buf.get(..n).unwrap_or(&[]);
            let t = now();
            for &b in bytes {
                let _ = link.push(&mut twin, b);
            }
            frame.add(elapsed(t, now()));
        }
    }
    hprintln!("calibration: 30000 instructions in {} ticks", calib_ticks);
    hprintln!(
        "stack: {} bytes used below main's frame (one controller's state is {} bytes; two controllers and a link live there)",
        stack_used(sp),
        core::mem::size_of::<FlightController>()
    );
    hprintln!(
        "control step, all {} steps: ticks min {} mean {} max {}",
        step.n,
        step.min,
        step.mean(),
        step.max
    );
    hprintln!(
        "control step, in flight ({} steps): ticks min {} mean {} max {}",
        flying.n,
        flying.min,
        flying.mean(),
        flying.max
    );
    hprintln!(
        "frame (decode, step, encode), {} frames: ticks min {} mean {} max {}",
        frame.n,
        frame.min,
        frame.mean(),
        frame.max
    );
    halt(debug::EXIT_SUCCESS);
}

/// Ends the emulation with a status; on a real board, waits in a breakpoint.
fn halt(status: debug::ExitStatus) -> ! {
    debug::exit(status);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    halt(debug::EXIT_FAILURE)
}
