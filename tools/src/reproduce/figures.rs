//! The figures of `rbfst reproduce` (Figs. 3-10), drawn on up to `jobs` threads.

use super::tables::{dn, mean};
use super::{on_threads, paper, Outcome, Progress, FIGURE_COUNT};
use crate::plots::{self, BarGroup, Series, Signal};
use anyhow::Result;
use rbfst_controller::ControllerKind;
use std::path::{Path, PathBuf};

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
