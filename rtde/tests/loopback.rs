//! Client ⇄ simulated controller over a real loopback TCP socket.

use std::net::TcpListener;
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use rbfst_rtde::*;

const WAIT: Duration = Duration::from_secs(3);

/// Starts a simulated controller on 127.0.0.1:0 for one connection.
fn spawn_server(model: UrModel, registry: InputRegistry, opts: ServeOptions) -> (std::net::SocketAddr, thread::JoinHandle<ServeReport>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let dt = 1.0 / model.max_output_frequency;
    let h = thread::spawn(move || {
        let mut store = VariableStore::idle_robot();
        let opts = ServeOptions { max_duration: Some(Duration::from_secs(30)), ..opts };
        serve_one(&listener, Arc::new(model), registry, &mut store, &opts, |tick, _events, s| {
            let t = tick as f64 * dt;
            s.set("timestamp", Value::Double(t));
            s.set("actual_q", Value::Vector6D([t, -t, 0.5, 0.0, 1.0, 2.0]));
            // Echo the inputs into output registers.
            if let Some(Value::Int32(v)) = s.get("input_int_register_24") {
                s.set("output_int_register_0", Value::Int32(v));
            }
            if let Some(Value::Double(v)) = s.get("input_double_register_24") {
                s.set("output_double_register_0", Value::Double(v));
            }
        })
        .unwrap()
    });
    (addr, h)
}

fn client(addr: std::net::SocketAddr) -> RtdeClient {
    let cfg = ClientConfig { request_timeout: WAIT, ..ClientConfig::default() };
    RtdeClient::connect(addr, cfg).unwrap()
}

fn timestamp(p: &DataPackage, r: &Recipe) -> f64 {
    p.get(r, "timestamp").and_then(|v| v.as_f64()).unwrap()
}

#[test]
fn full_session() {
    let (addr, server) = spawn_server(UrModel::e_series(), InputRegistry::new(), ServeOptions::default());
    let mut c = client(addr);
    assert_eq!(c.negotiate_protocol_version().unwrap(), PROTOCOL_V2);
    assert_eq!(c.controller_version().unwrap(), ControllerVersion::new(5, 23, 0, 0));

    match c.setup_outputs(500.0, &["timestamp", "actual_q", "no_such_variable", "also_missing"]) {
        Err(RtdeError::VariablesNotFound(n)) => assert_eq!(n, ["no_such_variable", "also_missing"]),
        other => panic!("{other:?}"),
    }
    match c.setup_outputs(501.0, &["timestamp"]) {
        Err(RtdeError::RecipeRefused { what: "SETUP_OUTPUTS" }) => {}
        other => panic!("{other:?}"),
    }
    let names = ["timestamp", "actual_q", "robot_mode", "safety_mode", "runtime_state", "output_int_register_0", "output_double_register_0"];
    let out = c.setup_outputs(500.0, &names).unwrap();
    assert_ne!(out.id(), 0);
    assert_eq!(out.type_of("actual_q"), Some(RtdeType::Vector6D));
    assert_eq!(out.type_of("runtime_state"), Some(RtdeType::UInt32));

    let inp = c.setup_inputs(&["input_int_register_24", "input_double_register_24"]).unwrap();
    assert_eq!(inp.id(), 1);
    match c.setup_inputs(&["input_int_register_25", "bogus_input"]) {
        Err(RtdeError::InputsRefused { in_use, not_found }) => {
            assert!(in_use.is_empty());
            assert_eq!(not_found, ["bogus_input"]);
        }
        other => panic!("{other:?}"),
    }

    c.start().unwrap();
    let mut last = -1.0;
    for _ in 0..60 {
        let p = c.receive_data(WAIT).unwrap();
        assert_eq!(p.recipe_id, out.id());
        assert_eq!(p.values.len(), names.len());
        let t = timestamp(&p, &out);
        assert!(t > last, "timestamps increase: {t} after {last}");
        last = t;
        assert_eq!(p.get(&out, "robot_mode"), Some(Value::Int32(7)));
        let q = p.get(&out, "actual_q").unwrap().as_vector6d().unwrap();
        assert_eq!(q[0], t);
    }

    c.send_inputs(inp.id(), &[Value::Int32(42), Value::Double(3.5)]).unwrap();
    assert!(matches!(c.send_inputs(inp.id(), &[Value::Int32(1)]), Err(RtdeError::ValueCount { .. })));
    let deadline = Instant::now() + WAIT;
    loop {
        let p = c.receive_data(WAIT).unwrap();
        if p.get(&out, "output_int_register_0") == Some(Value::Int32(42)) {
            assert_eq!(p.get(&out, "output_double_register_0"), Some(Value::Double(3.5)));
            break;
        }
        assert!(Instant::now() < deadline, "inputs never echoed");
    }

    c.pause().unwrap();
    assert!(matches!(c.receive_data(Duration::from_millis(100)), Err(RtdeError::Timeout(_))));
    // The refusals above came with explanatory text messages.
    let msgs = c.take_text_messages();
    assert!(msgs.iter().any(|m| m.message.contains("not found") && m.source == "RTDE"), "{msgs:?}");
    assert!(msgs.iter().any(|m| m.message.contains("frequency")), "{msgs:?}");
    let stats = c.stats();
    assert!(stats.packages_received >= 61);
    assert_eq!(stats.bad_packets, 0);
    c.disconnect().unwrap();

    let report = server.join().unwrap();
    assert_eq!(report.end, ServeEnd::ClientClosed);
    assert!(report.packages_sent >= 61, "{report:?}");
    assert!(report.inputs_received >= 1);
    assert!(report.events.contains(&SessionEvent::Started));
    assert!(report.events.contains(&SessionEvent::Paused));
}

#[test]
fn server_writes_byte_by_byte() {
    let opts = ServeOptions { write_chunk: Some(1), ..ServeOptions::default() };
    let (addr, server) = spawn_server(UrModel::e_series(), InputRegistry::new(), opts);
    let mut c = client(addr);
    c.negotiate_protocol_version().unwrap();
    let v = c.controller_version().unwrap();
    assert_eq!(v.major, 5);
    let out = c.setup_outputs(125.0, &["timestamp", "actual_q", "target_moment", "joint_mode"]).unwrap();
    c.start().unwrap();
    let mut last = -1.0;
    for _ in 0..55 {
        let p = c.receive_data(WAIT).unwrap();
        let t = timestamp(&p, &out);
        assert!(t > last);
        last = t;
        assert_eq!(p.get(&out, "joint_mode"), Some(Value::Vector6Int32([0; 6])));
    }
    c.pause().unwrap();
    drop(c);
    let report = server.join().unwrap();
    assert!(report.packages_sent >= 55);
}

#[test]
fn receive_data_returns_the_newest() {
    let (addr, server) = spawn_server(UrModel::e_series(), InputRegistry::new(), ServeOptions::default());
    let mut c = client(addr);
    c.negotiate_protocol_version().unwrap();
    let out = c.setup_outputs(500.0, &["timestamp"]).unwrap();
    c.start().unwrap();
    c.receive_data(WAIT).unwrap();
    thread::sleep(Duration::from_millis(150));
    let p = c.receive_data(WAIT).unwrap();
    assert!(p.skipped >= 5, "skipped {}", p.skipped);
    let t0 = timestamp(&p, &out);
    let q = c.receive_data(WAIT).unwrap();
    let t1 = timestamp(&q, &out);
    assert!(t1 > t0 && t1 - t0 < 0.1, "{t0} → {t1}");
    drop(c);
    server.join().unwrap();
}

#[test]
fn second_client_gets_in_use() {
    let registry = InputRegistry::new();
    let (addr_a, server_a) = spawn_server(UrModel::e_series(), registry.clone(), ServeOptions::default());
    let (addr_b, server_b) = spawn_server(UrModel::e_series(), registry.clone(), ServeOptions::default());
    let mut a = client(addr_a);
    let mut b = client(addr_b);
    a.negotiate_protocol_version().unwrap();
    b.negotiate_protocol_version().unwrap();
    a.setup_inputs(&["input_double_register_30", "speed_slider_mask"]).unwrap();
    match b.setup_inputs(&["input_double_register_31", "speed_slider_mask"]) {
        Err(RtdeError::InputsRefused { in_use, not_found }) => {
            assert_eq!(in_use, ["speed_slider_mask"]);
            assert!(not_found.is_empty());
        }
        other => panic!("{other:?}"),
    }
    drop(a);
    server_a.join().unwrap();
    assert!(!registry.is_claimed("speed_slider_mask"));
    b.setup_inputs(&["input_double_register_31", "speed_slider_mask"]).unwrap();
    drop(b);
    server_b.join().unwrap();
}

#[test]
fn ur_rtde_default_outputs_and_cb3() {
    let (addr, server) = spawn_server(UrModel::e_series(), InputRegistry::new(), ServeOptions::default());
    let mut c = client(addr);
    c.negotiate_protocol_version().unwrap();
    let names = variables::ur_rtde_receive_defaults();
    let out = c.setup_outputs(500.0, &names).unwrap();
    assert_eq!(out.len(), names.len());
    c.start().unwrap();
    for _ in 0..5 {
        let p = c.receive_data(WAIT).unwrap();
        assert_eq!(p.values.len(), names.len());
    }
    drop(c);
    server.join().unwrap();

    let (addr, server) = spawn_server(UrModel::cb3(), InputRegistry::new(), ServeOptions::default());
    let mut c = client(addr);
    c.negotiate_protocol_version().unwrap();
    assert_eq!(c.controller_version().unwrap().major, 3);
    assert!(matches!(c.setup_outputs(500.0, &["timestamp"]), Err(RtdeError::RecipeRefused { .. })));
    match c.setup_outputs(125.0, &["timestamp", "ft_raw_wrench"]) {
        Err(RtdeError::VariablesNotFound(n)) => assert_eq!(n, ["ft_raw_wrench"]),
        other => panic!("{other:?}"),
    }
    let out = c.setup_outputs(125.0, &["timestamp", "actual_TCP_pose"]).unwrap();
    c.start().unwrap();
    let p = c.receive_data(WAIT).unwrap();
    assert_eq!(p.get(&out, "actual_TCP_pose"), Some(Value::Vector6D([0.0; 6])));
    drop(c);
    server.join().unwrap();
}

#[test]
fn protocol_v1_fallback() {
    #[derive(Debug)]
    struct V1Only(UrModel);
    impl ControllerModel for V1Only {
        fn version(&self) -> ControllerVersion {
            ControllerVersion::new(3, 2, 0, 0)
        }
        fn max_output_frequency(&self) -> f64 {
            125.0
        }
        fn accepts_protocol(&self, v: u16) -> bool {
            v == PROTOCOL_V1
        }
        fn output_type(&self, n: &str) -> Option<RtdeType> {
            self.0.output_type(n)
        }
        fn input_type(&self, n: &str) -> Option<RtdeType> {
            self.0.input_type(n)
        }
    }
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let h = thread::spawn(move || {
        let mut store = VariableStore::idle_robot();
        let opts = ServeOptions { max_duration: Some(Duration::from_secs(30)), ..ServeOptions::default() };
        serve_one(&listener, Arc::new(V1Only(UrModel::cb3())), InputRegistry::new(), &mut store, &opts, |_, _, _| {}).unwrap()
    });
    let mut c = client(addr);
    assert_eq!(c.negotiate_protocol_version().unwrap(), PROTOCOL_V1);
    let out = c.setup_outputs(125.0, &["robot_mode"]).unwrap();
    c.start().unwrap();
    let p = c.receive_data(WAIT).unwrap();
    assert_eq!(p.get(&out, "robot_mode"), Some(Value::Int32(7)));
    drop(c);
    h.join().unwrap();
}

#[test]
fn client_reassembles_answers_sent_byte_by_byte() {
    use std::io::{Read, Write};
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let h = thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        s.set_nodelay(true).unwrap();
        let mut answers = Vec::new();
        // An unsolicited text message first, then the two answers.
        encode(&Packet::TextMessage(TextMessage { level: MessageLevel::Info, message: "hello".into(), source: "sim".into() }), &mut answers).unwrap();
        encode(&Packet::ProtocolVersionAnswer { accepted: true }, &mut answers).unwrap();
        encode(&Packet::UrControlVersion(ControllerVersion::new(5, 1, 2, 3)), &mut answers).unwrap();
        let mut req = [0u8; 5];
        s.read_exact(&mut req).unwrap();
        assert_eq!(req, [0, 5, b'V', 0, 2]);
        let split = answers.len() - 19;
        for b in &answers[..split] {
            s.write_all(std::slice::from_ref(b)).unwrap();
            thread::sleep(Duration::from_millis(1));
        }
        let mut req = [0u8; 3];
        s.read_exact(&mut req).unwrap();
        assert_eq!(req, [0, 3, b'v']);
        for b in &answers[split..] {
            s.write_all(std::slice::from_ref(b)).unwrap();
            thread::sleep(Duration::from_millis(1));
        }
        let mut rest = Vec::new();
        let _ = s.read_to_end(&mut rest);
    });
    let mut c = client(addr);
    assert_eq!(c.negotiate_protocol_version().unwrap(), PROTOCOL_V2);
    assert_eq!(c.controller_version().unwrap(), ControllerVersion::new(5, 1, 2, 3));
    let m = c.take_text_messages();
    assert_eq!(m.len(), 1);
    assert_eq!((m[0].message.as_str(), m[0].source.as_str()), ("hello", "sim"));
    drop(c);
    h.join().unwrap();
}
