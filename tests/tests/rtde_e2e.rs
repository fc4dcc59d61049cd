//! End to end over RTDE: plant (RTDE server, simulated e-Series) ⇄ TCP on loopback ⇄
//! `rbfst rtde-bridge` ⇄ iceoryx2 ⇄ controller, at 500 Hz.

mod rtde_support;

use rtde_support::*;
use std::process::Command;
use std::time::Duration;

/// Bound on each joint's RMSE over the 3 s run, rad. The loop gets ~1e-4..1e-3 rad (see the
/// printed numbers); a loop that does not track (torques lost, arm stopped for good, wrong
/// time base) is far above it.
const RMSE_BOUND: f64 = 0.02;

fn rmse(v: &serde_json::Value) -> [f64; 6] {
    std::array::from_fn(|j| v["joints"]["rmse"][j].as_f64().unwrap())
}

#[test]
fn run_via_rtde_tracks_the_point_to_point_motion() {
    let dir = tmpdir("run");
    let s = dir.join("summary.json");
    let out = Command::new(bin("rbfst")).args(["run", "--via-rtde", "--duration", "3", "--no-rt", "--prefix", &prefix("run")]).arg("--summary").arg(&s).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "rbfst run --via-rtde: {}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    println!("{stdout}");
    let v = json(&s);
    assert_eq!(v["via"], "rtde");
    assert_eq!(v["cycles"], 1501, "3 s at 500 Hz: {}", v["cycles"]);
    let r = rmse(&v);
    let sim = &v["reference_rmse"];
    for j in 0..6 {
        assert!(r[j].is_finite() && r[j] < RMSE_BOUND, "joint {} RMSE {} (bound {RMSE_BOUND})", j + 1, r[j]);
        eprintln!("J{}: RMSE via RTDE {:.3e} rad, one-process sim 2 ms {:.3e}, 1 ms {:.3e}", j + 1, r[j], sim["sim_2ms"][j].as_f64().unwrap(), sim["sim_1ms"][j].as_f64().unwrap());
    }
    assert!(v["answered"].as_u64().unwrap() > 1000, "{}", v["answered"]);
    assert!(v["latency_us"]["p50"].as_f64().unwrap() > 0.0);
    assert_eq!(v["bridge"]["torque_mode"], true);
    assert!(v["bridge"]["counters"]["torques_written"].as_u64().unwrap() > 1000, "{}", v["bridge"]["counters"]);
    assert!(v["compute_us"]["p50"].as_f64().unwrap() > 0.0, "the controller's compute time comes from the bridge");
    assert_eq!(v["controller_process"]["exit"], "EndOfRun", "{}", v["controller_process"]);
    eprintln!(
        "loop latency incl. TCP: p50 {} µs p99 {} µs max {} µs; bridge answer p50 {} µs; misses {}, watchdog stops {}",
        v["latency_us"]["p50"], v["latency_us"]["p99"], v["latency_us"]["max"], v["bridge"]["answer_us"]["p50"], v["deadline_misses"], v["faults"]["safe_stops"]
    );
}

#[test]
fn bridge_reconnects_when_the_robot_restarts() {
    let dir = tmpdir("reconnect");
    let ip = "127.0.0.4";
    let addr = format!("{ip}:{}", free_port(ip));
    let pre = prefix("reconnect");
    let plant_cmd = |summary: &str, extra: &[&str]| {
        let mut c = Command::new(bin("plant"));
        c.args(["--rtde", &addr, "--handshake-timeout", "60", "--no-rt", "--no-pin", "--quiet"]).args(extra).arg("--summary").arg(dir.join(summary));
        c
    };
    let mut p1 = Proc::spawn("plant1", &mut plant_cmd("plant1.json", &[]), &dir, false);
    wait_listening(&addr, Duration::from_secs(20));
    let mut ctrl = Proc::spawn(
        "controller",
        Command::new(bin("controller")).args(["--prefix", &pre, "--period-ns", "2000000", "--no-rt", "--no-pin", "--quiet"]).arg("--summary").arg(dir.join("controller.json")),
        &dir,
        false,
    );
    let mut bridge = Proc::spawn("bridge", Command::new(bin("rbfst")).args(["rtde-bridge", "--robot", &addr, "--prefix", &pre, "--no-rt"]).arg("--summary").arg(dir.join("bridge.json")), &dir, false);
    wait_log(&p1, "torque control (direct_torque)", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(700));
    // The robot goes away (the plant closes every socket on SIGTERM).
    p1.terminate(Duration::from_secs(5));
    wait_log(&bridge, "robot connection lost", Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(800));
    // ... and comes back, restarted (its clock starts again at 0).
    let mut p2 = Proc::spawn("plant2", &mut plant_cmd("plant2.json", &["--duration", "1.5"]), &dir, false);
    let st = p2.wait_for(Duration::from_secs(90)).expect("plant2 still running");
    assert!(st.success(), "plant2: {st}\n{}\nbridge:\n{}", p2.log_text(), bridge.log_text());
    let bs = bridge.terminate(Duration::from_secs(5)).unwrap();
    assert!(bs.success(), "bridge: {bs}\n{}", bridge.log_text());
    let cs = ctrl.wait_for(Duration::from_secs(10)).expect("controller did not end after the bridge's END_OF_RUN");
    assert!(cs.success());

    let p1s = json(&dir.join("plant1.json"));
    let p2s = json(&dir.join("plant2.json"));
    let b = json(&dir.join("bridge.json"));
    let c = json(&dir.join("controller.json"));
    assert!(p1s["answered"].as_u64().unwrap() > 100, "{}", p1s["answered"]);
    assert!(p2s["answered"].as_u64().unwrap() > 500, "after the reconnect: {}", p2s["answered"]);
    assert_eq!(p2s["cycles"], 751);
    for (j, r) in rmse(&p2s).iter().enumerate() {
        assert!(r.is_finite() && *r < RMSE_BOUND, "plant2 joint {} RMSE {r}", j + 1);
    }
    let bc = &b["counters"];
    assert!(bc["reconnects"].as_u64().unwrap() >= 1, "{bc}");
    assert!(bc["sessions_lost"].as_u64().unwrap() >= 1, "{bc}");
    assert!(bc["time_rebases"].as_u64().unwrap() >= 1, "the restarted robot's clock went back: {bc}");
    // While the robot was away the controller saw no state and froze.
    assert!(c["stale_periods"].as_u64().unwrap() >= 5, "{c}");
    assert_eq!(c["exit"], "EndOfRun");
    eprintln!("bridge counters {bc}\ncontroller stale periods {}", c["stale_periods"]);
}

#[test]
fn a_second_bridge_gets_in_use_and_other_registers_work() {
    let dir = tmpdir("inuse");
    let ip = "127.0.0.5";
    let addr = format!("{ip}:{}", free_port(ip));
    let _plant = Proc::spawn("plant", Command::new(bin("plant")).args(["--rtde", &addr, "--handshake-timeout", "60", "--no-rt", "--no-pin", "--quiet"]), &dir, false);
    wait_listening(&addr, Duration::from_secs(20));
    let bridge = |name: &str, extra: &[&str]| {
        let mut c = Command::new(bin("rbfst"));
        c.args(["rtde-bridge", "--robot", &addr, "--prefix", &prefix(name), "--handshake-timeout", "0", "--no-rt"]).args(extra);
        Proc::spawn(name, &mut c, &dir, false)
    };
    let a = bridge("a", &[]);
    wait_log(&a, "torque mode: registers 24..29", Duration::from_secs(20));
    let b = bridge("b", &[]);
    wait_log(&b, "IN_USE", Duration::from_secs(20));
    assert!(b.log_text().contains("input_double_register_24"), "{}", b.log_text());
    let c = bridge("c", &["--registers", "32", "--watchdog-register", "25"]);
    wait_log(&c, "torque mode: registers 32..37", Duration::from_secs(20));
    assert!(!c.log_text().contains("IN_USE"));
}
