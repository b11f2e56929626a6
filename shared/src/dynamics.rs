//! The 6-DOF rigid-body quadcopter of eq. (1)-(4), in the corrected forms of `docs/model.md`,
//! with motor lag, body drag, altitude-dependent density and gravity, ground contact and an
//! RK4 integrator.
//!
//! Frames: inertial east-north-up with `z` the geometric altitude above mean sea level; body
//! x forward, y left, z up. Attitude is roll `phi`, pitch `theta`, yaw `psi` (Z-Y-X order).

use serde::{Deserialize, Serialize};

use crate::airframe::Airframe;
use crate::atmosphere::DensityProfile;
use crate::gravity_m_s2;
use crate::real::Real;

/// The plant's state.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// Position: east, north, altitude above mean sea level, m.
    pub position_m: [f64; 3],
    /// Velocity in the inertial frame, m/s.
    pub velocity_m_s: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub attitude_rad: [f64; 3],
    /// Body angular rates p, q, r, rad/s.
    pub body_rate_rad_s: [f64; 3],
    /// Rotor speeds, rad/s.
    pub rotor_speed_rad_s: [f64; 4],
}

const N_STATE: usize = 16;

impl State {
    /// At rest on the ground at `elevation_m`, level, rotors stopped.
    pub fn at_rest(elevation_m: f64) -> Self {
        Self {
            position_m: [0.0, 0.0, elevation_m],
            ..Self::default()
        }
    }

    fn to_array(self) -> [f64; N_STATE] {
        let mut a = [0.0; N_STATE];
        a[0..3].copy_from_slice(&self.position_m);
        a[3..6].copy_from_slice(&self.velocity_m_s);
        a[6..9].copy_from_slice(&self.attitude_rad);
        a[9..12].copy_from_slice(&self.body_rate_rad_s);
        a[12..16].copy_from_slice(&self.rotor_speed_rad_s);
        a
    }

    fn from_array(a: &[f64; N_STATE]) -> Self {
        let v3 = |i: usize| [a[i], a[i + 1], a[i + 2]];
        Self {
            position_m: v3(0),
            velocity_m_s: v3(3),
            attitude_rad: v3(6),
            body_rate_rad_s: v3(9),
            rotor_speed_rad_s: [a[12], a[13], a[14], a[15]],
        }
    }

    /// The body-to-inertial rotation of this attitude, eq. (1) (corrected, see `docs/model.md`).
    pub fn rotation(&self) -> Rotation {
        Rotation::from_euler(self.attitude_rad)
    }
}

/// Sines and cosines of roll, pitch and yaw: computed once per derivative, shared by the
/// rotation and the Euler-angle kinematics.
#[derive(Clone, Copy, Debug)]
struct Trig {
    sf: f64,
    cf: f64,
    st: f64,
    ct: f64,
    sp: f64,
    cp: f64,
}

impl Trig {
    fn of([phi, theta, psi]: [f64; 3]) -> Self {
        // One argument reduction for both of each pair.
        let ((sf, cf), (st, ct), (sp, cp)) =
            (libm::sincos(phi), libm::sincos(theta), libm::sincos(psi));
        Self {
            sf,
            cf,
            st,
            ct,
            sp,
            cp,
        }
    }
}

/// A rotation matrix, row-major: `v_inertial = M v_body`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotation(pub [[f64; 3]; 3]);

impl Rotation {
    /// `R = Rz(psi) Ry(theta) Rx(phi)`, eq. (1) with the (2,3) entry corrected to
    /// `s(psi) s(theta) c(phi) - c(psi) s(phi)`.
    pub fn from_euler(euler: [f64; 3]) -> Self {
        Self::from_trig(&Trig::of(euler))
    }

    /// Eq. (1) from the angles' sines and cosines.
    fn from_trig(t: &Trig) -> Self {
        let Trig {
            sf,
            cf,
            st,
            ct,
            sp,
            cp,
        } = *t;
        Self([
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ])
    }

    /// `M v`: body to inertial.
    pub fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.0;
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
    }

    /// `M^T v`: inertial to body.
    pub fn apply_transpose(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.0;
        [
            m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
        ]
    }
}

/// Collective thrust and body torques: the control variables of eq. (2).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Wrench {
    /// Collective thrust `U_H`, N.
    pub thrust_n: f64,
    /// Torques about body x (roll), y (pitch), z (yaw), N m.
    pub torque_nm: [f64; 3],
}

/// Eq. (2), corrected: rotor thrusts (and the yaw arm `Q/T`) to collective thrust and torques.
/// Roll `U_phi = (F2 - F4) L`, pitch `U_theta = (F3 - F1) L`, yaw from the reaction torques
/// `U_psi = (F1 + F3 - F2 - F4) Q/T` (the paper writes thrusts where torques belong).
pub fn mix(thrust_n: [f64; 4], arm_length_m: f64, torque_per_thrust_m: f64) -> Wrench {
    let [f1, f2, f3, f4] = thrust_n;
    Wrench {
        thrust_n: f1 + f2 + f3 + f4,
        torque_nm: [
            (f2 - f4) * arm_length_m,
            (f3 - f1) * arm_length_m,
            (f1 + f3 - f2 - f4) * torque_per_thrust_m,
        ],
    }
}

/// The rotor layout of [`mix`], inverted: each rotor's share of the roll and pitch torques
/// (`[-pitch, roll, pitch, -roll]`, with `roll = U_phi / 2L`, `pitch = U_theta / 2L`) and of
/// the yaw torque (`[yaw, -yaw, yaw, -yaw]`, `yaw = U_psi / 4 (Q/T)`), N. The rotor thrusts
/// of a wrench are a quarter of its collective plus both. One layout for both sides: the
/// plant's [`unmix`] in `f64`, the controller's saturating mixer in `f32`.
pub fn rotor_shares<R: Real>(
    torque_nm: [R; 3],
    arm_length_m: R,
    torque_per_thrust_m: R,
) -> ([R; 4], [R; 4]) {
    let roll = torque_nm[0] / (R::TWO * arm_length_m);
    let pitch = torque_nm[1] / (R::TWO * arm_length_m);
    let yaw = torque_nm[2] / (R::of(4.0) * torque_per_thrust_m);
    ([-pitch, roll, pitch, -roll], [yaw, -yaw, yaw, -yaw])
}

/// The inverse of [`mix`]: the rotor thrusts that produce a wrench (some may come out negative).
pub fn unmix(w: &Wrench, arm_length_m: f64, torque_per_thrust_m: f64) -> [f64; 4] {
    let base = w.thrust_n / 4.0;
    let (attitude, yaw) = rotor_shares(w.torque_nm, arm_length_m, torque_per_thrust_m);
    [0, 1, 2, 3].map(|i| base + attitude[i] + yaw[i])
}

/// What the air does to the machine besides density: wind, m/s (inertial frame).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Air {
    /// Wind velocity, m/s.
    pub wind_m_s: [f64; 3],
}

/// The plant: an airframe with its payload in an atmosphere above a field.
#[derive(Clone, Copy, Debug)]
pub struct Plant {
    /// The machine.
    pub airframe: Airframe,
    /// Mass including payload, kg.
    pub mass_kg: f64,
    /// Density against altitude.
    pub density: DensityProfile,
    /// Ground elevation above mean sea level, m.
    pub ground_msl_m: f64,
    /// Wind.
    pub air: Air,
    /// Whether climbing through the air costs thrust (induced inflow, momentum theory); off,
    /// thrust is eq. (5) at any speed.
    pub inflow: bool,
}

/// What happened during one step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepReport {
    /// Vertical speed at the moment the machine came down on the ground in this step, m/s
    /// (positive down), if it did.
    pub touchdown_speed_m_s: Option<f64>,
}

/// Euler angle rates from body rates (Z-Y-X angles): `phi' = p + (q s(phi) + r c(phi)) t(theta)`,
/// `theta' = q c(phi) - r s(phi)`, `psi' = (q s(phi) + r c(phi)) / c(theta)`, from the angles'
/// sines and cosines. `cos(theta)` is kept at least `cos_floor` from zero, with its sign (the
/// model is for a multirotor that never flies at 90 degrees of pitch). One law for both sides:
/// the plant integrates it in `f64` (floor 1e-6), the controller's attitude estimator in `f32`
/// (floor 1e-3, where its 1 ms step would otherwise turn a yaw rate into a jump).
pub fn euler_rates<R: Real>(
    sin_roll: R,
    cos_roll: R,
    sin_pitch: R,
    cos_pitch: R,
    [p, q, r]: [R; 3],
    cos_floor: R,
) -> [R; 3] {
    let ct = if cos_pitch.abs() < cos_floor {
        cos_floor.copysign(cos_pitch)
    } else {
        cos_pitch
    };
    let tt = sin_pitch / ct;
    [
        p + (q * sin_roll + r * cos_roll) * tt,
        q * cos_roll - r * sin_roll,
        (q * sin_roll + r * cos_roll) / ct,
    ]
}

/// How fast a machine resting tilted on its legs settles level, 1/s, ...
const SETTLE_PER_S: f64 = 20.0;
/// ... and at most, rad/s (a quad tipping back onto its legs under its weight).
const SETTLE_MAX_RAD_S: f64 = 6.0;

/// Euler rates of a machine settling level on its legs: roll and pitch decay toward zero
/// ([`SETTLE_PER_S`], at most [`SETTLE_MAX_RAD_S`]), the heading is held by friction.
fn settling_rates(attitude_rad: [f64; 3]) -> [f64; 3] {
    let rate = |angle: f64| (-SETTLE_PER_S * angle).clamp(-SETTLE_MAX_RAD_S, SETTLE_MAX_RAD_S);
    [rate(attitude_rad[0]), rate(attitude_rad[1]), 0.0]
}

/// The body rates of [`settling_rates`]: with no heading rate, `p = roll'`,
/// `q = cos(roll) pitch'`, `r = -sin(roll) pitch'`.
fn settling_body_rates(attitude_rad: [f64; 3]) -> [f64; 3] {
    let [roll_rate, pitch_rate, _] = settling_rates(attitude_rad);
    let (sin_roll, cos_roll) = libm::sincos(attitude_rad[0]);
    [roll_rate, cos_roll * pitch_rate, -sin_roll * pitch_rate]
}

impl Plant {
    /// Whether the state rests on (or below) the ground, not climbing.
    pub fn on_ground(&self, s: &State) -> bool {
        s.position_m[2] <= self.ground_msl_m + 1e-9 && s.velocity_m_s[2] <= 0.0
    }

    /// Thrusts of the four rotors in a state, N (eq. 5).
    pub fn rotor_thrusts_n(&self, s: &State) -> [f64; 4] {
        let rho = self.density.density_kg_m3(s.position_m[2]);
        s.rotor_speed_rad_s
            .map(|w| self.airframe.rotor.thrust_n(rho, w))
    }

    /// The time derivative of a state under constant control voltages (eq. 3 and 4, corrected).
    pub fn derivative(&self, s: &State, control_v: &[f64; 4]) -> State {
        let rho = self.density.density_kg_m3(s.position_m[2]);
        self.derivative_at(s, control_v, rho)
    }

    /// [`Plant::derivative`] with the density at the state's altitude given.
    fn derivative_at(&self, s: &State, control_v: &[f64; 4], rho: f64) -> State {
        let a = &self.airframe;
        let z = s.position_m[2];
        let trig = Trig::of(s.attitude_rad);
        let rot = Rotation::from_trig(&trig);
        let v_air = [
            s.velocity_m_s[0] - self.air.wind_m_s[0],
            s.velocity_m_s[1] - self.air.wind_m_s[1],
            s.velocity_m_s[2] - self.air.wind_m_s[2],
        ];
        let vb = rot.apply_transpose(v_air);
        let area = a.rotor.disk_area_m2();
        let thrusts = s.rotor_speed_rad_s.map(|w| {
            let t = a.rotor.thrust_n(rho, w);
            if self.inflow {
                // Air coming down through the disks (body +z motion) is the climb of eq. (5)'s
                // momentum-theory extension.
                t * crate::rotor::climb_thrust_factor(t, rho, area, vb[2])
            } else {
                t
            }
        });
        let wrench = mix(thrusts, a.arm_length_m, a.rotor.torque_per_thrust_m());

        // Translational: m r'' = R [0 0 U_H]^T - m g z + drag (eq. 3 without the spurious
        // q' x m r' term: the inertial frame has no Coriolis term).
        let thrust_i = rot.apply([0.0, 0.0, wrench.thrust_n]);
        let drag_b = [0, 1, 2].map(|i| -0.5 * rho * a.drag_area_m2[i] * vb[i].abs() * vb[i]);
        let drag_i = rot.apply(drag_b);
        let g = gravity_m_s2(z);
        let mut accel = [0, 1, 2].map(|i| (thrust_i[i] + drag_i[i]) / self.mass_kg);
        accel[2] -= g;

        // Rotational: I w' = tau - w x (I w), in body axes.
        let [p, q, r] = s.body_rate_rad_s;
        let [ixx, iyy, izz] = a.inertia_kg_m2;
        let tau = wrench.torque_nm;
        // w x (I w) = [(izz - iyy) q r, (ixx - izz) r p, (iyy - ixx) p q]
        let mut ang = [
            (tau[0] + (iyy - izz) * q * r) / ixx,
            (tau[1] + (izz - ixx) * r * p) / iyy,
            (tau[2] + (ixx - iyy) * p * q) / izz,
        ];

        let mut vel = s.velocity_m_s;
        let mut att_rates =
            euler_rates(trig.sf, trig.cf, trig.st, trig.ct, s.body_rate_rad_s, 1e-6);
        if self.on_ground(s) && accel[2] <= 0.0 {
            // Resting on the legs: the ground carries the weight, friction holds it in place,
            // and a machine that came down tilted settles level on its legs
            // ([`settling_rates`]), its body rates held to that motion.
            accel = [0.0; 3];
            vel = [0.0; 3];
            ang = [0.0; 3];
            att_rates = settling_rates(s.attitude_rad);
        }

        let motor = &a.motor;
        let load = a.rotor.load_nm_s2(rho);
        State {
            position_m: vel,
            velocity_m_s: accel,
            attitude_rad: att_rates,
            body_rate_rad_s: ang,
            rotor_speed_rad_s: [0, 1, 2, 3].map(|i| {
                motor.acceleration_loaded_rad_s2(
                    a.propulsion,
                    s.rotor_speed_rad_s[i],
                    control_v[i],
                    load,
                )
            }),
        }
    }

    /// One classical Runge-Kutta step of `dt_s` with the control voltages held, then ground
    /// contact: a state that ends below the ground is put on it, at rest but for settling level.
    pub fn step(&self, s: &mut State, control_v: &[f64; 4], dt_s: f64) -> StepReport {
        let rho0 = self.density.density_kg_m3(s.position_m[2]);
        self.step_from(s, control_v, dt_s, rho0)
    }

    /// [`Plant::step`] with the density at the state's altitude given, `rho0` (kg/m^3: the
    /// caller's, when it has just computed it for the same state; the same bits).
    pub fn step_from(
        &self,
        s: &mut State,
        control_v: &[f64; 4],
        dt_s: f64,
        rho0: f64,
    ) -> StepReport {
        let x0 = s.to_array();
        // The density at the stages from its secant over the next metre: the exact law costs a
        // `pow` per call (a third of the step's time), and within a step the error of the
        // secant is below 1e-10 of the density.
        let z0 = s.position_m[2];
        let slope = self.density.density_kg_m3(z0 + 1.0) - rho0;
        let stage = |x: &[f64; N_STATE]| -> [f64; N_STATE] {
            let st = State::from_array(x);
            let rho = (rho0 + slope * (st.position_m[2] - z0)).max(0.0);
            self.derivative_at(&st, control_v, rho).to_array()
        };
        let k1 = stage(&x0);
        let k2 = stage(&axpy(&x0, &k1, dt_s / 2.0));
        let k3 = stage(&axpy(&x0, &k2, dt_s / 2.0));
        let k4 = stage(&axpy(&x0, &k3, dt_s));
        let mut x = x0;
        for i in 0..N_STATE {
            x[i] += dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let was_airborne = s.position_m[2] > self.ground_msl_m + 1e-9;
        *s = State::from_array(&x);
        let mut report = StepReport::default();
        if s.position_m[2] < self.ground_msl_m {
            if was_airborne {
                report.touchdown_speed_m_s = Some(-s.velocity_m_s[2]);
            }
            s.position_m[2] = self.ground_msl_m;
            s.velocity_m_s = [0.0; 3];
        }
        if self.on_ground(s) {
            // On the legs the body turns only as it settles level: the gyro sees that
            // rotation. (Put level at once, unseen, a machine that touched down pitched 45
            // degrees kept that tilt in its attitude estimate, and in the bounce it levelled
            // what it took for level: 47 degrees of roll.)
            s.body_rate_rad_s = settling_body_rates(s.attitude_rad);
        }
        report
    }

    /// Specific force the accelerometer feels, in body axes, m/s^2 (at rest: +g up).
    pub fn specific_force_body(&self, s: &State, control_v: &[f64; 4]) -> [f64; 3] {
        let rho = self.density.density_kg_m3(s.position_m[2]);
        self.specific_force_body_at(s, control_v, rho)
    }

    /// [`Plant::specific_force_body`] with the density at the state's altitude given, kg/m^3.
    pub fn specific_force_body_at(&self, s: &State, control_v: &[f64; 4], rho: f64) -> [f64; 3] {
        let d = self.derivative_at(s, control_v, rho);
        let g = gravity_m_s2(s.position_m[2]);
        let a = d.velocity_m_s;
        s.rotation().apply_transpose([a[0], a[1], a[2] + g])
    }

    /// Whether the machine climbs level and straight up, clear of the ground, with nothing to
    /// turn or push it sideways: calm air, the same voltage on every rotor, the rotors at one
    /// speed within 1e-4 of what their motors settle to at this density, and no tilt, turn or
    /// sideways motion. Then only its altitude and climb rate change
    /// ([`Plant::step_vertical`]).
    pub fn climbs_straight(&self, s: &State, control_v: &[f64; 4]) -> bool {
        let still = |x: &[f64; 3]| x.iter().all(|c| c.abs() < 1e-12);
        let v = control_v[0];
        let settled = self
            .airframe
            .steady_speed_rad_s(self.density.density_kg_m3(s.position_m[2]), v);
        self.air.wind_m_s.iter().all(|w| *w == 0.0)
            && control_v.iter().all(|c| *c == v)
            && s.position_m[2] > self.ground_msl_m + 1.0
            && still(&s.attitude_rad)
            && still(&s.body_rate_rad_s)
            && still(&[s.position_m[0], s.position_m[1], 0.0])
            && still(&[s.velocity_m_s[0], s.velocity_m_s[1], 0.0])
            && settled > 0.0
            && s.rotor_speed_rad_s
                .iter()
                .all(|w| (w - settled).abs() <= 1e-4 * settled)
    }

    /// The state of a level machine at `altitude_m` climbing at `climb_m_s`, its rotors at the
    /// speed their motors settle to on `control_v` in the air there, less their lag behind it:
    /// a first-order lag `w' = (w_s - w) / tau` whose target moves as the machine climbs stays
    /// `tau w_s'` behind it, to first order in `tau` (the slow manifold). The lag is what damps
    /// a climb that swings about its ceiling without the inflow: left out, the swing never
    /// died down.
    fn vertical_state(&self, altitude_m: f64, climb_m_s: f64, control_v: f64) -> State {
        let rho = self.density.density_kg_m3(altitude_m);
        self.vertical_state_in(altitude_m, climb_m_s, control_v, rho)
    }

    /// [`Plant::vertical_state`] in air of density `rho` (the state's own).
    fn vertical_state_in(
        &self,
        altitude_m: f64,
        climb_m_s: f64,
        control_v: f64,
        rho: f64,
    ) -> State {
        let settled = |rho: f64| self.airframe.steady_speed_rad_s(rho, control_v);
        let here = settled(rho);
        // (By the paper's law the settled speed does not depend on the air.)
        let per_m = match self.airframe.propulsion {
            crate::rotor::Propulsion::Paper => 0.0,
            crate::rotor::Propulsion::Brushless => {
                settled(self.density.density_kg_m3(altitude_m + 1.0)) - here
            }
        };
        let w = here - self.airframe.motor.time_constant_s * per_m * climb_m_s;
        State {
            position_m: [0.0, 0.0, altitude_m],
            velocity_m_s: [0.0, 0.0, climb_m_s],
            rotor_speed_rad_s: [w; 4],
            ..State::default()
        }
    }

    /// Vertical acceleration of that machine, m/s^2: the plant's own equations
    /// ([`Plant::derivative`]) on [`Plant::vertical_state`].
    fn vertical_accel(&self, altitude_m: f64, climb_m_s: f64, control_v: f64) -> f64 {
        let rho = self.density.density_kg_m3(altitude_m);
        let s = self.vertical_state_in(altitude_m, climb_m_s, control_v, rho);
        self.derivative_at(&s, &[control_v; 4], rho).velocity_m_s[2]
    }

    /// One classical Runge-Kutta step of a machine climbing straight
    /// ([`Plant::climbs_straight`]) on its altitude and climb rate alone, the rotors at their
    /// settled speed; returns the step taken, s. The step is half the climb rate's time
    /// constant (the drag's and the inflow's damping, measured here by a difference of the
    /// acceleration: inside RK4's stability with a margin of five), at least `min_dt_s`, at
    /// most 2 s.
    pub fn step_vertical(&self, s: &mut State, control_v: f64, min_dt_s: f64) -> f64 {
        let (z0, v0) = (s.position_m[2], s.velocity_m_s[2]);
        let a0 = self.vertical_accel(z0, v0, control_v);
        let dv = 1e-3;
        let damping = (a0 - self.vertical_accel(z0, v0 + dv, control_v)) / dv;
        let dt = if damping > 0.0 {
            (0.5 / damping).clamp(min_dt_s, 2.0)
        } else {
            min_dt_s
        };
        let f = |z: f64, v: f64| self.vertical_accel(z, v, control_v);
        let (k1z, k1v) = (v0, a0);
        let (k2z, k2v) = {
            let v = v0 + 0.5 * dt * k1v;
            (v, f(z0 + 0.5 * dt * k1z, v))
        };
        let (k3z, k3v) = {
            let v = v0 + 0.5 * dt * k2v;
            (v, f(z0 + 0.5 * dt * k2z, v))
        };
        let (k4z, k4v) = {
            let v = v0 + dt * k3v;
            (v, f(z0 + dt * k3z, v))
        };
        let z = z0 + dt / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z);
        let v = v0 + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        *s = self.vertical_state(z, v, control_v);
        dt
    }
}

/// The outcome of holding a constant command from rest until the climb stops: the dynamic
/// counterpart of the static ceiling of [`crate::ceiling`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DynamicCeiling {
    /// It never left the ground.
    CannotLift,
    /// The climb stopped (climb rate and acceleration below the tolerances).
    Reached {
        /// Where it came to rest in the air, m above mean sea level.
        steady_msl_m: f64,
        /// The highest point of the climb, m above mean sea level.
        peak_msl_m: f64,
        /// Simulated time it took, s.
        time_s: f64,
    },
    /// It climbed through the top of the atmosphere model ([`crate::atmosphere::MAX_ALTITUDE_M`]).
    AboveModelTop,
    /// Still moving when the time ran out.
    NotSettled {
        /// Altitude at the end, m above mean sea level.
        last_msl_m: f64,
        /// The highest point, m above mean sea level.
        peak_msl_m: f64,
    },
}

/// Holds `control_v` on every motor from rest on the ground until the climb stops: the climb
/// rate below `rate_tol_m_s` and the vertical acceleration below a hundredth of it per second,
/// or the machine still on the ground once its motors have long reached their speed.
///
/// The whole plant is stepped at `dt_s` until the rotors have spun up and the machine climbs
/// level and straight (calm air, every rotor on the same voltage: nothing turns it). From there
/// the climb is slow and steady, and the plant is stepped on that motion alone
/// ([`Plant::step_vertical`]): its altitude and climb rate, the rotors at the speed the motors
/// settle to in the air there. That leaves out only the motors' lag behind a density that
/// changes as the machine climbs (`tau v / H`, below 1e-4 of the thrust, and none at the end,
/// where the climb stops), and takes steps of half the climb rate's own time constant instead
/// of a fraction of the motors': about a hundred times fewer. The end state, where thrust and
/// weight balance, is the same equilibrium of the same equations either way.
pub fn climb_to_ceiling(
    plant: &Plant,
    control_v: f64,
    dt_s: f64,
    max_time_s: f64,
) -> DynamicCeiling {
    climb(plant, control_v, dt_s, max_time_s, true)
}

/// [`climb_to_ceiling`], with the vertical steps or (`vertical_steps` false) the whole plant
/// all the way.
fn climb(
    plant: &Plant,
    control_v: f64,
    dt_s: f64,
    max_time_s: f64,
    vertical_steps: bool,
) -> DynamicCeiling {
    let rate_tol_m_s = 1e-3;
    let mut s = State::at_rest(plant.ground_msl_m);
    let v = [control_v; 4];
    let spin_up_s = 20.0 * plant.airframe.motor.time_constant_s + 1.0;
    let mut peak = s.position_m[2];
    let mut t = 0.0;
    let mut last_rate = 0.0;
    let mut vertical = false;
    while t < max_time_s {
        // (Back to the whole plant should a climb ever come within a metre of the ground: the
        // vertical step knows no ground.)
        vertical = vertical_steps
            && (vertical || (t > spin_up_s && plant.climbs_straight(&s, &v)))
            && s.position_m[2] > plant.ground_msl_m + 1.0;
        let step = if vertical {
            plant.step_vertical(&mut s, control_v, dt_s)
        } else {
            plant.step(&mut s, &v, dt_s);
            dt_s
        };
        t += step;
        let z = s.position_m[2];
        peak = peak.max(z);
        if z > crate::atmosphere::MAX_ALTITUDE_M {
            return DynamicCeiling::AboveModelTop;
        }
        let rate = s.velocity_m_s[2];
        let accel = (rate - last_rate) / step;
        last_rate = rate;
        if t > spin_up_s {
            if plant.on_ground(&s) && peak <= plant.ground_msl_m {
                return DynamicCeiling::CannotLift;
            }
            if rate.abs() < rate_tol_m_s && accel.abs() < 0.01 * rate_tol_m_s {
                // The last of an overdamped approach, `v = gap / tau` with `a = -v / tau`, is
                // still `v^2 / |a|` away: add it rather than creep for another hour.
                let rest = if rate * accel < 0.0 {
                    rate * rate / accel.abs()
                } else {
                    0.0
                };
                return DynamicCeiling::Reached {
                    steady_msl_m: z + rest.copysign(rate),
                    peak_msl_m: peak,
                    time_s: t,
                };
            }
        }
    }
    DynamicCeiling::NotSettled {
        last_msl_m: s.position_m[2],
        peak_msl_m: peak,
    }
}

fn axpy(x: &[f64; N_STATE], k: &[f64; N_STATE], h: f64) -> [f64; N_STATE] {
    let mut out = *x;
    for i in 0..N_STATE {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::{F450_3S, PAPER_LAB};
    use crate::atmosphere::{Conditions, DensityModel};
    use crate::G0_M_S2;

    fn plant(model: DensityModel) -> Plant {
        Plant {
            airframe: F450_3S,
            mass_kg: F450_3S.mass_kg,
            density: model.profile(Conditions::STANDARD),
            ground_msl_m: 0.0,
            air: Air::default(),
            inflow: false,
        }
    }

    #[test]
    fn rotation_is_orthonormal_and_matches_eq4() {
        let r = Rotation::from_euler([0.3, -0.2, 1.1]);
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r.0[i][k] * r.0[j][k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-12);
            }
        }
        // Third column times U_H/m is eq. (4)'s x'', y'', z'' + g.
        let (f, t, p) = (0.3f64, -0.2f64, 1.1f64);
        let x = p.sin() * f.sin() + p.cos() * t.sin() * f.cos();
        let y = p.sin() * t.sin() * f.cos() - p.cos() * f.sin();
        let z = f.cos() * t.cos();
        assert!((r.0[0][2] - x).abs() < 1e-12);
        assert!((r.0[1][2] - y).abs() < 1e-12);
        assert!((r.0[2][2] - z).abs() < 1e-12);
        let v = [1.0, -2.0, 0.5];
        let back = r.apply_transpose(r.apply(v));
        for i in 0..3 {
            assert!((back[i] - v[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn mixer_and_inverse_agree() {
        let f = [3.0, 2.5, 2.0, 4.0];
        let w = mix(f, 0.25, 0.02);
        let back = unmix(&w, 0.25, 0.02);
        for i in 0..4 {
            assert!((back[i] - f[i]).abs() < 1e-12);
        }
        // Rotor 2 (+y) harder rolls positive about x; rotor 3 (-x) harder pitches positive.
        assert!(mix([1.0, 2.0, 1.0, 1.0], 0.2, 0.02).torque_nm[0] > 0.0);
        assert!(mix([1.0, 1.0, 2.0, 1.0], 0.2, 0.02).torque_nm[1] > 0.0);
    }

    #[test]
    fn rests_on_the_ground_until_thrust_exceeds_weight() {
        let p = plant(DensityModel::Isa);
        let mut s = State::at_rest(0.0);
        // Rotors at a speed just below hover.
        let hover_v = hover_voltage(&p, 0.0);
        for _ in 0..2000 {
            p.step(&mut s, &[0.98 * hover_v; 4], 1e-3);
        }
        assert_eq!(s.position_m[2], 0.0);
        assert_eq!(s.velocity_m_s, [0.0; 3]);
        for _ in 0..2000 {
            p.step(&mut s, &[1.05 * hover_v; 4], 1e-3);
        }
        assert!(s.position_m[2] > 0.1, "{:?}", s.position_m);
    }

    /// A machine that comes down tilted settles level on its legs, keeping its heading, and
    /// the gyro sees the whole of that rotation: the attitude integrated from the body rates,
    /// as the firmware's estimator does, ends where the plant's does (put level at once, the
    /// rotation was unseen and the estimate kept the tilt).
    #[test]
    fn a_tilted_touchdown_settles_level_as_the_gyro_sees() {
        let p = plant(DensityModel::Isa);
        for (roll, pitch) in [(0.4, -0.3), (-1.2, 0.1), (0.05, 0.9), (0.0, -0.02)] {
            let mut s = State::at_rest(0.05);
            s.attitude_rad = [roll, pitch, 1.0];
            let mut integrated = s.attitude_rad;
            let dt = 1e-3;
            let mut touched = false;
            for _ in 0..1000 {
                p.step(&mut s, &[0.0; 4], dt);
                touched |= s.position_m[2] == 0.0;
                let (sr, cr) = (integrated[0].sin(), integrated[0].cos());
                let (sp, cp) = (integrated[1].sin(), integrated[1].cos());
                let r = euler_rates(sr, cr, sp, cp, s.body_rate_rad_s, 1e-6);
                for i in 0..3 {
                    integrated[i] += r[i] * dt;
                }
            }
            assert!(touched);
            assert_eq!(s.position_m[2], 0.0);
            assert!(
                s.attitude_rad[0].abs() < 1e-6 && s.attitude_rad[1].abs() < 1e-6,
                "{s:?}"
            );
            assert!((s.attitude_rad[2] - 1.0).abs() < 1e-9, "{s:?}");
            for i in 0..3 {
                assert!(
                    (integrated[i] - s.attitude_rad[i]).abs() < 0.02,
                    "tilt ({roll}, {pitch}): gyro-integrated {integrated:?}, plant {:?}",
                    s.attitude_rad
                );
            }
        }
    }

    fn hover_voltage(p: &Plant, z: f64) -> f64 {
        let rho = p.density.density_kg_m3(z);
        let w = p
            .airframe
            .rotor
            .speed_for_thrust(rho, p.mass_kg * gravity_m_s2(z) / 4.0);
        w / p.airframe.motor.speed_per_volt
    }

    /// Free fall from rest in vacuum-like conditions (no drag, no thrust): z = z0 - g t^2 / 2.
    #[test]
    fn free_fall_matches_closed_form() {
        let mut p = plant(DensityModel::Fixed);
        p.airframe.drag_area_m2 = [0.0; 3];
        let mut s = State::at_rest(1_000.0);
        s.position_m[2] = 1_000.0;
        p.ground_msl_m = 0.0;
        let dt = 1e-3;
        for _ in 0..2000 {
            p.step(&mut s, &[0.0; 4], dt);
        }
        // g varies by 0.03 % over 1 km; use the local value.
        let g = gravity_m_s2(1_000.0);
        let expected = 1_000.0 - 0.5 * g * 4.0;
        assert!(
            (s.position_m[2] - expected).abs() < 2e-3,
            "{}",
            s.position_m[2]
        );
    }

    /// At hover thrust in still air the machine stays put (equilibrium), and energy is conserved
    /// in a drag-free torque-free spin (the gyroscopic term does no work).
    #[test]
    fn hover_is_an_equilibrium() {
        let p = plant(DensityModel::Isa);
        let v = hover_voltage(&p, 100.0);
        let mut s = State::at_rest(100.0);
        s.position_m[2] = 100.0;
        s.rotor_speed_rad_s = [v * p.airframe.motor.speed_per_volt; 4];
        for _ in 0..5000 {
            p.step(&mut s, &[v; 4], 1e-3);
        }
        assert!(
            (s.position_m[2] - 100.0).abs() < 1e-6,
            "{}",
            s.position_m[2]
        );
    }

    #[test]
    fn torque_free_rotation_conserves_kinetic_energy() {
        let mut p = plant(DensityModel::Fixed);
        p.airframe.inertia_kg_m2 = [0.01, 0.02, 0.03];
        let mut s = State::at_rest(500.0);
        s.position_m[2] = 500.0;
        s.body_rate_rad_s = [0.5, 0.1, -0.3];
        let energy = |s: &State| {
            let i = p.airframe.inertia_kg_m2;
            let w = s.body_rate_rad_s;
            0.5 * (i[0] * w[0] * w[0] + i[1] * w[1] * w[1] + i[2] * w[2] * w[2])
        };
        // Angular momentum in the inertial frame, R I w, is constant.
        let momentum = |s: &State| {
            let i = p.airframe.inertia_kg_m2;
            let w = s.body_rate_rad_s;
            s.rotation().apply([i[0] * w[0], i[1] * w[1], i[2] * w[2]])
        };
        let (e0, l0) = (energy(&s), momentum(&s));
        for _ in 0..1000 {
            p.step(&mut s, &[0.0; 4], 1e-3);
        }
        assert!((energy(&s) - e0).abs() / e0 < 1e-9);
        let l1 = momentum(&s);
        for k in 0..3 {
            assert!((l1[k] - l0[k]).abs() < 1e-8, "{l0:?} -> {l1:?}");
        }
        // The rates changed (the gyroscopic term is there).
        assert!((s.body_rate_rad_s[0] - 0.5).abs() > 1e-4);
    }

    /// Held at full command the machine climbs to where thrust equals weight and oscillates
    /// about it (the density gradient is the spring, drag the weak damper): the mean altitude
    /// of the late oscillation is the static solver's ceiling.
    #[test]
    fn full_throttle_climb_settles_about_the_static_ceiling() {
        let mut p = plant(DensityModel::Isa);
        p.airframe = PAPER_LAB;
        p.mass_kg = PAPER_LAB.mass_kg + 1.0;
        let mut s = State::at_rest(0.0);
        let v = [5.0; 4];
        let dt = 0.01;
        let (mut sum, mut n, mut peak) = (0.0, 0.0, 0.0f64);
        for k in 0..300_000 {
            p.step(&mut s, &v, dt);
            peak = peak.max(s.position_m[2]);
            if k >= 200_000 {
                sum += s.position_m[2];
                n += 1.0;
            }
        }
        let mean = sum / n;
        let q = crate::ceiling::CeilingQuery {
            airframe: &p.airframe,
            mass_kg: p.mass_kg,
            control_voltage_v: 5.0,
            field_elevation_m: 0.0,
            density: &p.density,
            service_margin: 1.15,
        };
        let h = q.solve().absolute().and_then(|l| l.msl_m()).unwrap();
        assert!((mean - h).abs() / h < 5e-3, "mean {mean} vs static {h}");
        assert!(peak > h, "the climb overshoots: peak {peak}, ceiling {h}");
    }

    #[test]
    fn with_inflow_the_climb_creeps_up_to_the_static_ceiling() {
        let mut p = plant(DensityModel::Isa);
        p.inflow = true;
        p.mass_kg = F450_3S.mass_kg + 0.5;
        let volts = 0.8 * F450_3S.motor.max_voltage_v;
        let q = crate::ceiling::CeilingQuery {
            airframe: &p.airframe,
            mass_kg: p.mass_kg,
            control_voltage_v: volts,
            field_elevation_m: 0.0,
            density: &p.density,
            service_margin: 1.15,
        };
        let h = q.solve().absolute().and_then(|l| l.msl_m()).unwrap();
        match climb_to_ceiling(&p, volts, 0.02, 50_000.0) {
            DynamicCeiling::Reached {
                steady_msl_m,
                peak_msl_m,
                ..
            } => {
                assert!(
                    (steady_msl_m - h).abs() / h < 1e-3,
                    "steady {steady_msl_m} vs {h}"
                );
                assert!(peak_msl_m < h * 1.001, "peak {peak_msl_m} vs {h}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            climb_to_ceiling(&p, 0.2 * F450_3S.motor.max_voltage_v, 0.02, 100.0),
            DynamicCeiling::CannotLift
        );
    }

    /// The vertical steps give the whole plant's climb: on every preset, with and without
    /// payload, at sea level and 3,000 m up, with and without the inflow (an overdamped creep
    /// and an underdamped swing), the steady ceiling within 1e-6 of the climb (2e-5 for the
    /// swing) and the peak within 1e-5 of it; a machine that cannot lift cannot either way.
    #[test]
    fn the_vertical_steps_give_the_whole_plant_s_climb() {
        use crate::airframe::{F450_3S_BRUSHLESS, FPV5_6S, LR7_6S};
        let mut compared = 0;
        for a in [PAPER_LAB, F450_3S, F450_3S_BRUSHLESS, FPV5_6S, LR7_6S] {
            for (payload, field, inflow, share) in [
                (0.0, 0.0, true, 1.0),
                (0.3, 3_000.0, true, 0.9),
                (0.0, 0.0, false, 1.0),
                (3.0 * a.mass_kg, 0.0, true, 0.5),
            ] {
                let p = Plant {
                    airframe: a,
                    mass_kg: a.mass_kg + payload,
                    density: DensityModel::Isa.profile(Conditions::STANDARD),
                    ground_msl_m: field,
                    air: Air::default(),
                    inflow,
                };
                let volts = share * a.motor.max_voltage_v;
                let fast = climb(&p, volts, 0.02, 200_000.0, true);
                let whole = climb(&p, volts, 0.02, 200_000.0, false);
                match (fast, whole) {
                    (
                        DynamicCeiling::Reached {
                            steady_msl_m: s1,
                            peak_msl_m: p1,
                            ..
                        },
                        DynamicCeiling::Reached {
                            steady_msl_m: s2,
                            peak_msl_m: p2,
                            ..
                        },
                    ) => {
                        let climb_m = (s2 - field).max(1.0);
                        // Without the inflow the climb swings about its ceiling, barely damped,
                        // and either way stops where the swing has died down enough.
                        let tol = if inflow { 1e-6 } else { 2e-5 };
                        assert!((s1 - s2).abs() / climb_m < tol, "{a:?}: {s1} against {s2}");
                        assert!(
                            (p1 - p2).abs() / climb_m < 1e-5,
                            "{a:?}: peak {p1} against {p2}"
                        );
                        compared += 1;
                    }
                    (x, y) => assert_eq!(x, y, "{a:?} {payload} kg at {field} m"),
                }
            }
        }
        assert!(compared >= 11, "{compared} climbs compared");
    }

    #[test]
    fn accelerometer_reads_one_g_up_at_rest() {
        let p = plant(DensityModel::Isa);
        let s = State::at_rest(0.0);
        let f = p.specific_force_body(&s, &[0.0; 4]);
        assert!((f[2] - G0_M_S2).abs() < 1e-12 && f[0] == 0.0 && f[1] == 0.0);
    }
}
