//! `rbfst latency-peer`: the floor's and the timer's processes that `rbfst latency` starts (a
//! bare iceoryx2 ping-pong side, or the bare absolute-deadline timer), each writing its JSON.

use crate::cmd_latency::{parse_wait, Wait};
use crate::latency::{self, ListenerWait, RtChoice};
use crate::rt_args::RtArgs;
use anyhow::{bail, Context, Result};
use rbfst_ipc::rt::STOP;
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

/// Role of a `rbfst latency-peer` process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// The floor's plant side: ticks, pings, records the round trip.
    FloorPlant,
    /// The floor's controller side: answers each ping.
    FloorController,
    /// The bare absolute-deadline timer.
    Timer,
}

/// Arguments of the hidden `rbfst latency-peer` (the processes `rbfst latency` starts).
#[derive(clap::Args, Clone)]
pub struct PeerArgs {
    /// Which process this is.
    #[arg(value_enum)]
    pub role: Role,
    /// iceoryx2 service prefix of the floor.
    #[arg(long, default_value = "rbfst_latency_floor")]
    pub prefix: String,
    /// Tick period, ns.
    #[arg(long, default_value_t = 1_000_000)]
    pub period_ns: u64,
    /// Run length, s.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Wait strategy: event | busy | busy-no-events | wake-ahead[:LEAD_US].
    #[arg(long, value_parser = parse_wait, default_value = "event")]
    pub wait: Wait,
    /// The real-time flags.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Result JSON (floor-plant, timer).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// floor-plant: spin this long after each ping before waiting for the pong, ns (an
    /// experiment: where the plant integrates its dynamics).
    #[arg(long, default_value_t = 0)]
    pub work_ns: u64,
    /// Event wait on the listener: poll (ppoll + try_wait) or timed (iceoryx2's timed_wait).
    #[arg(long, value_enum, default_value_t = ListenerWait::Poll)]
    pub listener_wait: ListenerWait,
}

/// `rbfst latency-peer`.
pub fn run_peer(a: PeerArgs) -> Result<()> {
    rbfst_ipc::rt::install_stop_handler();
    let c = RtChoice {
        pin: a.rt.pinned(),
        plant_cpu: a.rt.plant_cpu,
        controller_cpu: a.rt.controller_cpu,
        rt: !a.rt.no_rt,
        wait: a.wait.mode(),
        events: a.wait != Wait::BusyNoEvents,
        lead_us: a.wait.lead_us(),
    };
    let out = match a.role {
        Role::FloorPlant => {
            let r = latency::floor_plant(&a.prefix, a.period_ns, a.duration, c, a.listener_wait, a.work_ns)?;
            Some(json!({
                "rtt_hist_ns": latency::hist_to_json(&r.rtt),
                "lateness_hist_ns": latency::hist_to_json(&r.lateness),
                "ticks": r.ticks,
                "misses": r.misses,
                "late_notifies": r.late_notifies,
                "rt": r.grant,
                "cpu_percent": r.cpu_percent,
            }))
        }
        Role::FloorController => {
            latency::floor_controller(&a.prefix, a.period_ns, c, a.listener_wait)?;
            None
        }
        Role::Timer => {
            let (h, grant, cpu_percent) = latency::timer_only(a.period_ns, a.duration, c);
            Some(json!({ "lateness_hist_ns": latency::hist_to_json(&h), "ticks": h.len(), "rt": grant, "cpu_percent": cpu_percent }))
        }
    };
    if let (Some(v), Some(p)) = (out, &a.out) {
        std::fs::write(p, serde_json::to_string(&v)? + "\n").with_context(|| format!("writing {}", p.display()))?;
    }
    if STOP.load(Ordering::Relaxed) {
        bail!("stopped by signal");
    }
    Ok(())
}
