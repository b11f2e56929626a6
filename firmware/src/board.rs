//! The board as register values: the clock tree, the flash wait states, the UART's pins and
//! baud rate, SysTick's reload and the independent watchdog, computed from one small
//! [`BoardConfig`] and checked against the STM32F405's reference manual (RM0090) by host tests.
//! The board binary (`src/bin/board.rs`, the only `unsafe`) writes them through the `stm32f4`
//! PAC; nothing here touches hardware.
//!
//! Two builds of one firmware: `qemu` (QEMU 7.2's `netduinoplus2`, whose RCC, flash interface,
//! PWR and GPIO are stubs that read 0: a bring-up that waits for a ready bit would hang there, so
//! that build skips it and runs on the reset clock, which QEMU ignores anyway) and `f405` (a
//! real flight controller: [`MATEK_F405`]).

use aloft_shared::protocol::ResetCause;

/// What differs from one STM32F405 board to another.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardConfig {
    /// The board's name, for the docs and logs.
    pub name: &'static str,
    /// The crystal (HSE), Hz.
    pub hse_hz: u32,
    /// The core clock to run at, Hz (at most 168 MHz).
    pub sysclk_hz: u32,
    /// The link's UART (USART1) baud rate.
    pub baud: u32,
    /// USART1's transmit and receive pins on port A (alternate function 7).
    pub tx_pin: u8,
    /// See [`BoardConfig::tx_pin`].
    pub rx_pin: u8,
    /// The independent watchdog's timeout, ms (at the LSI's typical 32 kHz).
    pub watchdog_ms: u32,
}

/// The Matek F405-STD / F405-CTR (Betaflight target `MATEKF405`): an 8 MHz crystal, and UART1
/// on the pads TX1 = PA9, RX1 = PA10, as on most STM32F405 flight controllers.
pub const MATEK_F405: BoardConfig = BoardConfig {
    name: "Matek F405 (MATEKF405)",
    hse_hz: 8_000_000,
    sysclk_hz: 168_000_000,
    baud: 921_600,
    tx_pin: 9,
    rx_pin: 10,
    watchdog_ms: 50,
};

/// The HSI's frequency, Hz: the clock out of reset (and QEMU's, whatever RCC says).
pub const HSI_HZ: u32 = 16_000_000;
/// The LSI's typical frequency, Hz (RM0090: 17 to 47 kHz over parts and temperature).
pub const LSI_HZ: u32 = 32_000;
/// USART1's alternate function on port A (the STM32F405 datasheet, table 9).
pub const USART1_AF: u32 = 7;

/// Register values of the clock tree (RM0090 section 7.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClockPlan {
    /// RCC_PLLCFGR: PLLM, PLLN, PLLP, PLLSRC = HSE, PLLQ (bit 29 kept at its reset value).
    pub pllcfgr: u32,
    /// RCC_CFGR: AHB, APB1 and APB2 prescalers, and SW = PLL.
    pub cfgr: u32,
    /// FLASH_ACR: wait states, prefetch, instruction and data caches.
    pub flash_acr: u32,
    /// The core and AHB clock, Hz.
    pub hclk_hz: u32,
    /// APB1's clock, Hz (at most 42 MHz).
    pub pclk1_hz: u32,
    /// APB2's clock, Hz (at most 84 MHz; USART1's).
    pub pclk2_hz: u32,
    /// The USB/SDIO clock, Hz (48 MHz for USB).
    pub pll48_hz: u32,
}

/// Why a configuration cannot be run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// No PLL setting gives this core clock from this crystal within RM0090's ranges.
    NoPll,
    /// The baud rate cannot be divided from APB2's clock within 3 %.
    Baud,
    /// The pins are not USART1's PA9 (TX) and PA10 (RX).
    Pins,
}

/// PLLCFGR bit 29 is reserved and reads 1 out of reset (0x2400_3010): kept so.
const PLLCFGR_RESERVED: u32 = 1 << 29;
/// PLLSRC: the crystal.
const PLLSRC_HSE: u32 = 1 << 22;

/// The clock tree for a configuration: the PLL's input at 2 MHz (RM0090 recommends it, to limit
/// jitter; 1 to 2 MHz allowed), its VCO at 100 to 432 MHz, PLLP from 2, 4, 6, 8, PLLQ for
/// 48 MHz when it divides, APB1 at most 42 MHz and APB2 at most 84 MHz, and the wait states of
/// RM0090 table 10 at 2.7 to 3.6 V (one per 30 MHz).
pub fn clock_plan(c: &BoardConfig) -> Result<ClockPlan, ConfigError> {
    if c.sysclk_hz == 0 || c.sysclk_hz > 168_000_000 || c.hse_hz < 4_000_000 {
        return Err(ConfigError::NoPll);
    }
    let m = c.hse_hz / 2_000_000;
    if !(2..=63).contains(&m) || !c.hse_hz.is_multiple_of(2_000_000) {
        return Err(ConfigError::NoPll);
    }
    // Checked: no division here can panic (the firmware has no panic path).
    let vco_in = c.hse_hz.checked_div(m).ok_or(ConfigError::NoPll)?;
    let (p, vco) = [2u32, 4, 6, 8]
        .iter()
        .map(|&p| (p, c.sysclk_hz.saturating_mul(p)))
        .find(|&(_, vco)| {
            (100_000_000..=432_000_000).contains(&vco) && vco.checked_rem(vco_in) == Some(0)
        })
        .ok_or(ConfigError::NoPll)?;
    let n = vco.checked_div(vco_in).ok_or(ConfigError::NoPll)?;
    if !(50..=432).contains(&n) {
        return Err(ConfigError::NoPll);
    }
    let q = (vco / 48_000_000).clamp(2, 15);
    let pllcfgr = PLLCFGR_RESERVED | (q << 24) | PLLSRC_HSE | ((p / 2 - 1) << 16) | (n << 6) | m;
    let hclk = c.sysclk_hz;
    // The smallest APB prescalers (1, 2, 4, 8, 16; codes 0, 4, 5, 6, 7) within the limits.
    let apb = |limit: u32| -> (u32, u32) {
        let mut div = 1;
        while hclk.checked_div(div).unwrap_or(0) > limit && div < 16 {
            div *= 2;
        }
        let code = match div {
            1 => 0,
            2 => 4,
            4 => 5,
            8 => 6,
            _ => 7,
        };
        (hclk.checked_div(div).unwrap_or(0), code)
    };
    let (pclk1, ppre1) = apb(42_000_000);
    let (pclk2, ppre2) = apb(84_000_000);
    let cfgr = (ppre2 << 13) | (ppre1 << 10) | 0b10;
    let wait_states = (hclk - 1) / 30_000_000;
    let flash_acr = (1 << 10) | (1 << 9) | (1 << 8) | wait_states;
    Ok(ClockPlan {
        pllcfgr,
        cfgr,
        flash_acr,
        hclk_hz: hclk,
        pclk1_hz: pclk1,
        pclk2_hz: pclk2,
        pll48_hz: vco.checked_div(q).unwrap_or(0),
    })
}

/// USART_BRR for a baud rate from its clock, oversampling by 16 (RM0090 section 30.3.4): the
/// divider in sixteenths, `clock / baud` rounded, is the mantissa and fraction together.
pub fn usart_brr(clock_hz: u32, baud: u32) -> Result<u32, ConfigError> {
    let brr = clock_hz
        .saturating_add(baud / 2)
        .checked_div(baud)
        .ok_or(ConfigError::Baud)?;
    if !(16..=0xFFFF).contains(&brr) {
        return Err(ConfigError::Baud);
    }
    let actual = clock_hz.checked_div(brr).ok_or(ConfigError::Baud)?;
    if actual.abs_diff(baud) * 100 > 3 * baud {
        return Err(ConfigError::Baud);
    }
    Ok(brr)
}

/// The baud rate a BRR value gives, for the docs.
pub fn baud_of(clock_hz: u32, brr: u32) -> u32 {
    clock_hz.checked_div(brr).unwrap_or(0)
}

/// GPIOA's registers for USART1's pins: each `(mask, value)` is written with the rest kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PinPlan {
    /// MODER: alternate function (0b10) on both pins.
    pub moder: (u32, u32),
    /// OSPEEDR: high speed (0b10).
    pub ospeedr: (u32, u32),
    /// PUPDR: a pull-up on RX (an idle line reads high when nothing is connected).
    pub pupdr: (u32, u32),
    /// AFRH: AF7 on both pins (pins 8 to 15).
    pub afrh: (u32, u32),
}

/// USART1's pins on port A (only PA9/PA10, the pair every F405 flight controller routes).
pub fn pin_plan(c: &BoardConfig) -> Result<PinPlan, ConfigError> {
    if (c.tx_pin, c.rx_pin) != (9, 10) {
        return Err(ConfigError::Pins);
    }
    let two = |pin: u8, v: u32| (0b11 << (2 * pin), v << (2 * pin));
    let or = |a: (u32, u32), b: (u32, u32)| (a.0 | b.0, a.1 | b.1);
    let af = |pin: u8| (0xF << (4 * (pin - 8)), USART1_AF << (4 * (pin - 8)));
    Ok(PinPlan {
        moder: or(two(c.tx_pin, 0b10), two(c.rx_pin, 0b10)),
        ospeedr: or(two(c.tx_pin, 0b10), two(c.rx_pin, 0b10)),
        pupdr: two(c.rx_pin, 0b01),
        afrh: or(af(c.tx_pin), af(c.rx_pin)),
    })
}

/// SysTick's reload for a loop rate from the core clock.
pub fn systick_reload(core_hz: u32, loop_hz: u16) -> u32 {
    core_hz
        .checked_div(u32::from(loop_hz))
        .unwrap_or(1 << 24)
        .clamp(2, 1 << 24)
        - 1
}

/// IWDG_PR and IWDG_RLR for a timeout (RM0090 section 21): the smallest prescaler (4 to 256)
/// whose 12-bit reload reaches it at the LSI's typical frequency.
pub fn watchdog_plan(timeout_ms: u32) -> (u16, u16) {
    for pr in 0..=6u16 {
        let divider = 4u64 << pr;
        let counts = (u64::from(LSI_HZ) * u64::from(timeout_ms))
            .checked_div(1_000 * divider)
            .unwrap_or(0);
        if let Ok(c) = u16::try_from(counts) {
            if c <= 0xFFF {
                return (pr, c.max(1));
            }
        }
    }
    (6, 0xFFF)
}

/// The reset's cause from RCC_CSR's flags (RM0090 section 7.3.21), the most telling first: a
/// watchdog's reset also sets the pin flag (the reset pulse drives NRST), and a power-on the
/// brown-out's.
pub fn reset_cause(csr: u32) -> ResetCause {
    let has = |bit: u32| csr & (1 << bit) != 0;
    if has(29) {
        ResetCause::IndependentWatchdog
    } else if has(30) {
        ResetCause::WindowWatchdog
    } else if has(31) {
        ResetCause::LowPower
    } else if has(28) {
        ResetCause::Software
    } else if has(27) {
        ResetCause::PowerOn
    } else if has(25) {
        ResetCause::Brownout
    } else if has(26) {
        ResetCause::Pin
    } else {
        ResetCause::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RM0090's worked values for 168 MHz from an 8 MHz crystal: PLLM 4 (2 MHz in), PLLN 168
    /// (336 MHz VCO), PLLP 2 (code 00), PLLQ 7 (48 MHz), APB1 /4 = 42 MHz, APB2 /2 = 84 MHz,
    /// five wait states, caches and prefetch on.
    #[test]
    fn the_matek_f405_runs_at_168_mhz_from_its_crystal() {
        let c = clock_plan(&MATEK_F405).unwrap();
        let field = |v: u32, lo: u32, bits: u32| (v >> lo) & ((1 << bits) - 1);
        assert_eq!(field(c.pllcfgr, 0, 6), 4, "PLLM");
        assert_eq!(field(c.pllcfgr, 6, 9), 168, "PLLN");
        assert_eq!(field(c.pllcfgr, 16, 2), 0b00, "PLLP = 2");
        assert_eq!(field(c.pllcfgr, 22, 1), 1, "PLLSRC = HSE");
        assert_eq!(field(c.pllcfgr, 24, 4), 7, "PLLQ");
        assert_eq!(field(c.pllcfgr, 29, 1), 1, "reserved bit 29 as at reset");
        assert_eq!(c.pllcfgr, 0x2740_2A04);
        assert_eq!(field(c.cfgr, 0, 2), 0b10, "SW = PLL");
        assert_eq!(field(c.cfgr, 4, 4), 0, "HPRE = 1");
        assert_eq!(field(c.cfgr, 10, 3), 0b101, "PPRE1 = 4");
        assert_eq!(field(c.cfgr, 13, 3), 0b100, "PPRE2 = 2");
        assert_eq!(c.flash_acr & 0xF, 5, "5 wait states at 168 MHz, 2.7-3.6 V");
        assert_eq!(
            c.flash_acr >> 8,
            0b111,
            "prefetch, instruction and data caches"
        );
        assert_eq!(
            (c.hclk_hz, c.pclk1_hz, c.pclk2_hz, c.pll48_hz),
            (168_000_000, 42_000_000, 84_000_000, 48_000_000)
        );
    }

    /// 921,600 baud from 84 MHz: USARTDIV 5.6875 (mantissa 5, fraction 11), 923,077 baud, 0.16 %
    /// fast; from QEMU's (and the reset clock's) 16 MHz HSI it would be 17.36 (0x11 mantissa).
    #[test]
    fn the_uart_divides_its_clock_to_the_baud_rate() {
        let brr = usart_brr(84_000_000, 921_600).unwrap();
        assert_eq!((brr >> 4, brr & 0xF), (5, 11));
        assert_eq!(baud_of(84_000_000, brr), 923_076);
        assert_eq!(usart_brr(16_000_000, 921_600), Ok(17));
        assert_eq!(usart_brr(84_000_000, 0), Err(ConfigError::Baud));
        assert_eq!(usart_brr(1_000, 921_600), Err(ConfigError::Baud));
    }

    /// PA9 and PA10 in alternate function 7, high speed, RX pulled up.
    #[test]
    fn usart1_takes_pa9_and_pa10() {
        let p = pin_plan(&MATEK_F405).unwrap();
        assert_eq!(p.moder, (0b1111 << 18, 0b1010 << 18));
        assert_eq!(p.ospeedr, (0b1111 << 18, 0b1010 << 18));
        assert_eq!(p.pupdr, (0b11 << 20, 0b01 << 20));
        assert_eq!(p.afrh, (0xFF << 4, 0x77 << 4));
        let other = BoardConfig {
            tx_pin: 2,
            ..MATEK_F405
        };
        assert_eq!(pin_plan(&other), Err(ConfigError::Pins));
    }

    /// Every crystal of the usual flight controllers gives 168 MHz; nothing out of range passes.
    #[test]
    fn other_crystals_and_bad_requests() {
        for hse in [8_000_000, 12_000_000, 16_000_000, 24_000_000, 26_000_000] {
            let c = clock_plan(&BoardConfig {
                hse_hz: hse,
                ..MATEK_F405
            })
            .unwrap();
            let m = c.pllcfgr & 0x3F;
            let n = (c.pllcfgr >> 6) & 0x1FF;
            let vco = u64::from(hse) / u64::from(m) * u64::from(n);
            assert_eq!(vco / 2, 168_000_000, "{hse}");
            assert_eq!(u64::from(hse) / u64::from(m), 2_000_000);
        }
        for bad in [0, 200_000_000] {
            assert_eq!(
                clock_plan(&BoardConfig {
                    sysclk_hz: bad,
                    ..MATEK_F405
                }),
                Err(ConfigError::NoPll)
            );
        }
        assert_eq!(
            clock_plan(&BoardConfig {
                hse_hz: 7_000_000,
                ..MATEK_F405
            }),
            Err(ConfigError::NoPll)
        );
    }

    #[test]
    fn systick_and_the_watchdog() {
        assert_eq!(systick_reload(168_000_000, 1_000), 167_999);
        assert_eq!(systick_reload(168_000_000, 0), (1 << 24) - 1);
        // 50 ms at 32 kHz: prescaler 4 (code 0), 400 counts.
        assert_eq!(watchdog_plan(50), (0, 400));
        // 1 s: 32,000 / 8 = 4,000 counts at prescaler 8.
        assert_eq!(watchdog_plan(1_000), (1, 4_000));
        assert_eq!(watchdog_plan(1_000_000), (6, 0xFFF));
    }

    #[test]
    fn the_reset_cause_is_read_from_the_flags() {
        assert_eq!(reset_cause(0), ResetCause::Unknown);
        // Power-on sets POR, PIN and BOR: power-on.
        assert_eq!(reset_cause(0x0E00_0000), ResetCause::PowerOn);
        // The watchdog also pulls NRST: the watchdog.
        assert_eq!(reset_cause(0x2400_0000), ResetCause::IndependentWatchdog);
        assert_eq!(reset_cause(0x1400_0000), ResetCause::Software);
        assert_eq!(reset_cause(0x0400_0000), ResetCause::Pin);
    }
}
