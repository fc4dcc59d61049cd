//! The plant process's loop: tick on absolute deadlines (or in lockstep), publish the state,
//! apply the torque that answers the previous state (one-sample delay), count misses, hold
//! the last torque, enter the safe state after K consecutive ticks without an applicable
//! torque — or at the first miss once the controller's process is known to have exited
//! ([`PeerWatch`]). Faults can be injected for tests and drills ([`Injection`]). Every tick
//! hands a [`TickRecord`] to the non-real-time thread (statistics, messages, metrics, trace)
//! through a lock-free SPSC queue; the loop itself never prints, writes files or allocates.
//!
//! The safe state: zero torque with joint damping; after `brake_delay_s` the holding brakes
//! engage (every joint held at rest where it is) until a valid torque arrives again.

use crate::link::PlantLink;
use rbfst_controller::{JointVec, NJ};
use rbfst_ipc::peer::PeerWatch;
use rbfst_ipc::rt::{now_ns, sleep_until_ns};
use rbfst_plant::limits::{check_joint_limits, LimitViolation};
use rbfst_plant::supervisor::{Answer, Cause, Command, Latch, Supervisor, SupervisorParams};
use rbfst_plant::Plant;
use rbfst_scenario::scenario::tick_time_s;
use rbfst_wire::samples::{state_flags, torque_flags, TorqueSample};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A fault the plant can inject (`plant --inject KIND@T[:MS]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultKind {
    /// The published q of joint 2 is NaN (the true state is untouched).
    NanState,
    /// The published qd of joint 1 is +inf.
    InfState,
    /// The published q of joint 3 jumps by +10 rad and its qd by +50 rad/s: out of range.
    Spike,
    /// No state is published (the plant keeps ticking and applying the held torque).
    Stale,
    /// Every torque received is ignored (as if lost), the previous one held.
    TorqueDrop,
}

impl FaultKind {
    /// All kinds, in the order of [`FaultKind::bit`].
    pub const ALL: [FaultKind; 5] = [FaultKind::NanState, FaultKind::InfState, FaultKind::Spike, FaultKind::Stale, FaultKind::TorqueDrop];
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::NanState => "nan-state",
            FaultKind::InfState => "inf-state",
            FaultKind::Spike => "spike",
            FaultKind::Stale => "stale",
            FaultKind::TorqueDrop => "torque-drop",
        }
    }
    /// Parses a CLI name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
    /// Its bit in [`TickRecord::injected`].
    pub fn bit(self) -> u8 {
        1 << (self as u8)
    }
    /// Corrupts the published state (not the plant's).
    fn corrupts_state(self) -> bool {
        matches!(self, FaultKind::NanState | FaultKind::InfState | FaultKind::Spike)
    }
    /// Default duration when `:MS` is not given: one period for a corrupted state, 100 ms for
    /// stale and torque-drop.
    fn default_ms(self) -> Option<f64> {
        if self.corrupts_state() {
            None
        } else {
            Some(100.0)
        }
    }
}

/// A bad `--inject` argument.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--inject {spec:?}: {reason} (expected KIND@T[:MS] with KIND one of nan-state, inf-state, spike, stale, torque-drop, T in s, MS in ms)")]
pub struct InjectError {
    /// The argument.
    pub spec: String,
    /// What is wrong.
    pub reason: String,
}

/// One injected fault: `KIND@T[:MS]`: from simulated time T (s) for MS milliseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Injection {
    /// Which fault.
    pub kind: FaultKind,
    /// Start, simulated s.
    pub at_s: f64,
    /// Duration, ms (`None`: one period).
    pub duration_ms: Option<f64>,
}

/// An injection resolved to ticks: active for `start <= k < end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InjectionTicks {
    /// Which fault.
    pub kind: FaultKind,
    /// First tick.
    pub start: u64,
    /// One past the last tick.
    pub end: u64,
}

impl Injection {
    /// Parses `KIND@T[:MS]`, e.g. `nan-state@2.5`, `stale@3:200`.
    pub fn parse(spec: &str) -> Result<Self, InjectError> {
        let bad = |reason: String| InjectError { spec: spec.to_owned(), reason };
        let (kind, rest) = spec.split_once('@').ok_or_else(|| bad("no '@'".into()))?;
        let kind = FaultKind::from_name(kind).ok_or_else(|| bad(format!("unknown kind '{kind}'")))?;
        let (t, ms) = match rest.split_once(':') {
            Some((t, ms)) => (t, Some(ms)),
            None => (rest, None),
        };
        let at_s: f64 = t.parse().map_err(|_| bad(format!("T = '{t}' is not a number")))?;
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(bad(format!("T = {at_s}: must be finite and >= 0 s")));
        }
        let duration_ms = match ms {
            Some(m) => {
                let v: f64 = m.parse().map_err(|_| bad(format!("MS = '{m}' is not a number")))?;
                if !(v.is_finite() && v > 0.0) {
                    return Err(bad(format!("MS = {v}: must be positive and finite")));
                }
                Some(v)
            }
            None => kind.default_ms(),
        };
        Ok(Injection { kind, at_s, duration_ms })
    }

    /// The ticks it covers at a period of `period_ns` (at least one).
    pub fn ticks(&self, period_ns: u64) -> InjectionTicks {
        let p = period_ns as f64;
        let start = (self.at_s * 1e9 / p).round() as u64;
        let n = match self.duration_ms {
            Some(ms) => ((ms * 1e6 / p).round() as u64).max(1),
            None => 1,
        };
        InjectionTicks { kind: self.kind, start, end: start + n }
    }
}

/// Settings of the loop.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    /// Tick period, ns.
    pub period_ns: u64,
    /// Last tick (the run has ticks 0..=last_tick).
    pub last_tick: u64,
    /// Lockstep: wait for each answer, no deadlines.
    pub lockstep: bool,
    /// Consecutive ticks without an applicable torque before the safe state.
    pub miss_limit: u32,
    /// How long lockstep waits for one answer before it gives up, s.
    pub lockstep_timeout_s: f64,
    /// Faults to inject, resolved to ticks.
    pub injections: Vec<InjectionTicks>,
    /// Liveness of the controller's process (None: only the miss limit).
    pub watch: Option<Arc<PeerWatch>>,
}

/// What happened in one tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickRecord {
    /// Tick index k.
    pub tick: u64,
    /// Simulated time of the tick, s.
    pub t: f64,
    /// True state at this tick (q), rad.
    pub q: [f64; 6],
    /// True state at this tick (qd), rad/s.
    pub qd: [f64; 6],
    /// Wake-up lateness against the absolute deadline, ns (0 in lockstep).
    pub lateness_ns: u64,
    /// Injected faults active at this tick ([`FaultKind::bit`]s).
    pub injected: u8,
    /// The state was published (false: stale injection or a failed publish).
    pub published: bool,
    /// Publishing failed (iceoryx2 error).
    pub publish_failed: bool,
    /// The answer to this tick's state arrived.
    pub answered: bool,
    /// Its torque, N m.
    pub tau: [f64; 6],
    /// Its sliding variable, rad/s.
    pub s: [f64; 6],
    /// Its ||W||_F.
    pub weight_norm: f64,
    /// Its robust term u of eq. (6) (u_st of eq. (7)), rad/s².
    pub u_st: [f64; 6],
    /// Latency: state stamp → torque received here, ns.
    pub latency_ns: u64,
    /// The controller's compute time, ns.
    pub compute_ns: u64,
    /// Torque flags of the answer.
    pub torque_flags: u32,
    /// Process id of the controller that answered.
    pub answer_pid: u32,
    /// No answer to the previous (published) state by this tick: a deadline miss.
    pub missed: bool,
    /// The plant is in the safe state during this tick.
    pub safe: bool,
    /// The holding brakes are engaged during this tick.
    pub braked: bool,
    /// The safe state was entered at this tick.
    pub entered_safe: bool,
    /// ... because the controller's process had exited (else: the miss limit).
    pub controller_dead: bool,
    /// Consecutive ticks without an applicable torque when the safe state was entered.
    pub detect_periods: u32,
    /// The safe state was left at this tick (a fresh answer arrived).
    pub left_safe: bool,
    /// The torque answer was refused (non-finite or beyond the torque limits).
    pub rejected: bool,
    /// The torque answer was dropped by a torque-drop injection.
    pub dropped: bool,
    /// The applied answer came from a new controller process (a restart).
    pub new_controller: bool,
    /// Process id of the controller whose torque was applied (0: none yet).
    pub controller_pid: u32,
    /// The plant's integration failed (state kept; the plant halts: brakes until the end).
    pub diverged: bool,
    /// The answer filled in here is one the plant refuses (non-finite or beyond the torque
    /// limits): its torque is never applied, and the statistics leave it out.
    pub refused_answer: bool,
    /// Not a tick: the late answer to tick `tick`, which arrived after that tick's wait ended
    /// but before the next deadline (so it was applied, and is no miss). Carries the answer's
    /// data for the metrics and latency only.
    pub late_answer: bool,
}

/// Loop result: the fault counters of the summary, exact (the records may be dropped when
/// the statistics queue is full, these are not).
#[derive(Clone, Copy, Debug, Default)]
pub struct LoopOutcome {
    /// Ticks run.
    pub ticks: u64,
    /// Deadline misses: published states whose answer did not arrive in time.
    pub misses: u64,
    /// Times the safe state was entered.
    pub safe_stops: u64,
    /// Largest number of consecutive ticks without an applicable torque at a safe-state entry.
    pub detect_periods_max: u64,
    /// New controller processes whose torques were applied after the first one.
    pub controller_restarts: u64,
    /// Answers flagged by the controller: non-finite state received.
    pub nonfinite_states: u64,
    /// Answers flagged by the controller: out-of-range state received.
    pub out_of_range_states: u64,
    /// Ticks whose state was not published (stale injection, failed publish).
    pub stale_periods: u64,
    /// Torques not applied: non-finite, beyond the limits, or dropped by an injection.
    pub rejected_torques: u64,
    /// Records dropped because the queue was full.
    pub records_dropped: u64,
    /// Stopped by signal.
    pub stopped: bool,
    /// Lockstep gave up waiting for an answer.
    pub lockstep_timeout: bool,
    /// ... because the controller's process had exited.
    pub lockstep_controller_died: bool,
    /// The integration diverged (a non-finite state): the plant halted, brakes engaged and the
    /// state held to the end. The run failed.
    pub diverged: bool,
    /// The tick at which it diverged.
    pub diverged_tick: u64,
    /// A joint went beyond its speed or position limit: a protective stop, as a UR's safety
    /// system makes one. The plant latched its safe state (no torque leaves it). The run failed.
    pub protective_stop: Option<(u64, LimitViolation)>,
}

/// A torque the plant applies: every entry finite and within the limits.
fn acceptable(t: &TorqueSample, limits: &[f64; NJ]) -> bool {
    t.tau.iter().zip(limits).all(|(x, l)| x.is_finite() && x.abs() <= *l)
}

fn injected_at(inj: &[InjectionTicks], k: u64) -> u8 {
    inj.iter().filter(|i| i.start <= k && k < i.end).fold(0, |m, i| m | i.kind.bit())
}

/// The state as published under the injected faults of `mask`.
fn corrupt(q: &mut [f64; 6], qd: &mut [f64; 6], mask: u8) {
    if mask & FaultKind::NanState.bit() != 0 {
        q[1] = f64::NAN;
    }
    if mask & FaultKind::InfState.bit() != 0 {
        qd[0] = f64::INFINITY;
    }
    if mask & FaultKind::Spike.bit() != 0 {
        q[2] += 10.0;
        qd[2] += 50.0;
    }
}

/// The loop's state between ticks (the supervisor, the controller's identity, the previous
/// tick's publication and answer) and the outcome so far.
struct Ticker<'a> {
    set: &'a LoopSettings,
    limits: [f64; NJ],
    dt: f64,
    /// CLOCK_MONOTONIC ns of tick 0's deadline.
    start: u64,
    sup: Supervisor,
    res: LoopOutcome,
    controller_pid: u32,
    /// The answer to the previous tick's state, if it has arrived.
    prev_answer: Option<TorqueSample>,
    /// The previous tick's published state (seq, stamp), if it was published.
    prev_pub: Option<(u64, u64)>,
    prev_q: [f64; 6],
}

/// The state published at one tick.
#[derive(Clone, Copy)]
struct Published {
    seq: u64,
    t_ns: u64,
}

impl<'a> Ticker<'a> {
    fn new<K: rbfst_controller::Kernels<f64>>(plant: &Plant<K>, set: &'a LoopSettings) -> Self {
        let dt = set.period_ns as f64 / 1e9;
        let brake_ticks = (plant.config().brake_delay_s / dt).round() as u64;
        let sup = Supervisor::new(SupervisorParams { miss_limit: set.miss_limit, brake_ticks, resume_from_damping: true, start_braked: false });
        Ticker {
            set,
            limits: plant.config().torque_limits_nm,
            dt,
            start: now_ns() + 2 * set.period_ns,
            sup,
            res: LoopOutcome::default(),
            controller_pid: 0,
            prev_answer: None,
            prev_pub: None,
            prev_q: [0.0; 6],
        }
    }

    fn dead(&self, pid: u32) -> bool {
        self.set.watch.as_ref().is_some_and(|w| w.is_dead(pid))
    }

    /// One tick: read the state (publish it), supervise the answer, write the torque, integrate.
    /// `None`: lockstep gave up waiting (the record is pushed, the run ends).
    fn tick<K: rbfst_controller::Kernels<f64>, L: PlantLink>(&mut self, ep: &mut L, plant: &mut Plant<K>, out: &mut rtrb::Producer<TickRecord>, k: u64) -> Option<TickRecord> {
        let mut lateness_ns = 0;
        if !self.set.lockstep {
            lateness_ns = self.wake(k);
            // Before this tick's state goes out: no answer to it can be there yet, so the
            // newest torque is the previous state's late answer, not a prompt answer to this one.
            self.take_late_answer(ep, out, k);
        }
        let (mut rec, published) = self.read(ep, plant, k, lateness_ns);
        let answer = match self.collect(ep, &mut rec, published, k) {
            Ok(a) => a,
            Err(()) => {
                let _ = out.push(rec);
                return None;
            }
        };
        if let Some(answer) = answer {
            self.supervise(&mut rec, answer, k);
        }
        let cmd = self.sup.command(k, false);
        rec.safe = self.sup.is_safe();
        rec.braked = cmd == Command::Brakes;
        let tau = match cmd {
            Command::Torque(tau) => tau,
            Command::Damping | Command::Brakes => plant.safe_torque(),
        };
        if let (false, Some(p)) = (self.set.lockstep, published) {
            self.wait_for_answer(ep, &mut rec, p, k);
        }
        self.integrate(plant, &mut rec, cmd, &tau, k);
        self.res.ticks += 1;
        self.prev_q = rec.q;
        self.prev_pub = published.map(|p| (p.seq, p.t_ns));
        Some(rec)
    }

    /// Sleeps until tick k's deadline (the loop's timed wait); returns how late it woke, ns.
    fn wake(&self, k: u64) -> u64 {
        let deadline = self.start + k * self.set.period_ns;
        sleep_until_ns(deadline);
        now_ns().saturating_sub(deadline)
    }

    /// Publishes tick k's state (corrupted under an injection, none when stale) and checks the
    /// arm's own limits (a protective stop, latched like a UR's).
    fn read<K: rbfst_controller::Kernels<f64>, L: PlantLink>(&mut self, ep: &mut L, plant: &Plant<K>, k: u64, lateness_ns: u64) -> (TickRecord, Option<Published>) {
        let set = self.set;
        let q: [f64; 6] = plant.q.into();
        let qd: [f64; 6] = plant.qd.into();
        let mut rec = TickRecord { tick: k, t: tick_time_s(k, set.period_ns), q, qd, controller_pid: self.controller_pid, lateness_ns, ..TickRecord::default() };
        let mask = injected_at(&set.injections, k);
        rec.injected = mask;
        let mut published = None;
        if mask & FaultKind::Stale.bit() == 0 {
            let mut flags = state_flags::SIMULATED;
            if self.sup.is_safe() {
                flags |= state_flags::SAFE_STATE;
            }
            if set.lockstep {
                flags |= state_flags::LOCKSTEP;
            }
            let (mut qp, mut qdp) = (q, qd);
            if mask & CORRUPTING != 0 {
                corrupt(&mut qp, &mut qdp, mask);
                flags |= state_flags::FAULT_INJECTED;
            }
            match ep.publish_state(k, set.period_ns, &qp, &qdp, flags) {
                Ok(s) => published = Some(Published { seq: s.seq, t_ns: s.t_ns }),
                Err(_) => rec.publish_failed = true,
            }
        }
        rec.published = published.is_some();
        if self.res.protective_stop.is_none() {
            if let Some(v) = check_joint_limits(&plant.q, &plant.qd, &plant.config().speed_limits_rad_s) {
                self.res.protective_stop = Some((k, v));
                rec.entered_safe |= self.sup.latch(k, Latch::ProtectiveStop).is_some();
            }
        }
        if published.is_none() {
            self.res.stale_periods += 1;
        }
        (rec, published)
    }

    /// The answer that decides the torque over [t_k, t_k+1): in lockstep the answer to this
    /// very state (waited for), otherwise the one to the previous state. `Ok(None)`: nothing to
    /// supervise (tick 0); `Err`: lockstep gave up.
    fn collect<L: PlantLink>(&mut self, ep: &mut L, rec: &mut TickRecord, published: Option<Published>, k: u64) -> Result<Option<Answer>, ()> {
        let (candidate, due) = if self.set.lockstep {
            match published {
                Some(p) => {
                    let t = self.lockstep_wait(ep, p).ok_or(())?;
                    fill_answer(rec, &t, p.t_ns, &mut self.res, &self.limits);
                    (Some(t), true)
                }
                None => (None, false),
            }
        } else {
            if k == 0 {
                return Ok(None);
            }
            (self.prev_answer.take(), self.prev_pub.is_some())
        };
        Ok(Some(self.classify(rec, candidate, due)))
    }

    /// Lockstep: waits (in 20 ms chunks, watching the controller's liveness and the link's end)
    /// for the answer to the state `p`, up to `lockstep_timeout_s`.
    fn lockstep_wait<L: PlantLink>(&mut self, ep: &mut L, p: Published) -> Option<TorqueSample> {
        let t0 = now_ns();
        let limit = (self.set.lockstep_timeout_s * 1e9) as u64;
        loop {
            let left = limit.saturating_sub(now_ns() - t0);
            if left == 0 {
                break;
            }
            let chunk = Duration::from_nanos(left.min(20_000_000));
            if let Ok(Some(t)) = ep.wait_torque(p.seq, chunk) {
                if t.header.seq == p.seq {
                    return Some(t);
                }
            }
            if self.dead(self.controller_pid) || ep.peer_gone() {
                self.res.lockstep_controller_died = true;
                break;
            }
        }
        self.res.lockstep_timeout = true;
        None
    }

    /// A late answer to the previous state that arrived after that tick's wait ended: applied
    /// now (no miss), recorded as a `late_answer` record. Called before this tick's state is
    /// published: taken after it, the newest torque could be a spinning controller's prompt
    /// answer to the new state, which would hide the late one and be lost to the wait after.
    fn take_late_answer<L: PlantLink>(&mut self, ep: &mut L, out: &mut rtrb::Producer<TickRecord>, k: u64) {
        let (Some((pseq, pstamp)), None) = (self.prev_pub, self.prev_answer.as_ref()) else { return };
        if let Ok(Some(t)) = ep.try_recv_latest_torque() {
            if t.header.seq == pseq {
                let mut late = TickRecord { tick: k - 1, t: tick_time_s(k - 1, self.set.period_ns), q: self.prev_q, late_answer: true, ..TickRecord::default() };
                fill_answer(&mut late, &t, pstamp, &mut self.res, &self.limits);
                if out.push(late).is_err() {
                    self.res.records_dropped += 1;
                }
                self.prev_answer = Some(t);
            }
        }
    }

    /// The candidate torque as the supervisor's input: dropped by an injection, refused, valid
    /// (a new controller's first answer starts watching its pid) or missing.
    fn classify(&mut self, rec: &mut TickRecord, candidate: Option<TorqueSample>, due: bool) -> Answer {
        match candidate {
            Some(_) if rec.injected & FaultKind::TorqueDrop.bit() != 0 => {
                rec.dropped = true;
                Answer::Rejected
            }
            Some(t) if !acceptable(&t, &self.limits) => {
                rec.rejected = true;
                Answer::Rejected
            }
            Some(t) => {
                if t.sender_pid != self.controller_pid {
                    if self.controller_pid != 0 {
                        rec.new_controller = true;
                        self.res.controller_restarts += 1;
                    }
                    self.controller_pid = t.sender_pid;
                    if let Some(w) = &self.set.watch {
                        w.watch(self.controller_pid);
                    }
                }
                rec.controller_pid = self.controller_pid;
                Answer::Valid(JointVec::from(t.tau))
            }
            None => Answer::Missing { due },
        }
    }

    /// The supervisor's step; on a tick without a torque it asks the watch thread whether the
    /// controller is exiting (it answers within microseconds; seen at the next tick at the latest).
    fn supervise(&mut self, rec: &mut TickRecord, answer: Answer, k: u64) {
        let (set, pid) = (self.set, self.controller_pid);
        let tr = self.sup.supervise(k, answer, || {
            if let Some(w) = &set.watch {
                w.suspect();
            }
            set.watch.as_ref().is_some_and(|w| w.is_dead(pid))
        });
        rec.missed = tr.missed;
        rec.left_safe = tr.left_safe;
        if let Some(cause) = tr.entered {
            rec.entered_safe = true;
            rec.controller_dead = cause == Cause::PeerDead;
            rec.detect_periods = tr.detect_periods;
        }
    }

    /// Waits for the answer to this tick's state (its arrival time is the cycle latency), until
    /// a fifth of a period before the next deadline, which leaves the integration below its
    /// time; on the last tick a few periods for the metrics.
    fn wait_for_answer<L: PlantLink>(&mut self, ep: &mut L, rec: &mut TickRecord, p: Published, k: u64) {
        let period = self.set.period_ns;
        let next = self.start + (k + 1) * period;
        let until = if k < self.set.last_tick { next - period / 5 } else { next + 4 * period };
        let now = now_ns();
        if now < until {
            if let Ok(Some(t)) = ep.wait_torque(p.seq, Duration::from_nanos(until - now)) {
                if t.header.seq == p.seq {
                    fill_answer(rec, &t, p.t_ns, &mut self.res, &self.limits);
                    self.prev_answer = Some(t);
                }
            }
        }
    }

    /// Integrates over [t_k, t_k+1) under the command (brakes: every joint at rest where it
    /// is); a divergence halts the plant (brakes from the next tick, never leaves).
    fn integrate<K: rbfst_controller::Kernels<f64>>(&mut self, plant: &mut Plant<K>, rec: &mut TickRecord, cmd: Command, tau: &JointVec<f64>, k: u64) {
        if k >= self.set.last_tick {
            return;
        }
        if cmd == Command::Brakes {
            plant.qd = JointVec::zeros();
            return;
        }
        rec.diverged = plant.step(tau, rec.t, self.dt).diverged;
        if rec.diverged && !self.res.diverged {
            self.res.diverged = true;
            self.res.diverged_tick = k;
            rec.entered_safe |= self.sup.latch(k, Latch::Diverged).is_some();
        }
    }

    fn finish(mut self) -> LoopOutcome {
        let c = self.sup.counters();
        self.res.misses = c.misses;
        self.res.rejected_torques = c.rejected_torques;
        self.res.safe_stops = c.safe_stops;
        self.res.detect_periods_max = c.detect_periods_max;
        self.res
    }
}

/// The injections that corrupt the published state.
const CORRUPTING: u8 = (1 << FaultKind::NanState as u8) | (1 << FaultKind::InfState as u8) | (1 << FaultKind::Spike as u8);

/// Runs the loop: per tick read the state, supervise, write the torque, integrate
/// ([`Supervisor`]) over the link `ep` ([`PlantLink`]: iceoryx2 or a byte link). Real-time
/// safe: no allocation, no I/O besides the link's calls and the absolute-deadline sleep; records go through `out` (wait-free push), the controller's
/// liveness is one atomic load.
pub fn plant_loop<K: rbfst_controller::Kernels<f64>, L: PlantLink>(ep: &mut L, plant: &mut Plant<K>, set: &LoopSettings, out: &mut rtrb::Producer<TickRecord>, stop: &AtomicBool) -> LoopOutcome {
    let mut ticker = Ticker::new(plant, set);
    for k in 0..=set.last_tick {
        if stop.load(Ordering::Relaxed) {
            ticker.res.stopped = true;
            break;
        }
        let Some(rec) = ticker.tick(ep, plant, out, k) else { break };
        if out.push(rec).is_err() {
            ticker.res.records_dropped += 1;
        }
    }
    // Tell the controller the run is over.
    let q: [f64; 6] = plant.q.into();
    let qd: [f64; 6] = plant.qd.into();
    if let Ok(s) = ep.publish_state(set.last_tick + 1, set.period_ns, &q, &qd, state_flags::END_OF_RUN) {
        ep.end_of_run(s.seq);
    }
    ticker.finish()
}

fn fill_answer(rec: &mut TickRecord, t: &TorqueSample, state_t_ns: u64, res: &mut LoopOutcome, limits: &[f64; NJ]) {
    rec.answered = true;
    rec.refused_answer = !acceptable(t, limits);
    rec.tau = t.tau;
    rec.s = t.s;
    rec.weight_norm = t.weight_norm;
    rec.u_st = t.u_st;
    rec.latency_ns = now_ns().saturating_sub(state_t_ns);
    rec.compute_ns = t.compute_ns;
    rec.torque_flags = t.flags;
    rec.answer_pid = t.sender_pid;
    if t.flags & torque_flags::FAULT_NONFINITE_STATE != 0 {
        res.nonfinite_states += 1;
    }
    if t.flags & torque_flags::FAULT_OUT_OF_RANGE != 0 {
        res.out_of_range_states += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injections_parse_and_resolve() {
        let i = Injection::parse("nan-state@2.5").unwrap();
        assert_eq!(i, Injection { kind: FaultKind::NanState, at_s: 2.5, duration_ms: None });
        assert_eq!(i.ticks(1_000_000), InjectionTicks { kind: FaultKind::NanState, start: 2500, end: 2501 });
        let i = Injection::parse("stale@3:200").unwrap();
        assert_eq!(i.ticks(1_000_000), InjectionTicks { kind: FaultKind::Stale, start: 3000, end: 3200 });
        assert_eq!(Injection::parse("torque-drop@1").unwrap().ticks(2_000_000), InjectionTicks { kind: FaultKind::TorqueDrop, start: 500, end: 550 });
        assert_eq!(Injection::parse("spike@0.001:3").unwrap().ticks(1_000_000).end, 4);
        for (s, needle) in [("nan-state", "no '@'"), ("boom@1", "unknown kind 'boom'"), ("spike@x", "T = 'x'"), ("stale@1:0", "MS = 0"), ("stale@-1", "T = -1"), ("stale@1:nan", "MS = NaN")] {
            let e = Injection::parse(s).unwrap_err().to_string();
            assert!(e.contains(needle), "{s}: {e}");
        }
    }

    #[test]
    fn corruption_is_what_the_docs_say() {
        let (mut q, mut qd) = ([0.1; 6], [0.2; 6]);
        corrupt(&mut q, &mut qd, FaultKind::NanState.bit() | FaultKind::InfState.bit() | FaultKind::Spike.bit());
        assert!(q[1].is_nan() && qd[0] == f64::INFINITY && q[2] == 10.1 && qd[2] == 50.2);
        assert_eq!(injected_at(&[InjectionTicks { kind: FaultKind::Stale, start: 5, end: 7 }], 6), FaultKind::Stale.bit());
        assert_eq!(injected_at(&[InjectionTicks { kind: FaultKind::Stale, start: 5, end: 7 }], 7), 0);
    }
}
