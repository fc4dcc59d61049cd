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
//!    the controller's torque unchanged), through the safety envelope ([`envelope`]: clamp to
//!    `--max-torque-fraction` of the rated limits, soft start and soft stop, speed and
//!    workspace guards) →
//!    `input_double_register_R..R+5`; the robot timestamp of the state answered →
//!    `R+6`; the controller's time of it → `R+7`; a counter incremented with every write →
//!    `input_int_register_W` (the watchdog of `ur/rbfst_direct_torque.script`).
//!
//! Torque mode needs `direct_torque`: e-Series with PolyScope >= 5.23, or PolyScope X >= 10.10.
//! On a CB3 (3.x) or an older e-Series the bridge says so and only streams the state.
//!
//! Every way out (SIGINT/SIGTERM, `--duration`, a lost controller, the robot leaving
//! RUNNING/NORMAL, a guard) ramps the written torque to zero over `--ramp-ms` while the
//! watchdog keeps moving; then the bridge writes nothing more and ends. `--dry-run` does all
//! of it without ever sending an input package.
//!
//! Robustness: a closed or reset socket, lost framing, no data for `--data-timeout`, or a run
//! of undecodable packages end the session; the bridge reconnects with exponential back-off
//! (100 ms doubling to 5 s). While it is disconnected nothing is published: the controller
//! sees stale state and freezes its integrators. Partial reads are reassembled by the
//! protocol crate's `FrameReader`; frames of unknown type are skipped and counted.

use anyhow::{bail, Context, Result};
use rbfst_controller::{dynamics, JointVec, Model, Workspace, NJ};
use rbfst_ipc::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_ipc::transport::{monotonic_ns, EndpointConfig, PlantEndpoint, ServiceNames, StateStamp, WaitMode};
use rbfst_rtde::{ClientConfig, ControllerVersion, RtdeClient, RtdeError, Value, RTDE_PORT};
use rbfst_tools::envelope::{self, Command, Envelope, Limits, Phase, Settings, StopReason};
use rbfst_wire::eprintln_line as eprintln;
use rbfst_wire::samples::state_flags;
use std::io::Write as _;
use std::path::PathBuf;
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
    /// The safety envelope's settings (validated).
    pub envelope: Settings,
    /// Compute everything, write nothing to the registers.
    pub dry_run: bool,
    /// End the run (ramp out) at this controller time, s.
    pub duration: Option<f64>,
    /// CSV of every cycle's torque (written or, in a dry run, that would have been).
    pub torque_log: Option<PathBuf>,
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
    /// Robot tick and timestamp of the state answered.
    tick: u64,
    ts: f64,
    /// The envelope's output this cycle (written, or would have been in a dry run), and the
    /// phase that computed it.
    has_torque: bool,
    tau: [f64; NJ],
    /// The controller's torque, gravity removed, before the clamp (when it answered).
    request: Option<[f64; NJ]>,
    phase: Option<Phase>,
    /// At most two envelope events happen in one cycle (a trip, and the stop it reaches).
    events: [Option<Event>; 2],
}

impl CycleRec {
    fn note(&mut self, e: Event) {
        if let Some(slot) = self.events.iter_mut().find(|x| x.is_none()) {
            *slot = Some(e);
        }
    }
}

/// Envelope events, told by the statistics thread (the loop does not log them).
#[derive(Clone, Copy, Debug)]
enum Event {
    /// A stop began (`ramp`: with a ramp out; false: nothing had been written).
    Tripped { reason: StopReason, ramp: bool },
    /// The soft start ended: tracking.
    Tracking { cycles: u64 },
    /// Torque 0 reached: nothing is written any more.
    Stopped { ramp_out_cycles: u64 },
    /// Dry run: a guard would have fired (first time of its kind).
    WouldTrip(StopReason),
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
    /// Dry run: cycles in which a torque would have been written.
    would_write: u64,
    /// States on which a guard fired (in a dry run: would have fired), by guard.
    speed_guard: u64,
    workspace_guard: u64,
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
    /// The input recipe (torque mode, or a dry run's check that the registers are free).
    input_id: Option<u8>,
    /// Input packages are sent (torque mode and not a dry run).
    writes: bool,
    period_ns: u64,
}

/// What the loop works on, besides the session.
struct Loop<'a> {
    ep: &'a mut PlantEndpoint,
    tb: &'a mut Timebase,
    c: &'a mut Counters,
    stats: &'a mut rtrb::Producer<CycleRec>,
    watchdog: &'a mut i32,
    model: &'a Model<f64>,
    ws: &'a mut Workspace<f64>,
    env: &'a mut Envelope,
    lim: &'a Limits,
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
    if let Some(d) = cfg.duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
    }
    // Output paths are checked before anything connects.
    let mut torque_log = match &cfg.torque_log {
        Some(p) => {
            let mut w = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("--torque-log {}: cannot create", p.display()))?);
            writeln!(w, "tick,timestamp,phase,written,tau1,tau2,tau3,tau4,tau5,tau6,request1,request2,request3,request4,request5,request6")?;
            Some(w)
        }
        None => None,
    };
    let names = ServiceNames::new(&cfg.prefix)?;
    let ecfg = EndpointConfig { wait_mode: if cfg.busy_poll { WaitMode::BusyPoll } else { WaitMode::Event }, ..EndpointConfig::default() };
    let mut ep =
        PlantEndpoint::create(&names, &ecfg).with_context(|| format!("creating the bridge's plant-side endpoint under prefix '{}' (is a plant or another bridge running under it?)", cfg.prefix))?;
    let stop: &AtomicBool = &rt::STOP;
    if cfg.handshake_timeout > 0.0 {
        // In slices, so that a signal is not held up by the handshake.
        let t0 = Instant::now();
        loop {
            match ep.wait_for_controller(Duration::from_millis(200)) {
                Ok(()) => break,
                Err(_) if stop.load(Ordering::Relaxed) => {
                    bail!("stopped by signal while waiting for the controller")
                }
                Err(_) if t0.elapsed().as_secs_f64() >= cfg.handshake_timeout => {
                    bail!(
                        "no controller appeared on prefix '{}' within {} s: start `controller --prefix {}` (or pass --handshake-timeout 0 to connect without it)",
                        cfg.prefix,
                        cfg.handshake_timeout,
                        cfg.prefix
                    )
                }
                Err(_) => {}
            }
        }
    }

    let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRec>::new(1 << 16);
    let finished = Arc::new(AtomicBool::new(false));
    let fin2 = finished.clone();
    let quiet = cfg.quiet;
    let dry_run = cfg.dry_run;
    let ramp_ms = cfg.envelope.ramp_ms;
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
                for e in r.events.into_iter().flatten() {
                    tell(e, dry_run, ramp_ms);
                }
                if let (Some(w), Some(phase)) = (torque_log.as_mut(), r.phase) {
                    let f = |v: &[f64; NJ]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",");
                    let req = r.request.map(|v| f(&v)).unwrap_or_else(|| ",,,,,".into());
                    let tau = if r.has_torque { f(&r.tau) } else { ",,,,,".into() };
                    let _ = writeln!(w, "{},{:?},{},{},{tau},{req}", r.tick, r.ts, phase_name(phase), r.written as u8);
                }
            }
            if !quiet && last_print.elapsed() >= Duration::from_secs(1) {
                eprintln!(
                    "rtde-bridge: {n} states ({win}/s), {written} torques written{}, answer p50 {:.1} µs p99 {:.1} µs, package interval p50 {:.0} µs max {:.0} µs{}",
                    if dry_run { " (DRY RUN: nothing is sent)" } else { "" },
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
        if let Some(mut w) = torque_log {
            let _ = w.flush();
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
    let mut env = Envelope::new();
    let mut limits: Option<Limits> = None;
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
                let lim = Limits::new(&cfg.envelope, s.period_ns as f64 / 1e9);
                limits = Some(lim);
                env.restart();
                let mut lp = Loop { ep: &mut ep, tb: &mut tb, c: &mut c, stats: &mut prod, watchdog: &mut watchdog, model: &model, ws: &mut ws, env: &mut env, lim: &lim };
                let end = run_session(cfg, &mut s, &mut lp, stop);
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
                        if let Some(r) = env.reason() {
                            eprintln!("rtde-bridge: robot connection lost during the stop ({}): {why}; not reconnecting", r.describe());
                            break;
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
        "dry_run": cfg.dry_run,
        "envelope": envelope_summary(cfg, &env, limits.as_ref(), &c),
        "notes": {
            "answer_us": "state sample published -> its torque received (iceoryx2 both ways + the controller)",
            "residence_us": "robot package decoded -> torque registers written to the socket",
            "interval_us": "between robot packages, as received",
        },
    }))
}

/// The summary's `envelope` object (what was written, or in a dry run would have been).
fn envelope_summary(cfg: &Config, env: &Envelope, lim: Option<&Limits>, c: &Counters) -> serde_json::Value {
    let k = env.counters();
    let reason = env.reason();
    serde_json::json!({
        "settings": cfg.envelope,
        "limits": lim,
        "dry_run": cfg.dry_run,
        "phase": env.phase(),
        "stop_reason": reason.map(|r| r.key()),
        "stop_message": reason.map(|r| r.describe()),
        "failed": reason.is_some_and(|r| !r.is_requested()),
        "clamps": k.clamps,
        "peak_torque_nm": k.peak_torque_nm,
        "peak_request_nm": k.peak_request_nm,
        "max_ramp_step_nm": k.max_ramp_step_nm,
        "ramp_ins": k.ramp_ins,
        "ramp_outs": k.ramp_outs,
        "ramp_in_cycles": k.ramp_in_cycles,
        "ramp_out_cycles": k.ramp_out_cycles,
        "track_cycles": k.track_cycles,
        "guard_fired": { "joint_speed": c.speed_guard, "workspace": c.workspace_guard },
        "would_write": c.would_write,
        "notes": {
            "limits.step_nm": "the ramps' slope: the largest change between two written torques of a ramp, N m",
            "peak_torque_nm": "largest |torque| written (dry run: that would have been written), gravity excluded",
            "peak_request_nm": "largest |controller torque - G(q)| before the clamp",
            "guard_fired": "states on which the guard fired (dry run: would have fired; a live run stops at the first)",
        },
    })
}

fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::RampIn => "ramp_in",
        Phase::Track => "track",
        Phase::RampOut => "ramp_out",
        Phase::Stopped => "stopped",
    }
}

/// Prints an envelope event (statistics thread).
fn tell(e: Event, dry_run: bool, ramp_ms: f64) {
    let dry = if dry_run { "DRY RUN: " } else { "" };
    match e {
        Event::Tripped { reason, ramp: true } => eprintln!("rtde-bridge: {dry}STOP: {}: ramping the torque to zero over {ramp_ms} ms, then no more torques are sent", reason.describe()),
        Event::Tripped { reason, ramp: false } => eprintln!("rtde-bridge: {dry}STOP: {}: no torque had been written; none will be", reason.describe()),
        Event::Tracking { cycles } => eprintln!("rtde-bridge: {dry}soft start done after {cycles} cycles: tracking the controller's torque"),
        Event::Stopped { ramp_out_cycles: 0 } => {}
        Event::Stopped { ramp_out_cycles } => {
            eprintln!("rtde-bridge: {dry}torque at zero after the ramp out ({ramp_out_cycles} cycles): no more torques are sent; the script's watchdog stops the arm")
        }
        Event::WouldTrip(r) => eprintln!("rtde-bridge: DRY RUN: a guard would have fired: {} (counted, the dry run goes on)", r.describe()),
    }
}

fn connect(cfg: &Config, info: &mut RobotInfo, told_refusal: &mut bool) -> Result<Session> {
    let ccfg = ClientConfig { connect_timeout: Duration::from_secs(1), request_timeout: Duration::from_secs(1), ..ClientConfig::default() };
    let mut client = RtdeClient::connect((cfg.host.as_str(), cfg.port), ccfg).context("connect")?;
    let protocol = client.negotiate_protocol_version().context("protocol version")?;
    let v = client.controller_version().context("controller version")?;
    let rate = if v.major >= 5 { 500.0 } else { 125.0 };
    let f = cfg.frequency.unwrap_or(rate).min(rate);
    let torque = supports_direct_torque(v) && !cfg.state_only && !cfg.dry_run;
    // A dry run sets the input recipe up too (the registers exist and are free), never sends.
    let inputs = torque || (cfg.dry_run && !cfg.state_only);
    if !supports_direct_torque(v) && !*told_refusal {
        eprintln!("rtde-bridge: {}", torque_refusal(v));
        *told_refusal = true;
    }
    client.setup_outputs(f, &OUTPUTS).context("output recipe")?;
    let input_id = if inputs {
        let mut names: Vec<String> = (0..NJ + 2).map(|i| format!("input_double_register_{}", cfg.registers as usize + i)).collect();
        names.push(format!("input_int_register_{}", cfg.watchdog_register));
        match client.setup_inputs(&names) {
            Ok(r) => Some(r.id()),
            Err(RtdeError::InputsRefused { in_use, not_found }) => {
                bail!(
                    "input registers refused: IN_USE (another RTDE client owns them) [{}], NOT_FOUND [{}]; pick others with --registers / --watchdog-register",
                    in_use.join(", "),
                    not_found.join(", ")
                )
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
            if torque {
                format!(
                    "torque mode: registers {}..{} (+ echo, time), watchdog input_int_register_{}; envelope: torques within {} x rated, {} ms ramps",
                    cfg.registers,
                    cfg.registers as usize + NJ - 1,
                    cfg.watchdog_register,
                    cfg.envelope.max_torque_fraction,
                    cfg.envelope.ramp_ms
                )
            } else if cfg.dry_run {
                format!(
                    "DRY RUN: registers {}..{} and input_int_register_{} checked free, nothing will be written; the torques that would be are computed and counted",
                    cfg.registers,
                    cfg.registers as usize + NJ - 1,
                    cfg.watchdog_register
                )
            } else {
                "state only".into()
            }
        );
    } else if !cfg.quiet {
        eprintln!("rtde-bridge: reconnected to {}:{}", cfg.host, cfg.port);
    }
    Ok(Session { client, input_id, writes: torque, period_ns })
}

/// One robot session: read a package, publish the state, check the guards, take the
/// controller's answer through the envelope, write the registers. Real-time safe per package
/// (no allocation, no lock; log lines only on rare connection events).
fn run_session(cfg: &Config, s: &mut Session, lp: &mut Loop, stop: &AtomicBool) -> SessionEnd {
    let period_ns = s.period_ns;
    let period_s = period_ns as f64 / 1e9;
    let poll = Duration::from_millis(100);
    let mut silent = Duration::ZERO;
    let mut bad_run = 0u32;
    let mut last_arrival = 0u64;
    let mut was_safe = false;
    let mut tc = TorqueCycle { period_s, answer_wait: Duration::from_nanos(period_ns * 8 / 10), values: [Value::Double(0.0); NJ + 3], unanswered: 0, told_speed: false, told_box: false };
    let mut pending = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            if s.input_id.is_none() || !lp.env.engaged() {
                return SessionEnd::Stop;
            }
            // Soft stop: the loop goes on until the envelope reaches zero.
            if lp.env.trip(StopReason::Signal) {
                pending = Some(Event::Tripped { reason: StopReason::Signal, ramp: true });
            }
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
                lp.c.bad_packages += 1;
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
            lp.c.bad_packages += 1;
            bad_run += 1;
            continue;
        };
        bad_run = 0;
        let robot_mode = v.get(3).and_then(Value::as_i64).unwrap_or(-1);
        let safety_mode = v.get(4).and_then(Value::as_i64).unwrap_or(-1);
        if !ts.is_finite() {
            lp.c.bad_packages += 1;
            continue;
        }
        let tb = &mut *lp.tb;
        // The robot's clock: a step back means the controller restarted.
        if tb.t0.is_none() || ts < tb.last_ts - 0.5 * period_s {
            if tb.t0.is_some() {
                lp.c.time_rebases += 1;
                eprintln!("rtde-bridge: robot timestamp went back ({:.3} s -> {ts:.3} s): controller restarted; new time origin", tb.last_ts);
            }
            tb.t0 = Some(ts);
            tb.last_tick = None;
        }
        tb.last_ts = ts;
        let tick = ((ts - tb.t0.unwrap()) / period_s).round().max(0.0) as u64;
        if tb.last_tick.is_some_and(|t| tick <= t) {
            lp.c.duplicates += 1;
            continue;
        }
        tb.last_tick = Some(tick);
        tb.q = q;
        tb.qd = qd;
        let safe = robot_mode != 7 || safety_mode != 1;
        if safe != was_safe {
            if safe {
                eprintln!("rtde-bridge: {}", robot_stop_message(robot_mode, safety_mode));
            } else {
                eprintln!("rtde-bridge: robot_mode {robot_mode}, safety_mode {safety_mode}: running normally again");
            }
            was_safe = safe;
        }
        if safe {
            lp.c.safe_state_samples += 1;
        }
        let flags = if safe { state_flags::SAFE_STATE } else { 0 };
        let interval_ns = if last_arrival == 0 { 0 } else { arrived.saturating_sub(last_arrival) };
        last_arrival = arrived;
        let stamp = match lp.ep.publish_state(tick, period_ns, &q, &qd, flags) {
            Ok(st) => st,
            Err(_) => {
                lp.c.transport_errors += 1;
                continue;
            }
        };
        lp.c.states_published += 1;
        let mut rec = CycleRec { interval_ns, safe, tick, ts, events: [pending.take(), None], ..CycleRec::default() };
        if let Some(id) = s.input_id {
            let st = Sample { ts, tick, q, qd, safe, robot_mode, safety_mode, arrived };
            if let Err(end) = torque_cycle(cfg, s.writes, &mut s.client, id, lp, &mut tc, &st, &stamp, &mut rec) {
                return end;
            }
        }
        // State only: `--duration` simply ends the run.
        let over = s.input_id.is_none() && cfg.duration.is_some_and(|d| tick as f64 * period_s >= d);
        let done = over || (lp.env.phase() == Phase::Stopped && lp.env.reason().is_some());
        push(lp, rec);
        if done {
            return SessionEnd::Stop;
        }
    }
}

/// One robot state, as the torque half of the cycle needs it.
struct Sample {
    ts: f64,
    tick: u64,
    q: [f64; NJ],
    qd: [f64; NJ],
    safe: bool,
    robot_mode: i64,
    safety_mode: i64,
    /// Package decoded, monotonic ns.
    arrived: u64,
}

/// What the torque half of the cycle keeps through a session.
struct TorqueCycle {
    period_s: f64,
    answer_wait: Duration,
    values: [Value; NJ + 3],
    /// Consecutive cycles without a usable answer.
    unanswered: u32,
    told_speed: bool,
    told_box: bool,
}

/// The torque half of one cycle: the envelope's reasons to stop (guards, robot mode,
/// `--duration`, a lost controller), the controller's answer minus gravity through the
/// envelope, the registers written (not in a dry run). Real-time safe (no allocation: the
/// error strings are built only when the session ends).
fn torque_cycle(cfg: &Config, writes: bool, client: &mut RtdeClient, id: u8, lp: &mut Loop, tc: &mut TorqueCycle, x: &Sample, stamp: &StateStamp, rec: &mut CycleRec) -> Result<(), SessionEnd> {
    // -- the envelope's reasons to stop, before the answer is used
    let mut why = None;
    let p = lp.lim.workspace_box_m.map(|_| envelope::tool0_in_base(lp.model, lp.ws, &x.q));
    if let Some(g) = envelope::check_guards(lp.lim, &x.qd, p) {
        let first = match g {
            StopReason::Speed { .. } => {
                lp.c.speed_guard += 1;
                !std::mem::replace(&mut tc.told_speed, true)
            }
            _ => {
                lp.c.workspace_guard += 1;
                !std::mem::replace(&mut tc.told_box, true)
            }
        };
        if !cfg.dry_run {
            why = Some(g);
        } else if first {
            rec.note(Event::WouldTrip(g));
        }
    }
    if x.safe && lp.env.engaged() {
        why = why.or(Some(StopReason::RobotStopped { robot_mode: x.robot_mode, safety_mode: x.safety_mode }));
    }
    if cfg.duration.is_some_and(|d| x.tick as f64 * tc.period_s >= d) {
        why = why.or(Some(StopReason::EndOfRun));
    }
    // -- the controller's answer, gravity removed
    let answer = if lp.ep.controller_connected() { lp.ep.wait_torque(stamp.seq, tc.answer_wait) } else { Ok(None) };
    let mut request = None;
    match answer {
        Ok(Some(t)) if t.header.seq == stamp.seq => {
            rec.answer_ns = monotonic_ns().saturating_sub(stamp.t_ns).max(1);
            rec.compute_ns = t.compute_ns;
            if t.tau.iter().all(|x| x.is_finite()) {
                let g = match cfg.gravity {
                    Gravity::Robot => dynamics::gravity(lp.model, lp.ws, &JointVec::from(x.q)),
                    Gravity::None => JointVec::zeros(),
                };
                request = Some(std::array::from_fn::<f64, NJ, _>(|j| t.tau[j] - g[j]));
            } else {
                // Not written: the program keeps the last torque, its watchdog ages.
                lp.c.nonfinite_torques += 1;
            }
        }
        Ok(_) => lp.c.no_answer += 1,
        Err(_) => lp.c.transport_errors += 1,
    }
    tc.unanswered = if request.is_some() { 0 } else { tc.unanswered + 1 };
    if lp.env.engaged() && (tc.unanswered >= lp.lim.controller_timeout_cycles || !lp.ep.controller_connected()) {
        why = why.or(Some(StopReason::ControllerLost { cycles_unanswered: tc.unanswered }));
    }
    if let Some(w) = why {
        if lp.env.trip(w) {
            rec.note(Event::Tripped { reason: w, ramp: lp.env.phase() == Phase::RampOut });
        }
    }
    // The robot's hold: no soft start while it is not running normally.
    let use_answer = if x.safe && !lp.env.engaged() { None } else { request.as_ref() };
    // The phase that computes this cycle's torque (after any trip).
    let before = lp.env.phase();
    let cmd = lp.env.step(lp.lim, use_answer);
    rec.request = request;
    rec.phase = Some(before);
    match (before, lp.env.phase()) {
        (Phase::RampIn, Phase::Track) => rec.note(Event::Tracking { cycles: lp.env.counters().ramp_in_cycles }),
        (Phase::RampOut, Phase::Stopped) => rec.note(Event::Stopped { ramp_out_cycles: lp.env.counters().ramp_out_cycles }),
        _ => {}
    }
    if let Command::Write(tau) = cmd {
        rec.has_torque = true;
        rec.tau = tau;
        if !writes {
            lp.c.would_write += 1;
        } else {
            for j in 0..NJ {
                tc.values[j] = Value::Double(tau[j]);
            }
            *lp.watchdog = lp.watchdog.wrapping_add(1);
            tc.values[NJ] = Value::Double(x.ts);
            tc.values[NJ + 1] = Value::Double(x.tick as f64 * tc.period_s);
            tc.values[NJ + 2] = Value::Int32(*lp.watchdog);
            if let Err(e) = client.send_inputs(id, &tc.values) {
                if e.is_fatal() {
                    return Err(SessionEnd::Lost(format!("writing the registers: {e}")));
                }
                lp.c.transport_errors += 1;
            } else {
                lp.c.torques_written += 1;
                rec.written = true;
                rec.residence_ns = monotonic_ns().saturating_sub(x.arrived);
            }
        }
    }
    Ok(())
}

fn push(lp: &mut Loop, rec: CycleRec) {
    if lp.stats.push(rec).is_err() {
        lp.c.records_dropped += 1;
    }
}

/// UR's name of a `safety_mode` value (RTDE, `SafetyMode` of the client library).
pub fn safety_mode_name(m: i64) -> &'static str {
    match m {
        1 => "NORMAL",
        2 => "REDUCED",
        3 => "PROTECTIVE_STOP",
        4 => "RECOVERY",
        5 => "SAFEGUARD_STOP",
        6 => "SYSTEM_EMERGENCY_STOP",
        7 => "ROBOT_EMERGENCY_STOP",
        8 => "VIOLATION",
        9 => "FAULT",
        10 => "VALIDATE_JOINT_ID",
        12 => "AUTOMATIC_MODE_SAFEGUARD_STOP",
        13 => "SYSTEM_THREE_POSITION_ENABLING_STOP",
        _ => "UNDEFINED_SAFETY_MODE",
    }
}

/// What a robot that stopped running normally says on the bridge's stderr: the modes by name,
/// and for a protective stop what it means and the way out.
pub fn robot_stop_message(robot_mode: i64, safety_mode: i64) -> String {
    let head = format!("robot_mode {robot_mode}, safety_mode {safety_mode} ({})", safety_mode_name(safety_mode));
    match (robot_mode, safety_mode) {
        (7, 3) => format!(
            "{head}: PROTECTIVE STOP: the robot's safety system stopped the arm (a joint beyond its speed or position limit, a collision or a force limit) and the torque program has stopped; nothing is sent until it runs normally again. Clear it on the pendant (unlock the protective stop), move the arm clear, and restart the program (ur/README.md, first run)"
        ),
        (7, 5) | (7, 12) | (7, 13) => format!("{head}: safeguard stop (a safeguard input opened): the arm is stopped; close the safeguard and resume on the pendant"),
        (_, 6) | (_, 7) => format!("{head}: EMERGENCY STOP: release the e-stop, then power on and restart the program on the pendant"),
        (r, _) if r != 7 => format!("{head}: the robot is not running (robot_mode 7 RUNNING expected): power it on and release the brakes on the pendant"),
        _ => format!("{head}: robot not running normally (SAFE_STATE set on the samples)"),
    }
}

#[cfg(test)]
mod stop_message_tests {
    use super::*;

    #[test]
    fn a_protective_stop_is_named_with_its_way_out() {
        let m = robot_stop_message(7, 3);
        assert!(m.starts_with("robot_mode 7, safety_mode 3 (PROTECTIVE_STOP): PROTECTIVE STOP"), "{m}");
        assert!(m.contains("unlock the protective stop") && m.contains("restart the program"), "{m}");
        assert!(robot_stop_message(7, 7).contains("EMERGENCY STOP"));
        assert!(robot_stop_message(5, 1).contains("not running"));
        assert_eq!(safety_mode_name(42), "UNDEFINED_SAFETY_MODE");
    }
}
