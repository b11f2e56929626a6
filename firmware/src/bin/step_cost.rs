//! Measures the control step's cost on the target: run under QEMU `netduinoplus2` with
//! `-icount shift=0` (one instruction per virtual nanosecond), SysTick counting the 168 MHz core
//! clock, so ticks become instructions. It feeds the controller a scripted flight's sensor
//! frames (on the ground, armed, taking off with the full estimator, controller, hover-thrust
//! estimator and ceiling refinement running), through the same frame decoder and encoder as the
//! board binary, prints the figures over semihosting and exits. Then it measures the maths
//! functions the control path calls (ours, `libm`'s and `micromath`'s: instructions a call and
//! the worst error over the control path's range), and checks that the FPU's square root gives
//! `libm::sqrtf`'s bits (exit 1 if not).
//!
//! `cargo build --profile firmware -p aloft-firmware --features board --target thumbv7em-none-eabihf`, then
//! `qemu-system-arm -M netduinoplus2 -nographic -icount shift=0 -semihosting-config
//! enable=on,target=native -kernel target/thumbv7em-none-eabihf/firmware/aloft-step-cost`.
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
    let calib = calib_ticks as f32 / 30_000.0;
    if !maths(&now, calib) {
        halt(debug::EXIT_FAILURE);
    }
    halt(debug::EXIT_SUCCESS);
}

/// Inputs a maths function is timed over.
const N: u32 = 1_000;

/// Ticks a call of `f` on `N` inputs `x(k)` costs, less the loop's and the input's own.
fn per_call<T, R>(now: &dyn Fn() -> u32, x: &dyn Fn(u32) -> T, f: &dyn Fn(T) -> R) -> f32 {
    let t = now();
    for k in 0..N {
        core::hint::black_box(x(k));
    }
    let empty = elapsed(t, now());
    let t = now();
    for k in 0..N {
        core::hint::black_box(f(core::hint::black_box(x(k))));
    }
    let full = elapsed(t, now());
    full.saturating_sub(empty) as f32 / N as f32
}

/// The maths table: instructions a call and worst error, over the control path's ranges.
/// Returns whether the FPU's square root agreed with `libm::sqrtf` bit for bit. (Not inlined:
/// `scripts/target-profile.py` stops counting where it begins.)
#[inline(never)]
fn maths(now: &dyn Fn() -> u32, ticks_per_instr: f32) -> bool {
    use micromath::F32Ext;
    let instr = |ticks: f32| ticks / ticks_per_instr;
    // Angles of the attitude loop: the whole turn.
    let angle = |k: u32| -core::f32::consts::PI + 2.0 * core::f32::consts::PI * k as f32 / N as f32;
    // Square roots: 1e-4 to 1e4 (rates, variances, thrusts), log-spaced.
    let square = |k: u32| libm::powf(10.0, -4.0 + 8.0 * k as f32 / N as f32);
    // The accelerometer's gravity on a circle (roll from 1 g).
    let gy = |k: u32| (9.8 * libm::sinf(angle(k)), 9.8 * libm::cosf(angle(k)));
    let worst = |f: &dyn Fn(u32) -> f64| (0..N).map(f).fold(0.0f64, f64::max);
    let sin_err = |s: &dyn Fn(f32) -> f32| {
        worst(&|k| (f64::from(s(angle(k))) - libm::sin(f64::from(angle(k)))).abs())
    };
    let sqrt_err = |s: &dyn Fn(f32) -> f32| {
        worst(&|k| {
            let x = f64::from(square(k));
            (f64::from(s(square(k))) - libm::sqrt(x)).abs() / libm::sqrt(x)
        })
    };
    let atan_err = |a: &dyn Fn(f32, f32) -> f32| {
        worst(&|k| {
            let (y, x) = gy(k);
            (f64::from(a(y, x)) - libm::atan2(f64::from(y), f64::from(x))).abs()
        })
    };
    hprintln!(
        "maths, instructions a call over {} inputs, and the worst error:",
        N
    );
    hprintln!(
        "  sin+cos  aloft::math::sin_cos {:6.1}  abs {:.1e} | libm sinf+cosf {:6.1}  abs {:.1e} | micromath sin_cos {:6.1}  abs {:.1e}",
        instr(per_call(now, &angle, &aloft_firmware::math::sin_cos)),
        sin_err(&|x| aloft_firmware::math::sin_cos(x).0),
        instr(per_call(now, &angle, &|x| (libm::sinf(x), libm::cosf(x)))),
        sin_err(&libm::sinf),
        instr(per_call(now, &angle, &|x: f32| x.sin_cos())),
        sin_err(&|x: f32| x.sin_cos().0),
    );
    hprintln!(
        "  sqrt     FPU vsqrt            {:6.1}  rel {:.1e} | libm sqrtf      {:6.1}  rel {:.1e} | micromath sqrt    {:6.1}  rel {:.1e}",
        instr(per_call(now, &square, &aloft_shared::real::Real::sqrt)),
        sqrt_err(&aloft_shared::real::Real::sqrt),
        instr(per_call(now, &square, &libm::sqrtf)),
        sqrt_err(&libm::sqrtf),
        instr(per_call(now, &square, &|x: f32| F32Ext::sqrt(x))),
        sqrt_err(&|x: f32| F32Ext::sqrt(x)),
    );
    hprintln!(
        "  atan2                                  | libm atan2f     {:6.1}  abs {:.1e} | micromath atan2   {:6.1}  abs {:.1e}",
        instr(per_call(now, &gy, &|(y, x)| libm::atan2f(y, x))),
        atan_err(&libm::atan2f),
        instr(per_call(now, &gy, &|(y, x): (f32, f32)| F32Ext::atan2(y, x))),
        atan_err(&|y: f32, x: f32| F32Ext::atan2(y, x)),
    );
    // The FPU's square root is IEEE 754's correctly rounded one, as `libm::sqrtf` is: the same
    // bits over every exponent (subnormals, 0, infinity and NaN's payload aside: NaN is NaN).
    let mut differ = 0u32;
    let mut bits = 0u32;
    while bits < 0x7F80_0000 {
        let x = f32::from_bits(bits);
        if aloft_shared::real::Real::sqrt(x).to_bits() != libm::sqrtf(x).to_bits() {
            differ += 1;
        }
        bits += 0x7F80_0000 / 200_000 + 1;
    }
    for x in [0.0f32, -0.0, f32::INFINITY, f32::MIN_POSITIVE, f32::MAX] {
        if aloft_shared::real::Real::sqrt(x).to_bits() != libm::sqrtf(x).to_bits() {
            differ += 1;
        }
    }
    hprintln!(
        "  FPU square root against libm::sqrtf: {} of 200,005 inputs differ",
        differ
    );
    differ == 0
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
