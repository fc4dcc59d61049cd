//! The byte link to a controller on a microcontroller (`plant --serial`): the plant's states go
//! out as `rbfst-link` frames over a socket or a tty, the torque frames come back through the
//! resynchronising decoder, and the host injects the link's faults (`--link-fault`).

use crate::link::PlantLink;
use anyhow::{bail, Context, Result};
use rbfst_controller::NJ;
use rbfst_ipc::rt::now_ns;
use rbfst_ipc::transport::StateStamp;
#[cfg(test)]
use rbfst_link::TORQUE_LEN;
use rbfst_link::{robot_hash, Decoded, Decoder, Frame, Hello, StateFrame, TorqueFrame, HEADER_LEN};
use rbfst_wire::samples::{SampleHeader, TorqueSample, KIND_TORQUE, LAYOUT_VERSION};
use std::os::fd::{AsRawFd, OwnedFd};
use std::time::Duration;

/// The board's SysTick: 25 MHz, so one tick of a torque frame's `work_ticks` is 40 ns.
pub const NS_PER_WORK_TICK: u64 = 40;

/// A link fault the host injects (`--link-fault KIND@T[:MS]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkFaultKind {
    /// The state frame goes out with one payload bit flipped (bit 0 of q1's first byte): the
    /// receiver's CRC must refuse it.
    Flip,
    /// The state frame is not sent (lost on the wire; the plant believes it sent it).
    Drop,
    /// No state frame is sent and every byte received is discarded.
    Silence,
}

impl LinkFaultKind {
    /// All kinds.
    pub const ALL: [LinkFaultKind; 3] = [LinkFaultKind::Flip, LinkFaultKind::Drop, LinkFaultKind::Silence];
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            LinkFaultKind::Flip => "flip",
            LinkFaultKind::Drop => "drop",
            LinkFaultKind::Silence => "silence",
        }
    }
    fn bit(self) -> u8 {
        1 << (self as u8)
    }
    /// Duration when `:MS` is not given: one period for flip and drop, 50 ms of silence.
    fn default_ms(self) -> Option<f64> {
        match self {
            LinkFaultKind::Silence => Some(50.0),
            _ => None,
        }
    }
}

/// A bad `--link-fault` argument.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--link-fault {spec:?}: {reason} (expected KIND@T[:MS] with KIND one of flip, drop, silence, T in s (0 ..= 86400, the longest run), MS in ms (0 < MS <= 86400000; default one period, 50 for silence))")]
pub struct LinkFaultError {
    /// The argument.
    pub spec: String,
    /// What is wrong.
    pub reason: String,
}

/// One injected link fault: from simulated time T (s) for MS ms (`None`: one period).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFault {
    /// Which fault.
    pub kind: LinkFaultKind,
    /// Start, simulated s.
    pub at_s: f64,
    /// Duration, ms.
    pub duration_ms: Option<f64>,
}

/// A link fault resolved to ticks: active for `start <= k < end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinkFaultTicks {
    /// Which fault.
    pub kind: LinkFaultKind,
    /// First tick.
    pub start: u64,
    /// One past the last tick.
    pub end: u64,
}

impl LinkFault {
    /// Parses `KIND@T[:MS]`, e.g. `flip@0.05`, `silence@2:50`. The times are read as
    /// `--inject` reads them ([`crate::rt::Injection::parse`]). Not real-time relevant.
    pub fn parse(spec: &str) -> Result<Self, LinkFaultError> {
        let bad = |reason: String| LinkFaultError { spec: spec.to_owned(), reason };
        let (kind, rest) = spec.split_once('@').ok_or_else(|| bad("no '@'".into()))?;
        let kind = LinkFaultKind::ALL.into_iter().find(|k| k.name() == kind).ok_or_else(|| bad(format!("unknown kind '{kind}'")))?;
        let (t, ms) = match rest.split_once(':') {
            Some((t, ms)) => (t, Some(ms)),
            None => (rest, None),
        };
        let at_s: f64 = t.parse().map_err(|_| bad(format!("T = '{t}' is not a number")))?;
        // A run is at most a trajectory's longest duration: bounds the ticks and the wall time.
        let max_s = rbfst_scenario::scenario::MAX_TRAJECTORY_S;
        if !(at_s.is_finite() && (0.0..=max_s).contains(&at_s)) {
            return Err(bad(format!("T = {at_s}: must be in 0 ..= {max_s} s")));
        }
        let duration_ms = match ms {
            Some(m) => {
                let v: f64 = m.parse().map_err(|_| bad(format!("MS = '{m}' is not a number")))?;
                if !(v.is_finite() && v > 0.0 && v <= max_s * 1e3) {
                    return Err(bad(format!("MS = {v}: must be in (0, {}] ms", max_s * 1e3)));
                }
                Some(v)
            }
            None => kind.default_ms(),
        };
        Ok(LinkFault { kind, at_s, duration_ms })
    }

    /// The ticks it covers at a period of `period_ns` (at least one). Not real-time relevant.
    pub fn ticks(&self, period_ns: u64) -> LinkFaultTicks {
        let p = period_ns as f64;
        let start = (self.at_s * 1e9 / p).round() as u64;
        let n = self.duration_ms.map_or(1, |ms| ((ms * 1e6 / p).round() as u64).max(1));
        LinkFaultTicks { kind: self.kind, start, end: start + n }
    }
}

/// The link's counters (the summary's `link` object).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// State frames written whole.
    pub frames_sent: u64,
    /// Torque frames accepted by the decoder.
    pub torques_received: u64,
    /// Frames the decoder refused by their CRC.
    pub crc_errors: u64,
    /// Times the decoder lost the frame alignment.
    pub resyncs: u64,
    /// Bytes the decoder dropped while searching for a start.
    pub bytes_discarded: u64,
    /// State frames that could not be written whole without waiting.
    pub tx_dropped: u64,
    /// State frames sent with a flipped bit (`--link-fault flip`).
    pub flips_injected: u64,
    /// State frames not sent (`--link-fault drop`).
    pub drops_injected: u64,
    /// Ticks under `--link-fault silence`.
    pub silenced_ticks: u64,
    /// Bytes received and discarded under silence.
    pub bytes_silenced: u64,
    /// Hello frames received (the handshake's and any after a firmware reboot).
    pub hellos: u64,
    /// State frames received (the controller never sends one): ignored.
    pub unexpected_frames: u64,
    /// The peer closed the link (end of file on the socket or tty, or a read error).
    pub peer_closed: bool,
}

impl LinkCounters {
    /// The summary's `link` object, with the link's path. Not real-time relevant.
    pub fn to_json(&self, path: &str) -> serde_json::Value {
        serde_json::json!({
            "path": path,
            "frames_sent": self.frames_sent,
            "torques_received": self.torques_received,
            "crc_errors": self.crc_errors,
            "resyncs": self.resyncs,
            "bytes_discarded": self.bytes_discarded,
            "tx_dropped": self.tx_dropped,
            "flips_injected": self.flips_injected,
            "drops_injected": self.drops_injected,
            "silenced_ticks": self.silenced_ticks,
            "bytes_silenced": self.bytes_silenced,
            "hellos": self.hellos,
            "unexpected_frames": self.unexpected_frames,
            "peer_closed": self.peer_closed,
        })
    }
}

/// Why a send or a receive on the link failed (counted by the loop).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The frame could not be written whole without waiting (`written` bytes went out).
    #[error("state frame not written whole ({written} bytes)")]
    TxDropped {
        /// Bytes written (a partial frame: the receiver resynchronises).
        written: usize,
    },
    /// A read or write failed with this errno.
    #[error("link I/O error (errno {0})")]
    Io(i32),
}

/// The serial link: a non-blocking fd, the decoder, the newest torque, the faults to inject.
pub struct SerialLink {
    fd: OwnedFd,
    decoder: Decoder,
    /// seq of the next state frame (from 1).
    next_seq: u32,
    /// The last state frame's (seq, CLOCK_MONOTONIC stamp ns).
    last_pub: (u32, u64),
    /// The newest torque frame not handed out yet.
    latest: Option<TorqueFrame>,
    /// The newest hello frame not handed out yet.
    hello: Option<Hello>,
    faults: Vec<LinkFaultTicks>,
    /// Which silences have begun (a silence lasts its MS of wall time from the first state of
    /// its window: in lockstep too, where the plant stops at that tick until an answer comes).
    silence_begun: Vec<bool>,
    /// CLOCK_MONOTONIC ns until which the link is silent: nothing sent, every byte discarded.
    silent_until_ns: u64,
    counters: LinkCounters,
}

/// What `--serial` names.
#[derive(Debug, PartialEq, Eq)]
enum Target<'a> {
    Tcp(&'a str),
    Unix(&'a str),
    Path(&'a str),
}

fn target(spec: &str) -> Result<Target<'_>> {
    let t = if let Some(a) = spec.strip_prefix("tcp:") {
        Target::Tcp(a)
    } else if let Some(p) = spec.strip_prefix("unix:") {
        Target::Unix(p)
    } else {
        Target::Path(spec)
    };
    match t {
        Target::Tcp(a) if a.rsplit_once(':').is_none_or(|(h, p)| h.is_empty() || p.parse::<u16>().is_err()) => {
            bail!("--serial {spec:?}: '{a}' is not HOST:PORT (expected PATH, unix:PATH or tcp:HOST:PORT, PORT in 0..=65535)")
        }
        Target::Unix("") | Target::Path("") => bail!("--serial {spec:?}: empty path (expected PATH, unix:PATH or tcp:HOST:PORT)"),
        t => Ok(t),
    }
}

/// A tty (or pty) in raw mode: no echo, no line discipline, 8 bits (`cfmakeraw`).
fn make_raw(fd: &OwnedFd) -> std::io::Result<()> {
    // SAFETY: `fd` is open; `tio` is written by tcgetattr before it is read.
    unsafe {
        if libc::isatty(fd.as_raw_fd()) != 1 {
            return Ok(());
        }
        let mut tio = std::mem::zeroed::<libc::termios>();
        if libc::tcgetattr(fd.as_raw_fd(), &mut tio) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut tio);
        if libc::tcsetattr(fd.as_raw_fd(), libc::TCSANOW, &tio) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Opens what `--serial` names, non-blocking. Not real-time relevant.
fn open(spec: &str) -> Result<OwnedFd> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    use std::os::unix::net::UnixStream;
    let ctx = || format!("--serial {spec:?}: cannot open it (expected PATH of a tty or a unix socket, unix:PATH or tcp:HOST:PORT)");
    let fd: OwnedFd = match target(spec)? {
        Target::Tcp(addr) => {
            let s = std::net::TcpStream::connect(addr).with_context(ctx)?;
            s.set_nodelay(true).with_context(ctx)?;
            s.set_nonblocking(true).with_context(ctx)?;
            s.into()
        }
        Target::Unix(p) => {
            let s = UnixStream::connect(p).with_context(ctx)?;
            s.set_nonblocking(true).with_context(ctx)?;
            s.into()
        }
        Target::Path(p) if std::fs::metadata(p).is_ok_and(|m| m.file_type().is_socket()) => {
            let s = UnixStream::connect(p).with_context(ctx)?;
            s.set_nonblocking(true).with_context(ctx)?;
            s.into()
        }
        Target::Path(p) => {
            let f = std::fs::OpenOptions::new().read(true).write(true).custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK).open(p).with_context(ctx)?;
            let fd: OwnedFd = f.into();
            make_raw(&fd).with_context(|| format!("--serial {spec:?}: cannot put the tty in raw mode"))?;
            fd
        }
    };
    Ok(fd)
}

impl SerialLink {
    /// Opens `--serial SPEC` (`PATH`, `unix:PATH`, `tcp:HOST:PORT`) with the faults to inject at
    /// a period of `period_ns`. Not real-time relevant.
    pub fn open(spec: &str, faults: &[LinkFault], period_ns: u64) -> Result<Self> {
        let fd = open(spec)?;
        Ok(SerialLink {
            fd,
            decoder: Decoder::new(),
            next_seq: 1,
            last_pub: (0, 0),
            latest: None,
            hello: None,
            faults: faults.iter().map(|f| f.ticks(period_ns)).collect(),
            silence_begun: vec![false; faults.len()],
            silent_until_ns: 0,
            counters: LinkCounters::default(),
        })
    }

    /// [`Self::open`], retried every 20 ms for up to `timeout` while the socket does not exist
    /// yet or refuses the connection (QEMU may still be starting). Not real-time relevant.
    pub fn connect(spec: &str, faults: &[LinkFault], period_ns: u64, timeout: Duration) -> Result<Self> {
        let end = std::time::Instant::now() + timeout;
        loop {
            match Self::open(spec, faults, period_ns) {
                Err(e)
                    if std::time::Instant::now() < end
                        && e.downcast_ref::<std::io::Error>().is_some_and(|io| matches!(io.kind(), std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused)) =>
                {
                    std::thread::sleep(Duration::from_millis(20));
                }
                r => return r,
            }
        }
    }

    /// The counters so far. Real-time safe.
    pub fn counters(&self) -> LinkCounters {
        let d = self.decoder.stats();
        LinkCounters { crc_errors: d.crc_errors.into(), resyncs: d.resyncs.into(), bytes_discarded: d.bytes_discarded.into(), ..self.counters }
    }

    /// The handshake: reads until a hello frame, and refuses one of another arm than `robot`
    /// (the configuration's robot name, e.g. "ur10") or of another period than `period_ns`.
    /// Not real-time relevant.
    pub fn wait_for_hello(&mut self, timeout: Duration, robot: &str, period_ns: u64) -> Result<Hello> {
        let end = now_ns().saturating_add(timeout.as_nanos() as u64);
        loop {
            self.pump().map_err(|e| anyhow::anyhow!("waiting for the hello frame: {e}"))?;
            if let Some(h) = self.hello.take() {
                let want = robot_hash(robot);
                if h.robot_hash != want {
                    bail!("the controller's hello: robot_hash = 0x{:08x}, expected 0x{want:08x} (robot_hash(\"{robot}\"), the configured robot): its model is of another arm", h.robot_hash);
                }
                if u64::from(h.period_ns) != period_ns {
                    bail!("the controller's hello: period_ns = {}, expected {period_ns} (the plant's loop.period_ns)", h.period_ns);
                }
                // Torques sent before the hello answer no state of this run.
                self.latest = None;
                return Ok(h);
            }
            let now = now_ns();
            if now >= end || self.counters.peer_closed {
                let c = self.counters();
                let why = if c.peer_closed { "the peer closed the link" } else { "timed out" };
                bail!("no hello frame from the controller within {:.1} s ({why}; crc errors {}, bytes discarded {})", timeout.as_secs_f64(), c.crc_errors, c.bytes_discarded);
            }
            self.poll(end - now);
        }
    }

    /// Starts each silence whose window has come: silent for its length in wall time less half
    /// a period (so that in real time it covers exactly its ticks, whatever the wake-up jitter
    /// below half a period). Tick 0 (a new run on the same link) re-arms them.
    fn begin_silences(&mut self, tick: u64, period_ns: u64, now: u64) {
        if tick == 0 {
            self.silence_begun.fill(false);
        }
        for (f, begun) in self.faults.iter().zip(self.silence_begun.iter_mut()) {
            if f.kind == LinkFaultKind::Silence && !*begun && f.start <= tick {
                *begun = true;
                self.silent_until_ns = self.silent_until_ns.max(now + (f.end - f.start) * period_ns - period_ns / 2);
            }
        }
    }

    /// The link faults active at tick k.
    fn faults_at(&self, k: u64) -> u8 {
        self.faults.iter().filter(|f| f.start <= k && k < f.end).fold(0, |m, f| m | f.kind.bit())
    }

    /// Reads every byte available (a fixed stack buffer) into the decoder; under silence
    /// discards them; nothing once the link is closed. Real-time safe: non-blocking reads only.
    fn pump(&mut self) -> Result<(), LinkError> {
        if self.counters.peer_closed {
            return Ok(());
        }
        let mut buf = [0u8; 512];
        loop {
            // SAFETY: `buf` is valid for `buf.len()` bytes; the fd is open.
            let n = unsafe { libc::read(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
            match n {
                0 => {
                    self.counters.peer_closed = true;
                    return Ok(());
                }
                n if n > 0 => self.feed(&buf[..n as usize]),
                _ => {
                    let e = std::io::Error::last_os_error().raw_os_error().unwrap_or(0);
                    return match e {
                        libc::EAGAIN | libc::EINTR => Ok(()),
                        // A reset or a vanished device: the link is gone (the waits then sleep).
                        e => {
                            self.counters.peer_closed = true;
                            Err(LinkError::Io(e))
                        }
                    };
                }
            }
        }
    }

    /// Decodes received bytes: keeps the newest torque and hello.
    fn feed(&mut self, bytes: &[u8]) {
        if now_ns() < self.silent_until_ns {
            self.counters.bytes_silenced += bytes.len() as u64;
            return;
        }
        let (latest, hello, c) = (&mut self.latest, &mut self.hello, &mut self.counters);
        self.decoder.push_all(bytes, &mut |d| match d {
            Decoded::Frame(Frame::Torque(t)) => {
                c.torques_received += 1;
                *latest = Some(t);
            }
            Decoded::Frame(Frame::Hello(h)) => {
                c.hellos += 1;
                *hello = Some(h);
            }
            Decoded::Frame(Frame::State(_)) => c.unexpected_frames += 1,
            Decoded::CrcError => {}
        });
    }

    /// Waits at most `ns` for the fd to become readable (ppoll; a closed link just sleeps).
    fn poll(&self, ns: u64) {
        let fd = if self.counters.peer_closed { -1 } else { self.fd.as_raw_fd() };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec { tv_sec: (ns / 1_000_000_000) as libc::time_t, tv_nsec: (ns % 1_000_000_000) as libc::c_long };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    }

    /// The loop's torque sample of a torque frame: widened to f64, the firmware's work as
    /// compute time, the hello count as the controller's id (a reboot is a restart).
    fn sample(&self, f: &TorqueFrame) -> TorqueSample {
        let now = now_ns();
        let state_t_ns = if f.seq == self.last_pub.0 { self.last_pub.1 } else { 0 };
        TorqueSample {
            header: SampleHeader { layout_version: LAYOUT_VERSION, kind: KIND_TORQUE, seq: f.seq.into(), t_ns: now },
            tau: f.tau.map(f64::from),
            flags: rbfst_wire::samples::torque_flags::from_core(f.flags),
            sender_pid: self.counters.hellos.clamp(1, u64::from(u32::MAX)) as u32,
            compute_ns: u64::from(f.work_ticks) * NS_PER_WORK_TICK,
            state_t_ns,
            s: f.s.map(f64::from),
            weight_norm: f.weight_norm.into(),
            u_st: [0.0; NJ],
        }
    }

    /// The newest torque with seq >= `min_seq`, handed out once.
    fn take(&mut self, min_seq: u64) -> Option<TorqueSample> {
        let t = self.latest.filter(|t| u64::from(t.seq) >= min_seq)?;
        self.latest = None;
        Some(self.sample(&t))
    }

    /// Writes one whole frame without waiting, or counts it dropped.
    fn write_frame(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        // SAFETY: `bytes` is valid for its length; the fd is open.
        let n = unsafe { libc::write(self.fd.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
        if n == bytes.len() as isize {
            self.counters.frames_sent += 1;
            return Ok(());
        }
        self.counters.tx_dropped += 1;
        if n >= 0 {
            Err(LinkError::TxDropped { written: n as usize })
        } else {
            Err(LinkError::Io(std::io::Error::last_os_error().raw_os_error().unwrap_or(0)))
        }
    }
}

impl PlantLink for SerialLink {
    type PublishError = LinkError;
    type ReceiveError = LinkError;

    /// The state as f32 in a [`StateFrame`] (its own seq from 1), written whole without
    /// waiting; under an injected fault flipped, not sent, or silenced. Real-time safe.
    fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; NJ], qd: &[f64; NJ], flags: u32) -> Result<StateStamp, LinkError> {
        let (seq, t_ns) = (self.next_seq, now_ns());
        self.next_seq = self.next_seq.wrapping_add(1).max(1);
        self.last_pub = (seq, t_ns);
        let stamp = StateStamp { seq: seq.into(), t_ns };
        let frame = StateFrame { seq, tick: tick as u32, q: q.map(|x| x as f32), qd: qd.map(|x| x as f32), flags };
        let mut bytes = frame.encode();
        let mask = self.faults_at(tick);
        self.begin_silences(tick, period_ns, t_ns);
        if t_ns < self.silent_until_ns {
            self.counters.silenced_ticks += 1;
            return Ok(stamp);
        }
        if mask & LinkFaultKind::Drop.bit() != 0 {
            self.counters.drops_injected += 1;
            return Ok(stamp);
        }
        if mask & LinkFaultKind::Flip.bit() != 0 {
            bytes[HEADER_LEN] ^= 0x01;
            self.counters.flips_injected += 1;
        }
        self.write_frame(&bytes)?;
        Ok(stamp)
    }

    /// Waits (at most 2 s) for the controller's answer to the end-of-run state, so that the
    /// link is not closed under it (QEMU drops a chardev's unread bytes on hang-up). Not
    /// real-time relevant (after the loop).
    fn end_of_run(&mut self, seq: u64) {
        let end = now_ns() + 2_000_000_000;
        while !self.counters.peer_closed && now_ns() < end {
            if let Ok(Some(_)) | Err(_) = self.wait_torque(seq, Duration::from_millis(20)) {
                return;
            }
        }
    }

    /// Reads and decodes until a torque with seq >= `min_seq` arrives, waiting in ppoll (ns
    /// timeout) on the fd. Real-time safe: ppoll is the one blocking call.
    fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, LinkError> {
        let end = now_ns().saturating_add(timeout.as_nanos() as u64);
        loop {
            self.pump()?;
            if let Some(t) = self.take(min_seq) {
                return Ok(Some(t));
            }
            let now = now_ns();
            if now >= end {
                return Ok(None);
            }
            self.poll(end - now);
        }
    }

    /// The newest torque received, if any. Real-time safe: non-blocking reads only.
    fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, LinkError> {
        self.pump()?;
        Ok(self.take(0))
    }

    /// The peer closed the link. Real-time safe.
    fn peer_gone(&self) -> bool {
        self.counters.peer_closed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_faults_parse_and_resolve() {
        let f = LinkFault::parse("flip@0.05").unwrap();
        assert_eq!(f.ticks(1_000_000), LinkFaultTicks { kind: LinkFaultKind::Flip, start: 50, end: 51 });
        assert_eq!(LinkFault::parse("silence@2").unwrap().ticks(1_000_000), LinkFaultTicks { kind: LinkFaultKind::Silence, start: 2000, end: 2050 });
        assert_eq!(LinkFault::parse("drop@1:3").unwrap().ticks(1_000_000).end, 1003);
        for (s, needle) in [
            ("flip", "no '@'"),
            ("bend@1", "unknown kind 'bend'"),
            ("drop@x", "T = 'x'"),
            ("silence@1:0", "MS = 0"),
            ("flip@-1", "T = -1"),
            ("drop@inf", "T = inf"),
            ("silence@1:-5", "MS = -5"),
            ("flip@1e300", "must be in 0 ..= 86400 s"),
            ("silence@1:1e300", "must be in (0, 86400000] ms"),
        ] {
            let e = LinkFault::parse(s).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("--link-fault") && e.contains("flip, drop, silence"), "{s}: {e}");
        }
    }

    /// A pty: the slave is put in raw mode, so the bytes a line discipline would change (LF,
    /// CR, ^C, ^D, DEL) pass both ways unchanged.
    #[test]
    fn a_pty_carries_every_byte_both_ways() {
        use rbfst_link::{Decoded, Decoder, Frame, STATE_LEN};
        // SAFETY: plain libc calls on a fresh pty master; `name` is large enough for ptsname_r.
        let (master, path) = unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
            assert!(m >= 0 && libc::grantpt(m) == 0 && libc::unlockpt(m) == 0);
            let mut name = [0 as libc::c_char; 128];
            assert_eq!(libc::ptsname_r(m, name.as_mut_ptr(), name.len()), 0);
            (m, std::ffi::CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned())
        };
        let mut link = SerialLink::open(&path, &[], 1_000_000).unwrap();
        let tricky = f32::from_bits(0x0A0D_0304);
        let hello = Hello { robot_hash: robot_hash("ur10"), nodes: 120, period_ns: 1_000_000, firmware_flags: 0x7F0A };
        let torque = TorqueFrame { seq: 1, tick: 0, tau: [tricky; NJ], s: [-tricky; NJ], weight_norm: 0.5, flags: 0x0A0D, work_ticks: 10 };
        for bytes in [&hello.encode()[..], &torque.encode()[..]] {
            // SAFETY: `bytes` is valid for its length; the master is open.
            assert_eq!(unsafe { libc::write(master, bytes.as_ptr().cast(), bytes.len()) }, bytes.len() as isize);
        }
        assert_eq!(link.wait_for_hello(Duration::from_secs(5), "ur10", 1_000_000).unwrap(), hello);
        // The torque sent before the hello answers no state of the run: dropped.
        assert_eq!(link.wait_torque(0, Duration::from_millis(20)).unwrap(), None);
        // SAFETY: as above.
        assert_eq!(unsafe { libc::write(master, torque.encode().as_ptr().cast(), TORQUE_LEN) }, TORQUE_LEN as isize);
        let t = link.wait_torque(1, Duration::from_secs(5)).unwrap().expect("the torque frame");
        assert_eq!((t.header.seq, t.tau[0], t.s[5], t.flags, t.compute_ns, t.sender_pid), (1, f64::from(tricky), f64::from(-tricky), rbfst_wire::samples::torque_flags::from_core(0x0A0D), 400, 1));
        let q = [f64::from(tricky); NJ];
        let stamp = link.publish_state(7, 1_000_000, &q, &[0.0; NJ], 0x0A).unwrap();
        assert_eq!(stamp.seq, 1);
        let (mut buf, mut got, mut dec) = ([0u8; 2 * STATE_LEN], 0, Decoder::new());
        let mut frames = Vec::new();
        let end = now_ns() + 5_000_000_000;
        while frames.is_empty() && now_ns() < end {
            // SAFETY: `buf[got..]` is valid; the master is open.
            let n = unsafe { libc::read(master, buf[got..].as_mut_ptr().cast(), buf.len() - got) };
            if n > 0 {
                dec.push_all(&buf[got..got + n as usize], &mut |d| frames.push(d));
                got += n as usize;
            }
        }
        let Some(Decoded::Frame(Frame::State(f))) = frames.first() else { panic!("no state frame: {frames:?}") };
        assert_eq!((f.seq, f.tick, f.q, f.flags, got), (1, 7, [tricky; NJ], 0x0A, STATE_LEN));
        // SAFETY: the master is ours.
        unsafe { libc::close(master) };
    }

    /// tcp:HOST:PORT and a plain PATH that is a unix socket both connect; the handshake
    /// refuses a period that is not the plant's, naming field, value and expected.
    #[test]
    fn tcp_and_socket_paths_connect_and_the_hello_is_checked() {
        use std::io::Write;
        let hello = Hello { robot_hash: robot_hash("ur5e"), nodes: 120, period_ns: 2_000_000, firmware_flags: 0 };
        let tcp = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let spec = format!("tcp:{}", tcp.local_addr().unwrap());
        let server = std::thread::spawn(move || tcp.accept().unwrap().0.write_all(&hello.encode()).unwrap());
        let mut link = SerialLink::open(&spec, &[], 2_000_000).unwrap();
        server.join().unwrap();
        assert_eq!(link.wait_for_hello(Duration::from_secs(5), "ur5e", 2_000_000).unwrap(), hello);
        let path = std::env::temp_dir().join(format!("rbfst-serial-unit-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let unix = std::os::unix::net::UnixListener::bind(&path).unwrap();
        let server = std::thread::spawn(move || unix.accept().unwrap().0.write_all(&hello.encode()).unwrap());
        let mut link = SerialLink::open(&path.to_string_lossy(), &[], 1_000_000).unwrap();
        server.join().unwrap();
        let e = link.wait_for_hello(Duration::from_secs(5), "ur5e", 1_000_000).unwrap_err().to_string();
        assert!(e.contains("period_ns = 2000000, expected 1000000"), "{e}");
        let _ = std::fs::remove_file(&path);
    }

    /// A socket that appears only after the plant started (QEMU still booting) is waited for.
    #[test]
    fn connect_waits_for_a_socket_that_appears_late() {
        use std::io::Write;
        let path = std::env::temp_dir().join(format!("rbfst-serial-late-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let p = path.clone();
        let server = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(150));
            let l = std::os::unix::net::UnixListener::bind(&p).unwrap();
            l.accept().unwrap().0.write_all(&Hello { robot_hash: robot_hash("ur10"), nodes: 120, period_ns: 1_000_000, firmware_flags: 0 }.encode()).unwrap();
        });
        let spec = format!("unix:{}", path.display());
        assert!(SerialLink::open(&spec, &[], 1_000_000).is_err(), "not there yet");
        let mut link = SerialLink::connect(&spec, &[], 1_000_000, Duration::from_secs(10)).unwrap();
        link.wait_for_hello(Duration::from_secs(5), "ur10", 1_000_000).unwrap();
        server.join().unwrap();
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn serial_targets_are_parsed_and_checked() {
        assert_eq!(target("tcp:127.0.0.1:4000").unwrap(), Target::Tcp("127.0.0.1:4000"));
        assert_eq!(target("unix:/tmp/s").unwrap(), Target::Unix("/tmp/s"));
        assert_eq!(target("/dev/ttyUSB0").unwrap(), Target::Path("/dev/ttyUSB0"));
        for s in ["tcp:localhost", "tcp::80", "tcp:h:99999", "unix:", ""] {
            let e = target(s).unwrap_err().to_string();
            assert!(e.contains("--serial") && e.contains(&format!("{s:?}")), "{s}: {e}");
        }
    }
}
