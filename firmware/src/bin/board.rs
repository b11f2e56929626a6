//! Board binary for QEMU `netduinoplus2` (STM32F405, Cortex-M4F): USART1 to the host, and
//! SysTick as the board's own clock. One loop with two triggers (`aloft_firmware::link`): in
//! lockstep (out of reset) each completed frame is answered at once; once the host has sent
//! `Clock { loop_hz }`, SysTick ticks at that rate and each tick runs `Link::tick`, which steps
//! the controller on the newest sensor frame or, in a silence longer than `link_timeout_s`,
//! without one. The core sleeps (WFI) until a byte or a tick. The registers are the only
//! `unsafe` in aloft, all in `usart1` below.
#![no_std]
#![no_main]

use aloft_firmware::link::Link;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{encode, FirmwareMessage, MAX_FRAME_LEN};
use cortex_m_rt::entry;

mod usart1 {
    //! A driver for USART1 of the STM32F4 (reference manual RM0090, section 30.6) that sleeps
    //! between received bytes: the receive interrupt is enabled in the USART and the NVIC but
    //! masked by PRIMASK, so it is never taken and only wakes the core from WFI (a pending
    //! interrupt ends WFI whatever PRIMASK says, in ARMv7-M and in QEMU). Under QEMU a sleeping
    //! vCPU stops polling the status register, which took the emulator's global lock on every
    //! read and a host core with it.

    const RCC_APB2ENR: *mut u32 = 0x4002_3844 as *mut u32;
    const RCC_APB2ENR_USART1EN: u32 = 1 << 4;
    const BASE: usize = 0x4001_1000;
    const SR: *mut u32 = BASE as *mut u32;
    const DR: *mut u32 = (BASE + 0x04) as *mut u32;
    const BRR: *mut u32 = (BASE + 0x08) as *mut u32;
    const CR1: *mut u32 = (BASE + 0x0C) as *mut u32;
    const SR_RXNE: u32 = 1 << 5;
    const SR_TXE: u32 = 1 << 7;
    const CR1_UE: u32 = 1 << 13;
    const CR1_TE: u32 = 1 << 3;
    const CR1_RE: u32 = 1 << 2;
    const CR1_RXNEIE: u32 = 1 << 5;
    /// NVIC set-enable and clear-pending registers for interrupts 32 to 63; USART1 is 37.
    const NVIC_ISER1: *mut u32 = 0xE000_E104 as *mut u32;
    const NVIC_ICPR1: *mut u32 = 0xE000_E284 as *mut u32;
    const USART1_IRQ: u32 = 1 << (37 - 32);

    fn read(reg: *mut u32) -> u32 {
        // SAFETY: `reg` is one of the USART1/RCC/NVIC registers above, always mapped on the
        // STM32F405.
        unsafe { core::ptr::read_volatile(reg) }
    }

    fn write(reg: *mut u32, value: u32) {
        // SAFETY: as in `read`; these registers accept any 32-bit write.
        unsafe { core::ptr::write_volatile(reg, value) }
    }

    /// Clocks and enables USART1 at 921,600 baud (84 MHz APB2; QEMU ignores the rate).
    pub fn init() {
        write(RCC_APB2ENR, read(RCC_APB2ENR) | RCC_APB2ENR_USART1EN);
        // 84 MHz / (16 * 921600) = 5.697: mantissa 5, fraction 11/16.
        write(BRR, (5 << 4) | 11);
        cortex_m::interrupt::disable();
        write(CR1, CR1_UE | CR1_TE | CR1_RE | CR1_RXNEIE);
        write(NVIC_ISER1, USART1_IRQ);
    }

    /// Clears the receive interrupt's pending bit; called before the status is read, so a byte
    /// that arrives after the read sets it again and the next WFI returns at once.
    pub fn clear_pending() {
        write(NVIC_ICPR1, USART1_IRQ);
    }

    /// The received byte, if one is waiting.
    pub fn try_read_byte() -> Option<u8> {
        if read(SR) & SR_RXNE != 0 {
            Some((read(DR) & 0xFF) as u8)
        } else {
            None
        }
    }

    /// Sends bytes, waiting for the transmit register each time.
    pub fn write_all(bytes: &[u8]) {
        for b in bytes {
            while read(SR) & SR_TXE == 0 {}
            write(DR, u32::from(*b));
        }
    }
}

mod clock {
    //! SysTick as the board's clock: its reload gives the loop's ticks, its COUNTFLAG (cleared
    //! by reading) is polled, and its exception, enabled but masked by PRIMASK like USART1's,
    //! only wakes the core from WFI. Time is the ticks counted times the period plus what the
    //! counter has run of the current one. SysTick counts the core clock, 168 MHz (QEMU's
    //! model always does).

    use cortex_m::peripheral::syst::SystClkSource;
    use cortex_m::peripheral::{SCB, SYST};

    /// Core clock, Hz.
    const CORE_HZ: u32 = 168_000_000;

    /// The clock and its rate (0: stopped, lockstep).
    pub struct Clock {
        syst: SYST,
        hz: u16,
        reload: u32,
        ticks: u64,
    }

    impl Clock {
        pub fn new(syst: SYST) -> Self {
            Self {
                syst,
                hz: 0,
                reload: 0,
                ticks: 0,
            }
        }

        /// Runs the clock at `hz` (0 stops it); the count of time goes on.
        pub fn set_rate(&mut self, hz: u16) {
            if hz == self.hz {
                return;
            }
            let now = self.now_us();
            self.syst.disable_interrupt();
            self.syst.disable_counter();
            self.hz = hz;
            if hz == 0 {
                return;
            }
            self.reload = CORE_HZ / u32::from(hz) - 1;
            // The ticks counted so far at the new period, so time never goes back.
            self.ticks = now / self.period_us() + 1;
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
                return self.ticks * self.period_us();
            }
            let into = u64::from(self.reload.saturating_sub(SYST::get_current()));
            self.ticks * self.period_us() + into * 1_000_000 / u64::from(CORE_HZ)
        }

        /// Clears a pending tick before the flags are read, as for the USART.
        pub fn clear_pending(&self) {
            SCB::clear_pendst();
        }
    }
}

#[entry]
fn main() -> ! {
    usart1::init();
    let Some(core) = cortex_m::Peripherals::take() else {
        loop {
            cortex_m::asm::wfi();
        }
    };
    let mut clock = clock::Clock::new(core.SYST);
    let mut fc = FlightController::default();
    let mut link = Link::new();
    let mut hello = [0u8; MAX_FRAME_LEN];
    if let Some(bytes) = encode(&FirmwareMessage::Ready, &mut hello)
        .ok()
        .and_then(|n| hello.get(..n))
    {
        usart1::write_all(bytes);
    }
    loop {
        usart1::clear_pending();
        clock.clear_pending();
        if let Some(byte) = usart1::try_read_byte() {
            if let Some(answer) = link.push(&mut fc, byte) {
                usart1::write_all(answer);
            }
            if fc.loop_hz() != clock.rate() {
                clock.set_rate(fc.loop_hz());
            }
        } else if clock.ticked() {
            let now = clock.now_us();
            if let Some(answer) = link.tick(&mut fc, now) {
                usart1::write_all(answer);
            }
        } else {
            // A byte or a tick after the reads above left its interrupt pending: WFI returns
            // at once, nothing is slept through.
            cortex_m::asm::wfi();
        }
    }
}

/// A panic ends the emulation with a failure status (and on a real board, stops here). The
/// release binary is checked to contain no panic path at all (see `.ci/run`).
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}
