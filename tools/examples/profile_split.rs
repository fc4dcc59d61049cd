//! Wall time of the 10 s experiment and of its parts, interleaved run by run so that a busy
//! host's drift hits all alike (docs/integration.md, fifth pass):
//!
//! - `experiment`: `simulate_with` (plant, controller, metrics), as the criterion bench;
//! - `bare_loop`: the same loop without metrics;
//! - `plant`: the plant alone replaying the run's torques;
//! - `controller`: the controller alone on the run's states.
//!
//! ```text
//! cargo run --release -p rbfst-tools --example profile_split -- [RUNS]
//! ```
//!
//! The RBF centres come from the cache of `profile_sim` (`/tmp/rbfst_profile_centres.json`).
use rbfst_controller::{ControllerKind, JointController, JointVec, State, Trajectory};
use rbfst_plant::Plant;
use rbfst_shared::scenario::{build_controller_from_centres, rbf_centres_cached, tick_time_s, DesiredTrajectory, HostController, RBF_NODES};
use rbfst_tools::sim::{simulate_with, SimConfig};
use std::hint::black_box;

#[inline(never)]
fn bare_loop(cfg: &SimConfig, ctrl: &HostController) -> JointVec<f64> {
    let mut k = ctrl.clone();
    let dt = cfg.period_ns as f64 / 1e9;
    let mut plant = Plant::new(cfg.plant.clone(), cfg.trajectory.start());
    k.activate(0.0, &State { q: plant.q, qd: plant.qd });
    let mut acc = JointVec::zeros();
    for i in 0..=cfg.steps() {
        let t = tick_time_s(i, cfg.period_ns);
        let out = k.step(t, &State { q: plant.q, qd: plant.qd }, &cfg.trajectory.sample(t));
        acc += out.tau;
        if i == cfg.steps() { break; }
        plant.step(&out.tau, t, dt);
    }
    acc + plant.q
}

#[inline(never)]
fn ctrl_replay(cfg: &SimConfig, ctrl: &HostController, states: &[State<f64>]) -> JointVec<f64> {
    let mut k = ctrl.clone();
    k.activate(0.0, &states[0]);
    let mut acc = JointVec::zeros();
    for (i, s) in states.iter().enumerate() {
        let t = tick_time_s(i as u64, cfg.period_ns);
        acc += k.step(t, s, &cfg.trajectory.sample(t)).tau;
    }
    acc
}

#[inline(never)]
fn plant_replay(cfg: &SimConfig, taus: &[JointVec<f64>]) -> JointVec<f64> {
    let mut p = Plant::new(cfg.plant.clone(), cfg.trajectory.start());
    for (k, tau) in taus.iter().enumerate() {
        p.step(tau, tick_time_s(k as u64, cfg.period_ns), 1e-3);
    }
    p.q
}

fn once(f: &mut dyn FnMut()) -> f64 {
    let t = std::time::Instant::now();
    f();
    t.elapsed().as_secs_f64() * 1e3
}

fn main() {
    let reps: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(20);
    let cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").unwrap());
    let dt = cfg.period_ns as f64 / 1e9;
    let (centres, width) = rbf_centres_cached(&cfg.trajectory, "quintic", RBF_NODES, dt, "/tmp/rbfst_profile_centres.json".as_ref()).unwrap();
    let ctrl = build_controller_from_centres(cfg.kind, &cfg.gains, centres, width).unwrap();
    let mut plant = Plant::new(cfg.plant.clone(), cfg.trajectory.start());
    let mut k = ctrl.clone();
    k.activate(0.0, &State { q: plant.q, qd: plant.qd });
    let (mut taus, mut states) = (Vec::new(), Vec::new());
    for i in 0..=cfg.steps() {
        let t = tick_time_s(i, cfg.period_ns);
        let s = State { q: plant.q, qd: plant.qd };
        states.push(s);
        let out = k.step(t, &s, &cfg.trajectory.sample(t));
        if i == cfg.steps() { break; }
        plant.step(&out.tau, t, dt);
        taus.push(out.tau);
    }
    let names = ["experiment", "bare_loop", "plant", "controller"];
    let mut v: Vec<Vec<f64>> = vec![Vec::new(); 4];
    for _ in 0..reps {
        v[0].push(once(&mut || { black_box(simulate_with(&cfg, &mut ctrl.clone(), false)); }));
        v[1].push(once(&mut || { black_box(bare_loop(&cfg, &ctrl)); }));
        v[2].push(once(&mut || { black_box(plant_replay(&cfg, &taus)); }));
        v[3].push(once(&mut || { black_box(ctrl_replay(&cfg, &ctrl, &states)); }));
    }
    for (n, x) in names.iter().zip(v.iter_mut()) {
        x.sort_by(f64::total_cmp);
        println!("{n:>12}: min {:.2} p25 {:.2} median {:.2} ms", x[0], x[x.len() / 4], x[x.len() / 2]);
    }
}
