//! Criterion bench of one controller step (RBF-STSMC, N = 120, nominal dynamics included),
//! f64 and f32, and of the other laws for comparison, on the fast layer the binaries run
//! (`rbfst_kernels::Tuned`); `..._reference` is the reference layer alone.
//!
//! Each step is measured twice: in wall-clock time (criterion's default, `step_<law>_<scalar>`)
//! and in the bench thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, `step_<law>_<scalar>_cpu`).
//! On a quiet machine the two agree; on a loaded one (more runnable threads than cores) the
//! wall-clock numbers include the time the thread waited for a core, the CPU-time ones do not.

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, JointController, Kernels, Model, Quintic, RbfNetwork, Real, ReferenceKernels, SlidingModeController, State, Trajectory};
use rbfst_kernels::Tuned;
use std::hint::black_box;

fn make<T: Real, K: Kernels<T>>(kind: ControllerKind) -> SlidingModeController<T, 120, K> {
    // Centres along the paper's trajectory (k-means is the std side's job; any centres cost the same).
    let traj = Quintic::<f64>::paper();
    let c: [[T; RBF_INPUTS]; 120] = core::array::from_fn(|j| {
        let r = traj.sample(j as f64 * 10.0 / 119.0);
        core::array::from_fn(|k| T::of_f64(if k < 6 { r.q[k] } else { r.qd[k - 6] }))
    });
    SlidingModeController::new(kind, Model::<f64>::ur10().cast(), &Gains::default(), RbfNetwork::new(c, T::of_f64(1.0)).unwrap()).unwrap()
}

fn bench_kind<T: Real, K: Kernels<T>, M: Measurement + 'static>(c: &mut Criterion<M>, kind: ControllerKind, name: &str, suffix: &str) {
    let mut ctrl = make::<T, K>(kind);
    let traj = Quintic::<T>::paper();
    let r = traj.sample(T::of_f64(3.0));
    let state = State { q: r.q.map(|x| x + T::of_f64(1e-3)), qd: r.qd };
    ctrl.activate(T::zero(), &state);
    let mut t = T::zero();
    let dt = T::of_f64(1e-3);
    c.bench_function(&format!("step_{}_{name}{suffix}", kind.name()), |b| {
        b.iter(|| {
            t += dt;
            ctrl.step(black_box(t), black_box(&state), black_box(&r))
        })
    });
}

fn all<M: Measurement + 'static>(c: &mut Criterion<M>, suffix: &str) {
    bench_kind::<f64, Tuned, M>(c, ControllerKind::RbfStsmc, "f64", suffix);
    bench_kind::<f32, Tuned, M>(c, ControllerKind::RbfStsmc, "f32", suffix);
    bench_kind::<f64, Tuned, M>(c, ControllerKind::Smc, "f64", suffix);
    bench_kind::<f64, Tuned, M>(c, ControllerKind::Stsmc, "f64", suffix);
    bench_kind::<f64, ReferenceKernels, M>(c, ControllerKind::RbfStsmc, "f64_reference", suffix);
    bench_kind::<f32, ReferenceKernels, M>(c, ControllerKind::RbfStsmc, "f32_reference", suffix);
}

fn wall(c: &mut Criterion) {
    // The f64 kernels this CPU runs.
    eprintln!("f64 kernels: {}", rbfst_kernels::f64_kernels());
    all(c, "");
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    all(c, "_cpu");
}

/// The calling thread's CPU time, ns (`CLOCK_THREAD_CPUTIME_ID`).
struct ThreadCpuTime;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid clock id and a valid out pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns() - i
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &Nanoseconds
    }
}

/// Formats ns like criterion's wall-clock formatter (ns, µs, ms, s).
struct Nanoseconds;

impl ValueFormatter for Nanoseconds {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else if ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }
    fn scale_throughputs(&self, _typical: f64, _throughput: &Throughput, _values: &mut [f64]) -> &'static str {
        "ns" // no throughputs in these benches
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

criterion_group! {
    name = step_benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = wall
}
criterion_group! {
    name = step_benches_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = cpu
}
criterion_main!(step_benches, step_benches_cpu);
