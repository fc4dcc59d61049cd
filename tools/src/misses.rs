//! The cause of each deadline miss of a real-time run, from the plant's `miss_events` and the
//! controller's `late_cycle_events` in the run's summary: what `rbfst run` writes as
//! `misses_by_cause`, and what `rbfst latency` and `scripts/soak` print (docs/faults.md).

use serde_json::{json, Value};

/// Why the answer to a state did not arrive by the next tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// The plant sent the state more than a fifth of a period late: its own timer or CPU.
    PlantTickLate,
    /// The controller answered after the plant's window (or skipped the state), with little
    /// compute: it was not running, waiting for a CPU.
    ControllerNotRunning,
    /// The controller's compute took more than half a period.
    ControllerCompute,
    /// No late answer recorded for that state: neither side says why.
    Unattributed,
}

impl Cause {
    /// The key of its count in `misses_by_cause`.
    pub fn key(self) -> &'static str {
        match self {
            Cause::PlantTickLate => "plant_tick_late",
            Cause::ControllerNotRunning => "controller_not_running",
            Cause::ControllerCompute => "controller_compute",
            Cause::Unattributed => "unattributed",
        }
    }

    /// All causes, in the order they are printed.
    pub const ALL: [Cause; 4] = [Cause::PlantTickLate, Cause::ControllerNotRunning, Cause::ControllerCompute, Cause::Unattributed];
}

/// A controller's late answer: the tick it answered, the wait for a CPU and the compute (µs),
/// and the states it skipped before it (it answers the newest: a late answer to tick t after
/// n skipped states covers the states of ticks t - n ..= t).
struct LateAnswer {
    tick: u64,
    wake_us: f64,
    compute_us: f64,
    skipped: u64,
}

/// The cause of the miss of a state sent `published_late_us` after its deadline, given the
/// controller's late answer that covers it, if any (`period_us`: the tick period).
fn cause(published_late_us: f64, late: Option<&LateAnswer>, period_us: f64) -> Cause {
    match late {
        _ if published_late_us > period_us / 5.0 => Cause::PlantTickLate,
        Some(a) if a.compute_us > period_us / 2.0 => Cause::ControllerCompute,
        Some(_) => Cause::ControllerNotRunning,
        None => Cause::Unattributed,
    }
}

/// `misses_by_cause` of a run's summary (the plant's, with the controller's in it as
/// `controller_process`): `listed` (the misses the plant listed, at most 64), a count per
/// [`Cause::key`], and `events`, each listed miss with its cause and both sides' figures.
pub fn misses_by_cause(summary: &Value) -> Value {
    let period_us = summary["period_ns"].as_f64().unwrap_or(1e6) / 1e3;
    let late: Vec<LateAnswer> = summary["controller_process"]["late_cycle_events"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|e| Some(LateAnswer { tick: e["tick"].as_u64()?, wake_us: e["wake_us"].as_f64()?, compute_us: e["compute_us"].as_f64()?, skipped: e["states_skipped"].as_u64()? }))
                .collect()
        })
        .unwrap_or_default();
    let misses = summary["miss_events"].as_array().cloned().unwrap_or_default();
    let mut counts = [0u64; 4];
    let events: Vec<Value> = misses
        .iter()
        .map(|e| {
            let st = e["state_tick"].as_u64().unwrap_or(0);
            let published_late_us = e["state_published_late_us"].as_f64().unwrap_or(0.0);
            let answer = late.iter().find(|a| (a.tick.saturating_sub(a.skipped)..=a.tick).contains(&st));
            let c = cause(published_late_us, answer, period_us);
            counts[c as usize] += 1;
            json!({
                "tick": e["tick"], "state_tick": st, "cause": c.key(),
                "state_published_late_us": published_late_us, "tick_woke_late_us": e["tick_woke_late_us"],
                "controller_wake_us": answer.map(|a| a.wake_us), "controller_compute_us": answer.map(|a| a.compute_us), "states_skipped": answer.map(|a| a.skipped),
            })
        })
        .collect();
    let mut v = json!({ "listed": misses.len(), "events": events });
    for c in Cause::ALL {
        v[c.key()] = counts[c as usize].into();
    }
    v
}

/// One line: the counts of `misses_by_cause`.
pub fn cause_line(v: &Value) -> String {
    format!(
        "misses by cause (of {} listed): the plant's own tick was late (its timer or CPU) {}, the controller was not running (waiting for a CPU) {}, the controller's compute {}, unattributed {}",
        v["listed"], v["plant_tick_late"], v["controller_not_running"], v["controller_compute"], v["unattributed"]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_miss_gets_the_cause_both_sides_show() {
        // 1 kHz: the plant's tick late by 0.9 ms; a state the controller skipped (its late
        // answer to tick 21 covers 19..=21); a late answer with 600 µs of compute; nothing.
        let s = json!({
            "period_ns": 1_000_000,
            "miss_events": [
                {"tick": 6, "state_tick": 5, "state_published_late_us": 900.0, "tick_woke_late_us": 10.0},
                {"tick": 21, "state_tick": 20, "state_published_late_us": 15.0, "tick_woke_late_us": 12.0},
                {"tick": 31, "state_tick": 30, "state_published_late_us": 15.0, "tick_woke_late_us": 12.0},
                {"tick": 41, "state_tick": 40, "state_published_late_us": 15.0, "tick_woke_late_us": 12.0},
            ],
            "controller_process": {"late_cycle_events": [
                {"tick": 21, "wake_us": 147.0, "compute_us": 1.3, "states_skipped": 2},
                {"tick": 30, "wake_us": 250.0, "compute_us": 600.0, "states_skipped": 0},
            ]},
        });
        let v = misses_by_cause(&s);
        let causes: Vec<&str> = v["events"].as_array().unwrap().iter().map(|e| e["cause"].as_str().unwrap()).collect();
        assert_eq!(causes, ["plant_tick_late", "controller_not_running", "controller_compute", "unattributed"]);
        assert_eq!(v["events"][1]["states_skipped"], 2);
        assert_eq!(v["events"][1]["controller_wake_us"], 147.0);
        for (k, n) in [("listed", 4), ("plant_tick_late", 1), ("controller_not_running", 1), ("controller_compute", 1), ("unattributed", 1)] {
            assert_eq!(v[k], n, "{k}: {v}");
        }
        assert!(cause_line(&v).contains("(of 4 listed)"));
        // A summary without misses (or without a controller's): zero of each, no events.
        let v = misses_by_cause(&json!({"period_ns": 1_000_000}));
        assert_eq!((v["listed"].as_u64(), v["unattributed"].as_u64(), v["events"].as_array().map(Vec::len)), (Some(0), Some(0), Some(0)));
    }
}
