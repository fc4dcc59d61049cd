//! The plant's real-time loop allocates nothing after start-up, with the recording and the
//! live Foxglove server on (docs/foxglove.md): a counting global allocator over thousands of
//! real iceoryx2 ticks at 1 kHz against a controller thread, while the statistics thread
//! drains the records into the MCAP writer and the WebSocket server. The telemetry lives on
//! other threads; this proves that nothing of it reaches the loop's.

use rbfst_controller::dynamics::gravity;
use rbfst_controller::{JointVec, Model, Workspace};
use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use rbfst_plant::Plant;
use rbfst_plant_process::rt::{plant_loop, LoopSettings, TickRecord};
use rbfst_plant_process::stats::{self, StatsSettings};
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_test_support::alloc::{measure, CountingAlloc};
use rbfst_wire::samples::state_flags;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// A controller thread answering every state with the nominal gravity torque, until it has
/// seen `runs` END_OF_RUN samples.
fn controller_thread(names: ServiceNames, runs: u32, mode: WaitMode) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut ep = ControllerEndpoint::create(&names, &EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }).unwrap();
        ep.wait_for_plant(Duration::from_secs(20)).unwrap();
        let (model, mut ws) = (Model::<f64>::ur10(), Workspace::new());
        let (mut ends, mut answered) = (0, 0);
        while ends < runs {
            let Some(s) = ep.wait_state(Duration::from_secs(10)).unwrap() else { panic!("no state for 10 s") };
            if s.flags & state_flags::END_OF_RUN != 0 {
                ends += 1;
                continue;
            }
            let tau: [f64; 6] = gravity(&model, &mut ws, &JointVec::from(s.q)).into();
            ep.publish_torque_report(&s.header, &tau, &Default::default(), 0, 1000).unwrap();
            answered += 1;
        }
        answered
    })
}

#[test]
fn plant_loop_allocates_nothing_with_recording_and_live_server_on() {
    let names = ServiceNames::new(&format!("noalloc_plant_{}", std::process::id())).unwrap();
    let ctrl = controller_thread(names.clone(), 2, WaitMode::Event);
    let mut ep = PlantEndpoint::create(&names, &EndpointConfig::default()).unwrap();
    ep.wait_for_controller(Duration::from_secs(20)).unwrap();
    let traj = DesiredTrajectory::from_name("quintic").unwrap();
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(rbfst_scenario::plant_config::PlantConfig::default(), traj.start());
    let mcap = std::env::temp_dir().join(format!("rbfst-noalloc-{}.mcap", std::process::id()));
    let telemetry = rbfst_telemetry::Telemetry::start(rbfst_telemetry::Settings {
        record: Some(mcap.clone()),
        live: Some("127.0.0.1:0".parse().unwrap()),
        live_rate_hz: 100.0,
        period_ns: 1_000_000,
        model: Model::ur10(),
        source: "noalloc".into(),
        lossless: false,
    })
    .unwrap();
    assert!(telemetry.as_ref().is_some_and(|t| t.live_port != 0), "the live server is up");
    let (mut prod, cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 14);
    let finished = Arc::new(AtomicBool::new(false));
    let settings = StatsSettings { traj, model: Model::ur10(), duration_s: 3.0, dt: 1e-3, brake_ms: 50.0, trace: None, quiet: true, fifo: false, telemetry };
    let stats = stats::spawn(cons, finished.clone(), settings).unwrap();
    let stop = AtomicBool::new(false);
    let set = |last_tick| LoopSettings { period_ns: 1_000_000, last_tick, lockstep: false, miss_limit: 10, lockstep_timeout_s: 10.0, injections: Vec::new(), watch: None };
    // Start-up: the first loans and connections (allowed to allocate).
    let warm = plant_loop(&mut ep, &mut plant, &set(300), &mut prod, &stop);
    assert_eq!(warm.ticks, 301);
    let measured = 3000;
    let (outcome, allocs) = measure(|| plant_loop(&mut ep, &mut plant, &set(measured), &mut prod, &stop));
    assert_eq!(outcome.ticks, measured + 1);
    assert_eq!(allocs, 0, "the plant loop allocated {allocs} times in {measured} ticks with the telemetry on");
    finished.store(true, Ordering::Release);
    let out = stats.join().unwrap().unwrap();
    let tel = out.telemetry.expect("the telemetry comes back from the statistics thread");
    let report = tel.finish(measured, &serde_json::json!({"test": "noalloc"})).unwrap();
    // Every record reached the recording (the queue is 16 s deep; nothing waited on it).
    assert_eq!((report.dropped, outcome.records_dropped, warm.records_dropped), (0, 0, 0));
    assert_eq!(report.ticks, warm.ticks + outcome.ticks);
    // Answers come late on a loaded machine (misses, safe states: the loop's fault paths run
    // inside the measured section too); the loop ran against a live controller.
    let answered = ctrl.join().unwrap();
    assert!(answered >= 100, "the controller answered {answered} states");
    assert!(std::fs::metadata(&mcap).unwrap().len() > 100_000, "the recording was written");
    let _ = std::fs::remove_file(&mcap);
}

#[test]
fn plant_loop_allocates_nothing_in_wake_ahead_against_a_busy_controller() {
    // The plant spins its window, then blocks; the busy controller's answers tell it to
    // publish without the notify: both paths inside the measured section.
    let names = ServiceNames::new(&format!("noalloc_plant_wake_{}", std::process::id())).unwrap();
    let ctrl = controller_thread(names.clone(), 2, WaitMode::BusyPoll);
    let mode = WaitMode::WakeAhead { spin_ns: rbfst_ipc::wake::plant_spin_ns(1_000_000) };
    let mut ep = PlantEndpoint::create(&names, &EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }).unwrap();
    ep.wait_for_controller(Duration::from_secs(20)).unwrap();
    let traj = DesiredTrajectory::from_name("quintic").unwrap();
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(rbfst_scenario::plant_config::PlantConfig::default(), traj.start());
    let (mut prod, cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 14);
    let finished = Arc::new(AtomicBool::new(false));
    let settings = StatsSettings { traj, model: Model::ur10(), duration_s: 2.0, dt: 1e-3, brake_ms: 50.0, trace: None, quiet: true, fifo: false, telemetry: None };
    let stats = stats::spawn(cons, finished.clone(), settings).unwrap();
    let stop = AtomicBool::new(false);
    let set = |last_tick| LoopSettings { period_ns: 1_000_000, last_tick, lockstep: false, miss_limit: 10, lockstep_timeout_s: 10.0, injections: Vec::new(), watch: None };
    let warm = plant_loop(&mut ep, &mut plant, &set(200), &mut prod, &stop);
    assert_eq!(warm.ticks, 201);
    let (skipped0, measured) = (ep.notifies_skipped(), 1500);
    let (outcome, allocs) = measure(|| plant_loop(&mut ep, &mut plant, &set(measured), &mut prod, &stop));
    assert_eq!(outcome.ticks, measured + 1);
    assert_eq!(allocs, 0, "the wake-ahead plant loop allocated {allocs} times in {measured} ticks");
    finished.store(true, Ordering::Release);
    stats.join().unwrap().unwrap();
    assert!(ctrl.join().unwrap() >= 100);
    assert!(ep.notifies_skipped() - skipped0 >= 100, "states published without the notify to the busy controller");
}

/// A peer on a unix socket: sends a hello, answers every state frame with the nominal gravity
/// torque (f32), until it has seen `runs` END_OF_RUN states; returns the states answered.
fn serial_peer(listener: std::os::unix::net::UnixListener, runs: u32) -> std::thread::JoinHandle<u64> {
    use rbfst_link::{robot_hash, Decoded, Decoder, Frame, Hello, TorqueFrame};
    use std::io::{Read, Write};
    std::thread::spawn(move || {
        let (mut sock, _) = listener.accept().unwrap();
        sock.write_all(&Hello { robot_hash: robot_hash("ur10"), nodes: 120, period_ns: 1_000_000, firmware_flags: 0 }.encode()).unwrap();
        let (model, mut ws, mut dec) = (Model::<f64>::ur10(), Workspace::new(), Decoder::new());
        let (mut ends, mut answered, mut buf) = (0, 0, [0u8; 256]);
        while ends < runs {
            let n = sock.read(&mut buf).unwrap();
            assert!(n > 0, "the plant closed the link");
            let mut out = Vec::new();
            dec.push_all(&buf[..n], &mut |d| {
                if let Decoded::Frame(Frame::State(s)) = d {
                    if s.flags & state_flags::END_OF_RUN != 0 {
                        ends += 1;
                        return;
                    }
                    let tau: [f64; 6] = gravity(&model, &mut ws, &JointVec::from(s.q.map(f64::from))).into();
                    out.push(TorqueFrame { seq: s.seq, tick: s.tick, tau: tau.map(|x| x as f32), s: [0.0; 6], weight_norm: 0.0, flags: 0, work_ticks: 100 });
                    answered += 1;
                }
            });
            for t in &out {
                sock.write_all(&t.encode()).unwrap();
            }
        }
        answered
    })
}

#[test]
fn plant_loop_allocates_nothing_over_the_serial_link_with_link_faults() {
    use rbfst_plant_process::serial::{LinkFault, SerialLink};
    let sock = std::env::temp_dir().join(format!("rbfst-noalloc-serial-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&sock);
    let ctrl = serial_peer(std::os::unix::net::UnixListener::bind(&sock).unwrap(), 2);
    // Every link fault inside each run: a flipped bit, a dropped frame, 50 ms of silence.
    let faults: Vec<LinkFault> = ["flip@0.1", "drop@0.2", "silence@0.25"].iter().map(|s| LinkFault::parse(s).unwrap()).collect();
    let mut link = SerialLink::open(&format!("unix:{}", sock.display()), &faults, 1_000_000).unwrap();
    link.wait_for_hello(Duration::from_secs(20), "ur10", 1_000_000).unwrap();
    let traj = DesiredTrajectory::from_name("quintic").unwrap();
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(rbfst_scenario::plant_config::PlantConfig::default(), traj.start());
    let (mut prod, cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 14);
    let finished = Arc::new(AtomicBool::new(false));
    let settings = StatsSettings { traj, model: Model::ur10(), duration_s: 2.0, dt: 1e-3, brake_ms: 50.0, trace: None, quiet: true, fifo: false, telemetry: None };
    let stats = stats::spawn(cons, finished.clone(), settings).unwrap();
    let stop = AtomicBool::new(false);
    let set = |last_tick| LoopSettings { period_ns: 1_000_000, last_tick, lockstep: false, miss_limit: 10, lockstep_timeout_s: 10.0, injections: Vec::new(), watch: None };
    let warm = plant_loop(&mut link, &mut plant, &set(400), &mut prod, &stop);
    assert_eq!(warm.ticks, 401);
    let measured = 1000;
    let (outcome, allocs) = measure(|| plant_loop(&mut link, &mut plant, &set(measured), &mut prod, &stop));
    assert_eq!(outcome.ticks, measured + 1);
    assert_eq!(allocs, 0, "the serial plant loop allocated {allocs} times in {measured} ticks");
    finished.store(true, Ordering::Release);
    stats.join().unwrap().unwrap();
    assert!(ctrl.join().unwrap() >= 100);
    let c = link.counters();
    assert_eq!((c.flips_injected, c.drops_injected, c.silenced_ticks), (2, 2, 100), "{c:?}");
    // Under silence every state is unanswered: the supervisor's misses (and its safe state).
    assert!(outcome.misses >= 50 && outcome.safe_stops >= 1, "{outcome:?}");
    let _ = std::fs::remove_file(&sock);
}
