//! What the bridge's loop keeps: the per-cycle record for the statistics thread, the
//! counters, the robot's identity, the session and the loop's state.

use super::*;

/// One cycle, as the statistics thread sees it.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct CycleRec {
    /// Since the previous package, ns (0 for the first of a session).
    pub(super) interval_ns: u64,
    /// State published → its torque received, ns (0: none).
    pub(super) answer_ns: u64,
    /// The controller's compute time, ns.
    pub(super) compute_ns: u64,
    /// Package decoded → inputs written, ns (0: none written).
    pub(super) residence_ns: u64,
    pub(super) written: bool,
    pub(super) safe: bool,
    /// Robot tick and timestamp of the state answered.
    pub(super) tick: u64,
    pub(super) ts: f64,
    /// The envelope's output this cycle (written, or would have been in a dry run), and the
    /// phase that computed it.
    pub(super) has_torque: bool,
    pub(super) tau: [f64; NJ],
    /// The controller's torque, gravity removed, before the clamp (when it answered).
    pub(super) request: Option<[f64; NJ]>,
    pub(super) phase: Option<Phase>,
    /// At most two envelope events happen in one cycle (a trip, and the stop it reaches).
    pub(super) events: [Option<Event>; 2],
}

impl CycleRec {
    pub(super) fn note(&mut self, e: Event) {
        if let Some(slot) = self.events.iter_mut().find(|x| x.is_none()) {
            *slot = Some(e);
        }
    }
}

/// Envelope events, told by the statistics thread (the loop does not log them).
#[derive(Clone, Copy, Debug)]
pub(super) enum Event {
    /// A stop began (`ramp`: with a ramp out; false: nothing had been written).
    Tripped { reason: StopReason, ramp: bool },
    /// The soft start ended: tracking.
    Tracking { cycles: u64 },
    /// Torque 0 reached: nothing is written any more.
    Stopped { ramp_out_cycles: u64 },
    /// Dry run: a guard would have fired (first time of its kind).
    WouldTrip(StopReason),
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub(super) struct Counters {
    pub(super) states_published: u64,
    pub(super) torques_written: u64,
    pub(super) no_answer: u64,
    pub(super) nonfinite_torques: u64,
    pub(super) duplicates: u64,
    pub(super) bad_packages: u64,
    pub(super) connects: u64,
    pub(super) reconnects: u64,
    pub(super) connect_failures: u64,
    pub(super) sessions_lost: u64,
    pub(super) time_rebases: u64,
    pub(super) safe_state_samples: u64,
    pub(super) transport_errors: u64,
    pub(super) packages_received: u64,
    pub(super) packages_skipped: u64,
    pub(super) frames_skipped: u64,
    pub(super) text_messages: u64,
    pub(super) records_dropped: u64,
    /// Dry run: cycles in which a torque would have been written.
    pub(super) would_write: u64,
    /// States on which a guard fired (in a dry run: would have fired), by guard.
    pub(super) speed_guard: u64,
    pub(super) workspace_guard: u64,
}

/// What the robot turned out to be.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub(super) struct RobotInfo {
    pub(super) controller_version: Option<String>,
    pub(super) protocol: Option<u16>,
    pub(super) torque_mode: Option<bool>,
    pub(super) frequency_hz: Option<f64>,
    pub(super) period_ns: Option<u64>,
}

/// The bridge's own time base and the last state, kept across sessions.
pub(super) struct Timebase {
    pub(super) t0: Option<f64>,
    pub(super) last_ts: f64,
    pub(super) last_tick: Option<u64>,
    pub(super) q: [f64; NJ],
    pub(super) qd: [f64; NJ],
}

pub(super) struct Session {
    pub(super) client: RtdeClient,
    /// The input recipe (torque mode, or a dry run's check that the registers are free).
    pub(super) input_id: Option<u8>,
    /// Input packages are sent (torque mode and not a dry run).
    pub(super) writes: bool,
    pub(super) period_ns: u64,
}

/// What the loop works on, besides the session.
pub(super) struct Loop<'a> {
    pub(super) ep: &'a mut PlantEndpoint,
    pub(super) tb: &'a mut Timebase,
    pub(super) c: &'a mut Counters,
    pub(super) stats: &'a mut rtrb::Producer<CycleRec>,
    pub(super) watchdog: &'a mut i32,
    pub(super) model: &'a Model<f64>,
    pub(super) ws: &'a mut Workspace<f64>,
    pub(super) env: &'a mut Envelope,
    pub(super) lim: &'a Limits,
}

pub(super) enum SessionEnd {
    Stop,
    Lost(String),
}

pub(super) fn sleep_unless_stopped(d: Duration, stop: &AtomicBool) -> bool {
    let until = Instant::now() + d;
    while Instant::now() < until {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10).min(until.saturating_duration_since(Instant::now())));
    }
    !stop.load(Ordering::Relaxed)
}
