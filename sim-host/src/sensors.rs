//! Sensor errors beyond white noise: a constant bias, a first-order lag and quantization to the
//! converter's resolution, per sensor. Applied as a real sensor does: the true value is lagged,
//! biased, noised, then quantized.

use aloft_shared::protocol::counts;

/// Bias, lag and resolution of each sensor (zero switches an effect off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorErrors {
    /// Barometer bias, Pa.
    pub baro_bias_pa: f64,
    /// Barometer resolution, Pa.
    pub baro_lsb_pa: f64,
    /// Barometer lag (conversion and filter), s.
    pub baro_lag_s: f64,
    /// Accelerometer bias per body axis, m/s^2.
    pub accel_bias_m_s2: [f64; 3],
    /// Accelerometer resolution, m/s^2.
    pub accel_lsb_m_s2: f64,
    /// Accelerometer and gyro lag (the IMU's digital low-pass filter), s.
    pub imu_lag_s: f64,
    /// Gyro bias per body axis, rad/s.
    pub gyro_bias_rad_s: [f64; 3],
    /// Gyro resolution, rad/s.
    pub gyro_lsb_rad_s: f64,
    /// Battery voltage bias, V.
    pub battery_bias_v: f64,
    /// Battery voltage resolution, V.
    pub battery_lsb_v: f64,
    /// Battery voltage lag (the divider's RC filter), s.
    pub battery_lag_s: f64,
}

impl SensorErrors {
    /// Ideal sensors (noise aside).
    pub const NONE: Self = Self {
        baro_bias_pa: 0.0,
        baro_lsb_pa: 0.0,
        baro_lag_s: 0.0,
        accel_bias_m_s2: [0.0; 3],
        accel_lsb_m_s2: 0.0,
        imu_lag_s: 0.0,
        gyro_bias_rad_s: [0.0; 3],
        gyro_lsb_rad_s: 0.0,
        battery_bias_v: 0.0,
        battery_lsb_v: 0.0,
        battery_lag_s: 0.0,
    };

    /// A flight controller's sensors as their datasheets give them: an MS5611 barometer at
    /// OSR 4096 (1.2 Pa resolution, some 9 ms conversion: 20 ms lag with its filter, 30 Pa, 2.5 m,
    /// of offset after soldering), a 16-bit IMU at +-16 g and +-2000 deg/s (4.8 mm/s^2 and
    /// 1.07 mrad/s per count, a 188 Hz low-pass filter: 1 ms lag) with turn-on biases of a few
    /// hundredths of m/s^2 and a few mrad/s,
    /// a 12-bit ADC over 0-25 V on the battery (6 mV) behind a 0.1 s RC filter, 50 mV off.
    /// The IMU's counts are those the wire carries (`protocol::counts`), so the wire adds no
    /// second rounding to them.
    pub const TYPICAL: Self = Self {
        baro_bias_pa: 30.0,
        baro_lsb_pa: 1.2,
        baro_lag_s: 0.02,
        accel_bias_m_s2: [0.04, -0.03, 0.06],
        accel_lsb_m_s2: counts::ACCEL_M_S2 as f64,
        imu_lag_s: 0.001,
        gyro_bias_rad_s: [0.002, -0.0015, 0.001],
        gyro_lsb_rad_s: counts::GYRO_RAD_S as f64,
        battery_bias_v: 0.05,
        battery_lsb_v: 0.0061,
        battery_lag_s: 0.1,
    };

    /// By name: `none` or `typical`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "none" => Some(Self::NONE),
            "typical" => Some(Self::TYPICAL),
            _ => None,
        }
    }
}

/// Rounds to the nearest multiple of the resolution (none when it is 0).
pub fn quantize(value: f64, lsb: f64) -> f64 {
    if lsb > 0.0 {
        (value / lsb).round() * lsb
    } else {
        value
    }
}

/// A first-order lag, `y' = (x - y) / tau`, stepped exactly for a held input.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lag {
    value: Option<f64>,
}

impl Lag {
    /// Steps toward `input` over `dt_s` with time constant `tau_s` (0: no lag); starts at the
    /// first input, as a sensor powered up at rest does.
    pub fn step(&mut self, input: f64, tau_s: f64, dt_s: f64) -> f64 {
        let y = match self.value {
            Some(y) if tau_s > 0.0 => y + (input - y) * (1.0 - (-dt_s / tau_s).exp()),
            _ => input,
        };
        self.value = Some(y);
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_lands_on_the_grid_within_half_a_count() {
        for k in 0..1_000 {
            let x = 101_325.0 + k as f64 * 0.37;
            let q = quantize(x, 1.2);
            assert!((q / 1.2 - (q / 1.2).round()).abs() < 1e-6);
            assert!((q - x).abs() <= 0.6 + 1e-9);
        }
        assert_eq!(quantize(3.3, 0.0), 3.3);
    }

    #[test]
    fn a_lag_answers_a_step_with_one_minus_e_to_the_minus_t_over_tau() {
        let mut lag = Lag::default();
        assert_eq!(lag.step(0.0, 0.1, 1e-3), 0.0);
        let mut y = 0.0;
        for _ in 0..100 {
            y = lag.step(1.0, 0.1, 1e-3);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{y}");
        let mut none = Lag::default();
        none.step(0.0, 0.0, 1e-3);
        assert_eq!(none.step(5.0, 0.0, 1e-3), 5.0);
    }
}
