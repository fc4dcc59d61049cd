//! Criterion bench of the whole 10 s experiment in one process (plant RK4 x 4 substeps +
//! RBF-STSMC at 1 kHz, metrics), k-means excluded (it runs once at configure).

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_controller::ControllerKind;
use rbfst_shared::scenario::{build_controller, DesiredTrajectory};
use rbfst_tools::sim::{simulate_with, SimConfig};

fn bench(c: &mut Criterion) {
    let cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").unwrap());
    let ctrl = build_controller(cfg.kind, &cfg.gains, &cfg.trajectory, 1e-3).unwrap();
    c.bench_function("experiment_10s_rbf_stsmc", |b| {
        b.iter(|| {
            let mut k = ctrl.clone();
            simulate_with(&cfg, &mut k, false)
        })
    });
    let mut one = cfg.clone();
    one.plant.substeps = 1;
    c.bench_function("experiment_10s_rbf_stsmc_1_substep", |b| {
        b.iter(|| {
            let mut k = ctrl.clone();
            simulate_with(&one, &mut k, false)
        })
    });
}

criterion_group! {
    name = experiment;
    config = Criterion::default().sample_size(10).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(5));
    targets = bench
}
criterion_main!(experiment);
