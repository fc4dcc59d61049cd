//! The RBF centres of SPEC §2 (120 centres) on the 10 s trajectories' 10 001 samples at 1 ms:
//! k-means on the 12-D points against k-means in their hull's coordinates, and on the hull at
//! sparser samplings (`_dt10ms` is what the build uses, `KMEANS_SAMPLE_S`), in one run.
//!
//! `cargo bench -p rbfst-scenario --bench centres` (docs/performance.md).

use criterion::{criterion_group, criterion_main, Criterion};
use rbfst_scenario::kmeans::{kmeans, kmeans_on_hull};
use rbfst_scenario::scenario::{kmeans_data, DesiredTrajectory, KMEANS_MAX_ITERATIONS, KMEANS_SEED, RBF_NODES};

fn bench(c: &mut Criterion) {
    for name in ["quintic", "sine"] {
        let Ok(traj) = DesiredTrajectory::from_name(name) else { return };
        let Ok(x) = kmeans_data(&traj, 1e-3) else { return };
        let w = vec![1.0; x.len()];
        c.bench_function(&format!("centres_{name}_points"), |b| b.iter(|| kmeans(&x, &w, RBF_NODES, KMEANS_SEED, KMEANS_MAX_ITERATIONS)));
        c.bench_function(&format!("centres_{name}_hull"), |b| b.iter(|| kmeans_on_hull(&x, &w, RBF_NODES, KMEANS_SEED, KMEANS_MAX_ITERATIONS)));
        for dt in [2e-3, 5e-3, 10e-3] {
            let Ok(x) = kmeans_data(&traj, dt) else { return };
            let w = vec![1.0; x.len()];
            c.bench_function(&format!("centres_{name}_hull_dt{}ms", dt * 1e3), |b| b.iter(|| kmeans_on_hull(&x, &w, RBF_NODES, KMEANS_SEED, KMEANS_MAX_ITERATIONS)));
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
