//! Real iceoryx2 between a plant endpoint and a controller endpoint: in one thread, in two
//! threads, and in two processes (the test binary re-runs itself as the controller). Every test
//! uses its own service prefix (pid + counter), so the tests run in parallel.

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use rbfst_ipc::transport::{ControllerEndpoint, CreateError, EndpointConfig, HandshakeError, PlantEndpoint, ReceiveError, ServiceNames, WaitMode};
use rbfst_wire::samples::{state_flags, torque_flags, SampleError, StateSample, TorqueSample, KIND_STATE, KIND_TORQUE, LAYOUT_VERSION};

/// Generous liveness bound of every wait: a failure to arrive at all, not a speed requirement.
const WAIT: Duration = Duration::from_secs(20);
const PERIOD_NS: u64 = 1_000_000;

const CHILD_ROLE: &str = "RBFST_TRANSPORT_TEST_CHILD_ROLE";
const CHILD_PREFIX: &str = "RBFST_TRANSPORT_TEST_CHILD_PREFIX";

fn unique_names(tag: &str) -> ServiceNames {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    ServiceNames::new(&format!("rbfst-test/roundtrip/{}-{n}-{tag}", std::process::id())).unwrap()
}

fn config(mode: WaitMode) -> EndpointConfig {
    EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }
}

fn q_of(k: u64) -> [f64; 6] {
    core::array::from_fn(|i| k as f64 * 1e-3 + i as f64)
}

fn qd_of(k: u64) -> [f64; 6] {
    core::array::from_fn(|i| -(k as f64) * 1e-4 - i as f64)
}

/// The controller's answer: a pure function of the state, so the plant can check every field.
fn tau_of(s: &StateSample) -> [f64; 6] {
    core::array::from_fn(|i| 2.0 * s.q[i] - s.qd[i] + s.header.seq as f64)
}

/// A controller loop: answers every state until END_OF_RUN or until the plant is gone.
/// Returns the number of states answered.
fn run_controller(names: &ServiceNames, mode: WaitMode) -> u64 {
    let mut c = ControllerEndpoint::create(names, &config(mode)).unwrap();
    c.wait_for_plant(WAIT).unwrap();
    let mut answered = 0;
    loop {
        let Some(s) = c.wait_state(Duration::from_millis(200)).unwrap() else {
            if !c.plant_connected() {
                return answered;
            }
            continue;
        };
        let t0 = rbfst_ipc::transport::monotonic_ns();
        let tau = tau_of(&s);
        let compute = rbfst_ipc::transport::monotonic_ns() - t0;
        c.publish_torque(&s.header, &tau, torque_flags::SATURATED, compute).unwrap();
        answered += 1;
        if s.has(state_flags::END_OF_RUN) {
            return answered;
        }
    }
}

/// Lockstep plant: publishes `n` states (the last with END_OF_RUN) and checks every answer.
fn run_plant_lockstep(plant: &mut PlantEndpoint, n: u64) {
    for k in 0..n {
        let flags = state_flags::SIMULATED | if k + 1 == n { state_flags::END_OF_RUN } else { 0 };
        let stamp = plant.publish_state(k, PERIOD_NS, &q_of(k), &qd_of(k), flags).unwrap();
        assert_eq!(stamp.seq, k, "seq counts publications from 0");
        let t = plant.wait_torque(stamp.seq, WAIT).unwrap().unwrap_or_else(|| panic!("no torque for state {k}"));
        assert_eq!(t.header.seq, k, "torque answers the state it was asked for");
        assert_eq!(t.header.layout_version, LAYOUT_VERSION);
        assert_eq!(t.header.kind, KIND_TORQUE);
        assert_eq!(t.state_t_ns, stamp.t_ns, "the state stamp is echoed");
        assert!(t.header.t_ns >= stamp.t_ns, "CLOCK_MONOTONIC is shared by both sides");
        assert!(t.has(torque_flags::SATURATED));
        let expected = {
            let mut s = StateSample::zeroed();
            s.header.seq = k;
            s.q = q_of(k);
            s.qd = qd_of(k);
            tau_of(&s)
        };
        assert_eq!(t.tau, expected, "tau of state {k}");
    }
}

#[test]
fn round_trip_one_thread() {
    let names = unique_names("one-thread");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let mut ctrl = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    ctrl.wait_for_plant(WAIT).unwrap();
    for k in 0..200u64 {
        let stamp = plant.publish_state(k, PERIOD_NS, &q_of(k), &qd_of(k), state_flags::SIMULATED).unwrap();
        let s = ctrl.wait_state(WAIT).unwrap().expect("state");
        assert_eq!(s.header.seq, stamp.seq);
        assert_eq!(s.header.t_ns, stamp.t_ns);
        assert_eq!(s.header.kind, KIND_STATE);
        assert_eq!(s.tick, k);
        assert_eq!(s.period_ns, PERIOD_NS);
        assert_eq!(s.sim_time_ns(), k * PERIOD_NS);
        assert_eq!(s.q, q_of(k));
        assert_eq!(s.qd, qd_of(k));
        assert_eq!(s.flags, state_flags::SIMULATED);
        assert_eq!(s.sender_pid, std::process::id(), "the plant stamps its pid");
        ctrl.publish_torque(&s.header, &tau_of(&s), 0, 7).unwrap();
        let t = plant.try_recv_latest_torque().unwrap().expect("torque");
        assert_eq!(t.header.seq, k);
        assert_eq!(t.compute_ns, 7);
        assert_eq!(t.sender_pid, std::process::id(), "the controller stamps its pid");
    }
    assert_eq!(plant.torques_skipped(), 0);
    assert_eq!(ctrl.states_skipped(), 0);
}

#[test]
fn round_trip_two_threads_event_wait() {
    let names = unique_names("threads-event");
    let n2 = names.clone();
    let controller = std::thread::spawn(move || run_controller(&n2, WaitMode::Event));
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    run_plant_lockstep(&mut plant, 2000);
    assert_eq!(controller.join().unwrap(), 2000);
}

#[test]
fn round_trip_two_threads_busy_poll() {
    let names = unique_names("threads-busy");
    let n2 = names.clone();
    let controller = std::thread::spawn(move || run_controller(&n2, WaitMode::BusyPoll));
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::BusyPoll)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    run_plant_lockstep(&mut plant, 1000);
    assert_eq!(controller.join().unwrap(), 1000);
}

/// The controller runs in a second process: the test binary re-executes itself with
/// [`CHILD_ROLE`] set, running only [`child_process_entry`].
#[test]
fn round_trip_two_processes() {
    let names = unique_names("processes");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["child_process_entry", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ROLE, "controller")
        .env(CHILD_PREFIX, names.prefix())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    run_plant_lockstep(&mut plant, 3000);
    let status = child.wait().unwrap();
    assert!(status.success(), "controller process failed: {status}");
}

/// Entry point of the child processes; does nothing in a normal test run.
#[test]
fn child_process_entry() {
    let Ok(role) = std::env::var(CHILD_ROLE) else {
        return;
    };
    let names = ServiceNames::new(&std::env::var(CHILD_PREFIX).unwrap()).unwrap();
    match role.as_str() {
        "controller" => {
            let answered = run_controller(&names, WaitMode::Event);
            assert_eq!(answered, 3000);
        }
        "plant-then-hang" => {
            // Creates a plant, says so, and waits to be killed with SIGKILL.
            let _plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
            println!("READY");
            std::thread::sleep(Duration::from_secs(120));
        }
        other => panic!("unknown child role {other}"),
    }
}

#[test]
fn layout_version_mismatch_is_rejected_naming_the_field() {
    let names = unique_names("layout");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let mut ctrl = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();

    let mut bad = StateSample::zeroed();
    bad.header.layout_version = LAYOUT_VERSION + 41;
    plant.__publish_raw(&bad).unwrap();
    let err = ctrl.wait_state(WAIT).unwrap_err();
    match &err {
        ReceiveError::InvalidSample(SampleError::LayoutVersion { sample, found, expected }) => {
            assert_eq!(*sample, "StateSample");
            assert_eq!(*found, LAYOUT_VERSION + 41);
            assert_eq!(*expected, LAYOUT_VERSION);
        }
        other => panic!("expected a layout-version error, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("header.layout_version"), "{msg}");
    assert!(msg.contains(&(LAYOUT_VERSION + 41).to_string()), "{msg}");

    // A torque sample on the state service would not even connect (other type); a wrong kind
    // tag inside the right type is caught by validate().
    let mut wrong_kind = StateSample::zeroed();
    wrong_kind.header.kind = KIND_TORQUE;
    plant.__publish_raw(&wrong_kind).unwrap();
    let msg = ctrl.wait_state(WAIT).unwrap_err().to_string();
    assert!(msg.contains("header.kind"), "{msg}");
    assert!(msg.contains(&format!("{KIND_TORQUE:#010x}")), "{msg}");

    // The plant side validates too.
    let mut bad_torque = TorqueSample::zeroed();
    bad_torque.header.layout_version = 0;
    ctrl.__publish_raw(&bad_torque).unwrap();
    let mut plant = plant;
    let msg = plant.try_recv_latest_torque().unwrap_err().to_string();
    assert!(msg.contains("TorqueSample"), "{msg}");
    assert!(msg.contains("header.layout_version"), "{msg}");

    // A good sample afterwards still goes through.
    let stamp = plant.publish_state(1, PERIOD_NS, &q_of(1), &qd_of(1), 0).unwrap();
    assert_eq!(ctrl.wait_state(WAIT).unwrap().unwrap().header.seq, stamp.seq);
}

#[test]
fn second_plant_and_second_controller_on_same_prefix_are_refused() {
    let names = unique_names("second");
    let _plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let err = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap_err();
    match &err {
        CreateError::PrefixInUse { prefix, service, role } => {
            assert_eq!(prefix, names.prefix());
            assert_eq!(service, names.state());
            assert_eq!(*role, "plant");
        }
        other => panic!("expected PrefixInUse, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains(names.prefix()) && msg.contains("in use"), "{msg}");

    let _ctrl = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let err = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap_err();
    assert!(matches!(&err, CreateError::PrefixInUse { role: "controller", service, .. } if service == names.torque()), "{err:?}");

    // Once the first plant is gone, the prefix is free again.
    drop(_plant);
    PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
}

#[test]
fn two_prefixes_side_by_side_do_not_see_each_other() {
    let a = unique_names("side-a");
    let b = unique_names("side-b");
    let mut plant_a = PlantEndpoint::create(&a, &config(WaitMode::Event)).unwrap();
    let mut plant_b = PlantEndpoint::create(&b, &config(WaitMode::Event)).unwrap();
    let mut ctrl_a = ControllerEndpoint::create(&a, &config(WaitMode::Event)).unwrap();
    let mut ctrl_b = ControllerEndpoint::create(&b, &config(WaitMode::Event)).unwrap();
    plant_a.wait_for_controller(WAIT).unwrap();
    plant_b.wait_for_controller(WAIT).unwrap();

    for k in 0..50u64 {
        plant_a.publish_state(k, PERIOD_NS, &[1.0; 6], &[0.0; 6], 0).unwrap();
        plant_b.publish_state(k + 1000, PERIOD_NS, &[2.0; 6], &[0.0; 6], 0).unwrap();
        let sa = ctrl_a.wait_state(WAIT).unwrap().unwrap();
        let sb = ctrl_b.wait_state(WAIT).unwrap().unwrap();
        assert_eq!((sa.tick, sa.q), (k, [1.0; 6]));
        assert_eq!((sb.tick, sb.q), (k + 1000, [2.0; 6]));
        ctrl_a.publish_torque(&sa.header, &[10.0; 6], 0, 0).unwrap();
        ctrl_b.publish_torque(&sb.header, &[20.0; 6], 0, 0).unwrap();
        assert_eq!(plant_a.wait_torque(sa.header.seq, WAIT).unwrap().unwrap().tau, [10.0; 6]);
        assert_eq!(plant_b.wait_torque(sb.header.seq, WAIT).unwrap().unwrap().tau, [20.0; 6]);
    }
    // Nothing crossed over: no extra samples anywhere.
    assert_eq!(ctrl_a.try_recv_latest_state().unwrap(), None);
    assert_eq!(ctrl_b.try_recv_latest_state().unwrap(), None);
    assert_eq!(plant_a.try_recv_latest_torque().unwrap(), None);
    assert_eq!(plant_b.try_recv_latest_torque().unwrap(), None);
    assert_eq!(ctrl_a.states_skipped() + ctrl_b.states_skipped(), 0);
}

#[test]
fn controller_gets_the_newest_state_and_counts_skipped_ones() {
    let names = unique_names("newest");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let mut ctrl = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    for k in 0..3u64 {
        plant.publish_state(k, PERIOD_NS, &q_of(k), &qd_of(k), 0).unwrap();
    }
    let s = ctrl.wait_state(WAIT).unwrap().unwrap();
    assert_eq!(s.header.seq, 2);
    assert_eq!(ctrl.states_skipped(), 2);

    // wait_torque discards answers to older states.
    for seq in [0u64, 1, 2] {
        let mut h = s.header;
        h.seq = seq;
        ctrl.publish_torque(&h, &[seq as f64; 6], 0, 0).unwrap();
    }
    let t = plant.wait_torque(1, WAIT).unwrap().unwrap();
    assert_eq!(t.header.seq, 2, "newest answer with seq >= 1");
    assert_eq!(plant.torques_skipped(), 2);
}

#[test]
fn waits_time_out_with_none_and_handshake_times_out_with_what_is_missing() {
    let names = unique_names("timeouts");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let err = plant.wait_for_controller(Duration::from_millis(20)).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, HandshakeError::TimedOut { peer: "controller", .. }), "{msg}");
    assert!(msg.contains("state subscriber") && msg.contains("torque publisher"), "{msg}");
    assert!(!plant.controller_connected());
    assert_eq!(plant.wait_torque(0, Duration::from_millis(5)).unwrap(), None);
    assert_eq!(plant.try_recv_latest_torque().unwrap(), None);

    let mut ctrl = ControllerEndpoint::create(&names, &config(WaitMode::BusyPoll)).unwrap();
    assert!(plant.controller_connected());
    assert!(ctrl.plant_connected());
    assert_eq!(ctrl.wait_state(Duration::from_millis(5)).unwrap(), None);
}

#[test]
fn a_killed_plant_leaves_nothing_that_blocks_the_next_one() {
    let names = unique_names("kill9");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["child_process_entry", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ROLE, "plant-then-hang")
        .env(CHILD_PREFIX, names.prefix())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let child_pid = child.id() as i32;
    {
        use std::io::BufRead;
        let stdout = child.stdout.take().unwrap();
        let mut ready = false;
        for line in std::io::BufReader::new(stdout).lines() {
            if line.unwrap().contains("READY") {
                ready = true;
                break;
            }
        }
        assert!(ready, "child plant never got ready");
    }
    // The child's plant owns the state publisher: a second one is refused...
    assert!(matches!(PlantEndpoint::create(&names, &config(WaitMode::Event)), Err(CreateError::PrefixInUse { .. })));
    // ... until it dies with SIGKILL, leaving its shared memory and registrations behind.
    child.kill().unwrap();
    child.wait().unwrap();

    // The next plant's start-up removes the dead node's stale resources and takes the prefix.
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    let mut dead_left = 0;
    iceoryx2::node::Node::<rbfst_ipc::transport::Ipc>::list(rbfst_ipc::ipc_files::ipc_config().unwrap(), |state| {
        if let iceoryx2::node::NodeState::Dead(view) = &state {
            use iceoryx2::node::NodeView;
            if view.details().as_ref().is_some_and(|d| d.process_id().value() == child_pid) {
                dead_left += 1;
            }
        }
        iceoryx2::prelude::CallbackProgression::Continue
    })
    .unwrap();
    assert_eq!(dead_left, 0, "the killed child's node is still listed as dead");

    // And the new plant works with a controller.
    let mut ctrl = ControllerEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    plant.wait_for_controller(WAIT).unwrap();
    let stamp = plant.publish_state(0, PERIOD_NS, &q_of(0), &qd_of(0), 0).unwrap();
    assert_eq!(ctrl.wait_state(WAIT).unwrap().unwrap().header.seq, stamp.seq);
}

/// `RtIpc` differs from stock `ipc::Service` only in process-local bookkeeping: a tool built on
/// plain iceoryx2 can still watch the state service.
#[test]
fn a_stock_ipc_subscriber_can_watch_the_state_service() {
    use iceoryx2::prelude::*;
    let names = unique_names("stock-monitor");
    let mut plant = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    // A tool of its own meets rbfst's services in this user's iceoryx2 home.
    let node = NodeBuilder::new().config(rbfst_ipc::ipc_files::ipc_config().unwrap()).signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().unwrap();
    let service = node.service_builder(&ServiceName::new(names.state()).unwrap()).publish_subscribe::<StateSample>().open().unwrap();
    let monitor = service.subscriber_builder().create().unwrap();
    let stamp = plant.publish_state(5, PERIOD_NS, &q_of(5), &qd_of(5), 0).unwrap();
    let s = *monitor.receive().unwrap().expect("the monitor sees the state").payload();
    assert_eq!(s.header.seq, stamp.seq);
    assert_eq!(s.q, q_of(5));
    s.validate().unwrap();
}

/// Wake-ahead, the late timer (issue 22): the controller's torque says it spins for the next
/// state, so the plant sends it without the notify; the controller is in fact still asleep
/// (`sleep_until_or_state` with a deadline 5 s away, as after a late timer). The plant's wait
/// notifies the state once its spin window passes without an answer, which ends the sleep:
/// the answer comes in well under the 5 s, and the plant counts one late notify.
#[test]
fn a_state_the_controller_sleeps_through_is_notified_late() {
    let names = unique_names("late");
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    let cn = names.clone();
    let ctrl = std::thread::spawn(move || {
        let mut c = ControllerEndpoint::create(&cn, &config(WaitMode::WakeAhead { spin_ns: 100_000 })).unwrap();
        c.wait_for_plant(WAIT).unwrap();
        let s0 = c.wait_state(WAIT).unwrap().expect("state 0");
        // It says it spins for the next state for the next 60 ms ...
        c.set_spin_until(Some(rbfst_ipc::transport::monotonic_ns() + 60_000_000));
        c.publish_torque(&s0.header, &tau_of(&s0), 0, 0).unwrap();
        tx.send(()).unwrap();
        // ... but sleeps, as a timer 5 s late would.
        let t0 = std::time::Instant::now();
        let by_deadline = c.sleep_until_or_state(rbfst_ipc::transport::monotonic_ns() + 5_000_000_000).unwrap();
        let slept = t0.elapsed();
        let s1 = c.wait_state(WAIT).unwrap().expect("state 1");
        c.publish_torque(&s1.header, &tau_of(&s1), 0, 0).unwrap();
        (by_deadline, slept)
    });
    let mut p = PlantEndpoint::create(&names, &config(WaitMode::WakeAhead { spin_ns: 100_000 })).unwrap();
    p.wait_for_controller(WAIT).unwrap();
    let s0 = p.publish_state(0, PERIOD_NS, &q_of(0), &qd_of(0), 0).unwrap();
    assert!(p.wait_torque(s0.seq, WAIT).unwrap().is_some(), "torque 0");
    rx.recv().unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let s1 = p.publish_state(1, PERIOD_NS, &q_of(1), &qd_of(1), 0).unwrap();
    assert_eq!(p.notifies_skipped(), 1, "state 1 goes without its notify (the controller said it spins)");
    let t = p.wait_torque(s1.seq, Duration::from_secs(3)).unwrap().expect("the answer to state 1, after the late notify");
    assert_eq!(t.header.seq, s1.seq);
    assert_eq!(p.late_notifies(), 1);
    let (by_deadline, slept) = ctrl.join().unwrap();
    assert!(!by_deadline && slept < Duration::from_secs(3), "the notify ended the sleep (after {slept:?})");
}
