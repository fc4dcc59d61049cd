//! Building blocks for a simulated UR controller's RTDE side.
//!
//! * [`ControllerModel`] / [`UrModel`]: controller version, output
//!   frequency limit, which variables exist.
//! * [`InputRegistry`]: which input variables are owned by which session,
//!   shared by all sessions of one simulated controller, so that a second
//!   client gets `IN_USE`.
//! * [`ServerSession`]: the per-connection state machine: feed it client
//!   bytes or packets, it answers like a controller; call
//!   [`ServerSession::on_controller_tick`] once per controller cycle to get
//!   the output data packages at the negotiated frequency.
//! * [`VariableStore`] / [`ValueSource`]: where output values come from.
//! * [`serve_one`]: a small blocking loop over one accepted TCP connection,
//!   enough for tests and examples.
//!
//! # Behaviour chosen where the controller's is not pinned down
//!
//! * Until a client negotiates, protocol version 1 layouts are assumed
//!   (both real clients, ur_rtde and UR's Python `rtde`, negotiate first).
//! * Output recipe ids start at 1 and increase with each successful
//!   `SETUP_OUTPUTS` of the session; a new output setup **replaces** the
//!   previous one (one output recipe at a time). **Id 0 means refused**: the
//!   answer then still lists one type per name (`NOT_FOUND` for unknown
//!   ones), and a `TEXT_MESSAGE` after the answer explains frequency or
//!   state problems.
//! * `SETUP_OUTPUTS` is refused when a name is unknown, when the frequency
//!   is not in (0, max] (500 Hz e-Series, 125 Hz CB3), and while started.
//! * Input recipe ids start at 1 per session, separately from output ids.
//!   A session may reuse its own inputs in several recipes (ur_rtde's
//!   control interface does); an input owned by another session answers
//!   `IN_USE`; any `IN_USE`/`NOT_FOUND` refuses the whole recipe (id 0) and
//!   claims nothing. Claims are released when the session is dropped.
//! * `START` is accepted once at least one recipe (output or input) exists.
//!   Input data packages are applied only while started; before that they
//!   are ignored ([`SessionEvent::InputsIgnored`]).
//! * Every answer is sent before any explanatory `TEXT_MESSAGE`, so clients
//!   that read exactly one packet per request still see the answer.

use std::collections::HashMap;
use std::fmt;
use std::io::{self, Read, Write};
use std::net::TcpListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::error::RtdeError;
use crate::frame::FrameReader;
use crate::packet::{encode_versioned, ControllerVersion, Direction, MessageLevel, Packet, TextMessage, PROTOCOL_V1, PROTOCOL_V2};
use crate::recipe::Recipe;
use crate::types::{FieldType, RtdeType, Value};
use crate::variables;

/// What a simulated controller is: version, rate, variables.
pub trait ControllerModel: Send + Sync + fmt::Debug {
    /// Answer to `GET_URCONTROL_VERSION`.
    fn version(&self) -> ControllerVersion;
    /// Controller cycle rate and upper bound of the output frequency, Hz.
    fn max_output_frequency(&self) -> f64;
    /// Protocol versions accepted in `REQUEST_PROTOCOL_VERSION`.
    fn accepts_protocol(&self, version: u16) -> bool {
        version == PROTOCOL_V1 || version == PROTOCOL_V2
    }
    /// Type of a readable variable; `None` answers `NOT_FOUND`.
    fn output_type(&self, name: &str) -> Option<RtdeType>;
    /// Type of a writable variable; `None` answers `NOT_FOUND`.
    fn input_type(&self, name: &str) -> Option<RtdeType>;
}

/// The stock models: UR10e (e-Series) and UR10 (CB3), using the tables in
/// [`crate::variables`].
#[derive(Debug, Clone, PartialEq)]
pub struct UrModel {
    /// Version to report.
    pub version: ControllerVersion,
    /// Controller rate / output frequency limit in Hz.
    pub max_output_frequency: f64,
    /// Whether e-Series-only variables exist.
    pub e_series: bool,
}

impl UrModel {
    /// e-Series, software 5.23.0, 500 Hz.
    pub fn e_series() -> UrModel {
        UrModel { version: ControllerVersion::new(5, 23, 0, 0), max_output_frequency: 500.0, e_series: true }
    }

    /// CB3, software 3.15.8, 125 Hz; e-Series-only variables are `NOT_FOUND`.
    pub fn cb3() -> UrModel {
        UrModel { version: ControllerVersion::new(3, 15, 8, 0), max_output_frequency: 125.0, e_series: false }
    }
}

impl ControllerModel for UrModel {
    fn version(&self) -> ControllerVersion {
        self.version
    }
    fn max_output_frequency(&self) -> f64 {
        self.max_output_frequency
    }
    fn output_type(&self, name: &str) -> Option<RtdeType> {
        variables::output_info(name).filter(|i| self.e_series || !i.e_series_only).map(|i| i.ty)
    }
    fn input_type(&self, name: &str) -> Option<RtdeType> {
        variables::input_info(name).filter(|i| self.e_series || !i.e_series_only).map(|i| i.ty)
    }
}

// ------------------------------------------------------------ registry

/// Ownership of input variables across the sessions of one controller.
/// Cloning shares the same registry.
#[derive(Debug, Clone, Default)]
pub struct InputRegistry {
    inner: Arc<Mutex<RegistryInner>>,
}

#[derive(Debug, Default)]
struct RegistryInner {
    owners: HashMap<String, u64>,
    next_session: u64,
}

impl InputRegistry {
    /// An empty registry.
    pub fn new() -> InputRegistry {
        InputRegistry::default()
    }

    fn lock(&self) -> MutexGuard<'_, RegistryInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn new_session(&self) -> u64 {
        let mut g = self.lock();
        g.next_session += 1;
        g.next_session
    }

    /// For each name, whether another session than `session` owns it. If
    /// none is and `claim` is set, all are claimed for `session`.
    fn check_and_claim(&self, session: u64, names: &[String], claim: bool) -> Vec<bool> {
        let mut g = self.lock();
        let in_use: Vec<bool> = names.iter().map(|n| g.owners.get(n).is_some_and(|&o| o != session)).collect();
        if claim && !in_use.contains(&true) {
            for n in names {
                g.owners.insert(n.clone(), session);
            }
        }
        in_use
    }

    fn release(&self, session: u64) {
        self.lock().owners.retain(|_, o| *o != session);
    }

    /// Names currently owned by some session, sorted.
    pub fn claimed(&self) -> Vec<String> {
        let mut v: Vec<String> = self.lock().owners.keys().cloned().collect();
        v.sort();
        v
    }

    /// Whether `name` is owned by a session.
    pub fn is_claimed(&self, name: &str) -> bool {
        self.lock().owners.contains_key(name)
    }
}

// ------------------------------------------------------------ values

/// Where output values come from. `None` sends the type's zero.
pub trait ValueSource {
    /// Current value of `name`, which the recipe declares as `ty`.
    fn value(&self, name: &str, ty: RtdeType) -> Option<Value>;
}

impl<F: Fn(&str, RtdeType) -> Option<Value>> ValueSource for F {
    fn value(&self, name: &str, ty: RtdeType) -> Option<Value> {
        self(name, ty)
    }
}

/// A name → value map, the simplest [`ValueSource`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VariableStore {
    values: HashMap<String, Value>,
}

impl VariableStore {
    /// Empty: every variable reads as zero.
    pub fn new() -> VariableStore {
        VariableStore::default()
    }

    /// A powered-on idle robot: `robot_mode` 7 (RUNNING), `safety_mode` and
    /// `safety_status` 1 (NORMAL), `runtime_state` 1 (STOPPED),
    /// `speed_scaling` and `target_speed_fraction` 1, `robot_status_bits` 1
    /// (power on), `safety_status_bits` 1 (normal mode), 48 V supplies.
    pub fn idle_robot() -> VariableStore {
        let mut s = VariableStore::new();
        s.set("robot_mode", Value::Int32(7));
        s.set("safety_mode", Value::Int32(1));
        s.set("safety_status", Value::Int32(1));
        s.set("runtime_state", Value::UInt32(1));
        s.set("speed_scaling", Value::Double(1.0));
        s.set("target_speed_fraction", Value::Double(1.0));
        s.set("robot_status_bits", Value::UInt32(1));
        s.set("safety_status_bits", Value::UInt32(1));
        s.set("actual_main_voltage", Value::Double(48.0));
        s.set("actual_robot_voltage", Value::Double(48.0));
        s
    }

    /// Sets a value.
    pub fn set(&mut self, name: &str, value: Value) {
        match self.values.get_mut(name) {
            Some(v) => *v = value,
            None => {
                self.values.insert(name.to_owned(), value);
            }
        }
    }

    /// Reads a value.
    pub fn get(&self, name: &str) -> Option<Value> {
        self.values.get(name).copied()
    }
}

impl ValueSource for VariableStore {
    fn value(&self, name: &str, _ty: RtdeType) -> Option<Value> {
        self.get(name)
    }
}

// ------------------------------------------------------------ session

/// The output recipe of a session and its frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSetup {
    /// Recipe.
    pub recipe: Recipe,
    /// Requested frequency, Hz (the controller rate for protocol v1).
    pub frequency: f64,
}

/// Something the simulated controller may want to act on.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionEvent {
    /// A protocol version was asked for.
    ProtocolVersion {
        /// Version asked.
        requested: u16,
        /// Answer.
        accepted: bool,
    },
    /// A new output recipe is in force.
    OutputsConfigured {
        /// Its id.
        recipe_id: u8,
        /// Frequency, Hz.
        frequency: f64,
    },
    /// A new input recipe exists.
    InputsConfigured {
        /// Its id.
        recipe_id: u8,
    },
    /// Synchronisation started.
    Started,
    /// Synchronisation paused.
    Paused,
    /// Inputs arrived (while started).
    Inputs {
        /// Input recipe id.
        recipe_id: u8,
        /// Names and values in recipe order.
        values: Vec<(String, Value)>,
    },
    /// Inputs arrived while not started and were dropped.
    InputsIgnored {
        /// Input recipe id.
        recipe_id: u8,
    },
    /// The client sent a text message.
    TextMessage(TextMessage),
    /// A request was refused or a packet was bad; the text was also sent to
    /// the client as a `TEXT_MESSAGE`.
    Refused(String),
}

/// Answers to one client packet.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Reply {
    /// Packets to send, in order.
    pub packets: Vec<Packet>,
    /// What happened, if the controller should know.
    pub event: Option<SessionEvent>,
}

/// Per-connection RTDE state of a simulated controller.
pub struct ServerSession {
    model: Arc<dyn ControllerModel>,
    registry: InputRegistry,
    session: u64,
    protocol: u16,
    negotiated: bool,
    output: Option<OutputSetup>,
    next_output_id: u8,
    inputs: Vec<Recipe>,
    started: bool,
    phase: f64,
    reader: FrameReader,
    values: Vec<Value>,
}

impl fmt::Debug for ServerSession {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ServerSession")
            .field("model", &self.model)
            .field("session", &self.session)
            .field("protocol", &self.protocol)
            .field("output", &self.output)
            .field("inputs", &self.inputs)
            .field("started", &self.started)
            .finish_non_exhaustive()
    }
}

impl Drop for ServerSession {
    fn drop(&mut self) {
        self.registry.release(self.session);
    }
}

fn msg(level: MessageLevel, text: String) -> Packet {
    let mut message = text;
    if message.len() > 255 {
        let mut cut = 255;
        while !message.is_char_boundary(cut) {
            cut -= 1;
        }
        message.truncate(cut);
    }
    Packet::TextMessage(TextMessage { level, message, source: "RTDE".into() })
}

impl ServerSession {
    /// A fresh session (one per accepted connection).
    pub fn new(model: Arc<dyn ControllerModel>, registry: InputRegistry) -> ServerSession {
        let session = registry.new_session();
        let mut reader = FrameReader::new(Direction::ClientToServer);
        reader.set_protocol_version(PROTOCOL_V1);
        ServerSession {
            model,
            registry,
            session,
            protocol: PROTOCOL_V1,
            negotiated: false,
            output: None,
            next_output_id: 1,
            inputs: Vec::new(),
            started: false,
            phase: 0.0,
            reader,
            values: Vec::new(),
        }
    }

    /// Protocol version in use (1 until the client negotiates).
    pub fn protocol_version(&self) -> u16 {
        self.protocol
    }

    /// Whether the client has negotiated a version.
    pub fn is_negotiated(&self) -> bool {
        self.negotiated
    }

    /// Whether START was accepted and no PAUSE followed.
    pub fn is_started(&self) -> bool {
        self.started
    }

    /// Current output recipe.
    pub fn output(&self) -> Option<&OutputSetup> {
        self.output.as_ref()
    }

    /// Input recipe by id.
    pub fn input_recipe(&self, id: u8) -> Option<&Recipe> {
        self.inputs.iter().find(|r| r.id() == id)
    }

    /// The model.
    pub fn model(&self) -> &Arc<dyn ControllerModel> {
        &self.model
    }

    /// Handles one decoded client packet.
    pub fn handle(&mut self, packet: Packet) -> Reply {
        match packet {
            Packet::RequestProtocolVersion { version } => {
                let accepted = !self.started && self.model.accepts_protocol(version);
                if accepted {
                    self.protocol = version;
                    self.negotiated = true;
                    self.reader.set_protocol_version(version);
                }
                Reply { packets: vec![Packet::ProtocolVersionAnswer { accepted }], event: Some(SessionEvent::ProtocolVersion { requested: version, accepted }) }
            }
            Packet::GetUrControlVersion => Reply { packets: vec![Packet::UrControlVersion(self.model.version())], event: None },
            Packet::SetupOutputs { frequency, variables } => self.setup_outputs(frequency, variables),
            Packet::SetupInputs { variables } => self.setup_inputs(variables),
            Packet::Start => {
                let accepted = self.started || self.output.is_some() || !self.inputs.is_empty();
                let mut packets = vec![Packet::StartAnswer { accepted }];
                let event = if accepted {
                    if !self.started {
                        self.started = true;
                        // First controller tick after START emits a package.
                        let f = self.output.as_ref().map_or(0.0, |o| o.frequency);
                        self.phase = self.model.max_output_frequency() - f;
                    }
                    Some(SessionEvent::Started)
                } else {
                    let t = "START refused: no output or input recipe set up".to_string();
                    packets.push(msg(MessageLevel::Error, t.clone()));
                    Some(SessionEvent::Refused(t))
                };
                Reply { packets, event }
            }
            Packet::Pause => {
                self.started = false;
                Reply { packets: vec![Packet::PauseAnswer { accepted: true }], event: Some(SessionEvent::Paused) }
            }
            Packet::DataPackage { recipe_id, data } => self.inputs_package(recipe_id, &data),
            Packet::TextMessage(m) => Reply { packets: vec![], event: Some(SessionEvent::TextMessage(m)) },
            other => self.refuse(format!("unexpected {} packet from a client", other.kind()), vec![]),
        }
    }

    fn refuse(&self, text: String, mut packets: Vec<Packet>) -> Reply {
        packets.push(msg(MessageLevel::Error, text.clone()));
        Reply { packets, event: Some(SessionEvent::Refused(text)) }
    }

    fn setup_outputs(&mut self, frequency: Option<f64>, names: Vec<String>) -> Reply {
        let max = self.model.max_output_frequency();
        let v1 = frequency.is_none();
        let answer = |id: u8, types: Vec<FieldType>| Packet::SetupOutputsAnswer { recipe_id: if v1 { None } else { Some(id) }, types };
        let types: Vec<FieldType> = names.iter().map(|n| self.model.output_type(n).map_or(FieldType::NotFound, FieldType::Type)).collect();
        let not_found: Vec<&str> = names.iter().zip(&types).filter(|(_, t)| **t == FieldType::NotFound).map(|(n, _)| n.as_str()).collect();
        let f = frequency.unwrap_or(max);
        let problem = if self.started {
            Some("SETUP_OUTPUTS refused while started; PAUSE first".to_string())
        } else if names.is_empty() {
            Some("SETUP_OUTPUTS refused: no variables".to_string())
        } else if !not_found.is_empty() {
            Some(format!("SETUP_OUTPUTS: variable(s) not found: {}", not_found.join(",")))
        } else if !(f > 0.0 && f <= max) {
            Some(format!("SETUP_OUTPUTS refused: frequency {f} Hz not in (0, {max}]"))
        } else if self.next_output_id == 0 {
            Some("SETUP_OUTPUTS refused: recipe ids exhausted".to_string())
        } else {
            None
        };
        if let Some(text) = problem {
            return self.refuse(text, vec![answer(0, types)]);
        }
        let id = self.next_output_id;
        self.next_output_id = self.next_output_id.wrapping_add(1);
        let fields = names.into_iter().zip(types.iter().filter_map(FieldType::rtde_type)).collect();
        self.output = Some(OutputSetup { recipe: Recipe::new(if v1 { 0 } else { id }, fields), frequency: f });
        Reply { packets: vec![answer(id, types)], event: Some(SessionEvent::OutputsConfigured { recipe_id: id, frequency: f }) }
    }

    fn setup_inputs(&mut self, names: Vec<String>) -> Reply {
        let mut types: Vec<FieldType> = names.iter().map(|n| self.model.input_type(n).map_or(FieldType::NotFound, FieldType::Type)).collect();
        let refuse = |s: &Self, text: String, types: Vec<FieldType>| s.refuse(text, vec![Packet::SetupInputsAnswer { recipe_id: 0, types }]);
        if self.started {
            return refuse(self, "SETUP_INPUTS refused while started; PAUSE first".into(), types);
        }
        if names.is_empty() {
            return refuse(self, "SETUP_INPUTS refused: no variables".into(), types);
        }
        if self.inputs.len() >= 255 {
            return refuse(self, "SETUP_INPUTS refused: recipe ids exhausted".into(), types);
        }
        // Claims only if every name exists and none is owned by another
        // session; otherwise marks IN_USE (known names only) and claims nothing.
        let claim = !types.contains(&FieldType::NotFound);
        let in_use = self.registry.check_and_claim(self.session, &names, claim);
        for (t, u) in types.iter_mut().zip(&in_use) {
            if *u && *t != FieldType::NotFound {
                *t = FieldType::InUse;
            }
        }
        if types.iter().any(|t| matches!(t, FieldType::NotFound | FieldType::InUse)) {
            return refuse(self, "SETUP_INPUTS refused: variable(s) not found or in use by another client".into(), types);
        }
        let id = self.inputs.len() as u8 + 1;
        let fields = names.into_iter().zip(types.iter().filter_map(FieldType::rtde_type)).collect();
        self.inputs.push(Recipe::new(id, fields));
        Reply { packets: vec![Packet::SetupInputsAnswer { recipe_id: id, types }], event: Some(SessionEvent::InputsConfigured { recipe_id: id }) }
    }

    fn inputs_package(&mut self, recipe_id: u8, data: &[u8]) -> Reply {
        let Some(recipe) = self.inputs.iter().find(|r| r.id() == recipe_id) else {
            return self.refuse(format!("DATA_PACKAGE for unknown input recipe {recipe_id}"), vec![]);
        };
        let values = match recipe.decode_values(data) {
            Ok(v) => v,
            Err(e) => return self.refuse(format!("bad input DATA_PACKAGE: {e}"), vec![]),
        };
        if !self.started {
            return Reply { packets: vec![], event: Some(SessionEvent::InputsIgnored { recipe_id }) };
        }
        let values = recipe.names().map(str::to_owned).zip(values).collect();
        Reply { packets: vec![], event: Some(SessionEvent::Inputs { recipe_id, values }) }
    }

    /// Feeds bytes received from the client; appends the encoded answers to
    /// `out` and returns the events. Bad packets are answered with a
    /// `TEXT_MESSAGE` and reported as [`SessionEvent::Refused`]; only lost
    /// framing is returned as an error (close the connection then).
    pub fn handle_bytes(&mut self, bytes: &[u8], out: &mut Vec<u8>) -> Result<Vec<SessionEvent>, RtdeError> {
        self.reader.push(bytes);
        let mut events = Vec::new();
        loop {
            let reply = match self.reader.next_packet() {
                Ok(None) => break,
                Ok(Some(p)) => self.handle(p),
                Err(e) if e.is_fatal() => return Err(e),
                Err(e) => self.refuse(format!("bad packet: {e}"), vec![]),
            };
            for p in &reply.packets {
                // Our own answers always encode (texts are truncated).
                encode_versioned(p, self.protocol, out)?;
            }
            events.extend(reply.event);
        }
        Ok(events)
    }

    /// Appends one output data package built from `source` if started and
    /// an output recipe exists (missing values are sent as zero). Returns
    /// whether a package was appended. A value of the wrong type is an
    /// error.
    pub fn encode_output(&mut self, source: &dyn ValueSource, out: &mut Vec<u8>) -> Result<bool, RtdeError> {
        let Some(setup) = self.output.as_ref().filter(|_| self.started) else {
            return Ok(false);
        };
        self.values.clear();
        for (name, ty) in setup.recipe.fields() {
            self.values.push(source.value(name, *ty).unwrap_or(Value::zero(*ty)));
        }
        setup.recipe.encode_package(&self.values, out)?;
        Ok(true)
    }

    /// Call once per controller cycle (at [`ControllerModel::max_output_frequency`]):
    /// appends an output package when one is due at the recipe's frequency
    /// (frequencies that do not divide the controller rate are spread
    /// evenly, as a phase accumulator). Returns whether one was appended.
    pub fn on_controller_tick(&mut self, source: &dyn ValueSource, out: &mut Vec<u8>) -> Result<bool, RtdeError> {
        let Some(f) = self.output.as_ref().filter(|_| self.started).map(|o| o.frequency) else {
            return Ok(false);
        };
        let max = self.model.max_output_frequency();
        self.phase += f;
        if self.phase + 1e-9 < max {
            return Ok(false);
        }
        self.phase = (self.phase - max).max(0.0);
        self.encode_output(source, out)
    }
}

// ------------------------------------------------------------ serve_one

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

fn write_out(stream: &mut impl Write, out: &mut Vec<u8>, chunk: Option<usize>) -> io::Result<()> {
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

fn is_disconnect(e: &io::Error) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::PROTOCOL_V2;

    fn session(reg: &InputRegistry) -> ServerSession {
        let mut s = ServerSession::new(Arc::new(UrModel::e_series()), reg.clone());
        s.handle(Packet::RequestProtocolVersion { version: PROTOCOL_V2 });
        s
    }

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn outputs_not_found_and_frequency() {
        let reg = InputRegistry::new();
        let mut s = session(&reg);
        let r = s.handle(Packet::SetupOutputs { frequency: Some(500.0), variables: names(&["timestamp", "nope"]) });
        assert_eq!(r.packets[0], Packet::SetupOutputsAnswer { recipe_id: Some(0), types: vec![FieldType::Type(RtdeType::Double), FieldType::NotFound] });
        assert!(matches!(r.packets[1], Packet::TextMessage(_)));
        let r = s.handle(Packet::SetupOutputs { frequency: Some(501.0), variables: names(&["timestamp"]) });
        assert!(matches!(r.packets[0], Packet::SetupOutputsAnswer { recipe_id: Some(0), .. }));
        let r = s.handle(Packet::SetupOutputs { frequency: Some(500.0), variables: names(&["timestamp"]) });
        assert!(matches!(r.packets[0], Packet::SetupOutputsAnswer { recipe_id: Some(1), .. }));
        let r = s.handle(Packet::SetupOutputs { frequency: Some(250.0), variables: names(&["actual_q"]) });
        assert!(matches!(r.packets[0], Packet::SetupOutputsAnswer { recipe_id: Some(2), .. }));
        assert_eq!(s.output().unwrap().recipe.id(), 2);
    }

    #[test]
    fn cb3_limits() {
        let mut s = ServerSession::new(Arc::new(UrModel::cb3()), InputRegistry::new());
        s.handle(Packet::RequestProtocolVersion { version: PROTOCOL_V2 });
        let r = s.handle(Packet::SetupOutputs { frequency: Some(500.0), variables: names(&["timestamp"]) });
        assert!(matches!(r.packets[0], Packet::SetupOutputsAnswer { recipe_id: Some(0), .. }));
        let r = s.handle(Packet::SetupOutputs { frequency: Some(125.0), variables: names(&["ft_raw_wrench"]) });
        assert!(matches!(&r.packets[0], Packet::SetupOutputsAnswer { types, .. } if types[0] == FieldType::NotFound));
        assert_eq!(s.handle(Packet::GetUrControlVersion).packets[0], Packet::UrControlVersion(ControllerVersion::new(3, 15, 8, 0)));
    }

    #[test]
    fn inputs_in_use_across_sessions_and_released_on_drop() {
        let reg = InputRegistry::new();
        let mut a = session(&reg);
        let mut b = session(&reg);
        let r = a.handle(Packet::SetupInputs { variables: names(&["input_int_register_0", "input_double_register_1"]) });
        assert!(matches!(r.packets[0], Packet::SetupInputsAnswer { recipe_id: 1, .. }));
        // Same session may reuse its inputs in another recipe.
        let r = a.handle(Packet::SetupInputs { variables: names(&["input_int_register_0"]) });
        assert!(matches!(r.packets[0], Packet::SetupInputsAnswer { recipe_id: 2, .. }));
        let r = b.handle(Packet::SetupInputs { variables: names(&["input_int_register_1", "input_int_register_0", "bogus"]) });
        assert_eq!(r.packets[0], Packet::SetupInputsAnswer { recipe_id: 0, types: vec![FieldType::Type(RtdeType::Int32), FieldType::InUse, FieldType::NotFound] });
        // Whole recipe refused: nothing claimed for b.
        assert!(!reg.is_claimed("input_int_register_1"));
        drop(a);
        assert!(reg.claimed().is_empty());
        let r = b.handle(Packet::SetupInputs { variables: names(&["input_int_register_0"]) });
        assert!(matches!(r.packets[0], Packet::SetupInputsAnswer { recipe_id: 1, .. }));
    }

    #[test]
    fn start_needs_a_recipe_and_ticks_decimate() {
        let reg = InputRegistry::new();
        let mut s = session(&reg);
        let r = s.handle(Packet::Start);
        assert_eq!(r.packets[0], Packet::StartAnswer { accepted: false });
        s.handle(Packet::SetupOutputs { frequency: Some(125.0), variables: names(&["timestamp", "robot_mode"]) });
        assert_eq!(s.handle(Packet::Start).packets[0], Packet::StartAnswer { accepted: true });
        let mut store = VariableStore::idle_robot();
        store.set("timestamp", Value::Double(2.5));
        let mut out = Vec::new();
        let mut sent = 0;
        for _ in 0..400 {
            if s.on_controller_tick(&store, &mut out).unwrap() {
                sent += 1;
            }
        }
        assert_eq!(sent, 100, "125 Hz of 500 Hz");
        let recipe = s.output().unwrap().recipe.clone();
        let (p, n) = crate::packet::decode(Direction::ServerToClient, &out).unwrap();
        assert_eq!(n, recipe.packet_len());
        let Packet::DataPackage { recipe_id, data } = p else { panic!() };
        assert_eq!(recipe.decode_package(recipe_id, &data).unwrap(), [Value::Double(2.5), Value::Int32(7)]);
        // Odd frequency: 300 of 500.
        s.handle(Packet::Pause);
        s.handle(Packet::SetupOutputs { frequency: Some(300.0), variables: names(&["timestamp"]) });
        s.handle(Packet::Start);
        let sent = (0..500).filter(|_| s.on_controller_tick(&store, &mut out).unwrap()).count();
        assert!((299..=301).contains(&sent), "{sent}");
    }

    #[test]
    fn inputs_applied_only_when_started() {
        let reg = InputRegistry::new();
        let mut s = session(&reg);
        s.handle(Packet::SetupInputs { variables: names(&["input_double_register_0"]) });
        let r = s.input_recipe(1).unwrap().clone();
        let p = r.to_packet(&[Value::Double(4.0)]).unwrap();
        assert_eq!(s.handle(p.clone()).event, Some(SessionEvent::InputsIgnored { recipe_id: 1 }));
        s.handle(Packet::Start);
        assert_eq!(s.handle(p).event, Some(SessionEvent::Inputs { recipe_id: 1, values: vec![("input_double_register_0".into(), Value::Double(4.0))] }));
        let bad = Packet::DataPackage { recipe_id: 1, data: vec![0; 7] };
        assert!(matches!(s.handle(bad).event, Some(SessionEvent::Refused(_))));
        let bad = Packet::DataPackage { recipe_id: 9, data: vec![] };
        assert!(matches!(s.handle(bad).event, Some(SessionEvent::Refused(_))));
    }

    #[test]
    fn handle_bytes_answers_and_survives_garbage() {
        let reg = InputRegistry::new();
        let mut s = ServerSession::new(Arc::new(UrModel::e_series()), reg);
        let mut input = Vec::new();
        crate::packet::encode(&Packet::RequestProtocolVersion { version: 2 }, &mut input).unwrap();
        input.extend_from_slice(&[0, 4, b'Z', 0]); // unknown type, sane size
        crate::packet::encode(&Packet::GetUrControlVersion, &mut input).unwrap();
        let mut out = Vec::new();
        let ev = s.handle_bytes(&input, &mut out).unwrap();
        assert_eq!(ev.len(), 2);
        let mut r = FrameReader::new(Direction::ServerToClient);
        r.push(&out);
        assert_eq!(r.next_packet().unwrap(), Some(Packet::ProtocolVersionAnswer { accepted: true }));
        assert!(matches!(r.next_packet().unwrap(), Some(Packet::TextMessage(_))));
        assert!(matches!(r.next_packet().unwrap(), Some(Packet::UrControlVersion(_))));
        assert!(s.handle_bytes(&[0, 0, 0], &mut out).is_err());
    }
}
