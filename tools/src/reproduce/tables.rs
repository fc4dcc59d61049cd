//! The tables of `rbfst reproduce`: cells with Markdown and CSV text, one builder per table
//! of the paper (Tables 1-2, Figs. 3-9), and the long-format CSV of every metric.

use super::{paper, run_id, Outcome, TABLE_ORDER};
use crate::plots;
use anyhow::{Context, Result};
use rbfst_controller::{ControllerKind, NJ};
use rbfst_scenario::metrics::TrackingReport;
use std::fmt::Write as _;
use std::path::Path;

/// Every table of the report, by name.
#[derive(Clone, Debug)]
pub struct Tables {
    /// Table 1: ITAE per joint, quintic.
    pub itae: Table,
    /// Table 2: RMSE per joint, sinusoid.
    pub sine_rmse: Table,
    /// Fig. 3: RMSE against the disturbance amplitude.
    pub disturbance: Table,
    /// Fig. 4: mean RMSE against W_max.
    pub wmax: Table,
    /// Fig. 5: steady-state, max and final |e|.
    pub errors: Table,
    /// Fig. 6: max |s|.
    pub max_s: Table,
    /// Fig. 7: peak torque and chattering.
    pub torques: Table,
    /// Figs. 8 and 9: ||W||_F and tool0 errors.
    pub weights_ee: Table,
}

impl Tables {
    /// Builds every table from the runs.
    pub fn build(o: &Outcome) -> Result<Self> {
        Ok(Tables {
            itae: table1(o)?,
            sine_rmse: table2(o)?,
            disturbance: table_fig3(o)?,
            wmax: table_fig4(o)?,
            errors: table_fig5(o)?,
            max_s: table_fig6(o)?,
            torques: table_fig7(o)?,
            weights_ee: table_fig8_fig9(o)?,
        })
    }
    /// The tables in the report's order.
    pub fn in_order(&self) -> [&Table; 8] {
        [&self.itae, &self.sine_rmse, &self.disturbance, &self.wmax, &self.errors, &self.max_s, &self.torques, &self.weights_ee]
    }
    /// The per-joint tables of §4.2 (Figs. 5-9), in the report's order.
    pub fn per_joint(&self) -> [&Table; 4] {
        [&self.errors, &self.max_s, &self.torques, &self.weights_ee]
    }
}

/// One table cell: its Markdown text and its CSV text (full precision for numbers).
#[derive(Clone, Debug)]
pub struct Cell {
    /// Markdown.
    pub md: String,
    /// CSV.
    pub csv: String,
}

impl Cell {
    pub(super) fn text(s: impl Into<String>) -> Self {
        let s = s.into();
        Cell { md: s.clone(), csv: s }
    }
    pub(super) fn num(v: f64, md: String) -> Self {
        Cell { md, csv: format!("{v}") }
    }
    pub(super) fn sci(v: f64) -> Self {
        Cell::num(v, sci(v))
    }
    pub(super) fn fix(v: f64, d: usize) -> Self {
        Cell::num(v, format!("{v:.d$}"))
    }
}

pub(super) fn sci(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v:.3e}")
    }
}

/// Three significant digits, plain notation down to 1e-4 (the paper's Table 1 style).
pub(super) fn sig3(v: f64) -> String {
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
pub(super) fn md(s: &str) -> String {
    s.replace('|', "\\|")
}

pub(super) fn pct(v: f64) -> String {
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
    pub(super) fn new(name: &str, title: &str, header: Vec<String>) -> Self {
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
    pub(super) fn write(&self, dir: &Path) -> Result<()> {
        let md = format!("# {}\n\n{}", self.title, self.markdown());
        std::fs::write(dir.join(format!("{}.md", self.name)), md).with_context(|| format!("writing {}.md", self.name))?;
        std::fs::write(dir.join(format!("{}.csv", self.name)), self.csv()).with_context(|| format!("writing {}.csv", self.name))?;
        Ok(())
    }
}

pub(super) const J: [&str; 6] = ["J1", "J2", "J3", "J4", "J5", "J6"];

pub(super) fn header_joints(first: &[&str], last: &[&str]) -> Vec<String> {
    first.iter().chain(J.iter()).chain(last.iter()).map(|s| s.to_string()).collect()
}

pub(super) fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

pub(super) fn dn(kind: ControllerKind) -> String {
    plots::display_name(kind.name())
}

pub(super) fn paper_row<const K: usize>(tab: &[(&str, [f64; 6], f64); K], kind: ControllerKind) -> Option<([f64; 6], f64)> {
    tab.iter().find(|r| r.0 == kind.name()).map(|r| (r.1, r.2))
}

pub(super) fn sum(v: &[f64; NJ]) -> f64 {
    v.iter().sum()
}

pub(super) fn mean(v: &[f64; NJ]) -> f64 {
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
