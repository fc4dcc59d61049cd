//! The cost curve's bench build (`scripts/bench-cli`, docs/performance.md): `rbfst sim`'s work
//! (centres, configure, the closed loop, metrics) with the node count N and the control rate
//! as parameters, which the `rbfst` binary fixes (N = 120, 1 kHz). N is a const generic of
//! the controller: this example instantiates N = 30, 120 and 480.
//!
//! ```text
//! cargo build --release -p rbfst-tools --example sim_curve
//! target/release/examples/sim_curve --nodes 480 --rate-hz 1000 --trajectory quintic
//! ```
//!
//! Prints the tracking report's JSON (as `rbfst sim --json -`) and, on stderr, the time of
//! the centres and of the loop.

use rbfst_controller::{ControllerKind, Model, RbfNetwork, SlidingModeController};
use rbfst_scenario::scenario::{controller_kind, rbf_centres, uses_rbf, DesiredTrajectory};
use rbfst_tools::sim::{simulate_with, SimConfig};
use std::time::Instant;

fn run<const N: usize>(cfg: &SimConfig) -> Result<String, String> {
    let dt = cfg.period_ns as f64 / 1e9;
    let t0 = Instant::now();
    let (centres, width) = if uses_rbf(cfg.kind) { rbf_centres(&cfg.trajectory, N, dt).map_err(|e| e.to_string())? } else { (vec![[0.0; 12]; N], 1.0) };
    let arr: [[f64; 12]; N] = centres.try_into().map_err(|_| "centre count".to_string())?;
    let rbf = RbfNetwork::new(arr, width).map_err(|e| e.to_string())?;
    let mut ctrl = SlidingModeController::<f64, N>::new(cfg.kind, Model::ur10(), &cfg.gains, rbf).map_err(|e| format!("{e:?}"))?;
    let t1 = Instant::now();
    let res = simulate_with(cfg, &mut ctrl, false);
    let t2 = Instant::now();
    eprintln!("sim_curve: N = {N}, {} steps: centres + configure {:.1} ms, loop {:.1} ms", cfg.steps(), (t1 - t0).as_secs_f64() * 1e3, (t2 - t1).as_secs_f64() * 1e3);
    serde_json::to_string_pretty(&res.report).map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: &str| -> String { args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned().unwrap_or_else(|| default.to_string()) };
    let kind = controller_kind(&arg("--controller", "rbf-stsmc")).unwrap_or(ControllerKind::RbfStsmc);
    let rate_hz: u64 = arg("--rate-hz", "1000").parse().unwrap_or(0);
    let nodes: usize = arg("--nodes", "120").parse().unwrap_or(0);
    let traj = match DesiredTrajectory::from_name(&arg("--trajectory", "quintic")) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("sim_curve: {e}");
            std::process::exit(2);
        }
    };
    if !(1..=100_000).contains(&rate_hz) || 1_000_000_000 % rate_hz != 0 {
        eprintln!("sim_curve: --rate-hz {rate_hz}: accepted 1..=100000 Hz dividing 1e9 ns");
        std::process::exit(2);
    }
    let mut cfg = SimConfig::paper(kind, traj);
    cfg.period_ns = 1_000_000_000 / rate_hz;
    let out = match nodes {
        30 => run::<30>(&cfg),
        120 => run::<120>(&cfg),
        480 => run::<480>(&cfg),
        n => Err(format!("--nodes {n}: this bench build has N = 30, 120, 480")),
    };
    match out {
        Ok(json) => println!("{json}"),
        Err(e) => {
            eprintln!("sim_curve: {e}");
            std::process::exit(2);
        }
    }
}
