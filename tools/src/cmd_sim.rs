//! `rbfst sim`: the experiment in one process (SPEC §6).

use rbfst_tools::sim::{simulate, SimConfig};
use anyhow::{bail, Context, Result};
use rbfst_shared::scenario::{controller_kind, DesiredTrajectory};
use std::path::PathBuf;

/// Arguments of `rbfst sim`.
#[derive(clap::Args)]
pub struct Args {
    /// rbf-stsmc | smc | rbf | stsmc
    #[arg(long, default_value = "rbf-stsmc")]
    pub controller: String,
    /// quintic | sine | PATH.csv
    #[arg(long, default_value = "quintic")]
    pub trajectory: String,
    /// 0: the paper's timing; 1: the two-process loop's one-sample delay.
    #[arg(long, default_value_t = 0)]
    pub delay_samples: u32,
    /// Write the JSON report here (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write figures (SVG and PNG) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Disturbance amplitude, N m.
    #[arg(long)]
    pub disturbance: Option<f64>,
    /// W_max of the projection.
    #[arg(long)]
    pub w_max: Option<f64>,
    /// Plant integrator: rk3 (default, 1 step per ms) | rk4 (the reference, 4 steps per ms).
    /// See docs/integration.md.
    #[arg(long, default_value = "rk3")]
    pub integrator: String,
}

pub fn run(a: Args) -> Result<()> {
    if a.delay_samples > 1 {
        bail!("--delay-samples {}: must be 0 or 1", a.delay_samples);
    }
    let kind = controller_kind(&a.controller)?;
    let traj = DesiredTrajectory::from_name(&a.trajectory)?;
    let mut cfg = SimConfig::paper(kind, traj);
    cfg.delay_samples = a.delay_samples;
    let Some(integrator) = rbfst_plant::Integrator::from_name(&a.integrator) else {
        bail!("--integrator {}: must be rk3 or rk4", a.integrator);
    };
    cfg.plant = cfg.plant.with_integrator(integrator);
    if let Some(d) = a.disturbance {
        if !d.is_finite() || d < 0.0 {
            bail!("--disturbance {d}: must be a finite amplitude >= 0 N m");
        }
        cfg.plant.disturbance_amplitude_nm = d;
    }
    if let Some(w) = a.w_max {
        cfg.gains.w_max = w;
    }
    let res = simulate(&cfg, a.plots.is_some())?;
    rbfst_tools::table::print_tracking(&res.report);
    let json = serde_json::to_string_pretty(&res.report)?;
    match a.json.as_deref() {
        Some(p) if p.as_os_str() == "-" => println!("{json}"),
        Some(p) => std::fs::write(p, json + "\n").with_context(|| format!("writing {}", p.display()))?,
        None => {}
    }
    if let (Some(dir), Some(tr)) = (a.plots.as_deref(), res.trace.as_ref()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rbfst_tools::plots::run_figures(dir, &a.controller, tr)?;
    }
    Ok(())
}
