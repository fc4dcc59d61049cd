//! Criterion benches of the whole 10 s experiment in one process (issue 3, point 7: target
//! < 20 ms) and of its two shares:
//!
//! - `experiment_10s_rbf_stsmc`: the default (plant RK3, one step per ms, + RBF-STSMC at 1 kHz
//!   + metrics), k-means excluded (it runs once at configure);
//! - `experiment_10s_rbf_stsmc_rk4x4`: the same with the reference integrator (RK4, 4 steps
//!   per ms: the default before docs/integration.md);
//! - `plant_10s_rk3` / `plant_10s_rk4x4`: the plant alone, 10 000 steps of 1 ms replaying the
//!   torques of the default run (so the RK3 plant goes through exactly the default run's
//!   states), so the plant's cost per simulated ms is the median / 10 000. (A fixed torque,
//!   as before, spun the free arm up until RK3 diverged at 5.7 s: 43 % of the steps were then
//!   refused evaluations at |q| ~ 1e30, timing libm's argument reduction.)
//! - `controller_10s_rbf_stsmc`: the controller alone on the plant's recorded states (10 001
//!   steps of the default run), so the controller's share is visible too.
//! - `..._reference`: the same on the reference layer alone (`ReferenceKernels` for the plant
//!   and the controller; the metrics keep the fast tool0 position), docs/performance.md.

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_controller::{ControllerKind, JointController, JointVec, State, Trajectory};
use rbfst_controller::{Model, RbfNetwork, ReferenceKernels, SlidingModeController};
use rbfst_plant::{Integrator, Plant, PlantConfig};
use rbfst_scenario::scenario::{build_controller, tick_time_s, DesiredTrajectory};
use rbfst_scenario::scenario::{rbf_centres, RBF_NODES};
use rbfst_tools::sim::{simulate_on, simulate_with, SimConfig};
use std::hint::black_box;

fn plant_10s<K: rbfst_controller::Kernels<f64>>(cfg: &PlantConfig, q0: JointVec<f64>, taus: &[JointVec<f64>]) -> JointVec<f64> {
    let mut p = Plant::<K>::with_kernels(cfg.clone(), q0);
    let mut diverged = 0;
    for (k, tau) in taus.iter().enumerate() {
        diverged += p.step(tau, tick_time_s(k as u64, 1_000_000), 1e-3).diverged as u32;
    }
    assert_eq!(diverged, 0, "the replayed plant diverged");
    p.q
}

fn bench(c: &mut Criterion) {
    // The f64 kernels this CPU runs.
    eprintln!("f64 RBF kernels: {}", rbfst_kernels::f64_kernels());
    let cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").unwrap());
    let ctrl = build_controller(cfg.kind, &cfg.model, &cfg.gains, &cfg.trajectory, 1e-3).unwrap();
    c.bench_function("experiment_10s_rbf_stsmc", |b| {
        b.iter(|| {
            let mut k = ctrl.clone();
            simulate_with(&cfg, &mut k, false)
        })
    });
    let (centres, width) = rbf_centres(&cfg.trajectory, RBF_NODES, 1e-3).unwrap();
    let arr: [[f64; 12]; RBF_NODES] = centres.try_into().unwrap();
    let reference = SlidingModeController::<f64, RBF_NODES, ReferenceKernels>::new(cfg.kind, Model::ur10(), &cfg.gains, RbfNetwork::new(arr, width).unwrap()).unwrap();
    c.bench_function("experiment_10s_rbf_stsmc_reference", |b| {
        b.iter(|| {
            let mut k = reference.clone();
            simulate_on::<ReferenceKernels, _>(&cfg, &mut k, false)
        })
    });
    let mut rk4 = cfg.clone();
    rk4.plant = rk4.plant.with_integrator(Integrator::Rk4);
    c.bench_function("experiment_10s_rbf_stsmc_rk4x4", |b| {
        b.iter(|| {
            let mut k = ctrl.clone();
            simulate_with(&rk4, &mut k, false)
        })
    });

    // The default run, recorded: the controller's states and the torques it commanded.
    let q0 = cfg.trajectory.start();
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(cfg.plant.clone(), q0);
    let mut k = ctrl.clone();
    k.activate(0.0, &State { q: plant.q, qd: plant.qd });
    let mut samples = Vec::with_capacity(10_001);
    let mut taus = Vec::with_capacity(10_000);
    for i in 0..=10_000u64 {
        let t = tick_time_s(i, 1_000_000);
        let state = State { q: plant.q, qd: plant.qd };
        let r = cfg.trajectory.sample(t);
        let out = k.step(t, &state, &r);
        samples.push((t, state, r));
        if i < 10_000 {
            plant.step(&out.tau, t, 1e-3);
            taus.push(out.tau);
        }
    }
    c.bench_function("plant_10s_rk3", |b| b.iter(|| plant_10s::<rbfst_kernels::Tuned>(black_box(&cfg.plant), q0, &taus)));
    c.bench_function("plant_10s_rk3_reference", |b| b.iter(|| plant_10s::<ReferenceKernels>(black_box(&cfg.plant), q0, &taus)));
    c.bench_function("plant_10s_rk4x4", |b| b.iter(|| plant_10s::<rbfst_kernels::Tuned>(black_box(&rk4.plant), q0, &taus)));

    // The controller alone, on the states of the default run.
    c.bench_function("controller_10s_rbf_stsmc", |b| b.iter(|| replay(&ctrl, &samples)));
    c.bench_function("controller_10s_rbf_stsmc_reference", |b| b.iter(|| replay(&reference, &samples)));
}

/// The controller's steps on recorded samples; the sum of joint 6's torques.
fn replay<C: JointController<f64> + Clone>(ctrl: &C, samples: &[(f64, State<f64>, rbfst_controller::Reference<f64>)]) -> f64 {
    let mut k = ctrl.clone();
    k.activate(0.0, &samples[0].1);
    samples.iter().map(|(t, state, r)| k.step(*t, state, r).tau[5]).sum()
}

criterion_group! {
    name = experiment;
    config = Criterion::default().sample_size(10).warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(5));
    targets = bench
}
criterion_main!(experiment);
