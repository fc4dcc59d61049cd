//! `hil`: the closed hardware-in-the-loop run of tools/mcu/run-hil judged: the plant's summary
//! and the firmware's counters against the host f32 closed loop (the same core in f32 on the
//! host, `F32Loop`), as one JSON line.

use super::*;
use serde_json::{json, Value};

/// What `hil` reads and checks.
pub(super) struct HilArgs<'a> {
    pub(super) summary: &'a Path,
    pub(super) log: &'a Path,
    pub(super) trajectory: &'a str,
    pub(super) robot: &'a rbfst_urdf::RobotArgs,
    pub(super) lockstep: bool,
    pub(super) drill: Option<&'a str>,
    pub(super) profile: Option<&'a Path>,
    pub(super) period_ns: u64,
}

/// The host f32 closed loop of the scenario: `rbfst sim` with the firmware's core (f32, the
/// arm's nominal model cast, the host's k-means centres cast) at the run's period, with the
/// real-time loop's one sample of delay unless in lockstep; its tracking report.
pub(super) fn host_f32_report(robot: &rbfst_urdf::RobotArgs, trajectory: &str, period_ns: u64, lockstep: bool) -> Result<Value> {
    let robot = robot.load()?;
    let base = SimConfig::for_robot(ControllerKind::RbfStsmc, DesiredTrajectory::from_name(trajectory)?, &robot);
    let cfg = SimConfig { period_ns, delay_samples: if lockstep { 0 } else { 1 }, ..base };
    let dt = cfg.period_ns as f64 / 1e9;
    let (c64, w64) = rbf_centres(&cfg.trajectory, RBF_NODES, dt)?;
    let centres: [[f32; RBF_INPUTS]; RBF_NODES] = core::array::from_fn(|j| c64[j].map(|x| x as f32));
    let mut lp = F32Loop { inner: mcu_controller(&cfg.model.cast::<f32>(), &cfg.gains, &centres, w64 as f32)?, k: 0, window: 0..0, samples: Vec::new() };
    let res = simulate_with(&cfg, &mut lp, false);
    ensure!(res.plant_failures == 0, "host f32 loop: plant integration failed {} times", res.plant_failures);
    Ok(serde_json::to_value(&res.report)?)
}

/// The largest |a - b| over every number of the host's tracking report (a missing or
/// non-finite one counts as infinite).
fn max_abs_diff(host: &Value, run: &Value) -> f64 {
    match (host, run) {
        (Value::Object(h), Value::Object(r)) => h.iter().map(|(k, v)| r.get(k).map_or(f64::INFINITY, |w| max_abs_diff(v, w))).fold(0.0, f64::max),
        (Value::Array(h), Value::Array(r)) if h.len() == r.len() => h.iter().zip(r).map(|(a, b)| max_abs_diff(a, b)).fold(0.0, f64::max),
        (Value::Number(a), Value::Number(b)) => match (a.as_f64(), b.as_f64()) {
            (Some(a), Some(b)) if a.is_finite() && b.is_finite() => (a - b).abs(),
            _ => f64::INFINITY,
        },
        (Value::String(_), Value::String(_)) => 0.0,
        _ => f64::INFINITY,
    }
}

/// The firmware's `hil key=value ...` line.
fn firmware_counters(log: &str) -> Result<BTreeMap<String, u64>> {
    let line = log.lines().find(|l| l.starts_with("hil ")).context("the firmware printed no counters (no 'hil' line): it did not see the end of the run")?;
    line.split_whitespace()
        .skip(1)
        .map(|kv| {
            let (k, v) = kv.split_once('=').with_context(|| format!("bad counter '{kv}'"))?;
            Ok((k.to_string(), v.parse().with_context(|| format!("bad counter '{kv}'"))?))
        })
        .collect()
}

/// "profile: worst step N cycles" of `mcu_data profile`'s output.
fn worst_trm_cycles(profile: &Path) -> Result<f64> {
    let text = std::fs::read_to_string(profile).with_context(|| format!("reading {}", profile.display()))?;
    let l = text.lines().find_map(|l| l.strip_prefix("profile: worst step ")).context("the profile has no worst step")?;
    l.split_whitespace().next().and_then(|x| x.parse().ok()).context("bad worst-step line")
}

fn u(v: &Value, path: &[&str]) -> u64 {
    path.iter().try_fold(v, |v, k| v.get(k)).and_then(Value::as_u64).unwrap_or(0)
}

pub(super) fn hil(a: &HilArgs) -> Result<bool> {
    let robot_name = a.robot.load()?.name;
    let run: Value = serde_json::from_str(&std::fs::read_to_string(a.summary).with_context(|| format!("reading {}", a.summary.display()))?)?;
    let log = std::fs::read_to_string(a.log).with_context(|| format!("reading {}", a.log.display()))?;
    // No counters: the firmware never saw the end of the run (a link that could not keep up);
    // still one JSON line, failed.
    let (fw, fw_missing) = match firmware_counters(&log) {
        Ok(c) => (c, None),
        Err(e) => (BTreeMap::new(), Some(format!("{e:#}"))),
    };
    let f = |k: &str| fw.get(k).copied().unwrap_or(0);
    let host = host_f32_report(a.robot, a.trajectory, a.period_ns, a.lockstep)?;
    let diff = max_abs_diff(&host, &run);
    let (ticks, answered) = (u(&run, &["cycles"]), u(&run, &["answered"]));
    let link = run.get("link").cloned().unwrap_or(Value::Null);
    let crc_errors = f("crc_errors") + u(&link, &["crc_errors"]);
    let resyncs = f("resyncs") + u(&link, &["resyncs"]);
    // Frames that did not arrive whole: states the firmware never decoded, torques the plant
    // never decoded (each side's own count of what it sent).
    let fw_sent = f("answered") + f("missing") + f("bad_answered") + f("repeats");
    // (A frame refused by a CRC is counted there, not again here.)
    let lost = u(&link, &["frames_sent"]).saturating_sub(f("frames") + f("crc_errors")) + fw_sent.saturating_sub(u(&link, &["torques_received"]) + u(&link, &["crc_errors"]));
    let frames_bad = crc_errors + lost + f("overruns");
    let joints = &run["joints"];
    let itae_sum: f64 = joints["itae"].as_array().map_or(f64::NAN, |v| v.iter().filter_map(Value::as_f64).sum());
    let trm = a.profile.map(worst_trm_cycles).transpose()?;

    let mut failed: Vec<String> = fw_missing.into_iter().collect();
    let mut check = |ok: bool, what: String| {
        if !ok {
            failed.push(what);
        }
    };
    check(ticks > 0 && answered == ticks, format!("answered {answered} of {ticks} ticks"));
    // After a fault the arm must still track: steady-state error within twice the host's.
    let ss = |v: &Value| v["joints"]["ss_abs_error"].as_array().map_or(f64::INFINITY, |x| x.iter().filter_map(Value::as_f64).fold(0.0, f64::max));
    check(ss(&run) <= 2.0 * ss(&host) + 1e-4, format!("steady-state error {:.3e} rad > 2 x the host's {:.3e} + 1e-4", ss(&run), ss(&host)));
    match a.drill {
        None if a.lockstep => {
            check(diff == 0.0, format!("max |run - host f32| = {diff:e} (lockstep must equal the host f32 closed loop to the bit)"));
            check(frames_bad == 0, format!("{frames_bad} bad frames on a clean link"));
        }
        None => {}
        Some("flip") => {
            check(u(&link, &["flips_injected"]) >= 1, "no bit was flipped".into());
            check(f("crc_errors") >= 1 && f("bad_answered") >= 1, format!("the firmware did not refuse the flipped frame (crc_errors {}, safe answers {})", f("crc_errors"), f("bad_answered")));
        }
        Some("drop") => {
            check(u(&link, &["drops_injected"]) >= 1, "no frame was dropped".into());
            check(u(&link, &["resends"]) + f("missing") >= 1, "nobody noticed the dropped frame (no resend, no missing state)".into());
        }
        Some("silence") => {
            check(u(&link, &["silenced_ticks"]) >= 1, "the link was never silent".into());
            check(u(&link, &["resends"]) + f("missing") >= 1, "nobody noticed the silence (no resend, no missing state)".into());
        }
        Some(other) => anyhow::bail!("--drill {other:?}: accepted flip, drop, silence"),
    }
    let out = json!({
        "robot": robot_name, "trajectory": a.trajectory, "lockstep": a.lockstep, "drill": a.drill,
        "ticks": ticks, "answered": answered, "frames_bad": frames_bad, "crc_errors": crc_errors, "resyncs": resyncs,
        "rmse": joints["rmse"], "itae_sum": itae_sum, "max_abs_diff_vs_host_f32": diff,
        "cycles_per_step_trm": trm.map(|c| c.round() as u64), "est_us_at_168mhz_trm": trm.map(|c| (c / 168.0 * 10.0).round() / 10.0),
        "deadline_misses": run["deadline_misses"], "safe_stops": run["faults"]["safe_stops"],
        "host_f32": {"rmse": host["joints"]["rmse"], "ss_abs_error_max": ss(&host)},
        "firmware": fw, "link": link, "pass": failed.is_empty(), "failed": failed,
    });
    println!("{out}");
    for f in &failed {
        eprintln!("mcu_data hil: FAILED: {f}");
    }
    Ok(failed.is_empty())
}
