//! `mcu_data`: the host side of `tools/mcu/run-qemu`.
//!
//! - `gen`: runs the default closed-loop scenario (paper's plant, quintic, RBF-STSMC) with the
//!   **f32** core on the host, records `--steps` consecutive samples from `--start` (t, q, qd
//!   and the reference), replays them through a fresh host f32 controller (activated at the
//!   first sample, as the firmware does) and writes (a) the firmware's data file (samples,
//!   k-means centres, width, the nominal model cast to f32, all as f32 bits) and (b) the
//!   expected torques.
//! - `report`: compares the firmware's semihosting output with the expected torques, reads the
//!   section sizes from the ELF, and prints one JSON line; exits 1 if a target fails.
//! - `profile`: from a QEMU `-singlestep -d in_asm,exec,nochain` log, the executed
//!   instructions of the measured steps per function and per instruction class, with a
//!   Cortex-M4 cycle estimate from the TRM's instruction timings.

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
        /// The firmware's generated data module.
        #[arg(long, default_value = "tools/mcu/firmware/src/data.rs")]
        data: PathBuf,
        /// Expected torques (host f32 core on the same samples).
        #[arg(long)]
        expected: PathBuf,
        /// Desired trajectory of the recorded run: `quintic` (the default scenario, r = 2)
        /// or `sine` (per-joint sinusoids: the basis' worst case, r = 12).
        #[arg(long, default_value = "quintic")]
        trajectory: String,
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
    /// Per-function and per-class instruction profile of the measured steps.
    Profile {
        #[arg(long)]
        elf: PathBuf,
        /// QEMU log of `-singlestep -d in_asm,exec,nochain`.
        #[arg(long)]
        log: PathBuf,
    },
}

/// One recorded sample: t, q, qd, q_d, qd_d, qdd_d as the f32 controller saw them.
#[derive(Clone, Copy, Debug)]
struct Sample {
    t: f32,
    state: State<f32>,
    r: Reference<f32>,
}

fn to32(v: &JointVec<f64>) -> JointVec<f32> {
    v.map(|x| x as f32)
}
fn to64(v: &JointVec<f32>) -> JointVec<f64> {
    v.map(|x| x as f64)
}

/// Runs an f32 controller inside the f64 host loop, converting at the boundary (what a board
/// that receives f64 or fixed-point samples does), and records a window of its inputs.
struct F32Loop {
    inner: Mcu,
    k: u64,
    window: std::ops::Range<u64>,
    samples: Vec<Sample>,
}

impl JointController<f64> for F32Loop {
    fn activate(&mut self, t: f64, s: &State<f64>) {
        self.k = 0;
        self.inner.activate(t as f32, &State { q: to32(&s.q), qd: to32(&s.qd) });
    }
    fn step(&mut self, t: f64, s: &State<f64>, r: &Reference<f64>) -> Torque<f64> {
        let sample = Sample { t: t as f32, state: State { q: to32(&s.q), qd: to32(&s.qd) }, r: Reference { q: to32(&r.q), qd: to32(&r.qd), qdd: to32(&r.qdd) } };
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

fn widen(o: &Torque<f32>) -> Torque<f64> {
    let r = &o.report;
    Torque { tau: to64(&o.tau), report: rbfst_controller::controller::Report { s: to64(&r.s), e: to64(&r.e), weight_norm: r.weight_norm as f64, saturated_mask: r.saturated_mask, flags: r.flags } }
}

/// The f32 controller of the firmware: nominal model cast to f32, paper's gains, the host's
/// k-means centres cast to f32.
fn mcu_controller(centres: &[[f32; RBF_INPUTS]; RBF_NODES], width: f32) -> Result<Mcu> {
    let rbf = RbfNetwork::new(*centres, width)?;
    Ok(SlidingModeController::new(ControllerKind::RbfStsmc, Model::<f64>::ur10().cast::<f32>(), &Gains::default(), rbf)?)
}

/// The nominal model cast to f32, flattened in the order the firmware reads it
/// (per joint: placement rotation (column-major), translation, axis, mass, com, inertia
/// (column-major), armature; then gravity, tool0 rotation, tool0 translation).
fn flatten_model(m: &Model<f32>) -> Vec<f32> {
    let mut v = Vec::new();
    for j in &m.joints {
        v.extend_from_slice(j.placement_rotation.as_slice());
        v.extend_from_slice(j.placement_translation.as_slice());
        v.extend_from_slice(j.axis.as_slice());
        v.push(j.mass);
        v.extend_from_slice(j.com.as_slice());
        v.extend_from_slice(j.inertia.as_slice());
        v.push(j.armature);
    }
    v.extend_from_slice(m.gravity.as_slice());
    v.extend_from_slice(m.tool0_rotation.as_slice());
    v.extend_from_slice(m.tool0_translation.as_slice());
    v
}

fn hex_row(out: &mut String, xs: impl IntoIterator<Item = f32>) {
    out.push('[');
    for (i, x) in xs.into_iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(out, "0x{:08x}", x.to_bits());
    }
    out.push(']');
}

fn gen(start: u64, steps: usize, data: &Path, expected: &Path, trajectory: &str) -> Result<()> {
    let cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name(trajectory)?);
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
    let mut lp = F32Loop { inner: mcu_controller(&centres, width)?, k: 0, window: start..start + steps as u64, samples: Vec::new() };
    let res = simulate_with(&cfg, &mut lp, false);
    ensure!(res.plant_failures == 0, "plant integration failed {} times", res.plant_failures);
    ensure!(lp.samples.len() == steps, "recorded {} samples, wanted {steps}", lp.samples.len());

    // The host f32 core on those samples, activated at the first one (as the firmware is).
    let mut host = mcu_controller(&centres, width)?;
    let s0 = &lp.samples[0];
    host.activate(s0.t, &s0.state);
    let mut exp = format!("# rbfst-mcu expected v1: host f32 core (x86_64) on the recorded samples\nstart {start} steps {steps}\n");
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

    let model = flatten_model(&Model::<f64>::ur10().cast::<f32>());
    let mut src = String::new();
    let _ = writeln!(src, "// Generated by `cargo run -p rbfst-tools --bin mcu_data -- gen --start {start} --steps {steps}` (tools/mcu/run-qemu).");
    src.push_str("// Do not edit. f32 values as their IEEE-754 bits, so that host and MCU see the same numbers.\n");
    src.push_str("// Scenario: paper's plant, quintic trajectory, RBF-STSMC in f32 on the host (tools/src/bin/mcu_data.rs).\n\n");
    let _ = writeln!(src, "/// First recorded control step (t = START_STEP ms).\npub const START_STEP: u32 = {start};");
    let _ = writeln!(src, "/// RBF width b (f32 bits).\npub const WIDTH_BITS: u32 = 0x{:08x};", width.to_bits());
    let _ = writeln!(src, "/// Length of [`MODEL_BITS`].\npub const MODEL_LEN: usize = {};", model.len());
    src.push_str("/// Nominal UR10 model (armature 0.1) cast to f32 on the host; layout in main.rs `model_from_bits`.\n");
    let _ = write!(src, "pub static MODEL_BITS: [u32; MODEL_LEN] = ");
    hex_row(&mut src, model.iter().copied());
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
    // Write only when changed (keeps the firmware's incremental build and the git tree quiet).
    if std::fs::read_to_string(data).ok().as_deref() != Some(src.as_str()) {
        std::fs::write(data, &src).with_context(|| format!("writing {}", data.display()))?;
    }
    std::fs::write(expected, exp).with_context(|| format!("writing {}", expected.display()))?;
    eprintln!("mcu_data: {steps} samples from step {start} (t = {:.3} s) -> {}, expected torques -> {}", start as f64 * dt, data.display(), expected.display());
    Ok(())
}

/// `activations_into` at x: (FNV-1a of the Phi bits, ||Phi||^2, how many Phi are 0). The
/// firmware computes the same (main.rs `basis_probe`).
fn basis_probe(net: &SubspaceBasis<f32, RBF_NODES>, x: &[f32; RBF_INPUTS]) -> (u32, f32, u32) {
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

fn parse_hex(s: &str) -> Result<u32> {
    u32::from_str_radix(s, 16).with_context(|| format!("bad hex '{s}'"))
}

/// One parsed step line: the torque's status flags, the SysTick ticks if the line has them,
/// the six torques.
type StepLine = (u32, Option<u32>, [f32; NJ]);

/// `s k flags [ticks] tau0..tau5` lines.
fn parse_steps(text: &str, with_ticks: bool) -> Result<Vec<StepLine>> {
    let mut v = Vec::new();
    for l in text.lines() {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.first() != Some(&"s") {
            continue;
        }
        let base = if with_ticks { 4 } else { 3 };
        ensure!(f.len() == base + NJ, "bad step line '{l}'");
        let k: usize = f[1].parse()?;
        ensure!(k == v.len(), "step {k} out of order");
        let ticks = if with_ticks { Some(f[3].parse()?) } else { None };
        let mut tau = [0f32; NJ];
        for i in 0..NJ {
            tau[i] = f32::from_bits(parse_hex(f[base + i])?);
        }
        v.push((parse_hex(f[2])?, ticks, tau));
    }
    Ok(v)
}

fn line_nums(text: &str, tag: &str) -> Option<Vec<u64>> {
    text.lines().find(|l| l.split_whitespace().next() == Some(tag)).map(|l| l.split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect())
}

/// Sizes of the allocated sections of a 32-bit little-endian ELF: (name, flags, size).
fn elf_sections(bytes: &[u8]) -> Result<Vec<(String, u32, u64)>> {
    ensure!(bytes.len() > 52 && &bytes[..4] == b"\x7fELF" && bytes[4] == 1 && bytes[5] == 1, "not a 32-bit little-endian ELF");
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as usize;
    let (shoff, shentsize, shnum, shstrndx) = (u32_at(0x20), u16_at(0x2e), u16_at(0x30), u16_at(0x32));
    ensure!(shoff + shnum * shentsize <= bytes.len() && shstrndx < shnum, "truncated ELF");
    let sh = |i: usize, f: usize| u32_at(shoff + i * shentsize + f);
    let stroff = sh(shstrndx, 16);
    let mut out = Vec::new();
    for i in 0..shnum {
        let name_off = stroff + sh(i, 0);
        let end = bytes[name_off..].iter().position(|&b| b == 0).map(|p| name_off + p).unwrap_or(name_off);
        let name = String::from_utf8_lossy(&bytes[name_off..end]).into_owned();
        out.push((name, sh(i, 8) as u32, sh(i, 20) as u64));
    }
    Ok(out)
}

const SHF_WRITE: u32 = 1;
const SHF_ALLOC: u32 = 2;

// The report joins every measured quantity of one run; each is its own argument.
#[allow(clippy::too_many_arguments)]
fn report(expected: &Path, log: &Path, elf: &Path, rel: f64, cpi: f64, mhz: f64, max_us: f64, max_text: u64, max_ram: u64, gate: &[String], profile: Option<&Path>) -> Result<bool> {
    let exp_text = std::fs::read_to_string(expected).with_context(|| format!("reading {}", expected.display()))?;
    let log_text = std::fs::read_to_string(log).with_context(|| format!("reading {}", log.display()))?;
    let exp = parse_steps(&exp_text, false)?;
    let got = parse_steps(&log_text, true)?;
    ensure!(log_text.lines().any(|l| l.trim() == "end"), "the firmware did not finish (no 'end' line)");
    ensure!(!exp.is_empty() && got.len() == exp.len(), "firmware printed {} steps, expected {}", got.len(), exp.len());

    let (mut max_abs, mut max_rel, mut flag_mismatch) = (0f64, 0f64, 0usize);
    for ((ef, _, et), (gf, _, gt)) in exp.iter().zip(&got) {
        if ef != gf {
            flag_mismatch += 1;
        }
        for i in 0..NJ {
            let (a, b) = (gt[i] as f64, et[i] as f64);
            let d = if a.is_finite() && b.is_finite() { (a - b).abs() } else { f64::INFINITY };
            max_abs = max_abs.max(d);
            max_rel = max_rel.max(d / b.abs().max(1.0));
        }
    }

    // Basis probes: the same lines, bit for bit.
    let probe_lines = |t: &str| t.lines().filter(|l| l.starts_with("b ")).map(|l| l.trim().to_string()).collect::<Vec<_>>();
    let (exp_probes, got_probes) = (probe_lines(&exp_text), probe_lines(&log_text));
    ensure!(!exp_probes.is_empty(), "no basis probe lines in {}", expected.display());
    let probe_mismatch = if got_probes.len() == exp_probes.len() { exp_probes.iter().zip(&got_probes).filter(|(a, b)| a != b).count() } else { exp_probes.len() };

    let calib = line_nums(&log_text, "calib").context("no calib line")?;
    ensure!(calib.len() == 3 && calib[1] > 0, "bad calib line");
    let insn_per_tick = calib[0] as f64 / calib[1] as f64;
    let overhead = calib[2] as f64;
    let insns: Vec<f64> = got.iter().map(|(_, t, _)| (t.unwrap_or(0) as f64 - overhead).max(0.0) * insn_per_tick).collect();
    let insn_max = insns.iter().copied().fold(0.0, f64::max);
    let insn_mean = insns.iter().sum::<f64>() / insns.len() as f64;
    let stack = line_nums(&log_text, "stack").context("no stack line")?;
    let stack_step = line_nums(&log_text, "stack_step").context("no stack_step line")?;
    let header = line_nums(&log_text, "rbfst-mcu").context("no header line")?;

    let bytes = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let secs = elf_sections(&bytes)?;
    let sum = |pred: &dyn Fn(&str, u32) -> bool| secs.iter().filter(|(n, f, _)| pred(n, *f)).map(|s| s.2).sum::<u64>();
    let text = sum(&|n, f| f & SHF_ALLOC != 0 && f & SHF_WRITE == 0 && n != ".rbfst_samples");
    let samples = sum(&|n, _| n == ".rbfst_samples");
    let data = sum(&|n, _| n == ".data");
    let bss = sum(&|n, _| n == ".bss" || n == ".uninit");
    let ram = data + bss + stack[0];
    let est_us = insn_max * cpi / mhz;
    // The worst step's TRM cycles from the profile ("profile: worst step N cycles ...").
    let trm_cycles = match profile {
        Some(p) => {
            let t = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let n = t
                .lines()
                .find_map(|l| l.strip_prefix("profile: worst step "))
                .and_then(|r| r.split_whitespace().next())
                .and_then(|v| v.parse::<f64>().ok())
                .with_context(|| format!("no 'worst step' line in {}", p.display()))?;
            Some(n)
        }
        None => None,
    };

    let mut fails = Vec::new();
    let mut failed: Vec<&str> = Vec::new();
    if max_rel > rel {
        failed.push("torques");
        fails.push(format!("torques differ from the host f32 core: max |a-b|/max(|b|,1) = {max_rel:.3e} > {rel:e}"));
    }
    if probe_mismatch > 0 {
        failed.push("basis");
        fails.push(format!("basis probes differ from the host f32 core: {probe_mismatch} of {} (expected {exp_probes:?}, got {got_probes:?})", exp_probes.len()));
    }
    if flag_mismatch > 0 {
        failed.push("flags");
        fails.push(format!("status flags differ on {flag_mismatch} steps"));
    }
    if text > max_text {
        failed.push("text");
        fails.push(format!("text {text} B > {max_text} B"));
    }
    if ram > max_ram {
        failed.push("ram");
        fails.push(format!("RAM {ram} B > {max_ram} B"));
    }
    if est_us > max_us {
        failed.push("time");
        fails.push(format!("{insn_max:.0} instructions/step x CPI {cpi} at {mhz} MHz = {est_us:.1} µs > {max_us} µs"));
    } else if let Some(c) = trm_cycles.filter(|c| c / mhz > max_us) {
        failed.push("time");
        fails.push(format!("worst step {c:.0} cycles (Cortex-M4 TRM timings) at {mhz} MHz = {:.1} µs > {max_us} µs", c / mhz));
    }
    // Keys in this order (serde_json's map would sort them).
    let fields: Vec<(&str, serde_json::Value)> = vec![
        ("steps", serde_json::json!(got.len())),
        ("max_abs_diff", serde_json::json!(max_abs)),
        ("max_rel_diff", serde_json::json!(max_rel)),
        ("text_bytes", serde_json::json!(text)),
        ("ram_bytes", serde_json::json!(ram)),
        ("stack_bytes", serde_json::json!(stack[0])),
        ("instructions_per_step", serde_json::json!(insn_max.round() as u64)),
        ("est_us_at_168mhz", serde_json::json!((est_us * 10.0).round() / 10.0)),
        ("cpi_assumed", serde_json::json!(cpi)),
        ("est_us_at_168mhz_cpi_1_0_to_1_5", serde_json::json!([(insn_max / mhz * 10.0).round() / 10.0, (insn_max * 1.5 / mhz * 10.0).round() / 10.0])),
        ("cycles_per_step_trm", serde_json::json!(trm_cycles.map(|c| c.round() as u64))),
        ("est_us_at_168mhz_trm", serde_json::json!(trm_cycles.map(|c| (c / mhz * 10.0).round() / 10.0))),
        ("instructions_per_step_mean", serde_json::json!(insn_mean.round() as u64)),
        ("stack_step_bytes", serde_json::json!(stack_step[0])),
        ("data_bytes", serde_json::json!(data)),
        ("bss_bytes", serde_json::json!(bss)),
        ("controller_bytes", serde_json::json!(header.get(3).copied().unwrap_or(0))),
        ("sample_data_bytes", serde_json::json!(samples)),
        ("flag_mismatches", serde_json::json!(flag_mismatch)),
        ("basis_probes", serde_json::json!(exp_probes.len())),
        ("basis_probe_mismatches", serde_json::json!(probe_mismatch)),
        ("failed", serde_json::json!(failed)),
        ("pass", serde_json::json!(fails.is_empty())),
    ];
    let json = format!("{{{}}}", fields.iter().map(|(k, v)| format!("\"{k}\":{v}")).collect::<Vec<_>>().join(","));
    println!("{json}");
    let mut gated = 0;
    for (name, f) in failed.iter().zip(&fails) {
        if gate.iter().any(|g| g == name) {
            gated += 1;
            eprintln!("run-qemu: FAIL: {f}");
        } else {
            eprintln!("run-qemu: not gated ({name}): {f}");
        }
    }
    Ok(gated == 0)
}

// ---- profile -------------------------------------------------------------------------------

/// Function symbols of the ELF: (start, size, name), sorted.
fn elf_functions(bytes: &[u8]) -> Result<Vec<(u32, u32, String)>> {
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as usize;
    let (shoff, shentsize, shnum) = (u32_at(0x20), u16_at(0x2e), u16_at(0x30));
    let sh = |i: usize, f: usize| u32_at(shoff + i * shentsize + f);
    let mut out = Vec::new();
    for i in 0..shnum {
        if sh(i, 4) != 2 {
            continue; // SHT_SYMTAB
        }
        let (off, size, link) = (sh(i, 16), sh(i, 20), sh(i, 24));
        let stroff = sh(link, 16);
        for s in (off..off + size).step_by(16) {
            let (name, value, sz, info) = (u32_at(s), u32_at(s + 4), u32_at(s + 8), bytes[s + 12]);
            if info & 0xf != 2 || sz == 0 {
                continue; // STT_FUNC
            }
            let n0 = stroff + name;
            let end = bytes[n0..].iter().position(|&b| b == 0).map(|p| n0 + p).unwrap_or(n0);
            out.push(((value as u32) & !1, sz as u32, String::from_utf8_lossy(&bytes[n0..end]).into_owned()));
        }
    }
    out.sort();
    Ok(out)
}

/// Cortex-M4 cycles of an instruction class (TRM r0p1, tables 3-1 and 7-1), no wait states:
/// (class, cycles). Loads are counted at 2 (1 when pipelined after another load: not modelled),
/// taken branches at 1 + 2 (pipeline refill), multiple loads/stores at 1 + registers.
fn m4_cycles(mnemonic: &str, ops: &str) -> (&'static str, f64) {
    let m = mnemonic.trim_end_matches(".w").trim_end_matches(".n");
    let regs = || ops.matches(',').count() as f64 + 1.0;
    let m = m.split('.').next().unwrap_or(m);
    match m {
        "vdiv" | "vsqrt" => ("fp div/sqrt", 14.0),
        "vmla" | "vmls" | "vnmla" | "vnmls" => ("fp mac", 3.0),
        "vfma" | "vfms" | "vfnma" | "vfnms" => ("fp fused mac", 3.0),
        "vldr" | "vstr" => ("fp load/store", 2.0),
        "vpush" | "vpop" | "vldmia" | "vstmia" | "vldmdb" | "vstmdb" | "vldm" | "vstm" => ("fp load/store multiple", 1.0 + regs()),
        "vmov" | "vmrs" | "vmsr" => ("fp move", 1.0),
        _ if m.starts_with('v') => ("fp arithmetic", 1.0),
        "ldr" | "ldrb" | "ldrh" | "ldrsb" | "ldrsh" | "ldrd" | "str" | "strb" | "strh" | "strd" | "ldrex" | "strex" => ("load/store", 2.0),
        "push" | "pop" | "ldm" | "stm" | "ldmia" | "stmia" | "ldmdb" | "stmdb" => ("load/store multiple", 1.0 + regs()),
        "b" | "bl" | "blx" | "bx" | "cbz" | "cbnz" | "tbb" | "tbh" => ("branch", 3.0),
        _ if m.starts_with('b') && m.len() == 3 => ("conditional branch", 2.0),
        "sdiv" | "udiv" => ("integer divide", 6.0),
        "umull" | "smull" | "umlal" | "smlal" => ("long multiply", 1.0),
        _ => ("integer", 1.0),
    }
}

fn profile(elf: &Path, log: &Path) -> Result<()> {
    let bytes = std::fs::read(elf)?;
    let funcs = elf_functions(&bytes)?;
    // The firmware's marker instructions (main.rs `profile_begin`, `profile_end`).
    let (mut begin, mut end) = (u32::MAX, u32::MAX);
    let func_of = |pc: u32| -> &str {
        let i = funcs.partition_point(|f| f.0 <= pc);
        if i > 0 && pc < funcs[i - 1].0 + funcs[i - 1].1 {
            &funcs[i - 1].2
        } else {
            "?"
        }
    };
    // PC -> (mnemonic, operands) from the in_asm blocks; counts from the exec lines.
    // Streamed: the log of a whole run is large (it can be a FIFO).
    use std::io::BufRead as _;
    let reader = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(log).with_context(|| format!("opening {}", log.display()))?);
    let mut insn: HashMap<u32, (String, String)> = HashMap::new();
    let mut count: HashMap<u32, u64> = HashMap::new();
    let (mut on, mut windows, mut last_pc) = (false, 0u64, u32::MAX);
    // TRM cycles of each window (each step), for the worst step.
    let (mut window_cycles, mut cur_cycles) = (Vec::<f64>::new(), 0.0f64);
    for l in reader.split(b'\n') {
        let l = l?;
        let l = String::from_utf8_lossy(&l);
        if let Some(rest) = l.strip_prefix("0x") {
            // "0x00000868:  b580       push     {r7, lr}"
            let Some((addr, dis)) = rest.split_once(':') else {
                continue;
            };
            let Ok(pc) = u32::from_str_radix(addr, 16) else {
                continue;
            };
            // Encoding: one or two groups of 4 hex digits, then mnemonic and operands.
            let mut it = dis.split_whitespace().skip_while(|t| t.len() == 4 && t.chars().all(|c| c.is_ascii_hexdigit()));
            let (Some(m), ops) = (it.next(), it.collect::<Vec<_>>().join(" ")) else {
                continue;
            };
            if m == "movw" && ops.ends_with(", #0xb0b0") {
                begin = pc;
            } else if m == "movw" && ops.ends_with(", #0xe0e0") {
                end = pc;
            }
            insn.insert(pc, (m.to_string(), ops));
        } else if l.starts_with("Trace") {
            let Some(pc) = l.split('/').nth(1).and_then(|x| u32::from_str_radix(x, 16).ok()) else {
                continue;
            };
            // Under -icount a block can be logged and then abandoned (budget expired, or an
            // I/O access recompiled): the same PC twice in a row is one execution.
            if pc == last_pc {
                continue;
            }
            last_pc = pc;
            if pc == begin {
                if !on {
                    windows += 1;
                    cur_cycles = 0.0;
                }
                on = true;
            } else if pc == end {
                if on {
                    window_cycles.push(cur_cycles);
                }
                on = false;
            } else if on {
                *count.entry(pc).or_default() += 1;
                if let Some((m, ops)) = insn.get(&pc) {
                    cur_cycles += m4_cycles(m, ops).1;
                }
            }
        }
    }
    ensure!(windows > 0, "no profile window in the log");
    let total: u64 = count.values().sum();
    let mut per_fn: BTreeMap<String, u64> = BTreeMap::new();
    let mut per_class: BTreeMap<&str, (u64, f64)> = BTreeMap::new();
    let mut cycles = 0.0;
    for (&pc, &c) in &count {
        *per_fn.entry(rustc_demangle_lite(func_of(pc))).or_default() += c;
        let (m, ops) = insn.get(&pc).map(|(a, b)| (a.as_str(), b.as_str())).unwrap_or(("?", ""));
        let (class, cyc) = m4_cycles(m, ops);
        let e = per_class.entry(class).or_default();
        e.0 += c;
        e.1 += c as f64 * cyc;
        cycles += c as f64 * cyc;
    }
    let w = windows as f64;
    println!("profile: {windows} steps, {:.0} instructions/step, {:.0} cycles/step (Cortex-M4 TRM timings, 0 wait states), CPI {:.2}", total as f64 / w, cycles / w, cycles / total as f64);
    let worst = window_cycles.iter().copied().fold(0.0, f64::max);
    println!("profile: worst step {worst:.0} cycles ({:.1} µs at 168 MHz)", worst / 168.0);
    println!("\nper function (instructions/step):");
    let mut f: Vec<_> = per_fn.into_iter().collect();
    f.sort_by_key(|e| std::cmp::Reverse(e.1));
    for (n, c) in f.iter().take(25) {
        println!("{:>9.0}  {n}", *c as f64 / w);
    }
    println!("\nper class (instructions/step, cycles/step):");
    let mut c: Vec<_> = per_class.into_iter().collect();
    c.sort_by(|a, b| b.1 .1.total_cmp(&a.1 .1));
    for (n, (i, cy)) in c {
        println!("{:>9.0} {:>9.0}  {n}", i as f64 / w, cy / w);
    }
    // Per instruction, in address order (executions per step, cycles per step), for reading
    // the hot loops: RBFST_MCU_PROFILE_PCS=FILE.
    if let Some(path) = std::env::var_os("RBFST_MCU_PROFILE_PCS") {
        use std::fmt::Write as _;
        let mut pcs: Vec<_> = count.iter().collect();
        pcs.sort();
        let mut out = String::new();
        for (&pc, &c) in pcs {
            let (m, ops) = insn.get(&pc).map(|(a, b)| (a.as_str(), b.as_str())).unwrap_or(("?", ""));
            let cyc = m4_cycles(m, ops).1;
            let _ = writeln!(out, "{pc:08x} {:>8.2} {:>8.2}  {m} {ops}  <{}>", c as f64 / w, c as f64 * cyc / w, rustc_demangle_lite(func_of(pc)));
        }
        std::fs::write(&path, out).with_context(|| format!("writing {}", std::path::Path::new(&path).display()))?;
    }
    Ok(())
}

/// Shortens a mangled Rust symbol to its path (enough to read a profile; no dependency).
fn rustc_demangle_lite(s: &str) -> String {
    let Some(body) = s.strip_prefix("_ZN") else {
        return s.to_string();
    };
    let (mut parts, mut rest) = (Vec::new(), body);
    while let Some(d) = rest.find(|c: char| !c.is_ascii_digit()).filter(|&d| d > 0) {
        let Ok(n) = rest[..d].parse::<usize>() else {
            break;
        };
        if rest.len() < d + n {
            break;
        }
        let p = &rest[d..d + n];
        if !(p.starts_with('h') && p.len() == 17) {
            parts.push(p.replace("$LT$", "<").replace("$GT$", ">").replace("$u20$", " ").replace("$C$", ",").replace("..", "::"));
        }
        rest = &rest[d + n..];
    }
    parts.join("::")
}

fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Gen { start, steps, data, expected, trajectory } => gen(start, steps, &data, &expected, &trajectory).map(|_| true),
        Cmd::Report { expected, log, elf, rel, cpi, mhz, max_us, max_text, max_ram, gate, profile } => {
            report(&expected, &log, &elf, rel, cpi, mhz, max_us, max_text, max_ram, &gate, profile.as_deref())
        }
        Cmd::Profile { elf, log } => profile(&elf, &log).map(|_| true),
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
