//! Conformance of `plant --rtde` with a client we did not write: ur_rtde's
//! `RTDEReceiveInterface` (PyPI `ur-rtde`), which always connects to port 30004, so each test
//! binds its own loopback address (127.0.0.2, 127.0.0.3). The values it reads are compared
//! bit for bit with the plant's own trace.
//!
//! ur_rtde is taken from `python3` if it imports there, else installed once with
//! `pip install --target` under target/tmp. The tests skip, saying why, only when that
//! install is impossible on this machine (no pip, no PyPI).

mod rtde_support;

use rtde_support::*;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

/// The ur_rtde version installed when python3 lacks it (a manylinux wheel).
const UR_RTDE: &str = "ur-rtde==1.6.5";

/// (python3, PYTHONPATH to add) with `import rtde_receive` working, or why not.
fn ur_rtde_python() -> Result<(String, Option<PathBuf>), String> {
    static PY: OnceLock<Result<(String, Option<PathBuf>), String>> = OnceLock::new();
    PY.get_or_init(|| {
        let python = std::env::var("RBFST_PYTHON").unwrap_or_else(|_| "python3".into());
        let imports = |path: Option<&PathBuf>| {
            let mut c = Command::new(&python);
            c.args(["-c", "import rtde_receive"]);
            if let Some(p) = path {
                c.env("PYTHONPATH", p);
            }
            c.output().map(|o| o.status.success()).unwrap_or(false)
        };
        if Command::new(&python).arg("--version").output().is_err() {
            return Err(format!("{python} not found"));
        }
        if imports(None) {
            return Ok((python, None));
        }
        let target = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ur-rtde-1.6.5");
        if imports(Some(&target)) {
            return Ok((python, Some(target)));
        }
        eprintln!("installing {UR_RTDE} from PyPI into {}", target.display());
        let out = Command::new(&python)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "--no-input", "--target"])
            .arg(&target)
            .arg(UR_RTDE)
            .output()
            .map_err(|e| format!("{python} -m pip: {e}"))?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = err.lines().rev().take(6).collect();
            return Err(format!("pip install {UR_RTDE} failed: {}", tail.into_iter().rev().collect::<Vec<_>>().join(" | ")));
        }
        if imports(Some(&target)) {
            Ok((python, Some(target)))
        } else {
            Err(format!("{UR_RTDE} installed into {} but `import rtde_receive` fails", target.display()))
        }
    })
    .clone()
}

macro_rules! python_or_skip {
    () => {
        match ur_rtde_python() {
            Ok(p) => p,
            Err(why) => {
                eprintln!("SKIPPED: ur_rtde unavailable on this machine: {why}");
                return;
            }
        }
    };
}

fn probe(py: &(String, Option<PathBuf>), host: &str, seconds: f64, out: &std::path::Path, variables: &str) -> Command {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python").join("ur_rtde_receive.py");
    let mut c = Command::new(&py.0);
    c.arg(script).arg(host).args(["--seconds", &seconds.to_string(), "--variables", variables]).arg("--out").arg(out);
    if let Some(p) = &py.1 {
        c.env("PYTHONPATH", p);
    }
    c
}

struct Sample {
    ts: f64,
    q: [f64; 6],
    qd: [f64; 6],
}

/// The probe's samples, exact: from the IEEE bits it writes beside the decimals.
fn samples(p: &std::path::Path) -> Vec<Sample> {
    let v = json(p);
    let f = |x: &serde_json::Value| f64::from_bits(x.as_u64().expect("bits"));
    let arr = |x: &serde_json::Value| -> [f64; 6] { std::array::from_fn(|i| f(&x[i])) };
    v["samples"].as_array().unwrap().iter().map(|s| &s["bits"]).map(|b| Sample { ts: f(&b["timestamp"]), q: arr(&b["actual_q"]), qd: arr(&b["actual_qd"]) }).collect()
}

/// Timestamps strictly increase by whole periods, and at least once by exactly one.
fn check_timestamps(s: &[Sample], period: f64) {
    let mut ones = 0;
    for w in s.windows(2) {
        let d = (w[1].ts - w[0].ts) / period;
        assert!(d > 0.5 && (d - d.round()).abs() < 1e-6, "timestamps {} -> {}: not a whole number of {period} s periods", w[0].ts, w[1].ts);
        if d.round() == 1.0 {
            ones += 1;
        }
    }
    assert!(ones > 0, "no two consecutive packages seen {period} s apart");
    eprintln!("{} samples, {ones} of {} steps exactly one period ({period} s)", s.len(), s.len() - 1);
}

/// `plant --rtde ADDR EXTRA...` writing its trace (`DIR/trace.csv`, returned) and summary
/// (`DIR/plant.json`), once it listens.
fn traced_plant(dir: &std::path::Path, addr: &str, extra: &[&str]) -> (Proc, PathBuf) {
    let trace = dir.join("trace.csv");
    let plant = Proc::spawn(
        "plant",
        Command::new(bin("plant"))
            .args(["--rtde", addr])
            .args(extra)
            .args(["--handshake-timeout", "120", "--no-rt", "--no-pin", "--quiet"])
            .arg("--trace")
            .arg(&trace)
            .arg("--summary")
            .arg(dir.join("plant.json")),
        dir,
        false,
    );
    wait_listening(addr, Duration::from_secs(20));
    (plant, trace)
}

#[test]
fn ur_rtde_receive_interface_reads_the_moving_plant() {
    let py = python_or_skip!();
    let dir = tmpdir("conf-e");
    let addr = "127.0.0.2:30004";
    let pre = prefix("conf_e");
    let (mut plant, trace) = traced_plant(&dir, addr, &["--duration", "2"]);
    let out = dir.join("ur_rtde.json");
    let mut probe = Proc::spawn("ur_rtde", &mut probe(&py, "127.0.0.2", 20.0, &out, "default"), &dir, true);
    let line = probe.wait_stdout_line("connected", Duration::from_secs(60));
    eprintln!("{line}");
    // Let ur_rtde see the arm at rest first, then drive it.
    std::thread::sleep(Duration::from_millis(500));
    let _ctrl = Proc::spawn("controller", Command::new(bin("controller")).args(["--prefix", &pre, "--period-ns", "2000000", "--no-rt", "--no-pin", "--quiet"]), &dir, false);
    let mut bridge = Proc::spawn("bridge", Command::new(bin("rbfst")).args(["rtde-bridge", "--robot", "127.0.0.2", "--prefix", &pre, "--no-rt", "--quiet"]), &dir, false);
    let ps = plant.wait_for(Duration::from_secs(120)).expect("plant still running after 120 s");
    assert!(ps.success(), "plant: {ps}\n{}\nbridge:\n{}", plant.log_text(), bridge.log_text());
    let pys = probe.wait_for(Duration::from_secs(30)).expect("ur_rtde probe still running");
    assert!(pys.success(), "ur_rtde probe: {pys}\n{}", probe.log_text());
    bridge.terminate(Duration::from_secs(5));

    let got = samples(&out);
    let tr = read_trace(&trace);
    assert!(got.len() >= 100, "only {} samples from ur_rtde", got.len());
    check_timestamps(&got, 0.002);
    // At rest at q0 before the bridge started, exactly.
    assert_eq!(got[0].q, Q0, "first actual_q");
    assert_eq!(got[0].qd, [0.0; 6], "first actual_qd");
    assert_eq!(tr[&0].1, Q0, "plant's q at tick 0");
    let mut moving = 0;
    for s in &got {
        let tick = (s.ts / 0.002).round() as u64;
        let (ts, q, qd) = tr.get(&tick).unwrap_or_else(|| panic!("timestamp {} (tick {tick}) not in the plant's trace", s.ts));
        assert_eq!(s.ts.to_bits(), ts.to_bits(), "timestamp of tick {tick}");
        assert_eq!(&s.q, q, "actual_q of tick {tick}");
        assert_eq!(&s.qd, qd, "actual_qd of tick {tick}");
        if s.q != Q0 {
            moving += 1;
        }
    }
    assert!(moving >= 50, "ur_rtde saw the arm move in only {moving} samples");
    let sum = json(&dir.join("plant.json"));
    assert!(sum["rtde"]["clients_accepted"].as_u64().unwrap() >= 2, "{sum}");
    eprintln!("{} ur_rtde samples equal the plant's state bit for bit ({moving} while moving)", got.len());
}

#[test]
fn cb3_streams_at_125_hz_and_the_bridge_refuses_torque() {
    let py = python_or_skip!();
    let dir = tmpdir("conf-cb3");
    let addr = "127.0.0.3:30004";
    let pre = prefix("conf_cb3");
    let (mut plant, trace) = traced_plant(&dir, addr, &["--rtde-model", "cb3"]);
    let out = dir.join("ur_rtde.json");
    let mut probe = Proc::spawn("ur_rtde", &mut probe(&py, "127.0.0.3", 1.5, &out, "timestamp,actual_q,actual_qd"), &dir, true);
    probe.wait_stdout_line("connected", Duration::from_secs(60));
    let bridge_json = dir.join("bridge.json");
    let mut bridge = Proc::spawn(
        "bridge",
        Command::new(bin("rbfst")).args(["rtde-bridge", "--robot", "127.0.0.3:30004", "--prefix", &pre, "--handshake-timeout", "0", "--no-rt"]).arg("--summary").arg(&bridge_json),
        &dir,
        false,
    );
    let pys = probe.wait_for(Duration::from_secs(60)).expect("ur_rtde probe still running");
    assert!(pys.success(), "ur_rtde probe: {pys}\n{}", probe.log_text());
    std::thread::sleep(Duration::from_millis(500));
    let bs = bridge.terminate(Duration::from_secs(5)).unwrap();
    assert!(bs.success(), "bridge: {bs}\n{}", bridge.log_text());
    plant.terminate(Duration::from_secs(5));

    let got = samples(&out);
    assert!(got.len() >= 20, "only {} samples", got.len());
    check_timestamps(&got, 0.008);
    let tr = read_trace(&trace);
    for s in &got {
        assert_eq!(s.q, Q0);
        let tick = (s.ts / 0.008).round() as u64;
        assert_eq!(tr[&tick].0.to_bits(), s.ts.to_bits());
    }
    let log = bridge.log_text();
    assert!(log.contains("Torque mode REFUSED") && log.contains("CB3"), "bridge log:\n{log}");
    let b = json(&bridge_json);
    assert_eq!(b["torque_mode"], false, "{b}");
    assert_eq!(b["period_ns"], 8_000_000, "{b}");
    assert_eq!(b["counters"]["torques_written"], 0, "{b}");
    assert!(b["counters"]["states_published"].as_u64().unwrap() >= 20, "{b}");
    let p = json(&dir.join("plant.json"));
    assert_eq!(p["rtde"]["input_packages"], 0, "{p}");
    assert_eq!(p["rtde"]["frequency_hz"], 125.0, "{p}");
}
