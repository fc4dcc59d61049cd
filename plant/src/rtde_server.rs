//! `plant --rtde ADDR [--rtde-model e-series|cb3]`: the simulated UR10 answers on RTDE as a
//! UR controller does, and runs the URScript program `ur/rbfst_direct_torque.script` itself.
//!
//! # What a client sees
//!
//! A TCP listener on ADDR (UR's port is 30004) and, per accepted connection, an
//! [`rbfst_rtde::ServerSession`]: protocol versions 1 and 2, `GET_URCONTROL_VERSION` (5.23.0 for
//! `e-series`, 3.15.8 for `cb3`), output recipes with `NOT_FOUND` for unknown names, input
//! recipes with `IN_USE` when another connection owns a register, `START`/`PAUSE`, text
//! messages. Several clients may be connected at once (a bridge and an `RTDEReceiveInterface`,
//! say). Output packages leave once per controller cycle — 500 Hz (e-Series) or 125 Hz (CB3),
//! on absolute deadlines (`clock_nanosleep`, `TIMER_ABSTIME`) — at each client's frequency.
//! `timestamp` is the simulated time `tick * period` since the plant started, in s.
//!
//! # The URScript emulation (one controller cycle, tick k)
//!
//! 1. Input packages that arrived before the tick are in the registers (the socket is polled
//!    between ticks, so each arrival is time-stamped: that is how the loop latency including
//!    both TCP legs is measured).
//! 2. The program of `ur/rbfst_direct_torque.script`:
//!    * waiting (no program motion yet) or holding after a stop: the arm stands still; a new
//!      value in the watchdog register `input_int_register_24` starts torque control;
//!    * torque control: `direct_torque(tau, friction_comp=False)` with tau from
//!      `input_double_register_24..29`, clamped to the UR10's limits. Like the real function
//!      it compensates gravity itself, with the nominal model (what the controller believes the
//!      arm to be: the perturbation of the true plant is not known to it either). When the
//!      watchdog has not changed for `--miss-limit` cycles the program stops the arm
//!      (`stopj`): the plant's safe torque (joint damping) plus gravity holding, until it is
//!      slow, then it stands still (position hold) until the watchdog moves again.
//! 3. The output package of state k goes out, then the plant integrates over [t_k, t_k+1).
//!    A torque written in answer to state k is thus applied over [t_k+1, t_k+2): the same
//!    one-sample delay as the iceoryx2 loop, at the robot's period.
//!
//! The bridge also writes `input_double_register_30` (the robot timestamp of the state it
//! answers) and `input_double_register_31` (the controller's time of that state): the plant
//! uses them for the latency and to align its metrics with the controller's time axis. The
//! run (metrics, `--duration`) starts at the controller's t = 0 and the plant exits when it
//! is over, closing every connection.
//!
//! `--trace` writes one CSV row per tick: the state, the applied torque `tau` (gravity
//! included), the mode (0 waiting, 1 torque, 2 stopping, 3 holding), and, for the bridge's
//! envelope tests, `dtq1..6` (the `direct_torque` argument: the registers as applied, 0 out
//! of torque control), `echo_tick` (the state those registers answer) and `input_packages`.
//!
//! Options of the iceoryx2 plant that have no meaning here are ignored: `--prefix`,
//! `--period-ns` (the period is the robot's: 2 ms, or 8 ms for `cb3`), `--lockstep` (a UR
//! controller never waits for its client) and `--busy-poll`. `--miss-limit` is the script's
//! watchdog (cycles), `--handshake-timeout` how long to wait for torque control to start.
//!
//! # Real-time notes
//!
//! One thread does the network and the physics. Its per-tick work does not allocate once the
//! connections are set up, except in the RTDE session's packet handling (an input package
//! becomes a `SessionEvent` with owned names) and for log lines on connection events; the
//! statistics, the metrics, the trace and the log go to a second thread through wait-free
//! queues, as in the iceoryx2 plant.

use anyhow::{bail, Context, Result};
use rbfst_controller::{dynamics, JointVec, Mat3, Model, Trajectory, Workspace, NJ, TORQUE_LIMITS_NM};
use rbfst_ipc::rt::{self, now_ns, ns_histogram, sleep_until_ns, Percentiles, RtOptions};
use rbfst_plant::limits::{check_joint_limits, LimitViolation};
use rbfst_plant::{Plant, PlantConfig};
use rbfst_rtde::{
    encode_versioned, ControllerModel, Direction, FrameReader, InputRegistry, MessageLevel, Packet, RtdeError, ServerSession, SessionEvent, TextMessage, UrModel, Value, VariableStore, PROTOCOL_V1,
};
use rbfst_scenario::metrics::TrackingMetrics;
use rbfst_scenario::scenario::{tick_time_s, DesiredTrajectory};
use rbfst_wire::eprintln_line as eprintln;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// First torque register: `input_double_register_24..29` (the bridge's `--registers 24`).
pub const TORQUE_REGISTER: usize = 24;
/// `input_double_register_30`: robot timestamp of the state the torque answers, s.
pub const ECHO_REGISTER: usize = TORQUE_REGISTER + NJ;
/// `input_double_register_31`: the controller's time of that state, s.
pub const TIME_REGISTER: usize = TORQUE_REGISTER + NJ + 1;
/// Watchdog: `input_int_register_24`, a counter the bridge increments with every torque.
pub const WATCHDOG_REGISTER: usize = 24;

/// Most connections served at once (a UR controller accepts a handful).
const MAX_CONNECTIONS: usize = 16;
/// A client that has not started its RTDE output stream this long after connecting is
/// dropped, as a UR controller drops a silent client: an idle connection cannot hold a slot.
const START_TIMEOUT_NS: u64 = 5_000_000_000;
/// A client that leaves a packet half sent this long is dropped (slowloris, a truncated packet).
const PARTIAL_TIMEOUT_NS: u64 = 2_000_000_000;
/// A client that leaves this much output unread is dropped (slow reader).
const MAX_BACKLOG: usize = 1 << 20;
/// Ring of send times, by tick, for the latency of late answers.
const SENT_RING: usize = 4096;
/// Below this joint speed (rad/s) a stopping arm is at rest.
const REST_SPEED: f64 = 1e-3;
/// A stop lasts at most this long before the arm is held, s.
const MAX_STOP_S: f64 = 0.5;

/// Options of the RTDE plant (from the `plant` command line).
#[derive(Clone, Debug)]
pub struct Options {
    /// Address to listen on, e.g. `127.0.0.2:30004`.
    pub addr: String,
    /// `e-series` (5.23.0, 500 Hz) or `cb3` (3.15.8, 125 Hz).
    pub model: String,
    /// quintic | sine | PATH.csv.
    pub trajectory: String,
    /// Controller name, for the summary.
    pub controller: String,
    /// Run length from the controller's t = 0, s (default: the trajectory's).
    pub duration: Option<f64>,
    /// Watchdog: cycles without a new watchdog value before the program stops the arm.
    pub miss_limit: u32,
    /// Disturbance amplitude, N m.
    pub disturbance: Option<f64>,
    /// Seconds to wait for torque control to start.
    pub handshake_timeout: f64,
    /// Summary JSON.
    pub summary: Option<PathBuf>,
    /// CSV trace of every tick.
    pub trace: Option<PathBuf>,
    /// No status line each second.
    pub quiet: bool,
    /// Core to pin to.
    pub cpu: Option<usize>,
    /// Do not pin.
    pub no_pin: bool,
    /// No SCHED_FIFO / mlockall.
    pub no_rt: bool,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// A protective stop at this run time, s (`--rtde-protective-stop-at`).
    pub protective_stop_at: Option<f64>,
}

/// The program's state (the emulated URScript thread).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// Program started, no torque yet: the arm stands still.
    Waiting = 0,
    /// `direct_torque` every cycle.
    Torque = 1,
    /// Watchdog stale: `stopj`, decelerating.
    Stopping = 2,
    /// Stopped: the arm stands still until the watchdog moves.
    Holding = 3,
}

/// What one controller cycle did (to the statistics thread).
#[derive(Clone, Copy, Debug)]
struct Rec {
    tick: u64,
    q: [f64; NJ],
    qd: [f64; NJ],
    /// Torque applied over [t_k, t_k+1), N m.
    tau: [f64; NJ],
    /// The `direct_torque` argument of this cycle (the registers, clamped; gravity excluded),
    /// N m; 0 when the program is not in torque control.
    direct: [f64; NJ],
    /// Robot tick of the state the applied registers answer (-1: none).
    echo_tick: i64,
    mode: Mode,
    lateness_ns: u64,
    work_ns: u64,
    /// In the run window: trajectory time, s.
    run_t: Option<f64>,
    /// Robot tick of the controller's t = 0, once torque control started.
    run_from: Option<u64>,
    /// Torque mode and the registers do not answer state k-1.
    missed: bool,
    /// Non-finite register values replaced by 0.
    rejected: bool,
    entered_torque: bool,
    entered_stop: bool,
    consecutive_misses: u64,
    /// Input packages received so far (any client).
    input_packages: u64,
}

/// Everything the I/O side reports to the statistics thread. Not boxed: a box per tick would
/// allocate on the real-time thread; the queue's slots are preallocated.
#[allow(clippy::large_enum_variant)]
enum Note {
    Tick(Rec),
    /// Loop latency of one answer: state package written → its answer read, ns.
    Latency(u64),
    Log(String),
}

#[derive(Clone, Copy, Debug, Default)]
struct Registers {
    tau: [f64; NJ],
    echo_ts: f64,
    ctrl_t: f64,
    watchdog: i32,
}

struct Conn {
    stream: TcpStream,
    peer: SocketAddr,
    session: ServerSession,
    reader: FrameReader,
    out: Vec<u8>,
    close: Option<String>,
    /// When it connected, `CLOCK_MONOTONIC` ns.
    opened_ns: u64,
    /// When its last byte arrived, ns.
    last_rx_ns: u64,
}

impl Conn {
    /// Why this connection must go now, if it must: no RTDE start within
    /// [`START_TIMEOUT_NS`], or a packet left half sent for [`PARTIAL_TIMEOUT_NS`].
    fn stale(&self, now_ns: u64) -> Option<String> {
        if !self.session.is_started() && now_ns.saturating_sub(self.opened_ns) > START_TIMEOUT_NS {
            return Some(format!("no RTDE start within {} s of connecting: dropped (idle client)", START_TIMEOUT_NS / 1_000_000_000));
        }
        if self.reader.buffered() > 0 && now_ns.saturating_sub(self.last_rx_ns) > PARTIAL_TIMEOUT_NS {
            return Some(format!("a packet left half sent for {} s: dropped (truncated packet or slow sender)", PARTIAL_TIMEOUT_NS / 1_000_000_000));
        }
        None
    }
}

/// The client's bytes → the session's answers (appended to `out`) and events: what
/// `ServerSession::handle_bytes` does, plus one leniency of a real controller: a name list
/// that ends with a comma (ur_rtde 1.6 sends `a,b,c,`) has no empty last name. Only lost
/// framing is an error.
fn handle_client_bytes(session: &mut ServerSession, reader: &mut FrameReader, bytes: &[u8], out: &mut Vec<u8>) -> Result<Vec<SessionEvent>, RtdeError> {
    reader.push(bytes);
    let mut events = Vec::new();
    loop {
        let reply = match reader.next_packet() {
            Ok(None) => break,
            Ok(Some(mut p)) => {
                if let Packet::SetupOutputs { variables, .. } | Packet::SetupInputs { variables } = &mut p {
                    while variables.len() > 1 && variables.last().is_some_and(|v| v.is_empty()) {
                        variables.pop();
                    }
                }
                let r = session.handle(p);
                reader.set_protocol_version(session.protocol_version());
                r
            }
            Err(e) if e.is_fatal() => return Err(e),
            Err(e) => {
                let text = format!("bad packet: {e}");
                let mut message = text.clone();
                let mut cut = message.len().min(255);
                while !message.is_char_boundary(cut) {
                    cut -= 1;
                }
                message.truncate(cut);
                rbfst_rtde::Reply { packets: vec![Packet::TextMessage(TextMessage { level: MessageLevel::Error, message, source: "RTDE".into() })], event: Some(SessionEvent::Refused(text)) }
            }
        };
        for p in &reply.packets {
            encode_versioned(p, session.protocol_version(), out)?;
        }
        events.extend(reply.event);
    }
    Ok(events)
}

#[derive(Clone, Copy, Debug, Default)]
struct NetCounters {
    accepted: u64,
    refused_full: u64,
    closed_by_client: u64,
    slow_dropped: u64,
    framing_lost: u64,
    idle_dropped: u64,
    io_errors: u64,
    bad_packets: u64,
    input_packages: u64,
    bytes_in: u64,
    bytes_out: u64,
}

struct Server {
    listener: TcpListener,
    conns: Vec<Conn>,
    model: Arc<dyn ControllerModel>,
    registry: InputRegistry,
    buf: Vec<u8>,
    fds: Vec<libc::pollfd>,
    tau_names: [String; NJ],
    echo_name: String,
    time_name: String,
    wd_name: String,
    sent: Vec<(u64, u64)>,
    period_s: f64,
    net: NetCounters,
}

fn is_would_block(e: &std::io::Error) -> bool {
    matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut)
}

impl Server {
    fn new(listener: TcpListener, model: Arc<dyn ControllerModel>, period_s: f64) -> Self {
        Server {
            listener,
            conns: Vec::with_capacity(MAX_CONNECTIONS),
            model,
            registry: InputRegistry::new(),
            buf: vec![0; 64 * 1024],
            fds: Vec::with_capacity(MAX_CONNECTIONS + 1),
            tau_names: std::array::from_fn(|i| format!("input_double_register_{}", TORQUE_REGISTER + i)),
            echo_name: format!("input_double_register_{ECHO_REGISTER}"),
            time_name: format!("input_double_register_{TIME_REGISTER}"),
            wd_name: format!("input_int_register_{WATCHDOG_REGISTER}"),
            sent: vec![(u64::MAX, 0); SENT_RING],
            period_s,
            net: NetCounters::default(),
        }
    }

    /// Blocks in ppoll on the listener and every connection until `until_ns` at the latest,
    /// serving whatever arrives.
    fn wait_until(&mut self, until_ns: u64, regs: &mut Registers, store: &mut VariableStore, notes: &mut rtrb::Producer<Note>) {
        loop {
            let now = now_ns();
            if now >= until_ns {
                return;
            }
            let left = until_ns - now;
            self.fds.clear();
            self.fds.push(libc::pollfd { fd: self.listener.as_raw_fd(), events: libc::POLLIN, revents: 0 });
            for c in &self.conns {
                let events = libc::POLLIN | if c.out.is_empty() { 0 } else { libc::POLLOUT };
                self.fds.push(libc::pollfd { fd: c.stream.as_raw_fd(), events, revents: 0 });
            }
            let ts = libc::timespec { tv_sec: (left / 1_000_000_000) as libc::time_t, tv_nsec: (left % 1_000_000_000) as libc::c_long };
            // SAFETY: valid array of pollfd of the given length, valid timespec, no sigmask.
            let r = unsafe { libc::ppoll(self.fds.as_mut_ptr(), self.fds.len() as libc::nfds_t, &ts, std::ptr::null()) };
            if r > 0 {
                self.service(regs, store, notes);
            }
        }
    }

    /// Non-blocking: accepts, reads and answers, flushes pending output.
    fn service(&mut self, regs: &mut Registers, store: &mut VariableStore, notes: &mut rtrb::Producer<Note>) {
        let now = now_ns();
        for c in self.conns.iter_mut().filter(|c| c.close.is_none()) {
            if let Some(why) = c.stale(now) {
                self.net.idle_dropped += 1;
                c.close = Some(why);
            }
        }
        self.reap(notes);
        loop {
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    if self.conns.len() >= MAX_CONNECTIONS {
                        // Full: the oldest client that never started makes room, as it would
                        // be dropped soon anyway; streaming clients keep their slots.
                        if let Some(old) = self.conns.iter_mut().filter(|c| !c.session.is_started()).min_by_key(|c| c.opened_ns) {
                            self.net.idle_dropped += 1;
                            old.close = Some(format!("evicted for {peer}: every slot was taken and it had not started"));
                        }
                        self.reap(notes);
                    }
                    if self.conns.len() >= MAX_CONNECTIONS {
                        self.net.refused_full += 1;
                        let _ = notes.push(Note::Log(format!("plant: RTDE: refusing {peer}: already {MAX_CONNECTIONS} clients")));
                        drop(stream);
                        continue;
                    }
                    if stream.set_nonblocking(true).is_err() {
                        continue;
                    }
                    let _ = stream.set_nodelay(true);
                    self.net.accepted += 1;
                    let _ = notes.push(Note::Log(format!("plant: RTDE: client {peer} connected")));
                    let session = ServerSession::new(self.model.clone(), self.registry.clone());
                    let mut reader = FrameReader::new(Direction::ClientToServer);
                    reader.set_protocol_version(PROTOCOL_V1); // until the client negotiates
                    let now = now_ns();
                    self.conns.push(Conn { stream, peer, session, reader, out: Vec::with_capacity(16 * 1024), close: None, opened_ns: now, last_rx_ns: now });
                }
                Err(e) if is_would_block(&e) => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.net.io_errors += 1;
                    let _ = notes.push(Note::Log(format!("plant: RTDE: accept failed: {e}")));
                    break;
                }
            }
        }
        for i in 0..self.conns.len() {
            self.read_conn(i, regs, store, notes);
            flush(&mut self.conns[i], &mut self.net);
        }
        self.reap(notes);
    }

    fn read_conn(&mut self, i: usize, regs: &mut Registers, store: &mut VariableStore, notes: &mut rtrb::Producer<Note>) {
        loop {
            let c = &mut self.conns[i];
            if c.close.is_some() {
                return;
            }
            let n = match c.stream.read(&mut self.buf) {
                Ok(0) => {
                    self.net.closed_by_client += 1;
                    c.close = Some("closed by the client".into());
                    return;
                }
                Ok(n) => n,
                Err(e) if is_would_block(&e) => return,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.net.io_errors += 1;
                    c.close = Some(format!("read failed: {e}"));
                    return;
                }
            };
            self.net.bytes_in += n as u64;
            let arrived = now_ns();
            c.last_rx_ns = arrived;
            let events = match handle_client_bytes(&mut c.session, &mut c.reader, &self.buf[..n], &mut c.out) {
                Ok(ev) => ev,
                Err(e) => {
                    self.net.framing_lost += 1;
                    c.close = Some(format!("RTDE framing lost ({e}): connection closed"));
                    return;
                }
            };
            let peer = c.peer;
            for ev in events {
                match ev {
                    SessionEvent::Inputs { values, .. } => {
                        self.net.input_packages += 1;
                        self.apply_inputs(&values, regs, store, arrived, notes);
                    }
                    SessionEvent::Refused(text) => {
                        self.net.bad_packets += 1;
                        let _ = notes.push(Note::Log(format!("plant: RTDE: {peer}: {text}")));
                    }
                    SessionEvent::OutputsConfigured { recipe_id, frequency } => {
                        let _ = notes.push(Note::Log(format!("plant: RTDE: {peer}: output recipe {recipe_id} at {frequency} Hz")));
                    }
                    SessionEvent::InputsConfigured { recipe_id } => {
                        let _ = notes.push(Note::Log(format!("plant: RTDE: {peer}: input recipe {recipe_id}")));
                    }
                    _ => {}
                }
            }
        }
    }

    fn apply_inputs(&mut self, values: &[(String, Value)], regs: &mut Registers, store: &mut VariableStore, arrived: u64, notes: &mut rtrb::Producer<Note>) {
        let mut new_echo = false;
        for (name, v) in values {
            // Input registers read back as outputs, as on the controller.
            store.set(name, *v);
            if let Some(j) = self.tau_names.iter().position(|n| n == name) {
                regs.tau[j] = v.as_f64().unwrap_or(f64::NAN);
            } else if *name == self.echo_name {
                let x = v.as_f64().unwrap_or(0.0);
                new_echo |= x != regs.echo_ts;
                regs.echo_ts = x;
            } else if *name == self.time_name {
                regs.ctrl_t = v.as_f64().unwrap_or(0.0);
            } else if *name == self.wd_name {
                regs.watchdog = v.as_i64().unwrap_or(0) as i32;
            }
        }
        if new_echo && regs.echo_ts.is_finite() && regs.echo_ts >= 0.0 {
            let tick = (regs.echo_ts / self.period_s).round() as u64;
            let (t, sent) = self.sent[(tick % SENT_RING as u64) as usize];
            if t == tick {
                let _ = notes.push(Note::Latency(arrived.saturating_sub(sent).max(1)));
            }
        }
    }

    /// Sends output packages due this cycle to every client.
    fn publish(&mut self, tick: u64, store: &VariableStore) {
        for c in &mut self.conns {
            if c.close.is_none() && c.session.on_controller_tick(store, &mut c.out).is_err() {
                c.close = Some("output recipe does not match the values".into());
            }
            flush(c, &mut self.net);
        }
        self.sent[(tick % SENT_RING as u64) as usize] = (tick, now_ns());
    }

    fn reap(&mut self, notes: &mut rtrb::Producer<Note>) {
        if self.conns.iter().all(|c| c.close.is_none()) {
            return;
        }
        for c in &self.conns {
            if let Some(why) = &c.close {
                let _ = notes.push(Note::Log(format!("plant: RTDE: client {} gone: {why}", c.peer)));
            }
        }
        // Dropping a session releases its input registers.
        self.conns.retain(|c| c.close.is_none());
    }
}

/// Writes as much pending output as the socket takes; a client that stops reading is dropped.
fn flush(c: &mut Conn, net: &mut NetCounters) {
    if c.close.is_some() || c.out.is_empty() {
        return;
    }
    let mut written = 0;
    while written < c.out.len() {
        match c.stream.write(&c.out[written..]) {
            Ok(0) => {
                c.close = Some("socket closed".into());
                break;
            }
            Ok(n) => written += n,
            Err(e) if is_would_block(&e) => break,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                net.io_errors += 1;
                c.close = Some(format!("write failed: {e}"));
                break;
            }
        }
    }
    net.bytes_out += written as u64;
    c.out.drain(..written);
    if c.out.len() > MAX_BACKLOG {
        net.slow_dropped += 1;
        c.close = Some(format!("client too slow: {} bytes of output unread", c.out.len()));
    }
}

/// Rotation matrix → rotation vector (UR's pose convention), rad.
fn rotvec(r: &Mat3<f64>) -> [f64; 3] {
    let c = ((r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = c.acos();
    let v = [r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]];
    if angle < 1e-9 {
        return [v[0] / 2.0, v[1] / 2.0, v[2] / 2.0];
    }
    let s = angle.sin();
    if s > 1e-6 {
        let k = angle / (2.0 * s);
        return [v[0] * k, v[1] * k, v[2] * k];
    }
    // angle ~ pi: axis from the diagonal.
    let axis = [((r[(0, 0)] + 1.0) / 2.0).max(0.0).sqrt(), ((r[(1, 1)] + 1.0) / 2.0).max(0.0).sqrt(), ((r[(2, 2)] + 1.0) / 2.0).max(0.0).sqrt()];
    let sx = if r[(0, 1)] + r[(1, 0)] >= 0.0 { 1.0 } else { -1.0 };
    let sz = if r[(0, 2)] + r[(2, 0)] >= 0.0 { 1.0 } else { -1.0 };
    [axis[0] * angle, axis[1] * sx * angle, axis[2] * sz * angle]
}

fn model_for(name: &str) -> Result<UrModel> {
    match name {
        "e-series" | "eseries" | "e" => Ok(UrModel::e_series()),
        "cb3" => Ok(UrModel::cb3()),
        other => bail!("--rtde-model {other}: expected e-series or cb3"),
    }
}

#[derive(Default)]
struct StatsOut {
    latency: Option<hdrhistogram::Histogram<u64>>,
    lateness: Option<hdrhistogram::Histogram<u64>>,
    work: Option<hdrhistogram::Histogram<u64>>,
    misses: u64,
    detect_max: u64,
    rejected: u64,
    stale_periods: u64,
    answered: u64,
    resumes: u64,
}

/// Runs the RTDE plant until the run is over (or a signal). Exits 130 on a signal, like the
/// iceoryx2 plant.
pub fn run(o: Options) -> Result<()> {
    let ur = model_for(&o.model)?;
    let version = ur.version;
    let model: Arc<dyn ControllerModel> = Arc::new(ur);
    let rate = model.max_output_frequency();
    let period_ns = (1e9 / rate).round() as u64;
    let dt = period_ns as f64 / 1e9;
    if o.miss_limit == 0 {
        bail!("--miss-limit 0: must be at least 1");
    }
    if let Some(at) = o.protective_stop_at {
        if !(at.is_finite() && at >= 0.0) {
            bail!("--rtde-protective-stop-at {at}: must be a run time >= 0 s");
        }
    }
    let traj = DesiredTrajectory::from_name(&o.trajectory)?;
    let duration = o.duration.unwrap_or_else(|| traj.duration());
    if !(duration.is_finite() && duration > 0.0) {
        bail!("--duration {duration}: must be a positive number of seconds");
    }
    let mut cfg = PlantConfig::default();
    if let Some(d) = o.disturbance {
        if !d.is_finite() || d < 0.0 {
            bail!("--disturbance {d}: must be a finite amplitude >= 0 N m");
        }
        cfg.disturbance_amplitude_nm = d;
    }
    // Keep the integrator's step as at 1 kHz (substeps per ms).
    cfg.substeps = (cfg.substeps as u64 * period_ns).div_ceil(1_000_000).max(1) as u32;
    let last = (duration / dt).round() as u64;
    let mut plant = Plant::new(cfg, traj.start());
    let nominal = Model::ur10();
    let truth = *plant.model();
    let mut ws = Workspace::new();

    let listener = TcpListener::bind(&o.addr).with_context(|| format!("--rtde {}: cannot listen", o.addr))?;
    listener.set_nonblocking(true)?;
    let local = listener.local_addr()?;
    let mut server = Server::new(listener, model.clone(), dt);
    if !o.quiet {
        eprintln!("plant: RTDE server on {local}: simulated UR10 {} ({}), {rate} Hz, URScript program rbfst_direct_torque emulated (torque registers {}..{}, watchdog input_int_register_{}, stop after {} stale cycles)", version, o.model, TORQUE_REGISTER, TORQUE_REGISTER + NJ - 1, WATCHDOG_REGISTER, o.miss_limit);
    }

    let (mut notes, mut rx) = rtrb::RingBuffer::<Note>::new(1 << 16);
    let finished = Arc::new(AtomicBool::new(false));
    let fin2 = finished.clone();
    let quiet = o.quiet;
    let trace_path = o.trace.clone();
    let traj2 = traj.clone();
    let miss_limit = o.miss_limit;
    let stats = std::thread::Builder::new().name("plant-rtde-stats".into()).spawn(move || -> Result<(StatsOut, TrackingMetrics)> {
        let mut st = StatsOut { latency: Some(ns_histogram()), lateness: Some(ns_histogram()), work: Some(ns_histogram()), ..StatsOut::default() };
        let mut metrics = TrackingMetrics::new(last as f64 * dt, dt);
        let mut trace = match &trace_path {
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?);
                writeln!(
                    w,
                    "tick,timestamp,run_t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,tau1,tau2,tau3,tau4,tau5,tau6,mode,missed,lateness_ns,dtq1,dtq2,dtq3,dtq4,dtq5,dtq6,echo_tick,input_packages"
                )?;
                Some(w)
            }
            None => None,
        };
        let mut last_print = Instant::now();
        let mut ticks = 0u64;
        // Ticks before torque control started, kept until the run's origin is known: the
        // origin is the state the first torque answered, a tick or two earlier.
        let mut pre: std::collections::VecDeque<Rec> = std::collections::VecDeque::with_capacity(64);
        let mut origin: Option<u64> = None;
        loop {
            let mut got = false;
            while let Ok(n) = rx.pop() {
                got = true;
                match n {
                    Note::Log(s) => eprintln!("{s}"),
                    Note::Latency(ns) => {
                        st.answered += 1;
                        st.latency.as_mut().unwrap().saturating_record(ns);
                    }
                    Note::Tick(r) => {
                        ticks += 1;
                        st.lateness.as_mut().unwrap().saturating_record(r.lateness_ns.max(1));
                        st.work.as_mut().unwrap().saturating_record(r.work_ns.max(1));
                        if r.entered_stop {
                            st.detect_max = st.detect_max.max(r.consecutive_misses);
                            eprintln!(
                                "plant: watchdog stale at tick {} (t = {:.3} s): no new watchdog value for {miss_limit} cycles; stopping the arm (stopj)",
                                r.tick,
                                tick_time_s(r.tick, period_ns)
                            );
                        }
                        if r.entered_torque {
                            eprintln!("plant: torque control (direct_torque) from tick {} (t = {:.3} s)", r.tick, tick_time_s(r.tick, period_ns));
                        }
                        match (origin, r.run_from) {
                            (Some(k0), _) => account(&mut st, &mut metrics, &traj2, &r, k0, period_ns),
                            (None, Some(k0)) => {
                                origin = Some(k0);
                                for p in pre.drain(..) {
                                    account(&mut st, &mut metrics, &traj2, &p, k0, period_ns);
                                }
                                account(&mut st, &mut metrics, &traj2, &r, k0, period_ns);
                            }
                            (None, None) => {
                                if pre.len() == pre.capacity() {
                                    pre.pop_front();
                                }
                                pre.push_back(r);
                            }
                        }
                        if let Some(w) = trace.as_mut() {
                            let f = |v: &[f64; 6]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",");
                            let rt = r.run_t.map(|t| format!("{t:?}")).unwrap_or_default();
                            writeln!(
                                w,
                                "{},{:?},{},{},{},{},{},{},{},{},{},{}",
                                r.tick,
                                tick_time_s(r.tick, period_ns),
                                rt,
                                f(&r.q),
                                f(&r.qd),
                                f(&r.tau),
                                r.mode as u8,
                                r.missed as u8,
                                r.lateness_ns,
                                f(&r.direct),
                                r.echo_tick,
                                r.input_packages
                            )?;
                        }
                    }
                }
            }
            if !quiet && last_print.elapsed() >= Duration::from_secs(1) {
                let l = st.latency.as_ref().unwrap();
                eprintln!(
                    "plant: tick {ticks}, answers {}, misses {}, loop latency incl. TCP p50 {:.1} µs p99 {:.1} µs max {:.1} µs, wake-up lateness p99 {:.1} µs",
                    st.answered,
                    st.misses,
                    l.value_at_quantile(0.5) as f64 / 1e3,
                    l.value_at_quantile(0.99) as f64 / 1e3,
                    l.max() as f64 / 1e3,
                    st.lateness.as_ref().unwrap().value_at_quantile(0.99) as f64 / 1e3
                );
                last_print = Instant::now();
            }
            if !got {
                if fin2.load(Ordering::Acquire) && rx.is_empty() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        if let Some(mut w) = trace {
            w.flush()?;
        }
        Ok((st, metrics))
    })?;

    let ncpu = core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1);
    let cpu = if o.no_pin { None } else { Some(o.cpu.unwrap_or(0).min(ncpu.saturating_sub(1))) };
    let fifo = if o.no_rt { None } else { Some(o.priority) };
    let grant = rt::setup_realtime("plant", &RtOptions { cpu, fifo_priority: fifo, mlockall: !o.no_rt, cpu_dma_latency: !o.no_rt });

    // ---- the loop ------------------------------------------------------------------------
    let mut store = VariableStore::idle_robot();
    store.set("runtime_state", Value::UInt32(2)); // the program is playing
    store.set("joint_mode", Value::Vector6Int32([253; NJ])); // JOINT_RUNNING
    let mut regs = Registers::default();
    let mut mode = Mode::Waiting;
    let mut hold_ref = regs.watchdog;
    let mut wd_prev = regs.watchdog;
    let mut last_change = 0u64;
    let mut stop_from = 0u64;
    let mut run_from: Option<u64> = None;
    let mut consecutive = 0u64;
    let (mut safe_stops, mut total_misses) = (0u64, 0u64);
    let mut engaged_ever = false;
    let margin = (period_ns / 10).min(200_000);
    let handshake_ticks = (o.handshake_timeout.max(0.0) / dt).ceil() as u64;
    let mut stopped = false;
    let mut timed_out = false;
    let mut protective = false;
    let mut limit_stop: Option<(u64, LimitViolation)> = None;
    let start = now_ns() + 2 * period_ns;
    let mut k = 0u64;
    let mut rec_dropped = 0u64;
    loop {
        if rt::STOP.load(Ordering::Relaxed) {
            stopped = true;
            break;
        }
        let deadline = start + k * period_ns;
        server.wait_until(deadline.saturating_sub(margin), &mut regs, &mut store, &mut notes);
        sleep_until_ns(deadline);
        let woke = now_ns();
        server.service(&mut regs, &mut store, &mut notes);
        let t = tick_time_s(k, period_ns);

        // -- a protective stop (safety_mode 3): the arm stops and holds, the program with it
        if let (Some(at), Some(k0), false) = (o.protective_stop_at, run_from, protective) {
            if k >= k0 && tick_time_s(k - k0, period_ns) >= at {
                protective = true;
                store.set("safety_mode", Value::Int32(3));
                let _ = notes.push(Note::Log(format!("plant: protective stop at tick {k} (run time {at} s): safety_mode 3, the registers are ignored from now on")));
            }
        }
        // -- the arm's own safety limits: a protective stop, as the robot's safety system makes
        //    one (safety_mode 3, robot_mode stays RUNNING, the program stops)
        if limit_stop.is_none() {
            if let Some(v) = check_joint_limits(&plant.q, &plant.qd) {
                limit_stop = Some((k, v));
                if !protective {
                    protective = true;
                    store.set("safety_mode", Value::Int32(3));
                    store.set("runtime_state", Value::UInt32(1));
                    let _ = notes.push(Note::Log(format!(
                        "plant: PROTECTIVE STOP at tick {k}: {v}: safety_mode 3 (PROTECTIVE_STOP), the program stopped; unlock the protective stop and restart the program to go on"
                    )));
                }
            }
        }
        // -- the URScript program, one cycle
        let fresh = regs.watchdog != wd_prev;
        wd_prev = regs.watchdog;
        if fresh {
            last_change = k;
        }
        let mut rec = Rec {
            tick: k,
            q: plant.q.into(),
            qd: plant.qd.into(),
            tau: [0.0; NJ],
            direct: [0.0; NJ],
            echo_tick: -1,
            mode,
            lateness_ns: woke.saturating_sub(deadline),
            work_ns: 0,
            run_t: None,
            run_from: None,
            missed: false,
            rejected: false,
            entered_torque: false,
            entered_stop: false,
            consecutive_misses: 0,
            input_packages: 0,
        };
        match mode {
            Mode::Waiting | Mode::Holding => {
                if regs.watchdog != hold_ref && !protective {
                    mode = Mode::Torque;
                    last_change = k;
                    rec.entered_torque = true;
                    if run_from.is_none() {
                        run_from = Some(run_origin(&regs, k, dt));
                    }
                    engaged_ever = true;
                    consecutive = 0;
                }
            }
            Mode::Torque => {
                if protective {
                    // The robot's own stop, not the script's watchdog.
                    mode = Mode::Stopping;
                    stop_from = k;
                } else if k - last_change >= miss_limit as u64 {
                    mode = Mode::Stopping;
                    stop_from = k;
                    rec.entered_stop = true;
                    safe_stops += 1;
                }
            }
            Mode::Stopping => {
                let slow = plant.qd.iter().all(|v| v.abs() < REST_SPEED);
                if slow || (k - stop_from) as f64 * dt >= MAX_STOP_S {
                    mode = Mode::Holding;
                    hold_ref = regs.watchdog;
                    plant.qd = JointVec::zeros();
                }
            }
        }
        rec.mode = mode;
        let tau: JointVec<f64> = match mode {
            Mode::Torque => {
                // direct_torque(tau, friction_comp=False): registers + the controller's gravity.
                let mut reg = JointVec::from(regs.tau);
                for j in 0..NJ {
                    if !reg[j].is_finite() {
                        reg[j] = 0.0;
                        rec.rejected = true;
                    }
                    reg[j] = reg[j].clamp(-TORQUE_LIMITS_NM[j], TORQUE_LIMITS_NM[j]);
                }
                rec.direct = reg.into();
                if regs.echo_ts.is_finite() && regs.echo_ts >= 0.0 {
                    rec.echo_tick = (regs.echo_ts / dt).round() as i64;
                }
                if !rec.entered_torque {
                    // The registers should answer state k-1 (NaN echo: a miss too).
                    let answered = (regs.echo_ts / dt).round();
                    let fresh_answer = answered >= (k - 1) as f64;
                    if !fresh_answer {
                        rec.missed = true;
                        consecutive += 1;
                        total_misses += 1;
                    } else {
                        consecutive = 0;
                    }
                }
                reg + dynamics::gravity(&nominal, &mut ws, &plant.q)
            }
            // stopj: damping on top of holding gravity (the position controller's work).
            Mode::Stopping => dynamics::gravity(&truth, &mut ws, &plant.q) + plant.safe_torque(),
            Mode::Waiting | Mode::Holding => dynamics::gravity(&truth, &mut ws, &plant.q),
        };
        rec.consecutive_misses = consecutive;
        rec.input_packages = server.net.input_packages;
        rec.tau = tau.into();
        rec.run_from = run_from;
        if let Some(k0) = run_from {
            if k >= k0 {
                rec.run_t = Some(tick_time_s(k - k0, period_ns));
            }
        }

        // -- outputs of state k
        store.set("timestamp", Value::Double(t));
        store.set("actual_q", Value::Vector6D(rec.q));
        store.set("actual_qd", Value::Vector6D(rec.qd));
        store.set("target_q", Value::Vector6D(rec.q));
        store.set("target_qd", Value::Vector6D(rec.qd));
        store.set("target_moment", Value::Vector6D(rec.tau));
        store.set("actual_current_as_torque", Value::Vector6D(rec.tau));
        let (r, p) = dynamics::tool0_pose(&nominal, &mut ws, &plant.q);
        let rv = rotvec(&r);
        let pose = Value::Vector6D([p[0], p[1], p[2], rv[0], rv[1], rv[2]]);
        store.set("actual_TCP_pose", pose);
        store.set("target_TCP_pose", pose);
        server.publish(k, &store);
        server.reap(&mut notes);

        // -- physics over [t_k, t_k+1)
        match mode {
            Mode::Torque | Mode::Stopping => {
                let _ = plant.step(&tau, t, dt);
            }
            Mode::Waiting | Mode::Holding => plant.qd = JointVec::zeros(),
        }
        rec.work_ns = now_ns().saturating_sub(woke);
        store.set("actual_execution_time", Value::Double(rec.work_ns as f64 / 1e6));
        if notes.push(Note::Tick(rec)).is_err() {
            rec_dropped += 1;
        }
        if run_from.is_some_and(|k0| k >= k0 + last) {
            break;
        }
        if !engaged_ever && k >= handshake_ticks {
            timed_out = true;
            break;
        }
        k += 1;
    }
    let ticks_total = k + 1;
    let net = server.net;
    let clients_at_end = server.conns.len();
    drop(server); // closes every connection: the bridge sees the robot go away
    finished.store(true, Ordering::Release);
    let (st, metrics) = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))??;

    let report = metrics.finish(&o.controller);
    let mut summary = serde_json::to_value(&report)?;
    let m = summary.as_object_mut().unwrap();
    let window = metrics.samples();
    m.insert("cycles".into(), window.into());
    m.insert("samples".into(), window.into());
    m.insert("deadline_misses".into(), st.misses.into());
    m.insert("latency_us".into(), serde_json::to_value(Percentiles::from_ns(st.latency.as_ref().unwrap()))?);
    // The controller's compute time does not travel over RTDE: the bridge reports it.
    m.insert("compute_us".into(), serde_json::to_value(Percentiles::default())?);
    m.insert("jitter_us".into(), serde_json::to_value(Percentiles::from_ns(st.lateness.as_ref().unwrap()))?);
    m.insert(
        "faults".into(),
        serde_json::json!({
            "deadline_misses": st.misses,
            "safe_stops": safe_stops,
            "detect_periods_max": st.detect_max,
            "controller_restarts": st.resumes.saturating_sub(1),
            "nonfinite_states": 0,
            "out_of_range_states": 0,
            "stale_periods": st.stale_periods,
            "rejected_torques": st.rejected,
        }),
    );
    m.insert("answered".into(), st.answered.into());
    m.insert("period_ns".into(), period_ns.into());
    m.insert("lockstep".into(), false.into());
    m.insert("wait".into(), "poll".into());
    m.insert("rt".into(), serde_json::to_value(&grant)?);
    m.insert("records_dropped".into(), rec_dropped.into());
    m.insert("transport".into(), "rtde".into());
    m.insert(
        "rtde".into(),
        serde_json::json!({
            "address": local.to_string(),
            "model": o.model,
            "controller_version": version.to_string(),
            "frequency_hz": rate,
            "period_ns": period_ns,
            "ticks_total": ticks_total,
            "run_from_tick": run_from,
            "misses_all_ticks": total_misses,
            "plant_work_us": Percentiles::from_ns(st.work.as_ref().unwrap()),
            "not_over_rtde": "max_abs_s, weight_norm_max, weight_norm_final are 0: the controller's s and ||W|| do not travel over RTDE",
            "latency_note": "latency_us: state package written to the socket -> the input package answering it read from the socket (both TCP legs, the bridge, iceoryx2 and the controller)",
            "registers": {
                "torque": format!("input_double_register_{}..{}", TORQUE_REGISTER, TORQUE_REGISTER + NJ - 1),
                "echo_timestamp": format!("input_double_register_{ECHO_REGISTER}"),
                "controller_time": format!("input_double_register_{TIME_REGISTER}"),
                "watchdog": format!("input_int_register_{WATCHDOG_REGISTER}"),
            },
            "clients_accepted": net.accepted,
            "clients_refused_full": net.refused_full,
            "clients_closed": net.closed_by_client,
            "clients_too_slow": net.slow_dropped,
            "protective_stop": limit_stop.map(|(k, v)| serde_json::json!({"tick": k, "joint": v.joint + 1, "reason": v.to_string()})),
            "framing_lost": net.framing_lost,
            "idle_dropped": net.idle_dropped,
            "io_errors": net.io_errors,
            "bad_packets": net.bad_packets,
            "input_packages": net.input_packages,
            "bytes_in": net.bytes_in,
            "bytes_out": net.bytes_out,
            "clients_at_end": clients_at_end,
        }),
    );
    if let Some(p) = &o.summary {
        std::fs::write(p, serde_json::to_string_pretty(&summary)? + "\n").with_context(|| format!("writing {}", p.display()))?;
    }
    if stopped {
        eprintln!("plant: stopped by signal after {ticks_total} RTDE cycles");
        std::process::exit(130);
    }
    if timed_out {
        bail!("no torque control within {} s: no RTDE client wrote the watchdog register input_int_register_{WATCHDOG_REGISTER} (is rbfst rtde-bridge running against {local}?)", o.handshake_timeout);
    }
    Ok(())
}

/// Adds one tick of the run window (ticks from `k0`) to the metrics and counters.
fn account(st: &mut StatsOut, metrics: &mut TrackingMetrics, traj: &DesiredTrajectory, r: &Rec, k0: u64, period_ns: u64) {
    if r.tick < k0 {
        return;
    }
    let t = tick_time_s(r.tick - k0, period_ns);
    if r.missed {
        st.misses += 1;
    }
    if r.rejected {
        st.rejected += 1;
    }
    if r.mode != Mode::Torque {
        st.stale_periods += 1;
    }
    if r.entered_torque {
        st.resumes += 1;
    }
    let qdes = traj.sample(t).q;
    let z = JointVec::zeros();
    metrics.push(t, &JointVec::from(r.q), &qdes, &JointVec::from(r.tau), &z, 0.0);
}

/// Robot tick at which the controller's time was 0, from the registers of the first torque:
/// (tick of the state answered) - (controller time of that state) / period. Falls back to the
/// previous tick when a client does not write those registers.
fn run_origin(regs: &Registers, k: u64, dt: f64) -> u64 {
    let fallback = k.saturating_sub(1);
    if !(regs.echo_ts.is_finite() && regs.ctrl_t.is_finite()) || (regs.echo_ts == 0.0 && regs.ctrl_t == 0.0) {
        return fallback;
    }
    let answered = (regs.echo_ts / dt).round();
    let origin = answered - (regs.ctrl_t / dt).round();
    if origin >= 0.0 && origin <= k as f64 {
        origin as u64
    } else {
        fallback
    }
}
