//! The wire protocol between the host and the flight controller (see `docs/wire-format.md`).
//!
//! A frame is `COBS(version || postcard(message) || crc32(version || postcard(message))) || 0x00`.
//! The CRC is CRC-32/ISO-HDLC (the zlib and Ethernet CRC), little-endian. Decoding is total:
//! every byte sequence gives a message or a [`WireError`], and [`StreamDecoder`] resynchronizes
//! on the next `0x00` after garbage or an overlong frame.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Protocol version carried in every frame; a frame of another version is refused.
pub const PROTOCOL_VERSION: u8 = 5;
/// Largest postcard body of any message, bytes.
pub const MAX_BODY_LEN: usize = 64;
/// Largest unencoded frame: version, body, CRC.
pub const MAX_RAW_LEN: usize = 1 + MAX_BODY_LEN + 4;
/// Largest encoded frame on the wire, including the delimiter.
pub const MAX_FRAME_LEN: usize = MAX_RAW_LEN + MAX_RAW_LEN / 254 + 2;

/// The CRC engine. The same CRC either way: on the board the byte-wise table (1 KiB, flash
/// counts), on the host slice-by-16 (16 KiB; the in-process loop checks four frames a step).
/// A `static`, not a `const`: a `const` is a copy at each use, and the board carried the
/// table twice (encode and decode), 1 KiB of flash for nothing.
#[cfg(target_os = "none")]
static CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
#[cfg(not(target_os = "none"))]
const CRC: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_ISO_HDLC);

/// Why bytes were not a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum WireError {
    /// The output buffer cannot hold the frame.
    BufferTooSmall,
    /// The message does not fit in [`MAX_BODY_LEN`] bytes.
    MessageTooLong,
    /// The COBS encoding is broken.
    Cobs,
    /// Fewer bytes than a version, an empty body and a CRC.
    TooShort,
    /// The CRC does not match the bytes.
    Crc,
    /// The frame is of another protocol version.
    Version(u8),
    /// The body is not a valid message.
    Body,
    /// The body has bytes after the message.
    TrailingBytes,
    /// More bytes arrived before a delimiter than any frame can have; they were dropped.
    Overflow,
    /// A frame whose CRC and version are good and whose message is of variant 1 (a command, or
    /// a reply) with a readable `seq`, but whose rest is not a message this end knows (a
    /// parameter or command of a newer protocol, a cut or padded body): a flight controller
    /// answers it `Rejected(Unsupported)` with that `seq`, so the host can tell refused from
    /// lost.
    Unsupported {
        /// The frame's sequence number.
        seq: u16,
    },
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BufferTooSmall => write!(f, "output buffer too small for the frame"),
            Self::MessageTooLong => write!(f, "message longer than {MAX_BODY_LEN} bytes"),
            Self::Cobs => write!(f, "broken COBS encoding"),
            Self::TooShort => write!(f, "frame too short"),
            Self::Crc => write!(f, "CRC mismatch"),
            Self::Version(v) => write!(f, "protocol version {v}, expected {PROTOCOL_VERSION}"),
            Self::Body => write!(f, "body is not a valid message"),
            Self::TrailingBytes => write!(f, "trailing bytes after the message"),
            Self::Overflow => write!(f, "frame longer than {MAX_FRAME_LEN} bytes"),
            Self::Unsupported { seq } => {
                write!(f, "command {seq} is not a message this end knows")
            }
        }
    }
}

/// Sensor readings of one control period, host to flight controller.
///
/// The fields are SI; on the wire they travel as the counts of typical flight-controller
/// sensors ([`counts`]), which postcard writes as varints: 25 to 27 bytes a frame instead of 46
/// to 48 as `f32`. So a decoded frame holds each reading rounded to its sensor's resolution
/// (an IMU at +-16 g and +-2000 deg/s, a barometer at 1/16 Pa and 0.01 K, millivolts), readings
/// beyond a sensor's range arrive at its full scale, and a NaN (a reading the host marks
/// invalid) arrives as NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "SensorCounts", into = "SensorCounts")]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SensorFrame {
    /// Time of the readings since boot, microseconds.
    pub time_us: u64,
    /// Barometric static pressure, Pa.
    pub baro_pressure_pa: f32,
    /// Barometer (air) temperature, K.
    pub baro_temperature_k: f32,
    /// Accelerometer specific force in body axes, m/s^2 (+9.8 up at rest).
    pub accel_m_s2: [f32; 3],
    /// Gyro rates about body axes, rad/s.
    pub gyro_rad_s: [f32; 3],
    /// Battery voltage, V.
    pub battery_v: f32,
}

/// The resolution of each reading of a [`SensorFrame`] on the wire: the value of one count.
pub mod counts {
    /// Barometric pressure, Pa per count (unsigned; 5 mm of altitude at sea level).
    pub const PRESSURE_PA: f32 = 1.0 / 16.0;
    /// Barometer temperature, K per count, counted from [`TEMPERATURE_ZERO_K`] (signed).
    pub const TEMPERATURE_K: f32 = 0.01;
    /// The temperature of count 0 (0 degC), K.
    pub const TEMPERATURE_ZERO_K: f32 = 273.15;
    /// Accelerometer, m/s^2 per count: 1/2048 g, an MPU-6000-class IMU at +-16 g.
    pub const ACCEL_M_S2: f32 = 9.806_65 / 2048.0;
    /// Gyro, rad/s per count: 1/16.4 deg/s, the same IMU at +-2000 deg/s.
    pub const GYRO_RAD_S: f32 = core::f32::consts::PI / 180.0 / 16.4;
    /// Battery voltage, V per count (millivolts, unsigned).
    pub const BATTERY_V: f32 = 0.001;
    /// The highest battery reading, V (65,534 counts): a pack above it reads it (the sensor
    /// saturates), so a reading there says only "at least this".
    pub const BATTERY_FULL_SCALE_V: f32 = 65_534.0 * BATTERY_V;
}

/// A [`SensorFrame`] as it travels: counts, each the reading over its [`counts`] resolution,
/// rounded to nearest and held at the type's range; the largest value of each unsigned count
/// and the smallest of each signed one mean "invalid" (NaN).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct SensorCounts {
    time_us: u64,
    pressure: u32,
    temperature: i16,
    accel: [i16; 3],
    gyro: [i16; 3],
    battery: u16,
}

/// `q` rounded half away from zero, as `libm::roundf` rounds it, for the counts: the same
/// value for every input but the sign of a zero, which the counts' integer conversion drops.
/// Below 2^23 the conversion truncates exactly and the remainder, exact too, decides; beyond
/// it every `f32` is whole (and infinities and NaN pass through). `libm`'s, through its own
/// software truncation, was 2.6 % of the host's closed-loop instructions.
#[inline]
fn round_count(q: f32) -> f32 {
    if q < 8_388_608.0 && q > -8_388_608.0 {
        let t = q as i32 as f32;
        let r = q - t;
        if r >= 0.5 {
            t + 1.0
        } else if r <= -0.5 {
            t - 1.0
        } else {
            t
        }
    } else {
        q
    }
}

fn signed_count(value: f32, lsb: f32) -> i16 {
    if value.is_nan() {
        return i16::MIN;
    }
    // `as` saturates (infinities included); i16::MIN stays reserved for NaN.
    (round_count(value / lsb) as i16).max(-i16::MAX)
}

fn signed_value(count: i16, lsb: f32) -> f32 {
    if count == i16::MIN {
        f32::NAN
    } else {
        f32::from(count) * lsb
    }
}

fn unsigned_count(value: f32, lsb: f32, invalid: u32) -> u32 {
    if value.is_nan() {
        return invalid;
    }
    (round_count(value / lsb) as u32).min(invalid - 1)
}

fn unsigned_value(count: u32, lsb: f32, invalid: u32) -> f32 {
    if count == invalid {
        f32::NAN
    } else {
        // Exact for every count below 2^24; pressure counts stay below 2^21 up to 131 kPa.
        count as f32 * lsb
    }
}

impl From<SensorFrame> for SensorCounts {
    fn from(f: SensorFrame) -> Self {
        let [ax, ay, az] = f.accel_m_s2.map(|a| signed_count(a, counts::ACCEL_M_S2));
        let [gx, gy, gz] = f.gyro_rad_s.map(|g| signed_count(g, counts::GYRO_RAD_S));
        let battery = unsigned_count(f.battery_v, counts::BATTERY_V, u32::from(u16::MAX));
        Self {
            time_us: f.time_us,
            pressure: unsigned_count(f.baro_pressure_pa, counts::PRESSURE_PA, u32::MAX),
            temperature: signed_count(
                f.baro_temperature_k - counts::TEMPERATURE_ZERO_K,
                counts::TEMPERATURE_K,
            ),
            accel: [ax, ay, az],
            gyro: [gx, gy, gz],
            // Held below u16::MAX by `unsigned_count`, so the conversion never saturates.
            battery: u16::try_from(battery).unwrap_or(u16::MAX),
        }
    }
}

impl From<SensorCounts> for SensorFrame {
    fn from(c: SensorCounts) -> Self {
        Self {
            time_us: c.time_us,
            baro_pressure_pa: unsigned_value(c.pressure, counts::PRESSURE_PA, u32::MAX),
            baro_temperature_k: counts::TEMPERATURE_ZERO_K
                + signed_value(c.temperature, counts::TEMPERATURE_K),
            accel_m_s2: c.accel.map(|a| signed_value(a, counts::ACCEL_M_S2)),
            gyro_rad_s: c.gyro.map(|g| signed_value(g, counts::GYRO_RAD_S)),
            battery_v: unsigned_value(u32::from(c.battery), counts::BATTERY_V, u32::from(u16::MAX)),
        }
    }
}

impl SensorFrame {
    /// The frame as the other end decodes it: every reading at its sensor's resolution.
    pub fn quantized(self) -> Self {
        SensorCounts::from(self).into()
    }
}

/// A flight-controller parameter that commands can set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ParamId {
    /// Mass without payload, kg.
    MassKg,
    /// Payload mass, kg.
    PayloadKg,
    /// Thrust of one rotor at full command per unit density, N per kg/m^3.
    ThrustGain,
    /// Arm length, m.
    ArmLengthM,
    /// Moment of inertia about body x, kg m^2.
    InertiaXx,
    /// Moment of inertia about body y, kg m^2.
    InertiaYy,
    /// Moment of inertia about body z, kg m^2.
    InertiaZz,
    /// Rotor torque per unit thrust, m.
    YawArmM,
    /// Motor time constant, s.
    MotorTimeConstantS,
    /// Thrust/weight that defines the service ceiling.
    ServiceMargin,
    /// Sea-level pressure for the altimeter, Pa.
    QnhPa,
    /// Largest climb rate, m/s.
    MaxClimbRate,
    /// Largest descent rate, m/s.
    MaxDescentRate,
    /// Battery voltage at which full command gives the rated thrust, V.
    BatteryNominalV,
    /// Battery voltage below which the machine lands (and will not arm), V.
    BatteryCriticalV,
    /// Silence on the link after which the link counts as lost, s.
    LinkTimeoutS,
    /// How long a link-loss or baro failsafe holds altitude before landing, s.
    FailsafeHoldS,
    /// Altitude error to climb-rate gain, 1/s.
    AltitudeP,
    /// Climb-rate error to acceleration gain, 1/s.
    ClimbP,
    /// Climb-rate error integral gain, 1/s^2.
    ClimbI,
    /// Disk area of one rotor, m^2, for the induced-inflow compensation (0 switches it off).
    DiskAreaM2,
    /// A brushless motor's load at sea-level density and full command (dimensionless; 0: the
    /// speed is proportional to the voltage).
    MotorLoad,
    /// A brushless motor's no-load drop `I_0 R` over the nominal battery voltage.
    NoLoadShare,
}

impl ParamId {
    /// Every parameter, in wire order.
    pub const ALL: [ParamId; 23] = [
        ParamId::MassKg,
        ParamId::PayloadKg,
        ParamId::ThrustGain,
        ParamId::ArmLengthM,
        ParamId::InertiaXx,
        ParamId::InertiaYy,
        ParamId::InertiaZz,
        ParamId::YawArmM,
        ParamId::MotorTimeConstantS,
        ParamId::ServiceMargin,
        ParamId::QnhPa,
        ParamId::MaxClimbRate,
        ParamId::MaxDescentRate,
        ParamId::BatteryNominalV,
        ParamId::BatteryCriticalV,
        ParamId::LinkTimeoutS,
        ParamId::FailsafeHoldS,
        ParamId::AltitudeP,
        ParamId::ClimbP,
        ParamId::ClimbI,
        ParamId::DiskAreaM2,
        ParamId::MotorLoad,
        ParamId::NoLoadShare,
    ];

    /// The parameter's row of [`PARAMS`].
    pub fn spec(self) -> &'static ParamSpec {
        match PARAMS.get(self as usize) {
            Some(spec) => spec,
            None => &PARAMS[0],
        }
    }

    /// The parameter's range and whether it may change in flight (from [`LIMITS`]: what the
    /// flight controller reads, without the names and docs of [`PARAMS`]).
    pub fn limits(self) -> ParamLimits {
        match LIMITS.get(self as usize) {
            Some(limits) => *limits,
            None => LIMITS[0],
        }
    }

    /// The parameter's name in `snake_case` (as scenario files and `--param` spell it).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The parameter with a [`ParamId::name`].
    pub fn from_name(name: &str) -> Option<ParamId> {
        Self::ALL.iter().copied().find(|p| p.name() == name)
    }
}

/// One parameter's declaration: its name, unit, allowed range, whether it may change in
/// flight, and what it is. [`PARAMS`] is the only place these are written; the firmware's
/// `Params`, the host's scenario files and `--param`, and the table in `docs/wire-format.md`
/// read them from here (a test checks the document against it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamSpec {
    /// The parameter.
    pub id: ParamId,
    /// Its name in `snake_case`.
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// Smallest allowed value.
    pub min: f32,
    /// Largest allowed value.
    pub max: f32,
    /// Whether it may change while the machine is armed and flying. Those that may not (the
    /// vehicle model, the altimeter datum) are refused in flight with `NotOnGround`: a new mass,
    /// thrust gain or QNH in the air would change the thrust or the altitude the loop sees in
    /// one step. The ranges of those that may are ranges the loop stays stable over.
    pub in_flight: bool,
    /// What it is.
    pub doc: &'static str,
}

/// A parameter's range and whether it may change in flight ([`ParamSpec`] without its words).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamLimits {
    /// Smallest allowed value.
    pub min: f32,
    /// Largest allowed value.
    pub max: f32,
    /// Whether it may change while the machine is armed and flying.
    pub in_flight: bool,
}

/// [`PARAMS`] without the names, units and docs, computed from it at compile time: the flight
/// controller reads this, so its flash holds no text it never sends (1.3 kB).
pub const LIMITS: [ParamLimits; PARAMS.len()] = {
    let mut out = [ParamLimits {
        min: 0.0,
        max: 0.0,
        in_flight: false,
    }; PARAMS.len()];
    let mut i = 0;
    while i < PARAMS.len() {
        out[i] = ParamLimits {
            min: PARAMS[i].min,
            max: PARAMS[i].max,
            in_flight: PARAMS[i].in_flight,
        };
        i += 1;
    }
    out
};

const fn param(
    id: ParamId,
    name: &'static str,
    unit: &'static str,
    range: (f32, f32),
    in_flight: bool,
    doc: &'static str,
) -> ParamSpec {
    ParamSpec {
        id,
        name,
        unit,
        min: range.0,
        max: range.1,
        in_flight,
        doc,
    }
}

/// Every parameter, in wire order (the index is the `ParamId` variant).
pub const PARAMS: [ParamSpec; 23] = [
    param(
        ParamId::MassKg,
        "mass_kg",
        "kg",
        (0.05, 200.0),
        false,
        "mass without payload",
    ),
    param(
        ParamId::PayloadKg,
        "payload_kg",
        "kg",
        (0.0, 100.0),
        false,
        "payload mass",
    ),
    param(
        ParamId::ThrustGain,
        "thrust_gain",
        "N/(kg/m^3)",
        (1e-3, 1e5),
        false,
        "thrust of one rotor at full command per unit air density",
    ),
    param(
        ParamId::ArmLengthM,
        "arm_length_m",
        "m",
        (0.02, 5.0),
        false,
        "arm length, centre to rotor axis",
    ),
    param(
        ParamId::InertiaXx,
        "inertia_xx",
        "kg m^2",
        (1e-6, 100.0),
        false,
        "moment of inertia about body x",
    ),
    param(
        ParamId::InertiaYy,
        "inertia_yy",
        "kg m^2",
        (1e-6, 100.0),
        false,
        "moment of inertia about body y",
    ),
    param(
        ParamId::InertiaZz,
        "inertia_zz",
        "kg m^2",
        (1e-6, 100.0),
        false,
        "moment of inertia about body z",
    ),
    param(
        ParamId::YawArmM,
        "yaw_arm_m",
        "m",
        (1e-5, 1.0),
        false,
        "rotor reaction torque per unit thrust",
    ),
    param(
        ParamId::MotorTimeConstantS,
        "motor_time_constant_s",
        "s",
        (1e-3, 2.0),
        false,
        "motor speed time constant",
    ),
    param(
        ParamId::ServiceMargin,
        "service_margin",
        "",
        (1.01, 3.0),
        true,
        "thrust/weight that defines the service ceiling",
    ),
    param(
        ParamId::QnhPa,
        "qnh_pa",
        "Pa",
        (85_000.0, 110_000.0),
        false,
        "altimeter setting (sea-level pressure)",
    ),
    param(
        ParamId::MaxClimbRate,
        "max_climb_rate",
        "m/s",
        (0.2, 20.0),
        true,
        "largest climb rate",
    ),
    param(
        ParamId::MaxDescentRate,
        "max_descent_rate",
        "m/s",
        (0.5, 10.0),
        true,
        "largest descent rate (slower near the ground; at least the 0.5 m/s a landing is budgeted)",
    ),
    param(
        ParamId::BatteryNominalV,
        "battery_nominal_v",
        "V",
        (1.0, 100.0),
        false,
        "battery voltage at which full command gives the rated thrust",
    ),
    param(
        ParamId::BatteryCriticalV,
        "battery_critical_v",
        "V",
        (0.0, 100.0),
        true,
        "voltage below which the machine lands and will not arm",
    ),
    param(
        ParamId::LinkTimeoutS,
        "link_timeout_s",
        "s",
        (0.05, 10.0),
        true,
        "silence on the link after which the link counts as lost",
    ),
    param(
        ParamId::FailsafeHoldS,
        "failsafe_hold_s",
        "s",
        (0.0, 60.0),
        true,
        "how long a link-loss or barometer failsafe holds before landing",
    ),
    param(
        ParamId::AltitudeP,
        "altitude_p",
        "1/s",
        (0.05, 10.0),
        true,
        "altitude error to climb-rate gain",
    ),
    param(
        ParamId::ClimbP,
        "climb_p",
        "1/s",
        (1.0, 30.0),
        true,
        "climb-rate error to acceleration gain",
    ),
    param(
        ParamId::ClimbI,
        "climb_i",
        "1/s^2",
        (0.0, 30.0),
        true,
        "climb-rate error integral gain",
    ),
    param(
        ParamId::DiskAreaM2,
        "disk_area_m2",
        "m^2",
        (0.0, 10.0),
        false,
        "disk area of one rotor, for the inflow compensation (0: off)",
    ),
    param(
        ParamId::MotorLoad,
        "motor_load",
        "",
        (0.0, crate::airframe::MAX_MOTOR_LOAD as f32),
        false,
        "brushless motor's load 4 K_v^3 R c (V_nom - I_0 R) at sea level, c = rho0 C_Q A R_b^3 (0: speed proportional to voltage)",
    ),
    param(
        ParamId::NoLoadShare,
        "no_load_share",
        "",
        (0.0, crate::airframe::MAX_NO_LOAD_SHARE as f32),
        false,
        "brushless motor's no-load drop I_0 R over the nominal battery voltage",
    ),
];

/// A command, host to flight controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Command {
    /// Arm the motors (on the ground, disarmed).
    Arm,
    /// Take off and climb to an altitude above the take-off point, m.
    TakeOff {
        /// Target altitude above the take-off point, m.
        altitude_agl_m: f32,
    },
    /// Change the altitude setpoint in flight, m above the take-off point.
    SetAltitude {
        /// New target altitude above the take-off point, m.
        altitude_agl_m: f32,
    },
    /// Descend and land where it is.
    Land,
    /// Stop the motors (only on the ground).
    Disarm,
    /// Set a parameter.
    SetParam {
        /// Which parameter.
        param: ParamId,
        /// Its new value.
        value: f32,
    },
    /// Choose what runs the control loop (only while disarmed; added in version 4): `0`, the
    /// frames (lockstep: each sensor frame is answered by one actuator frame, and nothing
    /// happens between frames), or the board's own clock at `loop_hz` (50 to 2,000 Hz): sensor
    /// frames are taken as they come and not answered one by one; each tick of the clock that
    /// has a new one steps the controller on it and sends an actuator frame, and once the link
    /// has been silent for `link_timeout_s` every tick steps it without one (the link-loss
    /// failsafe, flown on the board's clock) and sends a frame too.
    Clock {
        /// Control-loop rate, Hz; 0 for lockstep.
        loop_hz: u16,
    },
}

/// A command with a sequence number that its reply echoes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CommandFrame {
    /// Chosen by the host; echoed in the reply.
    pub seq: u16,
    /// The command.
    pub command: Command,
}

/// Everything the host sends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum HostMessage {
    /// Sensor readings; answered by an [`ActuatorFrame`].
    Sensor(SensorFrame),
    /// A command; answered by a [`CommandReply`].
    Command(CommandFrame),
}

/// The flight controller's mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FlightMode {
    /// Motors off.
    Disarmed,
    /// Armed on the ground, motors idling, ceiling estimated.
    Preflight,
    /// Climbing to the take-off altitude.
    Takeoff,
    /// Holding the altitude setpoint.
    Hold,
    /// Descending to land.
    Land,
    /// A failsafe is flying the machine.
    Failsafe,
}

impl FlightMode {
    /// Every mode, in wire order.
    pub const ALL: [FlightMode; 6] = [
        FlightMode::Disarmed,
        FlightMode::Preflight,
        FlightMode::Takeoff,
        FlightMode::Hold,
        FlightMode::Land,
        FlightMode::Failsafe,
    ];

    /// Lower-case name for logs and tables.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Disarmed => "disarmed",
            Self::Preflight => "preflight",
            Self::Takeoff => "takeoff",
            Self::Hold => "hold",
            Self::Land => "land",
            Self::Failsafe => "failsafe",
        }
    }
}

/// Status flags of an [`ActuatorFrame`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status(pub u16);

impl Status {
    /// `ceiling_msl_m` holds an estimate.
    pub const CEILING_VALID: u16 = 1 << 0;
    /// The machine cannot lift its weight here.
    pub const CANNOT_LIFT: u16 = 1 << 1;
    /// The ceiling is above the atmosphere model's top; `ceiling_msl_m` is that top.
    pub const CEILING_ABOVE_MODEL: u16 = 1 << 2;
    /// The altitude setpoint was clamped below the service ceiling.
    pub const SETPOINT_CLAMPED: u16 = 1 << 3;
    /// The collective thrust hit its limit.
    pub const THRUST_SATURATED: u16 = 1 << 4;
    /// On the ground (touchdown detected or not yet taken off).
    pub const ON_GROUND: u16 = 1 << 5;
    /// Sensor data was refused as implausible.
    pub const SENSOR_REJECTED: u16 = 1 << 6;
    /// The link timed out.
    pub const LINK_LOST: u16 = 1 << 7;
    /// The barometer is judged failed.
    pub const BARO_FAULT: u16 = 1 << 8;
    /// The battery is critically low.
    pub const BATTERY_CRITICAL: u16 = 1 << 9;
    /// The sensor frame's `time_us` was older than the last one: the frame was refused.
    pub const TIME_REJECTED: u16 = 1 << 10;
    /// The machine tipped past 60 degrees for a second in flight (it cannot be flown back
    /// on a level attitude target): the motors were stopped, the flight terminated (added in
    /// version 3).
    pub const ATTITUDE_LOST: u16 = 1 << 11;
    /// This step ran without a sensor frame: the board's clock stepped the controller through a
    /// link silence longer than `link_timeout_s` (added in version 4).
    pub const SENSORLESS: u16 = 1 << 12;
    /// The IMU failsafe: every frame's IMU reading was implausible for half a second in flight,
    /// and the controller lands at once, its attitude held on its trim (bit added within
    /// version 5: a client that ignores it loses nothing it relied on).
    pub const IMU_LOST: u16 = 1 << 13;

    /// Whether every bit of `flag` is set.
    pub fn has(&self, flag: u16) -> bool {
        self.0 & flag == flag
    }

    /// Sets or clears `flag`.
    pub fn set(&mut self, flag: u16, on: bool) {
        if on {
            self.0 |= flag;
        } else {
            self.0 &= !flag;
        }
    }
}

/// The flight controller's answer to a sensor frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ActuatorFrame {
    /// `time_us` of the sensor frame this answers.
    pub time_us: u64,
    /// Motor commands, 0 (off) to 1 (full control voltage), rotors 1 to 4.
    pub motor: [f32; 4],
    /// Flight mode after this step.
    pub mode: FlightMode,
    /// Estimated altitude above mean sea level, m.
    pub altitude_msl_m: f32,
    /// Estimated climb rate, m/s.
    pub climb_rate_m_s: f32,
    /// Latest ceiling estimate above mean sea level, m (see the status flags).
    pub ceiling_msl_m: f32,
    /// Its standard deviation, whole metres, saturating at 65,535 (added in version 5): the
    /// hover-thrust estimator's uncertainty of the mass, gusts included, and 1 % for what no
    /// sensor shows (a battery reading 0.05 V off moves the thrust model 0.9 %); 0 without an
    /// estimate.
    pub ceiling_sigma_m: u16,
    /// Status flags.
    pub status: Status,
    /// The board's clock when the step began, us since reset (added in version 4); 0 in
    /// lockstep. On its own clock the board steps on ticks `1e6 / loop_hz` us apart, so
    /// `board_time_us` modulo that period is how late the step began: its loop jitter.
    pub board_time_us: u64,
}

/// Why a command was refused; the state is unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum RejectReason {
    /// The command needs the machine armed.
    NotArmed,
    /// The command needs the machine disarmed.
    NotDisarmed,
    /// The command needs the machine in flight.
    NotFlying,
    /// The command needs the machine on the ground.
    NotOnGround,
    /// The machine cannot lift its weight here.
    CannotLift,
    /// A value is out of its allowed range.
    OutOfRange,
    /// No valid sensor data yet.
    SensorsNotReady,
    /// A failsafe is active.
    FailsafeActive,
    /// The battery is too low.
    BatteryLow,
    /// The battery voltage is above the airframe's range (a pack of more cells than the
    /// airframe's, or a wrong reading): the thrust would be beyond what the controller models.
    BatteryHigh,
    /// The command is not one this flight controller knows (a newer protocol's parameter or
    /// command, or a malformed body): nothing was done.
    Unsupported,
}

/// Accepted or refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Outcome {
    /// Done.
    Accepted,
    /// Refused, with the reason.
    Rejected(RejectReason),
}

/// The answer to a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CommandReply {
    /// The command's sequence number.
    pub seq: u16,
    /// What became of it.
    pub outcome: Outcome,
}

/// Everything the flight controller sends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FirmwareMessage {
    /// Answer to a sensor frame.
    Actuator(ActuatorFrame),
    /// Answer to a command.
    Reply(CommandReply),
    /// Sent once after reset, when the controller is ready for its first frame (bytes sent
    /// before it may be lost while the UART starts), with why it reset (added in version 4).
    Ready {
        /// The reset's cause, from the MCU's reset flags.
        reset_cause: ResetCause,
    },
}

/// Why the board last reset, from its reset flags (RCC_CSR on the STM32F4; added in version 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ResetCause {
    /// No flag set: QEMU's reset-flag register is a stub that reads 0.
    Unknown,
    /// Power on.
    PowerOn,
    /// The reset pin (a button, a debugger).
    Pin,
    /// The firmware asked for it.
    Software,
    /// The independent watchdog: the control loop stopped feeding it (hung).
    IndependentWatchdog,
    /// The window watchdog.
    WindowWatchdog,
    /// A low-power mode's reset.
    LowPower,
    /// The supply fell below the brown-out level.
    Brownout,
}

impl ResetCause {
    /// Every cause, in wire order.
    pub const ALL: [ResetCause; 8] = [
        ResetCause::Unknown,
        ResetCause::PowerOn,
        ResetCause::Pin,
        ResetCause::Software,
        ResetCause::IndependentWatchdog,
        ResetCause::WindowWatchdog,
        ResetCause::LowPower,
        ResetCause::Brownout,
    ];

    /// Its name in `snake_case`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::PowerOn => "power_on",
            Self::Pin => "pin",
            Self::Software => "software",
            Self::IndependentWatchdog => "independent_watchdog",
            Self::WindowWatchdog => "window_watchdog",
            Self::LowPower => "low_power",
            Self::Brownout => "brownout",
        }
    }
}

/// Encodes a message as one frame, delimiter included, into `out`; returns its length.
pub fn encode<T: Serialize>(message: &T, out: &mut [u8]) -> Result<usize, WireError> {
    // Every slice below is taken with `get`, so the encoder has no panic path (the firmware's
    // release binary is checked for one).
    let mut raw = [0u8; MAX_RAW_LEN];
    raw[0] = PROTOCOL_VERSION;
    let body = raw
        .get_mut(1..1 + MAX_BODY_LEN)
        .ok_or(WireError::MessageTooLong)?;
    let body_len = postcard::to_slice(message, body)
        .map_err(|_| WireError::MessageTooLong)?
        .len();
    frame_raw(&mut raw, body_len, out)
}

/// [`encode`] of a [`FirmwareMessage`], compiled in this crate: the firmware's one encoder.
/// The board is built for size (`--profile firmware`), and at that level postcard's varint
/// loop keeps an index check that the loop's bound makes dead (a panic path the `.ci/run`
/// check finds); this crate is built for speed there, where the loop is unrolled and the check
/// goes.
#[inline(never)]
pub fn encode_firmware_message(
    message: &FirmwareMessage,
    out: &mut [u8],
) -> Result<usize, WireError> {
    encode(message, out)
}

/// Frames body bytes as they stand (version, body, CRC, COBS, delimiter) into `out`, whatever
/// they hold: for clients and tests that send bodies no Rust type writes (a newer protocol's
/// command, a malformed one). Returns the frame's length.
pub fn encode_body(body: &[u8], out: &mut [u8]) -> Result<usize, WireError> {
    let mut raw = [0u8; MAX_RAW_LEN];
    raw[0] = PROTOCOL_VERSION;
    raw.get_mut(1..1 + body.len())
        .ok_or(WireError::MessageTooLong)?
        .copy_from_slice(body);
    frame_raw(&mut raw, body.len(), out)
}

/// Adds the CRC to `raw` (version and `body_len` body bytes) and writes the frame into `out`.
fn frame_raw(
    raw: &mut [u8; MAX_RAW_LEN],
    body_len: usize,
    out: &mut [u8],
) -> Result<usize, WireError> {
    let crc = CRC.checksum(raw.get(..1 + body_len).ok_or(WireError::MessageTooLong)?);
    raw.get_mut(1 + body_len..5 + body_len)
        .ok_or(WireError::MessageTooLong)?
        .copy_from_slice(&crc.to_le_bytes());
    let raw = raw.get(..5 + body_len).ok_or(WireError::MessageTooLong)?;
    if out.len() < crate::stuffing::max_encoded_len(raw.len()) + 1 {
        return Err(WireError::BufferTooSmall);
    }
    let n = crate::stuffing::encode(raw, out).ok_or(WireError::BufferTooSmall)?;
    *out.get_mut(n).ok_or(WireError::BufferTooSmall)? = 0;
    Ok(n + 1)
}

/// Decodes one frame given without its delimiter.
pub fn decode<T: DeserializeOwned>(frame: &[u8]) -> Result<T, WireError> {
    let mut raw = [0u8; MAX_RAW_LEN];
    if frame.len() > MAX_FRAME_LEN - 1 {
        return Err(WireError::Overflow);
    }
    // A zero in the frame is refused by the decoder (a valid frame has none).
    let n = crate::stuffing::decode(frame, &mut raw).ok_or(WireError::Cobs)?;
    let raw = raw.get(..n).ok_or(WireError::Cobs)?;
    let (data, crc) = match raw.split_last_chunk::<4>() {
        Some((data, crc)) if n >= 6 => (data, u32::from_le_bytes(*crc)),
        _ => return Err(WireError::TooShort),
    };
    if CRC.checksum(data) != crc {
        return Err(WireError::Crc);
    }
    let (version, body) = data.split_first().ok_or(WireError::TooShort)?;
    if *version != PROTOCOL_VERSION {
        return Err(WireError::Version(*version));
    }
    let undecodable = |fallback: WireError| match seq_of_variant_1(body) {
        Some(seq) => WireError::Unsupported { seq },
        None => fallback,
    };
    let (message, rest) =
        postcard::take_from_bytes(body).map_err(|_| undecodable(WireError::Body))?;
    if !rest.is_empty() {
        return Err(undecodable(WireError::TrailingBytes));
    }
    Ok(message)
}

/// The `seq` of a body of variant 1 (`HostMessage::Command`, `FirmwareMessage::Reply`): the
/// variant index, then `seq` as a LEB128 varint of at most three bytes.
fn seq_of_variant_1(body: &[u8]) -> Option<u16> {
    let (variant, rest) = body.split_first()?;
    if *variant != 1 {
        return None;
    }
    let mut seq: u32 = 0;
    for (i, b) in rest.iter().take(3).enumerate() {
        seq |= u32::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return u16::try_from(seq).ok();
        }
    }
    None
}

/// Splits a byte stream into frames and decodes them, without allocating.
///
/// Bytes accumulate until a `0x00`; an empty frame (two delimiters in a row) is skipped
/// silently, anything else yields a message or an error. A frame longer than
/// [`MAX_FRAME_LEN`] is dropped and reported once, at its delimiter.
#[derive(Clone, Debug, Default)]
pub struct StreamDecoder {
    buf: heapless::Vec<u8, MAX_FRAME_LEN>,
    overflowed: bool,
}

impl StreamDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: heapless::Vec::new(),
            overflowed: false,
        }
    }

    /// Feeds one byte; at a delimiter, returns the frame's message or error.
    pub fn push<T: DeserializeOwned>(&mut self, byte: u8) -> Option<Result<T, WireError>> {
        // The byte path of a UART interrupt or poll: kept apart from `push_until_frame`, which
        // costs some 75 instructions more per byte on the Cortex-M4; a property test keeps the two
        // equal on any bytes.
        if byte != 0 {
            if !self.overflowed && self.buf.push(byte).is_err() {
                self.overflowed = true;
                self.buf.clear();
            }
            return None;
        }
        self.end_frame()
    }

    /// At a delimiter: the frame's message or error, and a fresh buffer.
    fn end_frame<T: DeserializeOwned>(&mut self) -> Option<Result<T, WireError>> {
        let result = if self.overflowed {
            Some(Err(WireError::Overflow))
        } else if self.buf.is_empty() {
            None
        } else {
            Some(decode(&self.buf))
        };
        self.buf.clear();
        self.overflowed = false;
        result
    }

    /// Feeds bytes up to and including the first delimiter among them: returns how many were
    /// taken and, if a delimiter ended a frame, its message or error. The same as [`push`] byte
    /// by byte (property-tested), for callers that have many bytes at once (a link in the same process, a DMA
    /// buffer).
    ///
    /// [`push`]: StreamDecoder::push
    pub fn push_until_frame<T: DeserializeOwned>(
        &mut self,
        bytes: &[u8],
    ) -> (usize, Option<Result<T, WireError>>) {
        let end = bytes.iter().position(|&b| b == 0);
        let body = bytes.get(..end.unwrap_or(bytes.len())).unwrap_or(&[]);
        if !self.overflowed && self.buf.extend_from_slice(body).is_err() {
            self.overflowed = true;
            self.buf.clear();
        }
        let Some(end) = end else {
            return (bytes.len(), None);
        };
        (end + 1, self.end_frame())
    }

    /// Bytes waiting for a delimiter.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}

#[cfg(test)]
mod tests {
    /// The counts' rounding is `libm::roundf`'s on any `f32` (zero's sign aside), and so are
    /// the counts, signed and unsigned.
    mod rounding {
        use super::super::{round_count, signed_count, unsigned_count};
        use proptest::prelude::*;

        fn same(x: f32) {
            let (a, b) = (round_count(x), libm::roundf(x));
            assert!(
                a == b || (a.is_nan() && b.is_nan()),
                "{x:e}: {a:e} against {b:e}"
            );
            assert_eq!(a as i16, b as i16, "{x:e}");
            assert_eq!(a as u32, b as u32, "{x:e}");
        }

        #[test]
        fn at_the_edges() {
            for x in [
                0.0f32,
                -0.0,
                0.5,
                -0.5,
                1.5,
                -1.5,
                2.5,
                0.49999997,
                -0.49999997,
                8_388_607.5,
                -8_388_607.5,
                8_388_608.0,
                16_777_217.0,
                f32::MAX,
                f32::MIN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NAN,
                f32::MIN_POSITIVE,
                32_767.5,
                -32_767.5,
                65_535.5,
            ] {
                same(x);
                same(f32::from_bits(x.to_bits().wrapping_add(1)));
                same(f32::from_bits(x.to_bits().wrapping_sub(1)));
            }
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(200_000))]
            #[test]
            fn on_any_bits(bits in any::<u32>()) {
                same(f32::from_bits(bits));
            }

            #[test]
            fn near_the_counts(x in -70_000.0f32..70_000.0, lsb in 1e-3f32..10.0) {
                same(x);
                same(x / lsb);
                let a = signed_count(x, lsb);
                let b = if (x / lsb).is_nan() { i16::MIN } else { (libm::roundf(x / lsb) as i16).max(-i16::MAX) };
                prop_assert_eq!(a, b);
                let a = unsigned_count(x, lsb, 0xFFFF);
                let b = (libm::roundf(x / lsb) as u32).min(0xFFFE);
                prop_assert_eq!(a, b);
            }
        }
    }

    use super::*;

    extern crate std;
    use std::vec::Vec;

    fn sensor() -> SensorFrame {
        SensorFrame {
            time_us: 1_000,
            baro_pressure_pa: 101_325.0,
            baro_temperature_k: 288.15,
            accel_m_s2: [0.0, 0.0, 9.806_65],
            gyro_rad_s: [0.0, 0.0, 0.0],
            battery_v: 11.1,
        }
    }

    fn actuator() -> ActuatorFrame {
        ActuatorFrame {
            time_us: 1_000,
            motor: [0.5, 0.5, 0.5, 0.5],
            mode: FlightMode::Hold,
            altitude_msl_m: 10.0,
            climb_rate_m_s: 0.0,
            ceiling_msl_m: 4_500.0,
            ceiling_sigma_m: 120,
            status: Status(Status::CEILING_VALID),
            board_time_us: 0,
        }
    }

    fn all_messages() -> Vec<(HostMessage, FirmwareMessage)> {
        let commands = [
            Command::Arm,
            Command::TakeOff {
                altitude_agl_m: 10.0,
            },
            Command::SetAltitude {
                altitude_agl_m: 25.5,
            },
            Command::Land,
            Command::Disarm,
            Command::SetParam {
                param: ParamId::PayloadKg,
                value: 0.75,
            },
            Command::Clock { loop_hz: 1_000 },
        ];
        let mut v = Vec::new();
        v.push((
            HostMessage::Sensor(sensor()),
            FirmwareMessage::Actuator(actuator()),
        ));
        for (i, c) in commands.into_iter().enumerate() {
            v.push((
                HostMessage::Command(CommandFrame {
                    seq: i as u16,
                    command: c,
                }),
                FirmwareMessage::Reply(CommandReply {
                    seq: i as u16,
                    outcome: Outcome::Rejected(RejectReason::OutOfRange),
                }),
            ));
        }
        v
    }

    fn frame_of<T: Serialize>(m: &T) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode(m, &mut out).unwrap();
        out[..n].to_vec()
    }

    #[test]
    fn every_message_round_trips_and_fits() {
        for (h, f) in all_messages() {
            let bytes = frame_of(&h);
            assert!(bytes.len() <= MAX_FRAME_LEN);
            assert_eq!(*bytes.last().unwrap(), 0);
            assert!(!bytes[..bytes.len() - 1].contains(&0));
            assert_eq!(decode::<HostMessage>(&bytes[..bytes.len() - 1]), Ok(h));
            let bytes = frame_of(&f);
            assert_eq!(decode::<FirmwareMessage>(&bytes[..bytes.len() - 1]), Ok(f));
        }
    }

    /// Golden bytes: these pin the wire format of `docs/wire-format.md`. A change here is a
    /// protocol change and needs a new `PROTOCOL_VERSION`.
    #[test]
    fn golden_bytes() {
        let arm = frame_of(&HostMessage::Command(CommandFrame {
            seq: 7,
            command: Command::Arm,
        }));
        assert_eq!(arm, GOLDEN_ARM);
        let sensor = frame_of(&HostMessage::Sensor(sensor()));
        assert_eq!(sensor, GOLDEN_SENSOR);
        let reply = frame_of(&FirmwareMessage::Reply(CommandReply {
            seq: 300,
            outcome: Outcome::Rejected(RejectReason::CannotLift),
        }));
        assert_eq!(reply, GOLDEN_REPLY);
    }

    /// The actuator frame's golden bytes of `docs/wire-format.md`.
    #[test]
    fn golden_actuator_bytes() {
        let a = frame_of(&FirmwareMessage::Actuator(actuator()));
        assert_eq!(a, GOLDEN_ACTUATOR, "{a:02x?}");
    }

    const GOLDEN_ACTUATOR: &[u8] = &[
        0x02, 0x05, 0x03, 0xe8, 0x07, 0x01, 0x01, 0x02, 0x3f, 0x01, 0x01, 0x02, 0x3f, 0x01, 0x01,
        0x02, 0x3f, 0x01, 0x01, 0x03, 0x3f, 0x03, 0x01, 0x03, 0x20, 0x41, 0x01, 0x01, 0x01, 0x01,
        0x06, 0xa0, 0x8c, 0x45, 0x78, 0x01, 0x05, 0x9b, 0x4e, 0xad, 0x49, 0x00,
    ];

    /// The frame sizes `docs/wire-format.md` gives: an actuator frame 41 to 62 bytes (the
    /// varints of `time_us`, of the ceiling's standard deviation, of the status bits defined
    /// and of `board_time_us`), 41 to 53 in lockstep (`board_time_us` 0), a sensor frame 18 to
    /// 47.
    #[test]
    fn frame_sizes_are_those_of_the_spec() {
        let mut a = actuator();
        a.time_us = 0;
        a.ceiling_sigma_m = 0;
        a.status = Status(0);
        assert_eq!(frame_of(&FirmwareMessage::Actuator(a)).len(), 41);
        a.time_us = u64::MAX;
        a.ceiling_sigma_m = u16::MAX;
        a.status = Status(0x1FFF);
        assert_eq!(frame_of(&FirmwareMessage::Actuator(a)).len(), 53);
        a.board_time_us = u64::MAX;
        assert_eq!(frame_of(&FirmwareMessage::Actuator(a)).len(), 62);
        let mut s = sensor();
        s.time_us = 0;
        s.baro_pressure_pa = 0.0;
        s.baro_temperature_k = counts::TEMPERATURE_ZERO_K;
        s.accel_m_s2 = [0.0; 3];
        s.battery_v = 0.0;
        assert_eq!(frame_of(&HostMessage::Sensor(s)).len(), 18);
        let widest = SensorFrame {
            time_us: u64::MAX,
            baro_pressure_pa: f32::NAN,
            baro_temperature_k: f32::NAN,
            accel_m_s2: [f32::NAN; 3],
            gyro_rad_s: [f32::NAN; 3],
            battery_v: f32::NAN,
        };
        assert_eq!(frame_of(&HostMessage::Sensor(widest)).len(), 47);
    }

    /// A varint with more bytes than it needs (`seq` 7 as `87 00`) is read as its value
    /// (postcard's reader is lenient; the CRC covers the bytes as sent); one longer than its
    /// type's widest (a `u16` in four bytes) is refused. `docs/wire-format.md` says so.
    #[test]
    fn non_canonical_varints_are_read_and_overlong_ones_refused() {
        let mut out = [0u8; MAX_FRAME_LEN];
        let arm7 = HostMessage::Command(CommandFrame {
            seq: 7,
            command: Command::Arm,
        });
        let n = encode_body(&[1, 0x87, 0x00, 0], &mut out).unwrap();
        assert_eq!(decode::<HostMessage>(&out[..n - 1]), Ok(arm7));
        let n = encode_body(&[1, 0x87, 0x80, 0x80, 0x00, 0], &mut out).unwrap();
        assert!(decode::<HostMessage>(&out[..n - 1]).is_err());
    }

    /// The count constants, bit for bit, as `docs/wire-format.md` gives them.
    #[test]
    fn count_constants_are_those_of_the_spec() {
        let doc = include_str!("../../docs/wire-format.md");
        let table = doc
            .split("<!-- counts:begin -->")
            .nth(1)
            .and_then(|t| t.split("<!-- counts:end -->").next())
            .expect("counts markers");
        for (name, value) in [
            ("PRESSURE_PA", counts::PRESSURE_PA),
            ("TEMPERATURE_K", counts::TEMPERATURE_K),
            ("TEMPERATURE_ZERO_K", counts::TEMPERATURE_ZERO_K),
            ("ACCEL_M_S2", counts::ACCEL_M_S2),
            ("GYRO_RAD_S", counts::GYRO_RAD_S),
            ("BATTERY_V", counts::BATTERY_V),
        ] {
            let row = std::format!("| `{name}` | `0x{:08x}` |", value.to_bits());
            assert!(table.contains(&row), "{row} not in the spec's table");
        }
    }

    const GOLDEN_ARM: &[u8] = &[0x04, 0x05, 0x01, 0x07, 0x05, 0xde, 0xd3, 0x19, 0x58, 0x00];
    const GOLDEN_SENSOR: &[u8] = &[
        0x02, 0x05, 0x08, 0xe8, 0x07, 0xd0, 0xf9, 0x62, 0xb8, 0x17, 0x01, 0x03, 0x80, 0x20, 0x01,
        0x01, 0x07, 0xdc, 0x56, 0x5e, 0x4f, 0x50, 0xf3, 0x00,
    ];
    const GOLDEN_REPLY: &[u8] = &[
        0x0b, 0x05, 0x01, 0xac, 0x02, 0x01, 0x04, 0x2b, 0x9e, 0x20, 0xc6, 0x00,
    ];
    const GOLDEN_CLOCK: &[u8] = &[
        0x0c, 0x05, 0x01, 0xac, 0x02, 0x06, 0xe8, 0x07, 0x95, 0x09, 0x98, 0x17, 0x00,
    ];

    /// The `Ready` frame of `docs/wire-format.md`, the first a board sends.
    const GOLDEN_READY: &[u8] = &[0x03, 0x05, 0x02, 0x05, 0x7b, 0x79, 0xbc, 0xcb, 0x00];

    #[test]
    fn golden_ready_bytes() {
        let r = frame_of(&FirmwareMessage::Ready {
            reset_cause: ResetCause::Unknown,
        });
        assert_eq!(r, GOLDEN_READY, "{r:02x?}");
        let doc = include_str!("../../docs/wire-format.md");
        let hex: std::vec::Vec<std::string::String> = GOLDEN_READY
            .iter()
            .map(|b| std::format!("{b:02x}"))
            .collect();
        assert!(doc.contains(&hex.join(" ")), "the spec's Ready frame");
    }

    /// The clock command's golden bytes (added in version 4).
    #[test]
    fn golden_clock_bytes() {
        let c = frame_of(&HostMessage::Command(CommandFrame {
            seq: 300,
            command: Command::Clock { loop_hz: 1_000 },
        }));
        assert_eq!(c, GOLDEN_CLOCK, "{c:02x?}");
    }

    /// The link budget of `BENCHMARKS.md`: the widest frames of a flight under 9.5 hours (every
    /// count at full scale, the `time_us` varint at 5 bytes, every status bit, the ceiling's
    /// standard deviation at its widest) make a lockstep round trip of 90 bytes, 1.03 ms at
    /// 921,600 baud with the firmware's 50 us: since version 5 it fits a 1 kHz loop only at
    /// 1,000,000 baud. A hovering round trip (71 bytes) fits at 921,600 with 15 % of the period
    /// to spare.
    #[test]
    fn lockstep_round_trips_against_a_1khz_loop() {
        let late = 34_000_000_000; // 9.4 h: below 2^35 us, a 5-byte varint
        let widest = HostMessage::Sensor(SensorFrame {
            time_us: late,
            baro_pressure_pa: f32::NAN,
            baro_temperature_k: 400.0,
            accel_m_s2: [-160.0, 160.0, -160.0],
            gyro_rad_s: [-35.0, 35.0, -35.0],
            battery_v: 25.2,
        });
        let mut answer = ActuatorFrame {
            time_us: late,
            motor: [0.93, 0.87, 0.91, 0.89],
            mode: FlightMode::Failsafe,
            altitude_msl_m: 4_321.5,
            climb_rate_m_s: -1.25,
            ceiling_msl_m: 5_678.9,
            ceiling_sigma_m: 65_535,
            status: Status(0x3FF),
            // In lockstep the board's clock is not sent (0, one byte).
            board_time_us: 0,
        };
        let line_s = |bytes: usize, baud: f64| bytes as f64 * 10.0 / baud + 50e-6; // 8N1
        let (up, down) = (
            frame_of(&widest).len(),
            frame_of(&FirmwareMessage::Actuator(answer)).len(),
        );
        assert!(up <= 42 && down <= 48, "{up} and {down} bytes");
        assert!(line_s(up + down, 1_000_000.0) < 1e-3);
        assert!(line_s(up + down, 921_600.0) < 1.03e-3);
        let hover = HostMessage::Sensor(SensorFrame {
            time_us: 120_000_000,
            baro_pressure_pa: 89_874.6,
            baro_temperature_k: 281.65,
            accel_m_s2: [0.12, -0.08, 9.83],
            gyro_rad_s: [0.01, -0.02, 0.003],
            battery_v: 11.4,
        });
        answer.time_us = 120_000_000;
        answer.mode = FlightMode::Hold;
        answer.ceiling_sigma_m = 450;
        answer.status = Status(Status::CEILING_VALID);
        let (up, down) = (
            frame_of(&hover).len(),
            frame_of(&FirmwareMessage::Actuator(answer)).len(),
        );
        assert!(up <= 28, "a hovering sensor frame is {up} bytes");
        assert!(
            line_s(up + down, 921_600.0) < 0.85e-3,
            "{up} + {down} bytes"
        );
    }

    #[test]
    fn corruption_is_detected() {
        let good = frame_of(&HostMessage::Sensor(sensor()));
        let body = &good[..good.len() - 1];
        // Every single-bit flip of every byte is refused (CRC-32 detects all of them).
        for i in 0..body.len() {
            for bit in 0..8 {
                let mut b = body.to_vec();
                b[i] ^= 1 << bit;
                assert!(decode::<HostMessage>(&b).is_err(), "byte {i} bit {bit}");
            }
        }
        // Every truncation is refused.
        for n in 0..body.len() {
            assert!(decode::<HostMessage>(&body[..n]).is_err(), "length {n}");
        }
    }

    #[test]
    fn wrong_version_is_named() {
        let mut raw = [0u8; 16];
        raw[0] = 9;
        let body = postcard::to_slice(
            &HostMessage::Command(CommandFrame {
                seq: 1,
                command: Command::Land,
            }),
            &mut raw[1..12],
        )
        .unwrap()
        .len();
        let crc = CRC.checksum(&raw[..1 + body]);
        raw[1 + body..5 + body].copy_from_slice(&crc.to_le_bytes());
        let mut enc = [0u8; 32];
        let n = cobs::encode(&raw[..5 + body], &mut enc);
        assert_eq!(decode::<HostMessage>(&enc[..n]), Err(WireError::Version(9)));
    }

    #[test]
    fn every_parameter_has_a_name_and_its_wire_index() {
        for (i, p) in ParamId::ALL.iter().enumerate() {
            assert_eq!(ParamId::from_name(p.name()), Some(*p));
            let mut buf = [0u8; 4];
            let bytes = postcard::to_slice(p, &mut buf).unwrap();
            assert_eq!(bytes, [i as u8], "{p:?}");
        }
        assert_eq!(ParamId::from_name("warp_factor"), None);
    }

    #[test]
    fn stream_decoder_resynchronizes_after_garbage() {
        let mut stream = Vec::new();
        stream.extend_from_slice(&[0x13, 0x37, 0xff, 0x00]); // garbage then a delimiter
        stream.extend(frame_of(&HostMessage::Sensor(sensor())));
        stream.extend(std::iter::repeat_n(0x55, 500)); // an overlong run
        stream.push(0);
        stream.push(0); // an empty frame
        stream.extend(frame_of(&HostMessage::Command(CommandFrame {
            seq: 3,
            command: Command::Land,
        })));
        let mut d = StreamDecoder::new();
        let out: Vec<Result<HostMessage, WireError>> =
            stream.iter().filter_map(|b| d.push(*b)).collect();
        assert_eq!(out.len(), 4, "{out:?}");
        assert!(out[0].is_err());
        assert_eq!(out[1], Ok(HostMessage::Sensor(sensor())));
        assert_eq!(out[2], Err(WireError::Overflow));
        assert!(matches!(
            out[3],
            Ok(HostMessage::Command(CommandFrame { seq: 3, .. }))
        ));
        assert_eq!(d.pending(), 0);
    }

    #[test]
    fn encode_refuses_a_small_buffer() {
        let mut out = [0u8; 8];
        assert_eq!(
            encode(&HostMessage::Sensor(sensor()), &mut out),
            Err(WireError::BufferTooSmall)
        );
    }

    #[test]
    fn status_flags() {
        let mut s = Status::default();
        s.set(Status::LINK_LOST, true);
        assert!(s.has(Status::LINK_LOST) && !s.has(Status::BARO_FAULT));
        s.set(Status::LINK_LOST, false);
        assert_eq!(s, Status(0));
    }
}
