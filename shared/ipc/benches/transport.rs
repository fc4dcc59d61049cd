//! Transport micro-benchmarks (criterion).
//!
//! * `sample/*`: one thread, one process: loan + write in place + send (+ notify) of a sample
//!   and its receive on the other endpoint, for `StateSample` and `TorqueSample`.
//! * `pingpong/*`: one process, two threads: the plant publishes a state, a controller thread
//!   answers it with a torque, the plant waits for the answer; with `WaitMode::BusyPoll` and
//!   with `WaitMode::Event` on both sides.
//!
//! `cargo bench -p rbfst-ipc --bench transport`. The two-process floor is
//! `examples/pingpong.rs`.

use std::hint::black_box;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use rbfst_wire::samples::state_flags;

const WAIT: Duration = Duration::from_secs(20);

fn names(tag: &str) -> ServiceNames {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    ServiceNames::new(&format!("rbfst-bench/{}-{n}-{tag}", std::process::id())).unwrap()
}

fn config(mode: WaitMode) -> EndpointConfig {
    EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }
}

fn bench_samples(c: &mut Criterion) {
    let n = names("sample");
    let mut plant = PlantEndpoint::create(&n, &config(WaitMode::Event)).unwrap();
    let mut ctrl = ControllerEndpoint::create(&n, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    let q = [0.1, -1.5, 0.2, -1.5, 0.0, 0.3];
    let qd = [0.0; 6];
    let mut tick = 0u64;

    let mut group = c.benchmark_group("sample");
    group.bench_function("state: loan+write+send+notify+receive", |b| {
        b.iter(|| {
            tick += 1;
            plant.publish_state(tick, 1_000_000, black_box(&q), black_box(&qd), 0).unwrap();
            black_box(ctrl.try_recv_latest_state().unwrap().unwrap());
        })
    });
    let header = {
        plant.publish_state(0, 1_000_000, &q, &qd, 0).unwrap();
        ctrl.try_recv_latest_state().unwrap().unwrap().header
    };
    let tau = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    group.bench_function("torque: loan+write+send+notify+receive", |b| {
        b.iter(|| {
            ctrl.publish_torque(black_box(&header), black_box(&tau), 0, 0).unwrap();
            black_box(plant.try_recv_latest_torque().unwrap().unwrap());
        })
    });
    // The two halves separately (iter_custom: only the half named is timed).
    group.bench_function("state: send (loan+write+send+notify)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                tick += 1;
                let t0 = std::time::Instant::now();
                plant.publish_state(tick, 1_000_000, black_box(&q), black_box(&qd), 0).unwrap();
                total += t0.elapsed();
                black_box(ctrl.try_recv_latest_state().unwrap().unwrap());
            }
            total
        })
    });
    group.bench_function("state: receive (+validate)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                tick += 1;
                plant.publish_state(tick, 1_000_000, black_box(&q), black_box(&qd), 0).unwrap();
                let t0 = std::time::Instant::now();
                black_box(ctrl.try_recv_latest_state().unwrap().unwrap());
                total += t0.elapsed();
            }
            total
        })
    });
    group.bench_function("torque: send (loan+write+send+notify)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let t0 = std::time::Instant::now();
                ctrl.publish_torque(black_box(&header), black_box(&tau), 0, 0).unwrap();
                total += t0.elapsed();
                black_box(plant.try_recv_latest_torque().unwrap().unwrap());
            }
            total
        })
    });
    group.bench_function("torque: receive (+validate)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                ctrl.publish_torque(black_box(&header), black_box(&tau), 0, 0).unwrap();
                let t0 = std::time::Instant::now();
                black_box(plant.try_recv_latest_torque().unwrap().unwrap());
                total += t0.elapsed();
            }
            total
        })
    });
    group.finish();
}

fn bench_pingpong(c: &mut Criterion) {
    let mut group = c.benchmark_group("pingpong");
    for (label, mode) in [("busy_poll", WaitMode::BusyPoll), ("event", WaitMode::Event)] {
        let n = names(label);
        let n2 = n.clone();
        let echo = std::thread::spawn(move || {
            let mut ctrl = ControllerEndpoint::create(&n2, &config(mode)).unwrap();
            ctrl.wait_for_plant(WAIT).unwrap();
            loop {
                // Bounded waits, re-armed: never an unbounded spin.
                let Some(s) = ctrl.wait_state(Duration::from_millis(100)).unwrap() else {
                    if !ctrl.plant_connected() {
                        return;
                    }
                    continue;
                };
                ctrl.publish_torque(&s.header, &s.q, 0, 0).unwrap();
                if s.has(state_flags::END_OF_RUN) {
                    return;
                }
            }
        });
        let mut plant = PlantEndpoint::create(&n, &config(mode)).unwrap();
        plant.wait_for_controller(WAIT).unwrap();
        let q = [0.0; 6];
        let mut tick = 0u64;
        group.bench_function(format!("round_trip_two_threads/{label}"), |b| {
            b.iter(|| {
                let stamp = plant.publish_state(tick, 1_000_000, &q, &q, 0).unwrap();
                tick += 1;
                black_box(plant.wait_torque(stamp.seq, WAIT).unwrap().unwrap());
            })
        });
        let stamp = plant.publish_state(tick, 1_000_000, &q, &q, state_flags::END_OF_RUN).unwrap();
        plant.wait_torque(stamp.seq, WAIT).unwrap().unwrap();
        echo.join().unwrap();
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = bench_samples, bench_pingpong
}
criterion_main!(benches);
