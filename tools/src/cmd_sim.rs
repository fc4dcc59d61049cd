//! `rbfst sim`: the experiment in one process (SPEC §6).

use anyhow::{bail, Context, Result};
use rbfst_controller::Trajectory as _;
use rbfst_scenario::replay::RunSchedule;
use rbfst_scenario::scenario::{controller_kind, DesiredTrajectory};
use rbfst_tools::sim::{simulate, SimConfig};
use rbfst_wire::eprintln_line as eprintln;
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
    /// Run length, s (as `rbfst run --duration`: a lockstep run of it equals this sim) [default:
    /// the trajectory's duration].
    #[arg(long)]
    pub duration: Option<f64>,
    /// 0: the paper's timing; 1: the two-process loop's one-sample delay [default: 0, or 1
    /// with --replay].
    #[arg(long)]
    pub delay_samples: Option<u32>,
    /// Replay the timing of a real-time run: RUN.json is its `rbfst run --summary`. The
    /// controller answers only the states the run's controller answered, and the plant applies
    /// an answer only where the run's plant got it in time (else holds the previous torque),
    /// so the result equals the run's to the bit, deadline misses included. Refused, naming
    /// the field, for a run with anything else in it (safe stop, injection, rejoin, ...).
    #[arg(long, value_name = "RUN.json")]
    pub replay: Option<PathBuf>,
    /// Write the JSON report here (`-` for stdout).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write figures (SVG and PNG) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Record the run into this MCAP file, as `rbfst run --record` does (docs/foxglove.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// The controller's scalar: f64 (the host's) or f32 (the firmware's core: the nominal model,
    /// gains and centres cast to f32, the state and reference cast at its input, as
    /// `tools/mcu/run-hil` runs it on the MCU; rbf-stsmc only).
    #[arg(long, default_value = "f64", value_parser = ["f64", "f32"])]
    pub core: String,
    /// Disturbance amplitude, N m.
    #[arg(long)]
    pub disturbance: Option<f64>,
    /// The true plant of draw INDEX of seed SEED of `rbfst study monte-carlo` (its masses,
    /// inertias, CoM, armature, friction, disturbance and payload), replayed to the bit.
    #[arg(long, value_name = "SEED:INDEX", conflicts_with = "disturbance")]
    pub plant_draw: Option<String>,
    /// W_max of the projection.
    #[arg(long)]
    pub w_max: Option<f64>,
    /// Plant integrator: rk3 (default, 1 step per ms) | rk4 (the reference, 4 steps per ms).
    /// See docs/integration.md.
    #[arg(long, default_value = "rk3")]
    pub integrator: String,
    /// The arm: `--robot NAME`, `--urdf FILE`, `--calibration FILE.yaml` (docs/robots.md).
    #[command(flatten)]
    pub robot: rbfst_urdf::RobotArgs,
}

pub fn run(a: Args) -> Result<()> {
    let delay = a.delay_samples.unwrap_or(if a.replay.is_some() { 1 } else { 0 });
    if delay > 1 {
        bail!("--delay-samples {delay}: must be 0 or 1");
    }
    if a.replay.is_some() && delay != 1 {
        bail!("--delay-samples {delay} with --replay: a real-time run has one sample of delay (1)");
    }
    let kind = controller_kind(&a.controller)?;
    let traj = DesiredTrajectory::from_name(&a.trajectory)?;
    let robot = a.robot.load()?;
    let mut cfg = SimConfig::for_robot(kind, traj, &robot);
    if let Some(text) = &a.plant_draw {
        let (seed, index) = rbfst_scenario::draw::parse_seed_index("--plant-draw", text).map_err(anyhow::Error::msg)?;
        cfg.plant = rbfst_scenario::draw::Draw::sample(seed, index).plant_config(&cfg.plant);
    }
    cfg.delay_samples = delay;
    // The configuration's one check of `scenario.duration_s` (range and tick count), as for run.
    let mut o = rbfst_scenario::config::Overrides::new();
    o.opt("scenario.duration_s", "--duration", a.duration);
    cfg.duration_s = rbfst_scenario::config::RunConfig::resolve(None, &o)?.scenario.duration_s;
    if let Some(p) = &a.replay {
        let text = std::fs::read_to_string(p).with_context(|| format!("--replay {}: reading it", p.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("--replay {}: not JSON", p.display()))?;
        let s = RunSchedule::from_summary(&v).with_context(|| format!("--replay {}", p.display()))?;
        if s.controller != kind.name() {
            bail!("--replay {}: the run's controller is '{}', this sim's '{}' (give --controller {})", p.display(), s.controller, kind.name(), s.controller);
        }
        if s.period_ns != cfg.period_ns {
            bail!("--replay {}: the run's period is {} ns, the sim's {} ns", p.display(), s.period_ns, cfg.period_ns);
        }
        if s.ticks != cfg.steps() + 1 {
            bail!(
                "--replay {}: the run has {} ticks, this sim's trajectory {} ({} s): give the run's --trajectory, and a run of its whole duration",
                p.display(),
                s.ticks,
                cfg.steps() + 1,
                cfg.trajectory.duration()
            );
        }
        eprintln!("rbfst sim: replaying {}: controller from tick {}, {} state(s) skipped, {} answer(s) too late for the plant", p.display(), s.first_tick, s.skipped.count(), s.unanswered.count());
        cfg.replay = Some(s);
    }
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
    // Output paths are checked before the run: a finished run is never lost to them.
    if let Some(p) = a.json.as_deref().filter(|p| p.as_os_str() != "-") {
        rbfst_scenario::outputs::check_output_file("--json", p)?;
    }
    if let Some(dir) = a.plots.as_deref() {
        rbfst_scenario::outputs::check_output_dir("--plots", dir)?;
    }
    if let Some(p) = a.record.as_deref() {
        rbfst_scenario::outputs::check_output_file("--record", p)?;
    }
    let record = a.plots.is_some() || a.record.is_some();
    let res = if a.core == "f32" {
        if cfg.kind != rbfst_controller::ControllerKind::RbfStsmc {
            bail!("--core f32: only with --controller rbf-stsmc (the firmware's law), not {}", cfg.kind.name());
        }
        let mut ctrl = rbfst_tools::sim::F32Core(rbfst_tools::sim::f32_controller(&cfg)?);
        rbfst_tools::sim::simulate_with(&cfg, &mut ctrl, record)
    } else {
        simulate(&cfg, record)?
    };
    rbfst_tools::table::print_tracking(&res.report);
    let json = serde_json::to_string_pretty(&res.report)?;
    match a.json.as_deref() {
        Some(p) if p.as_os_str() == "-" => println!("{json}"),
        Some(p) => {
            rbfst_scenario::outputs::write_or_fallback("--json", p, &(json + "\n"))?;
        }
        None => {}
    }
    if let (Some(p), Some(tr)) = (a.record.as_deref(), res.trace.as_ref()) {
        rbfst_tools::record::write_sim(p, &cfg, tr, &serde_json::to_value(&res.report)?)?;
    }
    if let (Some(dir), Some(tr)) = (a.plots.as_deref(), res.trace.as_ref()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rbfst_tools::plots::run_figures(dir, &a.controller, tr)?;
    }
    Ok(())
}
