//! The plant's loop against a controller whose answers come late, over real iceoryx2
//! endpoints: an answer that arrives after the plant's answer window but before the next tick
//! is applied (no miss), and an answer held back until the next state is there costs exactly
//! one miss, not also the prompt answer to that next state. Found in a 1 kHz wake-ahead run
//! (docs/latency.md, session 17), where every such late answer cost two misses.
//!
//! The plant is preempted for 5 ms right after it publishes the state that follows a late
//! answer (the link below pauses there), so the controller's prompt answer to that state is
//! always in the plant's inbox before the plant looks again: the order that lost answers.

use rbfst_controller::dynamics::gravity;
use rbfst_controller::{JointVec, Model, Workspace};
use rbfst_ipc::transport::{ControllerEndpoint, EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use rbfst_ipc::transport::{PublishError, ReceiveError, StateStamp};
use rbfst_plant::Plant;
use rbfst_plant_process::link::PlantLink;
use rbfst_plant_process::rt::{plant_loop, LoopSettings, TickRecord};
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_wire::samples::{state_flags, TorqueSample};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// 20 ms: the late answers below come 3 ms before the next tick, so a loaded machine does not
/// turn them into misses.
const PERIOD_NS: u64 = 20_000_000;
/// Answered at 85 % of the period: after the plant's window (80 %), before the next tick.
const AFTER_WINDOW: [u64; 2] = [5, 15];
/// Held until the next state is there, then answered together with it.
const HELD: [u64; 2] = [10, 20];

/// The real endpoint, paused for 5 ms after publishing the state of a tick right after a
/// late answer (as a plant preempted there).
struct PreemptedAfterPublish(PlantEndpoint);

impl PlantLink for PreemptedAfterPublish {
    type PublishError = PublishError;
    type ReceiveError = ReceiveError;
    fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; 6], qd: &[f64; 6], flags: u32) -> Result<StateStamp, PublishError> {
        let s = self.0.publish_state(tick, period_ns, q, qd, flags);
        if tick > 0 && (AFTER_WINDOW.contains(&(tick - 1)) || HELD.contains(&(tick - 1))) {
            std::thread::sleep(Duration::from_millis(5));
        }
        s
    }
    fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, ReceiveError> {
        self.0.wait_torque(min_seq, timeout)
    }
    fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, ReceiveError> {
        self.0.try_recv_latest_torque()
    }
}

fn now_ns() -> u64 {
    rbfst_ipc::transport::monotonic_ns()
}

/// A busy-polling controller answering every state with the nominal gravity torque at once,
/// except the states of [`AFTER_WINDOW`] and [`HELD`].
fn controller(names: ServiceNames) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut ep = ControllerEndpoint::create(&names, &EndpointConfig { wait_mode: WaitMode::BusyPoll, ..EndpointConfig::default() }).unwrap();
        ep.wait_for_plant(Duration::from_secs(20)).unwrap();
        let (model, mut ws) = (Model::<f64>::ur10(), Workspace::new());
        let mut tau = |q: [f64; 6]| -> [f64; 6] { gravity(&model, &mut ws, &JointVec::from(q)).into() };
        let mut held = None;
        loop {
            let Some(s) = ep.wait_state(Duration::from_secs(10)).unwrap() else { panic!("no state for 10 s") };
            if s.flags & state_flags::END_OF_RUN != 0 {
                return;
            }
            if let Some((h, q)) = held.take() {
                ep.publish_torque(&h, &tau(q), 0, 1000).unwrap();
            }
            if HELD.contains(&s.tick) {
                held = Some((s.header, s.q));
                continue;
            }
            if AFTER_WINDOW.contains(&s.tick) {
                while now_ns() < s.header.t_ns + PERIOD_NS * 85 / 100 {
                    core::hint::spin_loop();
                }
            }
            ep.publish_torque(&s.header, &tau(s.q), 0, 1000).unwrap();
        }
    })
}

#[test]
fn a_late_answer_is_applied_and_a_held_one_costs_one_miss() {
    let names = ServiceNames::new(&format!("late_answer_{}", std::process::id())).unwrap();
    let ctrl = controller(names.clone());
    let mode = WaitMode::WakeAhead { spin_ns: rbfst_ipc::wake::plant_spin_ns(PERIOD_NS) };
    let ep = PlantEndpoint::create(&names, &EndpointConfig { wait_mode: mode, ..EndpointConfig::default() }).unwrap();
    ep.wait_for_controller(Duration::from_secs(20)).unwrap();
    let traj = DesiredTrajectory::from_name("quintic").unwrap();
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(rbfst_scenario::plant_config::PlantConfig::default(), traj.start());
    let (mut prod, mut cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 10);
    let set = LoopSettings { period_ns: PERIOD_NS, last_tick: 30, lockstep: false, miss_limit: 10, lockstep_timeout_s: 10.0, injections: Vec::new(), watch: None };
    let mut link = PreemptedAfterPublish(ep);
    let outcome = plant_loop(&mut link, &mut plant, &set, &mut prod, &AtomicBool::new(false));
    ctrl.join().unwrap();
    assert_eq!(outcome.ticks, 31);
    assert!(outcome.protective_stop.is_none() && outcome.safe_stops == 0, "{outcome:?}");
    let records: Vec<TickRecord> = std::iter::from_fn(|| cons.pop().ok()).collect();
    let missed: Vec<u64> = records.iter().filter(|r| r.missed).map(|r| r.tick).collect();
    let late: Vec<u64> = records.iter().filter(|r| r.late_answer).map(|r| r.tick).collect();
    // A miss is recorded at the tick after the unanswered state.
    assert_eq!(missed, HELD.map(|k| k + 1), "misses: {outcome:?}");
    assert_eq!(outcome.misses, 2);
    // The answers after the window were applied at the next tick, recorded as late answers.
    assert_eq!(late, AFTER_WINDOW);
}
