//! `rbfst reproduce`: every experiment of the paper on the default scenario, the tables
//! (Markdown and CSV), the figures (SVG and PNG), every run's JSON report, and `REPORT.md`,
//! which sets our measured numbers beside the paper's and states SPEC §4's claims.
//!
//! The paper is Jing, Ma, Zhang, Chen and Wang (2026), "Trajectory-tracking control of the
//! UR10 manipulator based on radial basis function neural network and super-twisting sliding
//! mode" (`shared/paper/rbf-stsmc-ur10.txt`). Its numbers are the constants of [`paper`],
//! each cited; every number of ours in the report is computed from the runs of this module.
//!
//! Runs are independent and deterministic; [`run_many`] spreads them over at most the number
//! of threads asked for (the CLI allows 1 or 2: the machine has 2 shared cores).

use crate::plots::{self, BarGroup, Series, Signal};
use crate::sim::{simulate, SimConfig, SimResult, Trace};
use anyhow::{anyhow, Context, Result};
use rbfst_controller::{ControllerKind, Model, Trajectory, Workspace, NJ};
use rbfst_scenario::metrics::TrackingReport;
use rbfst_scenario::scenario::{DesiredTrajectory, KMEANS_SEED, RBF_NODES};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The paper's numbers (Jing et al., 2026), quoted as printed.
pub mod paper {
    /// Table 1, ITAE per joint J1..J6 and Sum: (controller, per joint, sum). The paper's
    /// scale (SPEC §4: the plain sum of t_k |e_k| at dt = 1 ms, without dt).
    pub const TABLE1_ITAE: [(&str, [f64; 6], f64); 3] =
        [("rbf-stsmc", [0.0, 0.0, 0.2, 7.5, 82.6, 2.6], 93.0), ("smc", [0.0, 0.0, 0.9, 25.8, 639.9, 3.5], 670.1), ("rbf", [757.4, 425.4, 790.2, 11997.7, 12055.3, 7491.1], 33517.1)];
    /// §4.2: total ITAE reduction of RBF-STSMC against SMC, %.
    pub const ITAE_REDUCTION_VS_SMC_PCT: f64 = 86.1;
    /// §4.2: ITAE reduction against SMC on joints 4 and 5, %.
    pub const ITAE_REDUCTION_J4_J5_PCT: [f64; 2] = [70.9, 87.1];
    /// §4.2: total ITAE reduction against pure RBF, %.
    pub const ITAE_REDUCTION_VS_RBF_PCT: f64 = 99.7;
    /// Table 2, RMSE (rad) per joint on the sinusoid: (controller, per joint).
    pub const TABLE2_RMSE: [(&str, [f64; 6]); 3] =
        [("rbf", [0.169, 0.191, 0.515, 9.592, 2.454, 12.989]), ("smc", [0.000, 0.000, 0.000, 0.004, 0.016, 0.001]), ("rbf-stsmc", [0.000, 0.000, 0.000, 0.000, 0.003, 0.000])];
    /// §4.2 (Fig. 5a): pure RBF steady-state errors of joints 4, 5, 6, rad.
    pub const SS_RBF_J456: [f64; 3] = [0.7108, 0.8159, 0.4795];
    /// §4.2 (Fig. 5a): pure RBF maximum errors of joints 4, 5, 6, rad.
    pub const MAX_RBF_J456: [f64; 3] = [1.2001, 0.8865, 1.0151];
    /// §4.2 (Fig. 5b): SMC steady-state errors of joints 4, 5, rad.
    pub const SS_SMC_J45: [f64; 2] = [0.0011, 0.0077];
    /// §4.2 (Fig. 5c): RBF-STSMC steady-state errors of joints 4, 5, rad.
    pub const SS_RBFSTSMC_J45: [f64; 2] = [0.0005, 0.0017];
    /// §4.2 (Fig. 6): RBF-STSMC max |s| of joints 4, 5, 6.
    pub const MAX_S_RBFSTSMC_J456: [f64; 3] = [0.1483, 0.1152, 0.0592];
    /// §4.2 (Fig. 6): SMC max |s| of joints 4, 5, 6.
    pub const MAX_S_SMC_J456: [f64; 3] = [0.2703, 0.9733, 0.0639];
    /// §4.2 (Fig. 7): peak torque, at joint 2, N m: RBF, SMC, RBF-STSMC.
    pub const PEAK_TORQUE_J2: [(&str, f64); 3] = [("rbf", 63.13), ("smc", 62.13), ("rbf-stsmc", 62.24)];
    /// §4.2 (Fig. 8): final ||W||_F: RBF, RBF-STSMC ("stabilizes at 0.12 after an initial 3.7 s
    /// transient").
    pub const WEIGHT_NORM_FINAL: [(&str, f64); 2] = [("rbf", 5.72), ("rbf-stsmc", 0.12)];
    /// §4.2 (Fig. 9): steady-state Cartesian error, m: RBF, SMC, RBF-STSMC.
    pub const EE_SS_ERROR_M: [(&str, f64); 3] = [("rbf", 0.1031), ("smc", 0.0007), ("rbf-stsmc", 0.0002)];
    /// §4.2 (Fig. 9): pure RBF maximum Cartesian deviation, m.
    pub const EE_MAX_RBF_M: f64 = 0.1444;
    /// §4.1 (Fig. 3): disturbance amplitudes, N m, and the RMSE bound they stay under, rad.
    pub const DISTURBANCE_SWEEP_NM: [f64; 3] = [0.1, 0.5, 2.0];
    /// §4.1 (Fig. 3): "RMSE < 0.005 rad for disturbances up to at least 2.0 N m".
    pub const DISTURBANCE_RMSE_BOUND: f64 = 0.005;
    /// §4.1 (Fig. 4): W_max values.
    pub const WMAX_SWEEP: [f64; 4] = [50.0, 100.0, 200.0, 400.0];
    /// §4.1 (Fig. 4): "the average tracking RMSE remains 0.00054 rad".
    pub const WMAX_MEAN_RMSE: f64 = 0.00054;
    /// §4.2 (Table 2 text): every RBF-STSMC RMSE on the sinusoid below this, rad.
    pub const SINE_RMSE_BOUND: f64 = 0.003;
}

/// Which experiment a run belongs to.
#[derive(Clone, Debug, PartialEq)]
pub enum Group {
    /// Point-to-point quintic (Table 1, Figs. 5-9).
    Quintic,
    /// Sinusoid (Table 2, Fig. 10).
    Sine,
    /// Disturbance sweep (Fig. 3), RBF-STSMC on the quintic: amplitude, N m.
    Disturbance(f64),
    /// W_max sweep (Fig. 4), RBF-STSMC on the quintic.
    WMax(f64),
}

/// One simulation to run.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// File stem of its JSON report (`runs/ID.json`).
    pub id: String,
    /// Its experiment.
    pub group: Group,
    /// The configuration.
    pub cfg: SimConfig,
    /// Record the full trace (for figures).
    pub record: bool,
}

/// A sweep point that is the default scenario itself refers to that run instead of running
/// it again (the simulation is deterministic: it would give the same bits).
#[derive(Clone, Debug)]
pub struct SweepPoint {
    /// Swept value (A in N m, or W_max).
    pub value: f64,
    /// Id of the run that holds it.
    pub run_id: String,
}

/// Everything `reproduce` runs: the unique simulations and the sweeps' points.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Unique simulations.
    pub runs: Vec<RunSpec>,
    /// Fig. 3's points, in order.
    pub disturbance: Vec<SweepPoint>,
    /// Fig. 4's points, in order.
    pub wmax: Vec<SweepPoint>,
}

/// Order of the controllers in tables: the paper's three, then the ablation.
pub const TABLE_ORDER: [ControllerKind; 4] = [ControllerKind::RbfStsmc, ControllerKind::Smc, ControllerKind::Rbf, ControllerKind::Stsmc];

/// Id of a controller's run on a trajectory (`quintic_rbf-stsmc`, `sine_smc`, ...).
pub fn run_id(traj: &str, kind: ControllerKind) -> String {
    format!("{traj}_{}", kind.name())
}

fn fmt_value(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

/// The paper's experiments on the default scenario ([`SimConfig::paper`]).
pub fn plan() -> Plan {
    let mut runs = Vec::new();
    for (name, traj) in [("quintic", "quintic"), ("sine", "sine")] {
        for kind in TABLE_ORDER {
            let t = DesiredTrajectory::from_name(traj).expect("built-in trajectory");
            runs.push(RunSpec { id: run_id(name, kind), group: if name == "quintic" { Group::Quintic } else { Group::Sine }, cfg: SimConfig::paper(kind, t), record: true });
        }
    }
    let base = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").expect("built-in trajectory"));
    let base_id = run_id("quintic", ControllerKind::RbfStsmc);
    let mut disturbance = Vec::new();
    for a in paper::DISTURBANCE_SWEEP_NM {
        if a == base.plant.disturbance_amplitude_nm {
            disturbance.push(SweepPoint { value: a, run_id: base_id.clone() });
            continue;
        }
        let mut cfg = base.clone();
        cfg.plant.disturbance_amplitude_nm = a;
        let id = format!("disturbance_A{}_rbf-stsmc", fmt_value(a));
        disturbance.push(SweepPoint { value: a, run_id: id.clone() });
        runs.push(RunSpec { id, group: Group::Disturbance(a), cfg, record: false });
    }
    let mut wmax = Vec::new();
    for w in paper::WMAX_SWEEP {
        if w == base.gains.w_max {
            wmax.push(SweepPoint { value: w, run_id: base_id.clone() });
            continue;
        }
        let mut cfg = base.clone();
        cfg.gains.w_max = w;
        let id = format!("wmax_{w}_rbf-stsmc");
        wmax.push(SweepPoint { value: w, run_id: id.clone() });
        runs.push(RunSpec { id, group: Group::WMax(w), cfg, record: false });
    }
    Plan { runs, disturbance, wmax }
}

/// Runs `cfgs` (each with its `record` flag) on up to `jobs` threads (at least 1), calling
/// `on_done(index, wall time)` as each finishes. Results in input order.
pub fn run_many(cfgs: &[(SimConfig, bool)], jobs: usize, on_done: &(dyn Fn(usize, Duration) + Sync)) -> Result<Vec<SimResult>> {
    on_threads(cfgs.len(), jobs, &|i| {
        let (cfg, record) = &cfgs[i];
        let t0 = Instant::now();
        let r = simulate(cfg, *record).map_err(|e| anyhow!(e));
        on_done(i, t0.elapsed());
        r
    })
}

/// The finished runs of a [`Plan`].
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The plan.
    pub plan: Plan,
    /// Results, in the plan's order.
    pub results: Vec<SimResult>,
    /// Wall time of each run.
    pub wall: Vec<Duration>,
}

impl Outcome {
    fn index(&self, id: &str) -> Option<usize> {
        self.plan.runs.iter().position(|r| r.id == id)
    }
    /// The result of run `id`.
    pub fn get(&self, id: &str) -> Result<&SimResult> {
        self.index(id).map(|i| &self.results[i]).ok_or_else(|| anyhow!("no run '{id}'"))
    }
    /// The report of `kind` on `traj` (`quintic` or `sine`).
    pub fn report(&self, traj: &str, kind: ControllerKind) -> Result<&TrackingReport> {
        Ok(&self.get(&run_id(traj, kind))?.report)
    }
    /// The trace of `kind` on `traj`.
    pub fn trace(&self, traj: &str, kind: ControllerKind) -> Result<&Trace> {
        self.get(&run_id(traj, kind))?.trace.as_ref().ok_or_else(|| anyhow!("run {} has no trace", run_id(traj, kind)))
    }
    /// The configuration of run `id`.
    pub fn config(&self, id: &str) -> Result<&SimConfig> {
        self.index(id).map(|i| &self.plan.runs[i].cfg).ok_or_else(|| anyhow!("no run '{id}'"))
    }
}

/// What [`reproduce`] reports while it works.
#[derive(Clone, Debug)]
pub enum Progress {
    /// The total number of steps (runs + figures + writing).
    Total(u64),
    /// A simulation finished.
    RunDone {
        /// Its id.
        id: String,
        /// Its wall time.
        wall: Duration,
    },
    /// A figure (SVG and PNG) was written.
    Figure(String),
    /// Tables, JSON reports and REPORT.md were written.
    Written,
}

/// Number of figures [`write_figures`] writes.
pub const FIGURE_COUNT: u64 = 16;

/// Runs every experiment and writes everything into `out`: `REPORT.md`, `tables/`,
/// `figures/`, `runs/`. Returns the outcome and the wall time of the whole.
pub fn reproduce(out: &Path, jobs: usize, figures: bool, progress: &(dyn Fn(Progress) + Sync)) -> Result<(Outcome, Duration)> {
    let t0 = Instant::now();
    let plan = plan();
    let total = plan.runs.len() as u64 + if figures { FIGURE_COUNT } else { 0 } + 1;
    progress(Progress::Total(total));
    for sub in ["tables", "figures", "runs"] {
        std::fs::create_dir_all(out.join(sub)).with_context(|| format!("creating {}", out.join(sub).display()))?;
    }
    let cfgs: Vec<(SimConfig, bool)> = plan.runs.iter().map(|r| (r.cfg.clone(), r.record)).collect();
    let walls: Vec<Mutex<Duration>> = cfgs.iter().map(|_| Mutex::new(Duration::ZERO)).collect();
    let results = run_many(&cfgs, jobs, &|i, wall| {
        *walls[i].lock().unwrap_or_else(|p| p.into_inner()) = wall;
        progress(Progress::RunDone { id: plan.runs[i].id.clone(), wall });
    })?;
    let wall = walls.into_iter().map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner())).collect();
    let outcome = Outcome { plan, results, wall };
    for (spec, r) in outcome.plan.runs.iter().zip(&outcome.results) {
        if r.plant_failures > 0 {
            return Err(anyhow!("run {}: the plant's integration failed on {} steps", spec.id, r.plant_failures));
        }
    }
    let figs = if figures { write_figures(&outcome, &out.join("figures"), jobs, progress)? } else { Vec::new() };
    write_outputs(&outcome, out, &figs)?;
    progress(Progress::Written);
    Ok((outcome, t0.elapsed()))
}

// ---------------------------------------------------------------------------------------
// Tables.

/// One table cell: its Markdown text and its CSV text (full precision for numbers).
#[derive(Clone, Debug)]
pub struct Cell {
    /// Markdown.
    pub md: String,
    /// CSV.
    pub csv: String,
}

impl Cell {
    fn text(s: impl Into<String>) -> Self {
        let s = s.into();
        Cell { md: s.clone(), csv: s }
    }
    fn num(v: f64, md: String) -> Self {
        Cell { md, csv: format!("{v}") }
    }
    fn sci(v: f64) -> Self {
        Cell::num(v, sci(v))
    }
    fn fix(v: f64, d: usize) -> Self {
        Cell::num(v, format!("{v:.d$}"))
    }
}

fn sci(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v:.3e}")
    }
}

/// Three significant digits, plain notation down to 1e-4 (the paper's Table 1 style).
fn sig3(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if a >= 100.0 {
        format!("{v:.1}")
    } else if a >= 1e-4 {
        let d = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.d$}")
    } else {
        format!("{v:.2e}")
    }
}

/// Escapes a Markdown table cell.
fn md(s: &str) -> String {
    s.replace('|', "\\|")
}

fn pct(v: f64) -> String {
    format!("{v:.1} %")
}

/// A table written as `NAME.md` and `NAME.csv`.
#[derive(Clone, Debug)]
pub struct Table {
    /// File stem.
    pub name: String,
    /// Title (Markdown heading and first line of the `.md`).
    pub title: String,
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Cell>>,
    /// Notes under the table (Markdown).
    pub notes: Vec<String>,
}

impl Table {
    fn new(name: &str, title: &str, header: Vec<String>) -> Self {
        Table { name: name.into(), title: title.into(), header, rows: Vec::new(), notes: Vec::new() }
    }
    /// The Markdown table (without title).
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "| {} |", self.header.join(" | "));
        let _ = writeln!(s, "|{}|", self.header.iter().enumerate().map(|(i, _)| if i == 0 { " --- " } else { " ---: " }).collect::<Vec<_>>().join("|"));
        for r in &self.rows {
            let _ = writeln!(s, "| {} |", r.iter().map(|c| c.md.replace('|', "\\|")).collect::<Vec<_>>().join(" | "));
        }
        for n in &self.notes {
            let _ = writeln!(s, "\n{n}");
        }
        s
    }
    /// The CSV text.
    pub fn csv(&self) -> String {
        let esc = |s: &str| if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() };
        let mut s = String::new();
        let _ = writeln!(s, "{}", self.header.iter().map(|h| esc(h)).collect::<Vec<_>>().join(","));
        for r in &self.rows {
            let _ = writeln!(s, "{}", r.iter().map(|c| esc(&c.csv)).collect::<Vec<_>>().join(","));
        }
        s
    }
    fn write(&self, dir: &Path) -> Result<()> {
        let md = format!("# {}\n\n{}", self.title, self.markdown());
        std::fs::write(dir.join(format!("{}.md", self.name)), md).with_context(|| format!("writing {}.md", self.name))?;
        std::fs::write(dir.join(format!("{}.csv", self.name)), self.csv()).with_context(|| format!("writing {}.csv", self.name))?;
        Ok(())
    }
}

const J: [&str; 6] = ["J1", "J2", "J3", "J4", "J5", "J6"];

fn header_joints(first: &[&str], last: &[&str]) -> Vec<String> {
    first.iter().chain(J.iter()).chain(last.iter()).map(|s| s.to_string()).collect()
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn dn(kind: ControllerKind) -> String {
    plots::display_name(kind.name())
}

fn paper_row<const K: usize>(tab: &[(&str, [f64; 6], f64); K], kind: ControllerKind) -> Option<([f64; 6], f64)> {
    tab.iter().find(|r| r.0 == kind.name()).map(|r| (r.1, r.2))
}

fn sum(v: &[f64; NJ]) -> f64 {
    v.iter().sum()
}

fn mean(v: &[f64; NJ]) -> f64 {
    sum(v) / NJ as f64
}

/// Table 1: ITAE per joint with Sum, ours (both scales) beside the paper's.
pub fn table1(o: &Outcome) -> Result<Table> {
    let mut t = Table::new("table1_itae", "Table 1 — ITAE per joint, quintic point-to-point motion", header_joints(&["controller", "source", "scale"], &["Sum"]));
    for kind in TABLE_ORDER {
        let r = o.report("quintic", kind)?;
        let ps = &r.joints.itae_paper_scale;
        let mut row = vec![Cell::text(dn(kind)), Cell::text("ours"), Cell::text("paper scale (Σ t_k|e_k|, rad s)")];
        row.extend(ps.iter().map(|&v| Cell::num(v, sig3(v))));
        row.push(Cell::num(sum(ps), sig3(sum(ps))));
        t.rows.push(row);
        if let Some((pj, psum)) = paper_row(&paper::TABLE1_ITAE, kind) {
            let mut row = vec![Cell::text(dn(kind)), Cell::text("paper"), Cell::text("Table 1")];
            row.extend(pj.iter().map(|&v| Cell::fix(v, 1)));
            row.push(Cell::fix(psum, 1));
            t.rows.push(row);
        }
        let it = &r.joints.itae;
        let mut row = vec![Cell::text(dn(kind)), Cell::text("ours"), Cell::text("integral ∫ t|e| dt, rad s²")];
        row.extend(it.iter().map(|&v| Cell::sci(v)));
        row.push(Cell::sci(sum(it)));
        t.rows.push(row);
    }
    t.notes.push("The paper scale is 1000x the integral at dt = 1 ms (SPEC §4). STSMC is our ablation; the paper has no such row.".into());
    Ok(t)
}

/// Table 2: RMSE per joint on the sinusoid, ours beside the paper's.
pub fn table2(o: &Outcome) -> Result<Table> {
    let mut t = Table::new("table2_sine_rmse", "Table 2 — RMSE (rad) per joint, sinusoidal trajectory", header_joints(&["controller", "source"], &["mean"]));
    for kind in [ControllerKind::Rbf, ControllerKind::Smc, ControllerKind::RbfStsmc, ControllerKind::Stsmc] {
        let r = o.report("sine", kind)?;
        let mut row = vec![Cell::text(dn(kind)), Cell::text("ours")];
        row.extend(r.joints.rmse.iter().map(|&v| Cell::sci(v)));
        row.push(Cell::sci(mean(&r.joints.rmse)));
        t.rows.push(row);
        if let Some((_, pj)) = paper::TABLE2_RMSE.iter().find(|r| r.0 == kind.name()) {
            let mut row = vec![Cell::text(dn(kind)), Cell::text("paper")];
            row.extend(pj.iter().map(|&v| Cell::fix(v, 3)));
            row.push(Cell::fix(mean(pj), 3));
            t.rows.push(row);
        }
    }
    t.notes.push("The paper prints three decimals: its 0.000 means below 0.0005 rad.".into());
    Ok(t)
}

/// A last column of a per-joint table: its header and how it is computed from the six values.
type ExtraColumn<'a> = (&'a str, fn(&[f64; NJ]) -> f64);

fn per_joint_table(o: &Outcome, name: &str, title: &str, traj: &str, metric: &str, f: fn(&TrackingReport) -> [f64; NJ], extra: Option<ExtraColumn>) -> Result<Table> {
    let last: Vec<&str> = extra.iter().map(|e| e.0).collect();
    let mut t = Table::new(name, title, header_joints(&["controller", "metric"], &last));
    for kind in TABLE_ORDER {
        let r = o.report(traj, kind)?;
        let v = f(r);
        let mut row = vec![Cell::text(dn(kind)), Cell::text(metric)];
        row.extend(v.iter().map(|&x| Cell::sci(x)));
        if let Some((_, g)) = extra {
            row.push(Cell::sci(g(&v)));
        }
        t.rows.push(row);
    }
    Ok(t)
}

/// Fig. 5's numbers: steady-state and max |e| per joint.
pub fn table_fig5(o: &Outcome) -> Result<Table> {
    let mut t = per_joint_table(o, "fig5_errors", "Fig. 5 — steady-state |e| (mean over the last 0.5 s) and max |e|, rad, quintic", "quintic", "ss |e| [rad]", |r| r.joints.ss_abs_error, None)?;
    let m = per_joint_table(o, "", "", "quintic", "max |e| [rad]", |r| r.joints.max_abs_error, None)?;
    let f = per_joint_table(o, "", "", "quintic", "final |e| [rad]", |r| r.joints.final_abs_error, None)?;
    t.rows.extend(m.rows);
    t.rows.extend(f.rows);
    Ok(t)
}

/// Fig. 6's numbers: max |s| per joint.
pub fn table_fig6(o: &Outcome) -> Result<Table> {
    per_joint_table(o, "fig6_max_s", "Fig. 6 — max |s| per joint, rad/s, quintic", "quintic", "max |s| [rad/s]", |r| r.joints.max_abs_s, None)
}

/// Fig. 7's numbers: peak torque and chattering per joint.
pub fn table_fig7(o: &Outcome) -> Result<Table> {
    let mut t =
        per_joint_table(o, "fig7_torques", "Fig. 7 — peak |tau| and chattering (mean |tau_k - tau_k-1|) per joint, N m, quintic", "quintic", "peak |tau| [N m]", |r| r.joints.peak_torque, None)?;
    let c = per_joint_table(o, "", "", "quintic", "chattering [N m]", |r| r.joints.chattering, None)?;
    t.rows.extend(c.rows);
    let mut row = vec![Cell::text("limits"), Cell::text("|tau| max [N m]")];
    row.extend(o.config(&run_id("quintic", ControllerKind::RbfStsmc))?.gains.torque_limits_nm.iter().map(|&v| Cell::fix(v, 0)));
    t.rows.push(row);
    Ok(t)
}

/// Fig. 8 and 9's numbers: ||W||_F and tool0 errors.
pub fn table_fig8_fig9(o: &Outcome) -> Result<Table> {
    let mut t = Table::new(
        "fig8_fig9_weights_ee",
        "Figs. 8 and 9 — ||W||_F (max, final) and tool0 position error (final, max), quintic",
        strs(&["controller", "||W||_F max", "||W||_F final", "tool0 error final [m]", "tool0 error max [m]"]),
    );
    for kind in TABLE_ORDER {
        let r = o.report("quintic", kind)?;
        t.rows.push(vec![Cell::text(dn(kind)), Cell::sci(r.weight_norm_max), Cell::sci(r.weight_norm_final), Cell::sci(r.ee_final_error_m), Cell::sci(r.ee_max_error_m)]);
    }
    Ok(t)
}

/// Fig. 3: RBF-STSMC RMSE per joint for each disturbance amplitude.
pub fn table_fig3(o: &Outcome) -> Result<Table> {
    let mut t =
        Table::new("fig3_disturbance_rmse", "Fig. 3 — RBF-STSMC RMSE (rad) per joint against the disturbance amplitude A, quintic", header_joints(&["A [N m]", "run"], &["max", "below 0.005 rad"]));
    for p in &o.plan.disturbance {
        let r = &o.get(&p.run_id)?.report;
        let mut row = vec![Cell::fix(p.value, 1), Cell::text(p.run_id.clone())];
        row.extend(r.joints.rmse.iter().map(|&v| Cell::sci(v)));
        let mx = r.joints.rmse.iter().cloned().fold(0.0, f64::max);
        row.push(Cell::sci(mx));
        row.push(Cell::text(if mx < paper::DISTURBANCE_RMSE_BOUND { "yes" } else { "no" }));
        t.rows.push(row);
    }
    Ok(t)
}

/// Fig. 4: RBF-STSMC mean RMSE against W_max.
pub fn table_fig4(o: &Outcome) -> Result<Table> {
    let mut t = Table::new(
        "fig4_wmax_rmse",
        "Fig. 4 — RBF-STSMC mean RMSE over the joints against W_max, quintic",
        strs(&["W_max", "run", "mean RMSE [rad]", "paper mean RMSE [rad]", "max ||W||_F", "projection active", "report identical to W_max = 200"]),
    );
    let base = &o.get(&run_id("quintic", ControllerKind::RbfStsmc))?.report;
    for p in &o.plan.wmax {
        let r = &o.get(&p.run_id)?.report;
        t.rows.push(vec![
            Cell::fix(p.value, 0),
            Cell::text(p.run_id.clone()),
            Cell::sci(mean(&r.joints.rmse)),
            Cell::fix(paper::WMAX_MEAN_RMSE, 5),
            Cell::sci(r.weight_norm_max),
            Cell::text(if r.weight_norm_max >= p.value * (1.0 - 1e-9) { "yes" } else { "no (max ||W||_F < W_max)" }),
            Cell::text(if same_numbers(r, base) { "yes" } else { "no" }),
        ]);
    }
    Ok(t)
}

/// True when two reports carry the same numbers (the controller name aside).
fn same_numbers(a: &TrackingReport, b: &TrackingReport) -> bool {
    a.joints == b.joints && a.weight_norm_max == b.weight_norm_max && a.weight_norm_final == b.weight_norm_final && a.ee_final_error_m == b.ee_final_error_m && a.ee_max_error_m == b.ee_max_error_m
}

/// Every metric of every run, long format (`run,metric,joint,value`).
pub fn all_metrics_csv(o: &Outcome) -> String {
    let mut s = String::from("run,controller,metric,joint,value\n");
    for (spec, r) in o.plan.runs.iter().zip(&o.results) {
        let r = &r.report;
        let j = &r.joints;
        let per: [(&str, &[f64; NJ]); 9] = [
            ("rmse", &j.rmse),
            ("max_abs_error", &j.max_abs_error),
            ("final_abs_error", &j.final_abs_error),
            ("ss_abs_error", &j.ss_abs_error),
            ("itae", &j.itae),
            ("itae_paper_scale", &j.itae_paper_scale),
            ("peak_torque", &j.peak_torque),
            ("chattering", &j.chattering),
            ("max_abs_s", &j.max_abs_s),
        ];
        for (m, v) in per {
            for (k, x) in v.iter().enumerate() {
                let _ = writeln!(s, "{},{},{m},{},{x}", spec.id, r.controller, k + 1);
            }
        }
        for (m, x) in [("weight_norm_max", r.weight_norm_max), ("weight_norm_final", r.weight_norm_final), ("ee_final_error_m", r.ee_final_error_m), ("ee_max_error_m", r.ee_max_error_m)] {
            let _ = writeln!(s, "{},{},{m},,{x}", spec.id, r.controller);
        }
    }
    s
}

// ---------------------------------------------------------------------------------------
// Claims of SPEC §4.

/// One claim of SPEC §4, evaluated.
#[derive(Clone, Debug)]
pub struct Claim {
    /// 1..5, with a letter for the parts.
    pub id: String,
    /// The claim as SPEC §4 states it.
    pub statement: String,
    /// The criterion we check.
    pub criterion: String,
    /// What we measured.
    pub measured: String,
    /// Whether it holds.
    pub holds: bool,
}

/// Evaluates the five claims of SPEC §4 (the same criteria as `tools/tests/claims.rs`).
pub fn claims(o: &Outcome) -> Result<Vec<Claim>> {
    let q = |k| o.report("quintic", k);
    let (rs, smc, rbf) = (q(ControllerKind::RbfStsmc)?, q(ControllerKind::Smc)?, q(ControllerKind::Rbf)?);
    let mut v = Vec::new();
    // 1
    let (a, b, c) = (sum(&rs.joints.itae), sum(&smc.joints.itae), sum(&rbf.joints.itae));
    let red = 100.0 * (1.0 - a / b);
    v.push(Claim {
        id: "1a".into(),
        statement: "ITAE sum: RBF-STSMC below SMC by at least 86 % (the paper's 86.1 %)".into(),
        criterion: "1 - ITAE_sum(RBF-STSMC) / ITAE_sum(SMC) >= 86 %".into(),
        measured: format!("{} vs {} rad s²: {} lower", sci(a), sci(b), pct(red)),
        holds: red >= 86.0,
    });
    v.push(Claim {
        id: "1b".into(),
        statement: "SMC far below RBF".into(),
        criterion: "ITAE_sum(RBF) / ITAE_sum(SMC) >= 10".into(),
        measured: format!("{} vs {} rad s²: {:.1}x", sci(c), sci(b), c / b),
        holds: c / b >= 10.0,
    });
    // 2
    let n = rs.joints.ss_abs_error.iter().filter(|&&e| e < 1e-3).count();
    let worst = rs.joints.ss_abs_error.iter().cloned().fold(0.0, f64::max);
    v.push(Claim {
        id: "2".into(),
        statement: "RBF-STSMC steady-state error below 1e-3 rad on at least 5 of 6 joints".into(),
        criterion: "#{j : ss|e_j| < 1e-3 rad} >= 5".into(),
        measured: format!("{n} of 6 joints; largest ss|e| {} rad", sci(worst)),
        holds: n >= 5,
    });
    // 3
    let ratios: Vec<f64> = (0..NJ).map(|j| smc.joints.chattering[j] / rs.joints.chattering[j]).collect();
    let (jmin, rmin) = ratios.iter().cloned().enumerate().fold((0, f64::INFINITY), |m, (j, r)| if r < m.1 { (j, r) } else { m });
    v.push(Claim {
        id: "3a".into(),
        statement: "RBF-STSMC torque chattering at least 20x below SMC's".into(),
        criterion: "per joint: chattering(SMC) / chattering(RBF-STSMC) >= 20 on every joint".into(),
        measured: format!("smallest ratio {:.1}x (J{}); ratios {}", rmin, jmin + 1, ratios.iter().map(|r| format!("{r:.0}")).collect::<Vec<_>>().join(", ")),
        holds: ratios.iter().all(|&r| r >= 20.0),
    });
    let lim = o.config(&run_id("quintic", ControllerKind::RbfStsmc))?.gains.torque_limits_nm;
    let within = (0..NJ).all(|j| rs.joints.peak_torque[j] < lim[j]);
    let worst_j = (0..NJ).max_by(|&x, &y| (rs.joints.peak_torque[x] / lim[x]).total_cmp(&(rs.joints.peak_torque[y] / lim[y]))).unwrap_or(0);
    v.push(Claim {
        id: "3b".into(),
        statement: "peak torques within the limits".into(),
        criterion: "RBF-STSMC peak |tau_j| < limit_j (never saturated), limits [330, 330, 150, 56, 56, 56] N m".into(),
        measured: format!(
            "peaks [{}] N m; closest to its limit J{} at {:.0} %",
            rs.joints.peak_torque.iter().map(|t| format!("{t:.2}")).collect::<Vec<_>>().join(", "),
            worst_j + 1,
            100.0 * rs.joints.peak_torque[worst_j] / lim[worst_j]
        ),
        holds: within,
    });
    // 4
    let w_max = o.config(&run_id("quintic", ControllerKind::RbfStsmc))?.gains.w_max;
    let tr = o.trace("quintic", ControllerKind::RbfStsmc)?;
    let wmax_trace = tr.weight_norm.iter().cloned().fold(0.0, f64::max);
    let all_steps = tr.weight_norm.iter().all(|&w| w <= w_max);
    let mut w_all = true;
    let mut w_worst = 0.0f64;
    for spec in &o.plan.runs {
        let r = &o.get(&spec.id)?.report;
        w_all &= r.weight_norm_max <= spec.cfg.gains.w_max;
        w_worst = w_worst.max(r.weight_norm_max / spec.cfg.gains.w_max);
    }
    v.push(Claim {
        id: "4a".into(),
        statement: "||W||_F <= W_max at every step".into(),
        criterion: "RBF-STSMC quintic trace: max_k ||W_k||_F <= W_max; every run: weight_norm_max <= its W_max".into(),
        measured: format!("max ||W||_F {} (W_max {w_max}) over {} steps; largest ratio over all runs {}", sci(wmax_trace), tr.weight_norm.len(), sci(w_worst)),
        holds: all_steps && w_all,
    });
    let sr = &o.report("sine", ControllerKind::RbfStsmc)?.joints.rmse;
    let smax = sr.iter().cloned().fold(0.0, f64::max);
    v.push(Claim {
        id: "4b".into(),
        statement: "sinusoid RMSE below 0.003 rad on every joint for RBF-STSMC".into(),
        criterion: "max_j RMSE_j < 0.003 rad".into(),
        measured: format!("largest {} rad", sci(smax)),
        holds: smax < paper::SINE_RMSE_BOUND,
    });
    // 5
    let (mut dmax, mut d_at) = (0.0f64, (0.0, 0usize));
    for p in &o.plan.disturbance {
        let r = &o.get(&p.run_id)?.report.joints.rmse;
        for j in 0..NJ {
            if r[j] > dmax {
                (dmax, d_at) = (r[j], (p.value, j));
            }
        }
    }
    v.push(Claim {
        id: "5a".into(),
        statement: "disturbance sweep (0.1, 0.5, 2.0 N m): RMSE below 0.005 rad".into(),
        criterion: "RBF-STSMC, every amplitude, every joint: RMSE < 0.005 rad".into(),
        measured: format!("largest {} rad (A = {} N m, J{})", sci(dmax), d_at.0, d_at.1 + 1),
        holds: dmax < paper::DISTURBANCE_RMSE_BOUND,
    });
    let means: Vec<f64> = o.plan.wmax.iter().map(|p| o.get(&p.run_id).map(|r| mean(&r.report.joints.rmse))).collect::<Result<_>>()?;
    let base = mean(&rs.joints.rmse);
    let spread = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - means.iter().cloned().fold(f64::INFINITY, f64::min);
    v.push(Claim {
        id: "5b".into(),
        statement: "W_max sweep (50..400) barely moves the RMSE".into(),
        criterion: "(max - min) of the mean RMSE over W_max = 50, 100, 200, 400 < 10 % of its value at W_max = 200".into(),
        measured: format!("mean RMSE {} rad at W_max 200; spread {} ({} of it)", sci(base), sci(spread), pct(100.0 * spread / base)),
        holds: spread < 0.1 * base,
    });
    Ok(v)
}

// ---------------------------------------------------------------------------------------
// Figures.

fn series_of<'a>(o: &'a Outcome, traj: &str, kinds: &[ControllerKind]) -> Result<Vec<Series<'a>>> {
    kinds.iter().map(|&k| Ok(Series::controller(k.name(), o.trace(traj, k)?))).collect()
}

/// Writes figs. 3-10 into `dir`; returns the stems written (each as .svg and .png).
pub fn write_figures(o: &Outcome, dir: &Path, jobs: usize, progress: &(dyn Fn(Progress) + Sync)) -> Result<Vec<String>> {
    use ControllerKind::*;
    std::fs::create_dir_all(dir)?;
    type Draw<'a> = Box<dyn Fn() -> Result<Vec<PathBuf>> + Sync + 'a>;
    let mut figs: Vec<(String, Draw)> = Vec::new();
    // Fig. 3.
    let colors = [plotters::style::RGBColor(31, 119, 180), plotters::style::RGBColor(214, 39, 40), plotters::style::RGBColor(255, 127, 14)];
    let groups: Vec<BarGroup> = o
        .plan
        .disturbance
        .iter()
        .enumerate()
        .map(|(i, p)| Ok(BarGroup { label: format!("A = {} N m", p.value), color: colors[i % colors.len()], values: o.get(&p.run_id)?.report.joints.rmse }))
        .collect::<Result<_>>()?;
    figs.push((
        "fig3_disturbance_rmse".into(),
        Box::new(move || {
            plots::joint_bars(
                dir,
                "fig3_disturbance_rmse",
                "Fig. 3: RBF-STSMC RMSE per joint against the disturbance amplitude (quintic)",
                "RMSE [rad]",
                &groups,
                Some((paper::DISTURBANCE_RMSE_BOUND, "0.005 rad (paper's bound)")),
            )
        }),
    ));
    // Fig. 4.
    let pts: Vec<(f64, f64)> = o.plan.wmax.iter().map(|p| Ok((p.value, mean(&o.get(&p.run_id)?.report.joints.rmse)))).collect::<Result<_>>()?;
    figs.push((
        "fig4_wmax_mean_rmse".into(),
        Box::new(move || {
            plots::xy_markers(
                dir,
                "fig4_wmax_mean_rmse",
                "Fig. 4: RBF-STSMC mean RMSE against W_max (quintic)",
                "W_max",
                "mean RMSE over the joints [rad]",
                "RBF-STSMC (ours)",
                &pts,
                Some((paper::WMAX_MEAN_RMSE, "paper: 0.00054 rad")),
            )
        }),
    ));
    // A joint grid of `kinds` on `traj`.
    let grid = |stem: String, title: String, traj: &'static str, kinds: Vec<ControllerKind>, signal: Signal, window: Option<(f64, f64)>| -> Result<(String, Draw)> {
        let series = series_of(o, traj, &kinds)?;
        let st = stem.clone();
        Ok((stem, Box::new(move || plots::joint_grid(dir, &st, &title, &series, signal, window))))
    };
    // Fig. 5: one grid per controller (the paper's a, b, c; d is the ablation), and all on a log axis.
    for (letter, kind) in [('a', Rbf), ('b', Smc), ('c', RbfStsmc), ('d', Stsmc)] {
        figs.push(grid(
            format!("fig5{letter}_errors_{}", kind.name()),
            format!("Fig. 5{letter}: joint tracking errors e = q - q_d, {} (quintic)", dn(kind)),
            "quintic",
            vec![kind],
            Signal::Error,
            None,
        )?);
    }
    let all = vec![Rbf, Smc, RbfStsmc, Stsmc];
    figs.push(grid("fig5_abs_errors_log".into(), "Fig. 5: |e| per joint, all controllers (quintic; log axis, max envelope)".into(), "quintic", all.clone(), Signal::AbsErrorLog, None)?);
    // Fig. 6.
    figs.push(grid("fig6_sliding".into(), "Fig. 6: sliding variables s = de + Lambda e (quintic)".into(), "quintic", vec![Smc, RbfStsmc, Stsmc], Signal::Sliding, None)?);
    // Fig. 7.
    figs.push(grid("fig7_torques".into(), "Fig. 7: commanded joint torques (quintic)".into(), "quintic", vec![Smc, Rbf, RbfStsmc, Stsmc], Signal::Torque, None)?);
    figs.push(grid(
        "fig7_torques_zoom".into(),
        "Fig. 7 (zoom, t = 5.00-5.05 s): SMC's chattering against the super-twisting torques".into(),
        "quintic",
        vec![Smc, RbfStsmc, Stsmc],
        Signal::Torque,
        Some((5.0, 5.05)),
    )?);
    // Fig. 8.
    let w8 = series_of(o, "quintic", &[Rbf, RbfStsmc])?;
    figs.push(("fig8_weight_norm".into(), Box::new(move || plots::weight_norm(dir, "fig8_weight_norm", "Fig. 8: Frobenius norm of the RBF weights (quintic)", &w8, true))));
    // Fig. 9.
    let p9 = series_of(o, "quintic", &all)?;
    figs.push(("fig9_tool0_path".into(), Box::new(move || plots::tool0_path(dir, "fig9_tool0_path", "Fig. 9: tool0 path (quintic; start: green circle, end: red triangle)", &p9))));
    let e9 = series_of(o, "quintic", &all)?;
    figs.push(("fig9_ee_error".into(), Box::new(move || plots::ee_error(dir, "fig9_ee_error", "Fig. 9: end-effector position error (quintic)", &e9))));
    // Fig. 10.
    figs.push(grid("fig10_sine_errors".into(), "Fig. 10: tracking errors on the sinusoidal trajectory (SMC, RBF-STSMC, STSMC)".into(), "sine", vec![Smc, RbfStsmc, Stsmc], Signal::Error, None)?);
    figs.push(grid("fig10_sine_abs_errors_log".into(), "Fig. 10: |e| on the sinusoidal trajectory, all controllers (log axis, max envelope)".into(), "sine", all.clone(), Signal::AbsErrorLog, None)?);
    figs.push(grid("fig10_sine_errors_rbf".into(), "Fig. 10: tracking errors on the sinusoidal trajectory, RBF".into(), "sine", vec![Rbf], Signal::Error, None)?);
    debug_assert_eq!(figs.len() as u64, FIGURE_COUNT);
    // Each figure is drawn from its own data into its own files: any thread, any order, the
    // same bytes.
    on_threads(figs.len(), jobs, &|i| {
        let r = (figs[i].1)();
        progress(Progress::Figure(figs[i].0.clone()));
        r
    })?;
    Ok(figs.into_iter().map(|(stem, _)| stem).collect())
}

/// Calls `f(0..n)` on up to `jobs` threads (at least 1), each taking the next index; the
/// results in index order.
fn on_threads<R: Send>(n: usize, jobs: usize, f: &(dyn Fn(usize) -> Result<R> + Sync)) -> Result<Vec<R>> {
    let jobs = jobs.max(1).min(n.max(1));
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Result<R>>>> = (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= n {
                    break;
                }
                let r = f(i);
                *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
            });
        }
    });
    slots.into_iter().enumerate().map(|(i, m)| m.into_inner().unwrap_or_else(|p| p.into_inner()).unwrap_or_else(|| Err(anyhow!("job {i} did not finish")))).collect()
}

// ---------------------------------------------------------------------------------------
// Writing.

fn write_outputs(o: &Outcome, out: &Path, figures: &[String]) -> Result<()> {
    let runs = out.join("runs");
    for (spec, r) in o.plan.runs.iter().zip(&o.results) {
        let json = serde_json::to_string_pretty(&r.report)? + "\n";
        std::fs::write(runs.join(format!("{}.json", spec.id)), json).with_context(|| format!("writing runs/{}.json", spec.id))?;
    }
    let tables = all_tables(o)?;
    let tdir = out.join("tables");
    for t in &tables {
        t.write(&tdir)?;
    }
    std::fs::write(tdir.join("all_metrics.csv"), all_metrics_csv(o)).context("writing tables/all_metrics.csv")?;
    let report = report_markdown(o, &tables, figures)?;
    std::fs::write(out.join("REPORT.md"), report).context("writing REPORT.md")?;
    Ok(())
}

/// All tables, in the report's order.
pub fn all_tables(o: &Outcome) -> Result<Vec<Table>> {
    Ok(vec![table1(o)?, table2(o)?, table_fig3(o)?, table_fig4(o)?, table_fig5(o)?, table_fig6(o)?, table_fig7(o)?, table_fig8_fig9(o)?])
}

fn vec_str(v: &[f64]) -> String {
    format!("[{}]", v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", "))
}

/// Max over the desired quintic path of |G0_j(q_d(t))| (nominal model), N m, per joint.
fn nominal_gravity_peak(traj: &DesiredTrajectory) -> [f64; NJ] {
    let model = Model::<f64>::ur10();
    let mut ws = Workspace::new();
    let mut peak = [0.0f64; NJ];
    let n = (traj.duration() / 0.01).round() as usize;
    for k in 0..=n {
        let g = rbfst_controller::dynamics::gravity(&model, &mut ws, &traj.sample(k as f64 * 0.01).q);
        for j in 0..NJ {
            peak[j] = peak[j].max(g[j].abs());
        }
    }
    peak
}

/// Largest rate of change of the disturbance's effect on the sliding dynamics along the
/// quintic path, per joint: max_t 2 pi f A |(M0(q_d(t))^-1 1)_j|, rad/s^3. The disturbance
/// A sin(2 pi f t) on every joint enters s' as M0^-1 tau_d; the super-twisting integral
/// (v' = -beta sign s) can follow it only while this rate stays below beta (eq. 15).
pub fn disturbance_rate(traj: &DesiredTrajectory, amplitude_nm: f64, frequency_hz: f64) -> [f64; NJ] {
    let model = Model::<f64>::ur10();
    let mut ws = Workspace::new();
    let mut peak = [0.0f64; NJ];
    let ones = rbfst_controller::JointVec::<f64>::repeat(1.0);
    let n = (traj.duration() / 0.01).round() as usize;
    for k in 0..=n {
        let m = rbfst_controller::dynamics::crba(&model, &mut ws, &traj.sample(k as f64 * 0.01).q);
        if let Some(ch) = m.cholesky() {
            let x = ch.solve(&ones);
            for j in 0..NJ {
                peak[j] = peak[j].max(std::f64::consts::TAU * frequency_hz * amplitude_nm * x[j].abs());
            }
        }
    }
    peak
}

/// The first time after which ||W||_F stays within 2 % of its final value, s.
fn settle_time(t: &[f64], w: &[f64]) -> f64 {
    let Some(&last) = w.last() else { return 0.0 };
    let tol = 0.02 * last.abs().max(1e-12);
    let k = w.iter().rposition(|&x| (x - last).abs() > tol).map(|k| k + 1).unwrap_or(0);
    t.get(k).copied().unwrap_or(0.0)
}

/// REPORT.md: our numbers beside the paper's, the claims, the differences explained.
pub fn report_markdown(o: &Outcome, tables: &[Table], figures: &[String]) -> Result<String> {
    use ControllerKind::*;
    let q = |k| o.report("quintic", k);
    let s = |k| o.report("sine", k);
    let (rs, smc, rbf, st) = (q(RbfStsmc)?, q(Smc)?, q(Rbf)?, q(Stsmc)?);
    let base_id = run_id("quintic", RbfStsmc);
    let cfg = o.config(&base_id)?;
    let g = &cfg.gains;
    let p = &cfg.plant;
    let mut m = String::new();
    let w = &mut m;

    let _ = writeln!(w, "# Reproduction of Jing et al. (2026): RBF-STSMC for the UR10\n");
    let _ = writeln!(
        w,
        "Generated by `rbfst reproduce` (rbfst-tools {}) from {} simulations. Every number labelled *ours* is measured \
         in those runs (their JSON reports are in `runs/`, the tables in `tables/` as Markdown and CSV, the figures in \
         `figures/` as SVG and PNG). Numbers labelled *paper* are quoted from C. Jing, X. Ma, K. Zhang, C. Chen, Y. Wang, \
         \"Trajectory-tracking control of the UR10 manipulator based on radial basis function neural network and \
         super-twisting sliding mode\" (2026), at the table or section given.\n",
        env!("CARGO_PKG_VERSION"),
        o.plan.runs.len()
    );

    // Scenario.
    let _ = writeln!(w, "## Scenario (the default one, SPEC §1-§3)\n");
    let _ = writeln!(w, "- Nominal model M0, C0, G0: the ROS-Industrial UR10 (CB3) URDF, gravity 9.81 m/s² along -z, armature {} kg m² on every joint (SPEC §1).", vec_str(&p.armature_kgm2));
    let _ = writeln!(
        w,
        "- True plant: mass x{}, centre-of-mass shift {} m (link frame), rotational inertia x{}; the paper's friction `c1 + c2 qd + c3/(1+exp(-c4 (qd + c5)))` with its coefficients; disturbance {} sin(2π·{} t) N m on every joint; torque limits {} N m; {} with {} step(s) per control period (docs/integration.md).",
        vec_str(&p.perturbation.mass_scale),
        vec_str(&p.perturbation.com_shift_m.iter().map(|c| c[0]).collect::<Vec<_>>()).replace('[', "x: ["),
        vec_str(&p.perturbation.inertia_scale),
        p.disturbance_amplitude_nm,
        p.disturbance_frequency_hz,
        vec_str(&p.torque_limits_nm),
        p.integrator.name().to_uppercase(),
        p.substeps
    );
    let _ = writeln!(
        w,
        "- Controller: Lambda {}, alpha {}, beta {}, SMC gain K {}, Gamma {} I, W_max {}, clamp on v ±{}, N = {} Gaussian nodes (k-means seed {}, width = mean pairwise centre distance), dt = {} ms, delay {} samples (the paper's timing).",
        vec_str(&g.lambda),
        vec_str(&g.alpha),
        vec_str(&g.beta),
        vec_str(&g.smc_gain),
        g.gamma,
        g.w_max,
        g.v_clamp,
        RBF_NODES,
        KMEANS_SEED,
        cfg.period_ns as f64 / 1e6,
        cfg.delay_samples
    );
    let _ = writeln!(w, "- Trajectories: the quintic q0 = [0, -π/2, 0, -π/2, 0, 0] → qf = [0.316, 0.672, 0.506, 0.672, 0, 1.255] rad in 10 s; the sinusoid q0 + A(1 - cos 2πft), 10 s (SPEC §3). Steady state = mean |e| over the last 0.5 s.\n");

    // Claims.
    let cl = claims(o)?;
    let _ = writeln!(w, "## SPEC §4 claims\n");
    let _ = writeln!(w, "| # | claim | criterion | ours | holds |");
    let _ = writeln!(w, "| --- | --- | --- | --- | --- |");
    for c in &cl {
        let _ = writeln!(w, "| {} | {} | {} | {} | {} |", c.id, md(&c.statement), md(&c.criterion), md(&c.measured), if c.holds { "**yes**" } else { "**NO**" });
    }
    let n_hold = cl.iter().filter(|c| c.holds).count();
    let _ = writeln!(w, "\n{n_hold} of {} parts hold. `tools/tests/claims.rs` asserts the same criteria.\n", cl.len());

    // Table 1.
    let t1 = &tables[0];
    let _ = writeln!(w, "## Table 1: ITAE, quintic\n\n{}", t1.markdown());
    let (a, b, c) = (sum(&rs.joints.itae), sum(&smc.joints.itae), sum(&rbf.joints.itae));
    let red_j = |j: usize| 100.0 * (1.0 - rs.joints.itae[j] / smc.joints.itae[j]);
    let _ = writeln!(w, "| reduction of RBF-STSMC's ITAE | paper | ours |\n| --- | ---: | ---: |");
    let _ = writeln!(w, "| total, against SMC | {} | {} |", pct(paper::ITAE_REDUCTION_VS_SMC_PCT), pct(100.0 * (1.0 - a / b)));
    let _ = writeln!(w, "| joint 4, against SMC | {} | {} |", pct(paper::ITAE_REDUCTION_J4_J5_PCT[0]), pct(red_j(3)));
    let _ = writeln!(w, "| joint 5, against SMC | {} | {} |", pct(paper::ITAE_REDUCTION_J4_J5_PCT[1]), pct(red_j(4)));
    let _ = writeln!(w, "| total, against RBF | {} | {} |", pct(paper::ITAE_REDUCTION_VS_RBF_PCT), pct(100.0 * (1.0 - a / c)));
    let _ = writeln!(w, "| (ablation) STSMC total, against SMC | — | {} |\n", pct(100.0 * (1.0 - sum(&st.joints.itae) / b)));

    // Table 2.
    let _ = writeln!(w, "## Table 2: RMSE, sinusoid\n\n{}", tables[1].markdown());

    // §4.2 numbers.
    let _ = writeln!(w, "## The numbers of §4.2 (Figs. 5-9), quintic\n");
    let _ = writeln!(w, "| figure | quantity | controller | joint | paper | ours |\n| --- | --- | --- | --- | ---: | ---: |");
    let row = |w: &mut String, fig: &str, qty: &str, ctrl: &str, j: &str, pv: f64, ov: f64| {
        let _ = writeln!(w, "| {fig} | {} | {ctrl} | {j} | {pv} | {} |", md(qty), sci(ov));
    };
    for (i, j) in [3usize, 4, 5].iter().enumerate() {
        row(w, "5a", "ss |e| [rad]", "RBF", J[*j], paper::SS_RBF_J456[i], rbf.joints.ss_abs_error[*j]);
    }
    for (i, j) in [3usize, 4, 5].iter().enumerate() {
        row(w, "5a", "max |e| [rad]", "RBF", J[*j], paper::MAX_RBF_J456[i], rbf.joints.max_abs_error[*j]);
    }
    for (i, j) in [3usize, 4].iter().enumerate() {
        row(w, "5b", "ss |e| [rad]", "SMC", J[*j], paper::SS_SMC_J45[i], smc.joints.ss_abs_error[*j]);
    }
    for (i, j) in [3usize, 4].iter().enumerate() {
        row(w, "5c", "ss |e| [rad]", "RBF-STSMC", J[*j], paper::SS_RBFSTSMC_J45[i], rs.joints.ss_abs_error[*j]);
    }
    for (i, j) in [3usize, 4, 5].iter().enumerate() {
        row(w, "6", "max |s| [rad/s]", "RBF-STSMC", J[*j], paper::MAX_S_RBFSTSMC_J456[i], rs.joints.max_abs_s[*j]);
    }
    for (i, j) in [3usize, 4, 5].iter().enumerate() {
        row(w, "6", "max |s| [rad/s]", "SMC", J[*j], paper::MAX_S_SMC_J456[i], smc.joints.max_abs_s[*j]);
    }
    let _ = writeln!(w, "| 6 | reduction of peak \\|s\\|, RBF-STSMC vs SMC | | J5 | 88 % | {} |", pct(100.0 * (1.0 - rs.joints.max_abs_s[4] / smc.joints.max_abs_s[4])));
    for (name, pv) in paper::PEAK_TORQUE_J2 {
        let k = ControllerKind::from_name(name).ok_or_else(|| anyhow!("{name}"))?;
        let r = q(k)?;
        let _ = writeln!(w, "| 7 | peak \\|tau\\| [N m] | {} | J2 | {pv} | {:.2} |", dn(k), r.joints.peak_torque[1]);
    }
    for (name, pv) in paper::WEIGHT_NORM_FINAL {
        let k = ControllerKind::from_name(name).ok_or_else(|| anyhow!("{name}"))?;
        row(w, "8", "final ||W||_F", &dn(k), "—", pv, q(k)?.weight_norm_final);
    }
    for (name, pv) in paper::EE_SS_ERROR_M {
        let k = ControllerKind::from_name(name).ok_or_else(|| anyhow!("{name}"))?;
        row(w, "9", "final tool0 error [m]", &dn(k), "—", pv, q(k)?.ee_final_error_m);
    }
    row(w, "9", "max tool0 error [m]", "RBF", "—", paper::EE_MAX_RBF_M, rbf.ee_max_error_m);
    let _ = writeln!(w, "\nThe paper gives these joints only. Our full per-joint tables: `tables/fig5_errors.md`, `tables/fig6_max_s.md`, `tables/fig7_torques.md`, `tables/fig8_fig9_weights_ee.md`; they follow below.\n");
    for t in &tables[4..] {
        let _ = writeln!(w, "### {}\n\n{}", t.title, t.markdown());
    }

    // Sweeps.
    let _ = writeln!(w, "## Sweeps (Figs. 3 and 4), RBF-STSMC on the quintic\n\n### {}\n\n{}", tables[2].title, tables[2].markdown());
    let _ = writeln!(w, "The paper (§4.1, Fig. 3): \"RMSE < 0.005 rad for disturbances up to at least 2.0 N m\".\n");
    {
        let traj = DesiredTrajectory::from_name("quintic")?;
        let mut t = Table::new("", "", header_joints(&["A [N m]", "quantity"], &[]));
        let mut lines = Vec::new();
        for pt in &o.plan.disturbance {
            let rate = disturbance_rate(&traj, pt.value, p.disturbance_frequency_hz);
            let mut row = vec![Cell::fix(pt.value, 1), Cell::text("max 2πfA|(M0⁻¹1)_j| [rad/s³]")];
            row.extend(rate.iter().map(|&r| Cell::fix(r, 1)));
            t.rows.push(row);
            let over: Vec<String> = (0..NJ).filter(|&j| rate[j] > g.beta[j]).map(|j| J[j].to_string()).collect();
            let r = &o.get(&pt.run_id)?.report.joints.rmse;
            lines.push(format!(
                "A = {} N m: {} (largest RMSE {} rad, on {})",
                pt.value,
                if over.is_empty() { "below beta on every joint".to_string() } else { format!("above beta on {}", over.join(", ")) },
                sci(r.iter().cloned().fold(0.0, f64::max)),
                J[(0..NJ).max_by(|&x, &y| r[x].total_cmp(&r[y])).unwrap_or(0)]
            ));
        }
        let mut row = vec![Cell::text("—"), Cell::text("beta [rad/s³]")];
        row.extend(g.beta.iter().map(|&b| Cell::fix(b, 1)));
        t.rows.push(row);
        let _ = writeln!(
            w,
            "Why the RMSE does not grow in proportion to A: the disturbance A sin(2πft) enters the sliding dynamics as M0⁻¹τ_d, and the \
             super-twisting integral v' = -beta sign(s) can follow it only while its rate of change stays below beta (the paper's eq. 15, \
             beta > 1.1 L). The wrists have little inertia besides the armature, so their rate is the largest (nominal model, along the \
             quintic path):\n\n{}\n{}.\n",
            t.markdown(),
            lines.join("; ")
        );
    }
    let _ = writeln!(w, "### {}\n\n{}", tables[3].title, tables[3].markdown());
    let wn_max_sweep = o.plan.wmax.iter().map(|pt| o.get(&pt.run_id).map(|r| r.report.weight_norm_max)).collect::<Result<Vec<_>>>()?.into_iter().fold(0.0, f64::max);
    let min_wmax = paper::WMAX_SWEEP.iter().cloned().fold(f64::INFINITY, f64::min);
    let _ = writeln!(
        w,
        "The paper (§4.1, Fig. 4): the mean RMSE \"remains 0.00054 rad\" for every W_max. Ours does not move at all, for a plain \
         reason: ||W||_F never exceeds {} here, {:.0}x below the smallest W_max of the sweep ({min_wmax}), so the projection of \
         eq. (8) never acts and the four runs are the same computation. The sweep cannot show sensitivity to W_max on this model; \
         it only shows that W_max is not binding.\n",
        sci(wn_max_sweep),
        min_wmax / wn_max_sweep.max(1e-300)
    );

    // Differences.
    let gpk = nominal_gravity_peak(&DesiredTrajectory::from_name("quintic")?);
    let _ = writeln!(w, "## Why our numbers differ from the paper's\n");
    let paper_j2 = |name: &str| paper::PEAK_TORQUE_J2.iter().find(|x| x.0 == name).map(|x| x.1).unwrap_or(f64::NAN);
    let _ = writeln!(
        w,
        "1. **The nominal model.** The paper takes its nominal parameters from the identification of Petrone et al. (2025), \
         which we do not have; ours is the ROS-Industrial URDF of the UR10 (CB3) (SPEC §1). The torques show it first: along the \
         quintic path the nominal gravity torque of joint 2 reaches {:.1} N m (joint 3: {:.1} N m), and our peak |tau_2| is {:.2} N m \
         (RBF-STSMC), {:.2} N m (SMC), {:.2} N m (RBF), against the paper's {}, {} and {} N m ({:.1}x, {:.1}x, {:.1}x theirs). Every \
         absolute number (errors, s, weights) rests on a different plant, and the perturbations of §4.1 (mass x1.2 and a com shift \
         on links 2 and 3, inertia x1.05) are relative to it. Only the relations between controllers can be compared, which is what \
         SPEC §4 asks.",
        gpk[1],
        gpk[2],
        rs.joints.peak_torque[1],
        smc.joints.peak_torque[1],
        rbf.joints.peak_torque[1],
        paper_j2("rbf-stsmc"),
        paper_j2("smc"),
        paper_j2("rbf"),
        rs.joints.peak_torque[1] / paper_j2("rbf-stsmc"),
        smc.joints.peak_torque[1] / paper_j2("smc"),
        rbf.joints.peak_torque[1] / paper_j2("rbf")
    );
    let p5 = paper::TABLE1_ITAE[0].1[4];
    let ratio = |k: ControllerKind| -> Result<f64> {
        let (_, ps) = paper_row(&paper::TABLE1_ITAE, k).ok_or_else(|| anyhow!("{}", k.name()))?;
        Ok(ps / sum(&q(k)?.joints.itae_paper_scale))
    };
    let rel = |x: f64| if x >= 1.0 { format!("{x:.0}x smaller than the paper's") } else { format!("{:.1}x larger than the paper's", 1.0 / x) };
    let order_ours = sum(&rs.joints.itae) < sum(&smc.joints.itae) && sum(&smc.joints.itae) < sum(&rbf.joints.itae);
    let _ = writeln!(
        w,
        "2. **The ITAE scale.** The paper defines ITAE = ∫ t|e| dt, but its Table 1 is consistent only with the plain sum Σ t_k|e_k| at \
         dt = 1 ms (1000x the integral): its RBF-STSMC joint 5 ITAE of {p5} would, as an integral over 10 s (∫ t dt = 50 s²), mean an \
         average |e_5| of {:.2} rad, while as a sum it means {:.2e} rad, which matches the joint-5 steady-state error of {} rad it reports. \
         We report both (`itae`, rad s², and `itae_paper_scale`); Table 1 above compares like with like on the paper's scale. On that scale \
         our sums are {:.2} (RBF-STSMC, {}), {:.2} (SMC, {}), {:.1} (RBF, {}) against the paper's 93.0, 670.1, 33517.1. The ordering \
         RBF-STSMC < SMC < RBF is {}.",
        p5 / 50.0,
        p5 / 1000.0 / 50.0,
        paper::SS_RBFSTSMC_J45[1],
        sum(&rs.joints.itae_paper_scale),
        rel(ratio(RbfStsmc)?),
        sum(&smc.joints.itae_paper_scale),
        rel(ratio(Smc)?),
        sum(&rbf.joints.itae_paper_scale),
        rel(ratio(Rbf)?),
        if order_ours { "the paper's" } else { "NOT the paper's" }
    );
    let worst = |r: &TrackingReport| -> (usize, usize) {
        let mut idx: Vec<usize> = (0..NJ).collect();
        idx.sort_by(|&x, &y| r.joints.ss_abs_error[y].total_cmp(&r.joints.ss_abs_error[x]));
        (idx[0], idx[1])
    };
    let (w1, w2) = worst(rs);
    let (s1, s2) = worst(smc);
    let _ = writeln!(
        w,
        "3. **The armature.** The URDF has no rotor inertia; with it, wrist 3 has 5e-4 kg m² and the paper's friction makes the 1 kHz loop \
         diverge within 20 ms, so SPEC §1 adds {} kg m² to every joint, in the nominal model and the plant alike. The wrists then carry \
         mostly armature inertia, which the nominal model knows exactly: the model error is concentrated on joints 2 and 3 (the perturbed \
         links) and in the friction. The paper's worst joints are 4 and 5 (its Table 1, §4.2); by steady-state |e|, ours are {} and {} for \
         RBF-STSMC ({} and {} rad) and {} and {} for SMC ({} and {} rad).",
        p.armature_kgm2[0],
        J[w1],
        J[w2],
        sci(rs.joints.ss_abs_error[w1]),
        sci(rs.joints.ss_abs_error[w2]),
        J[s1],
        J[s2],
        sci(smc.joints.ss_abs_error[s1]),
        sci(smc.joints.ss_abs_error[s2])
    );
    let bound = rs.weight_norm_max * (RBF_NODES as f64).sqrt();
    let tr_rs = o.trace("quintic", RbfStsmc)?;
    let tr_rbf = o.trace("quintic", Rbf)?;
    let rel_rmse = (0..NJ).map(|j| (rs.joints.rmse[j] - st.joints.rmse[j]).abs() / st.joints.rmse[j]).fold(0.0, f64::max);
    let sa = sum(&st.joints.itae);
    let itae_diff = 100.0 * (a - sa) / sa;
    let (ssr, sst) = (s(RbfStsmc)?, s(Stsmc)?);
    let s_max = rs.joints.max_abs_s.iter().cloned().fold(0.0, f64::max);
    let negligible = itae_diff.abs() < 5.0 && rel_rmse < 0.1;
    let _ = writeln!(
        w,
        "4. **What the RBF network contributes: {}.** The STSMC ablation (super-twisting alone, same gains, no network; not in the \
         paper) gives an ITAE sum of {} rad s² against RBF-STSMC's {} (RBF-STSMC's is {:.1} % {}), per-joint RMSE within {:.1} % of \
         RBF-STSMC's, and on the sinusoid a mean RMSE of {} against RBF-STSMC's {} rad. RBF-STSMC's ||W||_F reaches at most {} \
         (final {}; the paper: 0.12 after a 3.7 s transient; ours is within 2 % of its final value from t = {:.1} s on), so its \
         network output is at most ||W||_F·√N = {:.3} N m on any joint, {} the {} N m disturbance amplitude. With Gamma = {} and |s| \
         at most {} rad/s (the super-twisting term keeps it there), W' = Gamma Phi s^T cannot grow the weights much in 10 s. \
         The {} ITAE reduction against SMC of claim 1 is therefore the super-twisting term's: STSMC alone is {} lower than SMC. \
         Pure RBF (no robust term) learns more, ||W||_F reaching {} (the paper: 5.72; ours {}), and its ITAE sum stays {:.0}x SMC's.",
        if negligible { "on this model, nothing measurable" } else { "measurable on this model (see the numbers)" },
        sci(sa),
        sci(a),
        itae_diff.abs(),
        if itae_diff <= 0.0 { "lower" } else { "higher" },
        100.0 * rel_rmse,
        sci(mean(&sst.joints.rmse)),
        sci(mean(&ssr.joints.rmse)),
        sci(rs.weight_norm_max),
        sci(rs.weight_norm_final),
        settle_time(&tr_rs.t, &tr_rs.weight_norm),
        bound,
        if bound < p.disturbance_amplitude_nm { "below" } else { "not below" },
        p.disturbance_amplitude_nm,
        g.gamma,
        sci(s_max),
        pct(100.0 * (1.0 - a / b)),
        pct(100.0 * (1.0 - sa / b)),
        sci(rbf.weight_norm_final),
        {
            let ts = settle_time(&tr_rbf.t, &tr_rbf.weight_norm);
            let end = tr_rbf.t.last().copied().unwrap_or(0.0);
            if ts > 0.8 * end {
                format!("still changing at the end of the run: within 2 % of its final value only from t = {ts:.1} s")
            } else {
                format!("within 2 % of its final value from t = {ts:.1} s on")
            }
        },
        c / b
    );
    let rbf_sine = s(Rbf)?;
    let paper_rbf_sine = paper::TABLE2_RMSE.iter().find(|x| x.0 == "rbf").map(|x| mean(&x.1)).unwrap_or(f64::NAN);
    let _ = writeln!(
        w,
        "5. **The baselines.** Our pure RBF keeps the nominal feedforward of eq. (6), M0(qdd_d - Lambda ed) + C0 qd + G0; with the URDF \
         model it tracks with a largest RMSE of {} rad on the quintic (steady-state |e| J4-J6 {}, {}, {} rad against the paper's 0.7108, \
         0.8159, 0.4795) and a mean RMSE of {} rad on the sinusoid against the paper's {:.2} (whose joints 4 and 6, RMSE 9.6 and 13.0 rad, \
         turned more than a full revolution away). Our SMC, u = -K sign(s) with K = {} entering as M0 u (SPEC §2), has a J5 \
         steady-state error of {} rad against the paper's 0.0077, and chatters as SPEC §2 expects: its mean torque step on joint 2 is {} \
         N m against RBF-STSMC's {} N m, and the switching raises its peak |tau_2| to {:.1} N m ({:.1}x RBF-STSMC's), where the paper \
         reports 62.13 N m, about the same as its other two controllers. The paper does not quantify chattering.",
        sci(rbf.joints.rmse.iter().cloned().fold(0.0, f64::max)),
        sci(rbf.joints.ss_abs_error[3]),
        sci(rbf.joints.ss_abs_error[4]),
        sci(rbf.joints.ss_abs_error[5]),
        sci(mean(&rbf_sine.joints.rmse)),
        paper_rbf_sine,
        if g.smc_gain == g.alpha { "alpha".to_string() } else { vec_str(&g.smc_gain) },
        sci(smc.joints.ss_abs_error[4]),
        sci(smc.joints.chattering[1]),
        sci(rs.joints.chattering[1]),
        smc.joints.peak_torque[1],
        smc.joints.peak_torque[1] / rs.joints.peak_torque[1]
    );
    let _ = writeln!(
        w,
        "6. **Timing and integration.** The paper integrates the plant with explicit Euler at 1 ms; the joint-6 friction sigmoid (c4 = 459) \
         makes that unstable, so our plant uses {} with {} step(s) per ms, inside the stiffness bound and checked against RK4 with 4 substeps \
         (SPEC §1, docs/integration.md); the controller's own states use the paper's Euler \
         step. Zero delay between state and torque (the paper's timing).\n",
        p.integrator.name().to_uppercase(),
        p.substeps
    );

    // Figures.
    let _ = writeln!(w, "## Figures\n");
    if figures.is_empty() {
        let _ = writeln!(w, "(not drawn in this run: `--no-figures`)\n");
    }
    for f in figures {
        let _ = writeln!(w, "- `figures/{f}.svg` / `.png`\n\n  ![{f}](figures/{f}.png)\n");
    }

    // Runs.
    let _ = writeln!(w, "## Runs\n\n| run | controller | trajectory | A [N m] | W_max | JSON |\n| --- | --- | --- | ---: | ---: | --- |");
    for spec in &o.plan.runs {
        let traj = match spec.cfg.trajectory {
            DesiredTrajectory::Quintic(_) => "quintic",
            DesiredTrajectory::Sine(_) => "sine",
            DesiredTrajectory::Table(_) => "csv",
        };
        let _ = writeln!(w, "| {} | {} | {traj} | {} | {} | `runs/{}.json` |", spec.id, dn(spec.cfg.kind), spec.cfg.plant.disturbance_amplitude_nm, spec.cfg.gains.w_max, spec.id);
    }
    let _ = writeln!(w, "\nSweep points equal to the default scenario (A = 0.5 N m, W_max = 200) are the run `{base_id}` itself.");
    let _ = writeln!(w, "\n## Changelog\n\n{CHANGELOG}");
    Ok(m)
}

/// What changed in this report's numbers, newest first (REPORT.md's last section).
pub const CHANGELOG: &str = "- The RBF centres come from rbfst's own k-means (`rbfst_scenario::kmeans`: k-means++ from the same seed, Lloyd's \
iterations with Hamerly's bounds to a fixed point, every sum in one written order: the same bits on every machine) instead of \
linfa-clustering's, which took 95 % of `rbfst sim` (docs/performance.md). Both reach the same k-means objective on the \
quintic's 10 001 samples (0.78845 against 0.78848) but not the same local optimum, so the RBF-STSMC and RBF numbers moved in \
their fourth significant digit (e.g. RBF-STSMC's ITAE sum 1.266e-3 → 1.265e-3 rad s², peak |tau_2| 133.38 → 133.36 N m, \
chattering ratio on J2 478 → 482); SMC and STSMC, which have no RBF term, are unchanged to the bit. Every claim holds as before.";

/// Paths written by [`reproduce`] for figure `stem` in `out`.
pub fn figure_paths(out: &Path, stem: &str) -> [PathBuf; 2] {
    [out.join("figures").join(format!("{stem}.svg")), out.join("figures").join(format!("{stem}.png"))]
}
