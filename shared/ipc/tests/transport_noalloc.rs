//! Proves that the per-cycle paths of both endpoints allocate nothing (SPEC §5), with a counting
//! global allocator, over thousands of real iceoryx2 cycles between two threads, and that the
//! counter does catch an allocation (negative control). A survey test measures the individual
//! iceoryx2 calls one by one and prints which allocate (`--nocapture` to see it).
//!
//! The counter is per thread (a const-initialised thread-local, which itself never allocates):
//! only the thread inside a measured section counts, so the other tests of this binary, running
//! in parallel, cannot add to it.

use rbfst_test_support::alloc::{measure, unmeasured, CountingAlloc};
use std::hint::black_box;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use rbfst_ipc::transport::{monotonic_ns, ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use rbfst_wire::samples::{state_flags, StateSample};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

const WAIT: Duration = Duration::from_secs(20);
const WARMUP: u64 = 200;
const CYCLES: u64 = 5000;
const PERIOD_NS: u64 = 1_000_000;

fn unique_names(tag: &str) -> ServiceNames {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    ServiceNames::new(&format!("rbfst-test/noalloc/{}-{n}-{tag}", std::process::id())).unwrap()
}

fn config(mode: WaitMode) -> EndpointConfig {
    EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }
}

/// One controller cycle, as the controller binary runs it: wait for the state, compute (a PD
/// law stands in for the RBF-STSMC step), loan + write + send the torque, notify.
#[inline(never)]
fn controller_cycle(c: &mut ControllerEndpoint) -> bool {
    let Some(s) = c.wait_state(WAIT).unwrap() else {
        panic!("no state within {WAIT:?}");
    };
    let t0 = monotonic_ns();
    let tau: [f64; 6] = core::array::from_fn(|i| -50.0 * s.q[i] - 5.0 * s.qd[i]);
    let compute = monotonic_ns() - t0;
    c.publish_torque(&s.header, &tau, 0, compute).unwrap();
    s.has(state_flags::END_OF_RUN)
}

/// One lockstep plant cycle: publish state k, block for its torque.
#[inline(never)]
fn plant_lockstep_cycle(p: &mut PlantEndpoint, k: u64, last: bool) {
    let q = [k as f64 * 1e-3; 6];
    let flags = if last { state_flags::END_OF_RUN } else { 0 };
    let stamp = p.publish_state(k, PERIOD_NS, &q, &[0.0; 6], flags).unwrap();
    let t = p.wait_torque(stamp.seq, WAIT).unwrap();
    assert!(t.is_some_and(|t| t.header.seq == stamp.seq));
}

/// One real-time plant tick: publish state k, then poll (non-blocking `try_recv_latest_torque`)
/// until its answer is there. The real plant does one poll per tick; polling until the answer
/// arrives exercises the same call thousands of times more.
#[inline(never)]
fn plant_rt_tick(p: &mut PlantEndpoint, k: u64, last: bool, polls: &mut u64) {
    let q = [k as f64 * 1e-3; 6];
    let flags = if last { state_flags::END_OF_RUN } else { 0 };
    let stamp = p.publish_state(k, PERIOD_NS, &q, &[0.0; 6], flags).unwrap();
    let start = monotonic_ns();
    loop {
        *polls += 1;
        if let Some(t) = p.try_recv_latest_torque().unwrap() {
            if t.header.seq == stamp.seq {
                return;
            }
        }
        assert!(monotonic_ns() - start < WAIT.as_nanos() as u64, "no torque for state {k}");
        std::hint::spin_loop();
    }
}

fn spawn_lockstep_plant(names: &ServiceNames, mode: WaitMode) -> std::thread::JoinHandle<()> {
    let names = names.clone();
    std::thread::spawn(move || {
        let mut p = PlantEndpoint::create(&names, &config(mode)).unwrap();
        p.wait_for_controller(WAIT).unwrap();
        let n = WARMUP + CYCLES;
        for k in 0..n {
            plant_lockstep_cycle(&mut p, k, k + 1 == n);
        }
    })
}

fn spawn_controller(names: &ServiceNames, mode: WaitMode) -> std::thread::JoinHandle<()> {
    let names = names.clone();
    std::thread::spawn(move || {
        let mut c = ControllerEndpoint::create(&names, &config(mode)).unwrap();
        c.wait_for_plant(WAIT).unwrap();
        while !controller_cycle(&mut c) {}
    })
}

fn controller_side(mode: WaitMode, tag: &str) {
    let names = unique_names(tag);
    let plant = spawn_lockstep_plant(&names, mode);
    let mut c = ControllerEndpoint::create(&names, &config(mode)).unwrap();
    c.wait_for_plant(WAIT).unwrap();
    for _ in 0..WARMUP {
        assert!(!controller_cycle(&mut c));
    }
    let (ended, allocs) = measure(|| {
        let mut ended = false;
        for _ in 0..CYCLES {
            ended = controller_cycle(&mut c);
        }
        ended
    });
    assert!(ended, "the last measured cycle answers the plant's END_OF_RUN state");
    plant.join().unwrap();
    eprintln!("controller loop ({mode:?}): {CYCLES} cycles, {allocs} allocations");
    assert_eq!(allocs, 0, "controller loop ({mode:?}) allocated {allocs} times in {CYCLES} cycles");
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[test]
fn negative_control_counter_catches_an_allocation() {
    let (_, allocs) = measure(|| black_box(Box::new(black_box(42u64))));
    assert!(allocs >= 1, "the counting allocator missed a Box::new");
    #[allow(clippy::vec_init_then_push)] // the push is the point
    let (_, allocs) = measure(|| {
        let mut v: Vec<u8> = Vec::new();
        v.push(black_box(1));
        black_box(v)
    });
    assert!(allocs >= 1, "the counting allocator missed a Vec::push");
    let (_, allocs) = measure(|| black_box(1u64 + black_box(2)));
    assert_eq!(allocs, 0, "no allocation, none counted");
}

#[test]
fn controller_loop_event_wait_allocates_nothing() {
    controller_side(WaitMode::Event, "ctrl-event");
}

#[test]
fn controller_loop_busy_poll_allocates_nothing() {
    controller_side(WaitMode::BusyPoll, "ctrl-busy");
}

#[test]
fn controller_loop_wake_ahead_allocates_nothing() {
    // A 20 µs spin budget: most waits run out of it and block on the event (the fall-back
    // path), the others find the state while spinning; a busy plant makes the controller
    // publish without the notify.
    controller_side(WaitMode::WakeAhead { spin_ns: 20_000 }, "ctrl-wake");
}

#[test]
fn notify_skipping_paths_allocate_nothing() {
    // Busy on both sides: every sample after the first goes without its notify.
    let names = unique_names("busy-busy");
    let plant = spawn_lockstep_plant(&names, WaitMode::BusyPoll);
    let mut c = ControllerEndpoint::create(&names, &config(WaitMode::BusyPoll)).unwrap();
    c.wait_for_plant(WAIT).unwrap();
    for _ in 0..WARMUP {
        assert!(!controller_cycle(&mut c));
    }
    let (_, allocs) = measure(|| {
        for _ in 0..CYCLES {
            if controller_cycle(&mut c) {
                break;
            }
        }
    });
    plant.join().unwrap();
    assert!(c.notifies_skipped() >= CYCLES, "{} torques without notify", c.notifies_skipped());
    assert_eq!(allocs, 0, "busy/busy controller allocated {allocs} times");
}

#[test]
fn plant_real_time_tick_allocates_nothing() {
    let names = unique_names("plant-rt");
    let ctrl = spawn_controller(&names, WaitMode::Event);
    let mut p = PlantEndpoint::create(&names, &config(WaitMode::Event)).unwrap();
    p.wait_for_controller(WAIT).unwrap();
    let mut polls = 0;
    for k in 0..WARMUP {
        plant_rt_tick(&mut p, k, false, &mut polls);
    }
    polls = 0;
    let (_, allocs) = measure(|| {
        for k in WARMUP..WARMUP + CYCLES {
            plant_rt_tick(&mut p, k, k + 1 == WARMUP + CYCLES, &mut polls);
        }
    });
    ctrl.join().unwrap();
    eprintln!("plant real-time tick: {CYCLES} ticks, {polls} polls, {allocs} allocations");
    assert!(polls >= CYCLES);
    assert_eq!(allocs, 0, "plant tick allocated {allocs} times in {CYCLES} ticks");
}

#[test]
fn plant_lockstep_cycle_allocates_nothing() {
    for mode in [WaitMode::Event, WaitMode::BusyPoll, WaitMode::WakeAhead { spin_ns: 20_000 }] {
        let names = unique_names("plant-lockstep");
        let ctrl = spawn_controller(&names, mode);
        let mut p = PlantEndpoint::create(&names, &config(mode)).unwrap();
        p.wait_for_controller(WAIT).unwrap();
        for k in 0..WARMUP {
            plant_lockstep_cycle(&mut p, k, false);
        }
        let (_, allocs) = measure(|| {
            for k in WARMUP..WARMUP + CYCLES {
                plant_lockstep_cycle(&mut p, k, k + 1 == WARMUP + CYCLES);
            }
        });
        ctrl.join().unwrap();
        eprintln!("plant lockstep ({mode:?}): {CYCLES} cycles, {allocs} allocations");
        assert_eq!(allocs, 0, "plant lockstep ({mode:?}) allocated {allocs} times");
    }
}

/// Measures single iceoryx2 calls (raw API, one thread) for a service flavour; returns
/// `(call, allocations per N calls, used on the endpoints' hot path)`.
fn survey<S: iceoryx2::service::Service>(tag: &str) -> Vec<(&'static str, u64, bool)>
where
    iceoryx2::port::listener::Listener<S>: iceoryx2::prelude::SynchronousMultiplexing,
{
    use iceoryx2::prelude::*;
    rbfst_ipc::transport::init_iceoryx_logging(LogLevel::Error);
    let names = unique_names(tag);
    let node = NodeBuilder::new().config(rbfst_ipc::ipc_files::ipc_config().unwrap()).signal_handling_mode(SignalHandlingMode::Disabled).create::<S>().unwrap();
    let pubsub = node.service_builder(&ServiceName::new(&format!("{}/raw", names.prefix())).unwrap()).publish_subscribe::<StateSample>().open_or_create().unwrap();
    let event = node.service_builder(&ServiceName::new(&format!("{}/raw/event", names.prefix())).unwrap()).event().open_or_create().unwrap();
    let publisher = pubsub.publisher_builder().create().unwrap();
    let subscriber = pubsub.subscriber_builder().create().unwrap();
    let notifier = event.notifier_builder().create().unwrap();
    let listener = event.listener_builder().create().unwrap();
    let waitset = WaitSetBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<S>().unwrap();
    let _guard = waitset.attach_notification(&listener).unwrap();

    let send_one = || {
        let mut s = publisher.loan_uninit().unwrap();
        s.payload_mut().write(StateSample::zeroed());
        unsafe { s.assume_init() }.send().unwrap();
    };
    // Warm up: connect every port once.
    for _ in 0..10 {
        send_one();
        notifier.notify().unwrap();
        while subscriber.receive().unwrap().is_some() {}
        listener.try_wait(|_| {}).unwrap();
    }

    let mut rows: Vec<(&'static str, u64, bool)> = Vec::new();
    let mut row = |name: &'static str, used_on_hot_path: bool, f: &mut dyn FnMut()| {
        let (_, a) = measure(|| {
            for _ in 0..SURVEY_N {
                f();
            }
        });
        rows.push((name, a, used_on_hot_path));
    };

    row("Publisher::loan_uninit + drop", true, &mut || {
        drop(black_box(publisher.loan_uninit().unwrap()));
    });
    row("loan_uninit + write + SampleMut::send", true, &mut || send_one());
    row("Publisher::send_copy", false, &mut || {
        publisher.send_copy(StateSample::zeroed()).unwrap();
    });
    row("Subscriber::receive (sample) + drop", true, &mut || {
        unmeasured(send_one);
        drop(black_box(subscriber.receive().unwrap().unwrap()));
    });
    row("Subscriber::receive (empty)", true, &mut || {
        black_box(subscriber.receive().unwrap().is_none());
    });
    row("Notifier::notify", true, &mut || {
        notifier.notify().unwrap();
    });
    row("Listener::try_wait", false, &mut || {
        notifier.notify().unwrap();
        listener.try_wait(|_| {}).unwrap();
    });
    row("Listener::timed_wait (event pending)", true, &mut || {
        notifier.notify().unwrap();
        listener.timed_wait(|_| {}, Duration::from_secs(1)).unwrap();
    });
    row("Listener::timed_wait (times out, 10 us)", true, &mut || {
        listener.timed_wait(|_| {}, Duration::from_micros(10)).unwrap();
    });
    row("Listener::blocking_wait (event pending)", false, &mut || {
        notifier.notify().unwrap();
        listener.blocking_wait(|_| {}).unwrap();
    });
    row("dynamic_config().number_of_publishers", true, &mut || {
        black_box(pubsub.dynamic_config().number_of_publishers());
    });
    row("WaitSet::wait_and_process_once_with_timeout", false, &mut || {
        notifier.notify().unwrap();
        waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    listener.try_wait(|_| {}).unwrap();
                    CallbackProgression::Continue
                },
                Duration::from_secs(1),
            )
            .unwrap();
    });
    row("std::time::Instant::now + monotonic_ns", true, &mut || {
        black_box(std::time::Instant::now());
        black_box(monotonic_ns());
    });
    rows
}

const SURVEY_N: u64 = 200;

/// Prints which iceoryx2 calls allocate, for the stock `ipc::Service` and for the endpoints'
/// `RtIpc` (`--nocapture` to see the table). Asserts zero for every call the endpoints use on
/// the hot path with `RtIpc`; for `ipc::Service` it only reports (its loan allocates, as does
/// the `WaitSet` wait in both, SPEC §5).
#[test]
fn survey_of_iceoryx2_calls() {
    let stock = survey::<iceoryx2::service::ipc::Service>("survey-ipc");
    let rt = survey::<rbfst_ipc::transport::RtIpc>("survey-rtipc");
    eprintln!("allocations per {SURVEY_N} calls after warm-up:   ipc::Service   RtIpc");
    for ((name, a_stock, _), (_, a_rt, _)) in stock.iter().zip(&rt) {
        eprintln!("  {name:<46} {a_stock:>8} {a_rt:>8}");
    }
    for (name, a, hot) in &rt {
        if *hot {
            assert_eq!(*a, 0, "RtIpc: {name} allocated {a} times in {SURVEY_N} calls");
        }
    }
}

/// Wake-ahead's late timer (issue 22), both sides measured: the controller says it spins for
/// the next state but sleeps in `sleep_until_or_state`; the plant sends each state without the
/// notify (after a 200 µs pause, so that the controller is asleep by then), spins its window,
/// then notifies late, which wakes the controller.
#[test]
fn late_notify_and_the_interruptible_sleep_allocate_nothing() {
    const N: u64 = 1000;
    let names = unique_names("late");
    let cn = names.clone();
    let mode = WaitMode::WakeAhead { spin_ns: 20_000 };
    let ctrl = std::thread::spawn(move || {
        let mut c = ControllerEndpoint::create(&cn, &config(mode)).unwrap();
        c.wait_for_plant(WAIT).unwrap();
        let cycle = |c: &mut ControllerEndpoint| {
            c.set_spin_until(Some(monotonic_ns() + 50_000_000));
            c.sleep_until_or_state(monotonic_ns() + 5_000_000_000).unwrap();
            controller_cycle(c)
        };
        for _ in 0..WARMUP {
            assert!(!cycle(&mut c));
        }
        measure(|| {
            for _ in 0..N {
                if cycle(&mut c) {
                    break;
                }
            }
        })
        .1
    });
    let mut p = PlantEndpoint::create(&names, &config(mode)).unwrap();
    p.wait_for_controller(WAIT).unwrap();
    let cycle = |p: &mut PlantEndpoint, k: u64, last: bool| {
        std::thread::sleep(Duration::from_micros(200));
        plant_lockstep_cycle(p, k, last);
    };
    for k in 0..WARMUP {
        cycle(&mut p, k, false);
    }
    let before = p.late_notifies();
    let (_, allocs) = measure(|| {
        for k in WARMUP..WARMUP + N {
            cycle(&mut p, k, k + 1 == WARMUP + N);
        }
    });
    assert_eq!(ctrl.join().unwrap(), 0, "the controller's interruptible sleep and cycle allocated");
    assert_eq!(allocs, 0, "the plant's late-notify path allocated {allocs} times");
    let late = p.late_notifies() - before;
    assert!(late * 2 >= N, "{late} of {N} states notified late: the path under test ran");
}
