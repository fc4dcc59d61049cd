//! Blocking RTDE client over `std::net::TcpStream`.
//!
//! ```no_run
//! use std::time::Duration;
//! use rbfst_rtde::{ClientConfig, RtdeClient};
//! # fn main() -> Result<(), rbfst_rtde::RtdeError> {
//! let mut c = RtdeClient::connect(("192.0.2.10", rbfst_rtde::RTDE_PORT), ClientConfig::default())?;
//! c.negotiate_protocol_version()?;
//! let version = c.controller_version()?;
//! let freq = if version.major >= 5 { 500.0 } else { 125.0 };
//! let out = c.setup_outputs(freq, &["timestamp", "actual_q"])?;
//! let inp = c.setup_inputs(&["input_double_register_24"])?;
//! c.start()?;
//! let pkg = c.receive_data(Duration::from_millis(100))?;
//! let q = pkg.get(&out, "actual_q").and_then(|v| v.as_vector6d());
//! c.send_inputs(inp.id(), &[rbfst_rtde::Value::Double(1.0)])?;
//! c.pause()?;
//! # let _ = q; Ok(()) }
//! ```
//!
//! Text messages from the controller never fail a call; they are queued
//! (the newest 256) for [`RtdeClient::take_text_messages`]. Packets with an
//! unknown type or a malformed payload are skipped and counted in
//! [`ClientStats::bad_packets`]; a data package that does not match the
//! output recipe makes [`RtdeClient::receive_data`] return an error that is
//! not [`RtdeError::is_fatal`]. Fatal errors (socket, closed, framing lost)
//! mean the client should be dropped and a new one connected.

use std::collections::VecDeque;
use std::io::{self, Write};
use std::net::{Shutdown, SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use crate::error::RtdeError;
use crate::frame::FrameReader;
use crate::packet::{encode_versioned, package_type, ControllerVersion, Direction, Packet, TextMessage, PROTOCOL_V1, PROTOCOL_V2};
use crate::recipe::Recipe;
use crate::types::{FieldType, Value};

/// Client settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// TCP connect timeout (per resolved address).
    pub connect_timeout: Duration,
    /// How long to wait for each request's answer.
    pub request_timeout: Duration,
    /// Socket write timeout.
    pub write_timeout: Duration,
    /// Fall back to protocol v1 if v2 is refused.
    pub allow_protocol_v1: bool,
    /// Accept an output recipe answered with id 0 (when no name is
    /// `NOT_FOUND`). Off by default: controllers answer id 0 for a refused
    /// setup (e.g. a frequency out of range).
    pub accept_output_recipe_id_zero: bool,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            connect_timeout: Duration::from_secs(2),
            request_timeout: Duration::from_secs(2),
            write_timeout: Duration::from_secs(1),
            allow_protocol_v1: true,
            accept_output_recipe_id_zero: false,
        }
    }
}

/// A received output data package.
#[derive(Debug, Clone, PartialEq)]
pub struct DataPackage {
    /// Recipe id it carried.
    pub recipe_id: u8,
    /// Values in output recipe order.
    pub values: Vec<Value>,
    /// Older packages dropped in favour of this one by this receive call.
    pub skipped: u32,
}

impl DataPackage {
    /// Value of `name` in `recipe`.
    pub fn get(&self, recipe: &Recipe, name: &str) -> Option<Value> {
        recipe.index_of(name).and_then(|i| self.values.get(i).copied())
    }
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClientStats {
    /// Data packages read from the socket.
    pub packages_received: u64,
    /// Of those, dropped because a newer one was available.
    pub packages_skipped: u64,
    /// Text messages received.
    pub text_messages: u64,
    /// Frames skipped for unknown type or malformed payload.
    pub bad_packets: u64,
    /// Well-formed packets that were not expected (e.g. a late answer).
    pub unexpected_packets: u64,
}

/// Blocking RTDE client.
#[derive(Debug)]
pub struct RtdeClient {
    stream: TcpStream,
    peer: SocketAddr,
    cfg: ClientConfig,
    reader: FrameReader,
    protocol: u16,
    output: Option<Recipe>,
    inputs: Vec<Recipe>,
    started: bool,
    messages: VecDeque<TextMessage>,
    pending: Option<(u8, Vec<u8>)>,
    pending_skipped: u32,
    stats: ClientStats,
    tx: Vec<u8>,
    read_timeout: Option<Duration>,
}

const MAX_QUEUED_MESSAGES: usize = 256;

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut)
}

impl RtdeClient {
    /// Connects (TCP_NODELAY on). Protocol v2 layouts are used until
    /// [`RtdeClient::negotiate_protocol_version`] says otherwise.
    pub fn connect(addr: impl ToSocketAddrs, cfg: ClientConfig) -> Result<RtdeClient, RtdeError> {
        let mut last = None;
        for a in addr.to_socket_addrs()? {
            match TcpStream::connect_timeout(&a, cfg.connect_timeout) {
                Ok(s) => return RtdeClient::from_stream(s, cfg),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "address resolved to nothing")).into())
    }

    /// Wraps an already connected stream.
    pub fn from_stream(stream: TcpStream, cfg: ClientConfig) -> Result<RtdeClient, RtdeError> {
        stream.set_nodelay(true)?;
        stream.set_write_timeout(Some(cfg.write_timeout))?;
        let peer = stream.peer_addr()?;
        Ok(RtdeClient {
            stream,
            peer,
            cfg,
            reader: FrameReader::new(Direction::ServerToClient),
            protocol: PROTOCOL_V2,
            output: None,
            inputs: Vec::new(),
            started: false,
            messages: VecDeque::new(),
            pending: None,
            pending_skipped: 0,
            stats: ClientStats::default(),
            tx: Vec::new(),
            read_timeout: None,
        })
    }

    /// Address of the controller.
    pub fn peer_addr(&self) -> SocketAddr {
        self.peer
    }

    /// Protocol version in use.
    pub fn protocol_version(&self) -> u16 {
        self.protocol
    }

    /// Output recipe from the last successful [`RtdeClient::setup_outputs`].
    pub fn output_recipe(&self) -> Option<&Recipe> {
        self.output.as_ref()
    }

    /// Input recipe by id.
    pub fn input_recipe(&self, id: u8) -> Option<&Recipe> {
        self.inputs.iter().find(|r| r.id() == id)
    }

    /// Whether START was accepted and no PAUSE followed.
    pub fn is_started(&self) -> bool {
        self.started
    }

    /// Counters.
    pub fn stats(&self) -> ClientStats {
        self.stats
    }

    /// Drains the queued text messages.
    pub fn take_text_messages(&mut self) -> Vec<TextMessage> {
        self.messages.drain(..).collect()
    }

    /// Shuts the socket down both ways.
    pub fn disconnect(self) -> Result<(), RtdeError> {
        match self.stream.shutdown(Shutdown::Both) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::NotConnected => Ok(()),
            Err(e) => Err(e.into()),
        }
    }

    // ------------------------------------------------------------ requests

    /// Asks for protocol version 2, then (if allowed) 1. Returns the
    /// version in use.
    pub fn negotiate_protocol_version(&mut self) -> Result<u16, RtdeError> {
        if self.request_protocol_version(PROTOCOL_V2)? {
            return Ok(PROTOCOL_V2);
        }
        if self.cfg.allow_protocol_v1 && self.request_protocol_version(PROTOCOL_V1)? {
            return Ok(PROTOCOL_V1);
        }
        Err(RtdeError::ProtocolVersionRefused(PROTOCOL_V2))
    }

    /// Asks for one protocol version; on acceptance switches to it.
    pub fn request_protocol_version(&mut self, version: u16) -> Result<bool, RtdeError> {
        let p = self.request(&Packet::RequestProtocolVersion { version }, "REQUEST_PROTOCOL_VERSION answer")?;
        match p {
            Packet::ProtocolVersionAnswer { accepted } => {
                if accepted {
                    self.protocol = version;
                    self.reader.set_protocol_version(version);
                }
                Ok(accepted)
            }
            _ => Err(RtdeError::UnexpectedPacket { expected: "REQUEST_PROTOCOL_VERSION", got: p.kind() }),
        }
    }

    /// `GET_URCONTROL_VERSION`.
    pub fn controller_version(&mut self) -> Result<ControllerVersion, RtdeError> {
        match self.request(&Packet::GetUrControlVersion, "GET_URCONTROL_VERSION answer")? {
            Packet::UrControlVersion(v) => Ok(v),
            p => Err(RtdeError::UnexpectedPacket { expected: "GET_URCONTROL_VERSION", got: p.kind() }),
        }
    }

    /// Sets up the output recipe (replacing any earlier one). `frequency` is
    /// ignored under protocol v1. Errors: [`RtdeError::VariablesNotFound`]
    /// listing every `NOT_FOUND` name; [`RtdeError::RecipeRefused`] for id 0
    /// (see [`ClientConfig::accept_output_recipe_id_zero`]);
    /// [`RtdeError::UnsupportedType`] for a type word this crate lacks.
    pub fn setup_outputs<S: AsRef<str>>(&mut self, frequency: f64, names: &[S]) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.as_ref().to_owned()).collect();
        let frequency = (self.protocol != PROTOCOL_V1).then_some(frequency);
        let req = Packet::SetupOutputs { frequency, variables: names.clone() };
        let (recipe_id, types) = match self.request(&req, "SETUP_OUTPUTS answer")? {
            Packet::SetupOutputsAnswer { recipe_id, types } => (recipe_id, types),
            p => return Err(RtdeError::UnexpectedPacket { expected: "SETUP_OUTPUTS", got: p.kind() }),
        };
        check_len("SETUP_OUTPUTS", &names, &types)?;
        let not_found = select(&names, &types, |t| *t == FieldType::NotFound);
        if !not_found.is_empty() {
            return Err(RtdeError::VariablesNotFound(not_found));
        }
        let fields = typed_fields(&names, &types)?;
        // v1 answers carry no id; v1 data packages are then accepted whatever id they carry.
        let id = recipe_id.unwrap_or(0);
        if recipe_id == Some(0) && !self.cfg.accept_output_recipe_id_zero {
            return Err(RtdeError::RecipeRefused { what: "SETUP_OUTPUTS" });
        }
        let recipe = Recipe::new(id, fields);
        self.output = Some(recipe.clone());
        self.pending = None;
        Ok(recipe)
    }

    /// Sets up an input recipe. Errors: [`RtdeError::InputsRefused`] listing
    /// `IN_USE` and `NOT_FOUND` names; [`RtdeError::RecipeRefused`] for id 0.
    pub fn setup_inputs<S: AsRef<str>>(&mut self, names: &[S]) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.as_ref().to_owned()).collect();
        let req = Packet::SetupInputs { variables: names.clone() };
        let (recipe_id, types) = match self.request(&req, "SETUP_INPUTS answer")? {
            Packet::SetupInputsAnswer { recipe_id, types } => (recipe_id, types),
            p => return Err(RtdeError::UnexpectedPacket { expected: "SETUP_INPUTS", got: p.kind() }),
        };
        check_len("SETUP_INPUTS", &names, &types)?;
        let in_use = select(&names, &types, |t| *t == FieldType::InUse);
        let not_found = select(&names, &types, |t| *t == FieldType::NotFound);
        if !in_use.is_empty() || !not_found.is_empty() {
            return Err(RtdeError::InputsRefused { in_use, not_found });
        }
        let fields = typed_fields(&names, &types)?;
        if recipe_id == 0 {
            return Err(RtdeError::RecipeRefused { what: "SETUP_INPUTS" });
        }
        let recipe = Recipe::new(recipe_id, fields);
        self.inputs.retain(|r| r.id() != recipe_id);
        self.inputs.push(recipe.clone());
        Ok(recipe)
    }

    /// `START`: the controller begins sending output packages.
    pub fn start(&mut self) -> Result<(), RtdeError> {
        match self.request(&Packet::Start, "START answer")? {
            Packet::StartAnswer { accepted: true } => {
                self.started = true;
                Ok(())
            }
            Packet::StartAnswer { accepted: false } => Err(RtdeError::NotAccepted("START")),
            p => Err(RtdeError::UnexpectedPacket { expected: "START", got: p.kind() }),
        }
    }

    /// `PAUSE`. Data packages that arrive before the answer are dropped.
    pub fn pause(&mut self) -> Result<(), RtdeError> {
        let r = self.request(&Packet::Pause, "PAUSE answer")?;
        self.pending = None;
        match r {
            Packet::PauseAnswer { accepted: true } => {
                self.started = false;
                Ok(())
            }
            Packet::PauseAnswer { accepted: false } => Err(RtdeError::NotAccepted("PAUSE")),
            p => Err(RtdeError::UnexpectedPacket { expected: "PAUSE", got: p.kind() }),
        }
    }

    /// Sends a client text message (e.g. to the controller's log).
    pub fn send_text_message(&mut self, m: TextMessage) -> Result<(), RtdeError> {
        self.send(&Packet::TextMessage(m))
    }

    /// Sends one input data package for input recipe `recipe_id`.
    pub fn send_inputs(&mut self, recipe_id: u8, values: &[Value]) -> Result<(), RtdeError> {
        let recipe = self.inputs.iter().find(|r| r.id() == recipe_id).ok_or(RtdeError::InvalidState("send_inputs: no input recipe with that id"))?;
        self.tx.clear();
        recipe.encode_package(values, &mut self.tx)?;
        self.stream.write_all(&self.tx)?;
        Ok(())
    }

    // ------------------------------------------------------------ data

    /// Waits up to `timeout` for an output data package and returns the
    /// **newest** one available: after the first arrives, everything
    /// already received is drained without blocking and older packages are
    /// dropped (counted in [`DataPackage::skipped`]).
    pub fn receive_data(&mut self, timeout: Duration) -> Result<DataPackage, RtdeError> {
        if self.output.is_none() {
            return Err(RtdeError::InvalidState("receive_data: no output recipe"));
        }
        let deadline = Instant::now() + timeout;
        let mut skipped = std::mem::take(&mut self.pending_skipped);
        let mut newest = self.pending.take();
        loop {
            // Everything already buffered.
            while let Some(p) = self.next_buffered()? {
                match p {
                    Packet::DataPackage { recipe_id, data } => {
                        if newest.is_some() {
                            skipped += 1;
                            self.stats.packages_skipped += 1;
                        }
                        newest = Some((recipe_id, data));
                    }
                    _ => self.stats.unexpected_packets += 1,
                }
            }
            if newest.is_some() {
                // Drain the kernel buffer without waiting, then decode the rest.
                if self.read_nonblocking()? == 0 {
                    break;
                }
                continue;
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RtdeError::Timeout("data package"));
            }
            self.read_some(deadline - now)?;
        }
        let (recipe_id, data) = newest.expect("loop breaks only with a package");
        let recipe = self.output.as_ref().expect("checked above");
        let values = if self.protocol == PROTOCOL_V1 { recipe.decode_values(&data)? } else { recipe.decode_package(recipe_id, &data)? };
        Ok(DataPackage { recipe_id, values, skipped })
    }

    // ------------------------------------------------------------ plumbing

    fn send(&mut self, p: &Packet) -> Result<(), RtdeError> {
        self.tx.clear();
        encode_versioned(p, self.protocol, &mut self.tx)?;
        self.stream.write_all(&self.tx)?;
        Ok(())
    }

    /// Sends `req` and waits for the packet of the same type byte. Data
    /// packages seen meanwhile are kept (newest only) for `receive_data`.
    fn request(&mut self, req: &Packet, what: &'static str) -> Result<Packet, RtdeError> {
        self.send(req)?;
        let want = req.type_byte();
        let deadline = Instant::now() + self.cfg.request_timeout;
        loop {
            while let Some(p) = self.next_buffered()? {
                match p {
                    Packet::DataPackage { recipe_id, data } if want != package_type::DATA_PACKAGE => {
                        if self.pending.is_some() {
                            self.pending_skipped += 1;
                            self.stats.packages_skipped += 1;
                        }
                        self.pending = Some((recipe_id, data));
                    }
                    p if p.type_byte() == want => return Ok(p),
                    _ => self.stats.unexpected_packets += 1,
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RtdeError::Timeout(what));
            }
            self.read_some(deadline - now)?;
        }
    }

    /// Next buffered packet other than a text message (queued) and bad
    /// frames (counted). Fatal framing errors are returned.
    fn next_buffered(&mut self) -> Result<Option<Packet>, RtdeError> {
        loop {
            match self.reader.next_packet() {
                Ok(Some(Packet::TextMessage(m))) => {
                    self.stats.text_messages += 1;
                    if self.messages.len() == MAX_QUEUED_MESSAGES {
                        self.messages.pop_front();
                    }
                    self.messages.push_back(m);
                }
                Ok(Some(p)) => {
                    if p.type_byte() == package_type::DATA_PACKAGE {
                        self.stats.packages_received += 1;
                    }
                    return Ok(Some(p));
                }
                Ok(None) => return Ok(None),
                Err(e) if e.is_fatal() => return Err(e),
                Err(_) => self.stats.bad_packets += 1,
            }
        }
    }

    /// One blocking read of at most `timeout`; a timeout is not an error
    /// here (the caller checks its deadline).
    fn read_some(&mut self, timeout: Duration) -> Result<(), RtdeError> {
        let t = timeout.max(Duration::from_micros(100));
        if self.read_timeout != Some(t) {
            self.stream.set_read_timeout(Some(t))?;
            self.read_timeout = Some(t);
        }
        match self.reader.read_from(&mut self.stream) {
            Ok(0) => Err(RtdeError::ConnectionClosed),
            Ok(_) => Ok(()),
            Err(e) if is_timeout(&e) || e.kind() == io::ErrorKind::Interrupted => Ok(()),
            Err(e) => Err(e.into()),
        }
    }

    /// Reads whatever the kernel holds without waiting; returns bytes read.
    fn read_nonblocking(&mut self) -> Result<usize, RtdeError> {
        self.stream.set_nonblocking(true)?;
        let mut total = 0;
        let res = loop {
            match self.reader.read_from(&mut self.stream) {
                // End of stream: reported by the next blocking read.
                Ok(0) => break Ok(total),
                Ok(n) => {
                    total += n;
                    if self.reader.buffered() > 1 << 20 {
                        break Ok(total);
                    }
                }
                Err(e) if is_timeout(&e) => break Ok(total),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => break Err(e.into()),
            }
        };
        self.stream.set_nonblocking(false)?;
        res
    }
}

fn check_len(what: &'static str, names: &[String], types: &[FieldType]) -> Result<(), RtdeError> {
    if names.len() != types.len() {
        return Err(RtdeError::AnswerLength { what, expected: names.len(), actual: types.len() });
    }
    Ok(())
}

fn select(names: &[String], types: &[FieldType], f: impl Fn(&FieldType) -> bool) -> Vec<String> {
    names.iter().zip(types).filter(|(_, t)| f(t)).map(|(n, _)| n.clone()).collect()
}

fn typed_fields(names: &[String], types: &[FieldType]) -> Result<Vec<(String, crate::RtdeType)>, RtdeError> {
    names
        .iter()
        .zip(types)
        .map(|(n, t)| match t.rtde_type() {
            Some(ty) => Ok((n.clone(), ty)),
            None => Err(RtdeError::UnsupportedType { name: n.clone(), word: t.as_str().to_owned() }),
        })
        .collect()
}
