//! The schedule of a real-time two-process run, so that `rbfst sim --replay RUN.json` can
//! reproduce the run to the last bit.
//!
//! A real-time run differs from `rbfst sim --delay-samples 1` only in its timing: the
//! controller takes the newest state when it wakes (older queued states are skipped), and an
//! answer that does not reach the plant before the next tick is a deadline miss (the plant
//! holds the previous torque). Given the two sets — states the controller did not answer,
//! states whose answer did not reach the plant in time — the run's arithmetic is that of one
//! process (the transport adds none: the lockstep run equals the sim bit for bit). So a run on
//! a loaded machine, misses and all, can still be checked to the bit.
//!
//! The plant's summary has `unanswered_ticks`; the controller's (embedded by `rbfst run` as
//! `controller_process`) has `first_tick` and `skipped_ticks`. A run is replayable only when
//! nothing else happened to it: no safe stop, no injected fault, no rejected torque, no
//! controller rejoin or restart, no lost statistics record ([`RunSchedule::from_summary`]
//! names the field that is not).

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Sorted, disjoint, inclusive tick ranges, serialised as `[[first, last], ...]`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TickRanges(Vec<[u64; 2]>);

impl TickRanges {
    /// Empty.
    pub fn new() -> Self {
        TickRanges(Vec::new())
    }

    /// Appends `tick`, which must be above every tick so far (else ignored, and `false`);
    /// merged into the last range when adjacent. May allocate: not for a real-time thread.
    pub fn push(&mut self, tick: u64) -> bool {
        self.push_range(tick, tick)
    }

    /// Appends `first..=last` (above every tick so far, else ignored and `false`).
    pub fn push_range(&mut self, first: u64, last: u64) -> bool {
        if first > last {
            return false;
        }
        match self.0.last_mut() {
            Some(r) if first <= r[1] => false,
            Some(r) if first == r[1] + 1 => {
                r[1] = last;
                true
            }
            _ => {
                self.0.push([first, last]);
                true
            }
        }
    }

    /// Removes `tick` if it is the last tick held; `true` if it was.
    pub fn remove_last(&mut self, tick: u64) -> bool {
        match self.0.last_mut() {
            Some(r) if r[1] == tick => {
                if r[0] == tick {
                    self.0.pop();
                } else {
                    r[1] -= 1;
                }
                true
            }
            _ => false,
        }
    }

    /// Whether `tick` is held (binary search).
    pub fn contains(&self, tick: u64) -> bool {
        let i = self.0.partition_point(|r| r[1] < tick);
        self.0.get(i).is_some_and(|r| r[0] <= tick)
    }

    /// Number of ticks held.
    pub fn count(&self) -> u64 {
        self.0.iter().map(|r| r[1] - r[0] + 1).sum()
    }

    /// The ranges.
    pub fn ranges(&self) -> &[[u64; 2]] {
        &self.0
    }

    /// A cursor for lookups in increasing tick order, O(1) each.
    pub fn cursor(&self) -> TickCursor<'_> {
        TickCursor { ranges: &self.0, i: 0 }
    }

    /// Checks the invariant (sorted, disjoint, first <= last) of ranges read from a file.
    fn check(&self) -> Result<(), String> {
        for (i, r) in self.0.iter().enumerate() {
            if r[0] > r[1] {
                return Err(format!("range {i} [{}, {}] is reversed", r[0], r[1]));
            }
            if i > 0 && r[0] <= self.0[i - 1][1] {
                return Err(format!("range {i} [{}, {}] overlaps or precedes the one before", r[0], r[1]));
            }
        }
        Ok(())
    }
}

/// In-order membership test over [`TickRanges`]. Real-time safe (no allocation).
#[derive(Clone, Debug)]
pub struct TickCursor<'a> {
    ranges: &'a [[u64; 2]],
    i: usize,
}

impl TickCursor<'_> {
    /// Whether `tick` is held; ticks must be asked in increasing order.
    pub fn contains(&mut self, tick: u64) -> bool {
        while let Some(r) = self.ranges.get(self.i) {
            if r[1] < tick {
                self.i += 1;
            } else {
                return r[0] <= tick;
            }
        }
        false
    }
}

/// Why a run summary cannot be replayed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReplayError {
    /// A key is missing or has the wrong type.
    #[error("{key}: missing from the run summary, or not {what} (a summary of `rbfst run --summary`, real time, is needed)")]
    Missing {
        /// The key (dotted path).
        key: String,
        /// The expected type.
        what: &'static str,
    },
    /// The run had an event the replay does not model.
    #[error("{key} = {value}: {why}; only runs whose timing alone differs from `rbfst sim --delay-samples 1` can be replayed")]
    NotReplayable {
        /// The key (dotted path).
        key: String,
        /// Its value.
        value: String,
        /// What it means.
        why: &'static str,
    },
    /// The schedule contradicts itself.
    #[error("{key}: {reason}")]
    Inconsistent {
        /// The key.
        key: String,
        /// What is wrong.
        reason: String,
    },
}

/// What `rbfst sim --replay` needs of a real-time run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSchedule {
    /// Controller name of the run.
    pub controller: String,
    /// Tick period, ns.
    pub period_ns: u64,
    /// Ticks the plant ran (0..ticks).
    pub ticks: u64,
    /// The first state the controller answered (it activated there).
    pub first_tick: u64,
    /// States after `first_tick` that the controller did not answer (it was not running when
    /// they came, and took a newer one).
    pub skipped: TickRanges,
    /// States whose answer did not reach the plant before the next tick (the plant held its
    /// previous torque over the next period: a deadline miss), skipped ones included.
    pub unanswered: TickRanges,
}

fn u64_at(v: &serde_json::Value, key: &str) -> Result<u64, ReplayError> {
    v.pointer(&format!("/{}", key.replace('.', "/"))).and_then(|x| x.as_u64()).ok_or_else(|| ReplayError::Missing { key: key.into(), what: "an unsigned integer" })
}

fn ranges_at(v: &serde_json::Value, key: &str) -> Result<TickRanges, ReplayError> {
    let x = v.pointer(&format!("/{}", key.replace('.', "/"))).ok_or_else(|| ReplayError::Missing { key: key.into(), what: "tick ranges [[first, last], ...]" })?;
    let r: TickRanges = serde_json::from_value(x.clone()).map_err(|_| ReplayError::Missing { key: key.into(), what: "tick ranges [[first, last], ...]" })?;
    r.check().map_err(|reason| ReplayError::Inconsistent { key: key.into(), reason })?;
    Ok(r)
}

impl RunSchedule {
    /// Reads the schedule from the summary JSON of `rbfst run --summary` (real time).
    /// Refuses, naming the field, a run that is not replayable: lockstep, a safe stop, an
    /// injection, a refused or corrupted sample, a controller or plant restart, a rejoin, a
    /// frozen cycle, a dropped statistics record.
    pub fn from_summary(v: &serde_json::Value) -> Result<Self, ReplayError> {
        let not = |key: &str, value: String, why: &'static str| Err(ReplayError::NotReplayable { key: key.into(), value, why });
        if v["lockstep"].as_bool() != Some(false) {
            return not("lockstep", v["lockstep"].to_string(), "a lockstep run is `rbfst sim` itself (delay 0), compare it with that");
        }
        let controller = v["controller"].as_str().ok_or_else(|| ReplayError::Missing { key: "controller".into(), what: "a string" })?.to_string();
        let period_ns = u64_at(v, "period_ns")?;
        let ticks = u64_at(v, "cycles")?;
        for (key, why) in [
            ("faults.safe_stops", "the plant entered its safe state"),
            ("faults.controller_restarts", "a new controller took over"),
            ("faults.nonfinite_states", "the controller received non-finite states"),
            ("faults.out_of_range_states", "the controller received out-of-range states"),
            ("faults.stale_periods", "states were not published"),
            ("faults.rejected_torques", "the plant refused torques"),
            ("records_dropped", "the plant's statistics lost records, so its unanswered ticks are incomplete"),
            ("controller_process.records_dropped", "the controller's statistics lost records, so its skipped ticks are incomplete"),
            ("controller_process.rejoins", "the controller rejoined the trajectory from the measured state"),
            ("controller_process.plant_restarts", "the controller saw a new plant"),
            ("controller_process.frozen_cycles", "the controller froze its integrators (plant in its safe state)"),
        ] {
            let x = u64_at(v, key)?;
            if x != 0 {
                return not(key, x.to_string(), why);
            }
        }
        match v["injections"].as_array() {
            Some(a) if a.is_empty() => {}
            Some(a) => return not("injections", a.len().to_string(), "faults were injected"),
            None => return Err(ReplayError::Missing { key: "injections".into(), what: "an array" }),
        }
        let first_tick = u64_at(v, "controller_process.first_tick")?;
        let skipped = ranges_at(v, "controller_process.skipped_ticks")?;
        let unanswered = ranges_at(v, "unanswered_ticks")?;
        let cycles = u64_at(v, "controller_process.cycles")?;
        if first_tick >= ticks {
            return Err(ReplayError::Inconsistent { key: "controller_process.first_tick".into(), reason: format!("{first_tick} is not below the run's {ticks} ticks") });
        }
        if let Some(r) = skipped.ranges().iter().find(|r| r[0] <= first_tick || r[1] >= ticks) {
            return Err(ReplayError::Inconsistent { key: "controller_process.skipped_ticks".into(), reason: format!("[{}, {}] is not within ({first_tick}, {ticks})", r[0], r[1]) });
        }
        if cycles != ticks - first_tick - skipped.count() {
            return Err(ReplayError::Inconsistent {
                key: "controller_process.cycles".into(),
                reason: format!("{cycles} answered, but {ticks} ticks from tick {first_tick} less {} skipped leave {}", skipped.count(), ticks - first_tick - skipped.count()),
            });
        }
        // A state the controller never answered cannot have been answered in time.
        for t in (0..first_tick).chain(skipped.ranges().iter().flat_map(|r| r[0]..=r[1])) {
            if !unanswered.contains(t) {
                return Err(ReplayError::Inconsistent { key: "unanswered_ticks".into(), reason: format!("tick {t} is answered in time, but the controller did not answer its state") });
            }
        }
        Ok(RunSchedule { controller, period_ns, ticks, first_tick, skipped, unanswered })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_merge_remove_and_look_up() {
        let mut r = TickRanges::new();
        assert!(r.push(3) && r.push(4) && r.push(7) && r.push_range(8, 10));
        assert!(!r.push(9), "not above the last");
        assert_eq!(r.ranges(), &[[3, 4], [7, 10]]);
        assert!(r.remove_last(10) && !r.remove_last(4));
        assert_eq!(r.count(), 5);
        let all: Vec<bool> = (0..12).map(|t| r.contains(t)).collect();
        let mut c = r.cursor();
        assert_eq!((0..12).map(|t| c.contains(t)).collect::<Vec<_>>(), all);
        assert_eq!(all, [false, false, false, true, true, false, false, true, true, true, false, false]);
        assert_eq!(serde_json::to_string(&r).unwrap(), "[[3,4],[7,9]]");
        assert!(r.remove_last(9) && r.remove_last(8) && r.remove_last(7));
        assert_eq!(r.ranges(), &[[3, 4]]);
    }

    fn summary() -> serde_json::Value {
        serde_json::json!({
            "controller": "rbf-stsmc", "period_ns": 1_000_000, "cycles": 100, "lockstep": false,
            "faults": {"safe_stops": 0, "controller_restarts": 0, "nonfinite_states": 0, "out_of_range_states": 0, "stale_periods": 0, "rejected_torques": 0, "deadline_misses": 3},
            "records_dropped": 0, "injections": [], "unanswered_ticks": [[10, 11], [50, 50]],
            "controller_process": {"records_dropped": 0, "rejoins": 0, "plant_restarts": 0, "frozen_cycles": 0, "first_tick": 0, "skipped_ticks": [[10, 10]], "cycles": 99},
        })
    }

    #[test]
    fn a_run_with_misses_is_read() {
        let s = RunSchedule::from_summary(&summary()).unwrap();
        assert_eq!((s.ticks, s.first_tick, s.skipped.count(), s.unanswered.count()), (100, 0, 1, 3));
    }

    #[test]
    fn what_cannot_be_replayed_is_named() {
        let cases: [(&str, serde_json::Value, &str); 6] = [
            ("/faults/safe_stops", 1.into(), "faults.safe_stops = 1"),
            ("/controller_process/rejoins", 2.into(), "controller_process.rejoins = 2"),
            ("/lockstep", true.into(), "lockstep = true"),
            ("/unanswered_ticks", serde_json::json!([[11, 11], [50, 50]]), "tick 10 is answered in time"),
            ("/controller_process/cycles", 98.into(), "controller_process.cycles: 98 answered"),
            ("/unanswered_ticks", serde_json::json!([[12, 11]]), "unanswered_ticks: range 0 [12, 11] is reversed"),
        ];
        for (ptr, val, needle) in cases {
            let mut v = summary();
            *v.pointer_mut(ptr).unwrap() = val;
            let e = RunSchedule::from_summary(&v).unwrap_err().to_string();
            assert!(e.contains(needle), "{ptr}: {e}");
        }
        let mut v = summary();
        v.as_object_mut().unwrap().remove("controller_process");
        let e = RunSchedule::from_summary(&v).unwrap_err().to_string();
        assert!(e.starts_with("controller_process.records_dropped: missing"), "{e}");
    }
}
