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

    /// Waits for and returns the next received byte, asleep in between. The pending bit is
    /// cleared before the status is read, so a byte that arrives after the read sets it again
    /// and WFI returns at once: no byte is slept through.
    pub fn read_byte() -> u8 {
        loop {
            write(NVIC_ICPR1, USART1_IRQ);
            if read(SR) & SR_RXNE != 0 {
                return (read(DR) & 0xFF) as u8;
            }
            cortex_m::asm::wfi();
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
