//! Flight-controller parameters: the vehicle model, limits and margins, each with its allowed
//! range. A value out of range is refused and the old value kept.

use crate::math::Bounds;
use aloft_shared::airframe::Airframe;
use aloft_shared::protocol::{ParamId, RejectReason};

/// Every parameter the controller uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Mass without payload, kg.
    pub mass_kg: f32,
    /// Payload mass, kg.
    pub payload_kg: f32,
    /// Thrust of one rotor at full command per unit density, N per kg/m^3.
    pub thrust_gain: f32,
    /// Arm length, m.
    pub arm_length_m: f32,
    /// Moments of inertia about body x, y, z, kg m^2.
    pub inertia_kg_m2: [f32; 3],
    /// Rotor torque per unit thrust, m.
    pub yaw_arm_m: f32,
    /// Motor time constant, s.
    pub motor_time_constant_s: f32,
    /// Thrust/weight that defines the service ceiling.
    pub service_margin: f32,
    /// Altimeter setting (sea-level pressure), Pa.
    pub qnh_pa: f32,
    /// Largest climb rate, m/s.
    pub max_climb_rate_m_s: f32,
    /// Largest descent rate, m/s.
    pub max_descent_rate_m_s: f32,
    /// Battery voltage at which full command gives the rated thrust, V.
    pub battery_nominal_v: f32,
    /// Battery voltage below which the machine lands and will not arm, V.
    pub battery_critical_v: f32,
    /// Silence on the link after which the link counts as lost, s.
    pub link_timeout_s: f32,
    /// How long a link-loss or baro failsafe holds altitude before landing, s.
    pub failsafe_hold_s: f32,
    /// Altitude error to climb-rate gain, 1/s.
    pub altitude_p: f32,
    /// Climb-rate error to acceleration gain, 1/s.
    pub climb_p: f32,
    /// Climb-rate error integral gain, 1/s^2.
    pub climb_i: f32,
    /// Disk area of one rotor, m^2, for the induced-inflow compensation (0: off).
    pub disk_area_m2: f32,
    /// A brushless motor's load at sea level and full command (0: the paper's law; see
    /// [`crate::thrust::ThrustModel`]).
    pub motor_load: f32,
    /// A brushless motor's no-load drop over the nominal battery voltage.
    pub no_load_share: f32,
}

impl Params {
    /// Parameters of an airframe with no payload and default limits.
    #[inline(always)]
    pub fn for_airframe(a: &Airframe) -> Self {
        let (motor_load, no_load_share) = match a.propulsion {
            aloft_shared::rotor::Propulsion::Paper => (0.0, 0.0),
            aloft_shared::rotor::Propulsion::Brushless => {
                (a.motor_load() as f32, a.no_load_share() as f32)
            }
        };
        Self {
            mass_kg: a.mass_kg as f32,
            payload_kg: 0.0,
            thrust_gain: a.thrust_gain_n_per_kg_m3() as f32,
            arm_length_m: a.arm_length_m as f32,
            inertia_kg_m2: a.inertia_kg_m2.map(|i| i as f32),
            yaw_arm_m: a.rotor.torque_per_thrust_m() as f32,
            motor_time_constant_s: a.motor.time_constant_s as f32,
            service_margin: aloft_shared::ceiling::DEFAULT_SERVICE_MARGIN as f32,
            qnh_pa: aloft_shared::atmosphere::P0_PA as f32,
            max_climb_rate_m_s: 4.0,
            max_descent_rate_m_s: 2.0,
            battery_nominal_v: a.motor.max_voltage_v as f32,
            battery_critical_v: (0.85 * a.motor.max_voltage_v) as f32,
            link_timeout_s: 0.5,
            failsafe_hold_s: 3.0,
            altitude_p: 2.5,
            climb_p: 4.0,
            climb_i: 1.5,
            disk_area_m2: a.rotor.disk_area_m2() as f32,
            motor_load,
            no_load_share,
        }
    }

    /// Total mass the controller believes it carries, kg.
    pub fn total_mass_kg(&self) -> f32 {
        self.mass_kg + self.payload_kg
    }

    /// The allowed range of a parameter (from its declaration in `PARAMS`, through `LIMITS`).
    pub fn range(id: ParamId) -> (f32, f32) {
        let limits = id.limits();
        (limits.min, limits.max)
    }

    /// Whether a parameter may change in flight (from its declaration in `PARAMS`).
    pub fn settable_in_flight(id: ParamId) -> bool {
        id.limits().in_flight
    }

    /// A parameter's value.
    pub fn get(&self, id: ParamId) -> f32 {
        let mut copy = *self;
        *copy.slot(id)
    }

    fn slot(&mut self, id: ParamId) -> &mut f32 {
        match id {
            ParamId::MassKg => &mut self.mass_kg,
            ParamId::PayloadKg => &mut self.payload_kg,
            ParamId::ThrustGain => &mut self.thrust_gain,
            ParamId::ArmLengthM => &mut self.arm_length_m,
            ParamId::InertiaXx => &mut self.inertia_kg_m2[0],
            ParamId::InertiaYy => &mut self.inertia_kg_m2[1],
            ParamId::InertiaZz => &mut self.inertia_kg_m2[2],
            ParamId::YawArmM => &mut self.yaw_arm_m,
            ParamId::MotorTimeConstantS => &mut self.motor_time_constant_s,
            ParamId::ServiceMargin => &mut self.service_margin,
            ParamId::QnhPa => &mut self.qnh_pa,
            ParamId::MaxClimbRate => &mut self.max_climb_rate_m_s,
            ParamId::MaxDescentRate => &mut self.max_descent_rate_m_s,
            ParamId::BatteryNominalV => &mut self.battery_nominal_v,
            ParamId::BatteryCriticalV => &mut self.battery_critical_v,
            ParamId::LinkTimeoutS => &mut self.link_timeout_s,
            ParamId::FailsafeHoldS => &mut self.failsafe_hold_s,
            ParamId::AltitudeP => &mut self.altitude_p,
            ParamId::ClimbP => &mut self.climb_p,
            ParamId::ClimbI => &mut self.climb_i,
            ParamId::DiskAreaM2 => &mut self.disk_area_m2,
            ParamId::MotorLoad => &mut self.motor_load,
            ParamId::NoLoadShare => &mut self.no_load_share,
        }
    }

    /// Sets a parameter if the value is in range.
    pub fn set(&mut self, id: ParamId, value: f32) -> Result<(), RejectReason> {
        let (lo, hi) = Self::range(id);
        if !(lo..=hi).contains(&value) {
            return Err(RejectReason::OutOfRange);
        }
        let slot = self.slot(id);
        *slot = value;
        Ok(())
    }

    /// The commands that load an airframe and payload into a controller (what a ground
    /// station sends before flight): the motor's constants only for a brushless motor (the
    /// paper's law is their reset value, 0).
    pub fn upload_list(a: &Airframe, payload_kg: f32) -> impl Iterator<Item = (ParamId, f32)> {
        let p = Self::for_airframe(a);
        let motor = p.motor_load > 0.0 || p.no_load_share > 0.0;
        let list = [
            (ParamId::MassKg, p.mass_kg),
            (ParamId::PayloadKg, payload_kg),
            (ParamId::ThrustGain, p.thrust_gain),
            (ParamId::ArmLengthM, p.arm_length_m),
            (ParamId::InertiaXx, p.inertia_kg_m2[0]),
            (ParamId::InertiaYy, p.inertia_kg_m2[1]),
            (ParamId::InertiaZz, p.inertia_kg_m2[2]),
            (ParamId::YawArmM, p.yaw_arm_m),
            (ParamId::MotorTimeConstantS, p.motor_time_constant_s),
            (ParamId::BatteryNominalV, p.battery_nominal_v),
            (ParamId::BatteryCriticalV, p.battery_critical_v),
            (ParamId::DiskAreaM2, p.disk_area_m2),
            (ParamId::MotorLoad, p.motor_load),
            (ParamId::NoLoadShare, p.no_load_share),
        ];
        list.into_iter().take(if motor { 14 } else { 12 })
    }
}

/// The altitude gains as flown: the parameters, held inside the region where the cascade is
/// stable whatever values they were given (each in its own range): the climb-rate loop's
/// proportional gain at most `0.4 / motor_time_constant_s` (the motors' lag), its integral gain
/// at most half its square (damping of the climb-rate loop at least 0.35), and the altitude gain
/// at most 0.7 times the climb-rate gain (the outer loop slower than the inner). The defaults
/// are well inside. A climb gain of 0.1 with the default integral made the climb-rate loop ring
/// at a damping of 0.04 and touch down at 2.7 m/s.
pub fn stable_gains(p: &Params) -> (f32, f32, f32) {
    let lag_limit = 0.4 / p.motor_time_constant_s.at_least(1e-3);
    let climb_p = p.climb_p.at_most(lag_limit);
    let climb_i = p.climb_i.at_most(0.5 * climb_p * climb_p);
    let altitude_p = p.altitude_p.at_most(0.7 * climb_p);
    (altitude_p, climb_p, climb_i)
}

/// The least climb-rate gain a landing is flown with, 1/s (where the motors' lag allows it):
/// a climb gain of 1 lags a downdraft by a second, and landings in gusts of 9 to 11 m/s so
/// touched down at 0.6 to 1.05 m/s (verify seed 6, flights 1510 and 1976).
pub const LANDING_MIN_CLIMB_P: f32 = 2.5;

/// The least climb-rate integral gain a landing is flown with, 1/s^2: without an integral the
/// loop cannot take up an error of the mass it flies on, and a landing must reach the ground
/// (an F450 that dropped most of its payload in a blind descent, flown with an integral gain
/// of 0 on the mass from before the drop, hovered 0.86 m up at the rate its proportional term
/// settled at, 0 m/s, until its deadline: verify seed 7, flight 1726).
pub const LANDING_MIN_CLIMB_I: f32 = 0.5;

/// The altitude gains a landing flies: [`stable_gains`] with the climb-rate gain at least
/// [`LANDING_MIN_CLIMB_P`] and its integral gain at least [`LANDING_MIN_CLIMB_I`].
pub fn landing_gains(p: &Params) -> (f32, f32, f32) {
    stable_gains(&Params {
        climb_p: p.climb_p.at_least(LANDING_MIN_CLIMB_P),
        climb_i: p.climb_i.at_least(LANDING_MIN_CLIMB_I),
        ..*p
    })
}

/// The altitude gains a landing without the IMU flies (the IMU failsafe): [`stable_gains`],
/// the climb rate being the barometer's and late (a higher gain struck), with the integral
/// gain at least [`LANDING_MIN_CLIMB_I`] all the same: a paper-lab told 0.22 kg light and
/// flown with an integral gain of 0 hovered 0.24 m up on its proportional term until the probe
/// dropped it at 1.6 m/s (verify seed 43500194, flight 508).
pub fn landing_gains_without_imu(p: &Params) -> (f32, f32, f32) {
    stable_gains(&Params {
        climb_i: p.climb_i.at_least(LANDING_MIN_CLIMB_I),
        ..*p
    })
}

/// Whether the configured inertia is that of a multirotor of the configured mass and arm
/// length: `I / (m L^2)` is 0.08 (roll) for the paper's machine and 0.23 for an F450; outside
/// 0.02 to 1 (roll, pitch) or 0.04 to 2 (yaw) the attitude gains, which scale with it, would be
/// wrong by more than a factor of four and the loop could not hold the attitude.
pub fn inertia_plausible(p: &Params) -> bool {
    let ml2 = p.mass_kg * p.arm_length_m * p.arm_length_m;
    let [ix, iy, iz] = p.inertia_kg_m2.map(|i| i / ml2);
    let within = |r: f32, lo: f32, hi: f32| (lo..=hi).contains(&r);
    within(ix, 0.02, 1.0) && within(iy, 0.02, 1.0) && within(iz, 0.04, 2.0)
}

/// [`Params::for_airframe`] of the paper's machine, written out: the parameters a board boots
/// with before the host uploads its airframe's. The airframe's derived figures (thrust gain,
/// disk area, torque arm) are `f64` physics on the host; as literals the board links none of
/// it (no soft `f64` arithmetic in its flash). A test checks them bit for bit.
pub const PAPER_LAB_PARAMS: Params = Params {
    mass_kg: 1.2,
    payload_kg: 0.0,
    thrust_gain: 7.066_205_5,
    arm_length_m: 0.2475,
    inertia_kg_m2: [0.006, 0.006, 0.0117],
    yaw_arm_m: 0.016_637,
    motor_time_constant_s: 0.05,
    service_margin: 1.15,
    qnh_pa: 101_325.0,
    max_climb_rate_m_s: 4.0,
    max_descent_rate_m_s: 2.0,
    battery_nominal_v: 5.0,
    battery_critical_v: 4.25,
    link_timeout_s: 0.5,
    failsafe_hold_s: 3.0,
    altitude_p: 2.5,
    climb_p: 4.0,
    climb_i: 1.5,
    disk_area_m2: 0.050_670_747,
    motor_load: 0.0,
    no_load_share: 0.0,
};

impl Default for Params {
    fn default() -> Self {
        PAPER_LAB_PARAMS
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    /// The board's boot parameters are the paper machine's, bit for bit.
    #[test]
    fn the_written_out_defaults_are_the_paper_machine_s() {
        let want = Params::for_airframe(&aloft_shared::airframe::PAPER_LAB);
        let got = Params::default();
        for id in ParamId::ALL {
            assert_eq!(got.get(id).to_bits(), want.get(id).to_bits(), "{id:?}");
        }
        assert_eq!(got, want);
    }

    /// A landing's climb gain is the set one or `LANDING_MIN_CLIMB_P`, whichever is higher,
    /// within the motors' lag limit, its integral gain at least `LANDING_MIN_CLIMB_I`, and the
    /// rest of the cascade stays inside its stable region; at or above the floors the landing
    /// flies the set gains.
    #[test]
    fn a_landing_flies_at_least_the_landing_climb_gain() {
        for climb_p in [1.0, 2.0, 2.5, 4.0, 8.0] {
            for tau in [0.02, 0.04, 0.2] {
                let p = Params {
                    climb_p,
                    motor_time_constant_s: tau,
                    ..Params::default()
                };
                let (a, c, i) = landing_gains(&p);
                let lag_limit = 0.4 / tau;
                assert_eq!(c, climb_p.at_least(LANDING_MIN_CLIMB_P).at_most(lag_limit));
                assert!(a <= 0.7 * c && i <= 0.5 * c * c, "{climb_p} {tau}");
                if climb_p >= LANDING_MIN_CLIMB_P {
                    assert_eq!((a, c, i), stable_gains(&p));
                }
                // No integral set: the landing's own, within the stable region.
                let (_, c, i) = landing_gains(&Params { climb_i: 0.0, ..p });
                assert_eq!(i, LANDING_MIN_CLIMB_I.at_most(0.5 * c * c));
            }
        }
    }

    #[test]
    fn out_of_range_is_refused_and_old_value_kept() {
        let mut p = Params::default();
        let before = p.payload_kg;
        assert_eq!(
            p.set(ParamId::PayloadKg, -1.0),
            Err(RejectReason::OutOfRange)
        );
        assert_eq!(
            p.set(ParamId::PayloadKg, f32::NAN),
            Err(RejectReason::OutOfRange)
        );
        assert_eq!(p.payload_kg, before);
        assert_eq!(p.set(ParamId::PayloadKg, 0.5), Ok(()));
        assert_eq!(p.payload_kg, 0.5);
    }

    #[test]
    fn the_declaration_table_is_in_wire_order_and_every_default_is_in_range() {
        for (i, (spec, id)) in aloft_shared::protocol::PARAMS
            .iter()
            .zip(ParamId::ALL)
            .enumerate()
        {
            assert_eq!(spec.id, id, "row {i}");
            assert_eq!(id as usize, i);
            assert_eq!(ParamId::from_name(spec.name), Some(id));
            assert!(spec.min < spec.max, "{}", spec.name);
        }
        for a in [
            aloft_shared::airframe::PAPER_LAB,
            aloft_shared::airframe::F450_3S,
        ] {
            let defaults = Params::for_airframe(&a);
            let mut p = defaults;
            for id in ParamId::ALL {
                let v = defaults.get(id);
                assert_eq!(p.set(id, v), Ok(()), "{} = {v}", id.name());
            }
        }
    }

    /// The parameter table of `docs/wire-format.md`, as the declarations give it.
    fn table_rows() -> std::string::String {
        use std::fmt::Write;
        let mut out = std::string::String::new();
        let reset = Params::default();
        for (i, p) in aloft_shared::protocol::PARAMS.iter().enumerate() {
            let flight = if p.in_flight { "yes" } else { "no" };
            let id = ParamId::ALL[i];
            let _ = writeln!(
                out,
                "| {i} | `{}` | {} | {} | {} | {} | {flight} | {} |",
                p.name,
                p.unit,
                p.min,
                p.max,
                reset.get(id),
                p.doc
            );
        }
        out
    }

    #[test]
    fn the_wire_format_document_lists_the_declared_parameters() {
        let doc = include_str!("../../docs/wire-format.md");
        let begin = "| --- | --- | --- | --- | --- | --- | --- | --- |\n";
        let start = doc
            .find("<!-- params:begin -->")
            .expect("params:begin marker");
        let end = doc.find("<!-- params:end -->").expect("params:end marker");
        let section = &doc[start..end];
        let rows = section.split_once(begin).map_or("", |(_, r)| r);
        assert_eq!(
            rows,
            table_rows(),
            "docs/wire-format.md's parameter table differs from PARAMS; it should read:\n{}",
            table_rows()
        );
    }

    #[test]
    fn upload_list_reproduces_the_airframe() {
        let paper = aloft_shared::airframe::F450_3S;
        let brushless = aloft_shared::airframe::F450_3S_BRUSHLESS;
        assert_eq!(brushless.validate(), Ok(()));
        for (a, n) in [(paper, 12), (brushless, 14)] {
            let mut p = Params::default();
            let mut sent = 0;
            for (id, v) in Params::upload_list(&a, 0.25) {
                p.set(id, v).unwrap();
                sent += 1;
            }
            assert_eq!(sent, n);
            let mut want = Params::for_airframe(&a);
            want.payload_kg = 0.25;
            assert_eq!(p, want);
        }
        let p = Params::for_airframe(&brushless);
        assert!((p.motor_load - 2.30).abs() < 0.01, "{}", p.motor_load);
        assert!((p.no_load_share - 0.5 * 0.248 / 11.1).abs() < 1e-6);
    }
}
