//! [`serve_one`]: accepts one client on a listener and runs its session over TCP.

use super::*;

/// Options for [`serve_one`].
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    /// Controller cycle; default `1 / max_output_frequency`.
    pub tick: Option<Duration>,
    /// Write outgoing bytes in chunks of this size (1 = byte by byte, to
    /// exercise a client's partial-read handling). `None`: whole buffers.
    pub write_chunk: Option<usize>,
    /// Stop after this long.
    pub max_duration: Option<Duration>,
    /// Stop when this becomes true.
    pub stop: Option<Arc<AtomicBool>>,
}

/// How [`serve_one`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// The client closed or reset the connection.
    ClientClosed,
    /// `max_duration` elapsed.
    Timeout,
    /// The stop flag was set.
    Stopped,
    /// The client's stream lost framing; the connection was closed.
    FramingLost,
}

/// What [`serve_one`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeReport {
    /// Why it ended.
    pub end: ServeEnd,
    /// Controller cycles run.
    pub ticks: u64,
    /// Output data packages sent.
    pub packages_sent: u64,
    /// Input data packages applied.
    pub inputs_received: u64,
    /// Every event except [`SessionEvent::Inputs`], in order.
    pub events: Vec<SessionEvent>,
}

pub(super) fn write_out(stream: &mut impl Write, out: &mut Vec<u8>, chunk: Option<usize>) -> io::Result<()> {
    if out.is_empty() {
        return Ok(());
    }
    match chunk {
        Some(n) if n > 0 => {
            for c in out.chunks(n) {
                stream.write_all(c)?;
                stream.flush()?;
            }
        }
        _ => stream.write_all(out)?,
    }
    out.clear();
    Ok(())
}

pub(super) fn is_disconnect(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::BrokenPipe | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionAborted | io::ErrorKind::UnexpectedEof)
}

/// Accepts one connection on `listener` and runs a simulated controller
/// for it until the client leaves, `max_duration` elapses or `stop` is set.
///
/// Each controller cycle: `on_tick(tick, events_since_last_tick, store)` is
/// called to update the values, then an output package is sent if due.
/// Inputs received while started are written into `store` under their
/// names before `on_tick` sees them (so `input_*` registers read back).
pub fn serve_one<F>(listener: &TcpListener, model: Arc<dyn ControllerModel>, registry: InputRegistry, store: &mut VariableStore, opts: &ServeOptions, mut on_tick: F) -> Result<ServeReport, RtdeError>
where
    F: FnMut(u64, &[SessionEvent], &mut VariableStore),
{
    let (mut stream, _) = listener.accept()?;
    stream.set_nodelay(true)?;
    stream.set_write_timeout(Some(Duration::from_secs(2)))?;
    let period = opts.tick.unwrap_or_else(|| Duration::from_secs_f64(1.0 / model.max_output_frequency().max(1.0)));
    let mut session = ServerSession::new(model, registry);
    let mut report = ServeReport { end: ServeEnd::ClientClosed, ticks: 0, packages_sent: 0, inputs_received: 0, events: vec![] };
    let began = Instant::now();
    let mut next_tick = began + period;
    let mut buf = vec![0u8; 16 * 1024];
    let mut out = Vec::new();
    let mut pending: Vec<SessionEvent> = Vec::new();
    let end = loop {
        if opts.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            break ServeEnd::Stopped;
        }
        if opts.max_duration.is_some_and(|d| began.elapsed() >= d) {
            break ServeEnd::Timeout;
        }
        let now = Instant::now();
        if now + Duration::from_micros(50) < next_tick {
            stream.set_read_timeout(Some(next_tick - now))?;
            match stream.read(&mut buf) {
                Ok(0) => break ServeEnd::ClientClosed,
                Ok(n) => {
                    let events = match session.handle_bytes(&buf[..n], &mut out) {
                        Ok(ev) => ev,
                        Err(_) => break ServeEnd::FramingLost,
                    };
                    for ev in events {
                        if let SessionEvent::Inputs { values, .. } = &ev {
                            report.inputs_received += 1;
                            for (name, v) in values {
                                store.set(name, *v);
                            }
                        } else {
                            report.events.push(ev.clone());
                        }
                        pending.push(ev);
                    }
                    if let Err(e) = write_out(&mut stream, &mut out, opts.write_chunk) {
                        if is_disconnect(&e) {
                            break ServeEnd::ClientClosed;
                        }
                        return Err(e.into());
                    }
                }
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) if is_disconnect(&e) => break ServeEnd::ClientClosed,
                Err(e) => return Err(e.into()),
            }
            continue;
        }
        // Controller cycle.
        next_tick += period;
        if next_tick + period * 10 < now {
            next_tick = now + period; // fell far behind (machine busy): do not burst
        }
        on_tick(report.ticks, &pending, store);
        pending.clear();
        report.ticks += 1;
        if session.on_controller_tick(&*store, &mut out)? {
            report.packages_sent += 1;
        }
        if let Err(e) = write_out(&mut stream, &mut out, opts.write_chunk) {
            if is_disconnect(&e) {
                break ServeEnd::ClientClosed;
            }
            return Err(e.into());
        }
    };
    report.end = end;
    Ok(report)
}
