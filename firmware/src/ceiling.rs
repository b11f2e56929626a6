//! The onboard ceiling estimator: before take-off, from the field's barometric pressure and air
//! temperature, the configured mass and the thrust model, how high the machine can climb.
//!
//! The day's atmosphere is inferred from the field reading and the altimeter setting (QNH):
//! with the ISA lapse rate, `T_sl = T_field (QNH / p_field)^(1/n)` gives the temperature
//! deviation and the field's true altitude; the ceiling is then where the density has fallen
//! to `m g / (4 k)` (thrust `T = rho k` per rotor at full command, eq. 5), read from the
//! atmosphere table without transcendental functions.

use crate::math::Bounds;
use aloft_shared::atmosphere::{
    AtmosphereTable, Conditions, ISA_DEV_RANGE_K, LAPSE_K_M, R_AIR_J_KG_K, T0_K,
};
use aloft_shared::ceiling::{Ceiling, Limit};

use crate::math::{clamp, sqrt};
use crate::params::Params;
use crate::thrust::ThrustModel;

/// Temperature fall from sea level to the tropopause, K (`L H_trop`).
const TROP_DROP_K: f32 = (LAPSE_K_M * aloft_shared::atmosphere::TROPOPAUSE_GP_M) as f32;
/// Exponent `g0 / (R L)` of the troposphere's pressure law.
const N_TROPO: f32 = (aloft_shared::G0_M_S2 / (R_AIR_J_KG_K * LAPSE_K_M)) as f32;

/// The estimate: the shared solver's result type in `f32` ([`Ceiling`], decided by the same
/// rule as the host's static solver), or `None` before a valid field reading.
pub type CeilingEstimate = Option<Ceiling<f32>>;

/// The field as the estimator inferred it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    /// Field elevation above mean sea level, m (true, temperature-corrected).
    pub elevation_m: f32,
    /// Inferred ISA temperature deviation, K.
    pub isa_dev_k: f32,
    /// Air density at the field, kg/m^3.
    pub density_kg_m3: f32,
    /// Collective command that hovers at the field (0 to 1; above 1 cannot lift).
    pub hover_command: f32,
}

/// The estimator: the day's atmosphere table and the latest estimate.
#[derive(Clone, Debug)]
pub struct CeilingEstimator {
    table: AtmosphereTable,
    /// Latest estimate.
    pub estimate: CeilingEstimate,
    /// The field of the latest estimate.
    pub field: Option<Field>,
    /// Standard deviation of the absolute ceiling, m (0 without an estimate).
    pub sigma_m: f32,
    /// The service ceiling for the configured mass (the model's top if above it), m; `None`
    /// without an estimate or where that mass does not meet the margin at the field. The
    /// guard flies under the lower of it and the refined one ([`Self::guard_service_msl_m`]).
    pub told_service_msl_m: Option<f32>,
}

/// Relative error of the mass, as the thrust model sees it, that no sensor shows, combined with
/// the hover estimator's: a battery reading 0.05 V off (the host's typical sensor errors) moves
/// the model's thrust 0.9 %, and the estimate refined at a 10,000 m field 70 m.
pub const UNSEEN_MASS_ERROR: f32 = 0.01;

impl Default for CeilingEstimator {
    fn default() -> Self {
        Self {
            table: AtmosphereTable::new(Conditions::STANDARD),
            estimate: None,
            field: None,
            sigma_m: 0.0,
            told_service_msl_m: None,
        }
    }
}

use crate::flight::local_gravity as gravity;

impl CeilingEstimator {
    /// Infers the day's atmosphere from a field reading and recomputes the estimate with the
    /// configured mass. `battery_factor` is the battery voltage over its nominal voltage (full
    /// command gives `battery_factor^2` of the rated thrust). This rebuilds the atmosphere table
    /// when the day changed (85 exact evaluations): call it on the ground, not per step.
    /// `mass_sigma` is the relative uncertainty of the mass (the hover estimator's), for
    /// [`Self::sigma_m`].
    pub fn preflight(
        &mut self,
        params: &Params,
        pressure_pa: f32,
        temperature_k: f32,
        battery_factor: f32,
        mass_sigma: f32,
    ) -> CeilingEstimate {
        if !aloft_shared::atmosphere::barometer_plausible(pressure_pa, temperature_k) {
            self.estimate = None;
            self.field = None;
            self.sigma_m = 0.0;
            self.told_service_msl_m = None;
            return self.estimate;
        }
        // Sea-level temperature of a standard-lapse atmosphere through (p, T) with this QNH.
        // Above the tropopause the lapse law does not hold: there the air is at the tropopause's
        // temperature, `T_sl - L H_trop`, and the field is above the tropopause when its
        // pressure is below the tropopause's of that day (a field at 12 km was put at 12.4 km).
        let mut t_sl = temperature_k * libm::powf(params.qnh_pa / pressure_pa, 1.0 / N_TROPO);
        let above = temperature_k + TROP_DROP_K;
        let p_trop = params.qnh_pa * libm::powf(temperature_k / above, N_TROPO);
        if pressure_pa < p_trop {
            t_sl = above;
        }
        let isa_dev = clamp(
            t_sl - T0_K as f32,
            ISA_DEV_RANGE_K.0 as f32,
            ISA_DEV_RANGE_K.1 as f32,
        );
        let qnh = clamp(params.qnh_pa, 85_000.0, 110_000.0);
        let conditions = Conditions {
            qnh_pa: f64::from(qnh),
            isa_dev_k: f64::from(isa_dev),
        };
        if self.table.conditions() != conditions {
            self.table = AtmosphereTable::new(conditions);
        }
        let elevation = self.table.altitude_for_pressure(pressure_pa);
        let rho_field = pressure_pa / (R_AIR_J_KG_K as f32 * temperature_k);
        let mass = params.total_mass_kg();
        let model = Self::model(params, battery_factor);
        // By the paper's law in the operations it always had, so that such a machine flies bit
        // for bit as before the brushless law.
        let hover = if model.is_paper() {
            let gain = params.thrust_gain * battery_factor * battery_factor;
            sqrt(mass * gravity(elevation) / (4.0 * gain * rho_field))
        } else {
            model.command_unclamped(0.25 * mass * gravity(elevation), rho_field)
        };
        let field = Field {
            elevation_m: elevation,
            isa_dev_k: isa_dev,
            density_kg_m3: rho_field,
            hover_command: hover,
        };
        self.field = Some(field);
        self.estimate = Some(self.solve(&field, &model, mass, params.service_margin));
        self.told_service_msl_m = self.ceilings_msl_m().and_then(|(_, service)| service);
        self.set_spread(&field, &model, mass, mass_sigma);
        self.estimate
    }

    /// The thrust model the estimate is made with: the parameters' gain and motor, and the
    /// battery's thrust factor.
    fn model(params: &Params, battery_factor: f32) -> ThrustModel {
        ThrustModel {
            gain: params.thrust_gain,
            battery_factor,
            motor_load: 0.0,
            no_load_share: 0.0,
        }
        .with_motor(params.motor_load, params.no_load_share)
    }

    /// Refines the estimate in flight with a measured effective mass (from the hover-thrust
    /// estimator) and its relative uncertainty, and the present battery; keeps the day inferred
    /// before take-off.
    pub fn refine(
        &mut self,
        params: &Params,
        mass_kg: f32,
        mass_sigma: f32,
        battery_factor: f32,
    ) -> CeilingEstimate {
        if let Some(field) = self.field {
            let model = Self::model(params, battery_factor);
            self.estimate = Some(self.solve(&field, &model, mass_kg, params.service_margin));
            self.set_spread(&field, &model, mass_kg, mass_sigma);
            let (told, margin) = (params.total_mass_kg(), params.service_margin);
            self.told_service_msl_m =
                (Self::thrust_to_weight(&field, &model, told) > margin).then(|| {
                    self.crossing(&model, field.elevation_m, told, margin)
                        .msl_or_top_m()
                });
        }
        self.estimate
    }

    /// The service ceiling the guard flies under, m: the lower of the refined estimate's and
    /// the configured mass's (`None` when either finds no margin). The refined one alone, in
    /// gusts at a 10,000 m field where the service ceiling is 96 m up, swung high enough for
    /// the guard to let a machine climb to 200 m (`fly --field-elevation 10000 --target-alt
    /// 200 --gusts 7.7 --seed 4`); the configured one alone trusts a payload told too light.
    /// A machine lighter than it was told is held to the ceiling of its told mass.
    pub fn guard_service_msl_m(&self) -> Option<f32> {
        let (_, refined) = self.ceilings_msl_m()?;
        Some(refined?.at_most(self.told_service_msl_m?))
    }

    /// The absolute ceiling's standard deviation, m: how far it falls for a machine one
    /// standard deviation heavier (the hover estimator's uncertainty and
    /// [`UNSEEN_MASS_ERROR`] combined). The ceiling goes with the logarithm of the mass (the
    /// density at the ceiling is proportional to it, eq. 5), so the heavier side is the wider
    /// one, and the one a guard must heed; it ends at the field.
    fn set_spread(&mut self, field: &Field, model: &ThrustModel, mass_kg: f32, mass_sigma: f32) {
        let Some(Ceiling::Reached { absolute, .. }) = self.estimate else {
            self.sigma_m = 0.0;
            return;
        };
        let absolute_msl_m = absolute.msl_or_top_m();
        let rel = sqrt(mass_sigma * mass_sigma + UNSEEN_MASS_ERROR * UNSEEN_MASS_ERROR);
        let heavier = self
            .crossing(model, field.elevation_m, mass_kg * (1.0 + rel), 1.0)
            .msl_or_top_m()
            .at_least(field.elevation_m);
        self.sigma_m = (absolute_msl_m - heavier).at_least(0.0);
    }

    /// The altitude where full thrust is `margin` times the weight, m (or above the model): the
    /// host's solver ([`aloft_shared::ceiling::crossing`]) on the day's table and
    /// the thrust model, in `f32`.
    fn crossing(&self, model: &ThrustModel, field_m: f32, mass_kg: f32, margin: f32) -> Limit<f32> {
        aloft_shared::ceiling::crossing(field_m, |h| {
            4.0 * model.rotor_max_n(self.table.density_kg_m3(h)) - margin * mass_kg * gravity(h)
        })
    }

    /// Full thrust over weight at the field.
    fn thrust_to_weight(field: &Field, model: &ThrustModel, mass_kg: f32) -> f32 {
        let weight = mass_kg * gravity(field.elevation_m);
        if model.is_paper() {
            let gain = model.gain * model.battery_factor * model.battery_factor;
            4.0 * gain * field.density_kg_m3 / weight
        } else {
            4.0 * model.rotor_max_n(field.density_kg_m3) / weight
        }
    }

    fn solve(&self, field: &Field, model: &ThrustModel, mass_kg: f32, margin: f32) -> Ceiling<f32> {
        let tw = Self::thrust_to_weight(field, model, mass_kg);
        Ceiling::decide(tw, margin, |m| {
            self.crossing(model, field.elevation_m, mass_kg, m)
        })
    }

    /// The day's atmosphere (QNH and the inferred temperature deviation) once a field reading
    /// gave it: the table that turns pressure into true (not pressure) altitude.
    pub fn day_table(&self) -> Option<&AtmosphereTable> {
        self.field.map(|_| &self.table)
    }

    /// Absolute and service ceiling above mean sea level, m (the model's top for one above
    /// it), if it can lift.
    pub fn ceilings_msl_m(&self) -> Option<(f32, Option<f32>)> {
        match self.estimate {
            Some(Ceiling::Reached {
                absolute, service, ..
            }) => Some((absolute.msl_or_top_m(), service.map(|s| s.msl_or_top_m()))),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aloft_shared::airframe::{F450_3S, FPV5_6S, LR7_6S, PAPER_LAB};
    use aloft_shared::atmosphere::{DensityModel, Isa};
    use aloft_shared::ceiling::CeilingQuery;

    fn truth(
        a: &aloft_shared::airframe::Airframe,
        payload: f64,
        field: f64,
        cond: Conditions,
    ) -> aloft_shared::ceiling::Ceiling {
        let d = DensityModel::Isa.profile(cond);
        CeilingQuery {
            airframe: a,
            mass_kg: a.mass_kg + payload,
            control_voltage_v: a.motor.max_voltage_v,
            field_elevation_m: field,
            density: &d,
            service_margin: 1.15,
        }
        .solve()
    }

    /// On both motor laws (the f450-3s with a 920 KV brushless motor as in
    /// `airframes/f450-3s-brushless.toml`, and with a stiffer one), over fields from -500 m to
    /// 12 km, days from ISA-40 to ISA+40 and QNH from 95 to 105 kPa.
    #[test]
    fn agrees_with_the_static_solver_across_fields_and_days() {
        let brushless = |r: f64, i0: f64| F450_3S.with_brushless(920.0, r, i0);
        let (b1, b2) = (brushless(0.248, 0.5), brushless(0.08, 1.0));
        let (mut cases, mut reached, mut services) = (0, 0, 0);
        for (a, payload) in [
            (&F450_3S, 0.0),
            (&F450_3S, 1.0),
            (&PAPER_LAB, 0.5),
            (&PAPER_LAB, 1.0),
            (&b1, 0.0),
            (&b1, 1.0),
            (&b2, 0.5),
            (&FPV5_6S, 0.0),
            (&FPV5_6S, 0.3),
            (&LR7_6S, 0.5),
        ] {
            // The whole grid of the envelope: fields from -500 m to 19,500 m (the top the
            // altimeter covers), ISA-40 to ISA+40, QNH 95 to 105 kPa.
            let fields = [
                -500.0, 0.0, 1_500.0, 4_000.0, 8_000.0, 11_500.0, 14_000.0, 17_000.0, 19_500.0,
            ];
            let days = [-40.0, 0.0, 40.0];
            let qnhs = [95_000.0, 101_325.0, 105_000.0];
            let grid = fields.into_iter().flat_map(|f| {
                days.into_iter()
                    .flat_map(move |d| qnhs.into_iter().map(move |q| (f, d, q)))
            });
            for (field, dev, qnh) in grid {
                {
                    let cond = Conditions::new(qnh, dev).unwrap();
                    let air = Isa::new(cond).at(field);
                    let mut params = Params::for_airframe(a);
                    params.payload_kg = payload as f32;
                    params.qnh_pa = qnh as f32;
                    let mut est = CeilingEstimator::default();
                    let got = est.preflight(
                        &params,
                        air.pressure_pa as f32,
                        air.temperature_k as f32,
                        1.0,
                        0.05,
                    );
                    let want = truth(a, payload, field, cond);
                    // The spread: the static solver's ceiling for a machine one standard
                    // deviation heavier (5 % and the unseen 1 %), less the estimate's.
                    let rel = (0.05f64.powi(2) + f64::from(UNSEEN_MASS_ERROR).powi(2)).sqrt();
                    let heavier = truth(a, payload + rel * (a.mass_kg + payload), field, cond);
                    if let (Some(Limit::Msl(h)), Some(Limit::Msl(h2))) =
                        (want.absolute(), heavier.absolute())
                    {
                        let spread = h - h2.max(field);
                        assert!(
                            (f64::from(est.sigma_m) - spread).abs() < 2.0 + 1e-3 * spread,
                            "field {field}: sigma {} vs {spread}",
                            est.sigma_m
                        );
                    }
                    let f = est.field.unwrap();
                    assert!(
                        (f.elevation_m - field as f32).abs() < 0.5,
                        "field {field}: {}",
                        f.elevation_m
                    );
                    assert!((f.isa_dev_k - dev as f32).abs() < 0.05);
                    match (got, want) {
                        (Some(Ceiling::CannotLift { .. }), c) => assert!(!c.can_lift(), "{c:?}"),
                        (
                            Some(Ceiling::Reached {
                                absolute, service, ..
                            }),
                            c,
                        ) => {
                            let same =
                                |got: Option<Limit<f32>>, want: Option<Limit>| match (got, want) {
                                    (Some(Limit::Msl(got)), Some(Limit::Msl(h))) => assert!(
                                        (f64::from(got) - h).abs() < 1.0 + 1e-4 * h,
                                        "field {field}, ISA{dev:+}, {qnh} Pa: {got} vs {h}"
                                    ),
                                    (Some(Limit::AboveModelTop), Some(Limit::AboveModelTop))
                                    | (None, None) => {}
                                    (got, want) => panic!(
                                        "field {field}, ISA{dev:+}, {qnh} Pa: {got:?} against \
                                     the solver's {want:?}"
                                    ),
                                };
                            same(Some(absolute), c.absolute());
                            same(service, c.service());
                            reached += 1;
                            services += usize::from(service.is_some());
                        }
                        (None, _) => panic!("no estimate"),
                    }
                    cases += 1;
                }
            }
        }
        // Every branch of the grid is reached: machines that climb, with and without a
        // service ceiling, and fields they cannot lift from.
        assert_eq!(cases, 10 * 9 * 3 * 3);
        assert!(
            reached > 400 && reached < cases,
            "{reached} of {cases} climb"
        );
        assert!(
            services > 300 && services < reached,
            "{services} with a service ceiling"
        );
    }

    /// The guard's service ceiling is the lower of the refined and the configured mass's: a
    /// machine measured lighter than it was told is held to its told mass's, one measured
    /// heavier to its own.
    #[test]
    fn the_guard_flies_under_the_lower_service_ceiling() {
        let mut params = Params::for_airframe(&F450_3S);
        params.payload_kg = 0.5;
        let air = Isa::new(Conditions::STANDARD).at(4_000.0);
        let mut est = CeilingEstimator::default();
        let (p, t) = (air.pressure_pa as f32, air.temperature_k as f32);
        est.preflight(&params, p, t, 1.0, 0.0);
        let told = est.told_service_msl_m.expect("a service ceiling");
        assert_eq!(est.guard_service_msl_m(), Some(told));
        let mass = params.total_mass_kg();
        est.refine(&params, 0.9 * mass, 0.01, 1.0);
        let (_, lighter) = est.ceilings_msl_m().unwrap();
        assert!(lighter.unwrap() > told + 100.0, "{lighter:?} vs {told}");
        assert!((est.told_service_msl_m.unwrap() - told).abs() < 0.5);
        assert_eq!(est.guard_service_msl_m(), est.told_service_msl_m);
        est.refine(&params, 1.1 * mass, 0.01, 1.0);
        let (_, heavier) = est.ceilings_msl_m().unwrap();
        assert!(heavier.unwrap() < told - 100.0);
        assert_eq!(est.guard_service_msl_m(), heavier);
        // Measured too heavy for the margin at the field: no service ceiling to fly under.
        est.refine(&params, 1.6 * mass, 0.01, 1.0);
        assert_eq!(est.guard_service_msl_m(), None);
    }

    #[test]
    fn bad_readings_give_no_estimate() {
        let mut est = CeilingEstimator::default();
        let p = Params::default();
        assert_eq!(est.preflight(&p, f32::NAN, 288.0, 1.0, 0.0), None);
        assert_eq!(est.preflight(&p, 101_325.0, f32::INFINITY, 1.0, 0.0), None);
        assert_eq!(est.sigma_m, 0.0);
    }
}
