//! The controller process's real loop (receive, step, loan, write, send, statistics push)
//! allocates nothing after start-up: a counting global allocator over thousands of real
//! iceoryx2 cycles against a plant thread, with a negative control proving the counter
//! catches an allocation.

use rbfst_controller::{ControllerKind, Gains, JointController, Quintic, Trajectory};
use rbfst_controller_process::{control_loop, CycleRecord, LoopCounters, LoopExit, LoopOptions, LoopState};
use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use rbfst_ipc::wake::WakeAheadParams;
use rbfst_scenario::scenario::build_controller;
use rbfst_test_support::alloc::{measure, CountingAlloc};
use rbfst_wire::samples::state_flags;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn prefix(tag: &str) -> String {
    format!("noalloc_{tag}_{}", std::process::id())
}

/// A plant thread: lockstep-publishes `n` states and answers nothing but reading torques.
/// Inside the measured section it also drives the loop's fault paths: 100 states flagged
/// SAFE_STATE off the trajectory (frozen integrators, rejoin blends), a NaN state, an
/// out-of-range state, and a 40 ms silence (gap report with the integrator state).
fn plant_thread(names: ServiceNames, n: u64, mode: WaitMode, pace_ns: Option<u64>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let cfg = EndpointConfig { wait_mode: mode, ..EndpointConfig::default() };
        let mut ep = PlantEndpoint::create(&names, &cfg).unwrap();
        ep.wait_for_controller(Duration::from_secs(20)).unwrap();
        let q = Quintic::<f64>::paper();
        let mut answered = 0;
        let start = rbfst_ipc::rt::now_ns() + 1_000_000;
        for k in 0..n {
            // Paced on absolute deadlines (wake-ahead): the controller's schedule has a grid.
            if let Some(p) = pace_ns {
                rbfst_ipc::rt::sleep_until_ns(start + k * p);
            }
            let r = q.sample(k as f64 * 1e-3);
            let (mut qs, qds): ([f64; 6], [f64; 6]) = (r.q.into(), r.qd.into());
            let mut flags = 0;
            match k {
                1000..1100 => {
                    qs[1] += 0.05;
                    flags = state_flags::SAFE_STATE;
                }
                2000 => qs[1] = f64::NAN,
                2500 => qs[2] += 10.0,
                3000 => std::thread::sleep(Duration::from_millis(40)),
                _ => {}
            }
            let stamp = ep.publish_state(k, 1_000_000, &qs, &qds, flags).unwrap();
            if let Ok(Some(t)) = ep.wait_torque(stamp.seq, Duration::from_secs(5)) {
                if t.header.seq == stamp.seq {
                    answered += 1;
                }
            }
        }
        ep.publish_state(n, 1_000_000, &[0.0; 6], &[0.0; 6], state_flags::END_OF_RUN).unwrap();
        answered
    })
}

fn run_case(tag: &str, mode: WaitMode) {
    run_case_with(tag, mode, None);
}

/// `wake`: the controller's wake-ahead schedule; the plant thread then ticks on its period.
fn run_case_with(tag: &str, mode: WaitMode, wake: Option<WakeAheadParams>) {
    let names = ServiceNames::new(&prefix(tag)).unwrap();
    let traj = Quintic::<f64>::paper();
    let mut ctrl = build_controller(ControllerKind::RbfStsmc, &rbfst_controller::Model::ur10(), &Gains::default(), &traj, 1e-3).unwrap();
    let cfg = EndpointConfig { wait_mode: mode, ..EndpointConfig::default() };
    let mut ep = ControllerEndpoint::create(&names, &cfg).unwrap();
    let (warm, measured) = (200u64, 5000u64);
    let plant = plant_thread(names.clone(), warm + measured, mode, wake.map(|w| w.period_ns));
    ep.wait_for_plant(Duration::from_secs(20)).unwrap();
    let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRecord>::new(1 << 14);
    let stop = AtomicBool::new(false);
    let mut counters = LoopCounters::default();
    let mut ls = LoopState::default();
    let opt = LoopOptions { wake, ..LoopOptions::default() };
    // Start-up: first connections, activation (allowed to allocate).
    let exit = control_loop(&mut ep, &mut ctrl, &traj, &mut prod, &mut counters, &stop, Some(warm), &mut ls, &opt);
    assert_eq!(exit, LoopExit::Cycles);
    while cons.pop().is_ok() {}
    let (wakes0, calibrated0) = (counters.timed_wakes, ls.wake.timer_p999_ns().is_some());
    let (exit, allocs) = measure(|| control_loop(&mut ep, &mut ctrl, &traj, &mut prod, &mut counters, &stop, Some(measured), &mut ls, &opt));
    assert_eq!(exit, LoopExit::Cycles);
    assert_eq!(counters.cycles, warm + measured);
    // The fault paths ran inside the measured section.
    assert_eq!(counters.frozen_cycles, 100);
    assert!(counters.rejoins >= 100, "rejoins {}", counters.rejoins);
    assert_eq!((counters.nonfinite_states, counters.out_of_range_states), (1, 1));
    assert!(counters.gaps >= 1, "the 40 ms silence is a gap (a loaded machine may add more): {counters:?}");
    assert_eq!(allocs, 0, "the controller loop allocated {allocs} times in {measured} cycles ({tag})");
    if let Some(w) = &wake {
        // The timed wakes ran inside the measured section, and the LEAD was chosen there.
        // (On a loaded machine the 200 µs plant thread falls behind its grid at times: no
        // sleep then.)
        assert!(counters.timed_wakes - wakes0 >= 20, "{counters:?}");
        assert!(calibrated0 || ls.wake.timer_p999_ns().is_some(), "the lateness measurement ended");
        assert!(ls.wake.lead_ns(w) >= rbfst_ipc::wake::LEAD_MIN_NS);
    }
    // The END_OF_RUN sample ends the loop.
    let exit = control_loop(&mut ep, &mut ctrl, &traj, &mut prod, &mut counters, &stop, None, &mut ls, &opt);
    assert_eq!(exit, LoopExit::EndOfRun);
    assert_eq!(plant.join().unwrap(), warm + measured, "every state answered");
    assert!(ctrl.deactivate().tau.iter().all(|x| *x == 0.0));
}

#[test]
fn controller_loop_allocates_nothing_event_wait() {
    run_case("event", WaitMode::Event);
}

#[test]
fn controller_loop_allocates_nothing_busy_poll() {
    run_case("busy", WaitMode::BusyPoll);
}

#[test]
fn controller_loop_allocates_nothing_wake_ahead() {
    // 1 ms ticks, the loop's rate (5200 in about 5 s; at 200 µs a plant thread on a loaded
    // 2-CPU machine fell behind its grid, and a state already due is not slept for: 5 timed
    // wakes in CI instead of 20); the LEAD is measured over the first 20 wakes (20 ms of
    // ticks), in the measured section.
    let wake = WakeAheadParams { calibrate_ns: 20_000_000, ..WakeAheadParams::new(1_000_000, None) };
    run_case_with("wake", WaitMode::WakeAhead { spin_ns: 100_000 }, Some(wake));
}

/// Negative control: the counter sees an allocation made inside a measured section.
#[test]
fn counter_catches_an_allocation() {
    let (_, n) = measure(|| std::hint::black_box(Box::new([0u8; 64])));
    assert!(n >= 1, "the counting allocator missed a Box::new");
    let (_, n) = measure(|| std::hint::black_box(vec![1u64; 3]).len());
    assert!(n >= 1);
}
