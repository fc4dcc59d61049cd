//! The plant's safety supervisor: a pure state machine (Normal, Holding after a miss, Safe
//! with joint damping, Braked) fed once per tick with what became of the controller's answer,
//! and the torque command that follows. Used by the iceoryx2 plant loop and the UR emulator.

use rbfst_controller::JointVec;

/// The supervisor's mode during a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The last answer was applicable: its torque is applied.
    Normal,
    /// One or more ticks without an applicable torque (fewer than the miss limit): the last
    /// applicable torque is held.
    Holding,
    /// Zero command plus joint damping `-D qd` (the plant's safe torque).
    Safe,
    /// Holding brakes: every joint at rest where it is.
    Braked,
}

/// What became of the answer due at this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Answer {
    /// An applicable torque (finite, within the limits), N m: on time, or late but still
    /// before this tick's deadline.
    Valid(JointVec<f64>),
    /// A torque arrived but is not applied: non-finite, beyond the limits, or dropped by an
    /// injected fault. The previous torque is held.
    Rejected,
    /// No torque. `due`: a state was published that it should have answered (a deadline
    /// miss); otherwise (a stale tick) it only counts towards the miss limit.
    Missing {
        /// A published state went unanswered.
        due: bool,
    },
}

/// A fault of the plant itself that latches the safe state to the end of the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Latch {
    /// A joint beyond its speed or position limit (a UR's protective stop): safe, then brakes
    /// after the brake delay.
    ProtectiveStop,
    /// The integration diverged: the plant halts, brakes at the next tick.
    Diverged,
}

/// Why the safe state was entered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// `miss_limit` consecutive ticks without an applicable torque.
    MissLimit,
    /// A tick without an applicable torque once the peer's process had exited.
    PeerDead,
    /// [`Latch::ProtectiveStop`].
    ProtectiveStop,
    /// [`Latch::Diverged`].
    Diverged,
}

/// The torque the plant applies over the tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// This torque, N m (Normal: the fresh one; Holding: the last applicable one).
    Torque(JointVec<f64>),
    /// The plant's safe torque (joint damping).
    Damping,
    /// Holding brakes: joint velocities zero, no integration.
    Brakes,
}

/// Parameters of the supervisor (fixed for a run).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupervisorParams {
    /// Consecutive ticks without an applicable torque before the safe state (K >= 1).
    pub miss_limit: u32,
    /// Ticks in the safe state before the brakes engage (0: at once).
    pub brake_ticks: u64,
    /// An applicable torque leaves the safe state while damping (the plant); `false`: only
    /// once braked (URScript's `stopj` finishes before the program resumes).
    pub resume_from_damping: bool,
    /// The run starts braked (the UR emulator's program waits for torque control).
    pub start_braked: bool,
}

/// Fault counters, exact over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Published states whose answer did not arrive in time.
    pub misses: u64,
    /// Torques that arrived but were not applied.
    pub rejected_torques: u64,
    /// Entries into the safe state (every cause).
    pub safe_stops: u64,
    /// Largest number of consecutive ticks without an applicable torque at a safe-state entry
    /// by the miss limit or the peer's death.
    pub detect_periods_max: u64,
}

/// What [`Supervisor::supervise`] decided this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Transition {
    /// The safe state was entered at this tick, and why.
    pub entered: Option<Cause>,
    /// The safe state (or the brakes) was left at this tick: an applicable torque arrived.
    pub left_safe: bool,
    /// A deadline miss ([`Answer::Missing`] with `due`).
    pub missed: bool,
    /// Consecutive ticks without an applicable torque at the entry (0 without one).
    pub detect_periods: u32,
}

/// The supervisor's state. Real-time safe: no allocation, no I/O.
#[derive(Clone, Debug)]
pub struct Supervisor {
    params: SupervisorParams,
    held: JointVec<f64>,
    consecutive: u32,
    safe: bool,
    braked: bool,
    safe_since: u64,
    latched: bool,
    brake_now: bool,
    counters: Counters,
}

impl Supervisor {
    /// A supervisor in Normal mode holding zero torque (or braked, with `start_braked`).
    pub fn new(params: SupervisorParams) -> Self {
        let b = params.start_braked;
        Supervisor { params, held: JointVec::zeros(), consecutive: 0, safe: b, braked: b, safe_since: 0, latched: false, brake_now: false, counters: Counters::default() }
    }

    /// The mode of the current tick.
    pub fn mode(&self) -> Mode {
        match (self.safe, self.braked, self.consecutive) {
            (true, true, _) => Mode::Braked,
            (true, false, _) => Mode::Safe,
            (false, _, 0) => Mode::Normal,
            (false, _, _) => Mode::Holding,
        }
    }

    /// The safe state (damping or brakes) is on.
    pub fn is_safe(&self) -> bool {
        self.safe
    }

    /// The safe state is latched by a plant fault: no torque leaves it.
    pub fn is_latched(&self) -> bool {
        self.latched
    }

    /// Consecutive ticks without an applicable torque.
    pub fn consecutive(&self) -> u32 {
        self.consecutive
    }

    /// The counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    fn enter(&mut self, k: u64, cause: Cause) {
        self.safe = true;
        self.braked = false;
        self.safe_since = k;
        self.counters.safe_stops += 1;
        if matches!(cause, Cause::MissLimit | Cause::PeerDead) {
            self.counters.detect_periods_max = self.counters.detect_periods_max.max(u64::from(self.consecutive));
        }
    }

    /// A plant fault at tick `k`: the safe state from now to the end. Returns the entry's
    /// cause when the plant was not safe yet. Real-time safe.
    pub fn latch(&mut self, k: u64, fault: Latch) -> Option<Cause> {
        self.latched = true;
        if fault == Latch::Diverged {
            self.brake_now = true;
        }
        if self.safe {
            return None;
        }
        let cause = match fault {
            Latch::ProtectiveStop => Cause::ProtectiveStop,
            Latch::Diverged => Cause::Diverged,
        };
        self.enter(k, cause);
        Some(cause)
    }

    /// One tick's answer at tick `k`. `peer_dead` is asked only when the tick goes without an
    /// applicable torque outside the safe state (the caller may poke its watch there). Real-time
    /// safe when `peer_dead` is.
    pub fn supervise(&mut self, k: u64, answer: Answer, peer_dead: impl FnOnce() -> bool) -> Transition {
        let mut tr = Transition::default();
        match answer {
            Answer::Valid(tau) => {
                self.held = tau;
                self.consecutive = 0;
                let may_resume = self.braked || self.params.resume_from_damping;
                if self.safe && !self.latched && may_resume {
                    self.safe = false;
                    self.braked = false;
                    tr.left_safe = true;
                }
            }
            Answer::Rejected => {
                self.counters.rejected_torques += 1;
                self.consecutive += 1;
            }
            Answer::Missing { due } => {
                if due {
                    tr.missed = true;
                    self.counters.misses += 1;
                }
                self.consecutive += 1;
            }
        }
        if !self.safe && self.consecutive > 0 {
            let died = peer_dead();
            if died || self.consecutive >= self.params.miss_limit {
                let cause = if died { Cause::PeerDead } else { Cause::MissLimit };
                self.enter(k, cause);
                tr.entered = Some(cause);
                tr.detect_periods = self.consecutive;
            }
        }
        tr
    }

    /// The command for tick `k`, after [`Supervisor::supervise`]: engages the brakes once the
    /// brake delay is over, at once after a divergence, or (`at_rest`, from the tick after the
    /// entry on) when the arm has come to rest. Real-time safe.
    pub fn command(&mut self, k: u64, at_rest: bool) -> Command {
        if self.safe && !self.braked && (self.brake_now || k - self.safe_since >= self.params.brake_ticks || (at_rest && k > self.safe_since)) {
            self.braked = true;
        }
        match self.mode() {
            Mode::Normal | Mode::Holding => Command::Torque(self.held),
            Mode::Safe => Command::Damping,
            Mode::Braked => Command::Brakes,
        }
    }
}

#[cfg(test)]
#[path = "supervisor_tests.rs"]
mod tests;
