//! The controller's unit tests: modes, failsafes and the step's edges on hand-made frames.

use super::*;

fn at_rest(t_us: u64) -> HostMessage {
    HostMessage::Sensor(SensorFrame {
        time_us: t_us,
        baro_pressure_pa: 101_325.0,
        baro_temperature_k: 288.15,
        accel_m_s2: [0.0, 0.0, G0],
        gyro_rad_s: [0.0; 3],
        battery_v: 5.0,
    })
}

fn cmd(fc: &mut FlightController, c: Command) -> Outcome {
    fc.on_command(&CommandFrame { seq: 1, command: c }).outcome
}

fn take_off(fc: &mut FlightController, altitude_agl_m: f32) -> Outcome {
    cmd(fc, Command::TakeOff { altitude_agl_m })
}

fn set_altitude(fc: &mut FlightController, altitude_agl_m: f32) -> Outcome {
    cmd(fc, Command::SetAltitude { altitude_agl_m })
}

#[test]
fn arming_needs_sensors_and_modes_refuse_nonsense() {
    let mut fc = FlightController::default();
    assert_eq!(
        cmd(&mut fc, Command::Arm),
        Outcome::Rejected(RejectReason::SensorsNotReady)
    );
    assert_eq!(
        cmd(&mut fc, Command::Land),
        Outcome::Rejected(RejectReason::NotFlying)
    );
    assert_eq!(
        take_off(&mut fc, 5.0),
        Outcome::Rejected(RejectReason::NotArmed)
    );
    fc.handle(&at_rest(0));
    fc.handle(&at_rest(1000));
    assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
    assert_eq!(fc.mode(), FlightMode::Preflight);
    assert_eq!(
        cmd(&mut fc, Command::Arm),
        Outcome::Rejected(RejectReason::NotDisarmed)
    );
    assert_eq!(
        take_off(&mut fc, f32::NAN),
        Outcome::Rejected(RejectReason::OutOfRange)
    );
    assert_eq!(fc.mode(), FlightMode::Preflight);
    assert_eq!(take_off(&mut fc, 5.0), Outcome::Accepted);
    assert_eq!(
        cmd(&mut fc, Command::Disarm),
        Outcome::Rejected(RejectReason::NotOnGround)
    );
    assert_eq!(fc.mode(), FlightMode::Takeoff);
}

/// A setpoint below the take-off's least height (the ground, which a hold would sit on armed
/// at hover throttle) is refused in flight and changes nothing; the least height is taken.
#[test]
fn a_setpoint_on_the_ground_is_refused() {
    let mut fc = FlightController::default();
    fc.handle(&at_rest(0));
    fc.handle(&at_rest(1000));
    assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
    assert_eq!(take_off(&mut fc, 5.0), Outcome::Accepted);
    for below in [0.0, 0.49, -0.0, f32::NAN] {
        let before = fc.setpoint_msl_m;
        assert_eq!(
            set_altitude(&mut fc, below),
            Outcome::Rejected(RejectReason::OutOfRange),
            "{below}"
        );
        assert_eq!(fc.mode(), FlightMode::Takeoff);
        assert_eq!(fc.setpoint_msl_m.to_bits(), before.to_bits());
    }
    assert_eq!(set_altitude(&mut fc, MIN_SETPOINT_AGL_M), Outcome::Accepted);
}

#[test]
fn a_resent_sensor_frame_gets_the_same_answer_and_changes_nothing() {
    let mut once = FlightController::default();
    let mut twice = FlightController::default();
    let frame = |k: u64| {
        let mut m = at_rest(k * 4_000);
        if let HostMessage::Sensor(s) = &mut m {
            // A climb and some vibration, so that every step changes the state.
            s.baro_pressure_pa -= 0.5 * k.saturating_sub(300) as f32;
            s.accel_m_s2[2] += 0.2 * ((k % 7) as f32 - 3.0);
        }
        m
    };
    for k in 0..800u64 {
        if k == 250 {
            for fc in [&mut once, &mut twice] {
                assert_eq!(cmd(fc, Command::Arm), Outcome::Accepted);
                let takeoff = Command::TakeOff {
                    altitude_agl_m: 5.0,
                };
                assert_eq!(cmd(fc, takeoff), Outcome::Accepted);
            }
        }
        let a = once.handle(&frame(k));
        let b = twice.handle(&frame(k));
        let again = twice.handle(&frame(k));
        assert_eq!(a, b, "step {k}");
        assert_eq!(b, again, "step {k}: the resend's answer");
    }
    // Still flying (the synthetic climb has no acceleration behind it: with the bias known
    // from the ground the filter may refuse it as a barometer fault, which is a failsafe).
    assert!(matches!(
        once.mode(),
        FlightMode::Takeoff | FlightMode::Hold | FlightMode::Failsafe
    ));
}

/// Arming rests on the latest frame: one whose IMU or battery reading was refused, or a
/// battery that jumped out of range a moment ago (the filter still lagging), refuses it.
/// Before, both armed (found by a client written from the wire document).
#[test]
fn arming_is_refused_on_a_bad_last_frame_or_a_battery_that_just_jumped() {
    let settle = |fc: &mut FlightController| {
        for k in 0..500 {
            fc.handle(&at_rest(k * 4_000));
        }
    };
    let mut fc = FlightController::default();
    settle(&mut fc);
    let mut bad = match at_rest(2_000_000) {
        HostMessage::Sensor(s) => s,
        _ => unreachable!(),
    };
    bad.accel_m_s2 = [f32::NAN; 3];
    fc.handle(&HostMessage::Sensor(bad));
    assert_eq!(
        cmd(&mut fc, Command::Arm),
        Outcome::Rejected(RejectReason::SensorsNotReady)
    );
    let mut fc = FlightController::default();
    settle(&mut fc);
    let mut high = bad;
    high.accel_m_s2 = [0.0, 0.0, G0];
    high.battery_v = 6.5; // paper-lab's nominal is 5 V: 1.3 times
    fc.handle(&HostMessage::Sensor(high));
    assert!(fc.battery_v().is_some_and(|v| v < 6.0), "the filter lags");
    assert_eq!(
        cmd(&mut fc, Command::Arm),
        Outcome::Rejected(RejectReason::BatteryHigh)
    );
}

/// Armed, then a frame whose IMU is refused: the take-off is refused too, and accepted
/// once the frames are whole again.
#[test]
fn a_take_off_is_refused_on_a_bad_last_frame() {
    let mut fc = FlightController::default();
    for k in 0..500 {
        fc.handle(&at_rest(k * 4_000));
    }
    assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
    let mut bad = match at_rest(2_000_000) {
        HostMessage::Sensor(s) => s,
        _ => unreachable!(),
    };
    bad.gyro_rad_s = [f32::INFINITY; 3];
    fc.handle(&HostMessage::Sensor(bad));
    let takeoff = Command::TakeOff {
        altitude_agl_m: 5.0,
    };
    assert_eq!(
        cmd(&mut fc, takeoff),
        Outcome::Rejected(RejectReason::SensorsNotReady)
    );
    assert_eq!(fc.mode(), FlightMode::Preflight);
    fc.handle(&at_rest(2_004_000));
    assert_eq!(cmd(&mut fc, takeoff), Outcome::Accepted);
}

#[test]
fn arming_is_refused_when_it_cannot_lift() {
    let mut fc = FlightController::default();
    fc.handle(&at_rest(0));
    assert_eq!(
        cmd(
            &mut fc,
            Command::SetParam {
                param: ParamId::PayloadKg,
                value: 50.0
            }
        ),
        Outcome::Accepted
    );
    assert_eq!(
        cmd(&mut fc, Command::Arm),
        Outcome::Rejected(RejectReason::CannotLift)
    );
    assert_eq!(fc.mode(), FlightMode::Disarmed);
    match fc.handle(&at_rest(1000)) {
        FirmwareMessage::Actuator(a) => {
            assert!(a.status.has(Status::CANNOT_LIFT));
            assert_eq!(a.motor, [0.0; 4]);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn implausible_sensor_frames_are_flagged_and_outputs_stay_bounded() {
    let mut fc = FlightController::default();
    fc.handle(&at_rest(0));
    let bad = HostMessage::Sensor(SensorFrame {
        time_us: 1000,
        baro_pressure_pa: f32::NAN,
        baro_temperature_k: f32::INFINITY,
        accel_m_s2: [f32::NAN; 3],
        gyro_rad_s: [f32::NEG_INFINITY; 3],
        battery_v: -1.0,
    });
    match fc.handle(&bad) {
        FirmwareMessage::Actuator(a) => {
            assert!(a.status.has(Status::SENSOR_REJECTED));
            assert!(a.motor.iter().all(|m| (0.0..=1.0).contains(m)));
            assert!(a.altitude_msl_m.is_finite());
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(fc.counters.sensor_rejected, 1);
}

#[test]
fn ceiling_guard_clamps_the_setpoint() {
    let mut fc = FlightController::new(Params::for_airframe(&aloft_shared::airframe::PAPER_LAB));
    fc.params.payload_kg = 1.0;
    fc.handle(&at_rest(0));
    assert_eq!(cmd(&mut fc, Command::Arm), Outcome::Accepted);
    assert_eq!(take_off(&mut fc, 15_000.0), Outcome::Accepted);
    match fc.handle(&at_rest(1000)) {
        FirmwareMessage::Actuator(a) => {
            assert!(a.status.has(Status::SETPOINT_CLAMPED));
            assert!(a.status.has(Status::CEILING_VALID));
            assert!(fc.setpoint_msl_m < a.ceiling_msl_m);
        }
        other => panic!("{other:?}"),
    }
}

/// The board's gravity agrees with the shared `f64` law over the altitudes it knows, and
/// stays finite on any input.
#[test]
fn local_gravity_is_the_shared_law_in_f32() {
    for h in (-1_000..=25_000).step_by(250) {
        let want = aloft_shared::gravity_m_s2(f64::from(h)) as f32;
        let got = super::local_gravity(h as f32);
        assert!((got - want).abs() < 2e-6 * want, "{h} m: {got} for {want}");
    }
    for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1e30, 1e30] {
        assert!(super::local_gravity(x).is_finite());
    }
}

/// The weight meter weighs a machine that dropped a payload in the air (judged against the
/// mass flown alone, it took it for one on its legs and weighed nothing more), and still
/// takes a thrust cut on the legs for the ground carrying the weight.
#[test]
fn the_weight_meter_weighs_a_machine_lighter_than_the_mass_flown() {
    use weight::{WeightSample, GROUND_CARRIES_SHARE};
    let dt = 0.004;
    let flown_kg = 2.0;
    let sample = |thrust_n: f32, force_m_s2: f32, mass_kg: f32| WeightSample {
        thrust_n,
        force_m_s2,
        climb_m_s: 0.0,
        agl_m: 1.0,
        airborne: true,
        carried: thrust_n >= GROUND_CARRIES_SHARE * force_m_s2 * mass_kg
            || force_m_s2 > G0 + weight::OFF_LEGS_ACCEL_M_S2,
    };
    let mut m = WeightMeter::default();
    for _ in 0..500 {
        m.step(&sample(flown_kg * G0, G0, flown_kg), dt);
    }
    assert!((m.mass_kg() - flown_kg).abs() < 1e-3, "{}", m.mass_kg());
    // A third of the mass dropped: the same thrust lifts the rest at half a g, and the loop
    // brings the thrust down to its weight over 0.4 s.
    let light_kg = 1.3;
    for k in 0..500 {
        let ramp = ((k as f32 - 50.0) / 100.0).clamp(0.0, 1.0);
        let thrust = (flown_kg - (flown_kg - light_kg) * ramp) * G0;
        m.step(&sample(thrust, thrust / light_kg, flown_kg), dt);
    }
    assert!(
        m.air_s() > 1.9,
        "the meter stopped weighing: {} s",
        m.air_s()
    );
    assert!((m.mass_kg() - light_kg).abs() < 1e-2, "{} kg", m.mass_kg());
    // On the legs: the thrust cut by half in a step, the accelerometer at 1 g.
    m.step(&sample(0.5 * light_kg * G0, G0, flown_kg), dt);
    assert_eq!(m.air_s(), 0.0);
}
