//! Criterion bench of one controller step (RBF-STSMC, N = 120, nominal dynamics included),
//! f64 and f32, and of the other laws for comparison.

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, JointController, Model, Quintic, RbfNetwork, Real, SlidingModeController, State, Trajectory};
use std::hint::black_box;

fn make<T: Real>(kind: ControllerKind) -> SlidingModeController<T, 120> {
    // Centres along the paper's trajectory (k-means is the std side's job; any centres cost the same).
    let traj = Quintic::<f64>::paper();
    let c: [[T; RBF_INPUTS]; 120] = core::array::from_fn(|j| {
        let r = traj.sample(j as f64 * 10.0 / 119.0);
        core::array::from_fn(|k| T::c(if k < 6 { r.q[k] } else { r.qd[k - 6] }))
    });
    SlidingModeController::new(kind, Model::<f64>::ur10().cast(), &Gains::default(), RbfNetwork::new(c, T::c(1.0)).unwrap()).unwrap()
}

fn bench_kind<T: Real>(c: &mut Criterion, kind: ControllerKind, name: &str) {
    let mut ctrl = make::<T>(kind);
    let traj = Quintic::<T>::paper();
    let r = traj.sample(T::c(3.0));
    let state = State { q: r.q.map(|x| x + T::c(1e-3)), qd: r.qd };
    ctrl.activate(T::zero(), &state);
    let mut t = T::zero();
    let dt = T::c(1e-3);
    c.bench_function(&format!("step_{}_{name}", kind.name()), |b| {
        b.iter(|| {
            t += dt;
            ctrl.step(black_box(t), black_box(&state), black_box(&r))
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_kind::<f64>(c, ControllerKind::RbfStsmc, "f64");
    bench_kind::<f32>(c, ControllerKind::RbfStsmc, "f32");
    bench_kind::<f64>(c, ControllerKind::Smc, "f64");
    bench_kind::<f64>(c, ControllerKind::Stsmc, "f64");
}

criterion_group! {
    name = step_benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(step_benches);
