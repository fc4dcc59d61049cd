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

mod registry;
pub use registry::*;
mod values;
pub use values::*;
mod session;
pub use session::*;
mod serve;
pub use serve::*;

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
