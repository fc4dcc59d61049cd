//! One client's RTDE session on the controller side: the handshake, the recipes, and the
//! output packages at the recipe's frequency ([`ServerSession`]).

use super::*;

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
    pub(super) model: Arc<dyn ControllerModel>,
    pub(super) registry: InputRegistry,
    pub(super) session: u64,
    pub(super) protocol: u16,
    pub(super) negotiated: bool,
    pub(super) output: Option<OutputSetup>,
    pub(super) next_output_id: u8,
    pub(super) inputs: Vec<Recipe>,
    pub(super) started: bool,
    pub(super) phase: f64,
    pub(super) reader: FrameReader,
    pub(super) values: Vec<Value>,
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

pub(super) fn msg(level: MessageLevel, text: String) -> Packet {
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
