//! `rbfst study gains`: the robust gains (alpha, beta; K for SMC) scaled down, RBF-STSMC at
//! each Gamma and STSMC (the network off), on SPEC §1's plant and on M draws; per curve the
//! smallest scale at which the claims still hold (the paper's Remark 4, tested).

use super::stats::{quantile, Metric};
use super::Setup;
use crate::reproduce::{claim_1a, claim_2, claim_3a, claim_3b, claim_4a_reports};
use anyhow::Result;
use rayon::prelude::*;
use rbfst_controller::{ControllerKind, Gains};
use rbfst_plant::PlantConfig;
use rbfst_scenario::draw::Draw;
use rbfst_scenario::metrics::TrackingReport;
use serde::{Deserialize, Serialize};

/// The factors on the robust gains.
pub const SCALES: [f64; 6] = [1.0, 0.5, 0.25, 0.1, 0.05, 0.02];
/// The adaptation rates Gamma of RBF-STSMC's curves.
pub const GAMMAS: [f64; 3] = [0.5, 5.0, 50.0];

/// One curve: a controller (at one Gamma for RBF-STSMC) over the gain scales.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveSpec {
    /// The controller.
    pub kind: ControllerKind,
    /// Its Gamma (RBF-STSMC only).
    pub gamma: Option<f64>,
}

impl CurveSpec {
    /// The curves: RBF-STSMC at each Gamma, STSMC, and SMC (K scaled: the reference).
    pub fn all() -> Vec<CurveSpec> {
        let mut v: Vec<CurveSpec> = GAMMAS.iter().map(|&g| CurveSpec { kind: ControllerKind::RbfStsmc, gamma: Some(g) }).collect();
        v.push(CurveSpec { kind: ControllerKind::Stsmc, gamma: None });
        v.push(CurveSpec { kind: ControllerKind::Smc, gamma: None });
        v
    }
    /// `rbf-stsmc Gamma=5`, `stsmc`, `smc`.
    pub fn label(&self) -> String {
        match self.gamma {
            Some(g) => format!("{} Gamma={g}", self.kind.name()),
            None => self.kind.name().to_string(),
        }
    }
    /// The gains of this curve at `scale`: alpha, beta and K times `scale`, Gamma the curve's.
    pub fn gains(&self, base: &Gains, scale: f64) -> Gains {
        let mut g = base.clone();
        for j in 0..g.alpha.len() {
            g.alpha[j] *= scale;
            g.beta[j] *= scale;
            g.smc_gain[j] *= scale;
        }
        if let Some(gamma) = self.gamma {
            g.gamma = gamma;
        }
        g
    }
    /// The claims checked on a point of this curve: for RBF-STSMC and STSMC 1a and 3a against
    /// SMC at its full gain on the same plant, 2, 3b, and 4a with the network; for SMC 2 and 3b.
    pub fn claim_ids(&self) -> &'static [&'static str] {
        match self.kind {
            ControllerKind::RbfStsmc | ControllerKind::Rbf => &["1a", "2", "3a", "3b", "4a"],
            ControllerKind::Stsmc => &["1a", "2", "3a", "3b"],
            ControllerKind::Smc => &["2", "3b"],
        }
    }
}

/// One point on one plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantPoint {
    /// ITAE sum, rad s^2.
    pub itae_sum_rad_s2: f64,
    /// Largest steady-state |e|, rad.
    pub ss_error_max_rad: f64,
    /// Mean chattering, N m.
    pub chattering_mean_nm: f64,
    /// The claims checked that fail (empty: they all hold).
    pub failed: Vec<String>,
}

/// One gain scale of a curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// The factor on alpha, beta (K).
    pub scale: f64,
    /// On SPEC §1's plant.
    pub default_plant: PlantPoint,
    /// Medians over the draws: ITAE sum, rad s^2.
    pub draws_itae_sum_median: f64,
    /// Medians over the draws: largest steady-state |e|, rad.
    pub draws_ss_error_max_median: f64,
    /// Medians over the draws: mean chattering, N m.
    pub draws_chattering_mean_median: f64,
    /// Share of the draws on which every checked claim holds.
    pub draws_pass_rate: f64,
}

/// A curve's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// `rbf-stsmc Gamma=5`, `stsmc`, `smc`.
    pub label: String,
    /// The controller.
    pub controller: String,
    /// Its Gamma (RBF-STSMC).
    pub gamma: Option<f64>,
    /// The claims checked ([`CurveSpec::claim_ids`]).
    pub claims: Vec<String>,
    /// One per scale, in [`SCALES`] order.
    pub points: Vec<Point>,
    /// On SPEC §1's plant: the smallest scale s such that the claims hold at every scale >= s
    /// (`None`: they fail at full gain).
    pub smallest_scale_default_plant: Option<f64>,
    /// On the draws: the smallest scale s such that at every scale >= s the pass rate is at
    /// least the full gain's (lowering the gains to s costs no draw its claims; `None`: no
    /// draws, or the claims hold on none at full gain).
    pub smallest_scale_draws: Option<f64>,
}

/// `rbfst study gains --json`'s file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GainStudy {
    /// `gains`.
    pub study: String,
    /// The draws' seed.
    pub seed: u64,
    /// Draws M (besides SPEC §1's plant).
    pub draws: u64,
    /// The arm.
    pub robot: String,
    /// The trajectory.
    pub trajectory: String,
    /// Run length, s.
    pub duration_s: f64,
    /// The gain factors.
    pub scales: Vec<f64>,
    /// The curves.
    pub curves: Vec<Curve>,
}

fn failed_claims(spec: &CurveSpec, r: &TrackingReport, smc_full: &TrackingReport, g: &Gains) -> Vec<String> {
    let mut c = Vec::new();
    for id in spec.claim_ids() {
        let claim = match *id {
            "1a" => claim_1a(r, smc_full),
            "2" => claim_2(r),
            "3a" => claim_3a(r, smc_full),
            "3b" => claim_3b(r, &g.torque_limits_nm),
            _ => claim_4a_reports(&[(r, g.w_max)]),
        };
        if !claim.holds {
            c.push(claim.id);
        }
    }
    c
}

fn point_of(spec: &CurveSpec, r: &TrackingReport, smc_full: &TrackingReport, g: &Gains) -> PlantPoint {
    PlantPoint { itae_sum_rad_s2: Metric::ItaeSum.of(r), ss_error_max_rad: Metric::SteadyStateMax.of(r), chattering_mean_nm: Metric::ChatteringMean.of(r), failed: failed_claims(spec, r, smc_full, g) }
}

/// The smallest scale (scales descending) from which up to 1 every point is `ok`.
fn smallest(scales: &[f64], ok: impl Fn(usize) -> bool) -> Option<f64> {
    let mut best = None;
    for (i, &s) in scales.iter().enumerate() {
        if !ok(i) {
            break;
        }
        best = Some(s);
    }
    best
}

fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.collect();
    v.sort_by(f64::total_cmp);
    quantile(&v, 0.5)
}

/// Runs every curve at every scale on SPEC §1's plant and on draws 0..`draws` of `seed`.
pub fn run(setup: &Setup, seed: u64, draws: u64, jobs: usize) -> Result<GainStudy> {
    let mut plants: Vec<PlantConfig> = vec![Draw::nominal(setup.plant()).plant_config(setup.plant())];
    plants.extend((0..draws).map(|k| Draw::sample(seed, k).plant_config(setup.plant())));
    let specs = CurveSpec::all();
    let base = &setup.base.gains;
    // Each plant's runs by (curve, scale), four to a job (in lanes: Setup::run_group).
    let per_plant: Vec<(ControllerKind, Gains)> = specs.iter().flat_map(|c| SCALES.iter().map(move |&s| (c.kind, c.gains(base, s)))).collect();
    let jobs_list: Vec<(usize, &[(ControllerKind, Gains)])> = (0..plants.len()).flat_map(|p| per_plant.chunks(4).map(move |four| (p, four))).collect();
    let runs: Vec<Vec<Result<crate::sim::SimResult>>> = super::pool(jobs)?.install(|| jobs_list.par_iter().map(|&(p, four)| setup.run_group(four, &plants[p])).collect());
    let runs: Vec<TrackingReport> = runs.into_iter().flatten().map(|r| r.map(|r| r.report)).collect::<Result<_>>()?;
    let at = |p: usize, c: usize, s: usize| &runs[(p * specs.len() + c) * SCALES.len() + s];
    let smc = specs.iter().position(|c| c.kind == ControllerKind::Smc).expect("the SMC curve");
    let mut curves = Vec::new();
    for (c, spec) in specs.iter().enumerate() {
        let mut points = Vec::new();
        for (s, &scale) in SCALES.iter().enumerate() {
            let g = spec.gains(base, scale);
            let on = |p: usize| point_of(spec, at(p, c, s), at(p, smc, 0), &g);
            let draws_pts: Vec<PlantPoint> = (1..plants.len()).map(on).collect();
            let pass = draws_pts.iter().filter(|p| p.failed.is_empty()).count();
            points.push(Point {
                scale,
                default_plant: on(0),
                draws_itae_sum_median: median(draws_pts.iter().map(|p| p.itae_sum_rad_s2)),
                draws_ss_error_max_median: median(draws_pts.iter().map(|p| p.ss_error_max_rad)),
                draws_chattering_mean_median: median(draws_pts.iter().map(|p| p.chattering_mean_nm)),
                draws_pass_rate: if draws_pts.is_empty() { 0.0 } else { pass as f64 / draws_pts.len() as f64 },
            });
        }
        let full = points[0].draws_pass_rate;
        curves.push(Curve {
            label: spec.label(),
            controller: spec.kind.name().into(),
            gamma: spec.gamma,
            claims: spec.claim_ids().iter().map(|s| s.to_string()).collect(),
            smallest_scale_default_plant: smallest(&SCALES, |i| points[i].default_plant.failed.is_empty()),
            smallest_scale_draws: if draws == 0 || full == 0.0 { None } else { smallest(&SCALES, |i| points[i].draws_pass_rate >= full) },
            points,
        });
    }
    Ok(GainStudy { study: "gains".into(), seed, draws, robot: setup.robot.clone(), trajectory: super::TRAJECTORY.into(), duration_s: setup.duration_s(), scales: SCALES.to_vec(), curves })
}
