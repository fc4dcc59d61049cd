//! The controller's wake-ahead schedule (`--wait wake-ahead[:LEAD_US]`, issue 22): when the
//! next state is due (the plant's deadline grid, tick × period from the first state, corrected
//! by each observed stamp), how long before it to wake (LEAD), and how long to spin after.
//! Parameters in [`WakeAheadParams`], state in [`WakeAheadState`]; all of it is plain arithmetic
//! on the stack (**RT-safe**).

/// Smallest and largest LEAD chosen from the measured timer lateness, ns.
pub const LEAD_MIN_NS: u64 = 5_000;
/// See [`LEAD_MIN_NS`]; also never more than [`LEAD_MAX_SHARE`] of the period.
pub const LEAD_MAX_NS: u64 = 200_000;
/// The measured LEAD is at most the period divided by this: the spin before each state then
/// takes at most a twentieth of a core (5 % of the 15 % that issue 22 allows a process), at any
/// rate. A timer later than that wakes the controller after the state, which it then reads at once.
pub const LEAD_MAX_SHARE: u64 = 20;
/// LEAD while the first second's timer lateness is being measured, ns.
pub const LEAD_START_NS: u64 = 50_000;
/// Spin budget beyond twice the LEAD, ns: covers the plant's own timer lateness.
pub const SPIN_MARGIN_NS: u64 = 30_000;
/// The plant's spin window in wake-ahead mode, ns: a twentieth of the period, 10 to 100 µs
/// (the answer comes a few µs after the state when the controller spins for it; a later one
/// is waited for on the event). Not on the loop path.
pub fn plant_spin_ns(period_ns: u64) -> u64 {
    (period_ns / 20).clamp(10_000, 100_000)
}

/// Bins of the lateness histogram (1 µs each; the last bin holds everything above).
const BINS: usize = 512;

/// The parameters of the schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WakeAheadParams {
    /// The plant's period, ns.
    pub period_ns: u64,
    /// LEAD given on the command line or in the configuration, ns; `None`: measured.
    pub lead_ns: Option<u64>,
    /// Length of the lateness measurement, ns (1 s by default).
    pub calibrate_ns: u64,
}

impl WakeAheadParams {
    /// The schedule of a plant ticking every `period_ns`, with the given LEAD (µs) or a
    /// measured one. Not on the loop path.
    pub fn new(period_ns: u64, lead_us: Option<u32>) -> Self {
        Self { period_ns, lead_ns: lead_us.map(|l| u64::from(l) * 1_000), calibrate_ns: 1_000_000_000 }
    }

    /// The largest LEAD the measurement may choose, ns.
    pub fn lead_max_ns(&self) -> u64 {
        LEAD_MAX_NS.min(self.period_ns / LEAD_MAX_SHARE).max(LEAD_MIN_NS)
    }

    /// Wake-ups measured before the LEAD is chosen.
    pub fn calibration_wakes(&self) -> u32 {
        (self.calibrate_ns / self.period_ns.max(1)).clamp(1, u64::from(u32::MAX)) as u32
    }
}

/// Where the schedule stands: the deadline grid, the lateness measured so far, the LEAD chosen.
#[derive(Clone, Copy, Debug)]
pub struct WakeAheadState {
    /// The plant's deadline of tick 0 (CLOCK_MONOTONIC ns): min over states of `t_ns - tick × period`.
    base_ns: Option<u64>,
    /// The plant seen last (its pid) and its last tick.
    plant_pid: u32,
    last_tick: u64,
    /// The state was published in lockstep (no deadline grid: no timed wake).
    lockstep: bool,
    /// Timer lateness of the first wake-ups, 1 µs bins.
    bins: [u32; BINS],
    measured: u32,
    /// LEAD in use, ns (0: not started).
    lead_ns: u64,
    /// p99.9 of the measured lateness, ns, once measured.
    timer_p999_ns: Option<u64>,
    /// Timed wakes done.
    pub wakes: u64,
}

impl Default for WakeAheadState {
    fn default() -> Self {
        Self { base_ns: None, plant_pid: 0, last_tick: 0, lockstep: false, bins: [0; BINS], measured: 0, lead_ns: 0, timer_p999_ns: None, wakes: 0 }
    }
}

impl WakeAheadState {
    /// Takes a state (its tick, stamp, plant pid, lockstep flag) into the deadline grid. A new
    /// plant or a tick that went back restarts the grid. **RT-safe.**
    pub fn observe(&mut self, p: &WakeAheadParams, tick: u64, t_ns: u64, plant_pid: u32, lockstep: bool) {
        let grid = t_ns.saturating_sub(tick.saturating_mul(p.period_ns));
        let restart = self.base_ns.is_none() || plant_pid != self.plant_pid || tick < self.last_tick;
        self.base_ns = Some(match self.base_ns {
            Some(b) if !restart => b.min(grid),
            _ => grid,
        });
        self.plant_pid = plant_pid;
        self.last_tick = tick;
        self.lockstep = lockstep;
    }

    /// The LEAD in use, ns. **RT-safe.**
    pub fn lead_ns(&self, p: &WakeAheadParams) -> u64 {
        match (p.lead_ns, self.lead_ns) {
            (Some(l), _) => l,
            (None, 0) => LEAD_START_NS.min(p.lead_max_ns()),
            (None, l) => l,
        }
    }

    /// When the next state is due, ns (CLOCK_MONOTONIC); `None` before the first state or in
    /// lockstep. **RT-safe.**
    pub fn next_due_ns(&self, p: &WakeAheadParams) -> Option<u64> {
        let base = self.base_ns.filter(|_| !self.lockstep)?;
        Some(base.saturating_add((self.last_tick + 1).saturating_mul(p.period_ns)))
    }

    /// When to wake for the next state: LEAD before it is due. **RT-safe.**
    pub fn next_wake_ns(&self, p: &WakeAheadParams) -> Option<u64> {
        self.next_due_ns(p).map(|d| d.saturating_sub(self.lead_ns(p)))
    }

    /// Spin budget after a timed wake, ns: twice the LEAD plus [`SPIN_MARGIN_NS`], at most
    /// half a period. **RT-safe.**
    pub fn spin_ns(&self, p: &WakeAheadParams) -> u64 {
        (2 * self.lead_ns(p) + SPIN_MARGIN_NS).min(p.period_ns / 2)
    }

    /// Records a timed wake: asked for `target_ns`, running at `now_ns`. During the first
    /// [`WakeAheadParams::calibration_wakes`] it measures the lateness; then, unless a LEAD was
    /// given, the LEAD becomes its p99.9, clamped to [`LEAD_MIN_NS`] ..= `lead_max_ns`. **RT-safe.**
    pub fn woke(&mut self, p: &WakeAheadParams, target_ns: u64, now_ns: u64) {
        self.wakes += 1;
        if self.timer_p999_ns.is_some() {
            return;
        }
        let late_us = (now_ns.saturating_sub(target_ns) / 1_000) as usize;
        self.bins[late_us.min(BINS - 1)] += 1;
        self.measured += 1;
        if self.measured >= p.calibration_wakes() {
            let p999 = self.quantile_ns(0.999);
            self.timer_p999_ns = Some(p999);
            self.lead_ns = p999.clamp(LEAD_MIN_NS, p.lead_max_ns());
        }
    }

    /// The `q` quantile of the measured lateness, ns (upper edge of its 1 µs bin).
    fn quantile_ns(&self, q: f64) -> u64 {
        let need = ((f64::from(self.measured) * q).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= need {
                return (i as u64 + 1) * 1_000;
            }
        }
        BINS as u64 * 1_000
    }

    /// p99.9 of the first second's timer lateness, ns, once measured.
    pub fn timer_p999_ns(&self) -> Option<u64> {
        self.timer_p999_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_follows_the_earliest_stamp_and_restarts_with_a_new_plant() {
        let p = WakeAheadParams::new(1_000_000, None);
        let mut s = WakeAheadState::default();
        assert_eq!(s.next_wake_ns(&p), None, "no state, no schedule");
        s.observe(&p, 10, 10_000_000 + 7_000, 42, false);
        assert_eq!(s.next_due_ns(&p), Some(11_007_000));
        // A stamp closer to the deadline corrects the grid; a later one does not.
        s.observe(&p, 11, 11_002_000, 42, false);
        assert_eq!(s.next_due_ns(&p), Some(12_002_000));
        s.observe(&p, 12, 12_050_000, 42, false);
        assert_eq!(s.next_due_ns(&p), Some(13_002_000));
        assert_eq!(s.next_wake_ns(&p), Some(13_002_000 - LEAD_START_NS));
        // A new plant restarts the grid.
        s.observe(&p, 0, 90_000_000, 43, false);
        assert_eq!(s.next_due_ns(&p), Some(91_000_000));
        // Lockstep: no deadline grid.
        s.observe(&p, 1, 90_100_000, 43, true);
        assert_eq!(s.next_wake_ns(&p), None);
    }

    #[test]
    fn lead_is_the_clamped_p999_of_the_first_second() {
        let p = WakeAheadParams::new(1_000_000, None);
        let mut s = WakeAheadState::default();
        // 1000 wakes: 998 at 3 µs late, 2 at 30 µs: p99.9 is in the 30 µs bin.
        for i in 0..1000u64 {
            let late = if i % 500 == 7 { 30_000 } else { 3_000 };
            s.woke(&p, 1_000_000 * i, 1_000_000 * i + late);
        }
        assert_eq!(s.timer_p999_ns(), Some(31_000));
        assert_eq!(s.lead_ns(&p), 31_000);
        assert_eq!(s.spin_ns(&p), 2 * 31_000 + SPIN_MARGIN_NS);
        // Clamped below and above; a given LEAD wins.
        let mut quiet = WakeAheadState::default();
        for i in 0..1000u64 {
            quiet.woke(&p, i, i);
        }
        assert_eq!(quiet.lead_ns(&p), LEAD_MIN_NS);
        let mut noisy = WakeAheadState::default();
        for i in 0..1000u64 {
            noisy.woke(&p, 0, 120_000 + i);
        }
        assert_eq!(noisy.timer_p999_ns(), Some(121_000));
        assert_eq!(noisy.lead_ns(&p), 50_000, "at most a twentieth of the 1 ms period");
        let fast = WakeAheadParams::new(100_000, None);
        let mut slow = WakeAheadState::default();
        for i in 0..10_000u64 {
            slow.woke(&fast, 0, 400_000 + i);
        }
        assert_eq!(slow.lead_ns(&fast), LEAD_MIN_NS, "a twentieth of 100 µs, raised to the 5 µs floor");
        assert_eq!(slow.spin_ns(&fast), 2 * LEAD_MIN_NS + SPIN_MARGIN_NS);
        let slower = WakeAheadParams::new(250_000, None);
        let mut s4k = WakeAheadState::default();
        for i in 0..4_000u64 {
            s4k.woke(&slower, 0, 400_000 + i);
        }
        assert_eq!(s4k.lead_ns(&slower), 12_500, "a twentieth of the 250 µs period");
        assert_eq!(s4k.spin_ns(&WakeAheadParams::new(100_000, Some(40))), 50_000, "the spin is at most half a period");
        assert_eq!(slow.lead_ns(&WakeAheadParams::new(100_000, Some(12))), 12_000);
    }
}
