//! End-to-end tests of the two-process loop (SPEC §5): real `plant` and `controller`
//! processes over iceoryx2, started by `rbfst run` or directly.

use rbfst_tests::{bin, json, prefix, run, tmp, Logged, TRACKING_KEYS};
use std::process::Command;

fn sim(extra: &[&str], out: &std::path::Path) -> serde_json::Value {
    let o = run(Command::new(bin("rbfst")).arg("sim").args(extra).arg("--json").arg(out));
    assert!(o.status.success());
    json(out)
}

fn assert_same_tracking(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for k in TRACKING_KEYS {
        assert_eq!(a[k], b[k], "{what}: '{k}' differs:\n{}\nvs\n{}", a[k], b[k]);
    }
}

/// A lockstep run of the two processes equals `rbfst sim` (delay 0) to the last bit: the
/// transport adds no arithmetic.
#[test]
fn lockstep_run_reproduces_sim_bit_for_bit() {
    let (rs, ss) = (tmp("lockstep_run.json"), tmp("lockstep_sim.json"));
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--prefix", &prefix("lockstep"), "--summary"]).arg(&rs));
    assert!(o.status.success(), "rbfst run --lockstep failed");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("rmse [rad]") && stdout.contains("deadline misses"), "tracking table and loop statistics printed:\n{stdout}");
    let r = json(&rs);
    let s = sim(&[], &ss);
    assert_same_tracking(&r, &s, "lockstep run vs sim");
    assert_eq!(r["cycles"], 10001);
    assert_eq!(r["samples"], 10001);
    assert_eq!(r["deadline_misses"], 0);
    // Lockstep has no deadlines to wake ahead of: `rbfst run`'s default there is the event wait.
    assert_eq!(r["wait"], "event");
    // A lockstep run is no replay's input (it is the sim itself): refused, naming the field.
    let o = run(Command::new(bin("rbfst")).args(["sim", "--replay"]).arg(&rs));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("lockstep = true"), "{}", String::from_utf8_lossy(&o.stderr));
    for k in ["latency_us", "compute_us", "jitter_us"] {
        for p in ["p50", "p90", "p99", "p999", "max"] {
            assert!(r[k][p].is_number(), "{k}.{p} missing");
        }
    }
}

/// `--robot` reaches both processes: a lockstep run on the UR5e equals `rbfst sim --robot ur5e`
/// to the bit, and differs from the UR10's (another arm, other errors and torques).
#[test]
fn lockstep_run_on_another_arm_reproduces_its_sim() {
    let (rs, ss, s10) = (tmp("lockstep_ur5e_run.json"), tmp("lockstep_ur5e_sim.json"), tmp("lockstep_ur10_sim.json"));
    let o = run(Command::new(bin("rbfst")).args(["run", "--robot", "ur5e", "--lockstep", "--no-rt", "--prefix", &prefix("lockstep_ur5e"), "--summary"]).arg(&rs));
    assert!(o.status.success(), "rbfst run --robot ur5e --lockstep failed");
    let r = json(&rs);
    assert_same_tracking(&r, &sim(&["--robot", "ur5e"], &ss), "ur5e lockstep run vs sim");
    assert_ne!(r["joints"]["peak_torque"], sim(&[], &s10)["joints"]["peak_torque"], "the UR5e's torques are not the UR10's");
}

/// A real-time run equals `rbfst sim --delay-samples 1` to the last bit when it had no
/// deadline miss, and `rbfst sim --replay RUN.json` (the sim under the run's own timing: the
/// states its controller skipped, the answers its plant got too late) to the last bit when it
/// had some. This VM's neighbours sometimes take its CPUs for milliseconds, so misses happen;
/// the replay accounts for them, so one run decides.
///
/// What made a run differ was not its misses but what the loop does after a long stall: a
/// stall of more than `dt_max_s` (20 ms) is a gap for the controller, and a gap that ends off
/// the reference (|s| above `controller.rejoin_above_s`, 0.1 rad/s, which a long torque hold can reach)
/// starts a rejoin blend, which the replay refuses to model (`controller_process.rejoins`).
/// The run therefore sets `rejoin_above_s` out of reach: the core's own gap handling (no
/// integration across a gap, eq. 7/8 resume as they were) is then the only thing a stall
/// changes, and the sim has it too. `--miss-limit 1000` keeps a stall a held torque, not the
/// safe state (the faults tests cover rejoins and the safe state).
#[test]
fn realtime_run_reproduces_sim_with_one_sample_delay() {
    let ss = tmp("rt_sim.json");
    let s = sim(&["--delay-samples", "1"], &ss);
    let cfg = tmp("rt_no_rejoin.toml");
    std::fs::write(&cfg, "[controller]\nrejoin_above_s = 1e9\n").unwrap();
    let rs = tmp("rt_run.json");
    let o = run(Command::new(bin("rbfst")).args(["run", "--miss-limit", "1000", "--prefix", &prefix("realtime"), "--config"]).arg(&cfg).arg("--summary").arg(&rs));
    assert!(o.status.success(), "rbfst run failed: {}", String::from_utf8_lossy(&o.stderr));
    let r = json(&rs);
    assert_eq!(r["cycles"], 10001);
    // A real-time run with no wait chosen (flag or key) waits ahead of each state.
    assert_eq!((r["wait"].as_str(), r["controller_process"]["wait"].as_str()), (Some("wake-ahead"), Some("wake-ahead")));
    let misses = r["deadline_misses"].as_u64().unwrap();
    let unanswered: u64 = r["unanswered_ticks"].as_array().unwrap().iter().map(|x| x[1].as_u64().unwrap() - x[0].as_u64().unwrap() + 1).sum();
    // Each miss is the tick after an unanswered state (the last tick's state has no tick after it).
    assert!(misses == unanswered || misses + 1 == unanswered, "{misses} misses, {unanswered} unanswered ticks");
    if misses == 0 {
        assert_same_tracking(&r, &s, "real-time run (no misses) vs sim --delay-samples 1");
    } else {
        eprintln!("the real-time run had {misses} deadline misses on this machine (jitter max {} µs)", r["jitter_us"]["max"]);
    }
    if let Err(e) = rbfst_scenario::replay::RunSchedule::from_summary(&r) {
        panic!("a run with {misses} misses and no rejoin is replayable, but: {e}");
    }
    let rp = sim(&["--replay", rs.to_str().unwrap()], &tmp("rt_replay.json"));
    assert_same_tracking(&r, &rp, "real-time run vs sim --replay of it");
    // The delay changes the result a little, but not the quality.
    let z = sim(&[], &tmp("rt_sim0.json"));
    assert_ne!(s["joints"], z["joints"], "delay 1 differs from delay 0");
}

/// A lockstep run shorter than its trajectory equals `rbfst sim --duration` of the same length
/// to the last bit: both cluster the RBF centres over the part of the trajectory the run covers
/// (at least 10 s) and run the same ticks; a bad `--duration` is refused naming the flag and the range.
#[test]
fn a_shortened_lockstep_run_equals_the_shortened_sim() {
    let (rs, ss) = (tmp("short_run.json"), tmp("short_sim.json"));
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "3", "--prefix", &prefix("short"), "--summary"]).arg(&rs));
    assert!(o.status.success(), "rbfst run --lockstep --duration 3 failed");
    let (r, s) = (json(&rs), sim(&["--duration", "3"], &ss));
    assert_same_tracking(&r, &s, "3 s lockstep run vs sim --duration 3");
    assert_eq!(r["cycles"], 3001);
    // A 1 ms start-up check (scripts/bench-cli times it) still has its 120 centres.
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "0.001", "--prefix", &prefix("onems")]));
    assert!(o.status.success(), "rbfst run --duration 0.001: {}", String::from_utf8_lossy(&o.stderr));
    for bad in ["0", "-1", "nan", "1e300"] {
        let o = run(Command::new(bin("rbfst")).args(["sim", "--duration", bad]));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("--duration") && err.contains("(0, 86400]"), "{bad}: {err}");
    }
}

/// Two loops under different prefixes side by side do not see each other: both lockstep
/// runs, concurrently, still equal the sim bit for bit (one with a different controller).
#[test]
fn two_prefixes_side_by_side_do_not_interfere() {
    let (a, b) = (tmp("side_a.json"), tmp("side_b.json"));
    let mut ca = Command::new(bin("rbfst"));
    ca.args(["run", "--lockstep", "--no-rt", "--prefix", &prefix("side_a"), "--summary"]).arg(&a);
    let mut cb = Command::new(bin("rbfst"));
    cb.args(["run", "--lockstep", "--no-rt", "--controller", "smc", "--prefix", &prefix("side_b"), "--summary"]).arg(&b);
    let (mut ka, mut kb) = (ca.spawn().unwrap(), cb.spawn().unwrap());
    assert!(ka.wait().unwrap().success());
    assert!(kb.wait().unwrap().success());
    assert_same_tracking(&json(&a), &sim(&[], &tmp("side_sim_a.json")), "run A");
    assert_same_tracking(&json(&b), &sim(&["--controller", "smc"], &tmp("side_sim_b.json")), "run B");
}

/// Exit codes: a clean run exits 0; a controller that dies makes `rbfst run` fail with a
/// message and stop the plant; bad arguments are refused with a message naming them.
#[test]
fn exit_codes_are_clean() {
    let o = run(Command::new(bin("plant")).args(["--period-ns", "0"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--period-ns (loop.period_ns) = 0"));
    let o = run(Command::new(bin("controller")).args(["--controller", "pid"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--controller (scenario.controller) = \"pid\": expected one of rbf-stsmc, smc, rbf, stsmc"));
    let o = run(Command::new(bin("rbfst")).args(["sim", "--delay-samples", "3"]));
    assert_ne!(o.status.code(), Some(0));
    let o = run(Command::new(bin("rbfst")).args(["dynamics", "--q", "1,2,x,4,5,6"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--q: element 3 is 'x'"));

    // Controller killed mid-run: the plant misses, goes safe, finishes; run reports the death.
    let p = prefix("kill");
    let mut ctrl = Command::new(bin("controller")).args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet"]).spawn().unwrap();
    let summary = tmp("kill_plant.json");
    let plant = Logged::spawn(Command::new(bin("plant")).args(["--prefix", &p, "--no-rt", "--no-pin", "--duration", "6", "--miss-limit", "5", "--summary"]).arg(&summary));
    // Kill the controller once the loop runs (the plant's status line says so).
    plant.wait_line(std::time::Duration::from_secs(120), |l| l.starts_with("plant: tick")).expect("plant status line");
    ctrl.kill().unwrap();
    ctrl.wait().unwrap();
    let (status, err) = plant.finish();
    assert!(status.success(), "the plant completes its run after losing the controller:\n{err}");
    assert!(err.contains("SAFE STATE"), "plant says it went safe:\n{err}");
    let s = json(&summary);
    assert!(s["faults"]["safe_stops"].as_u64().unwrap() >= 1);
    assert!(s["deadline_misses"].as_u64().unwrap() >= 5);
    // The same prefix is usable again right away (the killed node is cleaned up).
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "0.2", "--prefix", &p]));
    assert!(o.status.success(), "prefix reusable after kill -9");
}
