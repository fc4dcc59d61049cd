//! `gen`: the host f32 closed loop of an arm recorded for the firmware, its data file (samples,
//! centres, width, gains), its model file (the arm's nominal model as f32 bits) and the
//! expected torques.

use super::*;
use rbfst_tools::sim::{reference_f32, state_f32, widen};

/// One recorded sample: t, q, qd, q_d, qd_d, qdd_d as the f32 controller saw them.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sample {
    pub(super) t: f32,
    pub(super) state: State<f32>,
    pub(super) r: Reference<f32>,
}

/// Runs an f32 controller inside the f64 host loop, converting at the boundary
/// ([`rbfst_tools::sim::F32Core`]'s conversions), and records a window of its inputs.
pub(super) struct F32Loop {
    pub(super) inner: Mcu,
    pub(super) k: u64,
    pub(super) window: std::ops::Range<u64>,
    pub(super) samples: Vec<Sample>,
}

impl JointController<f64> for F32Loop {
    fn activate(&mut self, t: f64, s: &State<f64>) {
        self.k = 0;
        self.inner.activate(t as f32, &state_f32(s));
    }
    fn step(&mut self, t: f64, s: &State<f64>, r: &Reference<f64>) -> Torque<f64> {
        let sample = Sample { t: t as f32, state: state_f32(s), r: reference_f32(r) };
        if self.window.contains(&self.k) {
            self.samples.push(sample);
        }
        self.k += 1;
        widen(&self.inner.step(sample.t, &sample.state, &sample.r))
    }
    fn deactivate(&mut self) -> Torque<f64> {
        widen(&self.inner.deactivate())
    }
}

/// The f32 controller of the firmware: the arm's nominal model cast to f32, the scenario's
/// gains, the host's k-means centres cast to f32.
pub(super) fn mcu_controller(model: &Model<f32>, gains: &Gains, centres: &[[f32; RBF_INPUTS]; RBF_NODES], width: f32) -> Result<Mcu> {
    let rbf = RbfNetwork::new(*centres, width)?;
    Ok(SlidingModeController::new(ControllerKind::RbfStsmc, *model, gains, rbf)?)
}

pub(super) fn hex_row(out: &mut String, xs: impl IntoIterator<Item = f32>) {
    rbfst_tools::urdf::hex_row(out, xs.into_iter().map(|x| format!("0x{:08x}", x.to_bits())));
}

/// What `gen` records and where it writes it.
pub(super) struct GenArgs<'a> {
    pub(super) start: u64,
    pub(super) steps: usize,
    pub(super) data: &'a Path,
    pub(super) model: &'a Path,
    pub(super) expected: &'a Path,
    pub(super) trajectory: &'a str,
    pub(super) robot: &'a rbfst_urdf::RobotArgs,
    pub(super) period_ns: u64,
}

/// Writes `text` to `path` only when it differs (keeps the firmware's incremental build and
/// the git tree quiet).
fn write_if_changed(path: &Path, text: &str) -> Result<()> {
    if std::fs::read_to_string(path).ok().as_deref() != Some(text) {
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

pub(super) fn gen(a: &GenArgs) -> Result<()> {
    let GenArgs { start, steps, data, model: model_path, expected, trajectory, robot, period_ns } = *a;
    // The arm's scenario as `rbfst sim --robot` builds it: its model, limits and plant.
    ensure!(matches!(trajectory, "quintic" | "sine"), "--trajectory {trajectory:?}: the firmware evaluates quintic or sine (the core's paper trajectories), not a table");
    let robot = robot.load()?;
    let cfg = SimConfig { period_ns, ..SimConfig::for_robot(ControllerKind::RbfStsmc, DesiredTrajectory::from_name(trajectory)?, &robot) };
    let model = cfg.model.cast::<f32>();
    ensure!(steps > 0 && start + steps as u64 <= cfg.steps() + 1, "window {start}..{} outside the run's {} steps", start + steps as u64, cfg.steps() + 1);
    let dt = cfg.period_ns as f64 / 1e9;
    let (c64, w64) = rbf_centres(&cfg.trajectory, RBF_NODES, dt)?;
    let centres: [[f32; RBF_INPUTS]; RBF_NODES] = core::array::from_fn(|j| c64[j].map(|x| x as f32));
    let width = w64 as f32;
    {
        let net = SubspaceBasis::new(&RbfNetwork::new(centres, width)?);
        let moved = net.centres().iter().zip(centres.iter()).map(|(a, b)| (0..RBF_INPUTS).map(|k| (a[k] as f64 - b[k] as f64).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        let scale = centres.iter().map(|c| c.iter().map(|&x| (x as f64).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        eprintln!(
            "mcu_data: {trajectory}: basis rank r = {} of {RBF_INPUTS}; centres moved by the projection onto their subspace: max {moved:.3e} = {:.3} eps max ||c_j||",
            net.rank(),
            moved / (f32::EPSILON as f64 * scale)
        );
    }

    // The host f32 closed loop: its states are the samples.
    let mut lp = F32Loop { inner: mcu_controller(&model, &cfg.gains, &centres, width)?, k: 0, window: start..start + steps as u64, samples: Vec::new() };
    let res = simulate_with(&cfg, &mut lp, false);
    ensure!(res.plant_failures == 0, "plant integration failed {} times", res.plant_failures);
    ensure!(lp.samples.len() == steps, "recorded {} samples, wanted {steps}", lp.samples.len());

    // The host f32 core on those samples, activated at the first one (as the firmware is).
    let mut host = mcu_controller(&model, &cfg.gains, &centres, width)?;
    let s0 = &lp.samples[0];
    host.activate(s0.t, &s0.state);
    let mut exp = format!("# rbfst-mcu expected v1: host f32 core (x86_64) on the recorded samples\nstart {start} steps {steps}\nrobot {}\n", robot.name);
    for (k, s) in lp.samples.iter().enumerate() {
        let o = host.step(s.t, &s.state, &s.r);
        let _ = write!(exp, "s {k} {:08x}", o.report.flags);
        for i in 0..NJ {
            let _ = write!(exp, " {:08x}", o.tau[i].to_bits());
        }
        exp.push('\n');
    }

    // Basis probes: states along a fixed direction from the centres' mean, at distances
    // where s ||y||^2 = 0, -30, -70, -80, -90, -250: all but the first two make the M4F
    // basis kernel take its clamping loop (exponents below ln(MIN_POSITIVE) possible); the
    // last three flush some (-80, -90) or all (-250) nodes to 0. Each line: probe, FNV-1a of the 120 Phi bits, ||Phi||^2 bits, zero count.
    let net = host.basis();
    let (mean, s_neg) = (*net.mean(), -1.0 / (2.0 * (width as f64).powi(2)));
    let dir: [f64; RBF_INPUTS] = core::array::from_fn(|k| if k % 2 == 0 { 1.0 } else { -0.5 } / (RBF_INPUTS as f64 * 0.625).sqrt());
    let probes: Vec<[f32; RBF_INPUTS]> = [0.0f64, -30.0, -70.0, -80.0, -90.0, -250.0]
        .iter()
        .map(|&target| {
            let d = (target / s_neg).sqrt();
            core::array::from_fn(|k| (mean[k] as f64 + d * dir[k]) as f32)
        })
        .collect();
    for (k, x) in probes.iter().enumerate() {
        let (h, sq, zeros) = basis_probe(net, x);
        let _ = writeln!(exp, "b {k} {h:08x} {:08x} {zeros}", sq.to_bits());
    }

    let gains = rbfst_tools::urdf::mcu_layout::gains_to_bits(&cfg.gains);
    let mut src = String::new();
    let _ = writeln!(src, "// Generated by `cargo run -p rbfst-tools --bin mcu_data -- gen --start {start} --steps {steps}` (tools/mcu/run-qemu).");
    src.push_str("// Do not edit. f32 values as their IEEE-754 bits, so that host and MCU see the same numbers.\n");
    let _ = writeln!(src, "// Scenario: {}, the paper's plant of it, {trajectory} trajectory, RBF-STSMC in f32 on the host (tools/src/bin/mcu_data/).\n", rbfst_tools::urdf::arm_label(&robot));
    let _ = writeln!(src, "/// The arm of this scenario (model.rs must be the same arm's).\npub const ROBOT: &str = {:?};", robot.name);
    let _ = writeln!(src, "/// First recorded control step (t = START_STEP ms).\npub const START_STEP: u32 = {start};");
    let _ = writeln!(src, "/// The desired trajectory (`quintic` or `sine`: the core's `Quintic::paper()`, `Sinusoid::paper()`).\npub const TRAJECTORY: &str = {trajectory:?};");
    let _ = writeln!(src, "/// The control period, ns (t = tick x period).\npub const PERIOD_NS: u32 = {};", cfg.period_ns);
    let _ = writeln!(src, "/// RBF width b (f32 bits).\npub const WIDTH_BITS: u32 = 0x{:08x};", width.to_bits());
    let _ = writeln!(src, "/// Length of [`GAINS_BITS`] (layout.rs `GAINS_LEN`).\npub const GAINS_LEN: usize = {};", gains.len());
    src.push_str("/// The scenario's gains and limits (f64 bits; the arm's torque limits); layout.rs `gains_from_bits`.\n");
    let _ = write!(src, "pub static GAINS_BITS: [u64; GAINS_LEN] = ");
    rbfst_tools::urdf::hex_row(&mut src, gains.iter().map(|b| format!("0x{b:016x}")));
    src.push_str(";\n");
    let _ = writeln!(src, "/// k-means centres c_j = [q, qd] (f32 bits), one row per node.\npub static CENTRES_BITS: [[u32; {RBF_INPUTS}]; {RBF_NODES}] = [");
    for c in &centres {
        src.push_str("    ");
        hex_row(&mut src, c.iter().copied());
        src.push_str(",\n");
    }
    src.push_str("];\n");
    let _ = writeln!(src, "/// Samples: t, q[6], qd[6], q_d[6], qd_d[6], qdd_d[6] (f32 bits). Test data: kept out of .rodata.");
    let _ = writeln!(src, "#[link_section = \".rbfst_samples\"]\npub static SAMPLES: [[u32; {}]; {steps}] = [", 1 + 5 * NJ);
    for s in &lp.samples {
        src.push_str("    ");
        let v = core::iter::once(s.t).chain(s.state.q.iter().copied()).chain(s.state.qd.iter().copied()).chain(s.r.q.iter().copied()).chain(s.r.qd.iter().copied()).chain(s.r.qdd.iter().copied());
        hex_row(&mut src, v);
        src.push_str(",\n");
    }
    src.push_str("];\n");
    let _ = writeln!(src, "/// Basis probes x = [q, qd] (f32 bits): `activations_into` on each, compared with the host.\npub static PROBES: [[u32; {RBF_INPUTS}]; {}] = [", probes.len());
    for x in &probes {
        src.push_str("    ");
        hex_row(&mut src, x.iter().copied());
        src.push_str(",\n");
    }
    src.push_str("];\n");
    write_if_changed(data, &src)?;
    write_if_changed(model_path, &rbfst_tools::urdf::render_mcu_model(&robot))?;
    std::fs::write(expected, exp).with_context(|| format!("writing {}", expected.display()))?;
    eprintln!(
        "mcu_data: {}: {steps} samples from step {start} (t = {:.3} s) -> {}, model -> {}, expected torques -> {}",
        robot.name,
        start as f64 * dt,
        data.display(),
        model_path.display(),
        expected.display()
    );
    Ok(())
}

/// `activations_into` at x: (FNV-1a of the Phi bits, ||Phi||^2, how many Phi are 0). The
/// firmware computes the same (main.rs `basis_probe`).
pub(super) fn basis_probe(net: &SubspaceBasis<f32, RBF_NODES>, x: &[f32; RBF_INPUTS]) -> (u32, f32, u32) {
    let q = JointVec::<f32>::from_fn(|i, _| x[i]);
    let qd = JointVec::<f32>::from_fn(|i, _| x[NJ + i]);
    let mut phi = nalgebra::SVector::<f32, RBF_NODES>::zeros();
    let sq = net.activations_into(&q, &qd, &mut phi);
    let mut h: u32 = 0x811c_9dc5;
    for p in phi.iter() {
        for b in p.to_bits().to_le_bytes() {
            h = (h ^ b as u32).wrapping_mul(0x0100_0193);
        }
    }
    (h, sq, phi.iter().filter(|&&p| p == 0.0).count() as u32)
}
