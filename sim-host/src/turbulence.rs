//! Gusts: Dryden turbulence with the MIL-F-8785C low-altitude intensities and scale lengths,
//! seeded so runs repeat.
//!
//! The spatial turbulence field is carried past the machine at its airspeed (Taylor's frozen
//! turbulence; at least 1 m/s, so a hover in calm air still sees gusts change). Each component
//! is a first-order Gauss-Markov process with the Dryden variance and correlation time `L / V`,
//! discretized exactly: `x' = a x + sigma sqrt(1 - a^2) n`, `a = exp(-dt V / L)`. That is the
//! Dryden longitudinal spectrum; for the lateral and vertical components, whose Dryden spectra
//! are second order, it keeps their variance and scale length but not the spectrum's shape near
//! `V / L` (noted in `docs/model.md`).

use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FT: f64 = 0.3048;

/// Gust intensity and scale lengths at a height above the ground (MIL-F-8785C, low altitude,
/// valid 10 to 1,000 ft; the height is clamped to that range, except that below 10 ft the
/// vertical gusts fade linearly to nothing at the surface, which stops vertical air motion).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrydenParams {
    /// Standard deviations along the mean wind, across it and vertical, m/s.
    pub sigma_m_s: [f64; 3],
    /// Scale lengths, same order, m.
    pub scale_m: [f64; 3],
}

/// The Dryden parameters for a wind speed at 20 ft (6.1 m; 7.7 m/s is "light", 15.4 m/s
/// "moderate", 23.2 m/s "severe") at a height above ground, m.
pub fn dryden_params(wind_20ft_m_s: f64, height_agl_m: f64) -> DrydenParams {
    let h_ft = (height_agl_m / FT).clamp(10.0, 1_000.0);
    let k = 0.177 + 0.000_823 * h_ft;
    let sigma_w = 0.1 * wind_20ft_m_s.abs();
    let surface = (height_agl_m / (10.0 * FT)).clamp(0.0, 1.0);
    let sigma_uv = sigma_w / k.powf(0.4);
    let l_uv = h_ft / k.powf(1.2) * FT;
    DrydenParams {
        sigma_m_s: [sigma_uv, sigma_uv, sigma_w * surface],
        scale_m: [l_uv, l_uv, h_ft * FT],
    }
}

/// The gust field seen by the machine.
#[derive(Clone, Debug)]
pub struct Dryden {
    wind_20ft_m_s: f64,
    /// Along-wind, cross-wind, vertical components now, m/s.
    state: [f64; 3],
    rng: ChaCha8Rng,
}

impl Dryden {
    /// Gusts of intensity `wind_20ft_m_s`, from their own seeded stream.
    pub fn new(wind_20ft_m_s: f64, seed: u64) -> Self {
        Self {
            wind_20ft_m_s,
            state: [0.0; 3],
            // A stream of its own: switching gusts on leaves the sensor noise as it was.
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x6475_7374_7321),
        }
    }

    /// Advances by `dt_s` at a height and airspeed; returns the gust in the inertial frame
    /// (east, north, up), m/s, with the along-wind axis along `mean_wind_m_s` (east in calm air).
    pub fn step(
        &mut self,
        dt_s: f64,
        height_agl_m: f64,
        airspeed_m_s: f64,
        mean_wind_m_s: [f64; 3],
    ) -> [f64; 3] {
        let p = dryden_params(self.wind_20ft_m_s, height_agl_m);
        let v = airspeed_m_s.abs().max(1.0);
        for i in 0..3 {
            let a = (-dt_s * v / p.scale_m[i]).exp();
            let n: f64 = StandardNormal.sample(&mut self.rng);
            self.state[i] = a * self.state[i] + p.sigma_m_s[i] * (1.0 - a * a).sqrt() * n;
        }
        let [e, nn, _] = mean_wind_m_s;
        let horizontal = (e * e + nn * nn).sqrt();
        let (ux, uy) = if horizontal > 1e-9 {
            (e / horizontal, nn / horizontal)
        } else {
            (1.0, 0.0)
        };
        let [u, s, w] = self.state;
        [u * ux - s * uy, u * uy + s * ux, w]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_altitude_parameters_follow_mil_f_8785c() {
        // At 1,000 ft the turbulence is isotropic with 1,000 ft scale lengths.
        let p = dryden_params(15.0, 1_000.0 * FT);
        assert!((p.sigma_m_s[0] - 1.5).abs() < 1e-9 && (p.sigma_m_s[2] - 1.5).abs() < 1e-9);
        assert!((p.scale_m[0] - 1_000.0 * FT).abs() < 1e-6);
        // Near the ground the horizontal gusts are stronger and longer than the vertical ones.
        let low = dryden_params(15.0, 10.0);
        assert!(low.sigma_m_s[0] > 1.5 * low.sigma_m_s[2]);
        assert!(low.scale_m[0] > 3.0 * low.scale_m[2]);
        let (ground, ten_ft) = (dryden_params(15.0, 0.0), dryden_params(15.0, 10.0 * FT));
        assert_eq!(ground.scale_m, ten_ft.scale_m);
        assert_eq!(ground.sigma_m_s[0], ten_ft.sigma_m_s[0]);
        assert_eq!(ground.sigma_m_s[2], 0.0);
        assert!((dryden_params(15.0, 5.0 * FT).sigma_m_s[2] - 0.75).abs() < 1e-12);
    }

    #[test]
    fn gusts_have_the_dryden_variance_and_correlation_time() {
        let (dt, h, v) = (0.01, 100.0, 20.0);
        let p = dryden_params(15.4, h);
        let mut d = Dryden::new(15.4, 7);
        let n = 1_000_000;
        let xs: Vec<[f64; 3]> = (0..n).map(|_| d.step(dt, h, v, [v, 0.0, 0.0])).collect();
        for axis in 0..3 {
            let mean = xs.iter().map(|x| x[axis]).sum::<f64>() / n as f64;
            let var = xs.iter().map(|x| (x[axis] - mean).powi(2)).sum::<f64>() / n as f64;
            let sigma = var.sqrt();
            assert!(
                (sigma / p.sigma_m_s[axis] - 1.0).abs() < 0.08,
                "axis {axis}: {sigma} vs {}",
                p.sigma_m_s[axis]
            );
            // Autocorrelation one correlation time L / V apart is 1/e.
            let lag = (p.scale_m[axis] / v / dt).round() as usize;
            let r = xs
                .windows(lag + 1)
                .step_by(7)
                .map(|w| (w[0][axis] - mean) * (w[lag][axis] - mean))
                .sum::<f64>()
                / xs.windows(lag + 1).step_by(7).count() as f64
                / var;
            assert!((r - (-1.0f64).exp()).abs() < 0.06, "axis {axis}: r = {r}");
        }
    }

    #[test]
    fn the_along_wind_axis_turns_with_the_wind_and_runs_repeat() {
        let mut a = Dryden::new(10.0, 3);
        let mut b = Dryden::new(10.0, 3);
        for _ in 0..100 {
            let x = a.step(0.01, 20.0, 5.0, [0.0, 5.0, 0.0]);
            let y = b.step(0.01, 20.0, 5.0, [0.0, 5.0, 0.0]);
            assert_eq!(x, y);
        }
        let g = a.step(0.01, 20.0, 5.0, [0.0, 5.0, 0.0]);
        // With the wind from the south, along-wind is north: the state's u lands on y.
        assert_eq!(g[1], a.state[0]);
        assert_eq!(g[0], -a.state[1]);
    }
}
