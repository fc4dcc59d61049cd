//! The controller process's real-time loop: wait for a state sample, step the core, publish
//! the torque with its compute time, hand a small record to the non-real-time statistics
//! thread through a lock-free SPSC queue. After start-up the loop allocates nothing (tested
//! in tests/noalloc.rs with a counting global allocator).

use rbfst_controller::controller::flags as core_flags;
use rbfst_controller::{JointController, JointVec, State, Trajectory};
use rbfst_shared::samples::{state_flags, torque_flags};
use rbfst_shared::scenario::tick_time_s;
use rbfst_shared::transport::{monotonic_ns, ControllerEndpoint, TransportError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// One cycle, as the statistics thread sees it.
#[derive(Clone, Copy, Debug, Default)]
pub struct CycleRecord {
    /// seq of the state answered.
    pub seq: u64,
    /// Plant tick of that state.
    pub tick: u64,
    /// Compute time (state received → torque written), ns.
    pub compute_ns: u64,
    /// Wake-up latency: state stamp → controller awake, ns.
    pub wake_ns: u64,
    /// Torque sample flags.
    pub flags: u32,
    /// The plant has been silent for one wait timeout (no state): a stale period.
    pub stale: bool,
}

/// Why the loop returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoopExit {
    /// The plant sent END_OF_RUN.
    EndOfRun,
    /// `max_cycles` reached.
    Cycles,
    /// The stop flag was set (signal).
    Stopped,
}

/// Counters the loop keeps itself (plain integers: no allocation).
#[derive(Clone, Copy, Debug, Default)]
pub struct LoopCounters {
    /// States answered.
    pub cycles: u64,
    /// Non-finite states answered with the safe torque.
    pub nonfinite_states: u64,
    /// Out-of-range states answered with the safe torque.
    pub out_of_range_states: u64,
    /// Wait timeouts without a state.
    pub stale_periods: u64,
    /// Transport errors (receive, loan, send).
    pub transport_errors: u64,
    /// Records dropped because the statistics queue was full.
    pub records_dropped: u64,
}

/// Maps the core's report flags to the torque sample's flags.
fn sample_flags(f: u32) -> u32 {
    let mut out = 0;
    if f & core_flags::FAULT_NONFINITE_STATE != 0 {
        out |= torque_flags::FAULT_NONFINITE_STATE;
    }
    if f & core_flags::FAULT_OUT_OF_RANGE != 0 {
        out |= torque_flags::FAULT_OUT_OF_RANGE;
    }
    if f & (core_flags::FAULT_NONFINITE_TORQUE | core_flags::FAULT_NONFINITE_REFERENCE) != 0 {
        out |= torque_flags::FAULT_NONFINITE_OUTPUT;
    }
    if f & core_flags::SATURATED != 0 {
        out |= torque_flags::SATURATED;
    }
    if f & core_flags::SAFE_TORQUE != 0 {
        out |= torque_flags::SAFE_TORQUE;
    }
    out
}

/// The real-time loop. Runs until END_OF_RUN, `stop`, or `max_cycles` answered states.
/// Real-time safe after its first cycle: no allocation, no lock, no I/O other than the
/// iceoryx2 wait for the next sample; statistics go through `stats` (wait-free push).
///
/// The controller is activated on the first state it sees (and again after a gap of more
/// than `reactivate_after` without states: a new plant, bumpless from the measured state);
/// the simulated time of a state is `tick * period`, never the wall clock.
pub fn control_loop<C: JointController<f64>, T: Trajectory<f64> + ?Sized>(
    ep: &mut ControllerEndpoint,
    ctrl: &mut C,
    traj: &T,
    stats: &mut rtrb::Producer<CycleRecord>,
    counters: &mut LoopCounters,
    stop: &AtomicBool,
    max_cycles: Option<u64>,
    active: &mut bool,
) -> LoopExit {
    let mut done = 0u64;
    let mut silent_ns = 0u64;
    const WAIT: Duration = Duration::from_millis(50);
    loop {
        if stop.load(Ordering::Relaxed) {
            return LoopExit::Stopped;
        }
        if max_cycles.is_some_and(|m| done >= m) {
            return LoopExit::Cycles;
        }
        let sample = match ep.wait_state(WAIT) {
            Ok(Some(s)) => s,
            Ok(None) => {
                counters.stale_periods += 1;
                silent_ns += WAIT.as_nanos() as u64;
                // Plant silent: the integrators stay frozen (no step, no wind-up); after a
                // long silence, the next plant re-activates the controller from its state.
                if silent_ns >= 500_000_000 {
                    *active = false;
                }
                if stats.push(CycleRecord { stale: true, ..CycleRecord::default() }).is_err() {
                    counters.records_dropped += 1;
                }
                continue;
            }
            Err(TransportError::Interrupted { .. }) => continue,
            Err(_) => {
                counters.transport_errors += 1;
                continue;
            }
        };
        silent_ns = 0;
        let t0 = monotonic_ns();
        if sample.flags & state_flags::END_OF_RUN != 0 {
            return LoopExit::EndOfRun;
        }
        let t = tick_time_s(sample.tick, sample.period_ns);
        let state = State { q: JointVec::from(sample.q), qd: JointVec::from(sample.qd) };
        if !*active {
            ctrl.activate(t, &state);
            *active = true;
        }
        let reference = traj.sample(t);
        let out = ctrl.step(t, &state, &reference);
        let flags = sample_flags(out.report.flags);
        if flags & torque_flags::FAULT_NONFINITE_STATE != 0 {
            counters.nonfinite_states += 1;
        }
        if flags & torque_flags::FAULT_OUT_OF_RANGE != 0 {
            counters.out_of_range_states += 1;
        }
        let tau: [f64; 6] = out.tau.into();
        let s: [f64; 6] = out.report.s.into();
        let compute_ns = monotonic_ns().saturating_sub(t0);
        if ep.publish_torque_report(&sample.header, &tau, &s, out.report.weight_norm, flags, compute_ns).is_err() {
            counters.transport_errors += 1;
        }
        counters.cycles += 1;
        done += 1;
        let rec = CycleRecord { seq: sample.header.seq, tick: sample.tick, compute_ns, wake_ns: t0.saturating_sub(sample.header.t_ns), flags, stale: false };
        if stats.push(rec).is_err() {
            counters.records_dropped += 1;
        }
    }
}
