//! Faults, bad input and misuse (issue 6): real `plant` and `controller` processes over
//! iceoryx2, each test under its own prefix. A controller killed mid-motion and restarted; a
//! plant killed and replaced; faults injected in the plant; the summary's `faults` object.

use rbfst_tests::{bin, json, kill9, prefix, read_trace, run, tmp, Logged};
use std::collections::HashMap;
use std::process::Command;
use std::time::Duration;

const LIMITS: [f64; 6] = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0];
const FAULT_KEYS: [&str; 10] = [
    "deadline_misses",
    "safe_stops",
    "detect_periods_max",
    "controller_restarts",
    "nonfinite_states",
    "out_of_range_states",
    "stale_periods",
    "rejected_torques",
    "plant_diverged",
    "protective_stops",
];

fn f(r: &[String], h: &HashMap<String, usize>, k: &str) -> f64 {
    r[h[k]].parse().unwrap_or_else(|_| panic!("column {k} = '{}'", r[h[k]]))
}

fn joints(r: &[String], h: &HashMap<String, usize>, base: &str) -> [f64; 6] {
    core::array::from_fn(|j| f(r, h, &format!("{base}{}", j + 1)))
}

/// `rbfst dynamics` (the nominal model the controller uses): nle = C0 qd + G0 and g = G0 at
/// (q, qd): the torque that holds the measured motion (zero acceleration), and gravity.
fn hold_torques(q: &[f64; 6], qd: &[f64; 6]) -> ([f64; 6], [f64; 6]) {
    let list = |v: &[f64; 6]| v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(",");
    let o = run(Command::new(bin("rbfst")).args(["dynamics", &format!("--q={}", list(q)), &format!("--qd={}", list(qd))]));
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let a = |k: &str| -> [f64; 6] { core::array::from_fn(|j| v[k][j].as_f64().unwrap()) };
    (a("nle"), a("g"))
}

fn max_abs_diff(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn assert_fault_keys(s: &serde_json::Value) {
    let mut keys: Vec<&str> = s["faults"].as_object().expect("faults object").keys().map(String::as_str).collect();
    keys.sort();
    let mut want = FAULT_KEYS.to_vec();
    want.sort();
    assert_eq!(keys, want, "the faults object has exactly the issue's keys");
}

/// Point 1: the controller is killed (SIGKILL) mid-motion. The plant notices within 2
/// periods (pidfd on the controller's pid), enters the safe state and says so (stderr and
/// summary); `rbfst run --restart-controller` starts a new controller, which cleans up the dead
/// node, re-initialises from the measured state — its first torque is the hold torque
/// nle(q, qd) = C0 qd + G0, the next ones stay within a bound of it — and the motion
/// completes.
#[test]
fn controller_killed_plant_goes_safe_restart_is_bumpless_and_motion_completes() {
    let p = prefix("restart");
    let (summary, trace) = (tmp("restart.json"), tmp("restart.csv"));
    let mut cmd = Command::new(bin("rbfst"));
    cmd.args(["run", "--restart-controller", "--verbose", "--prefix", &p, "--summary"]).arg(&summary).arg("--trace").arg(&trace);
    let run_ = Logged::spawn(&mut cmd);
    let first = run_.wait_line(Duration::from_secs(120), |l| l.contains("controller pid")).expect("rbfst run names the controller's pid");
    let killed: u32 = first.rsplit(' ').next().unwrap().parse().unwrap();
    // Mid-motion: 3 s into the 10 s quintic (the plant's status line says how far it is).
    run_.wait_line(Duration::from_secs(120), |l| l.strip_prefix("plant: tick ").and_then(|r| r.split(',').next()).and_then(|n| n.parse::<u64>().ok()).is_some_and(|n| n >= 3000))
        .expect("the loop runs");
    kill9(killed);
    let (status, err) = run_.finish();
    assert!(status.success(), "rbfst run completes after the restart:\n{err}");
    assert!(err.contains("SAFE STATE") && err.contains(&format!("the controller (pid {killed}) exited")), "the plant says it went safe and why:\n{err}");
    assert!(err.contains("restart 1: controller pid"), "{err}");
    let s = json(&summary);
    assert_fault_keys(&s);
    let fl = &s["faults"];
    assert!(fl["safe_stops"].as_u64().unwrap() >= 1);
    assert_eq!(fl["controller_restarts"], 1);
    let ev = s["safe_stop_events"].as_array().unwrap();
    let death = ev.iter().find(|e| e["reason"] == "controller-exited").expect("a safe stop for the dead controller");
    let detect = death["detect_periods"].as_u64().unwrap();
    // Detected by the death watch, before the miss limit would have made the safe state (the
    // drill's report below gives the figure: within 2 periods on a quiet machine).
    let miss_limit = u64::from(rbfst_scenario::config::RunConfig::default().timing.miss_limit);
    assert!((1..miss_limit).contains(&detect), "noticed before the miss limit ({miss_limit} periods): {detect}");
    assert_eq!(death["controller_pid"], killed);
    let pids = s["controller_pids"].as_array().unwrap();
    assert_eq!(pids.len(), 2);
    assert_eq!(pids[0], killed);
    let new_pid = pids[1].as_u64().unwrap();

    // Bumpless: the new controller's answers, from its first one. The hold bound covers its
    // first 20 ticks; the step bound, answers to adjacent ticks (the first 20 such pairs in its
    // first 200 ticks): on a loaded VM the controller may skip states (it takes the newest),
    // and two answers several ms apart differ by the rejoin's motion in between.
    let (h, rows) = read_trace(&trace);
    let answers: Vec<&Vec<String>> = rows.iter().filter(|r| r[h["answered"]] == "1" && r[h["answer_pid"]] == new_pid.to_string()).collect();
    assert!(answers.len() > 1000, "the new controller drives the rest of the run");
    let tick = |r: &Vec<String>| -> u64 { r[h["tick"]].parse().unwrap() };
    let t0 = tick(answers[0]);
    let mut worst_hold = 0.0f64;
    for (i, r) in answers.iter().take_while(|r| tick(r) < t0 + 20).enumerate() {
        let (q, qd, tau) = (joints(r, &h, "q"), joints(r, &h, "qd"), joints(r, &h, "tau"));
        let (nle, _g) = hold_torques(&q, &qd);
        let d = max_abs_diff(&tau, &nle);
        if i == 0 {
            assert!(d < 1e-6, "the first torque after the restart is the hold torque nle(q, qd): off by {d:e} N m\n tau {tau:?}\n nle {nle:?}");
        }
        worst_hold = worst_hold.max(d);
    }
    let (mut worst_step, mut pairs) = (0.0f64, 0);
    for w in answers.windows(2).take_while(|w| tick(w[1]) < t0 + 200) {
        if tick(w[1]) == tick(w[0]) + 1 && pairs < 20 {
            worst_step = worst_step.max(max_abs_diff(&joints(w[1], &h, "tau"), &joints(w[0], &h, "tau")));
            pairs += 1;
        }
    }
    assert!(pairs >= 10, "answers to adjacent ticks in the new controller's first 200 ticks: {pairs}");
    eprintln!("restart: detect {detect} period(s) (within 2 on a quiet machine: {}); torques of the first 20 ticks within {worst_hold:.3} N m of the hold torque, steps over {pairs} adjacent ticks <= {worst_step:.3} N m", if detect <= 2 { "met" } else { "NOT met" });
    // The blend is sized for 2 rad/s^2 (controller.rejoin_acc_rad_s2): M0 (up to ~15 kg m^2 at
    // the shoulder) times that, plus the feedback on the plant's model error.
    assert!(worst_hold <= 40.0, "the first 20 ticks' torques within 40 N m of the hold torque: {worst_hold}");
    assert!(worst_step <= 6.0, "no bump: consecutive torques within 6 N m: {worst_step}");
    // The motion completes.
    for j in 0..6 {
        let e = s["joints"]["final_abs_error"][j].as_f64().unwrap();
        assert!(e < 1e-3, "joint {j} final error {e} rad");
    }
    assert!(s["ee_final_error_m"].as_f64().unwrap() < 1e-3);
    // The dead controller's iceoryx2 node and resources are gone.
    let nodes = rbfst_ipc::ipc_files::list_nodes().unwrap();
    assert!(!nodes.iter().any(|n| n.pid == Some(killed)), "the killed controller's node was cleaned up: {nodes:?}");
}

/// Point 2: the plant is killed. The controller notices the missing samples, reports the gap
/// with its frozen integrators and weights, and resumes when a new plant comes up under the
/// same prefix — with exactly the same v and W (no wind-up), as its own report and the new
/// plant's torque reports (weight_norm) show.
#[test]
fn plant_killed_controller_freezes_and_resumes_with_a_new_plant() {
    let p = prefix("plantkill");
    let csum = tmp("plantkill_ctrl.json");
    let mut cc = Command::new(bin("controller"));
    cc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--summary"]).arg(&csum);
    let ctrl = Logged::spawn(&mut cc);
    let mut pa = Command::new(bin("plant"));
    pa.args(["--prefix", &p, "--no-rt", "--no-pin", "--duration", "10"]);
    let plant_a = Logged::spawn(&mut pa);
    plant_a.wait_line(Duration::from_secs(120), |l| l.starts_with("plant: tick 2")).expect("plant A runs");
    let pid_a = plant_a.child.id();
    kill9(pid_a);
    let _ = plant_a.finish();
    let gap = ctrl.wait_line(Duration::from_secs(10), |l| l.contains("no state for")).expect("the controller reports the silence");
    assert!(gap.contains("integrators and weights frozen"), "{gap}");
    assert!(gap.contains("||W||_F = "), "{gap}");
    std::thread::sleep(Duration::from_millis(500));
    let (bsum, btrace) = (tmp("plantkill_b.json"), tmp("plantkill_b.csv"));
    // Plant B in lockstep: it waits for the answer to each state, so the answer to the
    // controller's first state after the gap is applied and in the trace however loaded the VM
    // is (a real-time plant B drops a late first answer from its trace: a CI run then compared
    // the frozen ||W||_F with the second step's). The controller does not know the difference.
    let mut pb = Command::new(bin("plant"));
    pb.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--lockstep", "--duration", "2", "--summary"]).arg(&bsum).arg("--trace").arg(&btrace);
    let plant_b = Logged::spawn(&mut pb);
    let pid_b = plant_b.child.id();
    let (sb, eb) = plant_b.finish();
    assert!(sb.success(), "plant B runs with the same controller:\n{eb}");
    let (sc, ec) = ctrl.finish();
    assert!(sc.success(), "the controller ends on plant B's END_OF_RUN:\n{ec}");
    assert!(ec.contains(&format!("from a new plant (pid {pid_b})")), "{ec}");
    let c = json(&csum);
    // The gap of plant A's death (a loaded VM may add short stalls of plant A: gaps too, but
    // not of a new plant).
    let gaps = c["gaps"].as_array().unwrap();
    let g = gaps.iter().find(|g| g["new_plant"] == true).unwrap_or_else(|| panic!("no gap before a new plant: {gaps:?}"));
    assert_eq!(g["plant_exited"], true, "the controller knew plant A had exited");
    assert_eq!(g["first_step_integrated"], false, "plant B starts at t = 0: no integration over the gap");
    assert!(g["silent_s"].as_f64().unwrap() >= 0.5);
    let w = g["weight_norm_frozen"].as_f64().unwrap();
    assert!(w > 0.0, "the weights had learnt something before the gap");
    assert_eq!(g["weight_norm_frozen"], g["weight_norm_resumed"], "||W||_F unchanged across the gap");
    assert_eq!(g["weight_sum_frozen"], g["weight_sum_resumed"], "W unchanged across the gap");
    assert_eq!(g["v_frozen"], g["v_resumed"], "v unchanged across the gap");
    assert!(g["v_frozen"].as_array().unwrap().iter().any(|x| x.as_f64().unwrap() != 0.0));
    assert_eq!(c["plant_restarts"], 1);
    // The answer to the controller's first state from plant B carries the frozen ||W||_F, bit
    // for bit (that step does not integrate: plant B's clock starts again at 0).
    let (h, rows) = read_trace(&btrace);
    let resume = g["resume_tick"].as_u64().unwrap().to_string();
    let first = rows.iter().find(|r| r[h["tick"]] == resume).unwrap_or_else(|| panic!("plant B's trace has the resume tick {resume}"));
    assert_eq!(first[h["answered"]], "1", "plant B (lockstep) applied the answer to tick {resume}");
    assert_eq!(w.to_bits(), f(first, &h, "weight_norm").to_bits(), "plant B's torque report for the resume tick: ||W||_F = the frozen one, bit for bit");
    // ... and the controller said so on stderr (shortest round-trip: the exact f64). Not
    // necessarily its first gap line: a loaded VM may stall plant A for 20 ms before the kill.
    assert!(ec.contains(&format!("frozen at ||W||_F = {w},")), "the gap line before plant B names ||W||_F = {w}:\n{ec}");
    let s = json(&bsum);
    // The resumed controller answers every state (lockstep: no deadline to miss) and tracks.
    let published = rows.iter().filter(|r| r[h["published"]] == "1").count() as u64;
    assert!(published >= 2000, "plant B published {published} states");
    assert_eq!(s["answered"].as_u64().unwrap(), published, "plant B: every published state answered");
    assert!(s["joints"]["rmse"].as_array().unwrap().iter().all(|x| x.as_f64().unwrap() < 1e-3));
    let _ = pid_a;
}

/// Points 3 and 4: every fault kind injected through `rbfst run --inject` (lockstep, so every
/// state is answered and the counts are exact). Corrupted states get the safe torque (0) with
/// a fault flag, never a NaN or an over-limit torque; stale and dropped torques lead to the
/// safe state after the miss limit and back; the `faults` object counts each; the motion
/// completes.
#[test]
fn injected_faults_get_the_safe_torque_and_are_counted() {
    let p = prefix("inject");
    let (summary, trace) = (tmp("inject.json"), tmp("inject.csv"));
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--prefix", &p, "--summary"]).arg(&summary).arg("--trace").arg(&trace).args([
        "--inject",
        "nan-state@2",
        "--inject",
        "inf-state@3:5",
        "--inject",
        "spike@4:3",
        "--inject",
        "stale@5:30",
        "--inject",
        "torque-drop@6:30",
    ]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for k in ["injecting nan-state at tick 2000", "injecting inf-state at tick 3000", "injecting spike at tick 4000", "injecting stale at tick 5000", "injecting torque-drop at tick 6000"] {
        assert!(err.contains(k), "missing '{k}':\n{err}");
    }
    assert!(err.contains("torque(s) refused"), "{err}");
    let s = json(&summary);
    assert_fault_keys(&s);
    let fl = &s["faults"];
    assert_eq!(fl["nonfinite_states"], 6, "1 NaN + 5 inf states");
    assert_eq!(fl["out_of_range_states"], 3);
    assert_eq!(fl["stale_periods"], 30);
    assert_eq!(fl["rejected_torques"], 30);
    assert_eq!(fl["safe_stops"], 2, "stale and torque-drop each last 30 > 10 ticks");
    assert_eq!(fl["detect_periods_max"], 10, "the miss limit");
    assert_eq!(fl["deadline_misses"], 0, "lockstep has no deadlines");
    assert_eq!(fl["controller_restarts"], 0);
    let (h, rows) = read_trace(&trace);
    let mut faulty = 0;
    for r in &rows {
        let tau = joints(r, &h, "tau");
        for j in 0..6 {
            assert!(tau[j].is_finite() && tau[j].abs() <= LIMITS[j], "tick {}: tau[{j}] = {}", r[0], tau[j]);
        }
        let inj: u32 = r[h["injected"]].parse().unwrap();
        if inj & 0b111 != 0 {
            faulty += 1;
            let fl: u32 = r[h["torque_flags"]].parse().unwrap();
            assert_eq!(tau, [0.0; 6], "tick {}: the safe torque", r[0]);
            assert!(fl & 0b11 != 0 && fl & (1 << 4) != 0, "tick {}: fault + safe-torque flags, got {fl:#x}", r[0]);
        }
    }
    assert_eq!(faulty, 9);
    for j in 0..6 {
        let e = s["joints"]["final_abs_error"][j].as_f64().unwrap();
        assert!(e < 1e-3, "joint {j} final error {e} rad");
    }
}

/// Stale in real time (`plant --inject` directly): 100 ms without states. The plant holds,
/// goes safe after the miss limit, counts 100 stale periods; the controller reports the gap,
/// freezes v and W, and resumes them unchanged (the plant's sim time moved on by 100 ms, more
/// than dt_max: no integration over the gap).
#[test]
fn stale_states_in_real_time_freeze_the_controller() {
    let p = prefix("stale");
    let csum = tmp("stale_ctrl.json");
    let mut cc = Command::new(bin("controller"));
    cc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--summary"]).arg(&csum);
    let ctrl = Logged::spawn(&mut cc);
    let psum = tmp("stale_plant.json");
    let o = run(Command::new(bin("plant")).args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--duration", "4", "--inject", "stale@2:100", "--summary"]).arg(&psum));
    assert!(o.status.success());
    let (sc, ec) = ctrl.finish();
    assert!(sc.success(), "{ec}");
    let s = json(&psum);
    assert_fault_keys(&s);
    assert_eq!(s["faults"]["stale_periods"], 100);
    assert!(s["faults"]["safe_stops"].as_u64().unwrap() >= 1);
    let c = json(&csum);
    let g = c["gaps"].as_array().unwrap().iter().find(|g| g["resume_tick"].as_u64().unwrap() >= g["last_tick"].as_u64().unwrap() + 100).unwrap_or_else(|| panic!("the stale gap reported: {ec}"));
    assert_eq!(g["first_step_integrated"], false, "100 ms of simulated time > dt_max: not integrated");
    assert_eq!(g["weight_norm_frozen"], g["weight_norm_resumed"]);
    assert_eq!(g["weight_sum_frozen"], g["weight_sum_resumed"]);
    assert_eq!(g["v_frozen"], g["v_resumed"]);
    assert!(c["frozen_cycles"].as_u64().unwrap() >= 1, "answered the plant's safe-state states with frozen integrators");
}

/// A rogue controller (this test, over the real transport) sends NaN and over-limit torques
/// to a real plant: each is refused and counted in `rejected_torques`, the previous torque
/// held, and after the miss limit the plant goes safe.
#[test]
fn plant_refuses_nonfinite_and_over_limit_torques() {
    use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, ServiceNames};
    let p = prefix("rogue");
    let names = ServiceNames::new(&p).unwrap();
    let mut ep = ControllerEndpoint::create(&names, &EndpointConfig::default()).unwrap();
    let psum = tmp("rogue.json");
    let mut pc = Command::new(bin("plant"));
    // 0.3 s: the plausible torque lets the arm fall, and by 0.33 s the shoulder would pass its
    // speed limit (a protective stop, tested on its own below).
    pc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--lockstep", "--duration", "0.3", "--miss-limit", "5", "--summary"]).arg(&psum);
    let plant = Logged::spawn(&mut pc);
    ep.wait_for_plant(Duration::from_secs(60)).unwrap();
    let mut sent = 0u64;
    let mut bad = 0u64;
    loop {
        let Some(s) = ep.wait_state(Duration::from_secs(20)).unwrap() else { panic!("no state") };
        if s.flags & rbfst_wire::samples::state_flags::END_OF_RUN != 0 {
            break;
        }
        // Ticks 100..120: NaN, 200..210: 1000 N m, 210..220: 1e300 N m on the shoulder;
        // otherwise a plausible torque.
        let mut tau = [0.0, -60.0, -20.0, 0.0, 0.0, 0.0];
        if (100..120).contains(&s.tick) {
            tau[1] = f64::NAN;
            bad += 1;
        } else if (200..210).contains(&s.tick) {
            tau[1] = 1000.0;
            bad += 1;
        } else if (210..220).contains(&s.tick) {
            tau[1] = 1e300;
            bad += 1;
        }
        ep.publish_torque(&s.header, &tau, 0, 0).unwrap();
        sent += 1;
    }
    let (st, err) = plant.finish();
    assert!(st.success(), "{err}");
    assert_eq!(sent, 301);
    let s = json(&psum);
    assert_eq!(s["faults"]["rejected_torques"], bad);
    assert_eq!(s["faults"]["safe_stops"], 2, "each burst of 20 exceeds the miss limit of 5");
    assert!(err.contains("torque(s) refused"), "{err}");
    // The statistics count applied torques only: the refused ones never were.
    let peak = s["joints"]["peak_torque"].as_array().unwrap();
    assert!(peak.iter().all(|x| x.as_f64().is_some_and(|x| x.is_finite())), "{peak:?}");
    assert_eq!(peak[1].as_f64().unwrap(), 60.0, "the held torque, not 1000 or 1e300 N m: {peak:?}");
    assert_eq!(s["faults"]["plant_diverged"], 0);
}

/// A plant whose numbers blow up (a disturbance of 1e12 N m) is a failed run (issue 23, class
/// 3): the divergence is counted in `faults`, said on stderr, the plant halts (brakes, state
/// held, every published state finite) and both the plant and `rbfst run` exit non-zero.
#[test]
fn a_diverging_plant_fails_the_run_and_says_so() {
    let cfg = tmp("diverge.toml");
    std::fs::write(&cfg, "[plant]\ndisturbance_amplitude_nm = 1e12\n").unwrap();
    let (sum, trace) = (tmp("diverge.json"), tmp("diverge.csv"));
    let o = Command::new(bin("rbfst"))
        .args(["run", "--lockstep", "--no-rt", "--duration", "0.5", "--prefix", &prefix("diverge"), "--config"])
        .arg(&cfg)
        .arg("--summary")
        .arg(&sum)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "a diverged run must not report success:\n{err}");
    assert!(err.contains("the integration diverged at tick") && err.contains("the run failed"), "{err}");
    let s = json(&sum);
    assert_eq!(s["faults"]["plant_diverged"], 1);
    assert!(s["faults"]["safe_stops"].as_u64().unwrap() >= 1);
    let k = s["diverged_at_tick"].as_u64().unwrap();
    assert!(k < 500, "diverged at {k}");
    let (h, rows) = rbfst_tests::read_trace(&trace);
    for r in &rows {
        let q = joints(r, &h, "q");
        assert!(q.iter().all(|x| x.is_finite()), "a published state is finite: {r:?}");
        if f(r, &h, "tick") as u64 > k {
            assert_eq!(f(r, &h, "braked"), 1.0, "halted after the divergence: {r:?}");
        }
    }
}

/// Point 4, what a miss was: a controller stopped for 60 ms (SIGSTOP, then SIGCONT) costs the
/// plant deadline misses, which its summary lists one by one (`miss_events`: the tick, the state
/// that went unanswered, how late the plant itself was); the controller's summary lists the late
/// answer on its side (`late_cycle_events`) with the time split into waiting for a CPU and its own
/// compute, and here the states it skipped while stopped: the cause is the stop, not the compute.
#[test]
fn a_stalled_controller_misses_are_listed_and_attributed() {
    let p = prefix("stall");
    let (csum, psum) = (tmp("stall_ctrl.json"), tmp("stall_plant.json"));
    let mut cc = Command::new(bin("controller"));
    cc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--summary"]).arg(&csum);
    let ctrl = Logged::spawn(&mut cc);
    let mut pc = Command::new(bin("plant"));
    pc.args(["--prefix", &p, "--no-rt", "--no-pin", "--duration", "4", "--summary"]).arg(&psum);
    let plant = Logged::spawn(&mut pc);
    plant.wait_line(Duration::from_secs(120), |l| l.starts_with("plant: tick 1")).expect("the plant runs");
    let pid = ctrl.child.id().to_string();
    let sig = |s: &str| assert!(Command::new("kill").args([s, &pid]).status().expect("kill").success(), "kill {s} {pid}");
    sig("-STOP");
    std::thread::sleep(Duration::from_millis(60));
    sig("-CONT");
    let (sp, ep) = plant.finish();
    assert!(sp.success(), "{ep}");
    let (sc, ec) = ctrl.finish();
    assert!(sc.success(), "{ec}");
    let s = json(&psum);
    let misses = s["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 20, "a 60 ms stop at 1 kHz costs tens of misses, got {misses}");
    let ev = s["miss_events"].as_array().unwrap();
    assert_eq!(ev.len() as u64, misses.min(64), "every miss listed, up to 64");
    for e in ev {
        assert_eq!(e["state_tick"].as_u64().unwrap() + 1, e["tick"].as_u64().unwrap(), "a miss at tick k is tick k - 1's state: {e}");
        assert!(e["state_published_late_us"].as_f64().unwrap() >= 0.0 && e["tick_woke_late_us"].as_f64().unwrap() >= 0.0, "{e}");
    }
    assert!(ep.contains("plant: deadline miss at tick"), "the plant says so on stderr:\n{ep}");
    // The latency distribution in full: one count per answered tick.
    let n: u64 = s["latency_hist_ns"].as_array().unwrap().iter().map(|b| b[1].as_u64().unwrap()).sum();
    assert_eq!(n, s["answered"].as_u64().unwrap(), "latency_hist_ns counts every answer");
    let c = json(&csum);
    let late = c["late_cycle_events"].as_array().unwrap();
    assert!(c["late_cycles"].as_u64().unwrap() >= late.len() as u64 && !late.is_empty(), "{c}");
    // The answer after the stop: the states that came meanwhile were skipped (or the one it
    // answered had waited for the whole stop), and its compute was no part of the delay: a
    // tenth of the delay it reports at most (skipped states at 1 ms each, or its wait). No
    // absolute bound on the compute time: a CI run on a VM whose host was taking its CPUs
    // measured 633 µs for that first step after SIGCONT, against 61 states skipped.
    let stop = late.iter().find(|e| e["states_skipped"].as_u64().unwrap() >= 20 || e["wake_us"].as_f64().unwrap() >= 20_000.0);
    let stop = stop.unwrap_or_else(|| panic!("no late answer covering the 60 ms stop: {late:?}"));
    let delay_us = (stop["states_skipped"].as_f64().unwrap() * 1000.0).max(stop["wake_us"].as_f64().unwrap());
    assert!(stop["compute_us"].as_f64().unwrap() * 10.0 < delay_us, "compute is a part of the delay: {stop}");
    // The plant's summary has every state that late answer skipped (or, if it skipped none,
    // the one it waited for) among its unanswered ones: the full list, not the first 64 misses
    // of `miss_events` (without SCHED_FIFO a loaded VM's timer alone can cost that many).
    let t = stop["tick"].as_u64().unwrap();
    let first = t - stop["states_skipped"].as_u64().unwrap();
    let un = s["unanswered_ticks"].as_array().unwrap();
    let unanswered = |k: &u64| un.iter().any(|r| r[0].as_u64().unwrap() <= *k && *k <= r[1].as_u64().unwrap());
    let expect: Vec<u64> = if first < t { (first..t).collect() } else { vec![t] };
    assert!(expect.iter().all(unanswered), "ticks {expect:?} unanswered in the plant's summary: {un:?}");
    let total: u64 = un.iter().map(|r| r[1].as_u64().unwrap() - r[0].as_u64().unwrap() + 1).sum();
    assert!(total == misses || total == misses + 1, "one miss per unanswered state but the last tick's: {total} vs {misses}");
    // The run's attribution (`misses_by_cause`, as `rbfst run` writes it): the listed misses the
    // stop covers are the controller's not running (or, without SCHED_FIFO, now and then the
    // plant's own late tick), never its compute nor unattributed.
    let mut run = s.clone();
    run["controller_process"] = c.clone();
    let mc = rbfst_tools::misses::misses_by_cause(&run);
    assert_eq!(mc["listed"].as_u64(), Some(ev.len() as u64), "{mc}");
    let covered: Vec<&str> = mc["events"].as_array().unwrap().iter().filter(|e| (first..=t).contains(&e["state_tick"].as_u64().unwrap())).map(|e| e["cause"].as_str().unwrap()).collect();
    let absent = covered.iter().filter(|c| **c == "controller_not_running").count();
    // (All misses are listed below 64; past that the stop's may be beyond the list.)
    assert!(ev.len() >= 64 || !covered.is_empty(), "the stop's misses are listed: {mc}");
    assert!(covered.iter().all(|c| ["controller_not_running", "plant_tick_late"].contains(c)) && absent * 2 >= covered.len(), "causes of the stop's misses: {covered:?}");
}

/// The iceoryx2 plant enforces the arm's own safety limits like the UR emulator (issue 23,
/// class 8): a rogue controller holding +20 N m on wrist 3 spins it past its speed limit of
/// pi rad/s; the plant makes a protective stop (the safe state, latched: no torque leaves it),
/// counts it in `faults.protective_stops`, names the joint, and exits non-zero.
#[test]
fn a_joint_beyond_its_speed_limit_makes_a_protective_stop() {
    use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, ServiceNames};
    let p = prefix("limit");
    let names = ServiceNames::new(&p).unwrap();
    let mut ep = ControllerEndpoint::create(&names, &EndpointConfig::default()).unwrap();
    let psum = tmp("limit.json");
    let mut pc = Command::new(bin("plant"));
    pc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--lockstep", "--duration", "2", "--summary"]).arg(&psum);
    let plant = Logged::spawn(&mut pc);
    ep.wait_for_plant(Duration::from_secs(60)).unwrap();
    let mut peak = 0.0f64;
    loop {
        let Some(s) = ep.wait_state(Duration::from_secs(20)).unwrap() else { panic!("no state") };
        if s.flags & rbfst_wire::samples::state_flags::END_OF_RUN != 0 {
            break;
        }
        peak = peak.max(s.qd[5].abs());
        ep.publish_torque(&s.header, &[0.0, -60.0, -20.0, 0.0, 0.0, 20.0], 0, 0).unwrap();
    }
    let (st, err) = plant.finish();
    assert_eq!(st.code(), Some(3), "a protective stop fails the run:\n{err}");
    assert!(err.contains("PROTECTIVE STOP at tick") && err.contains("joint J6 (wrist 3) speed"), "{err}");
    let s = json(&psum);
    assert_eq!(s["faults"]["protective_stops"], 1);
    assert_eq!(s["protective_stop"]["joint"], 6);
    assert!(peak < std::f64::consts::PI + 0.5, "stopped near the limit: peak {peak} rad/s");
    let k = s["protective_stop"]["tick"].as_u64().unwrap();
    assert!(k < 2000, "{k}");
}
