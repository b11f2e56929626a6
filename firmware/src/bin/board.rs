//! Board binary for QEMU `netduinoplus2` (STM32F405, Cortex-M4F): USART1 in lockstep with the
//! host. Read bytes until a frame is complete, let the portable controller answer, send the
//! answer, repeat. The registers are the only `unsafe` in aloft, all in `usart1` below.
#![no_std]
#![no_main]

use aloft_firmware::link::Link;
use aloft_firmware::FlightController;
use aloft_shared::protocol::{encode, FirmwareMessage, MAX_FRAME_LEN};
use cortex_m_rt::entry;

mod usart1 {
    //! A polled driver for USART1 of the STM32F4 (reference manual RM0090, section 30.6).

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

    fn read(reg: *mut u32) -> u32 {
        // SAFETY: `reg` is one of the USART1/RCC registers above, always mapped on the STM32F405.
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
        write(CR1, CR1_UE | CR1_TE | CR1_RE);
    }

    /// Waits for and returns the next received byte. Between polls of the status register it
    /// spins without touching a device: under QEMU every register access takes the emulator's
    /// global lock, which the thread that delivers the bytes also needs. (Measured: no clear
    /// gain over a tight poll; run-to-run spread of the QEMU link is larger than the effect.)
    pub fn read_byte() -> u8 {
        while read(SR) & SR_RXNE == 0 {
            for _ in 0..POLL_SPIN {
                cortex_m::asm::nop();
            }
        }
        (read(DR) & 0xFF) as u8
    }

    /// Idle passes between status polls (under a microsecond on the real chip, far less than
    /// one byte time at 921,600 baud: 10.9 us).
    const POLL_SPIN: u32 = 64;

    /// Sends bytes, waiting for the transmit register each time.
    pub fn write_all(bytes: &[u8]) {
        for b in bytes {
            while read(SR) & SR_TXE == 0 {}
            write(DR, u32::from(*b));
        }
    }
}

#[entry]
fn main() -> ! {
    usart1::init();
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
        let byte = usart1::read_byte();
        if let Some(answer) = link.push(&mut fc, byte) {
            usart1::write_all(answer);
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
