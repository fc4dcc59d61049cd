//! The controller process's real-time loop: wait for a state sample, step the core, publish
//! the torque with its compute time, hand a small record to the non-real-time statistics
//! thread through a lock-free SPSC queue. After start-up the loop allocates nothing (tested
//! in tests/noalloc.rs with a counting global allocator).
//!
//! Faults (issue 6):
//! - **Plant silent** (killed, stale): after `gap_ns` without a state (the core's `dt_max`,
//!   20 ms by default) the loop reports a gap with the frozen integrators (v, ||W||_F, sum of
//!   W). Nothing is stepped meanwhile, and the first state after the gap is more than `dt_max`
//!   of simulated time away (or earlier: a new plant starts at tick 0), so the core skips the
//!   integration: v and W resume exactly as they were (no wind-up). A new plant under the same
//!   prefix (another pid) is simply answered.
//! - **Plant in its safe state** (state flag `SAFE_STATE`: our torques are ignored): the core
//!   is stepped with the time of the last normal state (dt = 0: integration skipped, no
//!   wind-up), and the reference restarts from the measured state each tick ([`Rejoin`]), so
//!   the answer that brings the plant out of its safe state is the hold torque.
//! - **(Re)activation off the trajectory** (a restarted controller, a plant that comes back
//!   elsewhere: some |s_i| above `rejoin_above_s`, 0.1 rad/s by default, three times what
//!   tracking sees): the reference is a quintic [`Rejoin`] blend from the measured state onto the
//!   trajectory, as short as an acceleration of `rejoin_acc` allows (at most `rejoin_s`),
//!   starting with zero acceleration: with v = 0 and W = 0 the
//!   first torque is `M0 * 0 + C0 qd + G0`, the torque that holds the measured motion.
//! - **Non-finite or out-of-range state**: the core answers the safe torque (0) with a fault
//!   flag; counted here.
// User input reaches these paths: no unwrap outside tests (issue 23); an invariant the code
// itself keeps says so with `expect`.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

use rbfst_controller::controller::flags as core_flags;
use rbfst_controller::{JointController, JointVec, Reference, SlidingModeController, State, Trajectory, NJ};
use rbfst_ipc::peer::PeerWatch;
use rbfst_ipc::transport::{monotonic_ns, AnswerReport, ControllerEndpoint, ReceiveError};
use rbfst_ipc::wake::{WakeAheadParams, WakeAheadState};
use rbfst_scenario::scenario::tick_time_s;
use rbfst_wire::samples::{state_flags, torque_flags, StateSample};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// What a record is about.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RecordKind {
    /// A state answered.
    #[default]
    Cycle,
    /// A wait timeout without a state.
    Stale,
    /// The plant has been silent for `gap_ns`: the integrators are frozen from here.
    GapStart,
}

/// One cycle (or event), as the statistics thread sees it.
#[derive(Clone, Copy, Debug, Default)]
pub struct CycleRecord {
    /// What this record is.
    pub kind: RecordKind,
    /// seq of the state answered.
    pub seq: u64,
    /// Plant tick of that state (GapStart: the last tick answered).
    pub tick: u64,
    /// Compute time (state received → torque written), ns.
    pub compute_ns: u64,
    /// Wake-up latency: state stamp → controller awake, ns.
    pub wake_ns: u64,
    /// Torque sample flags.
    pub flags: u32,
    /// The plant's process id (from the state sample).
    pub plant_pid: u32,
    /// ||W||_F reported with the torque (GapStart: the last one before the gap).
    pub weight_norm: f64,
    /// Filled on GapStart and on the first cycle after a gap (as it resumes, before that
    /// cycle's step): the super-twisting integral v.
    pub v: [f64; NJ],
    /// ... and the sum of the entries of W (a fingerprint of the weights).
    pub weight_sum: f64,
    /// First cycle after a gap.
    pub gap_end: bool,
    /// ... and its step integrated (the states were at most dt_max apart in simulated time:
    /// the plant had stalled, not skipped time); `weight_norm` is after that step.
    pub integrated: bool,
    /// ... after this much silence, ns.
    pub silent_ns: u64,
    /// The state came from another plant process than the previous one.
    pub new_plant: bool,
    /// GapStart: the plant's process has exited.
    pub plant_dead: bool,
    /// The controller was activated on this state (first state seen).
    pub activated: bool,
    /// A rejoin blend started at this state.
    pub rejoined: bool,
    /// ... lasting this long, s.
    pub rejoin_s: f64,
    /// The state carries the plant's SAFE_STATE flag (integrators frozen).
    pub plant_safe: bool,
    /// The torque answered.
    pub tau: [f64; NJ],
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
    /// Gaps: the plant silent for at least `gap_ns`.
    pub gaps: u64,
    /// States from a new plant process (after the first).
    pub plant_restarts: u64,
    /// States answered while the plant was in its safe state (integrators frozen).
    pub frozen_cycles: u64,
    /// Rejoin blends started.
    pub rejoins: u64,
    /// Transport errors (receive, loan, send).
    pub transport_errors: u64,
    /// Records dropped because the statistics queue was full.
    pub records_dropped: u64,
    /// Wake-ahead: timed sleeps (to LEAD before the state was due, or until its late notify).
    pub timed_wakes: u64,
    /// Wake-ahead: timed wakes after which the spin budget ran out before the state came (the
    /// wait fell back to the event).
    pub late_wakes: u64,
}

/// Options of [`control_loop`].
#[derive(Clone, Copy, Debug)]
pub struct LoopOptions<'a> {
    /// Silence after which a gap is reported, ns (the core's `dt_max`).
    pub gap_ns: u64,
    /// Longest rejoin blend, s.
    pub rejoin_s: f64,
    /// Acceleration the rejoin blend is sized for, rad/s^2: an offset is removed as fast as
    /// that allows (at least [`Rejoin::MIN_S`], at most `rejoin_s`).
    pub rejoin_acc: f64,
    /// On activation and after a gap, rejoin only when some |s_i| of eq. (4) exceeds this,
    /// rad/s (a plant that is off the trajectory; one still on it is simply tracked).
    pub rejoin_above_s: f64,
    /// Lambda of eq. (4), for that test, 1/s.
    pub lambda: [f64; NJ],
    /// Liveness of the plant's process, for the gap report.
    pub watch: Option<&'a PeerWatch>,
    /// `--wait wake-ahead`: the schedule's parameters (the endpoint is in
    /// `WaitMode::WakeAhead`); `None`: wait as the endpoint's mode says from the start.
    pub wake: Option<WakeAheadParams>,
}

impl Default for LoopOptions<'_> {
    fn default() -> Self {
        LoopOptions { gap_ns: 20_000_000, rejoin_s: 1.0, rejoin_acc: 2.0, rejoin_above_s: 0.1, lambda: rbfst_controller::Gains::default().lambda, watch: None, wake: None }
    }
}

/// Read access to the integrator states, for the gap reports. Not on the per-cycle path.
pub trait Integrators {
    /// The super-twisting integral v, and the sum of the entries of W.
    fn integrator_state(&self) -> ([f64; NJ], f64);
}

impl<const N: usize, K: rbfst_controller::Kernels<f64>> Integrators for SlidingModeController<f64, N, K> {
    fn integrator_state(&self) -> ([f64; NJ], f64) {
        let w = self.weights();
        ((*self.v()).into(), (0..N).map(|i| w.row(i).iter().sum::<f64>()).sum())
    }
}

/// A quintic blend per joint from the measured state (q0, qd0, zero acceleration) at `t0`
/// onto the trajectory's (q, qd, qdd) at `t1 = t0 + T`; after `t1` the trajectory itself.
/// Construction and [`Rejoin::sample`] are real-time safe (a few dozen flops).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rejoin {
    /// Start of the blend, s.
    pub t0: f64,
    /// End of the blend, s.
    pub t1: f64,
    c: [[f64; 6]; NJ],
}

impl Rejoin {
    /// Shortest blend, s.
    pub const MIN_S: f64 = 0.05;

    /// How long a blend from `state` onto the trajectory (`desired` now) takes at about `acc`
    /// rad/s^2: per joint, sqrt(6 |e| / acc) for the position offset (a rest-to-rest quintic
    /// peaks at 5.77 |e| / T^2) and 1.5 |ed| / acc for the velocity offset; the longest joint,
    /// clamped to [`Rejoin::MIN_S`, `max_s`]. Real-time safe.
    pub fn duration(state: &State<f64>, desired: &Reference<f64>, acc: f64, max_s: f64) -> f64 {
        let mut tt: f64 = Self::MIN_S;
        for j in 0..NJ {
            let (e, ed) = ((state.q[j] - desired.q[j]).abs(), (state.qd[j] - desired.qd[j]).abs());
            tt = tt.max((6.0 * e / acc).sqrt()).max(1.5 * ed / acc);
        }
        if tt.is_finite() {
            tt.min(max_s.max(Self::MIN_S))
        } else {
            max_s
        }
    }

    /// The blend from `state` at `t0` onto `target` (the trajectory at `t0 + duration`).
    pub fn new(t0: f64, state: &State<f64>, target: &Reference<f64>, duration: f64) -> Self {
        let tt = duration;
        let mut c = [[0.0; 6]; NJ];
        for j in 0..NJ {
            let (q0, v0, a0) = (state.q[j], state.qd[j], 0.0);
            let (q1, v1, a1) = (target.q[j], target.qd[j], target.qdd[j]);
            let (t2, t3) = (tt * tt, tt * tt * tt);
            c[j] = [
                q0,
                v0,
                a0 / 2.0,
                (20.0 * (q1 - q0) - (8.0 * v1 + 12.0 * v0) * tt - (3.0 * a0 - a1) * t2) / (2.0 * t3),
                (30.0 * (q0 - q1) + (14.0 * v1 + 16.0 * v0) * tt + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t3 * tt),
                (12.0 * (q1 - q0) - 6.0 * (v1 + v0) * tt + (a1 - a0) * t2) / (2.0 * t3 * t2),
            ];
        }
        Rejoin { t0, t1: t0 + tt, c }
    }

    /// The blend's reference at `t` (clamped to [t0, t1]). Real-time safe.
    pub fn sample(&self, t: f64) -> Reference<f64> {
        let tau = (t - self.t0).clamp(0.0, self.t1 - self.t0);
        let mut r = Reference::at_rest(JointVec::zeros());
        for j in 0..NJ {
            let c = &self.c[j];
            r.q[j] = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
            r.qd[j] = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
            r.qdd[j] = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
        }
        r
    }
}

/// The state is off the reference by more than `s_max`: some |s_i| = |ed_i + lambda_i e_i|
/// of eq. (4) above it. Normal tracking keeps |s| below about 0.03 rad/s.
fn off_reference(state: &State<f64>, r: &Reference<f64>, lambda: &[f64; NJ], s_max: f64) -> bool {
    (0..NJ).any(|i| ((state.qd[i] - r.qd[i]) + lambda[i] * (state.q[i] - r.q[i])).abs() > s_max)
}

/// State kept across calls of [`control_loop`] (the noalloc test calls it in slices).
#[derive(Clone, Copy, Debug, Default)]
pub struct LoopState {
    /// The controller has been activated.
    pub active: bool,
    /// The current rejoin blend, if any.
    pub rejoin: Option<Rejoin>,
    /// The time of the last state stepped normally (the core's clock while frozen), s.
    pub t_hold: f64,
    /// The plant's pid seen last.
    pub plant_pid: u32,
    /// In a gap (reported, not ended yet).
    pub in_gap: bool,
    /// Silence so far, ns.
    pub silent_ns: u64,
    /// When the last state arrived (CLOCK_MONOTONIC), ns.
    pub last_state_ns: u64,
    /// Last tick answered.
    pub last_tick: u64,
    /// ||W||_F reported last.
    pub last_weight_norm: f64,
    /// Wake-ahead: the plant's deadline grid, the timer lateness, the LEAD.
    pub wake: WakeAheadState,
}

/// The real-time loop. Runs until END_OF_RUN, `stop`, or `max_cycles` answered states.
/// Real-time safe after its first cycle: no allocation, no lock, no I/O other than the
/// iceoryx2 wait for the next sample; statistics go through `stats` (wait-free push).
///
/// The controller is activated on the first state it sees; the simulated time of a state is
/// `tick * period`, never the wall clock. See the module docs for the fault handling.
pub fn control_loop<C: JointController<f64> + Integrators, T: Trajectory<f64> + ?Sized>(
    ep: &mut ControllerEndpoint,
    ctrl: &mut C,
    traj: &T,
    stats: &mut rtrb::Producer<CycleRecord>,
    counters: &mut LoopCounters,
    stop: &AtomicBool,
    max_cycles: Option<u64>,
    ls: &mut LoopState,
    opt: &LoopOptions<'_>,
) -> LoopExit {
    let mut done = 0u64;
    const WAIT: Duration = Duration::from_millis(5);
    loop {
        if stop.load(Ordering::Relaxed) {
            return LoopExit::Stopped;
        }
        if max_cycles.is_some_and(|m| done >= m) {
            return LoopExit::Cycles;
        }
        let slept = opt.wake.is_some_and(|p| wake_ahead(ep, &p, ls));
        let fallbacks = ep.spin_fallbacks();
        let got = ep.wait_state(WAIT);
        if slept {
            counters.timed_wakes += 1;
            counters.late_wakes += ep.spin_fallbacks() - fallbacks;
        }
        let rec = match got {
            Ok(Some(sample)) => {
                let t0 = monotonic_ns();
                ls.last_state_ns = t0;
                if sample.flags & state_flags::END_OF_RUN != 0 {
                    return LoopExit::EndOfRun;
                }
                done += 1;
                if let Some(p) = &opt.wake {
                    ls.wake.observe(p, sample.tick, sample.header.t_ns, sample.sender_pid, sample.has(state_flags::LOCKSTEP));
                    // The torque tells the plant how long the next wait spins: the next state
                    // may then come without the notify.
                    ep.set_spin_until(ls.wake.next_wake_ns(p).map(|w| w + ls.wake.spin_ns(p)));
                }
                cycle(ep, ctrl, traj, counters, ls, opt, &sample, t0)
            }
            Ok(None) => silence(ctrl, counters, ls, opt),
            Err(ReceiveError::Interrupted { .. }) => continue,
            Err(_) => {
                counters.transport_errors += 1;
                continue;
            }
        };
        if stats.push(rec).is_err() {
            counters.records_dropped += 1;
        }
    }
}

/// Wake-ahead: sleeps until LEAD before the next state is due, or until the plant notifies
/// the state after all (its answer window passed while this side's timer was late:
/// `ControllerEndpoint::sleep_until_or_state`), and sets the spin budget of the wait that
/// follows. The timer's lateness is measured on the wakes that were the timer's. False (no
/// sleep) before the first state, in lockstep, or when the wake time has passed. Real-time
/// safe: the sleep is the loop's timed wait.
fn wake_ahead(ep: &mut ControllerEndpoint, p: &WakeAheadParams, ls: &mut LoopState) -> bool {
    let Some(target) = ls.wake.next_wake_ns(p) else { return false };
    ep.set_spin_ns(ls.wake.spin_ns(p));
    if target <= monotonic_ns() {
        return false;
    }
    if let Ok(true) = ep.sleep_until_or_state(target) {
        ls.wake.woke(p, target, monotonic_ns());
    }
    true
}

/// A wait that timed out: counts a stale period and, once the silence reaches `gap_ns`
/// after activation, reports the gap (nothing is stepped, v and W stay as they are).
/// Real-time safe.
fn silence<C: Integrators>(ctrl: &C, counters: &mut LoopCounters, ls: &mut LoopState, opt: &LoopOptions<'_>) -> CycleRecord {
    counters.stale_periods += 1;
    if ls.last_state_ns != 0 {
        ls.silent_ns = monotonic_ns().saturating_sub(ls.last_state_ns);
    }
    if !(ls.active && !ls.in_gap && ls.silent_ns >= opt.gap_ns) {
        return CycleRecord { kind: RecordKind::Stale, ..CycleRecord::default() };
    }
    ls.in_gap = true;
    counters.gaps += 1;
    let (v, weight_sum) = ctrl.integrator_state();
    CycleRecord {
        kind: RecordKind::GapStart,
        tick: ls.last_tick,
        plant_pid: ls.plant_pid,
        weight_norm: ls.last_weight_norm,
        v,
        weight_sum,
        silent_ns: ls.silent_ns,
        plant_dead: opt.watch.is_some_and(|w| w.is_dead(ls.plant_pid)),
        ..CycleRecord::default()
    }
}

/// A state arrived: ends a gap, notices a new plant process (a restart) and watches it.
/// Returns (gap ended, silence it ended in ns, new plant). Real-time safe.
fn arrival(counters: &mut LoopCounters, ls: &mut LoopState, opt: &LoopOptions<'_>, sender_pid: u32) -> (bool, u64, bool) {
    let (gap_end, silent_ns) = (ls.in_gap, ls.silent_ns);
    ls.in_gap = false;
    ls.silent_ns = 0;
    let new_plant = ls.plant_pid != 0 && sender_pid != ls.plant_pid;
    if new_plant {
        counters.plant_restarts += 1;
    }
    ls.plant_pid = sender_pid;
    if let Some(w) = opt.watch {
        w.watch(sender_pid);
    }
    (gap_end, silent_ns, new_plant)
}

/// A rejoin blend from `state` at `t` when the plant is in its safe state, or when it is off
/// the reference on activation or after a gap. Returns its length, s. Real-time safe.
fn rejoin_if_off<T: Trajectory<f64> + ?Sized>(
    traj: &T,
    counters: &mut LoopCounters,
    ls: &mut LoopState,
    opt: &LoopOptions<'_>,
    state: &State<f64>,
    t: f64,
    plant_safe: bool,
    resync: bool,
) -> Option<f64> {
    if !(plant_safe || (resync && off_reference(state, &traj.sample(t), &opt.lambda, opt.rejoin_above_s))) {
        return None;
    }
    let d = traj.sample(t);
    let tt = Rejoin::duration(state, &d, opt.rejoin_acc, opt.rejoin_s);
    ls.rejoin = Some(Rejoin::new(t, state, &traj.sample(t + tt), tt));
    counters.rejoins += 1;
    Some(tt)
}

/// One control cycle on `sample` (arrived at `t0`): activation, rejoin, the core's step (its
/// clock frozen while the plant is safe), the torque published. Real-time safe after the
/// first cycle.
fn cycle<C: JointController<f64> + Integrators, T: Trajectory<f64> + ?Sized>(
    ep: &mut ControllerEndpoint,
    ctrl: &mut C,
    traj: &T,
    counters: &mut LoopCounters,
    ls: &mut LoopState,
    opt: &LoopOptions<'_>,
    sample: &StateSample,
    t0: u64,
) -> CycleRecord {
    let (gap_end, silent_ns, new_plant) = arrival(counters, ls, opt, sample.sender_pid);
    let t = tick_time_s(sample.tick, sample.period_ns);
    let state = State { q: JointVec::from(sample.q), qd: JointVec::from(sample.qd) };
    let activated = !ls.active;
    if activated {
        ctrl.activate(t, &state);
        ls.active = true;
        ls.t_hold = t;
        ls.rejoin = None;
    }
    let plant_safe = sample.flags & state_flags::SAFE_STATE != 0;
    let rejoin = if sample.is_finite() { rejoin_if_off(traj, counters, ls, opt, &state, t, plant_safe, activated || gap_end) } else { None };
    let reference = match &ls.rejoin {
        Some(r) if t < r.t1 && t >= r.t0 => r.sample(t),
        _ => traj.sample(t),
    };
    // While the plant ignores our torques (safe state) the core's clock stands still:
    // dt = 0, no integration, no wind-up.
    let t_core = if plant_safe { ls.t_hold } else { t };
    if plant_safe {
        counters.frozen_cycles += 1;
    } else {
        ls.t_hold = t;
    }
    // After a gap: the integrators as they resume, before this step touches them.
    let resumed = if gap_end { Some(ctrl.integrator_state()) } else { None };
    let out = ctrl.step(t_core, &state, &reference);
    let flags = torque_flags::from_core(out.report.flags);
    if flags & torque_flags::FAULT_NONFINITE_STATE != 0 {
        counters.nonfinite_states += 1;
    }
    if flags & torque_flags::FAULT_OUT_OF_RANGE != 0 {
        counters.out_of_range_states += 1;
    }
    let tau: [f64; 6] = out.tau.into();
    let s: [f64; 6] = out.report.s.into();
    let compute_ns = monotonic_ns().saturating_sub(t0);
    let report = AnswerReport { s, weight_norm: out.report.weight_norm, u_st: out.report.u.into() };
    if ep.publish_torque_report(&sample.header, &tau, &report, flags, compute_ns).is_err() {
        counters.transport_errors += 1;
    }
    counters.cycles += 1;
    ls.last_tick = sample.tick;
    ls.last_weight_norm = out.report.weight_norm;
    let mut rec = CycleRecord {
        kind: RecordKind::Cycle,
        seq: sample.header.seq,
        tick: sample.tick,
        compute_ns,
        wake_ns: t0.saturating_sub(sample.header.t_ns),
        flags,
        plant_pid: sample.sender_pid,
        weight_norm: out.report.weight_norm,
        gap_end,
        silent_ns,
        new_plant,
        activated,
        rejoined: rejoin.is_some(),
        rejoin_s: rejoin.unwrap_or(0.0),
        plant_safe,
        tau,
        ..CycleRecord::default()
    };
    if let Some((v, sum)) = resumed {
        (rec.v, rec.weight_sum) = (v, sum);
        rec.integrated = out.report.flags & core_flags::INTEGRATION_SKIPPED == 0;
    }
    rec
}
