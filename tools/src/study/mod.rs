//! `rbfst study` (issue 20): is the RBF network worth it? The four controllers on random plants
//! ([`monte_carlo`]), the robust gains scaled down with and without the network ([`gains`]),
//! and STUDY.md with its figures ([`report`]). Every run shares one [`Setup`].

use crate::sim::{simulate_lanes, simulate_with, SimConfig, SimResult};
use anyhow::{anyhow, Result};
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, Trajectory as _};
use rbfst_plant::PlantConfig;
use rbfst_scenario::scenario::{build_controller_from_centres, rbf_centres, uses_rbf, DesiredTrajectory, HostController, RunSpan, RBF_NODES};
use rbfst_urdf::Robot;

pub mod gains;
pub mod monte_carlo;
pub mod report;
pub mod stats;

/// The trajectory every study runs: SPEC §4's claims are stated on the quintic.
pub const TRAJECTORY: &str = "quintic";

/// What every run of a study shares: the arm's scenario (the paper's gains, SPEC §1's plant),
/// the run length and the RBF centres. The centres depend on the trajectory and the run
/// length only, not on the plant, so they are clustered once per study, exactly as
/// `rbfst sim` clusters them ([`Setup::run`] then gives `rbfst sim`'s result to the bit).
#[derive(Clone, Debug)]
pub struct Setup {
    /// The arm's name (`ur10`, ...).
    pub robot: String,
    /// The scenario of RBF-STSMC on the arm (its plant is SPEC §1's).
    pub base: SimConfig,
    /// The RBF centres (k-means on the desired states over the run).
    pub centres: Vec<[f64; RBF_INPUTS]>,
    /// The RBF width b.
    pub width: f64,
}

impl Setup {
    /// The study's scenario on `robot`, for `duration_s` (`None`: the trajectory's 10 s).
    pub fn new(robot: &Robot, duration_s: Option<f64>) -> Result<Self> {
        let traj = DesiredTrajectory::from_name(TRAJECTORY)?;
        let mut base = SimConfig::for_robot(ControllerKind::RbfStsmc, traj, robot);
        base.duration_s = duration_s;
        let dt = base.period_ns as f64 / 1e9;
        let (centres, width) = rbf_centres(&RunSpan::new(&base.trajectory, base.duration_s), RBF_NODES, dt)?;
        Ok(Setup { robot: robot.name.clone(), base, centres, width })
    }

    /// The run length, s.
    pub fn duration_s(&self) -> f64 {
        self.base.duration_s.unwrap_or_else(|| self.base.trajectory.duration())
    }

    /// SPEC §1's plant of the arm (the base of every draw).
    pub fn plant(&self) -> &PlantConfig {
        &self.base.plant
    }

    /// One closed-loop run of `kind` with `gains` on `plant`, the controller built on the
    /// shared centres (SMC and STSMC on zero centres of width 1, as `build_controller` builds
    /// them: their network is never evaluated).
    pub fn run(&self, kind: ControllerKind, gains: &Gains, plant: &PlantConfig) -> Result<SimResult> {
        let mut ctrl = self.controller(kind, gains)?;
        Ok(simulate_with(&self.config(kind, gains, plant), &mut ctrl, false))
    }

    /// The scenario of one run: the shared one with this controller, gains and plant.
    fn config(&self, kind: ControllerKind, gains: &Gains, plant: &PlantConfig) -> SimConfig {
        SimConfig { kind, gains: gains.clone(), plant: plant.clone(), ..self.base.clone() }
    }

    /// The controller of `kind` with `gains` on the shared centres.
    fn controller(&self, kind: ControllerKind, gains: &Gains) -> Result<HostController> {
        let (centres, width) = if uses_rbf(kind) { (self.centres.clone(), self.width) } else { (vec![[0.0; RBF_INPUTS]; RBF_NODES], 1.0) };
        build_controller_from_centres(kind, &self.base.model, gains, centres, width).map_err(|e| anyhow!(e))
    }

    /// [`Setup::run`] of each `(kind, gains)` on `plant`, four at a time in the lanes of
    /// [`simulate_lanes`] (the same results to the bit; the plants' ABAs are most of a run's
    /// cost, docs/study.md), the rest one by one.
    pub fn run_group(&self, runs: &[(ControllerKind, Gains)], plant: &PlantConfig) -> Vec<Result<SimResult>> {
        let mut out = Vec::with_capacity(runs.len());
        for four in runs.chunks(4) {
            if let Ok(four) = <&[_; 4]>::try_from(four) {
                if let Some(results) = self.run_lanes(four, plant) {
                    out.extend(results.map(Ok));
                    continue;
                }
            }
            out.extend(four.iter().map(|(kind, gains)| self.run(*kind, gains, plant)));
        }
        out
    }

    /// Four runs in lanes; `None` if they cannot go together or a controller does not build
    /// (then nothing ran, and [`Setup::run`] says why).
    fn run_lanes(&self, runs: &[(ControllerKind, Gains); 4], plant: &PlantConfig) -> Option<[SimResult; 4]> {
        let cfgs = runs.each_ref().map(|(kind, gains)| self.config(*kind, gains, plant));
        let [mut a, mut b, mut c, mut d] = runs.each_ref().map(|(kind, gains)| self.controller(*kind, gains).ok());
        simulate_lanes(cfgs.each_ref(), [a.as_mut()?, b.as_mut()?, c.as_mut()?, d.as_mut()?])
    }
}

/// A rayon pool of `jobs` threads (at least 1). Results collected from it in input order
/// (`par_iter().map().collect()`) are those of a serial run to the bit: each run is
/// independent and deterministic.
pub fn pool(jobs: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build().map_err(|e| anyhow!("starting {jobs} worker threads: {e}"))
}
