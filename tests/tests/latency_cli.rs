//! `rbfst latency` end to end: it starts the real plant and controller, the two floor
//! processes and the bare timer, and writes the JSON and the plot that docs/latency.md promises.
//! No maximum time is asserted (the machine is shared): the test checks the report's shape, its
//! internal consistency and the counts, which hold on any machine.

use rbfst_tests::{bin, json, run, tmp};
use std::process::Command;

const PHASES: [&str; 4] = ["loop_us", "floor_us", "timer_us", "compute_us"];
const PCTS: [&str; 5] = ["p50", "p90", "p99", "p999", "max"];

fn pct(v: &serde_json::Value, phase: &str, p: &str) -> f64 {
    v[phase][p].as_f64().unwrap_or_else(|| panic!("{phase}.{p} missing or not a number: {}", v[phase]))
}

#[test]
fn latency_reports_loop_floor_timer_and_compute() {
    let out_json = tmp("latency.json");
    let plot = tmp("latency-plot");
    let o = run(Command::new(bin("rbfst")).args(["latency", "--rate", "1000", "--duration", "1", "--no-cyclictest", "--json"]).arg(&out_json).arg("--plot").arg(&plot));
    assert!(o.status.success(), "rbfst latency failed: {}", String::from_utf8_lossy(&o.stderr));
    let v = json(&out_json);

    for phase in PHASES {
        let vals: Vec<f64> = PCTS.iter().map(|p| pct(&v, phase, p)).collect();
        assert!(vals[0] > 0.0, "{phase}.p50 = {} µs: a latency is positive", vals[0]);
        assert!(vals.windows(2).all(|w| w[0] <= w[1]), "{phase} percentiles not monotone: {vals:?}");
    }
    // The loop's round trip contains the controller's compute, and the floor's the same IPC.
    assert!(pct(&v, "loop_us", "p50") > pct(&v, "compute_us", "p50"), "loop p50 must exceed compute p50: {v}");
    // The ratio printed is the ratio of the reported numbers.
    let r = v["ratios"]["loop_over_floor_plus_compute"]["p50"].as_f64().expect("ratio");
    let want = pct(&v, "loop_us", "p50") / (pct(&v, "floor_us", "p50") + pct(&v, "compute_us", "p50"));
    assert!((r - want).abs() <= 1e-3 * want, "ratio {r} vs {want}");
    // 1 s at 1 kHz: ticks 0..=1000, each either answered or a counted miss.
    for phase in ["loop", "floor", "timer"] {
        assert_eq!(v["ticks"][phase].as_u64(), Some(1001), "ticks: {}", v["ticks"]);
    }
    // Every tick but the last (its state has no tick after it) is answered or counted as a
    // miss; a late answer is both. How many are late is the machine's, not the code's: no
    // threshold on it.
    let misses = v["deadline_misses"].as_u64().expect("deadline_misses");
    let answered = v["ticks"]["loop_answered"].as_u64().expect("ticks.loop_answered");
    assert!((1..=1001).contains(&answered) && misses <= 1001, "answered {answered}, misses {misses} of 1001 ticks");
    assert!(answered + misses >= 1000, "answered {answered} + misses {misses}: some of the 1001 ticks are neither answered nor counted as missed");
    // The zero-miss target reports the count it judged.
    assert_eq!(v["targets"]["zero_misses"]["value"].as_u64(), Some(misses), "targets: {}", v["targets"]);
    assert_eq!(v["targets"]["zero_misses"]["pass"].as_bool(), Some(misses == 0), "targets: {}", v["targets"]);
    // It applies where neither the bare timer nor the plant's own wake-ups stalled over 1 ms.
    let zm = &v["targets"]["zero_misses"];
    let stall = zm["timer_max_us"].as_f64().unwrap().max(zm["plant_wake_max_us"].as_f64().unwrap());
    assert_eq!((zm["timer_max_us"].as_f64(), zm["plant_wake_max_us"].as_f64()), (v["timer_us"]["max"].as_f64(), v["plant_lateness_us"]["max"].as_f64()), "{zm}");
    assert_eq!(zm["applies"].as_bool(), Some(stall <= 1000.0), "{zm}");
    // Every listed miss has one cause.
    let c = &v["targets"]["misses_by_cause"];
    let causes: u64 = ["plant_tick_late", "controller_not_running", "controller_compute", "unattributed"].iter().map(|k| c[*k].as_u64().unwrap()).sum();
    assert_eq!((c["listed"].as_u64(), causes), (Some(misses.min(64)), misses.min(64)), "{c}");
    assert!(v["floor_misses"].as_u64().is_some());
    for key in ["rate_hz", "duration_s", "wait", "pinned", "period_ns", "kernel"] {
        assert!(!v["settings"][key].is_null(), "settings.{key} missing: {}", v["settings"]);
    }
    assert_eq!(v["settings"]["period_ns"].as_u64(), Some(1_000_000));
    assert_eq!(v["settings"]["wait"].as_str(), Some("event"));
    for ext in ["svg", "png"] {
        let p = plot.with_extension(ext);
        let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(bytes.len() > 1000, "{} is only {} bytes", p.display(), bytes.len());
        if ext == "svg" {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"), "{} is not an SVG", p.display());
        } else {
            assert_eq!(&bytes[1..4], b"PNG", "{} is not a PNG", p.display());
        }
    }
}

#[test]
fn latency_refuses_bad_settings() {
    for (args, needle) in [
        (&["--rate", "0"][..], "--rate 0"),
        (&["--rate", "NaN"][..], "--rate NaN"),
        (&["--duration=-1"][..], "--duration (scenario.duration_s) = -1"),
        (&["--duration", "-1"][..], "--duration (scenario.duration_s) = -1"),
        (&["--wait", "spin"][..], "wake-ahead:LEAD_US"),
        (&["--rate", "10000", "--wait", "wake-ahead:60"][..], "--wait (loop.wait) = \"wake-ahead:60\": LEAD_US must be between 1 and 50"),
    ] {
        let o = Command::new(bin("rbfst")).arg("latency").args(args).output().expect("spawn");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} accepted");
        assert!(err.contains(needle), "{args:?}: message does not name the value: {err}");
    }
}

#[test]
fn latency_in_wake_ahead_reports_the_busy_floor_without_notifies_and_the_cpu() {
    let out_json = tmp("latency-wake.json");
    let o = run(Command::new(bin("rbfst")).args(["latency", "--rate", "1000", "--duration", "1", "--wait", "wake-ahead", "--no-cyclictest", "--json"]).arg(&out_json));
    assert!(o.status.success(), "rbfst latency --wait wake-ahead failed: {}", String::from_utf8_lossy(&o.stderr));
    let v = json(&out_json);
    assert_eq!(v["settings"]["wait"].as_str(), Some("wake-ahead"));
    let ne = &v["floor_busy_no_events_us"];
    assert!(ne["p50"].as_f64().unwrap() > 0.0 && ne["p50"].as_f64() <= ne["p999"].as_f64(), "{ne}");
    for who in ["plant", "controller", "floor_plant", "timer"] {
        let c = v["cpu_percent"][who].as_f64().unwrap_or_else(|| panic!("cpu_percent.{who}: {}", v["cpu_percent"]));
        assert!(c > 0.0 && c < 200.0, "cpu_percent.{who} = {c}");
    }
    // The p50 target is judged against that floor plus the compute, 1.3 x.
    let t = &v["spin_targets"]["p50"];
    let want = 1.3 * (ne["p50"].as_f64().unwrap() + pct(&v, "compute_us", "p50"));
    assert!((t["limit_us"].as_f64().unwrap() - want).abs() < 1e-6 * want, "{t}");
    assert_eq!(t["pass"].as_bool(), Some(pct(&v, "loop_us", "p50") <= want));
    // The controller's schedule: what LEAD it chose and how often it woke on the timer.
    let w = &v["wake_ahead"];
    assert!(w["lead_us"].as_f64().unwrap() >= 5.0 && w["timed_wakes"].as_u64().unwrap() > 500, "{w}");
}
