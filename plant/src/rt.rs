//! The plant process's loop: tick on absolute deadlines (or in lockstep), publish the state,
//! apply the torque that answers the previous state (one-sample delay), count misses, hold
//! the last torque, enter the safe state after K consecutive misses. Every tick hands a
//! [`TickRecord`] to the non-real-time thread (statistics, metrics, trace) through a
//! lock-free SPSC queue; the loop itself never prints, writes files or allocates.

use crate::Plant;
use rbfst_controller::JointVec;
use rbfst_shared::rt::{now_ns, sleep_until_ns};
use rbfst_shared::samples::{state_flags, TorqueSample};
use rbfst_shared::scenario::tick_time_s;
use rbfst_shared::transport::PlantEndpoint;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Settings of the loop.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    /// Tick period, ns.
    pub period_ns: u64,
    /// Last tick (the run has ticks 0..=last_tick).
    pub last_tick: u64,
    /// Lockstep: wait for each answer, no deadlines.
    pub lockstep: bool,
    /// Consecutive misses before the safe state.
    pub miss_limit: u32,
    /// How long lockstep waits for one answer before it gives up, s.
    pub lockstep_timeout_s: f64,
}

/// What happened in one tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickRecord {
    /// Tick index k.
    pub tick: u64,
    /// Simulated time of the tick, s.
    pub t: f64,
    /// State published at this tick.
    pub q: [f64; 6],
    /// Wake-up lateness against the absolute deadline, ns (0 in lockstep).
    pub lateness_ns: u64,
    /// The answer to this tick's state arrived.
    pub answered: bool,
    /// Its torque, N m.
    pub tau: [f64; 6],
    /// Its sliding variable, rad/s.
    pub s: [f64; 6],
    /// Its ||W||_F.
    pub weight_norm: f64,
    /// Latency: state stamp → torque received here, ns.
    pub latency_ns: u64,
    /// The controller's compute time, ns.
    pub compute_ns: u64,
    /// Torque flags of the answer.
    pub torque_flags: u32,
    /// No answer to the previous state by this tick: a deadline miss.
    pub missed: bool,
    /// The plant is in the safe state during this tick.
    pub safe: bool,
    /// The safe state was entered at this tick.
    pub entered_safe: bool,
    /// The safe state was left at this tick (a fresh answer arrived).
    pub left_safe: bool,
    /// The torque answer was refused (non-finite).
    pub rejected: bool,
    /// The plant's integration failed (state kept).
    pub diverged: bool,
    /// Not a tick: the late answer to tick `tick`, which arrived after that tick's wait ended
    /// but before the next deadline (so it was applied, and is no miss). Carries the answer's
    /// data for the metrics and latency only.
    pub late_answer: bool,
}

/// Loop result.
#[derive(Clone, Copy, Debug, Default)]
pub struct LoopOutcome {
    /// Ticks run.
    pub ticks: u64,
    /// Deadline misses.
    pub misses: u64,
    /// Times the safe state was entered.
    pub safe_stops: u64,
    /// Records dropped because the queue was full.
    pub records_dropped: u64,
    /// Stopped by signal.
    pub stopped: bool,
    /// Lockstep gave up waiting for an answer.
    pub lockstep_timeout: bool,
}

fn accept(t: &TorqueSample) -> bool {
    t.tau.iter().all(|x| x.is_finite())
}

/// Runs the loop. Real-time safe: no allocation, no I/O besides the iceoryx2 calls and the
/// absolute-deadline sleep; records go through `out` (wait-free push).
pub fn plant_loop(ep: &mut PlantEndpoint, plant: &mut Plant, set: &LoopSettings, out: &mut rtrb::Producer<TickRecord>, stop: &AtomicBool) -> LoopOutcome {
    let dt = set.period_ns as f64 / 1e9;
    let mut res = LoopOutcome::default();
    let mut held = JointVec::<f64>::zeros();
    let mut consecutive = 0u32;
    let mut safe = false;
    // The answer to the previous tick's state, if it has arrived.
    let mut prev_answer: Option<TorqueSample> = None;
    // The previous tick's published state and stamp (for a late answer's record).
    let mut prev_q = [0.0; 6];
    let mut prev_stamp_t_ns = 0u64;
    let start = now_ns() + 2 * set.period_ns;
    for k in 0..=set.last_tick {
        if stop.load(Ordering::Relaxed) {
            res.stopped = true;
            break;
        }
        let mut rec = TickRecord { tick: k, t: tick_time_s(k, set.period_ns), q: plant.q.into(), ..TickRecord::default() };
        if !set.lockstep {
            let deadline = start + k * set.period_ns;
            sleep_until_ns(deadline);
            rec.lateness_ns = now_ns().saturating_sub(deadline);
        }
        let flags = if safe { state_flags::SAFE_STATE | state_flags::SIMULATED } else { state_flags::SIMULATED } | if set.lockstep { state_flags::LOCKSTEP } else { 0 };
        let q: [f64; 6] = plant.q.into();
        let qd: [f64; 6] = plant.qd.into();
        let Ok(stamp) = ep.publish_state(k, set.period_ns, &q, &qd, flags) else {
            continue;
        };
        let apply;
        if set.lockstep {
            // Wait for the answer to this very state and apply it over [t_k, t_k+1).
            match ep.wait_torque(stamp.seq, Duration::from_secs_f64(set.lockstep_timeout_s)) {
                Ok(Some(t)) if t.header.seq == stamp.seq => {
                    fill_answer(&mut rec, &t, stamp.t_ns);
                    if accept(&t) {
                        held = JointVec::from(t.tau);
                    } else {
                        rec.rejected = true;
                    }
                }
                _ => {
                    res.lockstep_timeout = true;
                    let _ = out.push(rec);
                    break;
                }
            }
            apply = held;
        } else {
            // A late answer to the previous state that arrived after our wait ended.
            if k > 0 && prev_answer.is_none() {
                if let Ok(Some(t)) = ep.try_recv_latest_torque() {
                    if t.header.seq + 1 == stamp.seq {
                        let mut late = TickRecord { tick: k - 1, t: tick_time_s(k - 1, set.period_ns), q: prev_q, late_answer: true, ..TickRecord::default() };
                        fill_answer(&mut late, &t, prev_stamp_t_ns);
                        if out.push(late).is_err() {
                            res.records_dropped += 1;
                        }
                        prev_answer = Some(t);
                    }
                }
            }
            if k > 0 {
                match prev_answer.take() {
                    Some(t) if accept(&t) => {
                        held = JointVec::from(t.tau);
                        consecutive = 0;
                        if safe {
                            safe = false;
                            rec.left_safe = true;
                        }
                    }
                    Some(_) => {
                        rec.rejected = true;
                        rec.missed = true;
                        consecutive += 1;
                    }
                    None => {
                        rec.missed = true;
                        res.misses += 1;
                        consecutive += 1;
                    }
                }
                if consecutive >= set.miss_limit && !safe {
                    safe = true;
                    rec.entered_safe = true;
                    res.safe_stops += 1;
                }
            }
            apply = held;
        }
        rec.safe = safe;
        let tau = if safe { plant.safe_torque() } else { apply };
        if !set.lockstep {
            // Wait for the answer to this tick's state first (its arrival time is the cycle
            // latency), until a fifth of a period before the next deadline, which leaves the
            // integration below its time; on the last tick wait a few periods for the metrics.
            let next = start + (k + 1) * set.period_ns;
            let until = if k < set.last_tick { next - set.period_ns / 5 } else { next + 4 * set.period_ns };
            let now = now_ns();
            if now < until {
                if let Ok(Some(t)) = ep.wait_torque(stamp.seq, Duration::from_nanos(until - now)) {
                    if t.header.seq == stamp.seq {
                        fill_answer(&mut rec, &t, stamp.t_ns);
                        prev_answer = Some(t);
                    }
                }
            }
        }
        if k < set.last_tick {
            // The torque that answered the previous state acts over [t_k, t_k+1).
            rec.diverged = plant.step(&tau, rec.t, dt).diverged;
        }
        res.ticks += 1;
        prev_q = rec.q;
        prev_stamp_t_ns = stamp.t_ns;
        if out.push(rec).is_err() {
            res.records_dropped += 1;
        }
    }
    // Tell the controller the run is over.
    let q: [f64; 6] = plant.q.into();
    let qd: [f64; 6] = plant.qd.into();
    let _ = ep.publish_state(set.last_tick + 1, set.period_ns, &q, &qd, state_flags::END_OF_RUN);
    res
}

fn fill_answer(rec: &mut TickRecord, t: &TorqueSample, state_t_ns: u64) {
    rec.answered = true;
    rec.tau = t.tau;
    rec.s = t.s;
    rec.weight_norm = t.weight_norm;
    rec.latency_ns = now_ns().saturating_sub(state_t_ns);
    rec.compute_ns = t.compute_ns;
    rec.torque_flags = t.flags;
}
