//! `mcu_data`: the host side of `tools/mcu/run-qemu`.
//!
//! - `gen`: runs the closed-loop scenario of an arm (default the UR10: paper's plant, quintic,
//!   RBF-STSMC; `--robot NAME` that of `rbfst sim --robot NAME`) with the **f32** core on the host, records `--steps` consecutive samples from `--start` (t, q, qd
//!   and the reference), replays them through a fresh host f32 controller (activated at the
//!   first sample, as the firmware does) and writes (a) the firmware's data file (samples,
//!   k-means centres, width as f32 bits, the gains as f64 bits), (b) its model file (the arm's
//!   nominal model cast to f32, `rbfst_tools::urdf::render_mcu_model`) and (c) the expected
//!   torques.
//! - `report`: compares the firmware's semihosting output with the expected torques, reads the
//!   section sizes from the ELF, and prints one JSON line; exits 1 if a target fails.
//! - `profile`: from a QEMU `-singlestep -d in_asm,exec,nochain` log, the executed
//!   instructions of the measured steps per function and per instruction class, with a
//!   Cortex-M4 cycle estimate from the TRM's instruction timings.
// User input reaches these paths: no unwrap outside tests (issue 23); an invariant the code
// itself keeps says so with `expect`.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};
use clap::{Parser, Subcommand};
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, Model, RbfNetwork, Reference, SlidingModeController, State, Torque, NJ};
use rbfst_kernels::subspace::SubspaceBasis;
use rbfst_kernels::Tuned;
use rbfst_scenario::scenario::{rbf_centres, DesiredTrajectory, RBF_NODES};
use rbfst_tools::sim::{simulate_with, SimConfig};

type Mcu = SlidingModeController<f32, RBF_NODES, Tuned>;

mod record;
use record::*;
mod check;
use check::*;
mod elf;
use elf::*;
mod profile;
use profile::*;
mod hil;
use hil::*;

#[derive(Parser)]
#[command(about = "Host side of tools/mcu/run-qemu: record samples for the firmware, check its output")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Record samples of the host f32 closed loop and the host f32 torques on them.
    Gen {
        /// First recorded control step (t = start * 1 ms).
        #[arg(long, default_value_t = 5000)]
        start: u64,
        /// Number of consecutive steps.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        /// The firmware's generated data module (the scenario: gains, centres, samples).
        #[arg(long, default_value = "tools/mcu/firmware/src/data.rs")]
        data: PathBuf,
        /// The firmware's generated model module (the arm: `rbfst gen-model --mcu`'s output).
        #[arg(long, default_value = "tools/mcu/firmware/src/model.rs")]
        model: PathBuf,
        /// The arm of the recorded scenario (`--robot NAME`, `--urdf FILE`, `--calibration
        /// FILE.yaml`; default ur10): its model, limits and plant, as `rbfst sim --robot`.
        #[command(flatten)]
        robot: rbfst_urdf::RobotArgs,
        /// Expected torques (host f32 core on the same samples).
        #[arg(long)]
        expected: PathBuf,
        /// Desired trajectory of the recorded run: `quintic` (the default scenario, r = 2)
        /// or `sine` (per-joint sinusoids: the basis' worst case, r = 12).
        #[arg(long, default_value = "quintic")]
        trajectory: String,
        /// The control period, ns (100 000 ..= 100 000 000): the centres are clustered and the
        /// firmware's time kept at it.
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(100_000..=100_000_000))]
        period_ns: u32,
    },
    /// Compare the firmware's output with the expected torques; print the JSON line.
    Report {
        #[arg(long)]
        expected: PathBuf,
        /// The firmware's semihosting output.
        #[arg(long)]
        log: PathBuf,
        /// The firmware ELF.
        #[arg(long)]
        elf: PathBuf,
        /// Relative tolerance: |a - b| <= rel * max(|b|, 1 N m).
        #[arg(long, default_value_t = 1e-5)]
        rel: f64,
        /// Cycles per instruction assumed for the time estimate.
        #[arg(long, default_value_t = 1.25)]
        cpi: f64,
        /// Clock of the estimate, MHz.
        #[arg(long, default_value_t = 168.0)]
        mhz: f64,
        /// Budget per step, µs.
        #[arg(long, default_value_t = 100.0)]
        max_us: f64,
        /// Budget for .vector_table + .text + .rodata, bytes.
        #[arg(long, default_value_t = 65536)]
        max_text: u64,
        /// Budget for .data + .bss + stack high-water mark, bytes.
        #[arg(long, default_value_t = 32768)]
        max_ram: u64,
        /// Targets whose failure makes the exit status 1 (all are reported either way).
        #[arg(long, value_delimiter = ',', default_value = "torques,flags,basis,text,ram,time")]
        gate: Vec<String>,
        /// The output of `profile` (run-qemu --profile): then the time target is also checked
        /// on the worst step's Cortex-M4 TRM cycles, and the JSON reports them.
        #[arg(long)]
        profile: Option<PathBuf>,
    },
    /// Judge a closed-loop run (tools/mcu/run-hil): the plant's summary and the firmware's
    /// counters against the host f32 closed loop; print one JSON line, exit 1 if it fails.
    Hil {
        /// The plant's summary JSON (`plant --serial ... --summary FILE`).
        #[arg(long)]
        summary: PathBuf,
        /// The firmware's semihosting output (its `hil key=value ...` line).
        #[arg(long)]
        log: PathBuf,
        /// The arm and its scenario, as the run's.
        #[command(flatten)]
        robot: rbfst_urdf::RobotArgs,
        /// The run's trajectory: quintic or sine.
        #[arg(long, default_value = "quintic")]
        trajectory: String,
        /// The run was in lockstep: it must equal the host f32 closed loop to the bit.
        #[arg(long)]
        lockstep: bool,
        /// The run was a fault drill (flip, drop, silence): check its detection and recovery
        /// instead of bit-exactness.
        #[arg(long)]
        drill: Option<String>,
        /// `mcu_data profile`'s output for this firmware: the JSON's cycles per tick.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// The run's control period, ns (as `gen --period-ns`).
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u32).range(100_000..=100_000_000))]
        period_ns: u32,
    },
    /// Per-function and per-class instruction profile of the measured steps.
    Profile {
        #[arg(long)]
        elf: PathBuf,
        /// QEMU log of `-singlestep -d in_asm,exec,nochain`.
        #[arg(long)]
        log: PathBuf,
    },
}
fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Gen { start, steps, data, model, expected, trajectory, robot, period_ns } => {
            gen(&GenArgs { start, steps, data: &data, model: &model, expected: &expected, trajectory: &trajectory, robot: &robot, period_ns: period_ns.into() }).map(|_| true)
        }
        Cmd::Report { expected, log, elf, rel, cpi, mhz, max_us, max_text, max_ram, gate, profile } => {
            report(&expected, &log, &elf, rel, cpi, mhz, max_us, max_text, max_ram, &gate, profile.as_deref())
        }
        Cmd::Profile { elf, log } => profile(&elf, &log).map(|_| true),
        Cmd::Hil { summary, log, robot, trajectory, lockstep, drill, profile, period_ns } => {
            hil(&HilArgs { summary: &summary, log: &log, trajectory: &trajectory, robot: &robot, lockstep, drill: drill.as_deref(), profile: profile.as_deref(), period_ns: period_ns.into() })
        }
    };
    match r {
        Ok(true) => {}
        Ok(false) => std::process::exit(1),
        Err(e) => {
            eprintln!("mcu_data: {e:#}");
            std::process::exit(2);
        }
    }
}
