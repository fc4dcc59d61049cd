//! `plant --serial`: the real plant binary speaks the byte-link frames (rbfst-link) over a unix
//! socket to a controller peer written here, the firmware's f32 core on the host. In lockstep
//! the run equals `simulate_with` of the same f32 core to the bit; a flipped bit injected by the
//! plant is refused by the peer's CRC, answered with the safe torque, and the run completes.

use rbfst_controller::{ControllerKind, JointController, State, Trajectory};
use rbfst_link::{link_flags, robot_hash, Decoded, Decoder, Frame, Hello, TorqueFrame};
use rbfst_scenario::scenario::{tick_time_s, DesiredTrajectory};
use rbfst_tests::{bin, json, tmp};
use rbfst_tools::sim::{f32_controller, reference_f32, simulate_with, F32Core, SimConfig};
use rbfst_wire::samples::{state_flags, torque_flags};
use std::io::{Read, Write};
use std::os::unix::net::UnixListener;
use std::process::Command;
use std::time::{Duration, Instant};

const PERIOD_NS: u64 = 1_000_000;
const LOCKSTEP: &[&str] = &["--lockstep", "--duration", "0.2"];

/// The scenario both sides run: the paper's, 0.2 s of the quintic.
fn scenario() -> SimConfig {
    let mut cfg = SimConfig::paper(ControllerKind::RbfStsmc, DesiredTrajectory::from_name("quintic").unwrap());
    cfg.duration_s = Some(0.2);
    cfg
}

/// What the peer saw.
#[derive(Debug, Default)]
struct PeerReport {
    answered: u64,
    crc_errors: u32,
    safe_answers: u64,
    /// State frames whose seq was not the previous one's + 1 (frames lost on the way).
    seq_gaps: u64,
    ended: bool,
}

/// Accepts the plant's connection (within 30 s), sends the hello, then answers every state
/// frame with the f32 core and every frame its CRC refuses with the safe torque for the seq it
/// expected next, until the END_OF_RUN state.
fn peer(listener: UnixListener, hello: Hello) -> std::thread::JoinHandle<PeerReport> {
    std::thread::spawn(move || {
        listener.set_nonblocking(true).unwrap();
        let end = Instant::now() + Duration::from_secs(30);
        let mut sock = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(_) if Instant::now() < end => std::thread::sleep(Duration::from_millis(5)),
                Err(_) => return PeerReport::default(),
            }
        };
        sock.set_nonblocking(false).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
        // The core is ready before the hello, as the firmware's is.
        let cfg = scenario();
        let mut core = f32_controller(&cfg).unwrap();
        sock.write_all(&hello.encode()).unwrap();
        let (mut dec, mut rep, mut last) = (Decoder::new(), PeerReport::default(), (0u32, 0u32));
        let mut buf = [0u8; 256];
        while !rep.ended {
            let n = match sock.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            };
            let mut answers: Vec<TorqueFrame> = Vec::new();
            dec.push_all(&buf[..n], &mut |d| match d {
                Decoded::Frame(Frame::State(s)) if s.flags & state_flags::END_OF_RUN != 0 => rep.ended = true,
                Decoded::Frame(Frame::State(s)) => {
                    let t = tick_time_s(u64::from(s.tick), PERIOD_NS);
                    let state = State { q: s.q.into(), qd: s.qd.into() };
                    if rep.answered + rep.safe_answers > 0 && s.seq != last.0 + 1 {
                        rep.seq_gaps += 1;
                    }
                    if rep.answered + rep.safe_answers == 0 {
                        core.activate(t as f32, &state);
                    }
                    let o = core.step(t as f32, &state, &reference_f32(&cfg.trajectory.sample(t)));
                    answers.push(TorqueFrame { seq: s.seq, tick: s.tick, tau: o.tau.into(), s: o.report.s.into(), weight_norm: o.report.weight_norm, flags: o.report.flags, work_ticks: 1000 });
                    last = (s.seq, s.tick);
                    rep.answered += 1;
                }
                Decoded::Frame(_) => {}
                Decoded::CrcError => {
                    last = (last.0 + 1, last.1 + 1);
                    let flags = torque_flags::SAFE_TORQUE | link_flags::BAD_FRAME;
                    answers.push(TorqueFrame { seq: last.0, tick: last.1, tau: [0.0; 6], s: [0.0; 6], weight_norm: 0.0, flags, work_ticks: 0 });
                    rep.safe_answers += 1;
                }
            });
            for a in &answers {
                sock.write_all(&a.encode()).unwrap();
            }
        }
        rep.crc_errors = dec.stats().crc_errors;
        rep
    })
}

fn ur10_hello() -> Hello {
    Hello { robot_hash: robot_hash("ur10"), nodes: 120, period_ns: PERIOD_NS as u32, firmware_flags: 0 }
}

/// Runs `plant --serial unix:SOCK ARGS` against the peer; returns its exit code, stderr,
/// summary and the peer's report.
fn serial_run(tag: &str, args: &[&str], hello: Hello) -> (i32, String, Option<serde_json::Value>, PeerReport) {
    // One run at a time: the real-time one must not share the 2 cores with another's sim.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (sock, summary) = (tmp(&format!("{tag}.sock")), tmp(&format!("{tag}.json")));
    let _ = std::fs::remove_file(&sock);
    let _ = std::fs::remove_file(&summary);
    let listener = UnixListener::bind(&sock).unwrap();
    let p = peer(listener, hello);
    let spec = format!("unix:{}", sock.display());
    let o = Command::new(bin("plant")).args(["--serial", &spec, "--no-rt", "--quiet", "--summary"]).arg(&summary).args(args).output().expect("plant runs");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let rep = p.join().expect("the peer ran");
    let s = summary.exists().then(|| json(&summary));
    (o.status.code().unwrap_or(-1), err, s, rep)
}

/// In lockstep the plant over the byte link equals the one-process sim with the same f32 core
/// to the last bit: the f32 casts at the link are the core's own, and nothing else is added.
#[test]
fn lockstep_over_the_serial_link_equals_the_f32_sim_bit_for_bit() {
    let (code, err, s, rep) = serial_run("serial_lockstep", LOCKSTEP, ur10_hello());
    assert_eq!(code, 0, "plant --serial failed:\n{err}");
    let s = s.expect("summary written");
    assert_eq!(s["wait"], "serial");
    assert_eq!(s["cycles"], 201);
    assert_eq!(s["answered"], s["cycles"], "every state answered");
    assert_eq!(s["deadline_misses"], 0);
    let link = &s["link"];
    assert_eq!((link["crc_errors"].as_u64(), link["hellos"].as_u64(), link["tx_dropped"].as_u64()), (Some(0), Some(1), Some(0)), "{link}");
    // 201 states and the end of the run.
    assert_eq!((link["frames_sent"].as_u64(), link["torques_received"].as_u64()), (Some(202), Some(201)), "{link}");
    assert!(link["path"].as_str().is_some_and(|p| p.starts_with("unix:")));
    assert_eq!((rep.answered, rep.crc_errors, rep.ended), (201, 0, true), "{rep:?}");
    // compute = work ticks x 40 ns (the board's 25 MHz SysTick): 1000 ticks = 40 µs.
    assert_eq!(s["compute_us"]["p50"].as_f64().map(|x| x.round()), Some(40.0), "{}", s["compute_us"]);

    let cfg = scenario();
    let sim = simulate_with(&cfg, &mut F32Core(f32_controller(&cfg).unwrap()), false);
    assert_eq!(sim.plant_failures, 0);
    let serde_json::Value::Object(report) = serde_json::to_value(&sim.report).unwrap() else { panic!("report is an object") };
    assert!(report.contains_key("joints") && report.contains_key("ee_max_error_m"), "{report:?}");
    for (k, v) in &report {
        assert_eq!(&s[k.as_str()], v, "'{k}': plant --serial {} vs sim {v}", s[k.as_str()]);
    }
}

/// A bit flipped by the plant: the peer's CRC refuses the frame (counted there), it answers
/// the safe torque for the seq it expected, the plant counts that as the answer and the run
/// completes and tracks.
#[test]
fn a_flipped_bit_is_refused_by_the_crc_and_the_run_completes() {
    let (code, err, s, rep) = serial_run("serial_flip", &[LOCKSTEP, &["--link-fault", "flip@0.05"]].concat(), ur10_hello());
    assert_eq!(code, 0, "plant --serial --link-fault flip@0.05 failed:\n{err}");
    let s = s.expect("summary written");
    assert_eq!((rep.crc_errors, rep.safe_answers, rep.answered), (1, 1, 200), "{rep:?}");
    assert_eq!(s["link"]["flips_injected"], 1);
    assert_eq!(s["link"]["crc_errors"], 0, "the torques came back clean");
    assert_eq!(s["answered"], s["cycles"], "the safe answer counts as the answer");
    assert_eq!(s["faults"]["safe_stops"], 0);
    let rmse = s["joints"]["rmse"].as_array().expect("joints.rmse").iter().map(|r| r.as_f64().unwrap_or(f64::NAN)).fold(0.0, f64::max);
    assert!(rmse.is_finite() && rmse < 0.05, "tracks after the fault: rmse {}", s["joints"]["rmse"]);
}

/// A hello of another arm is refused before the run, naming the field, its value and the
/// expected one.
#[test]
fn a_hello_of_another_arm_is_refused() {
    let hello = Hello { robot_hash: robot_hash("ur5e"), ..ur10_hello() };
    let (code, err, s, rep) = serial_run("serial_wrong_arm", LOCKSTEP, hello);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("robot_hash = 0x") && err.contains(&format!("expected 0x{:08x}", robot_hash("ur10"))) && err.contains("\"ur10\""), "{err}");
    assert!(s.is_none() && rep.answered == 0);
    let (code, err, _, _) = serial_run("serial_wrong_period", LOCKSTEP, Hello { period_ns: 2_000_000, ..ur10_hello() });
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("period_ns = 2000000, expected 1000000"), "{err}");
}

/// In real time, a dropped frame and 50 ms of silence: the peer sees the seq gaps, the plant's
/// supervisor counts the unanswered states as misses, enters the safe state during the silence,
/// leaves it when the answers come back, and the run completes and tracks.
#[test]
fn a_dropped_frame_and_a_silence_are_misses_and_the_plant_recovers() {
    let args = ["--duration", "0.4", "--link-fault", "drop@0.1", "--link-fault", "silence@0.2"];
    let (code, err, s, rep) = serial_run("serial_drop_silence", &args, ur10_hello());
    assert_eq!(code, 0, "plant --serial with drop and silence failed:\n{err}");
    let s = s.expect("summary written");
    let link = &s["link"];
    assert_eq!((link["drops_injected"].as_u64(), link["silenced_ticks"].as_u64()), (Some(1), Some(50)), "{link}");
    assert!(rep.seq_gaps >= 2 && rep.ended, "the peer saw the lost frames: {rep:?}");
    let misses = s["deadline_misses"].as_u64().unwrap_or(0);
    eprintln!("drop + silence: misses {misses}, answered {}, faults {}, latency {}", s["answered"], s["faults"], s["latency_us"]);
    assert!(misses >= 51, "1 dropped + 50 silenced states unanswered, {misses} misses");
    assert!(s["faults"]["safe_stops"].as_u64().is_some_and(|n| n >= 1), "the silence (50 > K = 10 periods) makes the safe state: {}", s["faults"]);
    assert!(err.contains("torques resumed"), "the safe state is left when the answers come back:\n{err}");
    // At most 401 - 51 = 350; a loaded machine (no real-time priority here) answers some late.
    assert!(s["answered"].as_u64().is_some_and(|n| n >= 150), "answered {}", s["answered"]);
    let rmse = s["joints"]["rmse"].as_array().expect("joints.rmse").iter().map(|r| r.as_f64().unwrap_or(f64::NAN)).fold(0.0, f64::max);
    assert!(rmse.is_finite() && rmse < 0.05, "tracks after the faults: rmse {}", s["joints"]["rmse"]);
}

/// A controller that closes the link in lockstep ends the run at once (not after the 10 s
/// lockstep timeout), with a non-zero exit naming it.
#[test]
fn a_controller_that_closes_the_link_ends_the_lockstep_run() {
    let sock = tmp("serial_closed.sock");
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock).unwrap();
    let peer = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        s.write_all(&ur10_hello().encode()).unwrap();
        let mut buf = [0u8; 64];
        let _ = s.read(&mut buf);
        // Closed here, the first state unanswered.
    });
    let t0 = Instant::now();
    let o = Command::new(bin("plant")).args(["--no-rt", "--quiet", "--lockstep", "--duration", "0.2", "--serial"]).arg(format!("unix:{}", sock.display())).output().expect("plant runs");
    peer.join().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("the controller exited before answering a state"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(5), "ended after {:?}", t0.elapsed());
}
