//! Criterion benches of the dynamics: RNEA, CRBA, M0 + nle together, the CRBA + Cholesky
//! forward dynamics, the ABA (what the plant evaluates 3 times per simulated ms) and the tool0
//! forward kinematics (the metrics'), f64 and f32, in the reference; `..._tuned` is the fast
//! layer's RNEA, ABA and tool0 position; `aba_f64_lanes_four` four ABAs in the lanes of
//! `rbfst_kernels::lanes` against `aba_f64_tuned_four`, four scalar ones.

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_controller::aba::{aba, AbaModel, AbaWorkspace};
use rbfst_controller::{dynamics, JointVec, Kernels, Model, Workspace};
use rbfst_kernels::{FastReal, Tuned};
use std::hint::black_box;

fn bench_scalar<T: FastReal>(c: &mut Criterion, name: &str) {
    let model: Model<T> = Model::<f64>::ur10().cast();
    let mut ws = Workspace::<T>::new();
    let q = JointVec::from([0.3, -1.2, 0.8, -1.0, 0.5, 0.2].map(T::of_f64));
    let qd = JointVec::from([0.5, -0.3, 0.4, 1.0, -0.8, 1.5].map(T::of_f64));
    let qdd = JointVec::from([1.0, 2.0, -1.0, 0.5, 0.1, -2.0].map(T::of_f64));
    let tau = JointVec::from([10.0, -50.0, 20.0, 1.0, 0.5, 0.2].map(T::of_f64));
    c.bench_function(&format!("rnea_{name}"), |b| b.iter(|| dynamics::rnea(&model, &mut ws, black_box(&q), black_box(&qd), black_box(&qdd))));
    c.bench_function(&format!("crba_{name}"), |b| b.iter(|| dynamics::crba(&model, &mut ws, black_box(&q))));
    c.bench_function(&format!("m0_and_nle_{name}"), |b| b.iter(|| dynamics::mass_matrix_and_nle(&model, &mut ws, black_box(&q), black_box(&qd))));
    c.bench_function(&format!("forward_dynamics_{name}"), |b| b.iter(|| dynamics::forward_dynamics(&model, &mut ws, black_box(&q), black_box(&qd), black_box(&tau))));
    let am = AbaModel::new(&model);
    let mut aws = AbaWorkspace::<T>::new();
    c.bench_function(&format!("aba_{name}"), |b| b.iter(|| aba(&am, &mut aws, black_box(&q), black_box(&qd), black_box(&tau))));
    c.bench_function(&format!("tool0_pose_{name}"), |b| b.iter(|| dynamics::tool0_pose(&model, &mut ws, black_box(&q))));
    c.bench_function(&format!("tool0_position_{name}"), |b| b.iter(|| dynamics::tool0_position(&model, &mut ws, black_box(&q))));
    c.bench_function(&format!("rnea_{name}_tuned"), |b| b.iter(|| <Tuned as Kernels<T>>::rnea(&model, &mut ws, black_box(&q), black_box(&qd), black_box(&qdd))));
    let sc = <Tuned as Kernels<T>>::joint_sin_cos(&q);
    c.bench_function(&format!("aba_{name}_tuned"), |b| b.iter(|| <Tuned as Kernels<T>>::aba_sin_cos(&am, &mut aws, black_box(&sc), black_box(&qd), black_box(&tau))));
    c.bench_function(&format!("tool0_position_{name}_tuned"), |b| b.iter(|| <Tuned as Kernels<T>>::tool0_position(&model, &mut ws, black_box(&q))));
}

/// Four UR10 ABAs: in the lanes of [`rbfst_kernels::lanes`] against four of the fast layer's
/// scalar ones (the plant's RK stage of four runs). Each call's input depends on the previous
/// call's result (`qd += 1e-9 qdd`), as an RK stage's does: the time is the chain's latency,
/// not the throughput of independent calls that the out-of-order core would overlap.
fn bench_lanes(c: &mut Criterion) {
    use rbfst_kernels::lanes::{aba_sin_cos_x4, aba_sin_cos_x4_portable, gather_joints, gather_sin_cos, lanes_model, F64x4};
    let am = AbaModel::new(&Model::<f64>::ur10());
    let qs: [JointVec<f64>; 4] = core::array::from_fn(|l| JointVec::from([0.3, -1.2, 0.8, -1.0, 0.5, 0.2].map(|x| x + 0.1 * l as f64)));
    let qd0 = JointVec::from([0.5, -0.3, 0.4, 1.0, -0.8, 1.5]);
    let tau = JointVec::from([10.0, -50.0, 20.0, 1.0, 0.5, 0.2]);
    let sc = qs.map(|q| <Tuned as Kernels<f64>>::joint_sin_cos(&q));
    let mut aws = AbaWorkspace::<f64>::new();
    // One chain, as the study ran its runs one after the other.
    let mut qd = qd0;
    c.bench_function("aba_f64_tuned_four", |b| {
        b.iter(|| {
            for s in &sc {
                let qdd = <Tuned as Kernels<f64>>::aba_sin_cos(&am, &mut aws, s, &qd, black_box(&tau));
                qd += qdd * 1e-9;
            }
        })
    });
    let lm = lanes_model([&am; 4]).expect("one chain");
    let mut lws = AbaWorkspace::<F64x4>::new();
    let scl = gather_sin_cos(&sc);
    let taul = gather_joints([&tau; 4]);
    for (name, kernel) in
        [("aba_f64_lanes_four_portable", aba_sin_cos_x4_portable as fn(&_, &mut _, &_, &_, &_) -> _), ("aba_f64_lanes_four", |m: &_, w: &mut _, s: &_, q: &_, t: &_| aba_sin_cos_x4(m, w, s, q, t))]
    {
        let mut qdl = gather_joints([&qd0; 4]);
        let step = F64x4::splat(1e-9);
        c.bench_function(name, |b| {
            b.iter(|| {
                let qdd = kernel(&lm, &mut lws, &scl, &qdl, black_box(&taul));
                qdl += qdd * step;
            })
        });
    }
}

fn benches(c: &mut Criterion) {
    bench_lanes(c);
    bench_scalar::<f64>(c, "f64");
    bench_scalar::<f32>(c, "f32");
}

criterion_group! {
    name = dyn_benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(dyn_benches);
