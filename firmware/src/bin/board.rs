//! The board binary (STM32F405, Cortex-M4F): USART1 to the host, SysTick as the board's own
//! clock, and, on a real flight controller, the clock tree and the watchdog. Two builds of one
//! firmware (`aloft_firmware::board`):
//!
//! - `--features board`: QEMU 7.2's `netduinoplus2`. Its RCC, flash interface, PWR and GPIO are
//!   stubs that read 0, so the clock bring-up is skipped (it would wait for ready bits for
//!   ever); the core runs on the reset clock (QEMU's SysTick counts 168 MHz whatever RCC says);
//!   the watchdog is a stub there too and is left off.
//! - `--features board,f405`: a real STM32F405 flight controller (`board::MATEK_F405`): the
//!   8 MHz crystal and the PLL to 168 MHz (APB2 84 MHz), USART1 on PA9/PA10 at 921,600 baud,
//!   and the independent watchdog, fed by the loop, so that a hung loop resets the board
//!   instead of holding the motors' last command.
//!
//! One loop with two triggers (`aloft_firmware::link`): in lockstep (out of reset) each
//! completed frame is answered at once; once the host has sent `Clock { loop_hz }`, SysTick
//! ticks at that rate and each tick runs `Link::tick`, which steps the controller on the newest
//! sensor frame or, in a link silence, without one. The core sleeps (WFI) until a byte or a
//! tick. Under QEMU, when `sim-host` names two FIFOs on the semihosting command line, the
//! lockstep's frames go through them instead, a whole frame a trap (`mod fifo`); the board's
//! own clock always runs on the USART. The `Ready` frame tells the host why the board reset. The registers are reached
//! through the `stm32f4` PAC and `cortex-m`; this file is the only `unsafe` in aloft.
#![no_std]
#![no_main]

use aloft_firmware::board;
use aloft_firmware::link::Link;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{encode_firmware_message, FirmwareMessage, MAX_FRAME_LEN};
use cortex_m_rt::entry;
use stm32f4::stm32f405 as pac;

/// The core clock SysTick counts, Hz: the PLL's on the real board; QEMU's model always counts
/// 168 MHz.
const CORE_HZ: u32 = 168_000_000;

mod usart1 {
    //! USART1 (RM0090 section 30.6), sleeping between received bytes: the receive interrupt is
    //! enabled in the USART and the NVIC but masked by PRIMASK, so it is never taken and only
    //! wakes the core from WFI (a pending interrupt ends WFI whatever PRIMASK says, in ARMv7-M
    //! and in QEMU). Under QEMU a sleeping vCPU stops polling the status register, which took
    //! the emulator's global lock on every read and a host core with it.

    use super::pac;
    use cortex_m::peripheral::NVIC;

    /// The UART, clocked and enabled.
    pub struct Usart1 {
        regs: pac::USART1,
    }

    impl Usart1 {
        /// Clocks USART1 and starts it with a baud-rate register value.
        pub fn new(regs: pac::USART1, rcc: &pac::RCC, brr: u16) -> Self {
            rcc.apb2enr().modify(|_, w| w.usart1en().set_bit());
            // SAFETY: BRR takes any 16-bit divider (`board::usart_brr`).
            regs.brr().write(|w| unsafe { w.bits(brr) });
            cortex_m::interrupt::disable();
            regs.cr1().write(|w| {
                w.ue()
                    .set_bit()
                    .te()
                    .set_bit()
                    .re()
                    .set_bit()
                    .rxneie()
                    .set_bit()
            });
            // SAFETY: the interrupt is unmasked in the NVIC only: PRIMASK, set above, keeps it
            // from being taken (no handler runs; it only wakes WFI).
            unsafe { NVIC::unmask(pac::Interrupt::USART1) };
            Self { regs }
        }

        /// Clears the receive interrupt's pending bit; called before the status is read, so a
        /// byte that arrives after the read sets it again and the next WFI returns at once.
        pub fn clear_pending(&self) {
            NVIC::unpend(pac::Interrupt::USART1);
        }

        /// The received byte, if one is waiting.
        pub fn try_read_byte(&self) -> Option<u8> {
            if self.regs.sr().read().rxne().bit_is_set() {
                Some((self.regs.dr().read().dr().bits() & 0xFF) as u8)
            } else {
                None
            }
        }

        /// Sends bytes, waiting for the transmit register each time.
        pub fn write_all(&self, bytes: &[u8]) {
            for b in bytes {
                while self.regs.sr().read().txe().bit_is_clear() {}
                // SAFETY: DR takes any 9-bit value.
                self.regs
                    .dr()
                    .write(|w| unsafe { w.dr().bits(u16::from(*b)) });
            }
        }
    }
}

mod clock {
    //! SysTick as the board's clock: its reload gives the loop's ticks, its COUNTFLAG (cleared
    //! by reading) is polled, and its exception, enabled but masked by PRIMASK like USART1's,
    //! only wakes the core from WFI. Time is the ticks counted times the period plus what the
    //! counter has run of the current one.

    use cortex_m::peripheral::syst::SystClkSource;
    use cortex_m::peripheral::{SCB, SYST};

    use super::CORE_HZ;

    /// The clock and its rate (0: stopped, lockstep).
    pub struct Clock {
        syst: SYST,
        hz: u16,
        reload: u32,
        /// The time when the rate was last set, us, and the ticks since.
        base_us: u64,
        ticks: u64,
    }

    impl Clock {
        pub fn new(syst: SYST) -> Self {
            Self {
                syst,
                hz: 0,
                reload: 0,
                base_us: 0,
                ticks: 0,
            }
        }

        /// Runs the clock at `hz` (0 stops it); the count of time goes on.
        pub fn set_rate(&mut self, hz: u16) {
            if hz == self.hz {
                return;
            }
            // Time goes on from where it is (it stands still while the clock is stopped):
            // counted at the old period until now, at the new one from here. (Counting the old
            // ticks at a stopped clock's period had multiplied the time by a thousand.)
            self.base_us = self.now_us();
            self.ticks = 0;
            self.syst.disable_interrupt();
            self.syst.disable_counter();
            self.hz = hz;
            if hz == 0 {
                return;
            }
            self.reload = aloft_firmware::board::systick_reload(CORE_HZ, hz);
            // Ticks fall on multiples of the period (less than one ahead of the time), so that
            // `board_time_us` modulo the period is a step's lateness.
            let period = self.period_us();
            self.base_us = self.base_us.div_ceil(period) * period;
            self.syst.set_clock_source(SystClkSource::Core);
            self.syst.set_reload(self.reload);
            self.syst.clear_current();
            self.syst.enable_interrupt();
            self.syst.enable_counter();
        }

        /// The rate, Hz (0: stopped).
        pub fn rate(&self) -> u16 {
            self.hz
        }

        fn period_us(&self) -> u64 {
            1_000_000 / u64::from(self.hz.max(1))
        }

        /// Whether a tick has come since the last call (at least one: ticks missed while a step
        /// ran late are lost, and the clock runs late by them).
        pub fn ticked(&mut self) -> bool {
            if self.hz != 0 && self.syst.has_wrapped() {
                self.ticks += 1;
                true
            } else {
                false
            }
        }

        /// The board's time, us since the clock first ran.
        pub fn now_us(&self) -> u64 {
            if self.hz == 0 {
                return self.base_us;
            }
            let into = u64::from(self.reload.saturating_sub(SYST::get_current()));
            self.base_us + self.ticks * self.period_us() + into * 1_000_000 / u64::from(CORE_HZ)
        }

        /// Clears a pending tick before the flags are read, as for the USART.
        pub fn clear_pending(&self) {
            SCB::clear_pendst();
        }
    }
}

/// Under QEMU the lockstep's frames ride two host FIFOs through semihosting, a whole frame a
/// trap, when `sim-host` names their directory (`-semihosting-config arg=aloft-fifo:DIR`):
/// QEMU's USART model moves one byte a pass of its main loop, which bounds a round trip at
/// about 1 ms. The USART stays the link for the board's own clock (a semihosting read blocks,
/// and a ticking loop must not) and for every board launched without that argument.
#[cfg(not(feature = "f405"))]
mod fifo {
    use cortex_m_semihosting::{nr, syscall, syscall1};

    /// The argument that names the FIFOs' directory.
    const MARK: &[u8] = b"aloft-fifo:";

    /// The two host files, open.
    pub struct Fifo {
        rx: usize,
        tx: usize,
    }

    /// Opens `DIR/name` in `mode`; `path` holds `DIR/`, `len` bytes of it.
    fn open(path: &mut [u8; 128], len: usize, name: &[u8], mode: usize) -> Option<usize> {
        let end = len + name.len();
        path.get_mut(len..end)?.copy_from_slice(name);
        *path.get_mut(end)? = 0;
        // SAFETY: SYS_OPEN reads `end` bytes of the NUL-terminated name at the pointer.
        let fd = unsafe { syscall(nr::OPEN, &[path.as_ptr() as usize, mode, end]) };
        (fd as isize >= 0).then_some(fd)
    }

    impl Fifo {
        /// The FIFOs the command line names, opened (the board's output first, as `sim-host`
        /// waits for them), or `None`: no such argument, or a name too long.
        pub fn open() -> Option<Self> {
            let mut line = [0u8; 128];
            let mut block = [line.as_mut_ptr() as usize, line.len() - 1];
            // SAFETY: SYS_GET_CMDLINE writes at most the block's length into `line` and the
            // length it wrote into the block.
            if unsafe { syscall1(nr::GET_CMDLINE, block.as_mut_ptr() as usize) } != 0 {
                return None;
            }
            let line = line.get(..block[1].min(127))?;
            let at = line.windows(MARK.len()).position(|w| w == MARK)? + MARK.len();
            let dir = line.get(at..)?;
            let dir = dir.get(..dir.iter().position(|&b| b == 0).unwrap_or(dir.len()))?;
            let mut path = [0u8; 128];
            path.get_mut(..dir.len())?.copy_from_slice(dir);
            *path.get_mut(dir.len())? = b'/';
            let len = dir.len() + 1;
            let tx = open(&mut path, len, b"from-board", nr::open::W_TRUNC_BINARY)?;
            let rx = open(&mut path, len, b"to-board", nr::open::R_BINARY)?;
            Some(Self { rx, tx })
        }

        /// Waits for bytes from the host and returns how many came (at least one); ends the
        /// emulation when the host has closed its end.
        pub fn read(&self, buf: &mut [u8]) -> usize {
            // SAFETY: SYS_READ writes at most `buf.len()` bytes into `buf`; it returns how many
            // it did not.
            let left =
                unsafe { syscall(nr::READ, &[self.rx, buf.as_mut_ptr() as usize, buf.len()]) };
            let n = buf.len().saturating_sub(left);
            if n == 0 {
                cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_SUCCESS);
            }
            n
        }

        /// Sends bytes to the host.
        pub fn write_all(&self, mut bytes: &[u8]) {
            while !bytes.is_empty() {
                // SAFETY: SYS_WRITE reads `bytes.len()` bytes at the pointer; it returns how
                // many it did not write.
                let left =
                    unsafe { syscall(nr::WRITE, &[self.tx, bytes.as_ptr() as usize, bytes.len()]) };
                let done = bytes.len().saturating_sub(left);
                if done == 0 {
                    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_SUCCESS);
                }
                bytes = bytes.get(done..).unwrap_or(&[]);
            }
        }
    }
}

mod logger {
    //! The `defmt` logger: frames encoded by `defmt::Encoder` and written, under QEMU, to the
    //! semihosting console (`sim-host` points it at a chardev of its own, never the UART's
    //! stdio); on the real board to RTT's up channel 0, which a debug probe reads (`rtt`). The firmware runs with
    //! interrupts masked and no handlers, so a log call can never interrupt another: the
    //! encoder needs no lock beyond a flag that makes a nested call (there are none) a no-op
    //! rather than a corrupt frame.

    use core::cell::UnsafeCell;
    use core::sync::atomic::{AtomicBool, Ordering};

    #[defmt::global_logger]
    struct Logger;

    struct State {
        taken: AtomicBool,
        nested: AtomicBool,
        encoder: UnsafeCell<defmt::Encoder>,
    }

    // SAFETY: one core, no interrupt handlers: the state is only ever touched by the main loop,
    // between `acquire` and `release` (guarded by `taken`).
    unsafe impl Sync for State {}

    static STATE: State = State {
        taken: AtomicBool::new(false),
        nested: AtomicBool::new(false),
        encoder: UnsafeCell::new(defmt::Encoder::new()),
    };

    fn emit(bytes: &[u8]) {
        // One byte a trap with SYS_WRITEC, the semihosting console's own call: QEMU sends it to
        // the console's chardev (`-semihosting-config chardev=`), where a `write` to the `:tt`
        // file went to QEMU's own stdout, the UART's stream. Log lines are rare and short.
        #[cfg(not(feature = "f405"))]
        for b in bytes {
            // SAFETY: SYS_WRITEC reads the one byte its argument points at.
            unsafe {
                cortex_m_semihosting::syscall1(
                    cortex_m_semihosting::nr::WRITEC,
                    b as *const u8 as usize,
                );
            }
        }
        #[cfg(feature = "f405")]
        super::rtt::write(bytes);
    }

    // SAFETY: `acquire` and `release` pair up (defmt's contract); `taken` keeps the encoder
    // exclusive.
    unsafe impl defmt::Logger for Logger {
        fn acquire() {
            if STATE.taken.swap(true, Ordering::Acquire) {
                STATE.nested.store(true, Ordering::Relaxed);
                return;
            }
            // SAFETY: exclusive, as above.
            unsafe { (*STATE.encoder.get()).start_frame(emit) }
        }

        unsafe fn flush() {}

        unsafe fn release() {
            if STATE.nested.swap(false, Ordering::Relaxed) {
                return;
            }
            // SAFETY: exclusive until `taken` is cleared below.
            unsafe { (*STATE.encoder.get()).end_frame(emit) };
            STATE.taken.store(false, Ordering::Release);
        }

        unsafe fn write(bytes: &[u8]) {
            if STATE.nested.load(Ordering::Relaxed) {
                return;
            }
            // SAFETY: exclusive, as above.
            unsafe { (*STATE.encoder.get()).write(bytes, emit) }
        }
    }
}

#[cfg(feature = "f405")]
mod rtt {
    //! SEGGER's RTT on the real board, written here rather than taken from `defmt-rtt` (whose
    //! re-entrancy checks panic: this firmware has no panic path): a control block in RAM that
    //! a debug probe finds by its id (`probe-rs run`, `probe-rs attach` decode the `defmt`
    //! frames with the ELF), one up channel named `defmt`, 1 KiB, in the mode that drops a write
    //! the buffer has no room for (the loop never waits for a probe, or for the lack of one).

    use core::sync::atomic::{compiler_fence, Ordering};

    const SIZE: usize = 1024;

    #[repr(C)]
    struct Up {
        name: *const u8,
        buffer: *mut u8,
        size: u32,
        write: u32,
        read: u32,
        flags: u32,
    }

    #[repr(C)]
    struct ControlBlock {
        id: [u8; 16],
        max_up: u32,
        max_down: u32,
        up: Up,
    }

    static mut BUFFER: [u8; SIZE] = [0; SIZE];

    /// The control block, at the symbol a probe looks for.
    #[no_mangle]
    static mut _SEGGER_RTT: ControlBlock = ControlBlock {
        id: *b"SEGGER RTT\0\0\0\0\0\0",
        max_up: 1,
        max_down: 0,
        up: Up {
            name: c"defmt".as_ptr().cast(),
            buffer: core::ptr::addr_of_mut!(BUFFER) as *mut u8,
            size: SIZE as u32,
            write: 0,
            read: 0,
            // SEGGER_RTT_MODE_NO_BLOCK_SKIP.
            flags: 0,
        },
    };

    /// Appends bytes to the up channel, or drops them all when it has no room.
    pub fn write(bytes: &[u8]) {
        let cb = core::ptr::addr_of_mut!(_SEGGER_RTT);
        // SAFETY: one core, no interrupt handlers: only the logger writes here (inside its
        // `acquire`..`release`); the probe only reads the buffer and writes `read`, which is
        // read volatile.
        unsafe {
            let write = (*cb).up.write as usize % SIZE;
            let read = core::ptr::read_volatile(core::ptr::addr_of!((*cb).up.read)) as usize % SIZE;
            let free = if read > write {
                read - write - 1
            } else {
                SIZE - 1 - write + read
            };
            if bytes.len() > free {
                return;
            }
            let base = core::ptr::addr_of_mut!(BUFFER) as *mut u8;
            let mut at = write;
            for b in bytes {
                base.add(at).write_volatile(*b);
                at = (at + 1) % SIZE;
            }
            compiler_fence(Ordering::SeqCst);
            core::ptr::write_volatile(core::ptr::addr_of_mut!((*cb).up.write), at as u32);
        }
    }
}

#[cfg(feature = "f405")]
mod f405 {
    //! The real board's bring-up (RM0090 sections 5, 6, 7, 8 and 21) with the register values
    //! of `aloft_firmware::board`. Every wait for a ready bit is bounded: a crystal that does not
    //! start leaves the board on the 16 MHz HSI (the UART's divider then follows it), rather
    //! than hung before it can say anything.

    use aloft_firmware::board::{self, BoardConfig};

    use super::pac;

    /// Polls of a ready bit before giving up (about 10 ms at 16 MHz; HSE starts in 2 ms).
    const READY_POLLS: u32 = 40_000;

    fn wait(mut ready: impl FnMut() -> bool) -> bool {
        (0..READY_POLLS).any(|_| ready())
    }

    /// Brings the clocks up; returns APB2's clock, Hz.
    pub fn clocks(rcc: &pac::RCC, flash: &pac::FLASH, pwr: &pac::PWR, c: &BoardConfig) -> u32 {
        let Ok(plan) = board::clock_plan(c) else {
            return board::HSI_HZ;
        };
        rcc.cr().modify(|_, w| w.hseon().set_bit());
        if !wait(|| rcc.cr().read().hserdy().bit_is_set()) {
            rcc.cr().modify(|_, w| w.hseon().clear_bit());
            return board::HSI_HZ;
        }
        // Voltage scale 1, needed above 144 MHz.
        rcc.apb1enr().modify(|_, w| w.pwren().set_bit());
        pwr.cr().modify(|_, w| w.vos().set_bit());
        // SAFETY: the values are RM0090's fields (`board::clock_plan`, host-tested); the wait
        // states go in before the clock rises.
        flash.acr().write(|w| unsafe { w.bits(plan.flash_acr) });
        rcc.cfgr().write(|w| unsafe { w.bits(plan.cfgr & !0b11) });
        rcc.pllcfgr().write(|w| unsafe { w.bits(plan.pllcfgr) });
        rcc.cr().modify(|_, w| w.pllon().set_bit());
        if !wait(|| rcc.cr().read().pllrdy().bit_is_set()) {
            return board::HSI_HZ;
        }
        rcc.cfgr().write(|w| unsafe { w.bits(plan.cfgr) });
        if !wait(|| rcc.cfgr().read().bits() & 0b1100 == 0b1000) {
            return board::HSI_HZ;
        }
        plan.pclk2_hz
    }

    /// USART1's pins: PA9 TX and PA10 RX in alternate function 7.
    pub fn pins(rcc: &pac::RCC, gpio: &pac::GPIOA, c: &BoardConfig) {
        let Ok(p) = board::pin_plan(c) else {
            return;
        };
        rcc.ahb1enr().modify(|_, w| w.gpioaen().set_bit());
        // SAFETY: each write changes only the two pins' fields (`board::pin_plan`).
        gpio.afrh()
            .modify(|r, w| unsafe { w.bits((r.bits() & !p.afrh.0) | p.afrh.1) });
        gpio.ospeedr()
            .modify(|r, w| unsafe { w.bits((r.bits() & !p.ospeedr.0) | p.ospeedr.1) });
        gpio.pupdr()
            .modify(|r, w| unsafe { w.bits((r.bits() & !p.pupdr.0) | p.pupdr.1) });
        gpio.moder()
            .modify(|r, w| unsafe { w.bits((r.bits() & !p.moder.0) | p.moder.1) });
    }

    /// The independent watchdog, started: once running it cannot be stopped (RM0090 21.3.2).
    pub fn watchdog(iwdg: &pac::IWDG, c: &BoardConfig) {
        let (pr, rlr) = board::watchdog_plan(c.watchdog_ms);
        // SAFETY: the key values of RM0090 21.4.1; PR and RLR in their ranges.
        iwdg.kr().write(|w| unsafe { w.bits(0x5555) });
        iwdg.pr().write(|w| unsafe { w.bits(pr) });
        iwdg.rlr().write(|w| unsafe { w.bits(rlr) });
        iwdg.kr().write(|w| unsafe { w.bits(0xAAAA) });
        iwdg.kr().write(|w| unsafe { w.bits(0xCCCC) });
    }

    /// Feeds the watchdog.
    pub fn feed(iwdg: &pac::IWDG) {
        // SAFETY: the reload key.
        iwdg.kr().write(|w| unsafe { w.bits(0xAAAA) });
    }
}

/// Which build this is, for the start-up line.
#[cfg(not(feature = "f405"))]
const BUILD: &str = "qemu netduinoplus2";
#[cfg(feature = "f405")]
const BUILD: &str = board::MATEK_F405.name;

/// The clock's rate while the loop is in lockstep: none under QEMU (the core sleeps until a
/// byte); on the real board 1 kHz, so that the loop wakes to feed the watchdog.
#[cfg(not(feature = "f405"))]
const IDLE_TICK_HZ: u16 = 0;
#[cfg(feature = "f405")]
const IDLE_TICK_HZ: u16 = 1_000;

#[entry]
fn main() -> ! {
    let (Some(core), Some(dp)) = (cortex_m::Peripherals::take(), pac::Peripherals::take()) else {
        loop {
            cortex_m::asm::wfi();
        }
    };
    #[cfg_attr(not(feature = "f405"), allow(unused_variables))]
    let pac::Peripherals {
        RCC: rcc,
        USART1: usart1_regs,
        FLASH: flash,
        PWR: pwr,
        GPIOA: gpioa,
        IWDG: iwdg,
        ..
    } = dp;
    // Why the board reset, then the flags cleared for the next time.
    let reset_cause = board::reset_cause(rcc.csr().read().bits());
    rcc.csr().modify(|_, w| w.rmvf().set_bit());
    #[cfg(feature = "f405")]
    let uart_clock = {
        let pclk2 = f405::clocks(&rcc, &flash, &pwr, &board::MATEK_F405);
        f405::pins(&rcc, &gpioa, &board::MATEK_F405);
        f405::watchdog(&iwdg, &board::MATEK_F405);
        pclk2
    };
    // QEMU ignores the divider; the reset clock is the HSI's.
    #[cfg(not(feature = "f405"))]
    let uart_clock = board::HSI_HZ;
    let brr = board::usart_brr(uart_clock, board::MATEK_F405.baud)
        .ok()
        .and_then(|b| u16::try_from(b).ok())
        .unwrap_or(0x5B);
    let uart = usart1::Usart1::new(usart1_regs, &rcc, brr);
    let mut clock = clock::Clock::new(core.SYST);
    clock.set_rate(IDLE_TICK_HZ);
    defmt::info!(
        "aloft board up ({}): reset cause {}, USART1 BRR {=u16:#x}",
        BUILD,
        reset_cause,
        brr
    );
    #[cfg(not(feature = "f405"))]
    let fifo = fifo::Fifo::open();
    let mut fc = FlightController::default();
    let mut link = Link::new();
    let mut hello = [0u8; MAX_FRAME_LEN];
    if let Some(bytes) =
        encode_firmware_message(&FirmwareMessage::Ready { reset_cause }, &mut hello)
            .ok()
            .and_then(|n| hello.get(..n))
    {
        #[cfg(not(feature = "f405"))]
        match &fifo {
            Some(f) => f.write_all(bytes),
            None => uart.write_all(bytes),
        }
        #[cfg(feature = "f405")]
        uart.write_all(bytes);
    }
    loop {
        #[cfg(feature = "f405")]
        f405::feed(&iwdg);
        // In lockstep with the FIFOs: wait for the host's bytes there, answer each frame on
        // the FIFO it came by (a `Clock` command's reply too; after it the USART carries the
        // board's own clock).
        #[cfg(not(feature = "f405"))]
        if let (Some(f), 0) = (&fifo, fc.loop_hz()) {
            let mut bytes = [0u8; MAX_FRAME_LEN];
            let n = f.read(&mut bytes);
            for &byte in bytes.get(..n).unwrap_or(&[]) {
                let lockstep = fc.loop_hz() == 0;
                if let Some(answer) = link.push(&mut fc, byte) {
                    if lockstep {
                        f.write_all(answer);
                    } else {
                        uart.write_all(answer);
                    }
                }
            }
            if fc.loop_hz() != clock.rate() {
                clock.set_rate(fc.loop_hz());
            }
            continue;
        }
        uart.clear_pending();
        clock.clear_pending();
        if let Some(byte) = uart.try_read_byte() {
            if let Some(answer) = link.push(&mut fc, byte) {
                uart.write_all(answer);
            }
            let want = if fc.loop_hz() != 0 {
                fc.loop_hz()
            } else {
                IDLE_TICK_HZ
            };
            if want != clock.rate() {
                clock.set_rate(want);
            }
        } else if clock.ticked() {
            let now = clock.now_us();
            if let Some(answer) = link.tick(&mut fc, now) {
                uart.write_all(answer);
            }
        } else {
            // A byte or a tick after the reads above left its interrupt pending: WFI returns
            // at once, nothing is slept through.
            cortex_m::asm::wfi();
        }
    }
}

/// `defmt`'s own panic hook (for its `panic!` and `unwrap!`, which nothing here uses): it would
/// otherwise link `core::panicking`. Ends as a panic does.
#[defmt::panic_handler]
fn defmt_panic() -> ! {
    #[cfg(not(feature = "f405"))]
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

/// A panic ends the emulation with a failure status (and on a real board, stops here until
/// the watchdog resets it). The release binary is checked to contain no panic path at all (see
/// `.ci/run`).
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    #[cfg(not(feature = "f405"))]
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
