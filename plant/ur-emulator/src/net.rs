//! The RTDE side of the emulator: the TCP listener and its connections, each an
//! [`rbfst_rtde::ServerSession`], polled between controller cycles; input packages land in the
//! [`Registers`] and the variable store, output packages leave once per cycle.

use crate::stats::Note;
use crate::{ECHO_REGISTER, TIME_REGISTER, TORQUE_REGISTER, WATCHDOG_REGISTER};
use rbfst_controller::NJ;
use rbfst_ipc::rt::now_ns;
use rbfst_rtde::{
    encode_versioned, ControllerModel, Direction, FrameReader, InputRegistry, MessageLevel, Packet, RtdeError, ServerSession, SessionEvent, TextMessage, Value, VariableStore, PROTOCOL_V1,
};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::sync::Arc;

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

/// The input registers of the script, as the last input packages set them.
#[derive(Clone, Copy, Debug, Default)]
pub struct Registers {
    pub tau: [f64; NJ],
    pub echo_ts: f64,
    pub ctrl_t: f64,
    pub watchdog: i32,
}

/// One client connection.
pub struct Conn {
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

/// The connections' counters of the summary.
#[derive(Clone, Copy, Debug, Default)]
pub struct NetCounters {
    pub accepted: u64,
    pub refused_full: u64,
    pub closed_by_client: u64,
    pub slow_dropped: u64,
    pub framing_lost: u64,
    pub idle_dropped: u64,
    pub io_errors: u64,
    pub bad_packets: u64,
    pub input_packages: u64,
    pub bytes_in: u64,
    pub bytes_out: u64,
}

/// The listener and the connections.
pub struct Server {
    listener: TcpListener,
    /// The open connections.
    pub conns: Vec<Conn>,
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
    /// The counters.
    pub net: NetCounters,
}

fn is_would_block(e: &std::io::Error) -> bool {
    matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut)
}

impl Server {
    /// A server on `listener` for a controller of `model` at a period of `period_s`.
    pub fn new(listener: TcpListener, model: Arc<dyn ControllerModel>, period_s: f64) -> Self {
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
    pub fn wait_until(&mut self, until_ns: u64, regs: &mut Registers, store: &mut VariableStore, notes: &mut rtrb::Producer<Note>) {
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
    pub fn service(&mut self, regs: &mut Registers, store: &mut VariableStore, notes: &mut rtrb::Producer<Note>) {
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
    pub fn publish(&mut self, tick: u64, store: &VariableStore) {
        for c in &mut self.conns {
            if c.close.is_none() && c.session.on_controller_tick(store, &mut c.out).is_err() {
                c.close = Some("output recipe does not match the values".into());
            }
            flush(c, &mut self.net);
        }
        self.sent[(tick % SENT_RING as u64) as usize] = (tick, now_ns());
    }

    pub fn reap(&mut self, notes: &mut rtrb::Producer<Note>) {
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
