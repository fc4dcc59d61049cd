//! The summary JSON both plant processes write (the iceoryx2 plant and the UR emulator):
//! the tracking report and the loop's keys of SPEC §6, each process adding its own after.
//! Not on the loop path.

use anyhow::Result;
use hdrhistogram::Histogram;
use rbfst_ipc::rt::{Percentiles, RtGrant};
use rbfst_scenario::metrics::TrackingMetrics;
use rbfst_scenario::outputs::write_or_fallback;
use serde_json::{Map, Value};
use std::path::Path;

/// The loop's figures of a run, as the summary's shared keys take them.
pub struct LoopSummary<'a> {
    /// Controller name of the tracking report.
    pub controller: &'a str,
    /// `cycles`: ticks run (the emulator: ticks in the run window).
    pub cycles: u64,
    /// `answered`: states answered.
    pub answered: u64,
    /// `deadline_misses`.
    pub deadline_misses: u64,
    /// `latency_us` from this histogram of ns.
    pub latency: &'a Histogram<u64>,
    /// `compute_us` from this histogram of ns (`None`: not known here, all zero).
    pub compute: Option<&'a Histogram<u64>>,
    /// `jitter_us`: the wake-up lateness, ns.
    pub lateness: &'a Histogram<u64>,
    /// `faults`: the fault counters.
    pub faults: Value,
    /// `period_ns`.
    pub period_ns: u64,
    /// `lockstep`.
    pub lockstep: bool,
    /// `wait`: event | busy | poll.
    pub wait: &'a str,
    /// `rt`: what the real-time setup was granted.
    pub rt: &'a RtGrant,
    /// `records_dropped`: records lost to a full statistics queue.
    pub records_dropped: u64,
}

impl LoopSummary<'_> {
    /// The summary object: the tracking report of `metrics`, then the loop's keys; the caller
    /// inserts its own keys into it.
    pub fn to_json(&self, metrics: &TrackingMetrics) -> Result<Map<String, Value>> {
        let Value::Object(mut m) = serde_json::to_value(metrics.finish(self.controller))? else { anyhow::bail!("the tracking report is not a JSON object") };
        m.insert("cycles".into(), self.cycles.into());
        m.insert("samples".into(), metrics.samples().into());
        m.insert("answered".into(), self.answered.into());
        m.insert("deadline_misses".into(), self.deadline_misses.into());
        m.insert("latency_us".into(), serde_json::to_value(Percentiles::from_ns(self.latency))?);
        let compute = self.compute.map(Percentiles::from_ns).unwrap_or_default();
        m.insert("compute_us".into(), serde_json::to_value(compute)?);
        m.insert("jitter_us".into(), serde_json::to_value(Percentiles::from_ns(self.lateness))?);
        m.insert("faults".into(), self.faults.clone());
        m.insert("period_ns".into(), self.period_ns.into());
        m.insert("lockstep".into(), self.lockstep.into());
        m.insert("wait".into(), self.wait.into());
        m.insert("rt".into(), serde_json::to_value(self.rt)?);
        m.insert("records_dropped".into(), self.records_dropped.into());
        Ok(m)
    }
}

/// Writes the summary (pretty JSON and a newline) to `path`, standard output if that fails
/// ([`write_or_fallback`]).
pub fn write_summary(path: Option<&Path>, summary: Map<String, Value>) -> Result<()> {
    if let Some(p) = path {
        write_or_fallback("--summary", p, &(serde_json::to_string_pretty(&Value::Object(summary))? + "\n"))?;
    }
    Ok(())
}
