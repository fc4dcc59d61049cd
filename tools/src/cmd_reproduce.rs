//! `rbfst reproduce --out DIR`: every experiment of the paper (SPEC §6), with a progress bar
//! on stderr. See `rbfst_tools::reproduce` for what is run and written.

use anyhow::{bail, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rbfst_tools::reproduce::{self, Progress};
use rbfst_wire::eprintln_line as eprintln;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Arguments of `rbfst reproduce`.
#[derive(clap::Args)]
pub struct Args {
    /// Output directory (created): REPORT.md, tables/, figures/, runs/.
    #[arg(long)]
    pub out: PathBuf,
    /// Simulations run at once (1 or 2: the machine has 2 cores).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Skip the figures (tables, JSON and REPORT.md only).
    #[arg(long)]
    pub no_figures: bool,
}

pub fn run(a: Args) -> Result<()> {
    if !(1..=2).contains(&a.jobs) {
        bail!("--jobs {}: must be 1 or 2", a.jobs);
    }
    let bar: OnceLock<ProgressBar> = OnceLock::new();
    let progress = |p: Progress| match p {
        Progress::Total(n) => {
            let pb = ProgressBar::with_draw_target(Some(n), ProgressDrawTarget::stderr());
            pb.set_style(ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
            pb.set_message("simulating");
            let _ = bar.set(pb);
        }
        Progress::RunDone { id, wall } => {
            if let Some(pb) = bar.get() {
                pb.inc(1);
                pb.set_message(format!("{id} done ({:.1} s)", wall.as_secs_f64()));
            }
        }
        Progress::Figure(stem) => {
            if let Some(pb) = bar.get() {
                pb.inc(1);
                pb.set_message(format!("figure {stem}"));
            }
        }
        Progress::Written => {
            if let Some(pb) = bar.get() {
                pb.inc(1);
                pb.finish_with_message("written");
            }
        }
    };
    let (outcome, wall) = reproduce::reproduce(&a.out, a.jobs, !a.no_figures, &progress)?;
    let claims = reproduce::claims(&outcome)?;
    let sim_s: f64 = outcome.wall.iter().map(|d| d.as_secs_f64()).sum();
    eprintln!(
        "rbfst reproduce: {} simulations ({:.1} s of simulation on {} thread(s)), {:.1} s in all; wrote {}",
        outcome.plan.runs.len(),
        sim_s,
        a.jobs,
        wall.as_secs_f64(),
        a.out.join("REPORT.md").display()
    );
    for c in &claims {
        println!("claim {:<3} {:<4} {} — {}", c.id, if c.holds { "ok" } else { "FAIL" }, c.statement, c.measured);
    }
    if claims.iter().any(|c| !c.holds) {
        eprintln!("rbfst reproduce: some claims of SPEC §4 do not hold (see REPORT.md)");
    }
    Ok(())
}
