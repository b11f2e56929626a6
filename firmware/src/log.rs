//! The board's log lines. With the `defmt` feature (the board binary's) they are `defmt` frames,
//! which the board's logger carries over semihosting under QEMU and `sim-host fly
//! --firmware-log` decodes with the ELF's table; without it (the host's builds) they compile to
//! nothing and their arguments are not evaluated. Only events are logged (start-up, mode
//! changes, failsafes, refused commands, flight termination), never a step.

/// An event worth a line.
#[cfg(feature = "defmt")]
macro_rules! log_info {
    ($($t:tt)*) => { defmt::info!($($t)*) };
}
/// An event worth a line.
#[cfg(not(feature = "defmt"))]
macro_rules! log_info {
    ($($t:tt)*) => {{}};
}

/// A failsafe or a fault.
#[cfg(feature = "defmt")]
macro_rules! log_warn {
    ($($t:tt)*) => { defmt::warn!($($t)*) };
}
/// A failsafe or a fault.
#[cfg(not(feature = "defmt"))]
macro_rules! log_warn {
    ($($t:tt)*) => {{}};
}
