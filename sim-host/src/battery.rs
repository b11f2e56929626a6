//! A lithium-polymer battery: open-circuit voltage against state of charge, internal
//! resistance (the voltage sags with the current) and a capacity that the motors drain.

use aloft_shared::airframe::Airframe;
use aloft_shared::rotor::Propulsion;

use crate::error::{Error, Result};

/// Open-circuit voltage of one LiPo cell against its state of charge (0 to 1), V: a typical
/// discharge curve at low rate (4.20 V full, the knee below 10 %, 3.0 V at the cut-off).
const OCV_PER_CELL: [(f64, f64); 12] = [
    (0.00, 3.00),
    (0.05, 3.50),
    (0.10, 3.69),
    (0.20, 3.73),
    (0.30, 3.77),
    (0.40, 3.79),
    (0.50, 3.82),
    (0.60, 3.87),
    (0.70, 3.92),
    (0.80, 4.00),
    (0.90, 4.08),
    (1.00, 4.20),
];

/// Nominal voltage of one LiPo cell, V (how packs are named: 3S = 11.1 V).
pub const NOMINAL_CELL_V: f64 = 3.7;

/// Efficiency from battery to shaft (ESC and motor together) by the paper's law: the
/// electrical power is the rotors' mechanical power over this.
pub const DRIVE_EFFICIENCY: f64 = aloft_shared::rotor::PAPER_DRIVE_EFFICIENCY;

/// Electrical power the four drives take from the battery, W, with the rotors at these speeds
/// under these control voltages. By the paper's law the motor has no electrical model: the
/// rotors' shaft power over [`DRIVE_EFFICIENCY`]. A brushless motor takes `V I` with
/// `I = I_0 + K_v Q` at its speed (the ESC's loss is in its series resistance); a motor
/// braking (its current negative) returns nothing.
pub fn electrical_power_w(
    airframe: &Airframe,
    density_kg_m3: f64,
    speeds_rad_s: &[f64; 4],
    voltages_v: &[f64; 4],
) -> f64 {
    let rotor = airframe.rotor;
    match (airframe.propulsion, airframe.motor.winding()) {
        (Propulsion::Brushless, Some(w)) => {
            let load = rotor.load_nm_s2(density_kg_m3);
            speeds_rad_s
                .iter()
                .zip(voltages_v)
                .map(|(&s, &v)| {
                    let v = v.max(0.0).min(airframe.motor.max_voltage_v);
                    (v * w.current_a(s, load)).max(0.0)
                })
                .sum()
        }
        _ => {
            let shaft_w: f64 = speeds_rad_s
                .iter()
                .map(|&s| rotor.torque_nm(density_kg_m3, s) * s.abs())
                .sum();
            shaft_w / DRIVE_EFFICIENCY
        }
    }
}

/// The pack's fixed properties.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatterySpec {
    /// Cells in series.
    pub cells: u32,
    /// Capacity, A h.
    pub capacity_ah: f64,
    /// Internal resistance of the whole pack, ohm.
    pub resistance_ohm: f64,
    /// State of charge at the start, 0 to 1.
    pub initial_charge: f64,
}

impl BatterySpec {
    /// A pack for a motor of this nominal voltage (cells = voltage / 3.7 V, rounded).
    pub fn for_nominal_voltage(nominal_v: f64, capacity_ah: f64, resistance_ohm: f64) -> Self {
        Self {
            cells: (nominal_v / NOMINAL_CELL_V).round().max(1.0) as u32,
            capacity_ah,
            resistance_ohm,
            initial_charge: 1.0,
        }
    }

    /// Checks every field against its range (the ranges of [`crate::spec`]).
    pub fn validate(&self) -> Result<()> {
        use crate::spec::{BATTERY_CAPACITY, BATTERY_CHARGE, BATTERY_RESISTANCE};
        if !(1..=24).contains(&self.cells) {
            return Err(Error::Airframe {
                origin: "battery".into(),
                reason: format!(
                    "{} cells (from the motors' maximum voltage at {NOMINAL_CELL_V} V a cell) is outside 1 to 24",
                    self.cells
                ),
            });
        }
        BATTERY_CAPACITY.check(self.capacity_ah)?;
        BATTERY_RESISTANCE.check(self.resistance_ohm)?;
        BATTERY_CHARGE.check(self.initial_charge)?;
        Ok(())
    }
}

/// Over-discharge: below 0 % the cell's voltage falls this much per unit of charge, V.
const OVER_DISCHARGE_V: f64 = 10.0;

/// Open-circuit voltage of one cell at a state of charge, V; below 0 % (over-discharged) it
/// falls steeply to zero, above 100 % it stays at full.
pub fn cell_ocv_v(charge: f64) -> f64 {
    if charge < 0.0 {
        return (OCV_PER_CELL[0].1 + OVER_DISCHARGE_V * charge).max(0.0);
    }
    let c = charge.min(1.0);
    let i = OCV_PER_CELL
        .partition_point(|&(s, _)| s <= c)
        .clamp(1, OCV_PER_CELL.len() - 1);
    let (s0, v0) = OCV_PER_CELL[i - 1];
    let (s1, v1) = OCV_PER_CELL[i];
    v0 + (v1 - v0) * (c - s0) / (s1 - s0)
}

/// The pack in use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Battery {
    spec: BatterySpec,
    charge: f64,
    current_a: f64,
    terminal_v: f64,
    drawn_ah: f64,
    energy_j: f64,
}

impl Battery {
    /// A pack at its initial charge, resting.
    pub fn new(spec: BatterySpec) -> Self {
        let ocv = f64::from(spec.cells) * cell_ocv_v(spec.initial_charge);
        Self {
            spec,
            charge: spec.initial_charge,
            current_a: 0.0,
            terminal_v: ocv,
            drawn_ah: 0.0,
            energy_j: 0.0,
        }
    }

    /// Open-circuit voltage now, V.
    pub fn ocv_v(&self) -> f64 {
        f64::from(self.spec.cells) * cell_ocv_v(self.charge)
    }

    /// Voltage at the terminals under the last load, V.
    pub fn terminal_v(&self) -> f64 {
        self.terminal_v
    }

    /// Current of the last step, A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// State of charge, 0 to 1 (negative: over-discharged).
    pub fn charge(&self) -> f64 {
        self.charge
    }

    /// Charge drawn so far, A h.
    pub fn drawn_ah(&self) -> f64 {
        self.drawn_ah
    }

    /// Energy delivered at the terminals so far, J.
    pub fn energy_j(&self) -> f64 {
        self.energy_j
    }

    /// Delivers `power_w` at the terminals for `dt_s`: the current solves `P = (E - I R) I`; a
    /// load beyond the pack's maximum power (`E^2 / 4R`) gets that maximum (the voltage
    /// collapses to half the open-circuit value).
    pub fn draw(&mut self, power_w: f64, dt_s: f64) {
        let e = self.ocv_v();
        let r = self.spec.resistance_ohm;
        let p = power_w.max(0.0);
        let current = if r <= 0.0 {
            p / e.max(1e-9)
        } else {
            let disc = e * e - 4.0 * r * p;
            if disc <= 0.0 {
                e / (2.0 * r)
            } else {
                (e - disc.sqrt()) / (2.0 * r)
            }
        };
        self.current_a = current;
        self.terminal_v = e - current * r;
        self.energy_j += self.terminal_v * current * dt_s;
        let ah = current * dt_s / 3_600.0;
        self.drawn_ah += ah;
        // Past empty the pack is over-discharged; its voltage collapses (see `cell_ocv_v`).
        self.charge = (self.charge - ah / self.spec.capacity_ah).max(-1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pack() -> BatterySpec {
        BatterySpec::for_nominal_voltage(11.1, 2.2, 0.03)
    }

    #[test]
    fn the_curve_runs_from_full_to_empty_through_its_nodes() {
        assert_eq!(cell_ocv_v(1.0), 4.20);
        assert_eq!(cell_ocv_v(0.5), 3.82);
        assert_eq!(cell_ocv_v(0.0), 3.00);
        assert!((cell_ocv_v(-0.1) - 2.0).abs() < 1e-12);
        assert_eq!(cell_ocv_v(-1.0), 0.0);
        assert!((cell_ocv_v(0.55) - 3.845).abs() < 1e-12);
        assert!(OCV_PER_CELL.windows(2).all(|w| w[1].1 > w[0].1));
        assert_eq!(pack().cells, 3);
    }

    #[test]
    fn constant_power_drains_the_charge_it_should() {
        let mut b = Battery::new(pack());
        let (p, dt) = (150.0, 0.01);
        for _ in 0..30_000 {
            b.draw(p, dt);
        }
        // Energy at the terminals is power x time; the charge drawn is the current integrated.
        assert!((b.energy_j() - p * 300.0).abs() < 1e-6 * p * 300.0);
        assert!((b.charge() - (1.0 - b.drawn_ah() / 2.2)).abs() < 1e-9);
        // Ohm: the sag is I R.
        // (the open-circuit voltage has moved by one step's charge since)
        assert!((b.ocv_v() - b.terminal_v() - b.current_a() * 0.03).abs() < 1e-4);
        // 150 W for 5 min at 11.5 to 12.5 V is about 1 A h.
        assert!((0.95..1.15).contains(&b.drawn_ah()), "{}", b.drawn_ah());
        assert!(b.terminal_v() < b.ocv_v() && b.ocv_v() < 12.6);
    }

    #[test]
    fn an_impossible_load_collapses_the_voltage_to_half() {
        let mut b = Battery::new(BatterySpec::for_nominal_voltage(11.1, 2.2, 1.0));
        let e = b.ocv_v();
        b.draw(1e6, 1e-3);
        assert!((b.terminal_v() - e / 2.0).abs() < 1e-9);
        assert!((b.current_a() - e / 2.0).abs() < 1e-9);
    }

    #[test]
    fn bad_specs_name_the_option() {
        let mut s = pack();
        s.capacity_ah = 0.0;
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("world.battery_capacity_ah") && e.contains("0.01 to 1000"),
            "{e}"
        );
    }
}
