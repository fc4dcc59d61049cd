//! The endpoint of one side of a pair, generic over its [`Role`]: the plant publishes states and
//! receives torques ([`PlantEndpoint`]), the controller the mirror image
//! ([`ControllerEndpoint`]). Creation, the handshake and the counters are written once here;
//! each side adds only its own publish and receive calls.

use core::ptr::addr_of_mut;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::node::Node;
use rbfst_wire::names::ServiceNames;
use rbfst_wire::samples::{wait_window, SampleHeader, StateSample, TorqueSample, KIND_STATE, KIND_TORQUE, LAYOUT_VERSION, NJ};

use super::error::{CreateError, HandshakeError, PublishError, ReceiveError};
use super::ports::{Checked, Inbox, Outbox};
use super::services::{create_node, Channel};
use super::{monotonic_ns, EndpointConfig, Ipc, StateStamp, WaitMode, NOTIFY_MARGIN_NS};
use crate::ipc_files::CleanupReport;

/// Poll interval of the handshake.
const HANDSHAKE_POLL: Duration = Duration::from_micros(500);

/// One side of the pair: what it sends, what it receives, and its names.
pub trait Role: 'static {
    /// The sample this side publishes.
    type Out: Checked;
    /// The sample this side receives.
    type In: Checked;
    /// Its iceoryx2 node name.
    const NODE: &'static str;
    /// "plant" or "controller".
    const NAME: &'static str;
    /// The other side's name.
    const PEER: &'static str;
    /// True if this side publishes the state (the plant).
    const SENDS_STATE: bool;
}

/// The plant's role: publishes [`StateSample`]s, receives [`TorqueSample`]s.
#[derive(Debug)]
pub enum PlantRole {}
impl Role for PlantRole {
    type Out = StateSample;
    type In = TorqueSample;
    const NODE: &'static str = "rbfst-plant";
    const NAME: &'static str = "plant";
    const PEER: &'static str = "controller";
    const SENDS_STATE: bool = true;
}

/// The controller's role: receives [`StateSample`]s, publishes [`TorqueSample`]s.
#[derive(Debug)]
pub enum ControllerRole {}
impl Role for ControllerRole {
    type Out = TorqueSample;
    type In = StateSample;
    const NODE: &'static str = "rbfst-controller";
    const NAME: &'static str = "controller";
    const PEER: &'static str = "plant";
    const SENDS_STATE: bool = false;
}

/// The plant's side of the pair.
pub type PlantEndpoint = Endpoint<PlantRole>;
/// The controller's side of the pair.
pub type ControllerEndpoint = Endpoint<ControllerRole>;

/// One side's node, both channels and its ports.
#[derive(Debug)]
pub struct Endpoint<R: Role> {
    names: ServiceNames,
    outbox: Outbox<R::Out>,
    inbox: Inbox<R::In>,
    out: Channel<R::Out>,
    inp: Channel<R::In>,
    next_seq: u64,
    pid: u32,
    cleanup: CleanupReport,
    /// Wake-ahead controller: where its next spin window ends (CLOCK_MONOTONIC ns), which its
    /// torques advertise ([`Endpoint::set_spin_until`]).
    spin_until_ns: Option<u64>,
    _node: Node<Ipc>,
}

/// (data, event, "state"/"torque") names of the state or the torque channel.
fn channel_names(names: &ServiceNames, state: bool) -> (&str, &str, &'static str) {
    if state {
        (names.state(), names.state_event(), "state")
    } else {
        (names.torque(), names.torque_event(), "torque")
    }
}

impl<R: Role> Endpoint<R> {
    /// Creates this side's node, both channels and its ports. The publisher comes first: a
    /// second plant (or controller) under the same prefix is refused with
    /// [`CreateError::PrefixInUse`] before it creates any other port. Not RT-safe.
    pub fn create(names: &ServiceNames, config: &EndpointConfig) -> Result<Self, CreateError> {
        let (node, cleanup) = create_node(R::NODE, config)?;
        let (out_data, out_event, out_kind) = channel_names(names, R::SENDS_STATE);
        let (in_data, in_event, in_kind) = channel_names(names, !R::SENDS_STATE);
        let out = Channel::<R::Out>::open(&node, out_data, out_event, R::Out::NAME)?;
        let publisher = out.publisher(names.prefix(), R::NAME)?;
        let inp = Channel::<R::In>::open(&node, in_data, in_event, R::In::NAME)?;
        let outbox = Outbox { publisher, notifier: out.notifier()?, event: out_kind, notifies_skipped: 0, last_unnotified: false, late_notifies: 0 };
        let inbox = Inbox { subscriber: inp.subscriber()?, listener: inp.listener()?, event: in_kind, mode: config.wait_mode, skipped: 0, peer_last: None, spin_fallbacks: 0 };
        Ok(Self { names: names.clone(), outbox, inbox, out, inp, next_seq: 0, pid: std::process::id(), cleanup, spin_until_ns: None, _node: node })
    }

    /// Waits until the peer's four ports (its subscriber and listener on this side's channel,
    /// its publisher and notifier on the other) are registered, so that the first sample is not
    /// dropped. Not RT-safe (polls with sleeps).
    pub fn wait_for_peer(&self, timeout: Duration) -> Result<(), HandshakeError> {
        let start = Instant::now();
        loop {
            match self.missing_peer_ports() {
                None => return Ok(()),
                Some(missing) if start.elapsed() >= timeout => return Err(HandshakeError::TimedOut { prefix: self.names.prefix().to_owned(), peer: R::PEER, timeout, missing }),
                Some(_) => std::thread::sleep(HANDSHAKE_POLL),
            }
        }
    }

    /// The peer's ports not seen yet, state channel first; `None` when all are there.
    fn missing_peer_ports(&self) -> Option<String> {
        let (o, i) = (self.out.ports(), self.inp.ports());
        let (o_kind, i_kind) = (self.outbox.event, self.inbox.event);
        let mine = [(o.subscribers >= 1, format!("{o_kind} subscriber")), (o.listeners >= 1, format!("{o_kind} event listener"))];
        let theirs = [(i.publishers >= 1, format!("{i_kind} publisher")), (i.notifiers >= 1, format!("{i_kind} event notifier"))];
        let ordered = if R::SENDS_STATE { [mine, theirs] } else { [theirs, mine] };
        let missing: Vec<String> = ordered.into_iter().flatten().filter(|(ok, _)| !ok).map(|(_, n)| n).collect();
        (!missing.is_empty()).then(|| missing.join(", "))
    }

    /// True while the peer's publisher is registered. RT-safe (reads shared memory). A peer
    /// killed with `kill -9` stays registered until a dead-node cleanup.
    pub fn peer_connected(&self) -> bool {
        self.inp.ports().publishers >= 1
    }

    /// Non-blocking: drains the subscriber and returns the newest sample received, if any
    /// (older ones count in [`Self::skipped`]). Every sample is validated. **RT-safe.**
    pub fn try_recv_latest(&mut self) -> Result<Option<R::In>, ReceiveError> {
        self.inbox.drain_latest(|_| true)
    }

    /// Waits at most `timeout` for a sample with `seq >= min_seq` (event listener or bounded
    /// busy poll, per [`super::WaitMode`]) and returns the newest such; older ones are
    /// discarded and counted. `None` on timeout. **RT-safe.**
    pub fn wait_latest(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<R::In>, ReceiveError> {
        self.inbox.wait_latest(timeout, move |t| t.seq() >= min_seq, || Ok(false))
    }

    /// Samples received but not handed out (superseded by a newer one, or too old).
    pub fn skipped(&self) -> u64 {
        self.inbox.skipped
    }

    /// How this endpoint's waits wait.
    pub fn wait_mode(&self) -> WaitMode {
        self.inbox.mode
    }

    /// Sets the spin budget of a [`WaitMode::WakeAhead`] endpoint, ns (no effect in the other
    /// modes). **RT-safe.**
    pub fn set_spin_ns(&mut self, spin_ns: u64) {
        if let WaitMode::WakeAhead { .. } = self.inbox.mode {
            self.inbox.mode = WaitMode::WakeAhead { spin_ns };
        }
    }

    /// Wake-ahead controller: its next wait spins at least until `until_ns` (CLOCK_MONOTONIC);
    /// the torques say so to the plant, which then publishes the next state without the
    /// notify. `None`: it does not know yet (the torques ask for the notify). **RT-safe.**
    pub fn set_spin_until(&mut self, until_ns: Option<u64>) {
        self.spin_until_ns = until_ns;
    }

    /// [`WaitMode::WakeAhead`] waits whose spin budget ran out before the sample came (they
    /// then blocked on the event).
    pub fn spin_fallbacks(&self) -> u64 {
        self.inbox.spin_fallbacks
    }

    /// Samples published without the event notify (the peer said it was spinning for them).
    pub fn notifies_skipped(&self) -> u64 {
        self.outbox.notifies_skipped
    }

    /// Of [`Endpoint::notifies_skipped`], those notified late after all (the peer did not
    /// answer within the spin window: its timer was late).
    pub fn late_notifies(&self) -> u64 {
        self.outbox.late_notifies
    }

    /// The [`wait_window`] field this side writes into a sample stamped `t_ns`: how it will
    /// wait for the answer. RT-safe.
    fn advert(&self, t_ns: u64) -> u32 {
        match self.inbox.mode {
            WaitMode::Event => wait_window::EVENT,
            WaitMode::BusyPoll => wait_window::BUSY << wait_window::SHIFT,
            // The controller: its next wait starts after its timed wake, and spins from there.
            WaitMode::WakeAhead { .. } if !R::SENDS_STATE => match self.spin_until_ns {
                Some(u) if u > t_ns + 1_000 => wait_window::spin_window(((u - t_ns) / 1_000).min(u64::from(wait_window::MAX_WINDOW_US)) as u32),
                _ => wait_window::EVENT,
            },
            // The plant: its wait for the answer starts after this stamp and spins `spin_ns`.
            WaitMode::WakeAhead { spin_ns } => wait_window::spin_window((spin_ns / 1_000).min(u64::from(wait_window::MAX_WINDOW_US)) as u32),
        }
    }

    /// The test of [`Outbox::send_with`]: true at `now_ns` if the peer's newest sample (with
    /// `seq == answered_seq`) says it is still spinning then, so a sample sent before needs no
    /// notify. RT-safe.
    fn peer_spins(&self, answered_seq: u64) -> impl FnOnce(u64) -> bool {
        let last = self.inbox.peer_last;
        move |now_ns| match last {
            Some((seq, flags, t_ns)) if seq == answered_seq => wait_window::spins_at(flags, t_ns, now_ns, NOTIFY_MARGIN_NS),
            _ => false,
        }
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// What the dead-node cleanup at creation did.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }

    /// Raw access for tests and tools that need to inject a sample the endpoints would never
    /// write (a foreign layout version, a wrong kind): publishes `sample` verbatim. Not RT-safe;
    /// not for production code.
    #[doc(hidden)]
    pub fn __publish_raw(&mut self, sample: &R::Out) -> Result<(), PublishError> {
        let sample = *sample;
        // SAFETY: writes the whole sample.
        unsafe { self.outbox.send_with(|_| false, |p| p.write(sample)) }
    }
}

impl PlantEndpoint {
    /// The handshake ([`Endpoint::wait_for_peer`]) with the controller. Not RT-safe.
    pub fn wait_for_controller(&self, timeout: Duration) -> Result<(), HandshakeError> {
        self.wait_for_peer(timeout)
    }

    /// True while a controller's torque publisher is registered. RT-safe.
    pub fn controller_connected(&self) -> bool {
        self.peer_connected()
    }

    /// Publishes the state of tick `tick`, written in place into the shared-memory sample
    /// (zero-copy), stamped with `seq` (0, 1, 2, ... per call) and [`monotonic_ns`], then
    /// notifies the state event, unless the controller's answer to the previous state said
    /// that it spins for this one ([`wait_window`]). `flags`' upper 16 bits are the
    /// transport's (this side's wait window). Returns the stamp to match the answer. **RT-safe.**
    pub fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; NJ], qd: &[f64; NJ], flags: u32) -> Result<StateStamp, PublishError> {
        let (seq, pid, t_ns) = (self.next_seq, self.pid, monotonic_ns());
        // The answer to the previous state says how the controller waits for this one.
        let peer_spins = self.peer_spins(seq.wrapping_sub(1));
        let flags = (flags & !wait_window::MASK) | self.advert(t_ns);
        // SAFETY: every field of StateSample is written below.
        unsafe {
            self.outbox.send_with(peer_spins, |p| {
                addr_of_mut!((*p).header).write(SampleHeader { layout_version: LAYOUT_VERSION, kind: KIND_STATE, seq, t_ns });
                addr_of_mut!((*p).tick).write(tick);
                addr_of_mut!((*p).period_ns).write(period_ns);
                addr_of_mut!((*p).q).write(*q);
                addr_of_mut!((*p).qd).write(*qd);
                addr_of_mut!((*p).flags).write(flags);
                addr_of_mut!((*p).sender_pid).write(pid);
            })?;
        }
        self.next_seq += 1;
        Ok(StateStamp { seq, t_ns })
    }

    /// The newest torque received, if any ([`Endpoint::try_recv_latest`]). **RT-safe.**
    pub fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, ReceiveError> {
        self.try_recv_latest()
    }

    /// Waits at most `timeout` for a torque answering a state with `seq >= min_seq`
    /// ([`Endpoint::wait_latest`]). In wake-ahead, after a state sent without its notify (the
    /// controller said it would be spinning for it): if no answer comes within the spin window,
    /// the controller's timer was late and it may still sleep
    /// ([`ControllerEndpoint::sleep_until_or_state`]), so the state is notified then
    /// ([`Endpoint::late_notifies`]) and the wait spins one more window for the answer it
    /// wakes, then blocks. **RT-safe.**
    pub fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, ReceiveError> {
        self.inbox.wait_latest(timeout, move |t| t.seq() >= min_seq, || self.outbox.notify_late())
    }

    /// Torques received but not handed out.
    pub fn torques_skipped(&self) -> u64 {
        self.skipped()
    }

    /// `seq` the next [`Self::publish_state`] will use.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }
}

/// The controller's report that travels with a torque (for the plant's metrics and telemetry).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AnswerReport {
    /// Sliding variable s of eq. (4), rad/s.
    pub s: [f64; NJ],
    /// ||W||_F of the RBF weights after the step.
    pub weight_norm: f64,
    /// The robust term u of eq. (6) (u_st of eq. (7)), rad/s².
    pub u_st: [f64; NJ],
}

impl ControllerEndpoint {
    /// The handshake ([`Endpoint::wait_for_peer`]) with the plant. Not RT-safe.
    pub fn wait_for_plant(&self, timeout: Duration) -> Result<(), HandshakeError> {
        self.wait_for_peer(timeout)
    }

    /// True while a plant's state publisher is registered. RT-safe.
    pub fn plant_connected(&self) -> bool {
        self.peer_connected()
    }

    /// Waits at most `timeout` for a state and returns the newest one ([`Endpoint::wait_latest`]).
    /// **RT-safe.**
    pub fn wait_state(&mut self, timeout: Duration) -> Result<Option<StateSample>, ReceiveError> {
        self.wait_latest(0, timeout)
    }

    /// Wake-ahead: sleeps until `deadline_ns` (CLOCK_MONOTONIC) or until a state is there,
    /// whichever comes first: ppoll on the state event's socket, so that the plant's notify of
    /// a state this side did not wake in time for ([`PlantEndpoint::wait_torque`]) cuts the
    /// sleep short. A stale notification is drained and the sleep goes on. Returns true if it
    /// woke for the deadline, false for a state. **RT-safe** (the loop's timed wait).
    pub fn sleep_until_or_state(&mut self, deadline_ns: u64) -> Result<bool, ReceiveError> {
        loop {
            if self.inbox.subscriber.has_samples().map_err(|e| ReceiveError::Receive { sample: StateSample::NAME, error: e.into() })? {
                return Ok(false);
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(true);
            }
            self.inbox.block(Duration::from_nanos(deadline_ns - now))?;
        }
    }

    /// The newest state received, if any. **RT-safe.**
    pub fn try_recv_latest_state(&mut self) -> Result<Option<StateSample>, ReceiveError> {
        self.try_recv_latest()
    }

    /// States received but not handed out.
    pub fn states_skipped(&self) -> u64 {
        self.skipped()
    }

    /// Publishes the torque answering the state whose header is `answers`, with no report
    /// (s = 0, ||W||_F = 0). **RT-safe.**
    pub fn publish_torque(&mut self, answers: &SampleHeader, tau: &[f64; NJ], flags: u32, compute_ns: u64) -> Result<u64, PublishError> {
        self.publish_torque_report(answers, tau, &AnswerReport::default(), flags, compute_ns)
    }

    /// Publishes the torque answering the state whose header is `answers` (its `seq` becomes
    /// this sample's `seq`, its `t_ns` is echoed in `state_t_ns`), with the controller's
    /// [`AnswerReport`], which the plant uses for its tracking metrics and telemetry. Written
    /// in place, stamped with [`monotonic_ns`], then the torque event is notified unless the
    /// state answered said that the plant spins for the answer ([`wait_window`]). Returns the
    /// stamp written. **RT-safe.**
    pub fn publish_torque_report(&mut self, answers: &SampleHeader, tau: &[f64; NJ], report: &AnswerReport, flags: u32, compute_ns: u64) -> Result<u64, PublishError> {
        let (seq, pid, state_t_ns, t_ns) = (answers.seq, self.pid, answers.t_ns, monotonic_ns());
        let peer_spins = self.peer_spins(seq);
        let flags = (flags & !wait_window::MASK) | self.advert(t_ns);
        // SAFETY: every field of TorqueSample is written below.
        unsafe {
            self.outbox.send_with(peer_spins, |p| {
                addr_of_mut!((*p).header).write(SampleHeader { layout_version: LAYOUT_VERSION, kind: KIND_TORQUE, seq, t_ns });
                addr_of_mut!((*p).tau).write(*tau);
                addr_of_mut!((*p).flags).write(flags);
                addr_of_mut!((*p).sender_pid).write(pid);
                addr_of_mut!((*p).compute_ns).write(compute_ns);
                addr_of_mut!((*p).state_t_ns).write(state_t_ns);
                addr_of_mut!((*p).s).write(report.s);
                addr_of_mut!((*p).weight_norm).write(report.weight_norm);
                addr_of_mut!((*p).u_st).write(report.u_st);
            })?;
        }
        Ok(t_ns)
    }
}
