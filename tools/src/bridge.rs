//! The RTDE bridge (`rbfst rtde-bridge`): a UR controller on one side (RTDE over TCP, port
//! 30004), the rbfst controller process on the other (iceoryx2). Toward the controller the
//! bridge takes the plant's role ([`PlantEndpoint`]): it publishes the robot's state samples
//! and receives the torques.
//!
//! Per output package of the robot (500 Hz e-Series, 125 Hz CB3):
//!
//! 1. `timestamp, actual_q, actual_qd, robot_mode, safety_mode` → a state sample with
//!    `period_ns` = the robot's period and `tick = round((timestamp - t0) / period)`, t0 the
//!    first timestamp seen: the controller's time `tick * period` follows the robot's clock
//!    (its integrators take dt from it). `SAFE_STATE` is set while the robot is not RUNNING
//!    (robot_mode 7) or not in NORMAL safety mode (safety_mode 1).
//! 2. The torque answering that sample (waited for at most 80 % of a period) → minus the
//!    nominal gravity (`direct_torque` compensates gravity itself; `--gravity none` to send
//!    the controller's torque unchanged), clamped to the UR10's limits →
//!    `input_double_register_R..R+5`; the robot timestamp of the state answered →
//!    `R+6`; the controller's time of it → `R+7`; a counter incremented with every write →
//!    `input_int_register_W` (the watchdog of `ur/rbfst_direct_torque.script`).
//!
//! Torque mode needs `direct_torque`: e-Series with PolyScope >= 5.23, or PolyScope X >= 10.10.
//! On a CB3 (3.x) or an older e-Series the bridge says so and only streams the state.
//!
//! Robustness: a closed or reset socket, lost framing, no data for `--data-timeout`, or a run
//! of undecodable packages end the session; the bridge reconnects with exponential back-off
//! (100 ms doubling to 5 s). While it is disconnected nothing is published: the controller
//! sees stale state and freezes its integrators. Partial reads are reassembled by the
//! protocol crate's `FrameReader`; frames of unknown type are skipped and counted.

use rbfst_shared::eprintln_line as eprintln;
use anyhow::{bail, Context, Result};
use rbfst_controller::{dynamics, JointVec, Model, Workspace, NJ, TORQUE_LIMITS_NM};
use rbfst_rtde::{ClientConfig, ControllerVersion, RtdeClient, RtdeError, Value, RTDE_PORT};
use rbfst_shared::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_shared::samples::state_flags;
use rbfst_shared::transport::{monotonic_ns, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Output variables the bridge subscribes to, in recipe order.
pub const OUTPUTS: [&str; 5] = ["timestamp", "actual_q", "actual_qd", "robot_mode", "safety_mode"];

/// Gravity handling of the torques written to the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Gravity {
    /// The robot compensates gravity (`direct_torque` does): write tau - G_nominal(q).
    Robot,
    /// Write the controller's torque unchanged.
    None,
}

/// Settings of the bridge.
#[derive(Clone, Debug)]
pub struct Config {
    /// Robot host name or address.
    pub host: String,
    /// RTDE port (30004).
    pub port: u16,
    /// iceoryx2 service prefix shared with the controller.
    pub prefix: String,
    /// First of the 8 double input registers (torque 0..5, echo timestamp, controller time).
    pub registers: u32,
    /// The int input register of the watchdog counter.
    pub watchdog_register: u32,
    /// Gravity handling.
    pub gravity: Gravity,
    /// Output frequency to ask for, Hz (default: the robot's rate).
    pub frequency: Option<f64>,
    /// Never write torques, only stream the state.
    pub state_only: bool,
    /// Seconds to wait for the controller before connecting to the robot (0: don't wait).
    pub handshake_timeout: f64,
    /// A session that delivers no package for this long is dropped (s).
    pub data_timeout: f64,
    /// No status line each second.
    pub quiet: bool,
    /// Real-time options.
    pub rt: RtOptions,
    /// Busy-poll the iceoryx2 wait.
    pub busy_poll: bool,
}

/// Whether this controller software has `direct_torque` (PolyScope 5.23+ / X 10.10+).
pub fn supports_direct_torque(v: ControllerVersion) -> bool {
    match v.major {
        5 => v.minor >= 23,
        10 => v.minor >= 10,
        m => m > 10,
    }
}

/// Why torque mode is not available on this controller, in one line.
pub fn torque_refusal(v: ControllerVersion) -> String {
    let what = if v.major < 5 {
        "a CB3 controller (software 3.x) has no torque control".to_string()
    } else if v.major == 5 {
        format!("PolyScope {}.{} is older than 5.23, the first e-Series release with direct_torque", v.major, v.minor)
    } else {
        format!("PolyScope X {}.{} is older than 10.10, the first with direct_torque", v.major, v.minor)
    };
    format!("robot software {v}: {what}. Torque mode REFUSED: the bridge only streams the state, the controller's torques are NOT sent to the robot")
}

/// `HOST[:PORT]`, `[v6]:PORT` or a bare IPv6 address; port 30004 by default.
pub fn parse_robot(s: &str) -> Result<(String, u16)> {
    let s = s.trim();
    if s.is_empty() {
        bail!("--robot: empty host");
    }
    if let Some(rest) = s.strip_prefix('[') {
        let Some((h, tail)) = rest.split_once(']') else { bail!("--robot {s}: missing ']'") };
        let port = match tail.strip_prefix(':') {
            Some(p) => p.parse().with_context(|| format!("--robot {s}: bad port '{p}'"))?,
            None if tail.is_empty() => RTDE_PORT,
            None => bail!("--robot {s}: expected [ADDRESS]:PORT"),
        };
        return Ok((h.to_string(), port));
    }
    match s.matches(':').count() {
        0 => Ok((s.to_string(), RTDE_PORT)),
        1 => {
            let (h, p) = s.split_once(':').unwrap();
            let port = p.parse().with_context(|| format!("--robot {s}: bad port '{p}'"))?;
            Ok((h.to_string(), port))
        }
        _ => Ok((s.to_string(), RTDE_PORT)), // a bare IPv6 address
    }
}

/// One cycle, as the statistics thread sees it.
#[derive(Clone, Copy, Debug, Default)]
struct CycleRec {
    /// Since the previous package, ns (0 for the first of a session).
    interval_ns: u64,
    /// State published → its torque received, ns (0: none).
    answer_ns: u64,
    /// The controller's compute time, ns.
    compute_ns: u64,
    /// Package decoded → inputs written, ns (0: none written).
    residence_ns: u64,
    written: bool,
    safe: bool,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
struct Counters {
    states_published: u64,
    torques_written: u64,
    no_answer: u64,
    nonfinite_torques: u64,
    duplicates: u64,
    bad_packages: u64,
    connects: u64,
    reconnects: u64,
    connect_failures: u64,
    sessions_lost: u64,
    time_rebases: u64,
    safe_state_samples: u64,
    transport_errors: u64,
    packages_received: u64,
    packages_skipped: u64,
    frames_skipped: u64,
    text_messages: u64,
    records_dropped: u64,
}

/// What the robot turned out to be.
#[derive(Clone, Debug, Default, serde::Serialize)]
struct RobotInfo {
    controller_version: Option<String>,
    protocol: Option<u16>,
    torque_mode: Option<bool>,
    frequency_hz: Option<f64>,
    period_ns: Option<u64>,
}

/// The bridge's own time base and the last state, kept across sessions.
struct Timebase {
    t0: Option<f64>,
    last_ts: f64,
    last_tick: Option<u64>,
    q: [f64; NJ],
    qd: [f64; NJ],
}

struct Session {
    client: RtdeClient,
    input_id: Option<u8>,
    period_ns: u64,
}

enum SessionEnd {
    Stop,
    Lost(String),
}

fn sleep_unless_stopped(d: Duration, stop: &AtomicBool) -> bool {
    let until = Instant::now() + d;
    while Instant::now() < until {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10).min(until.saturating_duration_since(Instant::now())));
    }
    !stop.load(Ordering::Relaxed)
}

/// Runs until SIGINT/SIGTERM; returns the summary JSON.
pub fn run(cfg: &Config) -> Result<serde_json::Value> {
    if cfg.registers as usize + NJ + 2 > 48 {
        bail!("--registers {}: needs input_double_register_{}..{} (8 registers), but the controller has 0..47", cfg.registers, cfg.registers, cfg.registers as usize + NJ + 1);
    }
    if cfg.watchdog_register > 47 {
        bail!("--watchdog-register {}: the controller has input_int_register_0..47", cfg.watchdog_register);
    }
    if cfg.registers < 24 && !cfg.quiet {
        eprintln!("rtde-bridge: note: input registers 0..23 are the fieldbus range (and ur_rtde's RTDEControlInterface uses some of them); 24..47 are meant for RTDE clients");
    }
    if let Some(f) = cfg.frequency {
        if !(f.is_finite() && f > 0.0) {
            bail!("--frequency {f}: must be a positive number of Hz");
        }
    }
    let names = ServiceNames::new(&cfg.prefix)?;
    let ecfg = EndpointConfig { wait_mode: if cfg.busy_poll { WaitMode::BusyPoll } else { WaitMode::Event }, ..EndpointConfig::default() };
    let mut ep = PlantEndpoint::create(&names, &ecfg).with_context(|| format!("creating the bridge's plant-side endpoint under prefix '{}' (is a plant or another bridge running under it?)", cfg.prefix))?;
    let stop: &AtomicBool = &rt::STOP;
    if cfg.handshake_timeout > 0.0 {
        // In slices, so that a signal is not held up by the handshake.
        let t0 = Instant::now();
        loop {
            match ep.wait_for_controller(Duration::from_millis(200)) {
                Ok(()) => break,
                Err(_) if stop.load(Ordering::Relaxed) => bail!("stopped by signal while waiting for the controller"),
                Err(_) if t0.elapsed().as_secs_f64() >= cfg.handshake_timeout => {
                    bail!("no controller appeared on prefix '{}' within {} s: start `controller --prefix {}` (or pass --handshake-timeout 0 to connect without it)", cfg.prefix, cfg.handshake_timeout, cfg.prefix)
                }
                Err(_) => {}
            }
        }
    }

    let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRec>::new(1 << 16);
    let finished = Arc::new(AtomicBool::new(false));
    let fin2 = finished.clone();
    let quiet = cfg.quiet;
    let stats = std::thread::Builder::new().name("bridge-stats".into()).spawn(move || {
        let (mut answer, mut compute, mut residence, mut interval) = (ns_histogram(), ns_histogram(), ns_histogram(), ns_histogram());
        let (mut n, mut written, mut win, mut safe) = (0u64, 0u64, 0u64, 0u64);
        let mut last_print = Instant::now();
        loop {
            let mut got = false;
            while let Ok(r) = cons.pop() {
                got = true;
                n += 1;
                win += 1;
                if r.interval_ns > 0 {
                    interval.saturating_record(r.interval_ns);
                }
                if r.answer_ns > 0 {
                    answer.saturating_record(r.answer_ns);
                    compute.saturating_record(r.compute_ns.max(1));
                }
                if r.written {
                    written += 1;
                    residence.saturating_record(r.residence_ns.max(1));
                }
                if r.safe {
                    safe += 1;
                }
            }
            if !quiet && last_print.elapsed() >= Duration::from_secs(1) {
                eprintln!(
                    "rtde-bridge: {n} states ({win}/s), {written} torques written, answer p50 {:.1} µs p99 {:.1} µs, package interval p50 {:.0} µs max {:.0} µs{}",
                    answer.value_at_quantile(0.5) as f64 / 1e3,
                    answer.value_at_quantile(0.99) as f64 / 1e3,
                    interval.value_at_quantile(0.5) as f64 / 1e3,
                    interval.max() as f64 / 1e3,
                    if safe > 0 { format!(", {safe} states with the robot not running normally") } else { String::new() }
                );
                last_print = Instant::now();
                win = 0;
            }
            if !got {
                if fin2.load(Ordering::Acquire) && cons.is_empty() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        (Percentiles::from_ns(&answer), Percentiles::from_ns(&compute), Percentiles::from_ns(&residence), Percentiles::from_ns(&interval))
    })?;

    let grant = rt::setup_realtime("rtde-bridge", &cfg.rt);
    let mut c = Counters::default();
    let mut info = RobotInfo::default();
    let mut tb = Timebase { t0: None, last_ts: f64::NEG_INFINITY, last_tick: None, q: [0.0; NJ], qd: [0.0; NJ] };
    // Start the watchdog away from any value a previous bridge may have left in the register.
    let mut watchdog = (monotonic_ns() as i32) | 1;
    let model = Model::ur10();
    let mut ws = Workspace::new();
    let mut backoff = Duration::from_millis(100);
    let mut told_refusal = false;
    let mut last_error = String::new();
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        match connect(cfg, &mut info, &mut told_refusal) {
            Ok(mut s) => {
                c.connects += 1;
                if c.connects > 1 {
                    c.reconnects += 1;
                }
                last_error.clear();
                let before = c.packages_received;
                let end = run_session(cfg, &mut s, &mut ep, &mut tb, &mut c, &mut prod, &mut watchdog, &model, &mut ws, stop);
                let st = s.client.stats();
                c.packages_received += st.packages_received;
                c.packages_skipped += st.packages_skipped;
                c.frames_skipped += st.bad_packets;
                c.text_messages += st.text_messages;
                match end {
                    SessionEnd::Stop => {
                        let _ = s.client.pause();
                        break;
                    }
                    SessionEnd::Lost(why) => {
                        c.sessions_lost += 1;
                        if c.packages_received > before {
                            backoff = Duration::from_millis(100);
                        }
                        eprintln!("rtde-bridge: robot connection lost: {why}; reconnecting in {} ms (the controller sees stale state meanwhile)", backoff.as_millis());
                    }
                }
            }
            Err(e) => {
                c.connect_failures += 1;
                let msg = format!("{e:#}");
                if msg != last_error {
                    eprintln!("rtde-bridge: cannot start an RTDE session with {}:{}: {msg}; retrying with back-off", cfg.host, cfg.port);
                    last_error = msg;
                }
            }
        }
        if !sleep_unless_stopped(backoff, stop) {
            break;
        }
        backoff = (backoff * 2).min(Duration::from_secs(5));
    }
    // Tell the controller the run is over.
    let end_tick = tb.last_tick.map_or(0, |t| t + 1);
    let period = info.period_ns.unwrap_or(2_000_000);
    let _ = ep.publish_state(end_tick, period, &tb.q, &tb.qd, state_flags::END_OF_RUN);
    finished.store(true, Ordering::Release);
    let (answer, compute, residence, interval) = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))?;
    Ok(serde_json::json!({
        "robot": format!("{}:{}", cfg.host, cfg.port),
        "prefix": cfg.prefix,
        "controller_version": info.controller_version,
        "protocol": info.protocol,
        "torque_mode": info.torque_mode,
        "frequency_hz": info.frequency_hz,
        "period_ns": info.period_ns,
        "gravity": cfg.gravity,
        "registers": {
            "torque": format!("input_double_register_{}..{}", cfg.registers, cfg.registers as usize + NJ - 1),
            "echo_timestamp": format!("input_double_register_{}", cfg.registers as usize + NJ),
            "controller_time": format!("input_double_register_{}", cfg.registers as usize + NJ + 1),
            "watchdog": format!("input_int_register_{}", cfg.watchdog_register),
        },
        "counters": c,
        "answer_us": answer,
        "compute_us": compute,
        "residence_us": residence,
        "interval_us": interval,
        "rt": grant,
        "notes": {
            "answer_us": "state sample published -> its torque received (iceoryx2 both ways + the controller)",
            "residence_us": "robot package decoded -> torque registers written to the socket",
            "interval_us": "between robot packages, as received",
        },
    }))
}

fn connect(cfg: &Config, info: &mut RobotInfo, told_refusal: &mut bool) -> Result<Session> {
    let ccfg = ClientConfig { connect_timeout: Duration::from_secs(1), request_timeout: Duration::from_secs(1), ..ClientConfig::default() };
    let mut client = RtdeClient::connect((cfg.host.as_str(), cfg.port), ccfg).context("connect")?;
    let protocol = client.negotiate_protocol_version().context("protocol version")?;
    let v = client.controller_version().context("controller version")?;
    let rate = if v.major >= 5 { 500.0 } else { 125.0 };
    let f = cfg.frequency.unwrap_or(rate).min(rate);
    let torque = supports_direct_torque(v) && !cfg.state_only;
    if !supports_direct_torque(v) && !*told_refusal {
        eprintln!("rtde-bridge: {}", torque_refusal(v));
        *told_refusal = true;
    }
    client.setup_outputs(f, &OUTPUTS).context("output recipe")?;
    let input_id = if torque {
        let mut names: Vec<String> = (0..NJ + 2).map(|i| format!("input_double_register_{}", cfg.registers as usize + i)).collect();
        names.push(format!("input_int_register_{}", cfg.watchdog_register));
        match client.setup_inputs(&names) {
            Ok(r) => Some(r.id()),
            Err(RtdeError::InputsRefused { in_use, not_found }) => {
                bail!("input registers refused: IN_USE (another RTDE client owns them) [{}], NOT_FOUND [{}]; pick others with --registers / --watchdog-register", in_use.join(", "), not_found.join(", "))
            }
            Err(e) => return Err(e).context("input recipe"),
        }
    } else {
        None
    };
    client.start().context("START")?;
    let period_ns = (1e9 / f).round() as u64;
    let first = info.controller_version.is_none();
    info.controller_version = Some(v.to_string());
    info.protocol = Some(protocol);
    info.torque_mode = Some(torque);
    info.frequency_hz = Some(f);
    info.period_ns = Some(period_ns);
    if first && !cfg.quiet {
        eprintln!(
            "rtde-bridge: connected to {}:{} (controller {v}, RTDE v{protocol}), {f} Hz, {}",
            cfg.host,
            cfg.port,
            if torque { format!("torque mode: registers {}..{} (+ echo, time), watchdog input_int_register_{}", cfg.registers, cfg.registers as usize + NJ - 1, cfg.watchdog_register) } else { "state only".into() }
        );
    } else if !cfg.quiet {
        eprintln!("rtde-bridge: reconnected to {}:{}", cfg.host, cfg.port);
    }
    Ok(Session { client, input_id, period_ns })
}

#[allow(clippy::too_many_arguments)]
fn run_session(
    cfg: &Config,
    s: &mut Session,
    ep: &mut PlantEndpoint,
    tb: &mut Timebase,
    c: &mut Counters,
    stats: &mut rtrb::Producer<CycleRec>,
    watchdog: &mut i32,
    model: &Model<f64>,
    ws: &mut Workspace<f64>,
    stop: &AtomicBool,
) -> SessionEnd {
    let period_ns = s.period_ns;
    let period_s = period_ns as f64 / 1e9;
    let answer_wait = Duration::from_nanos(period_ns * 8 / 10);
    let poll = Duration::from_millis(100);
    let mut silent = Duration::ZERO;
    let mut bad_run = 0u32;
    let mut last_arrival = 0u64;
    let mut values = [Value::Double(0.0); NJ + 3];
    let mut was_safe = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            return SessionEnd::Stop;
        }
        let pkg = match s.client.receive_data(poll) {
            Ok(p) => p,
            Err(RtdeError::Timeout(_)) => {
                silent += poll;
                if silent.as_secs_f64() >= cfg.data_timeout {
                    return SessionEnd::Lost(format!("no data package for {:.1} s", silent.as_secs_f64()));
                }
                continue;
            }
            Err(e) if e.is_fatal() => return SessionEnd::Lost(e.to_string()),
            Err(_) => {
                c.bad_packages += 1;
                bad_run += 1;
                if bad_run >= 100 {
                    return SessionEnd::Lost("100 undecodable data packages in a row".into());
                }
                continue;
            }
        };
        let arrived = monotonic_ns();
        silent = Duration::ZERO;
        let v = &pkg.values;
        let (Some(ts), Some(q), Some(qd)) = (v.first().and_then(Value::as_f64), v.get(1).and_then(Value::as_vector6d), v.get(2).and_then(Value::as_vector6d)) else {
            c.bad_packages += 1;
            bad_run += 1;
            continue;
        };
        bad_run = 0;
        let robot_mode = v.get(3).and_then(Value::as_i64).unwrap_or(-1);
        let safety_mode = v.get(4).and_then(Value::as_i64).unwrap_or(-1);
        if !ts.is_finite() {
            c.bad_packages += 1;
            continue;
        }
        // The robot's clock: a step back means the controller restarted.
        if tb.t0.is_none() || ts < tb.last_ts - 0.5 * period_s {
            if tb.t0.is_some() {
                c.time_rebases += 1;
                eprintln!("rtde-bridge: robot timestamp went back ({:.3} s -> {ts:.3} s): controller restarted; new time origin", tb.last_ts);
            }
            tb.t0 = Some(ts);
            tb.last_tick = None;
        }
        tb.last_ts = ts;
        let tick = ((ts - tb.t0.unwrap()) / period_s).round().max(0.0) as u64;
        if tb.last_tick.is_some_and(|t| tick <= t) {
            c.duplicates += 1;
            continue;
        }
        tb.last_tick = Some(tick);
        tb.q = q;
        tb.qd = qd;
        let safe = robot_mode != 7 || safety_mode != 1;
        if safe != was_safe {
            eprintln!("rtde-bridge: robot_mode {robot_mode}, safety_mode {safety_mode}: {}", if safe { "robot not running normally (SAFE_STATE set on the samples)" } else { "running normally again" });
            was_safe = safe;
        }
        if safe {
            c.safe_state_samples += 1;
        }
        let flags = if safe { state_flags::SAFE_STATE } else { 0 };
        let interval_ns = if last_arrival == 0 { 0 } else { arrived.saturating_sub(last_arrival) };
        last_arrival = arrived;
        let stamp = match ep.publish_state(tick, period_ns, &q, &qd, flags) {
            Ok(st) => st,
            Err(_) => {
                c.transport_errors += 1;
                continue;
            }
        };
        c.states_published += 1;
        let mut rec = CycleRec { interval_ns, safe, ..CycleRec::default() };
        if let Some(id) = s.input_id {
            let answer = if ep.controller_connected() { ep.wait_torque(stamp.seq, answer_wait) } else { Ok(None) };
            match answer {
                Ok(Some(t)) if t.header.seq == stamp.seq => {
                    rec.answer_ns = monotonic_ns().saturating_sub(stamp.t_ns).max(1);
                    rec.compute_ns = t.compute_ns;
                    if t.tau.iter().all(|x| x.is_finite()) {
                        let g = match cfg.gravity {
                            Gravity::Robot => dynamics::gravity(model, ws, &JointVec::from(q)),
                            Gravity::None => JointVec::zeros(),
                        };
                        for j in 0..NJ {
                            values[j] = Value::Double((t.tau[j] - g[j]).clamp(-TORQUE_LIMITS_NM[j], TORQUE_LIMITS_NM[j]));
                        }
                        *watchdog = watchdog.wrapping_add(1);
                        values[NJ] = Value::Double(ts);
                        values[NJ + 1] = Value::Double(tick as f64 * period_s);
                        values[NJ + 2] = Value::Int32(*watchdog);
                        if let Err(e) = s.client.send_inputs(id, &values) {
                            if e.is_fatal() {
                                return SessionEnd::Lost(format!("writing the registers: {e}"));
                            }
                            c.transport_errors += 1;
                        } else {
                            c.torques_written += 1;
                            rec.written = true;
                            rec.residence_ns = monotonic_ns().saturating_sub(arrived);
                        }
                    } else {
                        // Not written: the program keeps the last torque, its watchdog ages.
                        c.nonfinite_torques += 1;
                    }
                }
                Ok(_) => c.no_answer += 1,
                Err(_) => c.transport_errors += 1,
            }
        }
        if stats.push(rec).is_err() {
            c.records_dropped += 1;
        }
    }
}
