//! Samples exchanged between the `plant` and the `controller` processes through iceoryx2
//! shared memory (SPEC §5).
//!
//! Every type here is `#[repr(C)]`, `Copy`, fixed-size and free of pointers, so it can live in a
//! shared-memory segment mapped at different addresses in the two processes
//! ([`ZeroCopySend`]). Sizes and alignments are pinned by compile-time assertions: changing a
//! field must be a conscious act that also bumps [`LAYOUT_VERSION`].
//!
//! Each sample starts with a [`SampleHeader`]. The receiving side calls
//! [`StateSample::validate`] / [`TorqueSample::validate`] (the endpoints in
//! `rbfst_ipc::transport` do it for every sample they hand out), which rejects a sample written by a
//! build with another layout, or a sample of the wrong kind, with a [`SampleError`] that names the
//! field and the value found.
//!
//! Units: angles in rad, angular velocities in rad/s, torques in N m, times in ns.
//! All timestamps (`t_ns`) are `CLOCK_MONOTONIC` readings of the sender, so they can be compared
//! across the two processes on the same machine (see `rbfst_ipc::transport::monotonic_ns`).
//!
//! Real-time: everything in this module is `const` or plain arithmetic on the stack; nothing
//! allocates, locks, or logs.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
/// The joint count: the core's one name for it.
pub use rbfst_controller::NJ;

/// Version of the in-memory layout of the samples in this module. Bump it whenever a field of
/// [`SampleHeader`], [`StateSample`] or [`TorqueSample`] changes meaning, type, or position.
/// 4: the upper 16 bits of both samples' `flags` carry the sender's [`wait_window`] (3: u_st in
/// the torque).
pub const LAYOUT_VERSION: u32 = 4;

/// How the sender of a sample waits for the answer: bits 16..31 of `StateSample::flags` and
/// `TorqueSample::flags` (issue 22). The peer publishes its answer without the event notify
/// only while the sender is known to spin on its subscriber; the endpoints write and strip
/// these bits, the status bits ([`state_flags`], [`torque_flags`]) stay in bits 0..15.
pub mod wait_window {
    /// Shift of the field in `flags`.
    pub const SHIFT: u32 = 16;
    /// Mask of the field in `flags`.
    pub const MASK: u32 = 0xFFFF << SHIFT;
    /// Field value: the sender blocks on the event (it must be notified).
    pub const EVENT: u32 = 0;
    /// Field value: the sender busy-polls until the answer or its timeout (it never blocks on
    /// the event: no notify needed).
    pub const BUSY: u32 = 0xFFFF;
    /// Largest spin window a field can state, µs (a longer one is stated as this: conservative).
    pub const MAX_WINDOW_US: u32 = 0xFFFE;

    /// The field of a sender that spins on its subscriber until `t_ns + window_us` µs (its
    /// sample's stamp plus the window), then blocks on the event. Real-time safe.
    pub const fn spin_window(window_us: u32) -> u32 {
        let w = if window_us > MAX_WINDOW_US { MAX_WINDOW_US } else { window_us };
        w << SHIFT
    }

    /// The field of `flags` (0 ..= 0xFFFF). Real-time safe.
    pub const fn of(flags: u32) -> u32 {
        (flags & MASK) >> SHIFT
    }

    /// True if a sender whose sample carries `flags` and the stamp `t_ns` is still spinning at
    /// `now_ns + margin_ns` (so an answer published now needs no notify). Real-time safe.
    pub const fn spins_at(flags: u32, t_ns: u64, now_ns: u64, margin_ns: u64) -> bool {
        match of(flags) {
            EVENT => false,
            BUSY => true,
            w => now_ns.saturating_add(margin_ns) < t_ns.saturating_add(w as u64 * 1000),
        }
    }
}

/// `SampleHeader::kind` of a [`StateSample`] (ASCII `"STAT"`, little-endian when read as text).
pub const KIND_STATE: u32 = u32::from_le_bytes(*b"STAT");
/// `SampleHeader::kind` of a [`TorqueSample`] (ASCII `"TORQ"`).
pub const KIND_TORQUE: u32 = u32::from_le_bytes(*b"TORQ");

/// Status flags of a [`StateSample`] (`StateSample::flags`, a bit set).
pub mod state_flags {
    /// The plant is in its safe state (zero torque with joint damping, brakes) after too many
    /// consecutive deadline misses or a fault; the controller's torque is being ignored.
    pub const SAFE_STATE: u32 = 1 << 0;
    /// The state comes from the simulated plant (always set by the `plant` process today; a real
    /// robot driver would clear it).
    pub const SIMULATED: u32 = 1 << 1;
    /// A fault was deliberately injected into this sample (tests of the controller's guards).
    pub const FAULT_INJECTED: u32 = 1 << 2;
    /// The plant runs in lockstep: it waits for the torque answering this state, no deadline.
    pub const LOCKSTEP: u32 = 1 << 3;
    /// The torque answering the previous state did not arrive in time: the plant held the
    /// torque before it (a deadline miss was counted).
    pub const DEADLINE_MISSED: u32 = 1 << 4;
    /// Last sample of the run: the plant stops after this one; the controller may answer it
    /// and exit.
    pub const END_OF_RUN: u32 = 1 << 5;
    /// Every flag defined above.
    pub const ALL: u32 = SAFE_STATE | SIMULATED | FAULT_INJECTED | LOCKSTEP | DEADLINE_MISSED | END_OF_RUN;
    const _: () = assert!(ALL & super::wait_window::MASK == 0);
}

/// Status flags of a [`TorqueSample`] (`TorqueSample::flags`, a bit set).
pub mod torque_flags {
    /// The received state contained a NaN or an infinity; the torque is the safe torque.
    pub const FAULT_NONFINITE_STATE: u32 = 1 << 0;
    /// The received state was finite but outside the plausible range (joint limits, speed).
    pub const FAULT_OUT_OF_RANGE: u32 = 1 << 1;
    /// The received state was older than the controller accepts (its `t_ns` too far in the
    /// past, or its sequence number went backwards).
    pub const FAULT_STALE: u32 = 1 << 2;
    /// At least one joint torque was clamped to the joint's torque limit.
    pub const SATURATED: u32 = 1 << 3;
    /// `tau` is the controller's safe torque (zero or damping), not the control law's output.
    pub const SAFE_TORQUE: u32 = 1 << 4;
    /// The control law produced a non-finite torque; it was replaced by the safe torque.
    pub const FAULT_NONFINITE_OUTPUT: u32 = 1 << 5;
    /// States were skipped: the controller answered the newest one, older ones were dropped.
    pub const STATES_SKIPPED: u32 = 1 << 6;
    /// Every flag defined above.
    pub const ALL: u32 = FAULT_NONFINITE_STATE | FAULT_OUT_OF_RANGE | FAULT_STALE | SATURATED | SAFE_TORQUE | FAULT_NONFINITE_OUTPUT | STATES_SKIPPED;

    /// The torque sample's flags for the core's report flags (`rbfst_controller::controller::flags`):
    /// the controller process and a byte link (`plant --serial`) both map them so. Real-time safe.
    pub fn from_core(f: u32) -> u32 {
        use rbfst_controller::controller::flags as core;
        let map = [
            (core::FAULT_NONFINITE_STATE, FAULT_NONFINITE_STATE),
            (core::FAULT_OUT_OF_RANGE, FAULT_OUT_OF_RANGE),
            (core::FAULT_NONFINITE_TORQUE | core::FAULT_NONFINITE_REFERENCE, FAULT_NONFINITE_OUTPUT),
            (core::SATURATED, SATURATED),
            (core::SAFE_TORQUE, SAFE_TORQUE),
        ];
        map.iter().filter(|(c, _)| f & c != 0).fold(0, |out, (_, w)| out | w)
    }
    const _: () = assert!(ALL & super::wait_window::MASK == 0);
}

/// Common header of every sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("rbfst::SampleHeader")]
pub struct SampleHeader {
    /// Layout version of the sender's build; must equal [`LAYOUT_VERSION`] (dimensionless).
    pub layout_version: u32,
    /// Which sample this is: [`KIND_STATE`] or [`KIND_TORQUE`] (dimensionless tag).
    pub kind: u32,
    /// Sequence number (dimensionless). For a state: the plant's publication counter, starting
    /// at 0 and increasing by 1 per published state. For a torque: the `seq` of the state it
    /// answers.
    pub seq: u64,
    /// Sender's `CLOCK_MONOTONIC` time stamp when the sample was written, ns.
    pub t_ns: u64,
}

/// Joint state published by the plant every tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rbfst::StateSample")]
pub struct StateSample {
    /// Header; `kind` = [`KIND_STATE`].
    pub header: SampleHeader,
    /// Plant tick index (dimensionless). Simulated time is `tick * period_ns` ns, never the
    /// wall clock (SPEC §5).
    pub tick: u64,
    /// Plant period, ns (default 1 000 000 = 1 ms).
    pub period_ns: u64,
    /// Joint positions q, rad.
    pub q: [f64; NJ],
    /// Joint velocities qd, rad/s.
    pub qd: [f64; NJ],
    /// Status bits, see [`state_flags`].
    pub flags: u32,
    /// Process id of the plant that wrote the sample (dimensionless; 0 when unknown). The
    /// controller uses it to tell a new plant process from the old one after a gap.
    pub sender_pid: u32,
}

/// Joint torques published by the controller in answer to one [`StateSample`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rbfst::TorqueSample")]
pub struct TorqueSample {
    /// Header; `kind` = [`KIND_TORQUE`], `seq` = `seq` of the state answered, `t_ns` = the
    /// controller's send time stamp.
    pub header: SampleHeader,
    /// Commanded joint torques tau, N m.
    pub tau: [f64; NJ],
    /// Status bits, see [`torque_flags`].
    pub flags: u32,
    /// Process id of the controller that wrote the sample (dimensionless; 0 when unknown). The
    /// plant watches this process (pidfd) to tell a dead controller from a late one, and
    /// counts a new pid as a controller restart.
    pub sender_pid: u32,
    /// Controller compute time for this answer (state received to torque written), ns.
    pub compute_ns: u64,
    /// `header.t_ns` of the state answered (the plant's stamp echoed back), ns. Lets the plant
    /// compute the cycle latency `now - state_t_ns` without keeping a table of its own.
    pub state_t_ns: u64,
    /// Sliding variable s of eq. (4) at the state answered, rad/s (for the plant's metrics).
    pub s: [f64; NJ],
    /// ||W||_F of the RBF weights after this step (0 for laws without RBF).
    pub weight_norm: f64,
    /// The robust term u of eq. (6), rad/s²: u_st of eq. (7) for the super-twisting laws,
    /// -K sign(s) for SMC, 0 for RBF (for the plant's telemetry).
    pub u_st: [f64; NJ],
}

// Layout pinned at compile time: 24 + 8 + 8 + 48 + 48 + 4 + 4 = 144; 24 + 48 + 4 + 4 + 8 + 8 + 48 + 8 + 48 = 200.
const _: () = assert!(core::mem::size_of::<SampleHeader>() == 24);
const _: () = assert!(core::mem::align_of::<SampleHeader>() == 8);
const _: () = assert!(core::mem::size_of::<StateSample>() == 144);
const _: () = assert!(core::mem::align_of::<StateSample>() == 8);
const _: () = assert!(core::mem::size_of::<TorqueSample>() == 200);
const _: () = assert!(core::mem::align_of::<TorqueSample>() == 8);
const _: () = assert!(core::mem::offset_of!(StateSample, header) == 0);
const _: () = assert!(core::mem::offset_of!(TorqueSample, header) == 0);
const _: () = assert!(core::mem::offset_of!(StateSample, q) == 40);
const _: () = assert!(core::mem::offset_of!(StateSample, flags) == 136);
const _: () = assert!(core::mem::offset_of!(TorqueSample, compute_ns) == 80);

/// A received sample that this build cannot interpret.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SampleError {
    /// `header.layout_version` differs from this build's [`LAYOUT_VERSION`].
    #[error(
        "{sample}: field `header.layout_version` is {found}, this build expects {expected} \
         (plant and controller were built from different versions of rbfst-wire)"
    )]
    LayoutVersion {
        /// Which sample type was being validated ("StateSample" or "TorqueSample").
        sample: &'static str,
        /// Value found in the sample.
        found: u32,
        /// [`LAYOUT_VERSION`].
        expected: u32,
    },
    /// `header.kind` is not the tag of the expected sample type.
    #[error("{sample}: field `header.kind` is {found:#010x}, expected {expected:#010x}")]
    Kind {
        /// Which sample type was being validated.
        sample: &'static str,
        /// Value found in the sample.
        found: u32,
        /// [`KIND_STATE`] or [`KIND_TORQUE`].
        expected: u32,
    },
}

impl SampleHeader {
    /// A header of this build's layout.
    pub const fn new(kind: u32, seq: u64, t_ns: u64) -> Self {
        Self { layout_version: LAYOUT_VERSION, kind, seq, t_ns }
    }

    /// Checks `layout_version` and `kind`. Real-time safe.
    pub const fn validate(&self, expected_kind: u32, sample: &'static str) -> Result<(), SampleError> {
        if self.layout_version != LAYOUT_VERSION {
            return Err(SampleError::LayoutVersion { sample, found: self.layout_version, expected: LAYOUT_VERSION });
        }
        if self.kind != expected_kind {
            return Err(SampleError::Kind { sample, found: self.kind, expected: expected_kind });
        }
        Ok(())
    }
}

impl StateSample {
    /// An all-zero state of this build's layout (seq 0, tick 0, q = qd = 0, no flags).
    pub const fn zeroed() -> Self {
        Self { header: SampleHeader::new(KIND_STATE, 0, 0), tick: 0, period_ns: 0, q: [0.0; NJ], qd: [0.0; NJ], flags: 0, sender_pid: 0 }
    }

    /// Checks that the sample was written with this build's layout and is a state sample.
    /// Real-time safe.
    pub const fn validate(&self) -> Result<(), SampleError> {
        self.header.validate(KIND_STATE, "StateSample")
    }

    /// True when every entry of `q` and `qd` is finite. Real-time safe.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(self.qd.iter()).all(|v| v.is_finite())
    }

    /// Simulated time of this state, ns (`tick * period_ns`, saturating).
    pub const fn sim_time_ns(&self) -> u64 {
        self.tick.saturating_mul(self.period_ns)
    }

    /// True when `flag` (one or more [`state_flags`] bits) is set.
    pub const fn has(&self, flag: u32) -> bool {
        self.flags & flag == flag
    }
}

impl TorqueSample {
    /// An all-zero torque of this build's layout.
    pub const fn zeroed() -> Self {
        Self { header: SampleHeader::new(KIND_TORQUE, 0, 0), tau: [0.0; NJ], flags: 0, sender_pid: 0, compute_ns: 0, state_t_ns: 0, s: [0.0; NJ], weight_norm: 0.0, u_st: [0.0; NJ] }
    }

    /// Checks that the sample was written with this build's layout and is a torque sample.
    /// Real-time safe.
    pub const fn validate(&self) -> Result<(), SampleError> {
        self.header.validate(KIND_TORQUE, "TorqueSample")
    }

    /// True when every entry of `tau` is finite. Real-time safe.
    pub fn is_finite(&self) -> bool {
        self.tau.iter().all(|v| v.is_finite())
    }

    /// True when `flag` (one or more [`torque_flags`] bits) is set.
    pub const fn has(&self, flag: u32) -> bool {
        self.flags & flag == flag
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_samples_validate() {
        assert_eq!(StateSample::zeroed().validate(), Ok(()));
        assert_eq!(TorqueSample::zeroed().validate(), Ok(()));
    }

    #[test]
    fn wrong_layout_version_names_field_and_value() {
        let mut s = StateSample::zeroed();
        s.header.layout_version = 99;
        let e = s.validate().unwrap_err();
        assert_eq!(e, SampleError::LayoutVersion { sample: "StateSample", found: 99, expected: LAYOUT_VERSION });
        let msg = e.to_string();
        assert!(msg.contains("header.layout_version"), "{msg}");
        assert!(msg.contains("99"), "{msg}");
    }

    #[test]
    fn wrong_kind_names_field_and_value() {
        let mut t = TorqueSample::zeroed();
        t.header.kind = KIND_STATE;
        let msg = t.validate().unwrap_err().to_string();
        assert!(msg.contains("header.kind"), "{msg}");
        assert!(msg.contains(&format!("{KIND_STATE:#010x}")), "{msg}");
    }

    #[test]
    fn flags_are_distinct_bits() {
        assert_eq!(state_flags::ALL.count_ones(), 6);
        assert_eq!(torque_flags::ALL.count_ones(), 7);
    }

    #[test]
    fn wait_window_round_trips_and_decides() {
        use wait_window::*;
        assert_eq!(of(spin_window(50) | state_flags::SIMULATED), 50);
        assert_eq!(of(spin_window(1 << 20)), MAX_WINDOW_US, "a long window saturates below BUSY");
        assert_eq!(of(BUSY << SHIFT), BUSY);
        // An event waiter always needs the notify; a busy one never.
        assert!(!spins_at(state_flags::SIMULATED, 1_000, 1_000, 0));
        assert!(spins_at(BUSY << SHIFT, 0, u64::MAX - 1, 10));
        // A 50 µs window after a stamp at 1 ms: spinning at 1.040 ms (+5 µs margin), not at 1.046.
        assert!(spins_at(spin_window(50), 1_000_000, 1_040_000, 5_000));
        assert!(!spins_at(spin_window(50), 1_000_000, 1_046_000, 5_000));
    }

    #[test]
    fn type_names_are_stable() {
        // iceoryx2 compares these (with size and alignment) when a port opens a service.
        assert_eq!(unsafe { <StateSample as ZeroCopySend>::type_name() }, "rbfst::StateSample");
        assert_eq!(unsafe { <TorqueSample as ZeroCopySend>::type_name() }, "rbfst::TorqueSample");
    }
}
