//! Human-readable tables on stdout.

use rbfst_scenario::metrics::TrackingReport;

fn row(name: &str, v: &[f64; 6], fmt: fn(f64) -> String) {
    let cells: Vec<String> = v.iter().map(|&x| fmt(x)).collect();
    println!("  {name:<18} {}", cells.iter().map(|c| format!("{c:>11}")).collect::<Vec<_>>().join(""));
}

/// Prints the tracking metrics, joint by joint.
pub fn print_tracking(r: &TrackingReport) {
    let e = |x: f64| format!("{x:.3e}");
    let f = |x: f64| format!("{x:.3}");
    println!("controller {}", r.controller);
    println!("  {:<18} {}", "", (1..=6).map(|j| format!("{:>11}", format!("J{j}"))).collect::<String>());
    row("rmse [rad]", &r.joints.rmse, e);
    row("max |e| [rad]", &r.joints.max_abs_error, e);
    row("final |e| [rad]", &r.joints.final_abs_error, e);
    row("ss |e| [rad]", &r.joints.ss_abs_error, e);
    row("itae [rad s^2]", &r.joints.itae, e);
    row("itae (paper)", &r.joints.itae_paper_scale, f);
    row("peak |tau| [N m]", &r.joints.peak_torque, f);
    row("chattering [N m]", &r.joints.chattering, e);
    row("max |s| [rad/s]", &r.joints.max_abs_s, e);
    println!(
        "  ||W||_F max {:.4} final {:.4}; tool0 error final {:.3e} m, max {:.3e} m; ITAE sum {:.3e} (paper scale {:.1})",
        r.weight_norm_max,
        r.weight_norm_final,
        r.ee_final_error_m,
        r.ee_max_error_m,
        r.joints.itae.iter().sum::<f64>(),
        r.joints.itae_paper_scale.iter().sum::<f64>()
    );
}

/// One line of a summary's percentiles object (`{"p50", "p90", "p99", "p999", "max"}`), for the
/// loop statistics that `rbfst run` and `rbfst run --via-rtde` print.
pub fn percentiles_line(o: &serde_json::Value) -> String {
    let g = |k: &str| o[k].as_f64().unwrap_or(0.0);
    format!("p50 {:>8.2}  p90 {:>8.2}  p99 {:>8.2}  p99.9 {:>8.2}  max {:>8.2}", g("p50"), g("p90"), g("p99"), g("p999"), g("max"))
}
