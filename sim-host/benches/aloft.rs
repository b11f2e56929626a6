//! `cargo bench -p sim-host`: how fast the loop runs and how sweeps grow. Figures and the
//! machine they came from are in `BENCHMARKS.md`.

use std::hint::black_box;

use aloft_firmware::flight::FlightController;
use aloft_shared::airframe::{F450_3S, PAPER_LAB};
use aloft_shared::atmosphere::DensityModel;
use aloft_shared::dynamics::{Air, Plant, State};
use aloft_shared::protocol::{
    decode, encode, ActuatorFrame, FirmwareMessage, FlightMode, HostMessage, SensorFrame, Status,
    MAX_FRAME_LEN,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use sim_host::ara::{AraGrid, Method};
use sim_host::fly::{fly, FlightPlan};
use sim_host::link::{InProcess, Link};
use sim_host::sim::{Sim, SimConfig};

fn hover_plant() -> (Plant, State, [f64; 4]) {
    let plant = Plant {
        airframe: F450_3S,
        mass_kg: F450_3S.mass_kg + 0.3,
        density: DensityModel::Isa.profile(aloft_shared::atmosphere::Conditions::STANDARD),
        ground_msl_m: 0.0,
        air: Air::default(),
        inflow: true,
    };
    let mut s = State::at_rest(0.0);
    s.position_m[2] = 10.0;
    s.attitude_rad = [0.02, -0.01, 0.3];
    s.rotor_speed_rad_s = [600.0; 4];
    (plant, s, [7.0, 7.1, 6.9, 7.0])
}

fn sensor(time_us: u64) -> SensorFrame {
    SensorFrame {
        time_us,
        baro_pressure_pa: 101_200.0,
        baro_temperature_k: 288.0,
        accel_m_s2: [0.01, -0.02, 9.81],
        gyro_rad_s: [0.001, 0.0, -0.002],
        battery_v: 11.1,
    }
}

fn grid(voltages: Vec<f64>, payloads: Vec<f64>, fields: Vec<f64>, devs: Vec<f64>) -> AraGrid {
    AraGrid {
        voltages,
        payloads_kg: payloads,
        field_elevations_m: fields,
        isa_devs_k: devs,
        qnh_pa: 101_325.0,
        density: DensityModel::Isa,
        service_margin: 1.15,
        battery: None,
    }
}

/// A grid of about `n` cells over voltage and payload (benchmarks are named by the exact count).
fn grid_of(n: usize) -> AraGrid {
    let payloads = (n as f64).sqrt().round().max(1.0) as usize;
    let voltages = n.div_ceil(payloads);
    grid(
        (0..voltages)
            .map(|i| 8.0 + 3.1 * i as f64 / voltages as f64)
            .collect(),
        (0..payloads)
            .map(|j| 0.6 * j as f64 / payloads as f64)
            .collect(),
        vec![0.0],
        vec![0.0],
    )
}

fn steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    let (plant, state, v) = hover_plant();
    g.bench_function("plant_rk4", |b| {
        let mut s = state;
        b.iter(|| {
            plant.step(&mut s, black_box(&v), 1e-3);
            if s.position_m[2] < 1.0 {
                s = state;
            }
        })
    });
    g.bench_function("firmware_control", |b| {
        let mut fc = FlightController::new(aloft_firmware::params::Params::for_airframe(&F450_3S));
        let mut t = 0u64;
        b.iter(|| {
            t += 1_000;
            black_box(fc.on_sensor(black_box(&sensor(t))))
        })
    });
    g.bench_function("closed_loop_in_process", |b| {
        let mut sim = Sim::new(SimConfig::new(F450_3S)).unwrap();
        let mut link = InProcess::new();
        let mut motor = [0.0f32; 4];
        b.iter(|| {
            let s = sim.sensor_frame();
            if let Ok(FirmwareMessage::Actuator(a)) = link.exchange(&HostMessage::Sensor(s)) {
                motor = a.motor;
            }
            sim.advance(black_box(motor));
        })
    });
    g.finish();
}

fn frames(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame");
    let host = HostMessage::Sensor(sensor(123_456_789));
    let fw = FirmwareMessage::Actuator(ActuatorFrame {
        time_us: 123_456_789,
        motor: [0.51, 0.52, 0.5, 0.49],
        mode: FlightMode::Hold,
        altitude_msl_m: 1234.5,
        climb_rate_m_s: -0.25,
        ceiling_msl_m: 8340.0,
        ceiling_sigma_m: 240,
        status: Status::default(),
        board_time_us: 0,
    });
    let mut buf = [0u8; MAX_FRAME_LEN];
    g.bench_function("encode_sensor", |b| {
        b.iter(|| encode(black_box(&host), &mut buf).unwrap())
    });
    let n = encode(&host, &mut buf).unwrap();
    let sensor_frame = buf[..n].to_vec();
    g.bench_function("decode_sensor", |b| {
        b.iter(|| {
            decode::<HostMessage>(black_box(&sensor_frame[..sensor_frame.len() - 1])).unwrap()
        })
    });
    g.bench_function("encode_actuator", |b| {
        b.iter(|| encode(black_box(&fw), &mut buf).unwrap())
    });
    let n = encode(&fw, &mut buf).unwrap();
    let actuator_frame = buf[..n].to_vec();
    g.bench_function("decode_actuator", |b| {
        b.iter(|| {
            decode::<FirmwareMessage>(black_box(&actuator_frame[..actuator_frame.len() - 1]))
                .unwrap()
        })
    });
    g.finish();
}

fn flights(c: &mut Criterion) {
    let mut g = c.benchmark_group("flight");
    g.sample_size(10);
    // Flights of about 15, 30 and 60 s at 1 kHz: 1.5 s to the take-off command, the hold, and
    // about 10 s of landing from 10 m (named by the flight's simulated length, s).
    for flight_s in [15u32, 30, 60] {
        let plan = FlightPlan::new(10.0, f64::from(flight_s) - 11.5);
        let mut sim = Sim::new(SimConfig::new(F450_3S)).unwrap();
        let r = fly(&mut sim, &mut InProcess::new(), &plan, None).unwrap();
        let length_s = (r.sim_steps as f64 / 1_000.0).round() as u32;
        g.bench_with_input(
            BenchmarkId::new("in_process_1khz_s", length_s),
            &plan,
            |b, p| {
                b.iter(|| {
                    let mut sim = Sim::new(SimConfig::new(F450_3S)).unwrap();
                    fly(&mut sim, &mut InProcess::new(), p, None).unwrap()
                })
            },
        );
    }
    g.finish();
}

/// Issue 14's `verify` figure: twenty-second flights at 250 Hz, watched by the safety monitor
/// as `verify` watches them (`scenario::run`), 100 at a time on both cores (`rayon`). Each
/// takes off to 5 m, holds 8.8 s and lands: 20.0 s of simulated time, 5,003 closed-loop steps. (A
/// `verify` campaign draws flights of 5 to 150 s at 250 to 1,000 Hz, so its own flights per
/// second are of other lengths.)
fn campaign(c: &mut Criterion) {
    use rayon::prelude::*;
    use sim_host::scenario::{self, Scenario};
    let text = "name = \"twenty seconds\"\n[world]\nrate_hz = 250.0\n\
                [flight]\ntarget_alt_m = 5.0\nhold_s = 8.8\n[expect]\ninvariants = true\n";
    let s = Scenario::parse(text, std::path::Path::new("twenty.toml")).unwrap();
    let v = scenario::run(&s, &mut InProcess::new());
    assert!(v.pass(), "the benchmark's flight flies: {v:?}");
    let mut g = c.benchmark_group("verify");
    g.sample_size(10);
    g.throughput(Throughput::Elements(100));
    g.bench_function("twenty_second_flights_250hz_x100_both_cores", |b| {
        b.iter(|| {
            (0..100)
                .into_par_iter()
                .map(|_| scenario::run(&s, &mut InProcess::new()).pass())
                .filter(|&p| p)
                .count()
        })
    });
    g.finish();
}

fn ara(c: &mut Criterion) {
    let mut g = c.benchmark_group("ara");
    g.sample_size(10);
    let paper = grid(
        vec![1.0, 2.0, 3.0, 4.0, 5.0],
        vec![0.5, 0.75, 1.0],
        vec![0.0],
        vec![0.0],
    );
    g.bench_function("paper_grid_static", |b| {
        b.iter(|| paper.solve(&PAPER_LAB, Method::Static).unwrap())
    });
    g.bench_function("paper_grid_dynamic", |b| {
        b.iter(|| paper.solve(&PAPER_LAB, Method::Dynamic).unwrap())
    });
    let big = grid_of(10_000);
    g.throughput(Throughput::Elements(big.len() as u64));
    g.bench_function("sweep_10k_static_all_cores", |b| {
        b.iter(|| big.solve(&F450_3S, Method::Static).unwrap())
    });
    g.finish();

    // Scaling: cells and cores.
    let mut g = c.benchmark_group("ara_scaling");
    g.sample_size(10);
    for n in [10usize, 100, 1_000, 10_000, 100_000] {
        let sweep = grid_of(n);
        g.throughput(Throughput::Elements(sweep.len() as u64));
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            g.bench_with_input(
                BenchmarkId::new(format!("static_{threads}_threads"), sweep.len()),
                &sweep,
                |b, s| b.iter(|| pool.install(|| s.solve(&F450_3S, Method::Static).unwrap())),
            );
        }
    }
    // The dynamic method flies every cell for minutes of simulated time: a small grid.
    let sweep = grid_of(8);
    g.throughput(Throughput::Elements(sweep.len() as u64));
    g.bench_with_input(
        BenchmarkId::new("dynamic_2_threads", sweep.len()),
        &sweep,
        |b, s| b.iter(|| s.solve(&F450_3S, Method::Dynamic).unwrap()),
    );
    g.finish();
}

criterion_group!(benches, steps, frames, flights, campaign, ara);
criterion_main!(benches);
