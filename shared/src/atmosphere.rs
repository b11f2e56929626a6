//! The ICAO 1993 standard atmosphere (ISA) from -500 m to 20,000 m geometric: the troposphere and
//! the isothermal layer above it, with a temperature deviation and a sea-level pressure (QNH).
//!
//! Two forms of the same model:
//! - [`Isa`]: the exact closed forms in `f64`, for the host and for checking;
//! - [`AtmosphereTable`]: nodes every 250 m of geopotential height, built once for given
//!   [`Conditions`], looked up in `f32` with only multiplications, additions and one division per
//!   lookup (no `powf`, `exp` or `ln`): the flight controller's path.
//!
//! The model with a deviation `dT` keeps the standard lapse rate and shifts every temperature by
//! `dT`; pressure then follows from hydrostatic balance with sea-level pressure `QNH`. With
//! `dT = 0` and `QNH = 101325 Pa` it is the published ISA.

use serde::{Deserialize, Serialize};

use crate::real::{clamp, Real};
use crate::{EARTH_RADIUS_M, G0_M_S2};

/// Specific gas constant of dry air, J/(kg K) (ICAO Doc 7488).
pub const R_AIR_J_KG_K: f64 = 287.052_87;
/// ISA sea-level temperature, K.
pub const T0_K: f64 = 288.15;
/// ISA sea-level pressure, Pa.
pub const P0_PA: f64 = 101_325.0;
/// ISA sea-level density, kg/m^3.
pub const RHO0_KG_M3: f64 = P0_PA / (R_AIR_J_KG_K * T0_K);
/// Temperature lapse rate of the troposphere, K per geopotential metre.
pub const LAPSE_K_M: f64 = 0.0065;
/// Geopotential height of the tropopause, m.
pub const TROPOPAUSE_GP_M: f64 = 11_000.0;
/// Lowest geometric altitude the model covers, m.
pub const MIN_ALTITUDE_M: f64 = -500.0;
/// Highest geometric altitude the model covers, m.
pub const MAX_ALTITUDE_M: f64 = 20_000.0;
/// Allowed ISA temperature deviations, K.
pub const ISA_DEV_RANGE_K: (f64, f64) = (-40.0, 40.0);
/// Allowed QNH, Pa (the lowest and highest sea-level pressures on record, rounded outwards).
pub const QNH_RANGE_PA: (f64, f64) = (85_000.0, 110_000.0);
/// Static pressures a barometer can read anywhere the model reaches, with room, Pa: 20 km up
/// is 5.5 kPa, 500 m below sea level on a 105 kPa day 111 kPa. Outside it a reading is a fault.
pub const PLAUSIBLE_PRESSURE_PA: (f64, f64) = (1_000.0, 120_000.0);
/// Air temperatures a barometer can read, K (-123 to +77 C; ISA-40 at 20 km is 177 K).
pub const PLAUSIBLE_TEMPERATURE_K: (f64, f64) = (150.0, 350.0);

/// Whether a barometer reading (static pressure, Pa, and temperature, K) is physically possible
/// ([`PLAUSIBLE_PRESSURE_PA`], [`PLAUSIBLE_TEMPERATURE_K`]; NaN is not): the one test of the
/// controller's sensor check and its ceiling estimator.
pub fn barometer_plausible<R: Real>(pressure_pa: R, temperature_k: R) -> bool {
    let within = |x: R, (lo, hi): (f64, f64)| x >= R::of(lo) && x <= R::of(hi);
    within(pressure_pa, PLAUSIBLE_PRESSURE_PA) && within(temperature_k, PLAUSIBLE_TEMPERATURE_K)
}

/// Exponent `g0 / (R L)` of the troposphere's pressure law.
const N_TROPO: f64 = G0_M_S2 / (R_AIR_J_KG_K * LAPSE_K_M);

/// Geopotential height of a geometric height, m.
pub fn geopotential_m(geometric_m: f64) -> f64 {
    EARTH_RADIUS_M * geometric_m / (EARTH_RADIUS_M + geometric_m)
}

/// Geometric height of a geopotential height, m.
pub fn geometric_m(geopotential_m: f64) -> f64 {
    EARTH_RADIUS_M * geopotential_m / (EARTH_RADIUS_M - geopotential_m)
}

/// Why atmospheric conditions were refused.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum AtmosphereError {
    /// The ISA temperature deviation is outside [`ISA_DEV_RANGE_K`] or not finite.
    IsaDeviationOutOfRange,
    /// QNH is outside [`QNH_RANGE_PA`] or not finite.
    QnhOutOfRange,
}

impl core::fmt::Display for AtmosphereError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::IsaDeviationOutOfRange => write!(
                f,
                "ISA deviation must be within {} to {} K",
                ISA_DEV_RANGE_K.0, ISA_DEV_RANGE_K.1
            ),
            Self::QnhOutOfRange => write!(
                f,
                "QNH must be within {} to {} Pa",
                QNH_RANGE_PA.0, QNH_RANGE_PA.1
            ),
        }
    }
}

/// The day's atmosphere: sea-level pressure and the deviation from ISA temperature.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conditions {
    /// Sea-level pressure, Pa.
    pub qnh_pa: f64,
    /// Temperature deviation from ISA at every height, K.
    pub isa_dev_k: f64,
}

impl Conditions {
    /// The standard day: QNH 101325 Pa, no temperature deviation.
    pub const STANDARD: Self = Self {
        qnh_pa: P0_PA,
        isa_dev_k: 0.0,
    };

    /// Checked conditions.
    pub fn new(qnh_pa: f64, isa_dev_k: f64) -> Result<Self, AtmosphereError> {
        if !(ISA_DEV_RANGE_K.0..=ISA_DEV_RANGE_K.1).contains(&isa_dev_k) {
            return Err(AtmosphereError::IsaDeviationOutOfRange);
        }
        if !(QNH_RANGE_PA.0..=QNH_RANGE_PA.1).contains(&qnh_pa) {
            return Err(AtmosphereError::QnhOutOfRange);
        }
        Ok(Self { qnh_pa, isa_dev_k })
    }

    /// Sea-level temperature of these conditions, K.
    pub fn sea_level_temperature_k(&self) -> f64 {
        T0_K + self.isa_dev_k
    }

    /// Sea-level density of these conditions, kg/m^3.
    pub fn sea_level_density_kg_m3(&self) -> f64 {
        self.qnh_pa / (R_AIR_J_KG_K * self.sea_level_temperature_k())
    }
}

impl Default for Conditions {
    fn default() -> Self {
        Self::STANDARD
    }
}

/// Pressure, temperature and density at one height.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AirState<F> {
    /// Static pressure, Pa.
    pub pressure_pa: F,
    /// Static temperature, K.
    pub temperature_k: F,
    /// Density, kg/m^3.
    pub density_kg_m3: F,
}

/// The exact model in `f64` (closed forms).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Isa {
    conditions: Conditions,
    t_sl: f64,
    t_trop: f64,
    p_trop: f64,
}

impl Isa {
    /// The published standard atmosphere.
    pub const fn standard() -> Self {
        // p at the tropopause of the standard day, Pa (ICAO: 22632.06 Pa).
        Self {
            conditions: Conditions::STANDARD,
            t_sl: T0_K,
            t_trop: T0_K - LAPSE_K_M * TROPOPAUSE_GP_M,
            p_trop: 22_632.040_095_007_81,
        }
    }

    /// The model for given conditions.
    pub fn new(conditions: Conditions) -> Self {
        let t_sl = conditions.sea_level_temperature_k();
        let t_trop = t_sl - LAPSE_K_M * TROPOPAUSE_GP_M;
        let p_trop = conditions.qnh_pa * libm::pow(t_trop / t_sl, N_TROPO);
        Self {
            conditions,
            t_sl,
            t_trop,
            p_trop,
        }
    }

    /// The conditions of this model.
    pub fn conditions(&self) -> Conditions {
        self.conditions
    }

    /// Air at a geometric altitude. Valid from [`MIN_ALTITUDE_M`] to [`MAX_ALTITUDE_M`]; outside
    /// it the two layers' laws are continued.
    pub fn at(&self, altitude_msl_m: f64) -> AirState<f64> {
        self.at_geopotential(geopotential_m(altitude_msl_m))
    }

    /// Air at a geopotential height.
    pub fn at_geopotential(&self, h_gp: f64) -> AirState<f64> {
        let (t, p) = if h_gp <= TROPOPAUSE_GP_M {
            let t = self.t_sl - LAPSE_K_M * h_gp;
            (
                t,
                self.conditions.qnh_pa * libm::pow(t / self.t_sl, N_TROPO),
            )
        } else {
            let t = self.t_trop;
            let p =
                self.p_trop * libm::exp(-G0_M_S2 * (h_gp - TROPOPAUSE_GP_M) / (R_AIR_J_KG_K * t));
            (t, p)
        };
        AirState {
            pressure_pa: p,
            temperature_k: t,
            density_kg_m3: p / (R_AIR_J_KG_K * t),
        }
    }

    /// Density at a geometric altitude, kg/m^3.
    pub fn density_kg_m3(&self, altitude_msl_m: f64) -> f64 {
        self.at(altitude_msl_m).density_kg_m3
    }

    /// The geometric altitude where the pressure is `pressure_pa` (the exact inverse of [`Isa::at`]).
    pub fn altitude_for_pressure(&self, pressure_pa: f64) -> f64 {
        let h_gp = if pressure_pa >= self.p_trop {
            let t = self.t_sl * libm::pow(pressure_pa / self.conditions.qnh_pa, 1.0 / N_TROPO);
            (self.t_sl - t) / LAPSE_K_M
        } else {
            TROPOPAUSE_GP_M
                + R_AIR_J_KG_K * self.t_trop / G0_M_S2 * libm::log(self.p_trop / pressure_pa)
        };
        geometric_m(h_gp)
    }

    /// The geometric altitude where the density is `density_kg_m3`.
    pub fn altitude_for_density(&self, density_kg_m3: f64) -> f64 {
        let rho_sl = self.conditions.sea_level_density_kg_m3();
        let rho_trop = self.p_trop / (R_AIR_J_KG_K * self.t_trop);
        let h_gp = if density_kg_m3 >= rho_trop {
            // rho / rho_sl = (T / T_sl)^(n - 1)
            let t = self.t_sl * libm::pow(density_kg_m3 / rho_sl, 1.0 / (N_TROPO - 1.0));
            (self.t_sl - t) / LAPSE_K_M
        } else {
            TROPOPAUSE_GP_M
                + R_AIR_J_KG_K * self.t_trop / G0_M_S2 * libm::log(rho_trop / density_kg_m3)
        };
        geometric_m(h_gp)
    }
}

/// What a barometric altimeter set to `qnh_pa` reads at `pressure_pa`, m: the altitude of that
/// pressure in the standard atmosphere with that sea-level pressure (it ignores the temperature).
pub fn baro_altitude_m(pressure_pa: f64, qnh_pa: f64) -> f64 {
    Isa::new(Conditions {
        qnh_pa,
        isa_dev_k: 0.0,
    })
    .altitude_for_pressure(pressure_pa)
}

/// Density altitude: the altitude in the standard atmosphere with the same density, m.
pub fn density_altitude_m(density_kg_m3: f64) -> f64 {
    Isa::standard().altitude_for_density(density_kg_m3)
}

/// How air density varies with altitude: the models the tools can select by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DensityModel {
    /// Constant density, the sea-level density of the conditions (the paper's case I).
    Fixed,
    /// Falls linearly from sea level, reaching the ISA density of the tropopause at
    /// 11,019 m (geometric) and zero at 15,676 m; clamped at zero.
    Linear,
    /// Falls exponentially from sea level with scale height `R T_sl / g0` (8,434 m on a standard day).
    Exponential,
    /// The ISA with the conditions' deviation and QNH.
    #[default]
    Isa,
}

impl DensityModel {
    /// Every model, in order.
    pub const ALL: [Self; 4] = [Self::Fixed, Self::Linear, Self::Exponential, Self::Isa];

    /// The name the command line uses.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Linear => "linear",
            Self::Exponential => "exponential",
            Self::Isa => "isa",
        }
    }

    /// The model of that name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// This model under given conditions.
    pub fn profile(self, conditions: Conditions) -> DensityProfile {
        DensityProfile {
            model: self,
            rho_sl: conditions.sea_level_density_kg_m3(),
            scale_height_m: R_AIR_J_KG_K * conditions.sea_level_temperature_k() / G0_M_S2,
            isa: Isa::new(conditions),
        }
    }
}

/// Geometric altitude at which the linear model reaches zero density, m (see [`DensityModel::Linear`]).
pub const LINEAR_ZERO_ALTITUDE_M: f64 = 15_676.0;

/// A density model under given conditions: density against geometric altitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DensityProfile {
    model: DensityModel,
    rho_sl: f64,
    scale_height_m: f64,
    isa: Isa,
}

impl DensityProfile {
    /// The model behind this profile.
    pub fn model(&self) -> DensityModel {
        self.model
    }

    /// Density at a geometric altitude, kg/m^3.
    pub fn density_kg_m3(&self, altitude_msl_m: f64) -> f64 {
        match self.model {
            DensityModel::Fixed => self.rho_sl,
            DensityModel::Linear => {
                (self.rho_sl * (1.0 - altitude_msl_m / LINEAR_ZERO_ALTITUDE_M)).max(0.0)
            }
            DensityModel::Exponential => {
                self.rho_sl * libm::exp(-altitude_msl_m / self.scale_height_m)
            }
            DensityModel::Isa => self.isa.density_kg_m3(altitude_msl_m),
        }
    }

    /// The exact ISA of these conditions (pressure and temperature for sensors).
    pub fn isa(&self) -> &Isa {
        &self.isa
    }
}

/// Lowest table node, geopotential m (below [`MIN_ALTITUDE_M`]).
pub const TABLE_BASE_GP_M: f32 = -1_000.0;
/// Spacing of the table nodes, geopotential m. The tropopause falls on a node.
pub const TABLE_STEP_GP_M: f32 = 250.0;
/// Number of table nodes: from -1,000 m to 20,000 m geopotential (above [`MAX_ALTITUDE_M`]).
pub const TABLE_LEN: usize = 85;

/// The atmosphere as the flight controller uses it: precomputed nodes, looked up without
/// transcendental functions. Between nodes the exact laws of the layer are followed with short
/// series (each interval spans at most 5 % of a scale height), so lookups match [`Isa`] to
/// within a few parts per million, far inside the 0.05 % budget.
#[derive(Clone, Debug, PartialEq)]
pub struct AtmosphereTable {
    conditions: Conditions,
    pressure_pa: [f32; TABLE_LEN],
    temperature_k: [f32; TABLE_LEN],
    density_kg_m3: [f32; TABLE_LEN],
}

/// `exp(x)` for |x| < 0.1 by its Taylor series to the sixth power (relative error < 2e-10).
fn exp_small(x: f32) -> f32 {
    1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0 + x / 720.0)))))
}

/// `ln(a / b)` for a/b near one, by the series of `2 atanh((a - b) / (a + b))`.
fn ln_ratio(a: f32, b: f32) -> f32 {
    let u = (a - b) / (a + b);
    let u2 = u * u;
    2.0 * u * (1.0 + u2 * (1.0 / 3.0 + u2 * (1.0 / 5.0 + u2 / 7.0)))
}

const R_AIR_F32: f32 = R_AIR_J_KG_K as f32;
const G0_F32: f32 = G0_M_S2 as f32;
const N_TROPO_F32: f32 = N_TROPO as f32;
const T0_F32: f32 = T0_K as f32;
const EARTH_RADIUS_F32: f32 = EARTH_RADIUS_M as f32;

impl AtmosphereTable {
    /// Builds the nodes for `conditions` (done once, before flight, and again when the
    /// altimeter setting changes), in `f32` as the board computes: each node by the exact
    /// model's closed form, the troposphere's power law `p = QNH (T / T_sl)^N` or the
    /// isothermal layer's `p = p_trop e^(-g0 (h - h_trop) / (R T_trop))`, with `powf`. No
    /// node is carried from another, so no error accumulates: every node is within 1e-6 of
    /// [`Isa`] (a test), and the board links no soft `f64` arithmetic for it.
    pub fn new(conditions: Conditions) -> Self {
        let t_sl = T0_F32 + conditions.isa_dev_k as f32;
        let qnh = conditions.qnh_pa as f32;
        let tropopause = TROPOPAUSE_GP_M as f32;
        let lapse = LAPSE_K_M as f32;
        let t_trop = t_sl - lapse * tropopause;
        let p_trop = qnh * libm::powf(t_trop / t_sl, N_TROPO_F32);
        let mut table = Self {
            conditions,
            pressure_pa: [0.0; TABLE_LEN],
            temperature_k: [0.0; TABLE_LEN],
            density_kg_m3: [0.0; TABLE_LEN],
        };
        for i in 0..TABLE_LEN {
            let h = Self::node_gp(i);
            let (t, p) = if h <= tropopause {
                let t = t_sl - lapse * h;
                (t, qnh * libm::powf(t / t_sl, N_TROPO_F32))
            } else {
                let x = -G0_F32 * (h - tropopause) / (R_AIR_F32 * t_trop);
                (t_trop, p_trop * libm::powf(core::f32::consts::E, x))
            };
            table.pressure_pa[i] = p;
            table.temperature_k[i] = t;
            table.density_kg_m3[i] = p / (R_AIR_F32 * t);
        }
        table
    }

    /// The conditions the table was built for.
    pub fn conditions(&self) -> Conditions {
        self.conditions
    }

    /// Geopotential height of node `i`.
    fn node_gp(i: usize) -> f32 {
        TABLE_BASE_GP_M + TABLE_STEP_GP_M * i as f32
    }

    /// Interval index and offset into it for a geopotential height (clamped to the table).
    fn locate(h_gp: f32) -> (usize, f32) {
        let top = Self::node_gp(TABLE_LEN - 1);
        let h = clamp(h_gp, TABLE_BASE_GP_M, top);
        let pos = (h - TABLE_BASE_GP_M) / TABLE_STEP_GP_M;
        let mut i = pos as usize; // pos >= 0 here
        if i > TABLE_LEN - 2 {
            i = TABLE_LEN - 2;
        }
        (i, h - Self::node_gp(i))
    }

    /// Lapse rate over interval `i`, K per geopotential metre (zero in the isothermal layer).
    fn lapse(&self, i: usize) -> f32 {
        (self.temperature_k[i] - self.temperature_k[i + 1]) / TABLE_STEP_GP_M
    }

    /// Air at a geometric altitude, clamped to the table's range.
    pub fn at(&self, altitude_msl_m: f32) -> AirState<f32> {
        let z = clamp(altitude_msl_m, MIN_ALTITUDE_M as f32, MAX_ALTITUDE_M as f32);
        let h_gp = EARTH_RADIUS_F32 * z / (EARTH_RADIUS_F32 + z);
        let (i, dh) = Self::locate(h_gp);
        let t_i = self.temperature_k[i];
        let lapse = self.lapse(i);
        let t = t_i - lapse * dh;
        let p = if lapse > 1e-6 {
            // p = p_i (T / T_i)^n, with ln(T / T_i) small.
            self.pressure_pa[i] * exp_small(N_TROPO_F32 * ln_ratio(t, t_i))
        } else {
            self.pressure_pa[i] * exp_small(-G0_F32 * dh / (R_AIR_F32 * t_i))
        };
        AirState {
            pressure_pa: p,
            temperature_k: t,
            density_kg_m3: p / (R_AIR_F32 * t),
        }
    }

    /// Density at a geometric altitude, kg/m^3.
    pub fn density_kg_m3(&self, altitude_msl_m: f32) -> f32 {
        self.at(altitude_msl_m).density_kg_m3
    }

    /// Interval of a decreasing node array holding `x` (clamped to the table).
    fn bracket(nodes: &[f32; TABLE_LEN], x: f32) -> usize {
        // Nodes fall with height: the first node at or below `x` ends the interval.
        let below = nodes.partition_point(|&n| n > x);
        below.saturating_sub(1).min(TABLE_LEN - 2)
    }

    /// Geometric altitude from a geopotential height, clamped to the model's range.
    fn geometric_clamped(h_gp: f32) -> f32 {
        let z = EARTH_RADIUS_F32 * h_gp / (EARTH_RADIUS_F32 - h_gp);
        clamp(z, MIN_ALTITUDE_M as f32, MAX_ALTITUDE_M as f32)
    }

    /// Whether a pressure lies inside the table with `margin` (a share of the pressure) to
    /// spare at both ends: outside, [`Self::altitude_for_pressure`] clamps and reads no motion.
    pub fn covers(&self, pressure_pa: f32, margin: f32) -> bool {
        let bottom = self.pressure_pa[0];
        let top = self.pressure_pa[TABLE_LEN - 1];
        pressure_pa.is_finite()
            && pressure_pa <= bottom * (1.0 - margin)
            && pressure_pa >= top * (1.0 + margin)
    }

    /// The geometric altitude where the pressure is `pressure_pa`, clamped to the table's range
    /// at the bottom (its nodes start 500 m below the model's lowest altitude, so that a field at
    /// -500 m on a high-pressure day, or under a barometer that reads high, still reads its
    /// motion: clamped at -500 m the barometric altitude stood still there and the machine climbed
    /// unseen) and to the model's top.
    pub fn altitude_for_pressure(&self, pressure_pa: f32) -> f32 {
        let x = clamp(
            pressure_pa,
            self.pressure_pa[TABLE_LEN - 1],
            self.pressure_pa[0],
        );
        let i = Self::bracket(&self.pressure_pa, x);
        let t_i = self.temperature_k[i];
        let lapse = self.lapse(i);
        let ln_p = ln_ratio(x, self.pressure_pa[i]);
        let dh = if lapse > 1e-6 {
            let t = t_i * exp_small(ln_p / N_TROPO_F32);
            (t_i - t) / lapse
        } else {
            -R_AIR_F32 * t_i / G0_F32 * ln_p
        };
        let h_gp = Self::node_gp(i) + dh;
        let z = EARTH_RADIUS_F32 * h_gp / (EARTH_RADIUS_F32 - h_gp);
        clamp(z, TABLE_BASE_GP_M, MAX_ALTITUDE_M as f32)
    }

    /// The geometric altitude where the density is `density_kg_m3`, clamped to the model's range.
    pub fn altitude_for_density(&self, density_kg_m3: f32) -> f32 {
        let x = clamp(
            density_kg_m3,
            self.density_kg_m3[TABLE_LEN - 1],
            self.density_kg_m3[0],
        );
        let i = Self::bracket(&self.density_kg_m3, x);
        let t_i = self.temperature_k[i];
        let lapse = self.lapse(i);
        let ln_rho = ln_ratio(x, self.density_kg_m3[i]);
        let dh = if lapse > 1e-6 {
            let t = t_i * exp_small(ln_rho / (N_TROPO_F32 - 1.0));
            (t_i - t) / lapse
        } else {
            -R_AIR_F32 * t_i / G0_F32 * ln_rho
        };
        Self::geometric_clamped(Self::node_gp(i) + dh)
    }

    /// Density at the top of the model's range, kg/m^3: a ceiling needing less is above the model.
    pub fn top_density_kg_m3(&self) -> f32 {
        self.density_kg_m3(MAX_ALTITUDE_M as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Below the model's lowest altitude the barometric altitude keeps following the pressure
    /// down to the table's bottom (a -500 m field on a high-pressure day reads more than the
    /// -500 m pressure of a standard one).
    #[test]
    fn barometric_altitude_reads_below_the_lowest_field() {
        let t = AtmosphereTable::new(Conditions::STANDARD);
        let isa = Isa::new(Conditions::STANDARD);
        for z in [-500.0f64, -600.0, -800.0, -990.0] {
            let p = isa.at(z).pressure_pa;
            let back = f64::from(t.altitude_for_pressure(p as f32));
            assert!((back - z).abs() < 0.05, "{z} m read as {back} m");
        }
        let low = t.altitude_for_pressure(107_478.0);
        let lower = t.altitude_for_pressure(107_491.0);
        assert!(lower < low - 1.0, "{lower} against {low}");
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// ICAO / U.S. Standard Atmosphere 1976 values at geometric altitudes:
    /// (m, K, Pa, kg/m^3).
    const PUBLISHED: [(f64, f64, f64, f64); 7] = [
        (-500.0, 291.40, 107_478.0, 1.2849),
        (0.0, 288.15, 101_325.0, 1.2250),
        (1_000.0, 281.65, 89_876.0, 1.1117),
        (5_000.0, 255.68, 54_048.0, 0.736_43),
        (11_000.0, 216.77, 22_700.0, 0.364_80),
        (15_000.0, 216.65, 12_111.0, 0.194_76),
        (20_000.0, 216.65, 5_529.3, 0.088_910),
    ];

    #[test]
    fn exact_model_matches_published_isa() {
        let isa = Isa::standard();
        for (z, t, p, rho) in PUBLISHED {
            let air = isa.at(z);
            assert!(
                rel(air.temperature_k, t) < 2e-4,
                "T at {z}: {}",
                air.temperature_k
            );
            assert!(
                rel(air.pressure_pa, p) < 2e-4,
                "p at {z}: {}",
                air.pressure_pa
            );
            assert!(
                rel(air.density_kg_m3, rho) < 2e-4,
                "rho at {z}: {}",
                air.density_kg_m3
            );
        }
    }

    #[test]
    fn standard_constructor_agrees_with_general_one() {
        let a = Isa::standard();
        let b = Isa::new(Conditions::STANDARD);
        assert!(rel(a.p_trop, b.p_trop) < 1e-12);
        assert_eq!(a.t_trop, b.t_trop);
    }

    #[test]
    fn table_matches_published_isa() {
        let table = AtmosphereTable::new(Conditions::STANDARD);
        for (z, t, p, rho) in PUBLISHED {
            let air = table.at(z as f32);
            assert!(rel(air.temperature_k.into(), t) < 5e-4, "T at {z}");
            assert!(rel(air.pressure_pa.into(), p) < 5e-4, "p at {z}");
            assert!(rel(air.density_kg_m3.into(), rho) < 5e-4, "rho at {z}");
        }
    }

    /// The nodes, each by the closed form in `f32`, are the exact model's at their heights to
    /// within 1e-6 (a few units of `f32`'s last place: the power law multiplies the base's
    /// rounding by N = 5.26), over the extremes of the days.
    #[test]
    fn table_nodes_are_the_exact_model_s_to_a_few_f32_units() {
        for qnh in [85_000.0, 101_325.0, 110_000.0] {
            for dev in [-40.0, 0.0, 40.0] {
                let day = Conditions::new(qnh, dev).unwrap();
                let exact = Isa::new(day);
                let table = AtmosphereTable::new(day);
                for i in 0..TABLE_LEN {
                    let h = f64::from(AtmosphereTable::node_gp(i));
                    let e = exact.at_geopotential(h);
                    for (got, want) in [
                        (table.pressure_pa[i], e.pressure_pa),
                        (table.temperature_k[i], e.temperature_k),
                        (table.density_kg_m3[i], e.density_kg_m3),
                    ] {
                        assert!(
                            rel(got.into(), want) < 1e-6,
                            "{day:?}, node {i} ({h} m): {got} against {want}"
                        );
                    }
                }
            }
        }
        // The tropopause is a node, so no interval straddles the two laws.
        assert_eq!(
            (TROPOPAUSE_GP_M - f64::from(TABLE_BASE_GP_M)) % f64::from(TABLE_STEP_GP_M),
            0.0
        );
    }

    /// The firmware's table against the exact model over the whole range, every metre, on hot,
    /// cold, high- and low-pressure days: within 0.05 % (it is in fact within a few ppm).
    #[test]
    fn table_within_bound_over_the_whole_range() {
        let days = [
            Conditions::STANDARD,
            Conditions::new(101_325.0, 40.0).unwrap(),
            Conditions::new(101_325.0, -40.0).unwrap(),
            Conditions::new(96_000.0, 15.0).unwrap(),
            Conditions::new(104_000.0, -25.0).unwrap(),
        ];
        for day in days {
            let exact = Isa::new(day);
            let table = AtmosphereTable::new(day);
            let mut worst = 0.0f64;
            let mut z = MIN_ALTITUDE_M;
            while z <= MAX_ALTITUDE_M {
                let e = exact.at(z);
                let t = table.at(z as f32);
                worst = worst
                    .max(rel(t.pressure_pa.into(), e.pressure_pa))
                    .max(rel(t.temperature_k.into(), e.temperature_k))
                    .max(rel(t.density_kg_m3.into(), e.density_kg_m3));
                z += 1.0;
            }
            assert!(worst < 5e-4, "{day:?}: worst relative error {worst}");
            assert!(
                worst < 2e-5,
                "{day:?}: expected ppm-level accuracy, got {worst}"
            );
        }
    }

    #[test]
    fn inverses_round_trip() {
        for day in [
            Conditions::STANDARD,
            Conditions::new(99_000.0, 20.0).unwrap(),
        ] {
            let exact = Isa::new(day);
            let table = AtmosphereTable::new(day);
            let mut z = MIN_ALTITUDE_M;
            while z <= MAX_ALTITUDE_M {
                let air = exact.at(z);
                assert!((exact.altitude_for_pressure(air.pressure_pa) - z).abs() < 1e-6);
                assert!((exact.altitude_for_density(air.density_kg_m3) - z).abs() < 1e-6);
                let zp = table.altitude_for_pressure(air.pressure_pa as f32);
                let zr = table.altitude_for_density(air.density_kg_m3 as f32);
                assert!(
                    (f64::from(zp) - z).abs() < 0.1,
                    "pressure inverse at {z}: {zp}"
                );
                assert!(
                    (f64::from(zr) - z).abs() < 0.1,
                    "density inverse at {z}: {zr}"
                );
                z += 37.0;
            }
        }
    }

    #[test]
    fn table_lookups_clamp_and_never_produce_nan() {
        let table = AtmosphereTable::new(Conditions::STANDARD);
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1e9, 1e9] {
            let air = table.at(x);
            assert!(air.pressure_pa.is_finite() && air.density_kg_m3.is_finite());
            let z = table.altitude_for_pressure(x);
            assert!((TABLE_BASE_GP_M..=MAX_ALTITUDE_M as f32).contains(&z));
            let z = table.altitude_for_density(x);
            assert!((MIN_ALTITUDE_M as f32..=MAX_ALTITUDE_M as f32).contains(&z));
        }
    }

    #[test]
    fn baro_altitude_ignores_temperature() {
        // A hot day: the same pressure sits higher than the standard altimeter thinks.
        let hot = Isa::new(Conditions::new(P0_PA, 20.0).unwrap());
        let p = hot.at(3_000.0).pressure_pa;
        let indicated = baro_altitude_m(p, P0_PA);
        assert!(indicated < 3_000.0 && indicated > 2_750.0, "{indicated}");
        assert!((baro_altitude_m(P0_PA, P0_PA)).abs() < 1e-9);
    }

    #[test]
    fn density_altitude_of_a_hot_day_is_higher() {
        let hot = Isa::new(Conditions::new(P0_PA, 20.0).unwrap());
        let da = density_altitude_m(hot.density_kg_m3(1_000.0));
        // Rule of thumb: about 36 m per kelvin above ISA near sea level.
        assert!(da > 1_600.0 && da < 1_800.0, "{da}");
    }

    #[test]
    fn conditions_are_validated() {
        assert_eq!(
            Conditions::new(P0_PA, 41.0),
            Err(AtmosphereError::IsaDeviationOutOfRange)
        );
        assert_eq!(
            Conditions::new(f64::NAN, 0.0),
            Err(AtmosphereError::QnhOutOfRange)
        );
        assert_eq!(
            Conditions::new(50_000.0, 0.0),
            Err(AtmosphereError::QnhOutOfRange)
        );
    }

    #[test]
    fn density_models_agree_at_sea_level_and_fall_with_altitude() {
        for model in DensityModel::ALL {
            let profile = model.profile(Conditions::STANDARD);
            assert!(
                rel(profile.density_kg_m3(0.0), RHO0_KG_M3) < 1e-9,
                "{model:?}"
            );
            let mut last = profile.density_kg_m3(0.0);
            for k in 1..=40 {
                let rho = profile.density_kg_m3(k as f64 * 500.0);
                if model == DensityModel::Fixed {
                    assert_eq!(rho, last);
                } else {
                    assert!(rho <= last && rho >= 0.0, "{model:?} at {}", k * 500);
                }
                last = rho;
            }
            assert_eq!(DensityModel::from_name(model.name()), Some(model));
        }
        // The linear model meets the ISA at the tropopause.
        let lin = DensityModel::Linear.profile(Conditions::STANDARD);
        let z_trop = geometric_m(TROPOPAUSE_GP_M);
        assert!(
            rel(
                lin.density_kg_m3(z_trop),
                Isa::standard().density_kg_m3(z_trop)
            ) < 2e-3
        );
    }
}
