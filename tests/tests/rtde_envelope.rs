//! The RTDE bridge's safety envelope against the UR emulator (`plant --rtde`): soft start and
//! soft stop seen in the emulator's trace of the applied `direct_torque` argument, the torque
//! fraction, the speed and workspace guards, the dry run, and the flags' validation.
//!
//! The bounds hold on a loaded machine: a ramp step is compared with the slope times the
//! number of robot ticks between the states the two applied torques answer (a late answer
//! spreads two writes over one tick, a skipped one over two), never with a wall-clock time.

mod rtde_support;

use rtde_support::*;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const RATED_NM: [f64; 6] = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0];
const PERIOD_S: f64 = 0.002;
/// The emulated script's watchdog and the bridge's lost-controller threshold, cycles: raised
/// from 10 and 8 so that most scheduling stalls of a loaded machine (tens of ms without
/// SCHED_FIFO) do not stop the arm in the middle of a ramp. Not much more: meanwhile the
/// script holds the last torque, and held for 0.5 s it spins the light wrist up to 8 rad/s.
const MISS_LIMIT: &str = "50";
const CONTROLLER_TIMEOUT: &str = "40";

/// Runs a scenario up to three times. `Err(why)`: the machine's load disturbed the run (see
/// [`disturbance`]), try again; a violated property panics at once.
fn with_retries(name: &str, scenario: impl Fn(u32) -> Result<(), String>) {
    for attempt in 0..3 {
        match scenario(attempt) {
            Ok(()) => return,
            Err(why) => eprintln!("{name}: attempt {attempt} disturbed by the machine's load: {why}"),
        }
    }
    panic!("{name}: three runs in a row disturbed by the machine's load");
}

/// Whether the load disturbed a run: a stop the test did not provoke (a stall left a torque
/// on and the wrist ran away into the speed guard, or the controller went silent), or the
/// script's watchdog stopping the arm while the bridge was still writing (a stall longer than
/// `MISS_LIMIT`). The ramp invariants are asserted on every run, disturbed or not.
fn disturbance(dir: &Path, expected: &str, fraction: f64, ramp_cycles: f64) -> Option<String> {
    let e = json(&dir.join("bridge.json"))["envelope"].clone();
    let c = check_ramps(dir, fraction, ramp_cycles);
    eprintln!("{c:?}");
    assert!(c.worst_ratio <= 1.0 + 1e-9, "a ramp step exceeded the slope: {c:?}");
    assert!(c.clamp_ratio <= 1.0 + 1e-12, "a torque above F x rated reached the arm: {c:?}");
    if e["stop_reason"] != expected {
        return Some(format!("stopped by {}, not {expected}", e["stop_message"]));
    }
    if c.stopped_while_writing {
        return Some("the script's watchdog stopped the arm while the bridge was still writing".into());
    }
    None
}

/// A CSV file as rows of name → field.
fn csv(p: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    lines.map(|l| head.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

fn f(r: &HashMap<String, String>, k: &str) -> f64 {
    r[k].parse().unwrap_or_else(|_| panic!("{k} = '{}'", r[k]))
}

fn dtq(r: &HashMap<String, String>) -> [f64; 6] {
    std::array::from_fn(|j| f(r, &format!("dtq{}", j + 1)))
}

/// plant --rtde (with a trace) and a controller, on a fresh address and prefix.
struct Rig {
    dir: std::path::PathBuf,
    addr: String,
    pre: String,
    plant: Proc,
    ctrl: Proc,
}

fn rig(tag: &str, ip: &str, plant_extra: &[&str]) -> Rig {
    let dir = tmpdir(tag);
    let addr = format!("{ip}:{}", free_port(ip));
    let pre = prefix(tag);
    let plant = Proc::spawn(
        "plant",
        Command::new(bin("plant"))
            .args(["--rtde", &addr, "--no-rt", "--no-pin", "--quiet", "--miss-limit", MISS_LIMIT])
            .args(plant_extra)
            .arg("--trace")
            .arg(dir.join("trace.csv"))
            .arg("--summary")
            .arg(dir.join("plant.json")),
        &dir,
        false,
    );
    wait_listening(&addr, Duration::from_secs(20));
    let ctrl = Proc::spawn(
        "controller",
        Command::new(bin("controller")).args(["--prefix", &pre, "--period-ns", "2000000", "--no-rt", "--no-pin", "--quiet"]).arg("--summary").arg(dir.join("controller.json")),
        &dir,
        false,
    );
    Rig { dir, addr, pre, plant, ctrl }
}

impl Rig {
    fn bridge(&self, extra: &[&str]) -> Proc {
        Proc::spawn(
            "bridge",
            Command::new(bin("rbfst"))
                .args(["rtde-bridge", "--robot", &self.addr, "--prefix", &self.pre, "--no-rt"])
                .args(if extra.contains(&"--controller-timeout") { &[][..] } else { &["--controller-timeout", CONTROLLER_TIMEOUT][..] })
                .args(extra)
                .arg("--summary")
                .arg(self.dir.join("bridge.json"))
                .arg("--torque-log")
                .arg(self.dir.join("torques.csv")),
            &self.dir,
            false,
        )
    }
}

/// What the emulator's trace shows of the bridge's ramps.
#[derive(Debug)]
struct RampCheck {
    /// Applied-torque steps checked against the slope (ticks whose registers came from a ramp).
    steps_checked: usize,
    /// Ramp writes whose predecessor in the trace was an unapplied tracking write.
    steps_unchecked: usize,
    /// Largest step / (slope × ticks between the answered states), over joints.
    worst_ratio: f64,
    /// Largest |dtq_j| / slope_j reached in the ramp in: how far the ramp went.
    ramp_in_height: f64,
    /// The first torque-control tick's |dtq_j| / slope_j (0 or 1 step from the hold).
    first_step: f64,
    /// dtq of the last torque-control tick before the script's stop.
    last_torque: Option<[f64; 6]>,
    /// Ticks in torque control, ticks stopping or holding after it.
    torque_ticks: usize,
    stopped_after: usize,
    /// Largest |dtq_j| / (F × rated_j) anywhere.
    clamp_ratio: f64,
    /// Input packages kept arriving after the script's first stop.
    stopped_while_writing: bool,
}

/// Joins the emulator's trace (per robot tick: the applied registers and the tick of the
/// state they answer) with the bridge's torque log (per answered state: the phase that
/// computed the torque), and measures every step made by a ramp.
fn check_ramps(dir: &Path, fraction: f64, ramp_cycles: f64) -> RampCheck {
    let trace = csv(&dir.join("trace.csv"));
    let log = csv(&dir.join("torques.csv"));
    // Robot tick of the state answered → the phase that computed the torque written for it.
    let phase: HashMap<i64, String> = log.iter().filter(|r| r["written"] == "1").map(|r| ((f(r, "timestamp") / PERIOD_S).round() as i64, r["phase"].clone())).collect();
    let is_ramp = |t: i64| matches!(phase.get(&t).map(String::as_str), Some("ramp_in" | "ramp_out"));
    let slope: [f64; 6] = std::array::from_fn(|j| fraction * RATED_NM[j] / ramp_cycles);
    let mut c = RampCheck {
        steps_checked: 0,
        steps_unchecked: 0,
        worst_ratio: 0.0,
        ramp_in_height: 0.0,
        first_step: f64::NAN,
        last_torque: None,
        torque_ticks: 0,
        stopped_after: 0,
        clamp_ratio: 0.0,
        stopped_while_writing: false,
    };
    let inputs_at_end = trace.last().map_or(0.0, |r| f(r, "input_packages"));
    let mut prev: Option<([f64; 6], i64)> = None;
    for r in &trace {
        let mode = &r["mode"];
        if mode != "1" {
            if c.torque_ticks > 0 && (mode == "2" || mode == "3") {
                if c.stopped_after == 0 {
                    c.stopped_while_writing = f(r, "input_packages") < inputs_at_end;
                }
                c.stopped_after += 1;
            }
            // Before torque control the arm is held: the previous "applied" torque is 0.
            prev = if mode == "0" { Some(([0.0; 6], -1)) } else { None };
            continue;
        }
        let d = dtq(r);
        let echo: i64 = r["echo_tick"].parse().unwrap();
        if c.torque_ticks == 0 {
            c.first_step = (0..6).map(|j| d[j].abs() / slope[j]).fold(0.0, f64::max);
        }
        c.torque_ticks += 1;
        c.last_torque = Some(d);
        c.clamp_ratio = (0..6).map(|j| d[j].abs() / (fraction * RATED_NM[j])).fold(c.clamp_ratio, f64::max);
        let ph = phase.get(&echo).map(String::as_str);
        if ph == Some("ramp_in") {
            c.ramp_in_height = (0..6).map(|j| d[j].abs() / slope[j]).fold(c.ramp_in_height, f64::max);
        }
        // A pair is checked when every write between the two applied ones came from a ramp
        // (a tracking write the emulator never applied, being late, is not the ramp's step).
        let ramp_between = |pe: i64| pe < 0 || (pe + 1..=echo).all(|t| is_ramp(t) || !phase.contains_key(&t));
        if let (Some((pd, pe)), true) = (prev, is_ramp(echo)) {
            if !ramp_between(pe) {
                c.steps_unchecked += 1;
                prev = Some((d, echo));
                continue;
            }
            let ticks = if pe >= 0 { (echo - pe).max(1) } else { 1 } as f64;
            for j in 0..6 {
                c.worst_ratio = c.worst_ratio.max((d[j] - pd[j]).abs() / (slope[j] * ticks));
            }
            c.steps_checked += 1;
        }
        prev = Some((d, echo));
    }
    c
}

/// Soft start from the hold and soft stop at `--duration`, both slope-bounded in the
/// emulator's trace; torques within F × rated; the stop is complete (torque 0) before the
/// script's watchdog stops the arm.
#[test]
fn soft_start_and_soft_stop_at_the_end_of_the_run_are_slope_bounded() {
    with_retries("ramps", |a| {
        let mut rig = rig(&format!("ramps{a}"), "127.0.0.11", &["--duration", "3.5", "--handshake-timeout", "60"]);
        let mut bridge = rig.bridge(&["--max-torque-fraction", "0.3", "--duration", "2"]);
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the bridge did not end after --duration");
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        if let Some(why) = disturbance(&rig.dir, "end_of_run", 0.3, 100.0) {
            return Err(why);
        }
        assert!(bs.success(), "bridge: {bs}\n{}", bridge.log_text());
        let ps = rig.plant.wait_for(Duration::from_secs(120)).expect("plant still running");
        assert!(ps.success(), "plant: {ps}\n{}", rig.plant.log_text());
        let cs = rig.ctrl.wait_for(Duration::from_secs(10)).expect("controller did not end after END_OF_RUN");
        assert!(cs.success());
        let log = bridge.log_text();
        assert!(log.contains("soft start done") && log.contains("STOP: --duration reached") && log.contains("torque at zero after the ramp out"), "{log}");

        let b = json(&rig.dir.join("bridge.json"));
        let e = &b["envelope"];
        assert_eq!(e["stop_reason"], "end_of_run", "{e}");
        assert_eq!(e["failed"], false);
        assert_eq!(e["phase"], "stopped");
        assert_eq!((e["ramp_ins"].as_u64(), e["ramp_outs"].as_u64()), (Some(1), Some(1)), "{e}");
        assert_eq!(e["limits"]["ramp_cycles"], 100, "200 ms at 2 ms");
        assert!(e["ramp_out_cycles"].as_u64().unwrap() >= 100, "{e}");
        for j in 0..6 {
            let slope = e["limits"]["step_nm"][j].as_f64().unwrap();
            assert!((slope - 0.3 * RATED_NM[j] / 100.0).abs() < 1e-12);
            assert!(e["max_ramp_step_nm"][j].as_f64().unwrap() <= slope * (1.0 + 1e-9), "the bridge's own record: {e}");
        }
        let c = check_ramps(&rig.dir, 0.3, 100.0);
        eprintln!("{c:?}");
        // Both ramps (100 writes each at least) were seen in the trace, every step within the slope.
        assert!(c.steps_checked >= 150, "{c:?}");
        assert!(c.worst_ratio <= 1.0 + 1e-9, "a ramp step exceeded the slope: {c:?}");
        assert!(c.ramp_in_height >= 10.0, "the ramp in went somewhere (≥ 10 slopes): {c:?}");
        assert!(c.first_step <= 1.0 + 1e-9, "the first torque is one step from the hold: {c:?}");
        assert!(c.clamp_ratio <= 1.0 + 1e-12, "a torque above 0.3 x rated reached the arm: {c:?}");
        assert_eq!(c.last_torque, Some([0.0; 6]), "the ramp out ends at 0 before the watchdog stops: {c:?}");
        assert!(c.stopped_after >= 1, "the script then stopped the arm: {c:?}");
        let p = json(&rig.dir.join("plant.json"));
        assert!(p["faults"]["safe_stops"].as_u64().unwrap() >= 1, "the watchdog stop after the ramp out: {}", p["faults"]);
        assert_eq!(p["rtde"]["input_packages"].as_u64(), b["counters"]["torques_written"].as_u64());
        Ok(())
    });
}

/// SIGTERM mid-motion: the bridge ramps to zero while the watchdog keeps moving, then exits 0.
#[test]
fn sigterm_ramps_the_torque_to_zero_before_the_watchdog_stops() {
    with_retries("sigterm", |a| {
        let mut rig = rig(&format!("sigterm{a}"), "127.0.0.12", &["--duration", "4", "--handshake-timeout", "60"]);
        let mut bridge = rig.bridge(&["--max-torque-fraction", "0.5", "--ramp-ms", "100"]);
        wait_log(&bridge, "soft start done", Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(1500));
        let bs = bridge.terminate(Duration::from_secs(20)).unwrap();
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        let _ = rig.ctrl.wait_for(Duration::from_secs(10));
        if let Some(why) = disturbance(&rig.dir, "signal", 0.5, 50.0) {
            return Err(why);
        }
        assert!(bs.success(), "bridge: {bs}\n{}", bridge.log_text());
        let log = bridge.log_text();
        assert!(log.contains("STOP: stopped by signal: ramping the torque to zero over 100 ms"), "{log}");
        let e = &json(&rig.dir.join("bridge.json"))["envelope"];
        assert_eq!(e["stop_reason"], "signal", "{e}");
        assert_eq!(e["limits"]["ramp_cycles"], 50);
        assert!(e["ramp_out_cycles"].as_u64().unwrap() >= 50, "{e}");
        let c = check_ramps(&rig.dir, 0.5, 50.0);
        eprintln!("{c:?}");
        assert!(c.steps_checked >= 75, "{c:?}");
        assert!(c.worst_ratio <= 1.0 + 1e-9, "{c:?}");
        // Negative control: measured against a ramp twice as long, the same trace breaks the
        // bound (the ramps ride their slope: the controller's torque moves faster than they do).
        let steeper = check_ramps(&rig.dir, 0.5, 100.0);
        assert!(steeper.worst_ratio > 1.5, "the check cannot tell a 100 ms ramp from a 200 ms one: {steeper:?}");
        assert_eq!(c.last_torque, Some([0.0; 6]), "{c:?}");
        assert!(c.stopped_after >= 1, "{c:?}");
        Ok(())
    });
}

/// `--max-joint-speed` below the motion's speed: the guard names the joint and its speed,
/// ramps to zero (slope-bounded), the bridge stops sending and exits non-zero.
#[test]
fn the_speed_guard_names_the_joint_and_ramps_to_zero() {
    with_retries("speed", |a| {
        let mut rig = rig(&format!("speed{a}"), "127.0.0.13", &["--duration", "4", "--handshake-timeout", "60"]);
        let mut bridge = rig.bridge(&["--max-joint-speed", "0.1"]);
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the bridge did not stop after the guard fired");
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        if let Some(why) = disturbance(&rig.dir, "joint_speed", 1.0, 100.0) {
            return Err(why);
        }
        assert!(!bs.success(), "a guard stop is a failed run:\n{}", bridge.log_text());
        let log = bridge.log_text();
        let line = log.lines().find(|l| l.contains("STOP: joint J")).unwrap_or_else(|| panic!("no guard message:\n{log}"));
        assert!(line.contains("exceeds --max-joint-speed 0.1000 rad/s") && line.contains("ramping the torque to zero"), "{line}");
        let value: f64 = line.split("speed ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        assert!(value.abs() > 0.1, "{line}");
        assert!(log.contains("the bridge stopped the torques: joint J"), "the exit names it too:\n{log}");
        let e = &json(&rig.dir.join("bridge.json"))["envelope"];
        assert_eq!((e["stop_reason"].as_str(), e["failed"].as_bool()), (Some("joint_speed"), Some(true)), "{e}");
        assert!(e["guard_fired"]["joint_speed"].as_u64().unwrap() >= 1);
        let c = check_ramps(&rig.dir, 1.0, 100.0);
        eprintln!("{c:?}");
        assert!(c.worst_ratio <= 1.0 + 1e-9, "{c:?}");
        assert_eq!(c.last_torque, Some([0.0; 6]), "{c:?}");
        assert!(c.stopped_after >= 1, "the watchdog stopped the arm after the bridge stopped sending: {c:?}");
        // Nothing was written after the ramp out: the emulator's input count stops there.
        let trace = csv(&rig.dir.join("trace.csv"));
        let last_in = trace.last().map(|r| f(r, "input_packages")).unwrap();
        let written = json(&rig.dir.join("bridge.json"))["counters"]["torques_written"].as_f64().unwrap();
        assert_eq!(last_in, written);
        Ok(())
    });
}

/// A box of ±3 cm around tool0's start: the motion leaves it, the guard names the coordinate.
#[test]
fn the_workspace_guard_names_the_coordinate_and_ramps_to_zero() {
    let q0 = Q0;
    let m = rbfst_controller::Model::ur10();
    let mut ws = rbfst_controller::Workspace::new();
    let p = rbfst_tools::envelope::tool0_in_base(&m, &mut ws, &q0);
    let b = format!("{},{},{},{},{},{}", p[0] - 0.03, p[1] - 0.03, p[2] - 0.03, p[0] + 0.03, p[1] + 0.03, p[2] + 0.03);
    with_retries("box", |a| {
        let mut rig = rig(&format!("box{a}"), "127.0.0.14", &["--duration", "5", "--handshake-timeout", "60"]);
        let mut bridge = rig.bridge(&["--workspace-box", &b, "--max-torque-fraction", "0.5"]);
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the bridge did not stop after the guard fired");
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        if let Some(why) = disturbance(&rig.dir, "workspace", 0.5, 100.0) {
            return Err(why);
        }
        assert!(!bs.success(), "{}", bridge.log_text());
        let log = bridge.log_text();
        let line = log.lines().find(|l| l.contains("STOP: tool0 ")).unwrap_or_else(|| panic!("no guard message:\n{log}"));
        assert!(line.contains("is outside --workspace-box") && line.contains("(UR Base frame)"), "{line}");
        let e = &json(&rig.dir.join("bridge.json"))["envelope"];
        assert_eq!(e["stop_reason"], "workspace", "{e}");
        assert!(e["ramp_outs"].as_u64() == Some(1), "it tripped during the motion, with a ramp out: {e}");
        let c = check_ramps(&rig.dir, 0.5, 100.0);
        assert!(c.worst_ratio <= 1.0 + 1e-9, "{c:?}");
        assert_eq!(c.last_torque, Some([0.0; 6]), "{c:?}");
        Ok(())
    });
}

/// `--dry-run`: the registers are never written (the emulator receives no input package and
/// never leaves its hold), the summary says what would have been sent, and a guard that
/// would fire on every state (a box the arm is not in) is counted, not acted on.
#[test]
fn a_dry_run_writes_nothing_and_reports_what_it_would_have_sent() {
    with_retries("dry", |a| {
        let mut rig = rig(&format!("dry{a}"), "127.0.0.15", &["--handshake-timeout", "600"]);
        let mut bridge = rig.bridge(&["--dry-run", "--max-torque-fraction", "0.3", "--duration", "2", "--workspace-box", "-2,-2,-1,2,2,0.2"]);
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the dry run did not end");
        let reason = json(&rig.dir.join("bridge.json"))["envelope"]["stop_reason"].clone();
        if reason == "controller_lost" {
            return Err("the controller went silent (a stall)".into());
        }
        assert!(bs.success(), "{}", bridge.log_text());
        // Still waiting for torque control (nothing wrote the watchdog): stopped by SIGTERM.
        assert!(rig.plant.child.try_wait().unwrap().is_none(), "{}", rig.plant.log_text());
        rig.plant.terminate(Duration::from_secs(20));
        let log = bridge.log_text();
        assert!(log.contains("DRY RUN: registers 24..29 and input_int_register_24 checked free"), "{log}");
        assert!(log.contains("DRY RUN: a guard would have fired: tool0 z = "), "{log}");

        let p = json(&rig.dir.join("plant.json"));
        assert_eq!(p["rtde"]["input_packages"], 0, "the registers were written: {}", p["rtde"]);
        for r in csv(&rig.dir.join("trace.csv")) {
            assert_eq!(r["mode"], "0", "the program left its hold: {r:?}");
            assert_eq!(dtq(&r), [0.0; 6]);
        }
        let b = json(&rig.dir.join("bridge.json"));
        let (c, e) = (&b["counters"], &b["envelope"]);
        assert_eq!((b["dry_run"].as_bool(), b["torque_mode"].as_bool()), (Some(true), Some(false)));
        assert_eq!(c["torques_written"], 0);
        let would = c["would_write"].as_u64().unwrap();
        // Every cycle of both ramps and of the tracking in between (packages the bridge skipped
        // while stalled are not cycles).
        let k = |key: &str| e[key].as_u64().unwrap();
        assert_eq!(would, k("ramp_in_cycles") + k("track_cycles") + k("ramp_out_cycles"), "{e}");
        assert!(k("ramp_in_cycles") >= 100 && k("ramp_out_cycles") >= 100, "{e}");
        assert_eq!(e["would_write"].as_u64(), Some(would));
        assert_eq!(e["guard_fired"]["workspace"], c["states_published"], "every state is outside the box: {e}");
        assert_eq!(e["stop_reason"], "end_of_run");
        let peak: Vec<f64> = (0..6).map(|j| e["peak_torque_nm"][j].as_f64().unwrap()).collect();
        assert!(peak.iter().any(|x| *x > 0.1), "the controller's torques were computed: {e}");
        for j in 0..6 {
            assert!(peak[j] <= 0.3 * RATED_NM[j] + 1e-9, "{e}");
            assert!(e["clamps"][j].is_u64());
        }
        // The torque log holds what would have been written, cycle by cycle.
        let tl = csv(&rig.dir.join("torques.csv"));
        assert_eq!(tl.iter().filter(|r| !r["tau1"].is_empty()).count() as u64, would);
        assert!(tl.iter().all(|r| r["written"] == "0"));
        eprintln!("dry run: would write {would}, peak {peak:?} N m, clamps {}, box fired {}", e["clamps"], e["guard_fired"]["workspace"]);
        Ok(())
    });
}

/// Bad envelope flags: a non-zero exit naming the flag, the value and the accepted range,
/// before anything connects; `--help` documents every new flag.
#[test]
fn envelope_flags_are_validated_at_the_edge() {
    let cases: [(&[&str], &str); 7] = [
        (&["--controller-timeout", "0"], "--controller-timeout 0: accepted range 1 ..= 5000 cycles"),
        (&["--max-torque-fraction", "1.5"], "--max-torque-fraction 1.5: accepted range (0, 1]"),
        (&["--max-torque-fraction", "0"], "--max-torque-fraction 0: accepted range (0, 1]"),
        (&["--ramp-ms", "0"], "--ramp-ms 0: accepted range (0, 10000] ms"),
        (&["--max-joint-speed", "9"], "--max-joint-speed 9: J1 (base) speed 9: accepted range (0, 2.0944] rad/s"),
        (&["--workspace-box", "1,2,3"], "--workspace-box 1,2,3: 3 values: expected 6"),
        (&["--workspace-box", "0,0,0,-1,1,1"], "--workspace-box 0,0,0,-1,1,1: x range [0, -1]"),
    ];
    for (args, msg) in cases {
        let out = Command::new(bin("rbfst")).args(["rtde-bridge", "--robot", "127.0.0.1:9", "--handshake-timeout", "0", "--no-rt"]).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(err.contains(msg), "{args:?}: {err}");
    }
    let help = Command::new(bin("rbfst")).args(["rtde-bridge", "--help"]).output().unwrap();
    let h = String::from_utf8_lossy(&help.stdout);
    for flag in ["--max-torque-fraction", "--ramp-ms", "--max-joint-speed", "--workspace-box", "--dry-run", "--duration", "--torque-log", "--controller-timeout"] {
        assert!(h.contains(flag), "--help lacks {flag}");
    }
}

/// A protective stop (the emulator's safety_mode 3 mid-run): the bridge ramps its torque to
/// zero (slope-bounded, in its own torque log: the stopped robot ignores the registers), stops
/// sending and exits non-zero naming robot_mode and safety_mode.
#[test]
fn a_protective_stop_ramps_to_zero_and_ends_the_run() {
    with_retries("pstop", |a| {
        let mut rig = rig(&format!("pstop{a}"), "127.0.0.16", &["--duration", "4", "--handshake-timeout", "60", "--rtde-protective-stop-at", "1"]);
        let mut bridge = rig.bridge(&["--max-torque-fraction", "0.5"]);
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the bridge did not stop after the protective stop");
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        let reason = json(&rig.dir.join("bridge.json"))["envelope"]["stop_message"].clone();
        if json(&rig.dir.join("bridge.json"))["envelope"]["stop_reason"] != "robot_stopped" {
            return Err(format!("stopped by {reason} before the protective stop"));
        }
        assert!(!bs.success(), "{}", bridge.log_text());
        let log = bridge.log_text();
        assert!(log.contains("STOP: robot not running normally: robot_mode 7 (7 = RUNNING), safety_mode 3"), "{log}");
        assert!(log.contains("torque at zero after the ramp out"), "{log}");
        let e = &json(&rig.dir.join("bridge.json"))["envelope"];
        assert_eq!((e["stop_reason"].as_str(), e["failed"].as_bool()), (Some("robot_stopped"), Some(true)), "{e}");
        assert!(e["ramp_out_cycles"].as_u64().unwrap() >= 100, "{e}");
        // The bridge's own record of the ramp out: every written step within the slope, ending at 0.
        let slope: [f64; 6] = std::array::from_fn(|j| 0.5 * RATED_NM[j] / 100.0);
        let tl: Vec<_> = csv(&rig.dir.join("torques.csv")).into_iter().filter(|r| r["written"] == "1").collect();
        let mut prev: [f64; 6] = {
            let i = tl.iter().position(|r| r["phase"] == "ramp_out").expect("no ramp out in the torque log");
            std::array::from_fn(|j| f(&tl[i - 1], &format!("tau{}", j + 1)))
        };
        let mut n = 0;
        for r in tl.iter().skip_while(|r| r["phase"] != "ramp_out") {
            let w: [f64; 6] = std::array::from_fn(|j| f(r, &format!("tau{}", j + 1)));
            for j in 0..6 {
                assert!((w[j] - prev[j]).abs() <= slope[j] * (1.0 + 1e-9), "{r:?}");
            }
            prev = w;
            n += 1;
        }
        assert!(n >= 100 && prev == [0.0; 6], "{n} ramp-out writes, last {prev:?}");
        let trace = csv(&rig.dir.join("trace.csv"));
        assert!(trace.iter().any(|r| r["mode"] == "3"), "the emulated arm stopped and held");
        Ok(())
    });
}

/// The controller killed (SIGKILL) mid-motion: after `--controller-timeout` cycles without an
/// answer the bridge fades the last torque to zero, slope-bounded, before the script's
/// watchdog stops the arm, and exits non-zero.
#[test]
fn a_lost_controller_ramps_the_last_torque_to_zero() {
    with_retries("lost", |a| {
        let mut rig = rig(&format!("lost{a}"), "127.0.0.17", &["--duration", "4", "--handshake-timeout", "60"]);
        // 25 cycles (50 ms) here: the script holds the last torque meanwhile, and held much
        // longer it spins the light wrist up until the speed guard fires first.
        let mut bridge = rig.bridge(&["--max-torque-fraction", "0.5", "--controller-timeout", "25"]);
        wait_log(&bridge, "soft start done", Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(800));
        rig.ctrl.child.kill().unwrap();
        let bs = bridge.wait_for(Duration::from_secs(120)).expect("the bridge did not stop after losing the controller");
        let _ = rig.plant.wait_for(Duration::from_secs(120));
        if let Some(why) = disturbance(&rig.dir, "controller_lost", 0.5, 100.0) {
            return Err(why);
        }
        assert!(!bs.success(), "{}", bridge.log_text());
        let log = bridge.log_text();
        assert!(log.contains("STOP: controller lost: no torque for"), "{log}");
        let e = &json(&rig.dir.join("bridge.json"))["envelope"];
        assert_eq!(e["stop_reason"], "controller_lost", "{e}");
        assert!(e["ramp_out_cycles"].as_u64().unwrap() >= 100, "{e}");
        let c = check_ramps(&rig.dir, 0.5, 100.0);
        eprintln!("{c:?}");
        assert!(c.worst_ratio <= 1.0 + 1e-9, "{c:?}");
        assert_eq!(c.last_torque, Some([0.0; 6]), "{c:?}");
        assert!(c.stopped_after >= 1, "{c:?}");
        Ok(())
    });
}
