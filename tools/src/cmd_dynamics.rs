//! `rbfst dynamics`: M, nle, g, tau and the tool0 pose at one state, as JSON (SPEC §6), for
//! the arm of `--robot NAME` / `--urdf FILE` (default the UR10), with `--calibration FILE`.

use anyhow::{bail, Result};
use rbfst_controller::{dynamics, JointVec, Model, Workspace, NJ};

/// Arguments of `rbfst dynamics`.
#[derive(clap::Args)]
pub struct Args {
    /// Joint positions, rad: six comma-separated numbers.
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Joint velocities, rad/s (zeros when omitted).
    #[arg(long, allow_hyphen_values = true)]
    qd: Option<String>,
    /// Joint accelerations, rad/s^2 (zeros when omitted).
    #[arg(long, allow_hyphen_values = true)]
    qdd: Option<String>,
    /// Which model: the controller's nominal one or the plant's perturbed one.
    #[arg(long, value_enum, default_value = "nominal")]
    model: ModelKind,
    /// The arm: --robot NAME, --urdf FILE, --calibration FILE.
    #[command(flatten)]
    robot: rbfst_urdf::RobotArgs,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModelKind {
    Nominal,
    Perturbed,
}

/// Parses a comma-separated vector of six finite numbers; the error names the option,
/// the position and the text.
pub fn parse_vec6(name: &str, s: &str) -> Result<JointVec<f64>> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != NJ {
        bail!("--{name}: expected {NJ} comma-separated numbers, got {} in '{s}'", parts.len());
    }
    let mut v = JointVec::zeros();
    for (i, p) in parts.iter().enumerate() {
        let x: f64 = p.parse().map_err(|_| anyhow::anyhow!("--{name}: element {} is '{p}', not a number", i + 1))?;
        if !x.is_finite() {
            bail!("--{name}: element {} is '{p}', not a finite number", i + 1);
        }
        v[i] = x;
    }
    Ok(v)
}

pub fn run(a: Args) -> Result<()> {
    let q = parse_vec6("q", &a.q)?;
    let qd = a.qd.as_deref().map(|s| parse_vec6("qd", s)).transpose()?.unwrap_or_else(JointVec::zeros);
    let qdd = a.qdd.as_deref().map(|s| parse_vec6("qdd", s)).transpose()?.unwrap_or_else(JointVec::zeros);
    let nominal = a.robot.load()?.model();
    let model: Model<f64> = match a.model {
        ModelKind::Nominal => nominal,
        ModelKind::Perturbed => rbfst_plant::perturbed_model(&nominal, &rbfst_plant::Perturbation::paper()),
    };
    let mut ws = Workspace::new();
    let m = dynamics::crba(&model, &mut ws, &q);
    let nle = dynamics::nonlinear_effects(&model, &mut ws, &q, &qd);
    let g = dynamics::gravity(&model, &mut ws, &q);
    let tau = dynamics::rnea(&model, &mut ws, &q, &qd, &qdd);
    let (r, p) = dynamics::tool0_pose(&model, &mut ws, &q);
    let rows = |n: usize, f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> { (0..n).map(|i| (0..n).map(|j| f(i, j)).collect()).collect() };
    let out = serde_json::json!({
        "M": rows(NJ, &|i, j| m[(i, j)]),
        "nle": nle.as_slice(),
        "g": g.as_slice(),
        "tau": tau.as_slice(),
        "fk": {"position": p.as_slice(), "rotation": rows(3, &|i, j| r[(i, j)])},
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
