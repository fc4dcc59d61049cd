//! The real-time flags of every loop command (`rbfst run`, `rbfst latency` and its peers),
//! declared once and flattened into each command's arguments.

use rbfst_scenario::config::Overrides;
use std::process::Command;

/// `--no-rt`, `--no-pin`, `--plant-cpu`, `--controller-cpu`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RtArgs {
    /// Do not ask for SCHED_FIFO, mlockall, /dev/cpu_dma_latency or pinning (implies --no-pin).
    #[arg(long)]
    pub no_rt: bool,
    /// Do not pin the processes to CPUs (keeps SCHED_FIFO and mlockall unless --no-rt).
    #[arg(long)]
    pub no_pin: bool,
    /// CPU of the plant side (default: CPU 0).
    #[arg(long)]
    pub plant_cpu: Option<usize>,
    /// CPU of the controller side (default: the last CPU).
    #[arg(long)]
    pub controller_cpu: Option<usize>,
}

impl RtArgs {
    /// Whether the processes are pinned: neither `--no-pin` nor `--no-rt`.
    pub fn pinned(&self) -> bool {
        !self.no_pin && !self.no_rt
    }
    /// The CPUs given, for the configuration's one check (`rt.plant_cpu`, `rt.controller_cpu`).
    pub fn cpu_overrides<'o>(&self, o: &'o mut Overrides) -> &'o mut Overrides {
        o.opt_u64("rt.plant_cpu", "--plant-cpu", self.plant_cpu.map(|c| c as u64)).opt_u64("rt.controller_cpu", "--controller-cpu", self.controller_cpu.map(|c| c as u64))
    }
    /// `--no-rt --no-pin`, or `--no-pin`, or nothing: the same choice passed on to a child.
    pub fn pass_on(&self, c: &mut Command) {
        if self.no_rt {
            c.args(["--no-rt", "--no-pin"]);
        } else if self.no_pin {
            c.arg("--no-pin");
        }
    }
}
