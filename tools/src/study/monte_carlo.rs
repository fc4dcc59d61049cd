//! `rbfst study monte-carlo`: the four controllers on the same N random plants ([`Draw`]),
//! per controller the distribution of each metric and per claim its pass rate; a shard runs a
//! slice of the draws and [`merge`] joins slices into the one run's JSON.

use super::stats::{Metric, Stats};
use super::Setup;
use crate::reproduce::{plant_claims, TABLE_ORDER};
use anyhow::{bail, Result};
use rayon::prelude::*;
use rbfst_controller::ControllerKind;
use rbfst_scenario::draw::Draw;
use rbfst_scenario::metrics::TrackingReport;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::ops::Range;

/// The most draws one study runs (a cluster's shards may each run this many).
pub const MAX_DRAWS: u64 = 10_000_000;

/// Slice `index` of `count` (0-based) of a study's draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which slice, 0..count.
    pub index: u64,
    /// How many slices.
    pub count: u64,
}

impl Shard {
    /// Parses `I/N` (`--shard`): 0 <= I < N, 1 <= N <= MAX_DRAWS.
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = || anyhow::anyhow!("--shard {text}: expected I/N with 0 <= I < N and 1 <= N <= {MAX_DRAWS} (slice I of N, 0-based; e.g. 0/4)");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || count > MAX_DRAWS || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The draws of this slice of `draws`: contiguous, `[I D / N, (I + 1) D / N)`.
    pub fn range(self, draws: u64) -> Range<u64> {
        let at = |i: u64| ((i as u128 * draws as u128) / self.count as u128) as u64;
        at(self.index)..at(self.index + 1)
    }
}

/// One draw's plant and the four controllers' results on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawResult {
    /// Its index K (`rbfst sim --plant-draw SEED:K` replays it).
    pub index: u64,
    /// The plant's parameters.
    pub draw: Draw,
    /// One report per controller, in the file's `controllers` order (each as `rbfst sim --json`).
    pub runs: Vec<TrackingReport>,
    /// Steps where the plant's integration failed, over the four runs (should be 0).
    pub plant_failures: u64,
    /// Whether each claim of SPEC §4 that one plant decides holds (`reproduce::plant_claims`).
    pub claims: BTreeMap<String, bool>,
}

/// A claim's pass rate over the draws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClaimRate {
    /// The claim (SPEC §4: 1a, 1b, 2, 3a, 3b, 4a).
    pub id: String,
    /// Draws where it holds.
    pub passed: u64,
    /// Draws.
    pub of: u64,
    /// passed / of.
    pub rate: f64,
}

/// One controller's distributions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// Its name.
    pub controller: String,
    /// Per metric (`itae_sum_rad_s2`, `rmse_max_rad`, `ss_error_max_rad`,
    /// `chattering_mean_nm`, `peak_torque_max_nm`), its percentiles over the draws.
    pub metrics: BTreeMap<String, Stats>,
}

/// What the draws of a file show.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Per controller.
    pub controllers: Vec<ControllerSummary>,
    /// Per claim.
    pub claims: Vec<ClaimRate>,
    /// Draws where the plant's integration failed in some run.
    pub draws_with_plant_failures: u64,
}

/// `rbfst study monte-carlo --json`'s file (of one run, a shard, or merged shards).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarlo {
    /// `monte-carlo`.
    pub study: String,
    /// The seed S.
    pub seed: u64,
    /// The study's number of draws N (all shards together).
    pub draws: u64,
    /// The slice this file holds (absent for the whole study).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// The arm.
    pub robot: String,
    /// The trajectory.
    pub trajectory: String,
    /// Run length, s.
    pub duration_s: f64,
    /// The controllers, in the order of each draw's `runs`.
    pub controllers: Vec<String>,
    /// The draws, by index.
    pub results: Vec<DrawResult>,
    /// Over `results`.
    pub summary: Summary,
}

/// The claims one plant decides, from its four reports (in [`TABLE_ORDER`]).
fn draw_claims(setup: &Setup, runs: &[TrackingReport]) -> BTreeMap<String, bool> {
    let at = |k: ControllerKind| &runs[TABLE_ORDER.iter().position(|&t| t == k).expect("every kind is in TABLE_ORDER")];
    let g = &setup.base.gains;
    plant_claims(at(ControllerKind::RbfStsmc), at(ControllerKind::Smc), at(ControllerKind::Rbf), &g.torque_limits_nm, g.w_max).into_iter().map(|c| (c.id, c.holds)).collect()
}

/// Runs draws `range` of `seed` (the four controllers on each draw: one job), on `jobs` threads.
pub fn run_draws(setup: &Setup, seed: u64, range: Range<u64>, jobs: usize) -> Result<Vec<DrawResult>> {
    let draws: Vec<(u64, Draw)> = range.map(|k| (k, Draw::sample(seed, k))).collect();
    let plants: Vec<_> = draws.iter().map(|(_, d)| d.plant_config(setup.plant())).collect();
    // One job a draw: its four runs go together in lanes (Setup::run_group).
    let kinds: Vec<(ControllerKind, rbfst_controller::Gains)> = TABLE_ORDER.iter().map(|&k| (k, setup.base.gains.clone())).collect();
    let runs: Vec<Vec<Result<crate::sim::SimResult>>> = super::pool(jobs)?.install(|| plants.par_iter().map(|p| setup.run_group(&kinds, p)).collect());
    let mut runs = runs.into_iter().flatten();
    let mut out = Vec::with_capacity(draws.len());
    for (index, draw) in draws {
        let mut reports = Vec::with_capacity(TABLE_ORDER.len());
        let mut failures = 0;
        for _ in TABLE_ORDER {
            let r = runs.next().expect("one result per job")?;
            failures += r.plant_failures;
            reports.push(r.report);
        }
        let claims = draw_claims(setup, &reports);
        out.push(DrawResult { index, draw, runs: reports, plant_failures: failures, claims });
    }
    Ok(out)
}

/// The distributions and pass rates of `results`.
pub fn summarise(controllers: &[String], results: &[DrawResult]) -> Summary {
    let per = controllers
        .iter()
        .enumerate()
        .map(|(c, name)| ControllerSummary {
            controller: name.clone(),
            metrics: Metric::ALL.iter().map(|m| (m.key().to_string(), Stats::of(&results.iter().map(|r| m.of(&r.runs[c])).collect::<Vec<_>>()))).collect(),
        })
        .collect();
    let mut rates: BTreeMap<String, u64> = BTreeMap::new();
    for r in results {
        for (id, &holds) in &r.claims {
            *rates.entry(id.clone()).or_default() += u64::from(holds);
        }
    }
    let of = results.len() as u64;
    let claims = rates.into_iter().map(|(id, passed)| ClaimRate { id, passed, of, rate: if of > 0 { passed as f64 / of as f64 } else { 0.0 } }).collect();
    Summary { controllers: per, claims, draws_with_plant_failures: results.iter().filter(|r| r.plant_failures > 0).count() as u64 }
}

/// The study: draws 0..`draws` of `seed` (or the slice `shard` of them).
pub fn run(setup: &Setup, seed: u64, draws: u64, shard: Option<Shard>, jobs: usize) -> Result<MonteCarlo> {
    let range = shard.map_or(0..draws, |s| s.range(draws));
    let results = run_draws(setup, seed, range, jobs)?;
    let controllers: Vec<String> = TABLE_ORDER.iter().map(|k| k.name().to_string()).collect();
    let summary = summarise(&controllers, &results);
    Ok(MonteCarlo { study: "monte-carlo".into(), seed, draws, shard, robot: setup.robot.clone(), trajectory: super::TRAJECTORY.into(), duration_s: setup.duration_s(), controllers, results, summary })
}

/// Joins shards (`(file name, its content)`, any order) into the JSON one run of the whole
/// study writes: the same study (seed, N, arm, trajectory, length, controllers) in every
/// file, each draw 0..N exactly once. Refusals name the file and the field.
pub fn merge(files: Vec<(String, MonteCarlo)>) -> Result<MonteCarlo> {
    let Some((first_name, first)) = files.first().cloned() else { bail!("study merge: no files given") };
    let mut results = Vec::new();
    for (name, f) in files {
        if f.study != "monte-carlo" {
            bail!("{name}: study '{}': only monte-carlo files merge", f.study);
        }
        let same = |what: &str, a: String, b: String| if a == b { Ok(()) } else { Err(anyhow::anyhow!("{name}: {what} {a}, but {first_name} has {b}: not shards of one study")) };
        same("seed", f.seed.to_string(), first.seed.to_string())?;
        same("draws", f.draws.to_string(), first.draws.to_string())?;
        same("robot", f.robot.clone(), first.robot.clone())?;
        same("trajectory", f.trajectory.clone(), first.trajectory.clone())?;
        same("duration_s", format!("{:?}", f.duration_s), format!("{:?}", first.duration_s))?;
        same("controllers", f.controllers.join(","), first.controllers.join(","))?;
        results.extend(f.results);
    }
    results.sort_by_key(|r| r.index);
    for (k, r) in results.iter().enumerate() {
        if r.index != k as u64 {
            bail!(
                "study merge: draw {} {}: every draw 0..{} must be in exactly one file",
                if r.index < k as u64 { r.index } else { k as u64 },
                if r.index < k as u64 { "is in two files" } else { "is missing" },
                first.draws
            );
        }
    }
    if results.len() as u64 != first.draws {
        bail!("study merge: draws {}..{} are missing (the files hold {} of {})", results.len(), first.draws, results.len(), first.draws);
    }
    let summary = summarise(&first.controllers, &results);
    Ok(MonteCarlo { shard: None, results, summary, ..first })
}
